"""The corpus comparer: two flows are equal when they behave the same (the same stage follows
in every case), and differ when any case leads elsewhere."""

from __future__ import annotations

import pytest

from geomanip.bench.corpus_runner import compare_programs, flows_equal, resolve_part
from geomanip.errors import PerceptionError
from geomanip.execution.flow import parse_flow
from geomanip.program.ir import FlowConstraint, PartRef, Stage, StageKind, TaskProgram


def _flow(condition: str, note: str | None = None, stage: int = 1, count: int = 3):
    return parse_flow(FlowConstraint(condition, note), stage=stage, stage_count=count)


def _program(condition: str | None, note: str | None = None) -> TaskProgram:
    first = Stage("grasp", StageKind.GRASP, grasp_target=PartRef("body", "blue cube"),
                  flow=None if condition is None else FlowConstraint(condition, note))
    return TaskProgram("t", (first, Stage("lift", StageKind.MOVE), Stage("release", StageKind.RELEASE)))


SAME = [
    (("retry stage 1 if the blue cube is not grasped",),
     ("the blue cube is grasped", "go to stage 2 if satisfied; go to stage 1 if not satisfied")),
    (("the blue cube isn't grasped", "go to stage 1 if satisfied; go to stage 2 if not satisfied"),
     ("repeat this stage until the blue cube is grasped",)),
    (("The blue cube is grasped.",),
     ("the blue cube is grasped", "go to stage 2 if satisfied; repeat this stage if not")),
    (("go to stage 2",), ("go to the next stage",)),
    (("the cube is grasped", "go to stage 2 if satisfied; go to stage 2 if not satisfied"),
     ("continue",)),
    (("repeat this stage once",), ("proceed to the next stage",)),
]
DIFFERENT = [
    (("retry stage 1 if the blue cube is not grasped",),
     ("the blue cube is grasped", "go to stage 1 if satisfied; go to stage 2 if not satisfied")),
    (("the blue cube is grasped",), ("the red cube is grasped",)),
    (("the blue cube is grasped",), ("the blue cube is grasped", "go to stage 2 if satisfied")),
    (("repeat this stage until the blue cube is grasped (max 3 times)",),
     ("repeat this stage until the blue cube is grasped",)),
    (("go to stage 3",), ("go to the next stage",)),
    (("repeat this stage 2 times",), ("repeat this stage 3 times",)),
]


@pytest.mark.parametrize(("a", "b"), SAME)
def test_flows_with_the_same_behaviour_are_equal(a, b):
    """Negation with swapped targets, repeat-until vs branch, a go-to of the next stage in any
    words, a branch whose targets coincide: the same flow (and the programs compare equal)."""
    assert flows_equal(_flow(*a), _flow(*b), 1, 3)
    assert compare_programs(_program(*a), _program(*b)) == []


@pytest.mark.parametrize(("a", "b"), DIFFERENT)
def test_flows_that_lead_elsewhere_in_some_case_differ(a, b):
    """A swapped branch, another condition, a bound, another target, another count: the
    comparer reports the stage's flow."""
    assert not flows_equal(_flow(*a), _flow(*b), 1, 3)
    assert any("stage 1 flow" in d for d in compare_programs(_program(*a), _program(*b)))


def test_the_end_in_any_words_is_one_flow_on_the_last_stage():
    """On the last of 3 stages: 'end the task', 'go to stage 4' and no flow all end."""
    for text in ("end the task", "go to stage 4", "go to the next stage"):
        assert flows_equal(_flow(text, stage=3), _flow("finish", stage=3), 3, 3), text
        assert flows_equal(_flow(text, stage=3), parse_flow(None, stage=3, stage_count=3), 3, 3)


def test_a_part_word_that_falls_back_to_the_whole_object_is_unknown():
    """The corpus's part check refuses a part the selector maps to the whole object for want
    of the part word, and accepts a known part."""
    resolve_part("door-open", PartRef("handle", "door"))
    with pytest.raises(PerceptionError, match="falls back to the whole object"):
        resolve_part("faucet-close", PartRef("propeller", "faucet"))
