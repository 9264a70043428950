"""The parent's side of the worker boundary: start, talk to and kill one worker process.

Isolation of the worker (Linux):

* by default, the kernel jail of :mod:`geomanip.sandbox.jail`: bubblewrap's PID, mount,
  network, IPC and UTS namespaces (a file system of read-only system libraries, the Python
  installation and the environment, then a ``chroot`` into an empty directory), the worker
  killed with its parent; before model code runs, an unprivileged uid/gid (65534 when the
  parent is root), ``no_new_privs`` and a seccomp allow-list. Where the jail cannot be set up
  the worker is not started (:class:`~geomanip.errors.SandboxError` naming what is missing);
* a fresh interpreter, ``python -I -B worker.py``: isolated mode ignores ``PYTHON*`` variables,
  the user site directory and the caller's cwd; nothing of the parent's memory is inherited
  (no fork of the parent's state, no pickled objects);
* a minimal environment (``PATH``, one BLAS thread, ``HOME``/``TMPDIR`` = the jail's empty cwd);
* its own session and process group (``start_new_session``), so a timeout kills everything
  it might have started;
* only fds 0 (requests), 1/2 (→ /dev/null after start-up) and a private protocol fd are open
  (``close_fds``, then the worker closes the rest);
* the worker lowers its own limits before running model code: RLIMIT_AS (memory), RLIMIT_CPU
  (per request and per session), RLIMIT_NOFILE = 4 (no new files or sockets), RLIMIT_FSIZE = 0
  (no file writes), RLIMIT_NPROC = 0 (no fork or threads), RLIMIT_CORE = 0.

Without the jail (``Limits(jail=False)``, ``--unsafe-no-jail``): an empty read-only temporary
cwd, and a fresh network namespace when ``unshare -rn`` works — no file-system, PID or uid
isolation and no system-call filter.

Replies are parsed with hard limits (:mod:`geomanip.sandbox.reply`: size before parsing,
structure, number sizes, field types after) and raw bytes whose length the parent fixed in
advance; the parent never unpickles, imports or evaluates what the worker sends.
"""

from __future__ import annotations

import contextlib
import functools
import json
import logging
import os
import selectors
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
import weakref
from pathlib import Path
from typing import Any

from geomanip.errors import SandboxError
from geomanip.sandbox.jail import (
    bwrap_prefix,
    describe_exit,
    innermost_child,
    jail_spec,
    kill_namespace,
    require_jail,
)
from geomanip.sandbox.limits import Limits
from geomanip.sandbox.reply import parse_reply

log = logging.getLogger(__name__)

WORKER_SCRIPT = Path(__file__).with_name("worker.py")
"""The standalone script each worker runs."""
MAX_REPLY_HEADER = 64 * 1024
"""Largest JSON reply header accepted from a worker by default (bytes); a request that expects
more (a batch of many costs) raises it with ``max_reply``."""
MAX_REPLY_ITEMS = 4096
"""Most elements of any array in a reply by default (``max_items`` raises it)."""


@functools.cache
def network_namespace_available() -> bool:
    """Whether ``unshare -rn`` can start a process here (probed once)."""
    exe = shutil.which("unshare")
    if exe is None:
        return False
    try:
        done = subprocess.run(
            [exe, "-rn", "true"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            timeout=5,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return False
    return done.returncode == 0


def _kill_tree(proc: subprocess.Popen[bytes], jailed: bool) -> None:
    """SIGKILL the worker: in the jail its PID namespace first (bwrap then exits once every
    process in it is gone), then the process group of what this process started."""
    if proc.poll() is not None:
        return
    if jailed:
        kill_namespace(proc.pid)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=2)
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(proc.pid, signal.SIGKILL)


def _reap(proc: subprocess.Popen[bytes], cwd: str | None, jailed: bool) -> None:
    """Kill the worker's process group and remove its directory (close() or garbage collection)."""
    if proc.poll() is None:
        _kill_tree(proc, jailed)
        proc.wait()
    if cwd is not None:
        with contextlib.suppress(OSError):
            os.chmod(cwd, 0o755)
        shutil.rmtree(cwd, ignore_errors=True)


class WorkerProcess:
    """One running worker. Requests are strictly one at a time.

    Args:
        limits: resource limits; the wall-clock ones are enforced here.
    """

    def __init__(self, limits: Limits) -> None:
        self.limits = limits
        self.jailed = limits.jail
        cmd = [sys.executable, "-I", "-B", str(WORKER_SCRIPT)]
        self._cwd: str | None = None
        if self.jailed:
            require_jail()
            cmd = [*bwrap_prefix(binds=[WORKER_SCRIPT.parent]), *cmd]
            home, cwd = "/", "/"
        else:
            log.warning(
                "starting a sandbox worker WITHOUT the kernel jail (Limits.jail is False, "
                "--unsafe-no-jail): only the static check and resource limits hold"
            )
            self._cwd = cwd = home = tempfile.mkdtemp(prefix="geomanip-sandbox-")
            os.chmod(self._cwd, 0o555)
            if limits.network_namespace and network_namespace_available():
                exe = shutil.which("unshare")
                assert exe is not None
                cmd = [exe, "-rn", *cmd]
        env = {
            "PATH": "/usr/bin:/bin",
            "HOME": home,
            "TMPDIR": home,
            "LANG": "C.UTF-8",
            "OPENBLAS_NUM_THREADS": "1",
            "OMP_NUM_THREADS": "1",
            "MKL_NUM_THREADS": "1",
            "OPENCV_LOG_LEVEL": "SILENT",
        }
        try:
            self._proc = subprocess.Popen(
                cmd,
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                cwd=cwd,
                env=env,
                close_fds=True,
                start_new_session=True,
            )
        except OSError as exc:
            if self._cwd is not None:
                shutil.rmtree(self._cwd, ignore_errors=True)
            raise SandboxError(f"could not start the sandbox worker: {exc}") from exc
        assert self._proc.stdin is not None and self._proc.stdout is not None
        self._in = self._proc.stdin.fileno()
        self._out = self._proc.stdout.fileno()
        os.set_blocking(self._in, False)
        os.set_blocking(self._out, False)
        self._dead_reason: str | None = None
        self._worker_pid: int | None = None
        self._loaded = False
        self._lock = threading.Lock()
        self._finalizer = weakref.finalize(self, _reap, self._proc, self._cwd, self.jailed)
        log.debug("sandbox worker %d started", self._proc.pid)

    @property
    def pid(self) -> int:
        """The worker's process id (in the jail: the Python process inside bwrap's namespaces,
        as this process sees it; bwrap's own pid until the worker has started)."""
        if not self.jailed:
            return self._proc.pid
        if self._worker_pid is None and self._proc.poll() is None:
            inner = innermost_child(self._proc.pid)
            if inner is not None and self._loaded:
                self._worker_pid = inner
            return inner if inner is not None else self._proc.pid
        return self._worker_pid if self._worker_pid is not None else self._proc.pid

    def mark_loaded(self) -> None:
        """The worker answered its init request: its pid is final (it cannot fork)."""
        self._loaded = True

    @property
    def alive(self) -> bool:
        """Whether the worker can still take requests."""
        return self._dead_reason is None and self._proc.poll() is None

    # --- low level ---------------------------------------------------------------------------
    def _kill(self, reason: str) -> None:
        if self._dead_reason is None:
            self._dead_reason = reason
        _kill_tree(self._proc, self.jailed)
        try:
            self._proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait(timeout=5)

    def _death_reason(self, what: str) -> str:
        try:
            code = self._proc.wait(timeout=2)
        except subprocess.TimeoutExpired:
            self._kill(f"{what}: the worker stopped answering")
            return f"{what}: the worker stopped answering"
        sig, status = describe_exit(code) if self.jailed else (
            (-code, None) if code < 0 else (None, code)
        )
        if sig == signal.SIGSYS:
            return (
                f"{what} was killed by the sandbox's system-call filter: it tried an operation "
                "model code may never make (open a file or socket, start a process, signal, ...)"
            )
        if sig == signal.SIGXCPU:
            return f"{what} exceeded the CPU-time limit of {self.limits.cpu_s:g} s; the worker was killed"
        if sig == signal.SIGKILL:
            return (
                f"{what} was killed (out of memory, limit {self.limits.memory_mb} MiB, or past the "
                f"session's CPU budget of {self.limits.session_cpu_s:g} s)"
            )
        if sig is not None:
            try:
                name = signal.Signals(sig).name
            except ValueError:
                name = str(sig)
            return f"{what} crashed the worker (signal {name})"
        return f"{what}: the worker exited unexpectedly with status {status}"

    def _write_all(self, data: bytes, deadline: float, what: str) -> None:
        view = memoryview(data)
        with selectors.DefaultSelector() as sel:
            sel.register(self._in, selectors.EVENT_WRITE)
            while view:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise self._timeout(what)
                if not sel.select(remaining):
                    continue
                try:
                    n = os.write(self._in, view)
                except BlockingIOError:
                    continue
                except (BrokenPipeError, ConnectionResetError):
                    reason = self._death_reason(what)
                    self._kill(reason)
                    raise SandboxError(reason) from None
                view = view[n:]

    def _read_exact(self, n: int, deadline: float, what: str) -> bytes:
        chunks: list[bytes] = []
        with selectors.DefaultSelector() as sel:
            sel.register(self._out, selectors.EVENT_READ)
            while n > 0:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise self._timeout(what)
                if not sel.select(remaining):
                    continue
                try:
                    chunk = os.read(self._out, min(n, 1 << 20))
                except BlockingIOError:
                    continue
                if not chunk:
                    reason = self._death_reason(what)
                    self._kill(reason)
                    raise SandboxError(reason)
                chunks.append(chunk)
                n -= len(chunk)
        return b"".join(chunks)

    def _timeout(self, what: str) -> SandboxError:
        reason = f"{what} did not finish within the wall-clock limit; the worker was killed"
        self._kill(reason)
        return SandboxError(reason)

    def _protocol_error(self, what: str, detail: str) -> SandboxError:
        reason = f"{what}: the worker sent a malformed reply ({detail}); it was killed"
        self._kill(reason)
        return SandboxError(reason)

    # --- requests ----------------------------------------------------------------------------
    def request(
        self,
        header: dict[str, Any],
        payload: list[bytes],
        *,
        what: str,
        timeout_s: float,
        expect_payload: list[int] | None = None,
        max_reply: int = MAX_REPLY_HEADER,
        max_items: int = MAX_REPLY_ITEMS,
    ) -> tuple[dict[str, Any], list[bytes]]:
        """Send one request and wait for its reply.

        Args:
            header: JSON-ready request.
            payload: raw buffers that follow the header.
            what: how to name the request in errors ("stage_1_subgoal_constraint1").
            timeout_s: wall-clock limit for the whole exchange.
            expect_payload: byte lengths of the raw buffers a successful reply must carry
                (chosen by the caller, never by the worker).
            max_reply: largest reply header accepted (bytes), checked before it is read.
            max_items: most elements of any array in the reply.

        Returns:
            The reply header (a JSON object with ``ok`` true) and its raw buffers.

        Raises:
            SandboxError: the worker reported an error, timed out, died, or broke protocol.
        """
        with self._lock:
            return self._request(
                header, payload, what, timeout_s, expect_payload, max_reply, max_items
            )

    def _request(
        self,
        header: dict[str, Any],
        payload: list[bytes],
        what: str,
        timeout_s: float,
        expect_payload: list[int] | None,
        max_reply: int,
        max_items: int,
    ) -> tuple[dict[str, Any], list[bytes]]:
        if not self.alive:
            raise SandboxError(
                f"{what}: the sandbox worker is closed ({self._dead_reason or 'exited'})"
            )
        deadline = time.monotonic() + timeout_s
        header = dict(header, payload=[len(p) for p in payload])
        if header.get("op") == "init":
            # the jail is this class's to set, never the caller's to leave out
            header["jail"] = jail_spec() if self.jailed else None
        body = json.dumps(header, allow_nan=False).encode("utf-8")
        self._write_all(struct.pack(">I", len(body)) + body + b"".join(payload), deadline, what)

        (n,) = struct.unpack(">I", self._read_exact(4, deadline, what))
        if n > max_reply:
            raise self._protocol_error(what, f"header of {n} bytes, at most {max_reply}")
        raw = self._read_exact(n, deadline, what)
        try:
            reply = parse_reply(raw, max_items=max_items)
        except SandboxError as exc:
            raise self._protocol_error(what, str(exc)) from None
        sizes = reply.get("payload", [])
        wanted = (expect_payload or []) if reply["ok"] else []
        if sizes != wanted:
            raise self._protocol_error(what, f"payload sizes {sizes!r}, expected {wanted!r}")
        buffers = [self._read_exact(k, deadline, what) for k in wanted]
        if not reply["ok"]:
            error = reply.get("error")
            if not isinstance(error, str):
                raise self._protocol_error(what, "an error without a message")
            raise SandboxError(error[:2000])
        return reply, buffers

    def close(self) -> None:
        """Stop the worker (politely, then by force) and remove its directory."""
        if self._proc.poll() is None and self._dead_reason is None:
            try:
                os.set_blocking(self._in, True)
                body = json.dumps({"op": "close", "payload": []}).encode()
                os.write(self._in, struct.pack(">I", len(body)) + body)
            except OSError:
                pass
            with contextlib.suppress(subprocess.TimeoutExpired):
                self._proc.wait(timeout=1)
        self._kill("closed")
        for stream in (self._proc.stdin, self._proc.stdout):
            if stream is not None:
                with contextlib.suppress(OSError):
                    stream.close()
        self._finalizer()
