"""Cost-code mode: model-written cost functions as :class:`~geomanip.constraints.term.CostTerm` s.

In the paper's cost-code mode a model writes, per constraint, a Python function
``stage_<i>_subgoal_constraint<K>()`` / ``stage_<i>_path_constraint<K>()`` that reads part
clouds with ``get_point_cloud(name, t)`` and returns a cost. Here such code runs only in a
sandbox worker (:class:`geomanip.sandbox.CostCodeSession`) that holds the clouds; a
:class:`CodeTerm` proxies one function to the solvers.

**Value.** At ``x = [t, w]`` the worker evaluates the function with the clouds of the moving
parts (the robot's own parts and every part of the grasped object) placed at the candidate
pose, ``P(x) = R(x) R0ᵀ (P − t0) + t``, ``R(x) = exp([w]×) R0``; the other parts and every
``t = -2`` cloud stay as observed.

**Gradient — numerical, unlike the typed terms.** The typed terms
(:mod:`geomanip.constraints.compile`) have exact analytic gradients. A model-written function
is a black box, so :meth:`CodeTerm.value_and_grad` uses central finite differences,

    ∂c/∂x_i ≈ (c(x + h_i e_i) − c(x − h_i e_i)) / (2 h_i),   i = 1..6,

with ``h_i = step_m`` (metres) for the translation and ``step_rad`` (radians) for the rotation
vector, computed in **one** batched request of 13 poses (``x`` and ``x ± h_i e_i``). Where a
cost has a kink (an ``abs``, a ``max``) the estimate is the mean of the one-sided slopes; the
error of smooth costs is O(h²).

**Fallback.** Typed mode stays the default. :func:`compile_stage_with_fallback` compiles the
typed terms and asks a :class:`CodeSource` for code only where needed:

* ``mode="typed"`` — :func:`~geomanip.constraints.compile.compile_stage` alone;
* ``mode="auto"`` — each constraint is tried typed first; those whose description the typed
  compiler rejects (:class:`~geomanip.errors.RelationError`) become code terms;
* ``mode="code"`` — every constraint becomes a code term.

A grasp stage's "gripper centre reaches the grasp target" term (derived from the grasp target,
not from a described constraint) stays typed in every mode. Function ``K`` of a kind is the
``K``-th constraint of that kind in the stage, 1-based (``stage.subgoals[K-1]``).

**Clouds in the worker.** Each perceived part is served under its ``PartRef.key``
("the handle of the teapot"). The robot's own parts are synthesised from the stage-start pose:
"…approach…" is a line of points along the approach axis ``R0[:, 2]`` through ``t0``,
"…binormal…" a line along ``R0[:, 1]``, any other robot part (the gripper, its centre) a small
cross centred at ``t0``; all of them move with the gripper.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import TracebackType
from typing import Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from geomanip.constraints.compile import CompiledStage, compile_relation, compile_stage
from geomanip.constraints.relations import parse_relation
from geomanip.constraints.term import POSE_DIM, CostTerm
from geomanip.errors import ConfigError, RelationError, SandboxError
from geomanip.geometry.clouds import CURRENT, INITIAL, PartClouds
from geomanip.geometry.pose import APPROACH_AXIS, BINORMAL_AXIS, Pose
from geomanip.program.ir import ROBOT_OBJECT, Constraint, ConstraintKind, PartRef, Stage
from geomanip.sandbox import CloudData, CostCodeSession, Limits

log = logging.getLogger(__name__)

CODE_TOLERANCE = 0.01
"""Default tolerance of a code term (the cost's own units; typically metres)."""
FD_STEP_M = 1e-5
"""Default finite-difference step of the translation, metres."""
FD_STEP_RAD = 1e-5
"""Default finite-difference step of the rotation vector, radians."""

ROBOT_PARTS: tuple[PartRef, ...] = (
    PartRef("gripper", ROBOT_OBJECT),
    PartRef("gripper approach", ROBOT_OBJECT),
    PartRef("gripper binormal", ROBOT_OBJECT),
)
"""Robot parts always served to cost code (the paper names them this way)."""

ROBOT_LINE_HALF_M = 0.05
"""Half length of the synthesised approach / binormal lines, metres."""
ROBOT_CROSS_M = 0.01
"""Arm length of the synthesised gripper cross, metres."""

Mode = Literal["typed", "code", "auto"]
MODES: tuple[str, ...] = ("typed", "code", "auto")


def function_name(stage_number: int, kind: ConstraintKind, k: int) -> str:
    """``stage_<i>_subgoal_constraint<K>`` or ``stage_<i>_path_constraint<K>`` (1-based)."""
    word = "subgoal" if kind is ConstraintKind.SUBGOAL else "path"
    return f"stage_{stage_number}_{word}_constraint{k}"


@dataclass(frozen=True)
class CodeFunction:
    """One cost function the code must define.

    Attributes:
        name: e.g. ``"stage_2_subgoal_constraint1"``.
        constraint: the constraint it encodes.
        reason: why it is written as code (the typed compiler's error, or ``"code mode"``).
    """

    name: str
    constraint: Constraint
    reason: str = "code mode"


@dataclass(frozen=True)
class CodeRequest:
    """What a :class:`CodeSource` is asked for.

    Attributes:
        stage_number: the stage's 1-based number (part of every function name).
        stage: the stage.
        functions: the functions to write, in order.
        clouds: the clouds ``get_point_cloud`` serves (names, moving parts, ``R0``, ``t0``).
    """

    stage_number: int
    stage: Stage
    functions: tuple[CodeFunction, ...]
    clouds: CloudData

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.functions)

    @property
    def x0(self) -> NDArray[np.float64]:
        """The decision vector of the stage-start pose."""
        t0 = self.clouds.t0 if self.clouds.t0 is not None else np.zeros(3)
        return np.concatenate([np.asarray(t0, dtype=np.float64), np.zeros(3)])


class CodeSource(Protocol):
    """Supplies cost code for a request as a live, validated sandbox session."""

    def cost_code(self, request: CodeRequest) -> CostCodeSession:
        """A session whose code defines every function of ``request`` and evaluates each to a
        cost at the stage-start pose; the caller closes it.

        Raises:
            SandboxError | LLMError: no usable code could be obtained.
        """
        ...


def open_code_session(code: str, request: CodeRequest, limits: Limits | None = None) -> CostCodeSession:
    """Load ``code`` with the request's clouds and check it: every requested function exists
    and returns a finite cost ≥ 0 at the stage-start pose (one batched call each).

    Raises:
        SandboxError: refused by the static check, a function missing, or a run failed; the
            worker is closed.
    """
    session = CostCodeSession(code, request.clouds, required=request.names, limits=limits or Limits())
    try:
        x0 = request.x0[None]
        for name in request.names:
            session.evaluate(name, x0)
    except BaseException:
        session.close()
        raise
    return session


class StaticCodeSource:
    """Cost code given as text (written by a person, or replayed): validated, never repaired.

    Args:
        code: Python source defining the requested functions.
        limits: sandbox worker limits.
    """

    def __init__(self, code: str, limits: Limits | None = None) -> None:
        self.code = code
        self.limits = limits

    def cost_code(self, request: CodeRequest) -> CostCodeSession:
        return open_code_session(self.code, request, self.limits)


@dataclass
class CodeTerm:
    """A model-written cost function as a :class:`CostTerm` (gradients by finite differences).

    Attributes:
        name: label (the constraint's description).
        function: the function's name in the session.
        session: the live worker holding the code and the clouds.
        tolerance: cost below which the constraint counts as satisfied.
        kind: "sub-goal" or "path".
        constraint: the constraint encoded, if known.
        step_m: finite-difference step of ``t``, metres.
        step_rad: finite-difference step of ``w``, radians.
        requests: batched worker requests made so far.
    """

    name: str
    function: str
    session: CostCodeSession
    tolerance: float = CODE_TOLERANCE
    kind: str = "sub-goal"
    constraint: Constraint | None = None
    step_m: float = FD_STEP_M
    step_rad: float = FD_STEP_RAD
    requests: int = 0
    _last: tuple[bytes, float, NDArray[np.float64] | None] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not (self.step_m > 0 and self.step_rad > 0):
            raise ConfigError(f"finite-difference steps must be > 0, got {self.step_m}, {self.step_rad}")
        if self.function not in self.session.function_names:
            raise SandboxError(
                f"no function {self.function!r} in the cost code; it defines:"
                f" {', '.join(self.session.function_names)}"
            )

    @property
    def steps(self) -> NDArray[np.float64]:
        """``h_i`` for the six components of ``x``."""
        return np.array([self.step_m] * 3 + [self.step_rad] * 3)

    def _check(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        arr = np.asarray(x, dtype=np.float64).reshape(-1)
        if arr.shape != (POSE_DIM,):
            raise SandboxError(f"{self.name}: x must have shape (6,), got {np.shape(x)}")
        return arr

    def value(self, x: NDArray[np.float64]) -> float:
        """The cost at ``x`` (one worker request, or none when ``x`` was the last point)."""
        arr = self._check(x)
        key = arr.tobytes()
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        self.requests += 1
        c = float(self.session.evaluate(self.function, arr[None])[0])
        self._last = (key, c, None)
        return c

    def value_and_grad(self, x: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        """The cost and its central-difference gradient (one request of 13 poses)."""
        arr = self._check(x)
        key = arr.tobytes()
        if self._last is not None and self._last[0] == key and self._last[2] is not None:
            return self._last[1], self._last[2].copy()
        h = self.steps
        offsets = np.diag(h)
        batch = np.concatenate([arr[None], arr + offsets, arr - offsets])
        self.requests += 1
        costs = self.session.evaluate(self.function, batch)
        grad = (costs[1:1 + POSE_DIM] - costs[1 + POSE_DIM:]) / (2.0 * h)
        c = float(costs[0])
        self._last = (key, c, grad)
        return c, grad.copy()


@dataclass(frozen=True)
class Rejection:
    """A constraint the typed compiler rejected, and what became of it.

    Attributes:
        constraint: the constraint.
        function: the code function that replaced it ("" when none did).
        error: the typed compiler's message.
    """

    constraint: Constraint
    function: str
    error: str


@dataclass(frozen=True)
class FallbackStage:
    """A stage compiled to typed and code terms; close it (or use ``with``) to stop the worker.

    Attributes:
        stage: the stage.
        subgoal: sub-goal terms in the stage's order (a grasp stage's reach term first).
        path: path terms in the stage's order.
        typed: the typed compilation of the constraints that stayed typed.
        code_terms: the code terms, in order.
        rejected: constraints the typed compiler rejected (auto mode).
        mode: the mode used.
        session: the worker of the code terms, None when there are none.
        code: the code that was loaded ("" when none).
    """

    stage: Stage
    subgoal: tuple[CostTerm, ...]
    path: tuple[CostTerm, ...]
    typed: CompiledStage
    code_terms: tuple[CodeTerm, ...]
    rejected: tuple[Rejection, ...]
    mode: str
    session: CostCodeSession | None = None
    code: str = ""

    @property
    def terms(self) -> tuple[CostTerm, ...]:
        """Sub-goal then path terms."""
        return self.subgoal + self.path

    @property
    def start_pose(self) -> Pose:
        return self.typed.start_pose

    @property
    def x0(self) -> NDArray[np.float64]:
        return self.typed.x0

    def close(self) -> None:
        """Stop the code terms' worker (the typed terms stay usable)."""
        if self.session is not None:
            self.session.close()

    def __enter__(self) -> FallbackStage:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def robot_cloud(part: PartRef, start_pose: Pose) -> NDArray[np.float64]:
    """World points standing for a robot part at the stage-start pose (see module doc)."""
    R0, t0 = np.asarray(start_pose.rotation), np.asarray(start_pose.translation)
    words = part.part
    if "approach" in words or "binormal" in words:
        axis = R0[:, BINORMAL_AXIS if "binormal" in words else APPROACH_AXIS]
        s = np.linspace(-ROBOT_LINE_HALF_M, ROBOT_LINE_HALF_M, 11)
        return np.asarray(t0 + s[:, None] * axis[None, :], dtype=np.float64)
    arms = [t0]
    for i in range(3):
        for sign in (-1.0, 1.0):
            for r in (0.5 * ROBOT_CROSS_M, ROBOT_CROSS_M):
                arms.append(t0 + sign * r * R0[:, i])
    return np.asarray(arms, dtype=np.float64)


def code_clouds(
    clouds: PartClouds,
    start_pose: Pose,
    grasped: PartRef | None,
    robot_parts: Sequence[PartRef] = (),
) -> CloudData:
    """The clouds served to cost code: every perceived part, plus the robot's parts.

    Moving: the robot parts and every part of the grasped object (``grasped.obj``).
    """
    data: dict[str, dict[int, NDArray[np.float64]]] = {}
    moving: set[str] = set()
    for ref in clouds.current:
        data[ref.key] = {CURRENT: clouds.get(ref, CURRENT), INITIAL: clouds.get(ref, INITIAL)}
        if grasped is not None and ref.obj == grasped.obj:
            moving.add(ref.key)
    for ref in dict.fromkeys((*ROBOT_PARTS, *robot_parts)):
        pts = robot_cloud(ref, start_pose)
        data[ref.key] = {CURRENT: pts, INITIAL: pts}
        moving.add(ref.key)
    return CloudData(
        data, frozenset(moving), R0=np.asarray(start_pose.rotation), t0=np.asarray(start_pose.translation)
    )


def _typed_error(
    c: Constraint, clouds: PartClouds, start_pose: Pose, grasped: PartRef | None
) -> str | None:
    """The typed compiler's RelationError message for ``c``, or None when it compiles."""
    try:
        rel = parse_relation(c)
        compile_relation(rel, clouds, start_pose, grasped, name=c.description, kind=c.kind.value)
    except RelationError as exc:
        return str(exc)
    return None


def compile_stage_with_fallback(
    stage: Stage,
    clouds: PartClouds,
    start_pose: Pose,
    grasped: PartRef | None,
    *,
    code_source: CodeSource | None = None,
    mode: Mode = "auto",
    stage_number: int = 1,
    code_tolerance: float = CODE_TOLERANCE,
    grasp_reach: bool = True,
    home: Pose | None = None,
) -> FallbackStage:
    """Compile a stage to typed terms, with model-written code where asked or needed.

    Args:
        stage: the stage.
        clouds: part clouds now (t = −1) and at the stage start (t = −2).
        start_pose: the gripper pose at the stage start (``R0``, ``t0`` of ``x``).
        grasped: the part held during the stage (its whole object moves with the gripper).
        code_source: where code comes from (an LLM, or given text); needed whenever a
            constraint becomes code.
        mode: ``"typed"``, ``"auto"`` (code only for rejected constraints) or ``"code"``.
        stage_number: the stage's 1-based number in its program (names the functions).
        code_tolerance: tolerance of every code term.
        grasp_reach: keep the grasp stage's typed reach term (see ``compile_stage``).
        home: the gripper pose at the episode start, for "returns to its initial position"
            (see ``compile_stage``).

    Raises:
        ConfigError: an unknown mode, or code is needed and ``code_source`` is None (the
            message carries the typed compiler's error).
        RelationError, GeometryError: from the typed compiler in ``"typed"`` mode, and
            GeometryError in every mode.
        SandboxError, LLMError: the code source could not supply usable code.
    """
    if mode not in MODES:
        raise ConfigError(f"unknown cost mode {mode!r}; valid modes: {', '.join(MODES)}")
    if stage_number < 1:
        raise ConfigError(f"stage_number must be >= 1, got {stage_number}")
    if mode == "typed":
        typed = compile_stage(stage, clouds, start_pose, grasped, grasp_reach=grasp_reach,
                              home=home)
        return FallbackStage(stage, typed.subgoal, typed.path, typed, (), (), mode)

    to_code: dict[int, CodeFunction] = {}  # _slot(kind, K) → function
    rejections: list[Rejection] = []
    for kind, group in ((ConstraintKind.SUBGOAL, stage.subgoals), (ConstraintKind.PATH, stage.paths)):
        for k, c in enumerate(group, start=1):
            name = function_name(stage_number, kind, k)
            key = _slot(kind, k)
            if mode == "code":
                to_code[key] = CodeFunction(name, c, "code mode")
                continue
            error = _typed_error(c, clouds, start_pose, grasped)
            if error is not None:
                log.info("typed compiler rejected %r; asking for cost code %s", c.description, name)
                to_code[key] = CodeFunction(name, c, error)
                rejections.append(Rejection(c, name, error))

    kept = dataclasses.replace(
        stage,
        subgoals=tuple(c for k, c in enumerate(stage.subgoals, 1) if _slot(ConstraintKind.SUBGOAL, k) not in to_code),
        paths=tuple(c for k, c in enumerate(stage.paths, 1) if _slot(ConstraintKind.PATH, k) not in to_code),
    )
    typed = compile_stage(kept, clouds, start_pose, grasped, grasp_reach=grasp_reach, home=home)
    if not to_code:
        return FallbackStage(stage, typed.subgoal, typed.path, typed, (), (), mode)
    if code_source is None:
        first = next(iter(to_code.values()))
        raise ConfigError(
            f"constraint {first.constraint.description!r} needs cost code ({first.reason}),"
            " but no code source was given; pass code_source (an LLM or given code) or fix the"
            " description"
        )

    robot = [r.part_ref for f in to_code.values() for r in f.constraint.refs if r.obj == ROBOT_OBJECT]
    request = CodeRequest(stage_number, stage, tuple(to_code.values()), code_clouds(clouds, start_pose, grasped, robot))
    session = code_source.cost_code(request)
    try:
        code_terms = {
            key: CodeTerm(
                name=f.constraint.description, function=f.name, session=session, tolerance=code_tolerance,
                kind=f.constraint.kind.value, constraint=f.constraint,
            )
            for key, f in to_code.items()
        }
    except BaseException:
        session.close()
        raise
    subgoal = _merge(stage.subgoals, ConstraintKind.SUBGOAL, typed.subgoal, code_terms,
                     reach=len(typed.subgoal) - len(kept.subgoals))
    path = _merge(stage.paths, ConstraintKind.PATH, typed.path, code_terms, reach=0)
    return FallbackStage(
        stage, subgoal, path, typed, tuple(code_terms.values()), tuple(rejections), mode,
        session=session, code=session.module.checked.source,
    )


def _slot(kind: ConstraintKind, k: int) -> int:
    """A unique key for the k-th (1-based) constraint of a kind."""
    return k if kind is ConstraintKind.SUBGOAL else -k


def _merge(
    group: Sequence[Constraint],
    kind: ConstraintKind,
    typed: Sequence[CostTerm],
    code: Mapping[int, CodeTerm],
    reach: int,
) -> tuple[CostTerm, ...]:
    """Typed and code terms back in the stage's order; ``reach`` leading typed terms first."""
    out: list[CostTerm] = list(typed[:reach])
    rest = iter(typed[reach:])
    for k, _ in enumerate(group, start=1):
        slot = _slot(kind, k)
        out.append(code[slot] if slot in code else next(rest))
    return tuple(out)


__all__ = [
    "CODE_TOLERANCE",
    "CodeFunction",
    "CodeRequest",
    "CodeSource",
    "CodeTerm",
    "FallbackStage",
    "Rejection",
    "StaticCodeSource",
    "code_clouds",
    "compile_stage_with_fallback",
    "function_name",
    "open_code_session",
    "robot_cloud",
]
