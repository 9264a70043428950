"""``geomanip bench web``: the web agent's page load and edit → re-solve on screen, with the
backend-only edit as the baseline (:mod:`geomanip.bench.web_bench`)."""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path
from typing import Any

from geomanip.errors import ConfigError

log = logging.getLogger(__name__)

DEFAULT_OUT = "benchmarks/results/web.json"


def register(subparsers: Any, bench_subparsers: Any) -> None:
    """Add the ``bench web`` target."""
    p = bench_subparsers.add_parser(
        "web", help="web agent: page load and edit -> re-solved pose on screen (Chromium)",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("--out", default=DEFAULT_OUT, metavar="FILE",
                   help=f"results JSON (default {DEFAULT_OUT})")
    p.add_argument("--repeats", type=int, default=10, help="samples per measure (default 10)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the benchmark, write the JSON, print a summary."""
    from geomanip.bench.web_bench import run_benchmark

    if args.repeats < 1:
        raise ConfigError(f"--repeats must be >= 1, got {args.repeats}")
    results = run_benchmark(args.repeats)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2) + "\n")
    for key, label in (("page_load", "page load"), ("edit_to_screen", "edit -> screen"),
                       ("edit_to_3d_view", "edit -> 3D view"), ("backend_edit", "backend edit")):
        r = results[key]
        print(f"{label:15s} median {r['median_s'] * 1000:7.1f} ms  p90 {r['p90_s'] * 1000:7.1f} ms")
    print(f"edit on screen / backend: {results['ratio_edit_to_screen_over_backend']:.1f}x; "
          f"targets met: {results['meets_targets']}")
    print(f"wrote {out}")
    return 0
