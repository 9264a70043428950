"""The MetaWorld executor end to end (real MuJoCo, real perception), plus its geometry helpers.

One short episode per task family: press (button-press-topdown), pick-and-place
(basketball), insert (assembly), articulated push (door-open). Fixed seeds, small images.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from geomanip.execution.episode import (  # noqa: E402
    EpisodeConfig,
    close_cached_envs,
    perceived_parts,
    run_metaworld_episode,
)
from geomanip.execution.executor import grasp_point  # noqa: E402
from geomanip.execution.replan import ReplanBudget, estimate_translation  # noqa: E402
from geomanip.planning.library import load_program  # noqa: E402
from geomanip.program.ir import PartRef  # noqa: E402


@pytest.fixture(scope="module", autouse=True)
def _close_envs():
    yield
    close_cached_envs()


@pytest.mark.parametrize(
    ("task", "seed", "camera"),
    [
        ("button-press-topdown", 3, "corner"),
        ("basketball", 4, "corner2"),
        ("assembly", 5, "corner3"),
        ("door-open", 6, "corner"),
    ],
)
def test_episode_succeeds_within_budget(task: str, seed: int, camera: str) -> None:
    """The library program solves the task from one camera, within 500 steps and 5 replans,
    and the record says what happened."""
    res = run_metaworld_episode(EpisodeConfig(task=task, seed=seed, camera=camera,
                                              image_size=(240, 180)))
    assert res.success, [(s["stage"], s["message"]) for s in res.stages]
    assert 0 < res.steps <= 500 and res.replans <= 5
    assert res.program_source == "library"
    assert [s["stage"] for s in res.stages] == list(range(1, len(res.stages) + 1))
    move_solves = [so for s in res.stages if s["kind"] == "move" for so in s["solves"]]
    assert move_solves and all(so["satisfied"] for so in move_solves)
    assert res.perceptions >= 2  # perceived at the start and again after stages


def test_program_is_not_changed_by_an_episode() -> None:
    """The episode runs the library program as loaded: the program afterwards is equal."""
    lib = load_program("metaworld", "handle-press")
    before = lib.program
    res = run_metaworld_episode(EpisodeConfig(task="handle-press", seed=2, camera="corner"),
                                program=lib.program, program_text=lib.text)
    assert res.success
    assert lib.program == before and res.program_text == lib.text


def test_a_grasped_part_is_tracked_with_the_hand() -> None:
    """After the grasp the executor carries the grasped object's parts with the hand; the
    basketball it dropped over the hoop went through (success) without re-grasping."""
    res = run_metaworld_episode(EpisodeConfig(task="basketball", seed=1, camera="corner"))
    grasp = res.stages[0]
    assert grasp["kind"] == "grasp" and grasp["ok"]
    verify = grasp["solves"][-1]["verify"]
    assert verify["fingers_closed_on_object"]
    assert verify["part_lift_m"] > 0.5 * verify["hand_lift_m"] > 0.0
    assert res.success


def test_perceived_parts_skip_robot_and_approach_references() -> None:
    """Only object parts are perceived; the table named by a grasp stage's approach
    constraint is not."""
    prog = load_program("metaworld", "basketball").program
    parts = perceived_parts(prog)
    assert PartRef("body", "basketball") in parts and PartRef("rim", "hoop") in parts
    assert all(not p.is_robot for p in parts)
    assert PartRef("surface", "table") not in parts


def test_grasp_point_is_the_middle_of_the_extent() -> None:
    """A one-sided view (points only on the near half of a box) still gives the box's
    horizontal middle within the percentile trim, and z is the mean height."""
    rng = np.random.default_rng(0)
    full = rng.uniform([-0.02, -0.02, 0.0], [0.02, 0.02, 0.04], size=(2000, 3))
    g = grasp_point(full)
    assert np.allclose(g[:2], 0.0, atol=0.003)
    assert g[2] == pytest.approx(full[:, 2].mean())
    shifted = grasp_point(full + np.array([0.3, -0.1, 0.0]))
    assert np.allclose(shifted - g, [0.3, -0.1, 0.0], atol=1e-9)


def test_grasp_point_completes_the_hidden_side_of_a_ball() -> None:
    """A ball seen only from a camera on one side: its mean is pulled toward the camera by
    more than 1 cm; with the camera position the grasp point is within 3 mm of the centre."""
    rng = np.random.default_rng(2)
    u = rng.normal(size=(4000, 3))
    ball = 0.025 * u / np.linalg.norm(u, axis=1, keepdims=True) + np.array([0.1, 0.7, 0.03])
    camera = np.array([0.9, 0.1, 0.6])
    normals = (ball - np.array([0.1, 0.7, 0.03])) / 0.025
    seen = ball[np.einsum("ij,ij->i", normals, camera - ball) > 0]
    centre = np.array([0.1, 0.7, 0.03])
    assert np.linalg.norm(seen.mean(0)[:2] - centre[:2]) > 0.01
    g = grasp_point(seen, camera)
    assert np.linalg.norm(g[:2] - centre[:2]) < 0.003


def test_translation_icp_recovers_motion_from_a_partial_view() -> None:
    """A cloud moved by d and seen only in part (half occluded) registers back to d, where
    the centroid difference would be biased."""
    rng = np.random.default_rng(1)
    u = rng.normal(size=(1500, 3))
    sphere = 0.03 * u / np.linalg.norm(u, axis=1, keepdims=True)
    d = np.array([0.01, -0.02, 0.05])
    seen = sphere[sphere[:, 0] > 0.0] + d
    est, rms = estimate_translation(sphere, seen, initial=d + 0.005)
    assert np.allclose(est, d, atol=2e-3) and rms < 3e-3
    centroid_error = np.linalg.norm(seen.mean(0) - sphere.mean(0) - d)
    assert centroid_error > 5e-3  # the naive estimate is visibly off


def test_near_path_agrees_with_a_brute_force_distance() -> None:
    """_near_path (points near a polyline shifted by any offset) equals the brute-force
    minimum point-to-segment distance over every offset, on random clouds and paths."""
    from geomanip.execution.executor import _near_path

    rng = np.random.default_rng(3)

    def seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        t = np.clip((p - a) @ (b - a) / max(float((b - a) @ (b - a)), 1e-12), 0.0, 1.0)
        return float(np.linalg.norm(p - a - t * (b - a)))

    for _ in range(40):
        pts = rng.uniform(-0.2, 0.2, size=(30, 3))
        path = rng.uniform(-0.2, 0.2, size=(int(rng.integers(1, 4)), 3))
        offs = rng.uniform(-0.05, 0.05, size=(int(rng.integers(1, 5)), 3))
        radius = float(rng.uniform(0.005, 0.08))
        best = min(
            (seg_dist(p, q[0], q[0]) if len(q) == 1 else min(seg_dist(p, q[i], q[i + 1]) for i in range(len(q) - 1)))
            for p in pts for q in (path + o for o in offs))
        assert _near_path(pts, path, radius, offs) == (best <= radius)


def test_replan_budget_is_bounded() -> None:
    """The budget allows exactly ``limit`` replans and records why each was made."""
    b = ReplanBudget(2)
    assert b.take("a") and b.take("b") and not b.take("c")
    assert b.used == 2 and b.left == 0 and b.reasons == ["a", "b"]


class _SensorsOnly:
    """The environment seen through its adapter interface only: the simulator (``_mw``) and
    its ground truth are out of reach, so an episode that succeeds through this proxy took
    its geometry from the camera (no render of a part alone, no contact list)."""

    ALLOWED = frozenset({
        "name", "cameras", "translation_only", "reset", "observe", "execute", "grasp",
        "release", "success", "steps", "max_steps", "close", "ee_pose", "holding", "hold",
        "candidate_parts", "frames", "gripper_opening",
        "part_lifts",  # a model property (free joint or not), like candidate_parts: no state
        # what the adapter declares: its scene's words and its robot (action space, reach)
        "scene_vocabulary", "executor_settings",
    })

    def __init__(self, env: object) -> None:
        object.__setattr__(self, "_env", env)

    def __getattr__(self, name: str) -> object:
        if name not in self.ALLOWED:
            raise AssertionError(f"the executor read {name!r}, which is not a sensor")
        return getattr(object.__getattribute__(self, "_env"), name)


def test_geometry_comes_only_from_the_adapter_interface() -> None:
    """With the simulator state hidden behind a sensors-only proxy the episode still
    succeeds: nothing but observations and proprioception drove it."""
    from geomanip.execution.episode import cached_env

    config = EpisodeConfig(task="assembly", seed=7, camera="corner2")
    env = _SensorsOnly(cached_env(config))
    res = run_metaworld_episode(config, env=env)
    assert res.success


def test_a_part_hidden_under_the_held_hammer_is_remembered() -> None:
    """The nail's head is hidden under the hammer from ``corner`` (no visible pixel at the
    strike): through the sensors-only proxy the episode succeeds with the nail's cloud from
    memory (its last view, before the hand came near), recorded as remembered. (Seed 8: since
    the first look moves the arm out of the way when it hides a part, seed 7's strike sees a
    few pixels of the nail.)"""
    from geomanip.execution.episode import cached_env

    config = EpisodeConfig(task="hammer", seed=8, camera="corner")
    res = run_metaworld_episode(config, env=_SensorsOnly(cached_env(config)))
    assert res.success and not res.error
    recalled = [(rep["step"], r) for rep in res.perception for r in rep.get("remembered", ())]
    assert any(r["part"] == "the head of the nail" and r["pixels_now"] == 0
               for _, r in recalled), recalled
    assert all(r["last_seen_step"] < step for step, r in recalled)
    assert res.remembered_parts == ["the head of the nail"] == res.bench_row()["remembered_parts"]


class _HidePart:
    """The environment with one candidate erased from every observation (never seen)."""

    def __init__(self, env: object, label: str) -> None:
        self._env = env
        self._label = label

    def __getattr__(self, name: str) -> object:
        return getattr(self._env, name)

    def observe(self, camera: str, **kwargs: object) -> object:
        import dataclasses

        from geomanip.envs.base import BACKGROUND

        obs = self._env.observe(camera, **kwargs)  # type: ignore[attr-defined]
        sid = [c.segment_id for c in obs.candidates if c.label == self._label]
        seg = np.where(np.isin(obs.segmentation, sid), BACKGROUND, obs.segmentation)
        return dataclasses.replace(obs, segmentation=seg, candidates=tuple(
            c for c in obs.candidates if c.label != self._label))


def test_a_part_never_seen_is_a_clean_stage_failure_after_looking_again() -> None:
    """A part no observation ever shows (the assembly's peg, erased from every image) is not
    an error escaping the episode: the arm moves out of the way to look again (one replan),
    then the stage that reads it fails, saying the part was not seen."""
    from geomanip.execution.episode import cached_env

    config = EpisodeConfig(task="assembly", seed=0, camera="corner")
    res = run_metaworld_episode(config, env=_HidePart(cached_env(config), "peg"))
    assert not res.success and not res.error
    assert any("look again" in why for why in res.replan_reasons), res.replan_reasons
    failed = [s for s in res.stages if not s["ok"]]
    assert failed and "not seen" in failed[-1]["message"], failed[-1]["message"]


class _RecordingEnv:
    """The environment, with every ``observe`` call's colour flag recorded."""

    def __init__(self, env: object) -> None:
        self._env = env
        self.rgb_flags: list[bool] = []

    def observe(self, camera: str, *, rgb: bool = True) -> object:
        self.rgb_flags.append(rgb)
        return self._env.observe(camera, rgb=rgb)  # type: ignore[attr-defined]

    def __getattr__(self, name: str) -> object:
        return getattr(self._env, name)


def test_offline_episode_renders_no_colour_and_closes_on_nothing_without_waiting() -> None:
    """The offline perceiver needs no colour: every perception of the episode asks for depth
    and segmentation only. Closing the gripper on nothing takes no step of its own (the
    fingers close during the next motion), and the press still succeeds."""
    from geomanip.execution.episode import cached_env

    config = EpisodeConfig(task="button-press", seed=1, camera="corner3")
    env = _RecordingEnv(cached_env(config))
    res = run_metaworld_episode(config, env=env)
    assert res.success
    assert env.rgb_flags and not any(env.rgb_flags)
    assert len(env.rgb_flags) == res.perceptions
    close = res.stages[0]
    assert close["kind"] == "grasp" and close["ok"] and close["steps"] == 0


def test_each_stage_is_solved_from_an_observation_of_its_own_start() -> None:
    """Perception is lazy but never stale: every stage that reads object parts parses them
    from a render made at the step the stage started (the previous stage's end); stages that
    read only the robot (door-open's relative moves) need no render of their own. (The first
    stage starts where the first look ended: after moving the arm out of the way, if it hid a
    part, and rendering again.)"""
    res = run_metaworld_episode(EpisodeConfig(task="door-open", seed=2, camera="corner"))
    assert res.success
    lib = load_program("metaworld", "door-open").program
    parsed_at = {rep["step"] for rep in res.perception}
    looks = [rep for rep in res.perception if "look_away" in rep]
    step = res.steps - sum(record["steps"] for record in res.stages)
    assert step == sum(rep["look_away_steps"] for rep in looks)
    needs_parts = 0
    for record in res.stages:
        stage = lib.stage(record["stage"])
        named = {r.part_ref for c in stage.constraints for r in c.refs if not r.part_ref.is_robot}
        if stage.kind.value == "move" and named:
            needs_parts += 1
            assert step in parsed_at, (record["stage"], step, sorted(parsed_at))
        step += record["steps"]
    assert needs_parts == 2
    assert res.perceptions == 2 + len(looks) < len(res.stages)


def test_the_result_lists_every_part_that_used_the_ground_truth_mask() -> None:
    """The door's hinge is too small from corner2 and falls back to the ground-truth mask; the
    episode's ``gt_mask_parts`` is exactly the parts its perception reports flagged."""
    res = run_metaworld_episode(EpisodeConfig(task="door-open", seed=0, camera="corner2"))
    flagged = sorted({p["part"] for rep in res.perception for p in rep["parts"]
                      if p["gt_mask_fallback"]})
    assert flagged == res.gt_mask_parts == ["the hinge of the door"]
    assert res.bench_row()["gt_mask_parts"] == res.gt_mask_parts


HOME_PROGRAM = """- "go away and come back":
  - "move forward" stage: (stage 1)
    - <"sub-goal constraints", "the center of the gripper of the robot", "the center of the gripper of the robot moves forward by 10 cm">
  - "move up" stage: (stage 2)
    - <"sub-goal constraints", "the center of the gripper of the robot", "the center of the gripper of the robot moves up by 8 cm">
  - "return" stage: (stage 3)
    - <"sub-goal constraints", "the center of the gripper of the robot", "the center of the gripper of the robot returns to its initial position">
"""


@pytest.mark.parametrize("mode", ["typed", "auto"])
def test_the_gripper_returns_to_the_episodes_start_pose(mode: str) -> None:
    """After moving away over two stages, 'the center of the gripper of the robot returns to its
    initial position' ends within 1 cm of the pose of the episode's first observation (not the
    stage start, 13 cm away), in a real MetaWorld episode — typed and code-mode compilers."""
    from geomanip.execution.code_compile import CodeFallbackCompiler
    from geomanip.execution.episode import EpisodeConfig, cached_env, run_metaworld_episode
    from geomanip.program.text import parse_program

    program = parse_program(HOME_PROGRAM)
    config = EpisodeConfig("basketball", 0, image_size=(240, 180))
    env = cached_env(config)
    compile_fn = None if mode == "typed" else CodeFallbackCompiler(program, None, mode)
    result = run_metaworld_episode(config, program=program, env=env, compile_fn=compile_fn)
    assert not result.error and all(s["ok"] for s in result.stages), result.stages
    home = np.asarray(result.stages[0]["solves"][0]["start_m"])
    stage_start = np.asarray(result.stages[2]["solves"][0]["start_m"])
    end = np.asarray(env.ee_pose().translation)
    assert np.linalg.norm(stage_start - home) > 0.1, "the stage must start away from home"
    assert np.linalg.norm(end - home) < 0.01, (end, home)


def test_a_held_cube_the_fingers_stop_feeling_is_kept_while_the_camera_sees_it_in_the_hand() -> None:
    """Shelf-place from corner under 5 mm depth noise: the fingers feel the 4 cm cube at the
    close, then settle at the empty opening during the lift; the camera still sees it where
    the hand carries it, so it is not taken for a slip (no re-grasp in the air) and the
    episode succeeds."""
    res = run_metaworld_episode(EpisodeConfig(task="shelf-place", seed=2, camera="corner",
                                              perturb="depth-noise=0.005"))
    assert res.success, [(s["stage"], s["message"]) for s in res.stages]
    assert not [r for r in res.replan_reasons if "slipped" in r], res.replan_reasons
