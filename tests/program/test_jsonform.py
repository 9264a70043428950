"""Tests of the JSON form: IR → JSON → IR identity, schema validity, errors with JSON paths."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import jsonschema
import pytest
from hypothesis import HealthCheck, given, settings

from geomanip.errors import ProgramError
from geomanip.program import (
    TaskProgram,
    check_json,
    from_json_text,
    parse_programs,
    program_from_json,
    program_schema,
    program_to_json,
    to_json_text,
)
from tests.program.strategies import programs

APPENDIX = (Path(__file__).parent / "data" / "appendix_examples.txt").read_text(encoding="utf-8")


def _objects(node: Any) -> list[dict[str, Any]]:
    found: list[dict[str, Any]] = []
    if isinstance(node, dict):
        if node.get("type") == "object":
            found.append(node)
        for v in node.values():
            found.extend(_objects(v))
    elif isinstance(node, list):
        for v in node:
            found.extend(_objects(v))
    return found


def test_schema_is_valid_draft_2020_12() -> None:
    schema = program_schema()
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    jsonschema.Draft202012Validator.check_schema(schema)


def test_schema_is_usable_as_a_strict_structured_output_schema() -> None:
    schema = program_schema()
    objects = _objects(schema)
    assert len(objects) == 6  # root, Stage, Constraint, GeometricRef, PartRef, FlowConstraint
    for obj in objects:
        assert obj["additionalProperties"] is False
        assert sorted(obj["required"]) == sorted(obj["properties"])
    assert schema["type"] == "object"  # the root is an object, not a union


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(programs)
def test_json_round_trip_is_identity_and_fits_the_schema(p: TaskProgram) -> None:
    data = program_to_json(p)
    jsonschema.Draft202012Validator(program_schema()).validate(data)
    assert program_from_json(copy.deepcopy(data)) == p
    assert from_json_text(to_json_text(p)) == p


def test_appendix_programs_round_trip_through_json() -> None:
    for p in parse_programs(APPENDIX):
        assert from_json_text(to_json_text(p)) == p


def _teapot() -> dict[str, Any]:
    return program_to_json(parse_programs(APPENDIX)[0])


def _set(data: dict[str, Any], path: list[Any], value: Any) -> dict[str, Any]:
    node: Any = data
    for key in path[:-1]:
        node = node[key]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return data


@pytest.mark.parametrize(
    ("path", "value", "where"),
    [
        (["stages", 1, "kind"], "jump", "$.stages[1].kind"),
        (["stages", 0, "flow"], KeyError, "$.stages[0]"),
        (["stages", 0, "extra"], 1, "$.stages[0]"),
        (["stages", 0, "subgoals", 0, "refs", 0, "obj"], 3, "$.stages[0].subgoals[0].refs[0].obj"),
        (["task"], None, "$.task"),
        (["stages", 1, "subgoals", 0, "description"], " `` ", "$.stages[1].subgoals[0].description"),
        (["stages", 1, "grasp_target"], {"part": "lid", "obj": "pot"}, "$.stages[1].grasp_target"),
        (["stages", 0, "subgoals", 0, "refs", 0, "geometry"], "center of mass",
         "$.stages[0].subgoals[0].refs[0]"),
        (["stages"], [], "$.stages"),
    ],
)  # fmt: skip
def test_invalid_json_names_the_path(path: list[Any], value: Any, where: str) -> None:
    data = _set(_teapot(), path, value)
    with pytest.raises(ProgramError) as info:
        program_from_json(data)
    assert str(info.value).startswith(where + ":")


def test_check_json_accepts_printed_output() -> None:
    check_json(_teapot())


def test_json_syntax_error_has_line_and_column() -> None:
    with pytest.raises(ProgramError) as info:
        from_json_text('{"task": "x",\n "stages": [}')
    assert (info.value.line, info.value.column) == (2, 13)


def test_to_json_refuses_invalid_programs() -> None:
    with pytest.raises(ProgramError):
        program_to_json(TaskProgram("nothing"))
