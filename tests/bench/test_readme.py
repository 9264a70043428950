"""The README's result tables are exactly what the committed benchmark JSON renders to."""

from __future__ import annotations

from pathlib import Path

import pytest

from geomanip.bench.readme import SECTIONS, readme_section, render_sections, update_readme
from geomanip.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name", sorted(SECTIONS))
def test_readme_tables_match_committed_json(name: str) -> None:
    rendered = render_sections(ROOT / "benchmarks" / "results")
    if name not in rendered:
        pytest.skip(f"benchmarks/results/{name}.json is not committed yet")
    section = readme_section((ROOT / "README.md").read_text(), name)
    assert section is not None, f"README.md lacks the {name} section markers"
    assert section == rendered[name], "README figures differ from the JSON: run `geomanip bench readme`"


def test_update_rewrites_only_between_markers(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text("before\n<!-- BEGIN solver -->\nstale\n<!-- END solver -->\nafter\n")
    results = tmp_path / "results"
    results.mkdir()
    (results / "solver.json").write_text((ROOT / "benchmarks/results/solver.json").read_text())
    assert update_readme(readme, results) == ["solver"]
    text = readme.read_text()
    assert text.startswith("before\n") and text.endswith("after\n") and "stale" not in text
    assert "baseline_first" in text


def test_missing_markers_is_a_clear_error(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text("no markers here\n")
    results = tmp_path / "results"
    results.mkdir()
    (results / "solver.json").write_text((ROOT / "benchmarks/results/solver.json").read_text())
    with pytest.raises(ConfigError, match="BEGIN solver"):
        update_readme(readme, results)
