"""Well-formedness of a :class:`~geomanip.program.ir.TaskProgram` built by hand or from JSON.

A program is *valid* when

* it has at least one stage;
* a ``GRASP`` stage may have a grasp target, other stages have none;
* a ``MOVE`` stage has at least one constraint or a flow constraint (an empty stage has no
  text form);
* constraints listed under ``subgoals`` have kind ``SUBGOAL``, under ``paths`` kind ``PATH``;
* descriptions and flow conditions are non-empty after normalisation;
* every reference and grasp target is canonical (its printed text reads back as itself,
  :func:`~geomanip.program.refs.is_canonical_ref`) after normalisation.

The printers (text and JSON) require a valid program; ``program_from_json`` checks it.
Errors name the JSON path of the offending value (``$.stages[1].subgoals[0].description``)
and the stage in words.
"""

from __future__ import annotations

from geomanip.errors import ProgramError
from geomanip.program.ir import ConstraintKind, StageKind, TaskProgram
from geomanip.program.normalize import (
    normalize_part,
    normalize_ref,
    normalize_text,
)
from geomanip.program.refs import PART_FORM, REF_FORM, is_canonical_part, is_canonical_ref


def _fail(path: str, message: str, expected: str = "") -> ProgramError:
    return ProgramError(f"{path}: {message}", expected=expected)


def validate_program(program: TaskProgram) -> None:
    """Raise :class:`ProgramError` unless ``program`` is valid (see the module docstring)."""
    if not program.stages:
        raise _fail("$.stages", "the program has no stages", "at least one stage")
    for si, st in enumerate(program.stages):
        sp = f"$.stages[{si}]"
        label = f"stage {si + 1}"
        if not isinstance(st.kind, StageKind):
            raise _fail(f"{sp}.kind", f"{label} has kind {st.kind!r}", "grasp, release or move")
        if st.grasp_target is not None:
            if st.kind is not StageKind.GRASP:
                raise _fail(
                    f"{sp}.grasp_target",
                    f"{label} is a {st.kind.value} stage but has a grasp target",
                    "null outside grasp stages",
                )
            norm = normalize_part(st.grasp_target)
            if not all((norm.part, norm.obj)) or not is_canonical_part(norm):
                raise _fail(
                    f"{sp}.grasp_target",
                    f"{label}'s grasp target {st.grasp_target!r} does not read back as itself "
                    f"from its text {norm.key!r}",
                    PART_FORM,
                )
        if st.kind is StageKind.MOVE and not (st.subgoals or st.paths or st.flow):
            raise _fail(sp, f"{label} is a move stage with no constraints", "a constraint")
        for field_name, kind, constraints in (
            ("subgoals", ConstraintKind.SUBGOAL, st.subgoals),
            ("paths", ConstraintKind.PATH, st.paths),
        ):
            for ci, c in enumerate(constraints):
                cp = f"{sp}.{field_name}[{ci}]"
                if c.kind is not kind:
                    raise _fail(
                        f"{cp}.kind", f"a {c.kind.value} constraint listed under {field_name}"
                    )
                if not normalize_text(c.description):
                    raise _fail(
                        f"{cp}.description",
                        f"{label} has a constraint with an empty description",
                        "the constraint in words",
                    )
                for ri, r in enumerate(c.refs):
                    n = normalize_ref(r)
                    if not all((n.geometry, n.part, n.obj)) or not is_canonical_ref(n):
                        raise _fail(
                            f"{cp}.refs[{ri}]",
                            f"{label}: the reference {r!r} does not read back as itself from "
                            f"its text {n.text!r} (a field must not contain the word 'of' "
                            "where it would split differently, or be empty)",
                            REF_FORM,
                        )
        if st.flow is not None and not normalize_text(st.flow.condition):
            raise _fail(f"{sp}.flow.condition", f"{label} has an empty flow condition")
