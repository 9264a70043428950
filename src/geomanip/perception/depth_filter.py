"""Edge-keeping depth denoising inside one mask.

A depth camera's noise is per pixel and (nearly) independent; an object's surface is smooth
over a few pixels. The median of the depths of the *same object's* valid pixels in a
``(2h + 1) × (2h + 1)`` window keeps the object's own edges (pixels of other objects and
invalid pixels — depth ≤ 0, non-finite — take no part) and is an existing depth of that
neighbourhood, so a crease between two of the object's faces stays a crease. For Gaussian
noise of σ it leaves about ``σ · √(π / 2) / (2h + 1)`` (≈ 0.25 σ for ``h = 2``) on a plane
facing the camera. It also erodes structures a few pixels thin (an edge seen end-on takes
its deeper neighbours' depth), so it is worth applying only to a noisy image:
:func:`depth_noise_m` estimates the noise from the same residuals.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from geomanip.errors import PerceptionError


def masked_median_depth(
    depth_m: NDArray[np.floating], mask: NDArray[np.bool_], half: int = 2
) -> NDArray[np.float64]:
    """Depth (H, W), metres, where each valid pixel of ``mask`` has the median depth of the
    valid ``mask`` pixels in its ``(2·half + 1)²`` window; every other pixel keeps its depth.

    Raises:
        PerceptionError: ``depth_m`` and ``mask`` differ in shape or are not 2-D, or
            ``half < 0``.
    """
    depth = np.asarray(depth_m, dtype=np.float64)
    mask = np.asarray(mask, dtype=bool)
    if depth.shape != mask.shape or depth.ndim != 2:
        raise PerceptionError(f"depth {depth.shape} and mask {mask.shape} must be the same (H, W) shape")
    if half < 0:
        raise PerceptionError(f"the median window's half size must be ≥ 0, got {half}")
    valid = mask & np.isfinite(depth) & (depth > 0.0)
    out = depth.copy()
    if half == 0 or not valid.any():
        return out
    padded = np.pad(np.where(valid, depth, np.nan), half, constant_values=np.nan)
    rows, cols = np.nonzero(valid)
    offsets = np.arange(-half, half + 1)
    dr, dc = (a.ravel() for a in np.meshgrid(offsets, offsets, indexing="ij"))
    patch = padded[rows[:, None] + half + dr[None, :], cols[:, None] + half + dc[None, :]]
    out[rows, cols] = np.nanmedian(patch, axis=1)  # the centre pixel is valid: never all-NaN
    return out


def depth_noise_m(depth_m: NDArray[np.floating], mask: NDArray[np.bool_]) -> float:
    """A robust estimate of the depth noise σ inside ``mask``, metres, from the second
    differences of inverse depth along rows: a plane's ``1/d`` is affine in the pixel
    coordinates, so ``r = (1/d₋ − 2/d₀ + 1/d₊) · d₀²`` vanishes on it and, for independent
    noise of σ on each depth, has standard deviation ``≈ √6 σ``; ``σ̂ = 1.4826 · median|r| / √6``
    over the row triples of valid mask pixels (creases and edges are too few to move the
    median). 0 with fewer than 10 triples."""
    depth = np.asarray(depth_m, dtype=np.float64)
    valid = np.asarray(mask, dtype=bool) & np.isfinite(depth) & (depth > 0.0)
    triple = valid[:, :-2] & valid[:, 1:-1] & valid[:, 2:]
    if int(triple.sum()) < 10:
        return 0.0
    inv = np.where(valid, 1.0 / np.where(valid, depth, 1.0), 0.0)
    r = (inv[:, :-2] - 2.0 * inv[:, 1:-1] + inv[:, 2:])[triple] * depth[:, 1:-1][triple] ** 2
    return float(1.4826 * np.median(np.abs(r)) / np.sqrt(6.0))
