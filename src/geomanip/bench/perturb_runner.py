"""The camera-perturbation benchmark: the MetaWorld episodes under camera errors.

A grid of rows, each a camera perturbation (:class:`~geomanip.envs.perturb.CameraPerturbation`,
applied by :class:`~geomanip.envs.perturb.PerturbedEnv` to what the cameras report, never to
the scoring) over the protocol cameras, plus the unperturbed baseline in the same run and
one unperturbed row per other MetaWorld camera that sees the workspace. Every row × task ×
camera × seed is one ordinary episode (:func:`~geomanip.bench.metaworld_runner.default_episode`),
run by the MetaWorld benchmark's parallel, resumable, crash-tolerant machinery
(:func:`~geomanip.bench.metaworld_runner.run_episodes`; journal beside the result file).

Seeds: the default 0–9 are the DEVELOPMENT split (the seeds the system was tuned on); run
held-out seeds (e.g. ``--seeds 10-24``) for figures nobody tuned against. The summary says
which split it measured.

Targets (issue 9): inside the envelope (depth noise σ ≤ 10 mm, dropout ≤ 30 %, depth scale
within ±3 %, extrinsic rotation ≤ 3°, translation ≤ 2 cm, and combinations) ≥ 95 % over the
tasks; another camera that sees the workspace ≥ 90 %; the unperturbed baseline ≥ 98 %.
"""

from __future__ import annotations

import dataclasses
import statistics
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from geomanip.bench.metaworld_runner import (
    ALL_TASKS,
    PROTOCOL_CAMERAS,
    BenchOutcome,
    EpisodeFn,
    EpisodeSpec,
    default_episode,
    machine_info,
    run_episodes,
    write_json_atomic,
    write_text_atomic,
)
from geomanip.envs.perturb import CameraPerturbation, canonical_spec
from geomanip.errors import ConfigError

DEFAULT_PERTURBATIONS: tuple[str, ...] = (
    "",
    "depth-noise=0.005",
    "depth-noise=0.01",
    "depth-dropout=0.3",
    "depth-scale=0.97",
    "depth-scale=1.03",
    "extrinsic-rot-deg=2",
    "extrinsic-rot-deg=3",
    "extrinsic-trans-cm=2",
    "depth-noise=0.005,depth-dropout=0.1,depth-scale=1.02,extrinsic-rot-deg=2,extrinsic-trans-cm=1",
    "depth-noise=0.01,depth-dropout=0.3,depth-scale=1.03,extrinsic-rot-deg=3,extrinsic-trans-cm=2",
)
"""The default perturbation rows (canonical specs; ``""`` is the unperturbed baseline)."""

DEFAULT_EXTRA_CAMERAS: tuple[str, ...] = ("corner4", "topview")
"""MetaWorld cameras besides the protocol's three that see the workspace
(:data:`geomanip.envs.metaworld.PERCEPTION_CAMERAS`; ``behindGripper`` sits inside the arm and
``gripperPOV`` moves with the hand), each an unperturbed row."""

DEVELOPMENT_SEEDS: tuple[int, ...] = tuple(range(10))
"""The seeds the system was developed on; other seeds are held out."""

ENVELOPE = CameraPerturbation(depth_noise_m=0.01, depth_dropout=0.3, depth_scale=1.03,
                              extrinsic_rot_deg=3.0, extrinsic_trans_m=0.02)
"""The largest error of each kind inside the guaranteed envelope (depth scale: ±3 %)."""

TARGET_BASELINE = 0.98
TARGET_ENVELOPE = 0.95
TARGET_OTHER_CAMERA = 0.90


def within_envelope(p: CameraPerturbation) -> bool:
    """Whether every component of ``p`` is inside :data:`ENVELOPE` (scale within ±3 %)."""
    e = ENVELOPE
    return (p.depth_noise_m <= e.depth_noise_m and p.depth_dropout <= e.depth_dropout
            and abs(p.depth_scale - 1.0) <= e.depth_scale - 1.0 + 1e-12
            and p.extrinsic_rot_deg <= e.extrinsic_rot_deg
            and p.extrinsic_trans_m <= e.extrinsic_trans_m + 1e-12)


@dataclass(frozen=True)
class PerturbRow:
    """One row of the grid.

    Attributes:
        perturb: canonical perturbation spec (``""``: none).
        cameras: the cameras its episodes use (one per episode).
        kind: ``"baseline"``, ``"perturbation"`` or ``"camera"`` (an unperturbed other camera).
        self_calibrate: the episodes correct the camera from the robot in the images; a row
            without it is the same perturbation's reference (no target).
    """

    perturb: str
    cameras: tuple[str, ...]
    kind: str
    self_calibrate: bool = True

    @property
    def label(self) -> str:
        """The row's name: the spec, ``none`` for the baseline, ``camera <name>``; a reference
        row without self-calibration ends in ``, uncalibrated``."""
        name = f"camera {', '.join(self.cameras)}" if self.kind == "camera" else self.perturb or "none"
        return name if self.self_calibrate else f"{name}, uncalibrated"

    @property
    def target(self) -> float | None:
        """The success-rate target of issue 9 (None: outside the envelope or a reference row
        without self-calibration, no target)."""
        if not self.self_calibrate:
            return None
        if self.kind == "baseline":
            return TARGET_BASELINE
        if self.kind == "camera":
            return TARGET_OTHER_CAMERA
        return TARGET_ENVELOPE if within_envelope(CameraPerturbation.parse(self.perturb)) else None


@dataclass(frozen=True)
class PerturbProtocol:
    """What the grid covers.

    Attributes:
        tasks: task names without ``-v3``.
        seeds: layout seeds (default: the development split 0–9).
        cameras: the cameras of the baseline and every perturbation row.
        perturbations: canonical specs, one row each (``""``: the baseline).
        extra_cameras: other cameras, one unperturbed row each.
        max_replans, max_steps, image_size: the episode limits (the AVDC protocol's).
        uncalibrated: also run every row without the camera's self-calibration, in the same
            run, as its reference.
    """

    tasks: tuple[str, ...] = ALL_TASKS
    seeds: tuple[int, ...] = DEVELOPMENT_SEEDS
    cameras: tuple[str, ...] = PROTOCOL_CAMERAS
    perturbations: tuple[str, ...] = DEFAULT_PERTURBATIONS
    extra_cameras: tuple[str, ...] = DEFAULT_EXTRA_CAMERAS
    max_replans: int = 5
    max_steps: int = 500
    image_size: tuple[int, int] = (320, 240)
    uncalibrated: bool = True

    def __post_init__(self) -> None:
        specs = tuple(canonical_spec(s) for s in self.perturbations)
        if len(set(specs)) != len(specs):
            raise ConfigError(f"perturbation rows repeat: {', '.join(s or 'none' for s in specs)}")
        object.__setattr__(self, "perturbations", specs)
        clash = set(self.extra_cameras) & set(self.cameras)
        if clash and "" in specs:
            raise ConfigError(f"camera(s) {', '.join(sorted(clash))} are already in the baseline "
                              "row's cameras; list other cameras as extra rows")

    def rows(self) -> tuple[PerturbRow, ...]:
        """The grid's rows, in table order: the perturbations, then the other cameras."""
        out = [PerturbRow(s, self.cameras, "perturbation" if s else "baseline")
               for s in self.perturbations]
        out += [PerturbRow("", (c,), "camera") for c in self.extra_cameras]
        if self.uncalibrated:
            out += [dataclasses.replace(r, self_calibrate=False) for r in list(out)]
        return tuple(out)

    def specs(self) -> list[EpisodeSpec]:
        """Every episode: task × row × camera × seed (a camera row's and the baseline's
        episodes are ordinary unperturbed ones). Task-major, so that a worker keeps its
        environment (one per task, shared by every perturbation and camera) for long runs."""
        common: dict[str, Any] = {"max_replans": self.max_replans, "max_steps": self.max_steps,
                                  "image_size": self.image_size}
        return [EpisodeSpec("geomanip", t, c, s, perturb=row.perturb,
                            self_calibrate=row.self_calibrate, **common)
                for t in self.tasks for row in self.rows() for c in row.cameras
                for s in self.seeds]

    @property
    def seed_split(self) -> str:
        """``development`` (all seeds in 0–9), ``held-out`` (none) or ``mixed``."""
        dev = set(DEVELOPMENT_SEEDS)
        inside = sum(1 for s in self.seeds if s in dev)
        return "development" if inside == len(self.seeds) else "held-out" if inside == 0 else "mixed"

    def to_json(self) -> dict[str, Any]:
        return {
            "tasks": list(self.tasks),
            "seeds": list(self.seeds),
            "seed_split": self.seed_split,
            "cameras": list(self.cameras),
            "perturbations": list(self.perturbations),
            "extra_cameras": list(self.extra_cameras),
            "max_replans": self.max_replans,
            "max_steps": self.max_steps,
            "image_size": list(self.image_size),
            "uncalibrated": self.uncalibrated,
        }


def _rate(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    k = sum(bool(r["success"]) for r in rows)
    return {"successes": k, "n": len(rows), "rate": k / len(rows) if rows else None}


def _median(values: Sequence[Any]) -> float | None:
    vals = [float(v) for v in values if v is not None]
    return statistics.median(vals) if vals else None


def summarize_grid(rows: Sequence[dict[str, Any]], protocol: PerturbProtocol,
                   machine: dict[str, Any]) -> dict[str, Any]:
    """Per grid row: success per task (successes, n, rate) and overall (pooled over task ×
    camera × seed; with every cell run that is the mean over cells), errors, median episode
    wall time; error rows count as failures."""
    tasks, seeds = set(protocol.tasks), set(protocol.seeds)
    table = []
    for row in protocol.rows():
        mine = [r for r in rows if r["kind"] == "geomanip" and r["task"] in tasks
                and r.get("camera") in row.cameras and int(r["seed"]) in seeds
                and (r.get("perturb") or "") == row.perturb
                and (r.get("self_calibrate", True) is not False) == row.self_calibrate]
        target = row.target
        overall = _rate(mine)
        expected = len(protocol.tasks) * len(row.cameras) * len(protocol.seeds)
        table.append({
            "label": row.label,
            "kind": row.kind,
            "perturb": row.perturb,
            "self_calibrate": row.self_calibrate,
            "cameras": list(row.cameras),
            "target": target,
            "met": (overall["rate"] >= target - 1e-12
                    if target is not None and overall["rate"] is not None and overall["n"] == expected
                    else None),
            "episodes": len(mine),
            "episodes_expected": expected,
            "errors": sum(1 for r in mine if r.get("error")),
            "overall": overall,
            "per_task": {t: _rate([r for r in mine if r["task"] == t]) for t in protocol.tasks},
            "per_camera": {c: _rate([r for r in mine if r["camera"] == c]) for c in row.cameras},
            "median_episode_wall_s": _median([r.get("wall_s") for r in mine]),
            "median_calibrate_s": _median([r.get("calibrate_s") for r in mine]),
        })
    return {
        "protocol": protocol.to_json(),
        "note": ("seeds 0-9 are the development split (the system was developed on them); "
                 "held-out seeds, e.g. 10-24, are run with --seeds"),
        "rows": table,
        "machine": machine,
    }


def _seed_text(seeds: Sequence[int]) -> str:
    s = list(seeds)
    if s and s == list(range(min(s), max(s) + 1)):
        return f"{min(s)}-{max(s)}"
    return ",".join(map(str, s))


def command_line(summary: dict[str, Any]) -> str:
    """The command that reruns ``summary``'s grid (defaults left out)."""
    proto = summary["protocol"]
    parts = ["geomanip bench perturb", f"--seeds {_seed_text(proto['seeds'])}"]
    if proto["tasks"] != list(ALL_TASKS):
        parts.append("--tasks " + " ".join(proto["tasks"]))
    if proto["cameras"] != list(PROTOCOL_CAMERAS):
        parts.append("--cameras " + " ".join(proto["cameras"]))
    if proto["perturbations"] != list(DEFAULT_PERTURBATIONS):
        parts.append("--rows " + " ".join(f"'{s or 'none'}'" for s in proto["perturbations"]))
    if proto["extra_cameras"] != list(DEFAULT_EXTRA_CAMERAS):
        parts.append("--extra-cameras " + (" ".join(proto["extra_cameras"]) or "none"))
    if not proto.get("uncalibrated", False):
        parts.append("--no-uncalibrated")
    parts.append(f"--workers {summary['machine'].get('workers')}")
    return " ".join(parts)


def markdown_table(summary: dict[str, Any]) -> str:
    """One row per perturbation (and other camera), one column per task, plus overall."""
    proto = summary["protocol"]
    tasks = proto["tasks"]
    split = proto["seed_split"]
    n_seeds = len(proto["seeds"])
    lines = [
        "# Camera perturbations (MetaWorld)",
        "",
        f"Command: `{command_line(summary)}`",
        "",
        f"Seeds {_seed_text(proto['seeds'])} ({split} split"
        + ("; held-out seeds, e.g. 10-24, are run with `--seeds`" if split == "development" else "")
        + f"), {proto['image_size'][0]}×{proto['image_size'][1]} images, ≤ {proto['max_steps']} "
        f"steps, ≤ {proto['max_replans']} replans. Perturbation rows use cameras "
        f"{', '.join(proto['cameras'])} ({len(proto['cameras']) * n_seeds} episodes per task); "
        f"a camera row is that camera unperturbed ({n_seeds} per task). Only what the camera "
        "reports is perturbed (depth image, reported extrinsics); the extrinsic error is constant "
        "per episode and camera, drawn from the seed. Success %; target: issue 9's (≥ 98 % "
        "baseline, ≥ 95 % inside the envelope, ≥ 90 % another camera).",
        "",
        "| perturbation | " + " | ".join(tasks) + " | overall | target | uncalibrated | errors "
        "| wall (s) | calibration (s) |",
        "|---|" + "---|" * (len(tasks) + 6),
    ]
    reference = {(r["kind"], r["perturb"], tuple(r["cameras"])): r for r in summary["rows"]
                 if r.get("self_calibrate", True) is False}

    def pct(cell: dict[str, Any]) -> str:
        return "–" if cell["rate"] is None else f"{100 * cell['rate']:.0f}"

    for row in summary["rows"]:
        if row.get("self_calibrate", True) is False:
            continue
        o = row["overall"]
        overall = "–" if o["rate"] is None else f"**{100 * o['rate']:.1f}** ({o['successes']}/{o['n']})"
        target = "–" if row["target"] is None else f"{100 * row['target']:.0f}"
        if row["met"] is not None:
            target += " ✓" if row["met"] else " ✗"
        wall = "–" if row["median_episode_wall_s"] is None else f"{row['median_episode_wall_s']:.2f}"
        cal = row.get("median_calibrate_s")
        cal_s = "–" if cal is None else f"{cal:.3f}"
        ref = reference.get((row["kind"], row["perturb"], tuple(row["cameras"])))
        ref_s = ("–" if ref is None or ref["overall"]["rate"] is None
                 else f"{100 * ref['overall']['rate']:.1f}")
        lines.append(f"| {row['label']} | " + " | ".join(pct(row["per_task"][t]) for t in tasks)
                     + f" | {overall} | {target} | {ref_s} | {row['errors']} | {wall} | {cal_s} |")
    incomplete = [r["label"] for r in summary["rows"] if r["episodes"] < r["episodes_expected"]]
    m = summary["machine"]
    lines += [
        "",
        ("Incomplete rows (episodes missing): " + ", ".join(incomplete) + "." if incomplete
         else "Every row is complete."),
        f"Machine: {m.get('platform')}, {m.get('cpu_count')} CPUs, {m.get('workers')} workers; "
        "wall: median episode wall time; calibration: median time per episode in the camera's "
        "self-calibration; uncalibrated: overall success % of the same row and seeds without "
        "it, run in the same grid (–: not run).",
        "",
    ]
    return "\n".join(lines)


def run_grid(
    protocol: PerturbProtocol,
    out: Path,
    *,
    workers: int = 1,
    episode_fn: EpisodeFn = default_episode,
    markdown: Path | None = None,
    progress: bool = True,
    retry_errors: bool = False,
    max_attempts: int = 2,
) -> BenchOutcome:
    """Run every episode of the grid not yet recorded in ``out`` (resumable, as
    :func:`~geomanip.bench.metaworld_runner.run_benchmark`) and write the JSON (summary + rows)
    and, when ``markdown``, the table."""

    def write(rows: list[dict[str, Any]]) -> dict[str, Any]:
        summary = summarize_grid(rows, protocol, machine_info(workers))
        write_json_atomic(out, {"summary": summary, "rows": rows})
        if markdown is not None:
            write_text_atomic(Path(markdown), markdown_table(summary))
        return summary

    return run_episodes(protocol.specs(), Path(out), write, workers=workers,
                        episode_fn=episode_fn, progress=progress, retry_errors=retry_errors,
                        max_attempts=max_attempts, desc="perturb")
