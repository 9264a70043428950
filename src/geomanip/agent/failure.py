"""The offline failure analyser: a run record in, the failure named and a change proposed.

:func:`diagnose` reads a run's ``result.json`` document
(:meth:`geomanip.execution.episode.EpisodeResult.to_json`, its ``stages`` the executor's
:class:`~geomanip.execution.record.StageRecord` s) and names what went wrong, reading the
messages the executor writes (:mod:`geomanip.execution.executor`):

==========================  ====================================================================
failure                     read from
==========================  ====================================================================
``"success"``               ``success`` is true
``"error"``                 ``error`` is set, or a stage "cannot run" (a part not perceived, a
                            constraint not readable)
``"slipped"``               "… slipped out of the gripper" in a stage message or a replan reason
``"never grasped"``         a grasp stage failed ("grasp failed …", "the fingers closed on
                            nothing", "… was not perceived", "no grasp pose … is reachable"), or
                            closed on nothing at a part that does not lift (the hook fallback)
                            in a run that then failed
``"unreachable"``           "out of the arm's reach", or "the sub-goal was not reached" with the
                            goal clipped to the reachable box (by more than
                            :data:`CLIP_UNREACHABLE_M`) or stalled
``"out of steps"``          "the step budget ran out", or ``steps`` ≥ the protocol's ``max_steps``
``"constraint not met"``    a stage's solve was not satisfied: a term's cost ≥ its tolerance
``"unknown"``               none of these (the program ran to its end, the task was not done)
==========================  ====================================================================

It then proposes a *concrete* change to the program, as a revised program text (the
canonical form, :func:`geomanip.program.text.print_program`) that validates
(:func:`geomanip.agent.validate.validate_program`), with an explanation and its diff
(:func:`geomanip.agent.diff.diff_programs`); nothing is applied here:

* **never grasped** — when the grasp stage's name names another object of the program than
  the target's ("grasp the basketball" grasping the pole of the hoop), that object is grasped
  (its body when the program uses it); else a grasp of a part other than the object's body
  grasps the body instead; otherwise, and for **slipped**, the grasp stage gets the sub-goal "the center of the gripper
  of the robot is within 2 cm of the center of <the part>" (grasp near the centre; a
  :class:`~geomanip.constraints.relation_types.Distance` relation), tightened to 1 cm when it
  is already there;
* **constraint not met** — the term with the largest cost / tolerance: a path constraint is
  dropped (it conflicts with the goal); a sub-goal with a length has its lengths scaled by
  :data:`RELAX_FACTOR`; a sub-goal without one is dropped when the stage has others;
* **unreachable** — in the failing stage, the sub-goal with the largest length is shortened:
  to ``d − clip − 2 cm`` when the record says how far the goal was clipped to the reachable
  box (``clip`` < ``d``), never to more than ``RELAX_FACTOR · d``; else ``RELAX_FACTOR · d``;
* **out of steps** — the slowest stage (most steps) loses its path constraints; without any,
  its largest length is scaled by :data:`RELAX_FACTOR`; with neither, no program change is
  known (the explanation says to allow more steps).

Lengths are written back in the unit they were written in, with three significant digits.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

from geomanip.agent.diff import diff_programs
from geomanip.agent.types import Diagnosis
from geomanip.agent.validate import validate_program
from geomanip.errors import GeomanipError
from geomanip.program.ir import (
    Constraint,
    ConstraintKind,
    GeometricRef,
    PartRef,
    Stage,
    StageKind,
    TaskProgram,
)
from geomanip.program.text import parse_program, print_program

log = logging.getLogger(__name__)

FAILURES: tuple[str, ...] = ("success", "never grasped", "slipped", "constraint not met",
                             "unreachable", "out of steps", "error", "unknown")
"""Every failure :func:`diagnose` can name."""

RELAX_FACTOR = 0.5
"""A length is scaled by this to relax or shorten it."""

CLIP_UNREACHABLE_M = 0.02
"""A goal clipped to the reachable box by more than this (metres) was out of reach."""

NEAR_CENTRE_M = 0.02
"""The grasp-near-centre sub-goal's distance (metres); tightened to half when present."""

GRIPPER_CENTRE = GeometricRef("center", "gripper", "robot")

_LENGTH = re.compile(
    r"(?<![\w.])(?:(\d+(?:\.\d+)?)(\s*(?:and|to|-|–)\s*))?(\d+(?:\.\d+)?)(\s*)"
    r"(cm|mm|m|centimet(?:er|re)s?|millimet(?:er|re)s?|met(?:er|re)s?)(?![a-z])", re.IGNORECASE)
"""A length: an optional bare first number of a range ("between 10 and 20 cm"), a number, a
unit (groups: low, joiner, value, space, unit)."""
_CLIPPED = re.compile(r"clipped \((\d+(?:\.\d+)?) cm\)")
_GRASP_FAILED = ("grasp failed", "the fingers closed on nothing", "was not perceived",
                 "no grasp pose", "did not rise with the hand", "re-grasp failed")


# ------------------------------------------------------------------------------ reading
def _stages(result: Mapping[str, Any]) -> list[Mapping[str, Any]]:
    stages = result.get("stages")
    return [s for s in stages if isinstance(s, Mapping)] if isinstance(stages, list) else []


def _text(value: Any) -> str:
    return value if isinstance(value, str) else ""


def _int(value: Any, default: int = 0) -> int:
    try:
        return int(value)
    except (TypeError, ValueError):
        return default


def _solves(stage: Mapping[str, Any]) -> list[Mapping[str, Any]]:
    solves = stage.get("solves")
    return [s for s in solves if isinstance(s, Mapping)] if isinstance(solves, list) else []


def _notes(stage: Mapping[str, Any]) -> list[str]:
    tracking = stage.get("tracking")
    out: list[str] = []
    if isinstance(tracking, list):
        for t in tracking:
            if isinstance(t, Mapping) and isinstance(t.get("notes"), list):
                out.extend(n for n in t["notes"] if isinstance(n, str))
    return out


def _unmet_terms(stage: Mapping[str, Any]) -> list[tuple[str, float, float]]:
    """(term, cost, tolerance) of the last unsatisfied solve of a stage, worst first."""
    for solve in reversed(_solves(stage)):
        if solve.get("satisfied") is not False:
            continue
        costs, tols = solve.get("costs"), solve.get("tolerances")
        if not isinstance(costs, Mapping) or not isinstance(tols, Mapping):
            continue
        rows = []
        for name, cost in costs.items():
            try:
                c, t = float(cost), float(tols.get(name, 0.0))
            except (TypeError, ValueError):
                continue
            if c >= t:
                rows.append((str(name), c, t))
        rows.sort(key=lambda r: -(r[1] / r[2] if r[2] > 0 else float("inf")))
        if rows:
            return rows
    return []


def _clip_m(stage: Mapping[str, Any]) -> float | None:
    """The largest clip of a goal to the reachable box in a stage's tracking notes (m)."""
    found = [float(m.group(1)) / 100 for n in _notes(stage) for m in _CLIPPED.finditer(n)]
    return max(found) if found else None


@dataclasses.dataclass(frozen=True)
class _Finding:
    failure: str
    stage: int
    evidence: tuple[str, ...]
    clip_m: float | None = None
    term: str | None = None


def _read(result: Mapping[str, Any]) -> _Finding:
    stages = _stages(result)
    steps = _int(result.get("steps"))
    protocol = result.get("protocol")
    max_steps = _int(protocol.get("max_steps")) if isinstance(protocol, Mapping) else 0
    if result.get("success") is True:
        return _Finding("success", 0, (f"success in {steps} steps",))
    if result.get("error"):
        failed = [s for s in stages if s.get("ok") is False]
        return _Finding("error", _int(failed[-1].get("stage")) if failed else 0,
                        (f"error: {result['error']}",))
    failed = [s for s in stages if s.get("ok") is False]
    last = failed[-1] if failed else None
    number = _int(last.get("stage")) if last is not None else 0
    message = _text(last.get("message")) if last is not None else ""
    reasons = [r for r in result.get("replan_reasons") or () if isinstance(r, str)]
    said = f"stage {number}: {message}"

    if "cannot run" in message:
        return _Finding("error", number, (said,))
    slips = [m for m in [*(f"stage {_int(s.get('stage'))}: {_text(s.get('message'))}"
                           for s in stages), *reasons] if "slipped out of the gripper" in m]
    if slips:
        first = re.match(r"stage (\d+)", slips[0])
        where = int(first.group(1)) if first else number
        return _Finding("slipped", where, tuple(dict.fromkeys(slips + ([said] if last else []))))
    if last is not None and last.get("kind") == "grasp" and any(k in message for k in _GRASP_FAILED):
        return _Finding("never grasped", number, (said,))
    if "out of the arm's reach" in message:
        return _Finding("unreachable", number, (said,))
    if last is not None and "the sub-goal was not reached" in message:
        clip = _clip_m(last)
        if clip is not None and clip > CLIP_UNREACHABLE_M:
            return _Finding("unreachable", number,
                            (said, f"the goal was clipped to the reachable box by "
                                   f"{clip * 100:.1f} cm"), clip_m=clip)
        unmet = _unmet_terms(last)
        if unmet:
            return _unmet_finding(number, unmet, said)
        return _Finding("unreachable", number, (said, "the hand stalled before the goal"))
    hooks = [s for s in stages if s.get("kind") == "grasp"
             and "the fingers closed on nothing" in _text(s.get("message"))]
    out_of_steps = "step budget ran out" in message or (max_steps > 0 and steps >= max_steps)
    if hooks and (out_of_steps or last is None):
        h = hooks[0]
        return _Finding("never grasped", _int(h.get("stage")),
                        (f"stage {_int(h.get('stage'))}: {_text(h.get('message'))}",
                         *([said] if last is not None else ())))
    if out_of_steps:
        slowest = max(stages, key=lambda s: _int(s.get("steps")), default=None)
        ev = [f"{steps} steps of the {max_steps} allowed"] if max_steps else [f"{steps} steps"]
        if last is not None:
            ev.insert(0, said)
        at = number
        if slowest is not None:
            at = _int(slowest.get("stage"))
            ev.append(f"the slowest stage is stage {at} ({_int(slowest.get('steps'))} steps)")
        return _Finding("out of steps", at, tuple(ev))
    for s in ([last] if last is not None else []) + list(reversed(stages)):
        unmet = _unmet_terms(s)
        if unmet:
            return _unmet_finding(_int(s.get("stage")), unmet,
                                  f"stage {_int(s.get('stage'))}: {_text(s.get('message'))}")
    ev = [said] if last is not None else []
    ev.append(_text(result.get("message")) or "the program ran to its end; the task was not done")
    return _Finding("unknown", number, tuple(ev))


def _unmet_finding(number: int, unmet: Sequence[tuple[str, float, float]], said: str) -> _Finding:
    term, cost, tol = unmet[0]
    ev = [said] + [f"'{n}': cost {c:.4g} ≥ tolerance {t:.4g}" for n, c, t in unmet]
    return _Finding("constraint not met", number, tuple(ev), term=term)


# ------------------------------------------------------------------------------ changes
def _fmt(value: float) -> str:
    """``value`` with three significant digits, no exponent, no trailing zeros."""
    if value == 0 or not math.isfinite(value):
        return "0"
    digits = max(0, 2 - math.floor(math.log10(abs(value))))
    text = f"{round(value, digits):.{digits}f}"
    return text.rstrip("0").rstrip(".") if "." in text else text


def scale_lengths(description: str, factor: float | None = None,
                  to_m: float | None = None) -> str | None:
    """``description`` with its lengths scaled by ``factor`` (or its largest length set to
    ``to_m`` metres, the others scaled alike), in their own units; None when it has none."""
    found = list(_LENGTH.finditer(description))
    if not found:
        return None
    if to_m is not None:
        largest = max(_metres(m) for m in found)
        factor = to_m / largest if largest > 0 else 1.0
    assert factor is not None

    def one(m: re.Match[str]) -> str:
        low = f"{_fmt(float(m.group(1)) * factor)}{m.group(2)}" if m.group(1) else ""
        return f"{low}{_fmt(float(m.group(3)) * factor)}{m.group(4)}{m.group(5)}"

    return _LENGTH.sub(one, description)


def _metres(m: re.Match[str]) -> float:
    unit = m.group(5).lower()
    scale = 0.01 if unit.startswith("c") else 0.001 if unit.startswith("mi") or unit == "mm" else 1.0
    return float(m.group(3)) * scale


def largest_length_m(description: str) -> float:
    """The largest length written in ``description`` (metres; 0 when none)."""
    return max((_metres(m) for m in _LENGTH.finditer(description)), default=0.0)


def _replace_stage(program: TaskProgram, number: int, stage: Stage) -> TaskProgram:
    stages = list(program.stages)
    stages[number - 1] = stage
    return dataclasses.replace(program, stages=tuple(stages))


def _replace_constraint(stage: Stage, old: Constraint, new: Constraint | None) -> Stage:
    def swap(cs: tuple[Constraint, ...]) -> tuple[Constraint, ...]:
        out = []
        for c in cs:
            if c is old:
                if new is not None:
                    out.append(new)
            else:
                out.append(c)
        return tuple(out)

    return dataclasses.replace(stage, subgoals=swap(stage.subgoals), paths=swap(stage.paths))


def near_centre_constraint(part: PartRef, distance_m: float = NEAR_CENTRE_M) -> Constraint:
    """The sub-goal "the center of the gripper of the robot is within d of the center of
    <part>" (a Distance relation: grasp near the part's centre)."""
    centre = GeometricRef("center", part.part, part.obj)
    return Constraint(ConstraintKind.SUBGOAL, (GRIPPER_CENTRE, centre),
                      f"{GRIPPER_CENTRE.text} is within {_fmt(distance_m * 100)} cm of {centre.text}")


def _grasp_stage_for(program: TaskProgram, at: int) -> int:
    """The grasp stage at or before stage ``at`` that has a target (0 when none)."""
    for k in range(min(at, len(program.stages)), 0, -1):
        st = program.stages[k - 1]
        if st.kind is StageKind.GRASP and st.grasp_target is not None:
            return k
    return next((k for k, st in enumerate(program.stages, 1)
                 if st.kind is StageKind.GRASP and st.grasp_target is not None), 0)


def _object_named_by(program: TaskProgram, st: Stage, target: PartRef) -> PartRef | None:
    """A part of another object of the program that the grasp stage's name names ("grasp the
    basketball" while the target is the pole of the hoop): its body when the program uses
    it, else the first of its parts the program uses; None when the name names no other."""
    if re.search(rf"\b{re.escape(target.obj)}\b", st.name):
        return None
    for obj in dict.fromkeys(p.obj for p in program.parts if not p.is_robot):
        if obj != target.obj and re.search(rf"\b{re.escape(obj)}\b", st.name):
            parts = [p for p in program.parts if p.obj == obj]
            return next((p for p in parts if p.part == "body"), parts[0])
    return None


def _propose_grasp(program: TaskProgram, f: _Finding) -> tuple[TaskProgram, str] | None:
    k = _grasp_stage_for(program, f.stage or len(program.stages))
    if k == 0:
        return None
    st = program.stages[k - 1]
    target = st.grasp_target
    assert target is not None
    named = _object_named_by(program, st, target)
    if f.failure == "never grasped" and named is not None:
        return (_replace_stage(program, k, dataclasses.replace(st, grasp_target=named)),
                f"stage {k}: grasp {named.key} instead of {target.key} (the stage's name says "
                f"'{st.name}', and {target.key} did not come with the hand)")
    if f.failure == "never grasped" and target.part != "body" and not target.is_robot:
        body = PartRef("body", target.obj)
        return (_replace_stage(program, k, dataclasses.replace(st, grasp_target=body)),
                f"stage {k}: grasp {body.key} instead of {target.key} (the part grasped did not "
                f"come with the hand)")
    existing = next((c for c in st.subgoals if c.refs and c.refs[0] == GRIPPER_CENTRE
                     and "within" in c.description and any(
                         r.part_ref == target for r in c.refs[1:])), None)
    if existing is not None:
        now = largest_length_m(existing.description) or NEAR_CENTRE_M
        tighter = near_centre_constraint(target, now * RELAX_FACTOR)
        return (_replace_stage(program, k, _replace_constraint(st, existing, tighter)),
                f"stage {k}: grasp closer to the centre of {target.key} "
                f"(within {_fmt(now * RELAX_FACTOR * 100)} cm instead of {_fmt(now * 100)} cm)")
    added = dataclasses.replace(st, subgoals=(*st.subgoals, near_centre_constraint(target)))
    why = "it slipped out of the gripper" if f.failure == "slipped" else "the grasp did not hold"
    return (_replace_stage(program, k, added),
            f"stage {k}: add a sub-goal: the gripper grasps near the centre of {target.key} "
            f"(within {_fmt(NEAR_CENTRE_M * 100)} cm; {why})")


def _find_term(program: TaskProgram, number: int, term: str | None) -> Constraint | None:
    if term is None or not 1 <= number <= len(program.stages):
        return None
    st = program.stages[number - 1]
    return next((c for c in st.constraints if c.description == term), None)


def _propose_unmet(program: TaskProgram, f: _Finding) -> tuple[TaskProgram, str] | None:
    c = _find_term(program, f.stage, f.term)
    if c is None:
        return None
    st = program.stages[f.stage - 1]
    if c.kind is ConstraintKind.PATH:
        return (_replace_stage(program, f.stage, _replace_constraint(st, c, None)),
                f"stage {f.stage}: drop the path constraint '{c.description}' (it is not met "
                "and conflicts with the stage's goal)")
    relaxed = scale_lengths(c.description, RELAX_FACTOR)
    if relaxed is not None and relaxed != c.description:
        new = dataclasses.replace(c, description=relaxed)
        return (_replace_stage(program, f.stage, _replace_constraint(st, c, new)),
                f"stage {f.stage}: relax the unmet sub-goal: '{c.description}' → '{relaxed}'")
    if len(st.subgoals) > 1:
        return (_replace_stage(program, f.stage, _replace_constraint(st, c, None)),
                f"stage {f.stage}: drop the sub-goal '{c.description}' (it is not met and "
                "conflicts with the stage's other sub-goals)")
    return None


def _propose_shorter(program: TaskProgram, f: _Finding) -> tuple[TaskProgram, str] | None:
    if not 1 <= f.stage <= len(program.stages):
        return None
    st = program.stages[f.stage - 1]
    sized = [c for c in st.subgoals if largest_length_m(c.description) > 0]
    if not sized:
        return None
    c = max(sized, key=lambda x: largest_length_m(x.description))
    d = largest_length_m(c.description)
    target = RELAX_FACTOR * d
    if f.clip_m is not None and f.clip_m < d:
        target = min(target, max(d - f.clip_m - 0.02, 0.01))
    shorter = scale_lengths(c.description, to_m=target)
    if shorter is None or shorter == c.description:
        return None
    new = dataclasses.replace(c, description=shorter)
    why = "the goal is out of the arm's reach" if f.failure == "unreachable" else \
        "the stage took too many steps"
    return (_replace_stage(program, f.stage, _replace_constraint(st, c, new)),
            f"stage {f.stage}: bring the goal closer ({why}): '{c.description}' → '{shorter}'")


def _propose_steps(program: TaskProgram, f: _Finding) -> tuple[TaskProgram, str] | None:
    if not 1 <= f.stage <= len(program.stages):
        return None
    st = program.stages[f.stage - 1]
    if st.paths:
        return (_replace_stage(program, f.stage, dataclasses.replace(st, paths=())),
                f"stage {f.stage}: drop its {len(st.paths)} path constraint(s), so the stage "
                "moves straight to its goal (it took the most steps)")
    return _propose_shorter(program, f)


def _propose(program: TaskProgram, f: _Finding) -> tuple[TaskProgram, str] | None:
    if f.failure in ("never grasped", "slipped"):
        return _propose_grasp(program, f)
    if f.failure == "constraint not met":
        return _propose_unmet(program, f)
    if f.failure == "unreachable":
        return _propose_shorter(program, f)
    if f.failure == "out of steps":
        return _propose_steps(program, f)
    return None


_NO_CHANGE = {
    "success": "the run succeeded; nothing to change",
    "error": "the run stopped on an error; fix what the error names (no constraint change is "
             "known)",
    "unknown": "the program ran but the task was not done; no concrete constraint change is "
               "known — look at the video and revise a stage's goal",
    "out of steps": "the step budget ran out and the slowest stage has no path constraint or "
                    "distance to shorten; allow more steps (--max-steps)",
}


def diagnose(result: Mapping[str, Any], program_text: str) -> Diagnosis:
    """Name the failure of the run ``result`` (a result.json document) of the program
    ``program_text``, and propose a change (see the module docstring). Never raises; changes
    nothing.

    Returns:
        a :class:`~geomanip.agent.types.Diagnosis` whose ``proposal`` is the revised program
        text (canonical form, it validates) or None, with its ``diff`` against
        ``program_text``'s program.
    """
    try:
        f = _read(result)
    except Exception as exc:  # a record of another shape: say so, do not break the page
        log.exception("could not read the run record")
        return Diagnosis("unknown", 0, (f"the run record could not be read: {exc}",), None,
                         "no change proposed")
    try:
        program = parse_program(program_text)
    except GeomanipError as exc:
        return Diagnosis(f.failure, f.stage, f.evidence, None,
                         f"the program text does not parse ({exc}); no change proposed")
    found = _propose(program, f) if f.failure not in ("success", "error", "unknown") else None
    if found is None:
        words = _NO_CHANGE.get(f.failure, f"{f.failure}: no concrete constraint change is known "
                                          "for this program")
        return Diagnosis(f.failure, f.stage, f.evidence, None, words)
    revised, explanation = found
    try:
        text = print_program(revised)
    except GeomanipError as exc:
        return Diagnosis(f.failure, f.stage, f.evidence, None,
                         f"the change ({explanation}) would not make a valid program: {exc}")
    check = validate_program(text)
    if not check.ok:
        why = "; ".join(i.message.split("\n")[0] for i in check.issues[:2])
        return Diagnosis(f.failure, f.stage, f.evidence, None,
                         f"the change ({explanation}) would not validate: {why}")
    return Diagnosis(f.failure, f.stage, f.evidence, text, explanation,
                     diff_programs(program, check.program))
