"""Layout printers: one base plan → the full text of a model answer in one style.

Each printer renders the same stages and tuples the way a different model writes them; the
program the answer must become is the plan itself (:func:`tests.corpus.plan.expected_text`),
except for the JSON layout, whose references are written decomposed
(``{"geometry", "part", "obj"}``) and whose expected program spells them out in full.

Styles (names are the ``layout`` field of a corpus entry):

* ``paper`` — the paper's exact layout (task header, ``- "name" stage: (stage N)``, tuples
  indented under it, flow remarks in parentheses), with a line of prose before and after;
* ``fenced`` — the same inside a code fence, under a Markdown heading and prose;
* ``headings`` — ``### Stage N: Name`` headings, a sentence of reasoning, tuples as bullets
  under bold section labels, flows inline;
* ``bold`` — a numbered list of **bold** stage names with indented backticked tuples;
* ``flows_end`` — ``## Stage N - Name`` headings without flows, then every flow gathered in a
  trailing "Flow constraints" section that names its stage ("Stage 1 to Stage 2: …",
  "**Stage 3 flow constraint:** …", "- Stage 2: …");
* ``stage_lines`` — plain "Stage N - Name" lines, "Sub-goal constraints:" / "Path
  constraints:" labels and ``*`` bullets;
* ``code`` — the paper's cost-code form (``### <stage constraints splitter> ###``,
  ``def stage_2_subgoal_constraint1():`` with the tuple in a ``constraints: <…>`` docstring
  ``return grasp("…")``, ``release()``), fenced or after unfenced prose;
* ``json`` — the JSON form of the program in a ```` ```json ```` fence, with prose around;
* ``overview`` — a numbered plan overview first (not stages), then per stage a bold
  "**Stage N (name):**" label, prose, and labelled tuples ("Sub-goal constraint 1: <…>"),
  long tuples wrapped over several lines;
* ``compact`` — one line per stage, "Stage N (name): <…>; <…>", flows gathered at the end as
  "Stage N Flow Constraint: <…> (…)".
"""

from __future__ import annotations

import json
from collections.abc import Callable

from tests.corpus.plan import Flow, Plan, St, Tup, flow_text, grasp_text, q, stage_lines, tuple_text

Printer = Callable[[Plan, str, int], str]
"""(plan, task text, variant number) → answer text."""

GEOMETRY_LIKE = frozenset({
    "center", "top", "bottom", "back", "front", "left end", "right end", "top end",
    "bottom surface", "top surface", "left edge", "right edge", "vertical axis", "axis",
    "normal", "plane", "heading direction",
})
"""First words of a two-part reference that a JSON-writing model puts in ``geometry``."""

INTROS = (
    "Here is the plan for the task.",
    "Sure! Let me break the task into stages and write the constraints for each.",
    "Looking at the image, the robot can do this in a few stages.",
    "Below are the stages with their geometric and flow constraints.",
    "Okay. I will decompose the task and give the constraints stage by stage.",
)
OUTROS = (
    "Each stage does a single action, and grasping and releasing are stages of their own.",
    "These constraints should be enough for the solver to find the gripper poses.",
    "Let me know if you want the cost functions for these constraints as well.",
    "That completes the plan.",
    "",
)
WHY = {
    "grasp": "The gripper comes straight down and closes its fingers.",
    "release": "Opening the fingers lets the object go.",
    "move": "This stage only moves the gripper; the constraints say where it must end up.",
}


def _cap(text: str) -> str:
    return text[:1].upper() + text[1:]


def _prose(plan: Plan, variant: int) -> tuple[str, str]:
    intro = plan.intro or INTROS[variant % len(INTROS)]
    outro = plan.outro or OUTROS[variant % len(OUTROS)]
    return intro, outro


def _flows(plan: Plan) -> list[tuple[int, Flow]]:
    return [(n, st.flow) for n, st in enumerate(plan.stages, 1) if st.flow is not None]


def _join(*blocks: str) -> str:
    return "\n\n".join(b for b in blocks if b).rstrip() + "\n"


# ----------------------------------------------------------------------------- paper / fenced


def paper_body(plan: Plan, task_text: str) -> str:
    lines = [f"- {q(task_text)}:"]
    for n, st in enumerate(plan.stages, 1):
        lines.append(f"  - {q(st.name)} stage: (stage {n})")
        lines += [f"    - {t}" for t in stage_lines(st)]
    return "\n".join(lines)


def paper(plan: Plan, task_text: str, variant: int) -> str:
    intro, outro = _prose(plan, variant)
    return _join(intro, paper_body(plan, task_text), outro)


def fenced(plan: Plan, task_text: str, variant: int) -> str:
    intro, outro = _prose(plan, variant)
    lang = ("", "text", "plaintext")[variant % 3]
    return _join("## Plan", intro, f"```{lang}\n{paper_body(plan, task_text)}\n```", outro)


# ----------------------------------------------------------------------------- Markdown


def headings(plan: Plan, task_text: str, variant: int) -> str:
    intro, outro = _prose(plan, variant)
    blocks = [f"**Task:** {task_text}" if variant % 2 else "", intro]
    hashes = ("###", "####", "##")[variant % 3]
    for n, st in enumerate(plan.stages, 1):
        lines = [f"{hashes} Stage {n}: {_cap(st.name)}", "", st.why or WHY[st.kind], ""]
        if st.grasp is not None:
            lines += ["**Grasp:**", f"- {grasp_text(st)}"]
        if st.release:
            lines += ["**Release:**", '- <"release">']
        subs = [t for t in st.tuples if t.kind == "sub-goal"]
        paths = [t for t in st.tuples if t.kind == "path"]
        if subs:
            lines += ["**Sub-goal constraints:**", *[f"- {tuple_text(t)}" for t in subs]]
        if paths:
            lines += ["**Path constraints:**", *[f"- {tuple_text(t)}" for t in paths]]
        if st.flow is not None:
            lines += ["**Flow constraint:**", f"- {flow_text(st.flow)}"]
        blocks.append("\n".join(lines))
    blocks += ["### Summary", outro]
    return _join(*blocks)


def bold(plan: Plan, task_text: str, variant: int) -> str:
    intro, outro = _prose(plan, variant)
    lines = []
    for n, st in enumerate(plan.stages, 1):
        lines.append(f"{n}. **{_cap(st.name)}**")
        lines += [f"   - `{t}`" for t in stage_lines(st)]
    return _join(intro, "\n".join(lines), outro)


def flows_end(plan: Plan, task_text: str, variant: int) -> str:
    intro, outro = _prose(plan, variant)
    blocks = [intro]
    for n, st in enumerate(plan.stages, 1):
        body = [t for t in stage_lines(_without_flow(st))]
        blocks.append("\n".join([f"## Stage {n} - {_cap(st.name)}", *[f"- {t}" for t in body]]))
    flows = _flows(plan)
    if flows:
        lines = ["### Flow constraints", ""]
        for k, (n, fl) in enumerate(flows):
            style = (variant + k) % 3
            if style == 0:
                lines.append(f"- Stage {n} to Stage {min(n + 1, len(plan.stages))}: {flow_text(fl)}")
            elif style == 1:
                lines.append(f"**Stage {n} flow constraint:** {flow_text(fl)}")
            else:
                lines.append(f"- Stage {n}: {flow_text(fl)}")
        blocks.append("\n".join(lines))
    else:
        blocks.append("### Flow constraints\n\nNone: the stages run one after another.")
    blocks.append(outro)
    return _join(*blocks)


def _without_flow(st: St) -> St:
    return St(st.name, st.tuples, st.grasp, st.release, None, st.why)


def stage_lines_layout(plan: Plan, task_text: str, variant: int) -> str:
    intro, outro = _prose(plan, variant)
    blocks = [f"Task: {task_text}", intro]
    dash = ("-", "–", ":")[variant % 3]
    for n, st in enumerate(plan.stages, 1):
        head = f"Stage {n}: {_cap(st.name)}" if dash == ":" else f"Stage {n} {dash} {_cap(st.name)}"
        lines = [head]
        if st.grasp is not None:
            lines.append(f"* {grasp_text(st)}")
        if st.release:
            lines.append('* <"release">')
        subs = [t for t in st.tuples if t.kind == "sub-goal"]
        paths = [t for t in st.tuples if t.kind == "path"]
        if subs:
            lines += ["Sub-goal constraints:", *[f"* {tuple_text(t)}" for t in subs]]
        if paths:
            lines += ["Path constraints:", *[f"* {tuple_text(t)}" for t in paths]]
        if st.flow is not None:
            lines += ["Flow constraint:", f"* {flow_text(st.flow)}"]
        blocks.append("\n".join(lines))
    blocks.append(outro)
    return _join(*blocks)


# ----------------------------------------------------------------------------- code


def _part_of(ref: str) -> str:
    """The part a ``get_point_cloud`` call asks for: the reference without its geometry."""
    segs = ref.split(" of ")
    if len(segs) >= 3:
        return " of ".join(segs[1:])
    if len(segs) == 2 and segs[0].removeprefix("the ") in GEOMETRY_LIKE:
        return segs[1]
    return ref


def _cost_body(t: Tup) -> list[str]:
    lines: list[str] = []
    for i, ref in enumerate(t.refs[:2], 1):
        lines.append(f'    pc{i} = get_point_cloud({q(_part_of(ref))}, -1)')
    if len(t.refs) >= 2:
        lines += [
            "    point1 = np.mean(pc1, axis=0)",
            "    point2 = np.mean(pc2, axis=0)",
            "    cost = np.linalg.norm(point1 - point2)",
        ]
    else:
        lines += ["    pc1_previous = get_point_cloud(" + q(_part_of(t.refs[0])) + ", -2)",
                  "    cost = np.linalg.norm(np.mean(pc1, axis=0) - np.mean(pc1_previous, axis=0))"]
    return [*lines, "    return cost"]


def code(plan: Plan, task_text: str, variant: int) -> str:
    out: list[str] = []
    for n, st in enumerate(plan.stages, 1):
        out.append("### <stage constraints splitter> ###")
        out.append(f"### stage {n} sub-goal constraints ({st.name})")
        k = 0
        if st.grasp is not None:
            k += 1
            target = st.grasp or ""
            out += [f"def stage_{n}_subgoal_constraint{k}():",
                    f'    """constraints: {grasp_text(st)}"""',
                    f"    return grasp({q(target)})", "", ""]
        if st.release:
            k += 1
            out += [f"def stage_{n}_subgoal_constraint{k}():",
                    '    """constraints: <"release">"""', "    release()", "    return", "", ""]
        for t in st.tuples:
            if t.kind != "sub-goal":
                continue
            k += 1
            out += [f"def stage_{n}_subgoal_constraint{k}():",
                    f'    """constraints: {tuple_text(t)}"""', *_cost_body(t), "", ""]
        paths = [t for t in st.tuples if t.kind == "path"]
        if paths:
            out.append(f"### stage {n} path constraints")
            for j, t in enumerate(paths, 1):
                out += [f"def stage_{n}_path_constraint{j}():",
                        f'    """constraints: {tuple_text(t)}"""', *_cost_body(t), "", ""]
        if st.flow is not None:
            out += [f"### stage {n} flow constraints",
                    f"def stage_{n}_flow_constraints():",
                    f'    """constraints: {flow_text(st.flow)}"""',
                    f"    return {n + 1}", "", ""]
    body = "\n".join(out).rstrip()
    intro, outro = _prose(plan, variant)
    if variant % 2:
        return _join("Here are the cost functions for each stage:", body, outro)
    return _join(intro, f"```python\n{body}\n```", outro)


# ----------------------------------------------------------------------------- JSON


def decompose(ref: str) -> dict[str, str]:
    """A reference as a JSON-writing model splits it: geometry, part, object."""
    segs = [s.removeprefix("the ").strip() for s in ref.split(" of ")]
    if len(segs) >= 3:
        return {"geometry": segs[0], "part": " of ".join(segs[1:-1]), "obj": segs[-1]}
    if len(segs) == 2:
        if segs[0] in GEOMETRY_LIKE:
            return {"geometry": segs[0], "part": "body", "obj": segs[1]}
        return {"geometry": "area", "part": segs[0], "obj": segs[1]}
    return {"geometry": "area", "part": "body", "obj": segs[0]}


def decompose_part(target: str) -> dict[str, str]:
    segs = [s.removeprefix("the ").strip() for s in target.split(" of ")]
    if len(segs) == 1:
        return {"part": "body", "obj": segs[0]}
    return {"part": " of ".join(segs[:-1]), "obj": segs[-1]}


def full_ref(ref: str) -> str:
    d = decompose(ref)
    return f"the {d['geometry']} of the {d['part']} of the {d['obj']}"


def full_part(target: str) -> str:
    d = decompose_part(target)
    return f"the {d['part']} of the {d['obj']}"


def spelled_out(plan: Plan) -> Plan:
    """The plan with every reference written in full, as the JSON layout writes it."""
    stages = []
    for st in plan.stages:
        tuples = tuple(Tup(t.kind, tuple(full_ref(r) for r in t.refs), t.description) for t in st.tuples)
        grasp = None if st.grasp is None else (full_part(st.grasp) if st.grasp else "")
        stages.append(St(st.name, tuples, grasp, st.release, st.flow, st.why))
    return Plan(plan.id, plan.task, tuple(stages), plan.intro, plan.outro, plan.layouts)


def json_layout(plan: Plan, task_text: str, variant: int) -> str:
    stages = []
    for st in plan.stages:
        def con(t: Tup) -> dict[str, object]:
            return {"refs": [decompose(r) for r in t.refs], "description": t.description, "note": None}
        stages.append({
            "name": st.name,
            "kind": st.kind,
            "grasp_target": decompose_part(st.grasp) if st.grasp else None,
            "subgoals": [con(t) for t in st.tuples if t.kind == "sub-goal"],
            "paths": [con(t) for t in st.tuples if t.kind == "path"],
            "flow": None if st.flow is None else {"condition": st.flow.condition, "note": st.flow.note},
        })
    doc = {"task": task_text, "stages": stages}
    intro, outro = _prose(plan, variant)
    return _join(intro, "```json\n" + json.dumps(doc, indent=2) + "\n```", outro)


def _multiline(t: str) -> str:
    """A long tuple broken after each element, as some models wrap them."""
    if len(t) < 120:
        return t
    inner = t[1:-1].split('", "')
    return "<" + '",\n     "'.join(inner) + ">"


def overview(plan: Plan, task_text: str, variant: int) -> str:
    """A plan overview list first, then per stage a bold label, prose and labelled tuples
    ("Sub-goal constraint 1: <…>"), long tuples wrapped over several lines."""
    intro, outro = _prose(plan, variant)
    plan_list = "\n".join(f"{n}. {_cap(st.name)}" for n, st in enumerate(plan.stages, 1))
    blocks = [intro, "**Plan overview**", plan_list, "**Details**"]
    for n, st in enumerate(plan.stages, 1):
        lines = [f"**Stage {n} ({st.name}):**", st.why or WHY[st.kind]]
        if st.grasp is not None:
            lines.append(f"- Grasp: {grasp_text(st)}")
        if st.release:
            lines.append('- Release: <"release">')
        for k, t in enumerate([t for t in st.tuples if t.kind == "sub-goal"], 1):
            lines.append(f"- Sub-goal constraint {k}: {_multiline(tuple_text(t))}")
        for k, t in enumerate([t for t in st.tuples if t.kind == "path"], 1):
            lines.append(f"- Path constraint {k}: {_multiline(tuple_text(t))}")
        if st.flow is not None:
            lines.append(f"- Flow constraint: {flow_text(st.flow)}")
        blocks.append("\n".join(lines))
    blocks.append(outro)
    return _join(*blocks)


def compact(plan: Plan, task_text: str, variant: int) -> str:
    """One line per stage: "Stage N (name): <…>; <…>", flows gathered at the end as
    "Stage N Flow Constraint: <…> (…)"."""
    intro, outro = _prose(plan, variant)
    lines = []
    for n, st in enumerate(plan.stages, 1):
        body = [t for t in stage_lines(_without_flow(st))]
        lines.append(f"Stage {n} ({st.name}): " + "; ".join(body))
    flows = [f"Stage {n} Flow Constraint: {flow_text(fl)}" for n, fl in _flows(plan)]
    return _join(intro, "\n".join(lines), "\n".join(flows), outro)


LAYOUTS: dict[str, Printer] = {
    "paper": paper,
    "headings": headings,
    "bold": bold,
    "flows_end": flows_end,
    "code": code,
    "stage_lines": stage_lines_layout,
    "json": json_layout,
    "fenced": fenced,
    "overview": overview,
    "compact": compact,
}
"""Every layout printer by name."""

NAMELESS = frozenset({"code"})
"""Layouts that carry no stage names (the paper's cost-code form): names are not compared."""
