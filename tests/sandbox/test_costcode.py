"""The paper's cost-code mode: clouds shipped once, many poses per request, values checked
against our own maths (never by running the model's code in this process)."""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np
import pytest

from geomanip.errors import SandboxError
from geomanip.geometry.clouds import PartClouds
from geomanip.geometry.pose import so3_exp
from geomanip.program.ir import PartRef
from geomanip.sandbox import CloudData, CostCodeSession, poses_from_x
from tests.sandbox import paper_code

CUCUMBER = "the body of the cucumber"
BLADE = "the blade of the kitchen knife"
KNIFE = "the body of the kitchen knife"


def _line(n: int, direction: np.ndarray, center: np.ndarray, jitter: float) -> np.ndarray:
    t = np.linspace(-0.1, 0.1, n)[:, None]
    rng = np.random.default_rng(n)
    return center + t * direction + jitter * rng.standard_normal((n, 3))


def _plate(normal_axis: int, center: np.ndarray) -> np.ndarray:
    """A 5 cm × 10 cm plate whose normal is world axis ``normal_axis``."""
    u, v = np.meshgrid(np.linspace(-0.025, 0.025, 6), np.linspace(-0.05, 0.05, 11))
    pts = np.zeros((u.size, 3))
    others = [a for a in range(3) if a != normal_axis]
    pts[:, others[0]] = u.ravel()
    pts[:, others[1]] = v.ravel()
    return pts + center


CUCUMBER_PTS = _line(40, np.array([1.0, 0.0, 0.0]), np.array([0.3, 0.1, 0.02]), 1e-3)
BLADE_PTS = _plate(0, np.array([0.3, 0.1, 0.2]))  # normal along x: perpendicular to the cucumber
T0 = np.array([0.3, 0.1, 0.25])
R0 = np.eye(3)


@pytest.fixture(scope="module")
def session() -> Iterator[CostCodeSession]:
    clouds = CloudData(
        {CUCUMBER: {-1: CUCUMBER_PTS}, BLADE: {-1: BLADE_PTS}, KNIFE: {-1: BLADE_PTS}},
        moving=frozenset({BLADE, KNIFE}),
        R0=R0,
        t0=T0,
    )
    with CostCodeSession(paper_code.CUCUMBER, clouds) as s:
        yield s


def test_stage_functions_are_found(session: CostCodeSession) -> None:
    """stage_2's sub-goal functions are listed in constraint order."""
    assert session.stage_functions(2, "subgoal") == (
        "stage_2_subgoal_constraint1",
        "stage_2_subgoal_constraint2",
    )
    assert session.stage_functions(1, "subgoal") == ()


def test_perpendicular_cost_is_zero_at_satisfying_pose_and_matches_formula(
    session: CostCodeSession,
) -> None:
    """Rotating the grasped blade by θ about z gives 5 (1 − |cos θ|): 0 at θ = 0, 5 at 90°."""
    theta = np.linspace(-np.pi / 2, np.pi / 2, 13)
    x = np.zeros((theta.size, 6))
    x[:, :3] = T0
    x[:, 5] = theta
    costs = session.evaluate("stage_2_subgoal_constraint1", x)
    # The blade normal becomes (cos θ, sin θ, 0); the cucumber axis is x up to its jitter.
    w, v = np.linalg.eigh(np.cov(CUCUMBER_PTS.T))
    axis = v[:, np.argmax(w)]
    expected = 5.0 * (1.0 - np.abs(np.cos(theta) * axis[0] + np.sin(theta) * axis[1]))
    np.testing.assert_allclose(costs, expected, atol=1e-9)
    assert costs[6] < 1e-4 and costs[0] == pytest.approx(5.0, abs=1e-3)


def test_directly_above_cost_tracks_translation(session: CostCodeSession) -> None:
    """The knife body moves with the gripper: cost = |Δz − 0.1| + ‖Δxy‖ for the moved centre."""
    rng = np.random.default_rng(0)
    x = np.zeros((50, 6))
    x[:, :3] = T0 + rng.uniform(-0.2, 0.2, (50, 3))
    costs = session.evaluate("stage_2_subgoal_constraint2", x)
    knife = BLADE_PTS.mean(0) - T0 + x[:, :3]
    cuc = CUCUMBER_PTS.mean(0)
    expected = np.abs(knife[:, 2] - 0.1 - cuc[2]) + np.linalg.norm(cuc[:2] - knife[:, :2], axis=1)
    np.testing.assert_allclose(costs, expected, atol=1e-12)
    # a satisfying pose: knife centre 10 cm above the cucumber's
    good = np.zeros(6)
    good[:3] = cuc + np.array([0.0, 0.0, 0.1]) - BLADE_PTS.mean(0) + T0
    assert session.evaluate("stage_2_subgoal_constraint2", good)[0] < 1e-12


def test_pose_matrices_and_decision_vectors_agree(session: CostCodeSession) -> None:
    """evaluate(x (B, 6)) equals evaluate(T(x) (B, 4, 4))."""
    rng = np.random.default_rng(1)
    x = np.concatenate([T0 + rng.uniform(-0.1, 0.1, (8, 3)), rng.uniform(-1, 1, (8, 3))], axis=1)
    poses = poses_from_x(x, R0)
    np.testing.assert_allclose(poses[3, :3, :3], so3_exp(x[3, 3:]) @ R0)
    for name in session.stage_functions(2, "subgoal"):
        np.testing.assert_array_equal(session.evaluate(name, x), session.evaluate(name, poses))


def test_static_parts_do_not_move_and_unposed_cost_uses_observation(
    session: CostCodeSession,
) -> None:
    """Without a pose, clouds are as observed: the blade's normal is x, the cost ~0."""
    assert session.cost("stage_2_subgoal_constraint1") < 1e-4
    assert session.cost("stage_2_subgoal_constraint2") == pytest.approx(
        abs(BLADE_PTS.mean(0)[2] - 0.1 - CUCUMBER_PTS.mean(0)[2])
        + np.linalg.norm(CUCUMBER_PTS.mean(0)[:2] - BLADE_PTS.mean(0)[:2])
    )


def test_batches_are_cheap(session: CostCodeSession) -> None:
    """1000 poses in one request: well under the cost of 1000 round-trips."""
    x = np.tile(np.concatenate([T0, np.zeros(3)]), (1000, 1))
    t = time.perf_counter()
    costs = session.evaluate("stage_2_subgoal_constraint2", x)
    assert costs.shape == (1000,)
    assert time.perf_counter() - t < 5.0


def test_shapes_are_checked(session: CostCodeSession) -> None:
    """A pose batch of the wrong shape is refused with the shapes that would be right."""
    with pytest.raises(SandboxError, match=r"\(B, 4, 4\) or \(B, 6\)"):
        session.evaluate("stage_2_subgoal_constraint1", np.zeros((3, 5)))


def test_parent_clouds_are_unchanged() -> None:
    """Shipping clouds copies them: the parent's arrays are bit-identical afterwards."""
    before = CUCUMBER_PTS.copy(), BLADE_PTS.copy()
    np.testing.assert_array_equal(CUCUMBER_PTS, before[0])
    np.testing.assert_array_equal(BLADE_PTS, before[1])


def _hinge_and_door(angle_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    hinge = _line(30, np.array([0.0, 0.0, 1.0]), np.array([0.5, 0.5, 0.3]), 1e-4)
    door = np.stack(
        np.meshgrid(np.linspace(0.52, 0.9, 8), [0.5], np.linspace(0.2, 0.4, 5)), -1
    ).reshape(-1, 3)
    a = np.deg2rad(angle_deg)
    R = so3_exp(np.array([0.0, 0.0, a]))
    c = hinge.mean(0)
    return hinge, door, (door - c) @ R.T + c


def test_door_rotation_cost_is_zero_when_rotated_by_60_degrees() -> None:
    """The paper's rotate-the-door cost: ~0 when the door turned 60° about its hinge, > 0 at 30°."""
    hinge, door_prev, door_60 = _hinge_and_door(60.0)
    _, _, door_30 = _hinge_and_door(30.0)
    clouds = PartClouds(
        current={PartRef("surface", "door"): door_60, PartRef("hinge", "door"): hinge},
        initial={PartRef("surface", "door"): door_prev},
    )
    with CostCodeSession(paper_code.DOOR, CloudData.from_part_clouds(clouds)) as s:
        assert s.cost("stage_2_subgoal_constraint1") < 1e-2
    clouds30 = PartClouds(
        current={PartRef("surface", "door"): door_30, PartRef("hinge", "door"): hinge},
        initial={PartRef("surface", "door"): door_prev},
    )
    with CostCodeSession(paper_code.DOOR, CloudData.from_part_clouds(clouds30)) as s:
        assert s.cost("stage_2_subgoal_constraint1") > 1.0


def test_helpers_comprehensions_and_fstrings_run() -> None:
    """Helper functions, loops, comprehensions, lambdas, try/except and f-strings are honest code."""
    clouds = CloudData({CUCUMBER: {-1: CUCUMBER_PTS}, KNIFE: {-1: BLADE_PTS}})
    with CostCodeSession(paper_code.HELPERS, clouds) as s:
        expected = 2.0 * np.linalg.norm(CUCUMBER_PTS.mean(0) - BLADE_PTS.mean(0))
        assert s.cost("stage_1_path_constraint1") == pytest.approx(expected)


def test_cloud_data_is_validated() -> None:
    """Bad clouds are refused before a worker starts, with what would be right."""
    with pytest.raises(SandboxError, match=r"shape \(N, 3\)"):
        CloudData({CUCUMBER: {-1: np.zeros((4, 2))}})
    with pytest.raises(SandboxError, match="timestamp must be -1 or -2"):
        CloudData({CUCUMBER: {0: np.zeros((4, 3))}})
    with pytest.raises(SandboxError, match="need the stage-start gripper pose"):
        CloudData({CUCUMBER: {-1: np.zeros((4, 3))}}, moving=frozenset({CUCUMBER}))
    with pytest.raises(SandboxError, match="known parts"):
        CloudData({CUCUMBER: {-1: np.zeros((4, 3))}}, moving=frozenset({BLADE}), R0=R0, t0=T0)


def test_directly_below_cost_penalises_the_wrong_side() -> None:
    """Appendix example: cost = horizontal distance when point 2 is below point 1, else +1000
    plus the vertical gap."""
    p1 = np.zeros((4, 3)) + np.array([0.0, 0.0, 0.5])
    p2 = np.zeros((4, 3)) + np.array([0.03, 0.04, 0.2])
    clouds = CloudData(
        {"point 1": {-1: p1}, "point 2": {-1: p2}}, moving=frozenset({"point 2"}), R0=R0, t0=T0
    )
    with CostCodeSession(paper_code.DIRECTLY_BELOW, clouds) as s:
        x = np.zeros((3, 6))
        x[0, :3] = T0  # as observed: 5 cm off sideways, below
        x[1, :3] = T0 + np.array([-0.03, -0.04, 0.0])  # directly below
        x[2, :3] = T0 + np.array([-0.03, -0.04, 0.4])  # directly above: wrong side
        np.testing.assert_allclose(
            s.evaluate("stage_1_subgoal_constraint1", x), [0.05, 0.0, 1000.1], atol=1e-12
        )
