"""Conditions a flow constraint asks about after a stage: "the cup is filled with water".

The stage machine needs one answer per question: does ``condition_text`` hold now? A
:class:`Condition` answers it from a :class:`ConditionContext` — the stage that asked, how often
it has run, and what the executor saw at the stage's end (its last observation and any plain
state it chose to pass, e.g. the current part clouds).

Implementations here:

* :class:`PredicateRegistry` — a geometric predicate per condition text (exact, normalised
  match), then any number of :class:`PredicateSource` s that read a text into a predicate (the
  default set, :class:`geomanip.execution.predicates.DefaultPredicates`); unknown texts raise
  :class:`~geomanip.errors.FlowError` listing the known ones and the supported forms.
* :class:`AskWhenUndecided` — the registry first; a text it cannot read goes to a
  vision-language model's :class:`YesNoQuestion` when one is configured.
* :func:`check_flow_conditions` — the planning-time check: every condition a program's flows
  ask must be decidable (by a predicate, or by a configured model), else FlowError naming the
  condition and the supported predicates, so a repair loop can ask again.
* :func:`cost_below` — builds a predicate "the condition holds when every cost term is below
  tolerance" from the cost terms of a relation evaluated at the current gripper pose.
* :class:`ScriptedCondition` — answers from a fixed script per text (replaying a recorded
  run; deterministic tests of the stage machine).
* :class:`YesNoQuestion` — the paper's reading (appendix, chapter 3): ask a vision-language
  model "Is it true that …? Answer 'yes' or 'no'." with the current image. The model call is
  passed in (``ask(question, observation) -> answer text``), so this module needs no client.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from geomanip.constraints.term import CostTerm
from geomanip.envs.base import Observation
from geomanip.errors import FlowError
from geomanip.program.ir import TaskProgram

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class ConditionContext:
    """What a condition may look at when a stage's flow asks it.

    Attributes:
        stage: 1-based stage whose flow constraint asks.
        iteration: that execution's iteration (``geomanip.execution.stage_machine``: 1 on the
            first execution, counting up within the stage's innermost loop).
        observation: the executor's observation at the end of the stage, if it gave one (a
            vision-language condition asks its question about this image).
        state: plain values the executor chose to pass (e.g. ``"clouds"``: PartClouds,
            ``"x"``: the gripper decision vector); read-only by convention.
    """

    stage: int
    iteration: int
    observation: Observation | None = None
    state: Mapping[str, object] = field(default_factory=dict)


@runtime_checkable
class Condition(Protocol):
    """Decides whether a flow condition holds now."""

    def evaluate(self, condition_text: str, context: ConditionContext) -> bool:
        """True when ``condition_text`` holds in ``context``.

        Raises:
            FlowError: the condition cannot be decided (unknown text, unusable answer).
        """
        ...


def normalise_condition(text: str) -> str:
    """Lower case, single spaces, no surrounding quotes or final full stop."""
    t = " ".join(text.strip().lower().split()).strip("\"'“”‘’ ")
    return t.rstrip(".").strip()


Predicate = Callable[[ConditionContext], bool]
"""A geometric test of the current state."""


@runtime_checkable
class PredicateSource(Protocol):
    """Reads a condition text into a predicate (e.g. the default predicate set)."""

    @property
    def forms(self) -> tuple[str, ...]:
        """The phrasings it reads, for error messages."""
        ...

    def lookup(self, condition_text: str) -> Predicate | None:
        """The predicate for ``condition_text``, or None when it does not read it.

        Raises:
            FlowError: it reads the text but the text is wrong (e.g. names no known part).
        """
        ...


class PredicateRegistry:
    """Answers each condition text with the predicate registered for it, else the first of its
    ``sources`` that reads it.

    Texts are matched after :func:`normalise_condition`, so "The cup is filled." and "the cup
    is filled" are one key.
    """

    def __init__(
        self,
        predicates: Mapping[str, Predicate] | None = None,
        sources: Sequence[PredicateSource] = (),
    ) -> None:
        self._predicates: dict[str, Predicate] = {}
        self.sources = tuple(sources)
        for text, predicate in (predicates or {}).items():
            self.register(text, predicate)

    def lookup(self, condition_text: str) -> Predicate | None:
        """The predicate that decides ``condition_text``, or None (FlowError from a source that
        reads the text but finds it wrong)."""
        key = normalise_condition(condition_text)
        predicate = self._predicates.get(key)
        if predicate is not None:
            return predicate
        for source in self.sources:
            found = source.lookup(key)
            if found is not None:
                return found
        return None

    def can_decide(self, condition_text: str) -> bool:
        """Whether some predicate decides ``condition_text`` (FlowError as :meth:`lookup`)."""
        return self.lookup(condition_text) is not None

    @property
    def forms(self) -> tuple[str, ...]:
        """The supported phrasings of every source, in order."""
        return tuple(f for source in self.sources for f in source.forms)

    def unknown_message(self, stage: int, condition_text: str) -> str:
        """Why ``condition_text`` cannot be decided, with what can."""
        key = normalise_condition(condition_text)
        known = ", ".join(f"'{k}'" for k in self.known)
        forms = "; ".join(self.forms)
        listed = " and ".join(
            x for x in (f"known conditions are: {known}" if known else "",
                        f"supported predicates: {forms}" if forms else "") if x
        ) or "known conditions are: (none registered)"
        return f"stage {stage}: no predicate for condition '{key}'; {listed}"

    def register(self, condition_text: str, predicate: Predicate) -> None:
        """Add ``predicate`` for ``condition_text``; a text may be registered once."""
        key = normalise_condition(condition_text)
        if not key:
            raise FlowError("a condition text must not be empty")
        if key in self._predicates:
            raise FlowError(f"condition '{key}' is already registered")
        self._predicates[key] = predicate

    @property
    def known(self) -> tuple[str, ...]:
        """The registered condition texts, sorted."""
        return tuple(sorted(self._predicates))

    def evaluate(self, condition_text: str, context: ConditionContext) -> bool:
        predicate = self.lookup(condition_text)
        if predicate is None:
            raise FlowError(self.unknown_message(context.stage, condition_text))
        return bool(predicate(context))


@dataclass(frozen=True)
class AskWhenUndecided:
    """The registry decides what it can; any other condition is asked of a vision-language
    model (``question``) when there is one, and is a FlowError otherwise."""

    registry: PredicateRegistry
    question: YesNoQuestion | None = None

    def can_decide(self, condition_text: str) -> bool:
        return self.question is not None or self.registry.can_decide(condition_text)

    def evaluate(self, condition_text: str, context: ConditionContext) -> bool:
        predicate = self.registry.lookup(condition_text)
        if predicate is not None:
            return bool(predicate(context))
        if self.question is None:
            raise FlowError(
                self.registry.unknown_message(context.stage, condition_text)
                + "; and no vision-language model is configured to ask"
            )
        return self.question.evaluate(condition_text, context)


def check_flow_conditions(
    program: TaskProgram,
    registry: PredicateRegistry,
    *,
    ask_model: bool = False,
) -> None:
    """Planning-time check: every flow of ``program`` reads, and every condition its flows ask
    is decidable — by a predicate of ``registry``, or (``ask_model``) by a vision-language
    model's yes/no question.

    Raises:
        FlowError: an unreadable flow (the accepted forms listed), or a condition nothing can
            decide (naming the stage, the condition and the supported predicates, and what
            to write instead).
    """
    from geomanip.execution.flow import flow_conditions

    for stage, condition in flow_conditions(program):
        try:
            ok = registry.can_decide(condition)
        except FlowError as exc:
            raise FlowError(f"stage {stage}: flow condition '{condition}': {exc}") from exc
        if ok or ask_model:
            continue
        raise FlowError(
            registry.unknown_message(stage, condition)
            + ". No vision-language model is configured to ask about it, so rewrite the "
            "condition as one of the supported predicates, or use a flow without a condition "
            "(e.g. 'repeat this stage 3 times', 'go to stage K', or none)"
        )


def cost_below(
    build: Callable[[ConditionContext], tuple[Sequence[CostTerm], NDArray[np.float64]]],
    tolerance: float,
) -> Predicate:
    """A predicate that holds when every cost term is at most ``tolerance`` at the current pose.

    ``build(context)`` returns the cost terms of the relation that defines the condition
    (compiled against the current part clouds) and the decision vector ``x`` (shape (6,)) of
    the current gripper pose. The predicate is ``max_i c_i(x) ≤ tolerance``; since each cost is
    0 exactly when its constraint holds, ``tolerance`` is the slack in the terms' own units.
    """
    if not np.isfinite(tolerance) or tolerance < 0:
        raise FlowError(f"tolerance must be a finite number ≥ 0, got {tolerance}")

    def predicate(context: ConditionContext) -> bool:
        terms, x = build(context)
        if not terms:
            raise FlowError(f"stage {context.stage}: a cost condition needs at least one cost term")
        x_arr = np.asarray(x, dtype=np.float64)
        costs = [float(term.value(x_arr.copy())) for term in terms]
        if not all(np.isfinite(c) for c in costs):
            raise FlowError(
                f"stage {context.stage}: a cost condition got a non-finite cost "
                f"({', '.join(f'{t.name}={c}' for t, c in zip(terms, costs, strict=True))})"
            )
        return max(costs) <= tolerance

    return predicate


class ScriptedCondition:
    """Answers each condition text from its own script of answers, in order.

    ``ScriptedCondition({"the cup is filled": [False, False, True]})`` answers "no" twice, then
    "yes". Running past a script's end, or asking an unscripted text, raises FlowError.
    """

    def __init__(self, answers: Mapping[str, Sequence[bool]]) -> None:
        self._answers = {
            normalise_condition(k): tuple(bool(a) for a in v) for k, v in answers.items()
        }
        self._asked: dict[str, int] = dict.fromkeys(self._answers, 0)

    def asked(self, condition_text: str) -> int:
        """How many times ``condition_text`` has been asked so far."""
        return self._asked.get(normalise_condition(condition_text), 0)

    def evaluate(self, condition_text: str, context: ConditionContext) -> bool:
        key = normalise_condition(condition_text)
        if key not in self._answers:
            known = ", ".join(f"'{k}'" for k in sorted(self._answers)) or "(none)"
            raise FlowError(
                f"stage {context.stage}: condition '{key}' is not scripted; scripted conditions "
                f"are: {known}"
            )
        n = self._asked[key]
        script = self._answers[key]
        if n >= len(script):
            raise FlowError(
                f"stage {context.stage}: condition '{key}' was asked {n + 1} times but its "
                f"script has only {len(script)} answers"
            )
        self._asked[key] = n + 1
        return script[n]


_YES = re.compile(r"^\W*(yes|true|y)\b", re.IGNORECASE)
_NO = re.compile(r"^\W*(no|false|n)\b", re.IGNORECASE)


def yes_no_question(condition_text: str) -> str:
    """The question asked about ``condition_text``, e.g. for "the cup is filled with water":
    "Is it true that the cup is filled with water? You only need to answer 'yes' or 'no'."
    """
    return (
        f"Is it true that {normalise_condition(condition_text)}? "
        "You only need to answer 'yes' or 'no'."
    )


def parse_yes_no(answer: str) -> bool:
    """True for an answer that starts with "yes", False for one that starts with "no".

    Raises:
        FlowError: the answer starts with neither.
    """
    if _YES.match(answer):
        return True
    if _NO.match(answer):
        return False
    raise FlowError(f"expected an answer 'yes' or 'no', got {answer[:80]!r}")


@dataclass(frozen=True)
class YesNoQuestion:
    """Asks a vision-language model whether the condition holds in the current image.

    Attributes:
        ask: ``ask(question, observation) -> answer text`` (e.g. an OpenAI-compatible chat
            call with the observation's RGB image attached).
    """

    ask: Callable[[str, Observation], str]

    def evaluate(self, condition_text: str, context: ConditionContext) -> bool:
        if context.observation is None:
            raise FlowError(
                f"stage {context.stage}: condition '{condition_text}' is asked of an image, but "
                "the stage outcome carried no observation"
            )
        question = yes_no_question(condition_text)
        answer = self.ask(question, context.observation)
        logger.info("stage %d: %s -> %r", context.stage, question, answer)
        return parse_yes_no(answer)
