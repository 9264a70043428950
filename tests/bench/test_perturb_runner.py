"""The camera-perturbation grid: its rows and episodes, resume, summary maths, the table."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from geomanip.bench.metaworld_runner import (
    BenchProtocol,
    EpisodeSpec,
    row_key,
    run_benchmark,
)
from geomanip.bench.perturb_runner import (
    DEFAULT_EXTRA_CAMERAS,
    DEFAULT_PERTURBATIONS,
    PerturbProtocol,
    markdown_table,
    run_grid,
    within_envelope,
)
from geomanip.bench.readme import SECTIONS
from geomanip.envs.perturb import CameraPerturbation
from geomanip.errors import ConfigError


def fake_episode(spec: EpisodeSpec) -> dict[str, Any]:
    """Fails when the camera is rotated and the seed is odd, crashes on topview seed 2."""
    if spec.camera == "topview" and spec.seed == 2:
        raise RuntimeError("boom")
    ok = not ("extrinsic-rot" in spec.perturb and spec.seed % 2 == 1)
    return {"success": ok, "steps": 10, "wall_s": 0.5 + spec.seed, "replans": 0}


def small(**kw: Any) -> PerturbProtocol:
    base: dict[str, Any] = {"tasks": ("basketball", "hammer"), "seeds": (0, 1, 2, 3),
                            "perturbations": ("none", "depth-scale=1.03", "extrinsic-rot-deg=3"),
                            "uncalibrated": False}
    base.update(kw)
    return PerturbProtocol(**base)


def test_default_grid_has_the_issues_rows() -> None:
    """Baseline first, the perturbation rows, then corner4 and topview unperturbed, over
    the development seeds 0-9, and each of those again without self-calibration (a reference
    with no target); every episode key is distinct."""
    proto = PerturbProtocol()
    rows = proto.rows()
    n = len(DEFAULT_PERTURBATIONS) + 2
    assert [r.label for r in rows][:1] == ["none"] and len(rows) == 2 * n
    assert [r.label for r in rows][n - 2:n] == ["camera corner4", "camera topview"]
    assert all(r.self_calibrate for r in rows[:n])
    assert all(not r.self_calibrate and r.target is None and r.label.endswith(", uncalibrated")
               for r in rows[n:])
    assert proto.seeds == tuple(range(10)) and proto.seed_split == "development"
    specs = proto.specs()
    assert len(specs) == 2 * 11 * 10 * (3 * len(DEFAULT_PERTURBATIONS) + len(DEFAULT_EXTRA_CAMERAS))
    assert len({s.key for s in specs}) == len(specs)
    assert len(PerturbProtocol(uncalibrated=False).specs()) == len(specs) // 2
    for spec in DEFAULT_PERTURBATIONS:  # the defaults are canonical and parse
        assert CameraPerturbation.parse(spec).spec == spec


def test_every_default_perturbation_row_is_inside_the_envelope() -> None:
    """The issue's envelope: σ ≤ 1 cm, dropout ≤ 30 %, scale ±3 %, ≤ 3°, ≤ 2 cm; beyond is out."""
    for spec in DEFAULT_PERTURBATIONS:
        assert within_envelope(CameraPerturbation.parse(spec))
    for spec in ("depth-scale=1.04", "depth-scale=0.96", "extrinsic-rot-deg=3.5",
                 "extrinsic-trans-cm=2.5", "depth-noise=0.02", "depth-dropout=0.4"):
        assert not within_envelope(CameraPerturbation.parse(spec))


def test_repeated_rows_and_a_doubled_camera_are_refused() -> None:
    """Two spellings of one perturbation, or an extra camera already in the baseline, are errors."""
    with pytest.raises(ConfigError, match="repeat"):
        small(perturbations=("extrinsic-trans-cm=2", "extrinsic-trans-cm=2.0"))
    with pytest.raises(ConfigError, match="corner"):
        small(extra_cameras=("corner",))


def test_grid_summary_per_row_and_task_and_resume(tmp_path: Path) -> None:
    """Each row's rates come from its own episodes only; a re-run runs nothing again."""
    proto = small()
    out = tmp_path / "p.json"
    res = run_grid(proto, out, workers=1, episode_fn=fake_episode, progress=False,
                   markdown=tmp_path / "p.md")
    n_rows = 3 * 3 + 2  # three rows × three cameras + two camera rows
    assert res.ran == 2 * 4 * n_rows
    by = {r["label"]: r for r in res.summary["rows"]}
    assert by["none"]["overall"] == {"successes": 24, "n": 24, "rate": 1.0}
    assert by["extrinsic-rot-deg=3"]["per_task"]["hammer"] == {"successes": 6, "n": 12, "rate": 0.5}
    assert by["extrinsic-rot-deg=3"]["met"] is False and by["depth-scale=1.03"]["met"] is True
    assert by["camera topview"]["errors"] == 2 and by["camera topview"]["overall"]["n"] == 8
    assert by["camera topview"]["target"] == pytest.approx(0.90)
    assert by["none"]["target"] == pytest.approx(0.98)
    assert by["none"]["median_episode_wall_s"] == pytest.approx(2.0)
    again = run_grid(proto, out, workers=1, episode_fn=fake_episode, progress=False)
    assert again.ran == 0 and again.skipped == res.ran
    assert len(json.loads(out.read_text())["rows"]) == res.ran


def test_markdown_has_a_row_per_perturbation_and_a_column_per_task(tmp_path: Path) -> None:
    """The table's header names every task and overall; one table line per grid row."""
    res = run_grid(small(), tmp_path / "p.json", workers=1, episode_fn=fake_episode,
                   progress=False)
    md = markdown_table(res.summary)
    header = next(line for line in md.splitlines() if line.startswith("| perturbation |"))
    assert "| basketball | hammer | overall |" in header
    body = [line for line in md.splitlines() if line.startswith("| ") and "---" not in line][1:]
    assert [line.split(" | ")[0][2:] for line in body] == [r["label"] for r in res.summary["rows"]]
    assert "development split" in md and "--seeds 0-3" in md
    assert "**50.0** (12/24)" in md  # the rotated row: odd seeds fail
    section = SECTIONS["perturb"]({"summary": res.summary, "rows": []})
    assert "benchmarks/results/perturb.json" in section and "# " not in section.split("\n")[0]


def test_uncalibrated_reference_rows_are_their_own(tmp_path: Path) -> None:
    """With the reference rows, each perturbation runs twice (keys differ by
    ``|uncalibrated``), each summary row reads only its own episodes, and the table shows the
    reference's overall in its column."""

    def episode(spec: EpisodeSpec) -> dict[str, Any]:
        return {"success": spec.self_calibrate or spec.seed == 0, "steps": 1, "wall_s": 0.1}

    res = run_grid(small(uncalibrated=True, extra_cameras=()), tmp_path / "p.json", workers=1,
                   episode_fn=episode, progress=False)
    by = {r["label"]: r for r in res.summary["rows"]}
    assert by["extrinsic-rot-deg=3"]["overall"]["rate"] == 1.0
    assert by["extrinsic-rot-deg=3, uncalibrated"]["overall"]["rate"] == 0.25
    assert by["extrinsic-rot-deg=3, uncalibrated"]["target"] is None
    assert len({row_key(r) for r in res.rows}) == len(res.rows) == 2 * 3 * 3 * 2 * 4
    line = next(x for x in markdown_table(res.summary).splitlines()
                if x.startswith("| extrinsic-rot-deg=3 |"))
    assert "| 25.0 |" in line


def test_perturbed_and_plain_runs_share_a_file_without_mixing(tmp_path: Path) -> None:
    """bench metaworld --perturb rows are keyed by their spec; each summary reads its own."""
    out = tmp_path / "m.json"
    plain = BenchProtocol(tasks=("basketball",), cameras=("corner",), seeds=(0, 1), expert=False)
    rotated = BenchProtocol(tasks=("basketball",), cameras=("corner",), seeds=(0, 1),
                            expert=False, perturb="extrinsic-rot-deg=3")
    a = run_benchmark(plain, out, episode_fn=fake_episode, progress=False)
    b = run_benchmark(rotated, out, episode_fn=fake_episode, progress=False)
    assert a.ran == 2 and b.ran == 2 and len(b.rows) == 4
    assert a.summary["mean_success"] == 1.0 and b.summary["mean_success"] == 0.5
    assert b.summary["protocol"]["perturb"] == "extrinsic-rot-deg=3"
    assert {row_key(r) for r in b.rows} == {
        "geomanip|basketball|corner|0", "geomanip|basketball|corner|1",
        "geomanip|basketball|corner|0|perturb=extrinsic-rot-deg=3",
        "geomanip|basketball|corner|1|perturb=extrinsic-rot-deg=3"}


def test_real_episodes_under_a_perturbation(tmp_path: Path) -> None:
    """A real grid of two MetaWorld episodes: the perturbed row records its spec."""
    proto = PerturbProtocol(tasks=("button-press",), seeds=(0,), cameras=("corner",),
                            perturbations=("none", "extrinsic-rot-deg=1"), extra_cameras=())
    res = run_grid(proto, tmp_path / "p.json", workers=1, progress=False)
    rows = res.rows
    assert len(rows) == 4 and not any(r["error"] for r in rows)
    assert sorted(r.get("perturb") or "" for r in rows) == ["", "", "extrinsic-rot-deg=1",
                                                            "extrinsic-rot-deg=1"]
    assert sorted(r.get("self_calibrate", True) for r in rows) == [False, False, True, True]
    assert all(r["overall"]["n"] == 1 for r in res.summary["rows"])
    calibrated = [r for r in rows if r.get("self_calibrate", True)]
    assert all(r["calibrate_s"] > 0 for r in calibrated)
    assert all(r["calibrate_s"] == 0 for r in rows if r.get("self_calibrate") is False)
    md = markdown_table(res.summary)
    assert ", uncalibrated" not in md  # the reference is a column, not a line
    assert "| uncalibrated |" in md


def test_cli_runs_a_tiny_grid_and_refuses_bad_specs(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """`geomanip bench perturb` writes JSON + Markdown for the rows asked; a bad spec is exit 2
    with the valid keys; `bench metaworld --perturb` records its spec in the protocol."""
    from geomanip.cli import main

    out = tmp_path / "p.json"
    assert main(["bench", "perturb", "--tasks", "button-press", "--seeds", "0", "--cameras",
                 "corner", "--rows", "none", "depth-dropout=0.30", "--extra-cameras", "none",
                 "--no-uncalibrated", "--workers", "1", "--no-progress", "--out", str(out)]) == 0
    summary = json.loads(out.read_text())["summary"]
    assert [r["label"] for r in summary["rows"]] == ["none", "depth-dropout=0.3"]
    assert out.with_suffix(".md").exists()
    assert main(["bench", "perturb", "--rows", "depth-scale=9", "--out", str(out)]) == 2
    assert "valid: depth-scale" in capsys.readouterr().err
    mw = tmp_path / "m.json"
    assert main(["bench", "metaworld", "--tasks", "button-press", "--cameras", "corner",
                 "--seeds", "0", "--no-expert", "--workers", "1", "--no-progress",
                 "--perturb", "extrinsic-trans-cm=1.0", "--out", str(mw)]) == 0
    data = json.loads(mw.read_text())
    assert data["summary"]["protocol"]["perturb"] == "extrinsic-trans-cm=1"
    assert data["rows"][0]["perturb"] == "extrinsic-trans-cm=1"
