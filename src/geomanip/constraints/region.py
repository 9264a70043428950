"""Costs of a point against a part's region: contact, resting on, inside, clearance.

A part's **region** is its robust axis-aligned box ``(c, h)`` (centre, half extents;
:func:`~geomanip.geometry.features.region_box`) or, for an opening / ring / rim / hoop, its
disk ``(c, n, r)`` (:func:`~geomanip.geometry.features.opening_disk`). With ``o = p − c``:

* **signed box distance** ``sd(o)``: with ``q_i = |o_i| − h_i``,
  ``sd = sqrt(Σ max(q_i, 0)²) + min(max_i q_i, 0)`` — the Euclidean distance to the box
  outside it, minus the depth to the nearest face inside it. Its gradient is
  ``max(q_i, 0) sign(o_i) / sd`` outside and ``sign(o_k) e_k`` (k the nearest face) inside;
  it is continuous across the faces (C¹ except on the box's edges and its medial planes, a set of
  measure zero).
* **contact** ("A touches / is in contact with B"): A's point within ``tol`` of B's surface:
  ``c = b(sd; [−tol, tol])`` (``tol = CONTACT_TOLERANCE_M``).
* **resting on** ("A rests on B"): A's point over B's top face and at most ``REST_HEIGHT_M``
  above it: ``c = h(|o_x| − h_x) + h(|o_y| − h_y) + b(o_z − h_z; [0, REST_HEIGHT_M])``.
* **inside a box**: ``c = h(sd + m)`` with the margin ``m = min(INSIDE_MARGIN_M, h_min / 2)``
  (``h_min`` the smallest half extent): 0 once the point is ``m`` deep.
* **inside a disk** (an opening): with ``z = o · n`` and ``ρ = ‖o − z n‖``:
  ``c = h(sqrt(ρ² + ε²) − sqrt(r_m² + ε²)) + b(z; [−T, T])``, ``r_m = r − min(INSIDE_MARGIN_M,
  r / 3)``, ``T = DISK_HALF_THICKNESS_M``: within the rim and near its plane.
* **clearance** ("A avoids collision with B", "A does not touch B"): ``c = h(d − sd)``, ``d``
  the clearance (default ``DEFAULT_CLEARANCE_M``); from a plane (q, n) with ``n`` pointing to
  free space: ``c = h(d − n · (p − q))``; resting on a plane:
  ``c = b(n · (p − q); [0, REST_HEIGHT_M])``.

``h`` is the smoothed hinge and ``b`` the band distance of
:mod:`geomanip.constraints.smooth`; gradients are exact for these functions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from geomanip.constraints.kinematics import ResidualFn, Vec
from geomanip.constraints.smooth import EPS, band_cost, hinge
from geomanip.constraints.units import Band
from geomanip.constraints.vec3 import V3, axpy, dot, neg, scale, sub, v3

CONTACT_TOLERANCE_M = 0.02
"""How far from a part's surface a point may be and still touch it (2 cm)."""
REST_HEIGHT_M = 0.03
"""How high above a part's top face a resting point may be (3 cm)."""
INSIDE_MARGIN_M = 0.01
"""How deep inside a region a contained point must be (1 cm, less for thin regions)."""
DISK_HALF_THICKNESS_M = 0.03
"""How far from an opening's plane a point inside the opening may be (3 cm)."""
DEFAULT_CLEARANCE_M = 0.03
"""The clearance of "avoids collision with B" without a distance (3 cm)."""


def _sign(x: float) -> float:
    return 1.0 if x >= 0.0 else -1.0


def box_signed_distance(o: V3, half: V3) -> tuple[float, V3]:
    """``(sd(o), ∂sd/∂o)`` for a box of half extents ``half`` centred at the origin."""
    q = (abs(o[0]) - half[0], abs(o[1]) - half[1], abs(o[2]) - half[2])
    pos = (max(q[0], 0.0), max(q[1], 0.0), max(q[2], 0.0))
    out = math.sqrt(pos[0] * pos[0] + pos[1] * pos[1] + pos[2] * pos[2])
    if out > 0.0:
        return out, (
            pos[0] / out * _sign(o[0]),
            pos[1] / out * _sign(o[1]),
            pos[2] / out * _sign(o[2]),
        )
    k = max(range(3), key=lambda i: q[i])
    g = [0.0, 0.0, 0.0]
    g[k] = _sign(o[k])
    return q[k], (g[0], g[1], g[2])


def inside_margin(half: Vec | Sequence[float]) -> float:
    """The depth a point inside a box must reach: ``min(INSIDE_MARGIN_M, h_min / 2)``."""
    return min(INSIDE_MARGIN_M, 0.5 * min(float(h) for h in half))


def contact_fn(half_world: Vec, tolerance: float = CONTACT_TOLERANCE_M) -> ResidualFn:
    """Residual over ``(p, c)``: ``p`` within ``tolerance`` of the box (c, half)'s surface."""
    half = v3(half_world)
    band = Band.between(-tolerance, tolerance)

    def fn(world: Sequence[V3]) -> tuple[float, Sequence[V3]]:
        p, c = world
        sd, g = box_signed_distance(sub(p, c), half)
        cost, ds = band_cost(sd, band)
        go = scale(ds, g)
        return cost, (go, neg(go))

    return fn


def rest_on_fn(half_world: Vec, height: float = REST_HEIGHT_M) -> ResidualFn:
    """Residual over ``(p, c)``: ``p`` over the box's top face, at most ``height`` above it."""
    hx, hy, hz = v3(half_world)
    band = Band.between(0.0, height)

    def fn(world: Sequence[V3]) -> tuple[float, Sequence[V3]]:
        p, c = world
        o = sub(p, c)
        ex, dx = hinge(abs(o[0]) - hx)
        ey, dy = hinge(abs(o[1]) - hy)
        ez, dz = band_cost(o[2] - hz, band)
        go = (dx * _sign(o[0]), dy * _sign(o[1]), dz)
        return ex + ey + ez, (go, neg(go))

    return fn


def inside_box_fn(half_world: Vec) -> ResidualFn:
    """Residual over ``(p, c)``: ``p`` at least the margin deep inside the box."""
    half = v3(half_world)
    m = inside_margin(half)

    def fn(world: Sequence[V3]) -> tuple[float, Sequence[V3]]:
        p, c = world
        sd, g = box_signed_distance(sub(p, c), half)
        cost, ds = hinge(sd + m)
        go = scale(ds, g)
        return cost, (go, neg(go))

    return fn


def inside_disk_fn(radius: float, half_thickness: float = DISK_HALF_THICKNESS_M) -> ResidualFn:
    """Residual over ``(p, c, n)``: ``p`` within the disk (c, n, radius) and near its plane."""
    r_m = max(radius - min(INSIDE_MARGIN_M, radius / 3.0), 0.0)
    r_s = math.sqrt(r_m * r_m + EPS * EPS)
    band = Band.between(-half_thickness, half_thickness)

    def fn(world: Sequence[V3]) -> tuple[float, Sequence[V3]]:
        p, c, n = world
        o = sub(p, c)
        z = dot(o, n)
        w = axpy(-z, n, o)  # the in-plane offset o − z n
        rho = math.sqrt(dot(w, w) + EPS * EPS)
        c1, d1 = hinge(rho - r_s)
        c2, d2 = band_cost(z, band)
        # ∂ρ/∂o = (w − (w·n) n)/ρ, ∂ρ/∂n = −(z w + (w·n) o)/ρ; w·n = z(1 − n·n) for non-unit n.
        wn = dot(w, n)
        g_rho_o = scale(1.0 / rho, axpy(-wn, n, w))
        g_rho_n = scale(-1.0 / rho, axpy(z, w, scale(wn, o)))
        go = axpy(d2, n, scale(d1, g_rho_o))
        gn = axpy(d2, o, scale(d1, g_rho_n))
        return c1 + c2, (go, neg(go), gn)

    return fn


def clearance_box_fn(half_world: Vec, clearance: float) -> ResidualFn:
    """Residual over ``(p, c)``: ``p`` at least ``clearance`` outside the box."""
    half = v3(half_world)

    def fn(world: Sequence[V3]) -> tuple[float, Sequence[V3]]:
        p, c = world
        sd, g = box_signed_distance(sub(p, c), half)
        cost, ds = hinge(clearance - sd)
        go = scale(-ds, g)
        return cost, (go, neg(go))

    return fn


def plane_offset_fn(band: Band) -> ResidualFn:
    """Residual over ``(p, q, n)``: the signed height ``n · (p − q)`` of ``p`` over the plane
    (q, n) within ``band`` — ``[d, ∞)`` is a clearance, ``[0, REST_HEIGHT_M]`` resting on it."""

    def fn(world: Sequence[V3]) -> tuple[float, Sequence[V3]]:
        p, q, n = world
        o = sub(p, q)
        cost, ds = band_cost(dot(o, n), band)
        return cost, (scale(ds, n), scale(-ds, n), scale(ds, o))

    return fn
