"""The ``geomanip`` command line.

Each sub-command lives in its own module under ``geomanip.commands`` (listed in
:data:`COMMAND_MODULES`) and exposes ``register(subparsers, bench_subparsers)``, which adds a
top-level command (``demo``, ``run``, ``plan``) to ``subparsers`` or a ``bench`` target
(``bench solver``, ``bench metaworld``, ``bench readme``) to ``bench_subparsers`` and sets its
handler with ``set_defaults(func=...)``.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from geomanip.errors import GeomanipError

log = logging.getLogger("geomanip")

COMMAND_MODULES: tuple[str, ...] = (
    "geomanip.commands.demo",
    "geomanip.commands.plan",
    "geomanip.commands.bench_solver",
    "geomanip.commands.bench_readme",
    "geomanip.commands.run",
    "geomanip.commands.bench_metaworld",
    "geomanip.commands.bench_libero",
    "geomanip.commands.bench_perturb",
    "geomanip.commands.bench_corpus",
    "geomanip.commands.bench_sandbox",
    "geomanip.commands.serve",
    "geomanip.commands.export_frame",
    "geomanip.commands.bench_web",
)
"""Modules with a ``register(subparsers, bench_subparsers)`` function, in help order."""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every available sub-command registered."""
    parser = argparse.ArgumentParser(prog="geomanip", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more logging")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    bench = sub.add_parser("bench", help="run a benchmark and write its JSON results")
    bench_sub = bench.add_subparsers(dest="bench_target", required=True, metavar="TARGET")
    for name in COMMAND_MODULES:
        module = importlib.import_module(name)
        module.register(sub, bench_sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose > 1 else logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        return int(args.func(args) or 0)
    except GeomanipError as exc:
        print(f"geomanip: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
