"""The cameras are the only source of object geometry: an episode runs through a proxy that
exposes observations (RGB-D, segmentation, intrinsics, extrinsics, the robot's own mask and
model) and proprioception only, and raises on anything else (isolated renders, contact lists,
body poses, the simulator itself)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from geomanip.envs.base import Observation
from geomanip.errors import GeomanipError
from geomanip.execution.episode import EpisodeConfig, make_env, run_metaworld_episode

ALLOWED = frozenset({
    # the interface
    "name", "cameras", "translation_only", "reset", "observe", "execute", "grasp", "release",
    "close", "steps", "max_steps",
    # scoring only: read by the episode to stop at success and to record it
    "success",
    # proprioception and acting; the robot's own reachable box (its kinematic limits)
    "ee_pose", "gripper_opening", "hold", "holding", "reach_box",
    # scene knowledge that is no state: the segmenter's label set, and whether an object
    # category can be lifted at all (hinged and fixed objects cannot)
    "candidate_parts", "part_lifts",
    # what the adapter declares: its scene's words and its robot (action space, reach, IK)
    "scene_vocabulary", "executor_settings", "reachable",
    # display frames for a video (never read by perception)
    "frames",
})


class LeakError(GeomanipError):
    """Something other than observations and proprioception was asked for."""


class CameraOnlyEnv:
    """Forwards only :data:`ALLOWED`; every other attribute raises :class:`LeakError` (not an
    ``AttributeError``: a ``getattr(env, name, None)`` probe must not swallow it)."""

    def __init__(self, env: Any) -> None:
        object.__setattr__(self, "_env", env)
        object.__setattr__(self, "asked", set())

    def __getattr__(self, name: str) -> Any:
        if name not in ALLOWED:
            raise LeakError(f"the pipeline asked the environment for {name!r}, which is neither "
                            "an observation nor proprioception")
        self.asked.add(name)
        return getattr(object.__getattribute__(self, "_env"), name)

    def __setattr__(self, name: str, value: Any) -> None:
        raise LeakError(f"the pipeline tried to set {name!r} on the environment")


def test_the_proxy_refuses_state() -> None:
    """The proxy itself: the simulator, its ground truth and isolated renders are refused."""
    env = make_env(EpisodeConfig(task="button-press", seed=0))
    proxy = CameraOnlyEnv(env)
    try:
        for name in ("_mw", "ground_truth", "isolated_view", "_pads_touch_same_object",
                     "_renderer"):
            with pytest.raises(LeakError, match=name):
                getattr(proxy, name)
        with pytest.raises(LeakError):
            getattr(proxy, "ground_truth", None)  # a probe does not swallow it
    finally:
        env.close()


@pytest.mark.parametrize("task,camera", [
    ("basketball", "corner"), ("shelf-place", "corner2"), ("assembly", "corner3"),
    ("door-open", "corner2"), ("hammer", "corner"), ("faucet-open", "corner3"),
])
def test_episode_succeeds_through_a_camera_only_proxy(task: str, camera: str) -> None:
    """A whole episode, from the library program to the task's success flag, through the
    proxy: nothing but observations and proprioception was needed."""
    config = EpisodeConfig(task=task, seed=0, camera=camera)
    env = make_env(config)
    proxy = CameraOnlyEnv(env)
    seen: list[Observation] = []
    try:
        original = env.observe

        def observe(cam: str, **kw: Any) -> Observation:
            obs = original(cam, **kw)
            seen.append(obs)
            return obs

        env.observe = observe
        result = run_metaworld_episode(config, env=proxy)  # type: ignore[arg-type]
    finally:
        env.close()
    assert result.error == "", result.error
    assert result.success, result.bench_row()["message"]
    assert seen, "the episode never looked"
    assert proxy.asked <= ALLOWED
    # every observation carried the robot's own mask and model (for self-calibration)
    assert all(o.robot_mask is not None and o.robot_points is not None for o in seen)
    assert all(np.asarray(o.robot_mask).any() for o in seen)


STATE_ATTRIBUTES = frozenset({"xpos", "xmat", "xquat", "geom_xpos", "geom_xmat", "qpos", "qvel",
                              "contact", "ncon", "_get_pos_objects", "_target_pos", "site_xpos"})
"""Simulator state an adapter could read to place or detect objects."""

STATE_READERS = frozenset({
    "MetaWorldGroundTruth.body_position", "MetaWorldGroundTruth.object_positions",
    "MetaWorldGroundTruth.geom_position", "MetaWorldGroundTruth.goal_position",
    "MetaWorldGroundTruth.hand_position",  # scoring and tests only
    "MetaWorldEnv._centre",  # the hand: proprioception
    "MetaWorldEnv.robot_points",  # the robot's own links (forward kinematics)
})


def _state_reads(path: str) -> set[str]:
    import ast

    with open(path, encoding="utf-8") as fh:
        tree = ast.parse(fh.read())
    found: set[str] = set()

    def visit(node: ast.AST, where: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.ClassDef):
                visit(child, child.name)
            elif isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                name = f"{where}.{child.name}" if where else child.name
                if any(isinstance(n, ast.Attribute) and n.attr in STATE_ATTRIBUTES
                       for n in ast.walk(child)):
                    found.add(name)
            else:
                visit(child, where)

    visit(tree, "")
    return found


def test_only_scoring_and_proprioception_read_simulator_state() -> None:
    """In the MetaWorld adapter, object poses, contacts and the goal are read only by the
    ground-truth class (scoring, tests); the adapter's own reads are the hand and the robot's
    links. A new reader (a carve placed by a body pose, a contact-list grasp check) fails
    here until it is justified."""
    from geomanip.envs import metaworld

    assert metaworld.__file__ is not None
    readers = _state_reads(metaworld.__file__)
    assert readers <= STATE_READERS, sorted(readers - STATE_READERS)


def test_no_part_is_rendered_alone() -> None:
    """No source file asks for a render of some geoms alone (it would see through whatever
    hides them): no ``isolated_view``, no ``only_geoms=`` outside the renderer itself."""
    from pathlib import Path

    import geomanip

    root = Path(geomanip.__file__).parent
    offenders = []
    for path in root.rglob("*.py"):
        text = path.read_text(encoding="utf-8")
        if "isolated_view" in text or ("only_geoms=" in text and path.name != "render.py"):
            offenders.append(str(path.relative_to(root)))
    assert not offenders, offenders
