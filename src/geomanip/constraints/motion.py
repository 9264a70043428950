"""Costs of motions relative to the stage start: rotate, orbit, move towards / away.

**Keypoints.** A moving part's pose is tracked by four points rigidly attached to it: its
anchor ``k₀`` (the referenced feature's point) and ``k_i = k₀ + L f_i`` (i = 1..3) with the
gripper's start axes ``f_i`` (columns of R0) and lever ``L = LEVER_M``. The cost against target
keypoints ``k*`` is

    c = ‖k₀ − k₀*‖_ε + (1 / (3L)) Σ_i ‖(k_i − k₀) − (k_i* − k₀*)‖_ε

— the position error in metres plus (about) the orientation error in radians.

**Targets** (everything from the stage-start clouds, t = −2):

* rotate by θ about the line (c, u): ``k* = c + Rot(u, θ)(k_init − c)`` — the paper's
  "rotate every point of the part about the axis";
* orbit by θ about the line (c, u): the anchor goes to ``c + Rot(u, θ)(k₀_init − c)`` and the
  orientation stays the initial one: ``k_i* = k_i_init + (k₀* − k₀_init)``.

The initial keypoints use the part's initial anchor and the initial frame ``Q R0``, with ``Q``
the rotation that carries the current cloud onto the initial one (Kabsch, when the two clouds
have the same number of points, i.e. tracked correspondences; otherwise the identity).

**Move** towards / away from B: with the stage-start points ``a₀`` and ``b₀``, the unit
direction ``u = (b₀ − a₀)/‖b₀ − a₀‖`` (negated for away), and the displacement
``δ = p_a − a₀``: ``c = b(δ · u) + ‖δ − (δ · u) u‖_ε`` (along within the band, no sideways
drift). Without a distance, towards means reach B and away means at least ``DEFAULT_AWAY_M``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from geomanip.constraints.kinematics import ResidualFn, Vec
from geomanip.constraints.smooth import band_cost, smooth_norm
from geomanip.constraints.units import Band
from geomanip.constraints.vec3 import V3, axpy, dot, scale, sub, v3
from geomanip.errors import RelationError
from geomanip.geometry.pose import so3_exp

LEVER_M = 0.1
"""Lever of the orientation keypoints, metres."""
DEFAULT_AWAY_M = 0.1
"""Distance of a "move away from B" without a distance."""
MOTION_TOLERANCE = 0.02
"""Tolerance of a rotate / orbit term (about 1 cm plus 1° of error)."""


def keypoints(anchor: Vec, frame: Vec, lever: float = LEVER_M) -> list[Vec]:
    """``[k₀, k₀ + L f₁, k₀ + L f₂, k₀ + L f₃]`` for a (3, 3) frame with columns f_i."""
    a = np.asarray(anchor, dtype=np.float64)
    return [a] + [a + lever * frame[:, i] for i in range(3)]


def rotate_about_line(p: Vec, c: Vec, u: Vec, angle_rad: float) -> Vec:
    """``c + Rot(u, θ)(p − c)`` (right-hand rule about unit ``u``)."""
    Rt = so3_exp(np.asarray(u, dtype=np.float64) * angle_rad)
    return np.asarray(c) + Rt @ (np.asarray(p) - np.asarray(c))


def kabsch_rotation(src: Vec, dst: Vec) -> Vec:
    """Rotation Q minimising ``Σ ‖Q (src_i − s̄) − (dst_i − d̄)‖²`` (identity if unusable)."""
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    if src.shape != dst.shape or src.shape[0] < 3:
        return np.eye(3)
    A = src - src.mean(axis=0)
    B = dst - dst.mean(axis=0)
    U, S, Vt = np.linalg.svd(A.T @ B)
    if S[0] <= 0.0 or S[1] <= 1e-9 * S[0]:
        return np.eye(3)
    D = np.diag([1.0, 1.0, float(np.sign(np.linalg.det(Vt.T @ U.T))) or 1.0])
    return Vt.T @ D @ U.T


def keypoint_fn(targets: Sequence[Vec], lever: float = LEVER_M) -> ResidualFn:
    """Residual over the four current keypoints against fixed ``targets``."""
    tg = [v3(t) for t in targets]
    rel_t = [sub(tg[i], tg[0]) for i in range(1, 4)]
    w = 1.0 / (3.0 * lever)

    def fn(world: Sequence[V3]) -> tuple[float, Sequence[V3]]:
        k0 = world[0]
        c, g0 = smooth_norm(sub(k0, tg[0]))
        grads: list[V3] = [g0]
        for i in range(1, 4):
            ci, gi = smooth_norm(sub(sub(world[i], k0), rel_t[i - 1]))
            c += w * ci
            gi = scale(w, gi)
            grads.append(gi)
            g0 = sub(g0, gi)
        grads[0] = g0
        return c, grads

    return fn


def move_direction(a0: Vec, b0: Vec, toward: bool) -> Vec:
    """Unit direction from ``a0`` to ``b0`` (negated for away)."""
    d = np.asarray(b0, dtype=np.float64) - np.asarray(a0, dtype=np.float64)
    n = float(np.linalg.norm(d))
    if n < 1e-9:
        raise RelationError(
            "move towards / away needs two distinct points at the stage start; they coincide"
        )
    return d / n if toward else -d / n


def move_fn(a0_world: Vec, u_world: Vec, band: Band) -> ResidualFn:
    """Residual over ``(p_a,)``: displacement from ``a0`` along ``u`` within band, no drift."""
    a0 = v3(a0_world)
    u = v3(u_world)

    def fn(world: Sequence[V3]) -> tuple[float, Sequence[V3]]:
        d = sub(world[0], a0)
        s = dot(d, u)
        c, ds = band_cost(s, band)
        cn, gp = smooth_norm(axpy(-s, u, d))
        return c + cn, (axpy(ds - dot(gp, u), u, gp),)

    return fn
