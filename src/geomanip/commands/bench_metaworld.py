"""``geomanip bench metaworld``: the MetaWorld benchmark under the AVDC protocol.

    geomanip bench metaworld --tasks basketball assembly --cameras corner corner2 corner3 \\
        --seeds 0-24 --workers 8 --out benchmarks/results/metaworld.json

Runs every task × camera × seed episode (and the scripted experts on the same tasks and seeds)
in worker processes with a progress bar, appending each finished episode to a journal; a re-run
with the same ``--out`` skips what is done. Writes the result JSON (rows + summary) and a
Markdown table beside the paper's Table 1 (``--markdown``, default: the JSON path with ``.md``).

``--perturb SPEC`` runs the same benchmark with the cameras' reports perturbed (depth noise,
dropout, scale, extrinsic error; :mod:`geomanip.envs.perturb`), into
``benchmarks/results/perturb-metaworld.json`` unless ``--out`` says otherwise; the scoring is
never perturbed. ``geomanip bench perturb`` runs a grid of perturbations.
"""

from __future__ import annotations

import argparse
import logging
import os
from pathlib import Path
from typing import Any

from geomanip.errors import ConfigError

log = logging.getLogger(__name__)

DEFAULT_OUT = "benchmarks/results/metaworld.json"
DEFAULT_PERTURBED_OUT = "benchmarks/results/perturb-metaworld.json"


def register(subparsers: Any, bench_subparsers: Any) -> None:
    """Add ``bench metaworld``."""
    from geomanip.bench.metaworld_runner import ALL_TASKS, PROTOCOL_CAMERAS

    p = bench_subparsers.add_parser(
        "metaworld", help="MetaWorld success rates (AVDC protocol: 11 tasks × 3 cameras × 25 seeds)",
        description="Run the MetaWorld benchmark (resumable) and write its JSON and Markdown results.",
    )
    p.add_argument("--tasks", nargs="+", default=list(ALL_TASKS), metavar="TASK",
                   help=f"tasks (default: all 11: {' '.join(ALL_TASKS)})")
    p.add_argument("--cameras", nargs="+", default=list(PROTOCOL_CAMERAS), metavar="CAMERA",
                   help="cameras, one per episode (default: corner corner2 corner3)")
    p.add_argument("--seeds", default="0-24", help="seeds, e.g. 0-24 or 0,3,5-7 (default 0-24)")
    p.add_argument("--workers", type=int, default=max(1, (os.cpu_count() or 2) - 1),
                   help="worker processes, one environment each (default: CPUs − 1)")
    p.add_argument("--out", default=None,
                   help=f"result JSON (default {DEFAULT_OUT}; with --perturb {DEFAULT_PERTURBED_OUT})")
    p.add_argument("--markdown", default=None,
                   help="Markdown table (default: the --out path with .md)")
    p.add_argument("--max-replans", type=int, default=5, help="replans per episode (default 5)")
    p.add_argument("--max-steps", type=int, default=500, help="steps per episode (default 500)")
    p.add_argument("--image-size", default="320x240", help="WIDTHxHEIGHT (default 320x240)")
    p.add_argument("--no-expert", action="store_true",
                   help="skip the scripted experts (no wall-time yardstick)")
    p.add_argument("--retry-errors", action="store_true",
                   help="re-run episodes recorded as errors")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    from geomanip.envs.perturb import valid_keys

    p.add_argument("--perturb", default="", metavar="SPEC",
                   help="perturb what the cameras report, e.g. 'depth-noise=0.01,"
                   f"extrinsic-rot-deg=3' (keys: {valid_keys()}; default: none)")
    from geomanip.commands.planner_args import add_planner_arguments

    add_planner_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the benchmark; print the headline numbers."""
    from geomanip.bench.metaworld_runner import (
        ALL_TASKS,
        BenchProtocol,
        parse_seeds,
        run_benchmark,
    )
    from geomanip.commands.planner_args import planner_spec_from_args
    from geomanip.commands.run import PERCEPTION_CAMERAS, check_limits, parse_image_size

    tasks = tuple(t.removesuffix("-v3") for t in args.tasks)
    bad = [t for t in tasks if t not in ALL_TASKS]
    if bad:
        raise ConfigError(f"unknown task(s) {', '.join(bad)}; valid tasks: {', '.join(ALL_TASKS)}")
    bad = [c for c in args.cameras if c not in PERCEPTION_CAMERAS]
    if bad:
        raise ConfigError(f"unknown camera(s) {', '.join(bad)}; valid cameras: "
                          f"{', '.join(PERCEPTION_CAMERAS)}")
    check_limits(args.max_replans, args.max_steps)
    from geomanip.envs.perturb import canonical_spec

    perturb = canonical_spec(args.perturb)
    out = Path(args.out or (DEFAULT_PERTURBED_OUT if perturb else DEFAULT_OUT))
    protocol = BenchProtocol(
        tasks=tasks, cameras=tuple(args.cameras), seeds=parse_seeds(args.seeds),
        max_replans=args.max_replans, max_steps=args.max_steps,
        image_size=parse_image_size(args.image_size), expert=not args.no_expert,
        planner=planner_spec_from_args(args, out.parent / "llm"), perturb=perturb,
    )
    md = Path(args.markdown) if args.markdown else out.with_suffix(".md")
    res = run_benchmark(protocol, out, workers=args.workers, markdown=md,
                        progress=not args.no_progress, retry_errors=args.retry_errors)
    s = res.summary

    def pct(v: float | None) -> str:
        return "–" if v is None else f"{100 * v:.1f}%"

    print(f"episodes {s['episodes']}/{s['episodes_expected']} (ran {res.ran}, skipped "
          f"{res.skipped}), errors {s['errors']}")
    print(f"mean success (task × camera): {pct(s['mean_success'])}; paper's six tasks: "
          f"{pct(s['mean_success_paper_tasks'])}")
    for task, rate in s["per_task"].items():
        print(f"  {task:22s} {pct(rate)}  (best camera {s['best_camera_per_task'][task]})")
    print(f"median episode wall time {s['median_episode_wall_s']} s; scripted expert "
          f"{s['expert_median_episode_wall_s']} s")
    print(f"wrote {out} and {md}")
    return 0
