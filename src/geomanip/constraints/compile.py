"""Stage → cost terms: each constraint's relation becomes one cost of the gripper pose.

``compile_stage(stage, clouds, start_pose, grasped)`` parses every constraint of the stage
(:func:`~geomanip.constraints.relations.parse_relation`), computes the features it needs
once, and returns a :class:`CompiledStage` whose terms follow the
:class:`~geomanip.constraints.term.CostTerm` protocol over ``x = [t, w]``,
``R = exp([w]×) R0``, ``(R0, t0) = start_pose``.

**What moves.** The robot's own parts (object "robot") and the parts of the grasped object
(``grasped.obj``) move rigidly with the gripper — except an articulated object's hinge, base,
frame, … (:class:`Attachment`; ``moving=`` overrides); everything else stands still. A moving part's
feature is computed once from its current cloud (t = −1, observed at ``start_pose``) and
stored in the gripper frame (``p_g = R0ᵀ(p − t0)``, ``d_g = R0ᵀ d``). Robot features come from
the pose: the gripper centre is ``t``; "approach" (also "the heading direction / axis of the
gripper") is ``R[:, 2]``; "binormal" is ``R[:, 1]``; "the normal of the gripper" is ``R[:, 0]``.

**Pushed parts** (``compile_stage(..., contact_pushes=True)``, as the executor compiles move
stages): a sub-goal none of whose references moves with the gripper — "the handle of the door
rotates around the hinge of the door by 60 degrees" with nothing held, "the center of the red
handle is below its initial position by 10 cm" — would have a constant cost. Its subject (the
first reference) is then a **contact attachment** (:class:`ContactPush`): for the stage it and
the parts of its object that move with it (the rule above: the hinge, base, frame, … stay)
move with the gripper, which the executor first puts against the part on the side opposite to
where it must go. A pushed part's rotation or orbit turns the gripper's contact point with it:
the gripper centre goes where the rotation takes its stage-start position, along the arc
"the distance between the gripper centre and the axis's point remains unchanged" (an implied
path term; a written "the distance between the part and the axis remains unchanged" is the
same arc and is replaced by it). Direction-only sub-goals (angles) get no contact: a
translation-only gripper cannot turn a part by pushing it.

**A lone one-axis side is "directly".** "A is behind / in front of / to the left of / to the
right of B by d" without "directly" constrains one axis only (:class:`Positional`). In a move
stage whose moving subject — the rigid body of the gripper and what moves with it (held,
pushed) — has exactly one position-determining sub-goal (any sub-goal between a moving and a
standing part except angles and clearances), and that sub-goal is such a horizontal side
relation to a point of another part (not "its initial position", not a plane), it is read as
"directly": the other two axes are aligned with B (a model lining the gripper up with a
button writes "behind the button by 10 cm" and means on its axis). Vertical ones ("above /
below B by d" alone) stay height-only: they are lifts. Stages with several positional
sub-goals keep each as written. The compiled stage lists the descriptions so read
(``CompiledStage.read_directly``; the term's ``info["read_directly"]``);
``compile_stage(..., lone_side_directly=False)`` turns the rule off.

**The sense of a turn.** A rotation's or orbit's angle is counter-clockwise about its axis
direction, "clockwise" negating (:class:`Rotate`); a perceived axis's sign is only the sign
rule (a vertical one points up, so "clockwise" is as seen from above). A world direction of
a turn — the parser's ``toward`` ("to the left", "toward the robot", "upwards"), or a
"to the left / right", "leftwards / rightwards" this module cuts from the text when the
parser leaves it in a reference — chooses the sense instead: the one whose start tangent
``sign(θ) u × (p − c)`` at the subject's stage-start point ``p`` (``c``, ``u`` the axis) points
that way (left −x, right +x, toward the robot −y, …; left alone when the tangent is more
than 70° off it: the word says nothing then, logged).
"Open" / "close" say no geometric sense: a pushed turn without a sense word is probed by the
executor and turned the other way when blocked (``reverse_open_turns``).

**Which geometry a role uses.** A reference's geometry word gives a feature
(:func:`~geomanip.geometry.features.compute_feature`). Where a relation needs a direction and
the word names a point ("the surface of the table" → "area"), the part's plane (its normal) is
used; where it needs a line (rotation axis, colinear) and the word names a point ("its
hinge"), the part's axis through its centre is used.

**Stage-start quantities** (the rotation axis, "its initial position", "remains unchanged",
move towards / away, rotate / orbit targets) come from the t = −2 clouds (``PartClouds``
falls back to t = −1 for parts it has no t = −2 cloud for); the robot's initial features
come from ``start_pose``.

**Points, lines and planes.** "reaches / touches / intersects" a plane means lying on it: a
plane is a PLANE geometry word ("plane", "surface", "face") or the default geometry "area" of
a surface-like part ("the surface of the table", "the front face of the drawer").

**Signs of directions.** A perceived PCA direction's sign is only the sign rule; where a
relation reads the sign — the offset along a line ("A is colinear with the normal of the
surface of the box by 10 cm") or the free side of a plane (clearance, resting on) — a normal
or plane word's normal points **out of its object**
(:func:`~geomanip.geometry.features.orient_outward`): away from the centroid of all of the
object's perceived clouds when that lies at least 5 mm off the surface's plane, else towards
the gripper's stage-start position (free space), else the sign rule. A side surface's normal
points to its side ("top surface": up), a world direction is the world's ("the vertical axis
of the table": +z, no cloud needed for its direction). Rotation axes keep the sign rule (the
paper's convention for the sense of "rotate by θ").

**Regions** (contact, resting on, inside, clearance): a part's robust axis-aligned box, or
the disk of a part named opening / ring / rim / hoop / hole (see
:mod:`~geomanip.constraints.region`); the robot's parts are points.

**Points of directions.** Where a relation needs a point of a direction or plane reference
(a distance to "the axis of the hinge"), it uses the feature's anchor, the part's centre.

**Costs and tolerances.** Every cost is ≥ 0, 0 exactly when the relation holds, and grows
about linearly with the violation: 1 per metre for lengths, ≈ 1 per radian for angles. Each
term carries ``tolerance``: 1 cm for length terms, sin 1° for angle terms, 2 cm-equivalent for
rotate / orbit (position plus orientation error). A rotate / orbit whose subject does not move
with the gripper (and is not pushed) compiles to a constant cost (logged as a warning).

**Grasp stages** get one extra sub-goal term first: the gripper centre reaches the centre of
the grasp target's cloud (``grasp_reach=False`` leaves it out). Release stages have no terms.

**Return and press.** "A returns to its initial position" is A's stage-start point, for the
robot the ``home`` pose when ``compile_stage`` is given one (the episode's first pose);
"A presses B by d" moves A from its stage-start point a₀ along ``u = (b₀ − a₀)/‖b₀ − a₀‖``
by ``‖b₀ − a₀‖ + d`` (along the gripper's approach axis when a₀ = b₀).

Cost formulas: :mod:`~geomanip.constraints.angle`, :mod:`~geomanip.constraints.position`,
:mod:`~geomanip.constraints.motion`, :mod:`~geomanip.constraints.region`; smoothing:
:mod:`~geomanip.constraints.smooth`.
"""

from __future__ import annotations

import dataclasses
import logging
import re
from collections.abc import Collection, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from geomanip.constraints.angle import ANGLE_TOLERANCE, WORLD_UP, angle_fn
from geomanip.constraints.kinematics import GeometricTerm, Kinematics, ResidualFn, Source, Vec
from geomanip.constraints.motion import (
    DEFAULT_AWAY_M,
    MOTION_TOLERANCE,
    kabsch_rotation,
    keypoint_fn,
    keypoints,
    move_direction,
    move_fn,
    rotate_about_line,
)
from geomanip.constraints.position import (
    DISTANCE_TOLERANCE_M,
    aligned_fn,
    coincide_points,
    colinear_fn,
    distance_fn,
    point_on_plane,
    side_fn,
)
from geomanip.constraints.region import (
    REST_HEIGHT_M,
    clearance_box_fn,
    contact_fn,
    inside_box_fn,
    inside_disk_fn,
    plane_offset_fn,
    rest_on_fn,
)
from geomanip.constraints.relation_types import (
    AlignAxis,
    Aligned,
    AngleKind,
    Angular,
    Clearance,
    Coincide,
    Colinear,
    Contact,
    Distance,
    Inside,
    Intersect,
    Move,
    Orbit,
    Positional,
    Press,
    Relation,
    Remains,
    Return,
    Rotate,
    relation_refs,
    unwrap,
)
from geomanip.constraints.relations import GRIPPER_CENTER, is_plane_ref, parse_relation
from geomanip.constraints.units import Band
from geomanip.errors import GeometryError, PerceptionError, RelationError, SolverError
from geomanip.geometry.clouds import CURRENT, INITIAL, PartClouds
from geomanip.geometry.features import (
    Feature,
    FeatureKind,
    Side,
    compute_feature,
    geometry_kind,
    geometry_side,
    is_normal_word,
    opening_disk,
    orient_outward,
    region_box,
    world_direction,
)
from geomanip.geometry.pose import APPROACH_AXIS, BINORMAL_AXIS, Pose
from geomanip.program.ir import (
    ROBOT_OBJECT,
    Constraint,
    ConstraintKind,
    GeometricRef,
    PartRef,
    Stage,
    StageKind,
)

log = logging.getLogger(__name__)

NORMAL_AXIS = 0
"""Column of the gripper rotation that "the normal of the gripper" names."""


@dataclass(frozen=True)
class CompiledStage:
    """A stage's constraints as cost terms of the gripper pose.

    Attributes:
        stage: the stage compiled.
        subgoal: sub-goal terms (a grasp stage's reach term first), aligned with
            ``subgoal_relations``.
        path: path terms, aligned with ``path_relations``.
        start_pose: the gripper pose at the stage start (``R0``, ``t0``).
        moving_parts: the parts that move with the gripper (robot parts referenced and every
            part of the grasped object with a cloud), sorted.
        subgoal_relations: the typed relation of each sub-goal term.
        path_relations: the typed relation of each path term.
        grasped: the part held during the stage, if any.
        contact: the contact attachment of the stage (a part the gripper must push or pull),
            if any (:func:`contact_push`).
        read_directly: the descriptions of sub-goals read as "directly" (a lone one-axis
            horizontal side relation, :func:`lone_sides_directly`).
        hinged_angles: what became of each angle-only sub-goal on a part the gripper does not
            hold ("<description>: a turn about … by θ", or why it was left as is;
            :func:`hinged_angle_turns`).
    """

    stage: Stage
    subgoal: tuple[GeometricTerm, ...]
    path: tuple[GeometricTerm, ...]
    start_pose: Pose
    moving_parts: tuple[PartRef, ...]
    subgoal_relations: tuple[Relation, ...]
    path_relations: tuple[Relation, ...]
    grasped: PartRef | None = None
    contact: ContactPush | None = None
    read_directly: tuple[str, ...] = ()
    hinged_angles: tuple[str, ...] = ()

    @property
    def relations(self) -> tuple[Relation, ...]:
        """Sub-goal then path relations (aligned with ``terms``)."""
        return self.subgoal_relations + self.path_relations

    @property
    def terms(self) -> tuple[GeometricTerm, ...]:
        """Sub-goal then path terms."""
        return self.subgoal + self.path

    @property
    def R0(self) -> NDArray[np.float64]:
        return self.start_pose.rotation

    @property
    def x0(self) -> NDArray[np.float64]:
        """The decision vector of the start pose: ``[t0, 0, 0, 0]``."""
        return np.concatenate([self.start_pose.translation, np.zeros(3)])

    def _select(self, which: str) -> tuple[GeometricTerm, ...]:
        groups = {"subgoal": self.subgoal, "path": self.path, "all": self.terms}
        if which not in groups:
            raise SolverError(f"which must be one of {', '.join(groups)}, got {which!r}")
        return groups[which]

    def costs(self, x: NDArray[np.float64], which: str = "all") -> dict[str, float]:
        """Each term's cost at ``x`` by name (``which``: "subgoal", "path" or "all").

        Repeated names (two constraints with one description) keep the last value; use
        :meth:`cost_matrix` for positional access.
        """
        return {t.name: t.value(x) for t in self._select(which)}

    def cost_matrix(self, X: NDArray[np.float64], which: str = "all") -> NDArray[np.float64]:
        """Batched evaluation: ``C[k, j]`` is term ``j``'s cost at pose ``X[k]`` (X: (K, 6)).

        The terms of a stage share one pose cache, so each pose costs one exponential plus a
        few microseconds per term.
        """
        terms = self._select(which)
        Xa = np.asarray(X, dtype=np.float64).reshape(-1, 6)
        out = np.empty((Xa.shape[0], len(terms)))
        for k, x in enumerate(Xa):
            for j, t in enumerate(terms):
                out[k, j] = t.value(x)
        return out


# --------------------------------------------------------------------------- resolution

def _robot_axis(ref: GeometricRef) -> int:
    words = f"{ref.geometry} {ref.part}"
    if "binormal" in words:
        return BINORMAL_AXIS
    if ref.geometry in ("normal", "normal direction", "normal vector"):
        return NORMAL_AXIS
    return APPROACH_AXIS


def _is_robot(ref: GeometricRef) -> bool:
    return ref.obj == ROBOT_OBJECT


_ANCHOR_PART = re.compile(r"\b(?:hinge|base|frame|joint|pivot|axle|rail|mount|stand)s?\b")


@dataclass(frozen=True)
class Attachment:
    """Which parts move rigidly with the gripper.

    The robot's own parts always move. With ``explicit`` given, exactly those parts (plus the
    robot's) move. Otherwise every part of the grasped object moves, except the parts an
    articulated object turns or slides about (a part whose name has "hinge", "base", "frame",
    "joint", "pivot", "axle", "rail", "mount" or "stand": holding a door's handle does not move
    its hinge) — unless the grasped part is itself such a part.

    A **contact attachment** (``pushed``): the gripper pushes or pulls ``pushed`` without
    holding it, so for the stage ``pushed`` and the parts of its object that move with it (by
    the same rule) move with the gripper too (see :func:`contact_push`).

    Attributes:
        grasped: the part held, if any.
        explicit: the exact set of moving parts, overriding the rule above.
        pushed: the part the gripper pushes this stage (a contact attachment), if any.
    """

    grasped: PartRef | None = None
    explicit: frozenset[PartRef] | None = None
    pushed: PartRef | None = None

    def moves(self, part: PartRef) -> bool:
        if part.obj == ROBOT_OBJECT:
            return True
        if self.pushed is not None and _moves_with(part, self.pushed):
            return True
        if self.explicit is not None:
            return part in self.explicit
        g = self.grasped
        return g is not None and _moves_with(part, g)

    def is_pushed(self, part: PartRef) -> bool:
        """``part`` moves only because the gripper pushes ``pushed`` (a contact attachment)."""
        return self.pushed is not None and _moves_with(part, self.pushed) and not (
            self.grasped is not None and _moves_with(part, self.grasped))


def _moves_with(part: PartRef, held: PartRef) -> bool:
    """Whether ``part`` moves rigidly with ``held`` (the :class:`Attachment` rule)."""
    if part.obj != held.obj:
        return False
    if part == held or _ANCHOR_PART.search(held.part):
        return True
    return _ANCHOR_PART.search(part.part) is None


@dataclass(frozen=True)
class ContactPush:
    """A part the gripper moves by pushing or pulling it (a contact attachment).

    A move stage whose sub-goal constrains a part that is neither held nor the robot's has a
    cost that does not depend on the gripper pose (the part stands still in the solver). A
    robot moves such a part by pushing it: for the stage the part (and the parts of its object
    that move with it, :class:`Attachment`) moves with the gripper, once the gripper is in
    contact on the side the part must move away from.

    Attributes:
        part: the pushed part (the subject of the first such sub-goal).
        reasons: the descriptions of the sub-goals whose cost would otherwise be constant.
        point: the subject's point in the world at compile time (metres).
        direction: for a rotation or orbit, the unit tangent of the subject point's arc at its
            start, ``sign(θ) u × (p − c)`` (``u`` the axis direction through ``c``); ``None``
            for a translation: the direction is the solved displacement of the gripper.
        sense_given: whether the text gives the sense of a rotation ("clockwise",
            "counter-clockwise", a signed angle); a rotation axis's sign is only the sign rule,
            so without it the sense is open.
        arc: for a rotation or orbit, ``(axis point, axis direction, angle in radians)``.
        reversed: the angle was negated (``reverse_open_turns``: the written sense was open
            and blocked).
    """

    part: PartRef
    reasons: tuple[str, ...]
    point: Vec
    direction: Vec | None = None
    sense_given: bool = True
    arc: tuple[Vec, Vec, float] | None = None
    reversed: bool = False

    def to_json(self) -> dict[str, object]:
        """Plain-JSON summary for the stage record."""
        out: dict[str, object] = {
            "part": self.part.key, "why": list(self.reasons),
            "point_m": [round(float(v), 5) for v in self.point],
        }
        if self.direction is not None:
            out["arc_tangent"] = [round(float(v), 4) for v in self.direction]
        if self.arc is not None:
            out["angle_deg"] = round(float(np.degrees(self.arc[2])), 2)
            out["sense_given"] = self.sense_given
            out["reversed"] = self.reversed
        return out


_SENSE_WORDS = re.compile(r"clockwise|counter|anti-?clockwise|-\s*\d")


def _subject(rel: Relation) -> GeometricRef:
    """The reference a relation moves (its first; a colinear relation's point)."""
    rel = unwrap(rel)
    if isinstance(rel, Colinear):
        return rel.point
    return relation_refs(rel)[0]


def _is_constant(rel: Relation, att: Attachment) -> bool:
    """Whether no reference of ``rel`` moves with the gripper (its cost is constant)."""
    return not any(att.moves(r.part_ref) for r in relation_refs(rel))


def contact_push(
    constraints: Sequence[tuple[Constraint, Relation]],
    att: Attachment,
    clouds: PartClouds,
    start_pose: Pose,
    sensed: Collection[str] = (),
) -> ContactPush | None:
    """The contact attachment a move stage needs, or ``None``.

    A sub-goal none of whose references moves with the gripper (robot parts, the held
    object's) has a constant cost; unless it is about directions only (an angle cannot be
    served by pushing with a translation-only gripper), its subject — the first reference, a
    colinear relation's point — is the pushed part. Every such sub-goal on the same object
    is a reason; sub-goals on other objects are left as they are (logged). ``sensed``: the
    descriptions whose turn sense a direction word chose (``Rotate.toward``).
    """
    found: PartRef | None = None
    reasons: list[str] = []
    first: Relation | None = None
    for c, rel in constraints:
        inner = unwrap(rel)
        if isinstance(inner, Angular) or not _is_constant(rel, att):
            continue
        subj = _subject(rel)
        if subj.obj == ROBOT_OBJECT or subj.part_ref not in clouds.current:
            continue
        if found is None:
            found, first = subj.part_ref, inner
        elif not _moves_with(subj.part_ref, found):
            log.warning("%s: a second pushed object (%s) in one stage is not pushed",
                        c.description, subj.part_ref.key)
            continue
        reasons.append(c.description)
    if found is None or first is None:
        return None
    rs = _Resolver(clouds, start_pose, att, Kinematics(start_pose.rotation))
    point = rs.point_world(_subject(first), CURRENT)
    if isinstance(first, Rotate | Orbit):
        c0, u = _turn_axis(first, rs)
        angle = first.angle_rad
        tangent = np.cross(u, point - c0) * np.sign(angle)
        n = float(np.linalg.norm(tangent))
        return ContactPush(
            part=found, reasons=tuple(reasons), point=point,
            direction=tangent / n if n > 1e-9 else None,
            sense_given=bool(_SENSE_WORDS.search(reasons[0])) or reasons[0] in sensed,
            arc=(c0, u, angle),
        )
    return ContactPush(part=found, reasons=tuple(reasons), point=point)


def _kind(ref: GeometricRef) -> FeatureKind:
    return geometry_kind(ref.geometry)


class _Resolver:
    """Turns references into term sources; caches features per (part, word, timestamp)."""

    def __init__(
        self,
        clouds: PartClouds,
        start_pose: Pose,
        attachment: Attachment,
        kin: Kinematics,
        home: Pose | None = None,
    ) -> None:
        self.clouds = clouds
        self.pose = start_pose
        self.home = home
        self.attachment = attachment
        self.kin = kin
        self._cache: dict[tuple[PartRef, str, int], Feature] = {}
        self.used_robot: set[PartRef] = set()

    def moving(self, ref: GeometricRef) -> bool:
        return self.attachment.moves(ref.part_ref)

    def cloud(self, part: PartRef, ts: int) -> NDArray[np.float64]:
        try:
            return self.clouds.get(part, ts)
        except PerceptionError as exc:
            known = ", ".join(sorted(p.key for p in self.clouds.current)) or "(none)"
            raise RelationError(
                f"no point cloud for {part.key!r}; the parts perceived are: {known}"
            ) from exc

    def feature(self, ref: GeometricRef, word: str, ts: int) -> Feature:
        key = (ref.part_ref, word, ts)
        f = self._cache.get(key)
        if f is None:
            f = compute_feature(self.cloud(ref.part_ref, ts), word)
            self._cache[key] = f
        return f

    # -- roles ---------------------------------------------------------------------------

    def point_world(self, ref: GeometricRef, ts: int = CURRENT) -> Vec:
        """The reference's point in the world (robot: the gripper centre at the start)."""
        if _is_robot(ref):
            return self.pose.translation.copy()
        return self.feature(ref, ref.geometry, ts).point

    def point(self, ref: GeometricRef) -> Source:
        """The reference's point now (moving or fixed)."""
        if _is_robot(ref):
            self.used_robot.add(ref.part_ref)
            return Source.moving_point(np.zeros(3))
        p = self.point_world(ref)
        if self.moving(ref):
            return Source.moving_point(self.kin.to_gripper_point(p, self.pose.translation))
        return Source.fixed_point(p)

    def _direction_word(self, ref: GeometricRef) -> str:
        return ref.geometry if _kind(ref) is not FeatureKind.POINT else "plane"

    def direction(self, ref: GeometricRef) -> tuple[Source, bool]:
        """The reference's unit direction now, and whether it is a plane's normal."""
        if _is_robot(ref):
            self.used_robot.add(ref.part_ref)
            e = np.zeros(3)
            e[_robot_axis(ref)] = 1.0
            return Source.moving_direction(e), False
        fixed = world_direction(ref.geometry)
        if fixed is not None:  # "the vertical axis of the table": no cloud needed
            return Source.fixed_direction(fixed), False
        word = self._direction_word(ref)
        f = self.feature(ref, word, CURRENT)
        assert f.direction is not None
        is_plane = f.kind is FeatureKind.PLANE
        if self.moving(ref):
            return Source.moving_direction(self.kin.to_gripper_direction(f.direction)), is_plane
        return Source.fixed_direction(f.direction), is_plane

    def line_world(self, ref: GeometricRef, ts: int) -> tuple[Vec, Vec]:
        """``(anchor, unit direction)`` of the reference's line in the world at ``ts``."""
        if _is_robot(ref):
            return self.pose.translation.copy(), self.pose.rotation[:, _robot_axis(ref)].copy()
        word = ref.geometry if _kind(ref) is not FeatureKind.POINT else "axis"
        f = self.feature(ref, word, ts)
        assert f.direction is not None
        return f.point, f.direction

    def interior(self, ref: GeometricRef, ts: int = CURRENT) -> Vec:
        """A point inside ``ref``'s object: the centroid of all its parts' clouds at ``ts``."""
        parts = [p for p in self.clouds.current if p.obj == ref.obj] or [ref.part_ref]
        return np.concatenate([self.cloud(p, ts) for p in parts]).mean(axis=0)

    def outward(self, ref: GeometricRef, f: Feature, ts: int = CURRENT) -> Vec:
        """``f``'s normal pointing out of ``ref``'s object (see
        :func:`~geomanip.geometry.features.orient_outward`): away from the object's interior,
        else towards the gripper at the stage start (free space)."""
        assert f.direction is not None
        return orient_outward(f.direction, f.point, self.interior(ref, ts), self.pose.translation)

    def line(self, ref: GeometricRef) -> tuple[Source, Source, bool]:
        """The line now as (anchor, direction) sources and whether its sign is meaningful.

        A perceived normal (or plane) points out of its object and a side surface's normal
        towards its side, and a world direction ("the vertical axis of the table") is the
        world's: those signs are meaningful ("colinear with the normal by 10 cm" is outside).
        """
        if _is_robot(ref):
            d, _ = self.direction(ref)
            return self.point(ref), d, True
        signed = False
        if world_direction(ref.geometry) is not None:
            f = self.feature(ref, ref.geometry, CURRENT)
            assert f.direction is not None
            c, u, signed = f.point, f.direction, True
        elif _kind(ref) is not FeatureKind.POINT and (
            is_normal_word(ref.geometry) or geometry_side(ref.geometry) is not None
        ):
            f = self.feature(ref, ref.geometry, CURRENT)
            assert f.direction is not None
            c, signed = f.point, True
            u = f.direction if geometry_side(ref.geometry) is not None else self.outward(ref, f)
        else:
            c, u = self.line_world(ref, CURRENT)
        if self.moving(ref):
            t0 = self.pose.translation
            return (
                Source.moving_point(self.kin.to_gripper_point(c, t0)),
                Source.moving_direction(self.kin.to_gripper_direction(u)),
                signed,
            )
        return Source.fixed_point(c), Source.fixed_direction(u), signed

    def plane(self, ref: GeometricRef, outward: bool = False) -> tuple[Source, Source]:
        """The plane now as (point, normal) sources; ``outward``: the normal points out of
        its object (a side surface's towards its side)."""
        if _is_robot(ref):
            d, _ = self.direction(ref)
            return self.point(ref), d
        word = ref.geometry if _kind(ref) is FeatureKind.PLANE else "plane"
        f = self.feature(ref, word, CURRENT)
        assert f.direction is not None
        n = f.direction
        if outward and geometry_side(word) is None:
            n = self.outward(ref, f)
        if self.moving(ref):
            t0 = self.pose.translation
            return (
                Source.moving_point(self.kin.to_gripper_point(f.point, t0)),
                Source.moving_direction(self.kin.to_gripper_direction(n)),
            )
        return Source.fixed_point(f.point), Source.fixed_direction(n)

    def _anchor(self, p: Vec, ref: GeometricRef) -> Source:
        if self.moving(ref):
            return Source.moving_point(self.kin.to_gripper_point(p, self.pose.translation))
        return Source.fixed_point(p)

    def box(self, ref: GeometricRef) -> tuple[Source, Vec]:
        """``ref``'s region box now: (centre source, world half extents). The robot's parts
        are a point (zero extents) at the gripper centre. A held part's box translates with
        the gripper (its axes stay the world's)."""
        if _is_robot(ref):
            return self.point(ref), np.zeros(3)
        b = region_box(self.cloud(ref.part_ref, CURRENT))
        return self._anchor(b.center, ref), b.half

    def disk(self, ref: GeometricRef) -> tuple[Source, Source, float] | None:
        """``ref``'s opening disk now (centre, axis, radius), or ``None`` when the reference
        names no opening / ring / rim / hoop or its cloud spans no disk."""
        if _is_robot(ref) or not _OPENING.search(f"{ref.geometry} {ref.part} {ref.obj}"):
            return None
        try:
            d = opening_disk(self.cloud(ref.part_ref, CURRENT))
        except GeometryError:
            return None
        if d.radius <= 0.0:
            return None
        if self.moving(ref):
            n = Source.moving_direction(self.kin.to_gripper_direction(d.axis))
        else:
            n = Source.fixed_direction(d.axis)
        return self._anchor(d.center, ref), n, d.radius


_OPENING = re.compile(r"\b(?:openings?|rings?|rims?|hoops?|holes?|mouths?|loops?|annulus|apertures?)\b")
"""Words that make a region the disk of an opening ("inside the hoop")."""


def _is_plane_ref(ref: GeometricRef) -> bool:
    """A plane (:func:`~geomanip.constraints.relations.is_plane_ref`)."""
    return is_plane_ref(ref)


def _is_line_ref(ref: GeometricRef) -> bool:
    return _is_robot(ref) and ref.geometry not in ("center", "centre", "area", "point") or (
        not _is_robot(ref) and _kind(ref) is FeatureKind.DIRECTION
    )


# --------------------------------------------------------------------------- compile

@dataclass(frozen=True)
class _Built:
    sources: tuple[Source, ...]
    fn: ResidualFn
    tolerance: float
    info: dict[str, object]


def _build(rel: Relation, rs: _Resolver) -> _Built:
    if isinstance(rel, Remains):
        return _build(rel.inner, rs)
    if isinstance(rel, Angular):
        sa, pa = rs.direction(rel.a)
        if rel.b is None:
            sb, pb = Source.fixed_direction(WORLD_UP), False
        else:
            sb, pb = rs.direction(rel.b)
        want_aligned = (rel.kind is AngleKind.PARALLEL) ^ pa ^ pb
        return _Built((sa, sb), angle_fn(want_aligned), ANGLE_TOLERANCE, {"aligned": want_aligned})
    if isinstance(rel, Positional):
        qa = rs.point(rel.a)
        if rel.b_initial:
            qb = Source.fixed_point(rs.point_world(rel.a, INITIAL))
        else:
            qb = rs.point(rel.b)
        fn = side_fn(rel.side.vector, rel.band, rel.directly)
        return _Built((qa, qb), fn, DISTANCE_TOLERANCE_M, {})
    if isinstance(rel, Distance):
        band = rel.band
        if band is None:
            d0 = float(np.linalg.norm(rs.point_world(rel.a, INITIAL) - rs.point_world(rel.b, INITIAL)))
            band = Band.exactly(d0)
        return _Built(
            (rs.point(rel.a), rs.point(rel.b)), distance_fn(band), DISTANCE_TOLERANCE_M,
            {"band": band},
        )
    if isinstance(rel, Coincide):
        return _coincide(rel.a, rel.b, rs)
    if isinstance(rel, Intersect):
        if _is_plane_ref(rel.b):
            return _on_plane(rel.a, rel.b, rs)
        if _is_plane_ref(rel.a):
            return _on_plane(rel.b, rel.a, rs)
        if _is_line_ref(rel.a):
            return _colinear(Colinear(rel.a, rel.b), rs)
        if _is_line_ref(rel.b):
            return _colinear(Colinear(rel.b, rel.a), rs)
        return _Built((rs.point(rel.a), rs.point(rel.b)), coincide_points, DISTANCE_TOLERANCE_M, {})
    if isinstance(rel, Colinear):
        return _colinear(rel, rs)
    if isinstance(rel, Rotate | Orbit):
        return _turn(rel, rs)
    if isinstance(rel, Move):
        if rel.band is None and rel.toward:
            return _coincide(rel.a, rel.b, rs)
        band = rel.band if rel.band is not None else Band.more_than(DEFAULT_AWAY_M)
        a0 = rs.point_world(rel.a, INITIAL)
        b0 = rs.point_world(rel.b, INITIAL)
        u = move_direction(a0, b0, rel.toward)
        return _Built((rs.point(rel.a),), move_fn(a0, u, band), DISTANCE_TOLERANCE_M, {"direction": u})
    if isinstance(rel, Contact | Inside | Clearance | Aligned | Press | Return):
        return _build_region(rel, rs)
    raise RelationError(f"no cost for relation {rel!r}")  # pragma: no cover


_ALIGN_VECTORS = {AlignAxis.X: np.array([1.0, 0.0, 0.0]), AlignAxis.Y: np.array([0.0, 1.0, 0.0]),
                  AlignAxis.Z: np.array([0.0, 0.0, 1.0])}  # fmt: skip


def _build_region(rel: Contact | Inside | Clearance | Aligned | Press | Return, rs: _Resolver) -> _Built:
    """Contact, containment, clearance, alignment, press and return (see
    :mod:`~geomanip.constraints.region` and :mod:`~geomanip.constraints.position`)."""
    tol = DISTANCE_TOLERANCE_M
    if isinstance(rel, Aligned):
        u = _ALIGN_VECTORS.get(rel.axis)
        return _Built((rs.point(rel.a), rs.point(rel.b)), aligned_fn(u), tol, {"axis": rel.axis.value})
    if isinstance(rel, Return):
        if _is_robot(rel.a) and rs.home is not None:
            target = np.asarray(rs.home.translation, dtype=np.float64).copy()
        else:
            target = rs.point_world(rel.a, INITIAL)
        return _Built(
            (rs.point(rel.a), Source.fixed_point(target)), coincide_points, tol, {"target": target}
        )
    if isinstance(rel, Press):
        a0 = rs.point_world(rel.a, INITIAL)
        b0 = rs.point_world(rel.b, INITIAL)
        d0 = float(np.linalg.norm(b0 - a0))
        u = rs.pose.rotation[:, APPROACH_AXIS].copy() if d0 < 1e-6 else (b0 - a0) / d0
        band = rel.band
        shifted = Band(band.kind, band.low + d0, band.high + d0, band.nominal + d0, band.dimension)
        return _Built((rs.point(rel.a),), move_fn(a0, u, shifted), tol, {"direction": u, "band": shifted})
    a, b = rel.a, rel.b
    if isinstance(rel, Contact):
        if _is_plane_ref(b):
            if rel.on_top:
                q, n = rs.plane(b, outward=True)
                return _Built((rs.point(a), q, n), plane_offset_fn(Band.between(0.0, REST_HEIGHT_M)), tol, {})
            return _on_plane(a, b, rs)
        c, half = rs.box(b)
        fn = rest_on_fn(half) if rel.on_top else contact_fn(half)
        return _Built((rs.point(a), c), fn, tol, {"half_extents": half})
    if isinstance(rel, Inside):
        disk = rs.disk(b)
        if disk is not None:
            c, n, r = disk
            return _Built((rs.point(a), c, n), inside_disk_fn(r), tol, {"radius": r})
        c, half = rs.box(b)
        return _Built((rs.point(a), c), inside_box_fn(half), tol, {"half_extents": half})
    if _is_plane_ref(b):
        q, n = rs.plane(b, outward=True)
        return _Built((rs.point(a), q, n), plane_offset_fn(Band.more_than(rel.clearance_m)), tol, {})
    c, half = rs.box(b)
    return _Built((rs.point(a), c), clearance_box_fn(half, rel.clearance_m), tol, {"half_extents": half})


def _coincide(a: GeometricRef, b: GeometricRef, rs: _Resolver) -> _Built:
    if _is_plane_ref(b) and not _is_plane_ref(a):
        return _on_plane(a, b, rs)
    if _is_plane_ref(a) and not _is_plane_ref(b):
        return _on_plane(b, a, rs)
    return _Built((rs.point(a), rs.point(b)), coincide_points, DISTANCE_TOLERANCE_M, {})


def _on_plane(p: GeometricRef, plane: GeometricRef, rs: _Resolver) -> _Built:
    q, n = rs.plane(plane)
    return _Built((rs.point(p), q, n), point_on_plane, DISTANCE_TOLERANCE_M, {})


def _colinear(rel: Colinear, rs: _Resolver) -> _Built:
    c, u, signed = rs.line(rel.line)
    return _Built((c, u, rs.point(rel.point)), colinear_fn(rel.band, signed), DISTANCE_TOLERANCE_M, {})


def _turn(rel: Rotate | Orbit, rs: _Resolver) -> _Built:
    R0, t0 = rs.pose.rotation, rs.pose.translation
    a = rel.a
    if _is_robot(a):
        rs.used_robot.add(a.part_ref)
        anchor_cur = anchor_init = t0.copy()
        Q = np.eye(3)
    else:
        anchor_cur = rs.point_world(a, CURRENT)
        anchor_init = rs.point_world(a, INITIAL)
        Q = kabsch_rotation(rs.cloud(a.part_ref, CURRENT), rs.cloud(a.part_ref, INITIAL))
    c, u = _turn_axis(rel, rs)
    if rs.attachment.is_pushed(a.part_ref):
        # A pushed part turns about its axis and the gripper's contact point turns with it:
        # the gripper centre goes where the rotation (orbit: the anchor's translation) takes
        # its stage-start position; the arc itself is the stage's implied path term.
        if isinstance(rel, Rotate):
            target = rotate_about_line(t0, c, u, rel.angle_rad)
        else:
            target = t0 + rotate_about_line(anchor_init, c, u, rel.angle_rad) - anchor_init
        return _Built(
            (Source.moving_point(np.zeros(3)), Source.fixed_point(target)), coincide_points,
            DISTANCE_TOLERANCE_M,
            {"targets": (target,), "axis_point": c, "axis_direction": u, "pushed": True},
        )
    k_cur = keypoints(anchor_cur, R0)
    k_init = keypoints(anchor_init, Q @ R0)
    if isinstance(rel, Rotate):
        targets = [rotate_about_line(k, c, u, rel.angle_rad) for k in k_init]
    else:
        new_anchor = rotate_about_line(anchor_init, c, u, rel.angle_rad)
        targets = [k + (new_anchor - anchor_init) for k in k_init]
    if rs.moving(a):
        sources = tuple(Source.moving_point(rs.kin.to_gripper_point(k, t0)) for k in k_cur)
    else:
        log.warning(
            "%s: %s does not move with the gripper, so this cost is constant",
            type(rel).__name__, a.text,
        )
        sources = tuple(Source.fixed_point(k) for k in k_cur)
    return _Built(
        sources, keypoint_fn(targets), MOTION_TOLERANCE,
        {"targets": tuple(targets), "axis_point": c, "axis_direction": u},
    )


def _turn_axis(rel: Rotate | Orbit, rs: _Resolver) -> tuple[Vec, Vec]:
    """The line a rotation turns about, or an orbit goes around (point, unit direction), from
    the stage-start clouds: a rotation's axis line; an orbit centre's line when it names a
    direction, else the vertical through its point."""
    if isinstance(rel, Rotate):
        return rs.line_world(rel.axis, INITIAL)
    ref = rel.center
    if _is_robot(ref) or _kind(ref) is not FeatureKind.POINT:
        return rs.line_world(ref, INITIAL)
    return rs.point_world(ref, INITIAL), WORLD_UP.copy()


def compile_relation(
    rel: Relation,
    clouds: PartClouds,
    start_pose: Pose,
    grasped: PartRef | None | Attachment,
    *,
    name: str | None = None,
    kind: str = "sub-goal",
    kinematics: Kinematics | None = None,
    home: Pose | None = None,
) -> GeometricTerm:
    """One relation as a cost term (``compile_stage`` calls this for each constraint).

    ``grasped`` is the held part or a full :class:`Attachment`; ``home`` the gripper pose at
    the episode start, where "the gripper returns to its initial position" goes (default: the
    stage start).
    """
    kin = kinematics if kinematics is not None else Kinematics(start_pose.rotation)
    att = grasped if isinstance(grasped, Attachment) else Attachment(grasped)
    rs = _Resolver(clouds, start_pose, att, kin, home)
    built = _build(rel, rs)
    return GeometricTerm(
        name=name if name is not None else rel.describe(),
        tolerance=built.tolerance,
        kinematics=kin,
        sources=built.sources,
        fn=built.fn,
        relation=rel,
        kind=kind,
        info=dict(built.info),
    )


def _compile_constraint(
    c: Constraint,
    rs_args: tuple[PartClouds, Pose, Attachment],
    kin: Kinematics,
    home: Pose | None = None,
    rel: Relation | None = None,
) -> tuple[GeometricTerm, Relation]:
    rel = parse_relation(c) if rel is None else rel
    try:
        term = compile_relation(
            rel, *rs_args, name=c.description, kind=c.kind.value, kinematics=kin, home=home
        )
        term.constraint = c
    except GeometryError as exc:
        raise GeometryError(f"constraint {c.description!r}: {exc}") from exc
    except RelationError as exc:
        raise RelationError(f"constraint {c.description!r}: {exc}") from exc
    return term, rel


def compile_stage(
    stage: Stage,
    clouds: PartClouds,
    start_pose: Pose,
    grasped: PartRef | None,
    *,
    path_only: bool = False,
    grasp_reach: bool = True,
    moving: Collection[PartRef] | None = None,
    home: Pose | None = None,
    contact_pushes: bool = False,
    reverse_open_turns: bool = False,
    lone_side_directly: bool = True,
    contact_gap_m: float = 0.0,
) -> CompiledStage:
    """Compile a stage's constraints into cost terms (see the module docstring).

    Args:
        stage: the stage.
        clouds: part clouds now (t = −1) and at the stage start (t = −2).
        start_pose: the gripper pose at the stage start (``R0``, ``t0`` of ``x``).
        grasped: the part held during the stage (its whole object moves with the gripper).
        path_only: compile only the path constraints (``subgoal`` is empty).
        grasp_reach: add the "gripper centre reaches the grasp target" term to grasp stages.
        moving: the exact parts that move with the gripper (besides the robot's own),
            overriding the grasped-object rule of :class:`Attachment`.
        home: the gripper pose at the episode start: the target of "the gripper returns to
            its initial position" (default: the stage start, ``start_pose``).
        contact_pushes: give a move stage whose sub-goal has a constant cost on a part that
            is not held a contact attachment (:func:`contact_push`; the executor asks for
            it, since it brings the gripper into contact first; False, the default: the cost
            stays constant, logged).
        reverse_open_turns: with ``contact_pushes``, turn a pushed part the other way when
            its sub-goal gives no sense ("by 60 degrees": the axis's sign is only the sign
            rule, so the sense is open; the executor asks for this when the first sense was
            blocked).
        lone_side_directly: read a move stage's lone one-axis horizontal side relation as
            "directly" (the module docstring; :func:`lone_sides_directly`).
        contact_gap_m: with a pushed turn, the free gap (metres) the gripper crosses along
            the arc before it touches the part: the turn is lengthened by ``gap / r`` (``r``
            the gripper's distance from the axis, at most 30°), so that the part, which
            lags the gripper by the gap, still turns by the written angle.

    Raises:
        RelationError: a description maps to no relation, or names a part with no cloud.
        GeometryError: a cloud is degenerate for the feature a relation needs.
    """
    kin = Kinematics(start_pose.rotation)
    att = Attachment(grasped, None if moving is None else frozenset(moving))
    contact: ContactPush | None = None
    subgoals, sensed = _sensed_turns(stage.subgoals, clouds, start_pose, att)
    paths = [(c, parse_relation(c)) for c in stage.paths]
    hinged: tuple[str, ...] = ()
    if stage.kind is StageKind.MOVE and contact_pushes:
        subgoals, hinged, turned = hinged_angle_turns(subgoals, att, clouds, start_pose)
        sensed = sensed | turned
        contact = _contact_or_none(subgoals, att, clouds, start_pose, sensed)
        if contact is not None and reverse_open_turns and contact.arc is not None \
                and not contact.sense_given:
            subgoals = [(c, _reversed_turn(r, contact.part)) for c, r in subgoals]
            contact = _contact_or_none(subgoals, att, clouds, start_pose, sensed)
            if contact is not None:
                contact = dataclasses.replace(contact, reversed=True)
        if contact is not None and contact.arc is not None and contact_gap_m > 0.0:
            subgoals = _led_turns(subgoals, contact, start_pose, contact_gap_m)
        if contact is not None:
            att = Attachment(att.grasped, att.explicit, pushed=contact.part)
            log.info("stage %r: the gripper pushes %s (%s)", stage.name, contact.part.key,
                     "; ".join(contact.reasons))
            paths = _arc_paths(paths, contact, subgoals, att)
    read_directly: tuple[str, ...] = ()
    if stage.kind is StageKind.MOVE and lone_side_directly:
        subgoals, read_directly = lone_sides_directly(subgoals, att)
    args = (clouds, start_pose, att)
    sub_terms: list[GeometricTerm] = []
    sub_rels: list[Relation] = []
    path_terms: list[GeometricTerm] = []
    path_rels: list[Relation] = []
    if stage.kind is StageKind.RELEASE:
        log.debug("release stage %r: no cost terms", stage.name)
    else:
        if not path_only:
            if stage.kind is StageKind.GRASP and stage.grasp_target is not None and grasp_reach:
                target = stage.grasp_target
                rel: Relation = Coincide(GRIPPER_CENTER, GeometricRef("center", target.part, target.obj))
                term = compile_relation(
                    rel, clouds, start_pose, att,
                    name=f"grasp {target.key}", kind="sub-goal", kinematics=kin,
                )
                sub_terms.append(term)
                sub_rels.append(rel)
            for c, parsed in subgoals:
                term, rel = _compile_constraint(c, args, kin, home, parsed)
                if c.description in read_directly:
                    term.info["read_directly"] = True
                sub_terms.append(term)
                sub_rels.append(rel)
        for c, parsed in paths:
            term, rel = _compile_constraint(c, args, kin, home, parsed)
            path_terms.append(term)
            path_rels.append(rel)
    return CompiledStage(
        stage=stage,
        subgoal=tuple(sub_terms),
        path=tuple(path_terms),
        start_pose=start_pose,
        moving_parts=_moving_parts(sub_rels + path_rels, clouds, att),
        subgoal_relations=tuple(sub_rels),
        path_relations=tuple(path_rels),
        grasped=grasped,
        contact=contact,
        read_directly=read_directly,
        hinged_angles=hinged,
    )


_HORIZONTAL_SIDES = frozenset({Side.LEFT, Side.RIGHT, Side.FRONT, Side.BACK})


def _positions_body(rel: Relation, att: Attachment) -> bool:
    """Whether a sub-goal determines where the gripper's rigid body goes: it relates a part
    that moves with the gripper to one that stands (or to a fixed place: its initial
    position, home), and it is not about directions (angles) or a clearance."""
    inner = unwrap(rel)
    if isinstance(inner, Angular | Clearance):
        return False
    refs = relation_refs(inner)
    moving = [att.moves(r.part_ref) for r in refs]
    if len(refs) == 1:
        return moving[0]
    return any(moving) and not all(moving)


def lone_sides_directly(
    subgoals: Sequence[tuple[Constraint, Relation]], att: Attachment
) -> tuple[list[tuple[Constraint, Relation]], tuple[str, ...]]:
    """The sub-goals with a lone one-axis horizontal side relation read as "directly" (the
    module docstring), and the descriptions so read.

    The rule applies when exactly one sub-goal positions the gripper's rigid body
    (:func:`_positions_body`) and it is a :class:`Positional` on a horizontal side (left,
    right, front, behind), without "directly", between a moving point and a standing point
    of another part (no "its initial position", no plane)."""
    body = [(i, r) for i, (_c, r) in enumerate(subgoals) if _positions_body(r, att)]
    if len(body) != 1:
        return list(subgoals), ()
    i, rel = body[0]
    if not isinstance(rel, Positional) or rel.directly or rel.b_initial \
            or rel.side not in _HORIZONTAL_SIDES or rel.a.part_ref == rel.b.part_ref \
            or _kind(rel.a) is not FeatureKind.POINT or _kind(rel.b) is not FeatureKind.POINT \
            or _is_plane_ref(rel.b) or _is_plane_ref(rel.a):
        return list(subgoals), ()
    c = subgoals[i][0]
    log.info("%r: the only sub-goal placing the gripper is one horizontal side; read as "
             "'directly' (the other two axes aligned with %s)", c.description, rel.b.text)
    out = list(subgoals)
    out[i] = (c, dataclasses.replace(rel, directly=True))
    return out, (c.description,)


_TURN_ANCHOR = re.compile(r"\b(?:hinges?|base|pivot|axle|joint)\b")
"""Part words of what an articulated part turns about (a door's hinge, a faucet's base)."""


def hinged_angle_turns(
    subgoals: Sequence[tuple[Constraint, Relation]], att: Attachment, clouds: PartClouds,
    start_pose: Pose,
) -> tuple[list[tuple[Constraint, Relation]], tuple[str, ...], frozenset[str]]:
    """Angle-only sub-goals on a part that does not move with the gripper, turned into a
    rotation about the part's hinge or base where its object has one perceived.

    A translation-only gripper cannot turn a free part by pushing it, but a hinged part turns
    about its hinge: "the plane of the door is parallel to the plane of the front of the
    cabinet" is the door's rotation about the hinge's axis (``c``, ``u``: the axis line of
    the object's perceived part named hinge / base / pivot / axle / joint) by the angle ``φ``
    that takes its direction ``a`` (a plane: its normal) to the goal: with ``a⊥``, ``b⊥`` the
    components perpendicular to ``u``, ``φ`` is the signed angle about ``u`` from ``a⊥`` to
    ``±b⊥`` (parallel) or to ``±u × b⊥`` (perpendicular); a plane of a part named by a side
    word ("the plane of the front of the cabinet") has that side's normal (+y: a small
    perceived part's PCA normal is unreliable). Of the candidates the one is taken
    whose turn brings the part's centre closest to B's object (the centroid of all its
    perceived parts — the executor also perceives "the body of" it — plus the distance to
    B's plane for a plane: a door closes onto its cabinet, not away from it), plus 2 cm per
    radian turned; when the two scores are within :data:`SENSE_TIE_M` the smaller turn is
    taken with its sense open (the executor probes it and turns the other way when blocked),
    else the sense is given. The result is
    ``Rotate(the center of A, the axis of the hinge, φ)`` with a given sense, which the
    contact push serves. An angle goal on an object with no hinge/base part in the clouds,
    or on a direction along the axis, is left as is.

    Returns the sub-goals, one note per angle-only sub-goal considered (what it became or
    why not), and the descriptions turned with a given sense.
    """
    out: list[tuple[Constraint, Relation]] = []
    notes: list[str] = []
    turned: set[str] = set()
    for c, rel in subgoals:
        if not isinstance(rel, Angular) or not _is_constant(rel, att) or _is_robot(rel.a) \
                or rel.a.part_ref not in clouds.current:
            out.append((c, rel))
            continue
        new, note, sense = _hinged_turn(rel, clouds, start_pose, att)
        notes.append(f"{c.description}: {note}")
        if new is not None and sense:
            turned.add(c.description)
        if new is not None:
            log.info("%r: %s", c.description, note)
        else:
            log.warning("%r: an angle goal on a part the gripper does not hold, left as is: %s",
                        c.description, note)
        out.append((c, rel if new is None else new))
    return out, tuple(notes), frozenset(turned)


def _side_of_part(ref: GeometricRef) -> Side | None:
    """The side a part word names ("front" of "the plane of the front of the cabinet")."""
    try:
        return geometry_side(ref.part)
    except GeometryError:
        return None


SENSE_TIE_M = 0.05
"""Two hinged-turn candidates whose scores differ by less than this leave the sense open."""


def _hinged_turn(rel: Angular, clouds: PartClouds, start_pose: Pose,
                 att: Attachment) -> tuple[Rotate | None, str, bool]:
    a = rel.a
    anchors = sorted(p for p in clouds.current
                     if p.obj == a.obj and p != a.part_ref and _TURN_ANCHOR.search(p.part))
    if not anchors:
        return None, (f"no hinge or base part of {a.obj!r} is perceived (a translation-only "
                      "gripper cannot turn a free part by pushing)"), False
    anchor = GeometricRef("axis", anchors[0].part, anchors[0].obj)
    rs = _Resolver(clouds, start_pose, att, Kinematics(start_pose.rotation))
    try:
        c0, u = rs.line_world(anchor, CURRENT)
        fa = rs.feature(a, rs._direction_word(a), CURRENT)
        assert fa.direction is not None
        va, plane_a = fa.direction, fa.kind is FeatureKind.PLANE
        target: Vec | None = None
        if rel.b is None:
            vb, plane_b = WORLD_UP.copy(), False
        else:
            fixed = world_direction(rel.b.geometry)
            if fixed is not None:
                vb, plane_b = fixed, False
            else:
                fb = rs.feature(rel.b, rs._direction_word(rel.b), CURRENT)
                assert fb.direction is not None
                vb, plane_b = fb.direction, fb.kind is FeatureKind.PLANE
                side = _side_of_part(rel.b) if plane_b else None
                if side is not None:  # "the plane of the front of the cabinet": faces +y
                    vb = np.asarray(side.vector, dtype=np.float64)
            target = rs.interior(rel.b) if not _is_robot(rel.b) else None
        centre = rs.point_world(GeometricRef("center", a.part, a.obj), CURRENT)
    except (GeometryError, PerceptionError, RelationError) as exc:
        return None, f"its geometry cannot be computed ({exc})", False
    aligned = (rel.kind is AngleKind.PARALLEL) ^ plane_a ^ plane_b
    a_p = va - (va @ u) * u
    b_p = vb - (vb @ u) * u
    if float(np.linalg.norm(a_p)) < 0.2 or float(np.linalg.norm(b_p)) < 0.2:
        return None, f"its direction or the goal's lies along the axis of {anchor.text}: no turn about it serves", False
    goal = b_p if aligned else np.cross(u, b_p)

    def signed(x: Vec, y: Vec) -> float:
        return float(np.arctan2(np.cross(x, y) @ u, x @ y))

    phi0 = signed(a_p, goal)
    cands = [phi0, phi0 - np.pi if phi0 > 0 else phi0 + np.pi]

    def score(phi: float) -> float:
        moved = rotate_about_line(centre, c0, u, phi)
        d = 0.0
        if target is not None:
            off = moved - target
            d = float(np.linalg.norm(off)) + (abs(float(off @ vb)) if plane_b else 0.0)
        return d + 0.02 * abs(phi)

    scores = [score(p) for p in cands]
    open_sense = abs(scores[0] - scores[1]) < SENSE_TIE_M
    phi = min(cands, key=abs) if open_sense else min(cands, key=score)
    log.debug("hinged turn of %s: candidates %s (scores %s), centre %s, target %s, axis %s %s",
              a.text, [round(float(np.degrees(p)), 1) for p in cands],
              [round(score(p), 3) for p in cands], centre, target, c0, u)
    subject = GeometricRef("center", a.part, a.obj)
    tail = (" (the sense is open: both turns bring it about as near to B; the executor "
            "probes it)") if open_sense else ""
    return (Rotate(subject, anchor, float(phi)),
            f"a turn of {subject.text} about {anchor.text} by {np.degrees(phi):+.1f} degrees{tail}",
            not open_sense)


_SENSE_MIN_COS = 0.34
"""A direction word chooses a turn's sense when the start tangent is within 70° of ±it."""


def _sensed_turns(
    constraints: Sequence[Constraint], clouds: PartClouds, start_pose: Pose, att: Attachment,
) -> tuple[list[tuple[Constraint, Relation]], frozenset[str]]:
    """Each constraint with its relation; a turn with a world direction (the parser's
    ``toward``, :attr:`Rotate.toward`: "…by 90 degrees to the left") has its angle signed so
    that its start tangent points that way (the module docstring). Also the descriptions whose
    sense was so chosen."""
    out: list[tuple[Constraint, Relation]] = []
    sensed: set[str] = set()
    for c in constraints:
        rel: Relation = parse_relation(c)
        if isinstance(rel, Rotate | Orbit) and rel.toward is not None:
            direction = np.asarray(rel.toward.vector, dtype=np.float64)
            rel = _with_sense(rel, direction, clouds, start_pose, att, c.description)
            sensed.add(c.description)
        out.append((c, rel))
    return out, frozenset(sensed)


def _with_sense(rel: Rotate | Orbit, direction: Vec, clouds: PartClouds, start_pose: Pose,
                att: Attachment, text: str) -> Rotate | Orbit:
    """``rel`` with ``|θ|`` signed so that its subject's start tangent points along the world
    ``direction`` (unit)."""
    rs = _Resolver(clouds, start_pose, att, Kinematics(start_pose.rotation))
    try:
        p = rs.point_world(rel.a, INITIAL)
        c0, u = _turn_axis(rel, rs)
    except (GeometryError, PerceptionError, RelationError) as exc:
        log.warning("%r: cannot tell the turn's sense from its direction word (%s)", text, exc)
        return rel
    t = np.cross(u, p - c0)
    n = float(np.linalg.norm(t))
    if n < 1e-6 or abs(float(t @ direction)) < _SENSE_MIN_COS * n:
        log.warning("%r: the direction word says nothing about this turn's sense (its start "
                    "tangent is not along it)", text)
        return rel
    sign = float(np.sign(t @ direction))
    log.info("%r: the direction word turns it by %+.0f degrees about its axis", text,
             np.degrees(sign * abs(rel.angle_rad)))
    return dataclasses.replace(rel, angle_rad=sign * abs(rel.angle_rad))


MAX_LEAD_RAD = float(np.radians(30.0))
"""The most a pushed turn is lengthened for the gap before contact."""


def _led_turns(subgoals: Sequence[tuple[Constraint, Relation]], contact: ContactPush,
               start_pose: Pose, gap_m: float) -> list[tuple[Constraint, Relation]]:
    """The pushed part's turns lengthened by ``gap / r`` (``compile_stage``'s ``contact_gap_m``)."""
    assert contact.arc is not None
    c0, u, _ang = contact.arc
    o = np.asarray(start_pose.translation, dtype=np.float64) - c0
    r = float(np.linalg.norm(o - (o @ u) * u))
    if r < 1e-3:
        return list(subgoals)
    lead = min(gap_m / r, MAX_LEAD_RAD)
    out: list[tuple[Constraint, Relation]] = []
    for c, rel in subgoals:
        if isinstance(rel, Rotate | Orbit) and rel.a.part_ref == contact.part:
            rel = dataclasses.replace(rel, angle_rad=rel.angle_rad + float(np.sign(rel.angle_rad)) * lead)
            log.info("%r: turned %.1f degrees further (the gripper touches the part %.1f cm "
                     "into the arc)", c.description, np.degrees(lead), gap_m * 100)
        out.append((c, rel))
    return out


def _reversed_turn(rel: Relation, part: PartRef) -> Relation:
    """``rel`` with the angle negated when it turns (rotates, orbits) ``part``."""
    if isinstance(rel, Rotate | Orbit) and rel.a.part_ref == part:
        return dataclasses.replace(rel, angle_rad=-rel.angle_rad)
    return rel


def _contact_or_none(
    subgoals: Sequence[tuple[Constraint, Relation]], att: Attachment, clouds: PartClouds,
    start_pose: Pose, sensed: Collection[str] = (),
) -> ContactPush | None:
    try:
        return contact_push(subgoals, att, clouds, start_pose, sensed)
    except (GeometryError, PerceptionError) as exc:
        log.warning("no contact attachment: %s", exc)
        return None


IMPLIED_ARC = "the distance between the gripper and the axis it turns the pushed part about remains unchanged"
"""The description of the implied path term of a pushed rotation (the arc)."""


def _arc_paths(
    paths: list[tuple[Constraint, Relation]],
    contact: ContactPush,
    subgoals: Sequence[tuple[Constraint, Relation]],
    att: Attachment,
) -> list[tuple[Constraint, Relation]]:
    """The path constraints of a stage that pushes a part around an axis: the pushed part's
    "distance to the axis remains unchanged" (its arc) is the gripper's, since the gripper
    turns with the part; written or not, it is the path term "the distance between the
    gripper centre and the axis's point remains unchanged". Other path constraints stay."""
    turn: Rotate | Orbit | None = None
    for _c, r in subgoals:
        inner = unwrap(r)
        if isinstance(inner, Rotate | Orbit) and _subject(inner).part_ref == contact.part:
            turn = inner
            break
    if turn is None:
        return paths
    axis = turn.axis if isinstance(turn, Rotate) else turn.center
    if _is_robot(axis):
        return paths
    kept: list[tuple[Constraint, Relation]] = []
    for c, rel in paths:
        inner = unwrap(rel)
        refs = {r.part_ref for r in relation_refs(inner)}
        if (isinstance(inner, Distance) and inner.band is None and axis.part_ref in refs
                and any(att.is_pushed(p) or p.obj == ROBOT_OBJECT for p in refs)):
            log.info("path %r: implied by the pushed part's arc (the gripper's distance to "
                     "the axis)", c.description)
            continue
        kept.append((c, rel))
    pivot = GeometricRef("center", axis.part, axis.obj)
    implied = Constraint(ConstraintKind.PATH, (GRIPPER_CENTER, pivot), IMPLIED_ARC)
    kept.append((implied, Remains(Distance(GRIPPER_CENTER, pivot, None))))
    return kept


def _moving_parts(
    rels: Sequence[Relation], clouds: PartClouds, att: Attachment
) -> tuple[PartRef, ...]:
    found: set[PartRef] = {p for p in clouds.current if att.moves(p)}
    if att.grasped is not None:
        found.add(att.grasped)
    if att.explicit is not None:
        found.update(att.explicit)
    for rel in rels:
        for ref in relation_refs(rel):
            if att.moves(ref.part_ref):
                found.add(ref.part_ref)
    return tuple(sorted(found))
