"""The LIBERO adapter against the simulator's ground truth, its 6-DoF control and inverse
kinematics, the camera-only rule, and whole episodes of the one executor on a 6-DoF robot."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from geomanip.envs.libero import LiberoEnv
from geomanip.envs.libero_tasks import resolve_task, step_limit, suite_tasks
from geomanip.envs.robot_model import RobotSurface
from geomanip.errors import ConfigError, EnvError
from geomanip.execution.libero_episode import LiberoEpisodeConfig, run_libero_episode
from geomanip.geometry.pose import Pose
from geomanip.perception.backproject import backproject_observation as back_project
from geomanip.program.text import parse_program

pytestmark = pytest.mark.slow

BOWL_ON_PLATE = """\
- "put the bowl on the plate":
  - "grasp the bowl" stage: (stage 1)
    - <"grasp", "the rim of the black bowl">
  - "lift the bowl" stage: (stage 2)
    - <"sub-goal constraints", "the center of the black bowl", "the center of the plate", "the center of the black bowl is above the center of the plate by 15 cm">
  - "lower the bowl onto the plate" stage: (stage 3)
    - <"sub-goal constraints", "the center of the black bowl", "the center of the plate", "the center of the black bowl is directly above the center of the plate by 4 cm">
  - "release the bowl" stage: (stage 4)
    - <"release">
"""

OUT_OF_REACH = """\
- "reach for the sky":
  - "rise far above the plate" stage: (stage 1)
    - <"sub-goal constraints", "the center of the gripper of the robot", "the center of the plate", "the center of the gripper of the robot is directly above the center of the plate by 150 cm">
"""


@pytest.fixture(scope="module")
def goal_env() -> Iterator[LiberoEnv]:
    env = LiberoEnv("libero_goal/put the bowl on the plate")
    yield env
    env.close()


def test_tasks_by_number_and_words() -> None:
    assert resolve_task("libero_goal/7").language == "turn on the stove"
    assert resolve_task("libero_goal/turn on the stove").index == 7
    assert len(suite_tasks("libero_spatial")) == 10
    assert step_limit("libero_spatial") == 220 and step_limit("libero_10") == 520
    assert step_limit("libero_goal_swap") == 300
    with pytest.raises(ConfigError, match="valid suites"):
        resolve_task("libero_nope/1")
    with pytest.raises(ConfigError, match="tasks 0..9"):
        resolve_task("libero_goal/12")
    with pytest.raises(ConfigError, match="no task matches"):
        resolve_task("libero_goal/juggle three oranges")


def test_clouds_match_the_simulators_surfaces(goal_env: LiberoEnv) -> None:
    """Every instance's back-projected points lie on that instance's own visual surfaces
    (sampled from the model at the simulator's poses: ground truth, read in the test only)."""
    env = goal_env
    env.reset(0)
    obs = env.observe("agentview", rgb=False)
    model, data = env._model, env._data
    checked = 0
    for cand in obs.candidates:
        mask = obs.segmentation == cand.segment_id
        if mask.sum() < 50 or cand.label == "table":
            continue
        pts = back_project(obs, mask)
        geoms = [g for g in env.ground_truth.segment_geoms(cand.segment_id)
                 if int(model.geom_group[g]) != 0]
        surf = RobotSurface.of(model, geoms, spacing_m=0.004).world(
            np.asarray(data.geom_xpos), np.asarray(data.geom_xmat))
        from scipy.spatial import cKDTree

        d, _ = cKDTree(surf).query(pts)
        assert np.median(d) < 0.004, (cand.label, float(np.median(d)))
        checked += 1
    assert checked >= 4
    # the robot's pixels carry the robot's model: it lies where the camera sees it
    rob = back_project(obs, np.asarray(obs.robot_mask))
    from scipy.spatial import cKDTree

    d, _ = cKDTree(np.asarray(obs.robot_points)).query(rob)
    assert np.median(d) < 0.01


def test_six_dof_pose_is_tracked(goal_env: LiberoEnv) -> None:
    env = goal_env
    env.reset(1)
    start = env.ee_pose()
    turn = Rotation.from_euler("z", 60, degrees=True).as_matrix() @ np.asarray(start.rotation)
    target = Pose(turn, np.asarray(start.translation) + np.array([0.05, -0.08, -0.12]))
    rep = env.execute([target], gripper_closed=False, final_tolerance_m=0.005)
    assert rep.reached, rep.notes
    now = env.ee_pose()
    assert np.linalg.norm(np.asarray(now.translation) - target.translation) < 0.006
    angle = np.degrees(Rotation.from_matrix(np.asarray(now.rotation).T @ turn).magnitude())
    assert angle < 5.0
    # the binormal is the axis the fingers close along: the pads lie on it, either side
    bid = [mujoco.mj_name2id(env._model, mujoco.mjtObj.mjOBJ_BODY, b)
           for b in ("gripper0_finger_joint1_tip", "gripper0_finger_joint2_tip")]
    tips = np.asarray(env._data.xpos)[bid] - np.asarray(now.translation)
    along = tips @ np.asarray(now.rotation)[:, 1]
    assert along[0] * along[1] < 0 and np.all(np.abs(along) > 0.01)


def test_inverse_kinematics_accepts_near_and_rejects_far(goal_env: LiberoEnv) -> None:
    env = goal_env
    env.reset(0)
    pose = env.ee_pose()
    near = env.reachable(Pose(np.asarray(pose.rotation), np.asarray(pose.translation) + [0.1, 0.1, -0.15]))
    assert near.reachable and near.position_error_m < 0.005
    far = env.reachable(Pose(np.asarray(pose.rotation), np.asarray(pose.translation) + [1.2, 0.0, 0.0]))
    assert not far.reachable and far.position_error_m > 0.3


def test_pick_and_place_episode_succeeds(goal_env: LiberoEnv) -> None:
    """The one executor drives the 6-DoF arm: a rim grasp turned to the bowl, IK-checked,
    carried and placed; LIBERO's own success check (scoring only)."""
    cfg = LiberoEpisodeConfig(task="libero_goal/8", init=2)
    result = run_libero_episode(cfg, program=parse_program(BOWL_ON_PLATE), program_text=BOWL_ON_PLATE,
                                env=goal_env)
    assert result.error == "", result.error
    assert result.success, result.bench_row()["message"]
    grasp = result.stages[0]["solves"][-1]
    assert grasp["grasp_pose"]["kind"] in {"rim", "body"}
    assert result.steps <= resolve_task("libero_goal/8").max_steps


def test_an_unreachable_pose_is_replanned_not_sent(goal_env: LiberoEnv) -> None:
    cfg = LiberoEpisodeConfig(task="libero_goal/8", init=0, max_replans=2)
    result = run_libero_episode(cfg, program=parse_program(OUT_OF_REACH), program_text=OUT_OF_REACH,
                                env=goal_env)
    assert not result.success
    assert result.stages, "the stage never ran"
    assert all("reach" in s["message"] for s in result.stages), [s["message"] for s in result.stages]
    assert all(s["tracking"] == [] for s in result.stages)  # nothing was sent
    assert result.replans >= 1


def test_bad_init_and_camera_are_refused(goal_env: LiberoEnv) -> None:
    with pytest.raises(EnvError, match="init states 0..49"):
        goal_env.reset(50)
    goal_env.reset(0)
    with pytest.raises(EnvError, match="valid cameras"):
        goal_env.observe("ceiling")


class _Leak(Exception):
    pass


ALLOWED = frozenset({
    "name", "cameras", "translation_only", "reset", "observe", "execute", "grasp", "release",
    "close", "steps", "max_steps", "success", "ee_pose", "gripper_opening", "hold", "holding",
    "candidate_parts", "part_lifts", "frames",
    # the robot's own kinematics and what the adapter declares about it and the scene's words
    "reachable", "executor_settings", "scene_vocabulary", "side_directions",
})


class _CameraOnly:
    def __init__(self, env: Any) -> None:
        object.__setattr__(self, "_env", env)

    def __getattr__(self, name: str) -> Any:
        if name not in ALLOWED:
            raise _Leak(f"the pipeline asked the LIBERO adapter for {name!r}")
        return getattr(object.__getattribute__(self, "_env"), name)


def test_episode_through_a_camera_only_proxy(goal_env: LiberoEnv) -> None:
    cfg = LiberoEpisodeConfig(task="libero_goal/8", init=3)
    result = run_libero_episode(cfg, program=parse_program(BOWL_ON_PLATE), program_text=BOWL_ON_PLATE,
                                env=_CameraOnly(goal_env))
    assert result.error == "", result.error
    assert result.success


def test_only_scoring_and_proprioception_read_state() -> None:
    """In the adapter, object state is read only by the ground-truth class; the adapter's own
    reads are the robot's (grip site, fingers, arm joints, links) and the success check."""
    import ast

    from geomanip.envs import libero

    state = {"xpos", "xmat", "xquat", "geom_xpos", "geom_xmat", "qpos", "qvel", "contact",
             "ncon", "site_xpos", "site_xmat", "obj_of_interest", "objects_dict"}
    allowed = {
        "LiberoGroundTruth.body_position", "LiberoGroundTruth.objects_of_interest",
        "LiberoEnv._site_pose", "LiberoEnv.gripper_opening", "LiberoEnv.joint_positions",
        "LiberoEnv.robot_points", "LiberoEnv.executor_settings", "LiberoEnv.reachable",
        "_Ik.solve",  # the IK's own configuration (arm joints only, set from proprioception)
        "_segments",  # which geoms belong to which instance (names, not poses)
    }
    with open(str(libero.__file__), encoding="utf-8") as fh:
        tree = ast.parse(fh.read())
    found: set[str] = set()

    def visit(node: ast.AST, where: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.ClassDef):
                visit(child, child.name)
            elif isinstance(child, ast.FunctionDef):
                name = f"{where}.{child.name}" if where else child.name
                if any(isinstance(n, ast.Attribute) and n.attr in state for n in ast.walk(child)):
                    found.add(name)
            else:
                visit(child, where)

    visit(tree, "")
    assert found <= allowed, sorted(found - allowed)
