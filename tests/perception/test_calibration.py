"""Camera self-calibration from the robot in the image (real MuJoCo renders).

Properties: the robot's model lies where an exact camera sees it; the correction's algebra is
exact; the fit recovers a drawn miscalibration (rotation, shift, depth scale) from one
observation and leaves an exact camera alone; a view without enough robot is refused and
changes nothing.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial import cKDTree

from geomanip.envs.metaworld import MetaWorldEnv
from geomanip.envs.perturb import CameraPerturbation, PerturbedEnv
from geomanip.envs.render import mujoco
from geomanip.envs.robot_model import RobotSurface, geom_surface_samples
from geomanip.geometry.pose import so3_exp
from geomanip.perception.backproject import backproject
from geomanip.perception.calibration import CameraCorrection, SelfCalibrator, fit_correction

CAMERAS = ("corner", "corner2", "corner3", "corner4", "topview")


@pytest.fixture(scope="module")
def env() -> MetaWorldEnv:
    e = MetaWorldEnv("basketball")
    e.reset(0)
    yield e
    e.close()


def _angle_deg(R: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))


def test_box_samples_lie_on_the_box_with_outward_normals() -> None:
    """A box's samples are on its faces (one coordinate at ±half) and each normal is the unit
    face normal pointing out (n · p = the half-size along it)."""
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><geom type='box' size='0.03 0.05 0.02'/></worldbody></mujoco>")
    pts, nrm = geom_surface_samples(model, 0, 0.005)
    half = np.array([0.03, 0.05, 0.02])
    assert len(pts) > 100
    on_face = np.isclose(np.abs(pts), half, atol=1e-12).any(axis=1)
    assert on_face.all()
    assert np.allclose(np.linalg.norm(nrm, axis=1), 1.0)
    assert np.allclose(np.einsum("ij,ij->i", nrm, pts), np.abs(nrm) @ half)


def test_cylinder_and_sphere_samples_lie_on_their_surfaces() -> None:
    """Round geoms: every sample is on the analytic surface and its normal is the gradient."""
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><geom type='cylinder' size='0.04 0.06'/>"
        "<geom type='sphere' size='0.05' pos='1 0 0'/></worldbody></mujoco>")
    pts, nrm = geom_surface_samples(model, 0, 0.005)
    radial = np.linalg.norm(pts[:, :2], axis=1)
    on_side = np.isclose(radial, 0.04) & (np.abs(pts[:, 2]) <= 0.06 + 1e-12)
    on_cap = np.isclose(np.abs(pts[:, 2]), 0.06) & (radial <= 0.04 + 1e-12)
    assert (on_side | on_cap).all()
    assert np.allclose(np.linalg.norm(nrm, axis=1), 1.0)
    pts, nrm = geom_surface_samples(model, 1, 0.005)
    assert np.allclose(np.linalg.norm(pts, axis=1), 0.05)
    assert np.allclose(nrm * 0.05, pts)


@pytest.mark.parametrize("camera", CAMERAS)
def test_the_robot_model_is_where_an_exact_camera_sees_the_robot(env: MetaWorldEnv, camera: str) -> None:
    """Back-projected robot pixels of an exact camera lie on the robot's model surface: median
    point-to-plane distance under 1 mm (the model is sampled every 1 cm; the plane through the
    nearest sample absorbs the spacing)."""
    obs = env.observe(camera, rgb=False)
    assert obs.robot_mask is not None and obs.robot_points is not None
    assert obs.robot_normals is not None
    pts = backproject(obs.robot_mask, obs.depth_m, obs.intrinsics, obs.T_world_camera)
    assert len(pts) > 500
    _, j = cKDTree(obs.robot_points).query(pts)
    r = np.einsum("ij,ij->i", obs.robot_normals[j], pts - obs.robot_points[j])
    assert float(np.median(np.abs(r))) < 1e-3


def test_robot_surface_follows_the_geom_poses(env: MetaWorldEnv) -> None:
    """``world`` is ``R_g p + t_g`` per geom: moving a geom's pose moves its samples alike."""
    surf = RobotSurface.of(env._mw.model, [29, 31])
    xpos = np.zeros((env._mw.model.ngeom, 3))
    xmat = np.tile(np.eye(3).reshape(1, 9), (env._mw.model.ngeom, 1))
    base = surf.world(xpos, xmat)
    R = so3_exp(np.array([0.1, -0.2, 0.3]))
    xpos[29] = [0.1, 0.2, 0.3]
    xmat[29] = R.reshape(9)
    moved = surf.world(xpos, xmat)
    n0 = len(surf.local[0])
    assert np.allclose(moved[:n0], base[:n0] @ R.T + xpos[29])
    assert np.allclose(moved[n0:], base[n0:])


def test_the_true_correction_undoes_a_miscalibration_exactly(env: MetaWorldEnv) -> None:
    """``x = c_b + Δt + ΔR (x_b − c_b) / k`` with the true ΔR, Δt, k maps every perturbed
    back-projection onto the true one (to float precision), and ``apply`` does the same to the
    observation."""
    obs = env.observe("corner", rgb=False)
    k = 1.03
    dR = so3_exp(np.radians(2.5) * np.array([0.6, 0.0, 0.8]))
    shift = np.array([0.01, -0.015, 0.005])
    T_true = obs.T_world_camera
    T_rep = T_true.copy()
    T_rep[:3, :3] = dR.T @ T_true[:3, :3]
    T_rep[:3, 3] = T_true[:3, 3] - shift
    bad = dataclasses.replace(obs, depth_m=(obs.depth_m * k).astype(np.float32), T_world_camera=T_rep)
    mask = obs.segmentation >= 0
    true_pts = backproject(mask, obs.depth_m, obs.intrinsics, T_true)
    corr = CameraCorrection(dR, shift, k)
    fixed = corr.points(backproject(mask, bad.depth_m, bad.intrinsics, T_rep), T_rep[:3, 3])
    assert np.allclose(fixed, true_pts, atol=2e-6)
    applied = corr.apply(bad)
    again = backproject(mask, applied.depth_m, applied.intrinsics, applied.T_world_camera)
    assert np.allclose(again, true_pts, atol=2e-6)


@pytest.mark.parametrize("spec", [
    "depth-scale=1.03,extrinsic-rot-deg=3,extrinsic-trans-cm=2",
    "depth-scale=0.97,extrinsic-rot-deg=3",
    "depth-noise=0.01,depth-dropout=0.3,depth-scale=1.02,extrinsic-rot-deg=2,extrinsic-trans-cm=1",
])
@pytest.mark.parametrize("camera", CAMERAS)
def test_one_observation_recovers_the_miscalibration(camera: str, spec: str) -> None:
    """From one perturbed observation, the corrected back-projection of the scene's objects is
    within 5 mm of the truth at the 95th percentile (the drawn error moves them by up to
    ~10 cm), and the corrected camera's rotation is within 0.3° of the true one."""
    base = MetaWorldEnv("assembly")
    env = PerturbedEnv(base, CameraPerturbation.parse(spec))
    try:
        env.reset(3)
        true_obs = base.observe(camera, rgb=False)
        obs = env.observe(camera, rgb=False)
        cal = SelfCalibrator()
        res = cal.update(obs)
        assert res.accepted, res.reason
        fixed = cal.correction.apply(obs)
        assert _angle_deg(fixed.T_world_camera[:3, :3] @ true_obs.T_world_camera[:3, :3].T) < 0.3
        mask = (true_obs.segmentation >= 0) & (obs.depth_m > 0)
        truth = backproject(mask, true_obs.depth_m, true_obs.intrinsics, true_obs.T_world_camera)
        # the geometric error alone: the true depth through the corrected camera
        clean = dataclasses.replace(fixed, depth_m=(true_obs.depth_m * env.perturbation.depth_scale
                                                   / cal.correction.depth_scale).astype(np.float32))
        seen = backproject(mask, clean.depth_m, clean.intrinsics, clean.T_world_camera)
        err = np.linalg.norm(seen - truth, axis=1)
        assert float(np.percentile(err, 95)) < 0.005
        uncorrected = backproject(mask, obs.depth_m, obs.intrinsics, obs.T_world_camera)
        before = np.linalg.norm(uncorrected - truth, axis=1)
        assert float(np.median(before)) > 3 * float(np.median(err))
    finally:
        env.close()


@pytest.mark.parametrize("camera", CAMERAS)
def test_an_exact_camera_is_left_alone(env: MetaWorldEnv, camera: str) -> None:
    """No error in, (almost) no correction out: the scene's object points move by under
    1.5 mm at the 95th percentile, the camera turns by under 0.05°, the scale stays within
    0.2 % (shift and scale trade off along the view: the points are what matter)."""
    cal = SelfCalibrator()
    obs = env.observe(camera, rgb=False)
    for _ in range(3):
        cal.update(obs)
    c = cal.correction
    assert c.rotation_deg < 0.05
    assert abs(c.depth_scale - 1.0) < 2e-3
    mask = obs.segmentation >= 0
    before = backproject(mask, obs.depth_m, obs.intrinsics, obs.T_world_camera)
    fixed = c.apply(obs)
    after = backproject(mask, fixed.depth_m, fixed.intrinsics, fixed.T_world_camera)
    assert float(np.percentile(np.linalg.norm(after - before, axis=1), 95)) < 1.5e-3


def test_without_the_robot_nothing_changes(env: MetaWorldEnv) -> None:
    """An observation without the robot's mask (or with too little of it) gives a refused fit
    and the identity; a mask over garbage depth is refused too."""
    obs = env.observe("corner", rgb=False)
    cal = SelfCalibrator()
    none = dataclasses.replace(obs, robot_mask=None)
    res = cal.update(none)
    assert not res.accepted and "robot points" in res.reason
    tiny = np.zeros_like(obs.robot_mask)
    tiny[0, :5] = True
    assert not cal.update(dataclasses.replace(obs, robot_mask=tiny)).accepted
    rng = np.random.default_rng(0)
    garbage = dataclasses.replace(obs, depth_m=rng.uniform(0.5, 3.0, obs.depth_m.shape).astype(np.float32))
    assert not cal.update(garbage).accepted
    assert cal.correction.rotation_deg == 0.0 and cal.correction.depth_scale == 1.0
    assert cal.correction.apply(obs).T_world_camera.tolist() == obs.T_world_camera.tolist()


def test_fit_does_not_leave_a_good_start() -> None:
    """Points exactly on the model, started from the truth: the fit stays there."""
    rng = np.random.default_rng(1)
    model = rng.uniform(-0.3, 0.3, (4000, 3))
    model[:, 2] = 0.0
    model = np.concatenate([model, model[:2000] @ so3_exp(np.array([np.pi / 2, 0, 0])).T])
    normals = np.where(np.abs(model[:, 2:3]) < 1e-9, [[0, 0, 1.0]], [[0, 1.0, 0]])
    centre = np.array([0.0, -1.0, 1.0])
    corr, inliers, median = fit_correction(model[::7], centre, model, normals,
                                           CameraCorrection.identity())
    assert corr.rotation_deg < 0.01 and np.linalg.norm(corr.translation_m) < 1e-4
    assert inliers > 0 and median < 1e-4
