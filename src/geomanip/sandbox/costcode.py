"""The paper's cost-code mode, sandboxed: ``stage_i_subgoal_constraintK()`` functions evaluated
at many candidate gripper poses in one worker that holds the clouds.

The model writes functions that call ``get_point_cloud(name, t)`` and numpy and return a cost.
A solver asks for the cost of a whole batch of candidate poses at once::

    with CostCodeSession(code, CloudData(clouds, moving={"the blade of the knife"}, R0=R0, t0=t0)) as s:
        costs = s.evaluate("stage_2_subgoal_constraint1", x_batch)   # (B, 6) -> (B,)

For each pose ``(R, t)`` the worker moves the clouds of the moving parts (those grasped, or
the gripper's own) as ``R R0ᵀ (P − t0) + t`` and runs the function; the stage-start (t = -2)
clouds and the other parts stay put. One request per batch: the clouds cross the process
boundary once per session, the poses once per batch, and only the B costs come back.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from types import TracebackType
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from geomanip.errors import SandboxError
from geomanip.geometry.pose import so3_exp
from geomanip.sandbox.limits import DEFAULT_LIMITS, Limits
from geomanip.sandbox.module import CloudData, Directive, SandboxModule, load_functions

_STAGE_FN = re.compile(r"^stage_(\d+)_(subgoal|path|flow)_constraints?(\d*)$")


def poses_from_x(x: NDArray[np.float64], R0: NDArray[np.float64]) -> NDArray[np.float64]:
    """Homogeneous poses (B, 4, 4) of decision vectors ``x = [t, w]`` (B, 6): ``R = exp([w]×) R0``."""
    x = np.asarray(x, dtype=np.float64)
    out = np.tile(np.eye(4), (x.shape[0], 1, 1))
    for i, xi in enumerate(x):
        out[i, :3, :3] = so3_exp(xi[3:6]) @ R0
        out[i, :3, 3] = xi[:3]
    return out


class CostCodeSession:
    """A persistent worker holding model-written cost functions and the part clouds.

    Args:
        code: the model's cost code (``stage_i_subgoal_constraintK`` functions and friends).
        clouds: the part clouds, moving parts and stage-start gripper pose.
        required: functions the code must define.
        limits: worker limits; ``cpu_s`` and ``wall_s`` apply to each batch.
    """

    def __init__(
        self,
        code: str,
        clouds: CloudData,
        *,
        required: Sequence[str] | None = None,
        limits: Limits = DEFAULT_LIMITS,
    ) -> None:
        for_code = getattr(clouds, "for_code", None)  # clouds that add names the code uses
        if callable(for_code):
            clouds = for_code(code)
        self.clouds = clouds
        self._R0 = clouds.R0 if clouds.R0 is not None else np.eye(3)
        self.module: SandboxModule = load_functions(
            code, required=required, clouds=clouds, limits=limits
        )

    @property
    def function_names(self) -> tuple[str, ...]:
        """Top-level functions of the code, in order."""
        return self.module.checked.functions

    def stage_functions(
        self, stage: int, kind: Literal["subgoal", "path", "flow"]
    ) -> tuple[str, ...]:
        """``stage_<stage>_<kind>_constraint<K>`` functions, ordered by K."""
        found: list[tuple[int, str]] = []
        for name in self.function_names:
            m = _STAGE_FN.match(name)
            if m and int(m.group(1)) == stage and m.group(2) == kind:
                found.append((int(m.group(3) or 0), name))
        return tuple(name for _, name in sorted(found))

    def evaluate(self, function_name: str, poses: NDArray[np.float64]) -> NDArray[np.float64]:
        """Costs of ``function_name`` at each pose.

        Args:
            function_name: a cost function of the code.
            poses: gripper poses (B, 4, 4) / (4, 4), or decision vectors ``x = [t, w]`` (B, 6) / (6,)
                with ``R = exp([w]×) R0``.

        Returns:
            (B,) costs, each finite and ≥ 0.
        """
        arr = np.asarray(poses, dtype=np.float64)
        if arr.shape == (6,) or arr.shape == (4, 4):
            arr = arr[None]
        if arr.ndim == 2 and arr.shape[1] == 6:
            arr = poses_from_x(arr, self._R0)
        if arr.ndim != 3 or arr.shape[1:] != (4, 4):
            raise SandboxError(f"poses must have shape (B, 4, 4) or (B, 6), got {np.shape(poses)}")
        return self.module.evaluate(function_name, arr)

    def cost(self, function_name: str) -> float:
        """The cost with every cloud as observed (no candidate pose)."""
        return self.module.call(function_name)

    def directive(self, function_name: str) -> Directive | None:
        """Whether the function asks to ``grasp(part)`` or ``release()``."""
        return self.module.directive(function_name)

    def close(self) -> None:
        """Stop the worker."""
        self.module.close()

    def __enter__(self) -> CostCodeSession:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
