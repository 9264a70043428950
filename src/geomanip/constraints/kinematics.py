"""From the decision vector to world features, and the generic chain rule back.

``x = [t, w]``, ``R = exp([w]×) R0`` (:mod:`geomanip.constraints.term`). A cost is a function
of a few world vectors — points and directions — each of which is either

* **fixed**: a constant world vector (a stationary part, or a stage-start quantity), or
* **moving**: a vector ``v`` in the gripper frame, stored once at compile time; its world
  value is ``R v + t`` (a point) or ``R v`` (a direction).

Given ``∂c/∂u`` for each world vector ``u`` (3-vectors), the gradient is

    ∂c/∂t = Σ_points ∂c/∂u,        ∂c/∂w = J_l(w)ᵀ Σ_moving (R v) × ∂c/∂u

(:mod:`geomanip.geometry.so3_jac`). Evaluating a term never touches a point cloud.
``Kinematics`` caches ``(R, t, J_l)`` for the last ``x`` so that the terms of one stage
evaluated at the same ``x`` share one exponential.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from geomanip.constraints.term import POSE_DIM
from geomanip.errors import SolverError
from geomanip.geometry.so3_jac import exp_and_left_jacobian

Vec = NDArray[np.float64]
ResidualFn = Callable[[Sequence[Vec]], tuple[float, Sequence[Vec]]]
"""world vectors → (cost, ∂cost/∂ each world vector)."""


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

    def __post_init__(self) -> None:
        v = np.array(self.value, dtype=np.float64).reshape(3)
        v.setflags(write=False)
        object.__setattr__(self, "value", v)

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


@dataclass
class _State:
    R: Vec
    t: Vec
    J: Vec


class Kinematics:
    """``x ↦ (R(x), t(x), J_l(w))`` with a one-entry cache (shared by a stage's terms)."""

    def __init__(self, R0: Vec) -> None:
        self.R0 = np.array(R0, dtype=np.float64).reshape(3, 3)
        self._key: bytes | None = None
        self._state: _State | None = None

    def state(self, x: Vec) -> _State:
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (POSE_DIM,):
            raise SolverError(f"the decision vector must have shape ({POSE_DIM},), got {x.shape}")
        key = x.tobytes()
        if key != self._key or self._state is None:
            E, J = exp_and_left_jacobian(x[3:])
            self._state = _State(E @ self.R0, x[:3].copy(), J)
            self._key = key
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
    protocol).

    Attributes:
        name: label (normally the constraint's description).
        tolerance: cost below which the constraint counts as satisfied.
        kinematics: the stage's shared pose cache.
        sources: the world vectors ``fn`` reads, in order.
        fn: world vectors → (cost, gradients w.r.t. each of them).
        relation: the typed relation this term encodes (for reports).
        kind: "sub-goal" or "path".
        info: free-form extras (the target keypoints of a rotation, …) for debugging.
    """

    name: str
    tolerance: float
    kinematics: Kinematics
    sources: tuple[Source, ...]
    fn: ResidualFn
    relation: Any = None
    kind: str = "sub-goal"
    info: dict[str, Any] = field(default_factory=dict)

    def _world(self, st: _State) -> list[Vec]:
        out = []
        for s in self.sources:
            if not s.moving:
                out.append(s.value)
            elif s.kind is VecKind.POINT:
                out.append(st.R @ s.value + st.t)
            else:
                out.append(st.R @ s.value)
        return out

    def world_vectors(self, x: Vec) -> list[Vec]:
        """The world vectors at ``x`` (what ``fn`` sees)."""
        return self._world(self.kinematics.state(x))

    def value(self, x: Vec) -> float:
        return float(self.fn(self._world(self.kinematics.state(x)))[0])

    def value_and_grad(self, x: Vec) -> tuple[float, Vec]:
        st = self.kinematics.state(x)
        world = self._world(st)
        c, grads = self.fn(world)
        g = np.zeros(POSE_DIM)
        torque = np.zeros(3)
        any_moving = False
        for s, u, gu in zip(self.sources, world, grads, strict=True):
            if not s.moving:
                continue
            any_moving = True
            if s.kind is VecKind.POINT:
                g[:3] += gu
                r = u - st.t
            else:
                r = u
            torque += np.cross(r, gu)
        if any_moving:
            g[3:] = st.J.T @ torque
        return float(c), g
