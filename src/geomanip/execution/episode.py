"""One MetaWorld episode end to end: environment, program, perception, executor, record.

    check the flows → reset(seed) → perceive (the episode's one camera)
    → run_program(stages, StageExecutor, default predicates)
    → success = the environment's success flag at any step, within max_steps and max_replans.

The episode stops at the first success, whatever stage it is in. Flow conditions are decided
by the default predicates (:mod:`geomanip.execution.predicates`) from the clouds and the
robot's own state; a program whose flow cannot be read or decided is refused before the
episode starts, and any error during it ends it — either way the result records ``error``.

The program comes from the built-in library (``programs/metaworld/<task>.txt``) unless one is
given. Perception is the offline select-process scheme: the label selector maps the program's
part words to the scene's candidate masks, the masks are back-projected with the depth image.
A part with fewer than 30 visible pixels keeps exactly those pixels (the ground-truth mask of
what the camera sees of it, the paper's rule for tiny parts; recorded in the result); a part
with none is unseen, and the executor uses its remembered cloud or looks again
(:class:`~geomanip.execution.executor.StageExecutor`). Nothing is ever rendered alone.

Timing: ``wall_s`` is the episode itself (reset to the end), excluding building the
environment, which a benchmark worker does once per task and reuses (see :func:`cached_env`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from geomanip.envs.base import Observation
from geomanip.envs.vocabulary import SceneVocabulary
from geomanip.errors import ConfigError, GeomanipError
from geomanip.execution.executor import ExecutorConfig, Perception, StageExecutor
from geomanip.program.ir import PartRef, StageKind, TaskProgram

log = logging.getLogger(__name__)

DEFAULT_IMAGE_SIZE = (320, 240)
"""(width, height) of the AVDC protocol's images."""


@dataclass(frozen=True)
class EpisodeConfig:
    """One episode.

    Attributes:
        task: MetaWorld task without ``-v3``, e.g. ``"basketball"``.
        seed: layout seed.
        camera: the one camera perceived through (``corner``, ``corner2``, ``corner3``, …).
        max_replans: replans allowed.
        max_steps: environment steps allowed (MetaWorld's horizon is 500).
        image_size: (width, height) of the rendered images, pixels.
        video: record display frames (from the same camera, upright) for a video.
        self_calibrate: correct the camera's extrinsics and depth scale online from the robot
            in the images (:mod:`geomanip.perception.calibration`; on by default).
        perturb: camera errors as a canonical spec (``CameraPerturbation.spec``, e.g.
            ``"depth-scale=1.03,extrinsic-rot-deg=2"``; ``""``: none): the environment's
            observations are perturbed by :class:`~geomanip.envs.perturb.PerturbedEnv`.
    """

    task: str
    seed: int
    camera: str = "corner"
    max_replans: int = 5
    max_steps: int = 500
    image_size: tuple[int, int] = DEFAULT_IMAGE_SIZE
    video: bool = False
    self_calibrate: bool = True
    perturb: str = ""


@dataclass
class EpisodeResult:
    """What happened in one episode (plain values; :meth:`to_json` is result.json).

    Attributes:
        config: the episode's settings.
        success: the task's success flag was raised at some step.
        steps: environment steps used.
        replans: replans spent; ``replan_reasons`` says why.
        program_source: ``"library"`` (or whoever gave the program).
        program_text: the program as text.
        stages: one record per stage execution (solves, tracking).
        perception: one report per perception (selections, fallbacks, point counts).
        gt_mask_parts: tiny parts (fewer than 30 visible pixels, kept as they are: the
            ground-truth mask of their visible pixels) at least once.
        remembered_parts: parts whose cloud came from memory at least once (unseen, or tiny,
            when they were perceived; ``perception.reports[*].remembered`` says when).
        timings: seconds per phase (reset, perceive, compile, solve, path, track, total).
        wall_s: the episode's wall time (reset to end), seconds.
        trace_message: the stage machine's final message.
        error: the error that ended the episode early, ``"<Type>: <message>"`` ("" when none):
            a flow that cannot be read or decided, a runaway loop, a perception or solver
            error. ``success`` is still the environment's flag.
        flow: one entry per stage execution: stage, iteration, where control went and why.
        object_names: the program's object names rewritten so that one scene object has one
            name (written → kept; :mod:`geomanip.perception.object_names`).
        program_dropped: what the planner left out of the model's program to accept it
            (``{stage, kind, text, error}`` each; empty when nothing was).
        condition_parts: parts of scene objects that only flow conditions name, with the
            selector's mapping (part key → mapping), perceived for the conditions.
        calibration: the camera's self-calibration: the final correction (rotation in
            degrees, shift in cm, depth scale), fits made and accepted, seconds, and each fit
            (:class:`~geomanip.perception.calibration.FitResult`); empty when it was off.
        frames: display frames when ``config.video`` (not serialised).
    """

    config: EpisodeConfig
    success: bool
    steps: int
    replans: int
    replan_reasons: list[str]
    program_source: str
    program_text: str
    stages: list[dict[str, Any]]
    perception: list[dict[str, Any]]
    gt_mask_parts: list[str]
    remembered_parts: list[str]
    timings: dict[str, float]
    wall_s: float
    perceptions: int
    completed: bool
    trace_message: str = ""
    error: str = ""
    flow: list[dict[str, Any]] = field(default_factory=list)
    object_names: dict[str, str] = field(default_factory=dict)
    program_dropped: list[dict[str, Any]] = field(default_factory=list)
    condition_parts: dict[str, str] = field(default_factory=dict)
    calibration: dict[str, Any] = field(default_factory=dict)
    frames: list[np.ndarray] = field(default_factory=list, repr=False)

    def to_json(self) -> dict[str, Any]:
        """The result.json document."""
        return {
            "task": self.config.task,
            "seed": self.config.seed,
            "camera": self.config.camera,
            "success": self.success,
            "steps": self.steps,
            "replans": self.replans,
            "replan_reasons": self.replan_reasons,
            "protocol": {
                "max_replans": self.config.max_replans,
                "max_steps": self.config.max_steps,
                "image_size": list(self.config.image_size),
                "perturb": self.config.perturb,
                "self_calibrate": self.config.self_calibrate,
            },
            "calibration": self.calibration,
            "program": {"source": self.program_source, "text": self.program_text,
                        "object_names": self.object_names, "dropped": self.program_dropped,
                        "condition_parts": self.condition_parts},
            "stages": self.stages,
            "perception": {
                "gt_mask_parts": self.gt_mask_parts,
                "remembered_parts": self.remembered_parts,
                "perceptions": self.perceptions,
                "reports": self.perception,
            },
            "timings": {k: round(v, 4) for k, v in self.timings.items()},
            "wall_s": round(self.wall_s, 4),
            "completed": self.completed,
            "message": self.trace_message,
            "flow": self.flow,
            "error": self.error or None,
        }

    def bench_row(self) -> dict[str, Any]:
        """The compact row the benchmark keeps per episode."""
        failed = [s for s in self.stages if not s["ok"]]
        return {
            "success": self.success,
            "steps": self.steps,
            "replans": self.replans,
            "wall_s": round(self.wall_s, 4),
            "perceive_s": round(self.timings.get("perceive_s", 0.0), 4),
            "perceptions": self.perceptions,
            "calibrate_s": round(self.timings.get("calibrate_s", 0.0), 4),
            "calibration": {k: self.calibration[k] for k in ("correction", "fits", "accepted")
                            if k in self.calibration},
            "gt_mask_parts": self.gt_mask_parts,
            "remembered_parts": self.remembered_parts,
            "failed_stage": failed[-1]["stage"] if failed else None,
            "message": (self.error or (failed[-1]["message"] if failed else self.trace_message))[:300],
            "error": self.error or None,
        }


# --------------------------------------------------------------------------- perception


class LabelPerceiver:
    """Offline select-process perception of a simulated scene.

    :class:`~geomanip.perception.parser.GeometryParser` with the offline
    :class:`~geomanip.perception.selection.LabelSelector` (program words → the scene's part
    labels) and the default mask processor. A part whose selected mask is smaller than
    ``min_pixels`` keeps its visible pixels (the paper's ground-truth mask for parts too small
    to select: the segmentation of the episode's own image; recorded in the report). A part
    with no visible pixel is listed under ``unseen`` (never rendered alone): the executor
    decides what to do (memory, look again).

    It reads labels, depth and segmentation, never colour (:attr:`needs_rgb` is False), so
    episodes with it render no colour image for perception.
    """

    needs_rgb = False
    """Whether this perceiver looks at ``Observation.rgb``."""

    def __init__(self, env: Any, task: str, *, min_pixels: int | None = None,
                 vocabulary: SceneVocabulary | None = None) -> None:
        from geomanip.envs.metaworld_scene import metaworld_vocabulary
        from geomanip.perception.parser import DEFAULT_MIN_PIXELS, GeometryParser
        from geomanip.perception.selection import LabelSelector

        # the scene's vocabulary: the one given (an adapter's ``scene_vocabulary()``), else the
        # MetaWorld task's with the environment's candidate list
        vocab = vocabulary if vocabulary is not None else metaworld_vocabulary(task, env.candidate_parts())
        selector = LabelSelector.from_vocabulary(vocab)
        self.parser = GeometryParser(
            selector,
            min_pixels=DEFAULT_MIN_PIXELS if min_pixels is None else min_pixels,
        )

    def __call__(self, obs: Observation, parts: Sequence[PartRef]) -> Perception:
        t0 = time.perf_counter()
        clouds, report = self.parser.parse(list(parts), obs, unseen_ok=True)
        rep = report.to_json()
        rep["perceive_s"] = round(time.perf_counter() - t0, 4)
        return Perception(clouds=clouds, report=rep)


def _gt_parts(reports: Sequence[Mapping[str, Any]]) -> list[str]:
    """The parts any report lists under ``gt_mask_parts`` (:meth:`ParseReport.to_json`), sorted."""
    return sorted({str(name) for rep in reports for name in rep.get("gt_mask_parts") or ()})


def _remembered_parts(reports: Sequence[Mapping[str, Any]]) -> list[str]:
    """The parts any report took from memory (``remembered``, :meth:`StageExecutor._recall`)."""
    return sorted({str(r["part"]) for rep in reports for r in rep.get("remembered") or ()})


# --------------------------------------------------------------------------- environments

_ENV_CACHE: dict[tuple[str, tuple[int, int], int, bool, str], Any] = {}


def close_cached_envs() -> None:
    """Close this process's cached environments (also run at interpreter exit, before the
    GL context is torn down)."""
    for env in list(_ENV_CACHE.values()):
        env.close()
    _ENV_CACHE.clear()



def make_env(config: EpisodeConfig) -> Any:
    """A new MetaWorld environment for ``config`` (validates task and camera). The GL back end
    is chosen by :mod:`geomanip.envs.render` on import (egl, else osmesa, unless set)."""
    from geomanip.envs.metaworld import TASKS, MetaWorldEnv

    if config.task.removesuffix("-v3") not in TASKS:
        raise ConfigError(f"unknown MetaWorld task {config.task!r}; valid tasks: "
                          + ", ".join(TASKS))
    env = MetaWorldEnv(config.task, camera_size=tuple(config.image_size),  # type: ignore[arg-type]
                       max_steps=config.max_steps, record_video=config.video,
                       video_camera=config.camera)
    if config.camera not in env.cameras:
        env.close()
        raise ConfigError(f"unknown camera {config.camera!r}; valid cameras: "
                          + ", ".join(env.cameras))
    return _perturbed(env, config)


def _perturbed(env: Any, config: EpisodeConfig) -> Any:
    """``env`` behind :class:`~geomanip.envs.perturb.PerturbedEnv` when ``config.perturb``
    is set (raises ConfigError for a bad spec)."""
    if not config.perturb:
        return env
    from geomanip.envs.perturb import CameraPerturbation, PerturbedEnv

    return PerturbedEnv(env, CameraPerturbation.parse(config.perturb))


def cached_env(config: EpisodeConfig) -> Any:
    """The process's environment for ``config``'s task and settings, built on first use (a
    benchmark worker builds one environment per task and reuses it across seeds and camera
    perturbations; a perturbed config gets the cached environment behind a fresh
    :class:`~geomanip.envs.perturb.PerturbedEnv`)."""
    size = (int(config.image_size[0]), int(config.image_size[1]))
    key = (config.task, size, config.max_steps, config.video, config.camera if config.video else "")
    env = _ENV_CACHE.get(key)
    if env is None:
        close_cached_envs()  # one environment per process at a time
        import dataclasses

        env = make_env(dataclasses.replace(config, perturb=""))
        _ENV_CACHE[key] = env
        from geomanip.envs.render import close_before_gl_teardown

        close_before_gl_teardown(close_cached_envs)  # before any EGL display is terminated
    return _perturbed(env, config)


# --------------------------------------------------------------------------- the episode


def perceived_parts(program: TaskProgram) -> tuple[PartRef, ...]:
    """The parts an episode must perceive: grasp targets and every part a move stage's
    constraints name (the grasp stages' approach-direction references, e.g. the table, only
    shape the approach and are not perceived). The parts of a grasped object that later stages
    read are among the latter; the executor carries those with the hand.

    Each stage perceives only the parts it reads; a grasp also perceives, where it can, the
    parts of its target's object that later stages name (they are hidden by the hand
    afterwards). One of those that cannot be perceived is recorded as ``unresolved`` in that
    perception's report and fails only the stage that reads it
    (``StageExecutor._fresh_optional``)."""
    found: set[PartRef] = set()
    for st in program.stages:
        if st.grasp_target is not None:
            found.add(st.grasp_target)
        if st.kind is StageKind.MOVE:
            for c in st.constraints:
                found.update(r.part_ref for r in c.refs)
    return tuple(sorted(p for p in found if not p.is_robot))


_LIBRARY_CACHE: dict[tuple[str, str], tuple[Any, tuple[int, int]]] = {}


def _library_program(task: str, load: Any) -> Any:
    """The library program of ``task``, parsed once per process (per library folder) and
    parsed again only when its file changed (modification time or size); the parsed program is
    an immutable value."""
    from geomanip.planning.library import library_root

    key = (task, str(library_root(None)))
    cached = _LIBRARY_CACHE.get(key)
    if cached is not None:
        lib, stamp = cached
        try:
            st = Path(lib.path).stat()
            if (st.st_mtime_ns, st.st_size) == stamp:
                return lib
        except OSError:
            pass
    lib = load("metaworld", task)
    st = Path(lib.path).stat()
    _LIBRARY_CACHE[key] = (lib, (st.st_mtime_ns, st.st_size))
    return lib


def run_metaworld_episode(
    config: EpisodeConfig,
    *,
    program: TaskProgram | None = None,
    program_text: str | None = None,
    program_source: str | None = None,
    env: Any | None = None,
    compile_fn: Any | None = None,
    ask: Callable[[str, Observation], str] | None = None,
    scene: Any | None = None,
    program_dropped: Sequence[Mapping[str, Any]] = (),
) -> EpisodeResult:
    """Run one episode and return its record.

    The program's flows are checked before the episode starts
    (:func:`~geomanip.execution.conditions.check_flow_conditions`: every flow reads and every
    condition is decided by the default predicates, :mod:`geomanip.execution.predicates`, or
    by ``ask``). The episode stops at the first success, whatever stage it is in, and no flow
    condition is asked after it. An error during the episode — an unreadable or undecidable
    flow, a runaway loop (``max_transitions``), a perception or solver error — ends it: the
    result records ``error`` (type and message), ``success`` is the environment's flag.

    Args:
        config: task, seed, camera and limits.
        program: the program (default: the library's for ``config.task``).
        program_text: its text for the record (default: the library file's text).
        program_source: where it came from (default ``"library"``).
        env: an environment to use (default: this process's cached one for the task).
        compile_fn: the stage compiler (default: the typed ``compile_stage``; code mode passes
            :class:`~geomanip.execution.code_compile.CodeFallbackCompiler`).
        ask: a vision-language model's yes/no answer, ``ask(question, observation) -> text``,
            for flow conditions no predicate decides (None: such a condition is refused
            before the episode starts).
        scene: the vocabulary flow conditions' words are matched against
            (:class:`~geomanip.perception.selection.LabelSelector`; default: the task's), so a
            condition may name a scene object no stage names ("the nail is hammered into the
            block"); such a part is perceived for the condition like the program's.
        program_dropped: what the planner left out of the program (recorded as
            ``program.dropped``).

    Raises:
        ConfigError: unknown task or camera, or no library program for the task.
    """
    from geomanip.envs.metaworld_scene import metaworld_vocabulary
    from geomanip.execution.conditions import (
        AskWhenUndecided,
        PredicateRegistry,
        YesNoQuestion,
        check_flow_conditions,
    )
    from geomanip.execution.predicates import DefaultPredicates
    from geomanip.execution.stage_machine import MachineTrace, RunawayFlowError, run_program
    from geomanip.perception.object_names import unify_object_names
    from geomanip.perception.selection import LabelSelector
    from geomanip.planning.library import load_program

    if program is None:
        lib = _library_program(config.task, load_program)
        program, program_text, program_source = lib.program, lib.text, lib.source
    if program_text is None:
        from geomanip.program.text import print_program

        program_text = print_program(program)
    env = env if env is not None else (make_env(config) if config.video else cached_env(config))
    if config.camera not in env.cameras:
        raise ConfigError(f"unknown camera {config.camera!r}; valid cameras: "
                          + ", ".join(env.cameras))
    selector = (scene if scene is not None
                else LabelSelector.from_vocabulary(metaworld_vocabulary(config.task)))
    unified = unify_object_names(program, selector)
    program = unified.program
    predicates = DefaultPredicates.for_program(program, selector)
    registry = PredicateRegistry(sources=(predicates,))
    condition = AskWhenUndecided(registry, YesNoQuestion(ask) if ask is not None else None)
    error = ""
    condition_parts: tuple[PartRef, ...] = ()
    try:
        check_flow_conditions(program, registry, ask_model=ask is not None)
        condition_parts = _condition_parts(program, predicates)
    except GeomanipError as exc:
        error = f"{type(exc).__name__}: {exc}"
        log.warning("%s seed %d: program refused before the episode: %s", config.task,
                    config.seed, error)
    parts = tuple(dict.fromkeys((*perceived_parts(program), *condition_parts)))
    t0 = time.perf_counter()
    env.reset(config.seed)  # the adapter's reset makes the first render show this layout
    t_reset = time.perf_counter() - t0
    vocab_fn = getattr(env, "scene_vocabulary", None)
    perceiver = LabelPerceiver(env, config.task,
                               vocabulary=vocab_fn() if callable(vocab_fn) else None)
    # the adapter declares its robot: action space (6-DoF or position only), reach, shoulder
    settings_fn = getattr(env, "executor_settings", None)
    settings = dict(settings_fn()) if callable(settings_fn) else {}
    executor = StageExecutor(
        env, program, perceiver,
        ExecutorConfig(camera=config.camera, max_replans=config.max_replans,
                       observe_rgb=perceiver.needs_rgb or ask is not None,
                       self_calibrate=config.self_calibrate, **settings),
        parts=parts, compile_fn=compile_fn,
    )
    trace: MachineTrace | None = None
    if not error:
        executor.begin()
        stage_fn = _FlowStages(executor, env, program, condition_parts)
        try:
            trace = run_program(program, stage_fn, _Guarded(condition), max_transitions=50)
        except RunawayFlowError as exc:
            trace = exc.trace
            error = f"{type(exc).__name__}: {exc}"
        except GeomanipError as exc:
            error = f"{type(exc).__name__}: {exc}"
        if error:
            log.warning("%s seed %d camera %s: the episode ended in an error: %s", config.task,
                        config.seed, config.camera, error)
    wall = time.perf_counter() - t0
    timings = dict(executor.timings)
    timings["reset_s"] = t_reset
    timings["total_s"] = wall
    result = EpisodeResult(
        config=config,
        success=bool(env.success()),
        steps=int(env.steps),
        replans=executor.budget.used,
        replan_reasons=list(executor.budget.reasons),
        program_source=program_source or "library",
        program_text=program_text,
        stages=[r.to_json() for r in executor.records],
        perception=list(executor.perception_reports),
        gt_mask_parts=_gt_parts(executor.perception_reports),
        remembered_parts=_remembered_parts(executor.perception_reports),
        timings=timings,
        wall_s=wall,
        perceptions=executor.perceptions,
        completed=bool(trace.completed) if trace is not None and not error else False,
        trace_message=str(trace.message) if trace is not None else "",
        error=error,
        flow=[{"stage": v.stage, "iteration": v.iteration, "next": v.next_stage,
               "reason": v.reason} for v in (trace.visits if trace is not None else ())],
        object_names=unified.renames,
        program_dropped=[dict(d) for d in program_dropped],
        condition_parts=predicates.condition_mappings,
        calibration=_calibration_summary(executor.calibrator),
        frames=list(env.frames) if config.video else [],
    )
    if config.video:
        env.close()
    return result


def _calibration_summary(calibrator: Any) -> dict[str, Any]:
    """The result's ``calibration`` entry (empty without a calibrator)."""
    if calibrator is None:
        return {}
    fits = list(calibrator.fits)
    return {"correction": calibrator.correction.to_json(), "fits": len(fits),
            "accepted": sum(1 for f in fits if f.accepted),
            "seconds": round(sum(f.seconds for f in fits), 4),
            "each": [f.to_json() for f in fits]}


def _condition_parts(program: TaskProgram, predicates: Any) -> tuple[PartRef, ...]:
    """The perceived parts the program's flow conditions read (perceived at stage ends)."""
    from geomanip.execution.flow import flow_conditions

    found: list[PartRef] = []
    for _stage, text in flow_conditions(program):
        reading = predicates.reading(text)
        if reading is not None:
            found.extend(p for p in reading.parts if not p.is_robot)
    return tuple(dict.fromkeys(found))


class _Guarded:
    """A condition whose every failure is a FlowError naming the condition (an exception
    from deciding a flow must end the episode as a recorded failure, never escape it)."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner

    def evaluate(self, condition_text: str, context: Any) -> bool:
        from geomanip.errors import FlowError

        try:
            return bool(self.inner.evaluate(condition_text, context))
        except FlowError:
            raise
        except Exception as exc:  # a predicate's own failure becomes the episode's error
            raise FlowError(
                f"stage {context.stage}: deciding the flow condition '{condition_text}' failed: "
                f"{type(exc).__name__}: {exc}"
            ) from exc


class _FlowStages:
    """The executor as the stage machine's ``execute_stage``, with what flow needs: an outcome
    is ``finished`` once the episode is over (success or no steps left), and a stage with a
    flow condition carries the :class:`~geomanip.execution.predicates.Scene` (clouds now, at
    the stage start and at the episode's first observation, and the robot's state)."""

    def __init__(self, executor: StageExecutor, env: Any, program: TaskProgram,
                 condition_parts: Sequence[PartRef]) -> None:
        self.executor = executor
        self.env = env
        self.program = program
        self.condition_parts = tuple(condition_parts)
        self.first: dict[PartRef, np.ndarray] | None = None
        self.asks = any(st.flow is not None for st in program.stages)

    def __call__(self, number: int, stage: Any, context: Any) -> Any:
        import dataclasses

        from geomanip.execution.stage_machine import StageOutcome

        if self.first is None and self.asks and self.condition_parts:
            # The episode's first observation of the parts conditions read (before any step).
            _obs, clouds = self.executor.perceive_now(self.condition_parts)
            self.first = {p: np.asarray(v) for p, v in clouds.current.items()}
        outcome: StageOutcome = self.executor(number, stage, context)
        if self.executor.done:
            why = "task success observed" if self.env.success() else "the step budget ran out"
            return dataclasses.replace(outcome, finished=True, message=outcome.message or why)
        if outcome.failed or stage.flow is None:
            return outcome
        state = dict(outcome.state)
        state["scene"] = self._scene(stage, outcome)
        return dataclasses.replace(outcome, state=state)

    def _scene(self, stage: Any, outcome: Any) -> Any:
        from geomanip.execution.predicates import RobotState, Scene

        ex = self.executor
        obs = outcome.observation
        pose = obs.ee_pose if obs is not None else ex.observe_pose()
        opening = float(obs.gripper_opening) if obs is not None else float("nan")
        touch = getattr(self.env, "holding", None)
        robot = RobotState(
            ee_pose=pose, gripper_opening=opening, gripper_closed=ex.gripper_closed,
            holding=ex.holding, touch_holding=bool(touch()) if callable(touch) else None,
            held_unfelt=ex.held_unfelt,
            empty_closed_opening=ex.config.empty_closed_opening,
        )
        clouds = outcome.state.get("clouds")
        current = dict(clouds.current) if clouds is not None else {}
        start = dict(clouds.initial) if clouds is not None else {}
        return Scene(robot=robot, clouds=current, stage_start=start, first=self.first or {},
                     stage=stage, home=ex.home)


def write_video(frames: Sequence[np.ndarray], path: Path, fps: int = 40) -> None:
    """Write upright RGB ``frames`` to an H.264 MP4 at ``path``."""
    import imageio.v2 as imageio

    if not frames:
        raise ConfigError("no frames were recorded; run with video enabled")
    path.parent.mkdir(parents=True, exist_ok=True)
    with imageio.get_writer(str(path), fps=fps, codec="libx264", quality=7,
                            macro_block_size=8) as writer:
        for frame in frames:
            writer.append_data(np.ascontiguousarray(frame))  # type: ignore[attr-defined]
