"""Solve every stage of a program from the scene's one observation, without executing it.

:meth:`Previewer.preview` turns a :class:`~geomanip.program.ir.TaskProgram` into a
:class:`~geomanip.agent.types.ProgramPreview`:

1. **perception** — every part the program reads (:func:`~geomanip.execution.episode.
   perceived_parts`) is parsed once from the scene's observation with the scene's label
   selector (:class:`~geomanip.perception.parser.GeometryParser`, as
   :class:`~geomanip.execution.episode.LabelPerceiver` does); each part's cloud, processed
   mask and label are cached until the scene's observation changes.
2. **the stage chain** — stage 1 starts at the observed gripper pose ``s₁ = obs.ee_pose``;
   stage ``k + 1`` starts at stage ``k``'s goal, ``s_{k+1} = g_k`` (a stage that cannot be
   solved keeps its start, ``g_k = s_k``):

   * *grasp* of a part: ``g`` is the grasp pose the executor would choose — position-only
     (MetaWorld): :func:`~geomanip.execution.executor.grasp_point` of the part's cloud seen
     from the camera, lowered by ``grasp_depth_m`` (never below ``min_grasp_z_m``), at the
     start's rotation; 6-DoF (LIBERO): the first top-down antipodal candidate
     (:func:`~geomanip.execution.grasp_pose.top_down_candidates`) whose fingers clear the
     other perceived parts and whose grasp and pre-grasp poses the arm reaches (the
     adapter's inverse kinematics, on the simulator thread). The path is start → the
     pre-grasp ``approach_height_m`` above → ``g``. From then on every part of the grasped
     object moves rigidly with the gripper: at a pose ``s`` its cloud is
     ``(s ∘ g⁻¹)(P)``, ``P`` its perceived cloud (the composition of the stages' motions
     ``g_k ∘ s_k⁻¹``). A grasp of nothing closes the gripper where it is (``g = s``).
   * *release*: ``g = s``; nothing is held afterwards.
   * *move*: the stage is compiled as the executor compiles it
     (:func:`~geomanip.constraints.compile.compile_stage` with the stage-start clouds, the
     held part, ``home = s₁`` and ``contact_pushes=True``; or the given ``compile_fn``, e.g.
     code mode's :class:`~geomanip.execution.code_compile.CodeFallbackCompiler`), the
     sub-goal solved (:func:`~geomanip.solver.subgoal.solve_subgoal`, paper eq. 1) and the
     path (:func:`~geomanip.solver.path.solve_path`) with the adapter's solver settings
     (MetaWorld: translation only, ``g = (R_s, t*)``).

   Each term is reported as a :class:`~geomanip.agent.types.TermRow`: its cost at ``g``
   (a path term: the largest over the optimised control points), its tolerance, the typed
   relation it was read as (``Positional(the center … is directly above … by 5 cm)``) and,
   for a model-written term, the source of its function.

3. **the cache** — a stage is solved again only when something it depends on changed: its
   key is (the stage's content — :class:`~geomanip.program.ir.Stage` is a frozen, hashable
   value —, its start pose rounded to 1e-6, the held part, the identities of the clouds it
   reads — a carried cloud's identity is its perceived cloud's and the carrying transform,
   rounded). Editing stage 3's constraint solves stage 3 again, and a later stage only when
   its start pose changed. :attr:`ProgramPreview.resolved` lists the stages solved now;
   the others have ``reused`` True and ``solve_s`` 0.

A bad program never raises: a stage that cannot be solved (a part no mask matches, a
description no relation reads, a solver error) carries its ``error``; problems of the preview
as a whole are in :attr:`ProgramPreview.errors`.
"""

from __future__ import annotations

import ast
import contextlib
import dataclasses
import inspect
import logging
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from geomanip.agent.scene import Scene
from geomanip.agent.types import ProgramPreview, StagePreview, TermRow
from geomanip.errors import GeomanipError
from geomanip.execution.executor import ExecutorConfig
from geomanip.geometry.clouds import PartClouds
from geomanip.geometry.pose import Pose
from geomanip.program.ir import PartRef, Stage, StageKind, TaskProgram

log = logging.getLogger(__name__)

POSE_ROUND = 6
"""Decimals a start pose is rounded to in the cache key (1e-6 m, 1e-6 of a rotation entry)."""

_CacheKey = tuple[Any, ...]


def _pose_key(p: Pose) -> tuple[float, ...]:
    return tuple(np.round(np.concatenate([np.asarray(p.rotation).ravel(),
                                          np.asarray(p.translation).ravel()]),
                          POSE_ROUND).tolist())


def _relation_text(rel: Any) -> str:
    """``Positional(the center of … is directly above … by 5 cm)``; "" for none."""
    if rel is None:
        return ""
    describe = getattr(rel, "describe", None)
    words = describe() if callable(describe) else str(rel)
    return f"{type(rel).__name__}({words})"


def _function_source(code: str, name: str) -> str | None:
    """The source of function ``name`` in ``code`` (the whole code when it is not found)."""
    if not code:
        return None
    try:
        tree = ast.parse(code)
    except SyntaxError:
        return code
    for node in tree.body:
        if isinstance(node, ast.FunctionDef) and node.name == name:
            return ast.get_source_segment(code, node) or code
    return code


class Previewer:
    """Solves programs on one scene's observation, reusing what did not change.

    Args:
        scene: the scene (its observation, selector, and simulator for IK checks).
        compile_fn: the stage compiler (default: the typed ``compile_stage``); code mode
            passes its :class:`~geomanip.execution.code_compile.CodeFallbackCompiler`.
        config: the executor's settings (default: the camera and the adapter's
            ``executor_settings()``; MetaWorld and uploads: translation only).
        min_pixels: the parser's tiny-part threshold (default: the parser's).
    """

    def __init__(self, scene: Scene, *, compile_fn: Callable[..., Any] | None = None,
                 config: ExecutorConfig | None = None, min_pixels: int | None = None) -> None:
        from geomanip.perception.parser import DEFAULT_MIN_PIXELS, GeometryParser

        self.scene = scene
        self.compile_fn = compile_fn
        if config is None:
            settings: dict[str, Any] = {}
            env = scene.env
            if env is not None and callable(getattr(env, "executor_settings", None)):
                settings = dict(scene.sim(env.executor_settings))
            config = ExecutorConfig(camera=scene.spec.camera, **settings)
        self.config = config
        self._sides: Mapping[str, Sequence[float]] | None = None
        sides = getattr(scene.env, "side_directions", None) if scene.env is not None else None
        if callable(sides):
            self._sides = scene.sim(sides)
        self.parser = GeometryParser(scene.selector, min_pixels=(
            DEFAULT_MIN_PIXELS if min_pixels is None else int(min_pixels)))
        self._version = -1
        self._obs_id = 0
        self._clouds: dict[PartRef, NDArray[np.float64]] = {}
        self._masks: dict[PartRef, NDArray[np.bool_]] = {}
        self._labels: dict[PartRef, str] = {}
        self._entries: dict[PartRef, dict[str, Any]] = {}
        self._failed: dict[PartRef, str] = {}
        self._carried: dict[tuple[Any, ...], NDArray[np.float64]] = {}
        self._stages: dict[_CacheKey, StagePreview] = {}
        self._compile_kwargs: set[str] | None = None
        self._context: dict[int, tuple[Stage, Pose, PartRef | None,
                                       dict[PartRef, NDArray[np.float64]], Pose]] = {}

    # ------------------------------------------------------------------ cache
    def clear(self) -> None:
        """Forget every perceived cloud and solved stage."""
        self._clouds.clear()
        self._masks.clear()
        self._labels.clear()
        self._entries.clear()
        self._failed.clear()
        self._carried.clear()
        self._stages.clear()

    def _check_observation(self) -> None:
        obs = self.scene.observation
        if self._version != self.scene.version or self._obs_id != id(obs):
            self.clear()
            self._version, self._obs_id = self.scene.version, id(obs)

    # ------------------------------------------------------------------ perception
    def _perceive(self, parts: Sequence[PartRef]) -> float:
        """Parse the parts not parsed yet; returns the seconds spent."""
        new = [p for p in parts if p not in self._clouds and p not in self._failed]
        if not new:
            return 0.0
        t0 = time.perf_counter()
        obs = self.scene.observation
        try:
            clouds, report = self.parser.parse(new, obs, optional=new, unseen_ok=True)
        except GeomanipError as exc:  # pragma: no cover - optional parts do not raise
            for p in new:
                self._failed[p] = f"{type(exc).__name__}: {exc}"
            return time.perf_counter() - t0
        entries = report.to_json()["parts"]
        for parsed, entry in zip(report.parts, entries, strict=True):
            self._entries[parsed.part] = entry
            self._labels[parsed.part] = parsed.label
        for part, pts in clouds.current.items():
            arr = np.array(pts, dtype=np.float64)
            arr.setflags(write=False)
            self._clouds[part] = arr
            mask = report.masks.get(part)
            if mask is not None:
                self._masks[part] = np.asarray(mask, dtype=bool)
        for part, why in (*report.unresolved, *report.unseen):
            self._failed[part] = why
        for part in new:
            if part not in self._clouds and part not in self._failed:
                self._failed[part] = f"{part.key} was not perceived"
        return time.perf_counter() - t0

    # ------------------------------------------------------------------ helpers
    @contextlib.contextmanager
    def _sides_ctx(self) -> Iterator[None]:
        from geomanip.geometry.features import side_directions

        with side_directions(self._sides):
            yield

    def _compile(self, stage: Stage, clouds: PartClouds, start: Pose, held: PartRef | None,
                 home: Pose) -> Any:
        fn = self.compile_fn
        if fn is None:
            from geomanip.constraints.compile import compile_stage

            fn = compile_stage
        if self._compile_kwargs is None:
            try:
                params = inspect.signature(fn).parameters
            except (TypeError, ValueError):
                params = {}  # type: ignore[assignment]
            var = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
            self._compile_kwargs = {k for k in ("home", "contact_pushes") if var or k in params}
        kwargs: dict[str, Any] = {}
        if "home" in self._compile_kwargs:
            kwargs["home"] = home
        if "contact_pushes" in self._compile_kwargs and stage.kind is StageKind.MOVE:
            kwargs["contact_pushes"] = True
        return fn(stage, clouds, start, held, **kwargs)

    def _reachable(self, pose: Pose) -> bool:
        env = self.scene.env
        check = getattr(env, "reachable", None) if env is not None else None
        if not callable(check):
            return True
        return bool(self.scene.sim(lambda: check(pose).reachable))

    def _carried_cloud(self, part: PartRef, M: NDArray[np.float64]) -> NDArray[np.float64]:
        """The perceived cloud of ``part`` moved by the rigid transform ``M`` (cached, so a
        carried cloud keeps its identity across previews)."""
        key = (part, id(self._clouds[part]), tuple(np.round(M, POSE_ROUND).ravel().tolist()))
        out = self._carried.get(key)
        if out is None:
            P = self._clouds[part]
            out = P @ M[:3, :3].T + M[:3, 3]
            out.setflags(write=False)
            self._carried[key] = out
        return out

    # ------------------------------------------------------------------ the preview
    def preview(self, program: TaskProgram) -> ProgramPreview:
        """Solve every stage of ``program`` (see the module docstring); never raises for a
        bad program."""
        from geomanip.execution.episode import perceived_parts
        from geomanip.perception.object_names import unify_object_names

        t_all = time.perf_counter()
        self._check_observation()
        errors: list[str] = []
        try:
            program = unify_object_names(program, self.scene.selector).program
        except GeomanipError as exc:  # keep the names as written
            errors.append(f"object names: {type(exc).__name__}: {exc}")
        parts = perceived_parts(program)
        # the grasp stages' approach references (the table) too, for their costs only
        extra = tuple(p for p in program.parts if not p.is_robot and p not in parts)
        perceive_s = self._perceive((*parts, *extra))
        for p in parts:
            if p in self._failed:
                errors.append(f"{p.key}: {self._failed[p]}")
        obs = self.scene.observation
        home = obs.ee_pose
        start = home
        held: PartRef | None = None
        grasp_pose: Pose | None = None
        stages: list[StagePreview] = []
        resolved: list[int] = []
        self._context = {}
        for number, stage in enumerate(program.stages, start=1):
            M = (None if held is None or grasp_pose is None
                 else start.matrix @ grasp_pose.inverse().matrix)
            current: dict[PartRef, NDArray[np.float64]] = {}
            for part, pts in self._clouds.items():
                if held is not None and M is not None and part.obj == held.obj:
                    current[part] = self._carried_cloud(part, M)
                else:
                    current[part] = pts
            reads = self._stage_reads(stage, held)
            self._context[number] = (stage, start, held, current, home)
            key: _CacheKey = (stage, _pose_key(start), held,
                              tuple((p, id(current[p]) if p in current else None) for p in reads),
                              number if self.compile_fn is not None else 0)
            cached = self._stages.get(key)
            if cached is not None:
                sp = dataclasses.replace(cached, number=number, reused=True, solve_s=0.0)
            else:
                t0 = time.perf_counter()
                sp = self._solve(number, stage, start, held, current, home, reads)
                sp = dataclasses.replace(sp, solve_s=time.perf_counter() - t0)
                self._stages[key] = dataclasses.replace(sp, reused=False)
                resolved.append(number)
            stages.append(sp)
            # the chain: where the next stage starts and what the hand holds then
            if sp.error is None:
                if stage.kind is StageKind.GRASP:
                    if stage.grasp_target is not None:
                        held, grasp_pose = stage.grasp_target, sp.goal
                elif stage.kind is StageKind.RELEASE:
                    held, grasp_pose = None, None
                start = sp.goal
        perception = {
            "camera": obs.camera,
            "parts": [self._entries[p] for p in (*parts, *extra) if p in self._entries],
            "failed": [{"part": p.key, "why": self._failed[p]} for p in (*parts, *extra)
                       if p in self._failed],
            "perceive_s": round(perceive_s, 4),
        }
        return ProgramPreview(
            stages=tuple(stages),
            clouds={p: self._clouds[p] for p in (*parts, *extra) if p in self._clouds},
            masks={p: self._masks[p] for p in (*parts, *extra) if p in self._masks},
            labels={p: self._labels[p] for p in (*parts, *extra) if p in self._labels},
            perception=perception,
            solve_s=time.perf_counter() - t_all - perceive_s,
            resolved=tuple(resolved),
            errors=tuple(dict.fromkeys(errors)),
        )

    def evaluate_at(self, number: int, pose: Pose) -> tuple[TermRow, ...]:
        """Stage ``number``'s terms of the last preview (same start, held part and clouds)
        evaluated at another gripper pose ``pose`` (e.g. the goal before an edit); path terms
        at ``pose`` too.

        Raises:
            AgentError: no such stage in the last preview.
            GeomanipError: the stage does not compile.
        """
        from geomanip.errors import AgentError

        if number not in self._context:
            raise AgentError(f"stage {number} is not in the last preview; its stages: "
                             f"{sorted(self._context) or 'none (preview a program first)'}")
        stage, start, held, clouds, home = self._context[number]
        with self._sides_ctx():
            compiled = self._compile(stage, PartClouds(current=clouds, initial=clouds), start,
                                     held if stage.kind is StageKind.MOVE else None, home)
            try:
                return self._rows(number, compiled, pose, start, None)
            finally:
                _close(compiled)

    @staticmethod
    def _stage_reads(stage: Stage, held: PartRef | None) -> tuple[PartRef, ...]:
        found: list[PartRef] = []
        if stage.grasp_target is not None:
            found.append(stage.grasp_target)
        for c in stage.constraints:
            found.extend(r.part_ref for r in c.refs if not r.part_ref.is_robot)
        return tuple(sorted(set(found)))

    def _solve(self, number: int, stage: Stage, start: Pose, held: PartRef | None,
               clouds: dict[PartRef, NDArray[np.float64]], home: Pose,
               reads: tuple[PartRef, ...]) -> StagePreview:
        base = StagePreview(number=number, name=stage.name, kind=stage.kind.value, start=start,
                            goal=start, waypoints=(start,), terms=(), parts=reads, held=held,
                            satisfied=True, solve_s=0.0, reused=False)
        needed = ((stage.grasp_target,) if stage.kind is StageKind.GRASP
                  and stage.grasp_target is not None else reads)
        missing = [p for p in needed if p not in clouds]
        if missing:
            why = "; ".join(f"{p.key}: {self._failed.get(p, 'not perceived')}" for p in missing)
            return dataclasses.replace(base, satisfied=False, error=f"cannot perceive {why}")
        try:
            with self._sides_ctx():
                if stage.kind is StageKind.GRASP:
                    return self._grasp(base, stage, start, clouds, home)
                if stage.kind is StageKind.RELEASE:
                    return dataclasses.replace(base, held=held, message="the gripper opens here")
                return self._move(base, stage, start, held, clouds, home)
        except (GeomanipError, AssertionError, ValueError, np.linalg.LinAlgError) as exc:
            log.info("stage %d (%s) not solved: %s", number, stage.name, exc)
            return dataclasses.replace(base, satisfied=False,
                                       error=f"{type(exc).__name__}: {exc}")

    # ------------------------------------------------------------------ grasp
    def _grasp(self, base: StagePreview, stage: Stage, start: Pose,
               clouds: dict[PartRef, NDArray[np.float64]], home: Pose) -> StagePreview:
        from geomanip.execution.executor import grasp_point

        target = stage.grasp_target
        if target is None:
            return dataclasses.replace(base, message="the gripper closes where it is "
                                       "(grasps nothing; pushes with closed fingers)")
        cfg = self.config
        obs = self.scene.observation
        pre = np.asarray(clouds[target], dtype=np.float64)
        cam = np.asarray(obs.T_world_camera)[:3, 3]
        g = grasp_point(pre, cam)
        g[2] = max(g[2] - cfg.grasp_depth_m, cfg.min_grasp_z_m)
        rot = np.asarray(start.rotation, dtype=np.float64)
        message = "grasp at the part's completed centre (position only, from above)"
        if not cfg.solver.translation_only:
            pick, message = self._six_dof_grasp(target, pre, g, rot, clouds, cam)
            if pick is None:
                return dataclasses.replace(base, satisfied=False, error=message)
            g = np.asarray(pick.point, dtype=np.float64).copy()
            g[2] = max(g[2], cfg.min_grasp_z_m)
            rot = np.asarray(pick.rotation, dtype=np.float64)
        goal = Pose(rot, g)
        above = Pose(rot, g + np.array([0.0, 0.0, cfg.approach_height_m]))
        terms: tuple[TermRow, ...] = ()
        if stage.subgoals and all(p in clouds for p in base.parts):
            # the approach constraints, evaluated at the chosen grasp pose
            compiled = self._compile(stage, PartClouds(current=clouds, initial=clouds), start,
                                     None, home)
            try:
                # the synthesised reach term is left out: the grasp point is the executor's
                # rule (the completed centre), not the cloud's mean that term measures
                terms = tuple(r for r, t in zip(
                    self._rows(base.number, compiled, goal, start, None),
                    (*compiled.subgoal, *compiled.path), strict=True)
                    if getattr(t, "constraint", None) is not None
                    or getattr(t, "function", None) is not None)
            finally:
                _close(compiled)
        elif stage.subgoals:
            message += "; the approach constraints' parts are not seen: their costs are not shown"
        return dataclasses.replace(
            base, goal=goal, waypoints=(start, above, goal), terms=terms,
            satisfied=all(t.satisfied for t in terms), message=message)

    def _six_dof_grasp(self, target: PartRef, pre: NDArray[np.float64], centre: NDArray[np.float64],
                       rot: NDArray[np.float64], clouds: Mapping[PartRef, NDArray[np.float64]],
                       cam: NDArray[np.float64]) -> tuple[Any, str]:
        """The executor's rule (:meth:`StageExecutor._choose_grasp`, without its leaned and
        front grasps): the first top-down candidate with clear fingers whose grasp and
        pre-grasp the arm reaches."""
        from geomanip.execution.grasp_pose import fingers_clear, top_down_candidates

        cfg = self.config
        cands = top_down_candidates(pre, centre, current_binormal=rot[:, 1],
                                    shoulder=np.asarray(cfg.robot_shoulder_m, dtype=np.float64),
                                    camera_position=cam)
        others_list = [np.asarray(v) for p, v in clouds.items() if p.obj != target.obj and len(v)]
        others = np.concatenate(others_list) if others_list else np.zeros((0, 3))
        floor = float(np.percentile(pre[:, 2], 2))
        rejected = blocked = 0
        for cand in cands[:40]:
            if not fingers_clear(cand, others, floor_z=floor):
                blocked += 1
                continue
            point = np.asarray(cand.point, dtype=np.float64).copy()
            point[2] = max(point[2], cfg.min_grasp_z_m)
            above = point + np.array([0.0, 0.0, cfg.approach_height_m])
            if self._reachable(Pose(cand.rotation, point)) and self._reachable(
                    Pose(cand.rotation, above)):
                return cand, (f"top-down {cand.kind} grasp, the first of {len(cands)} candidates "
                              f"the arm reaches ({rejected} unreachable, {blocked} blocked)")
            rejected += 1
        return None, (f"no grasp pose of {target.key} is reachable ({len(cands)} candidates: "
                      f"{rejected} unreachable by IK, {blocked} with a finger on another part)")

    # ------------------------------------------------------------------ move
    def _move(self, base: StagePreview, stage: Stage, start: Pose, held: PartRef | None,
              clouds: dict[PartRef, NDArray[np.float64]], home: Pose) -> StagePreview:
        from geomanip.solver.path import solve_path
        from geomanip.solver.subgoal import solve_subgoal

        cfg = self.config.solver
        compiled = self._compile(stage, PartClouds(current=clouds, initial=clouds), start, held,
                                 home)
        try:
            res = solve_subgoal(list(compiled.subgoal), start, cfg)
            message = ""
            if cfg.translation_only:
                goal = Pose(np.asarray(start.rotation), np.asarray(res.pose.translation))
            else:
                goal = res.pose
                if not self._reachable(goal):
                    message = "the arm's inverse kinematics does not reach the solved pose"
            path = solve_path(list(compiled.path), start, goal, cfg) if compiled.path else None
            terms = self._rows(base.number, compiled, goal, start, path)
        finally:
            _close(compiled)
        if not compiled.subgoal and not compiled.path:
            message = message or "no constraints: the gripper stays"
        contact = getattr(compiled, "contact", None)
        if contact is not None:
            message = (message + "; " if message else "") + (
                f"pushes {contact.part.key} (the executor first brings the gripper into contact)")
        waypoints = tuple(path.waypoints) if path is not None else (start, goal)
        return dataclasses.replace(
            base, goal=goal, waypoints=waypoints, terms=terms,
            satisfied=all(t.satisfied for t in terms), message=message)

    def _rows(self, number: int, compiled: Any, goal: Pose, start: Pose,
              path: Any) -> tuple[TermRow, ...]:
        """Each compiled term at the goal (path terms: the largest over the optimised control
        points; without them, at the goal)."""
        from geomanip.solver.objective import decision_vector, term_names, term_tolerance

        cfg = self.config.solver
        R0 = np.asarray(start.rotation, dtype=np.float64)
        x = decision_vector(goal, R0, cfg.translation_only)
        code = str(getattr(compiled, "code", "") or "")
        rows: list[TermRow] = []
        for kind, terms in (("sub-goal", tuple(compiled.subgoal)), ("path", tuple(compiled.path))):
            names = term_names(terms)
            for name, term in zip(names, terms, strict=True):
                if kind == "path" and path is not None and len(path.control_points) > 2:
                    xs = [decision_vector(p, R0, cfg.translation_only)
                          for p in path.control_points[1:-1]]
                    cost = max(float(term.value(xi)) for xi in xs)
                else:
                    cost = float(term.value(x))
                function = getattr(term, "function", None)
                rows.append(TermRow(
                    stage=number, kind=kind, name=name,
                    relation=_relation_text(getattr(term, "relation", None))
                    if function is None else "",
                    cost=cost, tolerance=term_tolerance(term, cfg.default_tolerance),
                    code=_function_source(code, str(function)) if function is not None else None,
                ))
        return tuple(rows)


def _close(compiled: Any) -> None:
    close = getattr(compiled, "close", None)
    if callable(close):
        close()


__all__ = ["Previewer"]
