"""The JSON form of a constraint program and its published JSON Schema.

The form mirrors the IR one to one::

    {"task": str,
     "stages": [{"name": str, "kind": "grasp" | "release" | "move",
                 "grasp_target": {"part": str, "obj": str} | null,
                 "subgoals": [Constraint], "paths": [Constraint],
                 "flow": {"condition": str, "note": str | null} | null}]}
    Constraint = {"refs": [{"geometry": str, "part": str, "obj": str}],
                  "description": str, "note": str | null}

A constraint's kind is where it is listed (``subgoals`` or ``paths``). The schema
(``schema.json`` next to this module, JSON Schema draft 2020-12, :func:`program_schema`) is
also a valid OpenAI structured-output schema: every object has ``"additionalProperties":
false`` and lists all its properties as required, and nullable values are
``["string", "null"]`` or ``anyOf [..., {"type": "null"}]``. Rules a schema of that dialect
cannot say (non-empty descriptions, a move stage has a constraint, canonical references) are
checked by :func:`~geomanip.program.validate.validate_program`.

Reading normalises every string (:mod:`~geomanip.program.normalize`), so
``program_from_json(program_to_json(p)) == normalize_program(p)`` for every valid ``p``.
Errors are :class:`~geomanip.errors.ProgramError` naming the JSON path (``$.stages[0].kind``).
"""

from __future__ import annotations

import functools
import json
from importlib import resources
from typing import Any

import jsonschema
from jsonschema.exceptions import best_match

from geomanip.errors import ProgramError
from geomanip.program.ir import (
    Constraint,
    ConstraintKind,
    FlowConstraint,
    GeometricRef,
    PartRef,
    Stage,
    StageKind,
    TaskProgram,
)
from geomanip.program.normalize import normalize_program
from geomanip.program.validate import validate_program

JsonDict = dict[str, Any]


@functools.cache
def _schema_text() -> str:
    return resources.files("geomanip.program").joinpath("schema.json").read_text("utf-8")


def program_schema() -> JsonDict:
    """A fresh copy of the published JSON Schema of the JSON form."""
    schema: JsonDict = json.loads(_schema_text())
    return schema


@functools.cache
def _validator() -> jsonschema.Draft202012Validator:
    return jsonschema.Draft202012Validator(program_schema())


def json_path(path: Any) -> str:
    """``["stages", 0, "kind"]`` → ``"$.stages[0].kind"``."""
    out = "$"
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else f".{p}"
    return out


def check_json(data: object) -> None:
    """Raise :class:`ProgramError` naming the JSON path unless ``data`` fits the schema."""
    error = best_match(_validator().iter_errors(data))
    if error is not None:
        raise ProgramError(
            f"{json_path(error.absolute_path)}: {error.message}",
            expected=f"a value matching the schema at {json_path(error.absolute_schema_path)}",
        )


def _ref_json(r: GeometricRef) -> JsonDict:
    return {"geometry": r.geometry, "part": r.part, "obj": r.obj}


def _constraint_json(c: Constraint) -> JsonDict:
    return {"refs": [_ref_json(r) for r in c.refs], "description": c.description, "note": c.note}


def _stage_json(s: Stage) -> JsonDict:
    target = s.grasp_target
    return {
        "name": s.name,
        "kind": s.kind.value,
        "grasp_target": None if target is None else {"part": target.part, "obj": target.obj},
        "subgoals": [_constraint_json(c) for c in s.subgoals],
        "paths": [_constraint_json(c) for c in s.paths],
        "flow": None if s.flow is None else {"condition": s.flow.condition, "note": s.flow.note},
    }


def program_to_json(program: TaskProgram) -> JsonDict:
    """The JSON form of a valid program (a fresh dict of plain JSON values).

    Raises:
        ProgramError: ``program`` is not valid.
    """
    validate_program(program)
    return {"task": program.task, "stages": [_stage_json(s) for s in program.stages]}


def _constraint(d: JsonDict, kind: ConstraintKind) -> Constraint:
    refs = tuple(GeometricRef(r["geometry"], r["part"], r["obj"]) for r in d["refs"])
    return Constraint(kind, refs, d["description"], d["note"])


def _stage(d: JsonDict) -> Stage:
    t = d["grasp_target"]
    f = d["flow"]
    return Stage(
        name=d["name"],
        kind=StageKind(d["kind"]),
        grasp_target=None if t is None else PartRef(t["part"], t["obj"]),
        subgoals=tuple(_constraint(c, ConstraintKind.SUBGOAL) for c in d["subgoals"]),
        paths=tuple(_constraint(c, ConstraintKind.PATH) for c in d["paths"]),
        flow=None if f is None else FlowConstraint(f["condition"], f["note"]),
    )


def program_from_json(data: object) -> TaskProgram:
    """Read the JSON form: check it against the schema, normalise, validate.

    Raises:
        ProgramError: the data violates the schema or the program is not valid; the message
            names the JSON path.
    """
    check_json(data)
    assert isinstance(data, dict)
    program = normalize_program(
        TaskProgram(task=data["task"], stages=tuple(_stage(s) for s in data["stages"]))
    )
    validate_program(program)
    return program


def to_json_text(program: TaskProgram, indent: int | None = 2) -> str:
    """The JSON form as text (UTF-8 characters kept, keys in schema order)."""
    return json.dumps(program_to_json(program), indent=indent, ensure_ascii=False) + "\n"


def from_json_text(text: str) -> TaskProgram:
    """Read the JSON form from text.

    Raises:
        ProgramError: invalid JSON (with its line and column), or as :func:`program_from_json`.
    """
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ProgramError(f"invalid JSON: {exc.msg}", exc.lineno, exc.colno, "JSON") from None
    return program_from_json(data)
