"""The SO(3) left Jacobian and the float fast path agree with finite differences / numpy."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from geomanip.constraints.vec3 import exp_and_left_jacobian as fast_exp_jac
from geomanip.geometry.pose import so3_exp
from geomanip.geometry.so3_jac import exp_and_left_jacobian, left_jacobian, rotated_vector_jacobian

vecs = st.tuples(*[st.floats(-3.0, 3.0) for _ in range(3)]).map(np.array)
small = st.tuples(*[st.floats(-1e-5, 1e-5) for _ in range(3)]).map(np.array)


@settings(max_examples=80, deadline=None)
@given(st.one_of(vecs, small), vecs)
def test_rotated_vector_jacobian_matches_finite_differences(w, v) -> None:
    """∂(exp([w]×) v)/∂w = −[R v]× J_l(w)."""
    J = left_jacobian(w)
    u = so3_exp(w) @ v
    analytic = rotated_vector_jacobian(u, J)
    h = 1e-6
    fd = np.stack(
        [(so3_exp(w + h * e) @ v - so3_exp(w - h * e) @ v) / (2 * h) for e in np.eye(3)], axis=1
    )
    np.testing.assert_allclose(analytic, fd, atol=1e-6 * (1 + np.linalg.norm(v)))


@settings(max_examples=80, deadline=None)
@given(st.one_of(vecs, small))
def test_exp_and_jacobian_paths_agree(w) -> None:
    """The numpy and the plain-float exponential / Jacobian agree with so3_exp."""
    E, J = exp_and_left_jacobian(w)
    Ef, Jf = fast_exp_jac(tuple(float(c) for c in w))
    np.testing.assert_allclose(E, so3_exp(w), atol=1e-12)
    np.testing.assert_allclose(np.array(Ef), E, atol=1e-12)
    np.testing.assert_allclose(np.array(Jf), J, atol=1e-12)
    np.testing.assert_allclose(left_jacobian(w), J, atol=1e-12)


def test_left_jacobian_at_zero_is_identity() -> None:
    np.testing.assert_allclose(left_jacobian(np.zeros(3)), np.eye(3))
