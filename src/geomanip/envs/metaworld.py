"""The MetaWorld (v3) environment adapter.

MetaWorld moves the Sawyer gripper by position only: an action ``a ∈ [−1, 1]⁴`` moves the
mocap target by ``0.01 · a[:3]`` metres and ``a[3] = +1`` closes the fingers, ``−1`` opens them.
The hand follows the mocap through a weld constraint, with lag and some ringing.

Frames and conventions:

* ``ee_pose.translation`` is the gripper centre: the hand body (``obs[0:3]``), which is the
  centre of the finger pads — each pad spans ±4.5 cm vertically about it, so the fingertips
  (MetaWorld's ``tcp_center``) are :data:`FINGERTIP_DEPTH_M` below it.
  :meth:`MetaWorldEnv.execute` tracks this point.
* ``ee_pose.rotation`` is fixed, :data:`GRIPPER_ROTATION`: approach (column 2) = −z world
  (fingers point down), binormal (column 1) = +y world (the pads close along y).
* ``gripper_opening`` is MetaWorld's ``obs[3]``: the pad distance / 0.1 m, clipped to [0, 1].

Layouts: ``reset(seed)`` re-seeds the environment's generator and draws a fresh layout from
it (``_freeze_rand_vec = False``, ``seeded_rand_vec = True``), so a seed always gives the same
layout and the same actions give bit-identical trajectories. The goal is hidden from the
observation vector (partially observable, as the benchmark).
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray

from geomanip.envs.base import (
    BACKGROUND,
    CandidatePart,
    CarveSpec,
    ExecutionReport,
    Observation,
)
from geomanip.envs.metaworld_scene import SCENES, SceneSpec
from geomanip.envs.render import (
    RenderedView,
    SceneRenderer,
    camera_intrinsics,
    camera_names,
    camera_pose_cv,
    mujoco,
    upright,
)
from geomanip.envs.robot_model import RobotSurface
from geomanip.envs.vocabulary import SceneVocabulary
from geomanip.errors import EnvError
from geomanip.geometry.pose import Pose

logger = logging.getLogger(__name__)

TASKS: Mapping[str, str] = MappingProxyType({name: f"{name}-v3" for name in SCENES})
"""Short task name → MetaWorld environment name."""

GRIPPER_ROTATION = np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])
"""The fixed gripper rotation: columns (x, binormal = +y, approach = −z) in world."""

FINGERTIP_DEPTH_M = 0.045
"""The fingertips are this far below the gripper centre (along the approach, −z)."""

ACTION_SCALE_M = 0.01
"""Mocap displacement per unit action per step, metres."""

EMPTY_CLOSED_OPENING = 0.29
"""``gripper_opening`` after closing on nothing for ~20 steps (measured: 0.288–0.297)."""

GRASP_MARGIN = 0.05
"""A closed gripper whose opening exceeds the empty value by this much holds something
(0.05 = 5 mm of extra pad distance). Measured settled openings on the graspable objects of
the 11 tasks: basketball 0.63, hammer handle 0.50, assembly ring handle 0.48; the shelf-place
cube 0.297 (not felt: see :meth:`MetaWorldEnv.grasp`)."""

GRASP_SETTLE_TOL = 0.01
"""The opening has settled when it changes by less than this per step (0.01 = 1 mm)."""

BIAS_LIMIT_M = 0.08
"""Largest integral correction of the mocap target per axis, metres (the hand lags the mocap
by up to ~5 cm where the arm is near full reach)."""

PERCEPTION_CAMERAS = ("corner", "corner2", "corner3", "corner4", "topview")
"""Cameras for perception (``behindGripper`` sits inside the arm; ``gripperPOV`` moves)."""


@dataclass(frozen=True)
class _PartGeoms:
    segment_id: int
    label: str
    geom_ids: tuple[int, ...]
    body: int = 0
    carve_from: int | None = None
    region: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    support: int | None = None


def _visual_geoms(model: mujoco.MjModel, body_id: int) -> list[int]:
    """Geoms of one body that render with the default groups (0–2, alpha > 0)."""
    start, count = int(model.body_geomadr[body_id]), int(model.body_geomnum[body_id])
    if start < 0:
        return []
    return [
        g
        for g in range(start, start + count)
        if int(model.geom_group[g]) <= 2 and float(model.geom_rgba[g][3]) > 0.0
    ]


def _geom_key_names(model: mujoco.MjModel, g: int) -> set[str]:
    names = set()
    gname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
    if gname:
        names.add(gname)
    if int(model.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_MESH):
        mname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_MESH, int(model.geom_dataid[g]))
        if mname:
            names.add(mname)
    return names


def _body_id(model: mujoco.MjModel, name: str) -> int:
    bid = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name))
    if bid < 0:
        raise EnvError(f"scene spec names body {name!r}, which the model does not have")
    return bid


def _subtree(model: mujoco.MjModel, root: int) -> list[int]:
    out = [root]
    for b in range(root + 1, model.nbody):
        if int(model.body_parentid[b]) in out:
            out.append(b)
    return out


def resolve_parts(model: mujoco.MjModel, spec: SceneSpec) -> tuple[_PartGeoms, ...]:
    """Map each :class:`ScenePart` of ``spec`` to its visual geom ids (segment id = index)."""
    resolved: list[_PartGeoms] = []
    claimed: dict[int, set[int]] = {}
    for part in spec.parts:
        if part.meshes:
            bid = _body_id(model, part.body)
            claimed.setdefault(bid, set())
            for g in _visual_geoms(model, bid):
                if _geom_key_names(model, g) & set(part.meshes):
                    claimed[bid].add(g)
    for index, part in enumerate(spec.parts):
        bid = _body_id(model, part.body)
        if part.carve_from is not None:
            source = next((p for p in resolved if p.label == part.carve_from), None)
            if source is None or part.region is None:
                raise EnvError(f"part {part.label!r} carves from {part.carve_from!r}, which is not an earlier part")
            resolved.append(_PartGeoms(index, part.label, source.geom_ids, bid, source.segment_id, part.region))
            continue
        if part.subtree:
            geoms = [g for b in _subtree(model, bid) for g in _visual_geoms(model, b)]
        elif part.meshes:
            geoms = [g for g in _visual_geoms(model, bid) if _geom_key_names(model, g) & set(part.meshes)]
            if part.rest:
                geoms += [g for g in _visual_geoms(model, bid) if g not in claimed.get(bid, set())]
        elif part.rest:
            geoms = [g for g in _visual_geoms(model, bid) if g not in claimed.get(bid, set())]
        else:
            geoms = _visual_geoms(model, bid)
        if not geoms:
            raise EnvError(f"scene part {part.label!r} (body {part.body!r}) selects no visual geom")
        resolved.append(_PartGeoms(index, part.label, tuple(sorted(set(geoms))), bid))
    return tuple(_with_support(resolved, spec))


def _with_support(resolved: list[_PartGeoms], spec: SceneSpec) -> list[_PartGeoms]:
    """Set each carved part's ``support`` to the segment id of its ScenePart's support label."""
    by_label = {p.label: p.segment_id for p in resolved}
    out = []
    for geoms, part in zip(resolved, spec.parts, strict=True):
        if part.support is not None:
            if part.support not in by_label:
                raise EnvError(
                    f"part {part.label!r} stands on {part.support!r}, which is not a part; "
                    f"valid parts: {', '.join(by_label)}"
                )
            geoms = replace(geoms, support=by_label[part.support])
        out.append(geoms)
    return out


class MetaWorldGroundTruth:
    """Simulator state, for TESTS AND SCORING ONLY — never for the planner or perception.

    Read-only views of where things really are, to check what perception back-projected.
    """

    def __init__(self, env: MetaWorldEnv) -> None:
        self._env = env

    def body_position(self, body: str) -> NDArray[np.float64]:
        """World position of a body's origin (not necessarily the object's centre)."""
        data = self._env._mw.data
        return np.array(data.xpos[_body_id(self._env._mw.model, body)], dtype=np.float64)

    def object_positions(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """MetaWorld's ``obs[4:7]`` and ``obs[11:14]`` (first and second object)."""
        pos = np.asarray(self._env._mw._get_pos_objects(), dtype=np.float64)
        second = pos[3:6] if pos.size >= 6 else np.zeros(3)
        return pos[0:3].copy(), np.array(second, copy=True)

    def geom_position(self, label: str) -> NDArray[np.float64]:
        """Mean world position of the geoms of candidate part ``label``."""
        data = self._env._mw.data
        part = self._env._part_by_label(label)
        return np.asarray(data.geom_xpos[list(part.geom_ids)], dtype=np.float64).mean(axis=0)

    def goal_position(self) -> NDArray[np.float64]:
        """The task's hidden target position (``_target_pos``)."""
        return np.array(self._env._mw._target_pos, dtype=np.float64)

    def hand_position(self) -> NDArray[np.float64]:
        return np.array(self._env._mw.data.body("hand").xpos, dtype=np.float64)


class MetaWorldEnv:
    """One MetaWorld task behind the :class:`~geomanip.envs.base.EnvAdapter` interface.

    Args:
        task: a short task name (see :data:`TASKS`), with or without ``-v3``.
        camera_size: (width, height) of every rendered image, pixels.
        max_steps: the episode's step budget (at most MetaWorld's 500).
        record_video: render a display frame (upright) from ``video_camera`` every
            ``video_every`` steps while executing; see :attr:`frames`.
    """

    translation_only = True

    def __init__(
        self,
        task: str,
        *,
        camera_size: tuple[int, int] = (320, 240),
        max_steps: int = 500,
        record_video: bool = False,
        video_camera: str = "corner",
        video_every: int = 2,
    ) -> None:
        short = task.removesuffix("-v3")
        if short not in TASKS:
            raise EnvError(f"unknown MetaWorld task {task!r}; valid tasks: {', '.join(TASKS)}")
        from metaworld.env_dict import ALL_V3_ENVIRONMENTS

        self.name = short
        self.spec: SceneSpec = SCENES[short]
        self._mw = ALL_V3_ENVIRONMENTS[TASKS[short]]()
        self._mw._set_task_called = True
        self._mw._partially_observable = True
        self._mw._freeze_rand_vec = False
        self._mw.seeded_rand_vec = True
        limit = int(self._mw.max_path_length)
        if not 0 < max_steps <= limit:
            raise EnvError(f"max_steps must be in 1..{limit} (MetaWorld's horizon), got {max_steps}")
        self._max_steps = max_steps
        model = self._mw.model
        self.cameras: tuple[str, ...] = tuple(c for c in PERCEPTION_CAMERAS if c in camera_names(model))
        width, height = camera_size
        self._renderer = SceneRenderer(model, width, height)
        self._width, self._height = width, height
        self._parts = resolve_parts(model, self.spec)
        self._hand_body = _body_id(model, "hand")
        self._geom_to_segment = np.full(model.ngeom + 1, BACKGROUND, dtype=np.int32)
        for part in self._parts:
            if part.carve_from is None:
                self._geom_to_segment[list(part.geom_ids)] = part.segment_id
        self._carves = tuple(
            CarveSpec(p.segment_id, p.label, p.carve_from, p.region, p.support)
            for p in self._parts if p.carve_from is not None and p.region is not None)
        robot_root = _body_id(model, "base")
        self._robot_geoms = np.array(sorted(
            g for b in _subtree(model, robot_root) for g in _visual_geoms(model, b)), dtype=np.int64)
        self._robot_surface: RobotSurface | None = None  # sampled on first use
        self._record = record_video
        if record_video and video_camera not in camera_names(model):
            raise EnvError(f"unknown video camera {video_camera!r}; valid: {', '.join(camera_names(model))}")
        self._video_camera = video_camera
        self._video_every = max(1, video_every)
        self._frames: list[NDArray[np.uint8]] = []
        self._success_seen = False
        self._gripper_closed = False
        self._last_obs: NDArray[np.float64] | None = None
        self._seed: int | None = None
        self._closed = False
        self.ground_truth = MetaWorldGroundTruth(self)
        """Simulator state for tests and scoring only (not for the planner)."""

    # ------------------------------------------------------------------ episode
    def reset(self, seed: int) -> None:
        """Start an episode with the layout of ``seed``; clears frames and the success flag."""
        self._check_open()
        self._mw.seed(int(seed))
        obs, _ = self._mw.reset()
        # MetaWorld's reset_model places some bodies by editing the *model* (body_pos of the
        # assembly peg, the faucet, the door's frame, …) after its last forward pass, so the
        # derived state (xpos, geom_xpos, cam_xpos) still shows the previous layout until the
        # next step. One forward pass makes it current: the first render shows this layout.
        # It recomputes positions only; the state (qpos, qvel, mocap) is untouched.
        mujoco.mj_forward(self._mw.model, self._mw.data)
        self._last_obs = np.asarray(obs, dtype=np.float64)
        self._rest_offset = np.asarray(self._mw.data.mocap_pos[0], dtype=np.float64) - self._centre()
        self._seed = int(seed)
        self._success_seen = False
        self._gripper_closed = False
        self._frames = []
        if self._record:
            self._record_frame()

    @property
    def steps(self) -> int:
        return int(self._mw.curr_path_length)

    @property
    def max_steps(self) -> int:
        return self._max_steps

    @property
    def seed(self) -> int | None:
        return self._seed

    @property
    def frames(self) -> tuple[NDArray[np.uint8], ...]:
        """Recorded display frames (upright RGB) of this episode, when ``record_video``."""
        return tuple(self._frames)

    def success(self) -> bool:
        return self._success_seen

    def candidate_parts(self) -> tuple[CandidatePart, ...]:
        """Every candidate this scene can show (segment id, label), seen or not."""
        return tuple(CandidatePart(p.segment_id, p.label) for p in self._parts)

    def scene_vocabulary(self) -> SceneVocabulary:
        """The words for this scene's objects and parts, with its candidate list (what
        :meth:`geomanip.perception.selection.LabelSelector.from_vocabulary` reads)."""
        return SceneVocabulary(self.spec.objects, self.candidate_parts())

    # ------------------------------------------------------------------ sensing
    def observe(self, camera: str, *, rgb: bool = True) -> Observation:
        """Render depth and candidate segmentation of ``camera`` (one render pass), the colour
        image when ``rgb`` (a second pass; ``Observation.rgb`` is ``None`` without it), plus
        proprioception."""
        self._check_episode()
        if camera not in self.cameras:
            raise EnvError(f"camera {camera!r} is not for perception; valid cameras: {', '.join(self.cameras)}")
        model, data = self._mw.model, self._mw.data
        view = self._renderer.render(data, camera, rgb=rgb)
        K = camera_intrinsics(model, camera, self._width, self._height)
        T = camera_pose_cv(model, data, camera)
        seg = self._segments(view)
        robot = self.robot_points()
        present = set(np.flatnonzero(np.bincount(seg.ravel() + 1)) - 1)
        candidates = tuple(
            CandidatePart(p.segment_id, p.label) for p in self._parts if p.segment_id in present
        )
        return Observation(
            camera=camera,
            rgb=view.rgb,
            depth_m=view.depth_m,
            segmentation=seg.astype(np.int32),
            candidates=candidates,
            intrinsics=K,
            T_world_camera=T,
            ee_pose=self.ee_pose(),
            gripper_opening=self.gripper_opening(),
            step=self.steps,
            robot_mask=np.isin(view.geom_ids, self._robot_geoms),
            robot_points=robot[0],
            robot_normals=robot[1],
            carves=self._carves,
        )

    def robot_points(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Points on the robot's visible links at the current joint state and their unit
        normals, world frame, (N, 3) each (points in metres): the robot's own description
        placed by its forward kinematics (:class:`~geomanip.envs.robot_model.RobotSurface`;
        proprioception, no object state)."""
        self._check_episode()
        if self._robot_surface is None:
            self._robot_surface = RobotSurface.of(self._mw.model, self._robot_geoms.tolist())
        data = self._mw.data
        return self._robot_surface.world_with_normals(np.asarray(data.geom_xpos),
                                                      np.asarray(data.geom_xmat))

    def ee_pose(self) -> Pose:
        """The gripper pose: the pads' centre (the hand body) and the fixed downward rotation."""
        return Pose(GRIPPER_ROTATION, self._centre())

    def _centre(self) -> NDArray[np.float64]:
        return np.array(self._mw.data.xpos[self._hand_body], dtype=np.float64)

    def gripper_opening(self) -> float:
        assert self._last_obs is not None
        return float(self._last_obs[3])

    def part_lifts(self, label: str) -> bool:
        """Whether the part ``label`` can be lifted away: some body it is on, or an ancestor
        of one, has a free joint (a ball, a cube, a hammer). A part of a hinged or sliding
        object (a door's handle, a faucet's lever, a button) or of a world-welded one cannot
        (a property of the model, not of the state). Raises EnvError for an unknown label."""
        model = self._mw.model
        part = self._part_by_label(label)
        for g in part.geom_ids:
            body = int(model.geom_bodyid[g])
            while body > 0:
                start, count = int(model.body_jntadr[body]), int(model.body_jntnum[body])
                if any(int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_FREE)
                       for j in range(start, start + max(count, 0))):
                    return True
                body = int(model.body_parentid[body])
        return False

    # ------------------------------------------------------------------ acting
    def execute(
        self,
        waypoints: Sequence[Pose],
        *,
        gripper_closed: bool,
        tolerance_m: float = 0.01,
        final_tolerance_m: float | None = None,
        max_steps_per_waypoint: int = 120,
        stall_steps: int = 25,
    ) -> ExecutionReport:
        """Track the gripper centre through ``waypoints`` (their positions; rotations are
        ignored — MetaWorld is translation-only).

        Controller: the mocap target is steered at ≤ 1 cm per step towards
        ``p_goal + c + b``, with ``c`` the mocap–centre offset measured at rest after reset and ``b``
        an integral correction (gain 0.3, ``‖b‖∞ ≤`` :data:`BIAS_LIMIT_M`) that takes out steady offsets once
        the mocap has arrived (gravity, contact). A waypoint whose mocap goal lies outside
        MetaWorld's mocap box is replaced by the nearest point the box allows,
        ``clip(p + c, low, high) − c`` (noted; it counts as reached only if the original is
        within tolerance too). A waypoint is reached when the TCP is within
        ``tolerance_m`` (``final_tolerance_m`` for the last, default the same); a waypoint is
        abandoned after ``max_steps_per_waypoint`` steps or when the error has not shrunk by
        1 mm in ``stall_steps`` steps (pushing against something), and the report says so.
        The gripper action (+1 closed, −1 open) is held throughout. Tracking stops at the
        first step that raises the task's success flag (the episode is over then). Never
        exceeds the step budget: when it runs out the report has ``truncated=True``.
        """
        self._check_episode()
        final_tol = tolerance_m if final_tolerance_m is None else final_tolerance_m
        grip = 1.0 if gripper_closed else -1.0
        start = self.steps
        notes: list[str] = []
        errors_at_waypoints: list[float] = []
        reached_last = False
        truncated = False
        data = self._mw.data
        success_here = False
        last_error = float("nan")
        if not waypoints:
            return ExecutionReport(steps=0, final_error_m=0.0, max_error_m=0.0, reached=True,
                                   success_seen=False, notes=("no waypoints",))
        for index, waypoint in enumerate(waypoints):
            wanted = np.asarray(waypoint.translation, dtype=np.float64)
            low, high = self._mw.mocap_low, self._mw.mocap_high
            offset = self._rest_offset
            # The mocap cannot leave its box: steer to the nearest point it allows (the hand
            # would only stall short of the waypoint otherwise).
            target = np.clip(wanted + offset, low, high) - offset
            clipped = bool(np.linalg.norm(target - wanted) > 1e-9)
            if clipped:
                notes.append(f"waypoint {index} is outside the reachable box; clipped "
                             f"({np.linalg.norm(target - wanted) * 100:.1f} cm)")
            tol = final_tol if index == len(waypoints) - 1 else tolerance_m
            bias = np.zeros(3)
            best = np.inf
            best_step = 0
            reached = False
            for k in range(max_steps_per_waypoint):
                if self.steps >= self._max_steps:
                    truncated = True
                    break
                mocap_goal = target + offset + bias
                delta = (mocap_goal - np.asarray(data.mocap_pos[0])) / ACTION_SCALE_M
                action = np.empty(4)
                action[:3] = np.clip(delta, -1.0, 1.0)
                action[3] = grip
                if self._step(action):
                    success_here = True
                    break
                error_vec = target - np.asarray(self._centre())
                last_error = float(np.linalg.norm(error_vec))
                if np.linalg.norm(mocap_goal - np.asarray(data.mocap_pos[0])) < 1e-3:
                    bias = np.clip(bias + 0.3 * error_vec, -BIAS_LIMIT_M, BIAS_LIMIT_M)
                if last_error <= tol:
                    reached = not clipped or float(np.linalg.norm(wanted - self._centre())) <= tol
                    break
                if last_error < best - 1e-3:
                    best, best_step = last_error, k
                elif k - best_step >= stall_steps:
                    notes.append(f"waypoint {index} stalled at {last_error * 100:.1f} cm")
                    break
            else:
                notes.append(f"waypoint {index} not reached in {max_steps_per_waypoint} steps")
            errors_at_waypoints.append(last_error)
            if success_here:
                notes.append(f"task success at waypoint {index}: stopped there")
                break
            if truncated:
                notes.append(f"step budget of {self._max_steps} ran out at waypoint {index}")
                break
            reached_last = reached and index == len(waypoints) - 1
        return ExecutionReport(
            steps=self.steps - start,
            final_error_m=float(np.linalg.norm(np.asarray(waypoints[-1].translation) - self._centre())),
            max_error_m=float(max(errors_at_waypoints)) if errors_at_waypoints else 0.0,
            reached=reached_last,
            success_seen=success_here,
            truncated=truncated,
            notes=tuple(notes),
        )

    def hold(self, steps: int, *, gripper_closed: bool) -> int:
        """Keep the mocap where it is for ``steps`` steps (fewer if the budget runs out or the
        task's success flag is raised); returns the steps taken."""
        self._check_episode()
        grip = 1.0 if gripper_closed else -1.0
        done = 0
        for _ in range(steps):
            if self.steps >= self._max_steps:
                break
            done += 1
            if self._step(np.array([0.0, 0.0, 0.0, grip])):
                break
        return done

    def grasp(self, steps: int = 24, *, min_steps: int = 8, settle_steps: int = 2,
              settle_tol: float = GRASP_SETTLE_TOL) -> bool:
        """Close the gripper holding position, for at most ``steps`` steps; True when the
        fingers stopped on something, by proprioception only: the finger opening under the
        close command stays above the empty-closed value by :data:`GRASP_MARGIN`.

        Closing ends early, after at least ``min_steps`` steps, once the opening is above that
        value and has settled (changed by less than ``settle_tol`` per step for
        ``settle_steps`` consecutive steps: the fingers are stopped on the object and
        squeezing; the actuators keep squeezing while the gripper stays commanded closed).
        An empty hand closes to :data:`EMPTY_CLOSED_OPENING` (after an undershoot to ~0.264)
        within ~20 steps, so it uses all ``steps``.

        Objects thinner than the fingers' closed gap (the 4 cm cube of shelf-place is held by
        the fingertips below the pads, with both finger joints at their limits: its settled
        opening, 0.297, is the empty one, 0.2966) cannot be felt: ``grasp`` returns False for
        them and only vision (the object rising with the hand) can tell that they are held.
        False also when the step budget ran out before the fingers had time to close."""
        self._check_episode()
        done = 0
        settled = 0
        last = self.gripper_opening()
        for _ in range(steps):
            if self.steps >= self._max_steps:
                break
            done += 1
            success = self._step(np.array([0.0, 0.0, 0.0, 1.0]))
            now = self.gripper_opening()
            settled = settled + 1 if abs(now - last) < settle_tol else 0
            last = now
            if success or (done >= min_steps and settled >= settle_steps and self.holding()):
                return self.holding()
        if done < steps:
            logger.warning("grasp: only %d of %d closing steps fit in the budget", done, steps)
            return False
        return self.holding()

    def holding(self) -> bool:
        """Whether the fingers feel something now, by proprioception only: the last step
        commanded them closed and the opening is above the empty-closed value by
        :data:`GRASP_MARGIN` (objects thinner than the closed gap are not felt, see
        :meth:`grasp`)."""
        self._check_episode()
        if not self._gripper_closed:
            return False
        return self.gripper_opening() > EMPTY_CLOSED_OPENING + GRASP_MARGIN

    def release(self, steps: int = 15) -> None:
        """Open the gripper for ``steps`` steps holding position."""
        self.hold(steps, gripper_closed=False)

    def close(self) -> None:
        """Free the renderer and the MetaWorld environment (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._renderer.close()
        try:
            self._mw.close()
        except Exception:  # pragma: no cover - gymnasium cleanup best effort
            logger.debug("metaworld close failed", exc_info=True)

    def __enter__(self) -> MetaWorldEnv:
        return self

    def __del__(self) -> None:
        with contextlib.suppress(Exception):  # interpreter shutdown: best effort
            self.close()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ internals
    def _step(self, action: NDArray[np.float64]) -> bool:
        """One environment step; returns this step's success flag."""
        if self.steps >= self._max_steps:
            raise EnvError(f"the episode's step budget of {self._max_steps} is spent; call reset(seed)")
        obs, _reward, _terminated, _truncated, info = self._mw.step(action.astype(np.float64))
        self._gripper_closed = bool(action[3] > 0.0)
        self._last_obs = np.asarray(obs, dtype=np.float64)
        success = float(info.get("success", 0.0)) > 0.0
        self._success_seen |= success
        if self._record and self.steps % self._video_every == 0:
            self._record_frame()
        return success

    def _record_frame(self) -> None:
        model, data = self._mw.model, self._mw.data
        view = self._renderer.render(data, self._video_camera)
        assert view.rgb is not None  # colour was asked for
        frame = upright(view.rgb, camera_pose_cv(model, data, self._video_camera))
        self._frames.append(np.asarray(frame, dtype=np.uint8))

    def _segments(self, view: RenderedView) -> NDArray[np.int32]:
        """Candidate id per pixel of ``view`` (``BACKGROUND`` where no part's geom was hit).
        Carved parts (:attr:`Observation.carves`) are not labelled here: perception carves
        them from their source's pixels, on the calibrated observation."""
        return np.asarray(
            self._geom_to_segment[np.where(view.geom_ids >= 0, view.geom_ids, self._mw.model.ngeom)],
            dtype=np.int32)

    def _part_by_segment(self, segment_id: int) -> _PartGeoms:
        if not 0 <= segment_id < len(self._parts):
            raise EnvError(
                f"unknown segment id {segment_id}; valid ids: "
                + ", ".join(f"{p.segment_id} ({p.label})" for p in self._parts)
            )
        return self._parts[segment_id]

    def _part_by_label(self, label: str) -> _PartGeoms:
        for p in self._parts:
            if p.label == label:
                return p
        raise EnvError(f"unknown part label {label!r}; valid labels: {', '.join(p.label for p in self._parts)}")

    def _check_open(self) -> None:
        if self._closed:
            raise EnvError(f"the {self.name} environment is closed; build a new MetaWorldEnv to run more episodes")

    def _check_episode(self) -> None:
        self._check_open()
        if self._last_obs is None:
            raise EnvError("call reset(seed) before using the environment")
