"""The executor's compiler with model-written cost code where the typed compiler cannot read.

:class:`CodeFallbackCompiler` is a ``compile_fn`` for
:class:`~geomanip.execution.executor.StageExecutor`: called as
``compile_fn(stage, clouds, start_pose, grasped)`` it returns a
:class:`~geomanip.constraints.code_terms.FallbackStage` (``.subgoal``, ``.path``: cost terms,
the code terms among them proxies of a sandbox worker). The mode is that of
:func:`~geomanip.constraints.code_terms.compile_stage_with_fallback`:

* ``"typed"`` — the typed compiler alone (no code, no worker);
* ``"auto"`` — a constraint whose description the typed compiler rejects (RelationError)
  becomes a code term; the others stay typed;
* ``"code"`` — every described constraint becomes a code term.

**Stage numbers.** Function names carry the stage's number in its program
(``stage_2_subgoal_constraint1``); the executor passes the :class:`Stage` only, so the
compiler is built for one program and finds the stage in it (by identity, else by equality).

**Worker lifetime.** One sandbox session per compiled stage. The previous stage's session is
closed when the next stage compiles (the executor uses a compilation's terms only until it has
solved them, before anything else is compiled), and :meth:`CodeFallbackCompiler.close` closes
the last one at the end of the episode. The compiler is also a context manager.

**One question per stage.** A stage compiled again (a replan re-solves the same stage on new
clouds) reuses the code accepted the first time: the code is loaded into a fresh session with
the new clouds and checked at the new stage-start pose; only if that check fails is the code
source asked again.

**Names the model wrote.** Clouds are served under their canonical keys ("the body of the red
hoop"), and the prompt lists those; but a model writes ``get_point_cloud("the red hoop", -1)``.
Every string literal of the code is mapped to the served part it means
(:func:`geomanip.perception.cloud_names.resolve_cloud_name`: normal form, the part the name
reads as, robot words, and — with the scene's
:class:`~geomanip.perception.selection.LabelSelector` — the same mapping onto the scene as
perception makes), and that part's cloud is also served under the exact string written
(:class:`NamedClouds`; moving parts stay moving). The aliases are recorded.

**Record.** :attr:`CodeFallbackCompiler.records` lists every constraint that ran as code:
stage, function, description, why (the typed compiler's message, or "code mode"), how many
times it was compiled and how many answers were asked for; :attr:`CodeFallbackCompiler.aliases`
the names served for what the model wrote; :meth:`~CodeFallbackCompiler.to_json` is what an
episode's result keeps under ``"cost_code"``.

:func:`run_code_mode_episode` runs a MetaWorld episode with such a compiler and returns a
:class:`CodeEpisodeResult` (the episode's result plus that record).
"""

from __future__ import annotations

import dataclasses
import inspect
import logging
from collections.abc import Mapping, MutableMapping, Sequence
from dataclasses import dataclass, field
from types import TracebackType
from typing import TYPE_CHECKING, Any, cast

from geomanip.constraints.code_terms import (
    CODE_TOLERANCE,
    MODES,
    CodeRequest,
    CodeSource,
    FallbackStage,
    Mode,
    compile_stage_with_fallback,
    open_code_session,
)
from geomanip.errors import ConfigError, GeomanipError, SandboxError
from geomanip.execution.episode import EpisodeResult
from geomanip.geometry.clouds import PartClouds
from geomanip.geometry.pose import Pose
from geomanip.perception.cloud_names import cloud_aliases
from geomanip.program.ir import ConstraintKind, PartRef, Stage, TaskProgram
from geomanip.program.refs import parse_part
from geomanip.sandbox import CostCodeSession, Limits
from geomanip.sandbox.module import CloudData

if TYPE_CHECKING:
    from geomanip.perception.selection import LabelSelector

if TYPE_CHECKING:
    from geomanip.execution.episode import EpisodeConfig

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class NamedClouds(CloudData):
    """Clouds that, once the code is known, are also served under the names it writes.

    :class:`~geomanip.sandbox.CostCodeSession` calls :meth:`for_code` with the code before it
    ships the clouds; the result is plain :class:`CloudData` with one more entry per alias
    (the aliased part's arrays; moving when the part moves).

    Attributes:
        selector: the scene's vocabulary for the mapping (None: text rules only).
        record: where the aliases made are written (alias → served key).
    """

    selector: LabelSelector | None = field(default=None, compare=False)
    record: MutableMapping[str, str] = field(default_factory=dict, compare=False)

    @classmethod
    def of(cls, clouds: CloudData, selector: LabelSelector | None,
           record: MutableMapping[str, str]) -> NamedClouds:
        return cls(clouds.clouds, clouds.moving, clouds.R0, clouds.t0, selector=selector, record=record)

    def served_parts(self) -> list[PartRef]:
        """The served keys read back as parts (keys that are not part texts are skipped)."""
        out = []
        for key in self.clouds:
            try:
                out.append(parse_part(key))
            except GeomanipError:
                continue
        return [p for p in out if p.key in self.clouds]

    def for_code(self, code: str) -> CloudData:
        """Plain clouds with an entry for every name ``code`` writes that means a served part."""
        aliases = cloud_aliases(code, self.served_parts(), self.selector)
        data = {k: dict(v) for k, v in self.clouds.items()}
        moving = set(self.moving)
        for alias, part in aliases.items():
            data[alias] = dict(self.clouds[part.key])
            if part.key in self.moving:
                moving.add(alias)
            self.record[alias] = part.key
        return CloudData(data, frozenset(moving), self.R0, self.t0)


@dataclass
class CodeConstraintRecord:
    """One constraint that ran as model-written code.

    Attributes:
        stage: the stage's 1-based number.
        function: e.g. ``"stage_2_subgoal_constraint1"``.
        kind: ``"sub-goal"`` or ``"path"``.
        description: the constraint's description.
        reason: the typed compiler's error, or ``"code mode"``.
        compiles: how often the stage was compiled with this function (1 + replans).
        answers: answers the code source was asked for, over all compiles (0 for code that
            was reused or given as text).
    """

    stage: int
    function: str
    kind: str
    description: str
    reason: str
    compiles: int = 0
    answers: int = 0

    def to_json(self) -> dict[str, Any]:
        """Plain JSON."""
        return dataclasses.asdict(self)


class _ReusingSource:
    """A :class:`CodeSource` that tries the stage's previously accepted code first, and serves
    the clouds also under the names the code writes (:class:`NamedClouds`)."""

    def __init__(self, inner: CodeSource, code: str | None, limits: Limits | None,
                 selector: LabelSelector | None = None,
                 aliases: MutableMapping[str, str] | None = None) -> None:
        self.inner = inner
        self.code = code
        self.limits = limits
        self.selector = selector
        self.aliases: MutableMapping[str, str] = aliases if aliases is not None else {}
        self.asked = False

    def cost_code(self, request: CodeRequest) -> CostCodeSession:
        if not isinstance(request.clouds, NamedClouds):
            request = dataclasses.replace(
                request, clouds=NamedClouds.of(request.clouds, self.selector, self.aliases))
        if self.code is not None:
            try:
                return open_code_session(self.code, request, self.limits)
            except SandboxError as exc:
                log.info("stage %d: the accepted cost code fails on the new clouds (%s); asking again",
                         request.stage_number, exc)
        self.asked = True
        return self.inner.cost_code(request)


class CodeFallbackCompiler:
    """``compile_fn`` of a :class:`~geomanip.execution.executor.StageExecutor` that writes
    rejected (``"auto"``) or all (``"code"``) constraints as model-written cost code.

    Args:
        program: the episode's program (its stage numbers name the cost functions).
        code_source: where cost code comes from (an
            :class:`~geomanip.planning.code_mode.LLMCodeSource`, or given text); may be None
            in ``"typed"`` mode, and in ``"auto"`` mode when nothing is rejected.
        mode: ``"typed"``, ``"auto"`` or ``"code"``.
        code_tolerance: tolerance of every code term (the cost's units, typically metres).
        grasp_reach: keep a grasp stage's typed reach term.
        limits: sandbox limits used when the accepted code is reloaded for a replan.
        selector: the scene's vocabulary, to map the names the code writes onto the served
            parts as perception would (None: text rules only).

    Raises:
        ConfigError: an unknown mode (the valid ones listed), or ``"code"`` mode without a
            code source.
    """

    def __init__(
        self,
        program: TaskProgram,
        code_source: CodeSource | None,
        mode: str = "auto",
        *,
        code_tolerance: float = CODE_TOLERANCE,
        grasp_reach: bool = True,
        limits: Limits | None = None,
        selector: LabelSelector | None = None,
    ) -> None:
        if mode not in MODES:
            raise ConfigError(f"unknown cost mode {mode!r}; valid modes: {', '.join(MODES)}")
        if mode == "code" and code_source is None:
            raise ConfigError("cost mode 'code' needs a code source (an LLM endpoint or given code)")
        self.program = program
        self.code_source = code_source
        self.mode: Mode = cast(Mode, mode)
        self.code_tolerance = code_tolerance
        self.grasp_reach = grasp_reach
        self.limits = limits
        self.selector = selector
        self.aliases: dict[str, str] = {}
        self.compiles = 0
        self._current: FallbackStage | None = None
        self._code: dict[int, str] = {}
        self._records: dict[str, CodeConstraintRecord] = {}

    # ------------------------------------------------------------------ stage numbers
    def stage_number(self, stage: Stage) -> int:
        """The 1-based number of ``stage`` in the program (the same object, else the first
        equal stage).

        Raises:
            ConfigError: the stage is not one of the program's (the message lists them).
        """
        for number, candidate in enumerate(self.program.stages, start=1):
            if candidate is stage:
                return number
        for number, candidate in enumerate(self.program.stages, start=1):
            if candidate == stage:
                return number
        names = ", ".join(f"{i} {s.name!r}" for i, s in enumerate(self.program.stages, start=1))
        raise ConfigError(
            f"stage {stage.name!r} is not a stage of the compiler's program; its stages: {names}"
        )

    # ------------------------------------------------------------------ compiling
    def __call__(
        self, stage: Stage, clouds: PartClouds, start_pose: Pose, grasped: PartRef | None,
        home: Pose | None = None,
    ) -> FallbackStage:
        """Compile ``stage`` (the executor's ``compile_fn``); closes the previous stage's
        worker first. ``home``: the gripper pose at the episode start (where "the gripper
        returns to its initial position" goes; default the stage start).

        Raises:
            RelationError, GeometryError: from the typed compiler (RelationError only in
                ``"typed"`` mode).
            ConfigError: code is needed but no code source was given.
            SandboxError, LLMError: no usable cost code.
        """
        self.close()
        number = self.stage_number(stage)
        source = None
        if self.code_source is not None:
            source = _ReusingSource(self.code_source, self._code.get(number), self.limits,
                                    self.selector, self.aliases)
        compiled = compile_stage_with_fallback(
            stage, clouds, start_pose, grasped, code_source=source, mode=self.mode,
            stage_number=number, code_tolerance=self.code_tolerance, grasp_reach=self.grasp_reach,
            home=home,
        )
        self.compiles += 1
        self._current = compiled
        if compiled.code_terms:
            self._code[number] = compiled.code
            answers = 0
            if source is not None and source.asked:
                answers = len(getattr(self.code_source, "last_attempts", ()))
            reasons = {r.function: r.error for r in compiled.rejected}
            for i, term in enumerate(compiled.code_terms):
                rec = self._records.get(term.function)
                if rec is None:
                    c = term.constraint
                    rec = CodeConstraintRecord(
                        stage=number, function=term.function,
                        kind=c.kind.value if c is not None else ConstraintKind.SUBGOAL.value,
                        description=term.name, reason=reasons.get(term.function, "code mode"),
                    )
                    self._records[term.function] = rec
                rec.compiles += 1
                if i == 0:
                    rec.answers += answers  # one answer serves every function of the stage
            log.info("stage %d: %d constraint(s) as cost code: %s", number, len(compiled.code_terms),
                     ", ".join(t.function for t in compiled.code_terms))
        return compiled

    # ------------------------------------------------------------------ lifetime
    @property
    def current(self) -> FallbackStage | None:
        """The last compilation, while its worker is open."""
        return self._current

    def close(self) -> None:
        """Close the last compiled stage's worker (idempotent)."""
        if self._current is not None:
            self._current.close()
            self._current = None

    def __enter__(self) -> CodeFallbackCompiler:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    # ------------------------------------------------------------------ record
    @property
    def records(self) -> list[CodeConstraintRecord]:
        """The constraints that ran as code, in the order first compiled."""
        return list(self._records.values())

    def to_json(self) -> dict[str, Any]:
        """``{"mode", "compiles", "constraints": [...], "cloud_aliases": {...}}`` for an
        episode's result (``cloud_aliases``: name written in the code → served key)."""
        return {"mode": self.mode, "compiles": self.compiles,
                "constraints": [r.to_json() for r in self.records],
                "cloud_aliases": dict(self.aliases)}


def code_fallback_compiler(
    program: TaskProgram, code_source: CodeSource | None, mode: str = "auto", **kwargs: Any
) -> CodeFallbackCompiler:
    """A :class:`CodeFallbackCompiler` for ``program`` (keyword arguments passed on)."""
    return CodeFallbackCompiler(program, code_source, mode, **kwargs)


# --------------------------------------------------------------------------- episodes


@dataclass
class CodeEpisodeResult(EpisodeResult):
    """An episode's result with the record of its cost code.

    Attributes:
        cost_code: :meth:`CodeFallbackCompiler.to_json` of the episode's compiler.
    """

    cost_code: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def of(cls, result: EpisodeResult, cost_code: dict[str, Any]) -> CodeEpisodeResult:
        """``result`` with ``cost_code`` added."""
        values = {f.name: getattr(result, f.name) for f in dataclasses.fields(result) if f.init}
        values.pop("cost_code", None)
        return cls(**values, cost_code=cost_code)

    @property
    def code_constraints(self) -> list[str]:
        """Functions that ran as code."""
        return [str(c["function"]) for c in self.cost_code.get("constraints", [])]

    def to_json(self) -> dict[str, Any]:
        """The episode's result.json plus ``"cost_code"``."""
        doc = super().to_json()
        doc["cost_code"] = self.cost_code
        return doc

    def bench_row(self) -> dict[str, Any]:
        """The episode's bench row plus the cost mode and the functions that ran as code."""
        row = super().bench_row()
        row["cost_mode"] = self.cost_code.get("mode", "typed")
        row["code_constraints"] = self.code_constraints
        return row


def episode_takes_compile_fn() -> bool:
    """Whether :func:`~geomanip.execution.episode.run_metaworld_episode` accepts ``compile_fn``
    (it does; kept for tests that were written before it did)."""
    from geomanip.execution.episode import run_metaworld_episode

    return "compile_fn" in inspect.signature(run_metaworld_episode).parameters


def run_code_mode_episode(
    config: EpisodeConfig,
    *,
    program: TaskProgram,
    code_source: CodeSource | None,
    mode: str = "auto",
    program_text: str | None = None,
    program_source: str | None = None,
    env: Any | None = None,
    program_dropped: Sequence[Mapping[str, Any]] = (),
) -> CodeEpisodeResult:
    """Run one MetaWorld episode of ``program`` with a :class:`CodeFallbackCompiler`.

    The compiler's workers are closed when the episode ends, however it ends.

    Raises:
        ConfigError: a bad mode.
        Whatever :func:`~geomanip.execution.episode.run_metaworld_episode` raises.
    """
    from geomanip.envs.metaworld_scene import metaworld_vocabulary
    from geomanip.execution.episode import run_metaworld_episode
    from geomanip.perception.selection import LabelSelector

    selector = LabelSelector.from_vocabulary(metaworld_vocabulary(config.task))
    compiler = code_fallback_compiler(program, code_source, mode, selector=selector)
    try:
        result = run_metaworld_episode(
            config, program=program, program_text=program_text, program_source=program_source,
            env=env, compile_fn=compiler, program_dropped=program_dropped,
        )
    finally:
        compiler.close()
    return CodeEpisodeResult.of(result, compiler.to_json())


__all__ = [
    "NamedClouds",
    "CodeConstraintRecord",
    "CodeEpisodeResult",
    "CodeFallbackCompiler",
    "code_fallback_compiler",
    "episode_takes_compile_fn",
    "run_code_mode_episode",
]
