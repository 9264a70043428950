"""``geomanip bench solver``: time our solvers against the published-style baseline."""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path
from typing import Any

from geomanip.errors import ConfigError

log = logging.getLogger(__name__)

DEFAULT_OUT = "benchmarks/results/solver.json"
QUICK_OUT = "benchmarks/results/solver_quick.json"


def register(subparsers: Any, bench_subparsers: Any) -> None:
    """Add the ``bench solver`` target."""
    p = bench_subparsers.add_parser(
        "solver",
        help="sub-goal/path solvers vs the published-style baseline",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("--out", default=None, metavar="FILE",
                   help=f"results JSON (default {DEFAULT_OUT}, or {QUICK_OUT} with --quick, so a "
                        "smoke test never overwrites the committed results); a Markdown table "
                        "is written next to it")
    p.add_argument("--quick", action="store_true",
                   help="2 small problems, 1 repeat, a short annealing (a smoke test)")
    p.add_argument("--repeats", type=int, default=3, help="timed repeats of our solves (median kept)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=run)  # fmt: skip


def run(args: argparse.Namespace) -> int:
    """Run the benchmark, write the JSON and the Markdown table, print the summary."""
    from geomanip.bench.solver_bench import SUMMARY_KEYS, markdown, run_benchmark
    from geomanip.bench.solver_problems import all_problems, quick_problems
    from geomanip.solver.baseline import BaselineConfig

    if args.repeats < 1:
        raise ConfigError(f"--repeats must be ≥ 1, got {args.repeats}")
    if args.quick:
        problems = quick_problems(2)
        bcfg = BaselineConfig(annealing_maxiter=20)
        repeats = 1
    else:
        problems = all_problems()
        bcfg = BaselineConfig()
        repeats = args.repeats
    results = run_benchmark(problems, repeats=repeats, baseline_config=bcfg, progress=not args.no_progress)
    results["quick"] = bool(args.quick)
    out = Path(args.out or (QUICK_OUT if args.quick else DEFAULT_OUT))
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2) + "\n")
    md = out.with_suffix(".md")
    md.write_text(markdown(results))
    log.info("wrote %s and %s", out, md)
    s = results["summary"]
    for k in SUMMARY_KEYS:
        e = s[k]
        if e["count"]:
            print(f"{k:15s} median {1000 * e['median_s']:9.2f} ms  p95 {1000 * e['p95_s']:9.2f} ms  "
                  f"solved {100 * e['solved_fraction']:5.1f}%  median cost {e['median_final_cost']:.2e}")  # fmt: skip
    sp = s["speedup"]
    print(f"speed-up: baseline first / ours {sp['baseline_first_over_ours_median']:.0f}x, "
          f"baseline warm / ours {sp['baseline_warm_over_ours_median']:.1f}x")  # fmt: skip
    print(f"wrote {out} and {md}")
    return 0
