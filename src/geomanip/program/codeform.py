"""Recovering a constraint program from an answer written as the paper's cost code.

Given the paper's prompt, a model sometimes answers with the cost-code form (appendix,
"Prompts of Schemes for Cost Function Generation") instead of, or after, the tuples::

    Here is the code:
    ### <stage constraints splitter> ###
    ### stage 1 sub-goal constraints
    def stage_1_subgoal_constraint1():
        \"\"\"constraints: <"grasp", "the body of the ball">\"\"\"
        return grasp("the body of the ball")

    ### <stage constraints splitter> ###
    def stage_2_subgoal_constraint1():
        \"\"\"constraints: <"sub-goal constraints", "the center of the body of the ball",
        "the center of the rim of the hoop", "… directly above … by 10 cm">\"\"\"
        ...
        return cost

    def stage_2_flow_constraints():
        \"\"\"constraints: <"flow constraints", "the ball is above the hoop">\"\"\"
        return 3 if query_vlm("Is the ball above the hoop?") == "yes" else 2

    object_to_segment = ["the body of the ball", "the rim of the hoop"]

The code is **never executed**: it is read with :mod:`ast` and, where it does not parse, by
a line-based scan. What is accepted, exactly:

* **Where code is.** Fenced blocks (```` ``` ````/``~~~``) that contain a ``def``, and
  unfenced code: every ``def`` line outside fences with its body (the lines indented deeper,
  and lines inside an open triple-quoted string), the comment and blank lines right above it,
  and the comment, blank and assignment lines between the first and the last such function
  (plus a trailing ``name = [...]`` assignment such as ``object_to_segment``). Prose before,
  between and after is skipped. :func:`code_lines` returns these lines.
* **Which functions.** Every function whose name is a stage function —
  ``stage_<N>_<kind>…`` with ``<kind>`` one of ``subgoal``, ``sub_goal``, ``path``, ``flow``
  (``stage_2_subgoal_constraint1``, ``stage_3_flow_constraints``, ``stage1_path_constraint2``;
  ``<N>`` may be a placeholder such as ``?`` or ``i``) — and every other function whose
  docstring holds a tuple. Nested and helper functions without a tuple are ignored.
* **Which stage.** The number in the name; for a placeholder or no number, the nearest
  ``# stage N …`` comment above the function, else the count of
  ``### <stage constraints splitter> ###`` lines before it (plus one when no splitter
  precedes the first function). Stages must be numbered 1..K without gaps.
* **Which tuples.** The tuples in the function's docstring, read by the tuple lexer at their
  place in the answer (so errors carry the answer's line and column; Python escapes ``\\"``
  and ``\\\\`` are undone, in notes too). Without a docstring tuple: tuples in comment lines
  right above the ``def`` or inside the body (the paper writes
  ``## <"flow constraints", "…">`` above flow functions); then ``grasp("the handle of the
  mug")`` anywhere in the body is ``<"grasp", "the handle of the mug">`` and a call
  ``release()`` is ``<"release">``. A flow function with none of these is read from its
  returns (:func:`flow_from_returns`: a lone ``return 3`` is ``go to stage 3``; a simple
  branch on a call with a declarative string is that condition and its note), else the stage
  has no flow and a warning is recorded (a test written in code cannot be put in words). A
  sub-goal or path function with none of these is an error (its constraint cannot be
  recovered).
* **Which kind.** The tuple's type, except that a sub-goal or path tuple takes the kind of
  its function's name (``stage_2_path_constraint1`` holds a path constraint even when its
  docstring says "sub-goal constraints"), as code mode runs it by that name.
* **Flow notes.** A flow tuple without a note gets one from the function's returns when they
  are simple: ``return 3 if COND else 2`` or ``if COND: return 3`` followed by ``return 2``
  (also inside ``while True:``), with ``COND`` a call, a name or a comparison with the
  strings "yes"/"true" (``not``, ``!=`` and "no"/"false" flip it), gives
  ``go to stage 3 if satisfied; go to stage 2 if not satisfied``; a lone ``return 3`` gives
  ``go to stage 3``. Anything else (counters, ``i + 1``) gives no note.
* **Order and names.** Tuples keep the order of the functions in the answer; stages have no
  names in code (``name == ""``).

:func:`print_code_program` writes a program in this form; ``read_code_program`` of it gives
the program back with empty stage names.
"""

from __future__ import annotations

import ast
import logging
import re
from collections.abc import Iterator
from dataclasses import dataclass, replace

from geomanip.errors import ProgramError
from geomanip.program.build import build_numbered
from geomanip.program.ir import StageKind, TaskProgram
from geomanip.program.lexer import (
    RANK_MARKED,
    HeaderItem,
    Pos,
    StrTok,
    TupleItem,
    escape,
    lex,
    unescape,
)
from geomanip.program.normalize import normalize_note
from geomanip.program.vocab import TupleType

log = logging.getLogger(__name__)

FENCE = re.compile(r"^\s*(?P<mark>`{3,}|~{3,})\s*(?P<lang>[\w+.-]*)")
SPLITTER = re.compile(r"^\s*#+\s*<\s*stage\s+constraints?\s+splitter\s*>", re.IGNORECASE)
_DEF = re.compile(r"^(?P<indent>[ \t]*)(?:async\s+)?def\s+(?P<name>[\w?`]+)\s*\(")
_STAGE_FN = re.compile(
    r"^stage_?(?P<num>\d+|[a-z?`]{1,3})_+(?P<kind>sub_?goals?|path|flow)", re.IGNORECASE
)
_STAGE_COMMENT = re.compile(r"^\s*#+\s*stage\s*(\d+)\b", re.IGNORECASE)
_ASSIGN = re.compile(r"^\s*[A-Za-z_]\w*\s*(?::[^=]*)?=[^=]")
_GRASP_CALL = re.compile(r"\bgrasp\(\s*(?P<q>[\"'])(?P<arg>.*?)(?P=q)\s*\)")
_RELEASE_CALL = re.compile(r"\brelease\(\s*\)")
_TRIPLE = re.compile(r"[rRuUbBfF]{0,2}(\"\"\"|''')")
_YES = {"yes", "true", "y", "satisfied"}
_NO = {"no", "false", "n", "not satisfied"}

SUBGOAL_DOC = '"""constraints: <"sub-goal constraints", "ref 1", "ref 2", "the constraint">"""'


@dataclass(frozen=True)
class Fence:
    """A fenced block: 0-based line indices of its opening and closing fence lines (``close``
    is the number of lines when the block is never closed) and its language tag."""

    open: int
    close: int
    lang: str

    @property
    def body(self) -> range:
        """The 0-based indices of the lines inside the fences."""
        return range(self.open + 1, self.close)


def split_lines(text: str) -> list[str]:
    """Lines as the lexer counts them (``\\n``, ``\\r\\n`` or ``\\r``)."""
    return text.replace("\r\n", "\n").replace("\r", "\n").split("\n")


def fences(lines: list[str]) -> list[Fence]:
    """Every fenced block; a fence closes with the same character, at least as long."""
    out: list[Fence] = []
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if m is None:
            i += 1
            continue
        mark = m.group("mark")
        j = i + 1
        while j < len(lines):
            c = FENCE.match(lines[j])
            if c and c.group("mark")[0] == mark[0] and len(c.group("mark")) >= len(mark):
                break
            j += 1
        out.append(Fence(i, j, m.group("lang").lower()))
        i = j + 1
    return out


def _indent_of(line: str) -> int:
    return len(line) - len(line.lstrip(" \t"))


def _body_end(lines: list[str], d: int, stop: int) -> int:
    """One past the last line of the function defined at line ``d`` (trailing blanks cut)."""
    width = _indent_of(lines[d])
    quote: str | None = None
    end = d + 1
    k = d
    while k < stop:
        line = lines[k]
        if k > d and quote is None and line.strip() and _indent_of(line) <= width:
            break
        if FENCE.match(line) and k > d:
            break
        for m in re.finditer(r"\"\"\"|'''", line):
            if quote is None:
                quote = m.group(0)
            elif m.group(0) == quote:
                quote = None
        if line.strip():
            end = k + 1
        k += 1
    return end


@dataclass(frozen=True)
class _Def:
    line: int
    end: int
    name: str


def _defs(lines: list[str], start: int, stop: int) -> list[_Def]:
    """Top-level functions (the least-indented ``def`` lines) in ``lines[start:stop]``."""
    out: list[_Def] = []
    k = start
    while k < stop:
        m = _DEF.match(lines[k])
        if m is None:
            k += 1
            continue
        end = _body_end(lines, k, stop)
        out.append(_Def(k, end, m.group("name")))
        k = max(end, k + 1)
    return out


def _code_spans(lines: list[str]) -> Iterator[tuple[int, int, bool]]:
    """(start, stop, fenced) of every stretch of lines that may hold code."""
    fs = fences(lines)
    prev = 0
    for f in fs:
        yield prev, f.open, False
        yield f.open + 1, f.close, True
        prev = f.close + 1
    yield prev, len(lines), False


def _functions(lines: list[str]) -> list[_Def]:
    return [d for start, stop, _ in _code_spans(lines) for d in _defs(lines, start, stop)]


def code_lines(lines: list[str]) -> set[int]:
    """The 0-based indices of the lines that are code (see the module docstring)."""
    out: set[int] = set()
    for f in fences(lines):
        if any(_DEF.match(lines[k]) for k in f.body):
            out.update(range(f.open, min(f.close + 1, len(lines))))
    for start, stop, fenced in _code_spans(lines):
        if fenced:
            continue
        ds = _defs(lines, start, stop)
        if not ds:
            continue
        first = ds[0].line
        while first - 1 >= start and (
            not lines[first - 1].strip() or lines[first - 1].lstrip().startswith("#")
        ):
            first -= 1
        last = ds[-1].end
        for d in ds:
            out.update(range(d.line, d.end))
        for k in range(first, last):
            s = lines[k].strip()
            if not s or s.startswith("#") or _ASSIGN.match(lines[k]):
                out.add(k)
        k = last
        while k < stop and (not lines[k].strip() or lines[k].lstrip().startswith("#")):
            k += 1
        if k < stop and _ASSIGN.match(lines[k]):
            depth = 0
            while k < stop:
                depth += lines[k].count("[") + lines[k].count("(") + lines[k].count("{")
                depth -= lines[k].count("]") + lines[k].count(")") + lines[k].count("}")
                out.add(k)
                k += 1
                if depth <= 0:
                    break
    return out


def has_code(lines: list[str]) -> bool:
    """Does the answer define any function in code (fenced or not)?"""
    return bool(_functions(lines))


# ---------------------------------------------------------------- reading one function


def _tuples_in(lines: list[str], keep: dict[int, tuple[int, int]]) -> list[TupleItem]:
    """Tuples lexed from ``lines`` with only the given lines kept; ``keep[k] = (a, b)`` keeps
    characters ``a:b`` of line ``k`` (others are blanked to spaces, so columns stay)."""
    copy = [""] * len(lines)
    for k, (a, b) in keep.items():
        line = lines[k]
        copy[k] = " " * a + line[a:b]
    return [it for it in lex("\n".join(copy), markdown=True) if isinstance(it, TupleItem)]


def _char_col(line: str, byte_col: int) -> int:
    return len(line.encode("utf-8")[:byte_col].decode("utf-8", errors="ignore"))


@dataclass(frozen=True)
class _Parsed:
    """What the AST says about a function: its docstring's span and its body."""

    doc: dict[int, tuple[int, int]]
    fn: ast.FunctionDef | ast.AsyncFunctionDef
    line_of: list[int]
    shift: list[int]


def _parse(lines: list[str], d: _Def) -> _Parsed | None:
    width = _indent_of(lines[d.line])
    lead = lines[d.line][:width]
    src: list[str] = []
    shift: list[int] = []
    for k in range(d.line, d.end):
        line = lines[k]
        cut = width if line.startswith(lead) else 0
        src.append(line[cut:])
        shift.append(cut)
    try:
        tree = ast.parse("\n".join(src))
    except (SyntaxError, ValueError):
        return None
    if not tree.body or not isinstance(tree.body[0], ast.FunctionDef | ast.AsyncFunctionDef):
        return None
    fn = tree.body[0]
    line_of = list(range(d.line, d.end))
    doc: dict[int, tuple[int, int]] = {}
    first = fn.body[0] if fn.body else None
    if (
        isinstance(first, ast.Expr)
        and isinstance(first.value, ast.Constant)
        and isinstance(first.value.value, str)
        and first.end_lineno is not None
        and first.end_col_offset is not None
    ):
        a, b = first.lineno - 1, first.end_lineno - 1
        for r in range(a, b + 1):
            text = src[r]
            lo = _char_col(text, first.col_offset) if r == a else 0
            hi = _char_col(text, first.end_col_offset) if r == b else len(text)
            if r == a:
                m = _TRIPLE.match(text, lo)
                lo = m.end() if m else lo + 1
            if r == b:
                hi -= 3 if text[:hi].endswith(('"""', "'''")) else 1
            doc[line_of[r]] = (lo + shift[r], max(lo, hi) + shift[r])
    return _Parsed(doc, fn, line_of, shift)


def _scan_doc(lines: list[str], d: _Def) -> dict[int, tuple[int, int]]:
    """Line-based fallback: the first triple-quoted string after the ``def`` line."""
    doc: dict[int, tuple[int, int]] = {}
    quote: str | None = None
    for k in range(d.line + 1, d.end):
        line = lines[k]
        lo = 0
        if quote is None:
            m = re.search(r"\"\"\"|'''", line)
            if m is None:
                if line.strip() and not line.lstrip().startswith("#"):
                    return doc
                continue
            quote, lo = m.group(0), m.end()
        close = line.find(quote, lo)
        if close >= 0:
            doc[k] = (lo, close)
            return doc
        doc[k] = (lo, len(line))
    return doc


def _comment_lines(lines: list[str], d: _Def) -> dict[int, tuple[int, int]]:
    keep: dict[int, tuple[int, int]] = {}
    k = d.line - 1
    while k >= 0 and lines[k].lstrip().startswith("#") and not SPLITTER.match(lines[k]):
        keep[k] = (0, len(lines[k]))
        k -= 1
    for k in range(d.line + 1, d.end):
        if lines[k].lstrip().startswith("#"):
            keep[k] = (0, len(lines[k]))
    return keep


def _call_tuples(lines: list[str], d: _Def, parsed: _Parsed | None) -> list[TupleItem]:
    """``grasp("…")`` / ``release()`` calls in the body, as tuples."""
    found: list[TupleItem] = []
    if parsed is not None:
        for node in ast.walk(parsed.fn):
            if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)):
                continue
            r = node.lineno - 1
            line = parsed.line_of[r]
            col = _char_col(lines[line][parsed.shift[r] :], node.col_offset) + parsed.shift[r]
            pos = Pos(line + 1, col + 1)
            if node.func.id == "grasp" and len(node.args) == 1:
                arg = node.args[0]
                if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                    found.append(_tuple(TupleType.GRASP, pos, (StrTok(arg.value, pos),)))
            elif node.func.id == "release" and not node.args:
                found.append(_tuple(TupleType.RELEASE, pos, ()))
        found.sort(key=lambda t: (t.pos.line, t.pos.column))
        return found
    for k in range(d.line + 1, d.end):
        for m in _GRASP_CALL.finditer(lines[k]):
            pos = Pos(k + 1, m.start() + 1)
            found.append(_tuple(TupleType.GRASP, pos, (StrTok(unescape(m.group("arg")), pos),)))
        for m in _RELEASE_CALL.finditer(lines[k]):
            found.append(_tuple(TupleType.RELEASE, Pos(k + 1, m.start() + 1), ()))
    return found


def _tuple(ttype: TupleType, pos: Pos, args: tuple[StrTok, ...]) -> TupleItem:
    return TupleItem(pos, 0, ttype, ttype.value, args, None, pos.line)


def _int(node: ast.expr | None) -> int | None:
    if isinstance(node, ast.Constant) and type(node.value) is int:
        return node.value
    return None


def _polarity(test: ast.expr) -> int | None:
    """+1 when ``test`` is true exactly when the condition holds, -1 when false, else None."""
    if isinstance(test, ast.UnaryOp) and isinstance(test.op, ast.Not):
        inner = _polarity(test.operand)
        return None if inner is None else -inner
    if isinstance(test, ast.Call | ast.Name | ast.Attribute):
        return 1
    if isinstance(test, ast.Compare) and len(test.ops) == 1:
        right = test.comparators[0]
        if not (isinstance(right, ast.Constant) and isinstance(right.value, str)):
            return None
        word = right.value.strip().lower()
        sign = 1 if word in _YES else -1 if word in _NO else 0
        if sign == 0:
            return None
        if isinstance(test.ops[0], ast.Eq | ast.In):
            return sign
        if isinstance(test.ops[0], ast.NotEq | ast.NotIn):
            return -sign
    return None


def _branch(body: list[ast.stmt]) -> tuple[int, int | None] | None:
    """(if satisfied, if not) targets of the first simple return pattern in ``body``."""
    for i, st in enumerate(body):
        if isinstance(st, ast.While) and isinstance(st.test, ast.Constant) and st.test.value:
            return _branch(st.body)
        if isinstance(st, ast.Return):
            if isinstance(st.value, ast.IfExp):
                a, b, pol = _int(st.value.body), _int(st.value.orelse), _polarity(st.value.test)
                if a is None or b is None or pol is None:
                    return None
                return (a, b) if pol > 0 else (b, a)
            a = _int(st.value)
            return None if a is None else (a, None)
        if isinstance(st, ast.If):
            pol = _polarity(st.test)
            yes = st.body[-1] if st.body else None
            a = _int(yes.value) if isinstance(yes, ast.Return) else None
            rest = st.orelse or body[i + 1 : i + 2]
            no = rest[-1] if st.orelse else rest[0] if rest else None
            b = _int(no.value) if isinstance(no, ast.Return) else None
            if a is None or b is None or pol is None:
                return None
            return (a, b) if pol > 0 else (b, a)
    return None


def flow_note_of(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> str | None:
    """The note a flow function's returns spell (see the module docstring), or ``None``."""
    got = _branch(fn.body)
    if got is None:
        return None
    yes, no = got
    if no is None:
        return f"go to stage {yes}"
    return f"go to stage {yes} if satisfied; go to stage {no} if not satisfied"


@dataclass(frozen=True)
class _Function:
    d: _Def
    stage: int
    tuples: tuple[TupleItem, ...]


def _kind_of(name: str) -> str | None:
    m = _STAGE_FN.match(name)
    if m is None:
        return None
    k = m.group("kind").lower()
    return "path" if k == "path" else "flow" if k == "flow" else "subgoal"


def _stage_number(lines: list[str], d: _Def, first_def: int) -> int | None:
    m = _STAGE_FN.match(d.name)
    if m and m.group("num").isdigit():
        return int(m.group("num"))
    for k in range(d.line - 1, -1, -1):
        c = _STAGE_COMMENT.match(lines[k])
        if c:
            return int(c.group(1))
        if SPLITTER.match(lines[k]):
            break
    splitters = [k for k in range(len(lines)) if SPLITTER.match(lines[k])]
    if not splitters:
        return None
    before = sum(1 for k in splitters if k < d.line)
    return before + (0 if splitters[0] < first_def else 1)


def _declarative(node: ast.expr) -> str | None:
    """The condition a branch test spells in words: the string argument of a call
    (``is_satisfied("the ball is above the hoop")``) when it is a statement, not a question;
    else ``None``."""
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
        return _declarative(node.operand)
    if isinstance(node, ast.Compare) and len(node.ops) == 1:
        return _declarative(node.left)
    if not (isinstance(node, ast.Call) and node.args):
        return None
    arg = node.args[0]
    if not (isinstance(arg, ast.Constant) and isinstance(arg.value, str)):
        return None
    text = arg.value.strip().rstrip(".")
    first = text.split(" ", 1)[0].lower() if text else ""
    if not text or "?" in text or first in _QUESTION_WORDS:
        return None
    return text


_QUESTION_WORDS = {"is", "are", "does", "do", "has", "have", "did", "was", "were", "can",
                   "check", "whether", "if"}


def _branch_test(body: list[ast.stmt]) -> ast.expr | None:
    """The test of the first simple return pattern in ``body`` (see :func:`_branch`)."""
    for st in body:
        if isinstance(st, ast.While) and isinstance(st.test, ast.Constant) and st.test.value:
            return _branch_test(st.body)
        if isinstance(st, ast.Return):
            return st.value.test if isinstance(st.value, ast.IfExp) else None
        if isinstance(st, ast.If):
            return st.test
    return None


def flow_from_returns(fn: ast.FunctionDef | ast.AsyncFunctionDef, pos: Pos) -> TupleItem | None:
    """The flow tuple a flow function without a tuple spells by its returns alone, or
    ``None`` when they are not simple enough to say it in words:

    * a lone ``return 3`` → ``<"flow constraints", "go to stage 3">`` (a condition text that
      is itself a go-to);
    * a simple branch (:func:`flow_note_of`) whose test is a call with a declarative string,
      ``if is_satisfied("the ball is above the hoop"): return 3`` ``return 2`` → that
      condition with the note ``go to stage 3 if satisfied; go to stage 2 if not satisfied``.

    A test in code (``np.mean(h)[2] < 0.1``) or a question to a model cannot be put in words
    here, so such a function gives no flow (the caller records a warning)."""
    got = _branch(fn.body)
    if got is None:
        return None
    yes, no = got
    if no is None:
        return _tuple(TupleType.FLOW, pos, (StrTok(f"go to stage {yes}", pos),))
    test = _branch_test(fn.body)
    condition = None if test is None else _declarative(test)
    if condition is None:
        return None
    item = _tuple(TupleType.FLOW, pos, (StrTok(condition, pos),))
    return replace(item, note=flow_note_of(fn))


def _read_function(
    lines: list[str], d: _Def, stage: int, warnings: list[str] | None = None
) -> tuple[TupleItem, ...]:
    parsed = _parse(lines, d)
    doc = parsed.doc if parsed is not None else _scan_doc(lines, d)
    tuples = [replace(t, note=normalize_note(unescape(t.note)) if t.note else None)
              for t in _tuples_in(lines, doc)]  # fmt: skip
    if not tuples:
        tuples = _tuples_in(lines, _comment_lines(lines, d))
    if not tuples:
        tuples = _call_tuples(lines, d, parsed)
    kind = _kind_of(d.name)
    if not tuples and kind == "flow":
        pos = Pos(d.line + 1, _indent_of(lines[d.line]) + 1)
        made = None if parsed is None else flow_from_returns(parsed.fn, pos)
        if made is not None:
            return (made,)
        note = (f"line {d.line + 1}: the flow function {d.name!r} holds no constraint tuple and "
                "its returns do not say a condition in words; stage "
                f"{stage} has no flow (it goes on to the next stage)")
        log.warning("%s", note)
        if warnings is not None:
            warnings.append(note)
        return ()
    out: list[TupleItem] = []
    for t in tuples:
        if kind in ("subgoal", "path") and t.type in (TupleType.SUBGOAL, TupleType.PATH):
            t = replace(t, type=TupleType.PATH if kind == "path" else TupleType.SUBGOAL)
        if t.type is TupleType.FLOW and t.note is None and parsed is not None:
            t = replace(t, note=flow_note_of(parsed.fn))
        out.append(replace(t, stage_ref=None))
    if not out and kind is not None:
        what = {"subgoal": "sub-goal", "path": "path", "flow": "flow"}[kind]
        raise ProgramError(
            f"the {what} function {d.name!r} holds no constraint tuple, so its constraint "
            "cannot be recovered from the code",
            d.line + 1,
            _indent_of(lines[d.line]) + 1,
            f"a docstring like {SUBGOAL_DOC}"
            if kind != "flow"
            else '"""constraints: <"flow constraints", "the condition">"""',
        )
    return tuple(out)


def read_code_program(
    answer: str, task: str | None = None, warnings: list[str] | None = None
) -> TaskProgram:
    """The program an answer in the cost-code form spells (see the module docstring).

    What was left out (a flow function whose condition cannot be recovered) is appended to
    ``warnings`` and logged.

    Raises:
        ProgramError: no stage function, a function whose stage cannot be told, a stage
            function without a recoverable tuple, stages with gaps, or the per-stage rules
            (two grasps, two flows, …), with the answer's line and column.
    """
    lines = split_lines(answer)
    defs = _functions(lines)
    if not defs:
        raise ProgramError("the answer has no code functions", 1, 1, "def stage_1_subgoal_…")
    first_def = defs[0].line
    found: list[_Function] = []
    for d in defs:
        if _kind_of(d.name) is None:
            parsed = _parse(lines, d)
            doc = parsed.doc if parsed is not None else _scan_doc(lines, d)
            if not _tuples_in(lines, doc):
                continue
        stage = _stage_number(lines, d, first_def)
        if stage is None:
            raise ProgramError(
                f"cannot tell which stage the function {d.name!r} belongs to",
                d.line + 1,
                _indent_of(lines[d.line]) + 1,
                "a name like stage_2_subgoal_constraint1, or a line "
                "'### <stage constraints splitter> ###' before each stage",
            )
        found.append(_Function(d, stage, _read_function(lines, d, stage, warnings)))
    if not found:
        raise ProgramError(
            "the code has no stage functions",
            defs[0].line + 1,
            1,
            "functions named like stage_1_subgoal_constraint1 with the tuple in the docstring",
        )
    numbers = sorted({f.stage for f in found})
    if numbers != list(range(1, len(numbers) + 1)):
        missing = sorted(set(range(1, max(numbers) + 1)) - set(numbers))
        bad = next(f for f in found if f.stage not in range(1, len(numbers) + 1))
        said = ", ".join(map(str, numbers))
        raise ProgramError(
            f"the code defines stages {said}"
            + (f"; stage {missing[0]} has no function" if missing else ""),
            bad.d.line + 1,
            _indent_of(lines[bad.d.line]) + 1,
            "stage functions for every stage from 1 up, without gaps",
        )
    groups: list[tuple[HeaderItem, list[TupleItem]]] = []
    for n in numbers:
        fs = [f for f in found if f.stage == n]
        first = fs[0].d
        pos = Pos(first.line + 1, _indent_of(lines[first.line]) + 1)
        header = HeaderItem(pos, 0, "", RANK_MARKED, True, number=n)
        groups.append((header, [t for f in fs for t in f.tuples]))
    return build_numbered(groups, task or "")


# ---------------------------------------------------------------- printing


def _q(text: str) -> str:
    return f'"{escape(text)}"'


def _doc(parts: list[str], note: str | None) -> str:
    tail = f" ({escape(note)})" if note else ""
    return f'    """constraints: <{", ".join(parts)}>{tail}"""'


def print_code_program(
    program: TaskProgram, *, fenced: bool = True, grasp_docstrings: bool = True
) -> str:
    """``program`` as a model would write it in the cost-code form: a sentence of prose, then
    per stage a splitter line, a ``### stage N …`` comment and one function per tuple
    (``stage_N_subgoal_constraintK`` for grasp, release and sub-goal tuples,
    ``stage_N_path_constraintK``, ``stage_N_flow_constraints``), and ``object_to_segment``.

    Args:
        fenced: put the code in a ```` ```python ```` block (else unfenced after the prose).
        grasp_docstrings: give grasp and release functions their tuple in a docstring (else
            only the ``grasp("…")`` / ``release()`` call says what they do).
    """
    out: list[str] = ["Here is the code for each stage:", ""]
    if fenced:
        out.append("```python")
    objects: list[str] = []
    for n, st in enumerate(program.stages, start=1):
        out += ["### <stage constraints splitter> ###", f"### stage {n} sub-goal constraints"]
        k = 0
        if st.kind is StageKind.GRASP:
            k += 1
            target = "" if st.grasp_target is None else st.grasp_target.key
            out.append(f"def stage_{n}_subgoal_constraint{k}():")
            if grasp_docstrings:
                out.append(_doc(['"grasp"', _q(target)], None))
            out += [f"    return grasp({_q(target)})", ""]
        elif st.kind is StageKind.RELEASE:
            k += 1
            out.append(f"def stage_{n}_subgoal_constraint{k}():")
            if grasp_docstrings:
                out.append(_doc(['"release"'], None))
            out += ["    release()", "    return", ""]
        for word, fn, cs in (
            ("sub-goal constraints", "subgoal", st.subgoals),
            ("path constraints", "path", st.paths),
        ):
            j = k if fn == "subgoal" else 0
            for c in cs:
                j += 1
                out.append(f"def stage_{n}_{fn}_constraint{j}():")
                out.append(_doc([_q(word), *(_q(r.text) for r in c.refs), _q(c.description)],
                                c.note))  # fmt: skip
                for r in c.refs:
                    out.append(f"    pc = get_point_cloud({_q(r.part_ref.key)}, -1)")
                    objects.append(r.text)
                out += ["    cost = 0.0", "    return cost", ""]
        if st.flow is not None:
            out.append(f"def stage_{n}_flow_constraints():")
            out.append(_doc(['"flow constraints"', _q(st.flow.condition)], st.flow.note))
            out += ["    return stage + 1", ""]
    uniq = list(dict.fromkeys(objects))
    out.append(f"object_to_segment = [{', '.join(_q(o) for o in uniq)}]")
    if fenced:
        out.append("```")
    out += ["", "Each function returns a cost that is zero when its constraint holds."]
    return "\n".join(out) + "\n"
