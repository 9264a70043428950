"""``geomanip bench perturb``: MetaWorld success under camera errors, one row per perturbation.

    geomanip bench perturb --seeds 0-9 --workers 8 --out benchmarks/results/perturb.json

Runs the unperturbed baseline, every perturbation row (depth noise, dropout, scale, extrinsic
rotation and translation, a combination) over the protocol cameras, and one unperturbed row per
other MetaWorld camera (corner4, topview), task × camera × seed each, resumable like
``bench metaworld`` (a journal beside ``--out``). Writes the result JSON and a Markdown table
(``--markdown``, default: the JSON path with ``.md``); ``geomanip bench readme`` puts the table
in the README. Seeds 0–9 are the development split; run held-out seeds with ``--seeds 10-24``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from geomanip.errors import ConfigError

DEFAULT_OUT = "benchmarks/results/perturb.json"


def register(subparsers: Any, bench_subparsers: Any) -> None:
    """Add ``bench perturb``."""
    import os

    from geomanip.bench.metaworld_runner import ALL_TASKS, PROTOCOL_CAMERAS
    from geomanip.bench.perturb_runner import DEFAULT_EXTRA_CAMERAS, DEFAULT_PERTURBATIONS
    from geomanip.envs.perturb import valid_keys

    p = bench_subparsers.add_parser(
        "perturb", help="MetaWorld success under camera errors (one row per perturbation)",
        description="Run the camera-perturbation grid (resumable) and write its JSON and "
        "Markdown results.",
    )
    p.add_argument("--tasks", nargs="+", default=list(ALL_TASKS), metavar="TASK",
                   help="tasks (default: all 11)")
    p.add_argument("--seeds", default="0-9",
                   help="seeds (default 0-9, the development split; e.g. 10-24 held out)")
    p.add_argument("--cameras", nargs="+", default=list(PROTOCOL_CAMERAS), metavar="CAMERA",
                   help="cameras of the baseline and the perturbation rows (default: corner "
                   "corner2 corner3)")
    p.add_argument("--rows", nargs="+", default=[s or "none" for s in DEFAULT_PERTURBATIONS],
                   metavar="SPEC",
                   help="perturbation rows, 'none' for the baseline (default: "
                   + " ".join(s or "none" for s in DEFAULT_PERTURBATIONS)
                   + f"); keys: {valid_keys()}")
    p.add_argument("--extra-cameras", nargs="+", default=list(DEFAULT_EXTRA_CAMERAS),
                   metavar="CAMERA",
                   help="other cameras, one unperturbed row each ('none' for no such row; "
                   f"default: {' '.join(DEFAULT_EXTRA_CAMERAS)})")
    p.add_argument("--workers", type=int, default=max(1, (os.cpu_count() or 2) - 1),
                   help="worker processes, one environment each (default: CPUs − 1)")
    p.add_argument("--out", default=DEFAULT_OUT, help=f"result JSON (default {DEFAULT_OUT})")
    p.add_argument("--markdown", default=None,
                   help="Markdown table (default: the --out path with .md)")
    p.add_argument("--max-replans", type=int, default=5, help="replans per episode (default 5)")
    p.add_argument("--max-steps", type=int, default=500, help="steps per episode (default 500)")
    p.add_argument("--image-size", default="320x240", help="WIDTHxHEIGHT (default 320x240)")
    p.add_argument("--no-uncalibrated", action="store_true",
                   help="skip the reference rows without the camera's self-calibration (by "
                   "default every row is also run without it, in the same run)")
    p.add_argument("--retry-errors", action="store_true",
                   help="re-run episodes recorded as errors")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the grid; print one line per row."""
    from geomanip.bench.metaworld_runner import ALL_TASKS, parse_seeds
    from geomanip.bench.perturb_runner import PerturbProtocol, run_grid
    from geomanip.commands.run import PERCEPTION_CAMERAS, check_limits, parse_image_size

    tasks = tuple(t.removesuffix("-v3") for t in args.tasks)
    bad = [t for t in tasks if t not in ALL_TASKS]
    if bad:
        raise ConfigError(f"unknown task(s) {', '.join(bad)}; valid tasks: {', '.join(ALL_TASKS)}")
    extra = tuple(c for c in args.extra_cameras if c != "none")
    bad = [c for c in (*args.cameras, *extra) if c not in PERCEPTION_CAMERAS]
    if bad:
        raise ConfigError(f"unknown camera(s) {', '.join(bad)}; valid cameras: "
                          f"{', '.join(PERCEPTION_CAMERAS)}")
    check_limits(args.max_replans, args.max_steps)
    protocol = PerturbProtocol(
        tasks=tasks, seeds=parse_seeds(args.seeds), cameras=tuple(args.cameras),
        perturbations=tuple(args.rows), extra_cameras=extra,
        max_replans=args.max_replans, max_steps=args.max_steps,
        uncalibrated=not args.no_uncalibrated,
        image_size=parse_image_size(args.image_size),
    )
    out = Path(args.out)
    md = Path(args.markdown) if args.markdown else out.with_suffix(".md")
    res = run_grid(protocol, out, workers=args.workers, markdown=md,
                   progress=not args.no_progress, retry_errors=args.retry_errors)
    for row in res.summary["rows"]:
        o = row["overall"]
        rate = "–" if o["rate"] is None else f"{100 * o['rate']:.1f}%"
        print(f"{row['label']:60s} {rate:>7s} ({o['successes']}/{o['n']}), errors {row['errors']}")
    print(f"ran {res.ran}, skipped {res.skipped}; wrote {out} and {md}")
    return 0
