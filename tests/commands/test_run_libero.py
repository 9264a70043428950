"""``geomanip run libero:…`` and ``geomanip bench libero`` through the real command line."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

from geomanip.cli import main  # noqa: E402

RESULT_KEYS = {"task", "seed", "camera", "success", "steps", "replans", "replan_reasons",
               "protocol", "program", "stages", "perception", "timings", "wall_s", "libero"}
HOVER = """# Test program: one move above the stove, then the episode ends (the stove stays off).
- "hover over the stove":
  - "move above the stove" stage: (stage 1)
    - <"sub-goal constraints", "the center of the gripper of the robot", "the center of the body of the stove", "the center of the gripper of the robot is directly above the center of the body of the stove by 25 cm">
"""


def _library(tmp_path: Path) -> Path:
    root = tmp_path / "programs"
    folder = root / "libero" / "libero_goal"
    folder.mkdir(parents=True)
    (folder / "07_turn_on_the_stove.txt").write_text(HOVER)
    return root


def test_run_libero_writes_its_run_directory(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    """A task by words with ``--program FILE`` and ``--video``: result.json (the task's key,
    the init state as the seed, the LIBERO record, the program from the file), program.txt
    with that program, and an MP4; then the library's program by task number
    (``GEOMANIP_PROGRAMS``)."""
    prog = tmp_path / "hover.txt"
    prog.write_text(HOVER)
    out = tmp_path / "run"
    rc = main(["run", "libero:libero_goal/turn on the stove", "--init", "3", "--out", str(out),
               "--program", str(prog), "--video"])
    assert rc == 0
    doc = json.loads((out / "result.json").read_text())
    assert set(doc) >= RESULT_KEYS
    assert doc["task"] == "libero_goal/7" and doc["seed"] == 3 and doc["camera"] == "agentview"
    assert doc["libero"]["language"] == "turn on the stove" and doc["libero"]["init"] == 3
    assert doc["libero"]["max_steps"] == 300 and doc["protocol"]["image_size"] == [256, 256]
    assert doc["program"]["source"] == "file" and doc["success"] is False and doc["steps"] > 0
    assert (out / "program.txt").read_text() == HOVER
    assert (out / "video.mp4").stat().st_size > 1000
    assert "libero:libero_goal/7 (turn on the stove) init 3" in capsys.readouterr().out

    monkeypatch.setenv("GEOMANIP_PROGRAMS", str(_library(tmp_path)))
    out2 = tmp_path / "lib"
    assert main(["run", "libero:libero_goal/7", "--init", "4", "--out", str(out2),
                 "--video"]) == 0
    doc = json.loads((out2 / "result.json").read_text())
    assert doc["program"]["source"] == "library" and doc["seed"] == 4
    assert (out2 / "program.txt").read_text() == HOVER


def test_bench_libero_tiny_run(tmp_path: Path) -> None:
    """``bench libero`` on one task × one init writes the JSON (rows, summary with the
    protocol, versions, commit) and the Markdown tables, which say "not run" for the rest."""
    out = tmp_path / "libero.json"
    rc = main(["bench", "libero", "--suites", "libero_goal", "--tasks", "7", "--inits", "0",
               "--workers", "1", "--programs", str(_library(tmp_path)), "--out", str(out),
               "--no-progress"])
    assert rc == 0
    data = json.loads(out.read_text())
    s = data["summary"]
    assert s["protocol"]["suites"] == ["libero_goal"] and s["protocol"]["tasks"] == [7]
    assert s["episodes"] == 1 and s["errors"] == 0 and len(data["rows"]) == 1
    assert "robosuite" in s["versions"] and "commit" in s["git"]
    md = out.with_suffix(".md").read_text()
    assert "| 7 | turn on the stove | 0.0 (1 of 50 ep.) | 0.0 (1 of 25 ep.) | not run |" in md
    assert "| OpenVLA-OFT | 97.6 |" in md and "not run" in md


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["run", "libero:libero_nonsense/1", "--out", "x"], "valid suites: libero_10"),
        (["run", "libero:libero_goal/12", "--out", "x"], "libero_goal has tasks 0..9, got 12"),
        (["run", "libero:libero_goal/fly to the moon", "--out", "x"],
         "no task matches 'fly to the moon' in libero_goal; tasks: 0: open the middle drawer"),
        (["run", "libero:libero_goal", "--out", "x"], "'<suite>/<task number or words>'"),
        (["run", "libero:libero_goal/7", "--init", "50", "--out", "x"], "are 0..49"),
        (["run", "libero:libero_goal/7", "--camera", "corner", "--out", "x"],
         "valid cameras: agentview, frontview"),
        (["run", "libero:libero_goal/7", "--perturb", "depth-noise=0.01", "--out", "x"],
         "MetaWorld only"),
        (["run", "libero:libero_goal/7", "--program", "/nonexistent.txt", "--out", "x"],
         "cannot read it"),
        (["run", "metaworld:basketball", "--init", "3", "--out", "x"], "--seed S"),
        (["run", "robosuite:door", "--out", "x"], "suite one of metaworld, libero"),
        (["bench", "libero", "--suites", "libero_nonsense"], "valid suites: libero_10"),
        (["bench", "libero", "--suites", "libero_goal", "--tasks", "12"], "has tasks 0..9"),
        (["bench", "libero", "--inits", "0-60"], "init states are 0..49"),
        (["bench", "libero", "--tasks", "x"], "bad task list 'x'"),
        (["bench", "libero", "--camera", "corner"], "valid cameras: agentview"),
    ],
)
def test_bad_libero_arguments_list_the_valid_ones(argv: list[str], needle: str,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """A bad suite, task, init, camera or flag exits with status 2 and says what is valid."""
    assert main(argv) == 2
    assert needle in capsys.readouterr().err


def test_missing_library_program_is_a_bad_argument(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """No program for the task in the library: exit 2 before any simulation, naming where
    programs are looked for."""
    monkeypatch.setenv("GEOMANIP_PROGRAMS", str(tmp_path / "empty"))
    assert main(["run", "libero:libero_goal/7", "--out", str(tmp_path / "r")]) == 2
    assert "GEOMANIP_PROGRAMS" in capsys.readouterr().err


def test_the_cli_cameras_are_the_adapters() -> None:
    """``run``'s LIBERO camera list (written out to keep MuJoCo out of start-up) is the
    adapter's."""
    from geomanip.commands.run import LIBERO_CAMERAS
    from geomanip.envs import libero

    assert LIBERO_CAMERAS == libero.PERCEPTION_CAMERAS
