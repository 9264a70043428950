"""The published-style solver, kept only to be measured against.

It does what the released GeoManip code does, on purpose slowly:

* every cost is evaluated on the **full** transformed point clouds: at each call the moving
  parts are mapped ``R R₀⁻¹ (P − t₀) + t`` (paper eq. 1) and the cost recomputes its features
  from scratch (centres by ``np.mean``, axes and normals by ``np.cov`` + ``np.linalg.eig``), as
  the appendix's cost code;
* the decision vector is ``[t, euler(R R₀⁻¹)]`` (extrinsic x-y-z), the regulariser is the
  unsmoothed ``α ‖t − t₀‖₂ + β ‖euler‖₁``;
* gradients are finite differences (SLSQP's default);
* a stage's first solve runs ``scipy.optimize.dual_annealing`` (with its SLSQP local search)
  and then SLSQP; a warm solve starts from the previous solution with SLSQP only.

A published-style cost is a callable ``cost(get_point_cloud) -> float`` where
``get_point_cloud(part, timestamp)`` returns a part's (transformed, for moving parts) cloud, just
like the generated code's ``get_point_cloud("the blade of the knife", -1)``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import Bounds, dual_annealing, minimize
from scipy.spatial.transform import Rotation

from geomanip.constraints.relation_types import (
    AngleKind,
    Angular,
    Band,
    Coincide,
    Colinear,
    Distance,
    Move,
    Orbit,
    Positional,
    Relation,
    Rotate,
    unwrap,
)
from geomanip.constraints.relations import parse_relation
from geomanip.errors import SolverError
from geomanip.geometry.clouds import CURRENT, INITIAL, PartClouds
from geomanip.geometry.features import FeatureKind, compute_feature, geometry_kind, geometry_side
from geomanip.geometry.pose import Pose, so3_exp
from geomanip.program.ir import ROBOT_OBJECT, GeometricRef, PartRef, Stage

GetPointCloud = Callable[[PartRef, int], NDArray[np.float64]]
PublishedCost = Callable[[GetPointCloud], float]


@dataclass(frozen=True)
class BaselineConfig:
    """Settings of the published-style solver.

    Attributes:
        alpha: translation regulariser weight (the paper's 0.02).
        beta: rotation regulariser weight (the paper's 0.075).
        translation_only: optimise ``t`` only.
        workspace_radius_m: half side of the box on ``t`` around ``t₀`` (same box as ours).
        annealing_maxiter: dual annealing's global iterations on a first solve.
        annealing_local_maxiter: SLSQP iterations of each of its local searches.
        annealing_seed: the annealing's seed (fixed, so runs repeat).
        slsqp_maxiter: iterations of the final SLSQP.
    """

    alpha: float = 0.02
    beta: float = 0.075
    translation_only: bool = False
    workspace_radius_m: float = 1.5
    annealing_maxiter: int = 500
    annealing_local_maxiter: int = 20
    annealing_seed: int = 0
    slsqp_maxiter: int = 200


@dataclass(frozen=True)
class BaselineResult:
    """Outcome of a published-style solve.

    Attributes:
        pose: solved gripper pose.
        x: ``[t, euler]`` (or ``t`` when translation-only).
        cost: mean of the published-style costs at ``pose``.
        objective: ``cost`` plus the regulariser.
        evaluations: objective evaluations (annealing, FD gradients and line searches).
        wall_time_s: seconds.
        annealed: whether dual annealing ran (first solve).
    """

    pose: Pose
    x: NDArray[np.float64]
    cost: float
    objective: float
    evaluations: int
    wall_time_s: float
    annealed: bool


class _PublishedObjective:
    """The objective as the published code computes it: full clouds, transformed per call."""

    def __init__(
        self,
        costs: Sequence[PublishedCost],
        clouds: PartClouds,
        moving: Iterable[PartRef],
        start_pose: Pose,
        config: BaselineConfig,
    ) -> None:
        self.costs = tuple(costs)
        self.clouds = clouds
        self.moving = frozenset(moving)
        self.R0 = np.array(start_pose.rotation)
        self.t0 = np.array(start_pose.translation)
        self.config = config
        self.evaluations = 0

    def pose(self, x: NDArray[np.float64]) -> Pose:
        t = np.asarray(x[:3], dtype=np.float64)
        if self.config.translation_only:
            return Pose(self.R0, t)
        Rrel = Rotation.from_euler("xyz", x[3:6]).as_matrix()
        return Pose(Rrel @ self.R0, t)

    def mean_cost(self, x: NDArray[np.float64]) -> float:
        pose = self.pose(x)
        Rrel = pose.rotation @ self.R0.T

        def get_point_cloud(part: PartRef, timestamp: int = CURRENT) -> NDArray[np.float64]:
            pts = np.array(self.clouds.get(part, timestamp), copy=True)  # the published deepcopy
            if timestamp == CURRENT and (part in self.moving or part.is_robot):
                pts = (pts - self.t0) @ Rrel.T + pose.translation
            return pts

        if not self.costs:
            return 0.0
        return float(np.mean([c(get_point_cloud) for c in self.costs]))

    def __call__(self, x: NDArray[np.float64]) -> float:
        self.evaluations += 1
        x = np.asarray(x, dtype=np.float64)
        val = self.mean_cost(x) + self.config.alpha * float(np.linalg.norm(x[:3] - self.t0))
        if not self.config.translation_only:
            val += self.config.beta * float(np.sum(np.abs(x[3:6])))
        if not np.isfinite(val):
            raise SolverError(f"published-style objective is not finite at x = {x.tolist()}")
        return val


def solve_baseline(
    costs: Sequence[PublishedCost],
    clouds: PartClouds,
    moving: Iterable[PartRef],
    start_pose: Pose,
    config: BaselineConfig | None = None,
    *,
    warm_start: Pose | None = None,
) -> BaselineResult:
    """Solve eq. 1 the published way.

    Args:
        costs: published-style cost callables (see the module docstring).
        clouds: the part clouds at the stage start (``t = -1``) and earlier (``t = -2``).
        moving: parts rigidly attached to the gripper (the grasped object's parts); robot
            parts always move.
        start_pose: gripper pose at the stage start (``R₀``, ``t₀``).
        config: settings.
        warm_start: ``None`` for a stage's first solve (dual annealing, then SLSQP); otherwise
            the previous solution, from which SLSQP alone starts.
    """
    cfg = config or BaselineConfig()
    t_begin = time.perf_counter()
    obj = _PublishedObjective(costs, clouds, moving, start_pose, cfg)
    t0 = obj.t0
    n = 3 if cfg.translation_only else 6
    lo = np.concatenate([t0 - cfg.workspace_radius_m, [-np.pi] * 3])[:n]
    hi = np.concatenate([t0 + cfg.workspace_radius_m, [np.pi] * 3])[:n]
    if warm_start is None:
        x0 = np.concatenate([t0, np.zeros(3)])[:n]
        res = dual_annealing(
            obj,
            bounds=list(zip(lo, hi, strict=True)),
            maxiter=cfg.annealing_maxiter,
            seed=cfg.annealing_seed,
            x0=x0,
            minimizer_kwargs={
                "method": "SLSQP",
                "bounds": Bounds(lo, hi),
                "options": {"maxiter": cfg.annealing_local_maxiter},
            },
        )
        x_init = np.asarray(res.x, dtype=np.float64)
    else:
        Rrel = warm_start.rotation @ obj.R0.T
        eul = Rotation.from_matrix(Rrel).as_euler("xyz")
        x_init = np.clip(np.concatenate([warm_start.translation, eul])[:n], lo, hi)
    res2 = minimize(
        obj, x_init, method="SLSQP", bounds=Bounds(lo, hi), options={"maxiter": cfg.slsqp_maxiter}
    )
    x = np.asarray(res2.x, dtype=np.float64)
    if obj(x) > obj(x_init):  # SLSQP can wander on a non-smooth objective; keep the better one
        x = x_init
    pose = obj.pose(x)
    cost = obj.mean_cost(x)
    return BaselineResult(
        pose=pose,
        x=x,
        cost=cost,
        objective=obj(x),
        evaluations=obj.evaluations,
        wall_time_s=time.perf_counter() - t_begin,
        annealed=warm_start is None,
    )


# --- published-style cost functions (the appendix's formulas, on full clouds) -------------


def _pca_eigenvector(
    points: NDArray[np.float64], pick: Callable[[NDArray[np.float64]], np.intp]
) -> NDArray[np.float64]:
    """The appendix's PCA direction: the eigenvector of ``np.cov`` whose index ``pick`` chooses
    from the (real parts of the) eigenvalues, sign rule (largest component > 0)."""
    vals, vecs = np.linalg.eig(np.cov(points.T))
    v = np.real(vecs[:, pick(np.real(vals))])
    if v[np.argmax(np.abs(v))] < 0:
        v = -v
    return v / np.linalg.norm(v)


def pca_axis(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """The appendix's axis: eigenvector of the largest eigenvalue, sign rule."""
    return _pca_eigenvector(points, np.argmax)


def pca_normal(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """The appendix's normal: eigenvector of the smallest eigenvalue, sign rule."""
    return _pca_eigenvector(points, np.argmin)


def pca_binormal(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Eigenvector of the middle eigenvalue, sign rule."""
    return _pca_eigenvector(points, lambda vals: np.argsort(vals)[1])


def _band_dev(v: float, band: Band) -> float:
    """How far ``v`` lies outside ``[band.low, band.high]`` (0 inside)."""
    return max(band.low - v, 0.0, v - band.high)


def _direction(points: NDArray[np.float64], geometry: str) -> NDArray[np.float64]:
    """The appendix's direction of a cloud for a geometry word (recomputed every call)."""
    kind = geometry_kind(geometry)
    if kind is FeatureKind.PLANE or "normal" in geometry:
        return pca_normal(points)
    if "binormal" in geometry:
        return pca_binormal(points)
    return pca_axis(points)


def _point(points: NDArray[np.float64], geometry: str) -> NDArray[np.float64]:
    """The appendix's point of a cloud: ``np.mean`` (an extreme point for side words)."""
    if geometry_side(geometry) is not None:
        return compute_feature(points, geometry).point
    return np.mean(points, axis=0)


def _is_plane(ref: GeometricRef) -> bool:
    return geometry_kind(ref.geometry) is FeatureKind.PLANE


def published_cost(rel: Relation) -> PublishedCost:
    """The published-style cost function of a typed relation (full clouds, PCA each call).

    Formulas (the appendix's): parallel ``(1 − |a·b|)·5``, perpendicular ``|a·b|·5`` (a plane
    stands for its normal with the relation flipped); "above by d": horizontal distance
    ``+ |vertical − d|``; distances, reaching and colinearity as plain Euclidean residuals;
    rotation about an axis as the mean point distance to the stage-start cloud rotated by
    Rodrigues' formula (the appendix sums; the mean keeps the scale of the other costs).
    """
    rel = unwrap(rel)
    if isinstance(rel, Angular):
        r = rel

        def angular(gpc: GetPointCloud) -> float:
            a = _direction(gpc(r.a.part_ref, CURRENT), r.a.geometry)
            flip = _is_plane(r.a)
            if r.b is None:
                b = np.array([0.0, 0.0, 1.0])
            else:
                b = _direction(gpc(r.b.part_ref, CURRENT), r.b.geometry)
                flip ^= _is_plane(r.b)
            parallel = (r.kind is AngleKind.PARALLEL) != flip
            d = float(np.dot(a, b))
            return (1.0 - abs(d)) * 5.0 if parallel else abs(d) * 5.0

        return angular
    if isinstance(rel, Positional):
        p = rel
        u = p.side.vector

        def positional(gpc: GetPointCloud) -> float:
            pa = _point(gpc(p.a.part_ref, CURRENT), p.a.geometry)
            pb = _point(gpc(p.b.part_ref, INITIAL if p.b_initial else CURRENT), p.b.geometry)
            o = pa - pb
            along = float(o @ u)
            side = float(np.linalg.norm(o - along * u)) if p.directly else 0.0
            if p.band is None:
                return max(0.05 - along, 0.0) + side
            return _band_dev(along, p.band) + side

        return positional
    if isinstance(rel, Distance):
        q = rel

        def _dist(gpc: GetPointCloud, t: int) -> float:
            pa = _point(gpc(q.a.part_ref, t), q.a.geometry)
            pts_b = gpc(q.b.part_ref, t)
            if geometry_kind(q.b.geometry) is FeatureKind.DIRECTION:  # distance to a line
                c, d = np.mean(pts_b, axis=0), _direction(pts_b, q.b.geometry)
                v = pa - c
                return float(np.linalg.norm(v - (v @ d) * d))
            return float(np.linalg.norm(pa - _point(pts_b, q.b.geometry)))

        def distance(gpc: GetPointCloud) -> float:
            v = _dist(gpc, CURRENT)
            if q.band is None:
                return abs(v - _dist(gpc, INITIAL))
            return _band_dev(v, q.band)

        return distance
    if isinstance(rel, Coincide):
        k = rel

        def coincide(gpc: GetPointCloud) -> float:
            pa = _point(gpc(k.a.part_ref, CURRENT), k.a.geometry)
            pts = gpc(k.b.part_ref, CURRENT)
            if _is_plane(k.b):
                return abs(float((pa - np.mean(pts, axis=0)) @ pca_normal(pts)))
            return float(np.linalg.norm(pa - _point(pts, k.b.geometry)))

        return coincide
    if isinstance(rel, Colinear):
        cl = rel

        def colinear(gpc: GetPointCloud) -> float:
            pts = gpc(cl.line.part_ref, CURRENT)
            c, d = np.mean(pts, axis=0), _direction(pts, cl.line.geometry)
            robot = cl.line.obj == ROBOT_OBJECT
            if robot:  # the gripper's own direction, from its frame (a line from the centre)
                d = pts[-1] - pts[0]
                d = d / np.linalg.norm(d)
                c = pts[0]
            v = _point(gpc(cl.point.part_ref, CURRENT), cl.point.geometry) - c
            off = float(v @ d)
            cost = float(np.linalg.norm(v - off * d))
            if cl.band is not None:
                cost += _band_dev(off if robot else abs(off), cl.band)
            elif robot:
                cost += max(-off, 0.0)
            return cost

        return colinear
    if isinstance(rel, Rotate):
        rr = rel

        def rotate(gpc: GetPointCloud) -> float:
            pc_now = gpc(rr.a.part_ref, CURRENT)
            pc_prev = gpc(rr.a.part_ref, INITIAL)
            ax_pts = gpc(rr.axis.part_ref, INITIAL)
            axis = _direction(ax_pts, rr.axis.geometry)
            K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
            Rm = np.eye(3) + np.sin(rr.angle_rad) * K + (1 - np.cos(rr.angle_rad)) * K @ K
            c = ax_pts.mean(0)
            rotated = (pc_prev - c) @ Rm.T + c
            return float(np.linalg.norm(pc_now - rotated, axis=1).mean())

        return rotate
    if isinstance(rel, Orbit):
        ob = rel

        def orbit(gpc: GetPointCloud) -> float:
            pa = _point(gpc(ob.a.part_ref, CURRENT), ob.a.geometry)
            pa0 = _point(gpc(ob.a.part_ref, INITIAL), ob.a.geometry)
            pts_c = gpc(ob.center.part_ref, INITIAL)
            if geometry_kind(ob.center.geometry) is FeatureKind.POINT:
                axis, c = np.array([0.0, 0.0, 1.0]), _point(pts_c, ob.center.geometry)
            else:
                axis, c = _direction(pts_c, ob.center.geometry), pts_c.mean(0)
            target = so3_exp(axis * ob.angle_rad) @ (pa0 - c) + c
            return float(np.linalg.norm(pa - target))

        return orbit
    if isinstance(rel, Move):
        mv = rel

        def move(gpc: GetPointCloud) -> float:
            pa = _point(gpc(mv.a.part_ref, CURRENT), mv.a.geometry)
            pa0 = _point(gpc(mv.a.part_ref, INITIAL), mv.a.geometry)
            pb0 = _point(gpc(mv.b.part_ref, INITIAL), mv.b.geometry)
            u = pb0 - pa0
            u = u / np.linalg.norm(u)
            if not mv.toward:
                u = -u
            disp = pa - pa0
            along = float(disp @ u)
            side = float(np.linalg.norm(disp - along * u))
            if mv.band is None:
                target = float(np.linalg.norm(pb0 - pa0)) if mv.toward else 0.1
                return abs(along - target) + side
            return _band_dev(along, mv.band) + side

        return move
    raise SolverError(
        f"the published-style baseline has no cost for {type(rel).__name__}; it supports "
        "Angular, Positional, Distance, Coincide, Colinear, Rotate, Orbit, Move"
    )


def moving_parts(clouds: PartClouds, grasped: PartRef | None) -> frozenset[PartRef]:
    """The parts that move with the gripper: every part of the grasped object (the paper's
    𝒫ᵐ) and the robot's own parts."""
    out = {p for p in clouds.current if p.is_robot}
    if grasped is not None:
        out |= {p for p in clouds.current if p.obj == grasped.obj}
    return frozenset(out)


def solve_stage_baseline(
    stage: Stage,
    clouds: PartClouds,
    start_pose: Pose,
    grasped: PartRef | None,
    config: BaselineConfig | None = None,
    *,
    warm_start: Pose | None = None,
) -> BaselineResult:
    """The published-style sub-goal solve of a stage: interpret each sub-goal constraint with
    :func:`~geomanip.constraints.relations.parse_relation`, evaluate it the slow way."""
    costs = [published_cost(parse_relation(c)) for c in stage.subgoals]
    return solve_baseline(
        costs, clouds, moving_parts(clouds, grasped), start_pose, config, warm_start=warm_start
    )
