"""``geomanip bench readme``: rewrite the README's result tables from the committed JSON."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(subparsers: Any, bench_subparsers: Any) -> None:
    """Add ``bench readme``."""
    p = bench_subparsers.add_parser("readme", help="rewrite the README's result tables from benchmarks/results/*.json")
    p.add_argument("--readme", default="README.md", help="the README to rewrite (default README.md)")
    p.add_argument("--results", default="benchmarks/results", help="results folder (default benchmarks/results)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from geomanip.bench.readme import update_readme

    names = update_readme(Path(args.readme), Path(args.results))
    print(f"rewrote {', '.join(names) or 'nothing'} in {args.readme}")
    return 0
