"""Drawers, handles and the stove's knob carved from the cabinet's and the stove's own clouds
(geomanip.perception.articulated_parts), checked against the simulator's geoms (ground truth,
read here only), and one short LIBERO episode per family (drawer, knob)."""

from __future__ import annotations

from collections.abc import Iterator

import mujoco
import numpy as np
import pytest

from geomanip.envs.libero import LiberoEnv
from geomanip.execution.libero_episode import LiberoEpisodeConfig, run_libero_episode
from geomanip.perception.articulated_parts import articulated_part, carve_articulated
from geomanip.perception.backproject import backproject_observation

pytestmark = pytest.mark.slow

# the handle meshes of the wooden cabinet's top, middle and bottom drawers, and the knob's
HANDLE_GEOMS = {"top": "g17", "middle": "g28", "bottom": "g39"}
KNOB_GEOM = "g4"


@pytest.fixture(scope="module")
def goal_env() -> Iterator[LiberoEnv]:
    env = LiberoEnv("libero_goal/0", camera_size=(256, 256))
    yield env
    env.close()


def _geom(env: LiberoEnv, name: str) -> np.ndarray:
    model, data = env._model, env._data  # ground truth for the test only
    gid = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name))
    assert gid >= 0, name
    return np.array(data.geom_xpos[gid])


def _carve(env: LiberoEnv, label: str, part: str) -> np.ndarray:
    obs = env.observe("agentview", rgb=False)
    sid = next(c.segment_id for c in obs.candidates if c.label == label)
    out = carve_articulated(label, part, obs.segmentation == sid, obs)
    assert out is not None
    return backproject_observation(obs, out[0])


def test_part_words() -> None:
    assert articulated_part("wooden_cabinet", "handle of middle drawer of cabinet") == ("handle", 1)
    assert articulated_part("white_cabinet", "body of bottom drawer") == ("drawer", 0)
    assert articulated_part("flat_stove", "knob of stove") == ("knob", None)
    assert articulated_part("flat_stove", "burner of stove") is None
    assert articulated_part("wooden_cabinet", "top surface of cabinet") is None


@pytest.mark.parametrize("init", [0, 3, 7])
def test_handles_and_drawers_match_the_cabinet(goal_env: LiberoEnv, init: int) -> None:
    goal_env.reset(init)
    centres = {}
    for drawer, geom in HANDLE_GEOMS.items():
        pts = _carve(goal_env, "wooden_cabinet_1", f"handle of {drawer} drawer of cabinet")
        assert len(pts) >= 30, drawer
        centres[drawer] = pts.mean(axis=0)
        truth = _geom(goal_env, f"wooden_cabinet_1_{geom}")
        assert np.linalg.norm(centres[drawer] - truth) < 0.02, (drawer, centres[drawer], truth)
    # drawers are ordered by height and their panels lie between the handles' heights
    assert centres["bottom"][2] < centres["middle"][2] < centres["top"][2]
    middle = _carve(goal_env, "wooden_cabinet_1", "middle drawer of cabinet")
    assert len(middle) >= 30
    assert centres["bottom"][2] < float(np.median(middle[:, 2])) < centres["top"][2]


@pytest.mark.parametrize("init", [0, 5])
def test_knob_matches_the_stove(goal_env: LiberoEnv, init: int) -> None:
    goal_env.reset(init)
    pts = _carve(goal_env, "flat_stove_1", "knob of stove")
    assert len(pts) >= 30
    truth = _geom(goal_env, f"flat_stove_1_{KNOB_GEOM}")
    # the camera sees the knob's top: compare across the table, and its height above the mesh's centre
    assert np.linalg.norm(pts.mean(axis=0)[:2] - truth[:2]) < 0.02
    assert 0.0 < pts.mean(axis=0)[2] - truth[2] < 0.04


@pytest.mark.parametrize("task", ["libero_goal/0", "libero_goal/7"])
def test_articulated_episode_succeeds(task: str) -> None:
    r = run_libero_episode(LiberoEpisodeConfig(task=task, init=0))
    assert r.success, [(s["stage"], s["ok"], s["message"]) for s in r.stages]
