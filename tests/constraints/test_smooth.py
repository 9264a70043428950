"""Smoothed hinge / abs / norm / bands: zero exactly where they should be, exact derivatives."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from geomanip.constraints.smooth import (
    EPS,
    band_cost,
    hinge,
    magnitude_band,
    smooth_abs,
    smooth_magnitude,
    smooth_norm,
)
from geomanip.constraints.units import Band

# (|x| below ~1e-154 squares to 0 in floating point: keep clear of underflow)
xs = st.floats(-0.5, 0.5, allow_nan=False).filter(lambda x: x == 0 or abs(x) > 1e-12)


@settings(max_examples=200, deadline=None)
@given(xs)
def test_scalar_functions_are_zero_exactly_where_they_hold_and_derivatives_match(x) -> None:
    h = 1e-7
    for f in (hinge, smooth_abs):
        v, d = f(x)
        assert v >= 0
        fd = (f(x + h)[0] - f(x - h)[0]) / (2 * h)
        assert d == pytest.approx(fd, abs=1e-4)  # C¹: central differences err ≤ h/ε at the kinks
    assert (hinge(x)[0] == 0) == (x <= 0)
    assert (smooth_abs(x)[0] == 0) == (x == 0)
    if abs(x) > EPS:
        assert smooth_abs(x)[0] == pytest.approx(abs(x) - EPS / 2)


# sqrt(‖v‖² + ε²) − ε rounds to 0 for ‖v‖ ≲ 1e-11: the smallest resolvable length.
vs = st.floats(-0.5, 0.5, allow_nan=False).filter(lambda x: x == 0 or abs(x) > 1e-6)


@settings(max_examples=200, deadline=None)
@given(st.tuples(vs, vs, vs))
def test_norms_and_their_gradients(v) -> None:
    n, g = smooth_norm(v)
    assert n >= 0 and (n == 0) == (v == (0.0, 0.0, 0.0))
    m, gm = smooth_magnitude(v)
    assert m == pytest.approx(n + EPS)
    h = 1e-7
    for i in range(3):
        e = [0.0, 0.0, 0.0]
        e[i] = h
        vp = tuple(a + b for a, b in zip(v, e, strict=True))
        vm = tuple(a - b for a, b in zip(v, e, strict=True))
        assert g[i] == pytest.approx((smooth_norm(vp)[0] - smooth_norm(vm)[0]) / (2 * h), abs=1e-5)
        assert gm[i] == pytest.approx(g[i])


@pytest.mark.parametrize(
    "band", [Band.exactly(0.1), Band.around(0.2), Band.more_than(0.05), Band.less_than(0.3), Band.between(0.1, 0.2)]
)
def test_band_cost_is_zero_exactly_inside(band) -> None:
    for s in np.linspace(-0.5, 1.0, 301):
        c, _ = band_cost(float(s), band)
        assert (c == 0) == band.contains(float(s)), (s, c)
    mb = magnitude_band(band)
    for d in np.linspace(0.0, 1.0, 201):
        m, _ = smooth_magnitude((float(d), 0.0, 0.0))
        inside = band.contains(float(d)) or math.isclose(d, band.low) or math.isclose(d, band.high)
        assert (band_cost(m, mb)[0] <= 1e-12) == inside, (d, band)
