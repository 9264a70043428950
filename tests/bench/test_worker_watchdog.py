"""A benchmark's worker processes end when the benchmark is killed (no orphans keep an
environment's memory and CPU)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

PARENT = r"""
import multiprocessing, os, sys, time
from concurrent.futures import ProcessPoolExecutor
from geomanip.bench.metaworld_runner import worker_init

def child_pid():
    return os.getpid()

def nap():
    time.sleep(60)

if __name__ == "__main__":
    pool = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                               initializer=worker_init)
    print(pool.submit(child_pid).result(), flush=True)
    pool.submit(nap)
    time.sleep(60)
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie (exited, not yet reaped by init) is gone too
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


def test_workers_exit_when_the_benchmark_is_killed(tmp_path) -> None:  # type: ignore[no-untyped-def]
    script = tmp_path / "parent.py"
    script.write_text(PARENT)
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    child = int(proc.stdout.readline())
    assert _alive(child)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.time() + 10.0
    while time.time() < deadline and _alive(child):
        time.sleep(0.2)
    assert not _alive(child), "the worker outlived its killed benchmark"
