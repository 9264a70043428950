"""A LIBERO scene in an agent session (real LIBERO/robosuite MuJoCo): the library program is
planned, previewed with every stage solved, and run; the preview's first move goal is where
the executor's own solve puts it (its height; the whole goal within the bowl's size)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from geomanip.agent.session import AgentSession, SessionConfig

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]

TASK = "libero_goal/1"
"""put the bowl on the stove: 96.7 % of 30 development episodes, 3.5 s median (README)."""

INITS = (0, 1)
"""A contact-rich episode is chaotic: the test passes when one of two init states succeeds
(as tests/perception/test_articulated_parts.py does)."""

HEIGHT_TOLERANCE_M = 0.03
"""The first move lifts the bowl to 15 cm above the burner: the preview's goal height and the
executor's agree within this (0.2 and 1.7 cm in two runs at init 0)."""

SAME_BOWL_M = 0.10
"""The whole goals agree within the bowl's size: the executor may grasp another point of the
rim than the preview predicts (its grasp choice adds leaned and front grasps, and the
bowl settles in the fingers), and "above" leaves the horizontal position where the hand
holds it (2 and 5.8 cm apart in two runs at init 0)."""


def test_libero_scene_plans_previews_and_runs(tmp_path: Path) -> None:
    from geomanip.envs.libero_tasks import resolve_task
    from geomanip.execution.libero_episode import libero_library_program

    library = libero_library_program(resolve_task(TASK))
    failures: list[tuple[int, str]] = []
    for init in INITS:
        # a session per init, closed before the next: one LIBERO environment (~2 GB) at a time
        session = AgentSession(SessionConfig(runs_root=tmp_path / f"init_{init}"))
        try:
            info = session.load_scene("libero", TASK, seed=init)
            assert info.can_run and info.command == "put the bowl on the stove"
            assert info.image.shape == (256, 256, 3)
            rev = session.plan("")
            assert rev.source == "plan" and rev.text == library.text
            preview = session.preview
            assert preview is not None and preview.errors == ()
            assert [s.error for s in preview.stages] == [None] * len(library.program.stages)
            kinds = [s.kind for s in preview.stages]
            first_move = kinds.index("move")
            assert kinds[first_move - 1] == "grasp"
            # the preview's 6-DoF grasp holds the bowl: the first move lifts it
            grasp, lift = preview.stages[first_move - 1], preview.stages[first_move]
            assert lift.held is not None and lift.held.obj == grasp.parts[0].obj
            assert lift.goal.translation[2] > grasp.goal.translation[2] + 0.10
            out = session.run()
            stage = next(s for s in out.result["stages"] if s["stage"] == first_move + 1)
            assert stage["kind"] == "move" and stage["solves"]
            solved = np.asarray(stage["solves"][0]["goal_m"], dtype=np.float64)
            run_start = np.asarray(stage["solves"][0]["start_m"], dtype=np.float64)
            predicted = np.asarray(lift.goal.translation, dtype=np.float64)
            where = (init, solved, predicted)
            assert abs(solved[2] - predicted[2]) < HEIGHT_TOLERANCE_M, where
            assert float(np.linalg.norm(solved - predicted)) < SAME_BOWL_M, where
            # both lift straight up from where the hand holds the bowl
            assert float(np.linalg.norm(predicted[:2] - lift.start.translation[:2])) < 0.01
            assert float(np.linalg.norm(solved[:2] - run_start[:2])) < 0.01, where
            if out.success:
                return
            failures.append((init, out.summary))
        finally:
            session.close()
    pytest.fail(f"{TASK} failed at every init state tried: {failures}")
