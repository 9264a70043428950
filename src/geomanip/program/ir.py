"""The typed intermediate representation of a constraint program.

A :class:`TaskProgram` is a sequence of :class:`Stage` s. A stage is a grasp, a release or a
move; it carries sub-goal constraints (must hold when the stage ends), path constraints (must
hold all along the stage) and at most one :class:`FlowConstraint` (where to go next).

A :class:`Constraint` is the paper's tuple ``<"sub-goal constraints", ref1, ref2, …, text>``:
its geometric references and its description in words. The description is interpreted into a
typed relation later (``geomanip.constraints``); the IR keeps the words.

A :class:`GeometricRef` is "`geometry` of `part` of `object`", e.g. *the center of the rim of
the hoop* → ``GeometricRef("center", "rim", "hoop")``. Every string in the IR is normalised
(lower case, single spaces, no leading article), so two spellings of one program compare equal.

All values are frozen dataclasses: hashable, comparable, safe to share.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

ROBOT_OBJECT = "robot"
"""The object name of the robot's own parts (gripper approach, binormal, center)."""

DEFAULT_GEOMETRY = "area"
"""Geometry of a reference that names only a part ("the surface of the table")."""

DEFAULT_PART = "body"
"""Part of a reference that names only geometry and object ("the center of the ball")."""


@dataclass(frozen=True, order=True)
class PartRef:
    """A part of an object: the unit a point cloud is perceived for.

    Attributes:
        part: the object part, e.g. ``"handle"``, ``"gripper approach"``.
        obj: the whole object, e.g. ``"teapot"``, ``"robot"``.
    """

    part: str
    obj: str

    @property
    def key(self) -> str:
        """Canonical text, e.g. ``"the handle of the teapot"``; the key of a part cloud."""
        return f"the {self.part} of the {self.obj}"

    @property
    def is_robot(self) -> bool:
        """True for the robot's own parts (the gripper), which move with the gripper."""
        return self.obj == ROBOT_OBJECT

    def __str__(self) -> str:
        return self.key


@dataclass(frozen=True, order=True)
class GeometricRef:
    """``geometry`` of ``part`` of ``obj`` (the paper's geometric component).

    Attributes:
        geometry: the primitive, e.g. ``"center"``, ``"axis"``, ``"heading direction"``,
            ``"normal"``, ``"plane"``, ``"left edge"``, ``"area"``.
        part: the object part, e.g. ``"blade"``.
        obj: the object, e.g. ``"kitchen knife"``.
    """

    geometry: str
    part: str
    obj: str

    @property
    def part_ref(self) -> PartRef:
        """The part whose point cloud this geometry is computed from."""
        return PartRef(self.part, self.obj)

    @property
    def text(self) -> str:
        """Canonical text, e.g. ``"the center of the blade of the kitchen knife"``."""
        return f"the {self.geometry} of the {self.part} of the {self.obj}"

    def __str__(self) -> str:
        return self.text


class ConstraintKind(enum.Enum):
    """Whether a constraint holds at the end of a stage or all along it."""

    SUBGOAL = "sub-goal"
    PATH = "path"


@dataclass(frozen=True)
class Constraint:
    """One geometric constraint tuple.

    Attributes:
        kind: sub-goal (at the stage's end) or path (throughout the stage).
        refs: the geometric references the tuple lists, in order.
        description: the constraint in words, e.g. "the center of A is directly above the
            center of B by 10 cm"; interpreted by ``geomanip.constraints.relations``.
        note: a trailing remark in parentheses after the tuple, if any (kept, not interpreted).
    """

    kind: ConstraintKind
    refs: tuple[GeometricRef, ...]
    description: str
    note: str | None = None


@dataclass(frozen=True)
class FlowConstraint:
    """The paper's ``<"flow constraints", "condition">`` tuple.

    Attributes:
        condition: the text inside the tuple, e.g. "repeat this stage 12 times" or
            "the cup is filled with water".
        note: the remark after the tuple, e.g. "go to stage 3 if satisfied; go to stage 4 if
            not satisfied", without the parentheses. The stage machine reads the transition
            targets from it (``geomanip.execution.flow``).
    """

    condition: str
    note: str | None = None


class StageKind(enum.Enum):
    """What a stage does with the gripper."""

    GRASP = "grasp"
    RELEASE = "release"
    MOVE = "move"


@dataclass(frozen=True)
class Stage:
    """One stage of a task.

    Attributes:
        name: the stage's name in words, e.g. "grasp the teapot" (may be empty).
        kind: grasp, release or move.
        grasp_target: for a grasp stage, the part to grasp; ``None`` means "close the gripper
            without grasping anything" (the paper's ``<"grasp", "">``). Always ``None`` for
            other kinds.
        subgoals: sub-goal constraints, in order.
        paths: path constraints, in order.
        flow: at most one flow constraint.
    """

    name: str
    kind: StageKind
    grasp_target: PartRef | None = None
    subgoals: tuple[Constraint, ...] = ()
    paths: tuple[Constraint, ...] = ()
    flow: FlowConstraint | None = None

    @property
    def constraints(self) -> tuple[Constraint, ...]:
        """Sub-goal then path constraints."""
        return self.subgoals + self.paths


@dataclass(frozen=True)
class TaskProgram:
    """A whole task: its text and its stages (stage numbers are 1-based in text).

    Attributes:
        task: the task in words, e.g. "put the basketball into the hoop" (may be empty).
        stages: the stages in order.
    """

    task: str
    stages: tuple[Stage, ...] = field(default_factory=tuple)

    def stage(self, number: int) -> Stage:
        """The stage with 1-based ``number``."""
        if not 1 <= number <= len(self.stages):
            from geomanip.errors import ProgramError

            raise ProgramError(
                f"stage {number} does not exist; valid stages are 1..{len(self.stages)}"
            )
        return self.stages[number - 1]

    @property
    def parts(self) -> tuple[PartRef, ...]:
        """Every part any stage refers to (grasp targets and constraint refs), sorted."""
        found: set[PartRef] = set()
        for st in self.stages:
            if st.grasp_target is not None:
                found.add(st.grasp_target)
            for c in st.constraints:
                found.update(r.part_ref for r in c.refs)
        return tuple(sorted(found))
