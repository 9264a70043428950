"""What changed from one constraint program to another, per stage.

:func:`diff_programs` aligns the two programs' stages with a sequence alignment
(:class:`difflib.SequenceMatcher`) over whole-stage equality, so inserting or removing one
stage marks only that stage and the others keep their pairing. Inside a run of unequal
stages a second alignment over (kind, name) pairs a stage with its edited self; what is left
over pairs by position, and the surplus is "stage added" / "stage removed".

For a pair of stages it reports, as :class:`~geomanip.agent.types.ConstraintChange` s:

* ``"name"`` changed; ``"grasp"`` changed (the grasp target, or grasp ↔ release ↔ move);
* per constraint kind (``"sub-goal"``, ``"path"``): constraints present in both, unchanged,
  are matched first (as a multiset); then a removed and an added constraint with the same
  references are one ``"changed"`` constraint (the words changed, e.g. "by 20 cm" → "by
  10 cm"); then a remaining pair whose descriptions are alike (a
  :class:`~difflib.SequenceMatcher` ratio ≥ :data:`ALIKE`) — a reference renamed — is
  ``"changed"`` too; the rest are ``"added"`` / ``"removed"``;
* ``"flow"`` added, removed or changed.

A constraint is shown by its description; when two descriptions read the same (only the
references or the note changed) by its whole tuple line. An added or removed stage is shown
by its header and tuple lines.
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence

from geomanip.agent.types import ConstraintChange, ProgramDiff
from geomanip.program.ir import Constraint, Stage, StageKind, TaskProgram
from geomanip.program.lexer import escape
from geomanip.program.text import stage_tuple_lines

ALIKE = 0.6
"""Two constraint descriptions this alike (difflib ratio) are one constraint, changed."""

_WORD = {"sub-goal": "sub-goal constraints", "path": "path constraints"}


def constraint_line(c: Constraint) -> str:
    """The canonical tuple of a constraint, e.g. ``<"sub-goal constraints", "…", "…">``."""
    strings = [_WORD[c.kind.value], *(r.text for r in c.refs), c.description]
    note = f" ({c.note})" if c.note else ""
    return "<" + ", ".join(f'"{escape(s)}"' for s in strings) + ">" + note


def stage_text(st: Stage, number: int) -> str:
    """A stage as its header line and its tuple lines (two-space indented), no trailing
    newline."""
    header = f'- "{escape(st.name)}" stage: (stage {number})'
    return "\n".join([header, *(f"  - {line}" for line in stage_tuple_lines(st))])


def _action(st: Stage) -> str:
    """The grasp / release tuple of a stage, or "(no grasp or release)" for a move."""
    if st.kind is StageKind.MOVE:
        return "(no grasp or release)"
    return stage_tuple_lines(st)[0]


def _flow_text(st: Stage) -> str:
    if st.flow is None:
        return ""
    return st.flow.condition + (f" ({st.flow.note})" if st.flow.note else "")


def _shown(old: Constraint, new: Constraint) -> tuple[str, str]:
    if old.description != new.description:
        return old.description, new.description
    return constraint_line(old), constraint_line(new)


def _constraint_changes(number: int, what: str, old: Sequence[Constraint],
                        new: Sequence[Constraint]) -> list[ConstraintChange]:
    left = list(old)
    right = list(new)
    for c in list(right):  # unchanged constraints, as a multiset
        if c in left:
            left.remove(c)
            right.remove(c)
    pairs: list[tuple[Constraint, Constraint]] = []
    for c in list(right):  # the same references: the words changed
        same = next((o for o in left if o.refs == c.refs), None)
        if same is not None:
            left.remove(same)
            right.remove(c)
            pairs.append((same, c))
    for c in list(right):  # alike words: a reference renamed
        scored = [(difflib.SequenceMatcher(None, o.description, c.description).ratio(), i)
                  for i, o in enumerate(left)]
        if scored:
            ratio, i = max(scored)
            if ratio >= ALIKE:
                pairs.append((left.pop(i), c))
                right.remove(c)
    out: list[ConstraintChange] = []
    order = {id(c): k for k, c in enumerate(new)}
    for o, n in sorted(pairs, key=lambda p: order[id(p[1])]):
        a, b = _shown(o, n)
        out.append(ConstraintChange(number, "changed", what, a, b))
    out.extend(ConstraintChange(number, "removed", what, o.description, "") for o in left)
    out.extend(ConstraintChange(number, "added", what, "", c.description) for c in right)
    return out


def stage_changes(number: int, old: Stage, new: Stage) -> list[ConstraintChange]:
    """The changes from ``old`` to ``new``, one stage (``number`` in the new program)."""
    if old == new:
        return []
    out: list[ConstraintChange] = []
    if old.name != new.name:
        out.append(ConstraintChange(number, "changed", "name", old.name, new.name))
    if old.kind is not new.kind or old.grasp_target != new.grasp_target:
        out.append(ConstraintChange(number, "changed", "grasp", _action(old), _action(new)))
    out.extend(_constraint_changes(number, "sub-goal", old.subgoals, new.subgoals))
    out.extend(_constraint_changes(number, "path", old.paths, new.paths))
    a, b = _flow_text(old), _flow_text(new)
    if a != b:
        change = "added" if not a else "removed" if not b else "changed"
        out.append(ConstraintChange(number, change, "flow", a, b))
    return out


def _align(old: Sequence[Stage], new: Sequence[Stage]) -> list[tuple[int | None, int | None]]:
    """Pairs (old index, new index) of aligned stages; None on one side for an added or a
    removed stage. In new-program order (removed stages where they were)."""
    pairs: list[tuple[int | None, int | None]] = []
    outer = difflib.SequenceMatcher(None, list(old), list(new), autojunk=False)
    for tag, i1, i2, j1, j2 in outer.get_opcodes():
        if tag == "equal":
            pairs.extend(zip(range(i1, i2), range(j1, j2), strict=True))
            continue
        sig_a = [(s.kind, s.name) for s in old[i1:i2]]
        sig_b = [(s.kind, s.name) for s in new[j1:j2]]
        inner = difflib.SequenceMatcher(None, sig_a, sig_b, autojunk=False)
        for t2, a1, a2, b1, b2 in inner.get_opcodes():
            ia = list(range(i1 + a1, i1 + a2))
            jb = list(range(j1 + b1, j1 + b2))
            k = min(len(ia), len(jb)) if t2 in ("equal", "replace") else 0
            pairs.extend(zip(ia[:k], jb[:k], strict=True))
            pairs.extend((i, None) for i in ia[k:])
            pairs.extend((None, j) for j in jb[k:])
    return pairs


def diff_programs(old: TaskProgram | None, new: TaskProgram) -> ProgramDiff:
    """Every change from ``old`` to ``new`` in stage order (``old`` None: every stage added).

    ``changed_stages``: the new program's stage numbers whose content changed, added stages
    included (a removed stage has no number in the new program)."""
    old_stages = old.stages if old is not None else ()
    changes: list[ConstraintChange] = []
    changed: list[int] = []
    for i, j in _align(old_stages, new.stages):
        if j is None:
            assert i is not None
            changes.append(ConstraintChange(i + 1, "stage removed", "stage",
                                            stage_text(old_stages[i], i + 1), ""))
        elif i is None:
            changes.append(ConstraintChange(j + 1, "stage added", "stage", "",
                                            stage_text(new.stages[j], j + 1)))
            changed.append(j + 1)
        else:
            found = stage_changes(j + 1, old_stages[i], new.stages[j])
            changes.extend(found)
            if found:
                changed.append(j + 1)
    return ProgramDiff(changes=tuple(changes), changed_stages=tuple(sorted(set(changed))))


def format_diff(diff: ProgramDiff) -> str:
    """A readable, unified-diff-like text of ``diff``: one ``@@ stage N @@`` block per stage
    with ``-`` lines for what was and ``+`` lines for what is (empty text when nothing
    changed)."""
    lines: list[str] = []
    current: tuple[int, bool] | None = None
    for ch in diff.changes:
        removed = ch.change == "stage removed"
        key = (ch.stage, removed)
        if key != current:
            current = key
            where = f"stage {ch.stage} (old numbering)" if removed else f"stage {ch.stage}"
            lines.append(f"@@ {where} @@")
        label = "" if ch.what == "stage" else f"{ch.what}: "
        for sign, text in (("-", ch.old), ("+", ch.new)):
            if text:
                lines.extend(f"{sign} {label}{t}" if k == 0 else f"{sign}   {t}"
                             for k, t in enumerate(text.split("\n")))
    return "\n".join(lines) + ("\n" if lines else "")
