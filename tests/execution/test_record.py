"""Tests for run records: plain JSON out, the same record back in."""

from __future__ import annotations

import enum
import json

import numpy as np
import pytest

from geomanip.errors import ConfigError
from geomanip.execution.conditions import ScriptedCondition
from geomanip.execution.record import RunRecord, StageEntry, entries_from_trace, to_plain
from geomanip.execution.stage_machine import StageOutcome, run_program
from geomanip.program.ir import FlowConstraint, PartRef, Stage, StageKind, TaskProgram


class Color(enum.Enum):
    RED = "red"


def test_to_plain_converts_numpy_and_containers_to_json_types():
    value = {
        "pose": np.arange(3, dtype=np.float32),
        "n": np.int64(7),
        "ok": np.bool_(True),
        "costs": (np.float64(0.5), float("nan"), float("inf")),
        3: Color.RED,
    }
    plain = to_plain(value)
    assert plain == {
        "pose": [0.0, 1.0, 2.0],
        "n": 7,
        "ok": True,
        "costs": [0.5, None, None],
        "3": "red",
    }
    assert type(plain["n"]) is int and type(plain["ok"]) is bool
    json.dumps(plain, allow_nan=False)
    with pytest.raises(ConfigError, match="cannot store a set"):
        to_plain({"bad": {1, 2}})


def test_record_to_json_is_plain_and_reads_back_equal():
    record = RunRecord(
        task="put the basketball into the hoop",
        program_source="library",
        stages=(
            StageEntry(
                1, 1, "grasp", {"cost": np.float64(0.001), "iterations": np.int32(12)}, 40, 0.5
            ),
            StageEntry(2, 1, "move", {"terms": {"above": 0.0}}, 80, 1.25, "failed", "IK failed"),
        ),
        success=False,
        steps=120,
        replans=2,
        timings={"plan_s": 0.1, "solve_s": np.float64(0.75)},
        meta={"env": "basketball-v3", "seed": np.int64(3), "camera": "corner"},
    )
    data = record.to_json()
    text = json.dumps(data, allow_nan=False)
    back = RunRecord.from_json(json.loads(text))
    assert back.to_json() == data
    assert back.stages[1].outcome == "failed" and back.stages[1].message == "IK failed"
    assert back.stages[0].solve == {"cost": 0.001, "iterations": 12}
    assert back.meta["seed"] == 3 and back.timings["solve_s"] == 0.75


def test_invalid_names_are_rejected_with_the_valid_ones():
    with pytest.raises(ConfigError, match="not one of library, llm, user"):
        RunRecord(task="t", program_source="guess")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="not one of done, failed"):
        StageEntry(1, 1, "move", outcome="skipped")  # type: ignore[arg-type]


def test_entries_from_trace_follow_the_visits():
    program = TaskProgram(
        "orbit",
        (
            Stage("grasp", StageKind.GRASP, grasp_target=PartRef("handle", "mug")),
            Stage("orbit", StageKind.MOVE, flow=FlowConstraint("repeat this stage 3 times")),
            Stage("release", StageKind.RELEASE),
        ),
    )

    def execute(number, stage, ctx):
        if number == 3:
            return StageOutcome.fail("gripper stuck", steps=1)
        return StageOutcome.done(steps=10 * number, solve={"cost": 0.01 * ctx.iteration})

    trace = run_program(program, execute, ScriptedCondition({}))
    entries = entries_from_trace(program, trace)
    assert [(e.stage, e.iteration, e.kind, e.outcome) for e in entries] == [
        (1, 1, "grasp", "done"),
        (2, 1, "move", "done"),
        (2, 2, "move", "done"),
        (2, 3, "move", "done"),
        (3, 1, "release", "failed"),
    ]
    assert [e.steps for e in entries] == [10, 20, 20, 20, 1]
    assert entries[3].solve == {"cost": pytest.approx(0.03)}
    assert entries[-1].message == "gripper stuck"
    assert all(e.wall_s >= 0 for e in entries)
    record = RunRecord("orbit", "user", entries, success=False, steps=trace.steps)
    assert record.to_json()["steps"] == 71
