"""The regulariser's value and exact gradient."""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from geomanip.geometry.pose import so3_exp
from geomanip.solver.regularizer import Regularizer, dexp, euler_xyz


def _central(f, x, h=1e-6):
    g = np.zeros_like(x)
    for i in range(len(x)):
        e = np.zeros_like(x)
        e[i] = h
        g[i] = (f(x + e) - f(x - e)) / (2 * h)
    return g


def test_euler_matches_scipy_extrinsic_xyz() -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        w = rng.normal(0, 0.8, 3)
        M = so3_exp(w)
        np.testing.assert_allclose(euler_xyz(M), Rotation.from_matrix(M).as_euler("xyz"), atol=1e-9)


def test_dexp_matches_finite_differences() -> None:
    rng = np.random.default_rng(2)
    for w in [rng.normal(0, 1.0, 3), np.zeros(3), np.array([1e-9, 0, 0])]:
        _, dE = dexp(w)
        for k in range(3):
            e = np.zeros(3)
            e[k] = 1e-6
            fd = (so3_exp(w + e) - so3_exp(w - e)) / 2e-6
            np.testing.assert_allclose(dE[k], fd, atol=1e-6)


def test_gradient_matches_central_differences() -> None:
    rng = np.random.default_rng(3)
    for _ in range(10):
        Q = so3_exp(rng.normal(0, 0.5, 3))
        reg = Regularizer(rng.normal(0, 0.2, 3), Q, 0.02, 0.075, 1e-3, 1e-3)
        x = np.concatenate([rng.normal(0, 0.3, 3), rng.normal(0, 0.6, 3)])
        _, g = reg.value_and_grad(x)
        fd = _central(lambda z, reg=reg: reg.value_and_grad(z)[0], x)
        np.testing.assert_allclose(g, fd, atol=1e-6)


def test_zero_at_reference_and_positive_off_it() -> None:
    reg = Regularizer(np.array([0.1, 0.2, 0.3]), np.eye(3), 0.02, 0.075, 1e-3, 1e-3)
    x_ref = np.array([0.1, 0.2, 0.3, 0, 0, 0])
    assert reg.value_and_grad(x_ref)[0] == 0.0
    assert reg.value_and_grad(x_ref + np.array([0.1, 0, 0, 0, 0, 0]))[0] > 0.0019
    assert reg.value_and_grad(x_ref + np.array([0, 0, 0, 0, 0.2, 0]))[0] > 0.014
    tr, rot = reg.parts(x_ref + np.array([0.1, 0, 0, 0, 0.2, 0]))
    assert abs(tr - 0.02 * 0.1) < 3e-5 and abs(rot - 0.075 * 0.2) < 1e-4



_angle = st.floats(-1.5, 1.5, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(st.tuples(_angle, _angle, _angle), st.tuples(_angle, _angle, _angle),
       st.tuples(_angle, _angle, _angle))  # fmt: skip
def test_gradient_matches_finite_differences_property(w, q, t) -> None:
    """Gradient matches central differences wherever the Euler angles are smooth."""
    Q = so3_exp(np.array(q))
    x = np.concatenate([np.array(t) * 0.2, np.array(w)])
    e = euler_xyz(so3_exp(x[3:]) @ Q)
    assume(abs(e[1]) < 1.4 and np.all(np.abs(np.abs(e) - np.pi) > 0.05))  # away from gimbal lock / wrap
    reg = Regularizer(np.zeros(3), Q, 0.02, 0.075, 1e-3, 1e-3)
    _, g = reg.value_and_grad(x)
    fd = _central(lambda z: reg.value_and_grad(z)[0], x, h=1e-7)
    np.testing.assert_allclose(g, fd, atol=2e-5)
