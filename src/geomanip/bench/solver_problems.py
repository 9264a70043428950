"""Stage problems for the solver benchmark, each with a KNOWN satisfying gripper pose.

Every problem is a real :class:`~geomanip.program.ir.Stage` (constraints in the paper's words)
over synthetic part clouds (numpy cylinders, boxes, planes, spheres; fixed seeds). The scene is
built so that a known pose ``T*`` satisfies every sub-goal constraint; the solve starts from a
different pose ``T_s``. Parts held by the gripper are made at ``T*`` and carried to ``T_s`` by
``T_s T*⁻¹`` (absolute relations: "above by 10 cm"), or made at ``T_s`` with ``T* = H T_s`` for a
world motion ``H`` (relative relations: "rotate the door about its hinge by 60°").

The families follow the paper's examples: grasp approach/binormal, knife above carrot, block
above block, door about its hinge, orbit, teapot tilt, drawer pull, button colinear/press, a
distance band, parallel planes, and MetaWorld-style translation-only moves.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from geomanip.bench import shapes
from geomanip.geometry.clouds import PartClouds
from geomanip.geometry.pose import Pose, so3_exp
from geomanip.program.ir import (
    Constraint,
    ConstraintKind,
    GeometricRef,
    PartRef,
    Stage,
    StageKind,
)

Z = np.array([0.0, 0.0, 1.0])
ROBOT = "robot"
APPROACH = PartRef("gripper approach", ROBOT)
BINORMAL = PartRef("gripper binormal", ROBOT)
GRIPPER = PartRef("gripper", ROBOT)


@dataclass(frozen=True)
class SolverProblem:
    """One benchmark problem.

    Attributes:
        name: unique name, e.g. ``"knife_above_carrot_0"``.
        family: the constraint family.
        stage: the stage (sub-goal and path constraints in words).
        clouds: part clouds at the stage start (``t = -1``; ``t = -2`` the same, unless set).
        start_pose: gripper pose at the stage start.
        known_pose: a gripper pose that satisfies every sub-goal constraint.
        grasped: the part held by the gripper (its object's parts move with it), or ``None``.
        translation_only: MetaWorld-style (the rotation stays ``R0``).
        n_points: points per object part (before the robot's own parts).
        moving: the parts made to move with the gripper (the held object's parts), for
            drawing; the solvers derive what moves from ``grasped``.
    """

    name: str
    family: str
    stage: Stage
    clouds: PartClouds
    start_pose: Pose
    known_pose: Pose
    grasped: PartRef | None
    translation_only: bool
    n_points: int
    moving: frozenset[PartRef] = field(default_factory=frozenset)

    @property
    def has_path(self) -> bool:
        """Whether the stage has path constraints."""
        return bool(self.stage.paths)

    def shifted(self, delta: NDArray[np.float64]) -> SolverProblem:
        """The same problem with the whole world (clouds, start, known pose) moved by
        ``delta`` (metres): the "scene moved a little, solve again" case of a warm solve."""
        d = np.asarray(delta, dtype=np.float64)
        cur = {k: v + d for k, v in self.clouds.current.items()}
        ini = {k: v + d for k, v in self.clouds.initial.items()}
        return SolverProblem(
            name=self.name, family=self.family, stage=self.stage,
            clouds=PartClouds(cur, ini),
            start_pose=Pose(self.start_pose.rotation, self.start_pose.translation + d),
            known_pose=Pose(self.known_pose.rotation, self.known_pose.translation + d),
            grasped=self.grasped, translation_only=self.translation_only,
            n_points=self.n_points, moving=self.moving,
        )  # fmt: skip


# --- helpers -------------------------------------------------------------------------------


def gripper_rotation(approach: NDArray[np.float64], binormal: NDArray[np.float64]) -> NDArray[np.float64]:
    """The gripper rotation with column 2 = approach, column 1 = binormal (made orthogonal)."""
    a = np.asarray(approach, float) / np.linalg.norm(approach)
    b = np.asarray(binormal, float)
    b = b - (b @ a) * a
    b /= np.linalg.norm(b)
    return np.column_stack([np.cross(b, a), b, a])


def robot_clouds(pose: Pose, rng: np.random.Generator) -> dict[PartRef, NDArray[np.float64]]:
    """The robot's own parts as clouds (the published code reads them like any part): the
    approach as a 10 cm line ahead of the centre, the binormal as an 8 cm line, the gripper
    as a 1 cm ball about the centre (point-symmetric, so its mean is the centre)."""
    R, t = pose.rotation, pose.translation
    s = np.linspace(0.0, 0.1, 60)[:, None]
    b = np.linspace(-0.04, 0.04, 40)[:, None]
    return {
        APPROACH: t + s * R[:, 2],
        BINORMAL: t + b * R[:, 1],
        GRIPPER: t + np.concatenate([ball := shapes.sphere(np.zeros(3), 0.01, 30, rng), -ball]),
    }


def C(kind: str, description: str, *refs: str) -> Constraint:
    """A constraint from ``"geometry|part|object"`` reference strings."""
    gr = tuple(GeometricRef(*r.split("|")) for r in refs)
    k = ConstraintKind.SUBGOAL if kind == "s" else ConstraintKind.PATH
    return Constraint(kind=k, refs=gr, description=description)


def rot_about(axis: NDArray[np.float64], angle: float, through: NDArray[np.float64]) -> Pose:
    """The world motion rotating by ``angle`` (rad, right hand) about the line through
    ``through`` along ``axis``."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    R = so3_exp(a * angle)
    p = np.asarray(through, float)
    return Pose(R, p - R @ p)


def _table(n: int, rng: np.random.Generator) -> NDArray[np.float64]:
    return shapes.plane(np.array([0.0, 0.5, 0.0]), Z, (1.2, 1.0), n, rng)


def _make(
    name: str,
    family: str,
    stage: Stage,
    static: dict[PartRef, NDArray[np.float64]],
    moving_at_start: dict[PartRef, NDArray[np.float64]],
    start: Pose,
    known: Pose,
    grasped: PartRef | None,
    n: int,
    rng: np.random.Generator,
    translation_only: bool = False,
) -> SolverProblem:
    current = dict(static)
    current.update(moving_at_start)
    current.update(robot_clouds(start, rng))
    return SolverProblem(
        name=name, family=family, stage=stage, clouds=PartClouds(current),
        start_pose=start, known_pose=known, grasped=grasped,
        translation_only=translation_only, n_points=n, moving=frozenset(moving_at_start),
    )  # fmt: skip


def _carry(clouds: dict[PartRef, NDArray[np.float64]], known: Pose, start: Pose) -> dict[PartRef, NDArray[np.float64]]:
    """Clouds made at ``known`` carried rigidly to ``start``."""
    T = start.compose(known.inverse())
    return {k: T.apply(v) for k, v in clouds.items()}


def _perturbed(known: Pose, dt: tuple[float, float, float], w: tuple[float, float, float]) -> Pose:
    return Pose(so3_exp(np.array(w)) @ known.rotation, known.translation + np.array(dt))


# --- families ------------------------------------------------------------------------------


def grasp_handle(i: int, n: int) -> SolverProblem:
    rng = np.random.default_rng(100 + i)
    theta = math.radians([0.0, 50.0, 125.0][i % 3])
    h = np.array([math.cos(theta), math.sin(theta), 0.0])
    body_c = np.array([0.1, 0.45, 0.06])
    hc = body_c + 0.07 * np.cross(Z, h) + np.array([0, 0, 0.02])
    handle, body = PartRef("handle", "mug"), PartRef("body", "mug")
    static = {
        PartRef("surface", "table"): _table(n, rng),
        body: shapes.cylinder(body_c, Z, 0.04, 0.12, n, rng),
        handle: shapes.cylinder(hc, h, 0.006, 0.07, n, rng),
    }
    known = Pose(gripper_rotation(-Z, np.cross(h, Z)), hc)
    start = _perturbed(known, (-0.15, -0.1, 0.2), (0.4, -0.3, 0.8))
    stage = Stage(
        name="grasp the mug", kind=StageKind.GRASP, grasp_target=handle,
        subgoals=(
            C("s", "the heading direction of the gripper approach of the robot is parallel to the normal of the surface of the table",
              "heading direction|gripper approach|robot", "normal|surface|table"),
            C("s", "the heading direction of the gripper binormal of the robot is perpendicular to the heading direction of the handle of the mug",
              "heading direction|gripper binormal|robot", "heading direction|handle|mug"),
            C("s", "the center of the gripper of the robot reaches the center of the handle of the mug",
              "center|gripper|robot", "center|handle|mug"),
        ),
    )  # fmt: skip
    return _make(f"grasp_handle_{i}", "grasp approach/binormal", stage, static, {}, start, known, None, n, rng)


def _knife_scene(phi_deg: float, n: int, rng: np.random.Generator, height: float):
    a_c = np.array([math.cos(math.radians(phi_deg)), math.sin(math.radians(phi_deg)), 0.0])
    cc = np.array([0.05, 0.5, 0.02])
    h_b = np.cross(Z, a_c)
    bc = cc + height * Z
    blade = shapes.box(bc, np.column_stack([h_b, Z, a_c]), (0.14, 0.035, 0.002), n, rng)
    hcen = bc + 0.12 * h_b
    handle = shapes.cylinder(hcen, h_b, 0.01, 0.1, n, rng)
    known = Pose(gripper_rotation(-Z, a_c), hcen)
    static = {
        PartRef("surface", "table"): _table(n, rng),
        PartRef("body", "carrot"): shapes.cylinder(cc, a_c, 0.015, 0.16, n, rng),
    }
    moving = {PartRef("blade", "kitchen knife"): blade, PartRef("handle", "kitchen knife"): handle}
    return static, moving, known


_KNIFE_ORIENT = (
    C("s", "the axis of the body of the carrot is perpendicular to the plane of the blade of the kitchen knife",
      "axis|body|carrot", "plane|blade|kitchen knife"),
    C("s", "the heading direction of the blade of the kitchen knife is parallel to the plane of the surface of the table",
      "heading direction|blade|kitchen knife", "plane|surface|table"),
)  # fmt: skip


def knife_above_carrot_stage() -> Stage:
    """The paper's "lift the knife above the carrot" stage."""
    return Stage(
        name="hang the knife above the carrot", kind=StageKind.MOVE,
        subgoals=(
            C("s", "the center of the blade of the kitchen knife is directly above the center of the body of the carrot by 10 cm",
              "center|blade|kitchen knife", "center|body|carrot"),
            *_KNIFE_ORIENT,
        ),
    )  # fmt: skip


def knife_above_carrot(i: int, n: int) -> SolverProblem:
    rng = np.random.default_rng(200 + i)
    static, moving, known = _knife_scene([0.0, 70.0][i % 2], n, rng, 0.10)
    start = _perturbed(known, (0.2, -0.15, 0.15), (0.3, -0.4, 0.9))
    return _make(
        f"knife_above_carrot_{i}", "knife above carrot", knife_above_carrot_stage(), static,
        _carry(moving, known, start), start, known, PartRef("handle", "kitchen knife"), n, rng,
    )


def knife_chop(i: int, n: int) -> SolverProblem:
    rng = np.random.default_rng(250 + i)
    static, moving, known = _knife_scene(30.0, n, rng, 0.03)
    start = Pose(known.rotation, known.translation + 0.07 * Z)  # above the carrot by 10 cm
    stage = Stage(
        name="chop the carrot", kind=StageKind.MOVE,
        subgoals=(
            C("s", "the center of the blade of the kitchen knife is directly above the center of the body of the carrot by 3 cm",
              "center|blade|kitchen knife", "center|body|carrot"),
        ),
        paths=tuple(
            C("p", c.description.replace(" is ", " remains ", 1), *(r.text.removeprefix("the ").replace(" of the ", "|") for r in c.refs))
            for c in _KNIFE_ORIENT
        ),
    )  # fmt: skip
    return _make(
        f"knife_chop_{i}", "knife chop (path)", stage, static, _carry(moving, known, start),
        start, known, PartRef("handle", "kitchen knife"), n, rng,
    )


def block_above(i: int, n: int) -> SolverProblem:
    rng = np.random.default_rng(300 + i)
    translation_only = i >= 2
    blue_c = np.array([0.15 - 0.1 * i, 0.55, 0.025])
    red_c = blue_c + 0.1 * Z
    known = Pose(gripper_rotation(-Z, np.array([1.0, 0, 0])), red_c)
    red = shapes.box(red_c, np.eye(3), (0.04, 0.04, 0.04), n, rng)
    static = {
        PartRef("surface", "table"): _table(n, rng),
        PartRef("body", "blue block"): shapes.box(blue_c, np.eye(3), (0.05, 0.05, 0.05), n, rng),
    }
    if translation_only:
        start = Pose(known.rotation, known.translation + np.array([-0.2, -0.1, 0.15]))
    else:
        start = _perturbed(known, (-0.2, -0.1, 0.15), (0.2, 0.3, -0.6))
    stage = Stage(
        name="put the red block above the blue block", kind=StageKind.MOVE,
        subgoals=(
            C("s", "the center of the body of the red block is directly above the center of the body of the blue block by 10 cm",
              "center|body|red block", "center|body|blue block"),
        ),
    )  # fmt: skip
    return _make(
        f"block_above_{i}", "above by 10 cm", stage, static,
        _carry({PartRef("body", "red block"): red}, known, start), start, known,
        PartRef("body", "red block"), n, rng, translation_only,
    )


def door_rotate(i: int, n: int) -> SolverProblem:
    rng = np.random.default_rng(400 + i)
    width = [0.4, 0.55][i % 2]
    hinge_c = np.array([-0.25 + 0.05 * i, 0.65, 0.35])
    surface_c = hinge_c + np.array([width / 2, 0, 0])
    handle_c = hinge_c + np.array([width - 0.05, -0.05, 0.0])
    start = Pose(gripper_rotation(np.array([0, 1.0, 0]), np.array([1.0, 0, 0])), handle_c - np.array([0, 0.0, 0]))
    static = {
        PartRef("surface", "table"): _table(n, rng),
        PartRef("hinge", "door frame"): shapes.cylinder(hinge_c, Z, 0.01, 0.6, n, rng),
    }
    moving = {
        PartRef("surface", "door"): shapes.plane(surface_c, np.array([0, 1.0, 0]), (width, 0.6), n, rng, heading=np.array([1.0, 0, 0])),
        PartRef("handle", "door"): shapes.cylinder(handle_c, Z, 0.01, 0.15, n, rng),
    }
    H = rot_about(Z, math.radians(60.0), hinge_c)
    known = H.compose(start)
    stage = Stage(
        name="rotate the door", kind=StageKind.MOVE,
        subgoals=(
            C("s", "the plane of the surface of the door rotates around the axis of the hinge of the door frame by 60 degrees",
              "plane|surface|door", "axis|hinge|door frame"),
        ),
        paths=(
            C("p", "the distance between the center of the handle of the door and the axis of the hinge of the door frame remains unchanged",
              "center|handle|door", "axis|hinge|door frame"),
        ),
    )  # fmt: skip
    return _make(f"door_rotate_{i}", "door about hinge 60°", stage, static, moving, start, known, PartRef("handle", "door"), n, rng)


def orbit(i: int, n: int) -> SolverProblem:
    rng = np.random.default_rng(500 + i)
    r = [0.06, 0.08][i % 2]
    bo = np.array([0.1, 0.5, 0.08])
    head_c = bo + np.array([r, 0, 0])
    start = Pose(gripper_rotation(-Z, np.array([0, 1.0, 0])), head_c + 0.12 * Z)
    ring = shapes.ring(bo, Z, 0.07, n, rng)
    static = {
        PartRef("surface", "table"): _table(n, rng),
        PartRef("opening", "bowl"): ring,
    }
    moving = {
        PartRef("head", "spoon"): shapes.sphere(head_c, 0.012, n, rng),
        PartRef("handle", "spoon"): shapes.cylinder(head_c + 0.1 * Z, Z, 0.005, 0.16, n, rng),
    }
    Rz = so3_exp(Z * math.radians(30.0))
    moved = bo + Rz @ (head_c - bo)
    known = Pose(start.rotation, start.translation + (moved - head_c))
    tail = "remains unchanged" if i % 2 == 0 else f"remains {round(r * 100)} cm"
    stage = Stage(
        name="stir: orbit the bowl", kind=StageKind.MOVE,
        subgoals=(
            C("s", "the center of the head of the spoon orbits the center of the opening of the bowl by 30 degrees",
              "center|head|spoon", "center|opening|bowl"),
        ),
        paths=(
            C("p", f"the distance between the center of the head of the spoon and the center of the opening of the bowl {tail}",
              "center|head|spoon", "center|opening|bowl"),
        ),
    )  # fmt: skip
    return _make(f"orbit_{i}", "orbit 30°", stage, static, moving, start, known, PartRef("handle", "spoon"), n, rng)


def teapot_tilt(i: int, n: int) -> SolverProblem:
    rng = np.random.default_rng(600 + i)
    angle = [30.0, 45.0][i % 2]
    body_c = np.array([0.0, 0.5, 0.12])
    handle_c = body_c + np.array([-0.1, 0, 0.02])
    start = Pose(gripper_rotation(np.array([1.0, 0, 0]), Z), handle_c - np.array([0.02, 0, 0]))
    moving = {
        PartRef("body", "teapot"): shapes.sphere(body_c, 0.07, n, rng),
        PartRef("handle", "teapot"): shapes.box(handle_c, np.eye(3), (0.05, 0.004, 0.08), n, rng),
        PartRef("spout", "teapot"): shapes.cylinder(body_c + np.array([0.1, 0, 0.03]), np.array([1.0, 0, 1.0]), 0.01, 0.06, n, rng),
    }
    static = {PartRef("surface", "table"): _table(n, rng)}
    hp = moving[PartRef("handle", "teapot")]
    H = rot_about(np.array([0, 1.0, 0]), math.radians(angle), hp.mean(axis=0))
    known = H.compose(start)
    stage = Stage(
        name="tilt the teapot", kind=StageKind.MOVE,
        subgoals=(
            C("s", f"the area of the handle of the teapot rotates around the normal of the handle of the teapot by {angle:g} degrees",
              "area|handle|teapot", "normal|handle|teapot"),
        ),
    )  # fmt: skip
    return _make(f"teapot_tilt_{i}", "teapot tilt", stage, static, moving, start, known, PartRef("handle", "teapot"), n, rng)


def drawer_pull(i: int, n: int) -> SolverProblem:
    rng = np.random.default_rng(700 + i)
    translation_only = i % 2 == 1
    body_c = np.array([0.0, 0.75, 0.2])
    handle_c = np.array([0.0, 0.52, 0.2])
    start = Pose(gripper_rotation(np.array([0, 1.0, 0]), Z), handle_c - np.array([0, 0.01, 0]))
    moving = {
        PartRef("handle", "drawer"): shapes.cylinder(handle_c, np.array([1.0, 0, 0]), 0.008, 0.12, n, rng),
        PartRef("body", "drawer"): shapes.box(body_c, np.eye(3), (0.4, 0.45, 0.2), n, rng),
    }
    static = {PartRef("surface", "table"): _table(n, rng)}
    known = Pose(start.rotation, start.translation + np.array([0, -0.3, 0]))
    stage = Stage(
        name="pull the drawer", kind=StageKind.MOVE,
        subgoals=(
            C("s", "the center of the handle of the drawer moves away from the center of the body of the drawer by 30 cm",
              "center|handle|drawer", "center|body|drawer"),
        ),
    )  # fmt: skip
    return _make(
        f"drawer_pull_{i}", "move away by 30 cm", stage, static, moving, start, known,
        PartRef("handle", "drawer"), n, rng, translation_only,
    )


def _button(n: int, rng: np.random.Generator, bc: NDArray[np.float64]):
    return {
        PartRef("surface", "table"): _table(n, rng),
        PartRef("body", "button"): shapes.cylinder(bc, np.array([0, 1.0, 0]), 0.02, 0.012, n, rng),
        PartRef("surface", "button"): shapes.plane(bc - np.array([0, 0.006, 0]), np.array([0, 1.0, 0]), (0.04, 0.04), n, rng),
    }


def button_colinear(i: int, n: int) -> SolverProblem:
    rng = np.random.default_rng(800 + i)
    bc = np.array([0.1 - 0.15 * i, 0.8, 0.15])
    static = _button(n, rng, bc)
    known = Pose(gripper_rotation(np.array([0, 1.0, 0]), Z), bc - np.array([0, 0.1, 0]))
    start = _perturbed(known, (-0.1, -0.15, 0.12), (0.5, 0.2, -0.4))
    stage = Stage(
        name="move to ready-to-press position", kind=StageKind.MOVE,
        subgoals=(
            C("s", "the heading direction of the gripper approach of the robot is colinear with the center of the body of the button",
              "heading direction|gripper approach|robot", "center|body|button"),
            C("s", "the heading direction of the gripper approach of the robot is parallel to the normal of the surface of the button",
              "heading direction|gripper approach|robot", "normal|surface|button"),
        ),
        paths=(
            C("p", "the heading direction of the gripper approach of the robot remains parallel to the normal of the surface of the button",
              "heading direction|gripper approach|robot", "normal|surface|button"),
        ),
    )  # fmt: skip
    return _make(f"button_colinear_{i}", "colinear with button normal", stage, static, {}, start, known, None, n, rng)


def button_press(i: int, n: int) -> SolverProblem:
    rng = np.random.default_rng(850 + i)
    bc = np.array([0.0, 0.8, 0.15])
    static = _button(n, rng, bc)
    R = gripper_rotation(np.array([0, 1.0, 0]), Z)
    known = Pose(R, bc)
    start = Pose(R, bc - np.array([0.05, 0.12, -0.03]))
    stage = Stage(
        name="press the button", kind=StageKind.MOVE,
        subgoals=(
            C("s", "the center of the gripper of the robot reaches the center of the body of the button",
              "center|gripper|robot", "center|body|button"),
        ),
    )  # fmt: skip
    return _make(f"button_press_{i}", "reach (translation-only)", stage, static, {}, start, known, None, n, rng, True)


def teapot_near_cup(i: int, n: int) -> SolverProblem:
    rng = np.random.default_rng(900 + i)
    cup_c = np.array([0.2, 0.5, 0.05])
    ang = math.radians(160.0)
    horiz = math.sqrt(0.2**2 - 0.05**2)
    body_c = cup_c + np.array([horiz * math.cos(ang), horiz * math.sin(ang), 0.05])
    known = Pose(gripper_rotation(np.array([1.0, 0, 0]), Z), body_c - np.array([0.12, 0, 0]))
    moving = {PartRef("body", "teapot"): shapes.sphere(body_c, 0.07, n, rng)}
    static = {
        PartRef("surface", "table"): _table(n, rng),
        PartRef("body", "cup"): shapes.cylinder(cup_c, Z, 0.04, 0.1, n, rng),
    }
    start = _perturbed(known, (0.1, 0.1, 0.2), (0.0, 0.2, 0.3))
    stage = Stage(
        name="place the teapot near the cup", kind=StageKind.MOVE,
        subgoals=(
            C("s", "the distance between the center of the body of the teapot and the center of the body of the cup is around 20 cm",
              "center|body|teapot", "center|body|cup"),
            C("s", "the center of the body of the teapot is above the surface of the table by 10 cm",
              "center|body|teapot", "area|surface|table"),
        ),
    )  # fmt: skip
    return _make(
        f"teapot_near_cup_{i}", "distance around 20 cm", stage, static,
        _carry(moving, known, start), start, known, PartRef("body", "teapot"), n, rng,
    )


def cup_upright(i: int, n: int) -> SolverProblem:
    rng = np.random.default_rng(950 + i)
    cup_c = np.array([0.0, 0.5, 0.2])
    moving = {
        PartRef("body", "cup"): shapes.cylinder(cup_c, Z, 0.04, 0.1, n, rng),
        PartRef("opening", "cup"): shapes.ring(cup_c + 0.05 * Z, Z, 0.04, n, rng),
    }
    known = Pose(gripper_rotation(np.array([0, 1.0, 0]), Z), cup_c - np.array([0, 0.05, 0]))
    start = _perturbed(known, (0.05, -0.05, 0.08), (0.6, 0.0, 0.2))
    stage = Stage(
        name="hold the cup upright", kind=StageKind.MOVE,
        subgoals=(
            C("s", "the plane of the opening of the cup is parallel to the plane of the surface of the table",
              "plane|opening|cup", "plane|surface|table"),
            C("s", "the center of the body of the cup is above the surface of the table by 20 cm",
              "center|body|cup", "area|surface|table"),
        ),
    )  # fmt: skip
    static = {PartRef("surface", "table"): _table(n, rng)}
    return _make(
        f"cup_upright_{i}", "parallel planes", stage, static, _carry(moving, known, start),
        start, known, PartRef("body", "cup"), n, rng,
    )


def basketball_hoop(i: int, n: int) -> SolverProblem:
    rng = np.random.default_rng(1000 + i)
    rim_c = np.array([0.0, 0.85, 0.3])
    static = {
        PartRef("surface", "table"): _table(n, rng),
        PartRef("rim", "hoop"): shapes.ring(rim_c, Z, 0.1, n, rng),
    }
    ball_c = rim_c + 0.1 * Z
    R = gripper_rotation(-Z, np.array([1.0, 0, 0]))
    known = Pose(R, ball_c + np.array([0, 0, 0.0]))
    start = Pose(R, np.array([-0.1, 0.6, 0.1]))
    moving = {PartRef("body", "basketball"): shapes.sphere(ball_c, 0.025, n, rng)}
    stage = Stage(
        name="move the ball above the hoop", kind=StageKind.MOVE,
        subgoals=(
            C("s", "the center of the body of the basketball is directly above the center of the rim of the hoop by 10 cm",
              "center|body|basketball", "center|rim|hoop"),
        ),
    )  # fmt: skip
    return _make(
        f"basketball_hoop_{i}", "above by 10 cm (translation-only)", stage, static,
        _carry(moving, known, start), start, known, PartRef("body", "basketball"), n, rng, True,
    )


def shelf_place(i: int, n: int) -> SolverProblem:
    rng = np.random.default_rng(1100 + i)
    shelf_c = np.array([0.1, 0.8, 0.25])
    static = {
        PartRef("surface", "table"): _table(n, rng),
        PartRef("surface", "shelf"): shapes.plane(shelf_c, Z, (0.3, 0.2), n, rng),
    }
    block_c = shelf_c + 0.05 * Z
    R = gripper_rotation(-Z, np.array([1.0, 0, 0]))
    known = Pose(R, block_c)
    start = Pose(R, np.array([-0.05, 0.55, 0.05]))
    moving = {PartRef("body", "block"): shapes.box(block_c, np.eye(3), (0.04, 0.04, 0.04), n, rng)}
    stage = Stage(
        name="place the block on the shelf", kind=StageKind.MOVE,
        subgoals=(
            C("s", "the center of the body of the block is directly above the center of the surface of the shelf by 5 cm",
              "center|body|block", "center|surface|shelf"),
        ),
    )  # fmt: skip
    return _make(
        f"shelf_place_{i}", "above by 5 cm (translation-only)", stage, static,
        _carry(moving, known, start), start, known, PartRef("body", "block"), n, rng, True,
    )


_POINTS = (500, 1000, 2000, 5000)

FAMILIES: tuple[tuple[Callable[[int, int], SolverProblem], int], ...] = (
    (knife_above_carrot, 2),
    (grasp_handle, 3),
    (knife_chop, 1),
    (block_above, 4),
    (door_rotate, 2),
    (orbit, 2),
    (teapot_tilt, 2),
    (drawer_pull, 2),
    (button_colinear, 2),
    (button_press, 1),
    (teapot_near_cup, 1),
    (cup_upright, 1),
    (basketball_hoop, 1),
    (shelf_place, 1),
)
"""Each family's generator and how many variants the full benchmark draws."""


def all_problems() -> tuple[SolverProblem, ...]:
    """Every benchmark problem, in a fixed order (point counts cycle 500…5,000)."""
    out = []
    k = 0
    for gen, count in FAMILIES:
        for i in range(count):
            out.append(gen(i, _POINTS[k % len(_POINTS)]))
            k += 1
    return tuple(out)


def quick_problems(count: int = 2) -> tuple[SolverProblem, ...]:
    """The first ``count`` problems with small clouds (500 points), for a quick run."""
    out = []
    for gen, _ in FAMILIES[:count]:
        out.append(gen(0, 500))
    return tuple(out)
