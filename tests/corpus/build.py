"""Render the corpus: every base plan in its layouts → ``src/geomanip/bench/corpus/``.

    .venv/bin/python -m tests.corpus.build          # rewrite the data files
    .venv/bin/python -m tests.corpus.build --check  # exit 1 if they are out of date

One JSON file per split and task (``<split>/<task>.json``, a list of entries). An entry::

    {"id": "basketball-02/headings", "split": "dev", "task": "basketball",
     "base": "basketball-02", "layout": "headings", "task_text": "...",
     "answer": "<the model's full answer>", "expected": "<the program, paper text form>",
     "compare_names": true}

Each base plan is rendered in five of the eight layouts (a rotation over the plans of a
split, so every layout covers every task); ``expected`` is the plan printed in the paper's
text form (:func:`tests.corpus.plan.expected_text`), never the output of the parser.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from geomanip.planning.planner import TASK_TEXT
from tests.corpus import bases_dev, bases_heldout
from tests.corpus.layouts import LAYOUTS, NAMELESS, spelled_out
from tests.corpus.plan import Plan, expected_text

ROOT = Path(__file__).resolve().parents[2] / "src" / "geomanip" / "bench" / "corpus"
LAYOUTS_PER_PLAN = 5
SPLITS: dict[str, tuple[Plan, ...]] = {"dev": bases_dev.PLANS, "heldout": bases_heldout.PLANS}


def layouts_for(index: int) -> tuple[str, ...]:
    names = list(LAYOUTS)
    return tuple(names[(index * 3 + k * 2 + index // 5) % len(names)] for k in range(LAYOUTS_PER_PLAN))


def entries() -> dict[tuple[str, str], list[dict[str, Any]]]:
    """(split, task) → its entries, in plan then layout order."""
    out: dict[tuple[str, str], list[dict[str, Any]]] = {}
    seen: set[str] = set()
    for split, plans in SPLITS.items():
        for i, plan in enumerate(plans):
            assert plan.id not in seen, plan.id
            seen.add(plan.id)
            text = TASK_TEXT[plan.task]
            for v, layout in enumerate(plan.layouts or layouts_for(i)):
                answer = LAYOUTS[layout](plan, text, i + v)
                expected = expected_text(spelled_out(plan) if layout == "json" else plan, text)
                out.setdefault((split, plan.task), []).append({
                    "id": f"{plan.id}/{layout}",
                    "split": split,
                    "task": plan.task,
                    "base": plan.id,
                    "layout": layout,
                    "task_text": text,
                    "answer": answer,
                    "expected": expected,
                    "compare_names": layout not in NAMELESS,
                })
    return out


def rendered() -> dict[Path, str]:
    return {ROOT / split / f"{task}.json": json.dumps(rows, indent=1, ensure_ascii=False) + "\n"
            for (split, task), rows in sorted(entries().items())}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only check the files are up to date")
    args = ap.parse_args(argv)
    files = rendered()
    stale = [p for p, text in files.items() if not p.exists() or p.read_text("utf-8") != text]
    if args.check:
        for p in stale:
            sys.stderr.write(f"out of date: {p}\n")
        return 1 if stale else 0
    for p in stale:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(files[p], encoding="utf-8")
    n = sum(len(json.loads(t)) for t in files.values())
    sys.stdout.write(f"{n} entries in {len(files)} files under {ROOT} ({len(stale)} rewritten)\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
