"""Costs of positional relations between points, lines and planes (metres).

Notation: ``o = p_a − p_b``; ``u`` a unit world direction; ``|·|_ε``, ``‖·‖_ε``, ``b(s)`` the
smoothed absolute value, norm and band distance of :mod:`geomanip.constraints.smooth`.

* **side** ("A is [directly] above B by band"): ``s = o · u`` (u the side: +z above, −z below,
  −x left, +x right, +y front, −y behind); ``c = b(s) + [directly] ‖o − s u‖_ε``. Without a
  distance the band is ``s ≥ MIN_SEPARATION_M``. Plain "above" leaves the horizontal offset
  free; "directly above" also asks it to be 0 (the paper's cost).
* **distance**: ``c = b(sqrt(‖o‖² + ε²))`` against the band's ends mapped the same way
  (:func:`~geomanip.constraints.smooth.magnitude_band`): 0 exactly when ``‖o‖`` is in the band.
* **coincide** ("reaches"): ``c = ‖o‖_ε``; when B is a plane with normal n:
  ``c = |o · n|_ε`` (A on B's plane).
* **colinear** (point p on the line through c along u): with ``q = p − c``, ``s = q · u``:
  ``c = ‖q − s u‖_ε + band term`` where the band term is ``b(s)`` for a signed line (the
  gripper's own directions) — default ``s ≥ 0``, the point ahead of the gripper — and
  the magnitude band of ``|s|`` for an unsigned one (perceived axes; no band term without a
  distance).
* **aligned** (two points, "A is aligned with B [along the x / y / z axis]"): the line through
  them runs along the axis ``u`` (default the world vertical): ``c = ‖o − (o · u) u‖_ε``;
  "level with" / "at the same height as" (the line through them is horizontal):
  ``c = |o · z|_ε``.
* **intersect**: B a plane → A's point on B's plane; A a plane → B's point on A's plane; A a
  line → B's point on A's line; B a line → A's point on B's line; else the points coincide.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from geomanip.constraints.kinematics import ResidualFn, Vec
from geomanip.constraints.smooth import (
    band_cost,
    magnitude_band,
    smooth_abs,
    smooth_magnitude,
    smooth_norm,
)
from geomanip.constraints.units import Band
from geomanip.constraints.vec3 import V3, axpy, dot, neg, scale, sub, v3

MIN_SEPARATION_M = 0.01
"""Offset a side relation without a distance asks for ("A is above B": at least 1 cm)."""
DISTANCE_TOLERANCE_M = 0.01
"""Tolerance of a length term: 1 cm."""


def side_fn(u_world: Vec, band: Band | None, directly: bool) -> ResidualFn:
    """Residual over ``(p_a, p_b)`` of "A is [directly] on side u of B within band"."""
    u = v3(np.asarray(u_world, dtype=np.float64) / np.linalg.norm(u_world))
    bd = band if band is not None else Band.more_than(MIN_SEPARATION_M)

    def fn(world: Sequence[V3]) -> tuple[float, Sequence[V3]]:
        pa, pb = world
        o = sub(pa, pb)
        s = dot(o, u)
        c, ds = band_cost(s, bd)
        go = scale(ds, u)
        if directly:
            cn, gp = smooth_norm(axpy(-s, u, o))
            c += cn
            go = axpy(ds - dot(gp, u), u, gp)
        return c, (go, neg(go))

    return fn


def distance_fn(band: Band) -> ResidualFn:
    """Residual over ``(p_a, p_b)`` of "‖p_a − p_b‖ within band"."""

    mband = magnitude_band(band)

    def fn(world: Sequence[V3]) -> tuple[float, Sequence[V3]]:
        pa, pb = world
        d, gd = smooth_magnitude(sub(pa, pb))
        c, dc = band_cost(d, mband)
        go = scale(dc, gd)
        return c, (go, neg(go))

    return fn


def coincide_points(world: Sequence[V3]) -> tuple[float, Sequence[V3]]:
    """``‖p_a − p_b‖_ε`` over ``(p_a, p_b)``."""
    pa, pb = world
    c, g = smooth_norm(sub(pa, pb))
    return c, (g, neg(g))


def point_on_plane(world: Sequence[V3]) -> tuple[float, Sequence[V3]]:
    """``|(p − q) · n|_ε`` over ``(p, q, n)``: point p on the plane through q with normal n."""
    p, q, n = world
    o = sub(p, q)
    c, s = smooth_abs(dot(o, n))
    return c, (scale(s, n), scale(-s, n), scale(s, o))


def colinear_fn(band: Band | None, signed: bool) -> ResidualFn:
    """Residual over ``(c, u, p)``: point p on the line through c along unit u."""
    signed_band = band if band is not None else Band.more_than(0.0)
    abs_band = magnitude_band(band) if band is not None else None

    def fn(world: Sequence[V3]) -> tuple[float, Sequence[V3]]:
        c0, u, p = world
        q = sub(p, c0)
        s = dot(q, u)
        cost, gp = smooth_norm(axpy(-s, u, q))
        gpu = dot(gp, u)
        ds = 0.0
        if signed:
            cb, ds = band_cost(s, signed_band)
            cost += cb
        elif abs_band is not None:
            a, (da, _, _) = smooth_magnitude((s, 0.0, 0.0))
            cb, db = band_cost(a, abs_band)
            cost += cb
            ds = db * da
        gq = axpy(ds - gpu, u, gp)
        gu = axpy(ds - gpu, q, scale(-s, gp))
        return cost, (neg(gq), gu, gq)

    return fn


def aligned_fn(u_world: Vec | None) -> ResidualFn:
    """Residual over ``(p_a, p_b)``: the line through them along unit ``u`` (``None``: the
    two points at the same height)."""
    if u_world is None:

        def level(world: Sequence[V3]) -> tuple[float, Sequence[V3]]:
            pa, pb = world
            c, s = smooth_abs(pa[2] - pb[2])
            return c, ((0.0, 0.0, s), (0.0, 0.0, -s))

        return level
    u = v3(np.asarray(u_world, dtype=np.float64) / np.linalg.norm(u_world))

    def fn(world: Sequence[V3]) -> tuple[float, Sequence[V3]]:
        pa, pb = world
        o = sub(pa, pb)
        s = dot(o, u)
        c, gp = smooth_norm(axpy(-s, u, o))
        go = axpy(-dot(gp, u), u, gp)
        return c, (go, neg(go))

    return fn
