"""Mask operations named by geometry words: the "process" half of the select-process scheme.

Each operation maps a boolean mask (H, W) to a sub-mask of it (``result ⊆ input``), so a
selected part mask becomes the geometric component the program names ("the left edge of the
door", "the rim of the cup"). Directions are those of the image *as displayed*: for a camera
mounted upside down (see :func:`geomanip.envs.render.is_upside_down`) the mask is turned by π
before the operation and back after, so "left" is left for a person looking at the picture.

Bands and regions scale with the mask: an edge band is ``EDGE_FRACTION`` of the mask's extent
across that edge (at least one pixel), so an edge exists for every non-empty mask.

**Depth operations** (:data:`DEPTH_OPS`) also read the observation's depth: each pixel of the
mask is back-projected to the world, and a *layer* of the part is kept,

* ``top surface`` / ``bottom surface``: the pixels whose world height ``z`` lies within ``w``
  of the highest / lowest point (the 99th / 1st percentile, robust to stray pixels),
* ``front face`` / ``back face``: the pixels whose distance from the camera lies within ``w``
  of the nearest / farthest — front and back as seen in the picture, like left and right,

with ``w = clip(LAYER_FRACTION · extent, LAYER_MIN_M, LAYER_MAX_M)`` metres, ``extent`` the
part's range of ``z`` (or of distance). A mask with no valid depth is returned unchanged.

The processing slot is pluggable (:class:`MaskProcessor`): a model-written ``segment_object``
function run in the sandbox can replace :class:`MaskOpProcessor`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from geomanip.envs.base import Observation
from geomanip.errors import PerceptionError

if TYPE_CHECKING:
    from geomanip.perception.selection import Selection

Mask = NDArray[np.bool_]

EDGE_FRACTION = 0.12
"""Width of an edge band as a fraction of the mask's extent across it."""
RIM_WIDTH_PX = 2
"""Width of the boundary band of ``rim``, pixels."""
TIP_FRACTION = 0.15
"""Length of the slice at an end of the principal axis that ``tip`` keeps."""
LAYER_FRACTION = 0.15
"""Thickness of a depth layer (``top surface`` …) as a fraction of the part's extent."""
LAYER_MIN_M = 0.005
"""Thinnest depth layer, metres."""
LAYER_MAX_M = 0.02
"""Thickest depth layer, metres."""


def _check(mask: NDArray[np.generic]) -> Mask:
    m = np.asarray(mask)
    if m.ndim != 2:
        raise PerceptionError(f"a mask must be a 2-D (H, W) array, got shape {m.shape}")
    return m.astype(bool, copy=True)


def _band(mask: Mask, axis: int, from_low: bool) -> Mask:
    """Per row (axis=1) or column (axis=0), the ``EDGE_FRACTION`` pixels nearest one side."""
    out = np.zeros_like(mask)
    if not mask.any():
        return out
    span = np.nonzero(mask.any(axis=1 - axis))[0]
    width = max(1, int(round(EDGE_FRACTION * (span[-1] - span[0] + 1))))
    lines = mask if axis == 1 else mask.T
    target = out if axis == 1 else out.T
    for i, line in enumerate(lines):
        idx = np.nonzero(line)[0]
        if idx.size == 0:
            continue
        if from_low:
            target[i, idx[idx < idx[0] + width]] = True
        else:
            target[i, idx[idx > idx[-1] - width]] = True
    return out


def left_edge(mask: Mask) -> Mask:
    """Per row, the leftmost band of the mask."""
    return _band(mask, axis=1, from_low=True)


def right_edge(mask: Mask) -> Mask:
    """Per row, the rightmost band of the mask."""
    return _band(mask, axis=1, from_low=False)


def top_edge(mask: Mask) -> Mask:
    """Per column, the topmost band of the mask."""
    return _band(mask, axis=0, from_low=True)


def bottom_edge(mask: Mask) -> Mask:
    """Per column, the bottommost band of the mask."""
    return _band(mask, axis=0, from_low=False)


def _half(mask: Mask, axis: int, low: bool) -> Mask:
    """Pixels on one side of the bounding box's midline (columns: axis=1, rows: axis=0)."""
    out = np.zeros_like(mask)
    if not mask.any():
        return out
    coords = np.nonzero(mask)[1 if axis == 1 else 0]
    mid = 0.5 * (coords.min() + coords.max())
    grid = np.arange(mask.shape[axis])
    keep = grid <= mid if low else grid >= mid
    return mask & (keep[None, :] if axis == 1 else keep[:, None])


def left_part(mask: Mask) -> Mask:
    return _half(mask, axis=1, low=True)


def right_part(mask: Mask) -> Mask:
    return _half(mask, axis=1, low=False)


def upper_part(mask: Mask) -> Mask:
    return _half(mask, axis=0, low=True)


def lower_part(mask: Mask) -> Mask:
    return _half(mask, axis=0, low=False)


def center_region(mask: Mask) -> Mask:
    """The interior: pixels at least half the maximum distance from the mask's boundary
    (Euclidean distance transform). Never empty for a non-empty mask."""
    if not mask.any():
        return mask.copy()
    dist = ndimage.distance_transform_edt(np.pad(mask, 1))[1:-1, 1:-1]
    return mask & (dist >= 0.5 * dist.max())


def rim(mask: Mask) -> Mask:
    """The boundary band: the mask minus its erosion by ``RIM_WIDTH_PX``."""
    if not mask.any():
        return mask.copy()
    inner = ndimage.binary_erosion(np.pad(mask, 1), iterations=RIM_WIDTH_PX)[1:-1, 1:-1]
    out = mask & ~inner
    return out if out.any() else mask.copy()


def tip(mask: Mask) -> Mask:
    """The narrower end of the mask along its principal axis (PCA of pixel coordinates): of
    the two end slices of ``TIP_FRACTION`` of the length, the one with fewer pixels."""
    if mask.sum() < 3:
        return mask.copy()
    rows, cols = np.nonzero(mask)
    pts = np.c_[cols, rows].astype(np.float64)
    centred = pts - pts.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    s = centred @ vt[0]
    lo, hi = s.min(), s.max()
    cut = TIP_FRACTION * (hi - lo)
    low_end, high_end = s <= lo + cut, s >= hi - cut
    chosen = low_end if low_end.sum() <= high_end.sum() else high_end
    out = np.zeros_like(mask)
    out[rows[chosen], cols[chosen]] = True
    return out


def _extreme_point(mask: Mask, axis: int, low: bool) -> Mask:
    out = np.zeros_like(mask)
    if not mask.any():
        return out
    coords = np.nonzero(mask)[1 if axis == 1 else 0]
    edge = coords.min() if low else coords.max()
    grid = np.arange(mask.shape[axis])
    near = np.abs(grid - edge) <= 1
    return mask & (near[None, :] if axis == 1 else near[:, None])


def whole(mask: Mask) -> Mask:
    """The mask itself."""
    return mask.copy()


MASK_OPS: Mapping[str, Callable[[Mask], Mask]] = MappingProxyType(
    {
        "whole": whole,
        "left edge": left_edge,
        "right edge": right_edge,
        "top edge": top_edge,
        "bottom edge": bottom_edge,
        "left part": left_part,
        "right part": right_part,
        "upper part": upper_part,
        "lower part": lower_part,
        "center region": center_region,
        "rim": rim,
        "tip": tip,
        "leftmost point": lambda m: _extreme_point(m, axis=1, low=True),
        "rightmost point": lambda m: _extreme_point(m, axis=1, low=False),
        "topmost point": lambda m: _extreme_point(m, axis=0, low=True),
        "bottommost point": lambda m: _extreme_point(m, axis=0, low=False),
    }
)
"""Canonical operation names → functions."""

ALIASES: Mapping[str, str] = MappingProxyType(
    {
        "area": "whole",
        "whole area": "whole",
        "body": "whole",
        "surface": "whole",
        "entire": "whole",
        "all": "whole",
        "left side": "left edge",
        "right side": "right edge",
        "top side": "top edge",
        "upper edge": "top edge",
        "bottom side": "bottom edge",
        "lower edge": "bottom edge",
        "left half": "left part",
        "right half": "right part",
        "top part": "upper part",
        "upper half": "upper part",
        "top half": "upper part",
        "bottom part": "lower part",
        "lower half": "lower part",
        "bottom half": "lower part",
        "center": "center region",
        "centre": "center region",
        "centre region": "center region",
        "middle": "center region",
        "interior": "center region",
        "boundary": "rim",
        "outline": "rim",
        "contour": "rim",
        "border": "rim",
        "end": "tip",
        "point": "tip",
        "left end": "leftmost point",
        "right end": "rightmost point",
        "top end": "topmost point",
        "upper end": "topmost point",
        "bottom end": "bottommost point",
        "lower end": "bottommost point",
        "left point": "leftmost point",
        "right point": "rightmost point",
        "top point": "topmost point",
        "bottom point": "bottommost point",
    }
)
"""Other spellings of the operations."""


def _pixel_world(mask: Mask, obs: Observation) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """Rows, columns and world points (N, 3) of the mask's pixels with valid depth (the
    back-projection of :func:`geomanip.perception.backproject.backproject`)."""
    from geomanip.perception.backproject import DEFAULT_MAX_DEPTH_M

    depth = np.asarray(obs.depth_m, dtype=np.float64)
    if depth.shape != mask.shape:
        raise PerceptionError(f"mask {mask.shape} and depth {depth.shape} must be the same (H, W) shape")
    valid = mask & np.isfinite(depth) & (depth > 0.0) & (depth < DEFAULT_MAX_DEPTH_M)
    v, u = np.nonzero(valid)
    d = depth[v, u]
    k = obs.intrinsics
    p_cam = np.stack([(u - k.cx) * d / k.fx, (v - k.cy) * d / k.fy, d], axis=1)
    T = np.asarray(obs.T_world_camera, dtype=np.float64)
    return v, u, np.asarray(p_cam @ T[:3, :3].T + T[:3, 3], dtype=np.float64)


def _layer(mask: Mask, values: NDArray[np.float64], rows: NDArray[np.intp], cols: NDArray[np.intp],
           high: bool) -> Mask:
    """The pixels whose ``values`` (metres) lie within the layer thickness of the top
    (``high``) or bottom of their range."""
    if values.size == 0:
        return mask.copy()
    lo, hi = np.percentile(values, [1.0, 99.0])
    w = float(np.clip(LAYER_FRACTION * (hi - lo), LAYER_MIN_M, LAYER_MAX_M))
    keep = values >= hi - w if high else values <= lo + w
    out = np.zeros_like(mask)
    out[rows[keep], cols[keep]] = True
    return out if out.any() else mask.copy()


def _height_layer(high: bool) -> Callable[[Mask, Observation], Mask]:
    def op(mask: Mask, obs: Observation) -> Mask:
        rows, cols, pts = _pixel_world(mask, obs)
        return _layer(mask, pts[:, 2], rows, cols, high)

    return op


def _view_layer(near: bool) -> Callable[[Mask, Observation], Mask]:
    def op(mask: Mask, obs: Observation) -> Mask:
        rows, cols, pts = _pixel_world(mask, obs)
        eye = np.asarray(obs.T_world_camera, dtype=np.float64)[:3, 3]
        dist = np.linalg.norm(pts - eye, axis=1)
        return _layer(mask, dist, rows, cols, high=not near)

    return op


DEPTH_OPS: Mapping[str, Callable[[Mask, Observation], Mask]] = MappingProxyType(
    {
        "top surface": _height_layer(high=True),
        "bottom surface": _height_layer(high=False),
        "front face": _view_layer(near=True),
        "back face": _view_layer(near=False),
    }
)
"""Operations that read the observation's depth (see the module docstring)."""

DEPTH_ALIASES: Mapping[str, str] = MappingProxyType(
    {
        "top face": "top surface",
        "upper surface": "top surface",
        "upper face": "top surface",
        "top layer": "top surface",
        "bottom face": "bottom surface",
        "lower surface": "bottom surface",
        "lower face": "bottom surface",
        "underside": "bottom surface",
        "bottom layer": "bottom surface",
        "front surface": "front face",
        "near face": "front face",
        "near side": "front face",
        "back surface": "back face",
        "rear face": "back face",
        "rear surface": "back face",
        "far face": "back face",
        "far side": "back face",
    }
)
"""Other spellings of the depth operations."""


def canonical_op_name(name: str) -> str | None:
    """The canonical operation for ``name`` (case, spaces, ``_``/``-`` and centre/center
    insensitive), or None."""
    key = " ".join(name.lower().replace("_", " ").replace("-", " ").split())
    key = key.replace("centre", "center")
    if key in MASK_OPS or key in DEPTH_OPS:
        return key
    return ALIASES.get(key) or DEPTH_ALIASES.get(key)


def mask_op_names() -> tuple[str, ...]:
    """Every accepted name (canonical first, then aliases; depth operations last)."""
    return (*MASK_OPS, *ALIASES, *DEPTH_OPS, *DEPTH_ALIASES)


def needs_depth(name: str) -> bool:
    """Whether the operation ``name`` reads the observation's depth (:data:`DEPTH_OPS`)."""
    return canonical_op_name(name) in DEPTH_OPS


def apply_mask_op(
    name: str, mask: NDArray[np.generic], *, upside_down: bool = False, obs: Observation | None = None
) -> Mask:
    """Apply the operation ``name`` to ``mask`` in display orientation; ``result ⊆ mask``.
    A depth operation (:data:`DEPTH_OPS`) needs ``obs`` (its depth, intrinsics and camera pose
    must be those the mask was seen with).

    Raises:
        PerceptionError: for an unknown name (listing the valid names), a non-2-D mask, or a
            depth operation without an observation.
    """
    op = canonical_op_name(name)
    if op is None:
        raise PerceptionError(f"unknown mask operation {name!r}; valid operations: {', '.join(mask_op_names())}")
    m = _check(mask)
    if op in DEPTH_OPS:
        if obs is None:
            raise PerceptionError(f"the mask operation {op!r} reads depth: pass the observation (obs=...)")
        return DEPTH_OPS[op](m, obs) & m
    if upside_down:
        return np.ascontiguousarray(np.rot90(MASK_OPS[op](np.ascontiguousarray(np.rot90(m, 2))), 2)) & m
    return MASK_OPS[op](m) & m


class MaskProcessor(Protocol):
    """Turns a selected mask into the mask of the geometric component."""

    def process(self, mask: Mask, selection: Selection, obs: Observation) -> Mask: ...


def is_upside_down(obs: Observation) -> bool:
    """Whether the observation's camera shows the world rotated by π (image down = world up).

    The test of :func:`geomanip.envs.render.is_upside_down` on ``obs.T_world_camera``, kept
    here so that perception does not import the renderer (which picks a GL back end and
    imports MuJoCo on import)."""
    return bool(np.asarray(obs.T_world_camera)[2, 1] > 0.0)


class MaskOpProcessor:
    """Applies the selection's ``geometry_hint`` (a mask-op name) in display orientation,
    depth operations with ``obs``'s depth; no hint → the mask unchanged."""

    def process(self, mask: Mask, selection: Selection, obs: Observation) -> Mask:
        if not selection.geometry_hint:
            return _check(mask)
        return apply_mask_op(selection.geometry_hint, mask, upside_down=is_upside_down(obs), obs=obs)
