"""Cost-code terms: sandboxed model-written cost functions as CostTerms, and the typed fallback."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from geomanip.constraints.code_terms import (
    CodeRequest,
    CodeTerm,
    StaticCodeSource,
    code_clouds,
    compile_stage_with_fallback,
    function_name,
    open_code_session,
    robot_cloud,
)
from geomanip.constraints.term import CostTerm
from geomanip.errors import ConfigError, RelationError, SandboxError
from geomanip.geometry.clouds import PartClouds
from geomanip.geometry.pose import Pose, pose_from_x, so3_exp
from geomanip.program.ir import (
    Constraint,
    ConstraintKind,
    GeometricRef,
    PartRef,
    Stage,
    StageKind,
)
from geomanip.sandbox import CostCodeSession
from geomanip.solver.subgoal import solve_subgoal

CUP = PartRef("body", "cup")
CUP_CENTER = np.array([0.5, 0.0, 0.1])
GRIPPER = GeometricRef("center", "gripper", "robot")
CUP_REF = GeometricRef("center", "body", "cup")
START = Pose(so3_exp(np.array([0.0, 0.3, 0.0])), np.array([0.3, 0.2, 0.25]))

SPHERE = "the center of the gripper of the robot sits on the sphere of radius 20 cm around the center of the body of the cup"
ABOVE = "the center of the gripper of the robot is directly above the center of the body of the cup by 20 cm"

CODE = '''
def stage_1_subgoal_constraint1():
    """<"sub-goal constraints", "the center of the gripper of the robot", "the center of the body of the cup", "sphere">"""
    g = get_point_cloud("the gripper of the robot", -1).mean(axis=0)
    c = get_point_cloud("the body of the cup", -1).mean(axis=0)
    return abs(np.linalg.norm(g - c) - 0.2)


def stage_1_subgoal_constraint2():
    g = get_point_cloud("the gripper of the robot", -1).mean(axis=0)
    c = get_point_cloud("the body of the cup", -1).mean(axis=0)
    return float(np.linalg.norm(g[:2] - c[:2]) + abs(g[2] - c[2] - 0.2))


def approach_sideways():
    pts = get_point_cloud("the gripper approach of the robot", -1)
    w, v = np.linalg.eigh(np.cov(pts.T))
    d = v[:, -1]
    return float(d[0] ** 2)
'''

SPHERE_CODE = """
def stage_1_subgoal_constraint{k}():
    g = get_point_cloud("the gripper of the robot", -1).mean(axis=0)
    c = get_point_cloud("the body of the cup", -1).mean(axis=0)
    return abs(np.linalg.norm(g - c) - 0.2)
"""


def cup_cloud() -> np.ndarray:
    """A symmetric ring of points whose mean is exactly the cup centre."""
    a = np.linspace(0.0, 2 * np.pi, 24, endpoint=False)
    ring = np.stack([0.04 * np.cos(a), 0.04 * np.sin(a), np.zeros_like(a)], axis=1)
    return np.concatenate([ring + CUP_CENTER + [0, 0, dz] for dz in (-0.03, 0.0, 0.03)])


CLOUDS = PartClouds({CUP: cup_cloud()})


def stage(*descriptions: str) -> Stage:
    return Stage(
        "move above the cup",
        StageKind.MOVE,
        subgoals=tuple(Constraint(ConstraintKind.SUBGOAL, (GRIPPER, CUP_REF), d) for d in descriptions),
    )


def request(*names: str) -> CodeRequest:
    from geomanip.constraints.code_terms import CodeFunction

    st = stage(SPHERE)
    return CodeRequest(1, st, tuple(CodeFunction(n, st.subgoals[0]) for n in names),
                       code_clouds(CLOUDS, START, None))


@pytest.fixture(scope="module")
def session() -> Iterator[CostCodeSession]:
    with open_code_session(CODE, request("stage_1_subgoal_constraint1")) as s:
        yield s


def x_at(t: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    return np.concatenate([t, np.zeros(3) if w is None else w])


def test_value_is_zero_on_the_sphere_and_positive_off_it(session: CostCodeSession) -> None:
    """Cost 0 at a satisfying pose (any rotation), > 0 off it, equal to the radial error."""
    term = CodeTerm("sphere", "stage_1_subgoal_constraint1", session)
    assert isinstance(term, CostTerm)
    on = CUP_CENTER + 0.2 * np.array([0.6, 0.0, 0.8])
    assert term.value(x_at(on)) == pytest.approx(0.0, abs=1e-12)
    assert term.value(x_at(on, np.array([0.4, -0.2, 0.1]))) == pytest.approx(0.0, abs=1e-12)
    off = CUP_CENTER + np.array([0.0, 0.0, 0.35])
    assert term.value(x_at(off)) == pytest.approx(0.15, abs=1e-12)


def test_gradient_is_one_batched_central_difference(session: CostCodeSession) -> None:
    """The gradient matches the analytic one and costs exactly one worker request."""
    term = CodeTerm("sphere", "stage_1_subgoal_constraint1", session)
    t = CUP_CENTER + np.array([0.1, -0.05, 0.3])
    before = term.requests
    c, g = term.value_and_grad(x_at(t, np.array([0.1, 0.2, -0.3])))
    assert term.requests == before + 1
    d = t - CUP_CENTER
    assert c == pytest.approx(np.linalg.norm(d) - 0.2, abs=1e-12)
    np.testing.assert_allclose(g[:3], d / np.linalg.norm(d), atol=1e-6)
    np.testing.assert_allclose(g[3:], 0.0, atol=1e-6)  # the centre does not depend on rotation
    assert term.value(x_at(t, np.array([0.1, 0.2, -0.3]))) == c and term.requests == before + 1


@settings(max_examples=25, deadline=None)
@given(
    d=st.tuples(*[st.floats(-0.5, 0.5)] * 3).filter(lambda v: np.linalg.norm(v) > 0.05),
    w=st.tuples(*[st.floats(-1.0, 1.0)] * 3),
)
def test_gradient_matches_analytic_everywhere(
    session: CostCodeSession, d: tuple[float, float, float], w: tuple[float, float, float]
) -> None:
    """For any pose away from the kink, the central differences equal the analytic gradient."""
    dv = np.array(d)
    if abs(np.linalg.norm(dv) - 0.2) < 1e-3:
        return  # at the kink |‖d‖ - r| the two one-sided slopes differ
    term = CodeTerm("sphere", "stage_1_subgoal_constraint1", session)
    c, g = term.value_and_grad(x_at(CUP_CENTER + dv, np.array(w)))
    sign = np.sign(np.linalg.norm(dv) - 0.2)
    assert c == pytest.approx(abs(np.linalg.norm(dv) - 0.2), abs=1e-12)
    np.testing.assert_allclose(g[:3], sign * dv / np.linalg.norm(dv), atol=1e-5)
    np.testing.assert_allclose(g[3:], 0.0, atol=1e-5)


def test_rotation_gradient_matches_parent_side_differences(session: CostCodeSession) -> None:
    """A cost of the approach axis: the worker's gradient agrees with differences computed here."""
    term = CodeTerm("sideways", "approach_sideways", session)
    R0 = START.rotation

    def here(x: np.ndarray) -> float:
        return float(pose_from_x(x, R0).rotation[0, 2] ** 2)

    x = np.array([0.3, 0.1, 0.2, 0.2, -0.4, 0.3])
    c, g = term.value_and_grad(x)
    assert c == pytest.approx(here(x), abs=1e-9)
    h = 1e-6
    expected = np.array([(here(x + h * e) - here(x - h * e)) / (2 * h) for e in np.eye(6)])
    np.testing.assert_allclose(g, expected, atol=1e-5)
    assert np.abs(g[3:]).max() > 1e-2  # the rotation matters here


def test_robot_clouds_follow_the_pose() -> None:
    """Synthesised robot clouds: centre at t0, approach line along R0[:, 2]."""
    centre = robot_cloud(PartRef("gripper", "robot"), START)
    np.testing.assert_allclose(centre.mean(axis=0), START.translation, atol=1e-12)
    line = robot_cloud(PartRef("gripper approach", "robot"), START)
    _, v = np.linalg.eigh(np.cov(line.T))
    assert abs(v[:, -1] @ START.rotation[:, 2]) == pytest.approx(1.0)
    data = code_clouds(CLOUDS, START, None)
    assert "the body of the cup" in data.clouds and "the body of the cup" not in data.moving
    assert "the gripper approach of the robot" in data.moving


def test_missing_function_and_bad_cost_are_refused() -> None:
    """The session check: every requested function exists and gives a cost at the start."""
    with pytest.raises(SandboxError, match="stage_1_subgoal_constraint9"):
        open_code_session(CODE, request("stage_1_subgoal_constraint9"))
    bad = "def stage_1_subgoal_constraint1():\n    return -1.0\n"
    with pytest.raises(SandboxError, match=">= 0"):
        open_code_session(bad, request("stage_1_subgoal_constraint1"))


def test_auto_mode_codes_only_the_rejected_constraint() -> None:
    """The typed compiler rejects the sphere wording; auto mode writes only it as code, and the
    sub-goal solver drives both terms below tolerance."""
    st = stage(ABOVE, SPHERE)
    with pytest.raises(RelationError):
        compile_stage_with_fallback(st, CLOUDS, START, None, mode="typed")
    with pytest.raises(ConfigError, match="no code source"):
        compile_stage_with_fallback(st, CLOUDS, START, None, mode="auto")
    code = SPHERE_CODE.format(k=2)
    with compile_stage_with_fallback(st, CLOUDS, START, None, code_source=StaticCodeSource(code)) as fb:
        assert [type(t).__name__ for t in fb.subgoal] == ["GeometricTerm", "CodeTerm"]
        assert [r.function for r in fb.rejected] == ["stage_1_subgoal_constraint2"]
        assert "cannot read the constraint" in fb.rejected[0].error
        result = solve_subgoal(fb.subgoal, START)
        assert result.satisfied, result.costs
        np.testing.assert_allclose(result.pose.translation, CUP_CENTER + [0, 0, 0.2], atol=0.01)
        assert result.costs[SPHERE] < fb.code_terms[0].tolerance


def test_code_mode_codes_every_constraint() -> None:
    """mode='code' writes every constraint as code, numbered by its place in the stage."""
    st = stage(SPHERE, ABOVE)
    with compile_stage_with_fallback(st, CLOUDS, START, None, code_source=StaticCodeSource(CODE),
                                     mode="code") as fb:
        assert [t.function for t in fb.code_terms] == [function_name(1, ConstraintKind.SUBGOAL, k) for k in (1, 2)]
        assert fb.rejected == () and len(fb.subgoal) == 2
        result = solve_subgoal(fb.subgoal, START)
        assert result.satisfied
        np.testing.assert_allclose(result.pose.translation, CUP_CENTER + [0, 0, 0.2], atol=0.01)
    with pytest.raises(ConfigError, match="valid modes"):
        compile_stage_with_fallback(st, CLOUDS, START, None, mode="fancy")  # type: ignore[arg-type]


KNIFE = PartRef("blade", "knife")
BLADE_OFFSET = np.array([0.0, 0.0, -0.08])  # the blade hangs 8 cm below the gripper centre
BLADE_ABOVE = (
    "the center of the blade of the knife floats 10 cm over the center of the body of the cup,"
    " as if by magic"
)
BLADE_CODE = """
def stage_1_subgoal_constraint1():
    b = get_point_cloud("the blade of the knife", -1).mean(axis=0)
    c = get_point_cloud("the body of the cup", -1).mean(axis=0)
    return float(np.linalg.norm(b - (c + np.array([0.0, 0.0, 0.1]))))


def stage_1_path_constraint1():
    b = get_point_cloud("the blade of the knife", -1).mean(axis=0)
    b0 = get_point_cloud("the blade of the knife", -2).mean(axis=0)
    return max(0.0, b0[2] - 0.02 - b[2])
"""


def test_grasped_part_moves_with_the_gripper() -> None:
    """The held blade is placed at each candidate pose: the solved gripper sits the blade's
    offset above the blade's target; the path term (no lower than 2 cm under its start) holds
    at the start (where it reads the same cloud at t = -1 and -2) and along the solved path."""
    from geomanip.solver.path import solve_path

    blade = START.translation + START.rotation @ BLADE_OFFSET + np.array([[0.01, 0, 0], [-0.01, 0, 0]])
    clouds = PartClouds({CUP: cup_cloud(), KNIFE: blade})
    blade_ref = GeometricRef("center", "blade", "knife")
    st = Stage(
        "carry the knife over the cup",
        StageKind.MOVE,
        subgoals=(Constraint(ConstraintKind.SUBGOAL, (blade_ref, CUP_REF), BLADE_ABOVE),),
        paths=(Constraint(ConstraintKind.PATH, (blade_ref,), "the blade of the knife never dips far below where it started"),),
    )
    with compile_stage_with_fallback(st, clouds, START, KNIFE, code_source=StaticCodeSource(BLADE_CODE),
                                     mode="code") as fb:
        assert fb.session is not None and "the blade of the knife" in fb.session.clouds.moving
        sub = solve_subgoal(fb.subgoal, START)
        assert sub.satisfied, sub.costs
        blade_now = sub.pose.translation + sub.pose.rotation @ BLADE_OFFSET
        np.testing.assert_allclose(blade_now, CUP_CENTER + [0, 0, 0.1], atol=0.01)
        (path_term,) = fb.code_terms[1:]
        assert fb.path == (path_term,)
        assert path_term.value(fb.x0) == pytest.approx(0.0, abs=1e-12)
        path = solve_path(fb.path, START, sub.pose)
        assert path.satisfied
        assert all(costs[path_term.name] < path_term.tolerance for costs in path.control_costs)
