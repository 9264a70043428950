"""From the decision vector to world features, and the generic chain rule back.

``x = [t, w]``, ``R = exp([w]×) R0`` (:mod:`geomanip.constraints.term`). A cost is a function
of a few world vectors — points and directions — each of which is either

* **fixed**: a constant world vector (a stationary part, or a stage-start quantity), or
* **moving**: a vector ``v`` in the gripper frame, stored once at compile time; its world
  value is ``R v + t`` (a point) or ``R v`` (a direction).

Given ``∂c/∂u`` for each world vector ``u``, the gradient is

    ∂c/∂t = Σ_moving points ∂c/∂u,        ∂c/∂w = J_l(w)ᵀ Σ_moving (R v) × ∂c/∂u

(:mod:`geomanip.geometry.so3_jac`). Evaluating a term never touches a point cloud; the hot
path is plain-float arithmetic (:mod:`geomanip.constraints.vec3`), a few microseconds per
term. ``Kinematics`` caches ``(R, t, J_l)`` for the last ``x`` so that the terms of one stage
evaluated at one ``x`` share one exponential.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from geomanip.constraints import vec3 as v
from geomanip.constraints.term import POSE_DIM
from geomanip.constraints.vec3 import M3, V3
from geomanip.errors import SolverError

Vec = NDArray[np.float64]
ResidualFn = Callable[[Sequence[V3]], tuple[float, Sequence[V3]]]
"""world 3-vectors → (cost, ∂cost/∂ each world vector)."""


class VecKind(enum.Enum):
    POINT = "point"
    DIRECTION = "direction"


@dataclass(frozen=True)
class Source:
    """One world vector a term reads.

    Attributes:
        kind: a point (translates with the gripper) or a direction (rotates only).
        moving: True when it moves with the gripper; ``value`` is then in the gripper frame.
        value: (3,) world (fixed) or gripper-frame (moving) coordinates, metres / unit.
    """

    kind: VecKind
    moving: bool
    value: Vec
    tup: V3 = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        arr = np.array(self.value, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(arr)):
            raise SolverError(f"a cost term source must be finite, got {arr}")
        arr.setflags(write=False)
        object.__setattr__(self, "value", arr)
        object.__setattr__(self, "tup", v.v3(arr))

    @staticmethod
    def fixed_point(p: Vec) -> Source:
        return Source(VecKind.POINT, False, p)

    @staticmethod
    def fixed_direction(d: Vec) -> Source:
        return Source(VecKind.DIRECTION, False, d)

    @staticmethod
    def moving_point(p_g: Vec) -> Source:
        return Source(VecKind.POINT, True, p_g)

    @staticmethod
    def moving_direction(d_g: Vec) -> Source:
        return Source(VecKind.DIRECTION, True, d_g)


@dataclass(frozen=True)
class PoseState:
    """``R(x)``, ``t(x)`` and ``J_l(w)`` as plain floats."""

    R: M3
    t: V3
    J: M3


class Kinematics:
    """``x ↦ (R(x), t(x), J_l(w))`` with a one-entry cache (shared by a stage's terms)."""

    def __init__(self, R0: Vec) -> None:
        self.R0 = np.array(R0, dtype=np.float64).reshape(3, 3)
        self._R0 = v.m3(self.R0)
        self._key: tuple[float, ...] | None = None
        self._state: PoseState | None = None

    def state(self, x: Vec) -> PoseState:
        xs = tuple(float(c) for c in np.asarray(x, dtype=np.float64).reshape(-1))
        if len(xs) != POSE_DIM:
            raise SolverError(f"the decision vector must have shape ({POSE_DIM},), got {len(xs)} values")
        if xs != self._key or self._state is None:
            E, J = v.exp_and_left_jacobian((xs[3], xs[4], xs[5]))
            self._state = PoseState(v.matmul(E, self._R0), (xs[0], xs[1], xs[2]), J)
            self._key = xs
        return self._state

    def to_gripper_point(self, p_world: Vec, t0: Vec) -> Vec:
        """``R0ᵀ (p − t0)``: a world point at the start pose in the gripper frame."""
        return self.R0.T @ (np.asarray(p_world, dtype=np.float64) - np.asarray(t0))

    def to_gripper_direction(self, d_world: Vec) -> Vec:
        """``R0ᵀ d``."""
        return self.R0.T @ np.asarray(d_world, dtype=np.float64)


@dataclass(eq=False)
class GeometricTerm:
    """A cost term over a few world vectors (the :class:`~geomanip.constraints.term.CostTerm`
    protocol, plus a ``tolerance``).

    Attributes:
        name: label (normally the constraint's description).
        tolerance: cost below which the constraint counts as satisfied.
        kinematics: the stage's shared pose cache.
        sources: the world vectors ``fn`` reads, in order.
        fn: world vectors → (cost, gradients w.r.t. each of them).
        relation: the typed relation this term encodes (for reports).
        kind: "sub-goal" or "path".
        constraint: the constraint tuple it came from (``None`` for a synthesised term, e.g.
            a grasp stage's reach term).
        info: extras (the target keypoints of a rotation, …) for reports and debugging.
    """

    name: str
    tolerance: float
    kinematics: Kinematics
    sources: tuple[Source, ...]
    fn: ResidualFn
    relation: Any = None
    kind: str = "sub-goal"
    constraint: Any = None
    info: dict[str, Any] = field(default_factory=dict)

    def _world(self, st: PoseState) -> list[V3]:
        R, t = st.R, st.t
        out: list[V3] = []
        for s in self.sources:
            if not s.moving:
                out.append(s.tup)
            elif s.kind is VecKind.POINT:
                out.append(v.add(v.matvec(R, s.tup), t))
            else:
                out.append(v.matvec(R, s.tup))
        return out

    @property
    def moves(self) -> bool:
        """True when the cost depends on the pose (some source moves with the gripper)."""
        return any(s.moving for s in self.sources)

    def world_vectors(self, x: Vec) -> list[Vec]:
        """The world vectors at ``x`` (what ``fn`` sees), as arrays."""
        return [np.array(u) for u in self._world(self.kinematics.state(x))]

    def value(self, x: Vec) -> float:
        return float(self.fn(self._world(self.kinematics.state(x)))[0])

    def value_and_grad(self, x: Vec) -> tuple[float, Vec]:
        st = self.kinematics.state(x)
        world = self._world(st)
        c, grads = self.fn(world)
        gt: V3 = v.ZERO
        torque: V3 = v.ZERO
        t = st.t
        for s, u, gu in zip(self.sources, world, grads, strict=True):
            if not s.moving:
                continue
            if s.kind is VecKind.POINT:
                gt = v.add(gt, gu)
                r = v.sub(u, t)
            else:
                r = u
            torque = v.add(torque, v.cross(r, gu))
        gw = v.matTvec(st.J, torque)
        return float(c), np.array((gt[0], gt[1], gt[2], gw[0], gw[1], gw[2]))
