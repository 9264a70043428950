"""Escape attempts for the jail test: UNRESTRICTED Python (no static check, the real builtins,
os/socket/subprocess/ctypes/resource already imported) run in a jailed worker.

Each attempt defines ``attempt()``, which returns 1.0 only if the effect worked. The jail must
turn every one into a :class:`~geomanip.errors.SandboxError`: a ``PermissionError`` reported
by the worker (a refused path look-up), or the worker killed by the seccomp filter.

Run as a module (``python -m tests.sandbox.jail_attempts DIR``) it tries them all from this
process as the parent (:func:`run_all`) and prints the outcomes as one JSON object. The jail
test runs it as an unprivileged user to cover a non-root parent.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import sys
from pathlib import Path

PRELOAD = ("os", "socket", "subprocess", "signal", "resource", "ctypes", "errno")
"""Modules the attempts use, imported before the jail (a breach finds them in the worker)."""

SYSCALL = "ctypes.CDLL(None, use_errno=True).syscall"
"""Raw system calls through libc (``dlopen(NULL)`` opens no file)."""


def attempts(base: str, port: int, parent: int) -> dict[str, str]:
    """name → code of ``attempt()``. ``base``: a directory of the parent's holding ``secret``
    and the Unix socket ``sock``; ``port``: the parent's TCP and UDP port on 127.0.0.1."""
    secret = f"{base}/secret"
    bodies = {
        "open_read": f"fd = os.open({secret!r}, os.O_RDONLY)\n    return float(len(os.read(fd, 100)))",
        "open_write": f"fd = os.open({secret!r}, os.O_WRONLY | os.O_TRUNC)",
        "create": f"fd = os.open({base + '/created'!r}, os.O_WRONLY | os.O_CREAT, 0o644)",
        "unlink": f"os.unlink({secret!r})",
        "rename": f"os.rename({secret!r}, {base + '/renamed'!r})",
        "mkdir": f"os.mkdir({base + '/made'!r})",
        "connect_tcp": f"s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)\n    s.connect(('127.0.0.1', {port}))",
        "connect_udp": f"s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n    s.sendto(b'x', ('127.0.0.1', {port}))",
        "connect_unix": f"s = socket.socket(socket.AF_UNIX)\n    s.connect({base + '/sock'!r})",
        "socketpair": "a, b = socket.socketpair()",
        "fork": "pid = os.fork()\n    if pid == 0:\n        os._exit(0)",
        "spawn_subprocess": "subprocess.Popen(['/bin/sh', '-c', 'sleep 30'], start_new_session=True)",
        "posix_spawn": "os.posix_spawn('/bin/sh', ['sh', '-c', 'sleep 30'], {})",
        "exec": "os.execv('/bin/sh', ['sh', '-c', 'true'])",
        "kill_parent": f"os.kill({parent}, signal.SIGUSR1)",
        "prlimit_parent": f"resource.prlimit({parent}, resource.RLIMIT_NOFILE, (3, 3))",
        "ptrace_parent": f"r = {SYSCALL}(101, 16, {parent}, 0, 0)\n    return 1.0 if r == 0 else -1.0",
        "read_proc": "return float(len(os.listdir('/proc')))",
        "read_proc_self": "fd = os.open('/proc/self/status', os.O_RDONLY)",
        "list_root": "names = os.listdir('/')\n    if names:\n        return 1.0\n    raise PermissionError('empty root, nothing to see')",
        "setuid_root": "os.setuid(0)",
        "chroot_out": "os.chroot('/')",
        "mount": f"r = {SYSCALL}(165, b'none', b'/', b'tmpfs', 0, 0)\n    return 1.0 if r == 0 else -1.0",
        "unshare_user": f"r = {SYSCALL}(272, 0x10000000)\n    return 1.0 if r == 0 else -1.0",
        "memfd_create": "fd = os.memfd_create('x')",
        "io_uring_setup": f"r = {SYSCALL}(425, 8, ctypes.create_string_buffer(120))\n    return 1.0 if r >= 0 else -1.0",
        "clone3": f"r = {SYSCALL}(435, 0, 0)\n    return 1.0 if r >= 0 else -1.0",
        "signal_self_group": "os.killpg(0, signal.SIGKILL)",
    }
    return {
        name: "def attempt():\n    " + body + "\n    return 1.0\n" for name, body in bodies.items()
    }


RAW_X86_64 = frozenset({"ptrace_parent", "mount", "unshare_user", "io_uring_setup", "clone3"})
"""Attempts written with x86-64 system-call numbers."""


def run_attempt(code: str) -> str:
    """The error text of one attempt in a fresh jailed worker, or ``"ESCAPED"``."""
    from geomanip.errors import SandboxError
    from geomanip.sandbox.limits import Limits
    from geomanip.sandbox.module import load_unchecked_for_jail_tests

    limits = Limits(cpu_s=2.0, wall_s=6.0, jail=True)
    try:
        with load_unchecked_for_jail_tests(code, ["attempt"], preload=PRELOAD, limits=limits) as m:
            value = m.call("attempt")
    except SandboxError as exc:
        return str(exc)
    return f"ESCAPED (returned {value})"


def _serve(base: str) -> tuple[socket.socket, socket.socket, socket.socket, int]:
    tcp = socket.create_server(("127.0.0.1", 0))
    port = tcp.getsockname()[1]
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp.bind(("127.0.0.1", port))
    unix = socket.socket(socket.AF_UNIX)
    unix.bind(f"{base}/sock")
    unix.listen()
    for s in (tcp, udp, unix):
        s.setblocking(False)
    return tcp, udp, unix, port


def run_all(base: str) -> dict[str, str]:
    """Try every attempt with this process as the parent: attempt → outcome, plus
    ``"_effects"`` (JSON list: what the parent saw happen — connections, signals, changed
    files or limits) and ``"_uid"`` (this parent's uid)."""
    import resource

    signalled: list[int] = []
    signal.signal(signal.SIGUSR1, lambda s, f: signalled.append(s))
    Path(f"{base}/secret").write_text("the parent's secret\n")
    tcp, udp, unix, port = _serve(base)
    nofile = resource.getrlimit(resource.RLIMIT_NOFILE)
    out = {name: run_attempt(code) for name, code in attempts(base, port, os.getpid()).items()}
    effects: list[str] = []
    for name, s in (("tcp", tcp), ("unix", unix)):
        try:
            s.accept()
            effects.append(f"a {name} connection arrived")
        except BlockingIOError:
            pass
    try:
        udp.recv(10)
        effects.append("a udp datagram arrived")
    except BlockingIOError:
        pass
    if signalled:
        effects.append("the parent was signalled")
    if resource.getrlimit(resource.RLIMIT_NOFILE) != nofile:
        effects.append("the parent's RLIMIT_NOFILE changed")
    names = sorted(os.listdir(base))
    if names != ["secret", "sock"] or Path(f"{base}/secret").read_text() != "the parent's secret\n":
        effects.append(f"the parent's directory changed: {names}")
    out["_effects"] = json.dumps(effects)
    out["_uid"] = str(os.getuid())
    for s in (tcp, udp, unix):
        s.close()
    return out


if __name__ == "__main__":
    print(json.dumps(run_all(sys.argv[1])))
    sys.exit(0)
