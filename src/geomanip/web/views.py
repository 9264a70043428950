"""What the page shows, computed from the agent's values (pure functions, no Gradio).

Each function turns one agent value (a :class:`~geomanip.agent.types.ProgramPreview`, a
:class:`~geomanip.agent.types.Validation`, a run outcome, a diagnosis) into the text, table or
image one element of the page displays. Positions are printed in metres (world frame).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

import numpy as np

from geomanip.agent.types import Diagnosis, ProgramDiff, ProgramPreview, Validation
from geomanip.errors import AgentError

ALL_STAGES = "all"
"""The stage selector's value for "every stage"."""

NO_PROGRAM = "(no program yet: load a scene and press Plan)"


def stage_choices(preview: ProgramPreview | None) -> list[tuple[str, str]]:
    """The stage selector's (label, value) choices: ``all`` then ``"N: name"`` per stage."""
    choices = [("all stages", ALL_STAGES)]
    if preview is not None:
        choices += [(f"{s.number}: {s.name}", str(s.number)) for s in preview.stages]
    return choices


def parse_stage(value: str | None, preview: ProgramPreview | None) -> int | None:
    """The selected stage number, ``None`` for all (or a number the preview no longer has)."""
    if not value or value == ALL_STAGES or preview is None:
        return None
    try:
        n = int(str(value).split(":")[0])
    except ValueError:
        return None
    return n if any(s.number == n for s in preview.stages) else None


def pose_readout(preview: ProgramPreview | None) -> str:
    """One line per stage: its solved goal position (m), approach axis, solve state.

    ``stage 2 move "move to the ready-to-press position": x=+0.1234 y=+0.5678 z=+0.0912 m,
    approach (+0.00, +1.00, +0.00); solved in 41 ms``
    """
    if preview is None:
        return NO_PROGRAM
    lines = []
    for s in preview.stages:
        x, y, z = (float(v) for v in np.asarray(s.goal.translation, dtype=float))
        a = np.asarray(s.goal.rotation, dtype=float)[:, 2]
        state = "reused" if s.reused else f"solved in {s.solve_s * 1000:.0f} ms"
        met = "" if s.satisfied else "; NOT all constraints met"
        err = f"; error: {s.error}" if s.error else ""
        lines.append(f'stage {s.number} {s.kind} "{s.name}": x={x:+.4f} y={y:+.4f} z={z:+.4f} m, '
                     f"approach ({a[0]:+.2f}, {a[1]:+.2f}, {a[2]:+.2f}); {state}{met}{err}")
    lines.extend(f"error: {e}" for e in preview.errors)
    return "\n".join(lines)


_POSE = re.compile(r"^stage (\d+) .*?: x=([-+0-9.]+) y=([-+0-9.]+) z=([-+0-9.]+) m", re.M)


def parse_pose_readout(text: str) -> dict[int, tuple[float, float, float]]:
    """Inverse of :func:`pose_readout`'s positions: stage number → (x, y, z) m (the browser
    tests and the benchmark read the page with it)."""
    return {int(m[1]): (float(m[2]), float(m[3]), float(m[4])) for m in _POSE.finditer(text)}


def issues_text(validation: Validation | None, applied: bool = True) -> str:
    """The program's live check: ``valid`` or one line per issue at its line and column."""
    if validation is None:
        return ""
    if validation.ok:
        n = len(getattr(validation.program, "stages", ()) or ())
        head = f"valid: {n} stage{'s' if n != 1 else ''}"
        warnings = [i for i in validation.issues if i.severity != "error"]
        return "\n".join([head + ("" if applied else " (not applied)")]
                         + [_issue_line(i) for i in warnings])
    lines = [f"{len(validation.issues)} problem{'s' if len(validation.issues) != 1 else ''} "
             "(the program shown in the other blocks is the last valid one):"]
    return "\n".join(lines + [_issue_line(i) for i in validation.issues])


def _issue_line(issue: Any) -> str:
    where = f"line {issue.line}" if issue.line else "program"
    if issue.line and issue.column:
        where += f", column {issue.column}"
    return f"{where}: {issue.severity}: {issue.message}"


def diff_text(diff: ProgramDiff | None, what: str = "") -> str:
    """The diff of constraints, with a heading naming what made it."""
    from geomanip.agent.diff import format_diff

    if diff is None:
        return ""
    head = f"changes ({what})" if what else "changes"
    if diff.empty:
        return f"{head}: none"
    stages = ", ".join(str(n) for n in diff.changed_stages)
    return f"{head}, stages {stages}:\n{format_diff(diff)}"


def table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> dict[str, Any]:
    """A ``gr.Dataframe`` value: headers and rows (cells as shown)."""
    return {"headers": list(headers), "data": [[_cell(c) for c in r] for r in rows] or
            [["" for _ in headers]]}


def _cell(value: Any) -> Any:
    if isinstance(value, float | np.floating):
        return f"{float(value):.4g}"
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    return value if isinstance(value, int | str) else str(value)


def stage_table(preview: ProgramPreview | None) -> dict[str, Any]:
    """Block (ii)'s stage-by-stage table (:func:`geomanip.agent.figures.stage_rows`)."""
    from geomanip.agent.figures import STAGE_HEADERS, stage_rows

    return table(STAGE_HEADERS, stage_rows(preview) if preview is not None else [])


def term_table(preview: ProgramPreview | None, stage: int | None) -> dict[str, Any]:
    """Block (iii)'s compiled cost terms with their costs at the solved pose."""
    from geomanip.agent.figures import TERM_HEADERS, term_rows

    return table(TERM_HEADERS, term_rows(preview, stage) if preview is not None else [])


def code_text(preview: ProgramPreview | None) -> str:
    """Block (iii)'s model-written cost functions (:func:`geomanip.agent.figures.code_text`),
    or a remark when every term is a typed relation."""
    if preview is None:
        return ""
    from geomanip.agent.figures import code_text as coded

    return coded(preview) or "# no model-written code: every term is a typed relation"


def trajectory(preview: ProgramPreview | None, stage: int | None) -> str:
    """Block (v)'s 3D figure (plotly) as JSON for the page's persistent view
    (:mod:`geomanip.web.trajectory_view`); ``""`` without a preview."""
    if preview is None:
        return ""
    from geomanip.agent.figures import trajectory_figure
    from geomanip.web.trajectory_view import figure_json

    return figure_json(trajectory_figure(preview, stage))


def overlay(scene: Any, preview: ProgramPreview | None, stage: int | None) -> Any:
    """Block (iv)'s image: the scene with the stage's part masks (the bare image before a
    program; ``None`` without a scene)."""
    if scene is None:
        return None
    image = np.asarray(scene.display_rgb, dtype=np.uint8)
    if preview is None:
        return image
    from geomanip.agent.overlay import stage_overlay

    return stage_overlay(image, preview, stage, upside_down=bool(getattr(scene, "flipped", False)))


def run_summary(outcome: Any) -> str:
    """Block (v)'s result line: success, steps, replans, wall time, and the run's summary."""
    if outcome is None:
        return ""
    ok = "SUCCESS" if outcome.success else "FAILED"
    return (f"{ok}: {outcome.steps} steps, {outcome.replans} replans, {outcome.wall_s:.1f} s\n"
            f"{outcome.summary}\nrun directory: {outcome.run_dir}")


def diagnosis_text(d: Diagnosis | None) -> str:
    """The offline analyser's reading: the failure, its stage, evidence, and the proposal's
    explanation and diff (the proposal is applied only by the accept button)."""
    if d is None:
        return ""
    where = f" in stage {d.stage}" if d.stage else ""
    lines = [f"failure: {d.failure}{where}"]
    lines += [f"  evidence: {e}" for e in d.evidence]
    if d.proposal is None:
        lines.append(f"no concrete change proposed. {d.explanation}".rstrip())
    else:
        lines.append(f"proposal (not applied until you press 'Accept proposal'): {d.explanation}")
        lines.append(diff_text(d.diff, "proposal"))
    return "\n".join(lines)


def parse_seeds(text: str, limit: int = 100) -> list[int]:
    """``"0-4"`` / ``"0, 3, 7"`` / ``"0-2, 9"`` → the seeds, in order, without repeats.

    Raises:
        AgentError: not seeds and ranges of integers >= 0, or more than ``limit`` of them.
    """
    seeds: dict[int, None] = {}
    for piece in re.split(r"[,\s]+", (text or "").strip()):
        if not piece:
            continue
        m = re.fullmatch(r"(\d+)(?:-(\d+))?", piece)
        if not m or (m[2] is not None and int(m[2]) < int(m[1])):
            raise AgentError(f"seeds {text!r}: expected integers >= 0 and ranges such as "
                             "'0-4' or '0, 3, 7'")
        lo, hi = int(m[1]), int(m[2] if m[2] is not None else m[1])
        for s in range(lo, hi + 1):
            seeds.setdefault(s)
            if len(seeds) > limit:
                raise AgentError(f"seeds {text!r}: at most {limit} seeds per collection")
    if not seeds:
        raise AgentError("no seeds given; e.g. '0-4' or '0, 3, 7'")
    return list(seeds)
