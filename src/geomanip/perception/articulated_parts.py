"""Parts of articulated fixtures that have no segmentation id of their own — a cabinet's
drawers and their handles, a stove's knob — carved from the fixture's own mask and cloud by
geometry. Only the observation is read (depth, segmentation, intrinsics, extrinsics). Which
objects are carved, and how, the scene's vocabulary declares (its adapter's knowledge,
:attr:`~geomanip.envs.vocabulary.SceneObject.carve`: :data:`CARVES`).

**Cabinet** (carve ``"drawers"``: LIBERO's wooden and white cabinets). Back-project the
cabinet's pixels (world points ``p``, metres). The box's yaw ``ψ`` is the one at which its
faces pile up in few histogram bins (:func:`~geomanip.perception.frame_fit.fit_upright_frame`,
modulo 90°). Of the four horizontal directions ``d ∈ {±x̂, ±ŷ}`` the *front* is the one with
the most points standing out past its face plane ``f_d`` (the densest 5 mm bin of
``s = p · d`` over 5 mm voxels within the outer :data:`FACE_SEARCH_M`, kept only when it holds
:data:`FACE_SHARPNESS` × the window's median bin: a side seen edge-on has no such plane): the handles (and an open drawer) stand
out of the front only. With the front ``n`` and its plane ``f``:

* the front's height range ``[z₀, z₁]`` is the ``1 %`` / ``99.5 %`` quantiles of ``z`` of the
  points near or in front of the face (``s ≥ f − FACE_BAND_M``); drawer ``k`` (0 = bottom,
  of :data:`DRAWERS`) is the slab ``z₀ + (k + δ) h / 3`` … with ``h = z₁ − z₀`` shrunk by
  :data:`SLAB_MARGIN` of a slab at each end;
* drawer ``k``'s points are those of its slab with ``s ≥ f − FACE_BAND_M`` but its handle's
  (its front panel, and for an open drawer the box that slid out, whose inside the camera
  sees from above);
* its own front plane ``f_k`` is the densest bin of ``s`` among them, and its *handle* is the
  slab's points with ``s > f_k + HANDLE_OUT_M`` (the bar and its posts stand out of the panel).

**Stove** (carve ``"knob"``: LIBERO's flat stove). The knob stands above the stove's flat top: the top plane ``z_t`` is
the densest 5 mm bin of ``z`` of the stove's points; the knob is the points with
``z > z_t + KNOB_ABOVE_M``, the largest connected group of them (within 3 cm of each other,
which keeps off the burner plate's raised rim).

**Vessels** (carve ``"handle"``). "The handle" of a mug or a moka pot is what stands out of its
round body sideways (:mod:`geomanip.perception.handle_carve`); when nothing does in view, the
whole object is kept and the note says so.

A part whose carve finds no points is returned empty (the part is unseen now).
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from geomanip.envs.base import Observation
from geomanip.errors import PerceptionError
from geomanip.perception.backproject import DEFAULT_MAX_DEPTH_M, voxel_downsample
from geomanip.perception.candidates import CandidateMask
from geomanip.perception.frame_fit import fit_upright_frame
from geomanip.perception.selection import Selection
from geomanip.program.ir import PartRef

log = logging.getLogger(__name__)

CARVES = ("drawers", "knob", "handle")
"""The carve kinds a scene vocabulary may declare for an object
(:attr:`~geomanip.envs.vocabulary.SceneObject.carve`): a cabinet's drawers, a stove's knob, a
round vessel's handle. Which objects they are is the adapter's knowledge, not perception's."""

DRAWERS = ("bottom", "middle", "top")
"""Drawer words, from the lowest slab up."""

FACE_SEARCH_M = 0.08
"""The face plane of a direction is searched within this depth of its outermost points."""
FACE_SHARPNESS = 3.0
"""A face plane's bin holds at least this many times the median bin of that window."""
OPEN_SEARCH_M = 0.2
"""... and within this when the front is not at the outer end (a drawer stands open out of it)."""
MAX_OUT_FRACTION = 0.5
"""An open front has at most this fraction of the cabinet's points standing out of it."""
FACE_BIN_M = 0.005
"""Histogram bin for face planes, metres."""
FACE_BAND_M = 0.006
"""Points within this of the front plane (or in front of it) are on the front."""
HANDLE_OUT_M = 0.012
"""A handle's points stand at least this far out of their drawer's front panel, metres."""
SLAB_MARGIN = 0.08
"""Fraction of a slab's height left out at its top and bottom (the joins between drawers)."""
INSIDE_OUT_M = 0.02
"""An open drawer's inside stands at least this far out of the cabinet's face, metres."""
INSIDE_BAND_M = 0.025
"""Half-width of the band about the midplane of an open drawer's inside, metres."""
PANEL_SEARCH_M = 0.06
"""An open drawer's front panel is searched within this of its slab's outermost point (its
handle), metres."""
KNOB_ABOVE_M = 0.012
"""The knob's points stand at least this far above the stove's top plane, metres."""
KNOB_LINK_M = 0.03
"""Points of one knob lie within this of each other (single-link grouping), metres."""


@dataclass(frozen=True)
class CabinetFront:
    """The drawer front of a cabinet, fitted from its points.

    Attributes:
        normal: unit horizontal outward normal of the front (world), shape (3,).
        face_m: the front plane's offset ``s = p · normal``, metres.
        z_range_m: the front's bottom and top heights, metres.
    """

    normal: NDArray[np.float64]
    face_m: float
    z_range_m: tuple[float, float]

    def slab(self, k: int) -> tuple[float, float]:
        """Heights (low, high) of drawer ``k`` (0 = bottom), metres."""
        z0, z1 = self.z_range_m
        h = (z1 - z0) / len(DRAWERS)
        return (z0 + (k + SLAB_MARGIN) * h, z0 + (k + 1 - SLAB_MARGIN) * h)


def articulated_part(carve: str, part: str) -> tuple[str, int | None] | None:
    """What an articulated part phrase means on an object of carve kind ``carve``
    (:data:`CARVES`): ``("drawer", k)``, ``("handle", k)`` (``k`` the drawer, ``None`` = any),
    ``("knob", None)``, ``("vessel handle", None)``; ``None`` when the phrase names no carved
    part of it (the whole object is meant)."""
    words = re.findall(r"[a-z]+", part.lower())
    if carve == "drawers":
        k = next((DRAWERS.index(w) for w in words if w in DRAWERS), None)
        if k is None and "lower" in words:
            k = 0
        if k is None and "upper" in words:
            k = 2
        if "handle" in words:
            return ("handle", k)
        if any(w in words for w in ("inside", "interior")):
            return ("inside", k if k is not None else 1)
        if any(w in words for w in ("opening", "slot", "mouth")):
            return ("opening", k if k is not None else 1)
        if "drawer" in words or "layer" in words or (k is not None and "compartment" in words):
            return ("drawer", k if k is not None else 1)
        return None
    if carve == "knob" and any(w in words for w in ("knob", "button", "switch", "dial")):
        return ("knob", None)
    if carve == "handle" and "handle" in words:
        return ("vessel handle", None)  # a mug's or a pot's: what stands out of its body
    return None


def _mode(s: NDArray[np.float64], lo: float, hi: float) -> float:
    """The centre of the densest :data:`FACE_BIN_M` bin of ``s`` within [lo, hi]."""
    sel = s[(s >= lo) & (s <= hi)]
    if len(sel) == 0:
        return float(hi)
    bins = np.arange(lo, hi + FACE_BIN_M, FACE_BIN_M)
    if len(bins) < 2:
        return float(np.median(sel))
    counts, edges = np.histogram(sel, bins=bins)
    i = int(np.argmax(counts))
    return float(0.5 * (edges[i] + edges[i + 1]))


def _outer_face(s: NDArray[np.float64]) -> float | None:
    """The face plane at the outer end of the offsets ``s = p · n`` (area-weighted points), or
    ``None``. Candidates: the densest :data:`FACE_BIN_M` bin within :data:`FACE_SEARCH_M` of
    the outermost point, and the densest within :data:`OPEN_SEARCH_M` of it (a drawer stands
    open out of the front: its small panel is the outermost plane), each kept when it holds
    :data:`FACE_SHARPNESS` × its window's median bin and at most :data:`MAX_OUT_FRACTION` of
    the points stand out of it (a face, not a plane seen from behind); the denser wins (the
    cabinet's whole front holds more than one drawer's panel)."""
    top = float(s.max())
    best: tuple[int, float] | None = None
    for window in (FACE_SEARCH_M, OPEN_SEARCH_M):
        bins = np.arange(top - window, top + 1.5 * FACE_BIN_M, FACE_BIN_M)
        counts, edges = np.histogram(s, bins=bins)
        i = int(np.argmax(counts))
        if counts[i] < FACE_SHARPNESS * max(float(np.median(counts)), 1.0):
            continue
        if np.mean(s > edges[i + 1]) > MAX_OUT_FRACTION:
            continue
        if best is None or counts[i] > best[0]:
            best = (int(counts[i]), float(0.5 * (edges[i] + edges[i + 1])))
    return None if best is None else best[1]


def fit_cabinet_front(points: NDArray[np.float64],
                      camera_m: NDArray[np.float64] | None = None) -> CabinetFront:
    """The :class:`CabinetFront` of a cabinet's world points (N, 3), metres. With the camera's
    centre ``camera_m`` (world, metres), a face whose outward normal ``n`` points away from it
    (``n · (c − p̄) ≤ 0``, ``p̄`` the centroid) is not a face the camera sees from outside
    (an open drawer's inner wall, the front seen from behind) and is skipped.

    Raises:
        PerceptionError: too few points to fit the box's yaw.
    """
    frame = fit_upright_frame(points)
    c, s_ = np.cos(frame.yaw_rad), np.sin(frame.yaw_rad)
    area = voxel_downsample(points, FACE_BIN_M)  # each surface counts by its area
    best: tuple[int, NDArray[np.float64], float] | None = None
    for d in (np.array([c, s_, 0.0]), np.array([-s_, c, 0.0])):
        for sign in (1.0, -1.0):
            n = sign * d
            if camera_m is not None and float(n @ (np.asarray(camera_m) - points.mean(axis=0))) <= 0:
                continue  # the camera cannot see this side from outside
            face = _outer_face(area @ n)
            if face is None:
                continue  # no face plane at this side's outer end (a side seen edge-on, or unseen)
            out = int(np.sum(area @ n > face + 1.5 * FACE_BIN_M))
            if best is None or out > best[0]:
                best = (out, n, face)
    if best is None:
        raise PerceptionError("no face of the cabinet is seen face-on enough to find its front")
    assert best is not None
    _, n, face = best
    s = points @ n
    near = points[s >= face - FACE_BAND_M]
    if len(near) < 20:
        raise PerceptionError(f"the cabinet's front shows {len(near)} points: too few to carve drawers")
    z0, z1 = (float(q) for q in np.quantile(near[:, 2], [0.01, 0.995]))
    return CabinetFront(normal=n, face_m=face, z_range_m=(z0, z1))


def _drawer_and_handle(points: NDArray[np.float64], front: CabinetFront, k: int
                       ) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    s = points @ front.normal
    lo, hi = front.slab(k)
    in_slab = (points[:, 2] >= lo) & (points[:, 2] <= hi) & (s >= front.face_m - FACE_BAND_M)
    if not in_slab.any():
        return in_slab, in_slab
    own = _mode(s[in_slab], front.face_m - FACE_BAND_M, float(s[in_slab].max()))
    # the panel is the densest plane; a handle's bar in front of it can be denser when the
    # panel is seen edge-on: take the rearmost plane holding at least a third of that bin
    handle = in_slab & (s > own + HANDLE_OUT_M)
    if int(handle.sum()) < 3:
        # seen so obliquely that the panel bin is the handle's: the handle is what stands
        # out of the cabinet's face by the posts' length
        handle = in_slab & (s > front.face_m + HANDLE_OUT_M)
    return in_slab, handle


def _inside(points: NDArray[np.float64], front: CabinetFront, k: int) -> NDArray[np.bool_]:
    """The inside of drawer ``k`` pulled open: its slab's points standing out of the cabinet's
    face by more than :data:`INSIDE_OUT_M` and behind the drawer's own front panel by more
    than :data:`FACE_BAND_M` (the floor and the side walls' tops, seen from above); empty
    while the drawer is shut. The panel is the densest plane within :data:`PANEL_SEARCH_M`
    of the slab's outermost point (the handle stands just out of it). Only the points within
    :data:`INSIDE_BAND_M` of the plane halfway between the face and the panel are kept: the
    camera sees the front of the floor better than its back, and the centre of what is seen
    would lie too near the panel."""
    slab, _ = _drawer_and_handle(points, front, k)
    s = points @ front.normal
    lo, hi = front.slab(k)
    if not slab.any():
        return slab
    top = float(s[slab].max())
    panel = _mode(s[slab], max(front.face_m + INSIDE_OUT_M, top - PANEL_SEARCH_M), top)
    mid = 0.5 * (front.face_m + panel)
    return ((points[:, 2] >= lo) & (points[:, 2] <= hi)
            & (s > front.face_m + INSIDE_OUT_M) & (s < panel - FACE_BAND_M)
            & (np.abs(s - mid) <= INSIDE_BAND_M))


def _opening(points: NDArray[np.float64], front: CabinetFront, k: int) -> NDArray[np.bool_]:
    """Where drawer ``k`` sits in the cabinet's face: its slab's points on the face plane
    (``|s − f| ≤`` :data:`FACE_BAND_M`) — the shut drawer's panel, or the frame around the
    hole an open drawer slid out of. Its centre lies on the face, behind the handle along the
    front's inward normal: the point a drawer is pushed shut towards."""
    s = points @ front.normal
    lo, hi = front.slab(k)
    return (points[:, 2] >= lo) & (points[:, 2] <= hi) & (np.abs(s - front.face_m) <= FACE_BAND_M)


def _knob(points: NDArray[np.float64]) -> NDArray[np.bool_]:
    z = points[:, 2]
    zt = _mode(z, float(np.quantile(z, 0.01)), float(np.quantile(z, 0.99)))
    above = np.flatnonzero(z > zt + KNOB_ABOVE_M)
    out = np.zeros(len(points), dtype=bool)
    if len(above) == 0:
        return out
    from geomanip.perception.handle_carve import largest_linked_group

    out[above[largest_linked_group(points[above], KNOB_LINK_M)]] = True  # points within 3 cm join
    return out


def carve_articulated(label: str, part: str, mask: NDArray[np.bool_], obs: Observation,
                      carve: str) -> tuple[NDArray[np.bool_], str] | None:
    """The pixels of ``mask`` (the instance ``label``'s own) that show the articulated part
    ``part`` names, and how they were found; ``None`` when ``part`` names no part that the
    object's carve kind ``carve`` (:data:`CARVES`) carves (the module docstring)."""
    what = articulated_part(carve, part)
    if what is None:
        return None
    kind, k = what
    depth = np.asarray(obs.depth_m, dtype=np.float64)
    valid = np.asarray(mask, dtype=bool) & np.isfinite(depth) & (depth > 0) & (depth < DEFAULT_MAX_DEPTH_M)
    rows, cols = np.nonzero(valid)
    out = np.zeros(valid.shape, dtype=bool)
    if len(rows) < 20:
        return out, f"{part!r} of {label}: {len(rows)} pixels of it seen, too few to carve"
    K = obs.intrinsics
    d = depth[rows, cols]
    cam = np.stack([(cols - K.cx) * d / K.fx, (rows - K.cy) * d / K.fy, d], axis=1)
    T = np.asarray(obs.T_world_camera, dtype=np.float64)
    points = cam @ T[:3, :3].T + T[:3, 3]
    if kind == "vessel handle":
        from geomanip.perception.handle_carve import HANDLE_OUT_M as OUT
        from geomanip.perception.handle_carve import handle_points

        found = handle_points(points)
        if found is None:
            # no handle in view (it faces away): the whole object, said so
            return np.asarray(mask, dtype=bool).copy(), (
                f"handle of {label}: nothing stands out of its body in view; the whole object")
        keep = found
        how = (f"handle of {label}: {int(keep.sum())} px standing > {OUT * 100:.1f} cm out of "
               "its body's radius")
    elif kind == "knob":
        keep = _knob(points)
        how = f"knob of {label}: {int(keep.sum())} px standing > {KNOB_ABOVE_M * 100:.1f} cm above its top"
    else:
        try:
            front = fit_cabinet_front(points, T[:3, 3])
        except PerceptionError as exc:
            return out, f"{part!r} of {label}: {exc}"
        drawers = [k] if k is not None else list(range(len(DRAWERS)))
        keep = np.zeros(len(points), dtype=bool)
        for i in drawers:
            if kind == "inside":
                keep |= _inside(points, front, i)
                continue
            if kind == "opening":
                keep |= _opening(points, front, i)
                continue
            slab, handle = _drawer_and_handle(points, front, i)
            keep |= handle if kind == "handle" else slab & ~handle
        names = "/".join(DRAWERS[i] for i in drawers)
        how = (f"{kind} of the {names} drawer of {label}: front normal "
               f"{np.round(front.normal, 3).tolist()}, face at {front.face_m:.3f} m, "
               f"{int(keep.sum())} px")
    out[rows[keep], cols[keep]] = True
    return out, how


def carve_selection(part: PartRef, selection: Selection, obs: Observation) -> Selection:
    """``selection`` with its mask narrowed to the articulated part ``part`` names (its part
    and object words together: "the handle of the middle drawer of the cabinet", "the body of
    the top drawer"), when its candidate is one instance whose vocabulary declares a carve
    kind (``selection.carve``); otherwise unchanged. The part's own words decide which drawer, so a geometry hint the selector read
    from them ("top") is dropped."""
    cand = selection.candidate
    if "+" in cand.label or not cand.label or not selection.carve:
        return selection
    carved = carve_articulated(cand.label, f"{part.part} of {part.obj}", np.asarray(cand.mask), obs,
                               selection.carve)
    if carved is None:
        return selection
    mask, how = carved
    mask.setflags(write=False)
    log.debug("carved %s: %s", part.key, how)
    return replace(selection, candidate=CandidateMask(cand.segment_id, cand.label, mask),
                   geometry_hint=None, reason=f"{selection.reason}; carved: {how}")
