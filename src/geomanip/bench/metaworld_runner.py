"""The MetaWorld benchmark: many episodes in parallel processes, resumable, crash-tolerant.

Protocol (AVDC's, stricter than the released GeoManip runner): every task × camera × seed is
one episode with at most ``max_replans`` replans and ``max_steps`` environment steps; the
headline figure is the mean success over task × camera (no best-of, no skipped seeds). The
scripted experts run on the same tasks and seeds in the same run as the wall-time yardstick.

Durability: every finished episode is appended as one JSON line to a journal beside the
result file (``<out>.jsonl``, flushed and fsync'd) by the parent process only; the result
JSON itself is rewritten through a temporary file and :func:`os.replace` at the end (also
after an interruption), so it is always either the old or the new complete file. A re-run
reads both, skips every episode already recorded (errors included, unless
``retry_errors``), and never duplicates a row. The journal is deleted once a run has
finished and its rows are in the result file; it survives only a run that was killed.

A crashing episode becomes an error row (``"error": "<traceback>"``) and the run goes on. A
worker process that dies outright breaks its pool; the pool is rebuilt and the episodes that
were in flight are tried once more before they are recorded as errors.
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
import platform
import statistics
import tempfile
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from geomanip.errors import ConfigError
from geomanip.planning.planner import PlannerSpec

log = logging.getLogger(__name__)

PAPER_TASKS: tuple[str, ...] = (
    "basketball",
    "shelf-place",
    "button-press",
    "button-press-topdown",
    "handle-press",
    "assembly",
)
"""The six MetaWorld tasks of the paper's Table 1."""

AVDC_EXTRA_TASKS: tuple[str, ...] = (
    "door-open",
    "door-close",
    "faucet-open",
    "faucet-close",
    "hammer",
)
"""AVDC's other five MetaWorld tasks."""

ALL_TASKS: tuple[str, ...] = PAPER_TASKS + AVDC_EXTRA_TASKS
"""The eleven tasks of the AVDC protocol."""

PROTOCOL_CAMERAS: tuple[str, ...] = ("corner", "corner2", "corner3")
"""The three cameras of the AVDC protocol."""

PAPER_TABLE1_OVERALL: dict[str, float] = {
    "BC-Scratch": 15.3,
    "BC-R3M": 9.8,
    "UniPi": 1.8,
    "Diffusion Policy": 14.8,
    "AVDC": 38.0,
    "SceneFlow": 59.8,
    "GeoManip (paper)": 71.1,
}
"""The paper's Table 1, overall success in percent (six tasks)."""

PAPER_TABLE1_PER_TASK: dict[str, dict[str, float]] = {
    "BC-Scratch": {"basketball": 21.3, "shelf-place": 36.0, "button-press": 0.0,
                   "button-press-topdown": 0.0, "handle-press": 34.7, "assembly": 0.0},
    "BC-R3M": {"basketball": 0.0, "shelf-place": 0.0, "button-press": 36.0,
               "button-press-topdown": 4.0, "handle-press": 18.7, "assembly": 0.0},
    "UniPi": {"basketball": 0.0, "shelf-place": 0.0, "button-press": 6.7,
              "button-press-topdown": 0.0, "handle-press": 4.0, "assembly": 0.0},
    "Diffusion Policy": {"basketball": 8.0, "shelf-place": 0.0, "button-press": 40.0,
                         "button-press-topdown": 18.7, "handle-press": 21.3, "assembly": 1.3},
    "AVDC": {"basketball": 37.3, "shelf-place": 18.7, "button-press": 60.0,
             "button-press-topdown": 24.0, "handle-press": 81.3, "assembly": 6.7},
    "SceneFlow": {"basketball": 96.0, "shelf-place": 29.3, "button-press": 50.7,
                  "button-press-topdown": 96.0, "handle-press": 40.0, "assembly": 46.7},
    "GeoManip (paper)": {"basketball": 73.3, "shelf-place": 60.0, "button-press": 80.0,
                         "button-press-topdown": 73.3, "handle-press": 100.0, "assembly": 40.0},
}
"""The paper's Table 1 per task, percent (the paper reports its best camera per task)."""


@dataclass(frozen=True)
class BenchProtocol:
    """What a benchmark run covers and under which limits.

    Attributes:
        tasks: task names without ``-v3``.
        cameras: camera names (one camera per episode).
        seeds: layout seeds.
        max_replans: replans allowed per episode.
        max_steps: environment steps per episode.
        image_size: (width, height) of the rendered images, pixels.
        expert: whether to run the scripted experts on the same tasks and seeds.
        perturb: camera errors of every GeoManip episode, a canonical
            :class:`~geomanip.envs.perturb.CameraPerturbation` spec (``""``: none).
    """

    tasks: tuple[str, ...] = ALL_TASKS
    cameras: tuple[str, ...] = PROTOCOL_CAMERAS
    seeds: tuple[int, ...] = tuple(range(25))
    max_replans: int = 5
    max_steps: int = 500
    image_size: tuple[int, int] = (320, 240)
    expert: bool = True
    planner: PlannerSpec = field(default_factory=PlannerSpec)
    perturb: str = ""

    def to_json(self) -> dict[str, Any]:
        """The protocol as recorded in the summary."""
        return {
            "tasks": list(self.tasks),
            "cameras": list(self.cameras),
            "seeds": list(self.seeds),
            "max_replans": self.max_replans,
            "max_steps": self.max_steps,
            "image_size": list(self.image_size),
            "planner": self.planner.to_json(),
            "perturb": self.perturb,
        }


@dataclass(frozen=True)
class EpisodeSpec:
    """One unit of work: a GeoManip episode (``kind="geomanip"``) or an expert episode.

    Attributes:
        kind: ``"geomanip"`` or ``"expert"``.
        task: task name without ``-v3``.
        camera: the episode's camera (``None`` for the expert, which uses no images).
        seed: layout seed.
        max_replans: replans allowed.
        max_steps: steps allowed.
        image_size: (width, height) in pixels.
        planner: where the episode's program comes from (the built-in library by default).
        perturb: the camera perturbation's canonical spec (``""``: none).
        self_calibrate: the episode corrects its camera from the robot in the images (the
            default; False only for a comparison row).
    """

    kind: str
    task: str
    camera: str | None
    seed: int
    max_replans: int = 5
    max_steps: int = 500
    image_size: tuple[int, int] = (320, 240)
    planner: PlannerSpec = field(default_factory=PlannerSpec)
    perturb: str = ""
    self_calibrate: bool = True

    @property
    def key(self) -> str:
        """Identity of the episode in the journal:
        ``kind|task|camera|seed[|planner][|perturb=…][|uncalibrated]``."""
        return row_key({"kind": self.kind, "task": self.task, "camera": self.camera,
                        "seed": self.seed, "planner": self.planner.name,
                        "perturb": self.perturb, "self_calibrate": self.self_calibrate})


EpisodeFn = Callable[[EpisodeSpec], dict[str, Any]]
"""Runs one episode and returns its row fields (success, steps, wall_s, …). Must be a
module-level function so a spawned worker can import it."""


def row_key(row: dict[str, Any]) -> str:
    """The identity of a row: ``kind|task|camera|seed``, plus ``|<planner>`` for a GeoManip
    episode whose program did not come from the built-in library (so a resumed run never
    mixes an LLM-planned episode with a library one), plus ``|perturb=<spec>`` for one run
    under a camera perturbation, plus ``|uncalibrated`` for one run without the camera's
    self-calibration."""
    key = f"{row['kind']}|{row['task']}|{row.get('camera') or '-'}|{int(row['seed'])}"
    planner = row.get("planner") or "library"
    if row["kind"] != "expert" and planner != "library":
        key = f"{key}|{planner}"
    perturb = row.get("perturb") or ""
    if perturb and row["kind"] != "expert":
        key = f"{key}|perturb={perturb}"
    if row.get("self_calibrate", True) is False and row["kind"] != "expert":
        key = f"{key}|uncalibrated"
    return key


def parse_seeds(text: str) -> tuple[int, ...]:
    """``"0-24"`` → 0…24, ``"0,3,5-7"`` → (0, 3, 5, 6, 7).

    Raises:
        ConfigError: the text is not a list of integers and inclusive ranges.
    """
    seeds: list[int] = []
    for chunk in text.replace(" ", "").split(","):
        if not chunk:
            continue
        try:
            if "-" in chunk:
                lo, hi = chunk.split("-", 1)
                a, b = int(lo), int(hi)
                if b < a:
                    raise ValueError
                seeds.extend(range(a, b + 1))
            else:
                seeds.append(int(chunk))
        except ValueError:
            raise ConfigError(
                f"bad seed list {text!r}; expected integers and inclusive ranges, e.g. '0-24' "
                "or '0,3,5-7'"
            ) from None
    if not seeds:
        raise ConfigError(f"empty seed list {text!r}; expected e.g. '0-24'")
    return tuple(dict.fromkeys(seeds))


def episode_specs(protocol: BenchProtocol) -> list[EpisodeSpec]:
    """Every episode of ``protocol``: experts first (task × seed), then task × camera × seed."""
    specs: list[EpisodeSpec] = []
    common = {"max_replans": protocol.max_replans, "max_steps": protocol.max_steps,
              "image_size": protocol.image_size}
    if protocol.expert:
        specs += [EpisodeSpec("expert", t, None, s, **common)  # type: ignore[arg-type]
                  for t in protocol.tasks for s in protocol.seeds]
    specs += [EpisodeSpec("geomanip", t, c, s, **common, planner=protocol.planner,  # type: ignore[arg-type]
                          perturb=protocol.perturb)
              for t in protocol.tasks for c in protocol.cameras for s in protocol.seeds]
    return specs


def default_episode(spec: EpisodeSpec) -> dict[str, Any]:
    """The real episode: the scripted expert or a GeoManip episode with the library program."""
    if spec.kind == "expert":
        from geomanip.bench.expert import run_expert_episode

        res = run_expert_episode(spec.task, spec.seed, max_steps=spec.max_steps)
        return {"success": res.success, "steps": res.steps, "wall_s": res.wall_s,
                "construct_s": res.construct_s}
    from geomanip.execution.episode import EpisodeConfig, run_metaworld_episode

    assert spec.camera is not None
    config = EpisodeConfig(
        task=spec.task,
        seed=spec.seed,
        camera=spec.camera,
        max_replans=spec.max_replans,
        max_steps=spec.max_steps,
        image_size=spec.image_size,
        perturb=spec.perturb,
        self_calibrate=spec.self_calibrate,
    )
    if spec.planner.name == "library":
        return run_metaworld_episode(config).bench_row()
    from geomanip.planning.planner import run_planned_episode

    # Each episode records its model attempts in a folder of its own.
    run_dir = None
    if spec.planner.run_dir is not None:
        run_dir = Path(spec.planner.run_dir) / f"{spec.task}-{spec.camera}-seed{spec.seed}"
    result = run_planned_episode(spec.planner.build(run_dir=run_dir), config)
    return {**result.bench_row(), "planner": spec.planner.name}


def _run_guarded(fn: EpisodeFn, spec: EpisodeSpec) -> dict[str, Any]:
    """Run one episode; any exception becomes an error row. Runs inside the worker."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    t0 = time.perf_counter()
    row: dict[str, Any] = {"kind": spec.kind, "task": spec.task, "camera": spec.camera,
                           "seed": spec.seed}
    if spec.perturb:
        row["perturb"] = spec.perturb
    if not spec.self_calibrate:
        row["self_calibrate"] = False
    try:
        fields = fn(spec)
        row.update(fields)
        row.setdefault("wall_s", time.perf_counter() - t0)
        row.setdefault("error", None)
    except Exception:  # an episode's crash must not stop the benchmark
        row.update({"success": False, "steps": None, "wall_s": time.perf_counter() - t0,
                    "error": traceback.format_exc(limit=20)})
    row["success"] = bool(row.get("success", False))
    return row


def worker_init() -> None:
    """A benchmark worker process's environment: headless EGL rendering, one BLAS thread, and
    a watchdog that ends the worker when its parent is gone (a benchmark killed with a signal
    leaves no orphans holding an environment's memory and CPU)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    import threading

    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="parent-watchdog", daemon=True).start()


# ----------------------------------------------------------------------------- journal


def journal_path(out: Path) -> Path:
    """The JSONL journal beside ``out`` (``metaworld.json`` → ``metaworld.jsonl``)."""
    return out.with_suffix(".jsonl")


def load_rows(out: Path) -> dict[str, dict[str, Any]]:
    """Rows already recorded for ``out``: the result JSON's rows, then the journal's (a later
    row for the same key replaces an earlier one; a torn last journal line is ignored)."""
    rows: dict[str, dict[str, Any]] = {}
    if out.exists():
        try:
            data = json.loads(out.read_text())
            for row in data.get("rows", []):
                rows[row_key(row)] = row
        except (json.JSONDecodeError, KeyError, TypeError) as exc:
            raise ConfigError(
                f"{out} is not a benchmark result file ({exc}); move it away or pick another --out"
            ) from exc
    jpath = journal_path(out)
    if jpath.exists():
        for line in jpath.read_text().splitlines():
            line = line.strip()
            if not line:
                continue
            try:
                row = json.loads(line)
                rows[row_key(row)] = row
            except (json.JSONDecodeError, KeyError, TypeError, ValueError):
                log.warning("ignoring a torn journal line in %s", jpath)
    return rows


def _append_journal(jpath: Path, row: dict[str, Any]) -> None:
    with jpath.open("a") as fh:
        fh.write(json.dumps(row, sort_keys=True) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def write_json_atomic(path: Path, data: Any) -> None:
    """Write ``data`` as JSON (indent 1, a final newline) to ``path`` atomically
    (:func:`write_text_atomic`)."""
    write_text_atomic(path, json.dumps(data, indent=1, sort_keys=False) + "\n")


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` via a temporary file (flushed and fsync'd) and
    :func:`os.replace`, so ``path`` is always the old or the new complete file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


# ----------------------------------------------------------------------------- summary


def _median(values: Iterable[Any]) -> float | None:
    vals = [float(v) for v in values if v is not None]
    return statistics.median(vals) if vals else None


def _mean(values: Iterable[Any]) -> float | None:
    vals = [float(v) for v in values if v is not None]
    return statistics.fmean(vals) if vals else None


def machine_info(workers: int) -> dict[str, Any]:
    """Where the numbers were measured."""
    info: dict[str, Any] = {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "workers": workers,
        "mujoco_gl": os.environ.get("MUJOCO_GL", ""),
    }
    try:
        import mujoco

        info["mujoco"] = mujoco.__version__
    except Exception:  # pragma: no cover
        pass
    try:
        from importlib.metadata import version

        info["metaworld"] = version("metaworld")
    except Exception:  # pragma: no cover
        pass
    return info


def summarize(
    rows: Sequence[dict[str, Any]], protocol: BenchProtocol, machine: dict[str, Any]
) -> dict[str, Any]:
    """The summary of the rows that belong to ``protocol``.

    ``mean_success`` is the mean over task × camera of the per-cell success rate (error rows
    count as failures; cells without rows are left out and reported in ``missing``).
    """
    tasks, cameras, seeds = protocol.tasks, protocol.cameras, set(protocol.seeds)
    mine = [r for r in rows if r["kind"] == "geomanip" and r["task"] in tasks
            and r.get("camera") in cameras and int(r["seed"]) in seeds
            and (r.get("perturb") or "") == protocol.perturb
            and r.get("self_calibrate", True) is not False]
    experts = [r for r in rows if r["kind"] == "expert" and r["task"] in tasks
               and int(r["seed"]) in seeds]
    per_cell: dict[str, dict[str, float]] = {}
    for t in tasks:
        for c in cameras:
            cell = [r for r in mine if r["task"] == t and r["camera"] == c]
            if cell:
                per_cell.setdefault(t, {})[c] = sum(bool(r["success"]) for r in cell) / len(cell)
    per_task = {t: statistics.fmean(cams.values()) for t, cams in per_cell.items()}
    all_cells = [v for cams in per_cell.values() for v in cams.values()]
    best = {t: max(cams.items(), key=lambda kv: kv[1])[0] for t, cams in per_cell.items()}
    paper_cells = [v for t in PAPER_TASKS if t in per_cell for v in per_cell[t].values()]
    expected = len(tasks) * len(cameras) * len(seeds)
    return {
        "protocol": protocol.to_json(),
        "episodes": len(mine),
        "episodes_expected": expected,
        "errors": sum(1 for r in mine if r.get("error")),
        "mean_success": statistics.fmean(all_cells) if all_cells else None,
        "mean_success_paper_tasks": statistics.fmean(paper_cells) if paper_cells else None,
        "per_task": per_task,
        "per_task_camera": per_cell,
        "best_camera_per_task": best,
        "mean_replans": _mean([r.get("replans") for r in mine]),
        "median_episode_wall_s": _median(r.get("wall_s") for r in mine),
        "expert_median_episode_wall_s": _median(r.get("wall_s") for r in experts),
        "expert_median_episode_wall_with_construction_s": _median(
            (r.get("wall_s") or 0.0) + (r.get("construct_s") or 0.0) for r in experts
        ),
        "median_perceive_s": _median(r.get("perceive_s") for r in mine),
        "median_steps": _median(r.get("steps") for r in mine),
        "expert_median_steps": _median(r.get("steps") for r in experts),
        "per_task_median_wall_s": {t: _median(r.get("wall_s") for r in mine if r["task"] == t)
                                   for t in per_cell},
        "expert_per_task_median_wall_s": {
            t: _median(r.get("wall_s") for r in experts if r["task"] == t) for t in per_cell
        },
        "gt_mask_fallback_episodes": _fallback_counts(mine),
        "remembered_episodes": _fallback_counts(mine, "remembered_parts"),
        "median_calibrate_s": _median(r.get("calibrate_s") for r in mine),
        "expert_success": (sum(bool(r["success"]) for r in experts) / len(experts))
        if experts else None,
        "machine": machine,
    }


def _fallback_counts(rows: Sequence[dict[str, Any]], field_name: str = "gt_mask_parts") -> dict[str, int]:
    """Part → number of episodes that list it under ``field_name``: ``gt_mask_parts`` (a
    tiny part: fewer than 30 visible pixels, kept as those pixels) or ``remembered_parts``
    (unseen at some perception: its last seen cloud was used)."""
    counts: dict[str, int] = {}
    for r in rows:
        for part in r.get(field_name) or []:
            counts[part] = counts.get(part, 0) + 1
    return dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


def markdown_table(summary: dict[str, Any]) -> str:
    """The results beside the paper's Table 1 (percent)."""
    per_task: dict[str, float] = summary["per_task"]
    best: dict[str, str] = summary["best_camera_per_task"]
    cells: dict[str, dict[str, float]] = summary["per_task_camera"]
    proto = summary["protocol"]
    lines = [
        "# MetaWorld results",
        "",
        f"Protocol: {len(proto['tasks'])} tasks × cameras {', '.join(proto['cameras'])} × "
        f"{len(proto['seeds'])} seeds, {proto['image_size'][0]}×{proto['image_size'][1]} images, "
        f"≤ {proto['max_steps']} steps, ≤ {proto['max_replans']} replans; one camera per episode; "
        "a program is never edited during an episode.",
        f"Episodes: {summary['episodes']} of {summary['episodes_expected']}, "
        f"errors: {summary['errors']}."
        + (f" Camera perturbation: `{proto['perturb']}`." if proto.get("perturb") else ""),
        "",
        "## The paper's six tasks (success %; ours: the mean over the cameras, and the best "
        "camera per task, which is how the paper reports)",
        "",
        "| method | " + " | ".join(PAPER_TASKS) + " | overall |",
        "|---|" + "---|" * (len(PAPER_TASKS) + 1),
    ]
    for method, row in PAPER_TABLE1_PER_TASK.items():
        vals = " | ".join(f"{row[t]:.1f}" for t in PAPER_TASKS)
        lines.append(f"| {method} | {vals} | {PAPER_TABLE1_OVERALL[method]:.1f} |")

    def pct(t: str) -> str:
        return f"{100 * per_task[t]:.1f}" if t in per_task else "–"

    def best_pct(t: str) -> str:
        return f"{100 * cells[t][best[t]]:.1f}" if t in best else "–"

    ours_paper = [per_task[t] for t in PAPER_TASKS if t in per_task]
    overall = f"{100 * statistics.fmean(ours_paper):.1f}" if ours_paper else "–"
    lines.append("| **geomanip (this repo, mean of cameras)** | "
                 + " | ".join(pct(t) for t in PAPER_TASKS) + f" | **{overall}** |")
    best_vals = [cells[t][best[t]] for t in PAPER_TASKS if t in best]
    best_overall = f"{100 * statistics.fmean(best_vals):.1f}" if best_vals else "–"
    lines.append("| geomanip (best camera, the paper's reporting) | "
                 + " | ".join(best_pct(t) for t in PAPER_TASKS) + f" | {best_overall} |")
    ours_wall = summary.get("per_task_median_wall_s") or {}
    expert_wall = summary.get("expert_per_task_median_wall_s") or {}

    def wall(table: dict[str, Any], t: str) -> str:
        return f"{table[t]:.3f}" if table.get(t) is not None else "–"

    lines += ["", "## Every task (success %; median episode wall time, s)", "",
              "| task | " + " | ".join(proto["cameras"]) + " | mean | best camera | wall (ours) | wall (expert) |",
              "|---|" + "---|" * (len(proto["cameras"]) + 4)]
    for t in proto["tasks"]:
        if t not in cells:
            continue
        vals = " | ".join(f"{100 * cells[t][c]:.1f}" if c in cells[t] else "–"
                          for c in proto["cameras"])
        lines.append(f"| {t} | {vals} | {pct(t)} | {best[t]} | {wall(ours_wall, t)} | "
                     f"{wall(expert_wall, t)} |")
    ms = summary["mean_success"]

    def sec(key: str) -> str:
        v = summary.get(key)
        return "–" if v is None else f"{v:.3f}"

    ours_s, expert_s = summary.get("median_episode_wall_s"), summary.get("expert_median_episode_wall_s")
    ratio = f"{ours_s / expert_s:.1f}×" if ours_s and expert_s else "–"
    lines += [
        "",
        f"Mean over task × camera: **{100 * ms:.1f}%**" if ms is not None else "",
        "",
        f"Median episode wall time: {sec('median_episode_wall_s')} s; scripted expert "
        f"(same tasks and seeds, same machine, reset and steps only, as ours): "
        f"{sec('expert_median_episode_wall_s')} s; ours / expert = {ratio}. Median steps: ours "
        f"{summary.get('median_steps')}, expert {summary.get('expert_median_steps')}. The expert "
        f"including building its seeded environment: "
        f"{sec('expert_median_episode_wall_with_construction_s')} s. "
        f"Median time in perception (rendering depth + segmentation in one pass, parsing) per episode: "
        f"{sec('median_perceive_s')} s, of which the camera's self-calibration "
        f"{sec('median_calibrate_s')} s.",
        "The experts read the simulator state (they are the wall-time yardstick, not a method): "
        "they run on MetaWorld's goal-observable layouts of the same seed numbers.",
        "",
        "Tiny parts (1–29 visible pixels: the segmentation of the episode's own image is kept as "
        "it is, the paper's ground-truth mask for parts too small to select; nothing is ever "
        "rendered alone), episodes: "
        + (", ".join(f"{k} {v}" for k, v in (summary.get("gt_mask_fallback_episodes") or {}).items())
           or "none") + ". "
        "Parts unseen at some perception and taken from memory (their last seen cloud, valid "
        "while nothing could have moved them), episodes: "
        + (", ".join(f"{k} {v}" for k, v in (summary.get("remembered_episodes") or {}).items())
           or "none") + ".",
        "",
        f"Machine: {summary['machine'].get('platform')}, {summary['machine'].get('cpu_count')} "
        f"CPUs, {summary['machine'].get('workers')} workers.",
        "",
    ]
    return "\n".join(lines)


# ----------------------------------------------------------------------------- runner


@dataclass
class BenchOutcome:
    """What :func:`run_benchmark` did.

    Attributes:
        summary: the summary written to the result file.
        ran: episodes run in this invocation.
        skipped: episodes found already recorded.
    """

    summary: dict[str, Any]
    ran: int
    skipped: int
    rows: list[dict[str, Any]] = field(default_factory=list)


def run_benchmark(
    protocol: BenchProtocol,
    out: Path,
    *,
    workers: int = 1,
    episode_fn: EpisodeFn = default_episode,
    markdown: Path | None = None,
    progress: bool = True,
    retry_errors: bool = False,
    max_attempts: int = 2,
) -> BenchOutcome:
    """Run every episode of ``protocol`` not yet recorded in ``out`` and write the results.

    Args:
        protocol: tasks, cameras, seeds and limits.
        out: the result JSON; its journal is ``out.with_suffix('.jsonl')``.
        workers: worker processes (spawned; one environment each). ``1`` runs in-process.
        episode_fn: a module-level function running one episode (injectable for tests).
        markdown: where to write the Markdown table (``None``: not written).
        progress: show a tqdm progress bar on stderr.
        retry_errors: re-run episodes whose recorded row is an error.
        max_attempts: tries per episode when its worker process dies outright.
    """

    def write(rows: list[dict[str, Any]]) -> dict[str, Any]:
        summary = summarize(rows, protocol, machine_info(workers))
        write_json_atomic(out, {"summary": summary, "rows": rows})
        if markdown is not None:
            write_text_atomic(Path(markdown), markdown_table(summary))
        return summary

    return run_episodes(episode_specs(protocol), Path(out), write, workers=workers,
                        episode_fn=episode_fn, progress=progress, retry_errors=retry_errors,
                        max_attempts=max_attempts)


def run_episodes(
    specs: Sequence[EpisodeSpec],
    out: Path,
    write: Callable[[list[dict[str, Any]]], dict[str, Any]],
    *,
    workers: int = 1,
    episode_fn: EpisodeFn = default_episode,
    progress: bool = True,
    retry_errors: bool = False,
    max_attempts: int = 2,
    desc: str = "metaworld",
) -> BenchOutcome:
    """The machinery of every episode benchmark: run the ``specs`` not yet recorded in ``out``
    (or its journal) in ``workers`` processes, journal each finished row, and at the end (also
    after an interruption) call ``write(rows)`` with every row recorded for ``out``, sorted; it
    writes the result file(s) and returns the summary. See :func:`run_benchmark` for the
    arguments; the journal is deleted once a run has finished and ``write`` returned."""
    if workers < 1:
        raise ConfigError(f"--workers must be ≥ 1, got {workers}")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    jpath = journal_path(out)
    done = load_rows(out)
    if retry_errors:
        done = {k: r for k, r in done.items() if not r.get("error")}
    pending = [s for s in specs if s.key not in done]
    skipped = len(specs) - len(pending)
    log.info("%d episodes to run, %d already recorded in %s", len(pending), skipped, out)

    from tqdm import tqdm

    bar = tqdm(total=len(specs), initial=skipped, desc=desc, unit="ep",
               disable=not progress, dynamic_ncols=True)
    new_rows: list[dict[str, Any]] = []

    def record(row: dict[str, Any]) -> None:
        done[row_key(row)] = row
        new_rows.append(row)
        _append_journal(jpath, row)
        bar.update(1)
        ok = sum(1 for r in new_rows if r["kind"] == "geomanip" and r["success"])
        n = sum(1 for r in new_rows if r["kind"] == "geomanip")
        if n:
            bar.set_postfix_str(f"success {ok}/{n}")

    finished = False
    try:
        if workers == 1:
            for spec in pending:
                record(_run_guarded(episode_fn, spec))
        else:
            _run_pool(pending, workers, episode_fn, record, max_attempts)
        finished = True
    finally:
        bar.close()
        rows = sorted(done.values(), key=_sort_key)
        summary = write(rows)
        if finished:  # every row is in the result file now; the journal is redundant
            jpath.unlink(missing_ok=True)
    return BenchOutcome(summary=summary, ran=len(new_rows), skipped=skipped, rows=rows)


def _sort_key(row: dict[str, Any]) -> tuple[str, str, str, str, int]:
    return (row["kind"], row.get("perturb") or "", row["task"], row.get("camera") or "",
            int(row["seed"]))


def _run_pool(
    pending: list[EpisodeSpec],
    workers: int,
    episode_fn: EpisodeFn,
    record: Callable[[dict[str, Any]], None],
    max_attempts: int,
) -> None:
    """Keep ``workers`` episodes in flight; rebuild the pool if a worker dies.

    When a worker process dies, every episode in flight with it is a suspect; suspects are then
    re-run one at a time, so an episode that kills its worker alone (``max_attempts`` times) is
    recorded as an error and the innocent ones finish normally.
    """
    ctx = multiprocessing.get_context("spawn")
    queue = list(reversed(pending))
    suspects: list[EpisodeSpec] = []
    solo_deaths: dict[str, int] = {}
    while queue or suspects:
        solo = bool(suspects)
        limit = 1 if solo else workers
        pool = ProcessPoolExecutor(max_workers=limit, mp_context=ctx, initializer=worker_init)
        in_flight: dict[Future[dict[str, Any]], EpisodeSpec] = {}
        broken = False
        try:
            while (suspects if solo else queue) or in_flight:
                source = suspects if solo else queue
                while source and len(in_flight) < limit and not broken:
                    spec = source.pop()
                    try:
                        in_flight[pool.submit(_run_guarded, episode_fn, spec)] = spec
                    except BrokenProcessPool:
                        broken = True
                        source.append(spec)
                if not in_flight:
                    break
                finished, _ = wait(in_flight, return_when=FIRST_COMPLETED)
                for fut in finished:
                    spec = in_flight.pop(fut)
                    try:
                        record(fut.result())
                    except BrokenProcessPool:
                        broken = True
                        if solo:
                            n = solo_deaths[spec.key] = solo_deaths.get(spec.key, 0) + 1
                            if n >= max_attempts:
                                record(_error_row(spec, "the worker process running this "
                                                        f"episode died ({n} times, alone)"))
                            else:
                                suspects.append(spec)
                        else:
                            suspects.append(spec)
                    except Exception:
                        record(_error_row(spec, traceback.format_exc(limit=20)))
                if broken:
                    suspects.extend(in_flight.values())
                    in_flight.clear()
                    break
                if not solo and suspects:
                    break
        finally:
            pool.shutdown(wait=not broken, cancel_futures=True)


def _error_row(spec: EpisodeSpec, error: str) -> dict[str, Any]:
    row = {"kind": spec.kind, "task": spec.task, "camera": spec.camera, "seed": spec.seed,
           "success": False, "steps": None, "wall_s": None, "error": error}
    if spec.perturb:
        row["perturb"] = spec.perturb
    if not spec.self_calibrate:
        row["self_calibrate"] = False
    return row


def spec_to_json(spec: EpisodeSpec) -> dict[str, Any]:
    """A spec as plain JSON (for logs)."""
    return asdict(spec)
