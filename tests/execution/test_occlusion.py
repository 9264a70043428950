"""Occlusion by the robot from the image alone, and the look-away pose (synthetic images and
real MuJoCo renders; simulator state only to place the scene and score)."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from geomanip.envs.base import CameraIntrinsics, CandidatePart, Observation  # noqa: E402
from geomanip.execution.episode import (  # noqa: E402
    EpisodeConfig,
    close_cached_envs,
    make_env,
    run_metaworld_episode,
)
from geomanip.execution.executor import ExecutorConfig  # noqa: E402
from geomanip.execution.occlusion import (  # noqa: E402
    arm_cover,
    hidden_region,
    look_away_pose,
    robot_occlusion,
)
from geomanip.geometry.pose import Pose  # noqa: E402
from geomanip.perception.backproject import backproject_observation  # noqa: E402


@pytest.fixture(scope="module", autouse=True)
def _close_envs():
    yield
    close_cached_envs()


def _synthetic(robot_depth: float) -> tuple[Observation, np.ndarray]:
    """A 60 x 80 image of a table at 1.5 m, a 10 x 10 px part at 1.4 m, and a robot strip
    at ``robot_depth`` touching the part's right side; returns it and the part's points."""
    K = CameraIntrinsics(fx=100.0, fy=100.0, cx=40.0, cy=30.0, width=80, height=60)
    depth = np.full((60, 80), 1.5, dtype=np.float32)
    seg = np.full((60, 80), -1, dtype=np.int32)
    part = np.zeros((60, 80), dtype=bool)
    part[25:35, 30:40] = True
    depth[part] = 1.4
    seg[part] = 0
    robot = np.zeros((60, 80), dtype=bool)
    robot[20:40, 40:46] = True
    depth[robot] = robot_depth
    obs = Observation(camera="synthetic", rgb=None, depth_m=depth, segmentation=seg,
                      candidates=(CandidatePart(0, "part"),), intrinsics=K,
                      T_world_camera=np.eye(4), ee_pose=Pose(np.eye(3), np.zeros(3)),
                      gripper_opening=1.0, robot_mask=robot)
    return obs, backproject_observation(obs, part)


def test_a_part_bordered_by_the_robot_in_front_is_occluded_and_behind_is_not() -> None:
    """Robot pixels nearer than the part along its border flag it; the same pixels farther
    than the part (the part in front of the arm) do not, nor does a part with no robot near."""
    front, pts = _synthetic(1.0)
    occ = robot_occlusion(front, pts)
    assert occ.occluded and occ.pixels == 100 and occ.robot_front >= 10
    behind, pts_b = _synthetic(1.49)
    assert not robot_occlusion(behind, pts_b).occluded
    no_robot = Observation(**{**front.__dict__, "robot_mask": np.zeros_like(front.robot_mask)})
    assert not robot_occlusion(no_robot, pts).occluded


def _mask_points(obs: Observation, label: str) -> np.ndarray:
    seg = next(c.segment_id for c in obs.candidates if c.label == label)
    return backproject_observation(obs, obs.segmentation == seg)


def test_topview_ball_under_the_arm_is_occluded_the_hoop_is_not_and_looking_away_reveals_it() -> None:
    """From topview at the home pose the arm hides part of the basketball (flagged) and none
    of the hoop (not flagged); at the look-away pose the robot covers fewer pixels of the
    ball's region, the ball shows more pixels and is no longer flagged."""
    env = make_env(EpisodeConfig(task="basketball", seed=1, camera="topview"))
    try:
        env.reset(1)
        obs = env.observe("topview", rgb=False)
        ball = _mask_points(obs, "basketball")
        assert robot_occlusion(obs, ball).occluded
        assert not robot_occlusion(obs, _mask_points(obs, "hooplink")).occluded
        region = hidden_region(obs, ball)
        cfg = ExecutorConfig(camera="topview")
        hand = np.asarray(obs.ee_pose.translation)
        target, predicted, now = look_away_pose(
            obs, region, np.asarray(cfg.robot_shoulder_m), np.asarray(cfg.reach_low_m),
            np.asarray(cfg.reach_high_m), hand)
        assert predicted < now
        env.execute([Pose(obs.ee_pose.rotation, np.array([hand[0], hand[1], target[2]])),
                     Pose(obs.ee_pose.rotation, target)], gripper_closed=False)
        after = env.observe("topview", rgb=False)
        assert int((after.robot_mask & region).sum()) < int((obs.robot_mask & region).sum())
        ball_after = _mask_points(after, "basketball")
        assert len(ball_after) > len(ball)
        assert not robot_occlusion(after, ball_after).occluded
    finally:
        env.close()


def test_the_arm_capsule_covers_what_it_passes_over() -> None:
    """The capsule over a region directly under the hand covers it; moved aside by half a
    metre it covers none of it."""
    obs, pts = _synthetic(1.0)
    region = np.zeros((60, 80), dtype=bool)
    region[25:35, 30:40] = True
    centre = pts.mean(axis=0)
    hand_above = centre - np.array([0.0, 0.0, 0.5])  # camera z is depth: 0.5 m nearer
    shoulder = hand_above + np.array([0.0, -2.0, 0.0])
    assert arm_cover(obs, shoulder, hand_above, region, fingertip_m=0.0, wrist_rise_m=0.0) > 50
    aside = hand_above + np.array([0.5, 0.0, 0.0])
    assert arm_cover(obs, shoulder + np.array([0.5, 0.0, 0.0]), aside, region,
                     fingertip_m=0.0, wrist_rise_m=0.0) == 0


@pytest.mark.parametrize(("task", "seed"), [("basketball", 1), ("shelf-place", 3),
                                            ("handle-press", 1)])
def test_topview_episodes_that_need_the_arm_out_of_the_way_succeed(task: str, seed: int) -> None:
    """Episodes that failed from topview while the arm hid the part (the ball, the cube under
    the hand at rest and in the hand, the handle's grip under the hand) succeed; the first
    look recorded the look-away, and the rest of the account says how each was seen."""
    res = run_metaworld_episode(EpisodeConfig(task=task, seed=seed, camera="topview"))
    assert res.success and not res.error, [(s["stage"], s["message"]) for s in res.stages]
    looks = [rep for rep in res.perception if "look_away" in rep]
    assert looks and looks[0]["arm_cover_px_predicted"] < looks[0]["arm_cover_px_before"]
    assert all(rep["look_away_steps"] <= 80 for rep in looks)
    if task == "shelf-place":
        checks = [so["verify"] for s in res.stages for so in s["solves"] if "verify" in so]
        assert any(c.get("hidden_check") and c["held_by_vision"] for c in checks), checks
    if task == "handle-press":
        why = [r["why"] for rep in res.perception for r in rep.get("remembered", ())]
        assert any("partly hidden by the robot" in w for w in why), why


def test_no_look_away_without_occlusion() -> None:
    """A scene whose first view the arm does not hide costs no look-away steps (the first
    look flags nothing; the button is hidden only later, under the pressing hand)."""
    res = run_metaworld_episode(EpisodeConfig(task="button-press-topdown", seed=3,
                                              camera="corner"))
    assert res.success
    first = [rep for rep in res.perception if str(rep.get("purpose", "")).startswith("first look")]
    assert first and not [rep for rep in first if rep.get("occluded_by_robot")]
    assert not [rep for rep in res.perception if "look_away" in rep]
    assert res.steps - sum(s["steps"] for s in res.stages) == 0
