"""The offline failure analyser on run records.

The records under ``data/`` are real ``geomanip run metaworld:basketball --seed 0`` results
(perception reports and calibration fits left out): ``basketball_success`` (the library
program), ``basketball_unreachable`` (stage 3 "directly above … by 120 cm"),
``basketball_wrong_part`` (stage 1 grasps "the pole of the hoop"), ``basketball_out_of_steps``
(``--max-steps 60``). Three are derived from real ones, with the executor's own messages:
``basketball_slipped`` (the success run, stage 3 ending "re-grasp failed …" after a slip
replan), ``basketball_never_grasped`` (stage 1 "grasp failed after 2 attempts: the fingers
closed on nothing") and ``basketball_constraint_not_met`` (a real run with a second,
conflicting stage-3 sub-goal "directly to the left of … by 30 cm", whose solve was not
satisfied; marked failed).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from geomanip.agent.failure import FAILURES, diagnose, scale_lengths
from geomanip.agent.validate import validate_program
from geomanip.constraints.relations import parse_relation
from geomanip.program.text import parse_program

DATA = Path(__file__).parent / "data"


def _record(name: str) -> dict[str, Any]:
    return json.loads((DATA / f"{name}.json").read_text())


def _check_proposal(record: dict[str, Any], d: Any) -> None:
    assert d.proposal is not None, d.explanation
    v = validate_program(d.proposal)
    assert v.ok and not v.issues, v.issues
    assert not d.diff.empty and d.diff.changed_stages
    assert parse_program(record["program"]["text"]) != v.program


def test_success_names_success_and_proposes_nothing() -> None:
    r = _record("basketball_success")
    d = diagnose(r, r["program"]["text"])
    assert (d.failure, d.stage, d.proposal) == ("success", 0, None)
    assert d.diff.empty


def test_unreachable_goal_is_brought_closer_by_the_clip() -> None:
    r = _record("basketball_unreachable")
    d = diagnose(r, r["program"]["text"])
    assert (d.failure, d.stage) == ("unreachable", 3)
    assert any("clipped" in e for e in d.evidence)
    _check_proposal(r, d)
    (ch,) = d.diff.changes
    assert (ch.stage, ch.change, ch.what) == (3, "changed", "sub-goal")
    assert ch.old.endswith("by 120 cm")
    # 120 cm − 96.7 cm clipped − 2 cm margin
    assert ch.new.endswith("by 21.3 cm")


def test_a_grasp_of_the_wrong_part_grasps_what_the_stage_names() -> None:
    r = _record("basketball_wrong_part")
    d = diagnose(r, r["program"]["text"])
    assert (d.failure, d.stage) == ("never grasped", 1)
    assert "closed on nothing" in d.evidence[0]
    _check_proposal(r, d)
    (ch,) = d.diff.changes
    assert (ch.what, ch.old, ch.new) == ("grasp", '<"grasp", "the pole of the hoop">',
                                         '<"grasp", "the body of the basketball">')


@pytest.mark.parametrize("name", ["basketball_never_grasped", "basketball_slipped"])
def test_a_lost_grasp_adds_a_grasp_near_the_centre(name: str) -> None:
    r = _record(name)
    d = diagnose(r, r["program"]["text"])
    assert d.failure == ("slipped" if "slipped" in name else "never grasped")
    assert d.stage in (1, 3)
    _check_proposal(r, d)
    (ch,) = d.diff.changes
    assert (ch.stage, ch.change, ch.what) == (1, "added", "sub-goal")
    assert ch.new == ("the center of the gripper of the robot is within 2 cm of the center of "
                      "the body of the basketball")
    assert d.proposal is not None
    added = parse_program(d.proposal).stages[0].subgoals[-1]
    assert type(parse_relation(added)).__name__ == "Distance"
    # analysing the revised program's next slip tightens the constraint instead of adding one
    again = diagnose(r, d.proposal)
    (ch2,) = again.diff.changes
    assert ch2.change == "changed" and ch2.new.endswith("within 1 cm of the center of the body "
                                                        "of the basketball")


def test_a_constraint_not_met_is_relaxed() -> None:
    r = _record("basketball_constraint_not_met")
    d = diagnose(r, r["program"]["text"])
    assert (d.failure, d.stage) == ("constraint not met", 3)
    worst = "the center of the body of the basketball is directly to the left of the center " \
            "of the rim of the hoop by 30 cm"
    assert any(worst in e and "tolerance" in e for e in d.evidence)
    _check_proposal(r, d)
    (ch,) = d.diff.changes
    assert (ch.stage, ch.change, ch.old) == (3, "changed", worst)
    assert ch.new == worst.replace("30 cm", "15 cm")


def test_out_of_steps_in_a_grasp_proposes_no_program_change() -> None:
    r = _record("basketball_out_of_steps")
    d = diagnose(r, r["program"]["text"])
    assert (d.failure, d.stage, d.proposal) == ("out of steps", 1, None)
    assert "max-steps" in d.explanation


def test_out_of_steps_in_a_stage_with_path_constraints_drops_them() -> None:
    r = _record("basketball_out_of_steps")
    program = r["program"]["text"].replace(
        '<"release">', '<"release">\n  - "wait" stage: (stage 5)\n    - <"sub-goal constraints", '
        '"the center of the gripper of the robot", "the center of the gripper of the robot '
        'moves up by 5 cm">\n    - <"path constraints", "the center of the gripper of the robot",'
        ' "the center of the rim of the hoop", "the center of the gripper of the robot remains '
        'above the center of the rim of the hoop">')
    assert validate_program(program).ok
    r["stages"].append({"stage": 5, "kind": "move", "name": "wait", "attempts": 1, "steps": 400,
                        "ok": False, "message": "the step budget ran out", "tracking": [],
                        "solves": []})
    r["protocol"]["max_steps"], r["steps"] = 500, 500
    d = diagnose(r, program)
    assert (d.failure, d.stage) == ("out of steps", 5)
    _check_proposal(r, d)
    assert [(c.stage, c.change, c.what) for c in d.diff.changes] == [(5, "removed", "path")]


def test_errors_and_garbage_never_raise() -> None:
    r = _record("basketball_success")
    text = r["program"]["text"]
    assert diagnose({}, text).failure == "unknown"
    assert diagnose({"stages": "nonsense", "success": False}, text).failure == "unknown"
    bad = dict(r, success=False, error="PerceptionError: no object called 'moon'")
    d = diagnose(bad, text)
    assert d.failure == "error" and d.proposal is None
    assert diagnose(_record("basketball_unreachable"), "not a program").proposal is None
    assert all(diagnose(x, text).failure in FAILURES for x in (r, bad, {}))


def test_scale_lengths_keeps_units() -> None:
    assert scale_lengths("A is above B by 30 cm", 0.5) == "A is above B by 15 cm"
    assert scale_lengths("A is above B by 0.3 m", 0.5) == "A is above B by 0.15 m"
    assert scale_lengths("A is between 10 and 20 cm of B", 0.5) == "A is between 5 and 10 cm of B"
    assert scale_lengths("A is 2-5 cm from B", 2.0) == "A is 4-10 cm from B"
    assert scale_lengths("A is above B", 0.5) is None
    assert scale_lengths("A is 120 centimeters above B", to_m=0.213) == "A is 21.3 centimeters above B"
    assert scale_lengths("A is 120cm above B", to_m=0.6) == "A is 60cm above B"


@pytest.mark.slow
def test_the_unreachable_proposal_succeeds_in_the_simulator() -> None:
    """The analyser's proposal for the unreachable run, run in MuJoCo, succeeds."""
    from geomanip.execution.episode import EpisodeConfig, run_metaworld_episode

    r = _record("basketball_unreachable")
    d = diagnose(r, r["program"]["text"])
    assert d.proposal is not None
    res = run_metaworld_episode(EpisodeConfig(task="basketball", seed=0, camera="corner"),
                                program=parse_program(d.proposal), program_text=d.proposal,
                                program_source="analyser")
    assert res.success, res.to_json()["message"]
