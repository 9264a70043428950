"""Words that name a stage by number: "Stage 1 to Stage 2", "after stage 3", "Flow (stage 2)".

Model answers often gather flow constraints (and sometimes other tuples) in a section after
the stages, naming the stage each tuple belongs to, e.g.::

    ### Flow constraints
    - Stage 1 to Stage 2: <"flow constraints", "the ball is grasped">
    - Stage 3: <"flow constraints", "the ball is in the hoop"> (go to stage 4 if satisfied)
    **Flow (stage 2):** <"flow constraints", "…">
    After stage 3: <"flow constraints", "…">
    Stage 2 path constraints: <"path constraints", "…", "…">

:func:`read_stage_ref` reads such a label. The label is first cleaned: Markdown emphasis and
code marks (``**``, ``__``, backticks), a leading bullet (``-``, ``*``, ``+``, ``•``, ``1.``,
``1)``), Unicode dashes (``‐ ‑ ‒ – — ― −`` → ``-``) and arrows (``→ ⇒ ⟶ ➔ ->`` ``=>``) are
normalised, and parenthesised remarks that do not mention a stage ("(grasp)") are dropped.
It is a stage reference when

* it mentions at least one ``stage N`` (also ``stage #N``, ``step N``), and
* what remains once the stage mentions are removed is only punctuation and the words
  :data:`FILLER` ("to", "from", "after", "between", "and", "transition", "flow",
  "constraint(s)", "path", "sub-goal", "for", "of", "the", "'s", numbers, …).

The first stage mentioned is the stage the tuple belongs to; a second one — "stage N to
stage M", "stage N → M", "stage N - stage M", "from stage N to stage M", "between stage N and
stage M", "transition stage N → M" — is the transition target ``M``. A label that names
anything else ("Stage 3 – Release the ball", "Before stage 3") is not a reference.

Whether a reference is *bare* (only "Stage N" and punctuation) matters to the lexer: a bare
"Stage 2:" alone on its line is normally a stage header; see :mod:`geomanip.program.lexer`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

DASHES = "‐‑‒–—―−"
"""Unicode dashes read as ``-``."""

FILLER: frozenset[str] = frozenset(
    (
        *("to", "into", "from", "after", "between", "and", "then", "next"),
        *("transition", "transitions", "transit", "flow", "flows", "control", "controls"),
        *("constraint", "constraints", "condition", "conditions", "rule", "rules"),
        *("path", "paths", "sub", "goal", "goals", "subgoal", "subgoals", "sub-goal"),
        *("sub-goals", "for", "of", "in", "at", "on", "the", "end", "exit", "go", "goto"),
        *("check", "checks", "s"),
    )
)
"""Words a stage reference may contain besides its stage mentions."""

_NOISE = re.compile(r"\*\*|__|`|^\s*[*_]|[*_]\s*$")
_BULLET = re.compile(r"^\s*(?:[-+•*]\s+|\d+[.)]\s+)")
_ARROWS = re.compile(r"->|=>|-+>|[→⇒⟶⟹➔➜➝⇨↦]")
_PAREN = re.compile(r"\(([^()]*)\)")
_MENTION = re.compile(r"\b(?:stage|step)\s*#?\s*(\d+)\b", re.IGNORECASE)
_PAIR = re.compile(
    r"\b(?:stage|step)\s*#?\s*(\d+)\s*(?:\bto\b|\binto\b|\band\b|-)?\s*(?:(?:stage|step)\s*#?\s*)?"
    r"(\d+)\b",
    re.IGNORECASE,
)
_WORD = re.compile(r"[a-z]+(?:-[a-z]+)*|\d+")


@dataclass(frozen=True)
class StageMention:
    """What a label says: the stage, the transition target, whether it says nothing else.

    Attributes:
        number: the stage the label names first.
        target: the second stage named, if any ("Stage 1 to Stage 2" → 2).
        bare: the label is only "Stage N" (and punctuation).
        column: 0-based offset in the original label where the first mention starts.
    """

    number: int
    target: int | None
    bare: bool
    column: int


def clean_label(text: str) -> str:
    """``text`` with emphasis, a leading bullet, Unicode dashes and arrows normalised."""
    t = text.translate({ord(c): "-" for c in DASHES})
    t = _NOISE.sub(" ", t)
    t = _BULLET.sub(" ", t)
    t = _ARROWS.sub(" to ", t)
    return t


def _drop_remarks(text: str) -> str:
    def keep(m: re.Match[str]) -> str:
        return f" {m.group(1)} " if _MENTION.search(m.group(1)) else " "

    prev = None
    while prev != text:
        prev, text = text, _PAREN.sub(keep, text)
    return text


def read_stage_ref(text: str) -> StageMention | None:
    """The stage ``text`` names, or ``None`` when it is not a stage reference (see the module
    docstring)."""
    first = _MENTION.search(text)
    if first is None:
        return None
    t = _drop_remarks(clean_label(text)).lower()
    mentions = list(_MENTION.finditer(t))
    if not mentions:
        return None
    number = int(mentions[0].group(1))
    target: int | None = None
    pair = _PAIR.search(t)
    if pair is not None and pair.start() == mentions[0].start():
        target = int(pair.group(2))
        rest = t[: pair.start()] + " " + t[pair.end() :]
    else:
        rest = t[: mentions[0].start()] + " " + t[mentions[0].end() :]
    if target is None and len(mentions) > 1:
        target = int(mentions[1].group(1))
    rest = _MENTION.sub(" ", rest)
    words = _WORD.findall(rest)
    if any(not (w in FILLER or w.isdigit()) for w in words):
        return None
    if re.search(r"[^\s\w:;,.()\-'’#|]", rest.replace("'s", "")):
        return None
    bare = not words and target is None
    return StageMention(number, target, bare, first.start())
