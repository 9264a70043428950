"""The corpus benchmark: our own model-style answers, read by the real planner and run.

The corpus (``geomanip/bench/corpus/<split>/<task>.json``, see its README) holds answers a
vision-language model might write for our 11 MetaWorld tasks, each with the program it must
become. This module

* loads it (:func:`load_corpus`) and checks each answer statically (:func:`check_entry`):
  does it parse (``parse_text_answer``, the LLM planner's reader) into exactly its expected
  program; does every constraint map to a typed relation (``parse_relation``); does every flow
  parse (``program_flows``); does every part name map to a part of the task's scene;
* runs episodes (:func:`run_corpus_benchmark`): for every entry × seed, the real ``openai``
  client asks a local :class:`~geomanip.bench.answer_server.AnswerServer` (started here,
  serving the entry's answer as model ``corpus:<entry id>``) through the LLM planner
  (typed cost mode), and the accepted program runs as a MetaWorld episode
  (:func:`geomanip.planning.planner.run_planned_episode`); the built-in library program of
  each task runs on the same camera and seeds in the same run as the baseline.

Episodes run in spawned worker processes; each finished episode is appended to a journal
(``<out>.jsonl``) so a re-run with the same ``--out`` skips what is done. The result JSON
(summary, per-entry checks, episode rows) and a Markdown table are written atomically.
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
import statistics
import tempfile
import time
import traceback
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from geomanip.errors import ConfigError, GeomanipError
from geomanip.program.ir import TaskProgram

log = logging.getLogger(__name__)

SPLITS: tuple[str, ...] = ("dev", "heldout")
"""The corpus's splits: dev (readable while developing) and heldout (never tuned against)."""
EXTRA_SPLITS: tuple[str, ...] = ("firstsight", "firstsight2", "firstsight3")
"""Splits loaded only when named: firstsight (68 hand-written answers, measured once at first
sight on d6f0c7c; a dev split since, as fixes were made because of it) and firstsight2 (66 more,
by a second red team, measured once on 79e67c5); see the corpus README."""

SPLIT_NOTES: dict[str, str] = {
    "firstsight": "firstsight: measured once at first sight on d6f0c7c (parse exact 86.8 %, "
                  "success 21.1 % = 43/204; `benchmarks/results/corpus_firstsight.json`); the "
                  "row above is after fixes its failures prompted — a dev split now.",
    "firstsight2": "firstsight2: measured once at first sight on 79e67c5 (parse exact 92.4 %, "
                   "success 34.8 % = 69/198; `benchmarks/results/corpus_firstsight2.json`); a "
                   "later row is first sight only if no fix was made because of it.",
}
"""What a results table says beside a hand-written split's row: its one first-sight figure
(left out of the table of that first-sight run itself, :data:`FIRST_SIGHT_COMMITS`)."""
FIRST_SIGHT_COMMITS: dict[str, str] = {"firstsight": "d6f0c7c", "firstsight2": "79e67c5"}
"""The commit each hand-written split was measured on at first sight."""

DEFAULT_CAMERA = "corner"
DEFAULT_SEEDS: tuple[int, ...] = (0, 1, 2)
MODEL_PREFIX = "corpus:"


# ----------------------------------------------------------------------------- the corpus


@dataclass(frozen=True)
class CorpusEntry:
    """One answer of the corpus and the program it must become (see the corpus README)."""

    id: str
    split: str
    task: str
    base: str
    layout: str
    task_text: str
    answer: str
    expected: str
    compare_names: bool = True

    @property
    def model(self) -> str:
        """The model name the answer server serves this entry's answer under."""
        return MODEL_PREFIX + self.id


def load_corpus(
    splits: Sequence[str] = SPLITS, tasks: Sequence[str] | None = None
) -> tuple[CorpusEntry, ...]:
    """The corpus entries of ``splits`` (and ``tasks``, default all), in file order.

    Raises:
        ConfigError: an unknown split or task (the valid ones listed).
    """
    root = resources.files("geomanip.bench").joinpath("corpus")
    bad = [s for s in splits if s not in SPLITS + EXTRA_SPLITS]
    if bad:
        raise ConfigError(f"unknown corpus split(s) {', '.join(bad)}; splits: "
                          f"{', '.join(SPLITS + EXTRA_SPLITS)}")
    out: list[CorpusEntry] = []
    known: set[str] = set()
    for split in splits:
        folder = root.joinpath(split)
        for item in sorted(folder.iterdir(), key=lambda p: p.name):
            if not item.name.endswith(".json"):
                continue
            task = item.name.removesuffix(".json")
            known.add(task)
            if tasks is not None and task not in tasks:
                continue
            out += [CorpusEntry(**row) for row in json.loads(item.read_text("utf-8"))]
    if tasks is not None:
        missing = [t for t in tasks if t not in known]
        if missing:
            raise ConfigError(f"no corpus entries for task(s) {', '.join(missing)}; tasks: "
                              f"{', '.join(sorted(known))}")
    return tuple(out)


def expected_program(entry: CorpusEntry) -> TaskProgram:
    """The entry's expected program (its ``expected`` text, read by the text-form parser)."""
    from geomanip.program.text import parse_program

    return parse_program(entry.expected)


def _flow_key(flow: Any, stage: int, stage_count: int) -> tuple[Any, ...]:
    """The behaviour of the typed ``flow`` carried by ``stage`` of a ``stage_count``-stage
    program, as a comparable key (see :func:`compare_programs`)."""
    from geomanip.execution import flow as fl
    from geomanip.execution.predicates import split_negation

    def branch(condition: str, if_true: int, if_false: int, limit: int | None) -> tuple[Any, ...]:
        base, negated = split_negation(condition)
        if negated:
            if_true, if_false = if_false, if_true
        if if_true == if_false and limit is None:
            return ("go", if_true)
        return ("branch", base, if_true, if_false, limit)

    if isinstance(flow, fl.Next):
        return ("go", stage + 1)
    if isinstance(flow, fl.Goto):
        return ("go", flow.target)
    if isinstance(flow, fl.End):
        return ("go", stage_count + 1)
    if isinstance(flow, fl.RepeatN):
        return ("go", stage + 1) if flow.count == 1 else ("repeat", flow.count, flow.start)
    if isinstance(flow, fl.RepeatUntil):
        return branch(flow.condition, flow.exit, flow.start, flow.limit)
    assert isinstance(flow, fl.Branch)
    return branch(flow.condition, flow.if_true, flow.if_false, None)


def flows_equal(a: Any, b: Any, stage: int, stage_count: int) -> bool:
    """Whether two typed flows of ``stage`` behave the same (see :func:`compare_programs`)."""
    return _flow_key(a, stage, stage_count) == _flow_key(b, stage, stage_count)


def compare_programs(actual: TaskProgram, expected: TaskProgram, *, names: bool = True) -> list[str]:
    """How ``actual`` differs from ``expected`` (empty: the same program).

    Compared: the task, the number of stages, and per stage its kind, grasp target, sub-goal
    and path constraints (kind, references, description, note) and name (when ``names``).
    Flow constraints are equal when their texts are, or else when both read
    (``program_flows``) into typed flows **with the same behaviour** — after the stage, the
    same stage follows in every case:

    * "repeat from s until c, then e" is the branch "if c go to e, else s";
    * a branch on "not c" is the branch on "c" with its targets swapped ("retry stage 1 if the
      blue cube is not grasped" = "the blue cube is grasped (go to stage 2 if satisfied; go to
      stage 1 if not)"); conditions compare as normalised text (case, spaces, quotes, a final
      full stop) with one negation taken off (:func:`~geomanip.execution.predicates.split_negation`);
    * a branch whose two targets are one stage is a go-to; "go to the next stage", "repeat
      once" and no flow are the go-to of the next stage; "end the task", "go to stage N+1" and
      the next stage of the last stage are the same end;
    * a bound ("at most 3 times") is part of the behaviour.
    """
    diffs: list[str] = []
    if actual.task != expected.task:
        diffs.append(f"task {actual.task!r} != {expected.task!r}")
    if len(actual.stages) != len(expected.stages):
        return [*diffs, f"{len(actual.stages)} stages != {len(expected.stages)} expected: "
                f"{[s.name for s in actual.stages]}"]
    flows_differ = False
    for n, (a, e) in enumerate(zip(actual.stages, expected.stages, strict=True), 1):
        for what in ("kind", "grasp_target", "subgoals", "paths") + (("name",) if names else ()):
            va, ve = getattr(a, what), getattr(e, what)
            if va != ve:
                diffs.append(f"stage {n} {what}: {va!r} != expected {ve!r}")
        if a.flow != e.flow:
            flows_differ = True
    if flows_differ:
        from geomanip.execution.flow import program_flows

        count = len(expected.stages)
        try:
            fa = [_flow_key(f, i, count) for i, f in enumerate(program_flows(actual), 1)]
            fe = [_flow_key(f, i, count) for i, f in enumerate(program_flows(expected), 1)]
        except GeomanipError as exc:
            diffs.append(f"flows differ in text and do not both read: {exc}".split("\n")[0])
        else:
            for n, (x, y) in enumerate(zip(fa, fe, strict=True), 1):
                if x != y:
                    diffs.append(f"stage {n} flow: {x!r} != expected {y!r}")
    return diffs


@dataclass(frozen=True)
class EntryCheck:
    """The static checks of one entry.

    Attributes:
        id: the entry.
        parsed: the answer parsed (``parse_text_answer``).
        matches: it parsed into exactly the expected program.
        cause: why not (the first failing check, as ``"<area>: <error class>"``), or None.
        detail: the first line of that failure.
        constraints: constraints in the expected program; ``typed``: how many map to a
            typed relation; ``untyped``: the descriptions that do not.
        flows_ok: every flow of the expected program reads and its conditions are decided
            by the default predicates (``check_flows``, as the planner accepts); ``parts_ok``:
            every part name maps to a known part of the task's scene (:func:`resolve_part`: a
            part word that falls back to the whole object is unknown; ``bad_parts`` lists the
            others).
    """

    id: str
    parsed: bool
    matches: bool
    cause: str | None
    detail: str
    constraints: int
    typed: int
    untyped: tuple[str, ...]
    flows_ok: bool
    parts_ok: bool
    bad_parts: tuple[str, ...]


def resolve_part(task: str, part: Any) -> None:
    """Raise PerceptionError unless ``part`` (a PartRef) names a part of ``task``'s scene: an
    object the scene has and a part word (or geometry word) that object's vocabulary knows. A
    part word it does not know, which the selector maps to the whole object
    (:attr:`~geomanip.perception.selection.Resolution.fallback`, listed by
    :func:`~geomanip.perception.selection.fallback_parts`), is unknown here too."""
    from geomanip.envs.metaworld_scene import metaworld_vocabulary
    from geomanip.errors import PerceptionError
    from geomanip.perception.selection import LabelSelector

    resolution = LabelSelector.from_vocabulary(metaworld_vocabulary(task)).resolve_part(part)
    if resolution.fallback:
        raise PerceptionError(f"{part.key!r} is not a known part: the selector falls back to "
                              f"the whole object ({resolution.text})")


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().split("\n")[0]
    return f"{type(exc).__name__}: {text[:300]}"


def check_entry(entry: CorpusEntry) -> EntryCheck:
    """Run the static checks of one entry (see :class:`EntryCheck`)."""
    from geomanip.constraints.relations import parse_relation
    from geomanip.envs.metaworld_scene import metaworld_vocabulary
    from geomanip.execution.flow import program_flows
    from geomanip.perception.selection import LabelSelector
    from geomanip.planning.llm_planner import check_flows, parse_text_answer

    expected = expected_program(entry)
    cause: str | None = None
    detail = ""
    parsed = matches = False
    try:
        actual = parse_text_answer(entry.answer, entry.task_text)
        parsed = True
    except GeomanipError as exc:
        cause, detail = f"parse: {type(exc).__name__}", _first_line(exc)
    else:
        diffs = compare_programs(actual, expected, names=entry.compare_names)
        matches = not diffs
        if diffs:
            cause, detail = "parse: wrong program", "; ".join(diffs)[:400]
    untyped: list[str] = []
    total = 0
    for st in expected.stages:
        for c in st.constraints:
            total += 1
            try:
                parse_relation(c)
            except GeomanipError as exc:
                untyped.append(f"{c.description} ({_first_line(exc)[:120]})")
    if untyped and cause is None:
        cause, detail = "relation: no typed relation", untyped[0]
    flows_ok = True
    try:
        program_flows(expected)
        check_flows(expected, scene=LabelSelector.from_vocabulary(metaworld_vocabulary(entry.task)))
    except GeomanipError as exc:
        flows_ok = False
        if cause is None:
            cause, detail = "flow: unreadable or undecidable", _first_line(exc)
    bad: list[str] = []
    for part in expected.parts:
        if part.is_robot:
            continue
        try:
            resolve_part(entry.task, part)
        except GeomanipError:
            bad.append(part.key)
    if bad and cause is None:
        cause, detail = "part: unknown name", ", ".join(bad)
    return EntryCheck(entry.id, parsed, matches, cause, detail, total, total - len(untyped),
                      tuple(untyped), flows_ok, not bad, tuple(bad))


# ----------------------------------------------------------------------------- episodes


@dataclass(frozen=True)
class CorpusEpisode:
    """One episode: a corpus entry's answer planned and run (``kind="corpus"``), or the
    built-in program of the task (``kind="library"``, ``entry`` empty)."""

    kind: str
    task: str
    camera: str
    seed: int
    entry: str = ""
    base_url: str = ""
    max_replans: int = 5
    max_steps: int = 500
    image_size: tuple[int, int] = (320, 240)

    @property
    def key(self) -> str:
        return episode_key(asdict(self))


def episode_key(row: dict[str, Any]) -> str:
    """``kind|entry-or-task|camera|seed``: the identity of an episode row in the journal."""
    return f"{row['kind']}|{row.get('entry') or row['task']}|{row['camera']}|{int(row['seed'])}"


def run_corpus_episode(ep: CorpusEpisode) -> dict[str, Any]:
    """Run one episode; return its row (a planner refusal is a row with ``planned`` False)."""
    from geomanip.errors import LLMError
    from geomanip.execution.episode import EpisodeConfig, run_metaworld_episode

    config = EpisodeConfig(task=ep.task, seed=ep.seed, camera=ep.camera,
                           max_replans=ep.max_replans, max_steps=ep.max_steps,
                           image_size=ep.image_size)
    if ep.kind == "library":
        return {**run_metaworld_episode(config).bench_row(), "planned": True}
    from geomanip.llm.config import LLMConfig
    from geomanip.planning.planner import PlannerSpec, run_planned_episode

    llm = LLMConfig(base_url=ep.base_url, model=MODEL_PREFIX + ep.entry, api_key_env="",
                    timeout_s=30.0, max_retries=1, backoff_s=0.05, backoff_max_s=0.1,
                    repair_attempts=1, cache_dir=Path(tempfile.gettempdir())
                    / f"geomanip-corpus-cache-{os.getpid()}")
    planner = PlannerSpec("llm", llm).build()
    try:
        result = run_planned_episode(planner, config)
    except LLMError as exc:
        return {"success": False, "planned": False, "steps": 0, "error": None,
                "refusal": _first_line(exc)}
    return {**result.bench_row(), "planned": True}


def _run_guarded(fn: Callable[[CorpusEpisode], dict[str, Any]], ep: CorpusEpisode) -> dict[str, Any]:
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    t0 = time.perf_counter()
    row: dict[str, Any] = {"kind": ep.kind, "task": ep.task, "camera": ep.camera,
                           "seed": ep.seed, "entry": ep.entry}
    try:
        row.update(fn(ep))
        row.setdefault("error", None)
    except Exception as exc:  # an episode's crash must not stop the benchmark
        row.update({"success": False, "planned": True, "steps": None,
                    "error": traceback.format_exc(limit=12), "error_type": type(exc).__name__,
                    "message": _first_line(exc)})
    row["wall_s"] = round(time.perf_counter() - t0, 4)
    row["success"] = bool(row.get("success", False))
    return row


def _worker_init() -> None:
    from geomanip.bench.metaworld_runner import worker_init

    worker_init()
    logging.getLogger("geomanip").setLevel(logging.ERROR)


# ----------------------------------------------------------------------------- summary


def _rate(num: int, den: int) -> float | None:
    return num / den if den else None


def episode_cause(row: dict[str, Any], check: EntryCheck | None) -> str | None:
    """Why a failed episode failed, in a few words (None for a success)."""
    if row["success"]:
        return None
    if not row.get("planned", True):
        return "refused by the planner: " + (check.cause if check and check.cause else "other")
    if row.get("error"):
        kind = row.get("error_type")
        if not kind:  # the episode recorded its own error: "<ErrorClass>: <message>"
            last = str(row["error"]).strip().splitlines()[-1]
            head = last.split(":", 1)[0].strip()
            kind = head if head.isidentifier() else "exception"
        return f"episode error: {kind}"
    return "ran, task not achieved"


def _group(rows: Sequence[dict[str, Any]], checks: dict[str, EntryCheck],
           entries: Sequence[CorpusEntry]) -> dict[str, Any]:
    ck = [checks[e.id] for e in entries]
    cons = sum(c.constraints for c in ck)
    ok = sum(bool(r["success"]) for r in rows)
    return {
        "entries": len(entries),
        "parse_exact": sum(c.matches for c in ck),
        "parse_rate": _rate(sum(c.matches for c in ck), len(ck)),
        "constraints": cons,
        "typed": sum(c.typed for c in ck),
        "typed_rate": _rate(sum(c.typed for c in ck), cons),
        "flows_ok_rate": _rate(sum(c.flows_ok for c in ck), len(ck)),
        "parts_ok_rate": _rate(sum(c.parts_ok for c in ck), len(ck)),
        "episodes": len(rows),
        "planned": sum(bool(r.get("planned")) for r in rows),
        "successes": ok,
        "success_rate": _rate(ok, len(rows)),
    }


def summarize(
    rows: Sequence[dict[str, Any]],
    entries: Sequence[CorpusEntry],
    checks: dict[str, EntryCheck],
    protocol: dict[str, Any],
) -> dict[str, Any]:
    """Rates per split, per task and overall, the library baseline, and failure causes."""
    by_id = {e.id: e for e in entries}
    corpus = [r for r in rows if r["kind"] == "corpus" and r["entry"] in by_id]
    library = [r for r in rows if r["kind"] == "library"]
    tasks = sorted({e.task for e in entries})

    def lib(task: str | None) -> dict[str, Any]:
        sel = [r for r in library if task is None or r["task"] == task]
        ok = sum(bool(r["success"]) for r in sel)
        return {"episodes": len(sel), "successes": ok, "success_rate": _rate(ok, len(sel))}

    per_split = {s: _group([r for r in corpus if by_id[r["entry"]].split == s], checks,
                           [e for e in entries if e.split == s])
                 for s in SPLITS + EXTRA_SPLITS if any(e.split == s for e in entries)}
    per_task = {t: {**_group([r for r in corpus if r["task"] == t], checks,
                             [e for e in entries if e.task == t]), "library": lib(t)}
                for t in tasks}
    per_layout = {lay: _group([r for r in corpus if by_id[r["entry"]].layout == lay], checks,
                              [e for e in entries if e.layout == lay])
                  for lay in sorted({e.layout for e in entries})}
    causes = Counter(c for r in corpus if (c := episode_cause(r, checks.get(r["entry"]))))
    static = Counter(checks[e.id].cause for e in entries if checks[e.id].cause)
    return {
        "protocol": protocol,
        "overall": {**_group(corpus, checks, entries), "library": lib(None)},
        "per_split": per_split,
        "per_task": per_task,
        "per_layout": per_layout,
        "episode_failure_causes": dict(causes.most_common()),
        "static_failure_causes": dict(static.most_common()),
        "errors": sum(1 for r in corpus + library if r.get("error")),
        "median_episode_wall_s": statistics.median([r["wall_s"] for r in corpus])
        if corpus else None,
    }


def _pct(v: float | None) -> str:
    return "–" if v is None else f"{100 * v:.1f}"


def markdown_table(summary: dict[str, Any], checks: Iterable[EntryCheck]) -> str:
    """The results as Markdown: per split, per task (beside the built-in programs), per
    layout, and the failure causes."""
    p = summary["protocol"]
    head = ("| | entries | parse exact % | typed constraints % | flows read % | parts known % "
            "| episodes | planned | success % |")
    rule = "|---|" + "---|" * 8

    def row(name: str, g: dict[str, Any]) -> str:
        return (f"| {name} | {g['entries']} | {_pct(g['parse_rate'])} | {_pct(g['typed_rate'])} | "
                f"{_pct(g['flows_ok_rate'])} | {_pct(g['parts_ok_rate'])} | {g['episodes']} | "
                f"{g['planned']} | {_pct(g['success_rate'])} |")

    lib = summary["overall"]["library"]
    lines = [
        "# Corpus benchmark",
        "",
        f"Command: `{p.get('command', 'geomanip bench corpus')}`",
        "",
        f"Protocol: every corpus entry's answer served by a local OpenAI-compatible server to the "
        f"real `openai` client of the LLM planner (text mode, typed cost mode, "
        f"{p['repair_attempts']} attempt), the accepted program run as a MetaWorld episode; camera "
        f"{p['camera']}, seeds {', '.join(map(str, p['seeds']))}, {p['image_size'][0]}×"
        f"{p['image_size'][1]} images, ≤ {p['max_steps']} steps, ≤ {p['max_replans']} replans. "
        f"Baseline: the built-in programs (`programs/metaworld/`) on the same camera and seeds, "
        f"same run.",
        "",
        "## Per split",
        "",
        head, rule,
        *[row(s, g) for s, g in summary["per_split"].items()],
        row("**all**", summary["overall"]),
        "",
        f"Built-in programs, same tasks, camera and seeds: {lib['successes']}/{lib['episodes']} "
        f"episodes = **{_pct(lib['success_rate'])} %**.",
        *[f"\n{note}" for s in summary["per_split"] if (note := SPLIT_NOTES.get(s, ""))
          and not str(p.get("commit") or "").startswith(FIRST_SIGHT_COMMITS[s])],
        "",
        "## Per task (all splits)",
        "",
        head.replace("| success % |", "| success % | built-in success % |"),
        rule + "---|",
    ]
    for t, g in summary["per_task"].items():
        lines.append(row(t, g) + f" {_pct(g['library']['success_rate'])} |")
    lines += ["", "## Per layout (all splits)", "", head, rule,
              *[row(lay, g) for lay, g in summary["per_layout"].items()], "",
              "## Why episodes failed", "", "| cause | episodes |", "|---|---|"]
    lines += [f"| {c} | {n} |" for c, n in summary["episode_failure_causes"].items()] or ["| none | 0 |"]
    lines += ["", "## Static checks that failed (entries; the first failing check of each)", "",
              "| cause | entries |", "|---|---|"]
    lines += [f"| {c} | {n} |" for c, n in summary["static_failure_causes"].items()] or ["| none | 0 |"]
    failing = [c for c in checks if c.cause]
    if failing:
        lines += ["", "## Entries failing a static check", "", "| entry | cause | detail |",
                  "|---|---|---|"]
        lines += [f"| {c.id} | {c.cause} | {c.detail.replace('|', '/')[:200]} |" for c in failing]
    m = summary["protocol"].get("machine", {})
    lines += ["", f"Episode errors: {summary['errors']}. Median episode wall time (planning "
              f"included): {summary['median_episode_wall_s']} s. Machine: {m.get('platform')}, "
              f"{m.get('cpu_count')} CPUs, {m.get('workers')} workers; wall time {p.get('wall_s')} s "
              "(summed over the invocations of a resumed run).", ""]
    return "\n".join(lines)


# ----------------------------------------------------------------------------- runner


@dataclass
class CorpusOutcome:
    """What :func:`run_corpus_benchmark` did."""

    summary: dict[str, Any]
    ran: int
    skipped: int
    rows: list[dict[str, Any]] = field(default_factory=list)
    checks: dict[str, EntryCheck] = field(default_factory=dict)


def _journal(out: Path) -> Path:
    return out.with_suffix(".jsonl")


def _load_rows(out: Path) -> dict[str, dict[str, Any]]:
    rows: dict[str, dict[str, Any]] = {}
    if out.exists():
        try:
            for r in json.loads(out.read_text()).get("rows", []):
                rows[episode_key(r)] = r
        except (json.JSONDecodeError, KeyError, TypeError, AttributeError) as exc:
            raise ConfigError(f"{out} is not a corpus result file ({exc}); move it away or "
                              "pick another --out") from exc
    j = _journal(out)
    if j.exists():
        for line in j.read_text().splitlines():
            try:
                r = json.loads(line)
                rows[episode_key(r)] = r
            except (json.JSONDecodeError, KeyError, TypeError, ValueError):
                log.warning("ignoring a torn journal line in %s", j)
    return rows


def code_commit() -> str | None:
    """The git commit of the checkout this package runs from (``git rev-parse HEAD``, with
    ``+dirty`` when tracked files differ from it), or None outside a git checkout. Episode rows
    carry it, so a resumed run reuses only rows measured on the same code."""
    import subprocess

    root = Path(__file__).resolve().parents[3]
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                "--untracked-files=no"], capture_output=True, text=True,
                               timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return head + ("+dirty" if dirty else "") if head else None


def run_corpus_benchmark(
    entries: Sequence[CorpusEntry],
    out: Path,
    *,
    camera: str = DEFAULT_CAMERA,
    seeds: Sequence[int] = DEFAULT_SEEDS,
    workers: int = 2,
    max_replans: int = 5,
    max_steps: int = 500,
    image_size: tuple[int, int] = (320, 240),
    markdown: Path | None = None,
    progress: bool = True,
    retry_errors: bool = False,
    command: str = "geomanip bench corpus",
    episode_fn: Callable[[CorpusEpisode], dict[str, Any]] = run_corpus_episode,
) -> CorpusOutcome:
    """Check every entry, run its episodes and the library baseline, write the results.

    Resumable: episodes already in ``out`` (or its journal) are skipped; a row is keyed by
    kind, entry (or task), camera and seed, and the answer server's port is not part of it.
    Only rows measured on the same code (:func:`code_commit`, recorded in every row and in the
    protocol) are reused: a run on another commit measures everything afresh.
    """
    from geomanip.bench.answer_server import AnswerServer
    from geomanip.bench.metaworld_runner import machine_info, write_json_atomic, write_text_atomic

    if workers < 1:
        raise ConfigError(f"--workers must be ≥ 1, got {workers}")
    if not entries:
        raise ConfigError("no corpus entries selected; check --splits, --tasks and --entries")
    t_start = time.perf_counter()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    checks = {e.id: check_entry(e) for e in entries}
    commit = code_commit()
    loaded = _load_rows(out)
    done = {k: r for k, r in loaded.items() if commit is not None and r.get("commit") == commit}
    if len(done) < len(loaded):
        log.warning("%d earlier rows in %s were measured on other code (this checkout: %s); "
                    "measuring them afresh", len(loaded) - len(done), out, commit or "unknown")
    prev_wall = 0.0  # a resumed run adds its wall time to the earlier invocations'
    if done and out.exists():
        prev_wall = float(json.loads(out.read_text())["summary"]["protocol"].get("wall_s") or 0.0)
    if retry_errors:
        done = {k: r for k, r in done.items() if not r.get("error")}
    tasks = sorted({e.task for e in entries})
    common = {"camera": camera, "max_replans": max_replans, "max_steps": max_steps,
              "image_size": tuple(image_size)}
    protocol = {"camera": camera, "seeds": list(seeds), "max_replans": max_replans,
                "max_steps": max_steps, "image_size": list(image_size), "repair_attempts": 1,
                "cost_mode": "typed", "splits": sorted({e.split for e in entries}),
                "tasks": tasks, "command": command, "commit": commit}
    new_rows: list[dict[str, Any]] = []
    with AnswerServer({e.model: e.answer for e in entries}) as server:
        specs = [CorpusEpisode("library", t, seed=s, **common) for t in tasks  # type: ignore[arg-type]
                 for s in seeds]
        specs += [CorpusEpisode("corpus", e.task, seed=s, entry=e.id, base_url=server.base_url,
                                **common)  # type: ignore[arg-type]
                  for e in sorted(entries, key=lambda e: (e.task, e.id)) for s in seeds]
        pending = [sp for sp in specs if sp.key not in done]
        skipped = len(specs) - len(pending)
        from tqdm import tqdm

        bar = tqdm(total=len(specs), initial=skipped, desc="corpus", unit="ep",
                   disable=not progress, dynamic_ncols=True)
        journal = _journal(out)

        def record(row: dict[str, Any]) -> None:
            row["commit"] = commit
            done[episode_key(row)] = row
            new_rows.append(row)
            with journal.open("a") as fh:
                fh.write(json.dumps(row, sort_keys=True) + "\n")
            bar.update(1)

        finished = False
        try:
            if workers == 1:
                for sp in pending:
                    record(_run_guarded(episode_fn, sp))
            else:
                _run_pool(pending, workers, episode_fn, record)
            finished = True
        finally:
            bar.close()
            rows = sorted(done.values(), key=lambda r: (r["kind"], r["task"], r.get("entry") or "",
                                                       int(r["seed"])))
            protocol["machine"] = machine_info(workers)
            protocol["wall_s"] = round(prev_wall + time.perf_counter() - t_start, 1)
            summary = summarize(rows, entries, checks, protocol)
            write_json_atomic(out, {"summary": summary,
                                    "checks": [asdict(checks[e.id]) for e in entries],
                                    "rows": rows})
            if markdown is not None:
                write_text_atomic(Path(markdown), markdown_table(summary, checks.values()))
            if finished:
                journal.unlink(missing_ok=True)
    return CorpusOutcome(summary, len(new_rows), skipped, rows, checks)


def _run_pool(pending: list[CorpusEpisode], workers: int,
              episode_fn: Callable[[CorpusEpisode], dict[str, Any]],
              record: Callable[[dict[str, Any]], None]) -> None:
    """Keep ``workers`` episodes in flight in spawned processes (in task order, so a worker
    reuses its environment); a worker that dies makes its episode an error row."""
    ctx = multiprocessing.get_context("spawn")
    queue = list(reversed(pending))
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init) as pool:
        in_flight: dict[Future[dict[str, Any]], CorpusEpisode] = {}
        while queue or in_flight:
            while queue and len(in_flight) < workers:
                sp = queue.pop()
                in_flight[pool.submit(_run_guarded, episode_fn, sp)] = sp
            finished, _ = wait(in_flight, return_when=FIRST_COMPLETED)
            for fut in finished:
                sp = in_flight.pop(fut)
                try:
                    record(fut.result())
                except Exception:
                    record({"kind": sp.kind, "task": sp.task, "camera": sp.camera,
                            "seed": sp.seed, "entry": sp.entry, "success": False,
                            "planned": True, "steps": None, "wall_s": None,
                            "error": traceback.format_exc(limit=12), "error_type": "WorkerDied"})
