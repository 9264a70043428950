"""Replanning: the per-episode budget, and how a moved part is followed between observations.

A *replan* is one re-perceive-and-re-solve from the current state after a failure (a stage
that did not reach its sub-goal, a grasp that did not hold, an object that slipped). The
program itself is never changed. An episode has a fixed budget (5 in the AVDC protocol).

Following a part: the clouds of a part seen at two instants are related by the part's rigid
motion. In MetaWorld the hand only translates, so a grasped part moves by a translation
``d``. :func:`estimate_translation` finds ``d`` from a full reference cloud ``P`` and a later,
possibly partial (occluded) cloud ``Q`` by trimmed translation-only ICP:

    repeat:  d ← mean over the best-matched fraction of  (q − nn_P(q − d)),
    nn_P the nearest point of P,

which is unbiased by occlusion because every point of ``Q`` is matched to its own counterpart
on ``P`` rather than comparing centroids (a partial view's centroid is biased toward what is
still visible).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from geomanip.errors import GeometryError

log = logging.getLogger(__name__)

DEFAULT_MAX_REPLANS = 5
"""The AVDC protocol's replans per episode."""


@dataclass
class ReplanBudget:
    """How many replans an episode may still make, and why each was made.

    Attributes:
        limit: replans allowed in the episode.
        reasons: one line per replan made, in order.
    """

    limit: int = DEFAULT_MAX_REPLANS
    reasons: list[str] = field(default_factory=list)

    @property
    def used(self) -> int:
        """Replans made so far."""
        return len(self.reasons)

    @property
    def left(self) -> int:
        """Replans still allowed."""
        return max(self.limit - self.used, 0)

    def take(self, reason: str) -> bool:
        """Spend one replan for ``reason``; False (nothing spent) when the budget is gone."""
        if self.used >= self.limit:
            log.info("no replan left for: %s", reason)
            return False
        self.reasons.append(reason)
        log.info("replan %d/%d: %s", self.used, self.limit, reason)
        return True


def estimate_translation(
    reference: NDArray[np.float64],
    observed: NDArray[np.float64],
    initial: NDArray[np.float64] | None = None,
    *,
    iterations: int = 15,
    keep_fraction: float = 0.8,
) -> tuple[NDArray[np.float64], float]:
    """The translation ``d`` (metres) that best maps ``reference`` onto ``observed``.

    Trimmed translation-only ICP: each observed point ``q`` is matched to its nearest reference
    point moved by ``d``; the ``keep_fraction`` best matches update ``d`` by their mean
    residual. ``initial`` is the first guess (e.g. the hand's displacement).

    Returns:
        ``(d, rms_m)``: the translation (3,) and the RMS residual of the kept matches.

    Raises:
        GeometryError: either cloud is empty or not (N, 3).
    """
    P = np.asarray(reference, dtype=np.float64)
    Q = np.asarray(observed, dtype=np.float64)
    for name, arr in (("reference", P), ("observed", Q)):
        if arr.ndim != 2 or arr.shape[1] != 3 or len(arr) == 0:
            raise GeometryError(f"{name} cloud must be a non-empty (N, 3) array, got {arr.shape}")
    d = np.zeros(3) if initial is None else np.asarray(initial, dtype=np.float64).copy()
    tree = cKDTree(P)
    keep = max(1, int(round(keep_fraction * len(Q))))
    rms = float("inf")
    for _ in range(iterations):
        dist, idx = tree.query(Q - d)
        order = np.argsort(dist)[:keep]
        resid = Q[order] - P[idx[order]]
        d_new = resid.mean(axis=0)
        rms = float(np.sqrt(np.mean(dist[order] ** 2)))
        if np.linalg.norm(d_new - d) < 1e-5:
            d = d_new
            break
        d = d_new
    return d, rms
