"""The paper's regulariser ``α ‖t − t_ref‖₂ + β ‖euler(R R_ref⁻¹)‖₁`` with exact gradients.

Decision vector ``x = [t, w]``, ``R = exp([w]×) R0``. With ``Q = R0 R_refᵀ`` (constant),

    M(w) = R R_ref⁻¹ = exp([w]×) Q.

For the sub-goal solve ``R_ref = R0`` (``Q = I``); for a path control point ``R_ref`` is the
interpolated orientation.

Euler angles are the extrinsic x-y-z (roll, pitch, yaw) angles, ``M = Rz(c) Ry(b) Rx(a)``:

    a = atan2(M21, M22),   b = atan2(−M20, sqrt(M21² + M22²)),   c = atan2(M10, M00).

Smoothing (documented surrogates, so SLSQP sees a differentiable objective):

* ``‖d‖₂ ≈ sqrt(‖d‖² + ε_m²) − ε_m`` (0 at d = 0, within ε_m of ‖d‖ everywhere);
* ``|e| ≈ sqrt(e² + ε_r²) − ε_r`` per Euler angle.

The derivative of the exponential map (Gallego & Yezzi 2015), with θ = ‖w‖ > 0:

    ∂exp([w]×)/∂w_k = (w_k [w]× + [w × (I − E) e_k]×) / θ² · E,   E = exp([w]×);

at θ → 0 it is ``[e_k]×``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from geomanip.constraints.vec3 import M3, m3, matmul, v3
from geomanip.constraints.vec3 import exp_and_left_jacobian as exp_and_left_jacobian_f
from geomanip.geometry.pose import hat, so3_exp


def _skew_columns(C: NDArray[np.float64]) -> NDArray[np.float64]:
    """``out[k] = [C[:, k]]×`` for the three columns of ``C`` (shape (3, 3, 3))."""
    out = np.zeros((3, 3, 3))
    out[:, 0, 1] = -C[2]
    out[:, 0, 2] = C[1]
    out[:, 1, 0] = C[2]
    out[:, 1, 2] = -C[0]
    out[:, 2, 0] = -C[1]
    out[:, 2, 1] = C[0]
    return out


_GENERATORS = _skew_columns(np.eye(3))
"""``[e_k]×`` for k = 0, 1, 2."""


def dexp(w: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``E = exp([w]×)`` and its derivatives ``dE[k] = ∂E/∂w_k`` (shape (3, 3, 3))."""
    w = np.asarray(w, dtype=np.float64)
    E = so3_exp(w)
    theta2 = float(w @ w)
    if theta2 < 1e-14:
        return E, _GENERATORS @ E
    W = hat(w)
    # column k of W (I − E) is w × (I − E) e_k
    A = w[:, None, None] * W[None, :, :] + _skew_columns(W @ (np.eye(3) - E))
    return E, (A / theta2) @ E


def euler_xyz(M: NDArray[np.float64]) -> NDArray[np.float64]:
    """Extrinsic x-y-z Euler angles (roll, pitch, yaw) of a rotation matrix (radians)."""
    return np.array(
        [
            np.arctan2(M[2, 1], M[2, 2]),
            np.arctan2(-M[2, 0], np.hypot(M[2, 1], M[2, 2])),
            np.arctan2(M[1, 0], M[0, 0]),
        ]
    )


@dataclass(frozen=True)
class Regularizer:
    """``α ‖t − t_ref‖₂ + β ‖euler(R R_ref⁻¹)‖₁`` (smoothed), a function of ``x = [t, w]``.

    Attributes:
        t_ref: reference translation (metres).
        Q: ``R0 R_refᵀ`` (3, 3); identity when the reference is the stage start.
        alpha: translation weight (per metre).
        beta: rotation weight (per radian).
        eps_m: translation smoothing ε (metres).
        eps_rad: angle smoothing ε (radians).
    """

    t_ref: NDArray[np.float64]
    Q: NDArray[np.float64]
    alpha: float
    beta: float
    eps_m: float
    eps_rad: float
    _Q3: M3 = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_Q3", m3(self.Q))

    def parts(self, x: NDArray[np.float64]) -> tuple[float, float]:
        """The (translation, rotation) regulariser values, weights included."""
        d = x[:3] - self.t_ref
        tr = self.alpha * (float(np.sqrt(d @ d + self.eps_m**2)) - self.eps_m)
        e = euler_xyz(so3_exp(x[3:6]) @ self.Q)
        rot = self.beta * float(np.sum(np.sqrt(e * e + self.eps_rad**2) - self.eps_rad))
        return tr, rot

    def value_and_grad(
        self, x: NDArray[np.float64], with_rotation: bool = True
    ) -> tuple[float, NDArray[np.float64]]:
        """Value and gradient (shape (6,)); ``with_rotation=False`` skips the rotation part
        (translation-only problems, where ``w ≡ 0`` and the rotation term is constant 0).

        The rotation gradient uses the left Jacobian: ``δM = [J_l(w) δw]× M``, so with
        ``G = ∂f/∂M`` and ``A = G Mᵀ``, ``∂f/∂w = J_l(w)ᵀ vee(A − Aᵀ)``.
        """
        g = np.zeros(6)
        dx, dy, dz = float(x[0] - self.t_ref[0]), float(x[1] - self.t_ref[1]), float(x[2] - self.t_ref[2])
        nd = math.sqrt(dx * dx + dy * dy + dz * dz + self.eps_m * self.eps_m)
        val = self.alpha * (nd - self.eps_m)
        k = self.alpha / nd
        g[0], g[1], g[2] = k * dx, k * dy, k * dz
        if with_rotation and self.beta > 0.0:
            # plain floats: a handful of 3×3 products, where numpy's per-call cost dominates
            E, Jl = exp_and_left_jacobian_f(v3(x[3:6]))
            M = matmul(E, self._Q3)
            m00, m10, m20, m21, m22 = M[0][0], M[1][0], M[2][0], M[2][1], M[2][2]
            eps2 = self.eps_rad * self.eps_rad
            r2 = m21 * m21 + m22 * m22 + 1e-30
            r = math.sqrt(r2)
            q2 = m10 * m10 + m00 * m00 + 1e-30
            s2 = r2 + m20 * m20
            ea, eb, ec = math.atan2(m21, m22), math.atan2(-m20, r), math.atan2(m10, m00)
            sa, sb, sc = math.sqrt(ea * ea + eps2), math.sqrt(eb * eb + eps2), math.sqrt(ec * ec + eps2)
            val += self.beta * (sa + sb + sc - 3.0 * self.eps_rad)
            da, db, dc = self.beta * ea / sa, self.beta * eb / sb, self.beta * ec / sc
            # G = ∂f/∂M is non-zero only at (0,0), (1,0) and row 2
            g00 = -dc * m10 / q2
            g10 = dc * m00 / q2
            g20 = -db * r / s2
            g21 = da * m22 / r2 + db * (m20 / s2) * (m21 / r)
            g22 = -da * m21 / r2 + db * (m20 / s2) * (m22 / r)
            # A = G Mᵀ;  v = vee(A − Aᵀ) = (A21 − A12, A02 − A20, A10 − A01)
            M0, M1 = M[0], M[1]
            a21 = g20 * M1[0] + g21 * M1[1] + g22 * M1[2]
            a20 = g20 * M0[0] + g21 * M0[1] + g22 * M0[2]
            v0, v1, v2 = a21 - g10 * m20, g00 * m20 - a20, g10 * m00 - g00 * m10
            J0, J1, J2 = Jl
            g[3] = J0[0] * v0 + J1[0] * v1 + J2[0] * v2
            g[4] = J0[1] * v0 + J1[1] * v1 + J2[1] * v2
            g[5] = J0[2] * v0 + J1[2] * v1 + J2[2] * v2
        return val, g
