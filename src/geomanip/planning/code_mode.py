"""Asking a model for cost code (the paper's code mode), with the repair loop.

:class:`LLMCodeSource` implements :class:`geomanip.constraints.code_terms.CodeSource`. For a
:class:`~geomanip.constraints.code_terms.CodeRequest` (the stage, the functions to write, the
clouds the worker will serve) it

1. builds the conversation (:func:`code_request_messages`): the geometric knowledge of
   ``code_knowledge.md`` as the system turn, and ``code_request.md`` filled with the task, the
   stage in the paper's tuple form, the exact function names with their constraint tuples,
   the part names ``get_point_cloud`` knows and which of them move with the gripper;
2. sends it (:class:`~geomanip.llm.client.LLMClient`, cached, replayable);
3. extracts the Python code from the answer's code fence
   (:func:`~geomanip.llm.answers.extract_code`; every requested function must be defined);
4. loads it into a sandbox session with the clouds and evaluates every requested function at
   the stage-start pose (:func:`~geomanip.constraints.code_terms.open_code_session`) — a
   static-check refusal, a missing function, an exception, or a cost that is not a finite
   number ≥ 0 goes back to the model with its message (:func:`~geomanip.llm.repair.ask_until_valid`).

The accepted session is returned live, so the clouds cross to the worker once and the solver's
cost terms reuse it.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from numpy.typing import NDArray

from geomanip.constraints.code_terms import CodeRequest, open_code_session
from geomanip.errors import ProgramError
from geomanip.llm.answers import extract_code
from geomanip.llm.client import LLMClient, Message
from geomanip.llm.images import image_part, text_part
from geomanip.llm.repair import Attempt, ask_until_valid
from geomanip.planning.prompts import load_prompt, render
from geomanip.program.ir import ConstraintKind, Stage, StageKind, TaskProgram
from geomanip.program.text import print_program
from geomanip.sandbox import CostCodeSession, Limits

log = logging.getLogger(__name__)

def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def constraint_tuple(kind: ConstraintKind, refs: tuple[str, ...], description: str) -> str:
    """The paper's tuple text of a constraint."""
    word = "sub-goal constraints" if kind is ConstraintKind.SUBGOAL else "path constraints"
    return "<" + ", ".join(_quote(s) for s in (word, *refs, description)) + ">"


def stage_text(stage: Stage, number: int) -> str:
    """The stage in the paper's text form, numbered as in its program (its constraint tuples
    one per line when the printer refuses the stage)."""
    try:
        text = print_program(TaskProgram("", (stage,)))
    except ProgramError:
        lines = [f'- "{stage.name}" stage: (stage 1)']
        lines += [
            "    - " + constraint_tuple(c.kind, tuple(r.text for r in c.refs), c.description)
            for c in stage.constraints
        ]
        text = "\n".join(lines)
    return text.replace("(stage 1)", f"(stage {number})", 1).rstrip()


def code_request_messages(
    request: CodeRequest, task: str = "", image: NDArray[Any] | None = None
) -> list[Message]:
    """The conversation that asks for the cost functions of ``request``."""
    functions = []
    for f in request.functions:
        c = f.constraint
        functions.append(f"- `{f.name}()` for {constraint_tuple(c.kind, tuple(r.text for r in c.refs), c.description)}")
    names = sorted(request.clouds.clouds)
    parts = "\n".join(f'  - "{n}"' for n in names)
    moving = ", ".join(f'"{n}"' for n in sorted(request.clouds.moving)) or "none"
    stage = request.stage
    if stage.kind is StageKind.GRASP and stage.grasp_target is not None:
        moving += f" (the gripper is grasping {stage.grasp_target.key!r} in this stage)"
    body = render(
        load_prompt("code_request"),
        task=task.strip() or stage.name or "(not given)",
        stage=stage_text(stage, request.stage_number),
        functions="\n".join(functions),
        parts=parts,
        moving=moving,
    )
    user: Message
    if image is None:
        user = {"role": "user", "content": body}
    else:
        user = {"role": "user", "content": [text_part(body), image_part(image)]}
    return [{"role": "system", "content": load_prompt("code_knowledge").strip() + "\n"}, user]


class LLMCodeSource:
    """Cost code written by a language model, checked in the sandbox, repaired on errors.

    Args:
        client: the model endpoint.
        task: the task in words (context for the model).
        image: the current scene (RGB uint8), sent with the question when given.
        max_attempts: answers asked for in all; default from the client config.
        run_dir: where attempt records go; None records nothing.
        limits: sandbox worker limits of the session.

    Attributes:
        last_attempts: the repair loop's attempts of the last request.
    """

    def __init__(
        self,
        client: LLMClient,
        *,
        task: str = "",
        image: NDArray[Any] | None = None,
        max_attempts: int | None = None,
        run_dir: str | Path | None = None,
        limits: Limits | None = None,
    ) -> None:
        self.client = client
        self.task = task
        self.image = image
        self.max_attempts = max_attempts
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.limits = limits
        self.last_attempts: tuple[Attempt, ...] = ()
        self._asked = 0

    def _dir(self) -> Path | None:
        if self.run_dir is None:
            return None
        self._asked += 1
        return self.run_dir / f"cost_code_{self._asked:03d}"

    def cost_code(self, request: CodeRequest) -> CostCodeSession:
        """A live session of model-written code defining every function of ``request``.

        Raises:
            LLMError: the endpoint failed, or no answer passed the sandbox checks within the
                repair attempts (the message carries the last error).
        """
        messages = code_request_messages(request, self.task, self.image)

        def validate(answer: str) -> CostCodeSession:
            code = extract_code(answer, required=request.names)
            return open_code_session(code.source, request, self.limits)

        result = ask_until_valid(
            self.client, messages, validate, max_attempts=self.max_attempts,
            run_dir=self._dir(), label="cost_code",
        )
        self.last_attempts = result.attempts
        log.info(
            "cost code for %s accepted after %d attempt(s)", ", ".join(request.names), len(result.attempts)
        )
        return result.value
