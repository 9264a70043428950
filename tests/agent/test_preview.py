"""The program preview on a real MetaWorld scene: solved stages, the per-stage cache, edits,
agreement with the executor, bad programs."""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from geomanip.agent.preview import Previewer
from geomanip.agent.runner import run_program
from geomanip.agent.scene import Scene, SceneSpec, load_scene
from geomanip.planning.library import load_program
from geomanip.program.ir import PartRef, StageKind
from geomanip.program.text import parse_program

log = logging.getLogger(__name__)

BALL = PartRef("body", "basketball")
RIM = PartRef("rim", "hoop")


@pytest.fixture(scope="module")
def scene() -> Iterator[Scene]:
    s = load_scene(SceneSpec("metaworld", "basketball", seed=0, camera="corner"))
    yield s
    s.close()


@pytest.fixture(scope="module")
def library() -> tuple[str, object]:
    lib = load_program("metaworld", "basketball")
    return lib.text, lib.program


def test_every_stage_is_solved_from_the_observation(scene: Scene, library: tuple[str, object]) -> None:
    _text, program = library
    pv = Previewer(scene)
    p = pv.preview(program)  # type: ignore[arg-type]
    assert p.errors == () and p.resolved == (1, 2, 3, 4)
    assert [s.kind for s in p.stages] == ["grasp", "move", "move", "release"]
    assert all(s.error is None for s in p.stages)
    obs = scene.observation
    # stage 1 starts at the observed gripper pose; each stage starts at the previous goal
    np.testing.assert_allclose(p.stages[0].start.translation, obs.ee_pose.translation)
    for a, b in zip(p.stages, p.stages[1:], strict=False):
        np.testing.assert_allclose(b.start.translation, a.goal.translation)
    # the grasp is at the ball; from then the ball moves with the gripper
    grasp = p.stages[0]
    assert np.linalg.norm(grasp.goal.translation - p.clouds[BALL].mean(axis=0)) < 0.04
    assert p.stages[1].held == BALL and p.stages[2].held == BALL
    assert p.stages[3].held == BALL  # held during the release stage, nothing after
    # masks and labels of every part, in the observation's image
    assert p.labels[BALL] == "basketball" and p.labels[RIM] == "hooplink"
    for part, mask in p.masks.items():
        assert mask.shape == obs.depth_m.shape and mask.dtype == bool and mask.any(), part
    # the move stages' terms are met at their solved poses, with their typed reading
    for st in p.stages[1:3]:
        assert st.satisfied and st.terms
        for row in st.terms:
            assert row.cost < row.tolerance and row.relation.startswith("Positional(")
            assert row.code is None
    # stage 3: the ball's centre (carried with the hand) is 5 cm directly above the rim
    ball_at_goal = p.clouds[BALL].mean(axis=0) + (p.stages[2].goal.translation - grasp.goal.translation)
    offset = ball_at_goal - p.clouds[RIM].mean(axis=0)
    assert abs(offset[2] - 0.05) < 0.01 and np.linalg.norm(offset[:2]) < 0.01
    # a second preview of the same program solves nothing
    again = pv.preview(program)  # type: ignore[arg-type]
    assert again.resolved == () and all(s.reused and s.solve_s == 0.0 for s in again.stages)
    for s0, s1 in zip(p.stages, again.stages, strict=True):
        np.testing.assert_array_equal(s0.goal.translation, s1.goal.translation)


def test_an_edit_re_solves_only_what_depends_on_it(scene: Scene, library: tuple[str, object]) -> None:
    text, program = library
    pv = Previewer(scene)
    before = pv.preview(program)  # type: ignore[arg-type]
    old_goal = before.stages[2].goal
    edited_text = text.replace("directly above the center of the rim of the hoop by 5 cm",
                               "directly above the center of the rim of the hoop by 15 cm")
    assert edited_text != text
    edited = parse_program(edited_text)
    t0 = time.perf_counter()
    after = pv.preview(edited)
    wall = time.perf_counter() - t0
    log.info("one-stage re-solve (MetaWorld basketball stage 3): %.4f s wall, stage solve %.4f s",
             wall, after.stages[2].solve_s)
    # (a) stages 1-2 reused; stage 3 solved again; stage 4 only because its start moved
    assert after.resolved[0] == 3
    assert [s.reused for s in after.stages[:2]] == [True, True]
    for s_old, s_new in zip(before.stages[3:], after.stages[3:], strict=True):
        moved = not np.allclose(s_old.start.translation, s_new.start.translation, atol=1e-6)
        assert (s_new.number in after.resolved) == moved
    # (b) the solved goal rose by the 10 cm added
    dz = after.stages[2].goal.translation[2] - old_goal.translation[2]
    assert dz == pytest.approx(0.10, abs=0.01)
    # (c) the edited term is met at the new goal and violated at the old one
    row = after.stages[2].terms[0]
    assert "15 cm" in row.name and row.cost < 1e-4
    at_old = pv.evaluate_at(3, old_goal)[0]
    assert at_old.name == row.name and at_old.cost > at_old.tolerance
    # editing back reuses the first solve of stage 3 (the cache keeps both)
    back = pv.preview(program)  # type: ignore[arg-type]
    assert back.resolved == ()


def test_the_preview_agrees_with_the_executor(scene: Scene, library: tuple[str, object],
                                              tmp_path: Path) -> None:
    text, program = library
    p = Previewer(scene).preview(program)  # type: ignore[arg-type]
    run = run_program(scene, program, text, tmp_path / "run")  # type: ignore[arg-type]
    assert run.success, run.summary
    moves = [s for s in run.result["stages"] if s["kind"] == "move"]
    goal_m = np.asarray(moves[0]["solves"][0]["goal_m"])
    first_move = next(s for s in p.stages if s.kind == StageKind.MOVE.value)
    # the executor starts from the lifted grasp and re-perceives; within a few cm
    assert np.linalg.norm(first_move.goal.translation - goal_m) < 0.04
    # after the run the scene is back at its initial observation
    assert scene.observation.step == 0
    again = Previewer(scene).preview(program)  # type: ignore[arg-type]
    np.testing.assert_allclose(again.stages[1].goal.translation, first_move.goal.translation,
                               atol=1e-3)


def test_a_bad_program_is_reported_not_raised(scene: Scene, library: tuple[str, object]) -> None:
    text, _program = library
    bad = parse_program(text.replace(
        "the center of the body of the basketball is above the center of the rim of the hoop by 10 cm",
        "the center of the body of the basketball is cheerfully near the rim of the hoop")
        .replace('"the center of the rim of the hoop", "the center of the body of the basketball is directly',
                 '"the center of the horn of the unicorn", "the center of the body of the basketball is directly')
        .replace("directly above the center of the rim of the hoop by 5 cm",
                 "directly above the center of the horn of the unicorn by 5 cm"))
    p = Previewer(scene).preview(bad)
    assert len(p.stages) == 4
    assert p.stages[0].error is None
    assert p.stages[1].error is not None and "RelationError" in p.stages[1].error
    assert p.stages[2].error is not None and "unicorn" in p.stages[2].error
    assert any("unicorn" in e for e in p.errors)
    # a failed stage keeps its start: the next one starts there
    np.testing.assert_allclose(p.stages[1].goal.translation, p.stages[1].start.translation)
    np.testing.assert_allclose(p.stages[2].start.translation, p.stages[0].goal.translation)
    assert p.stages[3].error is None
