"""The sandbox worker: a standalone script run as ``python -I -B worker.py`` in a fresh process.

This file imports nothing from geomanip (it is started by path, in isolated mode, so it sees
neither the caller's cwd nor ``PYTHON*`` variables) and only numpy, plus cv2 when the code uses
it. It speaks the framing of :mod:`geomanip.sandbox.process` over stdin/stdout:

    frame = 4-byte big-endian length N | N bytes of UTF-8 JSON | payload bytes

where the JSON's ``"payload"`` lists the byte length of each raw buffer that follows.

Start-up order matters: read the ``init`` request, import modules, build the namespace, move
the protocol channel off fd 1, lower the resource limits (address space, CPU, no new files, no
file writes, no new processes, no core dumps), enter the jail (see
:mod:`geomanip.sandbox.jail`: ``chroot`` into an empty directory, drop to an unprivileged
uid/gid, ``no_new_privs``, the seccomp allow-list, then a self-test that an ``open`` fails)
and only then execute model code. A jail that cannot be entered is an error reply; no model
code runs.
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import resource
import struct
import sys
import traceback
import types
from typing import Any

MAX_FRAME = 1 << 30

_IN = 0
_OUT = 1


def _read_exact(fd: int, n: int) -> bytes:
    chunks = []
    while n > 0:
        chunk = os.read(fd, min(n, 1 << 20))
        if not chunk:
            raise EOFError
        chunks.append(chunk)
        n -= len(chunk)
    return b"".join(chunks)


def _receive() -> tuple[dict[str, Any], list[bytes]]:
    (n,) = struct.unpack(">I", _read_exact(_IN, 4))
    header = json.loads(_read_exact(_IN, n).decode("utf-8"))
    payload = [_read_exact(_IN, int(k)) for k in header.get("payload", [])]
    return header, payload


def _send(header: dict[str, Any], payload: list[bytes] | None = None) -> None:
    payload = payload or []
    header["payload"] = [len(p) for p in payload]
    body = json.dumps(header, allow_nan=False).encode("utf-8")
    data = struct.pack(">I", len(body)) + body + b"".join(payload)
    view = memoryview(data)
    while view:
        written = os.write(_OUT, view)
        view = view[written:]


def _array(spec: dict[str, Any], payload: list[bytes]) -> Any:
    import numpy as np

    arr = np.frombuffer(payload[int(spec["index"])], dtype=np.dtype(spec["dtype"]))
    return arr.reshape(tuple(int(s) for s in spec["shape"])).copy()


class _UserError(Exception):
    """An error to report to the parent as the reason a request failed."""


def _where(exc: BaseException) -> str:
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if f.filename == "<model code>"]
    return f" (line {frames[-1].lineno})" if frames else ""


def _describe(exc: BaseException, what: str, limits: dict[str, Any]) -> str:
    if isinstance(exc, _UserError):
        return str(exc)
    if isinstance(exc, MemoryError):
        return f"{what} ran out of memory (limit {limits['memory_mb']} MiB){_where(exc)}"
    if isinstance(exc, RecursionError):
        return f"{what} recursed too deeply{_where(exc)}"
    text = str(exc)
    if len(text) > 800:
        text = text[:800] + "..."
    return f"{what} raised {type(exc).__name__}: {text}{_where(exc)}"


def _refuse_objects(out: Any, name: str) -> Any:
    """``out``, unless it is (or holds) an array of Python objects: an object array's slots are
    raw pointers, the root of every memory-safety escape through numpy."""
    items = out if isinstance(out, tuple) else (out,)
    for item in items:
        dtype = getattr(item, "dtype", None)
        if dtype is not None and getattr(dtype, "hasobject", False):
            raise TypeError(
                f"{name}(...) made an array of Python objects, which is not available in the "
                "sandbox; use numbers (float, int, bool arrays)"
            )
    return out


def _guard_function(fn: Any, name: str) -> Any:
    """``fn`` wrapped so that an object-array result is a TypeError (see _refuse_objects)."""

    def guarded(*args: Any, **kwargs: Any) -> Any:
        return _refuse_objects(fn(*args, **kwargs), name)

    guarded.__name__ = guarded.__qualname__ = name.rpartition(".")[2]
    guarded.__doc__ = getattr(fn, "__doc__", None)
    return guarded


def _guarded_array_class(real: Any) -> type:
    """What model code sees as ``np.ndarray`` and as ``type(array)``.

    The real class takes ``buffer=``: an object-dtype array over raw bytes turns any 8 bytes
    into a pointer that is dereferenced on access (a crash, or a fake object that leads out of
    the restricted namespace). This stand-in answers ``isinstance``/``issubclass`` like the real
    class and builds fresh arrays, ``np.ndarray(shape, dtype, order=...)``, but refuses
    ``buffer``, ``offset`` and ``strides``.
    """

    class _ArrayType(type):
        def __instancecheck__(cls, obj: object) -> bool:
            return isinstance(obj, real)

        def __subclasscheck__(cls, sub: type) -> bool:
            return sub is cls or (isinstance(sub, type) and issubclass(sub, real))

        def __call__(
            cls,
            shape: Any,
            dtype: Any = float,
            buffer: Any = None,
            offset: Any = 0,
            strides: Any = None,
            order: Any = "C",
        ) -> Any:
            if buffer is not None or offset or strides is not None:
                raise TypeError(
                    "np.ndarray(...) cannot take buffer, offset or strides in the sandbox; "
                    "build arrays with np.array, np.asarray, np.zeros or np.empty"
                )
            return _refuse_objects(real(shape, dtype, order=order), "np.ndarray")

    class ndarray(metaclass=_ArrayType):  # noqa: N801 - the name model code writes
        """numpy's array class as the sandbox offers it (see _guarded_array_class)."""

    return ndarray


class _Worker:
    def __init__(self, init: dict[str, Any], payload: list[bytes]) -> None:
        import numpy as np

        self.np = np
        self.limits = init["limits"]
        self.clouds: dict[str, dict[int, Any]] = {}
        for name, stamps in init.get("clouds", {}).items():
            self.clouds[name] = {int(t): _array(spec, payload) for t, spec in stamps.items()}
        self.moving: list[str] = list(init.get("moving", []))
        self.moving_gripper: dict[str, Any] = {}
        if init.get("R0") is not None:
            R0 = _array(init["R0"], payload)
            t0 = _array(init["t0"], payload)
            for name in self.moving:
                # p_g = R0ᵀ (p − t0), stored as rows: (P − t0) R0
                self.moving_gripper[name] = (self.clouds[name][-1] - t0) @ R0
        self.pose: Any = None
        self.directive: dict[str, Any] | None = None
        self.namespace = (
            self._unrestricted(init) if init.get("unrestricted") else self._namespace(init)
        )

    # --- the namespace model code sees -----------------------------------------------------
    def _unrestricted(self, init: dict[str, Any]) -> dict[str, Any]:
        """The jail tests' namespace: the real builtins and real modules, imported now (before
        the jail, as a breach would find them in this module's globals)."""
        import builtins
        import importlib

        ns: dict[str, Any] = {"__builtins__": builtins, "np": self.np, "math": math}
        for name in init.get("preload", []):
            ns[name.replace(".", "_")] = importlib.import_module(name)
        return ns

    def _module(self, real: Any, names: list[str], prefix: str = "") -> types.SimpleNamespace:
        """A namespace of ``real``'s ``names``; numpy's functions (not its classes, dtypes or
        ufuncs) wrapped to refuse object-array results."""
        np = self.np
        out = {}
        for n in names:
            if not hasattr(real, n):
                continue
            v = getattr(real, n)
            if prefix and callable(v) and not isinstance(v, type | np.ufunc):
                v = _guard_function(v, prefix + n)
            out[n] = v
        return types.SimpleNamespace(**out)

    def _namespace(self, init: dict[str, Any]) -> dict[str, Any]:
        policy = init["policy"]
        import builtins

        safe = {n: getattr(builtins, n) for n in policy["builtins"] if hasattr(builtins, n)}

        def _print(*args: object, **kwargs: object) -> None:
            return None

        np = self.np
        array_class = _guarded_array_class(np.ndarray)

        def _type(obj: object) -> type:
            # type(type(x)) would hand out the metaclass, i.e. a 3-argument class factory;
            # type(array) would hand out the real ndarray, whose buffer= is a raw-pointer read.
            if isinstance(obj, type):
                raise TypeError("type() of a class is not available in the sandbox")
            if isinstance(obj, np.ndarray):
                return array_class
            return type(obj)

        real_import = builtins.__import__

        def _guarded_import(
            name: str, globals: Any = None, locals: Any = None, fromlist: Any = (), level: int = 0
        ) -> Any:
            # C code (numpy's lazy imports of its own internals) imports through the builtins
            # of the calling Python frame, i.e. these. PyImport_Import passes an empty *list*
            # as fromlist; import statements pass None or a tuple. Only already-loaded
            # numpy/cv2 modules.
            root = name.partition(".")[0]
            from_c = type(fromlist) is list and not fromlist
            if from_c and level == 0 and root in ("numpy", "cv2") and name in sys.modules:
                return real_import(name, globals, locals, fromlist, level)
            raise ImportError(f"import of {name!r} is not allowed in the sandbox")

        safe["print"] = _print
        safe["type"] = _type
        safe["__import__"] = _guarded_import
        ns: dict[str, Any] = {"__builtins__": safe}
        real = {"np": np, "math": math}
        if "cv2" in init["modules"]:
            import cv2

            cv2.setNumThreads(0)
            real["cv2"] = cv2
        for short, names in policy["modules"].items():
            if short not in real:
                continue
            prefix = "np." if short == "np" else ""
            mod = self._module(real[short], names, prefix)
            for sub, subnames in policy["submodules"].get(short, {}).items():
                setattr(mod, sub, self._module(getattr(real[short], sub), subnames, f"{prefix}{sub}."))
            if short == "np" and hasattr(mod, "ndarray"):
                mod.ndarray = array_class
            ns[short] = mod
        if init.get("cloud_api"):
            ns["get_point_cloud"] = self._get_point_cloud
            ns["grasp"] = self._grasp
            ns["release"] = self._release
        return ns

    def _get_point_cloud(self, name: object, timestamp: object = -1) -> Any:
        if not isinstance(name, str) or name not in self.clouds:
            known = ", ".join(repr(k) for k in sorted(self.clouds)) or "(none)"
            raise _UserError(f"get_point_cloud({name!r}, ...): unknown part; known parts: {known}")
        if timestamp not in (-1, -2) or isinstance(timestamp, bool):
            raise _UserError(
                f"get_point_cloud({name!r}, {timestamp!r}): timestamp must be -1 (now) or -2 (stage start)"
            )
        stamps = self.clouds[name]
        if timestamp == -1 and self.pose is not None and name in self.moving_gripper:
            R = self.pose[:3, :3]
            t = self.pose[:3, 3]
            return self.moving_gripper[name] @ R.T + t
        points = stamps.get(int(timestamp), stamps[-1])
        return points.copy()

    def _grasp(self, name: object) -> float:
        if not isinstance(name, str):
            raise _UserError(f"grasp({name!r}): the part must be a string")
        self.directive = {"kind": "grasp", "part": name}
        return 0.0

    def _release(self) -> float:
        self.directive = {"kind": "release", "part": None}
        return 0.0

    # --- limits ------------------------------------------------------------------------------
    def arm_cpu(self) -> None:
        usage = resource.getrusage(resource.RUSAGE_SELF)
        used = usage.ru_utime + usage.ru_stime
        _, hard = resource.getrlimit(resource.RLIMIT_CPU)
        soft = int(math.ceil(used + float(self.limits["cpu_s"])))
        if hard != resource.RLIM_INFINITY:
            soft = min(soft, hard)
        resource.setrlimit(resource.RLIMIT_CPU, (soft, hard))

    # --- requests ----------------------------------------------------------------------------
    def load(self, source: str, names: list[str]) -> None:
        code = compile(source, "<model code>", "exec")
        self.arm_cpu()
        try:
            exec(code, self.namespace)  # noqa: S102 - the whole point of this process
        except BaseException as exc:  # noqa: BLE001
            raise _UserError(_describe(exc, "the code's module level", self.limits)) from None
        self.functions = {n: self.namespace[n] for n in names}

    def cost(self, value: object, name: str, index: int | None) -> float:
        np = self.np
        where = f" for pose {index}" if index is not None else ""
        if isinstance(value, np.ndarray) and value.size == 1 and value.dtype.kind in "iuf":
            value = value.reshape(()).item()
        ok = isinstance(value, int | float | np.integer | np.floating) and not isinstance(
            value, bool | np.bool_
        )
        if not ok:
            shown = type(value).__name__
            if isinstance(value, np.ndarray):
                shown = f"an array of shape {value.shape}"
            raise _UserError(f"{name} returned {shown}{where}; a cost must be a finite number >= 0")
        result = float(value)  # type: ignore[arg-type]
        if not math.isfinite(result) or result < 0.0:
            raise _UserError(
                f"{name} returned {result!r}{where}; a cost must be a finite number >= 0"
            )
        return result

    def call(
        self, header: dict[str, Any], payload: list[bytes]
    ) -> tuple[dict[str, Any], list[bytes]]:
        name = header["name"]
        fn = self.functions.get(name)
        if fn is None:
            raise _UserError(f"no function {name!r}; defined: {', '.join(self.functions)}")
        args = [_array(a, payload) if "dtype" in a else a["value"] for a in header.get("args", [])]
        mode = header["mode"]
        self.arm_cpu()
        if mode == "cost":
            poses = _array(header["poses"], payload) if header.get("poses") is not None else None
            values = []
            try:
                if poses is None:
                    self.pose = None
                    values.append(self.cost(fn(*args), name, None))
                else:
                    for i in range(poses.shape[0]):
                        self.pose = poses[i]
                        values.append(self.cost(fn(*args), name, i))
            finally:
                self.pose = None
            return {"ok": True, "values": values}, []
        if mode == "directive":
            self.directive = None
            fn(*args)
            return {"ok": True, "directive": self.directive}, []
        if mode == "mask":
            np = self.np
            shape = tuple(args[0].shape)
            out = fn(*args)
            if not isinstance(out, np.ndarray):
                raise _UserError(
                    f"{name} returned {type(out).__name__}; it must return a numpy array of shape {shape}"
                )
            if out.shape != shape:
                raise _UserError(
                    f"{name} returned an array of shape {out.shape}; the mask must have shape {shape}"
                )
            if out.dtype.kind not in "biuf":
                raise _UserError(
                    f"{name} returned an array of dtype {out.dtype}; use bool or a number type"
                )
            mask = np.ascontiguousarray(out != 0, dtype=np.uint8)
            return {"ok": True, "nbytes": int(mask.nbytes)}, [mask.tobytes()]
        raise _UserError(f"unknown mode {mode!r}")


def _isolate_fds() -> None:
    """Keep the protocol on fd 0 (in) and a private duplicate of fd 1 (out); fds 1 and 2 go to
    /dev/null so that nothing written by C code can corrupt the channel."""
    global _OUT
    out = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)
    os.close(devnull)
    _OUT = out
    os.closerange(max(out, 2) + 1, 4096)
    if out != 3:
        os.dup2(out, 3)
        os.close(out)
        _OUT = 3
    sys.stdout = sys.stderr = open(os.devnull, "w")  # noqa: SIM115 - lives as long as the process


def _apply_limits(limits: dict[str, Any]) -> None:
    memory = int(limits["memory_mb"]) * 1024 * 1024
    resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    resource.setrlimit(resource.RLIMIT_FSIZE, (0, 0))
    with contextlib.suppress(ValueError, OSError):
        resource.setrlimit(resource.RLIMIT_NPROC, (0, 0))
    usage = resource.getrusage(resource.RUSAGE_SELF)
    hard = int(math.ceil(usage.ru_utime + usage.ru_stime + float(limits["session_cpu_s"])))
    resource.setrlimit(resource.RLIMIT_CPU, (hard, hard))
    resource.setrlimit(resource.RLIMIT_NOFILE, (4, 4))
    sys.setrecursionlimit(int(limits.get("recursion", 400)))


class _JailError(Exception):
    """The jail could not be entered: no model code may run."""


def _build_filter(spec: dict[str, Any]) -> Any:
    """The seccomp filter of :mod:`geomanip.sandbox.jail`, built (not loaded) while the file
    system can still be read. Every call not listed kills the process."""
    import ctypes.util

    # pyseccomp resolves its libraries with ctypes.util.find_library, which runs `ldconfig -p`
    # in a shell; name the two sonames directly (the dynamic linker finds them).
    real_find = ctypes.util.find_library
    sonames = {"c": "libc.so.6", "seccomp": "libseccomp.so.2"}
    ctypes.util.find_library = lambda name: sonames.get(name) or real_find(name)
    try:
        import pyseccomp
    except (ImportError, OSError, AttributeError) as exc:
        raise _JailError(f"pyseccomp/libseccomp.so.2 could not be loaded: {exc}") from None
    finally:
        ctypes.util.find_library = real_find
    flt = pyseccomp.SyscallFilter(pyseccomp.KILL_PROCESS)
    flt.set_attr(pyseccomp.Attr.CTL_NNP, 1)
    flt.set_attr(pyseccomp.Attr.CTL_TSYNC, 1)
    # SECCOMP_FILTER_FLAG_SPEC_ALLOW: without it the kernel forces the speculative-store-bypass
    # mitigation on the worker, which halves numpy's speed; it guards a process's secrets from
    # code running in that same process, and the worker holds none the code may not read.
    with contextlib.suppress(OSError, AttributeError):
        flt.set_attr(pyseccomp.Attr.CTL_SSB, 1)

    def add(action: int, name: str, *args: Any) -> None:
        # OSError: not a system call of this architecture (open/stat on aarch64)
        with contextlib.suppress(OSError):
            flt.add_rule(action, name, *args)

    for name in spec["allow"]:
        add(pyseccomp.ALLOW, name)
    for name in spec["eperm"]:
        add(pyseccomp.ERRNO(errno.EPERM), name)
    for name in spec["self_only"]:
        add(pyseccomp.ALLOW, name, pyseccomp.Arg(0, pyseccomp.EQ, 0))
    return flt


def _clear_capabilities() -> None:
    """capset(2) to empty effective, permitted and inheritable sets (dropping the uid clears
    the first two; the inheritable set bwrap gave would stay)."""
    import ctypes

    class Header(ctypes.Structure):
        _fields_ = [("version", ctypes.c_uint32), ("pid", ctypes.c_int)]

    class Data(ctypes.Structure):
        _fields_ = [(n, ctypes.c_uint32) for n in ("effective", "permitted", "inheritable")]

    libc = ctypes.CDLL(None, use_errno=True)
    header = Header(0x20080522, 0)  # _LINUX_CAPABILITY_VERSION_3: two 32-bit words
    data = (Data * 2)()
    if libc.capset(ctypes.byref(header), data) != 0:
        raise _JailError(f"clearing capabilities failed: errno {ctypes.get_errno()}")


def _enter_jail(spec: dict[str, Any], flt: Any) -> None:
    """chroot into the empty jail directory, drop to an unprivileged uid/gid, load the seccomp
    filter (it sets no_new_privs), then check that the jail holds."""
    try:
        os.chroot(spec["root"])
        os.chdir("/")
    except OSError as exc:
        raise _JailError(f"chroot into the empty jail directory failed: {exc}") from None
    if os.geteuid() == 0 or os.getuid() == 0:
        try:
            os.setgroups([])
            os.setresgid(spec["gid"], spec["gid"], spec["gid"])
            os.setresuid(spec["uid"], spec["uid"], spec["uid"])
        except OSError as exc:
            raise _JailError(f"dropping to uid {spec['uid']} failed: {exc}") from None
    if 0 in os.getresuid() or 0 in os.getresgid():
        raise _JailError(f"the worker still has root ids {os.getresuid()}/{os.getresgid()}")
    try:
        os.setuid(0)
    except OSError:
        pass  # EPERM; EINVAL in a user namespace where uid 0 is not even mapped
    else:
        raise _JailError("the worker could become root again after dropping its uid")
    _clear_capabilities()
    try:
        flt.load()
    except OSError as exc:
        raise _JailError(f"loading the seccomp filter failed: {exc}") from None
    try:
        fd = os.open("/", os.O_RDONLY)
    except PermissionError:
        return
    os.close(fd)
    raise _JailError("the seccomp filter did not take effect (an open succeeded)")


def main() -> int:
    try:
        init, payload = _receive()
    except EOFError:
        return 0
    try:
        worker = _Worker(init, payload)
        jail = init.get("jail")
        seccomp_filter = _build_filter(jail) if jail is not None else None
        _isolate_fds()
        _apply_limits(init["limits"])
        if jail is not None:
            _enter_jail(jail, seccomp_filter)
        worker.load(init["source"], list(init["functions"]))
        _send({"ok": True, "functions": list(worker.functions)})
    except BaseException as exc:  # noqa: BLE001
        _send(
            {
                "ok": False,
                "error": _describe(exc, "loading the code", init.get("limits", {"memory_mb": "?"})),
            }
        )
        return 1
    while True:
        try:
            header, payload = _receive()
        except EOFError:
            return 0
        if header.get("op") == "close":
            return 0
        try:
            reply, out = worker.call(header, payload)
        except BaseException as exc:  # noqa: BLE001
            reply, out = (
                {"ok": False, "error": _describe(exc, header.get("name", "?"), worker.limits)},
                [],
            )
        worker.directive = None
        _send(reply, out)


if __name__ == "__main__":
    sys.exit(main())
