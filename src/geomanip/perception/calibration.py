"""Camera self-calibration from the robot in the image: extrinsics and depth scale, online.

A real RGB-D camera's reported pose is off by a few degrees and centimetres, and its depth by
1–3 %. The robot is in the image and its surface at this instant is known from its own
description and joint state (``Observation.robot_points``, proprioception); where the robot's
pixels (``Observation.robot_mask``) back-project is therefore a measurement of the camera's
error, refreshed at every observation while the arm moves.

Error model. The camera reports depth ``d' = k d`` (scale ``k``) and pose ``(R_b, c_b)``
(OpenCV camera → world) while the truth is ``(R_t, c_t)``. A pixel's back-projection in the
reported frame is ``x_b = R_b p' + c_b`` with ``p' = k p`` (back-projection is linear in depth),
and the true point is ``x = R_t p + c_t``. So, exactly,

    x = c_b + Δt + ΔR (x_b − c_b) / k,     ΔR = R_t R_bᵀ,  Δt = c_t − c_b,

a 7-parameter similarity about the reported camera centre. The corrected observation has
depth ``d' / k`` and pose ``(ΔR R_b, c_b + Δt)`` (:meth:`CameraCorrection.apply`), and every
later stage (parsing, grasp points, conditions) reads it as if the camera were calibrated.

Fit. ``θ = (ω, Δt, u)`` with ``ΔR = exp([ω]×)`` and ``k = eᵘ``; robust Gauss–Newton ICP of the
robot's observed points onto the robot's model surface (point-to-plane: nearest model point and its
normal, re-associated each iteration; residuals beyond a shrinking gate are dropped, so pixels of an object the hand
holds or edge pixels do not pull). With ``y = ΔR (x_b − c_b) e^{−u}`` the Jacobian of
``x(θ)`` is ``∂x/∂Δt = I``, ``∂x/∂ω = −[y]×`` (a left perturbation) and ``∂x/∂u = −y``. The fit
starts from the previous observation's estimate (the camera's error is constant; the robot's
pose differs at each observation, which adds constraints over the episode) and is accepted
only when enough of the robot was seen and the inliers' median residual is small; otherwise
the previous estimate is kept.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from geomanip.envs.base import Observation
from geomanip.geometry.pose import so3_exp, so3_log

log = logging.getLogger(__name__)

COST_CAP_M = 0.03
"""Each point's distance to the robot's model is capped at this in the fit's quality score
(mean capped distance): a fit must not score worse than its starting estimate."""


@dataclass(frozen=True)
class CalibrationConfig:
    """Settings of :class:`SelfCalibrator`.

    Attributes:
        max_points: robot pixels used per fit (a deterministic subsample).
        min_points: fewer valid robot pixels than this: no fit (the previous estimate stays).
        iterations: Gauss–Newton ICP iterations per fit.
        gate_m: the correspondence gate at the first iteration, metres; it shrinks to
            ``final_gate_m`` over the iterations.
        final_gate_m: the gate at the last iteration, metres.
        accept_median_m: a fit whose inliers' median ``|r|`` exceeds this is refused (depth
            noise of σ gives a median of about 0.67 σ; 8 mm: noise up to ~12 mm).
        min_inlier_fraction: a fit keeping fewer of the points than this is refused.
        crop_margin_m: model points farther than this from the observed points' box are not
            searched.
        max_rotation_deg: a fit rotating the camera by more than this is refused.
        max_translation_m: a fit moving the camera by more than this is refused.
        max_scale_error: a fit with ``|k − 1|`` above this is refused.
        refine_iterations: iterations when starting from an accepted estimate (the camera's
            error is constant: later fits only refine it), with gates from ``refine_gate_m``
            down to ``final_gate_m``.
        refine_gate_m: the first gate of a refinement, metres.
        refine_points: robot pixels used per refinement.
        median_half: each robot pixel's depth is the median over a ``(2h + 1)²`` window of
            robot pixels (0: the raw depth).
    """

    max_points: int = 1500
    min_points: int = 150
    iterations: int = 25
    gate_m: float = 0.12
    final_gate_m: float = 0.01
    accept_median_m: float = 0.008
    min_inlier_fraction: float = 0.8
    crop_margin_m: float = 0.15
    max_rotation_deg: float = 8.0
    max_translation_m: float = 0.08
    max_scale_error: float = 0.08
    refine_iterations: int = 4
    refine_gate_m: float = 0.03
    refine_points: int = 600
    median_half: int = 2


@dataclass(frozen=True)
class CameraCorrection:
    """``x = c_b + Δt + ΔR (x_b − c_b) / k`` (module docstring).

    Attributes:
        rotation: ΔR, (3, 3).
        translation_m: Δt, (3,), metres.
        depth_scale: k, reported depth / true depth.
    """

    rotation: NDArray[np.float64]
    translation_m: NDArray[np.float64]
    depth_scale: float

    @classmethod
    def identity(cls) -> CameraCorrection:
        return cls(np.eye(3), np.zeros(3), 1.0)

    @property
    def rotation_deg(self) -> float:
        """The angle of ΔR, degrees."""
        c = (float(np.trace(self.rotation)) - 1.0) / 2.0
        return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))

    def points(self, x_b: NDArray[np.float64], centre: NDArray[np.float64]) -> NDArray[np.float64]:
        """Corrected world points of reported-world points ``x_b`` (N, 3) seen from a camera
        reported at ``centre``."""
        c = np.asarray(centre, dtype=np.float64)
        return np.asarray(c + self.translation_m + (np.asarray(x_b) - c) @ self.rotation.T
                          / self.depth_scale, dtype=np.float64)

    def apply(self, obs: Observation) -> Observation:
        """``obs`` with depth ``d / k`` and pose ``(ΔR R_b, c_b + Δt)``."""
        T = np.array(obs.T_world_camera, dtype=np.float64, copy=True)
        T[:3, :3] = self.rotation @ T[:3, :3]
        T[:3, 3] = T[:3, 3] + self.translation_m
        depth = (np.asarray(obs.depth_m, dtype=np.float32) / np.float32(self.depth_scale))
        return dataclasses.replace(obs, depth_m=depth.astype(np.float32), T_world_camera=T)

    def to_json(self) -> dict[str, Any]:
        return {"rotation_deg": round(self.rotation_deg, 4),
                "translation_cm": [round(float(v) * 100, 3) for v in self.translation_m],
                "depth_scale": round(float(self.depth_scale), 5)}


@dataclass(frozen=True)
class FitResult:
    """One fit: the estimate, whether it was accepted, and its quality."""

    correction: CameraCorrection
    accepted: bool
    points: int
    inliers: int
    median_m: float
    reason: str
    seconds: float

    def to_json(self) -> dict[str, Any]:
        return {**self.correction.to_json(), "accepted": self.accepted, "points": self.points,
                "inliers": self.inliers, "median_mm": round(self.median_m * 1000, 3),
                "reason": self.reason, "seconds": round(self.seconds, 4)}


def fit_correction(
    x_b: NDArray[np.float64],
    centre: NDArray[np.float64],
    model: NDArray[np.float64],
    normals: NDArray[np.float64],
    initial: CameraCorrection,
    config: CalibrationConfig = CalibrationConfig(),
    *,
    refine: bool = False,
) -> tuple[CameraCorrection, int, float]:
    """Robust point-to-plane ICP of reported-world points ``x_b`` (N, 3) onto ``model`` points
    (M, 3) with unit ``normals`` (M, 3): each iteration pairs every point with its nearest
    model point ``m`` within the gate, takes the residual ``r = n · (x(θ) − m)`` and one
    Gauss–Newton step on ``Σ w r²`` (Huber weights ``w``).

    With ``refine`` the gates start at ``config.refine_gate_m`` for ``refine_iterations``
    iterations (a warm start from an accepted estimate). Returns the correction, the inliers
    at the last iteration and their median ``|r|`` (m).
    """
    c = np.asarray(centre, dtype=np.float64)
    rel = np.asarray(x_b, dtype=np.float64) - c
    corr = initial
    # only the model near where the points are (with the first gate to spare)
    first = corr.points(x_b, c)
    lo, hi = first.min(0) - config.crop_margin_m, first.max(0) + config.crop_margin_m
    near = np.all((model >= lo) & (model <= hi), axis=1)
    if int(near.sum()) < 12:
        return corr, 0, float("inf")
    ref, ref_n = model[near], normals[near]
    tree = cKDTree(ref)

    def cost(k: CameraCorrection) -> float:
        """Mean point-to-model distance, each capped at ``COST_CAP_M``."""
        d, _ = tree.query(c + k.translation_m + (rel @ k.rotation.T) / k.depth_scale,
                          distance_upper_bound=COST_CAP_M)
        return float(np.mean(np.minimum(d, COST_CAP_M)))

    start_cost = cost(corr)
    inliers, median = 0, float("inf")
    gates = (np.geomspace(config.refine_gate_m, config.final_gate_m, config.refine_iterations)
             if refine else np.geomspace(config.gate_m, config.final_gate_m, config.iterations))
    sigma = 0.0
    for planned in gates:
        # never gate below three robust standard deviations of the residuals (depth noise)
        gate = max(float(planned), 3.0 * sigma)
        y = (rel @ corr.rotation.T) / corr.depth_scale
        x = c + corr.translation_m + y
        dist, idx = tree.query(x, distance_upper_bound=gate)
        keep = np.isfinite(dist)
        inliers = int(keep.sum())
        if inliers < 12:
            return corr, inliers, float("inf")
        j = idx[keep]
        n = ref_n[j]
        yk = y[keep]
        r = np.einsum("ij,ij->i", n, x[keep] - ref[j])
        median = float(np.median(np.abs(r)))
        sigma = 1.4826 * median
        # rows n^T [−[y]×, I, −y]: n^T(−[y]× δω) = (y × n) · δω
        J = np.concatenate([np.cross(yk, n), n, -np.einsum("ij,ij->i", n, yk)[:, None]], axis=1)
        delta = max(gate / 4.0, 5e-4)
        w = np.where(np.abs(r) <= delta, 1.0, delta / np.maximum(np.abs(r), 1e-12))
        H = J.T @ (J * w[:, None]) + 1e-9 * np.eye(7)
        step = -np.linalg.solve(H, J.T @ (w * r))
        corr = CameraCorrection(
            rotation=so3_exp(step[0:3]) @ corr.rotation,
            translation_m=corr.translation_m + step[3:6],
            depth_scale=float(corr.depth_scale * np.exp(step[6])),
        )
    end_cost = cost(corr)
    if end_cost > 1.05 * start_cost + 1e-4:  # ICP made it worse: keep where it started
        return initial, inliers, float("inf")
    return corr, inliers, median


class SelfCalibrator:
    """Estimates one camera's :class:`CameraCorrection` from the robot in its observations and
    applies it (:meth:`correct`). One per episode and camera; the estimate carries over from
    observation to observation.
    """

    def __init__(self, config: CalibrationConfig | None = None) -> None:
        self.config = config or CalibrationConfig()
        self.correction = CameraCorrection.identity()
        self.fits: list[FitResult] = []
        self._rng = np.random.default_rng(0)
        self._calibrated = False
        self._sum_w = 0.0
        self._sum_theta = np.zeros(7)

    def _robot_points(self, obs: Observation) -> NDArray[np.float64] | None:
        """World points (in the observation's reported frame) of a deterministic subsample of
        the robot's pixels, each with the median depth of the robot's valid pixels in its
        ``(2h + 1)²`` neighbourhood (``h`` = ``config.median_half``): the median keeps edges
        and takes most of the per-pixel depth noise out. Pixels on the mask's border are
        skipped (their depth mixes robot and background)."""
        if (obs.robot_mask is None or obs.robot_points is None or obs.robot_normals is None
                or len(obs.robot_points) == 0):
            return None
        mask = np.asarray(obs.robot_mask, dtype=bool)
        depth = np.asarray(obs.depth_m, dtype=np.float64)
        valid = mask & np.isfinite(depth) & (depth > 0)
        inner = valid.copy()
        inner[1:, :] &= mask[:-1, :]
        inner[:-1, :] &= mask[1:, :]
        inner[:, 1:] &= mask[:, :-1]
        inner[:, :-1] &= mask[:, 1:]
        rows, cols = np.nonzero(inner)
        limit = self.config.refine_points if self._calibrated else self.config.max_points
        if len(rows) > limit:
            pick = self._rng.choice(len(rows), limit, replace=False)
            rows, cols = rows[pick], cols[pick]
        h = int(self.config.median_half)
        if h > 0 and len(rows):
            H, W = depth.shape
            off = np.arange(-h, h + 1)
            rr = np.clip(rows[:, None, None] + off[None, :, None], 0, H - 1)
            cc = np.clip(cols[:, None, None] + off[None, None, :], 0, W - 1)
            patch = np.where(valid[rr, cc], depth[rr, cc], np.nan).reshape(len(rows), -1)
            d = np.nanmedian(patch, axis=1)
        else:
            d = depth[rows, cols]
        K = obs.intrinsics
        cam = np.stack([(cols - K.cx) * d / K.fx, (rows - K.cy) * d / K.fy, d], axis=1)
        T = np.asarray(obs.T_world_camera, dtype=np.float64)
        return np.asarray(cam @ T[:3, :3].T + T[:3, 3], dtype=np.float64)

    def update(self, obs: Observation) -> FitResult:
        """Fit on ``obs`` (starting from the current estimate) and keep the result if it is
        accepted."""
        t0 = time.perf_counter()
        cfg = self.config
        pts = self._robot_points(obs)
        centre = np.asarray(obs.T_world_camera, dtype=np.float64)[:3, 3]
        if pts is None or len(pts) < cfg.min_points:
            n = 0 if pts is None else len(pts)
            res = FitResult(self.correction, False, n, 0, float("inf"),
                            f"only {n} robot points (< {cfg.min_points})", time.perf_counter() - t0)
            self.fits.append(res)
            return res
        assert obs.robot_points is not None and obs.robot_normals is not None
        corr, inliers, median = fit_correction(pts, centre, np.asarray(obs.robot_points),
                                               np.asarray(obs.robot_normals), self.correction, cfg,
                                               refine=self._calibrated)
        reason = ""
        if inliers < cfg.min_inlier_fraction * len(pts):
            reason = f"{inliers} of {len(pts)} points matched the robot"
        elif median > cfg.accept_median_m:
            reason = f"median residual {median * 1000:.1f} mm > {cfg.accept_median_m * 1000:.1f} mm"
        elif corr.rotation_deg > cfg.max_rotation_deg:
            reason = f"rotation {corr.rotation_deg:.1f}° > {cfg.max_rotation_deg}°"
        elif float(np.linalg.norm(corr.translation_m)) > cfg.max_translation_m:
            reason = f"translation {np.linalg.norm(corr.translation_m) * 100:.1f} cm too large"
        elif abs(corr.depth_scale - 1.0) > cfg.max_scale_error:
            reason = f"depth scale {corr.depth_scale:.3f} out of range"
        accepted = not reason
        if accepted:
            self.correction = self._fuse(corr, inliers)
            self._calibrated = True
        res = FitResult(corr, accepted, len(pts), inliers, median, reason or "accepted",
                        time.perf_counter() - t0)
        self.fits.append(res)
        return res

    def _fuse(self, corr: CameraCorrection, weight: float) -> CameraCorrection:
        """The inlier-weighted mean of the accepted fits' parameters ``(log ΔR, Δt, log k)``:
        the camera's error is constant, so each accepted fit is one more measurement of it
        (depth noise averages out over the episode)."""
        theta = np.concatenate([so3_log(corr.rotation), corr.translation_m, [np.log(corr.depth_scale)]])
        self._sum_w += float(weight)
        self._sum_theta += float(weight) * theta
        mean = self._sum_theta / self._sum_w
        return CameraCorrection(so3_exp(mean[0:3]), mean[3:6], float(np.exp(mean[6])))

    def correct(self, obs: Observation) -> Observation:
        """Update the estimate from ``obs`` and return ``obs`` corrected by it."""
        self.update(obs)
        return self.correction.apply(obs)
