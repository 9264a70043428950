"""The smoothed non-smooth functions every cost uses, with their exact derivatives.

With ``ε = EPS`` (1 mm for lengths, 1 mrad for angles — costs mix them in one unit scale):

* hinge ``h(x)``: 0 for ``x ≤ 0``; ``x²/(2ε)`` for ``0 < x < ε``; ``x − ε/2`` for ``x ≥ ε``
  (Huber-smoothed ``max(0, x)``: C¹, 0 exactly where ``x ≤ 0``, slope 1 beyond ε);
* absolute value ``|x|_ε = h(x) + h(−x)`` (the Huber loss: 0 exactly at 0, slope ±1 beyond ε);
* norm ``‖v‖_ε = sqrt(‖v‖² + ε²) − ε`` (0 exactly at 0 — in floating point also below
  ‖v‖ ≈ 1e-11, far under any sensor's resolution — and ≈ ‖v‖ − ε beyond a few ε);
* band ``b(s; [lo, hi]) = h(lo − s) + h(s − hi)`` (0 exactly inside the band; infinite ends
  drop out); an exact band ``lo = hi = c`` is ``|s − c|_ε``;
* magnitude band: a length ``‖v‖`` (or ``|s|``) against a band uses the smooth magnitude
  ``m = sqrt(‖v‖² + ε²)`` and the band's ends mapped the same way,
  ``[sqrt(lo² + ε²), sqrt(hi² + ε²)]`` — monotone, so the cost is 0 exactly when the true
  length is inside the band, and smooth at ``v = 0``.

The solvers minimise these smoothed functions, and the gradients returned are exact for
them. Beyond ε every cost grows with slope 1 per metre / per radian of violation, so a cost of
0.01 means about 1 cm or 0.01 rad off.
"""

from __future__ import annotations

import math

from geomanip.constraints.units import Band
from geomanip.constraints.vec3 import V3, scale

EPS = 1e-3
"""Smoothing width: metres for lengths, radians (as sin / cos values) for angles."""


def hinge(x: float, eps: float = EPS) -> tuple[float, float]:
    """``(h(x), h'(x))`` of the Huber-smoothed ``max(0, x)``."""
    if x <= 0.0:
        return 0.0, 0.0
    if x < eps:
        return x * x / (2.0 * eps), x / eps
    return x - 0.5 * eps, 1.0


def smooth_abs(x: float, eps: float = EPS) -> tuple[float, float]:
    """``(|x|_ε, d|x|_ε/dx)``: the Huber loss."""
    ax = abs(x)
    if ax < eps:
        return x * x / (2.0 * eps), x / eps
    return ax - 0.5 * eps, (1.0 if x > 0 else -1.0)


def smooth_norm(v: V3, eps: float = EPS) -> tuple[float, V3]:
    """``(‖v‖_ε, v / sqrt(‖v‖² + ε²))`` of a 3-vector."""
    r = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + eps * eps)
    return r - eps, scale(1.0 / r, v)


def band_cost(s: float, band: Band, eps: float = EPS) -> tuple[float, float]:
    """``(b(s), b'(s))``: distance of ``s`` outside ``band`` (smoothed)."""
    if band.low == band.high:
        return smooth_abs(s - band.low, eps)
    c, g = 0.0, 0.0
    if math.isfinite(band.low):
        v, d = hinge(band.low - s, eps)
        c += v
        g -= d
    if math.isfinite(band.high):
        v, d = hinge(s - band.high, eps)
        c += v
        g += d
    return c, g


def magnitude_band(band: Band, eps: float = EPS) -> Band:
    """``band`` with its ends mapped by ``x ↦ sqrt(x² + ε²)`` (for :func:`smooth_magnitude`)."""

    def f(x: float) -> float:
        return math.sqrt(x * x + eps * eps) if math.isfinite(x) else x

    return Band(band.kind, f(max(band.low, 0.0)), f(band.high), band.nominal, band.dimension)


def smooth_magnitude(v: V3, eps: float = EPS) -> tuple[float, V3]:
    """``(sqrt(‖v‖² + ε²), v / sqrt(‖v‖² + ε²))``: compare against :func:`magnitude_band`."""
    r = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + eps * eps)
    return r, scale(1.0 / r, v)
