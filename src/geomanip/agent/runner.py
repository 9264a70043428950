"""Execute a program in the scene's own simulator and record the run; collect data over seeds.

:func:`run_program` runs one episode (:func:`~geomanip.execution.episode.run_metaworld_episode`
or :func:`~geomanip.execution.libero_episode.run_libero_episode`) with the scene's own
environment on its simulator thread, then resets the scene to its seed (the preview's
observation is the initial one again). The run directory holds

* ``result.json`` — the episode's record (``EpisodeResult.to_json()``; an episode that could
  not start records its error the same way as ``geomanip run`` does);
* ``program.txt`` — the program text that ran;
* ``video.mp4`` — the episode from the scene's camera, upright (the environment is built with
  ``record_video=True``; frames every 2 steps in MetaWorld, 4 in LIBERO);
* ``trajectory.npz`` — the data-collection record. The adapters step their controller inside
  ``execute``, so the record is per commanded motion (each call of ``execute``), with
  the grasp / release events and every stage's solved goal:

  ============================  =====================================================
  ``command_start_step`` (K,)   environment step when motion ``k`` was commanded
  ``command_end_step`` (K,)     step when it ended
  ``command_gripper_closed``    (K,) bool: the fingers were commanded closed
  ``command_target`` (K, 3)     the motion's last waypoint (world, metres)
  ``command_target_rot``        (K, 3, 3) its gripper rotation
  ``reached_pos`` (K, 3)        the gripper's position when the motion ended
  ``reached_rot`` (K, 3, 3)     its rotation
  ``waypoint_pos`` (W, 3)       every waypoint sent, in order; ``waypoint_rot`` (W, 3, 3)
  ``waypoint_command`` (W,)     the motion each waypoint belongs to
  ``event_step`` (E,)           step of each grasp / release; ``event_kind`` (E,) str;
                                ``event_result`` (E,) bool (grasp: the fingers stopped
                                on something)
  ``stage_number`` (S,)         per stage execution (the result's ``stages``) ...
  ``stage_goal`` (S, 3)         ... its last solved sub-goal position (NaN: none, e.g.
                                a grasp or release)
  ``success``, ``steps``        the outcome
  ============================  =====================================================

* ``<run_dir>.zip`` beside it — the whole directory, for download.

:func:`collect` runs one program over several seeds of the scene's task and camera (the
paper's data collection): one run directory per seed (``seed_003/``), ``dataset.json`` (one
row per seed: seed, success, steps, replans, wall_s, the files) and a zip of it all.
"""

from __future__ import annotations

import functools
import json
import logging
import time
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from geomanip.agent.scene import Scene
from geomanip.errors import AgentError, ConfigError, GeomanipError
from geomanip.geometry.pose import Pose
from geomanip.program.ir import TaskProgram

log = logging.getLogger(__name__)

SAMPLED_FRAMES = 6
"""Frames of a run kept in :attr:`RunOutcome.frames` (evenly spaced, the last included)."""


@dataclass(frozen=True)
class RunOutcome:
    """One executed run.

    Attributes:
        success: the task's success flag was raised.
        steps: environment steps used.
        replans: replans spent.
        wall_s: the episode's wall time, seconds.
        result: the result.json document.
        run_dir: the run directory.
        video: its video.mp4 (``None`` when no frame was recorded).
        archive: the zip of the run directory.
        summary: the outcome in one line.
        frames: a few upright frames of the video (for the model's failure analysis).
    """

    success: bool
    steps: int
    replans: int
    wall_s: float
    result: dict[str, Any]
    run_dir: Path
    video: Path | None
    archive: Path
    summary: str
    frames: list[NDArray[np.uint8]] = field(default_factory=list, repr=False)


class _Recording:
    """The environment behind a recorder of what the executor commands (every ``execute``,
    ``grasp`` and ``release``); everything else passes through."""

    def __init__(self, env: Any) -> None:
        self._env = env
        self.commands: list[dict[str, Any]] = []
        self.events: list[tuple[int, str, bool]] = []
        inner = env.execute

        # the executor reads which keywords ``execute`` takes from its signature: keep it
        @functools.wraps(inner)
        def execute(waypoints: Sequence[Pose], *args: Any, **kwargs: Any) -> Any:
            return self._execute(inner, waypoints, *args, **kwargs)

        self.execute = execute

    def __getattr__(self, name: str) -> Any:
        return getattr(self._env, name)

    def _execute(self, inner: Any, waypoints: Sequence[Pose], *args: Any, **kwargs: Any) -> Any:
        start = int(self._env.steps)
        gripper_closed = bool(kwargs.get("gripper_closed", args[0] if args else False))
        try:
            return inner(waypoints, *args, **kwargs)
        finally:
            pose = self._env.ee_pose()
            self.commands.append({"start": start, "end": int(self._env.steps),
                                  "closed": bool(gripper_closed),
                                  "waypoints": [(np.asarray(w.translation, dtype=np.float64),
                                                 np.asarray(w.rotation, dtype=np.float64))
                                                for w in waypoints],
                                  "reached": (np.asarray(pose.translation, dtype=np.float64),
                                              np.asarray(pose.rotation, dtype=np.float64))})

    def grasp(self, *args: Any, **kwargs: Any) -> bool:
        ok = bool(self._env.grasp(*args, **kwargs))
        self.events.append((int(self._env.steps), "grasp", ok))
        return ok

    def release(self, *args: Any, **kwargs: Any) -> None:
        self._env.release(*args, **kwargs)
        self.events.append((int(self._env.steps), "release", True))

    def trajectory(self, result: dict[str, Any]) -> dict[str, NDArray[Any]]:
        """The arrays of ``trajectory.npz`` (module docstring)."""
        cmds = [c for c in self.commands if c["waypoints"]]
        K = len(cmds)
        wp = [(k, t, R) for k, c in enumerate(cmds) for t, R in c["waypoints"]]
        stages = list(result.get("stages") or [])
        goals = np.full((len(stages), 3), np.nan)
        for i, st in enumerate(stages):
            for solve in reversed(st.get("solves") or []):
                if isinstance(solve, dict) and solve.get("goal_m") is not None:
                    goals[i] = np.asarray(solve["goal_m"], dtype=np.float64)[:3]
                    break
        return {
            "command_start_step": np.array([c["start"] for c in cmds], dtype=np.int64),
            "command_end_step": np.array([c["end"] for c in cmds], dtype=np.int64),
            "command_gripper_closed": np.array([c["closed"] for c in cmds], dtype=bool),
            "command_target": np.array([c["waypoints"][-1][0] for c in cmds]).reshape(K, 3),
            "command_target_rot": np.array([c["waypoints"][-1][1] for c in cmds]).reshape(K, 3, 3),
            "reached_pos": np.array([c["reached"][0] for c in cmds]).reshape(K, 3),
            "reached_rot": np.array([c["reached"][1] for c in cmds]).reshape(K, 3, 3),
            "waypoint_pos": np.array([w[1] for w in wp]).reshape(len(wp), 3),
            "waypoint_rot": np.array([w[2] for w in wp]).reshape(len(wp), 3, 3),
            "waypoint_command": np.array([w[0] for w in wp], dtype=np.int64),
            "event_step": np.array([e[0] for e in self.events], dtype=np.int64),
            "event_kind": np.array([e[1] for e in self.events], dtype=str),
            "event_result": np.array([e[2] for e in self.events], dtype=bool),
            "stage_number": np.array([int(s.get("stage", 0)) for s in stages], dtype=np.int64),
            "stage_goal": goals,
            "success": np.array(bool(result.get("success"))),
            "steps": np.array(int(result.get("steps") or 0)),
        }


def _zip_dir(folder: Path, archive: Path) -> Path:
    """Zip ``folder``'s files (paths relative to its parent) into ``archive``."""
    archive.parent.mkdir(parents=True, exist_ok=True)
    tmp = archive.with_suffix(".zip.tmp")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for f in sorted(folder.rglob("*")):
            if f.is_file():
                zf.write(f, f.relative_to(folder.parent))
    tmp.replace(archive)
    return archive


def _sample(frames: Sequence[NDArray[np.uint8]], n: int = SAMPLED_FRAMES) -> list[NDArray[np.uint8]]:
    if not frames:
        return []
    idx = sorted(set(np.linspace(0, len(frames) - 1, min(n, len(frames))).round().astype(int)))
    return [np.array(frames[i], copy=True) for i in idx]


def _size(size: Sequence[int] | None) -> tuple[int, int]:
    assert size is not None  # a loaded scene's spec has its image size
    return int(size[0]), int(size[1])


def _episode(scene: Scene, program: TaskProgram, text: str, seed: int, max_steps: int | None,
             source: str, compile_fn: Any, rec: _Recording) -> Any:
    """The episode on the scene's environment (runs on its simulator thread)."""
    spec = scene.spec
    if spec.kind == "metaworld":
        from geomanip.execution.episode import EpisodeConfig, run_metaworld_episode

        steps = int(scene.env.max_steps) if max_steps is None else int(max_steps)
        if not 1 <= steps <= int(scene.env.max_steps):
            raise ConfigError(f"max_steps must be in 1..{scene.env.max_steps}, got {max_steps}")
        config = EpisodeConfig(task=spec.task, seed=int(seed), camera=spec.camera,
                               max_steps=steps, image_size=_size(spec.image_size), video=False)
        return run_metaworld_episode(config, program=program, program_text=text,
                                     program_source=source, env=_Budget(rec, steps),
                                     compile_fn=compile_fn)
    from geomanip.execution.libero_episode import LiberoEpisodeConfig, run_libero_episode

    lconfig = LiberoEpisodeConfig(task=spec.task, init=int(seed), camera=spec.camera,
                                  image_size=_size(spec.image_size), video=False)
    env: Any = rec if max_steps is None else _Budget(rec, int(max_steps))
    return run_libero_episode(lconfig, program=program, program_text=text,
                              program_source=source, env=env)


class _Budget:
    """The environment with a smaller step budget (``max_steps``): the executor stops once
    ``steps ≥ max_steps`` (checked between motions, so the last motion may overrun it)."""

    def __init__(self, env: Any, max_steps: int) -> None:
        self._env = env
        self._max = int(max_steps)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._env, name)

    @property
    def max_steps(self) -> int:
        return min(self._max, int(self._env.max_steps))


def run_program(scene: Scene, program: TaskProgram, text: str, run_dir: str | Path, *,
                max_steps: int | None = None, source: str = "web",
                compile_fn: Any = None, seed: int | None = None,
                archive: bool = True) -> RunOutcome:
    """Run ``program`` in the scene's simulator and write the run directory (module
    docstring); the scene is reset to its seed afterwards.

    Args:
        scene: a simulated scene (``can_run``).
        program: the program to run; ``text`` its text (written to ``program.txt``).
        run_dir: the run directory (created).
        max_steps: the step budget (default: the environment's).
        source: the program's source for the record (``"web"``, ``"chat"``, …).
        compile_fn: the stage compiler (code mode), as for the episode.
        seed: the layout seed / init state (default: the scene's).
        archive: also write ``<run_dir>.zip``.

    Raises:
        AgentError: the scene cannot run (an uploaded frame).
        ConfigError: a bad ``max_steps``.
    """
    if not scene.can_run:
        raise AgentError(f"the scene {scene.spec.task!r} cannot be run: it is an uploaded frame "
                         "with no simulator (pick a MetaWorld or LIBERO scene to run a program)")
    out = Path(run_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "program.txt").write_text(text, encoding="utf-8")
    seed = int(scene.spec.seed if seed is None else seed)
    rec = _Recording(scene.env)
    t0 = time.perf_counter()
    error = ""
    result: Any = None
    with scene.lock:
        try:
            result = scene.sim(_episode, scene, program, text, seed, max_steps, source,
                               compile_fn, rec)
        except ConfigError:
            raise
        except GeomanipError as exc:
            error = f"{type(exc).__name__}: {exc}"
            log.warning("run in %s ended before its episode: %s", out, error)
        frames = list(scene.sim(lambda: tuple(scene.env.frames)))
        scene.reset()
    if result is not None:
        doc = result.to_json()
    else:
        from geomanip.commands.run import failed_result
        from geomanip.execution.episode import EpisodeConfig

        doc = failed_result(EpisodeConfig(task=scene.spec.task, seed=seed,
                                          camera=scene.spec.camera,
                                          max_steps=int(max_steps or 0) or 500,
                                          image_size=_size(scene.spec.image_size)),
                            error, planner=source)
    doc["source"] = source
    video: Path | None = None
    if frames:
        from geomanip.execution.episode import write_video

        video = out / "video.mp4"
        write_video(frames, video)
        doc["video"] = str(video)
    arrays: dict[str, Any] = rec.trajectory(doc)
    np.savez_compressed(out / "trajectory.npz", **arrays)
    from geomanip.bench.metaworld_runner import write_json_atomic

    write_json_atomic(out / "result.json", doc)
    wall = float(doc.get("wall_s") or (time.perf_counter() - t0))
    status = "success" if doc.get("success") else "failure"
    summary = (f"{scene.spec.kind}:{scene.spec.task} seed {seed} camera {scene.spec.camera}: "
               f"{status} in {doc.get('steps', 0)} steps, {doc.get('replans', 0)} replans, "
               f"{wall:.2f} s")
    if doc.get("error"):
        summary += f" (error: {str(doc['error'])[:200]})"
    zpath = out.parent / f"{out.name}.zip"
    if archive:
        _zip_dir(out, zpath)
    log.info("%s → %s", summary, out)
    return RunOutcome(success=bool(doc.get("success")), steps=int(doc.get("steps") or 0),
                      replans=int(doc.get("replans") or 0), wall_s=wall, result=doc,
                      run_dir=out, video=video, archive=zpath, summary=summary,
                      frames=_sample(frames))


def collect(scene: Scene, program: TaskProgram, seeds: Sequence[int], out_dir: str | Path, *,
            text: str | None = None, max_steps: int | None = None,
            source: str = "web") -> Path:
    """Run ``program`` once per seed (the scene's task and camera), one run directory each
    (``out_dir/seed_NNN``), write ``out_dir/dataset.json`` and return the zip of ``out_dir``
    (``<out_dir>.zip`` beside it).

    Raises:
        AgentError: the scene cannot run.
        ConfigError: no seeds, or a negative one.
    """
    seeds = [int(s) for s in seeds]
    if not seeds or any(s < 0 for s in seeds):
        raise ConfigError(f"collect needs one or more seeds ≥ 0, got {seeds}")
    if text is None:
        from geomanip.program.text import print_program

        text = print_program(program)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for s in dict.fromkeys(seeds):
        run = run_program(scene, program, text, out / f"seed_{s:03d}", max_steps=max_steps,
                          source=source, seed=s, archive=False)
        rows.append({"seed": s, "success": run.success, "steps": run.steps,
                     "replans": run.replans, "wall_s": round(run.wall_s, 4),
                     "run_dir": run.run_dir.name,
                     "result": f"{run.run_dir.name}/result.json",
                     "program": f"{run.run_dir.name}/program.txt",
                     "trajectory": f"{run.run_dir.name}/trajectory.npz",
                     "video": f"{run.run_dir.name}/video.mp4" if run.video else None,
                     "error": run.result.get("error")})
    doc = {"task": scene.spec.task, "kind": scene.spec.kind, "camera": scene.spec.camera,
           "program": text, "episodes": len(rows),
           "successes": sum(1 for r in rows if r["success"]), "rows": rows}
    (out / "dataset.json").write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    return _zip_dir(out, out.parent / f"{out.name}.zip")


__all__ = ["RunOutcome", "collect", "run_program"]
