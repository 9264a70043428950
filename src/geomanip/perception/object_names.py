"""One name per scene object across a whole program.

A model names one object in several ways within one answer: it grasps "the body of the
basketball" and then lifts "the center of the body of the ball", or grasps "the blue cube"
and releases "the block". Perception maps each spelling to the same scene object
(:class:`~geomanip.perception.selection.LabelSelector`), but the rest of the pipeline
compares objects by their names: what moves with the hand is "every part of the grasped
object" (``compile_stage``'s ``grasped.obj``), and the executor carries the held object's
parts by the same test. A synonym of the held object would then stand still in the solver
while it actually moves with the gripper — silent wrong geometry.

:func:`unify_object_names` fixes this once, before the episode: every object name of the
program that the selector maps to the same scene object as an earlier name is rewritten to
that earlier name (the first spelling in program order, so the program keeps the model's own
words), in the references, the grasp targets, the constraint descriptions and the flow
conditions. In free text only whole names right after "the " are rewritten ("the ball" →
"the basketball"; "the blue cube" is left alone when only "cube" is renamed), so a
description still names the references its tuple lists. Names the selector cannot map are
left as they are (they fail, with their own error, only in the stage that perceives them),
and so are names that mean one part of an object ("the backboard" of the hoop), whose
rewriting would lose the part.
A referring expression ("the black bowl next to the plate", :mod:`.referring`) is an object
of its own — two of them may mean the two black bowls — and a bare name of the same object
after exactly one such expression ("the black bowl", later) is rewritten to it, so the
executor carries the bound instance under one name.
The renames are returned for the run record.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace

from geomanip.errors import PerceptionError
from geomanip.perception.selection import LabelSelector
from geomanip.program.ir import (
    ROBOT_OBJECT,
    Constraint,
    FlowConstraint,
    GeometricRef,
    PartRef,
    Stage,
    TaskProgram,
)


@dataclass(frozen=True)
class UnifiedNames:
    """A program with one name per scene object.

    Attributes:
        program: the rewritten program (the input itself when nothing was renamed).
        renames: written name → the name it was rewritten to (empty when none).
    """

    program: TaskProgram
    renames: dict[str, str] = field(default_factory=dict)


def _objects_in_order(program: TaskProgram) -> list[str]:
    names: list[str] = []
    for st in program.stages:
        if st.grasp_target is not None:
            names.append(st.grasp_target.obj)
        for c in st.constraints:
            names.extend(r.obj for r in c.refs)
    return [n for n in dict.fromkeys(names) if n != ROBOT_OBJECT]


def _plan_renames(program: TaskProgram, selector: LabelSelector) -> dict[str, str]:
    first_by_object: dict[object, str] = {}
    referring_of: dict[int, list[str]] = {}
    renames: dict[str, str] = {}
    for name in _objects_in_order(program):
        try:
            match = selector.match_object(name)
        except PerceptionError:
            continue
        if match.part_word is not None:  # "the backboard" means one part of the hoop: keep it
            continue
        key: object = id(match.obj)
        if match.referring is not None:
            # a referring expression ("the left plate") is its own object: two of them may
            # mean two look-alike instances; a bare name after exactly one of them means it
            key = (id(match.obj), match.referring.text)
            if key not in first_by_object:
                referring_of.setdefault(id(match.obj), []).append(name)
        elif key not in first_by_object and len(referring_of.get(id(match.obj), ())) == 1:
            renames[name] = referring_of[id(match.obj)][0]
            continue
        if key in first_by_object:
            renames[name] = first_by_object[key]
        else:
            first_by_object[key] = name
    return renames


def _text_rewriter(renames: dict[str, str]) -> re.Pattern[str] | None:
    if not renames:
        return None
    alts = "|".join(re.escape(n) for n in sorted(renames, key=len, reverse=True))
    return re.compile(rf"(?<=\bthe )({alts})(?![\w-])")


def unify_object_names(program: TaskProgram, selector: LabelSelector) -> UnifiedNames:
    """``program`` with every object spelled as the first name that means its scene object.

    Args:
        program: a normalised program (the parsers return one).
        selector: the scene's selector; its object matching decides which names are one.

    Returns:
        The rewritten program and the renames (written → kept name).
    """
    renames = _plan_renames(program, selector)
    pattern = _text_rewriter(renames)
    if pattern is None:
        return UnifiedNames(program)

    def text(s: str) -> str:
        return pattern.sub(lambda m: renames[m.group(1)], s)

    def ref(r: GeometricRef) -> GeometricRef:
        return replace(r, obj=renames.get(r.obj, r.obj))

    def part(p: PartRef) -> PartRef:
        return replace(p, obj=renames.get(p.obj, p.obj))

    def constraint(c: Constraint) -> Constraint:
        return replace(c, refs=tuple(ref(r) for r in c.refs), description=text(c.description))

    def stage(st: Stage) -> Stage:
        flow = st.flow
        return replace(
            st,
            grasp_target=None if st.grasp_target is None else part(st.grasp_target),
            subgoals=tuple(constraint(c) for c in st.subgoals),
            paths=tuple(constraint(c) for c in st.paths),
            flow=None if flow is None else FlowConstraint(text(flow.condition), flow.note),
        )

    return UnifiedNames(replace(program, stages=tuple(stage(s) for s in program.stages)), renames)
