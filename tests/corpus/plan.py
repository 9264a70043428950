"""The small language the corpus's base plans are written in.

A base plan is one way a model might plan one task: its stages, each with the tuples the model
wrote *in its own words* (synonyms, units, relation wordings), and the flow constraints. The
layout printers (:mod:`tests.corpus.layouts`) render a plan as the full text of a model
answer in one of several styles; the plan itself, printed in the paper's text form
(:func:`expected_text`), is the program every rendering must parse into.
"""

from __future__ import annotations

from dataclasses import dataclass, field

APPROACH_DOWN = (
    "the heading direction of the gripper approach of the robot",
    "the plane of the surface of the table",
    "the heading direction of the gripper approach of the robot is parallel to the normal of "
    "the surface of the table",
)
"""The paper's top-down approach constraint, as the appendix writes it."""


@dataclass(frozen=True)
class Tup:
    """One geometric constraint tuple: references, then the description, as written."""

    kind: str  # "sub-goal" or "path"
    refs: tuple[str, ...]
    description: str


@dataclass(frozen=True)
class Flow:
    """A flow constraint: the condition inside the tuple and the remark after it."""

    condition: str
    note: str | None = None


@dataclass(frozen=True)
class St:
    """One stage. ``grasp``: the grasp target ("" closes the gripper); ``release``: a release
    stage; otherwise a move stage with ``tuples``."""

    name: str
    tuples: tuple[Tup, ...] = ()
    grasp: str | None = None
    release: bool = False
    flow: Flow | None = None
    why: str = ""  # a sentence of reasoning some layouts print under the stage header

    @property
    def kind(self) -> str:
        return "grasp" if self.grasp is not None else "release" if self.release else "move"


@dataclass(frozen=True)
class Plan:
    """A base plan: ``id`` (unique), its MetaWorld task, its stages, and prose."""

    id: str
    task: str
    stages: tuple[St, ...]
    intro: str = ""
    outro: str = ""
    layouts: tuple[str, ...] = field(default=())  # which layout printers render it


def S(*args: str) -> Tup:  # noqa: N802 - a tiny DSL
    """A sub-goal tuple: refs…, description."""
    return Tup("sub-goal", tuple(args[:-1]), args[-1])


def P(*args: str) -> Tup:  # noqa: N802
    """A path tuple: refs…, description."""
    return Tup("path", tuple(args[:-1]), args[-1])


def G(name: str, target: str, *tuples: Tup, flow: Flow | None = None, why: str = "") -> St:  # noqa: N802
    """A grasp stage (``target`` "" closes the gripper on nothing)."""
    return St(name, tuple(tuples), grasp=target, flow=flow, why=why)


def M(name: str, *tuples: Tup, flow: Flow | None = None, why: str = "") -> St:  # noqa: N802
    """A move stage."""
    return St(name, tuple(tuples), flow=flow, why=why)


def R(name: str, flow: Flow | None = None, why: str = "") -> St:  # noqa: N802
    """A release stage."""
    return St(name, (), release=True, flow=flow, why=why)


def q(text: str) -> str:
    """A double-quoted tuple element (the corpus's texts hold no double quotes)."""
    assert '"' not in text and "\\" not in text, text
    return f'"{text}"'


def tuple_text(t: Tup) -> str:
    word = "sub-goal constraints" if t.kind == "sub-goal" else "path constraints"
    return "<" + ", ".join(q(x) for x in (word, *t.refs, t.description)) + ">"


def grasp_text(st: St) -> str:
    return f"<\"grasp\", {q(st.grasp or '')}>"


def flow_text(flow: Flow, with_note: bool = True) -> str:
    body = f"<\"flow constraints\", {q(flow.condition)}>"
    return f"{body} ({flow.note})" if with_note and flow.note else body


def stage_lines(st: St) -> list[str]:
    """The stage's tuples in the paper's order: grasp/release, sub-goals, paths, flow."""
    lines: list[str] = []
    if st.grasp is not None:
        lines.append(grasp_text(st))
    if st.release:
        lines.append('<"release">')
    lines += [tuple_text(t) for t in st.tuples if t.kind == "sub-goal"]
    lines += [tuple_text(t) for t in st.tuples if t.kind == "path"]
    if st.flow is not None:
        lines.append(flow_text(st.flow))
    return lines


def expected_text(plan: Plan, task_text: str) -> str:
    """The program the plan must become, in the paper's text form laid out as
    :func:`geomanip.program.text.print_program` lays it out (task header, ``- "name" stage:
    (stage N)``, tuples two spaces deeper, in the canonical order). References and
    descriptions are kept exactly as the model wrote them."""
    out = [f"- {q(task_text)}:"]
    for n, st in enumerate(plan.stages, 1):
        out.append(f"  - {q(st.name)} stage: (stage {n})")
        out += [f"    - {line}" for line in stage_lines(st)]
    return "\n".join(out) + "\n"
