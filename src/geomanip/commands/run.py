"""``geomanip run metaworld:<task>`` / ``libero:<suite>/<task>``: one episode, planned by the
library (default), a program file or a model, recorded.

    geomanip run metaworld:basketball --seed 3 --camera corner2 --out runs/bb3 --video
    geomanip run "libero:libero_goal/turn on the stove" --init 7 --out runs/stove7 --video
    geomanip run libero:libero_spatial/0 --init 0 --program my_program.txt --out runs/sp0

A LIBERO target is ``libero:<suite>/<task number or words>`` (:func:`geomanip.envs.libero_tasks.
resolve_task`); ``--init I`` picks the benchmark's init state (0..49), ``--camera`` one of
:data:`LIBERO_CAMERAS` (default agentview), ``--image-size`` defaults to 256x256 and
``--max-steps`` to the suite's protocol budget. A LIBERO run also writes ``DIR/program.txt``
(the program that ran). ``--program FILE`` runs a program file instead of the library's (any
target); ``--perturb`` and ``--planner llm`` are MetaWorld only.

writes ``DIR/result.json`` (success, steps, replans, the program's source and text, every
stage's solves and tracking, the perception reports with the parts that used the
ground-truth-mask fallback, timings) and, with ``--video``, ``DIR/video.mp4`` (frames from the
episode's camera, flipped upright for display). Prints a one-line summary.

Every run that gets past its arguments writes ``result.json``, also when it fails: an error
while planning or during the episode (an unreadable or undecidable flow, a runaway loop, a
model that gave no usable program, …) is recorded under ``"error"`` with ``"success": false``
(or the environment's flag, when the task had already succeeded), and the exit status is 1.
When the model gave no usable program, ``llm_attempts`` lists the records of its attempts
(``DIR/llm/plan_001/plan_attempt_N.json``: question, answer, why it was refused). An
unexpected exception (a bug) is recorded the same way and then raised. A program accepted
with parts left out after the repair budget lists them under ``program.dropped``.
Exit status 0: the episode ran (``success`` says whether the task was achieved); 2: a bad
argument.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path
from typing import Any

from geomanip.errors import ConfigError

log = logging.getLogger(__name__)

SUITES = ("metaworld", "libero")
"""Environments ``run`` knows, as the part before the colon of its target."""

PERCEPTION_CAMERAS = ("corner", "corner2", "corner3", "corner4", "topview")
"""Cameras an episode may perceive through (MetaWorld's fixed cameras): the adapter's
:data:`geomanip.envs.metaworld.PERCEPTION_CAMERAS`, written out so that building the command
line does not import MuJoCo (a test keeps the two equal)."""


LIBERO_CAMERAS = ("agentview", "frontview", "birdview", "sideview", "robot0_eye_in_hand")
"""Cameras a LIBERO episode may perceive through: the adapter's
:data:`geomanip.envs.libero.PERCEPTION_CAMERAS`, written out for the same reason (a test keeps
the two equal)."""

METAWORLD_DEFAULTS = {"camera": "corner", "max_steps": 500, "image_size": "320x240"}
"""MetaWorld's defaults of the flags whose default depends on the target."""


def check_libero_camera(camera: str) -> None:
    """Raises ConfigError unless ``camera`` is one of :data:`LIBERO_CAMERAS`."""
    if camera not in LIBERO_CAMERAS:
        raise ConfigError(f"unknown LIBERO camera {camera!r}; valid cameras: "
                          f"{', '.join(LIBERO_CAMERAS)}")


def parse_image_size(text: str) -> tuple[int, int]:
    """``"320x240"`` → (320, 240).

    Raises:
        ConfigError: not ``WIDTHxHEIGHT`` with positive integers.
    """
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ConfigError(f"--image-size {text!r}: expected WIDTHxHEIGHT, e.g. 320x240") from None
    if w <= 0 or h <= 0 or w > 4096 or h > 4096:
        raise ConfigError(f"--image-size {text!r}: width and height must be in 1..4096")
    return w, h


def check_limits(max_replans: int, max_steps: int) -> None:
    """Validate ``--max-replans`` (≥ 0) and ``--max-steps`` (1..500, MetaWorld's horizon).

    Raises:
        ConfigError: either is out of range (the message gives the value and the range).
    """
    if max_replans < 0:
        raise ConfigError(f"--max-replans must be ≥ 0, got {max_replans}")
    if not 1 <= max_steps <= 500:
        raise ConfigError(f"--max-steps must be in 1..500 (MetaWorld's horizon), got {max_steps}")


def parse_target(text: str) -> tuple[str, str]:
    """``"metaworld:basketball"`` → ("metaworld", "basketball"), validated.

    Raises:
        ConfigError: unknown suite or task (the message lists the valid ones).
    """
    from geomanip.planning.library import library_tasks

    suite, sep, task = text.partition(":")
    if not sep or suite not in SUITES:
        raise ConfigError(f"target {text!r}: expected <suite>:<task> with suite one of "
                          f"{', '.join(SUITES)}, e.g. metaworld:basketball or "
                          "libero:libero_goal/7")
    if suite == "libero":
        from geomanip.envs.libero_tasks import resolve_task

        return suite, resolve_task(task).key
    task = task.removesuffix("-v3")
    tasks = library_tasks(suite)
    if task not in tasks:
        raise ConfigError(f"unknown {suite} task {task!r}; valid tasks: {', '.join(tasks)}")
    return suite, task


def register(subparsers: Any, bench_subparsers: Any) -> None:
    """Add the ``run`` command."""
    p = subparsers.add_parser(
        "run", help="run one episode (built-in program, or --planner llm) and record it",
        description="Run one episode of a task with its library program (or one a model writes, "
        "--planner llm); write result.json "
                    "(and video.mp4 with --video) into --out.",
    )
    p.add_argument("target", help="<suite>:<task>, e.g. metaworld:basketball or "
                   "'libero:libero_goal/turn on the stove' (a LIBERO task by number or words)")
    p.add_argument("--seed", type=int, default=0, help="MetaWorld layout seed (default 0)")
    p.add_argument("--init", type=int, default=None,
                   help="LIBERO init state, 0..49 (default 0)")
    p.add_argument("--camera", default=None,
                   help=f"the one camera perceived through: {', '.join(PERCEPTION_CAMERAS)} "
                        f"(default corner); LIBERO: {', '.join(LIBERO_CAMERAS)} (default "
                        "agentview)")
    p.add_argument("--out", required=True, metavar="DIR", help="directory for result.json")
    p.add_argument("--video", action="store_true", help="also write DIR/video.mp4")
    p.add_argument("--max-replans", type=int, default=5, help="replans allowed (default 5)")
    p.add_argument("--max-steps", type=int, default=None,
                   help="steps allowed (default 500; LIBERO: the suite's budget)")
    p.add_argument("--image-size", default=None,
                   help="WIDTHxHEIGHT (default 320x240; LIBERO 256x256)")
    p.add_argument("--program", default=None, metavar="FILE",
                   help="run this program file (the paper's text format) instead of the "
                        "library's")
    from geomanip.envs.perturb import valid_keys

    p.add_argument("--perturb", default="", metavar="SPEC",
                   help="perturb what the camera reports, e.g. 'extrinsic-rot-deg=3,"
                   f"depth-scale=1.03'; keys: {valid_keys()}")
    p.add_argument("--no-self-calibration", action="store_true",
                   help="use the camera's reported extrinsics and depth as they are (by "
                   "default they are corrected online from the robot seen in the images)")
    from geomanip.commands.planner_args import add_planner_arguments

    add_planner_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the episode and write its record; exit status 0 when the episode ran, whether or
    not the task succeeded (the record says), 1 when it ended in an error (result.json still
    written, with the error), 2 on a bad argument."""
    from geomanip.execution.episode import EpisodeConfig, run_metaworld_episode

    suite, task = parse_target(args.target)
    if suite == "libero":
        return run_libero(args, task)
    if args.init is not None:
        raise ConfigError("--init is the LIBERO init state; a MetaWorld layout is --seed S")
    for name, value in METAWORLD_DEFAULTS.items():
        if getattr(args, name, None) is None:
            setattr(args, name, value)
    program_file = read_program_file(args.program)
    if args.camera not in PERCEPTION_CAMERAS:
        raise ConfigError(f"unknown camera {args.camera!r}; valid cameras: "
                          f"{', '.join(PERCEPTION_CAMERAS)}")
    check_limits(args.max_replans, args.max_steps)
    size = parse_image_size(args.image_size)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from geomanip.envs.perturb import canonical_spec

    config = EpisodeConfig(task=task, seed=args.seed, camera=args.camera,
                           max_replans=args.max_replans, max_steps=args.max_steps,
                           image_size=size, video=bool(args.video),
                           perturb=canonical_spec(args.perturb),
                           self_calibrate=not args.no_self_calibration)
    from geomanip.bench.metaworld_runner import write_json_atomic
    from geomanip.commands.planner_args import planner_from_args
    from geomanip.errors import GeomanipError
    from geomanip.planning.planner import LibraryPlanner, run_planned_episode

    try:
        planner = planner_from_args(args, out / "llm")
        if program_file is not None:
            if not isinstance(planner, LibraryPlanner):
                raise ConfigError("--program runs a program file; it does not go with "
                                  "--planner llm")
            result = run_metaworld_episode(config, program=program_file[0],
                                           program_text=program_file[1],
                                           program_source="file")
        elif isinstance(planner, LibraryPlanner):
            result = run_metaworld_episode(config)
        else:
            result = run_planned_episode(planner, config)
    except ConfigError:
        raise
    except Exception as exc:  # every run that got past its arguments leaves its record
        error = f"{type(exc).__name__}: {exc}"
        doc = failed_result(config, error, planner=str(getattr(args, "planner", "library")),
                            attempts=attempt_records(out / "llm"))
        write_json_atomic(out / "result.json", doc)
        if not isinstance(exc, GeomanipError):
            log.error("run ended in an unexpected error (recorded in %s)", out / "result.json")
            raise
        print(f"metaworld:{task} seed {args.seed} camera {args.camera}: error → "
              f"{out / 'result.json'}\n  {error[:500]}")
        return 1
    doc = result.to_json()
    doc["llm_attempts"] = attempt_records(out / "llm")
    code = write_result(result, doc, out, video=args.video,
                        label=f"metaworld:{task} seed {args.seed} camera {args.camera}")
    log.info("result: %s", json.dumps({k: doc[k] for k in ("success", "steps", "replans")}))
    return code


def write_result(result: Any, doc: dict[str, Any], out: Path, *, video: bool, label: str) -> int:
    """Write ``DIR/video.mp4`` (when ``video`` and frames were recorded) and ``DIR/result.json``
    (``doc``, with the video's path), print the run's one-line outcome under ``label``;
    returns the exit status (1 when the episode ended in an error)."""
    from geomanip.bench.metaworld_runner import write_json_atomic
    from geomanip.execution.episode import write_video

    if video and result.frames:
        path = out / "video.mp4"
        write_video(result.frames, path)
        doc["video"] = str(path)
    write_json_atomic(out / "result.json", doc)
    status = "success" if result.success else "failure"
    print(f"{label}: {status} in {result.steps} steps, {result.replans} replans, "
          f"{result.wall_s:.2f} s → {out / 'result.json'}")
    if result.error:
        print(f"  error: {result.error[:500]}")
        return 1
    return 0


def attempt_records(run_dir: Path) -> list[str]:
    """The model attempts recorded under ``run_dir`` (``plan_001/plan_attempt_1.json``, …),
    as paths, sorted (empty when there are none)."""
    if not run_dir.is_dir():
        return []
    return sorted(str(p) for p in run_dir.rglob("*_attempt_*.json"))


def failed_result(config: Any, error: str, *, planner: str = "library",
                  attempts: list[str] | None = None) -> dict[str, Any]:
    """The result.json of a run that ended in ``error`` before an episode record existed
    (e.g. the model gave no usable program after the repair attempts): the protocol,
    ``success`` false, the error, and the model attempts' records (``llm_attempts``, paths;
    each holds the question, the answer and why it was refused)."""
    return {
        "task": config.task, "seed": config.seed, "camera": config.camera, "success": False,
        "steps": 0, "replans": 0, "replan_reasons": [],
        "protocol": {"max_replans": config.max_replans, "max_steps": config.max_steps,
                     "image_size": list(config.image_size)},
        "program": {"source": planner, "text": "", "object_names": {}, "dropped": [],
                    "condition_parts": {}},
        "stages": [],
        "perception": {"gt_mask_parts": [], "perceptions": 0, "reports": []},
        "timings": {}, "wall_s": 0.0, "completed": False, "message": error, "flow": [],
        "error": error, "llm_attempts": list(attempts or []),
    }


def read_program_file(path: str | None) -> tuple[Any, str] | None:
    """``--program FILE``: the parsed program and its text (None without the flag).

    Raises:
        ConfigError: the file cannot be read.
        ProgramError: it does not parse (with its path, line and column).
    """
    if path is None:
        return None
    from geomanip.errors import ProgramError
    from geomanip.program.text import parse_program

    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"--program {path}: cannot read it ({exc.strerror})") from None
    try:
        return parse_program(text), text
    except ProgramError as exc:
        err = ProgramError(f"{path}: {exc}")
        err.line, err.column, err.expected = exc.line, exc.column, exc.expected
        raise err from exc


def run_libero(args: argparse.Namespace, task_key: str) -> int:
    """``run libero:<suite>/<task>``: one LIBERO episode (init state ``--init``) with the
    library's program or ``--program FILE``; writes result.json, program.txt and, with
    ``--video``, video.mp4 into ``--out``. Exit status as :func:`run`."""
    from geomanip.envs.libero_tasks import INIT_STATES, resolve_task

    task = resolve_task(task_key)
    init = 0 if args.init is None else int(args.init)
    if not 0 <= init < INIT_STATES:
        raise ConfigError(f"--init {init}: LIBERO's init states are 0..{INIT_STATES - 1}")
    camera = args.camera or "agentview"
    check_libero_camera(camera)
    if args.max_replans < 0:
        raise ConfigError(f"--max-replans must be ≥ 0, got {args.max_replans}")
    if args.max_steps is not None and args.max_steps < 1:
        raise ConfigError(f"--max-steps must be ≥ 1, got {args.max_steps}")
    if getattr(args, "perturb", ""):
        raise ConfigError("--perturb is MetaWorld only for now; a LIBERO run takes no --perturb")
    if (getattr(args, "planner", "library") or "library") != "library":
        raise ConfigError("--planner llm is MetaWorld only for now; a LIBERO run uses the "
                          "library's program or --program FILE")
    size = parse_image_size(args.image_size or "256x256")
    program_file = read_program_file(args.program)
    if program_file is None:  # a missing library program is a bad argument, before any run
        from geomanip.execution.libero_episode import libero_library_program

        lib = libero_library_program(task)
        program_file = (lib.program, lib.text)
        source = lib.source
    else:
        source = "file"
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "program.txt").write_text(program_file[1], encoding="utf-8")
    from geomanip.bench.metaworld_runner import write_json_atomic
    from geomanip.errors import GeomanipError
    from geomanip.execution.libero_episode import LiberoEpisodeConfig, run_libero_episode

    config = LiberoEpisodeConfig(task=task.key, init=init, camera=camera,
                                 max_replans=args.max_replans, image_size=size,
                                 video=bool(args.video),
                                 self_calibrate=not args.no_self_calibration,
                                 max_steps=args.max_steps)
    about = {"suite": task.suite, "index": task.index, "language": task.language,
             "init": init, "max_steps": args.max_steps or task.max_steps,
             "program_file": str(args.program) if args.program else None}
    label = f"libero:{task.key} ({task.language}) init {init} camera {camera}"
    try:
        result = run_libero_episode(config, program=program_file[0],
                                    program_text=program_file[1], program_source=source)
    except ConfigError:
        raise
    except Exception as exc:  # every run that got past its arguments leaves its record
        error = f"{type(exc).__name__}: {exc}"
        doc = libero_failed_result(config, about, error, program_text=program_file[1],
                                   source=source)
        write_json_atomic(out / "result.json", doc)
        if not isinstance(exc, GeomanipError):
            log.error("run ended in an unexpected error (recorded in %s)", out / "result.json")
            raise
        print(f"{label}: error → {out / 'result.json'}\n  {error[:500]}")
        return 1
    doc = result.to_json()
    doc["libero"] = about
    return write_result(result, doc, out, video=args.video, label=label)


def libero_failed_result(config: Any, about: dict[str, Any], error: str, *,
                         program_text: str, source: str) -> dict[str, Any]:
    """The result.json of a LIBERO run that ended in ``error`` before an episode record
    existed: the same keys as a finished run's, ``success`` false."""
    return {
        "task": config.task, "seed": config.init, "camera": config.camera, "success": False,
        "steps": 0, "replans": 0, "replan_reasons": [],
        "protocol": {"max_replans": config.max_replans, "max_steps": about["max_steps"],
                     "image_size": list(config.image_size), "perturb": "",
                     "self_calibrate": config.self_calibrate},
        "program": {"source": source, "text": program_text, "object_names": {},
                    "dropped": [], "condition_parts": {}},
        "stages": [],
        "perception": {"gt_mask_parts": [], "perceptions": 0, "reports": []},
        "timings": {}, "wall_s": 0.0, "completed": False, "message": error, "flow": [],
        "error": error, "libero": about,
    }
