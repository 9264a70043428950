"""The language-model planner: task text and scene image in, :class:`TaskProgram` out.

:meth:`LLMPlanner.plan` asks the model for a constraint program — in the paper's text
format (parsed by :func:`geomanip.program.text.parse_program`, which tolerates Markdown) or,
with ``structured_output``, in the JSON form of the IR (``program_from_json``, schema
``program/schema.json`` sent as ``response_format``). Answers that do not parse or validate go
back to the model through the repair loop (:mod:`geomanip.llm.repair`).

**Acceptance.** A parsed program is checked (:func:`check_program` in typed mode, only
:func:`check_flows` in the code modes): every constraint maps to a typed relation, every flow
reads and every condition it asks is decided by the default predicates — against the
program's parts and, given ``scene=`` (the task's
:class:`~geomanip.perception.selection.LabelSelector`), the scene's objects. A failure goes
back to the model with the error.

**Degraded acceptance after the repair budget.** When the *last* allowed answer
(``repair_attempts``) still fails the check *only* because of constraints the typed compiler
cannot read (:class:`~geomanip.errors.RelationError`) or flows that cannot be read or decided
(:class:`~geomanip.errors.FlowError`), it is accepted with exactly those constraints dropped
and those flows replaced by "go to the next stage" (:func:`degrade_program`), provided every
move stage keeps at least one sub-goal constraint (a grasp stage keeps its target: only
constraints and flows are ever dropped). What was dropped, and why, is the result's
``dropped`` (:class:`Dropped`; ``program.dropped`` in an episode's result.json) and a
warning in the log. Still refused: an answer with no readable program
(:class:`~geomanip.errors.ProgramError`), a move stage left without a goal, a flow condition
naming something that is no part and no scene object, and — with ``strict`` (``LLMConfig.
strict_program``, ``--strict-program``) — everything the check refuses. A scripted or
deterministic model repeats its answer, so repair alone cannot help it; this lets the rest of
its program run.

The same planner asks the other questions of the paper's pipeline:

* :meth:`LLMPlanner.cost_code` — Python cost functions for a program (code mode); the code
  is extracted and statically checked (``geomanip.sandbox.check``), never run here;
* :meth:`LLMPlanner.select_mask` — which candidate mask shows a part (``image i, geometry``);
* :meth:`LLMPlanner.mask_code` — ``segment_object(mask)`` cutting the part out of a mask.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from geomanip.errors import GeomanipError, ProgramError, RelationError
from geomanip.llm.answers import (
    ExtractedCode,
    MaskChoice,
    code_blocks,
    extract_code,
    parse_mask_choice,
)
from geomanip.llm.client import LLMClient
from geomanip.llm.config import LLMConfig
from geomanip.llm.repair import Attempt, ask_until_valid
from geomanip.planning import prompts
from geomanip.program.ir import TaskProgram
from geomanip.sandbox.check import check_code
from geomanip.sandbox.module import CLOUD_API

if TYPE_CHECKING:
    from geomanip.perception.selection import LabelSelector

log = logging.getLogger(__name__)

COST_FUNCTION_PATTERN = r"stage_\d+_(subgoal|path)_constraint\d+"
"""Names of the cost functions code mode asks for."""

COST_CODE_PROVIDED: tuple[str, ...] = CLOUD_API
"""Functions the cost-code worker provides to model-written code."""


@dataclass(frozen=True)
class Dropped:
    """A part of the model's answer left out when the program was accepted degraded.

    Attributes:
        stage: 1-based stage number.
        kind: ``"sub-goal constraint"``, ``"path constraint"`` or ``"flow"``.
        text: the constraint's description, or the flow's condition (and note).
        error: why it could not be used (the RelationError / FlowError message).
    """

    stage: int
    kind: str
    text: str
    error: str

    def to_json(self) -> dict[str, Any]:
        """Plain data for result.json (``program.dropped``)."""
        return {"stage": self.stage, "kind": self.kind, "text": self.text, "error": self.error}


@dataclass(frozen=True)
class PlanResult:
    """A program and how it was obtained.

    Attributes:
        program: the accepted program.
        source: where it came from (``"llm"`` here).
        attempts: every question and answer of the repair loop, in order.
        dropped: what the last attempt's program lost to be accepted (empty unless the repair
            budget ran out on constraints / flows only; see the module docstring).
    """

    program: TaskProgram
    source: str
    attempts: tuple[Attempt, ...]
    dropped: tuple[Dropped, ...] = ()

    @property
    def answer(self) -> str:
        """The raw text of the accepted answer."""
        return self.attempts[-1].answer


@dataclass(frozen=True)
class CodeResult:
    """Model-written code that parsed and passed the static check (not run)."""

    code: ExtractedCode
    attempts: tuple[Attempt, ...]


@dataclass(frozen=True)
class MaskResult:
    """The chosen candidate mask and the geometry to take from it."""

    choice: MaskChoice
    attempts: tuple[Attempt, ...]


def program_schema() -> dict[str, Any]:
    """The program JSON schema as sent for structured output.

    The core schema (:func:`geomanip.program.jsonform.program_schema`) without its
    ``$schema`` / ``$id`` metadata, which chat endpoints do not need.
    """
    from geomanip.program.jsonform import program_schema as core_schema

    schema = dict(core_schema())
    schema.pop("$schema", None)
    schema.pop("$id", None)
    return schema


def structured_response_format(schema: dict[str, Any]) -> dict[str, Any]:
    """The ``response_format`` that asks for JSON following ``schema`` (strict mode)."""
    return {
        "type": "json_schema",
        "json_schema": {"name": "task_program", "schema": schema, "strict": True},
    }


def parse_text_answer(text: str, task: str | None = None) -> TaskProgram:
    """A program from an answer in the paper's text format, Markdown and prose tolerated."""
    from geomanip.program.markdown import extract_program

    return extract_program(text, task=task)


def parse_json_answer(text: str, task: str | None = None) -> TaskProgram:
    """A program from an answer holding the JSON form (bare, or in a fenced block)."""
    body = text.strip()
    fenced = [b for lang, b in code_blocks(body) if lang in ("", "json")]
    if fenced:
        body = fenced[0].strip()
    try:
        value = json.loads(body)
    except json.JSONDecodeError as exc:
        raise ProgramError(
            f"the answer is not valid JSON: {exc.msg}", exc.lineno, exc.colno,
            "one JSON object following the program schema",
        ) from None
    program = _program_from_json()(value)
    if task is not None and not program.task:
        program = dataclasses.replace(program, task=task)
    return program


def _program_from_json() -> Callable[[object], TaskProgram]:
    from geomanip.program.jsonform import program_from_json

    return program_from_json


def check_relations(program: TaskProgram) -> None:
    """Every constraint's description maps to a supported relation (else RelationError)."""
    from geomanip.constraints.relations import parse_relation

    for number, stage in enumerate(program.stages, start=1):
        for constraint in stage.constraints:
            try:
                parse_relation(constraint)
            except RelationError as exc:
                raise RelationError(f"stage {number} ({stage.name!r}): {exc}") from exc


def check_flows(
    program: TaskProgram, *, ask_model: bool = False, scene: LabelSelector | None = None
) -> None:
    """Every flow reads, and every condition a flow asks is decided by the default predicates
    (:mod:`geomanip.execution.predicates`) — or, with ``ask_model``, may be asked of a
    vision-language model. Else FlowError naming the stage, the condition and the supported
    predicates, which the repair loop sends back to the model.

    ``scene``: the scene's vocabulary; a condition may then name scene objects the program's
    stages do not ("the nail is hammered into the block"), as the episode perceives them."""
    from geomanip.execution.conditions import check_flow_conditions

    check_flow_conditions(program, _flow_registry(program, scene), ask_model=ask_model)


def _flow_registry(program: TaskProgram, scene: LabelSelector | None) -> Any:
    from geomanip.execution.conditions import PredicateRegistry
    from geomanip.execution.predicates import DefaultPredicates

    return PredicateRegistry(sources=(DefaultPredicates.for_program(program, scene),))


def check_program(program: TaskProgram, *, scene: LabelSelector | None = None) -> None:
    """:func:`check_relations` and :func:`check_flows`: what a typed-mode episode can run."""
    check_relations(program)
    check_flows(program, scene=scene)


def degrade_program(
    program: TaskProgram,
    *,
    relations: bool = True,
    scene: LabelSelector | None = None,
) -> tuple[TaskProgram, tuple[Dropped, ...]]:
    """``program`` without what a typed-mode episode cannot run, and what was left out.

    With ``relations``, every constraint whose description maps to no typed relation
    (RelationError) is dropped; then every flow that cannot be read, or whose condition no
    default predicate decides, becomes "go to the next stage" (no flow). A condition naming
    something that is no part and no scene object
    (:class:`~geomanip.execution.predicates.UnknownConditionPartError`) is a name error, not
    dropped.

    Raises:
        ProgramError: a move stage would lose its last sub-goal constraint (nothing would say
            where it goes).
        FlowError: a condition names an unknown part or object.
    """
    from geomanip.constraints.relations import parse_relation
    from geomanip.execution.flow import flow_condition, parse_flow
    from geomanip.execution.predicates import UnknownConditionPartError
    from geomanip.program.ir import StageKind

    dropped: list[Dropped] = []
    stages = []
    for number, st in enumerate(program.stages, start=1):
        if relations:
            keep: dict[str, list[Any]] = {"subgoals": [], "paths": []}
            for field_name, kind in (("subgoals", "sub-goal constraint"), ("paths", "path constraint")):
                for c in getattr(st, field_name):
                    try:
                        parse_relation(c)
                    except RelationError as exc:
                        dropped.append(Dropped(number, kind, c.description, str(exc)))
                    else:
                        keep[field_name].append(c)
            if st.kind is StageKind.MOVE and st.subgoals and not keep["subgoals"]:
                raise ProgramError(
                    f"stage {number} ({st.name!r}): none of its sub-goal constraints maps to a "
                    "supported relation, so the stage has no goal; the first error was: "
                    + next(d.error for d in dropped if d.stage == number and d.kind.startswith("sub"))
                )
            st = dataclasses.replace(st, subgoals=tuple(keep["subgoals"]), paths=tuple(keep["paths"]))
        stages.append(st)
    kept = dataclasses.replace(program, stages=tuple(stages))
    registry = _flow_registry(kept, scene)
    names = tuple(st.name for st in kept.stages)
    n = len(kept.stages)
    from geomanip.errors import FlowError

    for number, st in enumerate(kept.stages, start=1):
        if st.flow is None:
            continue
        error = ""
        try:
            flow = parse_flow(st.flow, stage=number, stage_count=n, stage_names=names)
            condition = flow_condition(flow)
            if condition is not None and not registry.can_decide(condition):
                error = registry.unknown_message(number, condition)
        except UnknownConditionPartError:
            raise
        except FlowError as exc:
            error = str(exc)
        if error:
            text = st.flow.condition + (f" ({st.flow.note})" if st.flow.note else "")
            dropped.append(Dropped(number, "flow", text, error))
            stages[number - 1] = dataclasses.replace(st, flow=None)
    return dataclasses.replace(program, stages=tuple(stages)), tuple(dropped)


def check_for_cost_mode(cost_mode: str) -> Callable[[TaskProgram], None] | None:
    """The program check of a cost mode: :func:`check_program` in ``"typed"`` mode (every
    description must be readable by the typed compiler and every flow decidable, else the
    model is asked to repair it); only :func:`check_flows` in ``"auto"`` / ``"code"`` mode,
    where a description the typed compiler cannot read becomes model-written cost code
    (:mod:`geomanip.constraints.code_terms`).

    Raises:
        ConfigError: an unknown mode (the valid ones listed).
    """
    from geomanip.constraints.code_terms import MODES
    from geomanip.errors import ConfigError

    if cost_mode not in MODES:
        raise ConfigError(f"unknown cost mode {cost_mode!r}; valid modes: {', '.join(MODES)}")
    return check_program if cost_mode == "typed" else check_flows


class LLMPlanner:
    """Plans with a language model behind an OpenAI-compatible endpoint.

    Args:
        client: the endpoint client.
        config: planner settings (``structured_output``, ``repair_attempts``,
            ``video_frames``); defaults to ``client.config``.
        run_dir: where attempt records are written (one sub-folder per question kind);
            None records nothing. Never point this into the source tree.
        check: a check of a parsed program that raises GeomanipError, whose message goes
            back to the model; by default :func:`check_program` (every description maps
            to a supported relation and every flow condition is decidable); None checks
            nothing beyond parsing.
        strict: refuse a program whose last allowed answer still has an unreadable
            constraint or an undecidable flow (no degraded acceptance, see the module
            docstring); None: ``config.strict_program``.
    """

    def __init__(
        self,
        client: LLMClient,
        config: LLMConfig | None = None,
        run_dir: str | Path | None = None,
        check: Callable[[TaskProgram], None] | None = check_program,
        strict: bool | None = None,
    ) -> None:
        self.client = client
        self.config = config or client.config
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.check = check
        self.strict = bool(self.config.strict_program) if strict is None else bool(strict)
        self._counter: dict[str, int] = {}

    def _check(self, program: TaskProgram, scene: LabelSelector | None) -> None:
        if self.check is None:
            return
        if self.check in (check_program, check_flows):
            self.check(program, scene=scene)
        else:
            self.check(program)

    def _degrade(
        self, program: TaskProgram, error: GeomanipError, scene: LabelSelector | None
    ) -> tuple[TaskProgram, tuple[Dropped, ...]] | None:
        """The program with the unusable constraints / flows left out, when ``error`` is
        only of those kinds and the rest passes the check; else None (refuse)."""
        from geomanip.errors import FlowError
        from geomanip.execution.predicates import UnknownConditionPartError

        if self.strict or self.check not in (check_program, check_flows):
            return None
        if not isinstance(error, (RelationError, FlowError)) or isinstance(
                error.__cause__, UnknownConditionPartError):
            return None
        try:
            degraded, dropped = degrade_program(
                program, relations=self.check is check_program, scene=scene)
            self._check(degraded, scene)
        except GeomanipError as exc:
            log.info("the program cannot be accepted degraded: %s", exc)
            return None
        return (degraded, dropped) if dropped else None

    def _dir(self, kind: str) -> Path | None:
        if self.run_dir is None:
            return None
        n = self._counter.get(kind, 0) + 1
        self._counter[kind] = n
        return self.run_dir / f"{kind}_{n:03d}"

    def plan(
        self,
        task: str,
        image: NDArray[Any] | None = None,
        *,
        video: Any = None,
        scene: LabelSelector | None = None,
    ) -> PlanResult:
        """Ask for the program of ``task`` given the current image (and/or a video).

        ``scene``: the scene's vocabulary, so flow conditions may name scene objects that
        no stage names (:class:`~geomanip.execution.predicates.DefaultPredicates`).

        When the last allowed answer fails only on constraints no typed relation reads or
        flows no predicate decides, it is accepted with those left out (``dropped`` of the
        result; not with ``strict``).

        Raises:
            LLMError: the endpoint failed, or no answer was usable after the repair attempts.
        """
        structured = self.config.structured_output
        schema = program_schema() if structured else None
        messages = prompts.planner_messages(
            task, image, video=video, video_frames=self.config.video_frames,
            structured=structured, schema=schema,
        )
        parse = parse_json_answer if structured else parse_text_answer

        allowed = self.config.repair_attempts
        asked = 0
        dropped: list[tuple[Dropped, ...]] = []

        def validate(answer: str) -> TaskProgram:
            nonlocal asked
            asked += 1
            program = parse(answer, task.strip())
            if not program.stages:
                raise ProgramError("the program has no stages; write at least one stage")
            try:
                self._check(program, scene)
            except GeomanipError as exc:
                degraded = self._degrade(program, exc, scene) if asked >= allowed else None
                if degraded is None:
                    raise
                program, lost = degraded
                dropped.append(lost)
                log.warning(
                    "plan: the last allowed answer (%d of %d) still failed (%s); accepted "
                    "without %d part(s) it could not use: %s", asked, allowed, exc, len(lost),
                    "; ".join(f"stage {d.stage} {d.kind} '{d.text}'" for d in lost))
            return program

        result = ask_until_valid(
            self.client, messages, validate,
            max_attempts=allowed, run_dir=self._dir("plan"), label="plan",
            response_format=structured_response_format(schema) if schema is not None else None,
        )
        return PlanResult(program=result.value, source="llm", attempts=result.attempts,
                          dropped=dropped[-1] if dropped else ())

    def cost_code(
        self, task: str, program_text: str, image: NDArray[Any] | None = None
    ) -> CodeResult:
        """Ask for the Python cost functions of a program (the paper's code mode).

        The answer must define at least one ``stage_i_subgoal_constraintK`` or
        ``stage_i_path_constraintK`` and pass the sandbox's static check; it is not run.
        """
        messages = prompts.cost_code_messages(task, program_text, image)

        def validate(answer: str) -> ExtractedCode:
            code = extract_code(answer, required_pattern=COST_FUNCTION_PATTERN)
            _static_check(code.source, COST_CODE_PROVIDED)
            return code

        result = ask_until_valid(
            self.client, messages, validate, max_attempts=self.config.repair_attempts,
            run_dir=self._dir("cost_code"), label="cost_code",
        )
        return CodeResult(code=result.value, attempts=result.attempts)

    def select_mask(
        self,
        part: str,
        obj: str,
        image: NDArray[Any],
        masks: Sequence[NDArray[np.bool_]],
    ) -> MaskResult:
        """Ask which of ``masks`` shows ``part`` of ``obj``; answer ``image i, geometry``."""
        messages = prompts.mask_selection_messages(part, obj, image, masks)
        n = len(masks)
        result = ask_until_valid(
            self.client, messages, lambda a: parse_mask_choice(a, n),
            max_attempts=self.config.repair_attempts, run_dir=self._dir("mask_select"),
            label="mask_select",
        )
        return MaskResult(choice=result.value, attempts=result.attempts)

    def mask_code(
        self,
        part: str,
        obj: str,
        index: int,
        geometry: str,
        mask: NDArray[np.bool_] | None = None,
    ) -> CodeResult:
        """Ask for ``segment_object(mask)`` that keeps ``geometry`` of ``part`` of ``obj``."""
        messages = prompts.mask_code_messages(part, obj, index, geometry, mask)

        def validate(answer: str) -> ExtractedCode:
            code = extract_code(answer, required=("segment_object",))
            _static_check(code.source, ())
            return code

        result = ask_until_valid(
            self.client, messages, validate, max_attempts=self.config.repair_attempts,
            run_dir=self._dir("mask_code"), label="mask_code",
        )
        return CodeResult(code=result.value, attempts=result.attempts)


def _static_check(source: str, provided: Sequence[str]) -> None:
    """The sandbox's static allow-list check (raises SandboxError listing what it refused)."""
    check_code(source, provided=provided)
