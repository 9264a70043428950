"""Run records: what one episode did, stage by stage, as plain JSON.

A :class:`RunRecord` is filled in by the code that runs an episode (benchmarks, the CLI) and
written as JSON. :meth:`RunRecord.to_json` returns only ``dict``/``list``/``str``/``int``/
``float``/``bool``/``None`` (non-finite floats become ``None``, numpy values become Python
ones), so ``json.dumps(record.to_json(), allow_nan=False)`` always succeeds;
:meth:`RunRecord.from_json` reads it back.

:func:`entries_from_trace` turns a stage-machine trace into the per-stage entries.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, cast, get_args

import numpy as np

from geomanip.errors import ConfigError
from geomanip.execution.stage_machine import MachineTrace
from geomanip.program.ir import TaskProgram

ProgramSource = Literal["library", "llm", "user"]
"""Where the program came from: the built-in library, a language model, or a person."""

PROGRAM_SOURCES: tuple[str, ...] = get_args(ProgramSource)

StageResult = Literal["done", "failed"]
STAGE_RESULTS: tuple[str, ...] = get_args(StageResult)

JSONValue = None | bool | int | float | str | list["JSONValue"] | dict[str, "JSONValue"]


def to_plain(value: object) -> JSONValue:
    """``value`` as plain JSON types: numpy scalars and arrays, tuples, mappings, enums.

    Non-finite floats become ``None``. Raises ConfigError for anything else (naming the type).
    """
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        f = float(value)
        return f if math.isfinite(f) else None
    if isinstance(value, np.ndarray):
        return to_plain(value.tolist())
    if isinstance(value, Mapping):
        return {str(k): to_plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_plain(v) for v in value]
    if isinstance(value, enum.Enum):
        return to_plain(value.value)
    raise ConfigError(
        f"cannot store a {type(value).__name__} in a run record; use numbers, strings, "
        "booleans, None, lists, dicts or numpy arrays"
    )


@dataclass(frozen=True)
class StageEntry:
    """One stage execution in a run.

    Attributes:
        stage: 1-based stage number.
        iteration: the execution's iteration (see ``geomanip.execution.stage_machine``).
        kind: "grasp", "release" or "move".
        solve: a plain summary of the solve (e.g. per-term costs, solver iterations).
        steps: environment steps the stage used.
        wall_s: wall-clock seconds.
        outcome: "done" or "failed".
        message: why it failed, or a remark ("" when none).
    """

    stage: int
    iteration: int
    kind: str
    solve: Mapping[str, Any] = field(default_factory=dict)
    steps: int = 0
    wall_s: float = 0.0
    outcome: StageResult = "done"
    message: str = ""

    def __post_init__(self) -> None:
        if self.outcome not in STAGE_RESULTS:
            raise ConfigError(
                f"stage outcome '{self.outcome}' is not one of {', '.join(STAGE_RESULTS)}"
            )

    def to_json(self) -> dict[str, JSONValue]:
        return {
            "stage": self.stage,
            "iteration": self.iteration,
            "kind": self.kind,
            "solve": to_plain(self.solve),
            "steps": self.steps,
            "wall_s": to_plain(self.wall_s),
            "outcome": self.outcome,
            "message": self.message,
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> StageEntry:
        return cls(
            stage=int(data["stage"]),
            iteration=int(data["iteration"]),
            kind=str(data["kind"]),
            solve=dict(data.get("solve") or {}),
            steps=int(data.get("steps", 0)),
            wall_s=float(data.get("wall_s") or 0.0),
            outcome=cast(StageResult, data.get("outcome", "done")),
            message=str(data.get("message", "")),
        )


@dataclass(frozen=True)
class RunRecord:
    """One episode.

    Attributes:
        task: the task in words.
        program_source: "library", "llm" or "user".
        stages: the stage executions, in order.
        success: whether the task succeeded.
        steps: environment steps over the episode.
        replans: how many times the program's stages were re-perceived and re-solved.
        timings: named wall-clock durations in seconds (e.g. "plan_s", "perceive_s").
        meta: anything else that identifies the run (env name, seed, camera), plain values.
    """

    task: str
    program_source: ProgramSource
    stages: tuple[StageEntry, ...] = ()
    success: bool = False
    steps: int = 0
    replans: int = 0
    timings: Mapping[str, float] = field(default_factory=dict)
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.program_source not in PROGRAM_SOURCES:
            raise ConfigError(
                f"program_source '{self.program_source}' is not one of {', '.join(PROGRAM_SOURCES)}"
            )

    def to_json(self) -> dict[str, JSONValue]:
        """Plain JSON types only (see the module docstring)."""
        return {
            "task": self.task,
            "program_source": self.program_source,
            "stages": [e.to_json() for e in self.stages],
            "success": bool(self.success),
            "steps": int(self.steps),
            "replans": int(self.replans),
            "timings": to_plain(self.timings),
            "meta": to_plain(self.meta),
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> RunRecord:
        """Read back what :meth:`to_json` wrote."""
        return cls(
            task=str(data["task"]),
            program_source=cast(ProgramSource, data["program_source"]),
            stages=tuple(StageEntry.from_json(e) for e in data.get("stages", ())),
            success=bool(data.get("success", False)),
            steps=int(data.get("steps", 0)),
            replans=int(data.get("replans", 0)),
            timings={str(k): float(v) for k, v in (data.get("timings") or {}).items()},
            meta=dict(data.get("meta") or {}),
        )


def entries_from_trace(program: TaskProgram, trace: MachineTrace) -> tuple[StageEntry, ...]:
    """One :class:`StageEntry` per visit of ``trace`` (a run of ``program``)."""
    return tuple(
        StageEntry(
            stage=v.stage,
            iteration=v.iteration,
            kind=program.stages[v.stage - 1].kind.value,
            solve=dict(v.outcome.solve),
            steps=v.outcome.steps,
            wall_s=v.wall_s,
            outcome="failed" if v.outcome.failed else "done",
            message=v.outcome.message,
        )
        for v in trace.visits
    )
