"""The solver benchmark: our sub-goal/path solvers against the published-style baseline.

For every :class:`~geomanip.bench.solver_problems.SolverProblem`:

* **ours** — ``compile_stage`` (features once per stage) then :func:`solve_subgoal`; the time
  is compile + solve (end to end, the same work the baseline's time covers), the solve alone
  is reported too. Timed ``repeats`` times, the median kept.
* **baseline_first** — the published-style first solve (dual annealing, then SLSQP with
  finite differences, costs on full clouds).
* **baseline_warm** — the published-style warm solve: the whole scene moved by
  :data:`WARM_SHIFT_M` ("the world moved a little, solve again"), SLSQP only, from the first
  solve's pose.
* **ours_path** — for stages with path constraints, :func:`solve_path` (8 control points)
  from the start to our sub-goal pose.

Final cost and "solved" use one common measure for every solver: the compiled sub-goal terms
(mean cost; solved = every term below its tolerance) at the solver's pose. The baseline's own
published-style cost is reported alongside.
"""

from __future__ import annotations

import logging
import os
import platform
import statistics
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import scipy
from tqdm import tqdm

from geomanip.bench.solver_problems import SolverProblem
from geomanip.constraints.compile import compile_stage
from geomanip.constraints.term import CostTerm
from geomanip.geometry.pose import Pose, so3_log
from geomanip.solver.baseline import BaselineConfig, solve_stage_baseline
from geomanip.solver.config import DEFAULT_TOLERANCE, SolverConfig
from geomanip.solver.objective import decision_vector, term_tolerance
from geomanip.solver.path import solve_path
from geomanip.solver.subgoal import solve_subgoal

log = logging.getLogger(__name__)

WARM_SHIFT_M = (0.02, -0.01, 0.01)
"""How far the whole scene moves between the baseline's first and warm solves (metres)."""

SUMMARY_KEYS = ("ours", "baseline_first", "baseline_warm", "ours_path")


def machine_string() -> str:
    """Platform, CPU count and library versions, for the results file."""
    return (
        f"{platform.platform()}; {os.cpu_count()} CPUs; python {platform.python_version()}; "
        f"numpy {np.__version__}; scipy {scipy.__version__}"
    )


def _common_cost(terms: Sequence[CostTerm], pose: Pose, R0: np.ndarray, translation_only: bool) -> tuple[float, bool]:
    """Mean cost of ``terms`` at ``pose`` and whether every term is below its tolerance."""
    if not terms:
        return 0.0, True
    x = decision_vector(pose, R0, translation_only)
    vals = [float(t.value(x)) for t in terms]
    ok = all(v < term_tolerance(t, DEFAULT_TOLERANCE) for v, t in zip(vals, terms, strict=True))
    return float(np.mean(vals)), ok


def _pose_error(a: Pose, b: Pose) -> tuple[float, float]:
    return (
        float(np.linalg.norm(a.translation - b.translation)),
        float(np.degrees(np.linalg.norm(so3_log(a.rotation.T @ b.rotation)))),
    )


def run_problem(
    p: SolverProblem, repeats: int = 3, baseline_config: BaselineConfig | None = None
) -> dict[str, Any]:
    """One per-problem row of the benchmark."""
    cfg = SolverConfig(translation_only=p.translation_only)
    bcfg = replace(baseline_config or BaselineConfig(), translation_only=p.translation_only)
    R0 = np.array(p.start_pose.rotation)
    total_times, solve_times, cpu_times = [], [], []
    compiled = None
    res = None
    for _ in range(max(1, repeats)):
        c0 = time.process_time()
        t0 = time.perf_counter()
        compiled = compile_stage(p.stage, p.clouds, p.start_pose, p.grasped)
        t1 = time.perf_counter()
        res = solve_subgoal(compiled.subgoal, compiled.start_pose, cfg)
        t2 = time.perf_counter()
        cpu_times.append(time.process_time() - c0)
        total_times.append(t2 - t0)
        solve_times.append(t2 - t1)
    assert compiled is not None and res is not None
    ours_cost, ours_ok = _common_cost(compiled.subgoal, res.pose, R0, p.translation_only)
    known_cost, known_ok = _common_cost(compiled.subgoal, p.known_pose, R0, p.translation_only)

    c0 = time.process_time()
    first = solve_stage_baseline(p.stage, p.clouds, p.start_pose, p.grasped, bcfg)
    first_cpu = time.process_time() - c0
    first_cost, first_ok = _common_cost(compiled.subgoal, first.pose, R0, p.translation_only)

    shifted = p.shifted(np.array(WARM_SHIFT_M))
    compiled_s = compile_stage(shifted.stage, shifted.clouds, shifted.start_pose, shifted.grasped)
    c0 = time.process_time()
    warm = solve_stage_baseline(shifted.stage, shifted.clouds, shifted.start_pose, shifted.grasped, bcfg, warm_start=first.pose)
    warm_cpu = time.process_time() - c0
    warm_cost, warm_ok = _common_cost(compiled_s.subgoal, warm.pose, R0, p.translation_only)

    row: dict[str, Any] = {
        "name": p.name,
        "family": p.family,
        "dof": 3 if p.translation_only else 6,
        "n_points": p.n_points,
        "n_subgoal_terms": len(compiled.subgoal),
        "n_path_terms": len(compiled.path),
        "known_pose_cost": known_cost,
        "known_pose_satisfied": known_ok,
        "ours": {
            "time_s": statistics.median(total_times),
            "solve_time_s": statistics.median(solve_times),
            "cpu_s": statistics.median(cpu_times),
            "final_cost": ours_cost,
            "solved": ours_ok,
            "restarts": res.restarts_used,
            "iterations": res.iterations,
            "evaluations": res.evaluations,
            "pose_error_to_known_m_deg": _pose_error(res.pose, p.known_pose),
        },
        "baseline_first": {
            "time_s": first.wall_time_s,
            "cpu_s": first_cpu,
            "final_cost": first_cost,
            "solved": first_ok,
            "own_cost": first.cost,
            "evaluations": first.evaluations,
        },
        "baseline_warm": {
            "time_s": warm.wall_time_s,
            "cpu_s": warm_cpu,
            "final_cost": warm_cost,
            "solved": warm_ok,
            "own_cost": warm.cost,
            "evaluations": warm.evaluations,
        },
        "ours_path": None,
    }
    if compiled.path:
        path_times, path_cpu = [], []
        path = None
        for _ in range(max(1, repeats)):
            c0 = time.process_time()
            path = solve_path(compiled.path, compiled.start_pose, res.pose, cfg)
            path_cpu.append(time.process_time() - c0)
            path_times.append(path.wall_time_s)
        assert path is not None
        row["ours_path"] = {
            "time_s": statistics.median(path_times),
            "cpu_s": statistics.median(path_cpu),
            "final_cost": path.max_cost,
            "solved": path.satisfied,
            "control_points": len(path.control_points) - 2,
            "waypoints": len(path.waypoints),
        }
    return row


def _stats(rows: Sequence[dict[str, Any]], key: str) -> dict[str, Any]:
    entries = [r[key] for r in rows if r.get(key) is not None]
    if not entries:
        return {"count": 0, "median_s": None, "p95_s": None, "solved_fraction": None, "median_final_cost": None}
    times = np.array([e["time_s"] for e in entries])
    return {
        "count": len(entries),
        "median_s": float(np.median(times)),
        "p95_s": float(np.percentile(times, 95)),
        "solved_fraction": float(np.mean([bool(e["solved"]) for e in entries])),
        "median_final_cost": float(np.median([e["final_cost"] for e in entries])),
        "median_cpu_s": float(np.median([e["cpu_s"] for e in entries])) if all("cpu_s" in e for e in entries) else None,
    }


def summarize(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The ``summary`` block: per-solver statistics and same-run speed-up ratios."""
    s: dict[str, Any] = {k: _stats(rows, k) for k in SUMMARY_KEYS}
    solve_only = [r["ours"]["solve_time_s"] for r in rows]
    s["ours"]["median_solve_only_s"] = float(np.median(solve_only)) if solve_only else None
    s["ours"]["p95_solve_only_s"] = float(np.percentile(solve_only, 95)) if solve_only else None
    med = s["ours"]["median_s"]
    s["speedup"] = {
        "baseline_first_over_ours_median": (s["baseline_first"]["median_s"] / med) if med else None,
        "baseline_warm_over_ours_median": (s["baseline_warm"]["median_s"] / med) if med else None,
        "baseline_first_over_ours_per_problem_median": float(
            np.median([r["baseline_first"]["time_s"] / r["ours"]["time_s"] for r in rows])
        ) if rows else None,
        "baseline_warm_over_ours_per_problem_median": float(
            np.median([r["baseline_warm"]["time_s"] / r["ours"]["time_s"] for r in rows])
        ) if rows else None,
    }  # fmt: skip
    return s


def run_benchmark(
    problems: Sequence[SolverProblem],
    repeats: int = 3,
    baseline_config: BaselineConfig | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Run every problem; the JSON-ready results (rows, summary, machine)."""
    start = time.perf_counter()
    rows = []
    bar = tqdm(problems, desc="bench solver", unit="problem", disable=not progress, file=sys.stderr)
    for p in bar:
        bar.set_postfix_str(p.name)
        rows.append(run_problem(p, repeats, baseline_config))
    return {
        "benchmark": "solver",
        "machine": machine_string(),
        "problems": len(rows),
        "wall_time_s": time.perf_counter() - start,
        "config": {"solver": SolverConfig().__dict__, "baseline": (baseline_config or BaselineConfig()).__dict__,
                   "warm_shift_m": list(WARM_SHIFT_M), "repeats": repeats},
        "summary": summarize(rows),
        "rows": rows,
    }  # fmt: skip


def _f(v: Any, unit: str = "") -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if unit == "ms":
        return f"{1000 * v:.2f}"
    if unit == "s":
        return f"{v:.3f}"
    if unit == "%":
        return f"{100 * v:.0f}%"
    return f"{v:.2e}"


def markdown(results: dict[str, Any]) -> str:
    """A Markdown report: the summary table, the speed-ups and the per-problem rows."""
    s = results["summary"]
    lines = [
        "# Solver benchmark",
        "",
        f"Machine: {results['machine']}. Problems: {results['problems']}. "
        f"Wall time: {results['wall_time_s']:.0f} s.",
        "",
        "| solver | problems | median (ms) | p95 (ms) | median CPU (ms) | solved | median final cost |",
        "|---|---|---|---|---|---|---|",
    ]
    for k in SUMMARY_KEYS:
        e = s[k]
        lines.append(
            f"| {k} | {e['count']} | {_f(e['median_s'], 'ms')} | {_f(e['p95_s'], 'ms')} | {_f(e.get('median_cpu_s'), 'ms')} | "
            f"{_f(e['solved_fraction'], '%')} | {_f(e['median_final_cost'])} |"
        )
    sp = s["speedup"]
    lines += [
        "",
        f"Ours = compile_stage + solve_subgoal (solve alone: median "
        f"{_f(s['ours'].get('median_solve_only_s'), 'ms')} ms, p95 {_f(s['ours'].get('p95_solve_only_s'), 'ms')} ms).",
        "",
        f"Speed-up (ratio of medians, same run): baseline first / ours = "
        f"{sp['baseline_first_over_ours_median']:.0f}×, baseline warm / ours = "
        f"{sp['baseline_warm_over_ours_median']:.1f}×.",
        "",
        "| problem | family | DoF | points | ours (ms) | cost | ok | base first (ms) | cost | ok | base warm (ms) | cost | ok | path (ms) | ok |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results["rows"]:
        o, bf, bw, pa = r["ours"], r["baseline_first"], r["baseline_warm"], r["ours_path"]
        lines.append(
            f"| {r['name']} | {r['family']} | {r['dof']} | {r['n_points']} | {_f(o['time_s'], 'ms')} | "
            f"{_f(o['final_cost'])} | {_f(o['solved'])} | {_f(bf['time_s'], 'ms')} | {_f(bf['final_cost'])} | "
            f"{_f(bf['solved'])} | {_f(bw['time_s'], 'ms')} | {_f(bw['final_cost'])} | {_f(bw['solved'])} | "
            f"{_f(pa['time_s'], 'ms') if pa else '—'} | {_f(pa['solved']) if pa else '—'} |"
        )
    return "\n".join(lines) + "\n"
