"""``geomanip bench sandbox``: the cost-code sandbox's start and batch times, jailed and not."""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path
from typing import Any

from geomanip.errors import ConfigError

log = logging.getLogger(__name__)

DEFAULT_OUT = "benchmarks/results/sandbox.json"


def register(subparsers: Any, bench_subparsers: Any) -> None:
    """Add the ``bench sandbox`` target."""
    p = bench_subparsers.add_parser(
        "sandbox",
        help="sandbox worker start and one batched cost evaluation, with and without the jail",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("--out", default=DEFAULT_OUT, metavar="FILE",
                   help=f"results JSON (default {DEFAULT_OUT})")
    p.add_argument("--repeats", type=int, default=10, help="worker starts timed per mode")
    p.add_argument("--batches", type=int, default=20, help="batched evaluations timed per start")
    p.set_defaults(func=run)  # fmt: skip


def run(args: argparse.Namespace) -> int:
    """Run the benchmark (the unjailed half logs its warnings), write the JSON, print a summary."""
    from geomanip.bench.sandbox_bench import BATCH, run_benchmark

    if args.repeats < 1 or args.batches < 1:
        raise ConfigError(f"--repeats and --batches must be >= 1, got {args.repeats}, {args.batches}")
    log.warning("the unjailed half of this benchmark starts workers without the jail "
                "(trusted benchmark code only); their per-start warnings are muted")
    quiet = logging.getLogger("geomanip.sandbox.process")
    level = quiet.level
    quiet.setLevel(logging.ERROR)
    try:
        results = run_benchmark(args.repeats, args.batches)
    finally:
        quiet.setLevel(level)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2) + "\n")
    for mode in ("unjailed", "jailed"):
        r = results[mode]
        print(f"{mode:9s} start {r['start']['median_ms']:7.1f} ms (p95 {r['start']['p95_ms']:.1f})  "
              f"batch of {BATCH} {r['batch']['median_ms']:6.2f} ms (p95 {r['batch']['p95_ms']:.2f})")  # fmt: skip
    ratio = results["ratio_jailed_over_unjailed"]
    print(f"jailed / unjailed: start {ratio['start']:.2f}x, batch {ratio['batch']:.2f}x")
    print(f"wrote {out}")
    return 0
