"""The model-answer corpus: every answer must become its program, typed, with readable flows
and known part names (see ``src/geomanip/bench/corpus/README.md``)."""

from __future__ import annotations

import dataclasses
import json
import math
import re
from collections import Counter

import pytest

from geomanip.bench.corpus_runner import (
    CorpusEntry,
    compare_programs,
    expected_program,
    load_corpus,
    resolve_part,
)
from geomanip.constraints.relations import parse_relation
from geomanip.execution.flow import program_flows
from geomanip.planning.llm_planner import check_flows, check_program, parse_text_answer
from geomanip.planning.planner import TASK_TEXT, scene_vocabulary
from geomanip.program.text import print_program
from tests.corpus import build

ENTRIES = load_corpus()
IDS = [e.id for e in ENTRIES]
FIRSTSIGHT = load_corpus(["firstsight"])
"""The hand-written first-sight split (not generated from base plans; see the corpus README)."""
CHECKED = ENTRIES + FIRSTSIGHT
CHECKED_IDS = [e.id for e in CHECKED]


def test_the_data_files_are_what_the_base_plans_render() -> None:
    """The committed corpus files are exactly the rendering of the base plans (no hand edits
    that the plans do not hold, no stale files)."""
    for path, text in build.rendered().items():
        assert path.read_text("utf-8") == text, f"{path} is stale: run python -m tests.corpus.build"


def test_corpus_size_splits_and_coverage() -> None:
    """At least 300 entries; every task in both splits; the held-out split is about a third
    and shares no base plan with dev."""
    assert len(ENTRIES) >= 300
    assert len(set(IDS)) == len(IDS)
    splits = Counter(e.split for e in ENTRIES)
    assert 0.28 <= splits["heldout"] / len(ENTRIES) <= 0.4
    dev = {e.base for e in ENTRIES if e.split == "dev"}
    held = {e.base for e in ENTRIES if e.split == "heldout"}
    assert not dev & held
    assert len(dev | held) >= 60
    for split in ("dev", "heldout"):
        assert {e.task for e in ENTRIES if e.split == split} == set(TASK_TEXT)


def test_expected_programs_are_printable_and_name_their_task() -> None:
    """Every expected program is a valid program (it prints) whose task is the sentence the
    planner is given."""
    for e in ENTRIES:
        prog = expected_program(e)
        assert prog.task == e.task_text == TASK_TEXT[e.task]
        assert print_program(prog)


def test_comparison_notices_a_changed_program() -> None:
    """The comparison the corpus tests rely on finds a wrong stage count, a wrong
    description and a wrong flow."""
    e = next(x for x in ENTRIES if "flow constraints" in x.expected)
    exp = expected_program(e)
    assert compare_programs(exp, exp) == []
    shorter = exp.__class__(exp.task, exp.stages[:-1])
    assert compare_programs(shorter, exp)
    bad_desc = e.expected.replace(" by ", " by 1", 1)
    assert compare_programs(parse_text_answer(bad_desc, e.task_text), exp)
    no_flow = "\n".join(ln for ln in e.expected.splitlines() if "flow constraints" not in ln)
    assert compare_programs(parse_text_answer(no_flow, e.task_text), exp)


@pytest.mark.parametrize("entry", CHECKED, ids=CHECKED_IDS)
def test_answer_parses_into_its_expected_program(entry: CorpusEntry) -> None:
    """The LLM planner's reader turns the answer into exactly the expected program (stage
    names compared except in the nameless cost-code layout; flows compared as typed flows)."""
    actual = parse_text_answer(entry.answer, entry.task_text)
    assert compare_programs(actual, expected_program(entry), names=entry.compare_names) == []
    check_program(actual, scene=scene_vocabulary(entry.task))  # what the planner checks before accepting a typed-mode program


@pytest.mark.parametrize("entry", CHECKED, ids=CHECKED_IDS)
def test_every_constraint_maps_to_a_typed_relation(entry: CorpusEntry) -> None:
    """Each constraint of the expected program has a typed relation."""
    for st in expected_program(entry).stages:
        for c in st.constraints:
            parse_relation(c)


@pytest.mark.parametrize("entry", CHECKED, ids=CHECKED_IDS)
def test_every_flow_parses(entry: CorpusEntry) -> None:
    """The expected program's flows read into typed flows (one per stage), and every condition
    they ask is decided by the default predicates (no model needed)."""
    prog = expected_program(entry)
    assert len(program_flows(prog)) == len(prog.stages)
    check_flows(prog, scene=scene_vocabulary(entry.task))


@pytest.mark.parametrize("entry", CHECKED, ids=CHECKED_IDS)
def test_every_part_name_maps_to_a_scene_part(entry: CorpusEntry) -> None:
    """Each part the program names (grasp targets and references, robot aside) maps to a known
    part of the task's scene (the open-vocabulary resolver, ``LabelSelector.resolve_part``; a
    part word that falls back to the whole object is not known)."""
    for part in expected_program(entry).parts:
        if not part.is_robot:
            resolve_part(entry.task, part)


def test_the_first_sight_split_is_whole_and_hand_written() -> None:
    """68 first-sight answers over the 11 tasks, ids unique across the corpus, none a
    re-layout of a dev or held-out base plan."""
    assert len(FIRSTSIGHT) == 68 and {e.split for e in FIRSTSIGHT} == {"firstsight"}
    assert {e.task for e in FIRSTSIGHT} == set(TASK_TEXT)
    assert len(set(CHECKED_IDS)) == len(CHECKED_IDS)
    assert not {e.base for e in FIRSTSIGHT} & {e.base for e in ENTRIES}
    for e in FIRSTSIGHT:
        assert expected_program(e).task == e.task_text == TASK_TEXT[e.task]


def test_load_corpus_selects_and_refuses() -> None:
    """Selecting by split and task gives exactly those entries; unknown ones are errors that
    list the valid names."""
    from geomanip.errors import ConfigError

    sel = load_corpus(["heldout"], ["hammer"])
    assert sel and all(e.split == "heldout" and e.task == "hammer" for e in sel)
    with pytest.raises(ConfigError, match="dev, heldout"):
        load_corpus(["test"])
    with pytest.raises(ConfigError, match="basketball"):
        load_corpus(["dev"], ["juggling"])


def test_entries_are_plain_json_rows() -> None:
    """Every data file is a JSON list of entries with exactly the documented fields."""
    fields = set(CorpusEntry.__dataclass_fields__)
    for path in build.ROOT.glob("*/*.json"):
        for row in json.loads(path.read_text("utf-8")):
            assert set(row) == fields
            assert row["split"] == path.parent.name and row["task"] == path.stem


_WORDS = {w: i for i, w in enumerate(
    ["zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten", "eleven", "twelve"])}
_WORDS.update({"fifteen": 15, "twenty": 20, "thirty": 30, "forty-five": 45, "sixty": 60,
               "ninety": 90, "hundred": 100})
_NUM = r"(?:\d+(?:\.\d+)?|" + "|".join(sorted(_WORDS, key=len, reverse=True)) + ")"
_QTY = re.compile(rf"\b(?P<a>{_NUM})(?:\s*(?:to|-)\s*(?P<b>{_NUM}))?\s*"
                  r"(?P<unit>centimeters?|cm|millimeters?|mm|meters?|m|degrees?)\b")
_SCALE = {"cm": 0.01, "centimeter": 0.01, "mm": 0.001, "millimeter": 0.001, "m": 1.0,
          "meter": 1.0, "degree": math.pi / 180}


def _value(text: str) -> float:
    return float(text) if text[0].isdigit() else float(_WORDS[text])


def _quantities(rel: object) -> list[tuple[float, float]]:
    """Every (low, high) quantity a typed relation holds: bands, angles, clearances; a band
    written with one number ("at least 5 cm", "around 20 cm") also as (nominal, nominal)."""
    found: list[tuple[float, float]] = []
    for f in dataclasses.fields(rel):  # type: ignore[arg-type]
        v = getattr(rel, f.name)
        if dataclasses.is_dataclass(v) and hasattr(v, "low") and hasattr(v, "high"):
            found.append((float(v.low), float(v.high)))
            if getattr(getattr(v, "kind", None), "value", "") in ("around", "more than", "less than"):
                found.append((float(v.nominal), float(v.nominal)))
        elif f.name in ("angle_rad", "clearance_m"):
            found.append((abs(float(v)), abs(float(v))))
        elif dataclasses.is_dataclass(v) and not isinstance(v, type) and f.name == "inner":
            found += _quantities(v)
    return found


@pytest.mark.parametrize("entry", CHECKED, ids=CHECKED_IDS)
def test_written_quantities_are_the_relations_quantities(entry: CorpusEntry) -> None:
    """A distance or angle the description writes ("by ten centimeters", "0.1 m", "100 mm",
    "by 2 to 5 cm", "ninety degrees", "at least 5 cm", "around 20 cm") is the quantity its
    typed relation holds (a band's ends, or the number a one-number band is built on) — not
    dropped, not replaced by a default."""
    for st in expected_program(entry).stages:
        for c in st.constraints:
            m = _QTY.search(c.description)
            if m is None:
                continue
            scale = _SCALE[m.group("unit").rstrip("s") if m.group("unit") != "ms" else "m"]
            lo = _value(m.group("a")) * scale
            hi = _value(m.group("b")) * scale if m.group("b") else lo
            got = _quantities(parse_relation(c))
            if lo == hi == 0.0 and not got:
                continue  # "by 0 cm": a coincidence, which holds no quantity
            assert any(math.isclose(a, lo, abs_tol=1e-9) and math.isclose(b, hi, abs_tol=1e-9)
                       for a, b in got), (c.description, got)
