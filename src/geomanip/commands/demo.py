"""``geomanip demo``: the main job on built-in defaults — a MetaWorld episode and a solver picture.

The episode is ``geomanip run metaworld:basketball --seed 0 --camera corner --video`` into
``DIR/metaworld-basketball-seed0``. The solver picture: the paper's knife-above-carrot stage,
solved and drawn into ``DIR/solver``.

The stage is parsed from the paper's text form (:func:`geomanip.program.text.parse_program`),
compiled against synthetic clouds of a table, a carrot and a grasped kitchen knife
(:mod:`geomanip.bench.solver_problems`), solved with :func:`solve_subgoal`, and drawn offscreen
(matplotlib's Agg canvas, no display needed): the parts at the start and at the solved pose and
the gripper's approach (red) and binormal (green) axes. ``--solver-only`` (or
:func:`solver_demo`) runs only this part.
"""

from __future__ import annotations

import argparse
import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from geomanip.geometry.pose import Pose
from geomanip.solver.result import SolveResult

log = logging.getLogger(__name__)

KNIFE_PROGRAM = """\
- "cut the carrot with the kitchen knife":
  - "hang the knife above the carrot" stage: (stage 2)
    - <"sub-goal constraints", "the center of the blade of the kitchen knife", "the center of the body of the carrot", "the center of the blade of the kitchen knife is directly above the center of the body of the carrot by 10 cm">
    - <"sub-goal constraints", "the axis of the body of the carrot", "the plane of the blade of the kitchen knife", "the axis of the body of the carrot is perpendicular to the plane of the blade of the kitchen knife">
    - <"sub-goal constraints", "the heading direction of the blade of the kitchen knife", "the plane of the surface of the table", "the heading direction of the blade of the kitchen knife is parallel to the plane of the surface of the table">
"""
"""The paper's knife-above-carrot stage in its text form (appendix; 10 cm as in sec. 3)."""


@dataclass(frozen=True)
class SolverDemoResult:
    """What :func:`solver_demo` wrote and solved.

    Attributes:
        image: the PNG picture.
        summary: the JSON summary (pose, per-term costs, timing).
        result: the sub-goal solve.
    """

    image: Path
    summary: Path
    result: SolveResult


def solver_demo(out_dir: Path | str) -> SolverDemoResult:
    """Parse, compile, solve and draw the knife-above-carrot stage into ``out_dir``."""
    from geomanip.bench.solver_problems import knife_above_carrot
    from geomanip.constraints.compile import compile_stage
    from geomanip.program.text import parse_program
    from geomanip.solver.subgoal import solve_subgoal

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    program = parse_program(KNIFE_PROGRAM)
    stage = program.stages[0]
    scene = knife_above_carrot(0, 2000)
    compiled = compile_stage(stage, scene.clouds, scene.start_pose, scene.grasped)
    result = solve_subgoal(compiled.subgoal, compiled.start_pose)
    for name, cost in result.costs.items():
        log.info("cost %.2e (tolerance %.1e): %s", cost, result.tolerances[name], name)
    log.info("solved=%s in %.1f ms, %d restart(s)", result.satisfied, 1000 * result.wall_time_s, result.restarts_used)
    image = out / "solver_demo.png"
    _draw(image, scene.clouds.current, scene.moving, scene.start_pose, result.pose, stage.name)
    summary = out / "solver_demo.json"
    summary.write_text(json.dumps(_summary(stage.name, scene.start_pose, result), indent=2) + "\n")
    log.info("wrote %s and %s", image, summary)
    return SolverDemoResult(image=image, summary=summary, result=result)


def _summary(stage_name: str, start: Pose, r: SolveResult) -> dict[str, Any]:
    return {
        "stage": stage_name,
        "start": {"translation": start.translation.tolist(), "quat_wxyz": start.quat_wxyz.tolist()},
        "solved": {"translation": r.pose.translation.tolist(), "quat_wxyz": r.pose.quat_wxyz.tolist()},
        "satisfied": r.satisfied,
        "costs": dict(r.costs),
        "tolerances": dict(r.tolerances),
        "regularizer_translation": r.regularizer_translation,
        "regularizer_rotation": r.regularizer_rotation,
        "objective": r.objective,
        "wall_time_s": r.wall_time_s,
        "restarts_used": r.restarts_used,
        "iterations": r.iterations,
    }


def _draw(path: Path, clouds: Any, moving: frozenset[Any], start: Pose, solved: Pose, title: str) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 7), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    T = solved.compose(start.inverse())
    colors = ["tab:orange", "tab:blue", "tab:purple", "tab:brown", "tab:olive", "tab:cyan"]
    rng = np.random.default_rng(0)
    for i, (part, pts) in enumerate(sorted(clouds.items())):
        if part.is_robot:
            continue
        sub = pts[rng.choice(len(pts), size=min(len(pts), 600), replace=False)]
        c = colors[i % len(colors)]
        if part in moving:
            ax.scatter(*sub.T, s=1, c=c, alpha=0.15)
            ax.scatter(*T.apply(sub).T, s=2, c=c, label=f"{part.key} (solved)")
        else:
            ax.scatter(*sub.T, s=2, c=c, alpha=0.6 if part.part != "surface" else 0.1, label=part.key)
    for pose, label, alpha in ((start, "start", 0.4), (solved, "solved", 1.0)):
        t = pose.translation
        a, b = pose.rotation[:, 2] * 0.08, pose.rotation[:, 1] * 0.05
        ax.quiver(*t, *a, color="red", alpha=alpha)
        ax.quiver(*t, *b, color="green", alpha=alpha)
        ax.text(*t, f" gripper {label}", fontsize=8, alpha=alpha)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(f"{title}: start (faded) → solved; approach red, binormal green", fontsize=9)
    pts_all = np.concatenate([p for k, p in clouds.items() if k.part != "surface"])
    lo, hi = pts_all.min(0) - 0.05, pts_all.max(0) + 0.05
    span = float((hi - lo).max())
    mid = (lo + hi) / 2
    ax.set_xlim(mid[0] - span / 2, mid[0] + span / 2)
    ax.set_ylim(mid[1] - span / 2, mid[1] + span / 2)
    ax.set_zlim(max(mid[2] - span / 2, -0.01), max(mid[2] - span / 2, -0.01) + span)
    ax.legend(loc="upper left", fontsize=7, markerscale=4)
    fig.savefig(path)


def register(subparsers: Any, bench_subparsers: Any) -> None:
    """Add the ``demo`` command."""
    p = subparsers.add_parser(
        "demo",
        help="run one MetaWorld episode (basketball, seed 0) with video, and the solver demo",
        description="Run the main job on its built-in defaults: one MetaWorld episode "
        "(basketball, seed 0, camera corner, the built-in program) with a video, plus the "
        "knife-above-carrot solver picture.",
    )
    p.add_argument("--out", default="runs/demo", metavar="DIR", help="output folder (default runs/demo)")
    p.add_argument("--task", default="basketball", help="MetaWorld task (default basketball)")
    p.add_argument("--seed", type=int, default=0, help="layout seed (default 0)")
    p.add_argument("--camera", default="corner", help="camera (default corner)")
    p.add_argument("--solver-only", action="store_true",
                   help="only the solver demo (no simulator)")  # fmt: skip
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the episode (unless ``--solver-only``) and the solver demo; print where they wrote."""
    out = Path(args.out)
    res = solver_demo(out / "solver")
    r = res.result
    for name, cost in r.costs.items():
        print(f"{cost:9.2e}  (tol {r.tolerances[name]:.0e})  {name}")
    print(f"satisfied: {r.satisfied}; {1000 * r.wall_time_s:.1f} ms; restarts {r.restarts_used}")
    print(f"solver demo: wrote {res.image} and {res.summary}")
    if args.solver_only:
        return 0
    from geomanip.commands import run as run_command

    episode_dir = out / f"metaworld-{args.task}-seed{args.seed}"
    # The run command's own parser gives every flag it has its default (a flag added to
    # `run` later cannot be missing here).
    parser = argparse.ArgumentParser(prog="geomanip")
    run_command.register(parser.add_subparsers(), None)
    episode_args = parser.parse_args([
        "run", f"metaworld:{args.task}", "--seed", str(args.seed), "--camera", args.camera,
        "--out", str(episode_dir), "--video",
    ])
    for name, value in vars(args).items():  # planner flags etc., when the parser has them
        if not hasattr(episode_args, name):
            setattr(episode_args, name, value)
    status = run_command.run(episode_args)
    print(f"episode: video {episode_dir / 'video.mp4'}, result {episode_dir / 'result.json'}")
    return status
