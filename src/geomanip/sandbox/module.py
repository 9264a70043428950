"""Loaded model-written code: a live worker holding the compiled functions and the clouds.

``load_functions`` checks the code (:func:`geomanip.sandbox.check.check_code`), starts a
worker, ships it the code and the point clouds once, and returns a :class:`SandboxModule`
whose ``functions`` proxy to the worker. Every answer is validated in the worker (with the
reason a model can act on) and again in the parent (the parent trusts nothing it receives).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType, TracebackType
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from geomanip.errors import SandboxError
from geomanip.geometry.clouds import PartClouds
from geomanip.sandbox.check import CheckedCode, check_code
from geomanip.sandbox.limits import DEFAULT_LIMITS, Limits
from geomanip.sandbox.policy import worker_policy
from geomanip.sandbox.process import WorkerProcess

CLOUD_API: tuple[str, ...] = ("get_point_cloud", "grasp", "release")
"""Functions provided to cost code when clouds are shipped (the paper's cost-code API)."""


@dataclass(frozen=True)
class CloudData:
    """Point clouds shipped to the worker once, behind ``get_point_cloud(name, t)``.

    Attributes:
        clouds: part name (the paper's text, e.g. ``"the body of the cucumber"``) → timestamp
            (-1 now, -2 stage start) → points_world (N, 3), metres. A missing -2 falls back to -1.
        moving: names of the parts that move with the gripper. When a cost is evaluated at a
            gripper pose ``(R, t)``, ``get_point_cloud(name, -1)`` of a moving part returns
            ``R R0ᵀ (P − t0) + t`` with ``P`` its -1 cloud here (the paper's transform).
        R0: gripper rotation (3, 3) at the stage start; required when ``moving`` is not empty.
        t0: gripper position (3,) at the stage start, metres.
    """

    clouds: Mapping[str, Mapping[int, NDArray[np.float64]]]
    moving: frozenset[str] = frozenset()
    R0: NDArray[np.float64] | None = None
    t0: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        frozen: dict[str, Mapping[int, NDArray[np.float64]]] = {}
        for name, stamps in self.clouds.items():
            if not isinstance(name, str):
                raise SandboxError(f"cloud names must be strings, got {name!r}")
            per: dict[int, NDArray[np.float64]] = {}
            for t, pts in stamps.items():
                if t not in (-1, -2):
                    raise SandboxError(f"cloud {name!r}: timestamp must be -1 or -2, got {t!r}")
                arr = np.array(pts, dtype=np.float64, copy=True)
                if arr.ndim != 2 or arr.shape[1] != 3:
                    raise SandboxError(
                        f"cloud {name!r} at t={t} must have shape (N, 3), got {arr.shape}"
                    )
                arr.setflags(write=False)
                per[int(t)] = arr
            if -1 not in per:
                raise SandboxError(f"cloud {name!r} has no current (t=-1) points")
            frozen[name] = MappingProxyType(per)
        object.__setattr__(self, "clouds", MappingProxyType(frozen))
        object.__setattr__(self, "moving", frozenset(self.moving))
        unknown = sorted(self.moving - set(frozen))
        if unknown:
            raise SandboxError(
                f"moving parts {unknown} have no cloud; known parts: {sorted(frozen)}"
            )
        if self.moving and (self.R0 is None or self.t0 is None):
            raise SandboxError(
                "moving parts need the stage-start gripper pose R0 (3, 3) and t0 (3,)"
            )
        if self.R0 is not None:
            R0 = np.array(self.R0, dtype=np.float64)
            if R0.shape != (3, 3) or not np.allclose(R0 @ R0.T, np.eye(3), atol=1e-6):
                raise SandboxError(f"R0 must be a (3, 3) rotation matrix, got shape {R0.shape}")
            object.__setattr__(self, "R0", R0)
        if self.t0 is not None:
            t0 = np.array(self.t0, dtype=np.float64).reshape(-1)
            if t0.shape != (3,):
                raise SandboxError(f"t0 must have shape (3,), got {t0.shape}")
            object.__setattr__(self, "t0", t0)

    @staticmethod
    def from_part_clouds(
        clouds: PartClouds,
        *,
        moving: Collection[str] = (),
        R0: NDArray[np.float64] | None = None,
        t0: NDArray[np.float64] | None = None,
    ) -> CloudData:
        """Name each part by its ``PartRef.key`` ("the handle of the teapot")."""
        data: dict[str, dict[int, NDArray[np.float64]]] = {}
        for ref, pts in clouds.current.items():
            data[ref.key] = {-1: pts, -2: clouds.get(ref, -2)}
        return CloudData(data, frozenset(moving), R0, t0)


@dataclass(frozen=True)
class Directive:
    """What a grasp or release function asked for.

    Attributes:
        kind: ``"grasp"`` (``return grasp(part)``) or ``"release"`` (``release()``).
        part: the part named in ``grasp``; None for release.
    """

    kind: Literal["grasp", "release"]
    part: str | None = None


class _Encoder:
    """Builds argument specs and the raw payload of one request."""

    def __init__(self) -> None:
        self.payload: list[bytes] = []

    def array(self, arr: NDArray[Any]) -> dict[str, Any]:
        arr = np.ascontiguousarray(arr)
        if arr.dtype.kind not in "biuf":
            raise SandboxError(
                f"only bool and numeric arrays can be sent to the sandbox, got {arr.dtype}"
            )
        self.payload.append(arr.tobytes())
        return {"index": len(self.payload) - 1, "dtype": arr.dtype.str, "shape": list(arr.shape)}

    def arg(self, value: object) -> dict[str, Any]:
        if isinstance(value, np.ndarray):
            return self.array(value)
        if value is None or isinstance(value, bool | int | float | str):
            if isinstance(value, float) and not math.isfinite(value):
                raise SandboxError(f"arguments must be finite, got {value!r}")
            return {"value": value}
        if isinstance(value, list | tuple) and all(isinstance(v, int | float) for v in value):
            return {"value": list(value)}
        raise SandboxError(
            f"arguments must be numpy arrays, numbers, strings or lists of numbers, got {type(value).__name__}"
        )


def _check_cost(value: object, what: str) -> float:
    """Parent-side re-check of a cost the worker sent."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise SandboxError(f"{what}: the worker sent a non-number cost {type(value).__name__}")
    out = float(value)
    if not math.isfinite(out) or out < 0.0:
        raise SandboxError(f"{what} returned {out!r}; a cost must be a finite number >= 0")
    return out


@dataclass
class SandboxModule:
    """Model-written functions loaded into one live worker process.

    Use as a context manager (or call :meth:`close`). ``functions[name](*args)`` calls ``name``
    in the worker and returns its validated cost (a finite float ≥ 0).

    Attributes:
        checked: the code as checked and sent.
        functions: name → proxy callable, for every top-level function of the code.
    """

    checked: CheckedCode
    _worker: WorkerProcess
    limits: Limits
    functions: Mapping[str, Callable[..., float]] = field(init=False)

    def __post_init__(self) -> None:
        self.functions = MappingProxyType(
            {name: self._proxy(name) for name in self.checked.functions}
        )

    def _proxy(self, name: str) -> Callable[..., float]:
        def call(*args: object) -> float:
            return self.call(name, *args)

        call.__name__ = name
        call.__qualname__ = f"sandboxed.{name}"
        return call

    def _known(self, name: str) -> None:
        if name not in self.checked.functions:
            raise SandboxError(
                f"no function {name!r} in the code; it defines: {', '.join(self.checked.functions)}"
            )

    @property
    def pid(self) -> int:
        """The worker's process id."""
        return self._worker.pid

    @property
    def alive(self) -> bool:
        """Whether the worker can still take requests."""
        return self._worker.alive

    def call(self, name: str, *args: object) -> float:
        """Call ``name(*args)`` in the worker; the validated cost."""
        self._known(name)
        enc = _Encoder()
        specs = [enc.arg(a) for a in args]
        reply, _ = self._worker.request(
            {"op": "call", "name": name, "mode": "cost", "args": specs, "poses": None},
            enc.payload,
            what=name,
            timeout_s=self.limits.wall_s,
        )
        values = reply.get("values")
        if not isinstance(values, list) or len(values) != 1:
            raise SandboxError(f"{name}: the worker sent {values!r} instead of one cost")
        return _check_cost(values[0], name)

    def evaluate(self, name: str, poses: NDArray[np.float64]) -> NDArray[np.float64]:
        """Evaluate cost ``name()`` at each gripper pose of ``poses`` (B, 4, 4), in one request.

        Moving parts (see :class:`CloudData`) are transformed in the worker for each pose.

        Returns:
            Costs (B,), each finite and ≥ 0.
        """
        self._known(name)
        arr = np.asarray(poses, dtype=np.float64)
        if arr.ndim != 3 or arr.shape[1:] != (4, 4):
            raise SandboxError(f"poses must have shape (B, 4, 4), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise SandboxError("poses must be finite")
        enc = _Encoder()
        spec = enc.array(arr)
        batch = int(arr.shape[0])
        reply, _ = self._worker.request(
            {"op": "call", "name": name, "mode": "cost", "args": [], "poses": spec},
            enc.payload,
            what=name,
            timeout_s=self.limits.wall_s,
            max_reply=8192 + 32 * batch,
            max_items=max(batch, 1),
        )
        values = reply.get("values")
        if not isinstance(values, list) or len(values) != arr.shape[0]:
            raise SandboxError(
                f"{name}: the worker sent {type(values).__name__} instead of {arr.shape[0]} costs"
            )
        return np.array([_check_cost(v, name) for v in values], dtype=np.float64)

    def call_mask(self, name: str, mask: NDArray[Any]) -> NDArray[np.bool_]:
        """Call mask function ``name(mask)`` in the worker; a bool mask of ``mask``'s shape."""
        self._known(name)
        inp = np.asarray(mask)
        if inp.ndim != 2:
            raise SandboxError(f"a mask must have shape (H, W), got {inp.shape}")
        enc = _Encoder()
        spec = enc.array(inp.astype(bool))
        nbytes = int(np.prod(inp.shape))
        _, buffers = self._worker.request(
            {"op": "call", "name": name, "mode": "mask", "args": [spec]},
            enc.payload,
            what=name,
            timeout_s=self.limits.wall_s,
            expect_payload=[nbytes],
        )
        out = np.frombuffer(buffers[0], dtype=np.uint8).reshape(inp.shape)
        if np.any(out > 1):
            raise SandboxError(f"{name}: the worker sent a mask with values other than 0 and 1")
        return out.astype(bool)

    def directive(self, name: str) -> Directive | None:
        """Run ``name()`` and report whether it called ``grasp(part)`` or ``release()``."""
        self._known(name)
        reply, _ = self._worker.request(
            {"op": "call", "name": name, "mode": "directive", "args": []},
            [],
            what=name,
            timeout_s=self.limits.wall_s,
        )
        d = reply.get("directive")
        if d is None:
            return None
        if not isinstance(d, dict) or d.get("kind") not in ("grasp", "release"):
            raise SandboxError(f"{name}: the worker sent a malformed directive")
        part = d.get("part")
        if d["kind"] == "grasp":
            if not isinstance(part, str) or len(part) > 500:
                raise SandboxError(f"{name}: grasp needs a part name (a string)")
            return Directive("grasp", part)
        return Directive("release", None)

    def close(self) -> None:
        """Stop the worker."""
        self._worker.close()

    def __enter__(self) -> SandboxModule:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def load_functions(
    code: str,
    *,
    required: Sequence[str] | None = None,
    clouds: CloudData | None = None,
    limits: Limits = DEFAULT_LIMITS,
) -> SandboxModule:
    """Check ``code``, start a worker and load the code into it.

    Args:
        code: model-written Python: top-level ``def``s and constants, using ``np``, ``cv2``,
            ``math`` (pre-bound) and, when ``clouds`` is given, ``get_point_cloud(name, t)``,
            ``grasp(name)`` and ``release()``.
        required: functions the code must define.
        clouds: point clouds to ship once to the worker (enables the cost-code API).
        limits: resource limits of the worker.

    Returns:
        A live :class:`SandboxModule`; close it (or use ``with``).

    Raises:
        SandboxError: the code was refused, failed at load, or the worker could not start.
    """
    provided = CLOUD_API if clouds is not None else ()
    checked = check_code(code, provided=provided, required=required)
    return _start(checked, clouds, limits, {})


def load_unchecked_for_jail_tests(
    code: str, functions: Sequence[str], *, preload: Sequence[str] = (), limits: Limits = DEFAULT_LIMITS
) -> SandboxModule:
    """TEST-ONLY: run ``code`` in a worker with NO static check, the real builtins and the
    modules ``preload`` (imported before the jail, as a breach would find them), so that tests
    can try every effect as arbitrary code would. Only the kernel jail stands in the way.

    Never call this with code from a model: it exists to prove the jail holds on its own.
    """
    checked = CheckedCode(source=code, functions=tuple(functions), modules=frozenset())
    return _start(checked, None, limits, {"unrestricted": True, "preload": list(preload)})


def _start(
    checked: CheckedCode, clouds: CloudData | None, limits: Limits, extra: Mapping[str, Any]
) -> SandboxModule:
    """Start a worker and load ``checked`` into it (the jail entered before the code runs)."""
    enc = _Encoder()
    init: dict[str, Any] = {
        "op": "init",
        "source": checked.source,
        "functions": list(checked.functions),
        "modules": sorted(checked.modules),
        "policy": worker_policy(),
        "limits": limits.as_plain(),
        "cloud_api": clouds is not None,
        **extra,
    }
    if clouds is not None:
        init["clouds"] = {
            name: {str(t): enc.array(pts) for t, pts in stamps.items()}
            for name, stamps in clouds.clouds.items()
        }
        init["moving"] = sorted(clouds.moving)
        init["R0"] = enc.array(clouds.R0) if clouds.R0 is not None else None
        init["t0"] = enc.array(clouds.t0) if clouds.t0 is not None else None
    worker = WorkerProcess(limits)
    try:
        reply, _ = worker.request(
            init, enc.payload, what="loading the code", timeout_s=limits.start_s
        )
    except BaseException:
        worker.close()
        raise
    if reply.get("functions") != list(checked.functions):
        worker.close()
        raise SandboxError("loading the code: the worker reported a different set of functions")
    worker.mark_loaded()
    return SandboxModule(checked, worker, limits)
