"""Planners: the library planner, task texts, make_planner, and the --planner flags."""

from __future__ import annotations

import argparse
import pickle
from pathlib import Path

import numpy as np
import pytest

from geomanip.commands.planner_args import (
    add_planner_arguments,
    planner_from_args,
    planner_spec_from_args,
)
from geomanip.envs.base import CameraIntrinsics, Observation
from geomanip.envs.metaworld import TASKS
from geomanip.errors import ConfigError
from geomanip.geometry.pose import Pose
from geomanip.planning.library import library_tasks, load_program
from geomanip.planning.planner import (
    PLANNER_NAMES,
    TASK_TEXT,
    LibraryPlanner,
    LLMTaskPlanner,
    Planner,
    PlannerSpec,
    display_image,
    make_planner,
    task_name,
    task_text,
)
from tests.llm.server import ScriptedServer, config_for

ANSWER = """```
- "close the gripper" stage: (stage 1)
  - <"grasp", "">
- "press" stage: (stage 2)
  - <"sub-goal constraints", "the center of the gripper of the robot", "the center of the button of the red button", "the center of the gripper of the robot is directly below the center of the button of the red button by 10 centimeters">
```"""


def _parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_planner_arguments(parser)
    return parser.parse_args(list(argv))


# --------------------------------------------------------------------------- task texts


def test_every_metaworld_task_has_one_distinct_description() -> None:
    assert set(TASK_TEXT) == set(TASKS) == set(library_tasks("metaworld"))
    assert len(TASK_TEXT) == 11
    assert len(set(TASK_TEXT.values())) == len(TASK_TEXT)
    for name, text in TASK_TEXT.items():
        assert text and text == text.strip().lower()
        assert task_text(name) == text == task_text(f"{name}-v3")
        assert task_name(text) == name == task_name(f"{name}-v3")
        assert task_name(f"  {text.capitalize()}. ") == name


def test_unknown_task_texts_list_the_tasks() -> None:
    with pytest.raises(ConfigError, match="basketball.*shelf-place"):
        task_text("juggle")
    with pytest.raises(ConfigError, match="button-press-topdown"):
        task_name("juggle three balls")


# --------------------------------------------------------------------------- library planner


@pytest.mark.parametrize("task", sorted(TASK_TEXT))
def test_library_planner_gives_the_library_program(task: str) -> None:
    planner = LibraryPlanner()
    assert isinstance(planner, Planner)
    lib = load_program("metaworld", task)
    by_text = planner.plan(TASK_TEXT[task], None)
    by_name = planner.plan(task, None)
    assert by_text == by_name
    assert by_text.source == "library"
    assert by_text.attempts == 1
    assert by_text.program == lib.program
    assert by_text.text == lib.text
    assert by_text.program.stages


def test_library_planner_refuses_unknown_tasks_and_suites() -> None:
    with pytest.raises(ConfigError, match="assembly.*basketball"):
        LibraryPlanner().plan("stack the plates", None)
    with pytest.raises(ConfigError, match="metaworld"):
        LibraryPlanner(suite="no-such-suite")


# --------------------------------------------------------------------------- make_planner


def test_make_planner_names() -> None:
    assert PLANNER_NAMES == ("library", "llm")
    assert isinstance(make_planner("library"), LibraryPlanner)
    with pytest.raises(ConfigError, match="library, llm"):
        make_planner("oracle")
    with pytest.raises(ConfigError, match="--endpoint"):
        make_planner("llm", None)
    with pytest.raises(ConfigError, match="library, llm"):
        PlannerSpec("oracle")


def test_planner_spec_pickles_and_builds(tmp_path: Path) -> None:
    with ScriptedServer() as server:
        spec = PlannerSpec("llm", config_for(server, tmp_path / "cache"), str(tmp_path / "run"))
        back = pickle.loads(pickle.dumps(spec))
        assert back == spec
        planner = back.build()
        assert isinstance(planner, LLMTaskPlanner)
        assert planner.run_dir == tmp_path / "run"
        assert spec.to_json() == {"name": "llm", "endpoint": server.base_url,
                                  "model": "test-model", "structured_output": False,
                                  "replay": False}


# --------------------------------------------------------------------------- images


def _observation(rotation: np.ndarray) -> Observation:
    rgb = np.arange(4 * 6 * 3, dtype=np.uint8).reshape(4, 6, 3)
    T = np.eye(4)
    T[:3, :3] = rotation
    return Observation(
        camera="test", rgb=rgb, depth_m=np.ones((4, 6), np.float32),
        segmentation=np.full((4, 6), -1, np.int32), candidates=(),
        intrinsics=CameraIntrinsics(5.0, 5.0, 2.5, 1.5, 6, 4), T_world_camera=T,
        ee_pose=Pose(np.eye(3), np.zeros(3)), gripper_opening=1.0,
    )


def test_display_image_turns_only_upside_down_cameras() -> None:
    # image "down" (camera +y) pointing up in the world (+z): upside down.
    flipped = _observation(np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]))
    level = _observation(np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]))
    np.testing.assert_array_equal(display_image(flipped), flipped.rgb[::-1, ::-1])
    np.testing.assert_array_equal(display_image(level), level.rgb)
    assert display_image(level) is not level.rgb


def test_llm_planner_without_observation_sends_text_only(tmp_path: Path) -> None:
    with ScriptedServer() as server:
        server.push(ANSWER)
        planner = LLMTaskPlanner(config_for(server, tmp_path / "cache"))
        planned = planner.plan(TASK_TEXT["button-press-topdown"], None)
        (request,) = server.requests
    assert planned.source == "llm" and planned.attempts == 1
    assert planned.answer == ANSWER
    assert [s.name for s in planned.program.stages] == ["close the gripper", "press"]
    assert planned.program.task == TASK_TEXT["button-press-topdown"]
    user = [m for m in request["messages"] if m["role"] == "user"][0]
    assert isinstance(user["content"], str)
    assert TASK_TEXT["button-press-topdown"] in user["content"]


# --------------------------------------------------------------------------- flags


def test_default_planner_is_the_library() -> None:
    args = _parse()
    assert args.planner == "library"
    assert isinstance(planner_from_args(args), LibraryPlanner)
    assert planner_spec_from_args(args) == PlannerSpec("library")


def test_unknown_planner_flag_is_refused() -> None:
    with pytest.raises(SystemExit):
        _parse("--planner", "oracle")
    with pytest.raises(ConfigError, match="library, llm"):
        planner_spec_from_args(argparse.Namespace(planner="oracle"))


@pytest.mark.parametrize(
    ("argv", "named", "not_named"),
    [
        (("--model", "m"), "--endpoint", "--model"),
        (("--endpoint", "http://127.0.0.1:9/v1"), "--model", "--endpoint"),
        ((), "--endpoint URL and --model", None),
        (("--replay",), "--model", "--endpoint"),
    ],
)
def test_llm_planner_needs_endpoint_and_model(
    argv: tuple[str, ...], named: str, not_named: str | None
) -> None:
    with pytest.raises(ConfigError) as info:
        planner_from_args(_parse("--planner", "llm", "--api-key-env", "", *argv))
    message = str(info.value)
    assert named in message
    if not_named is not None:
        assert f"needs {not_named}" not in message and f"and {not_named}" not in message


def test_llm_flags_without_llm_planner_are_refused() -> None:
    with pytest.raises(ConfigError, match="--model.*--planner llm"):
        planner_from_args(_parse("--model", "m"))


def test_llm_planner_from_flags_and_from_file(tmp_path: Path) -> None:
    args = _parse("--planner", "llm", "--endpoint", "http://127.0.0.1:9/v1", "--model", "m",
                  "--api-key-env", "", "--cache-dir", str(tmp_path / "c"), "--repair-attempts",
                  "2")
    planner = planner_from_args(args, tmp_path / "run")
    assert isinstance(planner, LLMTaskPlanner)
    assert planner.config.base_url == "http://127.0.0.1:9/v1"
    assert planner.config.model == "m" and planner.config.repair_attempts == 2
    assert planner.run_dir == tmp_path / "run"

    toml = tmp_path / "llm.toml"
    toml.write_text('[llm]\nbase_url = "http://127.0.0.1:9/v1"\nmodel = "from-file"\n'
                    'api_key_env = ""\n', encoding="utf-8")
    from_file = planner_from_args(_parse("--planner", "llm", "--llm-config", str(toml)))
    assert isinstance(from_file, LLMTaskPlanner)
    assert from_file.config.model == "from-file"
    overridden = planner_from_args(_parse("--planner", "llm", "--llm-config", str(toml),
                                          "--model", "flag"))
    assert isinstance(overridden, LLMTaskPlanner) and overridden.config.model == "flag"


def test_replay_needs_no_endpoint_and_no_key(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("GEOMANIP_TEST_UNSET_KEY", raising=False)
    args = _parse("--planner", "llm", "--model", "m", "--replay",
                  "--api-key-env", "GEOMANIP_TEST_UNSET_KEY", "--cache-dir", str(tmp_path))
    planner = planner_from_args(args)
    assert isinstance(planner, LLMTaskPlanner) and planner.config.replay
    live = _parse("--planner", "llm", "--model", "m", "--endpoint", "http://127.0.0.1:9/v1",
                  "--api-key-env", "GEOMANIP_TEST_UNSET_KEY")
    with pytest.raises(ConfigError, match="GEOMANIP_TEST_UNSET_KEY"):
        planner_from_args(live)
