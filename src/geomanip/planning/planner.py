"""Where an episode's program comes from: the built-in library or a language model.

A :class:`Planner` turns the task in words and the episode's first observation into a
:class:`PlannedProgram`. It is asked ONCE per episode, before the first stage; the program is
never changed during the episode (replanning re-solves the same program's stages).

* :class:`LibraryPlanner` — the hand-written program of ``programs/<suite>/<task>.txt``
  (:mod:`geomanip.planning.library`); it ignores the image.
* :class:`LLMTaskPlanner` — :class:`~geomanip.planning.llm_planner.LLMPlanner` behind an
  OpenAI-compatible endpoint; it sends the task text and the current RGB image of the
  episode's camera, turned upright (MetaWorld's ``corner*`` cameras are mounted upside down,
  see :func:`geomanip.envs.render.is_upside_down`), so the model sees the scene as a person
  would.

:data:`TASK_TEXT` gives each MetaWorld task its description in words; a library planner
accepts either the task's name (``"basketball"``, ``"basketball-v3"``) or that description.

:func:`plan_episode` takes the first observation of an episode and plans from it;
:func:`run_planned_episode` does that and runs the episode with the planned program.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from geomanip.envs.base import Observation
from geomanip.errors import ConfigError
from geomanip.llm.config import LLMConfig
from geomanip.program.ir import TaskProgram

if TYPE_CHECKING:
    from geomanip.execution.episode import EpisodeConfig, EpisodeResult

log = logging.getLogger(__name__)

PlannerSource = Literal["library", "llm"]
"""Where a program came from (recorded as the episode's ``program.source``)."""

PLANNER_NAMES: tuple[str, ...] = ("library", "llm")
"""The planners :func:`make_planner` builds."""

COST_MODES: tuple[str, ...] = ("typed", "auto", "code")
"""How an episode's constraints become costs: ``"typed"`` (the default) only the typed
compiler; ``"auto"`` model-written cost code for each constraint whose description the typed
compiler rejects; ``"code"`` cost code for every constraint (see
:mod:`geomanip.execution.code_compile`). ``"auto"`` and ``"code"`` need the llm planner."""


def check_cost_mode(cost_mode: str, planner: str) -> None:
    """Raise ConfigError for an unknown cost mode, or a code mode without the llm planner."""
    if cost_mode not in COST_MODES:
        raise ConfigError(f"unknown cost mode {cost_mode!r}; valid modes: {', '.join(COST_MODES)}")
    if cost_mode != "typed" and planner != "llm":
        raise ConfigError(
            f"cost mode {cost_mode!r} asks the language model for cost code, so it needs the "
            f"llm planner (--planner llm), not {planner!r}; or use cost mode 'typed'"
        )

TASK_TEXT: Mapping[str, str] = MappingProxyType({
    "assembly": "put the round ring onto the red stick",
    "basketball": "put the basketball into the hoop",
    "button-press": "press the red button from its side",
    "button-press-topdown": "press the red button from the top down",
    "door-close": "close the open door",
    "door-open": "open the closed door by its handle",
    "faucet-close": "turn the faucet handle to the left to close the faucet",
    "faucet-open": "turn the faucet handle to the right to open the faucet",
    "hammer": "hammer the nail into the block with the hammer",
    "handle-press": "press the red handle down",
    "shelf-place": "put the blue cube onto the middle stack of the shelf",
})
"""MetaWorld task name (without ``-v3``) → the task in words, as a planner is told it."""


def task_text(task: str) -> str:
    """The description in words of MetaWorld ``task`` (``"basketball"`` or ``"basketball-v3"``).

    Raises:
        ConfigError: no description for the task (the message lists the tasks).
    """
    short = task.strip().removesuffix("-v3")
    if short not in TASK_TEXT:
        raise ConfigError(
            f"no task description for MetaWorld task {task!r}; tasks: {', '.join(TASK_TEXT)}"
        )
    return TASK_TEXT[short]


def task_name(text: str) -> str:
    """The MetaWorld task a name or description stands for (the inverse of :func:`task_text`).

    Raises:
        ConfigError: neither a task name nor one of :data:`TASK_TEXT`'s descriptions.
    """
    key = text.strip()
    short = key.removesuffix("-v3")
    if short in TASK_TEXT:
        return short
    wanted = " ".join(key.lower().rstrip(".").split())
    for name, description in TASK_TEXT.items():
        if description == wanted:
            return name
    raise ConfigError(
        f"{text!r} is neither a MetaWorld task name nor a task description; tasks: "
        f"{', '.join(TASK_TEXT)} (descriptions in geomanip.planning.planner.TASK_TEXT)"
    )


@dataclass(frozen=True)
class PlannedProgram:
    """A program for one episode and how it was obtained.

    Attributes:
        program: the program the episode runs.
        source: ``"library"`` or ``"llm"``.
        text: the program as text (the library file, or the canonical print of the model's
            program), as recorded in the episode's result.
        attempts: answers asked for (1 for the library: one file read; for the model, the
            repair loop's attempts, the last one accepted).
        answer: the model's raw accepted answer ("" for the library).
        dropped: what the model's program lost to be accepted after the repair budget
            (``{stage, kind, text, error}`` each; see :mod:`geomanip.planning.llm_planner`).
    """

    program: TaskProgram
    source: PlannerSource
    text: str
    attempts: int
    answer: str = ""
    dropped: tuple[dict[str, Any], ...] = ()


@runtime_checkable
class Planner(Protocol):
    """Plans an episode's program from the task in words and the first observation."""

    name: str

    def plan(self, task_text: str, observation: Observation | None) -> PlannedProgram:
        """The program for ``task_text`` given ``observation`` (None: plan without an image)."""
        ...


class LibraryPlanner:
    """The built-in program of a task (:func:`geomanip.planning.library.load_program`).

    Args:
        suite: the library suite, ``"metaworld"``.
        root: the library folder (default: see :func:`geomanip.planning.library.library_root`).
    """

    name = "library"

    def __init__(self, suite: str = "metaworld", root: str | Path | None = None) -> None:
        from geomanip.planning.library import library_tasks

        self.suite = suite
        self.root = root
        library_tasks(suite, root)  # the suite must exist (ConfigError listing the suites)

    def plan(self, task_text: str, observation: Observation | None = None) -> PlannedProgram:
        """The library program of the task named or described by ``task_text``; the image is
        not looked at.

        Raises:
            ConfigError: an unknown task (the message lists the valid ones).
        """
        from geomanip.planning.library import load_program

        lib = load_program(self.suite, task_name(task_text), self.root)
        return PlannedProgram(program=lib.program, source="library", text=lib.text, attempts=1)


def display_image(observation: Observation) -> NDArray[np.uint8]:
    """The observation's RGB image turned upright for display (by π for an upside-down
    camera, e.g. MetaWorld's ``corner``); a copy.

    Raises:
        PerceptionError: the observation has no colour image (rendered without RGB).
    """
    from geomanip.envs.render import upright

    rgb = observation.require_rgb("the planner")
    return np.asarray(upright(rgb, observation.T_world_camera), dtype=np.uint8)


class LLMTaskPlanner:
    """Plans with a language model: task text plus the upright camera image.

    Args:
        config: the endpoint (``--endpoint``, ``--model``, …); with ``config.replay`` the
            answers come from the cache alone and the endpoint is never contacted.
        run_dir: where the repair loop's attempts are recorded (``plan_001/``, …,
            ``cost_code_001/``, …); None records nothing. Never point this into the source tree.
        cost_mode: one of :data:`COST_MODES`. In ``"typed"`` mode a program whose
            descriptions the typed compiler cannot read goes back to the model for repair; in
            ``"auto"`` / ``"code"`` mode it is accepted and such constraints become cost code
            asked of the same endpoint during the episode.

    Raises:
        ConfigError: the API key variable is named but unset (outside replay); an unknown
            cost mode.
    """

    name = "llm"

    def __init__(
        self, config: LLMConfig, run_dir: str | Path | None = None, cost_mode: str = "typed"
    ) -> None:
        from geomanip.llm.client import LLMClient
        from geomanip.planning.llm_planner import LLMPlanner, check_for_cost_mode

        self.config = config
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.cost_mode = cost_mode
        self.planner = LLMPlanner(LLMClient(config), config, run_dir=self.run_dir,
                                  check=check_for_cost_mode(cost_mode))

    def code_source(self, task_text: str, observation: Observation | None) -> Any:
        """An :class:`~geomanip.planning.code_mode.LLMCodeSource` on the planner's endpoint,
        shown the task and the observation's upright image; its attempts are recorded in
        ``run_dir`` (``cost_code_001/``, …)."""
        from geomanip.planning.code_mode import LLMCodeSource

        image = display_image(observation) if observation is not None else None
        return LLMCodeSource(self.planner.client, task=task_text, image=image,
                             max_attempts=self.config.repair_attempts, run_dir=self.run_dir)

    def plan(self, task_text: str, observation: Observation | None, *,
             scene: Any = None) -> PlannedProgram:
        """Ask the model for the program of ``task_text`` given the observation's image;
        ``scene`` (a :class:`~geomanip.perception.selection.LabelSelector`) lets flow
        conditions name scene objects no stage names.

        Raises:
            LLMError: the endpoint failed, or no answer was usable after the repair attempts
                (in replay, a request that is not cached).
        """
        from geomanip.program.text import print_program

        image = display_image(observation) if observation is not None else None
        result = self.planner.plan(task_text, image, scene=scene)
        log.info("planned %r with %s in %d attempt(s)", task_text, self.config.model,
                 len(result.attempts))
        return PlannedProgram(
            program=result.program, source="llm", text=print_program(result.program),
            attempts=len(result.attempts), answer=result.answer,
            dropped=tuple(d.to_json() for d in result.dropped),
        )


def make_planner(
    name: str,
    config: LLMConfig | None = None,
    run_dir: str | Path | None = None,
    cost_mode: str = "typed",
) -> Planner:
    """The planner called ``name`` (one of :data:`PLANNER_NAMES`).

    Args:
        name: ``"library"`` or ``"llm"``.
        config: the endpoint, required for ``"llm"``.
        run_dir: where the LLM planner records its attempts.
        cost_mode: one of :data:`COST_MODES` (``"auto"`` / ``"code"`` need ``"llm"``).

    Raises:
        ConfigError: an unknown name (the message lists the valid ones), ``"llm"``
            without a config, or a bad cost mode.
    """
    check_cost_mode(cost_mode, name if name in PLANNER_NAMES else "llm")
    if name == "library":
        return LibraryPlanner()
    if name == "llm":
        if config is None:
            raise ConfigError("the llm planner needs an endpoint config (LLMConfig); "
                              "give --endpoint URL and --model NAME, or --llm-config FILE")
        return LLMTaskPlanner(config, run_dir, cost_mode)
    raise ConfigError(f"unknown planner {name!r}; valid planners: {', '.join(PLANNER_NAMES)}")


@dataclass(frozen=True)
class PlannerSpec:
    """A planner as plain values, to send to a worker process and build there.

    Attributes:
        name: one of :data:`PLANNER_NAMES`.
        llm: the endpoint config (for ``"llm"``).
        run_dir: where the LLM planner records its attempts.
        cost_mode: one of :data:`COST_MODES`.
    """

    name: str = "library"
    llm: LLMConfig | None = None
    run_dir: str | None = None
    cost_mode: str = "typed"

    def __post_init__(self) -> None:
        if self.name not in PLANNER_NAMES:
            raise ConfigError(
                f"unknown planner {self.name!r}; valid planners: {', '.join(PLANNER_NAMES)}"
            )
        if self.name == "llm" and self.llm is None:
            raise ConfigError("the llm planner needs an endpoint config (llm=LLMConfig(...))")
        check_cost_mode(self.cost_mode, self.name)

    def build(self, run_dir: str | Path | None = None) -> Planner:
        """The planner (``run_dir`` overrides the spec's)."""
        return make_planner(self.name, self.llm, run_dir if run_dir is not None else self.run_dir,
                            self.cost_mode)

    def to_json(self) -> dict[str, Any]:
        """What to record about the planner (no key: only the key's variable name)."""
        doc: dict[str, Any] = {"name": self.name}
        if self.llm is not None and self.name == "llm":
            doc.update(endpoint=self.llm.base_url, model=self.llm.model,
                       structured_output=self.llm.structured_output, replay=self.llm.replay)
        if self.cost_mode != "typed":
            doc["cost_mode"] = self.cost_mode
        return doc


# --------------------------------------------------------------------------- episodes


def first_observation(config: EpisodeConfig, env: Any | None = None) -> Observation:
    """What the episode's camera sees right after ``reset(config.seed)``, as
    :func:`~geomanip.execution.episode.run_metaworld_episode` starts; a seed always gives the
    same layout, so this is the scene the episode then starts from.

    Args:
        config: the episode.
        env: the environment (default: this process's cached one for the task, without video).
    """
    from geomanip.execution.episode import cached_env

    if env is None:
        env = cached_env(dataclasses.replace(config, video=False))
    if config.camera not in env.cameras:
        raise ConfigError(f"unknown camera {config.camera!r}; valid cameras: "
                          + ", ".join(env.cameras))
    env.reset(config.seed)
    obs: Observation = env.observe(config.camera)
    return obs


def plan_episode(planner: Planner, config: EpisodeConfig, env: Any | None = None) -> PlannedProgram:
    """Plan ``config``'s episode once: the task's words and the episode's first observation
    (the library planner needs no observation and takes none); a model planner is also given
    the task's scene vocabulary (:func:`scene_vocabulary`), which its flow check uses."""
    text = task_text(config.task)
    if isinstance(planner, LibraryPlanner):
        return planner.plan(text, None)
    observation = first_observation(config, env)
    if isinstance(planner, LLMTaskPlanner):
        return planner.plan(text, observation, scene=scene_vocabulary(config.task))
    return planner.plan(text, observation)


def scene_vocabulary(task: str) -> Any:
    """The MetaWorld task's :class:`~geomanip.perception.selection.LabelSelector` (its objects'
    names), the vocabulary flow conditions may name objects from."""
    from geomanip.envs.metaworld_scene import metaworld_vocabulary
    from geomanip.perception.selection import LabelSelector

    return LabelSelector.from_vocabulary(metaworld_vocabulary(task))


def run_planned_episode(
    planner: Planner, config: EpisodeConfig, env: Any | None = None
) -> EpisodeResult:
    """Plan the episode (:func:`plan_episode`), then run it with that program, unchanged.

    ``env`` is used for both (default: the cached environment; with ``config.video`` the
    episode builds its own recording environment, as without a planner).

    A planner with a cost mode other than ``"typed"`` (:class:`LLMTaskPlanner`) runs the
    episode with model-written cost code for the constraints the typed compiler rejects
    (``"auto"``) or for all (``"code"``), asked of the planner's endpoint with the same task
    text and image (:func:`geomanip.execution.code_compile.run_code_mode_episode`); the
    result is then a :class:`~geomanip.execution.code_compile.CodeEpisodeResult`, whose
    ``cost_code`` records which constraints ran as code.
    """
    from geomanip.execution.episode import run_metaworld_episode

    cost_mode = getattr(planner, "cost_mode", "typed")
    if cost_mode != "typed" and isinstance(planner, LLMTaskPlanner):
        from geomanip.execution.code_compile import run_code_mode_episode

        text = task_text(config.task)
        observation = first_observation(config, env)
        planned = planner.plan(text, observation, scene=scene_vocabulary(config.task))
        return run_code_mode_episode(
            config, program=planned.program, code_source=planner.code_source(text, observation),
            mode=cost_mode, program_text=planned.text, program_source=planned.source, env=env,
            program_dropped=planned.dropped,
        )
    planned = plan_episode(planner, config, env)
    return run_metaworld_episode(
        config, program=planned.program, program_text=planned.text,
        program_source=planned.source, env=env, program_dropped=planned.dropped,
    )
