"""Diffs of constraint programs: empty on identity, one change for one edit, an inserted
stage marks only itself."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from geomanip.agent.diff import diff_programs, format_diff
from geomanip.program.ir import (
    Constraint,
    ConstraintKind,
    FlowConstraint,
    Stage,
    StageKind,
    TaskProgram,
)
from geomanip.program.refs import parse_ref
from geomanip.program.text import parse_program
from tests.program.strategies import programs, stages

ROOT = Path(__file__).resolve().parents[2]
BASKETBALL = (ROOT / "programs" / "metaworld" / "basketball.txt").read_text()
HEIGHT_20 = "the center of the body of the basketball is directly above the center of the rim " \
            "of the hoop by 20 cm"


def _basketball(text: str = BASKETBALL) -> TaskProgram:
    return parse_program(text.replace("directly above the center of the rim of the hoop by 5 cm",
                                      "directly above the center of the rim of the hoop by 20 cm"))


@settings(max_examples=60, suppress_health_check=[HealthCheck.too_slow])
@given(programs)
def test_diff_of_a_program_with_itself_is_empty(p: TaskProgram) -> None:
    d = diff_programs(p, p)
    assert d.empty and d.changed_stages == ()
    assert format_diff(d) == ""


def test_the_height_is_too_large_changes_one_sub_goal() -> None:
    old = _basketball()
    new = parse_program(BASKETBALL.replace("by 5 cm", "by 10 cm"))
    assert HEIGHT_20 in old.stages[2].subgoals[0].description
    d = diff_programs(old, new)
    assert len(d.changes) == 1
    (ch,) = d.changes
    assert (ch.stage, ch.change, ch.what) == (3, "changed", "sub-goal")
    assert ch.old.endswith("by 20 cm") and ch.new.endswith("by 10 cm")
    assert d.changed_stages == (3,)
    text = format_diff(d)
    assert "@@ stage 3 @@" in text
    assert "- sub-goal: " + HEIGHT_20 in text
    assert "+ sub-goal: " + HEIGHT_20.replace("20 cm", "10 cm") in text


@settings(max_examples=60, suppress_health_check=[HealthCheck.too_slow])
@given(programs, stages(), st.data())
def test_inserting_a_stage_changes_only_that_stage(p: TaskProgram, extra: Stage,
                                                   data: st.DataObject) -> None:
    at = data.draw(st.integers(0, len(p.stages)))
    if at < len(p.stages) and p.stages[at] == extra or at > 0 and p.stages[at - 1] == extra:
        return  # inserting a copy next to itself is ambiguous about which one is new
    new = TaskProgram(p.task, p.stages[:at] + (extra,) + p.stages[at:])
    d = diff_programs(p, new)
    assert d.changed_stages == (at + 1,)
    assert [c.change for c in d.changes] == ["stage added"]
    back = diff_programs(new, p)
    assert [c.change for c in back.changes] == ["stage removed"]
    assert back.changes[0].stage == at + 1 and back.changed_stages == ()


def test_inserting_a_stage_in_the_middle_of_a_library_program() -> None:
    old = parse_program(BASKETBALL)
    wait = Stage("hold still over the hoop", StageKind.MOVE, subgoals=(Constraint(
        ConstraintKind.SUBGOAL, (parse_ref("the center of the gripper of the robot"),),
        "the center of the gripper of the robot is at its initial position"),))
    new = TaskProgram(old.task, old.stages[:3] + (wait,) + old.stages[3:])
    d = diff_programs(old, new)
    assert d.changed_stages == (4,)
    assert [(c.stage, c.change) for c in d.changes] == [(4, "stage added")]
    assert "hold still over the hoop" in d.changes[0].new
    assert "@@ stage 4 @@" in format_diff(d)


def test_a_program_from_nothing_is_every_stage_added() -> None:
    new = parse_program(BASKETBALL)
    d = diff_programs(None, new)
    assert d.changed_stages == (1, 2, 3, 4)
    assert all(c.change == "stage added" for c in d.changes)


def test_each_kind_of_change_is_named() -> None:
    old = parse_program(BASKETBALL)
    s1, s2, s3, s4 = old.stages
    extra_path = Constraint(ConstraintKind.PATH, s2.subgoals[0].refs,
                            "the center of the body of the basketball is above the center of "
                            "the rim of the hoop by 3 cm")
    new = TaskProgram(old.task, (
        dataclasses.replace(s1, grasp_target=parse_ref("the top of the basketball").part_ref),
        dataclasses.replace(s2, name="raise the ball", paths=(extra_path,)),
        dataclasses.replace(s3, subgoals=()),
        dataclasses.replace(s4, flow=FlowConstraint("repeat this stage 2 times")),
    ))
    d = diff_programs(old, new)
    got = {(c.stage, c.change, c.what) for c in d.changes}
    assert got == {(1, "changed", "grasp"), (2, "changed", "name"), (2, "added", "path"),
                   (3, "removed", "sub-goal"), (4, "added", "flow")}
    assert d.changed_stages == (1, 2, 3, 4)
    grasp = next(c for c in d.changes if c.what == "grasp")
    assert "the body of the basketball" in grasp.old and "the top of the basketball" in grasp.new


def test_a_renamed_reference_with_the_same_words_shows_the_tuples() -> None:
    old = parse_program(BASKETBALL)
    c = old.stages[1].subgoals[0]
    moved = dataclasses.replace(c, refs=(c.refs[0], parse_ref("the center of the body of the hoop")))
    new = TaskProgram(old.task, (old.stages[0], dataclasses.replace(old.stages[1], subgoals=(moved,)),
                                 *old.stages[2:]))
    d = diff_programs(old, new)
    assert [(x.stage, x.change, x.what) for x in d.changes] == [(2, "changed", "sub-goal")]
    assert '"the center of the rim of the hoop"' in d.changes[0].old
    assert '"the center of the body of the hoop"' in d.changes[0].new
