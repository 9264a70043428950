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


def _drop_section(md: str, heading: str) -> str:
    """``md`` without the ``#### heading`` section (up to the next ``####``)."""
    return re.sub(rf"\n#### {re.escape(heading)}.*?(?=\n#### |\Z)", "", md, flags=re.S)


def corpus_section(results: dict[str, Any]) -> str:
    """The corpus benchmark: per split and per task beside the built-in programs, and why
    episodes failed (the per-layout rows and per-entry failures stay in ``corpus.md``)."""
    from geomanip.bench.corpus_runner import markdown_table

    md = _demote(markdown_table(results["summary"], []))
    md = _drop_section(md, "Per layout (all splits)")
    return md.replace("Command:", "Results: `benchmarks/results/corpus.json` (per-layout rows "
                      "and per-entry failures in `corpus.md`). Command:", 1)


def sandbox_section(results: dict[str, Any]) -> str:
    """Worker start and one batched evaluation, jailed and not, from the same run."""
    j, u, r = results["jailed"], results["unjailed"], results["ratio_jailed_over_unjailed"]
    m = results["machine"]
    b = results.get("before", {})
    rows = [
        "| | start median (ms) | start p95 (ms) | batch of "
        f"{results['batch_poses']} poses, median (ms) | batch p95 (ms) |",
        "|---|---|---|---|---|",
        f"| jailed | {j['start']['median_ms']:.1f} | {j['start']['p95_ms']:.1f} | "
        f"{j['batch']['median_ms']:.2f} | {j['batch']['p95_ms']:.2f} |",
        f"| unjailed (`--unsafe-no-jail`) | {u['start']['median_ms']:.1f} | "
        f"{u['start']['p95_ms']:.1f} | {u['batch']['median_ms']:.2f} | "
        f"{u['batch']['p95_ms']:.2f} |",
    ]
    before = (f" Before the jail (the issue's figures): start ~{b['start_ms']:.0f} ms, batch "
              f"~{b['batch_ms']:.0f} ms." if b else "")
    cmd = f"geomanip bench sandbox --repeats {j['starts']} --batches {j['batches'] // j['starts']}"
    return (
        f"Command: `{cmd}` (results: `benchmarks/results/sandbox.json`).\n\n"
        + "\n".join(rows)
        + f"\n\nJailed / unjailed, same run (ratio of medians): start {r['start']:.2f}×, batch "
        f"{r['batch']:.2f}×.{before} Machine: {m.get('platform')}, {m.get('cpus')} CPUs, "
        f"euid {m.get('euid')}; {j['starts']} starts and {j['batches']} batches per column."
    )


def perturb_section(results: dict[str, Any]) -> str:
    """The camera-perturbation grid: one row per perturbation (and other camera), one column
    per task, overall, the target and whether it is met; the command is in the table."""
    from geomanip.bench.perturb_runner import markdown_table

    return _demote(markdown_table(results["summary"])).replace(
        "Command:", "Results: `benchmarks/results/perturb.json`. Command:", 1)


def libero_section(results: dict[str, Any]) -> str:
    """The LIBERO tables: per suite (inits 0–49, 0–24, 25–49) beside the published table, per
    task, the timings, and the command (``"not run"`` wherever no episode ran)."""
    from geomanip.bench.libero_runner import markdown_table, span_text

    s = results["summary"]
    proto = s["protocol"]
    tasks = "" if proto.get("tasks") is None else f" --tasks {span_text(proto['tasks'])}"
    ray = " --ray" if (s.get("machine") or {}).get("ray") else ""
    cmd = (f"geomanip bench libero --suites {' '.join(proto['suites'])}{tasks} --inits "
           f"{span_text(proto['inits'])} --workers {(s.get('machine') or {}).get('workers')}"
           f"{ray} --out benchmarks/results/libero.json")
    return (f"Command: `{cmd}` (results: `benchmarks/results/libero.json`, tables also in "
            "`benchmarks/results/libero.md`)\n\n" + _demote(markdown_table(s)))


def web_section(results: dict[str, Any]) -> str:
    """The web agent's responsiveness: page load, edit → poses on screen, edit → 3D view,
    the backend's edit (the baseline of the same run), the targets, and the command."""
    rows = (("page load (new browser context → app ready)", "page_load"),
            ("edit → re-solved poses and stage table on screen", "edit_to_screen"),
            ("edit → 3D view redrawn with the new solve", "edit_to_3d_view"),
            ("backend edit alone (`AgentSession.edit`, baseline)", "backend_edit"))
    targets = results.get("targets_s", {})
    met = results.get("meets_targets", {})
    lines = ["| measure | median | p90 | target | met |", "|---|---|---|---|---|"]
    for label, key in rows:
        m = results[key]
        target = f"< {targets[key]:g} s" if key in targets else "—"
        ok = ("yes" if met.get(key) else "no") if key in met else "—"
        lines.append(f"| {label} | {1000 * m['median_s']:.0f} ms | {1000 * m['p90_s']:.0f} ms "
                     f"| {target} | {ok} |")
    machine = results.get("machine", {})
    ratio = results.get("ratio_edit_to_3d_view_over_backend")
    extra = f"; edit → 3D view / backend: {ratio:.0f}×" if ratio is not None else ""
    return (f"Command: `geomanip bench web --repeats {results['repeats']} --out "
            "benchmarks/results/web.json` (results: `benchmarks/results/web.json`)\n\n"
            f"Task: {results['task']}; {results['repeats']} samples per measure; "
            f"{machine.get('cpus')} CPUs, {machine.get('browser', 'Chromium (headless)')}.\n\n"
            + "\n".join(lines) + "\n\n"
            f"Edit on screen / backend: {results['ratio_edit_to_screen_over_backend']:.0f}×{extra} "
            "(the rest is the browser's event, the HTTP round trip and drawing).")


SECTIONS: dict[str, Callable[[dict[str, Any]], str]] = {
    "solver": solver_section,
    "metaworld": metaworld_section,
    "corpus": corpus_section,
    "sandbox": sandbox_section,
    "perturb": perturb_section,
    "libero": libero_section,
    "web": web_section,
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
