"""The shared optimisation core: SLSQP with exact gradients over deterministic starts.

Both solvers build an :class:`~geomanip.solver.objective.Objective` and call
:func:`minimize_from_starts`; they differ only in the terms, the reference pose of the
regulariser and the starts.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import Bounds, minimize

from geomanip.errors import SolverError
from geomanip.solver.config import SolverConfig
from geomanip.solver.objective import Objective, term_tolerance

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class EngineOutcome:
    """Best start's decision vector and the effort spent.

    Attributes:
        x: best 6-vector ``[t, w]``.
        satisfied: every term below its tolerance at ``x``.
        iterations: SLSQP iterations over all starts (polish included).
        starts_used: number of starts run.
    """

    x: NDArray[np.float64]
    satisfied: bool
    iterations: int
    starts_used: int


def workspace_bounds(
    t0: NDArray[np.float64], config: SolverConfig
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The (low, high) box on the 6-vector ``x``: the workspace box on ``t``, ``±bound`` on w."""
    low_t = t0 - config.workspace_radius_m if config.workspace_low is None else np.array(config.workspace_low, float)
    high_t = t0 + config.workspace_radius_m if config.workspace_high is None else np.array(config.workspace_high, float)
    if np.any(low_t > high_t):
        raise SolverError(
            f"workspace box is empty: low {low_t.tolist()} exceeds high {high_t.tolist()}; "
            "every low corner coordinate must be ≤ the high one"
        )
    b = config.rotation_bound_rad
    return np.concatenate([low_t, [-b] * 3]), np.concatenate([high_t, [b] * 3])


def check_start(t0: NDArray[np.float64], R0: NDArray[np.float64], low: NDArray[np.float64], high: NDArray[np.float64]) -> None:
    """Raise :class:`SolverError` when the start pose is not finite or lies outside the box."""
    if not (np.all(np.isfinite(t0)) and np.all(np.isfinite(R0))):
        raise SolverError(f"start pose is not finite: t0 = {t0.tolist()}; give a finite pose")
    if np.any(t0 < low[:3] - 1e-12) or np.any(t0 > high[:3] + 1e-12):
        raise SolverError(
            f"start translation {np.round(t0, 4).tolist()} lies outside the workspace box "
            f"[{np.round(low[:3], 4).tolist()}, {np.round(high[:3], 4).tolist()}]; "
            "widen the box (SolverConfig.workspace_low/high) so it contains the start"
        )


def is_satisfied(objective: Objective, x: NDArray[np.float64], default_tol: float) -> bool:
    """Every term's cost at ``x`` is below its tolerance."""
    return all(float(t.value(x)) < term_tolerance(t, default_tol) for t in objective.terms)


def _slsqp(
    objective: Objective, z0: NDArray[np.float64], bounds: Bounds, config: SolverConfig
) -> tuple[NDArray[np.float64], int]:
    res = minimize(
        objective.value_and_grad,
        z0,
        jac=True,
        method="SLSQP",
        bounds=bounds,
        options={"maxiter": config.max_iter, "ftol": config.ftol},
    )
    z = np.clip(np.asarray(res.x, dtype=np.float64), bounds.lb, bounds.ub)
    if not np.all(np.isfinite(z)):
        raise SolverError("SLSQP returned a non-finite point; check the cost terms for NaN")
    return z, int(getattr(res, "nit", 0))


def minimize_from_starts(
    objective: Objective,
    starts: Sequence[NDArray[np.float64]],
    low: NDArray[np.float64],
    high: NDArray[np.float64],
    config: SolverConfig,
) -> EngineOutcome:
    """Run SLSQP from each start (6-vectors, clipped into the box) in order; stop at the first
    that satisfies every term. Without a satisfying start, return the lowest objective.

    Polish (``config.polish``: always, or only when some term is above tolerance): SLSQP
    continues once from a start's end with the regulariser weights scaled by
    ``config.polish_scale``.
    """
    lo, hi = objective.reduce(low), objective.reduce(high)
    bounds = Bounds(lo, hi)
    best: tuple[bool, float, NDArray[np.float64]] | None = None
    iterations = 0
    used = 0
    reg = objective.regularizer
    for x_start in starts:
        used += 1
        z0 = np.clip(objective.reduce(x_start), lo, hi)
        z, nit = _slsqp(objective, z0, bounds, config)
        iterations += nit
        x = objective.full(z)
        ok = is_satisfied(objective, x, config.default_tolerance)
        polish = config.polish == "always" or (config.polish == "unsatisfied" and not ok)
        if polish and objective.terms:
            objective.regularizer = replace(
                reg, alpha=reg.alpha * config.polish_scale, beta=reg.beta * config.polish_scale
            )
            try:
                z, nit = _slsqp(objective, z, bounds, config)
            finally:
                objective.regularizer = reg
            iterations += nit
            x = objective.full(z)
            ok = is_satisfied(objective, x, config.default_tolerance)
        f, _ = objective.value_and_grad(objective.reduce(x))
        if best is None or (ok, -f) > (best[0], -best[1]):
            best = (ok, f, x)
        if ok:
            break
    if best is None:
        raise SolverError("no start to solve from; give at least one start")
    log.debug("engine: %d start(s), %d iterations, satisfied=%s", used, iterations, best[0])
    return EngineOutcome(x=best[2], satisfied=best[0], iterations=iterations, starts_used=used)


def restart_pattern(
    x0: NDArray[np.float64], config: SolverConfig, extra: Sequence[NDArray[np.float64]] = ()
) -> list[NDArray[np.float64]]:
    """The fixed start sequence: ``x0``, the caller's ``extra`` starts, then perturbations.

    Perturbation ``i`` (0-based) rotates by ``config.restart_rotation_rad`` about ±x, ±y, ±z in
    turn (π about each axis after those six), and moves ``t`` by a normal sample of standard
    deviation ``restart_translation_m`` from ``numpy.random.default_rng(restart_seed)``. The
    first perturbation keeps ``t`` (rotation only). Same config ⇒ same starts.
    """
    starts = [np.array(x0, dtype=np.float64)] + [np.array(e, dtype=np.float64) for e in extra]
    rng = np.random.default_rng(config.restart_seed)
    r = config.restart_rotation_rad
    axes = [np.array(v, float) for v in ((r, 0, 0), (0, r, 0), (0, 0, r), (-r, 0, 0), (0, -r, 0), (0, 0, -r))]
    axes += [np.array(v, float) for v in ((math.pi, 0, 0), (0, math.pi, 0), (0, 0, math.pi))]
    i = 0
    while len(starts) < config.max_restarts:
        x = np.array(x0, dtype=np.float64)
        if not config.translation_only:
            x[3:6] = axes[i % len(axes)]
        if i > 0 or config.translation_only:
            x[:3] = x0[:3] + rng.normal(0.0, config.restart_translation_m, 3)
        starts.append(x)
        i += 1
    return starts[: config.max_restarts]
