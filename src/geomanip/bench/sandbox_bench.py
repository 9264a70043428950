"""The sandbox's overhead in the cost-code solve, jailed and unjailed in the same run.

Two figures, each the median (and p95) of ``repeats`` timings:

* **start**: ``CostCodeSession(code, clouds)`` — the static check, starting the worker (for the
  jail: bwrap's namespaces, imports, chroot, uid drop, seccomp) and shipping the clouds — until
  the code is loaded;
* **batch**: one ``evaluate`` of :data:`BATCH` poses (a finite-difference gradient's worth:
  the pose and ±step on each of 6 coordinates), the clouds already in the worker.

Issue 8 gave the unjailed figures before the jail: start ~170 ms, batch ~1 ms.
"""

from __future__ import annotations

import os
import platform
import statistics
import time
from typing import Any

import numpy as np

from geomanip.sandbox import CloudData, CostCodeSession, Limits

BATCH = 13
"""Poses per batched evaluation (1 + 2·6 finite-difference neighbours)."""
BEFORE = {"start_ms": 170.0, "batch_ms": 1.0, "source": "issue 8 (before the jail)"}
"""The figures issue 8 reports for the sandbox before the jail."""

COST_CODE = '''
def stage_2_subgoal_constraint1():
    """The blade's plane is perpendicular to the cucumber's axis."""
    blade = get_point_cloud("the blade of the knife", -1)
    body = get_point_cloud("the body of the cucumber", -1)
    blade_c = blade - blade.mean(axis=0)
    _, _, vt = np.linalg.svd(blade_c, full_matrices=False)
    normal = vt[2] / np.linalg.norm(vt[2])
    w, v = np.linalg.eigh(np.cov(body.T))
    axis = v[:, np.argmax(w)]
    return 5.0 * (1.0 - abs(float(np.dot(normal, axis))))
'''


def _clouds(seed: int = 0) -> CloudData:
    rng = np.random.default_rng(seed)
    blade = np.column_stack(
        [rng.uniform(-0.005, 0.005, 400), rng.uniform(-0.05, 0.05, 400), rng.uniform(0, 0.1, 400)]
    ) + [0.0, 0.0, 0.3]
    body = np.column_stack(
        [rng.uniform(-0.1, 0.1, 800), rng.normal(0, 0.01, 800), rng.normal(0, 0.01, 800)]
    ) + [0.1, 0.0, 0.05]
    R0, t0 = np.eye(3), np.array([0.0, 0.0, 0.35])
    return CloudData(
        {"the blade of the knife": {-1: blade}, "the body of the cucumber": {-1: body}},
        moving=frozenset({"the blade of the knife"}), R0=R0, t0=t0,
    )


def _poses(t0: np.ndarray) -> np.ndarray:
    x = np.zeros((BATCH, 6))
    x[:, :3] = t0
    for i in range(6):
        x[1 + 2 * i, i] += 1e-3
        x[2 + 2 * i, i] -= 1e-3
    return x


def _stats(samples: list[float]) -> dict[str, float]:
    ms = sorted(1000.0 * s for s in samples)
    p95 = ms[min(len(ms) - 1, int(round(0.95 * (len(ms) - 1))))]
    return {"median_ms": statistics.median(ms), "p95_ms": p95, "min_ms": ms[0]}


def _one_start(jail: bool, batches: int, clouds: CloudData, x: np.ndarray) -> tuple[float, list[float]]:
    """One worker: its start time and the times of ``batches`` batched evaluations."""
    t = time.perf_counter()
    session = CostCodeSession(COST_CODE, clouds, limits=Limits(jail=jail))
    start = time.perf_counter() - t
    times: list[float] = []
    try:
        session.evaluate("stage_2_subgoal_constraint1", x)  # first call: lazy numpy paths
        for _ in range(batches):
            t = time.perf_counter()
            costs = session.evaluate("stage_2_subgoal_constraint1", x)
            times.append(time.perf_counter() - t)
        assert costs.shape == (BATCH,) and np.all(np.isfinite(costs))
    finally:
        session.close()
    return start, times


def run_benchmark(repeats: int = 10, batches: int = 20) -> dict[str, Any]:
    """Jailed and unjailed figures from the same run — the two modes alternate, start by
    start, so both see the same machine load — with their ratios and issue 8's figures from
    before the jail."""
    clouds = _clouds()
    assert clouds.t0 is not None
    x = _poses(clouds.t0)
    samples: dict[bool, tuple[list[float], list[float]]] = {True: ([], []), False: ([], [])}
    for _ in range(repeats):
        for jail in (True, False):
            start, times = _one_start(jail, batches, clouds, x)
            samples[jail][0].append(start)
            samples[jail][1].extend(times)
    modes: dict[str, dict[str, Any]] = {
        name: {"start": _stats(samples[jail][0]), "batch": _stats(samples[jail][1]),
               "starts": repeats, "batches": len(samples[jail][1])}
        for name, jail in (("jailed", True), ("unjailed", False))
    }
    jailed, unjailed = modes["jailed"], modes["unjailed"]
    return {
        "batch_poses": BATCH,
        "machine": {
            "python": platform.python_version(),
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "euid": os.geteuid(),
        },
        "jailed": jailed,
        "unjailed": unjailed,
        "ratio_jailed_over_unjailed": {
            "start": jailed["start"]["median_ms"] / unjailed["start"]["median_ms"],
            "batch": jailed["batch"]["median_ms"] / unjailed["batch"]["median_ms"],
        },
        "before": BEFORE,
    }
