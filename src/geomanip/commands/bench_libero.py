"""``geomanip bench libero``: LIBERO's suites × tasks × init states (resumable, parallel, Ray).

    geomanip bench libero --suites libero_spatial libero_object libero_goal libero_10 \\
        --inits 0-49 --workers 8 --out benchmarks/results/libero.json
    geomanip bench libero --suites libero_goal --tasks 0,3,7 --inits 0-4 --ray   # local Ray
    geomanip bench libero --suites libero_goal --ray 10.0.0.5:6379 --workers 64   # a cluster

Every finished episode is appended to a journal (``<out>.jsonl``); a re-run with the same
``--out`` skips what is done. Writes the result JSON (rows + summary: per suite and per task,
inits 0–49, 0–24 and 25–49, wall time, perception share, versions, commit) and a Markdown
table beside the published results (``--markdown``, default: the JSON path with ``.md``).
With ``--ray`` the workers are Ray actors (one CPU each) on a local Ray, or on the cluster at
ADDRESS (every node needs geomanip and LIBERO installed).
"""

from __future__ import annotations

import argparse
import logging
import os
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

DEFAULT_OUT = "benchmarks/results/libero.json"
STANDARD = ("libero_spatial", "libero_object", "libero_goal", "libero_10")


def register(subparsers: Any, bench_subparsers: Any) -> None:
    """Add ``bench libero``."""
    p = bench_subparsers.add_parser(
        "libero", help="LIBERO success rates (suites × tasks × 50 init states)",
        description="Run the LIBERO benchmark (resumable; processes or Ray) and write its JSON "
                    "and Markdown results.",
    )
    p.add_argument("--suites", nargs="+", default=list(STANDARD), metavar="SUITE",
                   help=f"suites (default: {' '.join(STANDARD)})")
    p.add_argument("--tasks", default=None, metavar="LIST",
                   help="task numbers in every suite, e.g. 0,3,7 or 0-4 (default: all)")
    p.add_argument("--inits", default="0-49",
                   help="init states, e.g. 0-49, 0-24 (development) or 25-49 (held out); "
                        "default 0-49")
    p.add_argument("--camera", default="agentview", help="the camera perceived through "
                   "(default agentview)")
    p.add_argument("--workers", type=int, default=max(1, (os.cpu_count() or 2) - 1),
                   help="workers, one environment each (processes, or Ray actors with --ray; "
                        "default: CPUs − 1)")
    p.add_argument("--out", default=DEFAULT_OUT, help=f"result JSON (default {DEFAULT_OUT})")
    p.add_argument("--markdown", default=None,
                   help="Markdown tables (default: the --out path with .md)")
    p.add_argument("--max-replans", type=int, default=5, help="replans per episode (default 5)")
    p.add_argument("--image-size", default="256x256", help="WIDTHxHEIGHT (default 256x256)")
    p.add_argument("--no-self-calibration", action="store_true",
                   help="use the camera's reported extrinsics and depth as they are")
    p.add_argument("--programs", default=None, metavar="DIR",
                   help="program library root holding libero/<suite>/<NN_words>.txt "
                        "(default: GEOMANIP_PROGRAMS or the repository's programs/)")
    p.add_argument("--ray", nargs="?", const="", default=None, metavar="ADDRESS",
                   help="run on Ray: a local Ray with --workers CPUs, or the cluster at ADDRESS")
    p.add_argument("--retry-errors", action="store_true",
                   help="re-run episodes recorded as errors")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the benchmark; print the headline numbers."""
    from geomanip.bench.libero_runner import (
        INIT_RANGES,
        LiberoProtocol,
        parse_task_numbers,
        run_libero_bench,
    )
    from geomanip.bench.metaworld_runner import parse_seeds
    from geomanip.commands.run import check_libero_camera, parse_image_size
    from geomanip.errors import ConfigError

    if args.max_replans < 0:
        raise ConfigError(f"--max-replans must be ≥ 0, got {args.max_replans}")
    check_libero_camera(args.camera)
    programs = str(Path(args.programs).resolve()) if args.programs else None
    if programs and not Path(programs, "libero").is_dir():
        raise ConfigError(f"--programs {args.programs}: no libero/ folder in it (expected "
                          "libero/<suite>/<NN_words>.txt)")
    protocol = LiberoProtocol(
        suites=tuple(args.suites),
        tasks=None if args.tasks is None else parse_task_numbers(args.tasks),
        inits=parse_seeds(args.inits), camera=args.camera, max_replans=args.max_replans,
        image_size=parse_image_size(args.image_size),
        self_calibrate=not args.no_self_calibration, programs=programs,
    )
    out = Path(args.out)
    md = Path(args.markdown) if args.markdown else out.with_suffix(".md")
    res = run_libero_bench(protocol, out, workers=args.workers, markdown=md,
                           progress=not args.no_progress, retry_errors=args.retry_errors,
                           use_ray=args.ray is not None, ray_address=args.ray or None)
    s = res.summary

    def pct(v: float | None) -> str:
        return "not run" if v is None else f"{100 * v:.1f}%"

    print(f"episodes {s['episodes']}/{s['episodes_expected']} (ran {res.ran}, skipped "
          f"{res.skipped}), errors {s['errors']}")
    for suite, st in s["suites"].items():
        figures = ", ".join(f"inits {label} {pct(st['ranges'][name]['success'])}"
                            for name, label, _span in INIT_RANGES)
        print(f"  {suite:16s} {figures}")
    wall, share = s["median_episode_wall_s"], s["median_perception_share"]
    print(f"median episode wall time {'–' if wall is None else f'{wall:.2f}'} s, perception "
          f"share {'–' if share is None else f'{100 * share:.0f}%'}; total wall time "
          f"{s['total_wall_s']:.0f} s")
    print(f"wrote {out} and {md}")
    return 0
