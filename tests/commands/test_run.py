"""``geomanip run`` and ``geomanip bench metaworld`` through the real command line."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from geomanip.cli import main  # noqa: E402

RESULT_KEYS = {"task", "seed", "camera", "success", "steps", "replans", "replan_reasons",
               "protocol", "program", "stages", "perception", "timings", "wall_s"}


def test_run_writes_result_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """result.json carries the documented keys: success, steps, replans, the program's source
    and text, per-stage solve results, the perception report with its fallback parts."""
    out = tmp_path / "run"
    rc = main(["run", "metaworld:button-press-topdown", "--seed", "1", "--camera", "corner2",
               "--out", str(out), "--image-size", "240x180"])
    assert rc == 0
    doc = json.loads((out / "result.json").read_text())
    assert set(doc) >= RESULT_KEYS
    assert doc["success"] is True and doc["task"] == "button-press-topdown"
    assert doc["program"]["source"] == "library"
    assert '<"grasp", "">' in doc["program"]["text"]
    assert doc["protocol"] == {"max_replans": 5, "max_steps": 500, "image_size": [240, 180],
                               "perturb": "", "self_calibrate": True}
    assert doc["calibration"]["fits"] >= 1 and doc["calibration"]["accepted"] >= 1
    moves = [s for s in doc["stages"] if s["kind"] == "move"]
    assert moves and all("costs" in so and "satisfied" in so for s in moves for so in s["solves"])
    assert isinstance(doc["perception"]["gt_mask_parts"], list)
    assert doc["perception"]["reports"][0]["parts"][0]["part"] == "the button of the red button"
    assert doc["timings"]["total_s"] > 0
    assert "success" in capsys.readouterr().out


def test_run_with_a_miscalibrated_camera_corrects_it(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    """``--perturb`` perturbs what the camera reports and the episode still succeeds, the
    recorded correction undoing about the drawn 3°; ``--no-self-calibration`` records none; a
    bad spec is exit 2 naming the valid keys."""
    out = tmp_path / "run"
    rc = main(["run", "metaworld:basketball", "--seed", "2", "--camera", "corner",
               "--out", str(out), "--perturb", "extrinsic-rot-deg=3.0"])
    assert rc == 0
    doc = json.loads((out / "result.json").read_text())
    assert doc["protocol"]["perturb"] == "extrinsic-rot-deg=3"
    assert doc["success"] is True
    assert abs(doc["calibration"]["correction"]["rotation_deg"] - 3.0) < 0.3
    rc = main(["run", "metaworld:basketball", "--seed", "2", "--camera", "corner",
               "--out", str(tmp_path / "raw"), "--no-self-calibration"])
    assert rc == 0
    raw = json.loads((tmp_path / "raw" / "result.json").read_text())
    assert raw["protocol"]["self_calibrate"] is False and raw["calibration"] == {}
    assert main(["run", "metaworld:basketball", "--out", str(tmp_path / "bad"),
                 "--perturb", "extrinsic-rot=3"]) == 2
    assert "extrinsic-rot-deg" in capsys.readouterr().err


def test_run_video_is_written(tmp_path: Path) -> None:
    """--video writes an MP4 of upright frames beside result.json."""
    out = tmp_path / "vid"
    assert main(["run", "metaworld:handle-press", "--seed", "0", "--out", str(out), "--video",
                 "--image-size", "160x120"]) == 0
    video = out / "video.mp4"
    assert video.stat().st_size > 1000
    import imageio.v2 as imageio

    frames = imageio.mimread(str(video))
    assert len(frames) > 5 and frames[0].shape == (120, 160, 3)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["run", "metaworld:nonsense", "--out", "x"], "valid tasks: assembly, basketball"),
        (["run", "robosuite:door", "--out", "x"], "suite one of metaworld"),
        (["run", "metaworld:basketball", "--camera", "behindGripper", "--out", "x"],
         "valid cameras: corner, corner2, corner3"),
        (["run", "metaworld:basketball", "--image-size", "big", "--out", "x"], "WIDTHxHEIGHT"),
        (["bench", "metaworld", "--tasks", "nonsense"], "valid tasks: basketball"),
        (["bench", "metaworld", "--cameras", "side"], "valid cameras: corner"),
        (["bench", "metaworld", "--seeds", "x-y"], "0-24"),
        (["run", "metaworld:basketball", "--max-replans", "-1", "--out", "x"], "≥ 0, got -1"),
        (["bench", "metaworld", "--max-steps", "900"], "in 1..500 (MetaWorld's horizon), got 900"),
    ],
)
def test_bad_arguments_list_the_valid_ones(argv: list[str], needle: str,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    """A bad task, suite, camera, size or seed list exits with status 2 and says what is valid."""
    assert main(argv) == 2
    assert needle in capsys.readouterr().err


def test_bench_metaworld_tiny_run(tmp_path: Path) -> None:
    """``bench metaworld`` on one task × one camera × one seed writes the JSON summary (with the
    protocol and the expert yardstick) and the Markdown table."""
    out = tmp_path / "mw.json"
    rc = main(["bench", "metaworld", "--tasks", "handle-press", "--cameras", "corner",
               "--seeds", "0", "--workers", "1", "--out", str(out), "--no-progress"])
    assert rc == 0
    s = json.loads(out.read_text())["summary"]
    assert s["protocol"]["cameras"] == ["corner"] and s["protocol"]["max_replans"] == 5
    assert s["episodes"] == 1 and s["mean_success"] == 1.0
    assert s["expert_median_episode_wall_s"] > 0 and s["median_episode_wall_s"] > 0
    assert "| handle-press |" in out.with_suffix(".md").read_text()


def test_the_cli_cameras_are_the_adapters() -> None:
    """``run``'s camera list (written out to keep MuJoCo out of start-up) is the adapter's."""
    from geomanip.commands.run import PERCEPTION_CAMERAS
    from geomanip.envs import metaworld

    assert PERCEPTION_CAMERAS == metaworld.PERCEPTION_CAMERAS


def _library_with(tmp_path: Path, task: str, old: str, new: str) -> Path:
    """A copy of the library whose ``task`` program has ``old`` replaced by ``new``."""
    root = tmp_path / "programs"
    (root / "metaworld").mkdir(parents=True)
    text = (Path(__file__).resolve().parents[2] / "programs" / "metaworld" / f"{task}.txt").read_text()
    assert old in text
    (root / "metaworld" / f"{task}.txt").write_text(text.replace(old, new))
    return root


def test_run_writes_result_json_when_the_flow_is_undecidable(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A program whose flow condition nothing can decide is refused before the episode: the
    run still writes result.json, with success false and the error naming the condition and the
    supported predicates, and exits 1."""
    root = _library_with(tmp_path, "button-press-topdown", '<"grasp", "">',
                         '<"grasp", "">\n    - <"flow constraints", "the moon is full">')
    monkeypatch.setenv("GEOMANIP_PROGRAMS", str(root))
    out = tmp_path / "run"
    rc = main(["run", "metaworld:button-press-topdown", "--out", str(out),
               "--image-size", "160x120"])
    assert rc == 1
    doc = json.loads((out / "result.json").read_text())
    assert set(doc) >= RESULT_KEYS
    assert doc["success"] is False and doc["steps"] == 0
    assert "the moon is full" in doc["error"] and "supported predicates" in doc["error"]
    assert "error" in capsys.readouterr().out


def test_run_records_a_runaway_flow_and_exits_1(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A loop that never ends (an unconditional goto back to a stage that takes no steps) is a
    recorded FlowError naming max_transitions' bound, not a crash; result.json is written."""
    root = _library_with(tmp_path, "button-press-topdown", '<"grasp", "">',
                         '<"grasp", "">\n    - <"flow constraints", "go to stage 1">')
    monkeypatch.setenv("GEOMANIP_PROGRAMS", str(root))
    out = tmp_path / "loop"
    assert main(["run", "metaworld:button-press-topdown", "--out", str(out),
                 "--image-size", "160x120"]) == 1
    doc = json.loads((out / "result.json").read_text())
    assert doc["success"] is False
    assert doc["error"].startswith("RunawayFlowError") and "50 transitions" in doc["error"]
    assert len(doc["flow"]) == 50
