"""Keep the README's result tables identical to the committed benchmark JSON.

The README holds, between ``<!-- BEGIN <name> -->`` and ``<!-- END <name> -->`` markers, a
table rendered from ``benchmarks/results/<name>.json`` by the same code that wrote the
benchmark's own Markdown. ``geomanip bench readme`` rewrites those sections; a test checks
that they match, so a figure in the README is always one that a named command measured.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from geomanip.errors import ConfigError

BEGIN = "<!-- BEGIN {name} -->"
END = "<!-- END {name} -->"


def _demote(md: str) -> str:
    """Drop the document title and push remaining headings below the README's ``###``."""
    out = []
    for line in md.splitlines():
        if line.startswith("# "):
            continue
        if line.startswith("## "):
            line = "####" + line[2:]
        out.append(line)
    return "\n".join(out).strip()


def solver_section(results: dict[str, Any]) -> str:
    """The solver summary (no per-problem rows) and its command."""
    from geomanip.bench.solver_bench import markdown

    md = markdown(results)
    head = md.split("\n| problem |")[0]
    return (
        "Command: `geomanip bench solver` (results: `benchmarks/results/solver.json`, "
        "per-problem rows in `benchmarks/results/solver.md`).\n\n" + _demote(head)
    )


def metaworld_section(results: dict[str, Any]) -> str:
    """The MetaWorld tables beside the paper's Table 1, and the command."""
    from geomanip.bench.metaworld_runner import markdown_table

    s = results["summary"]
    proto = s["protocol"]
    seeds = proto["seeds"]
    seed_text = f"{min(seeds)}-{max(seeds)}" if seeds == list(range(min(seeds), max(seeds) + 1)) else ",".join(map(str, seeds))
    cmd = (
        f"geomanip bench metaworld --cameras {' '.join(proto['cameras'])} --seeds {seed_text} "
        f"--workers {s['machine'].get('workers')} --out benchmarks/results/metaworld.json"
    )
    return f"Command: `{cmd}`\n\n" + _demote(markdown_table(s))


SECTIONS: dict[str, Callable[[dict[str, Any]], str]] = {
    "solver": solver_section,
    "metaworld": metaworld_section,
}
"""README section name → renderer of ``benchmarks/results/<name>.json``."""


def render_sections(results_dir: Path) -> dict[str, str]:
    """Every section whose JSON exists, rendered."""
    out = {}
    for name, render in SECTIONS.items():
        path = results_dir / f"{name}.json"
        if path.exists():
            out[name] = render(json.loads(path.read_text()))
    return out


def update_readme(readme: Path, results_dir: Path) -> list[str]:
    """Rewrite the marked sections of ``readme``; returns the names rewritten."""
    text = readme.read_text()
    done = []
    for name, body in render_sections(results_dir).items():
        pattern = re.compile(re.escape(BEGIN.format(name=name)) + r".*?" + re.escape(END.format(name=name)), re.S)
        if not pattern.search(text):
            raise ConfigError(
                f"{readme} has no section {BEGIN.format(name=name)} … {END.format(name=name)}; "
                f"add the two marker lines where the {name} table belongs"
            )
        block = f"{BEGIN.format(name=name)}\n{body}\n{END.format(name=name)}"
        text = pattern.sub(lambda _m: block, text)  # noqa: B023 (used at once)
        done.append(name)
    readme.write_text(text)
    return done


def readme_section(readme_text: str, name: str) -> str | None:
    """The text between a section's markers, or None when absent."""
    m = re.search(re.escape(BEGIN.format(name=name)) + r"\n(.*?)\n" + re.escape(END.format(name=name)), readme_text, re.S)
    return m.group(1) if m else None
