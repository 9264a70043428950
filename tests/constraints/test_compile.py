"""compile_stage: each relation's cost is 0 when it holds and > 0 when it does not; gradients
match central finite differences; moving features follow the pose; stationary ones do not."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from geomanip.constraints.compile import CompiledStage, compile_stage
from geomanip.constraints.term import CostTerm
from geomanip.errors import RelationError
from geomanip.geometry.clouds import PartClouds
from geomanip.geometry.features import center, normal
from geomanip.geometry.pose import Pose, so3_exp, so3_log
from geomanip.program.ir import Constraint, ConstraintKind, PartRef, Stage, StageKind

BALL = PartRef("body", "ball")
HANDLE = PartRef("handle", "teapot")
CUP = PartRef("body", "cup")
TABLE = PartRef("surface", "table")
KNOB = PartRef("knob", "teapot")
PLATE = PartRef("body", "plate")

R0 = so3_exp(np.array([0.2, -0.3, 0.1]))
T0 = np.array([0.1, -0.2, 0.4])
START = Pose(R0, T0)
BALL_OFFSET_G = np.array([0.0, 0.0, 0.05])  # ball centre in the gripper frame
CUP_C = np.array([0.5, 0.2, 0.1])


def _grid(center_w: np.ndarray, half: np.ndarray, R: np.ndarray | None = None, n: int = 5) -> np.ndarray:
    """A symmetric box grid (its mean is exactly the centre; axes are exact)."""
    axes = [np.linspace(-h, h, n) for h in half]
    P = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    if R is not None:
        P = P @ R.T
    return P + center_w


def _clouds() -> PartClouds:
    ball_w = R0 @ BALL_OFFSET_G + T0
    return PartClouds(
        {
            BALL: _grid(ball_w, np.array([0.03, 0.03, 0.03])),
            # the teapot handle, held: long along the gripper's x, thin along its z
            HANDLE: _grid(R0 @ np.array([0.0, 0.0, 0.02]) + T0, np.array([0.06, 0.015, 0.004]), R0),
            KNOB: _grid(R0 @ np.array([0.05, 0.0, 0.1]) + T0, np.array([0.01, 0.01, 0.01])),
            PLATE: _grid(R0 @ np.array([0.0, 0.0, 0.08]) + T0, np.array([0.08, 0.08, 0.002]), R0),
            CUP: _grid(CUP_C, np.array([0.04, 0.04, 0.05])),
            TABLE: _grid(np.zeros(3), np.array([0.5, 0.4, 0.0])),
        }
    )


CLOUDS = _clouds()


def _stage(*descs: str, kind: StageKind = StageKind.MOVE, target: PartRef | None = None, path: tuple[str, ...] = ()) -> Stage:
    sub = tuple(Constraint(ConstraintKind.SUBGOAL, (), d) for d in descs)
    pth = tuple(Constraint(ConstraintKind.PATH, (), d) for d in path)
    return Stage("test", kind, target, sub, pth)


def _term(desc: str, grasped: PartRef | None = BALL) -> CostTerm:
    # each relation's cost as written: a lone side relation is not read as "directly" here
    # (that rule is tests/constraints/test_compile_lone_side.py's)
    cs = compile_stage(_stage(desc), CLOUDS, START, grasped, lone_side_directly=False)
    assert len(cs.subgoal) == 1
    return cs.subgoal[0]


def _x(t: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    return np.concatenate([t, np.zeros(3) if w is None else w])


def _t_for_ball_at(p: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """The gripper translation that puts the ball centre at ``p`` (rotation w about R0)."""
    R = so3_exp(np.zeros(3) if w is None else w) @ R0
    return p - R @ BALL_OFFSET_G


BALL_C = "the center of the body of the ball"
CUP_CENTER = "the center of the body of the cup"
UP = np.array([0.0, 0.0, 1.0])
EX = np.array([1.0, 0.0, 0.0])


def _rot_about(u: np.ndarray, theta: float) -> np.ndarray:
    return so3_exp(np.asarray(u) * theta)


def _orbit_target() -> np.ndarray:
    b0 = R0 @ BALL_OFFSET_G + T0
    return CUP_C + _rot_about(UP, math.radians(30)) @ (b0 - CUP_C)


def _away_target(d: float) -> np.ndarray:
    b0 = R0 @ BALL_OFFSET_G + T0
    u = (CUP_C - b0) / np.linalg.norm(CUP_C - b0)
    return T0 - d * u


def _handle_rotation() -> tuple[np.ndarray, np.ndarray]:
    """The pose that turns the held teapot by 30° about its handle's normal line."""
    pts = CLOUDS.get(HANDLE)
    c, u = center(pts), normal(pts)
    Rt = _rot_about(u, math.radians(30))
    return c + Rt @ (T0 - c), u * math.radians(30)


def _knob_rotation() -> tuple[np.ndarray, np.ndarray]:
    pts = CLOUDS.get(HANDLE)
    c, u = center(pts), normal(pts)
    Rt = _rot_about(u, math.radians(-45))
    return c + Rt @ (T0 - c), u * math.radians(-45)


_ROT_T, _ROT_W = _handle_rotation()
_KNOB_T, _KNOB_W = _knob_rotation()
_W_DOWN = so3_log(so3_exp(np.array([math.pi, 0.0, 0.0])) @ R0.T)  # approach = −z

# (description, grasped, satisfying x, violating x)
CASES: list[tuple[str, PartRef | None, np.ndarray, np.ndarray]] = [
    (f"{BALL_C} is directly above {CUP_CENTER} by 10 cm", BALL,
     _x(_t_for_ball_at(CUP_C + 0.1 * UP)), _x(_t_for_ball_at(CUP_C + 0.1 * UP + 0.03 * EX))),
    (f"{BALL_C} is above {CUP_CENTER} by 10 cm", BALL,
     _x(_t_for_ball_at(CUP_C + 0.1 * UP + 0.03 * EX)), _x(_t_for_ball_at(CUP_C + 0.15 * UP))),
    (f"{BALL_C} is directly above {CUP_CENTER} around 20 centimeters", BALL,
     _x(_t_for_ball_at(CUP_C + 0.21 * UP)), _x(_t_for_ball_at(CUP_C + 0.25 * UP))),
    (f"{BALL_C} is above {CUP_CENTER}", BALL,
     _x(_t_for_ball_at(CUP_C + 0.05 * UP)), _x(_t_for_ball_at(CUP_C - 0.05 * UP))),
    (f"{BALL_C} is below {CUP_CENTER} by more than 5 cm", BALL,
     _x(_t_for_ball_at(CUP_C - 0.3 * UP)), _x(_t_for_ball_at(CUP_C - 0.01 * UP))),
    (f"{BALL_C} is to the left of {CUP_CENTER} by 10 cm", BALL,
     _x(_t_for_ball_at(CUP_C - 0.1 * EX + 0.2 * UP)), _x(_t_for_ball_at(CUP_C + 0.1 * EX))),
    (f"{BALL_C} is directly to the right of {CUP_CENTER} by between 10 and 20 cm", BALL,
     _x(_t_for_ball_at(CUP_C + 0.15 * EX)), _x(_t_for_ball_at(CUP_C + 0.15 * EX + 0.02 * UP))),
    (f"{BALL_C} is in front of {CUP_CENTER} by 5 cm", BALL,
     _x(_t_for_ball_at(CUP_C + np.array([0.0, 0.05, 0.0]))), _x(_t_for_ball_at(CUP_C))),
    (f"{BALL_C} is behind {CUP_CENTER} by 5 cm", BALL,
     _x(_t_for_ball_at(CUP_C - np.array([0.0, 0.05, 0.0]))), _x(_t_for_ball_at(CUP_C + np.array([0.0, 0.05, 0.0])))),
    (f"{BALL_C} is above its initial position by 20 cm", BALL,
     _x(T0 + 0.2 * UP + 0.1 * EX), _x(T0)),
    (f"{BALL_C} moves up by 20 cm", BALL, _x(T0 + 0.2 * UP), _x(T0 + 0.2 * UP + 0.1 * EX)),
    (f"the distance between {BALL_C} and {CUP_CENTER} is around 20cm", BALL,
     _x(_t_for_ball_at(CUP_C + 0.2 * np.array([0.6, 0.0, 0.8]))), _x(_t_for_ball_at(CUP_C + 0.3 * UP))),
    (f"the distance between {BALL_C} and {CUP_CENTER} remains unchanged", BALL,
     _x(_t_for_ball_at(CUP_C + (R0 @ BALL_OFFSET_G + T0 - CUP_C)[[1, 0, 2]] * np.array([1, -1, 1]))),
     _x(T0 + 0.05 * UP)),
    (f"the distance between {BALL_C} and {CUP_CENTER} is more than 1 m", BALL,
     _x(_t_for_ball_at(CUP_C + 1.5 * UP)), _x(T0)),
    (f"the center of the gripper of the robot reaches {CUP_CENTER}", None, _x(CUP_C), _x(CUP_C + 0.03 * EX)),
    (f"{BALL_C} touches the plane of the surface of the table", BALL,
     _x(_t_for_ball_at(np.array([0.3, 0.1, 0.0]))), _x(_t_for_ball_at(np.array([0.3, 0.1, 0.02])))),
    (f"{BALL_C} touches the surface of the table", BALL,
     _x(_t_for_ball_at(np.array([0.3, -0.1, 0.0]))), _x(_t_for_ball_at(np.array([0.0, 0.0, 0.03])))),
    (f"{BALL_C} intersects the plane of the surface of the table", BALL,
     _x(_t_for_ball_at(np.array([-0.2, 0.4, 0.0]))), _x(T0)),
    ("the heading direction of the gripper approach of the robot intersects the center of the body of the cup", None,
     _x(CUP_C + 0.2 * UP, _W_DOWN), _x(CUP_C + 0.2 * UP + 0.05 * EX, _W_DOWN)),
    ("the heading direction of the gripper approach of the robot is parallel to the normal of the surface of the table", None,
     _x(T0, -so3_log(R0)), _x(T0, -so3_log(R0) + np.array([0.3, 0.0, 0.0]))),
    ("the heading direction of the gripper approach of the robot is parallel to the plane of the surface of the table", None,
     _x(T0, so3_log(so3_exp(np.array([math.pi / 2, 0, 0])) @ R0.T)), _x(T0, -so3_log(R0))),
    ("the heading direction of the gripper binormal of the robot is perpendicular to the axis of the handle of the teapot", None,
     _x(T0), _x(T0, so3_log(R0 @ so3_exp(np.array([0, 0, math.pi / 2])) @ R0.T))),
    ("the heading direction of the gripper approach of the robot is vertical", None,
     _x(T0, so3_log(so3_exp(np.array([math.pi, 0, 0])) @ R0.T)), _x(T0)),
    ("the heading direction of the gripper approach of the robot is horizontal", None,
     _x(T0, so3_log(so3_exp(np.array([0, math.pi / 2, 0])) @ R0.T)), _x(T0, -so3_log(R0))),
    ("the plane of the body of the plate is parallel to the plane of the surface of the table", PLATE,
     _x(T0, -so3_log(R0)), _x(T0)),
    ("the plane of the body of the plate remains perpendicular to the plane of the surface of the table", PLATE,
     _x(T0, so3_log(so3_exp(np.array([math.pi / 2, 0, 0])) @ R0.T)), _x(T0, -so3_log(R0))),
    ("the heading direction of the gripper approach of the robot colinear with the center of the body of the cup", None,
     _x(CUP_C + 0.2 * UP, _W_DOWN), _x(CUP_C - 0.2 * UP, _W_DOWN)),
    ("the center of the body of the ball is colinear with the normal of the surface of the table by 10 cm", BALL,
     _x(_t_for_ball_at(np.array([0.0, 0.0, 0.1]))), _x(_t_for_ball_at(np.array([0.0, 0.0, 0.2])))),
    ("the area of the handle of the teapot rotates around the normal of the handle of the teapot by 30 degress", HANDLE,
     _x(_ROT_T, _ROT_W), _x(T0)),
    ("the center of the knob of the teapot rotates clockwise around the normal of the handle of the teapot by 45 degrees", HANDLE,
     _x(_KNOB_T, _KNOB_W), _x(_ROT_T, _ROT_W)),
    (f"{BALL_C} orbits {CUP_CENTER} by 30 degrees", BALL,
     _x(T0 + _orbit_target() - (R0 @ BALL_OFFSET_G + T0)), _x(T0 + _orbit_target() - (R0 @ BALL_OFFSET_G + T0), np.array([0.0, 0.0, 0.2]))),
    (f"{BALL_C} moves away from {CUP_CENTER} by 30 cm", BALL, _x(_away_target(0.3)), _x(_away_target(0.2))),
    (f"{BALL_C} moves towards {CUP_CENTER} by around 30 cm", BALL, _x(_away_target(-0.31)), _x(_away_target(-0.3) + 0.05 * UP)),
    (f"{BALL_C} moves towards {CUP_CENTER}", BALL, _x(_t_for_ball_at(CUP_C)), _x(_away_target(-0.3))),
]


@pytest.mark.parametrize("i", range(len(CASES)), ids=[c[0][:70] for c in CASES])
def test_cost_is_zero_when_satisfied_and_positive_when_violated(i: int) -> None:
    desc, grasped, good, bad = CASES[i]
    term = _term(desc, grasped)
    assert term.value(good) < 1e-9, term.value(good)
    assert term.value(bad) > term.tolerance, term.value(bad)


def test_every_case_has_a_tolerance_below_its_violation() -> None:
    for desc, grasped, _good, bad in CASES:
        term = _term(desc, grasped)
        assert 0 < term.tolerance < 0.05
        assert term.value(bad) > 0


ALL_DESCS = [c[0] for c in CASES]


def _all_terms(grasped: PartRef) -> CompiledStage:
    descs = [d for d, g, _, _ in CASES if g in (grasped, None)]
    return compile_stage(_stage(*descs), CLOUDS, START, grasped)


ANGLES = st.floats(-2.5, 2.5)
POS = st.floats(-0.6, 0.6)


@settings(max_examples=40, deadline=None)
@given(st.tuples(POS, POS, POS, ANGLES, ANGLES, ANGLES), st.sampled_from([BALL, HANDLE, PLATE]))
def test_gradients_match_central_finite_differences(xs, grasped) -> None:
    """∂c/∂x (translation and rotation parts) equals central differences at random poses."""
    cs = _all_terms(grasped)
    x = np.array(xs) + np.concatenate([T0, np.zeros(3)])
    h = 1e-6
    for term in cs.terms:
        _, g = term.value_and_grad(x)
        fd = np.array([(term.value(x + h * e) - term.value(x - h * e)) / (2 * h) for e in np.eye(6)])
        np.testing.assert_allclose(g, fd, atol=2e-5, rtol=1e-4, err_msg=term.name)


def test_value_and_grad_agree_with_value() -> None:
    cs = _all_terms(BALL)
    x = np.array([0.2, 0.1, 0.3, 0.4, -0.2, 0.7])
    for term in cs.terms:
        assert term.value_and_grad(x)[0] == pytest.approx(term.value(x), abs=1e-15)


def test_moving_feature_follows_the_pose_and_stationary_one_does_not() -> None:
    term = _term(f"{BALL_C} is directly above {CUP_CENTER} by 10 cm", BALL)
    ball_w = R0 @ BALL_OFFSET_G + T0
    x = np.array([0.3, -0.1, 0.2, 0.5, 0.1, -0.4])
    ball_now, cup_now = term.world_vectors(x)  # type: ignore[attr-defined]
    R = so3_exp(x[3:]) @ R0
    np.testing.assert_allclose(ball_now, R @ (R0.T @ (ball_w - T0)) + x[:3], atol=1e-12)
    np.testing.assert_allclose(cup_now, CUP_C, atol=1e-12)
    np.testing.assert_allclose(term.world_vectors(np.concatenate([T0, np.zeros(3)]))[0], ball_w, atol=1e-12)  # type: ignore[attr-defined]


def test_nothing_moves_without_a_grasp_except_the_robot() -> None:
    term = _term(f"{BALL_C} is directly above {CUP_CENTER} by 10 cm", None)
    x1, x2 = np.array([0.0, 0.0, 0.0, 0.1, 0.2, 0.3]), np.array([1.0, 2.0, 3.0, -0.3, 0.1, 0.0])
    assert term.value(x1) == term.value(x2) > 0
    assert np.all(term.value_and_grad(x1)[1] == 0)
    robot = _term(f"the center of the gripper of the robot is directly above {CUP_CENTER} by 10 cm", None)
    assert robot.value(_x(CUP_C + 0.1 * UP)) < 1e-12 < robot.value(x1)


def test_all_parts_of_the_grasped_object_move() -> None:
    cs = compile_stage(_stage(f"{BALL_C} is above {CUP_CENTER}"), CLOUDS, START, HANDLE)
    assert KNOB in cs.moving_parts and HANDLE in cs.moving_parts and CUP not in cs.moving_parts


def test_grasp_stage_terms() -> None:
    """A grasp stage: the reach term first; approach ∥ table normal, binormal ⟂ handle."""
    st_ = _stage(
        "the heading direction of the gripper approach of the robot is parallel to the normal of the surface of the table",
        "the heading direction of the gripper binormal of the robot is perpendicular to the heading direction of the handle of the teapot",
        kind=StageKind.GRASP, target=HANDLE,
    )
    handle_pts = CLOUDS.get(HANDLE)
    cs = compile_stage(st_, CLOUDS, START, None)
    reach, approach, binormal = cs.subgoal
    assert reach.name.startswith("grasp")
    assert len(cs.subgoal_relations) == 3
    c = center(handle_pts)
    # R = R0: approach = R0 ẑ, binormal = R0 ŷ; the handle is long along R0 x̂.
    assert reach.value(_x(c)) < 1e-12 and reach.value(_x(c + 0.02 * EX)) > 0.01
    w_level = -so3_log(R0)  # R = I: approach = +z (∥ table normal)
    assert approach.value(_x(c, w_level)) < 1e-9
    assert approach.value(_x(c)) > 0.01
    # binormal R0 ŷ is ⟂ the handle axis R0 x̂ at R0; turning 90° about the approach aligns them.
    assert binormal.value(_x(c)) < 1e-9
    w_turn = so3_log(R0 @ so3_exp(np.array([0, 0, math.pi / 2])) @ R0.T)
    assert binormal.value(_x(c, w_turn)) > 0.5
    assert approach.value(_x(c, w_turn)) == pytest.approx(approach.value(_x(c)), abs=1e-9)
    no_reach = compile_stage(st_, CLOUDS, START, None, grasp_reach=False)
    assert len(no_reach.subgoal) == 2


def test_release_and_path_only() -> None:
    rel = compile_stage(Stage("r", StageKind.RELEASE), CLOUDS, START, None)
    assert rel.terms == ()
    st_ = _stage(f"{BALL_C} is above {CUP_CENTER}", path=(f"the distance between {BALL_C} and {CUP_CENTER} remains unchanged",))
    full = compile_stage(st_, CLOUDS, START, BALL)
    only = compile_stage(st_, CLOUDS, START, BALL, path_only=True)
    assert len(full.subgoal) == 1 and len(full.path) == 1 and full.path[0].kind == "path"
    assert full.path[0].constraint is st_.paths[0] and full.subgoal[0].constraint is st_.subgoals[0]
    assert only.subgoal == () and len(only.path) == 1
    np.testing.assert_allclose(full.x0, np.concatenate([T0, np.zeros(3)]))
    assert set(full.costs(full.x0)) == {t.name for t in full.terms}


def test_missing_cloud_and_bad_description_raise_relation_errors() -> None:
    with pytest.raises(RelationError, match="the body of the ball"):
        compile_stage(_stage("the center of the body of the hoop is above the center of the body of the cup"), CLOUDS, START, BALL)
    with pytest.raises(RelationError, match="supported relations"):
        compile_stage(_stage("the ball is happy"), CLOUDS, START, BALL)


def test_terms_follow_the_cost_term_protocol_and_are_fast() -> None:
    cs = _all_terms(BALL)
    x = np.array([0.2, 0.1, 0.3, 0.4, -0.2, 0.7])
    for term in cs.terms:
        assert isinstance(term, CostTerm)
    n = 200
    t0 = time.perf_counter()
    for k in range(n):
        x[0] += 1e-7 * (k % 2)
        for term in cs.terms:
            term.value_and_grad(x)
    per_term = (time.perf_counter() - t0) / (n * len(cs.terms))
    assert per_term < 1e-3, per_term  # ~10 µs unloaded; generous for a shared machine


def test_articulation_anchors_do_not_move_with_the_grasped_object() -> None:
    """Holding a door's handle moves its panel, not its hinge; ``moving=`` overrides."""
    from geomanip.constraints.compile import Attachment

    handle, panel, hinge = PartRef("handle", "door"), PartRef("panel", "door"), PartRef("hinge", "door")
    att = Attachment(handle)
    assert att.moves(handle) and att.moves(panel) and not att.moves(hinge)
    assert Attachment(hinge).moves(handle)  # holding the hinge itself moves everything
    assert not Attachment(None).moves(panel)
    assert Attachment(None).moves(PartRef("arm", "robot"))
    only = Attachment(handle, frozenset({handle}))
    assert only.moves(handle) and not only.moves(panel)
    clouds = PartClouds(
        {
            handle: _grid(T0, np.array([0.05, 0.01, 0.01])),
            hinge: _grid(np.array([0.5, 0.0, 0.3]), np.array([0.005, 0.005, 0.3])),
        }
    )
    desc = "the distance between the center of the handle of the door and the axis of the hinge of the door remains unchanged"
    cs = compile_stage(_stage(path=(desc,)), clouds, START, handle)
    term = cs.path[0]
    assert hinge not in cs.moving_parts and handle in cs.moving_parts
    assert term.value(cs.x0) < 1e-12
    assert term.value(_x(T0 + np.array([0.1, 0.0, 0.0]))) > term.tolerance
    frozen = compile_stage(_stage(path=(desc,)), clouds, START, handle, moving=())
    assert frozen.path[0].value(_x(T0 + np.array([0.1, 0.0, 0.0]))) < 1e-12


def test_any_robot_part_comes_from_the_pose() -> None:
    term = _term("the center of the hand of the robot reaches the center of the body of the cup", None)
    assert term.value(_x(CUP_C)) < 1e-12


def test_rotation_target_is_relative_to_the_initial_pose() -> None:
    """When the held part turned since t = −2, "rotate by θ" is measured from t = −2."""
    cur = CLOUDS.get(HANDLE)
    c_cur = center(cur)
    Q = so3_exp(np.array([0.0, 0.0, 0.4]))
    c_init = c_cur + np.array([0.02, -0.01, 0.0])
    init = (cur - c_cur) @ Q.T + c_init  # the same tracked points, earlier
    clouds = PartClouds(dict(CLOUDS.current), {HANDLE: init})
    desc = "the area of the handle of the teapot rotates around the normal of the handle of the teapot by 30 degrees"
    term = compile_stage(_stage(desc), clouds, START, HANDLE).subgoal[0]
    c_ax, u = center(init), normal(init)
    Rt = _rot_about(u, math.radians(30))
    target0 = c_ax + Rt @ (c_init - c_ax)
    w = so3_log(Rt @ Q)
    t = target0 - Rt @ Q @ (c_cur - T0)
    assert term.value(_x(t, w)) < 1e-9
    assert term.value(_x(_ROT_T, _ROT_W)) > term.tolerance  # the answer ignoring t = −2 is wrong
