"""Programs planned and revised by the language model: the agent's chat, failure and
demonstration features.

A :class:`Reviser` asks the model through an :class:`~geomanip.llm.client.LLMClient` and the
repair loop (:func:`geomanip.llm.repair.ask_until_valid`). Every question opens with the
planner's own rules and worked examples (:func:`geomanip.planning.prompts.planner_system_prompt`),
so the model writes the same text format; a revision adds ``revise_rules.md`` (answer with the
whole program, change only what is asked). The user turns are the ``revise_*.md`` templates of
``planning/prompts/``:

==========================  ==============================================================
method (``source``)         the user turn
==========================  ==============================================================
:meth:`~Reviser.plan`       ``plan_query.md`` (the command), with ``revise_long_horizon.md``
(``"plan"``)                first when the command has several sentences; the scene image
                            (and sampled video frames)
:meth:`~Reviser.chat`       ``revise_chat.md``: the current program and the user's words;
(``"chat"``)                the scene image
:meth:`~Reviser.from_failure`  ``revise_failure.md``: the program, the run record summarised
(``"failure"``)             (:func:`summarize_record`: per stage its messages, steps and unmet
                            costs, and the failure the offline analyser names), the question;
                            frames of the run's video
:meth:`~Reviser.from_demo`  ``revise_demo.md``: the program and the request; frames of the
(``"demo"``)                demonstration video
==========================  ==============================================================

An answer is accepted as the planner accepts one: it is read by
:func:`geomanip.planning.llm_planner.parse_text_answer` (Markdown and prose tolerated), must
have stages, and must pass :func:`geomanip.planning.llm_planner.check_program` (every
constraint maps to a typed relation, every flow reads and is decided; with ``scene=`` against
the scene's objects, and then every part the program names must resolve in the scene, as
:func:`geomanip.agent.validate.validate_program` checks it on the page). A refused answer goes back to the model with the error, at most
``config.repair_attempts`` answers in all; then :class:`~geomanip.errors.LLMError`.
There is no degraded acceptance here: the person sees the revision before it runs.

The :class:`~geomanip.agent.types.Revision` carries the revised program, its canonical text,
its diff against the given program text (:func:`geomanip.agent.diff.diff_programs`; against
nothing when that text does not parse), the accepted answer, and the attempt records: the
paths of ``run_dir/<source>_<NNN>/<source>_attempt_<n>.json`` with a ``run_dir``, else one
line per attempt ("attempt 1: refused: …", "attempt 2: accepted").
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import re
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

from numpy.typing import NDArray

from geomanip.agent.diff import diff_programs
from geomanip.agent.failure import diagnose
from geomanip.agent.types import Revision
from geomanip.agent.validate import validate_program
from geomanip.errors import ConfigError, GeomanipError, ProgramError
from geomanip.llm.client import LLMClient, Message
from geomanip.llm.images import image_part, sample_video, text_part, video_parts
from geomanip.llm.repair import Attempt, ask_until_valid
from geomanip.planning import prompts
from geomanip.planning.llm_planner import check_program, parse_text_answer
from geomanip.program.ir import TaskProgram
from geomanip.program.text import parse_program, print_program

if TYPE_CHECKING:
    from geomanip.perception.selection import LabelSelector

log = logging.getLogger(__name__)

REVISE_PROMPTS: tuple[str, ...] = ("revise_rules", "revise_chat", "revise_failure",
                                   "revise_demo", "revise_long_horizon")
"""The agent's prompt files in ``planning/prompts/``, without ``.md``."""

FAILURE_FRAMES = 4
"""Frames of a failed run's video sent with the question."""

_SENTENCE = re.compile(r"[^.!?;\n]*[A-Za-z][^.!?;\n]*(?:[.!?;\n]+|$)")


@functools.cache
def load_revise_prompt(name: str) -> str:
    """The text of the agent's prompt file ``name`` (one of :data:`REVISE_PROMPTS`).

    Raises:
        ConfigError: an unknown name (the valid ones listed).
    """
    if name not in REVISE_PROMPTS:
        raise ConfigError(f"no agent prompt named {name!r}; valid names are "
                          f"{', '.join(REVISE_PROMPTS)}")
    return (resources.files("geomanip.planning") / "prompts" / f"{name}.md").read_text("utf-8")


def sentences(command: str) -> list[str]:
    """The sentences of a command (split at ``. ! ? ;`` and line breaks; empty ones
    dropped)."""
    return [s.strip(" \t.!?;\n") for s in _SENTENCE.findall(command) if s.strip(" \t.!?;\n")]


def is_long_horizon(command: str) -> bool:
    """A command of two sentences or more."""
    return len(sentences(command)) >= 2


def summarize_record(result: Mapping[str, Any], program_text: str) -> str:
    """The run record in a few lines for the model: the outcome, each stage's kind, name,
    success, steps and message, the unmet costs of its solves, the replan reasons, and what
    the offline analyser names (:func:`geomanip.agent.failure.diagnose`)."""
    lines: list[str] = []
    protocol = result.get("protocol")
    max_steps = protocol.get("max_steps") if isinstance(protocol, Mapping) else None
    outcome = "succeeded" if result.get("success") is True else "failed"
    lines.append(f"The run {outcome} after {result.get('steps', '?')} steps"
                 + (f" of the {max_steps} allowed" if max_steps else "")
                 + f"; {result.get('replans', 0)} replans.")
    if result.get("message"):
        lines.append(f"Last message: {result['message']}")
    if result.get("error"):
        lines.append(f"Error: {result['error']}")
    stages = result.get("stages")
    for s in stages if isinstance(stages, list) else []:
        if not isinstance(s, Mapping):
            continue
        ok = "ok" if s.get("ok") else "FAILED"
        lines.append(f"- stage {s.get('stage')} ({s.get('kind')}, {s.get('name')!r}): {ok}, "
                     f"{s.get('steps', '?')} steps, {s.get('attempts', '?')} attempt(s): "
                     f"{s.get('message', '')}")
        for solve in s.get("solves") or ():
            if not isinstance(solve, Mapping) or not isinstance(solve.get("costs"), Mapping):
                continue
            tols = solve.get("tolerances") if isinstance(solve.get("tolerances"), Mapping) else {}
            for name, cost in solve["costs"].items():
                tol = tols.get(name) if isinstance(tols, Mapping) else None
                if isinstance(cost, int | float) and isinstance(tol, int | float) and cost >= tol:
                    lines.append(f"    not met: '{name}' cost {cost:.4g} (tolerance {tol:.4g})")
    for r in result.get("replan_reasons") or ():
        lines.append(f"- replanned: {r}")
    d = diagnose(result, program_text)
    lines.append(f"The offline analysis names the failure: {d.failure}"
                 + (f" (stage {d.stage})" if d.stage else "") + ".")
    if d.proposal is not None:
        lines.append(f"It would change: {d.explanation}.")
    return "\n".join(lines)


def _user(text: str, images: Sequence[NDArray[Any]] = (), *, video: Any = None,
          video_frames: int = 8, frame_label: str = "Frame") -> Message:
    if not images and video is None:
        return {"role": "user", "content": text}
    content: list[dict[str, Any]] = [text_part(text)]
    for k, im in enumerate(images):
        if len(images) > 1:
            content.append(text_part(f"{frame_label} {k + 1} of {len(images)}:"))
        content.append(image_part(im))
    if video is not None:
        content.extend(video_parts(video, video_frames))
    return {"role": "user", "content": content}


class Reviser:
    """Plans and revises programs with a language model (see the module docstring).

    Args:
        client: the endpoint client (its config gives ``repair_attempts`` and
            ``video_frames``).
        run_dir: where attempt records are written (one sub-folder per question); None
            records nothing. Never point this into the source tree.
        cost_mode: ``"typed"`` (every constraint must be readable by the typed compiler, as
            the planner asks), or ``"auto"`` / ``"code"``, where an unreadable constraint runs
            as model-written cost code and is accepted (flows are still checked).
    """

    def __init__(self, client: LLMClient, run_dir: Path | None = None, *,
                 cost_mode: str = "typed") -> None:
        from geomanip.planning.llm_planner import check_for_cost_mode

        self.client = client
        self.config = client.config
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.cost_mode = cost_mode
        check = check_for_cost_mode(cost_mode)  # raises ConfigError for an unknown mode
        self._check = check if check is not None else check_program
        self._counter: dict[str, int] = {}

    # ------------------------------------------------------------------ questions
    def plan(self, command: str, image: NDArray[Any] | None, *, video: Any = None,
             scene: LabelSelector | None = None) -> Revision:
        """The first program for ``command`` (source ``"plan"``); a command of several
        sentences asks for one program whose stages follow them, with flow constraints where
        the words say "until", "repeat", "N times" or "if".

        Raises:
            ConfigError: an empty command.
            LLMError: the endpoint failed, or no answer was usable after the repair attempts.
        """
        if not command.strip():
            raise ConfigError("the command is empty; say what the robot should do")
        query = prompts.render(prompts.load_prompt("plan_query"), task=command.strip())
        if is_long_horizon(command):
            query = load_revise_prompt("revise_long_horizon").strip() + "\n\n" + query
        messages = [{"role": "system", "content": prompts.planner_system_prompt()},
                    _user(query, [image] if image is not None else [], video=video,
                          video_frames=self.config.video_frames)]
        return self._ask("plan", command, messages, None, command.strip(), scene)

    def chat(self, message: str, program_text: str, image: NDArray[Any] | None, *,
             scene: LabelSelector | None = None) -> Revision:
        """The program revised as the user's chat turn asks (source ``"chat"``).

        Raises:
            ConfigError: an empty message.
            LLMError: as :meth:`plan`.
        """
        if not message.strip():
            raise ConfigError("the message is empty; say what to change")
        text = prompts.render(load_revise_prompt("revise_chat"),
                              program=program_text.strip(), message=_quoted(message))
        return self._revise("chat", message, program_text, text,
                            [image] if image is not None else [], scene)

    def from_failure(self, question: str, program_text: str, result: Mapping[str, Any],
                     frames: Sequence[NDArray[Any]], *,
                     scene: LabelSelector | None = None) -> Revision:
        """The program revised after a failed run (source ``"failure"``): the run record
        summarised (:func:`summarize_record`), :data:`FAILURE_FRAMES` evenly spaced frames of
        its video and the user's question.

        Raises:
            LLMError: as :meth:`plan`.
        """
        ask = question.strip() or "Why did it fail, and what should change?"
        text = prompts.render(load_revise_prompt("revise_failure"),
                              program=program_text.strip(),
                              record=summarize_record(result, program_text),
                              question=_quoted(ask))
        shown = sample_video(list(frames), min(FAILURE_FRAMES, len(frames))) if frames else []
        return self._revise("failure", ask, program_text, text, shown, scene)

    def from_demo(self, request: str, program_text: str, frames: Sequence[NDArray[Any]], *,
                  scene: LabelSelector | None = None) -> Revision:
        """The program revised to follow a demonstration (source ``"demo"``): ``video_frames``
        evenly spaced frames of it (:func:`geomanip.llm.images.sample_video`) and the request.

        Raises:
            ConfigError: no frames.
            LLMError: as :meth:`plan`.
        """
        if not frames:
            raise ConfigError("the demonstration has no frames; upload a video of the task")
        ask = request.strip() or "Do it the way the demonstration shows."
        text = prompts.render(load_revise_prompt("revise_demo"), program=program_text.strip(),
                              request=_quoted(ask))
        shown = sample_video(list(frames), min(self.config.video_frames, len(frames)))
        return self._revise("demo", ask, program_text, text, shown, scene)

    # ------------------------------------------------------------------ common
    def _revise(self, source: str, request: str, program_text: str, text: str,
                images: Sequence[NDArray[Any]], scene: LabelSelector | None) -> Revision:
        old = _parse_or_none(program_text)
        system = (prompts.planner_system_prompt().strip() + "\n\n"
                  + load_revise_prompt("revise_rules").strip() + "\n")
        label = "Video frame" if source in ("failure", "demo") else "Image"
        messages = [{"role": "system", "content": system},
                    _user(text, images, frame_label=label)]
        return self._ask(source, request, messages, old, old.task if old else None, scene)

    def _ask(self, source: str, request: str, messages: list[Message],
             old: TaskProgram | None, task: str | None,
             scene: LabelSelector | None) -> Revision:
        def validate(answer: str) -> TaskProgram:
            program = parse_text_answer(answer, task)
            if not program.stages:
                raise ProgramError("the program has no stages; write at least one stage")
            if task and not program.task:
                program = dataclasses.replace(program, task=task)
            if self.cost_mode == "typed":
                check_program(program, scene=scene)
            else:
                self._check(program)
            if scene is not None:  # the page's own check: every part is in the scene
                errors = [i.message for i in validate_program(
                    print_program(program), scene=scene,
                    code_fallback=self.cost_mode != "typed").issues
                    if i.severity == "error"]
                if errors:
                    raise ProgramError("; ".join(errors))
            return program

        out_dir = self._dir(source)
        result = ask_until_valid(self.client, messages, validate,
                                 max_attempts=self.config.repair_attempts, run_dir=out_dir,
                                 label=source)
        program = result.value
        return Revision(source=source, request=request, text=print_program(program),
                        program=program, diff=diff_programs(old, program),
                        answer=result.attempts[-1].answer,
                        attempts=_attempt_records(result.attempts, out_dir, source))

    def _dir(self, kind: str) -> Path | None:
        if self.run_dir is None:
            return None
        n = self._counter.get(kind, 0) + 1
        self._counter[kind] = n
        return self.run_dir / f"{kind}_{n:03d}"


def _quoted(text: str) -> str:
    """The user's words for a quoted slot (inner double quotes become single ones)."""
    return " ".join(text.replace('"', "'").split())


def _parse_or_none(text: str) -> TaskProgram | None:
    try:
        return parse_program(text)
    except GeomanipError:
        return None


def _attempt_records(attempts: Sequence[Attempt], out_dir: Path | None,
                     label: str) -> tuple[str, ...]:
    if out_dir is not None:
        return tuple(str(out_dir / f"{label}_attempt_{a.number}.json") for a in attempts)
    return tuple(f"attempt {a.number}: " + ("accepted" if a.error is None else
                                             f"refused: {a.error.splitlines()[0]}")
                 for a in attempts)

