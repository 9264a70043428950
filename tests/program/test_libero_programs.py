"""The LIBERO program library: one program per task of the four standard suites, in the
paper's text form, that parses, prints back to itself, whose every constraint is a typed
relation, and whose every part names something in the task's scene vocabulary."""

from __future__ import annotations

from pathlib import Path

import pytest

from geomanip.constraints.relation_types import relation_refs
from geomanip.constraints.relations import parse_relation
from geomanip.envs.libero_scene import bddl_declarations, libero_vocabulary
from geomanip.perception.selection import LabelSelector, unmappable_parts
from geomanip.program.ir import StageKind
from geomanip.program.text import parse_program, print_program

pytest.importorskip("libero.libero")

from geomanip.envs.libero_tasks import STANDARD_SUITES, LiberoTask, bddl_text, suite_tasks  # noqa: E402

ROOT = Path(__file__).resolve().parents[2] / "programs" / "libero"
TASKS = [t for s in STANDARD_SUITES for t in suite_tasks(s)]


def _path(t: LiberoTask) -> Path:
    return ROOT / t.suite / f"{t.program_name}.txt"


def test_forty_tasks_and_no_stray_files() -> None:
    assert len(TASKS) == 40
    written = {p.relative_to(ROOT).as_posix() for p in ROOT.glob("*/*.txt")}
    assert written == {_path(t).relative_to(ROOT).as_posix() for t in TASKS}


@pytest.mark.parametrize("task", TASKS, ids=lambda t: t.key)
def test_program_parses_round_trips_and_has_a_header(task: LiberoTask) -> None:
    text = _path(task).read_text(encoding="utf-8")
    assert text.startswith("# LIBERO "), "each file opens with a comment saying what it does"
    prog = parse_program(text)
    assert prog.task == task.language.lower()
    assert parse_program(print_program(prog)) == prog
    kinds = [st.kind for st in prog.stages]
    assert StageKind.GRASP in kinds and StageKind.RELEASE in kinds
    # every grasp of an object is released before the next one (one object in hand at a time)
    holding = False
    for st in prog.stages:
        if st.kind is StageKind.GRASP and st.grasp_target is not None and not st.grasp_target.is_robot:
            assert not holding, (task.key, st.name)
            holding = True
        elif st.kind is StageKind.RELEASE:
            holding = False
    assert not holding, f"{task.key}: ends holding something"


@pytest.mark.parametrize("task", TASKS, ids=lambda t: t.key)
def test_every_constraint_is_a_typed_relation_over_its_own_refs(task: LiberoTask) -> None:
    prog = parse_program(_path(task).read_text(encoding="utf-8"))
    for st in prog.stages:
        for c in (*st.subgoals, *st.paths):
            rel = parse_relation(c)
            keys = {(r.part, r.obj) for r in c.refs}
            for r in relation_refs(rel):
                assert (r.part, r.obj) in keys, (task.key, st.name, c.description, r)


@pytest.mark.parametrize("task", TASKS, ids=lambda t: t.key)
def test_every_part_resolves_in_the_task_vocabulary(task: LiberoTask) -> None:
    prog = parse_program(_path(task).read_text(encoding="utf-8"))
    decl = bddl_declarations(bddl_text(task))
    selector = LabelSelector.from_vocabulary(libero_vocabulary(list(decl)))
    assert unmappable_parts(prog, selector) == []
    # a grasped part is on a movable object or a handle / knob of a fixture, never the table
    for st in prog.stages:
        g = st.grasp_target
        if st.kind is StageKind.GRASP and g is not None and not g.is_robot:
            res = selector.resolve_part(g)
            assert "table" not in res.object_name and "floor" not in res.object_name, (task.key, g, res.text)
