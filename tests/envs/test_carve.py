"""The shelf's middle stack is carved from the cameras alone (real MuJoCo), by perception
(:mod:`geomanip.perception.carve`) from the observation the adapter gives.

The simulator's shelf pose is read here, in the tests only, to check what the cameras gave.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
from collections.abc import Iterator

import numpy as np
import pytest
from numpy.typing import NDArray

from geomanip.envs.base import Observation
from geomanip.envs.metaworld import (
    GRIPPER_ROTATION,
    PERCEPTION_CAMERAS,
    MetaWorldEnv,
)
from geomanip.geometry.pose import Pose
from geomanip.perception import carve, frame_fit
from geomanip.perception.backproject import backproject, backproject_observation
from geomanip.perception.carve import carved_segmentation, support_height
from geomanip.perception.frame_fit import UprightFrame, fit_upright_frame

SEEDS = tuple(range(6))

FRONT_IN_BODY = np.array([0.0, -0.11, 0.0])
"""The shelf's front face (its boards' front edges) in the shelf body's frame, metres: the
fitted frame's origin is this point on the table."""

# Tolerances of the fitted frame against the simulator's pose (clean depth, metres/degrees).
ORIGIN_TOL_XY_M = 0.008
ORIGIN_TOL_Z_M = 0.003
YAW_TOL_DEG = 1.0


@pytest.fixture(scope="module")
def shelf() -> Iterator[MetaWorldEnv]:
    env = MetaWorldEnv("shelf-place", camera_size=(320, 240))
    yield env
    env.close()


def _ids(env: MetaWorldEnv) -> tuple[int, int, int]:
    ids = {p.label: p.segment_id for p in env.candidate_parts()}
    return ids["shelf"], ids["shelf.middle"], ids["tablelink"]


def _shelf_origin(env: MetaWorldEnv) -> NDArray[np.float64]:
    """TEST ONLY: the true frame origin, from the simulator's shelf pose (never yawed)."""
    return env.ground_truth.body_position("shelf") + FRONT_IN_BODY


def _true_region_local(env: MetaWorldEnv, points: NDArray[np.float64]) -> NDArray[np.float64]:
    """TEST ONLY: points in the true shelf frame (origin at the true front face)."""
    return np.asarray(points - _shelf_origin(env), dtype=np.float64)


def _region() -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    part = next(p for p in MetaWorldEnv("shelf-place", camera_size=(32, 24))._parts if p.label == "shelf.middle")
    assert part.region is not None
    return np.asarray(part.region[0]), np.asarray(part.region[1])


REGION_CENTRE, REGION_HALF = _region()


def _points(obs: Observation, mask: NDArray[np.bool_], depth: NDArray[np.floating]) -> NDArray[np.float64]:
    return backproject(mask & np.isfinite(depth) & (depth > 0), depth, obs.intrinsics, obs.T_world_camera)


def _shelf_mask(env: MetaWorldEnv, obs: Observation) -> NDArray[np.bool_]:
    """The whole shelf's pixels (the segmentation render's shelf, middle stack included)."""
    shelf_id, middle_id, _ = _ids(env)
    return np.isin(obs.segmentation, (shelf_id, middle_id))


def _fit(env: MetaWorldEnv, obs: Observation, depth: NDArray[np.floating] | None = None) -> UprightFrame:
    """The frame the carve fits: the whole shelf's points, the table's median height near it."""
    depth_m = obs.depth_m if depth is None else depth
    points = _points(obs, _shelf_mask(env, obs), depth_m)
    table = _points(obs, obs.segmentation == _ids(env)[2], depth_m)
    return fit_upright_frame(points, support_z_m=support_height(table, points))


def _arm_in_front(env: MetaWorldEnv) -> None:
    """Bring the open gripper to the front of the middle level: the arm then hides 10–25 %
    of the shelf's pixels, depending on the camera."""
    goal = env.ground_truth.goal_position()
    env.execute([Pose(GRIPPER_ROTATION, goal + np.array([0.0, -0.12, 0.0]))], gripper_closed=False)


@pytest.mark.parametrize("camera", PERCEPTION_CAMERAS)
def test_fitted_frame_matches_the_simulators_shelf_pose(shelf: MetaWorldEnv, camera: str) -> None:
    """Over seeds, with the shelf whole and with the arm in front of it, the frame fitted
    from one camera's shelf points is the true shelf frame within 8 mm across and in depth,
    3 mm in height and 1° of yaw."""
    for seed in SEEDS:
        for occlude in (False, True):
            shelf.reset(seed)
            if occlude:
                _arm_in_front(shelf)
            frame = _fit(shelf, shelf.observe(camera, rgb=False))
            err = frame.origin - _shelf_origin(shelf)
            assert np.all(np.abs(err[:2]) < ORIGIN_TOL_XY_M), (seed, occlude, err)
            assert abs(err[2]) < ORIGIN_TOL_Z_M, (seed, occlude, err)
            assert abs(np.degrees(frame.yaw_rad)) < YAW_TOL_DEG, (seed, occlude)


def _carved_points(env: MetaWorldEnv, obs: Observation) -> NDArray[np.float64]:
    _, middle_id, _ = _ids(env)
    return backproject_observation(obs, carved_segmentation(obs) == middle_id)


@pytest.mark.parametrize("camera", PERCEPTION_CAMERAS)
def test_carved_middle_stack_lies_in_the_true_region(shelf: MetaWorldEnv, camera: str) -> None:
    """Over seeds, with the shelf whole and with the arm in front of it: ≥ 97 % of the
    carved middle stack's points lie within 1 cm of the true region, ≥ 90 % of the shelf's
    points in the true region are carved, the centre of the part's 2–98 % box is within
    15 mm of that of the truly-in-region points, and within 6 cm (across and in depth; the
    seen part of the level is its front) and 5 cm (in height) of the goal."""
    _, middle_id, _ = _ids(shelf)
    for seed in SEEDS[:4]:
        for occlude in (False, True):
            shelf.reset(seed)
            if occlude:
                _arm_in_front(shelf)
            obs = shelf.observe(camera, rgb=False)
            points = _carved_points(shelf, obs)
            assert len(points) > 50, (seed, occlude)
            local = _true_region_local(shelf, points)
            near = np.all(np.abs(local - REGION_CENTRE) <= REGION_HALF + 0.01, axis=1)
            assert near.mean() >= 0.97, (seed, occlude, near.mean())
            whole_mask = _shelf_mask(shelf, obs) & (obs.depth_m > 0)
            whole = _points(obs, whole_mask, obs.depth_m)
            carved_flags = carved_segmentation(obs)[whole_mask] == middle_id
            truly = np.all(np.abs(_true_region_local(shelf, whole) - REGION_CENTRE) <= REGION_HALF, axis=1)
            assert carved_flags[truly].mean() >= 0.90, (seed, occlude, carved_flags[truly].mean())
            centre = np.mean(np.quantile(points, [0.02, 0.98], axis=0), axis=0)
            true_centre = np.mean(np.quantile(whole[truly], [0.02, 0.98], axis=0), axis=0)
            assert np.all(np.abs(centre - true_centre) < 0.015), (seed, occlude, centre - true_centre)
            off = centre - shelf.ground_truth.goal_position()
            assert np.all(np.abs(off[:2]) < 0.06) and abs(off[2]) < 0.05, (seed, occlude, off)


def _perturbed(depth: NDArray[np.float32], rng: np.random.Generator, kind: str) -> NDArray[np.float64]:
    d = depth.astype(np.float64)
    if kind == "noise":
        return d + rng.normal(0.0, 0.01, d.shape)
    if kind == "dropout":
        return np.where(rng.random(d.shape) < 0.3, 0.0, d)
    if kind == "scale+":
        return d * 1.03
    if kind == "scale-":
        return d * 0.97
    assert kind == "combined"
    d = d * 1.02 + rng.normal(0.0, 0.01, d.shape)
    return np.where(rng.random(d.shape) < 0.3, 0.0, d)


def test_the_adapter_leaves_the_carve_to_perception(shelf: MetaWorldEnv) -> None:
    """The adapter's segmentation has the whole shelf (no middle-stack pixel) and lists the
    part to carve; perception's candidates have the middle stack, taken from the shelf."""
    from geomanip.perception.candidates import candidates

    shelf.reset(0)
    obs = shelf.observe("corner", rgb=False)
    shelf_id, middle_id, _ = _ids(shelf)
    assert not (obs.segmentation == middle_id).any()
    assert [c.label for c in obs.carves] == ["shelf.middle"]
    by = {c.label: c for c in candidates(obs)}
    assert by["shelf.middle"].pixel_count > 100
    assert not (by["shelf.middle"].mask & by["shelf"].mask).any()
    assert (by["shelf.middle"].mask | by["shelf"].mask).sum() == (obs.segmentation == shelf_id).sum()


@pytest.mark.parametrize("kind", ["noise", "dropout", "scale+", "scale-", "combined"])
def test_carve_holds_up_under_depth_error(shelf: MetaWorldEnv, kind: str) -> None:
    """With depth noise σ = 10 mm, 30 % dropped pixels, ±3 % depth scale, or all at once
    (+2 % scale): from every camera, the carve of the perturbed depth gives ≥ 70 % of the
    shelf pixels that the true region holds, and ≥ 85 % of the pixels it gives are in it
    (pixels judged by their clean depth and the true pose). Measured minima (seeds 0–2, five
    cameras): noise 0.95 / 0.91, dropout 0.95 / 0.93, −3 % 0.96 / 0.89, combined 0.80 / 0.92;
    +3 % recall 0.75 (the shelf looks 3 % bigger, so the top of the level leaves the fixed
    region), precision 0.99."""
    rng = np.random.default_rng(7)
    _, middle_id, _ = _ids(shelf)
    for seed in SEEDS[:3]:
        shelf.reset(seed)
        for camera in PERCEPTION_CAMERAS:
            obs = shelf.observe(camera, rgb=False)
            depth = _perturbed(obs.depth_m, rng, kind).astype(np.float32)
            carved = carved_segmentation(dataclasses.replace(obs, depth_m=depth))
            mask = _shelf_mask(shelf, obs) & (depth > 0)
            clean_local = _true_region_local(shelf, _points(obs, mask, obs.depth_m))
            truth = np.all(np.abs(clean_local - REGION_CENTRE) <= REGION_HALF, axis=1)
            got = carved[mask] == middle_id
            recall = (got & truth).sum() / truth.sum()
            precision = (got & truth).sum() / max(1, got.sum())
            assert recall >= 0.7 and precision >= 0.85, (seed, camera, recall, precision)


class _Poisoned:
    """Stands in for the MetaWorld environment: any attribute read (model, data, ...) fails."""

    def __getattr__(self, name: str) -> object:
        raise AssertionError(f"the carve read the simulator ({name!r})")


def test_the_carve_reads_no_simulator_state(shelf: MetaWorldEnv, monkeypatch: pytest.MonkeyPatch) -> None:
    """The carve reads only the observation: with the simulator poisoned (any attribute read
    fails) it labels the same pixels as before."""
    shelf.reset(3)
    obs = shelf.observe("corner", rgb=False)
    before = np.array(carved_segmentation(obs))
    carve._cache.clear()
    monkeypatch.setattr(shelf, "_mw", _Poisoned())
    got = carved_segmentation(obs)
    np.testing.assert_array_equal(got, before)
    _, middle_id, _ = _ids(shelf)
    assert (got == middle_id).sum() > 100


FORBIDDEN = {"xpos", "xmat", "xquat", "qpos", "body_pos", "body_quat", "geom_xpos", "geom_xmat", "ground_truth"}


def test_no_pose_is_named_in_the_carve_or_the_fit() -> None:
    """Neither the carve nor the frame-fit module names a simulator pose attribute."""
    sources = {"carve": inspect.getsource(carve), "frame_fit": inspect.getsource(frame_fit)}
    for name, source in sources.items():
        names = {n.attr for n in ast.walk(ast.parse(source)) if isinstance(n, ast.Attribute)}
        names |= {n.id for n in ast.walk(ast.parse(source)) if isinstance(n, ast.Name)}
        assert not names & FORBIDDEN, (name, names & FORBIDDEN)


@pytest.mark.parametrize("sigma", [0.005, 0.01])
def test_noisy_depth_keeps_the_parts_extremes(shelf: MetaWorldEnv, sigma: float) -> None:
    """Under depth noise the carved part's bottom, left and back (the extreme-point features
    a program reads), measured along their own direction (the bottom's height, the left
    edge's x, the back's y), stay within 15 mm of the clean carve's: a pixel whose denoising
    window straddles a depth step (the middle board's edge over the lower level) is not
    carved, so no point of another surface gets in."""
    from geomanip.geometry.features import Side, extreme_point

    rng = np.random.default_rng(11)
    _, middle_id, _ = _ids(shelf)
    for seed in SEEDS[:3]:
        shelf.reset(seed)
        for camera in ("corner", "corner2", "corner3"):
            obs = shelf.observe(camera, rgb=False)
            clean = backproject_observation(obs, carved_segmentation(obs) == middle_id)
            noisy_depth = np.where(obs.depth_m > 0, obs.depth_m + rng.normal(0.0, sigma, obs.depth_m.shape),
                                   0.0).astype(np.float32)
            noisy_obs = dataclasses.replace(obs, depth_m=noisy_depth)
            noisy = backproject_observation(noisy_obs, carved_segmentation(noisy_obs) == middle_id)
            for side in (Side.BOTTOM, Side.LEFT, Side.BACK):
                gap = abs(float((extreme_point(noisy, side) - extreme_point(clean, side))
                                @ np.asarray(side.vector)))
                assert gap < 0.015, (seed, camera, side, gap)
