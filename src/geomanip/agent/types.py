"""Values the agent computes and the web page draws (frozen; arrays read-only by convention).

Units: metres, radians, seconds. Poses are :class:`~geomanip.geometry.pose.Pose` (gripper
frame: approach = R[:, 2], binormal = R[:, 1]).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from geomanip.geometry.pose import Pose
from geomanip.program.ir import PartRef


@dataclass(frozen=True)
class TermRow:
    """One compiled cost term of a stage, evaluated at the stage's solved pose.

    Attributes:
        stage: 1-based stage number.
        kind: ``"sub-goal"`` or ``"path"``.
        name: the term's name (normally the constraint's description).
        relation: the typed relation the words were read as (e.g. ``"Positional(above, 0.1 m)"``),
            ``""`` when the term is model-written code.
        cost: the term's cost at the solved pose (a path term: its largest cost over the
            optimised control points).
        tolerance: below this the constraint counts as met.
        code: the model-written cost function's source where code mode compiled the term
            (``None`` for typed terms).
    """

    stage: int
    kind: str
    name: str
    relation: str
    cost: float
    tolerance: float
    code: str | None = None

    @property
    def satisfied(self) -> bool:
        return self.cost < self.tolerance


@dataclass(frozen=True)
class StagePreview:
    """One stage of the program, solved (not executed) from the perceived scene.

    Attributes:
        number: 1-based stage number.
        name: the stage's name.
        kind: ``"grasp"``, ``"release"`` or ``"move"``.
        start: the gripper pose the stage starts from (the previous stage's goal; the
            observed pose for stage 1).
        goal: the solved gripper pose at the stage's end (grasp: the grasp pose).
        waypoints: the path from ``start`` to ``goal`` (both included).
        terms: the compiled cost terms with their costs at ``goal``.
        parts: the parts the stage reads (masks of these are drawn for the stage).
        held: the part held during the stage (moves with the gripper), or ``None``.
        satisfied: every term below tolerance.
        solve_s: seconds spent solving this stage now (0 when reused).
        reused: the result came from the cache (nothing this stage depends on changed).
        message: a remark ("grasp at the narrowest width", "no constraints: stays").
        error: why the stage could not be solved (``None`` when it was).
    """

    number: int
    name: str
    kind: str
    start: Pose
    goal: Pose
    waypoints: tuple[Pose, ...]
    terms: tuple[TermRow, ...]
    parts: tuple[PartRef, ...]
    held: PartRef | None
    satisfied: bool
    solve_s: float
    reused: bool
    message: str = ""
    error: str | None = None


@dataclass(frozen=True)
class ProgramPreview:
    """The whole program solved stage by stage from one observation.

    Attributes:
        stages: one preview per stage, in program order.
        clouds: the perceived part clouds at the observation (world frame, (N, 3) each).
        masks: each perceived part's processed mask in the observation's image, (H, W) bool.
        labels: each perceived part's selected scene label (for the legend).
        perception: the parser's report (``ParseReport.to_json()``).
        solve_s: seconds this preview took (perception excluded when it was cached).
        resolved: the stage numbers solved now; the others were reused.
        errors: problems that stop the preview as a whole (a part no mask matches, …).
    """

    stages: tuple[StagePreview, ...]
    clouds: Mapping[PartRef, NDArray[np.float64]]
    masks: Mapping[PartRef, NDArray[np.bool_]]
    labels: Mapping[PartRef, str]
    perception: Mapping[str, Any]
    solve_s: float
    resolved: tuple[int, ...]
    errors: tuple[str, ...] = ()


@dataclass(frozen=True)
class ProgramIssue:
    """One problem of a program text, where it is.

    Attributes:
        line: 1-based line in the text (0 when the problem is the program as a whole).
        column: 1-based column (0 when unknown).
        message: what is wrong and what would be right.
        severity: ``"error"`` (the program cannot run) or ``"warning"``.
    """

    line: int
    column: int
    message: str
    severity: str = "error"


@dataclass(frozen=True)
class Validation:
    """The live check of a program text.

    Attributes:
        ok: the text parses and every constraint and flow can be read.
        program: the parsed program (``None`` when it does not parse).
        issues: the problems, each at its line.
    """

    ok: bool
    program: Any
    issues: tuple[ProgramIssue, ...] = ()


@dataclass(frozen=True)
class ConstraintChange:
    """One difference between two programs, per stage.

    Attributes:
        stage: 1-based stage number in the new program (in the old one for a removed stage).
        change: ``"added"``, ``"removed"`` or ``"changed"`` (of a constraint, a flow, a grasp
            target, a stage name), or ``"stage added"`` / ``"stage removed"``.
        what: ``"sub-goal"``, ``"path"``, ``"flow"``, ``"grasp"``, ``"name"`` or ``"stage"``.
        old: the old text (``""`` when added).
        new: the new text (``""`` when removed).
    """

    stage: int
    change: str
    what: str
    old: str
    new: str


@dataclass(frozen=True)
class ProgramDiff:
    """What changed from one program to another.

    Attributes:
        changes: every change, in stage order.
        changed_stages: the new program's stage numbers whose content changed (added stages
            included).
    """

    changes: tuple[ConstraintChange, ...] = ()
    changed_stages: tuple[int, ...] = ()

    @property
    def empty(self) -> bool:
        return not self.changes


@dataclass(frozen=True)
class Diagnosis:
    """What the offline failure analyser read from a run record.

    Attributes:
        failure: one of ``"success"``, ``"never grasped"``, ``"slipped"``,
            ``"constraint not met"``, ``"unreachable"``, ``"out of steps"``, ``"error"``,
            ``"unknown"``.
        stage: the stage it happened in (1-based; 0 when none).
        evidence: the record's lines that show it (messages, costs, step counts).
        proposal: the revised program text that would address it (``None`` when no concrete
            change is known); applied only when the user accepts it.
        explanation: the change in words ("add a sub-goal: the gripper grasps near the
            centre of the banana").
        diff: the proposal's diff against the run's program.
    """

    failure: str
    stage: int
    evidence: tuple[str, ...]
    proposal: str | None
    explanation: str
    diff: ProgramDiff = field(default_factory=ProgramDiff)


@dataclass(frozen=True)
class Revision:
    """A program revised by the language model (chat, failure, demonstration) or by hand.

    Attributes:
        source: ``"chat"``, ``"failure"``, ``"demo"``, ``"plan"``, ``"edit"`` or ``"analyser"``.
        request: what the user said (or the command).
        text: the revised program's text (canonical form).
        program: the revised program.
        diff: against the program before.
        answer: the model's raw answer (``""`` without a model).
        attempts: records of the model's attempts (paths), for the run directory.
    """

    source: str
    request: str
    text: str
    program: Any
    diff: ProgramDiff
    answer: str = ""
    attempts: tuple[str, ...] = ()
