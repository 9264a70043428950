"""The kernel-enforced jail around each sandbox worker: namespaces, an unprivileged uid, seccomp.

The static check (:mod:`geomanip.sandbox.check`) is the first wall; numpy hands out
memory-unsafe operations, so the worker is designed as if model code ran as arbitrary native
code inside it. The last wall is the kernel's:

1. **bubblewrap** (``bwrap``, Debian's ``bubblewrap``) starts the worker in fresh PID, mount,
   network, IPC, UTS (and, where available, cgroup) namespaces, in its own session, killed
   with its parent (``--die-with-parent``). Its file system is an empty tmpfs holding only
   read-only binds of the system libraries, the Python installation, the virtual environment
   and the worker script; no ``/proc``, no ``/home``, no ``/tmp`` of the host, a minimal
   ``/dev``. When the PID namespace's init dies, the kernel kills every process in it.
2. After the worker has imported numpy (and cv2) and set up its pipes, and before it reads the
   first line of model code, it ``chroot``\\ s into an empty directory, drops to an
   unprivileged uid/gid (:data:`JAIL_UID`/:data:`JAIL_GID`, ``setgroups([])``; never root,
   also when the parent is root: a root parent starts bwrap without a user namespace, so the
   uid the kernel sees is really 65534), sets ``no_new_privs`` and installs a **seccomp-bpf**
   allow-list through libseccomp (``pyseccomp``): :data:`ALLOWED_SYSCALLS` pass,
   :data:`EPERM_SYSCALLS` (path look-ups, so that Python's own ``linecache`` and a lazy
   import fail as exceptions) return ``EPERM``, ``prlimit64`` passes only for the worker
   itself (pid 0), and every other call — open, create, delete, rename, connect, socket, fork,
   clone, exec, kill, ptrace, prctl, mount, setuid … — **kills the worker** (SIGSYS), which
   the parent reports as a :class:`~geomanip.errors.SandboxError`.

A non-root parent starts bwrap with a user namespace (``--unshare-user``); the worker then
already runs as that unprivileged uid and has nothing to drop.

Where any part is missing (no ``bwrap``, no ``pyseccomp``/``libseccomp.so.2``, namespaces
refused by the kernel), model code is refused with a :class:`SandboxError` naming what is
missing. ``Limits(jail=False)`` — or ``--unsafe-no-jail`` on the command line, which sets
:data:`UNSAFE_ENV` for this process and its children — runs workers without the jail, with a
warning at every start.
"""

from __future__ import annotations

import functools
import importlib.util
import logging
import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from geomanip.errors import SandboxError

log = logging.getLogger(__name__)

JAIL_UID = 65534
"""The uid a worker started by a root parent drops to (``nobody``)."""
JAIL_GID = 65534
"""The gid a worker started by a root parent drops to (``nogroup``)."""
JAIL_ROOT = "/jail"
"""The empty directory inside the mount namespace the worker ``chroot``\\ s into."""
UNSAFE_ENV = "GEOMANIP_UNSAFE_NO_JAIL"
"""Environment variable that, set to ``1``, makes ``Limits().jail`` default to False."""
INSTALL_HINT = (
    "run `make` (it installs Debian's bubblewrap and libseccomp2 through "
    "scripts/ensure-system-packages.sh and pyseccomp into .venv)"
)

ALLOWED_SYSCALLS: tuple[str, ...] = (
    # I/O on the descriptors the worker already holds (fd 0 requests, fd 3 replies, /dev/null)
    "read", "write", "close",
    # memory (mbind: OpenBLAS places its buffers)
    "mmap", "munmap", "mprotect", "mremap", "brk", "madvise", "mbind",
    # the per-request CPU limit reads the worker's own usage (prlimit64: see SELF_ONLY_SYSCALLS)
    "getrusage",
    # locks, time
    "futex", "clock_gettime", "nanosleep", "clock_nanosleep",
    # signals delivered to the worker itself and their return
    "rt_sigreturn", "rt_sigaction", "rt_sigprocmask",
    # identity look-ups of the worker itself
    "getpid", "gettid", "getuid", "geteuid", "getgid", "getegid", "getresuid", "getresgid",
    # ending
    "exit", "exit_group",
)
"""System calls the jailed worker may make, with any arguments. Traced with strace through the
sandbox, cost-code, mask, code-term and VLM-mask tests and ``geomanip bench sandbox``: after
the jail the worker made only read, write, close, brk, mmap, munmap, madvise, mbind,
getrusage, prlimit64 (own), rt_sigaction, exit_group, and openat/newfstatat (refused, EPERM);
the rest are the glibc/CPython calls of the same families (mprotect/mremap for realloc,
futex, clocks, signal return, identity). None of them opens, creates, deletes, connects,
spawns, forks, execs, signals another process or changes any process's limits."""

EPERM_SYSCALLS: tuple[str, ...] = (
    "open", "openat", "openat2", "creat", "stat", "lstat", "newfstatat", "statx", "access",
    "faccessat", "faccessat2", "readlink", "readlinkat", "getdents64",
)
"""Path look-ups refused with EPERM instead of a kill: Python itself makes them (``linecache``
when describing an exception, a lazy import inside numpy), and the worker must survive to
report the error. The worker is chrooted into an empty directory, so there is nothing to find."""

SELF_ONLY_SYSCALLS: tuple[str, ...] = ("prlimit64",)
"""Allowed only with pid 0 (the worker itself): the worker arms its CPU limit per request."""


def unsafe_no_jail_requested() -> bool:
    """Whether this process was told to run workers without the jail (:data:`UNSAFE_ENV`)."""
    return os.environ.get(UNSAFE_ENV, "") == "1"


def allow_unjailed_workers() -> None:
    """Run every later sandbox worker of this process and its children without the jail
    (``--unsafe-no-jail``). Logs a warning: model code then has only the static check and the
    resource limits between it and this machine."""
    os.environ[UNSAFE_ENV] = "1"
    log.warning(
        "--unsafe-no-jail: model-written code will run WITHOUT the kernel jail (no namespaces, "
        "no seccomp filter, no uid drop); code that defeats the static check can then read, "
        "write and delete your files and reach your network"
    )


def _bind_roots() -> list[str]:
    """Host directories the worker needs, read-only: the interpreter, its libraries, the
    environment, the worker script (not ``sys.path``: a test runner puts the repository there).
    Nested paths are folded into their parents."""
    wanted = {
        sys.prefix, sys.base_prefix, sys.exec_prefix, sys.base_exec_prefix,
        str(Path(sys.executable).parent), str(Path(os.path.realpath(sys.executable)).parent),
        str(Path(__file__).resolve().parent),
    }
    roots = sorted({os.path.realpath(p) for p in wanted} | wanted)
    out: list[str] = []
    for p in roots:
        if not os.path.exists(p) or p == "/":
            continue
        if any(p == q or p.startswith(q.rstrip("/") + "/") for q in out):
            continue
        out.append(p)
    return out


def bwrap_prefix(root_parent: bool | None = None, binds: Sequence[str | Path] = ()) -> list[str]:
    """The ``bwrap`` command line that a worker command follows.

    Args:
        binds: further host paths the worker needs read-only (the worker script's folder).
        root_parent: whether this process is root (default: ``os.geteuid() == 0``). A root
            parent keeps CAP_SETUID/CAP_SETGID/CAP_SYS_CHROOT for the worker to drop to
            :data:`JAIL_UID` (no user namespace, so that uid is real); any other parent gets a
            user namespace and keeps only CAP_SYS_CHROOT inside it.
    """
    exe = shutil.which("bwrap")
    if exe is None:
        raise SandboxError(f"the sandbox jail needs bubblewrap (`bwrap`), not found; {INSTALL_HINT}")
    root = os.geteuid() == 0 if root_parent is None else root_parent
    cmd = [
        exe, "--unshare-pid", "--unshare-net", "--unshare-ipc", "--unshare-uts",
        "--unshare-cgroup-try", "--die-with-parent", "--new-session", "--cap-drop", "ALL",
    ]
    if root:
        cmd += ["--cap-add", "CAP_SETUID", "--cap-add", "CAP_SETGID"]
    else:
        cmd += ["--unshare-user"]
    cmd += ["--cap-add", "CAP_SYS_CHROOT"]
    cmd += ["--ro-bind", "/usr", "/usr"]
    for top in ("/bin", "/sbin", "/lib", "/lib32", "/lib64", "/libx32"):
        if os.path.islink(top):
            cmd += ["--symlink", os.readlink(top), top]
        elif os.path.isdir(top):
            cmd += ["--ro-bind", top, top]
    cmd += ["--ro-bind-try", "/etc/ld.so.cache", "/etc/ld.so.cache"]
    for path in _bind_roots() + [os.path.realpath(b) for b in binds]:
        if path != "/usr" and not path.startswith("/usr/"):
            cmd += ["--ro-bind", path, path]
    cmd += ["--dev", "/dev", "--dir", JAIL_ROOT, "--chdir", JAIL_ROOT, "--"]
    return cmd


def jail_spec() -> dict[str, object]:
    """What the worker applies itself, as JSON-ready data (see :mod:`geomanip.sandbox.worker`)."""
    return {
        "uid": JAIL_UID,
        "gid": JAIL_GID,
        "root": JAIL_ROOT,
        "allow": list(ALLOWED_SYSCALLS),
        "eperm": list(EPERM_SYSCALLS),
        "self_only": list(SELF_ONLY_SYSCALLS),
    }


@functools.cache
def jail_problem() -> str | None:
    """Why the jail cannot be set up on this machine, or None when it can (probed once).

    Checks that ``bwrap`` exists and can create the namespaces, and that ``pyseccomp`` and
    libseccomp are present (the worker loads them; it also verifies the filter before any
    model code runs).
    """
    if not sys.platform.startswith("linux"):
        return f"the sandbox jail needs Linux (namespaces and seccomp), this is {sys.platform}"
    if importlib.util.find_spec("pyseccomp") is None:
        return f"the sandbox jail needs the Python package pyseccomp, not installed; {INSTALL_HINT}"
    try:
        import pyseccomp  # noqa: F401 - loads libseccomp.so.2
    except (OSError, ImportError, AttributeError) as exc:
        return f"the sandbox jail needs libseccomp.so.2 (Debian's libseccomp2): {exc}; {INSTALL_HINT}"
    try:
        cmd = bwrap_prefix()
    except SandboxError as exc:
        return str(exc)
    try:
        done = subprocess.run(
            [*cmd, sys.executable, "-I", "-S", "-c", "pass"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            timeout=20, check=False, cwd="/",
        )
    except (OSError, subprocess.SubprocessError) as exc:
        return f"bubblewrap could not start a jailed Python here: {exc}"
    if done.returncode != 0:
        err = done.stderr.decode("utf-8", "replace").strip()[:500]
        return (
            "bubblewrap could not create the worker's namespaces on this machine "
            f"(exit {done.returncode}: {err or 'no message'}); the kernel or a container may "
            "forbid unprivileged namespaces"
        )
    return None


def require_jail() -> None:
    """Raise :class:`SandboxError` naming what is missing when the jail cannot be set up."""
    problem = jail_problem()
    if problem is not None:
        raise SandboxError(
            f"model-written code is not run: {problem}. To run it anyway WITHOUT the kernel "
            "jail (only on a machine you do not mind losing), pass --unsafe-no-jail or "
            "Limits(jail=False)"
        )


def describe_exit(code: int) -> tuple[int | None, int | None]:
    """(signal, exit status) of a jailed worker from bwrap's exit status: bwrap exits with
    ``128 + N`` when the worker died of signal N (and is itself killed only by the parent)."""
    if code < 0:
        return -code, None
    if 128 < code < 128 + 65:
        return code - 128, None
    return None, code


def innermost_child(pid: int) -> int | None:
    """The deepest first descendant of ``pid`` (bwrap → its PID-namespace init → the worker),
    from ``/proc/<pid>/task/<pid>/children``; None when ``pid`` has no child (yet)."""
    found: int | None = None
    cur = pid
    for _ in range(8):
        try:
            text = Path(f"/proc/{cur}/task/{cur}/children").read_text()
        except OSError:
            break
        kids = text.split()
        if not kids:
            break
        cur = found = int(kids[0])
    return found


def kill_namespace(bwrap_pid: int) -> None:
    """SIGKILL the PID-namespace init under bwrap ``bwrap_pid``: the kernel then kills every
    process of the namespace, and bwrap exits once they are all gone (so waiting for bwrap
    waits for the worker). Through a pidfd, re-checked as bwrap's child, so a reused pid is
    never signalled."""
    try:
        kids = Path(f"/proc/{bwrap_pid}/task/{bwrap_pid}/children").read_text().split()
    except OSError:
        return
    for kid in kids:
        try:
            fd = os.pidfd_open(int(kid))
        except OSError:
            continue
        try:
            still = Path(f"/proc/{bwrap_pid}/task/{bwrap_pid}/children").read_text().split()
            if kid in still:
                signal.pidfd_send_signal(fd, signal.SIGKILL)
        except OSError:
            pass
        finally:
            os.close(fd)
