"""Running programs in the scene's own simulator (real MuJoCo) and collecting data over seeds."""

from __future__ import annotations

import json
import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from geomanip.agent.runner import collect, run_program
from geomanip.agent.scene import Scene, SceneSpec, load_scene, load_uploaded_scene
from geomanip.errors import AgentError
from geomanip.planning.library import load_program
from geomanip.program.text import parse_program


@pytest.fixture(scope="module")
def scene() -> Iterator[Scene]:
    s = load_scene(SceneSpec("metaworld", "button-press", seed=0, camera="corner"))
    yield s
    s.close()


def test_a_library_program_runs_and_is_recorded(scene: Scene, tmp_path: Path) -> None:
    lib = load_program("metaworld", "button-press")
    first = scene.observation
    run = run_program(scene, lib.program, lib.text, tmp_path / "run1")
    assert run.success and run.steps > 0, run.summary
    assert "success" in run.summary and "button-press seed 0" in run.summary
    for name in ("result.json", "program.txt", "video.mp4", "trajectory.npz"):
        assert (run.run_dir / name).is_file(), name
    doc = json.loads((run.run_dir / "result.json").read_text())
    assert doc["success"] is True and doc["steps"] == run.steps and doc["source"] == "web"
    assert (run.run_dir / "program.txt").read_text() == lib.text
    assert run.video == run.run_dir / "video.mp4" and run.video.stat().st_size > 1000
    with zipfile.ZipFile(run.archive) as zf:
        names = set(zf.namelist())
    assert {f"run1/{n}" for n in ("result.json", "program.txt", "video.mp4",
                                  "trajectory.npz")} <= names
    # the data-collection record: commanded motions end where the gripper was sent
    tr = np.load(run.run_dir / "trajectory.npz")
    assert len(tr["command_target"]) >= 2 and bool(tr["success"])
    assert int(tr["command_end_step"][-1]) <= run.steps
    assert np.all(np.diff(tr["command_start_step"]) >= 0)
    err = np.linalg.norm(tr["reached_pos"][0] - tr["command_target"][0])
    assert err < 0.03
    assert list(tr["stage_number"]) == [s["stage"] for s in doc["stages"]]
    assert np.isfinite(tr["stage_goal"][1]).all()  # the move stage's solved goal
    # upright frames for the model, and the scene is back at its initial state
    assert 1 < len(run.frames) <= 6 and run.frames[0].shape == (240, 320, 3)
    assert scene.observation is not first and scene.observation.step == 0
    np.testing.assert_allclose(scene.observation.ee_pose.translation,
                               first.ee_pose.translation, atol=1e-6)


def test_a_broken_program_fails_and_keeps_its_record(scene: Scene, tmp_path: Path) -> None:
    lib = load_program("metaworld", "button-press")
    text = lib.text.replace(
        "is directly in front of the center of the button of the red button by 10 cm",
        "is directly below the center of the button of the red button by 50 cm")
    assert text != lib.text
    run = run_program(scene, parse_program(text), text, tmp_path / "broken", max_steps=120)
    assert not run.success and "failure" in run.summary
    doc = json.loads((run.run_dir / "result.json").read_text())
    assert doc["success"] is False
    assert any(not s["ok"] for s in doc["stages"])
    assert (run.run_dir / "trajectory.npz").is_file() and run.archive.is_file()
    assert (run.run_dir / "program.txt").read_text() == text
    assert scene.observation.step == 0


def test_collect_over_two_seeds(scene: Scene, tmp_path: Path) -> None:
    lib = load_program("metaworld", "button-press")
    archive = collect(scene, lib.program, [0, 1], tmp_path / "data")
    doc = json.loads((tmp_path / "data" / "dataset.json").read_text())
    assert [r["seed"] for r in doc["rows"]] == [0, 1] and doc["episodes"] == 2
    assert doc["successes"] == sum(r["success"] for r in doc["rows"])
    for r in doc["rows"]:
        assert (tmp_path / "data" / r["result"]).is_file()
        assert (tmp_path / "data" / r["trajectory"]).is_file()
        assert json.loads((tmp_path / "data" / r["result"]).read_text())["seed"] == r["seed"]
    # two seeds are two layouts: the button is elsewhere, so the solved goals differ
    g = [np.load(tmp_path / "data" / r["trajectory"])["stage_goal"][1] for r in doc["rows"]]
    assert np.linalg.norm(g[0] - g[1]) > 1e-3
    with zipfile.ZipFile(archive) as zf:
        assert "data/dataset.json" in zf.namelist()
    assert scene.observation.step == 0 and scene.spec.seed == 0


def test_an_upload_cannot_run(tmp_path: Path) -> None:
    from PIL import Image

    Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(tmp_path / "rgb.png")
    np.save(tmp_path / "d.npy", np.ones((8, 8), np.float32))
    np.save(tmp_path / "s.npy", np.ones((8, 8), np.int32))
    up = load_uploaded_scene(tmp_path / "rgb.png", tmp_path / "d.npy", "8 8 4 4",
                             "1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1", tmp_path / "s.npy", "1: cube")
    with pytest.raises(AgentError, match="uploaded frame with no simulator"):
        run_program(up, parse_program('- "t":\n  - "s" stage: (stage 1)\n    - <"release">\n'),
                    "", tmp_path / "r")
