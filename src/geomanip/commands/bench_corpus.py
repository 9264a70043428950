"""``geomanip bench corpus``: our own model-style answers through the real planner, as episodes.

    geomanip bench corpus --seeds 0-2 --camera corner --workers 2 \\
        --out benchmarks/results/corpus.json

For every corpus entry (``geomanip/bench/corpus/``, 330 answers for the 11 MetaWorld tasks,
dev and held-out splits) and seed: the answer is served by a local OpenAI-compatible server to
the real ``openai`` client of the LLM planner (typed cost mode), and the accepted program runs
as a MetaWorld episode; the built-in programs run on the same camera and seeds in the same
run. Writes the result JSON (summary, per-entry static checks, episode rows; resumable through
a journal) and a Markdown table (``--markdown``, default: the JSON path with ``.md``).
"""

from __future__ import annotations

import argparse
import logging
import shlex
import sys
from pathlib import Path
from typing import Any

from geomanip.errors import ConfigError

log = logging.getLogger(__name__)

DEFAULT_OUT = "benchmarks/results/corpus.json"


def register(subparsers: Any, bench_subparsers: Any) -> None:
    """Add ``bench corpus``."""
    from geomanip.bench.corpus_runner import EXTRA_SPLITS, SPLITS

    p = bench_subparsers.add_parser(
        "corpus", help="the answer corpus through the LLM planner, run as MetaWorld episodes",
        description="Parse, check and run every corpus answer (resumable); write JSON and "
                    "Markdown results beside the built-in programs' success rate.",
    )
    p.add_argument("--splits", nargs="+", default=list(SPLITS), choices=SPLITS + EXTRA_SPLITS,
                   help="corpus splits (default: dev heldout; firstsight only when named)")
    p.add_argument("--tasks", nargs="+", default=None, metavar="TASK",
                   help="only these tasks (default: all)")
    p.add_argument("--entries", nargs="+", default=None, metavar="ID",
                   help="only these entries, e.g. basketball-01/paper")
    p.add_argument("--limit", type=int, default=None,
                   help="only the first N selected entries (a quick check)")
    p.add_argument("--camera", default="corner", help="the episodes' camera (default corner)")
    p.add_argument("--seeds", default="0-2", help="seeds, e.g. 0-2 or 0,3 (default 0-2)")
    p.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--out", default=DEFAULT_OUT, help=f"result JSON (default {DEFAULT_OUT})")
    p.add_argument("--markdown", default=None,
                   help="Markdown table (default: the --out path with .md)")
    p.add_argument("--max-replans", type=int, default=5, help="replans per episode (default 5)")
    p.add_argument("--max-steps", type=int, default=500, help="steps per episode (default 500)")
    p.add_argument("--image-size", default="320x240", help="WIDTHxHEIGHT (default 320x240)")
    p.add_argument("--retry-errors", action="store_true", help="re-run episodes that errored")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the benchmark; print the headline numbers."""
    from geomanip.bench.corpus_runner import load_corpus, run_corpus_benchmark
    from geomanip.bench.metaworld_runner import parse_seeds
    from geomanip.commands.run import PERCEPTION_CAMERAS, check_limits, parse_image_size

    if args.camera not in PERCEPTION_CAMERAS:
        raise ConfigError(f"unknown camera {args.camera!r}; valid cameras: "
                          f"{', '.join(PERCEPTION_CAMERAS)}")
    check_limits(args.max_replans, args.max_steps)
    entries = load_corpus(args.splits, args.tasks)
    if args.entries:
        known = {e.id for e in entries}
        bad = [i for i in args.entries if i not in known]
        if bad:
            raise ConfigError(f"unknown corpus entr{'y' if len(bad) == 1 else 'ies'} "
                              f"{', '.join(bad)}; ids look like 'basketball-01/paper' (see "
                              "geomanip/bench/corpus/<split>/<task>.json)")
        entries = tuple(e for e in entries if e.id in set(args.entries))
    if args.limit is not None:
        if args.limit < 1:
            raise ConfigError(f"--limit must be ≥ 1, got {args.limit}")
        entries = entries[: args.limit]
    out = Path(args.out)
    md = Path(args.markdown) if args.markdown else out.with_suffix(".md")
    command = "geomanip bench corpus " + " ".join(shlex.quote(a) for a in sys.argv[3:]) \
        if sys.argv[1:3] == ["bench", "corpus"] else "geomanip bench corpus"
    res = run_corpus_benchmark(
        entries, out, camera=args.camera, seeds=parse_seeds(args.seeds), workers=args.workers,
        max_replans=args.max_replans, max_steps=args.max_steps,
        image_size=parse_image_size(args.image_size), markdown=md,
        progress=not args.no_progress, retry_errors=args.retry_errors, command=command.strip(),
    )
    s = res.summary

    def pct(v: float | None) -> str:
        return "–" if v is None else f"{100 * v:.1f}%"

    o = s["overall"]
    print(f"entries {o['entries']}: parse exact {pct(o['parse_rate'])}, typed constraints "
          f"{pct(o['typed_rate'])}; episodes {o['episodes']} (ran {res.ran}, skipped "
          f"{res.skipped}), success {pct(o['success_rate'])}; built-in programs "
          f"{pct(o['library']['success_rate'])}")
    for split, g in s["per_split"].items():
        print(f"  {split:8s} parse {pct(g['parse_rate'])}  typed {pct(g['typed_rate'])}  "
              f"success {pct(g['success_rate'])} of {g['episodes']}")
    print(f"wrote {out} and {md}")
    return 0
