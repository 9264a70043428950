"""The lexer shared by the text parser and the Markdown extractor.

The input is split into lines (``\\n``, ``\\r\\n`` or ``\\r``); every non-blank line becomes one
item, except a tuple, which may continue over several lines between its elements:

* **tuple** — ``<`` then a quoted string, e.g. ``- <"grasp", "the handle of the teapot">``.
  Anything before the ``<`` on its line (a bullet, "1.", "Sub-goal 1:") is ignored. A tuple is
  ``"<" string ("," string)* [","] ">"`` with whitespace (newlines included) allowed between
  tokens. Several tuples may share a line, separated by spaces, ``,`` or ``;``. Text after the
  last ``>`` of a line is the tuple's *note*: ``(remain from the previous constraints)`` is
  stored without its parentheses; unparenthesised text is stored after dropping leading
  ``, ; : - = > →`` separators (so "-> go to stage 2" works). A ``>`` right after the tuple
  is an error (unbalanced bracket). A line that is only a parenthesised remark, right after
  a tuple line without a note, is that note.
* **string** — opened by ``"``, ``'``, ``“`` or ``‘`` and closed by the matching quote (``"``
  for ``“``, ``'`` for ``‘`` also accepted) *when that quote is followed by optional spaces and
  then ``,``, ``>`` or the end of the line*. Any other quote inside is content, so the sloppy
  ``"… above `the center of the carrot by 10 cm""`` reads as one string. A backslash escapes
  a backslash or a quote (``\\"``, ``\\\\``); any other backslash is literal. In the text form a string never
  spans lines; in Markdown mode a string not closed on its line continues on up to
  :data:`WRAP_LINES` following lines that start no tuple, joined with one space (a wrapped
  description).
* **quoted header** — an optional bullet (``-``, ``*``, ``+``, ``•``, ``1.``, ``1)``), a quoted
  name, then optionally the word ``stage``, a colon and ``(stage N)``, in that order:
  ``- "grasp teapot" stage: (stage 1)``, ``- 'grasp the kitchen knife' stage:``,
  ``- "hang the knife above the cucumber"``, ``- "pouring liquid …":``. The name runs to the
  last quote that is followed by such a suffix.
* **Markdown header** (Markdown mode only) — a ``#`` heading, a line that is only bold text, a
  list item, or a line starting "Stage N:" / "Step N:" / "Stage N —" (any Unicode dash); a
  heading, bold line or list item with "(stage N)" is marked too ("1. **Grasp** (stage 1)"),
  and a marked header records its number N; "Task: …" lines are task headers.
  Section labels whose text is a tuple type ("**Sub-goal constraints:**") are prose.
* **stage reference** (Markdown mode only) — words that name a stage by number
  (:func:`geomanip.program.stageref.read_stage_ref`: "Stage 1 to Stage 2", "- Stage 3",
  "**Flow (stage 2):**", "After stage 3", "Stage 2 path constraints", "| Stage 1 |").
  *Before a tuple on its line* they are the tuple's :attr:`TupleItem.stage_ref`. *Alone on a
  line* they are a label, read as prose, whose stage every following tuple names until the
  next header or label — when the label names a transition ("Stage 1 → Stage 2") or a stage
  number already seen on a stage header that owned a tuple (or, when no header carries a
  number, a position up to the number of such headers); otherwise the line is read as a
  header as before, so "Stage 4: Flow control" above stage 4's tuples stays a stage header.
  A tuple after a label whose own prefix names another stage follows its prefix.
* **prose** — anything else. In text mode a line starting with ``#`` is a comment, unless it
  carries a stage marker ("## Stage 2: …"), which is an error: Markdown belongs to
  :func:`~geomanip.program.markdown.extract_program`.

In Markdown mode a malformed tuple whose next non-blank line holds a tuple that reads (the
line written again) is skipped with a warning (:func:`lex`'s ``warnings``). Lines that look like a broken tuple (a quoted tuple type followed by ``,`` or ``>`` without
``<``; in text mode also ``<`` without a quote, or a quoted line that is not a header) raise
:class:`~geomanip.errors.ProgramError` with the line, the column and what was expected.
Columns are 1-based character offsets in the line as written.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass, replace

from geomanip.errors import ProgramError
from geomanip.program.normalize import normalize_note, normalize_text
from geomanip.program.stageref import DASHES, read_stage_ref
from geomanip.program.vocab import VALID_TYPES_TEXT, TupleType, resolve_tuple_type

log = logging.getLogger(__name__)

OPENERS: dict[str, str] = {'"': '"', "'": "'", "“": '”"', "‘": "’'"}
"""Opening quote → the characters that may close it."""

ESCAPABLE = "\\\"'”’"

RANK_LIST = 0
RANK_BOLD = 1
RANK_HEADING = 2
RANK_QUOTED = 3
RANK_MARKED = 4
"""Header strength, weakest first: list item, bold line, ``#`` heading, quoted name (with or
without "stage:"), and an unquoted Markdown header with a stage marker ("Stage 2: …")."""


@dataclass(frozen=True)
class Pos:
    """A 1-based position in the input."""

    line: int
    column: int


@dataclass(frozen=True)
class StrTok:
    """One string of a tuple, unescaped but not yet normalised."""

    value: str
    pos: Pos


@dataclass(frozen=True)
class StageRef:
    """A stage named by number where a tuple is written (Markdown mode only).

    Attributes:
        number: the stage the tuple belongs to, as written ("Stage 2 …", "after stage 2").
        target: the stage a transition goes to ("Stage 1 to Stage 2" → 2), if written.
        pos: where the words naming the stage start.
    """

    number: int
    target: int | None
    pos: Pos


@dataclass(frozen=True)
class TupleItem:
    """A tuple: its type, its remaining strings, the note after it, and the stage it names."""

    pos: Pos
    indent: int
    type: TupleType
    type_text: str
    args: tuple[StrTok, ...]
    note: str | None = None
    end_line: int = 0
    stage_ref: StageRef | None = None


@dataclass(frozen=True)
class HeaderItem:
    """A task or stage header (which one is decided by the builder)."""

    pos: Pos
    indent: int
    name: str
    rank: int
    stage_marker: bool
    task_marker: bool = False
    quoted: bool = False
    colon: bool = False
    number: int | None = None


@dataclass(frozen=True)
class ProseItem:
    """A line that is neither a tuple nor a header."""

    pos: Pos
    indent: int
    text: str


Item = TupleItem | HeaderItem | ProseItem

_TUPLE_START = re.compile(r"<\s*[\"'“‘]")
_BULLET = re.compile(r"(?:[-+•]\s*|\*\s+|\d+[.)]\s+)")
_HEADER_SUFFIX = re.compile(
    r"\s*(?P<stage>stage\b)?\s*(?P<c1>:)?\s*(?:\(\s*stage\s*(?P<num>\d+)\s*\))?\s*(?P<c2>:)?\s*",
    re.IGNORECASE,
)
_MAX_SUFFIX = len("stage : ( stage 1000 ) :") + 8
"""No header suffix has more non-space characters than this (bounds the closing-quote search)."""
_MISSING_OPEN = re.compile(r"\s*[\"'“‘]([^\"'”’]*)[\"'”’]\s*[,>]")
_HEADING = re.compile(r"(#{1,6})\s+(.*)")
_BOLD_ONLY = re.compile(r"(\*\*|__)(.+?)\1\s*:?\s*")
_MARK_AT_START = re.compile(rf"(?:stage|step)\s*#?\s*\d+\s*(?:[:.)\-{DASHES}\"“']|$)", re.IGNORECASE)
"""'Stage N' at the start of a header, then a separator, a quoted name ('Stage 1 "grasp the
ball":') or the end."""
_MARK_ANY = re.compile(
    r"\b(?:stage|step)\s*#?\s*\d+\b|\bstage\s*:|\(\s*stage\s*\d+\s*\)", re.IGNORECASE
)
_TASK = re.compile(r"task\b\s*\d*\s*[:\-–—]\s*(.*)", re.IGNORECASE)
_MD_NOISE = re.compile(r"\*\*|__|`")
_NOTE_LEFT_MD = re.compile(r"^[\s*_`,;:|\-–—]+")
_NOTE_RIGHT_MD = re.compile(r"[\s*_`.,;|]+$")
_STAGE_PREFIX = re.compile(rf"^(?:stage|step)\s*#?\s*\d+\s*[:.)\-{DASHES}]*\s*", re.IGNORECASE)
_STAGE_PAREN = re.compile(r"\([^()]*\bstage\b[^()]*\)", re.IGNORECASE)
_STAGE_COLON = re.compile(r"\bstage\s*:?\s*$", re.IGNORECASE)
_QUOTED_NAME = re.compile(r"[\"“]([^\"”]+)[\"”]")
_BOLD_THEN_MARK = re.compile(r"(\*\*|__)(.+?)\1\s*\(\s*(?:stage|step)\s*#?\s*\d+\s*\)\s*:?\s*", re.IGNORECASE)
"""A bold line followed by its stage marker: '**1. Grasp the handle** (stage 1)'."""
_MARK_PAREN = re.compile(r"\(\s*(?:stage|step)\s*#?\s*\d+\s*\)", re.IGNORECASE)
_LABEL_THEN_QUOTED = re.compile(rf"[^\"“”]{{1,40}}?\s*[-:{DASHES}]\s*[\"“]([^\"”]+)[\"”]\s*[.:]?")
"""A short label, a dash or colon, then the quoted stage name: 'Grasp — "grasp the handle"'."""
_MARK_NUMBER = re.compile(r"\b(?:stage|step)\s*#?\s*(\d+)", re.IGNORECASE)


def unescape(text: str) -> str:
    """Undo the printer's escaping: ``\\\\`` → ``\\``, ``\\"`` → ``"``; other backslashes stay."""
    out: list[str] = []
    i = 0
    while i < len(text):
        c = text[i]
        if c == "\\" and i + 1 < len(text) and text[i + 1] in ESCAPABLE:
            out.append(text[i + 1])
            i += 2
        else:
            out.append(c)
            i += 1
    return "".join(out)


def escape(text: str) -> str:
    """The printer's escaping for a double-quoted string: backslash and ``"`` get a backslash."""
    return text.replace("\\", "\\\\").replace('"', '\\"')


def _indent(line: str) -> int:
    lead = line[: len(line) - len(line.lstrip())]
    return len(lead.expandtabs(4))


def _escaped(line: str, k: int, start: int) -> bool:
    n = 0
    j = k - 1
    while j >= start and line[j] == "\\":
        n += 1
        j -= 1
    return n % 2 == 1


def _content_start(line: str, col0: int) -> int:
    m = _BULLET.match(line, col0)
    return m.end() if m else col0


def quoted_header(line: str, li: int, col0: int) -> HeaderItem | None:
    """Read ``line`` as a quoted header, or ``None`` when it is not one."""
    start = _content_start(line, col0)
    if start >= len(line) or line[start] not in OPENERS:
        return None
    closers = OPENERS[line[start]]
    suffix_chars = 0
    for k in range(len(line) - 1, start, -1):
        if suffix_chars > _MAX_SUFFIX:
            return None
        if not line[k].isspace():
            suffix_chars += 1
        if line[k] not in closers or _escaped(line, k, start + 1):
            continue
        m = _HEADER_SUFFIX.fullmatch(line, k + 1)
        if m is None:
            continue
        marker = bool(m.group("stage") or m.group("num"))
        return HeaderItem(
            pos=Pos(li + 1, col0 + 1),
            indent=_indent(line),
            name=normalize_text(unescape(line[start + 1 : k])),
            rank=RANK_QUOTED,
            stage_marker=marker,
            quoted=True,
            colon=bool(m.group("c1") or m.group("c2")),
            number=int(m.group("num")) if m.group("num") else None,
        )
    return None


def _skip_ws(lines: list[str], li: int, ci: int) -> tuple[int, int]:
    while li < len(lines):
        line = lines[li]
        while ci < len(line) and line[ci].isspace():
            ci += 1
        if ci < len(line):
            return li, ci
        li, ci = li + 1, 0
    return li, ci


WRAP_LINES = 2
"""How many following lines a string may wrap onto (Markdown mode)."""


def _wraps_onto(lines: list[str], k: int) -> bool:
    """Line ``k`` may continue a string wrapped at the end of the line before it: it exists,
    is not blank, starts no tuple and is no code fence."""
    if k >= len(lines):
        return False
    s = lines[k].strip()
    return bool(s) and _TUPLE_START.search(s) is None and not s.startswith(("```", "~~~"))


def _scan_string(lines: list[str], li: int, ci: int, wrap: bool = False) -> tuple[StrTok, int, int]:
    """One quoted string from ``lines[li][ci]``: (token, line, column after it). With
    ``wrap``, a string not closed on its line continues on up to :data:`WRAP_LINES` following
    lines (joined with one space) that start no tuple, as when an answer's long description is
    wrapped by the writer."""
    line = lines[li]
    closers = OPENERS[line[ci]]
    start = Pos(li + 1, ci + 1)
    i = ci + 1
    buf: list[str] = []
    row, wrapped = li, 0
    while True:
        while i < len(line):
            c = line[i]
            if c == "\\" and i + 1 < len(line) and line[i + 1] in ESCAPABLE:
                buf.append(line[i + 1])
                i += 2
                continue
            if c in closers:
                j = i + 1
                while j < len(line) and line[j] in " \t":
                    j += 1
                if j == len(line) or line[j] in ",>":
                    return StrTok("".join(buf), start), row, i + 1
            buf.append(c)
            i += 1
        if not (wrap and wrapped < WRAP_LINES and _wraps_onto(lines, row + 1)):
            break
        row, wrapped = row + 1, wrapped + 1
        line = lines[row]
        i = len(line) - len(line.lstrip())
        buf = [*"".join(buf).rstrip(), " "]
    raise ProgramError(
        "unterminated string",
        start.line,
        start.column,
        expected=f"a closing {closers[0]} followed by ',' or '>' before the end of the line",
    )


def _scan_tuple(lines: list[str], li: int, ci: int, indent: int, wrap: bool = False) -> tuple[TupleItem, int, int]:
    start = Pos(li + 1, ci + 1)
    opened = f"the tuple opened at line {start.line}, column {start.column}"
    ci += 1
    strs: list[StrTok] = []
    while True:
        li, ci = _skip_ws(lines, li, ci)
        if li == len(lines):
            raise ProgramError(f"{opened} is not closed", start.line, start.column, "'>'")
        ch = lines[li][ci]
        if ch == ">" and strs:
            ci += 1
            break
        if ch not in OPENERS:
            raise ProgramError(
                f"{opened} has {ch!r} where a quoted string belongs",
                li + 1,
                ci + 1,
                expected='a string in double quotes, e.g. "the handle of the teapot"',
            )
        tok, li, ci = _scan_string(lines, li, ci, wrap)
        strs.append(tok)
        end_li, end_ci = li, ci
        li, ci = _skip_ws(lines, li, ci)
        if li == len(lines):
            raise ProgramError(f"{opened} is not closed", end_li + 1, end_ci + 1, "',' or '>'")
        ch = lines[li][ci]
        if ch == ",":
            ci += 1
            continue
        if ch == ">":
            ci += 1
            break
        where = (li, ci) if li == end_li else (end_li, end_ci)
        raise ProgramError(
            f"{opened} is not closed: found {ch!r} after a string",
            where[0] + 1,
            where[1] + 1,
            expected="',' or '>'",
        )
    type_tok = strs[0]
    ttype = resolve_tuple_type(type_tok.value)
    if ttype is None:
        hint = " (is a comma missing between two strings?)" if _has_quote(type_tok.value) else ""
        raise ProgramError(
            f"unknown tuple type {type_tok.value!r}{hint}",
            type_tok.pos.line,
            type_tok.pos.column,
            expected=f"one of {VALID_TYPES_TEXT}",
        )
    item = TupleItem(start, indent, ttype, type_tok.value, tuple(strs[1:]))
    return item, li, ci


def _has_quote(text: str) -> bool:
    return any(q in text for q in "\"'“”‘’")


def _note(rest: str, markdown: bool) -> str | None:
    r = rest.strip()
    if markdown:
        r = _NOTE_RIGHT_MD.sub("", _NOTE_LEFT_MD.sub("", r))
    r = r.rstrip(" .,;")
    inner = r[1:-1] if r.startswith("(") and r.endswith(")") else r.lstrip(" ,;:-–—=>→⇒")
    return normalize_note(inner)


def _attach_note(items: list[Item], stripped: str, li: int, markdown: bool) -> bool:
    """A parenthesised line right after a tuple without a note becomes its note."""
    last = items[-1] if items else None
    if not isinstance(last, TupleItem) or last.note is not None or last.end_line != li:
        return False
    t = _NOTE_RIGHT_MD.sub("", _NOTE_LEFT_MD.sub("", stripped)) if markdown else stripped
    if not (t.startswith("(") and t.endswith(")")):
        return False
    items[-1] = replace(last, note=normalize_note(t[1:-1]))
    return True


def _lex_tuples(
    lines: list[str],
    li: int,
    ci: int,
    indent: int,
    items: list[Item],
    markdown: bool,
    ref: StageRef | None = None,
) -> int:
    skip = " \t,;*_`|" if markdown else " \t,;"
    while True:
        item, li, ci = _scan_tuple(lines, li, ci, indent, wrap=markdown)
        item = replace(item, stage_ref=ref)
        line = lines[li] if li < len(lines) else ""
        j = ci
        while j < len(line) and line[j] in skip:
            j += 1
        if _TUPLE_START.match(line, j):
            items.append(item)
            ci = j
            continue
        if line.startswith(">", j):
            raise ProgramError("unbalanced '>' after a tuple", li + 1, j + 1, "a note or nothing")
        items.append(replace(item, note=_note(line[ci:], markdown), end_line=li + 1))
        return li + 1


def _check_broken(line: str, li: int, col0: int, markdown: bool) -> None:
    start = _content_start(line, col0)
    content = line[start:]
    m = _MISSING_OPEN.match(content)
    if m and resolve_tuple_type(m.group(1)) is not None:
        raise ProgramError(
            "this line looks like a tuple without its opening '<'",
            li + 1,
            start + 1,
            expected=f'<"{m.group(1).strip()}", …>',
        )
    if markdown:
        return
    if content.startswith("<"):
        raise ProgramError(
            "'<' must be followed by the quoted tuple type",
            li + 1,
            start + 1,
            expected=f"one of {VALID_TYPES_TEXT} in double quotes",
        )
    if content[:1] in OPENERS:
        raise ProgramError(
            "a quoted line must be a header: a name in quotes, then optionally "
            "'stage', ':' and '(stage N)' (or is a closing quote missing?)",
            li + 1,
            start + 1,
            expected='a header like - "grasp the teapot" stage: (stage 1)',
        )


def _header_name(clean: str) -> str:
    n = _STAGE_PREFIX.sub("", clean)
    n = _STAGE_PAREN.sub("", n)
    n = _STAGE_COLON.sub("", n.strip().rstrip(":"))
    n = n.strip().rstrip(":").strip()
    if n.startswith("(") and n.endswith(")"):
        n = n[1:-1].strip()
    whole = _QUOTED_NAME.fullmatch(n) or _LABEL_THEN_QUOTED.fullmatch(n)
    return normalize_text(whole.group(1) if whole else n)


def _is_label(name: str, colon: bool = True) -> bool:
    """A section label, not a stage: empty, ending in "constraint(s)", or a tuple type word
    ("Grasp:"); a bare "Release" / "Grasp" without a colon is a stage name."""
    text = name.rstrip(":").strip()
    if not text:
        return True
    words = text.split(" ")
    if words[-1] in ("constraint", "constraints"):
        return True
    ttype = resolve_tuple_type(text)
    return ttype is not None and (colon or ttype not in (TupleType.GRASP, TupleType.RELEASE))


def markdown_header(line: str, li: int, col0: int) -> HeaderItem | None:
    """Read ``line`` as a Markdown header (heading, bold line, list item, "Stage N:")."""
    s = line.strip()
    rank: int | None = None
    heading = _HEADING.fullmatch(s)
    if heading:
        body = heading.group(2).strip().strip("#").strip()
        rank = RANK_HEADING
    else:
        b = _BULLET.match(s)
        body = s[b.end() :] if b else s
        if _BOLD_ONLY.fullmatch(body) or (_BOLD_THEN_MARK.fullmatch(body) and not b):
            rank = RANK_BOLD
        elif b:
            rank = RANK_LIST
    clean = _MD_NOISE.sub("", body).strip()
    inner_bullet = _BULLET.match(clean)
    clean = clean[inner_bullet.end() :] if inner_bullet else clean
    pos = Pos(li + 1, col0 + 1)
    indent = _indent(line)
    task = _TASK.match(clean)
    if task and rank != RANK_LIST:
        return HeaderItem(pos, indent, _header_name(task.group(1)), RANK_MARKED, False, True)
    marked = (
        bool(_MARK_AT_START.match(clean))
        or (rank in (RANK_HEADING, RANK_BOLD) and bool(_MARK_ANY.search(clean)))
        or (rank == RANK_LIST and bool(_MARK_PAREN.search(clean)))
    )
    if marked:
        rank = RANK_MARKED
    if rank is None:
        return None
    name = _header_name(clean)
    if rank < RANK_MARKED and _is_label(name, colon=clean.endswith(":")):
        return None
    number = _MARK_NUMBER.search(clean) if marked else None
    return HeaderItem(
        pos,
        indent,
        name,
        rank,
        marked,
        colon=clean.endswith(":"),
        number=int(number.group(1)) if number else None,
    )


class _Labels:
    """Markdown mode: the stage a label line names, for the tuples after it (see the module
    docstring, "stage labels")."""

    def __init__(self) -> None:
        self.numbers: set[int] = set()
        self.headers = 0
        self.current: StageRef | None = None
        self.last: HeaderItem | None = None
        self.written: set[int] = set()

    def saw_header(self, hdr: HeaderItem) -> None:
        self.current = None
        self.last = hdr
        if hdr.task_marker:
            self.numbers.clear()
            self.written.clear()
            self.headers = 0
            self.last = None
        elif hdr.number is not None:
            self.written.add(hdr.number)

    def is_next(self, number: int) -> bool:
        """Would ``number`` be a new stage right after those seen so far?"""
        if self.written:
            return number == max(self.written) + 1
        return number == self.headers + 1 and self.last is None

    def saw_tuple(self) -> None:
        """The last header owns a tuple: it is (very likely) a stage."""
        hdr, self.last = self.last, None
        if hdr is None:
            return
        if hdr.number is not None:
            self.numbers.add(hdr.number)
        self.headers += 1

    def known(self, number: int) -> bool:
        if self.numbers:
            return number in self.numbers
        return 1 <= number <= self.headers

    def inline(self, prefix: str, li: int, col0: int) -> StageRef | HeaderItem | None:
        """What the words before a tuple say: the stage the tuple names, or a stage header
        written on the tuple's line ("Stage 2 (lift the cup): <…>"; a bare "Stage N: <…>"
        for the next new stage N), or nothing (``None``: the open label's stage, if any)."""
        m = read_stage_ref(prefix)
        if m is not None and not (m.bare and self.is_next(m.number)):
            return StageRef(m.number, m.target, Pos(li + 1, m.column + 1))
        hdr = _inline_header(prefix, li, col0) if m is None or m.bare else None
        if hdr is not None and hdr.number in self.written:
            return StageRef(hdr.number or 0, None, hdr.pos)
        if hdr is not None:
            self.saw_header(hdr)
            self.saw_tuple()
            return hdr
        if self.current is None:
            self.saw_tuple()
        return self.current

    def label(self, line: str, li: int) -> bool:
        """Is ``line`` a label naming a stage already seen (or a transition)? Remember it."""
        m = read_stage_ref(line)
        if m is None or not (m.target is not None or self.known(m.number)):
            return False
        self.current = StageRef(m.number, m.target, Pos(li + 1, m.column + 1))
        return True


_INLINE_STAGE = re.compile(r"(?:stage|step)\s*#?\s*(\d+)\b", re.IGNORECASE)


def _inline_header(prefix: str, li: int, col0: int) -> HeaderItem | None:
    """A stage header written before the first tuple of its line: "Stage N", then optionally
    a name (after ``:``, a dash, or in parentheses) — "Stage 1 (grasp the ring): <…>" — or a
    quoted header, bulleted or numbered, with its optional suffix — '1. "close gripper": <…>',
    '- "close gripper" (stage 1): <…>' (rank :data:`RANK_QUOTED`, so a stronger "Stage N"
    header above such items still defines the stages)."""
    clean = _MD_NOISE.sub("", prefix).strip()
    b = _BULLET.match(clean)
    clean = clean[b.end() :] if b else clean
    m = _INLINE_STAGE.match(clean)
    if m is None:
        quoted = quoted_header(clean.rstrip(), li, 0)
        if quoted is None or _is_label(quoted.name, quoted.colon):
            return None
        return replace(quoted, pos=Pos(li + 1, col0 + 1), indent=_indent(prefix))
    name = _header_name(clean.rstrip(" :;,-"))
    return HeaderItem(
        Pos(li + 1, col0 + 1), _indent(prefix), name, RANK_MARKED, True, number=int(m.group(1))
    )


def _rewritten_below(lines: list[str], li: int, markdown: bool) -> int | None:
    """The line after the broken tuple at line ``li`` that re-writes it: the next non-blank
    line, when it holds a tuple that reads (Markdown mode only); else None."""
    if not markdown:
        return None
    k = li + 1
    while k < len(lines) and not lines[k].strip():
        k += 1
    if k >= len(lines):
        return None
    m = _TUPLE_START.search(lines[k])
    if m is None:
        return None
    try:
        _scan_tuple(lines, k, m.start(), _indent(lines[k]), wrap=True)
    except ProgramError:
        return None
    return k


def lex(text: str, markdown: bool, warnings: list[str] | None = None) -> list[Item]:
    """Split ``text`` into items; see the module docstring for the rules.

    In Markdown mode a malformed tuple whose next non-blank line holds a tuple that reads (a
    line broken and then written again) is skipped, with a warning appended to ``warnings``
    (line, column and the error); everywhere else a malformed tuple is a ProgramError."""
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    items: list[Item] = []
    labels = _Labels()
    li = 0
    while li < len(lines):
        line = lines[li]
        s = line.strip()
        col0 = len(line) - len(line.lstrip())
        if s and not markdown and s[0] == "#" and _MARK_ANY.search(s):
            raise ProgramError(
                "a Markdown stage heading in the text form (a '#' line is a comment here)",
                li + 1,
                col0 + 1,
                "a quoted stage header, or extract_program() for Markdown answers",
            )
        if not s or (markdown and s.startswith(("```", "~~~"))) or (not markdown and s[0] == "#"):
            li += 1
            continue
        hdr = quoted_header(line, li, col0)
        if hdr is None and markdown and _TUPLE_START.search(line) is None:
            cleaned = _MD_NOISE.sub("", line)
            hdr = quoted_header(cleaned, li, len(cleaned) - len(cleaned.lstrip()))
        if hdr is not None:
            labels.saw_header(hdr)
            items.append(hdr)
            li += 1
            continue
        m = _TUPLE_START.search(line)
        if m:
            said = labels.inline(line[: m.start()], li, col0) if markdown else None
            if isinstance(said, HeaderItem):
                items.append(said)
                said = None
            try:
                li = _lex_tuples(lines, li, m.start(), _indent(line), items, markdown, said)
            except ProgramError as exc:
                again = _rewritten_below(lines, li, markdown)
                if again is None:
                    raise
                note = f"line {li + 1}: skipped a malformed tuple written again on line {again + 1} ({exc})"
                log.warning("%s", note)
                if warnings is not None:
                    warnings.append(note)
                li = again
            continue
        if _attach_note(items, s, li, markdown):
            li += 1
            continue
        _check_broken(line, li, col0, markdown)
        if markdown:
            if labels.label(line, li):
                items.append(ProseItem(Pos(li + 1, col0 + 1), _indent(line), s))
                li += 1
                continue
            hdr = markdown_header(line, li, col0)
            if hdr is not None:
                labels.saw_header(hdr)
                items.append(hdr)
                li += 1
                continue
        items.append(ProseItem(Pos(li + 1, col0 + 1), _indent(line), s))
        li += 1
    return items
