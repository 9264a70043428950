"""The default predicates: flow conditions decided from observations and proprioception.

A flow condition such as "the basketball is grasped" or "the handle is fully pressed" is
decided here from what the robot can know: the part clouds perceived from the episode's camera
(now, at the stage start and at the episode's first observation) and the robot's own state —
the gripper pose, the finger opening, whether the fingers were commanded closed, touch, and the
executor's grasp-verification record (which part it holds). The simulator's state is never
read. The one thing read from the environment's score is implicit: an episode stops at its
first success, so a flow condition is only ever asked while the task has *not* succeeded.

What is decided (``X``, ``Y`` are parts or objects named in words — "the basketball", "the
rim of the hoop", "the red handle" — resolved to the program's parts by :func:`resolve_part`;
"the gripper" / "the robot" / "the hand" is the robot; ``not`` / ``no longer`` / ``isn't``
negate any form). Given the scene's vocabulary (``scene=``, a
:class:`~geomanip.perception.selection.LabelSelector`), words are first matched to a scene
object: a program part of that object when the words name one, else a *condition part* of that
object that no stage names ("the block" of "the nail is hammered into the block", "the
basket" of "the ball is in the basket"), which the episode perceives for the condition
(:attr:`DefaultPredicates.condition_parts`).

=================================  ===========================================================
condition                          holds when
=================================  ===========================================================
X is grasped / held / picked up /  the fingers are closed on something (commanded closed and
in the gripper; the gripper is     the opening above the empty-closed width plus
holding X; the grasp succeeded     :data:`GRASP_MARGIN`, or the executor's grasp, verified by
                                   vision, holds an object too thin to feel) **and**
                                   the executor's verified grasp holds X's object ("the grasp
                                   succeeded": any object)
X is released / dropped; the       the hand does not hold X's object
gripper released X
the gripper is open / closed;      the fingers were last commanded open / closed (empty: open,
the gripper is empty               or closed on nothing)
X is inside / in / into / within   X's centre lies in Y's box: Y's 2–98th percentile extent in
/ through Y ("in the hoop")        x and y widened by :data:`INSIDE_MARGIN_M`; in height within
                                   half of Y's height or of Y's smaller horizontal extent (a
                                   flat ring holds what passes through it), whichever is more,
                                   plus the margin, around Y's centre — or the typed "X is
                                   inside Y" (an opening's disk, a box) within its tolerance
X is pushed / driven / hammered /  X is inside Y (as above), or X's centre moved toward Y (along
inserted / pressed / ... into Y;   the line between their first centres) at least the amount
the hammer drives X into Y         said, else :data:`STATE_CHANGE_M` ("fully":
                                   :data:`FULL_STATE_CHANGE_M`), since the episode's first
                                   observation; "put / placed / dropped into Y": inside only
X is on / on top of / onto Y       X's centre is over Y's horizontal extent (widened by the
                                   margin) and X's lowest point is within
                                   :data:`ON_BAND_M` of Y's top
X is touching / in contact with /  the clouds come within :data:`TOUCH_M` of each other (the
touches Y                          gripper: Y's cloud within :data:`TOUCH_HAND_M` of the
                                   gripper centre, the pads' reach)
X is opened / closed / pressed /   X's centre moved at least the amount said ("pressed by 3
pushed / turned / activated /      cm", "moved by 5 cm") or :data:`STATE_CHANGE_M` (
moved / lifted / lowered [by d]    "fully": :data:`FULL_STATE_CHANGE_M`) since the episode's
                                   first observation ("moved", "lifted", "lowered": since the
                                   stage start; "lifted" / "raised" upward, "lowered" /
                                   "pressed down" downward, the others in any direction). A
                                   door that is "opened" or "closed" has moved from where the
                                   episode first saw it: a task asks to change a state. With
                                   a direction ("to the left", "right", "up", "down",
                                   "forward", "backward"): the displacement along that world
                                   direction (x right, y front = away from the robot, z up)
X is opened / turned / rotated by  X turned at least θ − :data:`ROTATION_TOLERANCE_RAD` (5°)
θ ("the door is opened by 45       since the episode's first observation
degrees", "the faucet handle is    (:func:`rotation_since`): the angle of X's centre about the
turned by 90 degrees")             fixed axis of the object's hinge / base part when the program
                                   or the scene has one (:meth:`DefaultPredicates._pivot`, the
                                   axis by :func:`fixed_axis`), else the change of X's principal
                                   horizontal direction (≤ 90°: a direction has no sign); with
                                   a direction said, X's centre also moved that way
the stage succeeded / the          every sub-goal constraint of the stage that asks is within
constraints are satisfied / the    its tolerance at the current pose and clouds (the typed
sub-goal is reached                costs, :func:`~geomanip.execution.conditions.cost_below`);
                                   a grasp stage: its target is held; a release: the hand is
                                   open and holds nothing
the task is complete / done        never while the episode runs (it ends at first success)
any other geometric statement      the typed relation of the words
("X is above Y by 5 cm", "the      (:func:`~geomanip.constraints.relations.parse_description`,
distance between X and Y is less   refs resolved to the program's parts) has cost at most its
than 10 cm", "X is left of Y")     tolerance at the current pose and clouds
=================================  ===========================================================

:class:`DefaultPredicates` reads a text at **planning time** (:meth:`DefaultPredicates.reading`:
which form, which parts), so a program whose condition no form decides is refused before the
episode starts (:func:`geomanip.execution.conditions.check_flow_conditions`); evaluating the
predicate needs a :class:`Scene` in the condition context's state under ``"scene"``.
"""

from __future__ import annotations

import dataclasses
import logging
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from geomanip.constraints import region as _region
from geomanip.errors import FlowError, GeomanipError, PerceptionError, ProgramError
from geomanip.execution.conditions import ConditionContext, Predicate
from geomanip.execution.flow import STAGE_SUCCEEDED
from geomanip.geometry.pose import Pose
from geomanip.program.ir import (
    ROBOT_OBJECT,
    GeometricRef,
    PartRef,
    Stage,
    StageKind,
    TaskProgram,
)

if TYPE_CHECKING:
    from geomanip.perception.selection import LabelSelector

log = logging.getLogger(__name__)

GRASP_MARGIN = 0.05
"""A closed gripper whose opening (0 closed … 1 open) exceeds the empty-closed opening by this
much is closed on something (MetaWorld: 5 mm of extra pad distance)."""

INSIDE_MARGIN_M = _region.INSIDE_MARGIN_M
"""Slack of "inside": the container's box is widened by this much, metres — the relations'
:data:`geomanip.constraints.region.INSIDE_MARGIN_M`, so a flow "until X is inside Y" and a
sub-goal "X is inside Y" use one number."""

ON_BAND_M = _region.REST_HEIGHT_M
"""Slack of "on": the lower object's bottom is within this of the upper's top, metres — the
relations' :data:`geomanip.constraints.region.REST_HEIGHT_M` ("A rests on B")."""

TOUCH_M = _region.CONTACT_TOLERANCE_M
"""Two clouds closer than this touch, metres — the relations'
:data:`geomanip.constraints.region.CONTACT_TOLERANCE_M` ("A is in contact with B")."""


TOUCH_HAND_M = 0.05
"""A cloud within this of the gripper centre touches the gripper (the pads reach ±4.5 cm)."""

STATE_CHANGE_M = 0.01
"""A part "pressed" / "opened" / "moved" with no amount moved at least this, metres."""

FULL_STATE_CHANGE_M = 0.02
"""... and "fully pressed" / "fully opened" at least this, metres."""

MOVE_SLACK_M = 0.001
"""Perception noise allowed when a part "moved by d": it must move at least d − 1 mm."""

ROBOT = PartRef("gripper", ROBOT_OBJECT)
"""The robot's part a condition names with "the gripper", "the robot", "the hand"."""

_ROBOT_WORDS = re.compile(
    r"^(?:the )?(?:robot(?:'s)? )?(?:gripper|robot|hand|end[- ]effector|fingers?|claw|arm"
    r"|robot arm|robot hand|gripper fingers|gripper's fingers)$"
)


class UnknownConditionPartError(FlowError):
    """A flow condition names something that is none of the program's parts, no object of the
    scene and not the gripper (a name error, unlike a condition no predicate decides)."""


@dataclass(frozen=True)
class RobotState:
    """The robot's own state at the stage end (proprioception and the executor's record).

    Attributes:
        ee_pose: the gripper pose (world, metres).
        gripper_opening: 0 (closed) … 1 (fully open).
        gripper_closed: the fingers were last commanded closed.
        holding: the part the executor's grasp verification says the hand holds.
        touch_holding: the environment's own ``holding()`` (proprioception: the finger opening
            above empty-closed), if it has one; no contact sensor.
        held_unfelt: the executor's grasp of ``holding`` was verified by vision alone (an
            object too thin for the fingers to feel: the opening is the empty one).
        empty_closed_opening: the opening of a gripper closed on nothing.
    """

    ee_pose: Pose
    gripper_opening: float
    gripper_closed: bool
    holding: PartRef | None = None
    touch_holding: bool | None = None
    held_unfelt: bool = False
    empty_closed_opening: float = 0.3

    @property
    def closed_on_something(self) -> bool:
        """Commanded closed, and the fingers stopped short of closing on nothing (the opening,
        or the environment's ``holding()``), or the executor holds a part whose grasp vision
        verified (an object too thin for the fingers to feel)."""
        if not self.gripper_closed:
            return False
        if self.gripper_opening > self.empty_closed_opening + GRASP_MARGIN:
            return True
        return bool(self.touch_holding) or (self.held_unfelt and self.holding is not None)


@dataclass(frozen=True)
class Scene:
    """What a default predicate looks at (passed as ``ConditionContext.state["scene"]``).

    Attributes:
        robot: proprioception and the grasp record.
        clouds: part → world points now (N, 3), metres.
        stage_start: part → points at the start of the stage that asks.
        first: part → points at the episode's first observation.
        stage: the stage that asks (for "the stage succeeded").
        home: the gripper pose at the episode's first observation (where "the gripper returns
            to its initial position" goes), if known.
    """

    robot: RobotState
    clouds: Mapping[PartRef, NDArray[np.float64]] = field(default_factory=dict)
    stage_start: Mapping[PartRef, NDArray[np.float64]] = field(default_factory=dict)
    first: Mapping[PartRef, NDArray[np.float64]] = field(default_factory=dict)
    stage: Stage | None = None
    home: Pose | None = None

    def cloud(self, part: PartRef, when: str = "now") -> NDArray[np.float64]:
        """The cloud of ``part`` now, at the stage start or at the first observation."""
        table = {"now": self.clouds, "stage": self.stage_start, "first": self.first}[when]
        pts = table.get(part)
        if pts is None and when != "now":
            pts = (self.first if when == "stage" else self.stage_start).get(part)
        if pts is None or len(pts) == 0:
            known = ", ".join(sorted(p.key for p in table)) or "(none)"
            raise FlowError(
                f"no point cloud of {part.key} {'now' if when == 'now' else 'at the ' + when + ' observation'}"
                f" to decide a flow condition; parts perceived: {known}"
            )
        return np.asarray(pts, dtype=np.float64)


def scene_of(context: ConditionContext) -> Scene:
    """The :class:`Scene` in ``context.state`` (FlowError when the executor gave none)."""
    scene = context.state.get("scene")
    if not isinstance(scene, Scene):
        raise FlowError(
            f"stage {context.stage}: a default predicate needs the scene (clouds and the "
            "robot's state) in the condition context, but the stage outcome carried none"
        )
    return scene


# --------------------------------------------------------------------------- names → parts

_STOP = {"the", "a", "an", "of", "its", "their", "this", "that", "object", "part"}
_GEOMETRY_STOP = {"center", "centre", "body", "area", "point", "surface", "axis", "position"}


def _words(text: str) -> set[str]:
    return {w for w in re.findall(r"[a-z0-9]+", text.lower()) if w not in _STOP}


def resolve_part(text: str, parts: Sequence[PartRef]) -> PartRef | None:
    """The program part the words ``text`` name, or None.

    "the gripper" / "the robot" / "the hand" is :data:`ROBOT`. Otherwise the words are read as
    a reference ("the rim of the hoop", "the basketball") and scored against ``parts``: the
    same part and object first; then the most words shared with the part's object (a word
    contained in an object word counts: "ball" names "basketball"), then with its part name;
    ties go to the object's "body", then the first in order.
    """
    t = " ".join(text.lower().split()).strip(" ,.;:'\"")
    if not t:
        return None
    if _ROBOT_WORDS.match(t) or t.endswith(" of the robot"):
        return ROBOT
    try:
        from geomanip.program.refs import parse_ref

        ref: GeometricRef | None = parse_ref(t)
    except (ProgramError, GeomanipError):
        ref = None
    if ref is not None:
        exact = [p for p in parts if p.part == ref.part and p.obj == ref.obj]
        if exact:
            return exact[0]
    said = _words(t) - _GEOMETRY_STOP
    if not said:
        return None
    best: tuple[float, int, PartRef] | None = None
    for i, p in enumerate(parts):
        if p.is_robot:
            continue
        obj_words, part_words = _words(p.obj), _words(p.part)
        score = 0.0
        for w in said:
            if w in obj_words:
                score += 2.0
            elif any(len(w) >= 3 and (w in o or o in w) for o in obj_words):
                score += 1.5
            elif w in part_words:
                score += 1.0
            elif any(len(w) >= 3 and (w in o or o in w) for o in part_words):
                score += 0.5
        if score <= 0:
            continue
        bonus = 0.25 if p.part == "body" else 0.0
        key = (score + bonus, -i, p)
        if best is None or key[:2] > best[:2]:
            best = key
    return None if best is None else best[2]


def _same_object(a: PartRef, b: PartRef) -> bool:
    return a.obj == b.obj


def _centre_ref(p: PartRef) -> GeometricRef:
    """The centre of ``p`` as a relation's point (the robot: the gripper centre)."""
    if p.is_robot:
        return GeometricRef("center", "gripper", ROBOT_OBJECT)
    return GeometricRef("center", p.part, p.obj)


def _region_ref(p: PartRef) -> GeometricRef:
    """``p`` as a relation's region (its box, or an opening's disk)."""
    if p.is_robot:
        return GeometricRef("center", "gripper", ROBOT_OBJECT)
    return GeometricRef("area", p.part, p.obj)


# --------------------------------------------------------------------------- readings


@dataclass(frozen=True)
class Reading:
    """What a condition text was read as (decided at planning time).

    Attributes:
        form: the predicate's name, e.g. ``"grasped"``, ``"inside"``, ``"relation"``.
        parts: the parts it reads (the robot as :data:`ROBOT`).
        negated: the text said "not".
        predicate: the test of a :class:`Scene` (``scene -> bool``, before negation).
        detail: a short account for logs and records.
    """

    form: str
    parts: tuple[PartRef, ...]
    negated: bool
    predicate: Callable[[Scene], bool]
    detail: str = ""

    def __call__(self, context: ConditionContext) -> bool:
        holds = bool(self.predicate(scene_of(context)))
        log.info("stage %d: %s%s -> %s", context.stage, "not " if self.negated else "",
                 self.detail or self.form, holds != self.negated)
        return holds != self.negated


_NEGATIONS: tuple[tuple[re.Pattern[str], str], ...] = (
    (re.compile(r"\b(is|are|was|has|have|does|did|do)(?: not|n't)\b"), r"\1"),
    (re.compile(r"\b(?:is|are) no longer\b"), "is"),
    (re.compile(r"\bno longer\b"), ""),
    (re.compile(r"\bnot\b"), ""),
)


def split_negation(condition_text: str) -> tuple[str, bool]:
    """``condition_text`` normalised and without one negation ("is not", "isn't", "no longer",
    "not"), and whether there was one: ``("the cube is grasped", True)`` for "The cube is not
    grasped." (the reading :meth:`DefaultPredicates.reading` negates)."""
    from geomanip.execution.conditions import normalise_condition

    return _negation(normalise_condition(condition_text))


def _negation(text: str) -> tuple[str, bool]:
    """The text without one negation, and whether there was one."""
    for pattern, repl in _NEGATIONS:
        if pattern.search(text):
            out = " ".join(pattern.sub(repl, text, count=1).split())
            out = re.sub(r"\b(?:does|did|do) (\w+)\b", r"\1", out)
            return out, True
    return text, False


_BE = r"(?:is|are|was|were|has been|have been|gets|got|remains|stays|is now|is still|is being)"
_ADV = r"(?:(?:securely|successfully|firmly|stably|properly|still|now|already|tightly|fully|completely|correctly|safely) )*"
_GRASPED = (
    r"(?:grasped|held|gripped|grabbed|picked(?: up)?|lifted up by the gripper|in (?:the )?gripper"
    r"|in (?:the )?(?:robot's )?hand|secured|in hand|attached to the gripper|caught|clamped"
    r"|between the fingers|inside the gripper|within the gripper|in the grasp)"
)
_RE_GRASPED = re.compile(
    rf"^(?P<x>.+?) {_BE} {_ADV}{_GRASPED}(?: (?:by|in|with) the (?:gripper|robot|hand))?$"
)
_RE_HOLDING = re.compile(
    r"^(?P<r>.+?) (?:is |has |has been |now |still )*(?:successfully |securely |firmly )?"
    r"(?:holding|grasping|gripping|grasped|holds|grasps|grips|has picked up|picked up|is carrying"
    r"|carries|has grabbed|grabbed|has secured|secured|closed (?:on|around)|is closed (?:on|around)"
    r"|has closed (?:on|around))(?: onto)? (?P<x>.+)$"
)
_RE_GRASP_OK = re.compile(
    r"^(?:the )?(?:grasp|grip)(?: of (?P<x>.+?))? (?:is |was |has )?(?:successful|secure|stable"
    r"|succeeded|firm|established|achieved|complete|completed|done)$"
)
_RE_RELEASED = re.compile(
    rf"^(?P<x>.+?) {_BE} {_ADV}(?:released|dropped|let go|let go of|freed|ungrasped|out of the"
    r" gripper|put down|placed down|no longer (?:held|grasped))(?: by the (?:gripper|robot|hand))?$"
)
_RE_RELEASES = re.compile(
    r"^(?P<r>.+?) (?:has |is )?(?:released|releases|dropped|drops|let go of|lets go of|opened"
    r" and released)(?: the object)? (?P<x>.+)$"
)
_RE_GRIPPER = re.compile(
    rf"^(?P<r>.+?) {_BE} {_ADV}(?:(?P<open>open|opened|released|empty)|(?P<closed>closed|shut"
    r"|clenched))$"
)
_RE_INSIDE = re.compile(
    r"^(?P<x>.+?) (?:is |are |has |has been |was |gets |got |goes |went |falls |fell |passes "
    r"|passed |lands |landed |is located |is positioned |is placed |is put |is dropped |is "
    r"lying |is sitting |is resting |fully |completely |entirely |all the way |deep |deeply "
    r"|now |already |securely |safely |properly |successfully |well )*(?:inside|in|into|within"
    r"|through|in the middle of"
    r"|contained in|inside of|in the center of|in the centre of)(?: of)? (?P<y>.+)$"
)
_RE_ON = re.compile(
    r"^(?P<x>.+?) (?:is |are |has |has been |was |gets |got |is placed |is put |is set |is "
    r"resting |rests |is sitting |sits |is lying |lies |is standing |stands |lands |landed |"
    r"is located |is positioned |is stacked |placed |put |set |securely |firmly |stably )*"
    r"(?:on top of|on|onto|upon|atop|on to)(?: the top of| the top surface of)? (?P<y>.+)$"
)
_RE_TOUCH = re.compile(
    r"^(?P<x>.+?) (?:is |are |has |has been |was |comes |makes |remains |stays )*(?:touching|"
    r"touches|touched|in contact with|contacts|contacted|making contact with|makes contact "
    r"with|made contact with|contact with|against|pressing on|pressing against|presses|"
    r"pressing|pushing|pushes|pressed against|resting against)(?: the surface of)? (?P<y>.+)$"
)
_STATE = (
    r"(?P<state>opened|open|closed|shut|pressed down|pressed in|pressed|pushed down|pushed in"
    r"|pushed|depressed|turned on|turned off|turned|rotated|twisted|pulled open|pulled out|"
    r"pulled|moved|displaced|lifted|raised|lowered|hammered in|hammered|driven in|inserted|"
    r"activated|switched on|switched off|triggered|engaged|slid|slid open|slid closed)"
)
_DIRECTION = (
    r"(?:(?:to|towards?|toward|in the direction of) (?:the )?(?:robot's |its |their )?"
    r"(?:left|right|front|back|rear)(?: side)?(?: of the robot)?|leftwards?|rightwards?|upwards?"
    r"|downwards?|forwards?|backwards?|left|right|up|down|counter-?clockwise|anti-?clockwise"
    r"|clockwise)"
)
"""A world direction after a verb of motion ("to the left", "upward", "forward")."""
_AMOUNT = r"(?:by|for|at least|more than|over|through(?= \d))"
_RE_STATE = re.compile(
    rf"^(?P<x>.+?) (?:{_BE} |has |have |)(?P<how>(?:(?:fully|completely|all the way|partially"
    rf"|successfully|sufficiently|properly|now|already|enough|been) )*){_STATE}"
    r"(?: (?:in|open|closed|all the way|fully|completely|successfully|enough))*"
    rf"(?: (?P<dir>{_DIRECTION}))?"
    rf"(?: {_AMOUNT} (?P<d>[^()]+?))?"
    rf"(?: (?P<dir2>{_DIRECTION}))?"
    r"(?: (?:from|since) (?:its|the) (?:initial|original|start(?:ing)?) (?:position|state|pose))?$"
)
_RE_STAGE_OK = re.compile(
    r"^(?:the )?(?:(?:current |previous |last |this |above |prior )?(?:stage|step|sub-?goal|"
    r"sub-?goals|goal|target(?: pose| position)?|motion|movement|move|action|constraints?|"
    r"sub-?goal constraints?|stage's constraints?|stage constraints?|stage \d+)"
    r"(?:'s)?(?: constraints?)?(?: of (?:this|the) stage)?)"
    r" (?:is |are |has |have |has been |have been |was |were |is all |are all |all )?"
    r"(?:satisfied|met|reached|achieved|completed|complete|done|successful|succeeded|finished|"
    r"fulfilled|accomplished|ok|okay|executed|attained)(?: successfully)?$"
)
_RE_REACHED = re.compile(
    r"^(?:the )?(?:gripper|robot|hand|end[- ]effector) (?:has |is )?(?:reached|arrived at|"
    r"at) (?:the |its )?(?:target|goal|sub-?goal|desired|target pose|target position|goal pose|"
    r"goal position|desired (?:pose|position))(?: (?:pose|position))?$"
)
_RE_TASK_DONE = re.compile(
    r"^(?:the )?(?:whole |entire |overall )?(?:task|job|goal of the task|mission|episode)"
    r" (?:is |has |has been |was )?(?:complete|completed|done|achieved|accomplished|finished|"
    r"successful|succeeded|solved)(?: successfully)?$"
)
_DRIVE = (
    r"(?:pushed|driven|hammered|inserted|pressed|forced|plugged|knocked|tapped|sunk|screwed|"
    r"nailed|jammed|stuck|slid|shoved|poked|punched|struck|hit|pounded|banged|fitted|seated|"
    r"threaded|slotted|moved|put|placed|dropped|thrown|shot|tossed|lowered)"
)
_DRIVES = (
    r"(?:pushes|pushed|pushing|drives|drove|driven|driving|hammers|hammered|hammering|inserts|"
    r"inserted|inserting|presses|pressed|pressing|forces|forced|forcing|knocks|knocked|taps|"
    r"tapped|pounds|pounded|strikes|struck|hits|moves|moved|puts|places|placed|drops|dropped|"
    r"slides|slid|shoves|shoved|fits|fitted|plugs|plugged|sinks|sank)"
)
_INTO = r"(?:into|in to|inside of|inside|within|through|in)"
_MOTION_TAIL = (
    r"(?: (?:by|for|at least|more than|over) (?P<d>[^()]+?))?"
    r"(?: (?:from|since) (?:its|the) (?:initial|original|start(?:ing)?) (?:position|state|pose))?$"
)
_RE_MOVED_INTO = re.compile(
    rf"^(?P<x>.+?) {_BE} {_ADV}(?P<how>(?:(?:fully|completely|all the way|partially|further|"
    rf"deeper|deep|successfully|sufficiently|properly|now|already|enough|been) )*)"
    rf"(?P<verb>{_DRIVE})(?: (?:all the way|fully|completely|deep|deeply|further|firmly|"
    rf"securely|down|in))* {_INTO} (?!by\b|for\b|at least\b|more than\b)(?P<y>.+?)"
    + _MOTION_TAIL
)
"""A passive verb of motion into a place: "X is hammered / pushed / inserted into Y"."""
_RE_DRIVES_INTO = re.compile(
    rf"^(?P<r>.+?) (?:has |is |have |are )?(?:been )?(?P<verb>{_DRIVES}) (?P<x>.+?)(?: (?:all the way|"
    rf"fully|completely|deep|deeply|further|firmly|securely|down|in))* {_INTO} "
    rf"(?!by\b|for\b|at least\b|more than\b)(?P<y>.+?)" + _MOTION_TAIL
)
"""The active form: "the hammer drives X into Y", "the robot has pushed X into Y"."""
_PLACING = {"put", "placed", "dropped", "thrown", "shot", "tossed", "lowered", "puts", "places",
            "drops"}
"""Verbs that carry X to Y without driving it in: the reading is "X inside Y" only."""
_MOVE_WORDS = {"moved", "displaced", "lifted", "raised", "lowered", "slid"}
_UP_WORDS = {"lifted", "raised"}
_DOWN_WORDS = {"lowered", "pressed down", "pushed down", "hammered in", "driven in"}


def _centre(points: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.asarray(points, dtype=np.float64).mean(axis=0)


def _box(points: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The low and high corners of the relations' robust box of a cloud
    (:func:`~geomanip.geometry.features.region_box`, the box "inside" / "rests on" use)."""
    from geomanip.geometry.features import region_box

    b = region_box(np.asarray(points, dtype=np.float64))
    return b.center - b.half, b.center + b.half


def inside(point: NDArray[np.float64], container: NDArray[np.float64]) -> bool:
    """Whether ``point`` lies in the region of the ``container`` cloud (see the module table)."""
    lo, hi = _box(container)
    m = INSIDE_MARGIN_M
    if not (lo[0] - m <= point[0] <= hi[0] + m and lo[1] - m <= point[1] <= hi[1] + m):
        return False
    half = max((hi[2] - lo[2]) / 2.0, min(hi[0] - lo[0], hi[1] - lo[1]) / 2.0) + m
    return abs(point[2] - (lo[2] + hi[2]) / 2.0) <= half


def on_top(upper: NDArray[np.float64], lower: NDArray[np.float64]) -> bool:
    """Whether the ``upper`` cloud rests on the ``lower`` one (see the module table)."""
    c = _centre(upper)
    lo, hi = _box(lower)
    m = INSIDE_MARGIN_M
    if not (lo[0] - m <= c[0] <= hi[0] + m and lo[1] - m <= c[1] <= hi[1] + m):
        return False
    bottom = float(np.percentile(upper[:, 2], 2))
    return hi[2] - ON_BAND_M <= bottom <= hi[2] + ON_BAND_M


def _subsample(points: NDArray[np.float64], n: int = 600) -> NDArray[np.float64]:
    if len(points) <= n:
        return points
    idx = np.linspace(0, len(points) - 1, n).astype(int)
    return points[idx]


def cloud_distance(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    """The smallest distance between two clouds (each subsampled to 600 points), metres."""
    from scipy.spatial import cKDTree

    tree = cKDTree(_subsample(np.asarray(b, dtype=np.float64)))
    d, _ = tree.query(_subsample(np.asarray(a, dtype=np.float64)), k=1)
    return float(np.min(d))


WORLD_DIRECTIONS: Mapping[str, tuple[float, float, float]] = {
    "left": (-1.0, 0.0, 0.0),
    "right": (1.0, 0.0, 0.0),
    "front": (0.0, 1.0, 0.0),
    "back": (0.0, -1.0, 0.0),
    "up": (0.0, 0.0, 1.0),
    "down": (0.0, 0.0, -1.0),
}
"""The world frame of direction words (the paper's: x right, y front — away from the robot,
which stands at the front edge of the table looking along +y — z up); "the robot's left" is
the world's left."""

ROTATION_TOLERANCE_RAD = float(np.radians(5.0))
"""Slack of "X is rotated by θ": it holds once the measured rotation is at least θ − 5°
(perception noise on a part's centre a few cm from its axis)."""

ELONGATED_AXIS_RATIO = 4.0
"""A pivot cloud whose largest principal variance is at least this many times the next is a
pin: its principal direction is the fixed axis (else the axis is vertical)."""

MIN_ROTATION_RADIUS_M = 0.01
"""A centre closer than this to the fixed axis has no measurable angle about it."""

PIVOT_WORDS: tuple[str, ...] = ("hinge", "base", "pivot", "joint", "stand")
"""Part words of the fixed part of an object that turns (its hinge, its base)."""


def _direction(word: str | None) -> tuple[float, float, float] | None:
    """The world unit vector a direction phrase names; None when no direction (or a sense of
    turning, "clockwise", which a centre's displacement does not read)."""
    if not word:
        return None
    for key, aliases in (("left", ("left",)), ("right", ("right",)),
                         ("front", ("front", "forward")), ("back", ("back", "rear", "backward")),
                         ("up", ("up",)), ("down", ("down",))):
        if any(re.search(rf"\b{a}", word) for a in aliases):
            return WORLD_DIRECTIONS[key]
    return None


def _principal(points: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Eigenvalues (descending) and eigenvectors (columns) of a cloud's covariance."""
    pts = np.asarray(points, dtype=np.float64)
    cov = np.cov((pts - pts.mean(axis=0)).T) if len(pts) > 1 else np.zeros((pts.shape[1],) * 2)
    w, v = np.linalg.eigh(np.atleast_2d(cov))
    order = np.argsort(w)[::-1]
    return w[order], v[:, order]


def fixed_axis(pivot: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The fixed axis of a turning object from its pivot part's cloud: ``(point, unit
    direction)``. The point is the cloud's centre; the direction is the cloud's principal
    direction when the cloud is a pin (largest principal variance ≥ :data:`ELONGATED_AXIS_RATIO`
    × the next), else world vertical (doors and faucets turn about a vertical axis)."""
    w, v = _principal(pivot)
    axis = np.array([0.0, 0.0, 1.0])
    if len(w) >= 2 and w[0] > ELONGATED_AXIS_RATIO * max(w[1], 1e-12):
        axis = v[:, 0] / np.linalg.norm(v[:, 0])
    return _centre(pivot), axis


def _horizontal_direction(points: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """The principal horizontal direction of a cloud (unit, in the xy-plane), or None when the
    cloud's footprint is round (principal variances within 10 % of each other)."""
    w, v = _principal(np.asarray(points, dtype=np.float64)[:, :2])
    if w[0] <= 1.1 * max(w[1], 1e-12):
        return None
    return v[:, 0] / np.linalg.norm(v[:, 0])


def rotation_since(first: NDArray[np.float64], now: NDArray[np.float64],
                   pivot: NDArray[np.float64] | None = None) -> float:
    """How far a part turned between two clouds of it, radians in [0, π].

    With the cloud of the object's fixed part (``pivot``: its hinge, its base), the angle of
    the part's centre about the fixed axis (:func:`fixed_axis`): with ``u = c − p`` projected
    onto the plane normal to the axis ``a`` (``u ← u − (u·a) a``) for the first and the current
    centre, ``θ = atan2(‖u₀ × u₁‖, u₀ · u₁)``. Without a pivot (or with a centre within
    :data:`MIN_ROTATION_RADIUS_M` of the axis), the change of the part's principal horizontal
    direction, an unsigned direction: ``θ = arccos |d₀ · d₁|`` ∈ [0, π/2] (0 for a round
    footprint, which shows no direction)."""
    c0, c1 = _centre(first), _centre(now)
    if pivot is not None and len(pivot):
        p, a = fixed_axis(pivot)
        u0, u1 = c0 - p, c1 - p
        u0, u1 = u0 - (u0 @ a) * a, u1 - (u1 @ a) * a
        if min(np.linalg.norm(u0), np.linalg.norm(u1)) >= MIN_ROTATION_RADIUS_M:
            return float(np.arctan2(np.linalg.norm(np.cross(u0, u1)), float(u0 @ u1)))
    d0, d1 = _horizontal_direction(first), _horizontal_direction(now)
    if d0 is None or d1 is None:
        return 0.0
    return float(np.arccos(min(1.0, abs(float(d0 @ d1)))))


def _quantity(text: str | None) -> tuple[float, bool] | None:
    """An amount "3 cm" (metres) or "45 degrees" (radians, ``True``), None when absent."""
    if not text:
        return None
    from geomanip.constraints.units import BandKind, find_quantity, words_to_digits

    try:
        found = find_quantity(f"by {words_to_digits(text.strip())}")
    except GeomanipError as exc:
        raise FlowError(f"cannot read the amount {text!r}: {exc}") from exc
    if found is None:
        raise FlowError(f"cannot read the amount {text!r}; write a length such as '3 cm' or an "
                        "angle such as '45 degrees'")
    from geomanip.constraints.units import Dimension

    band = found.band
    value = float(band.nominal if band.kind is BandKind.LESS_THAN else band.low)
    return value, band.dimension is Dimension.ANGLE


def _amount(text: str | None) -> float | None:
    """A length in metres from "3 cm", "0.05 m", "5 centimeters" (None when absent)."""
    if not text:
        return None
    from geomanip.constraints.units import BandKind, Dimension, find_quantity

    try:
        found = find_quantity(f"by {text.strip()}", Dimension.LENGTH)
    except GeomanipError as exc:
        raise FlowError(f"cannot read the amount {text!r}: {exc}") from exc
    if found is None:
        raise FlowError(f"cannot read the amount {text!r}; write a length such as '3 cm'")
    band = found.band
    return float(band.nominal if band.kind is BandKind.LESS_THAN else band.low)


def _remap(rel: Any, resolve: Callable[[str], PartRef | None]) -> tuple[Any, tuple[PartRef, ...]]:
    """``rel`` with every reference resolved by ``resolve`` (words → a program part, or a
    scene object's part; None when nothing is meant), geometry word kept."""
    used: list[PartRef] = []

    def fix(value: Any) -> Any:
        if isinstance(value, GeometricRef):
            if value.obj == ROBOT_OBJECT:
                used.append(value.part_ref)
                return value
            words = value.obj if value.part in ("body", "area") else f"{value.part} of {value.obj}"
            part = resolve(words) or resolve(value.obj)
            if part is None:
                raise UnknownConditionPartError(
                    f"'{value.text if hasattr(value, 'text') else words}' names no "
                    "part of the program nor an object of the scene")
            used.append(part)
            if part.is_robot:
                return GeometricRef("center", "gripper", ROBOT_OBJECT)
            return GeometricRef(value.geometry, part.part, part.obj)
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            changes = {f.name: fix(getattr(value, f.name)) for f in dataclasses.fields(value)}
            return dataclasses.replace(value, **changes)
        return value

    return fix(rel), tuple(used)


class _NotANoun(Exception):
    """Internal: a form's name slot holds a verb phrase ("the ball is not"), so the form
    misread the text (the negation is read next)."""


_RE_VERBISH = re.compile(r"\b(?:is|are|was|were|been|being|has|have|had|not|isn't|aren't|"
                         r"does|did|doesn't|didn't)\b")
"""Words that never occur in a part's name: a name holding one was cut wrongly."""


class DefaultPredicates:
    """The default predicate set for the parts of one program (see the module docstring).

    Args:
        parts: the program's parts (``TaskProgram.parts``), which condition words resolve to.
        program: the program (for "the stage succeeded"), optional.
        scene: the scene's vocabulary (:class:`~geomanip.perception.selection.LabelSelector`),
            optional. With it, words are first matched to a scene object
            (:meth:`~geomanip.perception.selection.LabelSelector.match_object`): a program part
            of that object when the words name one, else a new *condition part* of it
            (spelled with the program's name of the object when the program names it), which
            the episode perceives for the condition (:attr:`condition_parts`). Without it
            (or for words no scene object answers to) words resolve to the program's parts
            only (:func:`resolve_part`).
    """

    FORMS: tuple[str, ...] = (
        "X is grasped / held / picked up / in the gripper; the gripper is holding X; "
        "the grasp succeeded",
        "X is released / dropped; the gripper released X",
        "the gripper is open / closed / empty",
        "X is inside / in / into / within / through Y (e.g. 'the ball is in the hoop')",
        "X is pushed / driven / hammered / inserted / pressed into Y (X inside Y, or moved "
        "toward it since the start)",
        "X is on / on top of / onto Y",
        "X is touching / in contact with / touches Y",
        "X is opened / closed / pressed / pushed / turned / activated / moved / lifted / "
        "lowered [fully] [to the left / right / front / back, up / down] [by D]",
        "X is opened / turned / rotated by an angle ('the door is opened by 45 degrees')",
        "the stage succeeded / the constraints are satisfied / the sub-goal is reached",
        "the task is complete (false while the episode runs: it ends at first success)",
        "any geometric relation between named parts ('X is above Y by 5 cm', 'the distance "
        "between X and Y is less than 10 cm')",
        "not / no longer before any of these",
    )
    """The forms, for error messages."""

    def __init__(self, parts: Sequence[PartRef] = (), program: TaskProgram | None = None,
                 scene: LabelSelector | None = None) -> None:
        if program is not None and not parts:
            parts = program.parts
        self.parts = tuple(p for p in parts if not p.is_robot)
        self.program = program
        self.scene = scene
        self._objects: dict[str, Any] = {}
        self._condition_parts: dict[PartRef, str] = {}

    @classmethod
    def for_program(cls, program: TaskProgram, scene: LabelSelector | None = None) -> DefaultPredicates:
        """The predicates of ``program``'s parts (and, with ``scene``, the scene's objects)."""
        return cls(program.parts, program, scene)

    @property
    def condition_parts(self) -> tuple[PartRef, ...]:
        """Parts of scene objects that conditions read so far and the program names nowhere
        (in the order first read)."""
        return tuple(self._condition_parts)

    @property
    def condition_mappings(self) -> dict[str, str]:
        """Each condition part's key → the selector's mapping of it, for run records."""
        return {p.key: how for p, how in self._condition_parts.items()}

    # -------------------------------------------------------------- reading the words
    def _scene_object(self, name: str) -> Any:
        """The scene object ``name`` means (None: no scene, or no object answers to it)."""
        if self.scene is None:
            return None
        if name not in self._objects:
            try:
                self._objects[name] = self.scene.match_object(name)
            except PerceptionError:
                self._objects[name] = None
        return self._objects[name]

    def _scene_part(self, words: str) -> PartRef | None:
        """``words`` as a part of a scene object: a program part of that object when the words
        name one, else a condition part (see the class docstring); None when no object of the
        scene answers to the words."""
        from geomanip.program.refs import parse_ref

        try:
            ref = parse_ref(" ".join(words.split()).strip(" ,.;:'\""))
        except GeomanipError:
            return None
        if ref is None or ref.obj == ROBOT_OBJECT:
            return None
        match = self._scene_object(ref.obj)
        if match is None:
            return None
        exact = [p for p in self.parts if p.part == ref.part and p.obj == ref.obj]
        if exact:
            return exact[0]
        owner = ref.obj
        if match.part_word is None:  # a name of the whole object (not "the backboard")
            same = [p for p in self.parts
                    if (m := self._scene_object(p.obj)) is not None and m.obj is match.obj]
            if same:
                found = resolve_part(words, same)
                if found is not None:
                    return found
                owner = same[0].obj
        part = PartRef(ref.part, owner)
        if part in self.parts:
            return part
        assert self.scene is not None
        try:
            resolution = self.scene.resolve_part(part)
        except PerceptionError:
            return None
        same_cloud = self._program_part_like(resolution)
        if same_cloud is not None:
            return same_cloud  # "the faucet handle": the program's "handle of the faucet"
        if part not in self._condition_parts:
            self._condition_parts[part] = resolution.text
            log.info("condition words %r name the scene's %s (not a part of the program): %s",
                     words, part.key, resolution.text)
        return part

    def _program_part_like(self, resolution: Any) -> PartRef | None:
        """The program part the selector maps to the same labels and mask operation as
        ``resolution`` (the same cloud under another name), or None."""
        assert self.scene is not None
        for p in self.parts:
            try:
                r = self.scene.resolve_part(p)
            except PerceptionError:
                continue
            if r.labels == resolution.labels and r.op == resolution.op and not r.fallback:
                return p
        return None

    def _resolve(self, words: str) -> PartRef | None:
        """The part ``words`` name: the robot; with a scene, a part of the scene object they
        name; else a program part by :func:`resolve_part`."""
        if resolve_part(words, ()) == ROBOT:
            return ROBOT
        found = self._scene_part(words) if self.scene is not None else None
        return found if found is not None else resolve_part(words, self.parts)

    def _part(self, words: str, condition: str) -> PartRef:
        if _RE_VERBISH.search(words):
            raise _NotANoun(words)
        part = self._resolve(words)
        if part is None:
            known = ", ".join(p.key for p in self.parts) or "(none)"
            objects = f", nor an object of the scene ({self.scene.valid_names()})" if self.scene else ""
            raise UnknownConditionPartError(
                f"the condition '{condition}' names '{words}', which is none of the program's "
                f"parts ({known}){objects}, nor the gripper"
            )
        return part

    def reading(self, condition_text: str) -> Reading | None:
        """How ``condition_text`` is decided, or None when no form reads it.

        Raises:
            FlowError: a form reads it but a named part is not one of the program's.
        """
        from geomanip.execution.conditions import normalise_condition

        text = normalise_condition(condition_text)
        text = re.sub(r"^(?:if|whether|check (?:if|whether|that)|that) ", "", text)
        if text == STAGE_SUCCEEDED:
            return Reading("stage succeeded", (), False, self._stage_ok, text)
        base, negated = _negation(text)
        for candidate, neg in ((text, False), (base, negated)) if negated else ((text, False),):
            try:
                found = self._read(candidate, condition_text)
            except _NotANoun:  # a form swallowed a verb into a name: not this reading
                found = None
            if found is not None:
                return dataclasses.replace(found, negated=neg)
        return None

    def _read(self, text: str, original: str) -> Reading | None:
        if _RE_TASK_DONE.match(text):
            return Reading("task complete", (), False, lambda s: False, text)
        if _RE_STAGE_OK.match(text) or _RE_REACHED.match(text):
            return Reading("stage succeeded", (), False, self._stage_ok, text)
        m = _RE_GRASP_OK.match(text)
        if m:
            target = self._part(m.group("x"), original) if m.group("x") else None
            return Reading("grasped", (target,) if target else (), False,
                           self._grasped(target), text)
        m = _RE_HOLDING.match(text)
        if m and resolve_part(m.group("r"), ()) == ROBOT:
            x = self._part(m.group("x"), original)
            return Reading("grasped", (x,), False, self._grasped(x), text)
        m = _RE_GRASPED.match(text)
        if m:
            x = self._part(m.group("x"), original)
            return Reading("grasped", (x,), False, self._grasped(x), text)
        m = _RE_RELEASES.match(text)
        if m and resolve_part(m.group("r"), ()) == ROBOT:
            x = self._part(m.group("x"), original)
            return Reading("released", (x,), False, self._released(x), text)
        m = _RE_GRIPPER.match(text)
        if m and resolve_part(m.group("r"), ()) == ROBOT:
            if m.group("open") == "empty":
                return Reading("gripper empty", (ROBOT,), False,
                               lambda s: self._held_object(s) is None, text)
            if m.group("open"):
                return Reading("gripper open", (ROBOT,), False,
                               lambda s: not s.robot.gripper_closed, text)
            return Reading("gripper closed", (ROBOT,), False, lambda s: s.robot.gripper_closed,
                           text)
        m = _RE_RELEASED.match(text)
        if m:
            x = self._part(m.group("x"), original)
            return Reading("released", (x,), False, self._released(x), text)
        m = _RE_MOVED_INTO.match(text) or _RE_DRIVES_INTO.match(text)
        if m and resolve_part(m.group("x"), ()) != ROBOT:
            x, y = self._part(m.group("x"), original), self._part(m.group("y"), original)
            return self._moved_into(x, y, m.groupdict().get("how") or "", m.group("d"), text,
                                    toward=m.group("verb") not in _PLACING)
        m = _RE_STATE.match(text)
        if m and not (m.group("state") in ("open", "opened", "closed", "shut")
                      and resolve_part(m.group("x"), ()) == ROBOT):
            x = self._part(m.group("x"), original)
            return self._state(x, m.group("state"), m.group("how") or "", m.group("d"), text,
                               m.group("dir") or m.group("dir2"))
        m = _RE_INSIDE.match(text)
        if m and not re.search(r"\b(?:contact|touch)", text):
            x, y = self._part(m.group("x"), original), self._part(m.group("y"), original)
            return Reading("inside", (x, y), False, lambda s: self._inside(s, x, y), text)
        m = _RE_TOUCH.match(text)
        if m:
            x, y = self._part(m.group("x"), original), self._part(m.group("y"), original)
            return Reading("touching", (x, y), False, lambda s: self._touching(s, x, y), text)
        m = _RE_ON.match(text)
        if m:
            x, y = self._part(m.group("x"), original), self._part(m.group("y"), original)
            return Reading("on", (x, y), False, lambda s: self._on(s, x, y), text)
        return self._relation(text)

    # -------------------------------------------------------------- the predicates
    def _held_object(self, s: Scene) -> PartRef | None:
        return s.robot.holding if s.robot.closed_on_something else None

    def _grasped(self, x: PartRef | None) -> Callable[[Scene], bool]:
        def test(s: Scene) -> bool:
            held = self._held_object(s)
            if held is None:
                return False
            return x is None or x.is_robot or _same_object(held, x)

        return test

    def _released(self, x: PartRef) -> Callable[[Scene], bool]:
        def test(s: Scene) -> bool:
            held = self._held_object(s)
            return held is None or not _same_object(held, x)

        return test

    def _point(self, s: Scene, p: PartRef) -> NDArray[np.float64]:
        if p.is_robot:
            return np.asarray(s.robot.ee_pose.translation, dtype=np.float64)
        return _centre(s.cloud(p))

    def _inside(self, s: Scene, x: PartRef, y: PartRef) -> bool:
        """X's centre in Y's widened box, or the typed "X is inside Y" (an opening's disk, a
        box) within its tolerance: whenever that sub-goal is satisfied, this flow holds."""
        if y.is_robot:
            return self._grasped(x)(s)
        if inside(self._point(s, x), s.cloud(y)):
            return True
        from geomanip.constraints.relation_types import Inside

        return self._typed_holds(s, Inside(_centre_ref(x), _region_ref(y)))

    def _on(self, s: Scene, x: PartRef, y: PartRef) -> bool:
        """X rests on Y (:func:`on_top`), or the typed "X rests on Y" within its tolerance."""
        if x.is_robot or y.is_robot:
            return self._touching(s, x, y)
        if on_top(s.cloud(x), s.cloud(y)):
            return True
        from geomanip.constraints.relation_types import Contact

        return self._typed_holds(s, Contact(_centre_ref(x), _region_ref(y), on_top=True))

    def _touching(self, s: Scene, x: PartRef, y: PartRef) -> bool:
        """The clouds within :data:`TOUCH_M` (the gripper: within :data:`TOUCH_HAND_M` of its
        centre), or the typed "X is in contact with Y" within its tolerance."""
        if x.is_robot and y.is_robot:
            return True
        if x.is_robot or y.is_robot:
            other = y if x.is_robot else x
            hand = np.asarray(s.robot.ee_pose.translation, dtype=np.float64)
            d = float(np.min(np.linalg.norm(s.cloud(other) - hand, axis=1)))
            if d <= TOUCH_HAND_M:
                return True
        elif cloud_distance(s.cloud(x), s.cloud(y)) <= TOUCH_M:
            return True
        if y.is_robot:
            x, y = y, x
        from geomanip.constraints.relation_types import Contact

        return self._typed_holds(s, Contact(_centre_ref(x), _region_ref(y)))

    def _typed_holds(self, s: Scene, rel: Any, text: str = "") -> bool:
        """Whether the typed relation ``rel`` (references already the program's parts) has
        cost within its tolerance at the current gripper pose and clouds."""
        from geomanip.constraints.compile import compile_relation
        from geomanip.geometry.clouds import PartClouds

        clouds = PartClouds(current=dict(s.clouds), initial=dict(s.stage_start))
        term = compile_relation(rel, clouds, s.robot.ee_pose, s.robot.holding, home=s.home)
        x0 = np.concatenate([np.asarray(s.robot.ee_pose.translation), np.zeros(3)])
        cost = float(term.value(x0))
        if not np.isfinite(cost):
            raise FlowError(f"the cost of '{text or rel.describe()}' is not finite ({cost})")
        return cost <= term.tolerance

    def _state(self, x: PartRef, state: str, how: str, amount: str | None, text: str,
               direction: str | None = None) -> Reading:
        """"X is opened / pressed / moved / rotated [to the left] [by d | by θ]".

        A length (or none): X's centre moved at least ``d`` (default :data:`STATE_CHANGE_M`,
        "fully" :data:`FULL_STATE_CHANGE_M`), along the world direction said ("to the left",
        "up"; see :data:`WORLD_DIRECTIONS`) or the verb's ("lifted" up, "lowered" down), else
        in any direction. An angle ("opened by 45 degrees", "turned by 90 degrees"): X turned at
        least ``θ − ROTATION_TOLERANCE_RAD`` (:func:`rotation_since`, about the fixed axis of
        the object's hinge or base when the program or the scene has one, see
        :meth:`_pivot`), and, with a direction said, its centre moved that way."""
        quantity = _quantity(amount)
        full = bool(re.search(r"\b(?:fully|completely|all the way|sufficiently|enough)\b",
                              f"{how} {text}"))
        since = "stage" if state in _MOVE_WORDS else "first"
        toward = _direction(direction)
        if toward is None:
            toward = (WORLD_DIRECTIONS["up"] if state in _UP_WORDS
                      else WORLD_DIRECTIONS["down"] if state in _DOWN_WORDS else None)
        if quantity is not None and quantity[1]:
            return self._rotated(x, quantity[0], since, toward, text)
        need = quantity[0] if quantity is not None else (
            FULL_STATE_CHANGE_M if full else STATE_CHANGE_M)

        def test(s: Scene) -> bool:
            if x.is_robot:
                raise FlowError(f"'{text}' asks how far the gripper moved; name a part instead")
            delta = _centre(s.cloud(x)) - _centre(s.cloud(x, since))
            moved = float(delta @ np.asarray(toward)) if toward else float(np.linalg.norm(delta))
            log.info("'%s': %s moved %.1f cm since the %s observation", text, x.key,
                     100 * moved, since)
            return moved >= need - MOVE_SLACK_M

        way = "" if toward is None else f" toward {tuple(int(v) for v in toward)}"
        return Reading(f"{state}", (x,), False, test,
                       f"{text} (moved ≥ {need * 100:.1f} cm{way} since the {since} observation)")

    def _pivot(self, x: PartRef) -> PartRef | None:
        """The fixed part of ``x``'s object that ``x`` turns about: a program part of the same
        object whose part word is one of :data:`PIVOT_WORDS` (its hinge, its base), else — with
        the scene — the scene's part of that object a pivot word names (not a fallback to the
        whole object, and not ``x``'s own labels), recorded as a condition part; None."""
        if x.is_robot:
            return None
        for p in self.parts:
            if p != x and p.obj == x.obj and any(w in _words(p.part) for w in PIVOT_WORDS):
                return p
        if self.scene is None:
            return None
        try:
            own = set(self.scene.resolve_part(x).labels)
        except PerceptionError:
            own = set()
        for word in PIVOT_WORDS:
            candidate = PartRef(word, x.obj)
            try:
                res = self.scene.resolve_part(candidate)
            except PerceptionError:
                return None
            if res.fallback or set(res.labels) <= own:
                continue
            if candidate not in self._condition_parts:
                self._condition_parts[candidate] = res.text
            return candidate
        return None

    def _rotated(self, x: PartRef, angle: float, since: str,
                 toward: tuple[float, float, float] | None, text: str) -> Reading:
        """"X is rotated / opened / turned by θ": :func:`rotation_since` (X's first or
        stage-start cloud → now, about the pivot's fixed axis when there is one) is at least
        ``θ − ROTATION_TOLERANCE_RAD``; with a direction, X's centre also moved that way."""
        pivot = self._pivot(x)

        def test(s: Scene) -> bool:
            if x.is_robot:
                raise FlowError(f"'{text}' asks how far the gripper turned; name a part instead")
            before, now = s.cloud(x, since), s.cloud(x)
            axis_cloud = s.cloud(pivot, "first") if pivot is not None else None
            turned = rotation_since(before, now, axis_cloud)
            log.info("'%s': %s turned %.1f° since the %s observation", text, x.key,
                     np.degrees(turned), since)
            if turned < angle - ROTATION_TOLERANCE_RAD:
                return False
            if toward is None:
                return True
            return float((_centre(now) - _centre(before)) @ np.asarray(toward)) > 0.0

        about = f"about the axis of {pivot.key}" if pivot is not None else (
            "its principal horizontal direction")
        parts = (x,) if pivot is None else (x, pivot)
        return Reading("rotated", parts, False, test,
                       f"{text} (turned ≥ {np.degrees(angle):.0f}° − "
                       f"{np.degrees(ROTATION_TOLERANCE_RAD):.0f}°, {about}, since the {since} "
                       "observation)")

    def _moved_into(self, x: PartRef, y: PartRef, how: str, amount: str | None, text: str,
                    *, toward: bool) -> Reading:
        """"X is pushed / driven / inserted into Y": X is inside Y (:meth:`_inside`), or —
        a verb that drives X in (``toward``) — X's centre has moved toward Y at least the
        amount said (else :data:`STATE_CHANGE_M`; "fully": :data:`FULL_STATE_CHANGE_M`) since
        the episode's first observation, measured along the line from X's first centre to Y's
        first centre: ``(c_X − c_X⁰) · (c_Y⁰ − c_X⁰) / ‖c_Y⁰ − c_X⁰‖ ≥ d − MOVE_SLACK_M``.
        (A nail hammered into a block goes in and stops at the surface; a peg inserted into a
        hole, a ball put into a basket, ends inside.)"""
        d = _amount(amount)
        full = bool(re.search(r"\b(?:fully|completely|all the way|sufficiently|enough|deep)\b",
                              f"{how} {text}"))
        need = d if d is not None else (FULL_STATE_CHANGE_M if full else STATE_CHANGE_M)

        def test(s: Scene) -> bool:
            if self._inside(s, x, y):
                return True
            if not toward or x.is_robot or y.is_robot:
                return False
            c0 = _centre(s.cloud(x, "first"))
            line = _centre(s.cloud(y, "first")) - c0
            n = float(np.linalg.norm(line))
            if n < 1e-9:
                return False
            moved = float((_centre(s.cloud(x)) - c0) @ (line / n))
            return moved >= need - MOVE_SLACK_M

        detail = (f"{text} (inside, or moved ≥ {need * 100:.1f} cm toward it since the first "
                  "observation)" if toward else f"{text} (inside)")
        return Reading("moved into" if toward else "inside", (x, y), False, test, detail)

    def _stage_ok(self, s: Scene) -> bool:
        stage = s.stage
        if stage is None:
            raise FlowError("'the stage succeeded' needs the stage that asks")
        if stage.kind is StageKind.GRASP:
            if stage.grasp_target is None:
                return s.robot.gripper_closed
            return self._grasped(stage.grasp_target)(s)
        if stage.kind is StageKind.RELEASE:
            return not s.robot.gripper_closed
        from geomanip.constraints.compile import compile_stage
        from geomanip.geometry.clouds import PartClouds

        clouds = PartClouds(current=dict(s.clouds), initial=dict(s.stage_start))
        compiled = compile_stage(stage, clouds, s.robot.ee_pose, s.robot.holding, home=s.home)
        x0 = compiled.x0
        return all(float(t.value(x0.copy())) <= t.tolerance for t in compiled.subgoal)

    def _relation(self, text: str) -> Reading | None:
        from geomanip.constraints.relations import parse_description

        try:
            rel = parse_description(text, ())
        except GeomanipError:
            return None
        rel, used = _remap(rel, self._resolve)

        def test(s: Scene) -> bool:
            return self._typed_holds(s, rel, text)

        return Reading("relation", used, False, test, f"{text} ({type(rel).__name__})")

    # -------------------------------------------------------------- the registry's interface
    def lookup(self, condition_text: str) -> Predicate | None:
        """The predicate deciding ``condition_text``, or None (raises FlowError for a form whose
        part names are not the program's)."""
        return self.reading(condition_text)

    @property
    def forms(self) -> tuple[str, ...]:
        return self.FORMS


def default_predicates(program: TaskProgram, scene: LabelSelector | None = None) -> DefaultPredicates:
    """The default predicates for ``program``'s parts (and ``scene``'s objects)."""
    return DefaultPredicates.for_program(program, scene)
