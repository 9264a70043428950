"""``geomanip run metaworld:<task>``: one episode, planned by the library (default) or a model, recorded.

    geomanip run metaworld:basketball --seed 3 --camera corner2 --out runs/bb3 --video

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

SUITES = ("metaworld",)
"""Environments ``run`` knows, as the part before the colon of its target."""

PERCEPTION_CAMERAS = ("corner", "corner2", "corner3", "corner4", "topview")
"""Cameras an episode may perceive through (MetaWorld's fixed cameras): the adapter's
:data:`geomanip.envs.metaworld.PERCEPTION_CAMERAS`, written out so that building the command
line does not import MuJoCo (a test keeps the two equal)."""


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
                          f"{', '.join(SUITES)}, e.g. metaworld:basketball")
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
    p.add_argument("target", help="<suite>:<task>, e.g. metaworld:basketball")
    p.add_argument("--seed", type=int, default=0, help="layout seed (default 0)")
    p.add_argument("--camera", default="corner",
                   help=f"the one camera perceived through: {', '.join(PERCEPTION_CAMERAS)} "
                        "(default corner)")
    p.add_argument("--out", required=True, metavar="DIR", help="directory for result.json")
    p.add_argument("--video", action="store_true", help="also write DIR/video.mp4")
    p.add_argument("--max-replans", type=int, default=5, help="replans allowed (default 5)")
    p.add_argument("--max-steps", type=int, default=500, help="steps allowed (default 500)")
    p.add_argument("--image-size", default="320x240", help="WIDTHxHEIGHT (default 320x240)")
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
    from geomanip.execution.episode import EpisodeConfig, run_metaworld_episode, write_video

    _suite, task = parse_target(args.target)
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
        if isinstance(planner, LibraryPlanner):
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
    if args.video and result.frames:
        video = out / "video.mp4"
        write_video(result.frames, video)
        doc["video"] = str(video)
    write_json_atomic(out / "result.json", doc)
    status = "success" if result.success else "failure"
    print(f"metaworld:{task} seed {args.seed} camera {args.camera}: {status} in {result.steps} "
          f"steps, {result.replans} replans, {result.wall_s:.2f} s → {out / 'result.json'}")
    log.info("result: %s", json.dumps({k: doc[k] for k in ("success", "steps", "replans")}))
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
