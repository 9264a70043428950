"""The language-model planner: task text and scene image in, :class:`TaskProgram` out.

:meth:`LLMPlanner.plan` asks the model for a constraint program — in the paper's text
format (parsed by :func:`geomanip.program.text.parse_program`, which tolerates Markdown) or,
with ``structured_output``, in the JSON form of the IR (``program_from_json``, schema
``program/schema.json`` sent as ``response_format``). Answers that do not parse or validate go
back to the model through the repair loop (:mod:`geomanip.llm.repair`).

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
from typing import Any

import numpy as np
from numpy.typing import NDArray

from geomanip.errors import ProgramError, RelationError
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

log = logging.getLogger(__name__)

COST_FUNCTION_PATTERN = r"stage_\d+_(subgoal|path)_constraint\d+"
"""Names of the cost functions code mode asks for."""

COST_CODE_PROVIDED: tuple[str, ...] = CLOUD_API
"""Functions the cost-code worker provides to model-written code."""


@dataclass(frozen=True)
class PlanResult:
    """A program and how it was obtained.

    Attributes:
        program: the accepted program.
        source: where it came from (``"llm"`` here).
        attempts: every question and answer of the repair loop, in order.
    """

    program: TaskProgram
    source: str
    attempts: tuple[Attempt, ...]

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


def check_flows(program: TaskProgram, *, ask_model: bool = False) -> None:
    """Every flow reads, and every condition a flow asks is decided by the default predicates
    (:mod:`geomanip.execution.predicates`) — or, with ``ask_model``, may be asked of a
    vision-language model. Else FlowError naming the stage, the condition and the supported
    predicates, which the repair loop sends back to the model."""
    from geomanip.execution.conditions import PredicateRegistry, check_flow_conditions
    from geomanip.execution.predicates import DefaultPredicates

    registry = PredicateRegistry(sources=(DefaultPredicates.for_program(program),))
    check_flow_conditions(program, registry, ask_model=ask_model)


def check_program(program: TaskProgram) -> None:
    """:func:`check_relations` and :func:`check_flows`: what a typed-mode episode can run."""
    check_relations(program)
    check_flows(program)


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
    """

    def __init__(
        self,
        client: LLMClient,
        config: LLMConfig | None = None,
        run_dir: str | Path | None = None,
        check: Callable[[TaskProgram], None] | None = check_program,
    ) -> None:
        self.client = client
        self.config = config or client.config
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.check = check
        self._counter: dict[str, int] = {}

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
    ) -> PlanResult:
        """Ask for the program of ``task`` given the current image (and/or a video).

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

        def validate(answer: str) -> TaskProgram:
            program = parse(answer, task.strip())
            if not program.stages:
                raise ProgramError("the program has no stages; write at least one stage")
            if self.check is not None:
                self.check(program)
            return program

        result = ask_until_valid(
            self.client, messages, validate,
            max_attempts=self.config.repair_attempts, run_dir=self._dir("plan"), label="plan",
            response_format=structured_response_format(schema) if schema is not None else None,
        )
        return PlanResult(program=result.value, source="llm", attempts=result.attempts)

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
