"""The LIBERO adapter: a 7-DoF Franka Panda with a parallel gripper in robosuite 1.4, one task
of one suite, the benchmark's own init states and success check.

Control: robosuite's operational-space controller in *absolute* mode (``use_delta = False``):
an action is ``(p, r, g)`` with ``p`` the world position of the grip site, ``r`` the axis-angle
of its orientation and ``g`` the gripper command (+1 close, −1 open). :meth:`LiberoEnv.execute`
steers that goal along each segment at most :data:`MAX_STEP_M` / :data:`MAX_TURN_RAD` per
control step (20 Hz) and waits at a waypoint until the grip site is within tolerance.

Frames: ``ee_pose`` is the grip site (``gripper0_grip_site``, between the finger pads) in the
gripper frame of :mod:`geomanip.geometry.pose`: column 2, the approach, is the site's z (from
the hand to the fingertips); column 1, the binormal, is the site's x (the fingers slide along
it); column 0 is the site's −y. :data:`SITE_FROM_GRIPPER` converts (``R_site = R P``).
The environment is built with ``hard_reset=False``: one simulator for the whole life of the
adapter (robosuite otherwise rebuilds its model on every reset).

Sensing (:meth:`LiberoEnv.observe`): one camera (``agentview`` by default; ``frontview``,
``birdview``, ``sideview``, the wrist camera ``robot0_eye_in_hand``), depth and instance
segmentation from one render of the visual geoms (group 1; robosuite's collision geoms are
not drawn), colour from a second render when asked. Candidates are the scene's instances (its
objects and fixtures by their instance names, and the table); parts without an instance of
their own (a drawer, a handle, a knob) are not labelled: perception carves them from the
instance's own cloud. The robot's pixels form ``robot_mask``; ``robot_points`` are its link
surfaces placed by forward kinematics (proprioception).

State is read only by :meth:`success` (the task's own check, after every step) and by
:class:`LiberoGroundTruth` (tests); nothing else here looks at an object's pose.

Reachability: :meth:`reachable` solves inverse kinematics for a gripper pose on the robot's
own MuJoCo model with ``mink`` (joint limits as constraints), from the current joint state.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from geomanip.envs.base import (
    BACKGROUND,
    CandidatePart,
    ExecutionReport,
    Observation,
)
from geomanip.envs.libero_tasks import SETTLE_STEPS, LiberoTask, resolve_task
from geomanip.envs.render import (
    SceneRenderer,
    camera_intrinsics,
    camera_names,
    camera_pose_cv,
    mujoco,
)
from geomanip.envs.robot_model import RobotSurface
from geomanip.envs.vocabulary import SceneVocabulary
from geomanip.errors import EnvError
from geomanip.geometry.pose import Pose

log = logging.getLogger(__name__)

MAX_STEP_M = 0.03
"""The controller's goal moves at most this far per control step (0.6 m/s at 20 Hz) ..."""

MAX_CARRY_STEP_M = 0.02
"""... and this far with the fingers closed (0.4 m/s: a bowl pinched by its wall slips when
swung faster)."""

MAX_TURN_RAD = np.deg2rad(8.0)
"""... and turns at most this much."""

PERCEPTION_CAMERAS = ("agentview", "frontview", "birdview", "sideview", "robot0_eye_in_hand")
"""Cameras perception may use (those the scene has)."""

GRIP_SITE = "gripper0_grip_site"
"""The tracked point: between the finger pads."""

FINGER_JOINTS = ("gripper0_finger_joint1", "gripper0_finger_joint2")
"""The two finger slides (0 … 0.04 m and −0.04 … 0)."""

FINGER_TRAVEL_M = 0.08
"""Distance between the pads' slides at full opening: opening = (q1 − q2) / 0.08."""

EMPTY_CLOSED_OPENING = 0.0125
"""Opening of the empty hand closed (measured: 0.029 after 14 steps, 0.023 after 19, 0.0125 from
35 on)."""

GRASP_MARGIN = 0.0175
"""An opening this far above the empty value (0.03: the pads 2.4 mm apart) means the fingers
stopped on something — a bowl's wall, squeezed, still holds them ≥ 4 mm apart."""

ROBOT_PREFIXES = ("robot0_", "gripper0_", "mount0_")
"""Body-name prefixes of the robot (arm, hand, pedestal)."""

SITE_FROM_GRIPPER = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
"""``R_site = R_gripper · P``: the site's axes in gripper-frame columns (site x = binormal,
site y = −x, site z = approach)."""

TABLE_LABEL = "table"
"""The label of the table's candidate (any arena body whose name contains ``table``)."""

FLOOR_LABEL = "floor"
"""The label of the floor's candidate, in scenes whose objects stand on the floor."""


@dataclass(frozen=True)
class IKResult:
    """An inverse-kinematics solve for one gripper pose.

    Attributes:
        reachable: the pose was reached within tolerance with every joint inside its limits.
        position_error_m: the remaining distance of the grip site, metres.
        rotation_error_deg: the remaining rotation, degrees.
        joints: the arm's 7 joint angles found, radians.
        iterations: solver iterations used.
        limit_margin: the smallest distance of a joint to its limits there, as a fraction of
            that joint's range.
    """

    reachable: bool
    position_error_m: float
    rotation_error_deg: float
    joints: tuple[float, ...]
    iterations: int
    limit_margin: float = 0.0


class LiberoGroundTruth:
    """Simulator state for tests and scoring only — never for the planner or executor."""

    def __init__(self, env: LiberoEnv) -> None:
        self._env = env

    def body_position(self, body: str) -> NDArray[np.float64]:
        model, data = self._env._model, self._env._data
        bid = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body))
        if bid < 0:
            raise EnvError(f"unknown body {body!r}")
        return np.array(data.xpos[bid], dtype=np.float64)

    def instance_position(self, label: str) -> NDArray[np.float64]:
        """The world position of instance ``label``'s main body."""
        return self.body_position(f"{label}_main")

    def objects_of_interest(self) -> tuple[str, ...]:
        """The instances the task's goal names (the benchmark's own bookkeeping)."""
        return tuple(self._env._libero.env.obj_of_interest)

    def segment_geoms(self, segment_id: int) -> tuple[int, ...]:
        return tuple(int(g) for g in np.flatnonzero(self._env._geom_to_segment[:-1] == segment_id))


class LiberoEnv:
    """One LIBERO task behind the :class:`~geomanip.envs.base.EnvAdapter` interface.

    Args:
        task: ``"<suite>/<task number or words>"`` (:func:`~geomanip.envs.libero_tasks.
            resolve_task`) or a resolved :class:`LiberoTask`.
        camera_size: (width, height) of perception images, pixels.
        max_steps: the episode's budget (default: the suite's protocol limit).
        record_video: keep an RGB frame of ``video_camera`` every ``video_every`` steps.
    """

    translation_only = False

    def __init__(
        self,
        task: str | LiberoTask,
        *,
        camera_size: tuple[int, int] = (256, 256),
        max_steps: int | None = None,
        record_video: bool = False,
        video_camera: str = "agentview",
        video_every: int = 4,
    ) -> None:
        self.task = task if isinstance(task, LiberoTask) else resolve_task(task)
        self.name = self.task.key
        self._max_steps = int(max_steps if max_steps is not None else self.task.max_steps)
        if self._max_steps <= 0:
            raise EnvError(f"max_steps must be positive, got {self._max_steps}")
        from libero.libero.envs import OffScreenRenderEnv

        with _quiet():
            self._libero = OffScreenRenderEnv(
                bddl_file_name=str(self.task.bddl_file), camera_names=["agentview"],
                camera_heights=64, camera_widths=64, use_camera_obs=False, hard_reset=False)
        inner = self._libero.env
        self._inner = inner
        self._controller = inner.robots[0].controller
        self._controller.use_delta = False
        self._model: mujoco.MjModel = inner.sim.model._model
        self._data: mujoco.MjData = inner.sim.data._data
        model = self._model
        self.cameras: tuple[str, ...] = tuple(c for c in PERCEPTION_CAMERAS if c in camera_names(model))
        width, height = camera_size
        self._width, self._height = int(width), int(height)
        self._renderer = SceneRenderer(model, self._width, self._height, hidden_geom_groups=(0,))
        self._site = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, GRIP_SITE))
        self._fingers = [int(model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)])
                         for j in FINGER_JOINTS]
        self._arm_joints = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"robot0_joint{i}")
                            for i in range(1, 8)]
        self._labels, self._geom_to_segment, robot_geoms = _segments(model, inner)
        self._robot_geoms = np.array(robot_geoms, dtype=np.int64)
        self._robot_surface: RobotSurface | None = None
        self._record = record_video
        if record_video and video_camera not in camera_names(model):
            raise EnvError(f"unknown video camera {video_camera!r}; valid: {', '.join(camera_names(model))}")
        self._video_camera = video_camera
        self._video_every = max(1, int(video_every))
        self._frames: list[NDArray[np.uint8]] = []
        self._video_renderer: SceneRenderer | None = None
        self._ik: _Ik | None = None
        self._steps = 0
        self._success_seen = False
        self._gripper_closed = False
        self._goal: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
        self._init: int | None = None
        self._closed = False
        self.ground_truth = LiberoGroundTruth(self)
        """Simulator state for tests and scoring only (not for the planner)."""

    # ------------------------------------------------------------------ episode
    def reset(self, seed: int) -> None:
        """Load the benchmark's init state number ``seed`` (0-based) and let objects settle
        for :data:`SETTLE_STEPS` no-op steps (not counted)."""
        self._check_open()
        inits = self.task.init_states()
        if not 0 <= int(seed) < len(inits):
            raise EnvError(f"{self.name} has init states 0..{len(inits) - 1}, got {seed}")
        with _quiet():
            self._libero.reset()
            mujoco.mj_resetData(self._inner.sim.model._model, self._inner.sim.data._data)
            self._libero.set_init_state(inits[int(seed)])
        # One simulator serves every episode (hard_reset=False), so what a fresh one would not
        # carry over is cleared: all of MuJoCo's dynamic state before the init state is loaded,
        # and the gripper model's accumulated command (robosuite sets it only when the model
        # is built), the warm start, applied forces and controls after. Without this an init
        # state's episode depended on the episode before it.
        for robot in self._inner.robots:
            robot.gripper.current_action = np.zeros(robot.gripper.dof)
        data = self._inner.sim.data._data
        data.qacc_warmstart[:] = 0.0
        data.qfrc_applied[:] = 0.0
        data.xfrc_applied[:] = 0.0
        data.ctrl[:] = 0.0
        mujoco.mj_forward(self._inner.sim.model._model, data)
        # robosuite builds a new controller on every reset: switch that one to absolute goals.
        self._controller = self._inner.robots[0].controller
        self._controller.use_delta = False
        self._init = int(seed)
        self._steps = 0
        self._success_seen = False
        self._gripper_closed = False
        self._frames = []
        p, R = self._site_pose()
        self._goal = (p, R)
        for _ in range(SETTLE_STEPS):
            self._raw_step(p, R, -1.0)
        self._goal = self._site_pose()
        if self._record:
            self._record_frame()

    @property
    def seed(self) -> int | None:
        return self._init

    @property
    def steps(self) -> int:
        return self._steps

    @property
    def max_steps(self) -> int:
        return self._max_steps

    @property
    def frames(self) -> tuple[NDArray[np.uint8], ...]:
        return tuple(self._frames)

    def success(self) -> bool:
        return self._success_seen

    def candidate_parts(self) -> tuple[CandidatePart, ...]:
        """Every instance this scene can show (segment id, label), seen or not."""
        return tuple(CandidatePart(i, label) for i, label in enumerate(self._labels))

    def scene_vocabulary(self) -> SceneVocabulary:
        """What this scene's instances are called (:mod:`geomanip.envs.libero_scene`)."""
        from geomanip.envs.libero_scene import libero_vocabulary

        return libero_vocabulary(self._labels, self.candidate_parts())

    def part_lifts(self, label: str) -> bool:
        """Whether instance ``label`` can be lifted: its main body is free (an object, not a
        fixture). Scene knowledge of the model, not state. Raises EnvError when unknown."""
        if label not in self._labels:
            raise EnvError(f"unknown part label {label!r}; valid labels: {', '.join(self._labels)}")
        model = self._model
        bid = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{label}_main"))
        while bid > 0:
            start, count = int(model.body_jntadr[bid]), int(model.body_jntnum[bid])
            if any(int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_FREE)
                   for j in range(start, start + max(count, 0))):
                return True
            bid = int(model.body_parentid[bid])
        return False

    # ------------------------------------------------------------------ sensing
    def observe(self, camera: str = "agentview", *, rgb: bool = True) -> Observation:
        """Depth + instance segmentation of ``camera`` (one render), colour when ``rgb``, and
        proprioception."""
        self._check_episode()
        if camera not in self.cameras:
            raise EnvError(f"camera {camera!r} is not for perception; valid cameras: {', '.join(self.cameras)}")
        model, data = self._model, self._data
        view = self._renderer.render(data, camera, rgb=rgb)
        ids = view.geom_ids
        seg = self._geom_to_segment[np.where(ids >= 0, ids, model.ngeom)].astype(np.int32)
        present = set(np.flatnonzero(np.bincount(seg.ravel() + 1)) - 1)
        candidates = tuple(CandidatePart(i, label) for i, label in enumerate(self._labels) if i in present)
        robot = self.robot_points()
        return Observation(
            camera=camera, rgb=view.rgb, depth_m=view.depth_m, segmentation=seg,
            candidates=candidates,
            intrinsics=camera_intrinsics(model, camera, self._width, self._height),
            T_world_camera=camera_pose_cv(model, data, camera),
            ee_pose=self.ee_pose(), gripper_opening=self.gripper_opening(), step=self._steps,
            robot_mask=np.isin(ids, self._robot_geoms), robot_points=robot[0],
            robot_normals=robot[1],
        )

    def robot_points(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Points on the robot's visual surfaces and their normals, world frame (forward
        kinematics of its joint state; proprioception)."""
        if self._robot_surface is None:
            self._robot_surface = RobotSurface.of(self._model, self._robot_geoms.tolist())
        return self._robot_surface.world_with_normals(np.asarray(self._data.geom_xpos),
                                                      np.asarray(self._data.geom_xmat))

    def ee_pose(self) -> Pose:
        """The gripper pose (gripper frame, see the module docstring)."""
        p, R = self._site_pose()
        return Pose(R @ SITE_FROM_GRIPPER.T, p)

    def gripper_opening(self) -> float:
        """0 (closed) … 1 (open): the fingers' slide distance / 0.08 m."""
        q = self._data.qpos
        return float(np.clip((q[self._fingers[0]] - q[self._fingers[1]]) / FINGER_TRAVEL_M, 0.0, 1.0))

    def joint_positions(self) -> NDArray[np.float64]:
        """The arm's 7 joint angles, radians (proprioception)."""
        return np.array([self._data.qpos[self._model.jnt_qposadr[j]] for j in self._arm_joints])

    def side_directions(self) -> dict[str, tuple[float, float, float]]:
        """What the side words of a program mean in this scene's world, as LIBERO's own
        instructions use them — the view of a person facing the robot across the table (the
        agentview camera's): right is world +y (the image's right), front is world +x (toward
        that person, away from the robot). The robot's base sits at −x facing +x."""
        return {"right": (0.0, 1.0, 0.0), "left": (0.0, -1.0, 0.0),
                "front": (1.0, 0.0, 0.0), "back": (-1.0, 0.0, 0.0)}

    def executor_settings(self) -> dict[str, object]:
        """What the executor must know about this robot and workspace (its
        :class:`~geomanip.execution.executor.ExecutorConfig` fields), from the robot's own
        model at its current joint state — proprioception, no object state: full 6-DoF
        solving, the shoulder (the second link's origin), a reach box in front of the base
        at the height of the surface the base stands on, and look-away heights above it."""
        from geomanip.solver.config import SolverConfig

        model, data = self._model, self._data
        base = np.array(data.xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "robot0_base")])
        shoulder = np.array(data.xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "robot0_link2")])
        z0 = float(base[2])
        return {
            "solver": SolverConfig(translation_only=False),
            "robot_shoulder_m": tuple(float(v) for v in shoulder),
            "reach_low_m": (float(base[0]) + 0.25, -0.45, z0 - 0.02),
            "reach_high_m": (float(base[0]) + 0.95, 0.45, z0 + 0.65),
            "look_away_heights_m": (z0 + 0.30, z0 + 0.40),
            "min_grasp_z_m": z0 - 0.02,
            "arm_radius_m": 0.07,
            "fingertip_depth_m": 0.02,
            "empty_closed_opening": EMPTY_CLOSED_OPENING,
        }

    # ------------------------------------------------------------------ kinematics
    def reachable(self, pose: Pose, *, position_tol_m: float = 0.005,
                  rotation_tol_deg: float = 3.0) -> IKResult:
        """Inverse kinematics (``mink``, joint limits enforced) for the grip site at ``pose``,
        from the current joint state; ``reachable`` when it converged within the tolerances."""
        if self._ik is None:
            self._ik = _Ik(self._model, self._arm_joints)
        site = Pose(np.asarray(pose.rotation) @ SITE_FROM_GRIPPER, np.asarray(pose.translation))
        # the arm's joints only (proprioception); every other joint stays at the model's rest
        q = np.array(self._model.qpos0, dtype=np.float64)
        for j in self._arm_joints:
            a = int(self._model.jnt_qposadr[j])
            q[a] = self._data.qpos[a]
        return self._ik.solve(q, site, position_tol_m, rotation_tol_deg)

    # ------------------------------------------------------------------ acting
    def execute(
        self,
        waypoints: Sequence[Pose],
        *,
        gripper_closed: bool,
        tolerance_m: float = 0.01,
        final_tolerance_m: float | None = None,
        rotation_tolerance_deg: float = 5.0,
        max_steps_per_waypoint: int = 60,
        stall_steps: int = 10,
    ) -> ExecutionReport:
        """Track the grip site through ``waypoints`` (position and rotation).

        The controller's goal is moved towards each waypoint by at most :data:`MAX_STEP_M`
        and :data:`MAX_TURN_RAD` per step; a waypoint is reached when the grip site is within
        ``tolerance_m`` (``final_tolerance_m`` for the last) and ``rotation_tolerance_deg``; it
        is abandoned after ``max_steps_per_waypoint`` steps or when the error has not shrunk by
        1 mm in ``stall_steps`` steps once the goal has arrived (pushing against something).
        Stops at the first step the task's success check passes, and never exceeds the
        budget (``truncated``)."""
        self._check_episode()
        final_tol = tolerance_m if final_tolerance_m is None else final_tolerance_m
        grip = 1.0 if gripper_closed else -1.0
        start = self._steps
        notes: list[str] = []
        errors: list[float] = []
        reached_last = truncated = success_here = False
        if not waypoints:
            return ExecutionReport(0, 0.0, 0.0, True, notes=("no waypoints",))
        assert self._goal is not None
        for index, wp in enumerate(waypoints):
            target_p = np.asarray(wp.translation, dtype=np.float64)
            target_R = np.asarray(wp.rotation, dtype=np.float64) @ SITE_FROM_GRIPPER
            tol = final_tol if index == len(waypoints) - 1 else tolerance_m
            best, best_k, reached, err = np.inf, 0, False, float("nan")
            for k in range(max_steps_per_waypoint):
                if self._steps >= self._max_steps:
                    truncated = True
                    break
                gp, gR = self._goal
                gp = _toward(gp, target_p, MAX_CARRY_STEP_M if gripper_closed else MAX_STEP_M)
                gR = _turn_toward(gR, target_R, MAX_TURN_RAD)
                self._goal = (gp, gR)
                if self._raw_step(gp, gR, grip):
                    success_here = True
                    break
                p, R = self._site_pose()
                err = float(np.linalg.norm(target_p - p))
                ang = _angle_deg(R, target_R)
                if err <= tol and ang <= rotation_tolerance_deg:
                    reached = True
                    break
                arrived = np.allclose(gp, target_p) and _angle_deg(gR, target_R) < 1e-6
                if err < best - 1e-3:
                    best, best_k = err, k
                elif arrived and k - best_k >= stall_steps:
                    notes.append(f"waypoint {index} stalled at {err * 100:.1f} cm")
                    break
            else:
                notes.append(f"waypoint {index} not reached in {max_steps_per_waypoint} steps")
            errors.append(err)
            if success_here:
                notes.append(f"task success at waypoint {index}: stopped there")
                break
            if truncated:
                notes.append(f"step budget of {self._max_steps} ran out at waypoint {index}")
                break
            reached_last = reached and index == len(waypoints) - 1
        p_end = self._site_pose()[0]
        return ExecutionReport(
            steps=self._steps - start,
            final_error_m=float(np.linalg.norm(np.asarray(waypoints[-1].translation) - p_end)),
            max_error_m=max((e for e in errors if np.isfinite(e)), default=0.0),
            reached=reached_last, success_seen=success_here, truncated=truncated,
            notes=tuple(notes))

    def hold(self, steps: int, *, gripper_closed: bool) -> int:
        """Keep the goal where it is for ``steps`` steps (fewer at success or the budget's
        end); returns the steps taken."""
        self._check_episode()
        assert self._goal is not None
        done = 0
        for _ in range(steps):
            if self._steps >= self._max_steps:
                break
            done += 1
            if self._raw_step(*self._goal, 1.0 if gripper_closed else -1.0):
                break
        return done

    def grasp(self, steps: int = 20, *, min_steps: int = 5, settle_tol: float = 0.002) -> bool:
        """Close the fingers holding position; True when they stopped on something (the
        opening settles above :data:`EMPTY_CLOSED_OPENING` + :data:`GRASP_MARGIN`), by
        proprioception only."""
        self._check_episode()
        assert self._goal is not None
        last = self.gripper_opening()
        for k in range(steps):
            if self._steps >= self._max_steps:
                return False
            if self._raw_step(*self._goal, 1.0):
                return self.holding()
            now = self.gripper_opening()
            if k + 1 >= min_steps and abs(now - last) < settle_tol:
                break
            last = now
        return self.holding()

    def holding(self) -> bool:
        """The fingers are commanded closed and stopped apart (proprioception)."""
        return self._gripper_closed and self.gripper_opening() > EMPTY_CLOSED_OPENING + GRASP_MARGIN

    def release(self, steps: int = 6) -> None:
        """Open the fingers holding position."""
        self.hold(steps, gripper_closed=False)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._renderer.close()
        if self._video_renderer is not None:
            self._video_renderer.close()
        with contextlib.suppress(Exception):
            self._libero.close()

    def __enter__(self) -> LiberoEnv:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()

    # ------------------------------------------------------------------ internals
    def _site_pose(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        d = self._data
        return (np.array(d.site_xpos[self._site], dtype=np.float64),
                np.array(d.site_xmat[self._site], dtype=np.float64).reshape(3, 3))

    def _raw_step(self, p: NDArray[np.float64], R: NDArray[np.float64], grip: float) -> bool:
        """One control step towards the absolute goal ``(p, R)``; returns the success check."""
        from scipy.spatial.transform import Rotation

        action = np.concatenate([p, Rotation.from_matrix(R).as_rotvec(), [grip]])
        with _quiet():
            _obs, _r, done, _info = self._libero.step(action)
        counted = self._init is not None and self._goal is not None
        self._gripper_closed = grip > 0
        if counted:
            self._steps += 1
        success = bool(done) or bool(self._inner._check_success())
        self._success_seen |= success
        if self._record and self._steps % self._video_every == 0:
            self._record_frame()
        return success

    def _record_frame(self) -> None:
        if self._video_renderer is None:
            self._video_renderer = SceneRenderer(self._model, 320, 320, hidden_geom_groups=(0,))
        view = self._video_renderer.render(self._data, self._video_camera)
        assert view.rgb is not None
        self._frames.append(np.asarray(view.rgb, dtype=np.uint8))

    def _check_open(self) -> None:
        if self._closed:
            raise EnvError(f"the {self.name} environment is closed; build a new LiberoEnv")

    def _check_episode(self) -> None:
        self._check_open()
        if self._init is None:
            raise EnvError("call reset(init_state) before using the environment")


# --------------------------------------------------------------------------- helpers


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """Silence robosuite/LIBERO's prints to stdout during a call."""
    import io
    import sys

    saved = sys.stdout
    sys.stdout = io.StringIO()
    try:
        yield
    finally:
        sys.stdout = saved


def _segments(model: mujoco.MjModel, inner: object) -> tuple[tuple[str, ...], NDArray[np.int32], list[int]]:
    """(labels, geom → segment id lookup with a trailing BACKGROUND slot, robot geoms).

    An instance's geoms are those of bodies named ``<instance>_…`` (the scene's objects and
    fixtures, longest name first so ``plate_1`` never takes ``plate_10``'s); the table's are the
    ``table`` body's; the robot's are those of the robot, gripper and mount bodies."""
    instances = sorted(set(getattr(inner, "objects_dict", {})) | set(getattr(inner, "fixtures_dict", {})))
    by_len = sorted(instances, key=len, reverse=True)
    bodies = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.geom_bodyid[g])) or ""
              for g in range(model.ngeom)]
    geoms = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in range(model.ngeom)]

    def is_table(g: int) -> bool:
        return "table" in bodies[g] and not any(bodies[g].startswith(n) for n in instances)

    has_table = any(is_table(g) for g in range(model.ngeom))
    labels = tuple(instances) + (TABLE_LABEL if has_table else FLOOR_LABEL,)
    support = len(labels) - 1
    lookup = np.full(model.ngeom + 1, BACKGROUND, dtype=np.int32)
    robot: list[int] = []
    for g in range(model.ngeom):
        body = bodies[g]
        if body.startswith(ROBOT_PREFIXES):
            if int(model.geom_group[g]) != 0:
                robot.append(g)
            continue
        if (has_table and is_table(g)) or (not has_table and geoms[g] == "floor"):
            lookup[g] = support
            continue
        for name in by_len:
            if body == name or body.startswith(name + "_"):
                lookup[g] = labels.index(name)
                break
    return labels, lookup, robot


def _toward(p: NDArray[np.float64], q: NDArray[np.float64], step: float) -> NDArray[np.float64]:
    d = q - p
    n = float(np.linalg.norm(d))
    return q.copy() if n <= step else p + d * (step / n)


def _turn_toward(R: NDArray[np.float64], Q: NDArray[np.float64], step: float) -> NDArray[np.float64]:
    from scipy.spatial.transform import Rotation

    rel = Rotation.from_matrix(Q @ R.T).as_rotvec()
    ang = float(np.linalg.norm(rel))
    if ang <= step:
        return Q.copy()
    return Rotation.from_rotvec(rel * (step / ang)).as_matrix() @ R


def _angle_deg(R: NDArray[np.float64], Q: NDArray[np.float64]) -> float:
    c = (float(np.trace(R.T @ Q)) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


class _Ik:
    """``mink`` differential IK on the scene's model, moving only the arm's joints.

    From the given joint state first, then — when that does not converge (a local minimum
    near a joint limit) — from the arm's rest posture (the model's ``qpos0``). The result's
    ``limit_margin`` is the smallest distance of a joint to its limits, as a fraction of the
    joint's range (0: at a limit; the executor prefers poses with room)."""

    def __init__(self, model: mujoco.MjModel, arm_joints: Sequence[int]) -> None:
        import mink

        self.mink = mink
        self.model = model
        self.config = mink.Configuration(model)
        self.task = mink.FrameTask(GRIP_SITE, "site", position_cost=1.0, orientation_cost=0.3,
                                   lm_damping=1e-3)
        self.limits = [mink.ConfigurationLimit(model)]
        self.arm_joints = [int(j) for j in arm_joints]
        self.arm_qpos = np.array([int(model.jnt_qposadr[j]) for j in self.arm_joints])
        self.arm_dofs = np.array([int(model.jnt_dofadr[j]) for j in self.arm_joints])
        self.others = np.setdiff1d(np.arange(model.nv), self.arm_dofs)
        self.low = np.array([model.jnt_range[j][0] for j in self.arm_joints])
        self.high = np.array([model.jnt_range[j][1] for j in self.arm_joints])
        self.limited = np.array([bool(model.jnt_limited[j]) for j in self.arm_joints])

    def solve(self, qpos: NDArray[np.float64], pose: Pose, pos_tol: float, rot_tol_deg: float,
              iterations: int = 60, dt: float = 0.2) -> IKResult:
        first = self._from(qpos, pose, pos_tol, rot_tol_deg, iterations, dt)
        if first.reachable:
            return first
        rest = np.array(qpos, dtype=np.float64)
        rest[self.arm_qpos] = np.asarray(self.model.qpos0)[self.arm_qpos]
        second = self._from(rest, pose, pos_tol, rot_tol_deg, iterations, dt)
        return second if second.reachable else first

    def _from(self, qpos: NDArray[np.float64], pose: Pose, pos_tol: float, rot_tol_deg: float,
              iterations: int, dt: float) -> IKResult:
        mink = self.mink
        cfg = self.config
        cfg.update(qpos)
        target = mink.SE3.from_rotation_and_translation(
            mink.SO3.from_matrix(np.asarray(pose.rotation)), np.asarray(pose.translation))
        self.task.set_target(target)
        err_p, err_r, used = np.inf, np.inf, 0
        for used in range(1, iterations + 1):  # noqa: B007 - the count is reported
            v = mink.solve_ik(cfg, [self.task], dt, solver="daqp", damping=1e-3,
                              limits=self.limits)
            v[self.others] = 0.0
            cfg.integrate_inplace(v, dt)
            T = cfg.get_transform_frame_to_world(GRIP_SITE, "site")
            err_p = float(np.linalg.norm(T.translation() - np.asarray(pose.translation)))
            err_r = _angle_deg(T.rotation().as_matrix(), np.asarray(pose.rotation))
            if err_p <= pos_tol and err_r <= rot_tol_deg:
                break
        q = np.asarray(cfg.q)[self.arm_qpos]
        span = np.where(self.limited, self.high - self.low, np.inf)
        room = np.where(self.limited, np.minimum(q - self.low, self.high - q) / span, 1.0)
        inside = bool(np.all(room >= -1e-6))
        return IKResult(reachable=bool(err_p <= pos_tol and err_r <= rot_tol_deg and inside),
                        position_error_m=err_p, rotation_error_deg=err_r,
                        joints=tuple(float(v) for v in q), iterations=used,
                        limit_margin=float(np.min(room)))
