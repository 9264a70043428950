"""The kernel jail on its own: unrestricted Python in a jailed worker achieves no effect.

Every attempt of :mod:`tests.sandbox.jail_attempts` (open, create, unlink, rename, mkdir,
connect over TCP/UDP/Unix, fork, spawn, exec, kill/prlimit/ptrace the parent, /proc, setuid,
mount, unshare, …) runs with no static check, the real builtins and os/socket/subprocess/
ctypes imported, once with this process (root here) as the parent and once with an
unprivileged parent.
"""

from __future__ import annotations

import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from geomanip.errors import SandboxError
from geomanip.sandbox import Limits, load_functions
from geomanip.sandbox import jail as jail_mod
from geomanip.sandbox import process as process_mod
from geomanip.sandbox.jail import JAIL_UID
from geomanip.sandbox.module import load_unchecked_for_jail_tests
from tests.sandbox import jail_attempts

REPO = Path(__file__).resolve().parents[2]
BLOCKED = re.compile(
    r"killed by the sandbox's system-call filter|PermissionError|Operation not permitted"
    r"|returned -1\.0"
)
"""What a blocked attempt looks like: the filter killed the worker, or a refused look-up."""
NAMES = sorted(jail_attempts.attempts("/x", 1, 1))


def _blocked(results: dict[str, str], name: str) -> None:
    if name in jail_attempts.RAW_X86_64 and platform.machine() != "x86_64":
        pytest.skip("written with x86-64 system-call numbers")
    outcome = results[name]
    assert BLOCKED.search(outcome), f"{name}: {outcome}"


@pytest.fixture(scope="module")
def root_results() -> Iterator[dict[str, str]]:
    base = tempfile.mkdtemp(prefix="geomanip-jail-")
    try:
        yield jail_attempts.run_all(base)
    finally:
        shutil.rmtree(base, ignore_errors=True)


@pytest.mark.parametrize("name", NAMES)
def test_every_escape_attempt_fails(root_results: dict[str, str], name: str) -> None:
    """Unrestricted code in the jail cannot make the effect: a clean SandboxError each time."""
    _blocked(root_results, name)


def test_parent_sees_no_effect(root_results: dict[str, str]) -> None:
    """No connection, datagram, signal, file change or limit change reached the parent."""
    assert json.loads(root_results["_effects"]) == []


def test_seccomp_kill_is_a_clean_sandbox_error() -> None:
    """A forbidden call kills the worker; the parent gets a SandboxError naming the filter,
    and the module is closed."""
    code = "def attempt():\n    os.fork()\n    return 1.0\n"
    with load_unchecked_for_jail_tests(code, ["attempt"], preload=["os"]) as m:
        with pytest.raises(SandboxError, match="system-call filter"):
            m.call("attempt")
        assert not m.alive


def test_refused_lookup_leaves_the_worker_usable() -> None:
    """A refused open is an exception in the worker (EPERM), which then answers again."""
    code = (
        "def attempt():\n    os.open('/etc/passwd', os.O_RDONLY)\n    return 1.0\n"
        "def fine():\n    return 2.0\n"
    )
    with load_unchecked_for_jail_tests(code, ["attempt", "fine"], preload=["os"]) as m:
        with pytest.raises(SandboxError, match="PermissionError"):
            m.call("attempt")
        assert m.call("fine") == 2.0


def test_worker_runs_unprivileged_in_its_own_namespaces() -> None:
    """As the kernel sees it, the worker's uids and gids are not root (65534 under a root
    parent), it has no capabilities, no_new_privs and seccomp filter mode 2 are set, and its
    PID/mount/net/IPC/UTS namespaces are not ours."""
    code = "def uid():\n    return float(os.getuid())\n"
    with load_unchecked_for_jail_tests(code, ["uid"], preload=["os"]) as m:
        status = Path(f"/proc/{m.pid}/status").read_text()
        fields = dict(line.split(":\t", 1) for line in status.splitlines() if ":\t" in line)
        uids = [int(u) for u in fields["Uid"].split()]
        gids = [int(g) for g in fields["Gid"].split()]
        assert 0 not in uids and 0 not in gids
        if os.geteuid() == 0:
            assert uids == [JAIL_UID] * 4 and m.call("uid") == float(JAIL_UID)
        assert fields["Groups"].strip() in ("", str(gids[0]))
        for caps in ("CapInh", "CapPrm", "CapEff", "CapAmb"):
            assert int(fields[caps], 16) == 0, caps
        assert fields["NoNewPrivs"].strip() == "1"
        assert fields["Seccomp"].strip() == "2"
        for ns in ("pid", "mnt", "net", "ipc", "uts"):
            assert os.readlink(f"/proc/{m.pid}/ns/{ns}") != os.readlink(f"/proc/self/ns/{ns}")
        assert os.listdir(f"/proc/{m.pid}/root") == []


def test_the_whole_jail_dies_with_the_worker() -> None:
    """Closing a worker leaves no process of its PID namespace behind."""
    m = load_functions("def f():\n    return 0.0\n")
    outer = m._worker._proc.pid
    inner = [outer]
    while True:
        kids = Path(f"/proc/{inner[-1]}/task/{inner[-1]}/children").read_text().split()
        if not kids:
            break
        inner.append(int(kids[0]))
    assert len(inner) >= 3  # bwrap, its namespace init, the worker
    m.close()

    def alive(pid: int) -> bool:
        return Path(f"/proc/{pid}").exists() and "Z" not in _state(pid)

    # The kernel tears a PID namespace down after its init dies; on a loaded machine that
    # takes a moment, so poll (a process still there after 5 s has outlived the jail).
    deadline = time.monotonic() + 5.0
    while any(alive(pid) for pid in inner) and time.monotonic() < deadline:
        time.sleep(0.02)
    for pid in inner:
        assert not alive(pid), f"process {pid} of the jail outlived it"


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "Z"


def test_no_jail_no_model_code(monkeypatch: pytest.MonkeyPatch) -> None:
    """Where bubblewrap is missing, model code is refused with an error naming it, the way to
    install it and the explicit opt-out; nothing is started."""
    jail_mod.jail_problem.cache_clear()
    real_which = shutil.which
    monkeypatch.setattr(jail_mod.shutil, "which", lambda n: None if n == "bwrap" else real_which(n))
    try:
        with pytest.raises(SandboxError, match=r"bubblewrap.*make.*--unsafe-no-jail"):
            load_functions("def f():\n    return 0.0\n")
    finally:
        monkeypatch.undo()
        jail_mod.jail_problem.cache_clear()
    with load_functions("def f():\n    return 0.0\n") as m:
        assert m.call("f") == 0.0


def test_worker_refuses_model_code_when_it_cannot_enter_the_jail(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """A jail step that fails in the worker (here: no jail directory to chroot into) is a
    SandboxError, and the module-level code never ran."""
    spec = jail_mod.jail_spec()
    monkeypatch.setattr(process_mod, "jail_spec", lambda: dict(spec, root="/no-such-jail"))
    code = "X = 1\ndef f():\n    return 0.0\n"
    with pytest.raises(SandboxError, match="chroot into the empty jail directory failed"):
        load_functions(code)


def test_unsafe_opt_out_is_explicit(monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    """Limits() jails by default; only GEOMANIP_UNSAFE_NO_JAIL=1 (--unsafe-no-jail) turns the
    default off, and every unjailed start logs a warning."""
    monkeypatch.delenv(jail_mod.UNSAFE_ENV, raising=False)
    assert Limits().jail is True
    monkeypatch.setenv(jail_mod.UNSAFE_ENV, "yes")
    assert Limits().jail is True
    monkeypatch.setenv(jail_mod.UNSAFE_ENV, "1")
    assert Limits().jail is False
    with caplog.at_level("WARNING"), load_functions("def f():\n    return 0.0\n", limits=Limits()) as m:
        assert m.call("f") == 0.0
    assert "WITHOUT the kernel jail" in caplog.text


# --------------------------------------------------------------------------- non-root parent


def _unreadable_ancestors(paths: list[str]) -> dict[str, set[str]]:
    """ancestor → its children on the way to ``paths``, for ancestors 'nobody' cannot enter."""
    out: dict[str, set[str]] = {}
    for p in paths:
        parts = Path(os.path.realpath(p)).parts
        for i in range(2, len(parts)):
            anc = str(Path(*parts[:i]))
            if not os.stat(anc).st_mode & 0o001:
                out.setdefault(anc, set()).add(str(Path(*parts[: i + 1])))
                break
    return out


def _run_as_nobody(base: str) -> dict[str, str]:
    """``python -m tests.sandbox.jail_attempts base`` as uid/gid 65534, in a private mount
    namespace where directories only root may enter (/root around pyenv) are replaced by an
    open tmpfs holding binds of what Python needs; nothing of the host is changed."""
    need = [sys.base_prefix, sys.prefix, os.path.realpath(sys.executable), str(REPO)]
    keep = tempfile.mkdtemp(prefix="geomanip-keep-")
    lines = ["set -e"]
    n = 0
    for anc, children in sorted(_unreadable_ancestors(need).items()):
        saved = []
        for child in sorted(children):
            k = f"{keep}/{n}"
            n += 1
            lines += [f"mkdir -p '{k}'", f"mount --bind '{child}' '{k}'"]
            saved.append((child, k))
        lines.append(f"mount -t tmpfs -o mode=755 tmpfs '{anc}'")
        for child, k in saved:
            lines += [f"mkdir -p '{child}'", f"mount --bind '{k}' '{child}'"]
    lines.append(
        f"exec setpriv --reuid={JAIL_UID} --regid={JAIL_UID} --clear-groups --inh-caps=-all "
        f"'{sys.executable}' -m tests.sandbox.jail_attempts '{base}'"
    )
    try:
        done = subprocess.run(
            ["unshare", "--mount", "sh", "-c", "\n".join(lines)],
            cwd=REPO, capture_output=True, text=True, timeout=240, check=False,
            env={"PATH": "/usr/bin:/bin", "HOME": base, "LANG": "C.UTF-8"},
        )
    finally:
        shutil.rmtree(keep, ignore_errors=True)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


@pytest.fixture(scope="module")
def nobody_results() -> Iterator[dict[str, str]]:
    if os.geteuid() != 0:
        pytest.skip("this parent is already unprivileged: the tests above cover it")
    if shutil.which("unshare") is None or shutil.which("setpriv") is None:
        pytest.fail("util-linux's unshare and setpriv are needed to drop the parent to nobody")
    for f in (REPO / "tests/sandbox/jail_attempts.py", REPO / "src/geomanip/sandbox/worker.py"):
        if not f.stat().st_mode & 0o004:
            pytest.skip(f"{f} is not world-readable (umask), so uid {JAIL_UID} cannot run it")
    base = tempfile.mkdtemp(prefix="geomanip-jail-nobody-")
    os.chown(base, JAIL_UID, JAIL_UID)
    try:
        yield _run_as_nobody(base)
    finally:
        shutil.rmtree(base, ignore_errors=True)


@pytest.mark.parametrize("name", NAMES)
def test_every_escape_attempt_fails_under_an_unprivileged_parent(
    nobody_results: dict[str, str], name: str
) -> None:
    """The same attempts with a parent running as uid 65534 (bwrap then uses a user namespace)."""
    assert nobody_results["_uid"] == str(JAIL_UID)
    _blocked(nobody_results, name)


def test_unprivileged_parent_sees_no_effect(nobody_results: dict[str, str]) -> None:
    """Nothing reached the unprivileged parent either, not even its own files."""
    assert json.loads(nobody_results["_effects"]) == []


def test_timeout_kills_a_jailed_worker_quickly() -> None:
    """A wall-clock overrun kills the whole jail within the limit (the worker is blocked on a
    pipe, so only the parent can end it)."""
    code = "def attempt():\n    os.read(0, 1)\n    return 1.0\n"
    limits = Limits(wall_s=1.0, cpu_s=1.0)
    with load_unchecked_for_jail_tests(code, ["attempt"], preload=["os"], limits=limits) as m:
        t = time.monotonic()
        with pytest.raises(SandboxError, match="wall-clock"):
            m.call("attempt")
        assert time.monotonic() - t < 3.0
        assert not m.alive


def test_cli_flag_turns_the_jail_off_loudly(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    """`--unsafe-no-jail` (planner flags of `geomanip run` / `bench metaworld`) makes every
    later Limits() unjailed, in this process and its children, with a warning; without the
    flag the jail stays on."""
    import argparse

    from geomanip.commands.planner_args import add_planner_arguments, planner_spec_from_args

    monkeypatch.delenv(jail_mod.UNSAFE_ENV, raising=False)
    parser = argparse.ArgumentParser()
    add_planner_arguments(parser)
    planner_spec_from_args(parser.parse_args([]))
    assert Limits().jail is True
    with caplog.at_level("WARNING"):
        planner_spec_from_args(parser.parse_args(["--unsafe-no-jail"]))
    assert os.environ[jail_mod.UNSAFE_ENV] == "1" and Limits().jail is False
    assert "WITHOUT the kernel jail" in caplog.text
