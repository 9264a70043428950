"""The cost-function block as tables: the compiled terms, the stages, the model-written code.

Rows are plain lists (for ``gr.Dataframe``), one per term or stage, under
:data:`TERM_HEADERS` / :data:`STAGE_HEADERS`. Costs and tolerances are strings formatted alike
(:func:`format_cost`): three significant digits, scientific below 1e-3.
"""

from __future__ import annotations

import math

from geomanip.agent.lookup import find_stage
from geomanip.agent.types import ProgramPreview, StagePreview, TermRow

MET = "✓"
NOT_MET = "✗"

TERM_HEADERS: tuple[str, ...] = (
    "stage", "kind", "constraint", "reading", "cost", "tolerance", "met", "code",
)
"""Columns of :func:`term_rows`: the stage number, ``sub-goal``/``path``, the constraint's
words, the relation they were read as (``model-written code`` for a code term), the cost at
the solved pose, the tolerance, ✓/✗, and ``yes`` where model-written code computes it."""

STAGE_HEADERS: tuple[str, ...] = (
    "stage", "name", "kind", "held", "satisfied", "solve", "solve ms", "message",
)
"""Columns of :func:`stage_rows`: number, name, ``grasp``/``release``/``move``, the held part,
✓/✗ (``error`` when it could not be solved), ``solved now``/``reused``, the solve time in
milliseconds, and the stage's remark or ``error: …``."""

CODE_READING = "model-written code"


def format_cost(x: float) -> str:
    """``x`` with three significant digits: ``"0.123"``, ``"12.0"``, ``"1.23e+03"``;
    ``"4.56e-05"`` below 1e-3; ``"0"`` for zero; ``"inf"``/``"nan"`` as such."""
    x = float(x)
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if x == 0.0:
        return "0"
    if abs(x) < 1e-3:
        return f"{x:.2e}"
    return f"{x:#.3g}".rstrip(".")


def term_row(t: TermRow) -> list[object]:
    """One row under :data:`TERM_HEADERS`."""
    return [
        t.stage,
        t.kind,
        t.name,
        CODE_READING if t.code is not None and not t.relation else t.relation,
        format_cost(t.cost),
        format_cost(t.tolerance),
        MET if t.satisfied else NOT_MET,
        "yes" if t.code is not None else "",
    ]


def term_rows(preview: ProgramPreview, stage: int | None = None) -> list[list[object]]:
    """The compiled terms of ``stage`` (every stage's, in order, when ``None``).

    Raises:
        AgentError: ``stage`` is not a stage of the program.
    """
    stages = preview.stages if stage is None else (find_stage(preview, stage),)
    return [term_row(t) for s in stages for t in s.terms]


def stage_row(s: StagePreview) -> list[object]:
    """One row under :data:`STAGE_HEADERS`."""
    if s.error is not None:
        satisfied = "error"
        message = f"error: {s.error}" + (f" ({s.message})" if s.message else "")
    else:
        satisfied = MET if s.satisfied else NOT_MET
        message = s.message
    return [
        s.number,
        s.name,
        s.kind,
        "" if s.held is None else s.held.key,
        satisfied,
        "reused" if s.reused else "solved now",
        f"{1000.0 * s.solve_s:.0f}",
        message,
    ]


def stage_rows(preview: ProgramPreview) -> list[list[object]]:
    """One row per stage, in program order."""
    return [stage_row(s) for s in preview.stages]


def code_text(preview: ProgramPreview) -> str:
    """The model-written cost functions of the code terms, per stage, as one Python text::

        # stage 2: move the ball above the hoop
        # sub-goal: the center of the ball is 10 cm above the rim
        def cost(...): ...

    ``""`` when no term is model-written code.
    """
    blocks = []
    for s in preview.stages:
        coded = [t for t in s.terms if t.code is not None]
        if not coded:
            continue
        lines = [f"# stage {s.number}: {s.name}"]
        for t in coded:
            lines.append(f"# {t.kind}: {t.name}")
            lines.append((t.code or "").rstrip())
            lines.append("")
        blocks.append("\n".join(lines).rstrip())
    return "\n\n".join(blocks) + ("\n" if blocks else "")
