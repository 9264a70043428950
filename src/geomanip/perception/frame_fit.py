"""Fit the frame of an upright box-like object (a shelf) to its back-projected point cloud.

Used to find a sub-part of an object that the segmentation does not give (the shelf's middle
stack) from the cameras alone: fit the object's frame from its own points, then take the
points inside a region box given in that frame (:func:`points_in_region`).

**The frame.** The object stands upright on a horizontal support (the table; world ``+z`` is
up) and may be yawed by ``ψ`` about ``z``. Its frame ``F`` has

* origin ``o``: the bottom centre of the front face — centred across the width, on the front
  face, at the height of the support;
* axes ``x̂ = (cos ψ, sin ψ, 0)`` along the width, ``ŷ = (−sin ψ, cos ψ, 0)`` from the front
  face toward the back, ``ẑ = (0, 0, 1)``.

A world point ``p`` (metres) has local coordinates ``q = Rᵀ (p − o)`` with ``R = [x̂ ŷ ẑ]``.

**The fit** (lengths in metres, angles in radians):

1. The cloud is voxel-downsampled (``voxel_m``), so each surface counts by its area, not by
   how many pixels it covers (near surfaces cover more).
2. *Yaw.* The object's boards and walls are planes ``x = const`` or ``y = const`` in its frame,
   so at the right yaw the rotated horizontal coordinates pile up in few bins:
   ``ψ̂ = argmax_ψ S(ψ)``, ``S(ψ) = Σ_b h_x(b)² + Σ_b h_y(b)²``, where ``h_x``, ``h_y`` are the
   histograms (bins of ``yaw_bin_m``; soft: each point split between its two nearest bin
   centres, so that ``S`` is smooth in ``ψ`` and does not depend on where bin edges fall) of ``x cos ψ + y sin ψ`` and
   ``−x sin ψ + y cos ψ``, over
   ``|ψ| ≤ max_yaw_rad`` (searched on a grid of ``yaw_step_rad``, then a tenth of it; < 45°, so ``x̂`` is the box axis nearest world ``x`` and the front is
   the ``−ŷ`` side, the side facing the robot and the cameras).
3. *Front.* The ``edge_quantile`` quantile of the depth coordinate (robust to stray points,
   unlike the minimum).
4. *Width centre.* The front face (points within ``front_band_m`` of the front) holds the
   front edges of both side walls, over the object's whole height, and any camera in front
   of the object sees both; the centre is the mid-point of its ``edge_quantile`` and
   ``1 − edge_quantile`` quantiles across the width. Noise spreads both ends alike, so the
   mid-point stays unbiased; the top of the object leaving the image or the arm hiding part
   of it leave the rest of both edges. Fewer than ``min_band_points`` front points: all
   points are used.
5. *Bottom.* The support's height when given (the median height of the table's points, a
   plane, so noise does not bias it), else the ``edge_quantile`` quantile of ``z``.

Quantiles, not extremes: depth noise (σ of 1 cm), dropped pixels, a few per cent of depth
scale error and 1 % of stray points within 10 cm move them by millimetres (see
``tests/perception/test_frame_fit.py`` and ``tests/envs/test_carve.py``). The front band is a
small share of the points, so strays far from the object (a real camera's flying pixels at
depth edges, tens of cm behind) must be removed before the fit: 1 % of them spread over
±30 cm move the origin by up to 3 cm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from geomanip.errors import PerceptionError
from geomanip.perception.backproject import voxel_downsample

MIN_POINTS = 50
"""Fewest points (after voxel downsampling) a frame is fitted from."""


@dataclass(frozen=True)
class FitOptions:
    """Parameters of :func:`fit_upright_frame` (metres, radians, quantiles in [0, 1])."""

    voxel_m: float = 0.005
    bin_m: float = 0.01
    yaw_bin_m: float = 0.002
    max_yaw_rad: float = float(np.radians(30.0))
    yaw_step_rad: float = float(np.radians(1.0))
    coarse_points: int = 3000
    edge_quantile: float = 0.01
    top_quantile: float = 0.995
    front_band_m: float = 0.02
    min_band_points: int = 30


@dataclass(frozen=True)
class UprightFrame:
    """An upright object's frame (see the module docstring).

    Attributes:
        origin: world position of the bottom centre of the front face, metres, shape (3,).
        yaw_rad: rotation of the width axis ``x̂`` from world ``x`` about ``+z``, radians.
        width_m: the fitted width (across ``x̂``), metres.
        height_m: the fitted height above the origin (the top quantile of ``z``), metres.
    """

    origin: NDArray[np.float64]
    yaw_rad: float
    width_m: float
    height_m: float

    @property
    def rotation(self) -> NDArray[np.float64]:
        """``R = [x̂ ŷ ẑ]``: columns are the frame's axes in world coordinates."""
        c, s = np.cos(self.yaw_rad), np.sin(self.yaw_rad)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def to_local(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """``q = Rᵀ (p − o)`` for world points ``p`` (N, 3), metres."""
        return np.asarray((np.asarray(points, dtype=np.float64) - self.origin) @ self.rotation, dtype=np.float64)

    def to_world(self, local: NDArray[np.float64]) -> NDArray[np.float64]:
        """``p = o + R q`` for local points ``q`` (N, 3) or (3,), metres."""
        return np.asarray(np.asarray(local, dtype=np.float64) @ self.rotation.T + self.origin, dtype=np.float64)


def _yaw_score(xy: NDArray[np.float64], psi: float, bin_m: float) -> float:
    """``S(ψ)`` of the module docstring (step 2), with linear (soft) binning: a point a
    fraction ``f`` of the way between two bin centres adds ``1 − f`` and ``f`` to them, so
    ``S`` varies smoothly with ``ψ`` instead of in steps."""
    c, s = np.cos(psi), np.sin(psi)
    score = 0.0
    for coord in (xy[:, 0] * c + xy[:, 1] * s, -xy[:, 0] * s + xy[:, 1] * c):
        t = (coord - coord.min()) / bin_m
        i = np.floor(t).astype(np.int64)
        f = t - i
        counts = np.bincount(i, weights=1.0 - f, minlength=int(i.max()) + 2)
        counts += np.bincount(i + 1, weights=f, minlength=int(i.max()) + 2)
        score += float(np.sum(counts**2))
    return score


def _best(xy: NDArray[np.float64], yaws: NDArray[np.float64], bin_m: float) -> float:
    """The yaw of the highest score; the smallest ``|ψ|`` among equal scores (a symmetric
    cloud, or too few points to tell)."""
    scores = np.array([_yaw_score(xy, float(psi), bin_m) for psi in yaws])
    top = np.flatnonzero(scores >= scores.max() * (1.0 - 1e-12))
    return float(yaws[top[np.argmin(np.abs(yaws[top]))]])


def _yaw(xy: NDArray[np.float64], options: FitOptions) -> float:
    """``argmax_ψ S(ψ)`` (module docstring, step 2): a grid of ``yaw_step_rad`` over
    ``±max_yaw_rad`` on every k-th point (at most ``coarse_points`` of them), then a grid a
    tenth as fine over one coarse step either side on all points."""
    step = options.yaw_step_rad
    coarse = np.arange(-options.max_yaw_rad, options.max_yaw_rad + 0.5 * step, step)
    sample = xy[:: max(1, len(xy) // options.coarse_points)]
    best = _best(sample, coarse, options.yaw_bin_m)
    fine = best + np.linspace(-step, step, 21)
    return _best(xy, fine[np.abs(fine) <= options.max_yaw_rad + 1e-12], options.yaw_bin_m)


def fit_upright_frame(
    points: NDArray[np.float64],
    *,
    support_z_m: float | None = None,
    options: FitOptions | None = None,
) -> UprightFrame:
    """Fit the :class:`UprightFrame` of an upright box-like object to its world points.

    Args:
        points: the object's back-projected points, world frame, metres, shape (N, 3).
        support_z_m: the height of the plane it stands on (the table), metres; ``None``
            takes the object's own low quantile of ``z``.
        options: fit parameters (defaults: :class:`FitOptions`).

    Raises:
        PerceptionError: fewer than :data:`MIN_POINTS` points after downsampling, or
            non-finite points.
    """
    opts = options or FitOptions()
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise PerceptionError(f"frame fit needs points of shape (N, 3), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise PerceptionError("frame fit got non-finite points; drop invalid depth before back-projecting")
    pts = voxel_downsample(pts, opts.voxel_m)
    if len(pts) < MIN_POINTS:
        raise PerceptionError(
            f"frame fit needs at least {MIN_POINTS} points (after {opts.voxel_m * 1000:.0f} mm voxels), "
            f"got {len(pts)}: the object is too small or too hidden in this view"
        )
    centre_xy = np.median(pts[:, :2], axis=0)
    psi = _yaw(pts[:, :2] - centre_xy, opts)
    c, s = np.cos(psi), np.sin(psi)
    rel = pts[:, :2] - centre_xy
    across = rel[:, 0] * c + rel[:, 1] * s
    along = -rel[:, 0] * s + rel[:, 1] * c
    z = pts[:, 2]
    lo, hi = opts.edge_quantile, 1.0 - opts.edge_quantile
    top = float(np.quantile(z, opts.top_quantile))
    v0 = float(np.quantile(along, lo))
    band = along <= v0 + opts.front_band_m
    width_from = across[band] if int(band.sum()) >= opts.min_band_points else across
    left, right = (float(q) for q in np.quantile(width_from, [lo, hi]))
    u0 = 0.5 * (left + right)
    z0 = float(support_z_m) if support_z_m is not None else float(np.quantile(z, lo))
    origin_xy = centre_xy + u0 * np.array([c, s]) + v0 * np.array([-s, c])
    return UprightFrame(
        origin=np.array([origin_xy[0], origin_xy[1], z0]),
        yaw_rad=psi,
        width_m=right - left,
        height_m=top - z0,
    )


def points_in_region(
    frame: UprightFrame,
    points: NDArray[np.float64],
    region: tuple[tuple[float, float, float], tuple[float, float, float]],
) -> NDArray[np.bool_]:
    """Which world ``points`` (N, 3) lie in the box ``region = (centre, half_size)`` given in
    ``frame``'s local coordinates (metres): ``|q − centre| ≤ half_size`` per axis."""
    centre, half = (np.asarray(v, dtype=np.float64) for v in region)
    if np.any(half < 0):
        raise PerceptionError(f"region half sizes must be ≥ 0, got {tuple(half)}")
    local = frame.to_local(points)
    return np.asarray(np.all(np.abs(local - centre) <= half, axis=1), dtype=bool)
