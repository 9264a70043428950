"""Parts that the segmentation does not give, carved from a candidate's own mask and cloud.

A segmenter gives the whole shelf; the program asks for its middle level. The observation
lists such parts (:class:`~geomanip.envs.base.CarveSpec`): which candidate they come from, a
region in that candidate's upright frame, and what it stands on. Carving, per part:

1. back-project the source's pixels with the observation's depth and camera (a noisy depth —
   robust σ above :data:`CARVE_DENOISE_ABOVE_M` — is median-filtered inside the source's mask
   first, so pixels near the region's faces do not flip in and out; a clean one is not: the
   median erodes the thin front edges the fit measures). A pixel whose own depth is far from
   its median (its window straddles a depth step) is not carved: its point would land on the
   other surface;
2. fit the source's upright frame to those points
   (:func:`~geomanip.perception.frame_fit.fit_upright_frame`), its bottom at the median height
   of the support's points near it (:func:`support_height`);
3. the source's pixels whose point lies in the region become the part's.

It reads only the observation — so it runs on the self-calibrated observation, after the
camera's extrinsics and depth scale were corrected, like every other geometry. A source too
small or too hidden to fit leaves the part without pixels (unseen). Results are cached by
the observation's content (a hash of its depth, segmentation and pose).
"""

from __future__ import annotations

import hashlib
import logging
from collections import OrderedDict

import numpy as np
from numpy.typing import NDArray

from geomanip.envs.base import CarveSpec, Observation
from geomanip.errors import PerceptionError
from geomanip.perception.backproject import DEFAULT_MAX_DEPTH_M, backproject
from geomanip.perception.depth_filter import depth_noise_m, masked_median_depth
from geomanip.perception.frame_fit import fit_upright_frame, points_in_region

log = logging.getLogger(__name__)

SUPPORT_RADIUS_M = 0.4
"""Support points within this horizontal distance of a carved source's median give its
bottom height, metres."""

MIN_SUPPORT_POINTS = 50
"""Fewest support points near the source for their median height to be used."""

CARVE_MEDIAN_HALF = 2
"""A noisy camera's source pixels are carved by their median depth over a 5 × 5 window of the
source's pixels (:func:`~geomanip.perception.depth_filter.masked_median_depth`)."""

CARVE_DENOISE_ABOVE_M = 0.002
"""Depth noise (robust σ, :func:`~geomanip.perception.depth_filter.depth_noise_m`) above
which the carve denoises first, metres (a rendered depth: ~0)."""

CARVE_STEP_SIGMAS = 3.0
CARVE_STEP_MARGIN_M = 0.002
"""A denoised pixel whose own depth differs from its median by more than
``CARVE_STEP_SIGMAS · σ̂ + CARVE_STEP_MARGIN_M`` sits on a depth step and is not carved."""

_CACHE_SIZE = 8
_cache: OrderedDict[tuple[object, ...], NDArray[np.int32]] = OrderedDict()


def support_height(support: NDArray[np.float64], source: NDArray[np.float64]) -> float | None:
    """The median height of the ``support`` points (N, 3) within :data:`SUPPORT_RADIUS_M`
    (horizontally) of the median of the ``source`` points, metres; ``None`` when fewer than
    :data:`MIN_SUPPORT_POINTS` are there. The table is a plane, so depth noise does not bias
    its median."""
    if len(support) == 0 or len(source) == 0:
        return None
    centre = np.median(source[:, :2], axis=0)
    near = np.linalg.norm(support[:, :2] - centre, axis=1) < SUPPORT_RADIUS_M
    if int(near.sum()) < MIN_SUPPORT_POINTS:
        return None
    return float(np.median(support[near, 2]))


def carve_one(seg: NDArray[np.int32], depth_m: NDArray[np.floating], obs: Observation,
              spec: CarveSpec) -> NDArray[np.bool_]:
    """The pixels of ``spec``'s part in ``seg`` (the source's pixels whose point, from
    ``depth_m`` and the observation's camera, lies in the region of the fitted frame)."""
    usable = np.isfinite(depth_m) & (depth_m > 0) & (depth_m < DEFAULT_MAX_DEPTH_M)
    valid = (seg == spec.source_id) & usable
    out = np.zeros(seg.shape, dtype=bool)
    if not valid.any():
        return out
    rows, cols = np.nonzero(valid)  # backproject keeps these pixels, in this order
    depth: NDArray[np.floating] = depth_m
    consistent = np.ones(len(rows), dtype=bool)
    sigma = depth_noise_m(depth_m, valid)
    if sigma > CARVE_DENOISE_ABOVE_M:
        depth = masked_median_depth(depth_m, valid, CARVE_MEDIAN_HALF)
        # A window across a depth step (the middle board's edge over the lower one) gives a
        # median from the other side: such a pixel's own depth disagrees with it by more than
        # the noise, and its point (which the parser back-projects from its own depth) would
        # land on the other surface. Leave it out.
        gap = np.abs(np.asarray(depth_m, dtype=np.float64)[rows, cols]
                     - np.asarray(depth, dtype=np.float64)[rows, cols])
        consistent = gap <= CARVE_STEP_SIGMAS * sigma + CARVE_STEP_MARGIN_M
    K, T = obs.intrinsics, obs.T_world_camera
    points = backproject(valid, depth, K, T)
    support_z = None
    if spec.support_id is not None:
        support_z = support_height(backproject((seg == spec.support_id) & usable, depth_m, K, T),
                                   points)
    try:
        frame = fit_upright_frame(points, support_z_m=support_z)
    except PerceptionError as exc:
        log.debug("no %s on camera %s: %s", spec.label, obs.camera, exc)
        return out
    inside = points_in_region(frame, points, spec.region) & consistent
    out[rows[inside], cols[inside]] = True
    return out


def carved_segmentation(obs: Observation) -> NDArray[np.int32]:
    """``obs.segmentation`` with every carved part's pixels relabelled to its id (taken from
    its source), in the order of ``obs.carves``; the segmentation itself when there are none.
    Cached per observation."""
    seg = np.asarray(obs.segmentation, dtype=np.int32)
    if not obs.carves:
        return seg
    depth = np.asarray(obs.depth_m)
    digest = hashlib.blake2b(digest_size=16)
    for array in (depth, seg, np.asarray(obs.T_world_camera, dtype=np.float64)):
        digest.update(np.ascontiguousarray(array).tobytes())
    key = (obs.camera, depth.shape, digest.digest(), obs.carves, obs.intrinsics)
    hit = _cache.get(key)
    if hit is not None:
        _cache.move_to_end(key)
        return hit
    out = seg.copy()
    for spec in obs.carves:
        out[carve_one(seg, depth, obs, spec)] = spec.segment_id
    out.setflags(write=False)
    _cache[key] = out
    while len(_cache) > _CACHE_SIZE:
        _cache.popitem(last=False)
    return out
