"""Carrying a held object clear of the scene.

A move stage without path constraints goes straight from the start pose to the solved goal.
With an object in the hand that line can sweep the object through what stands between (a
drawer's front panel, a cabinet's top). Here the straight segment is checked against the
scene's cloud — every point the camera sees, except the robot and the held object — and,
when it is not clear, replaced by *rise → traverse → descend* through a safe height.

Let ``h`` be the hand's start and ``g`` the goal, ``b = min_z(O) − h_z`` the held object's
lowest point below the hand, and ``r`` its horizontal radius about the hand. A scene point
``s`` is in the corridor when its horizontal distance to the segment ``h → g`` is at most
``r + c`` (``c`` the clearance). The hand's safe height is

    z_safe = max(h_z, g_z, max_{s in corridor} s_z + c − b),

and the segment is clear when, at every corridor point, the straight line's hand height is
already at least that point's ``s_z + c − b``. The goal's own neighbourhood (within
``r + c + 5 cm`` of ``g`` horizontally: the support it is put on, a plate wider than the bowl)
and the start's (within ``r + c``: what it was lifted from) are left out: the final descent
onto a support is what the solver asked for.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from geomanip.geometry.pose import Pose


def _segment_params(xy: NDArray[np.float64], a: NDArray[np.float64],
                    b: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(distance of each ``xy`` to the segment a → b, the parameter t ∈ [0, 1] of its foot)."""
    d = b - a
    n2 = float(d @ d)
    t = np.zeros(len(xy)) if n2 < 1e-12 else np.clip((xy - a) @ d / n2, 0.0, 1.0)
    foot = a + t[:, None] * d
    return np.linalg.norm(xy - foot, axis=1), t


def carry_waypoints(start: Pose, goal: Pose, held: NDArray[np.float64],
                    scene: NDArray[np.float64], *, clearance_m: float = 0.025,
                    min_detour_m: float = 0.01,
                    goal_margin_m: float = 0.05) -> tuple[list[Pose], dict[str, float]]:
    """Waypoints from ``start`` to ``goal`` carrying the object seen as ``held`` (world points at
    the start), clear of ``scene`` (world points); ``[goal]`` when the straight line is clear.
    Returns the waypoints and what was measured (for the record)."""
    h = np.asarray(start.translation, dtype=np.float64)
    g = np.asarray(goal.translation, dtype=np.float64)
    H = np.asarray(held, dtype=np.float64).reshape(-1, 3)
    S = np.asarray(scene, dtype=np.float64).reshape(-1, 3)
    info: dict[str, float] = {}
    if len(H) == 0 or len(S) == 0:
        return [goal], info
    below = float(H[:, 2].min() - h[2])
    radius = float(np.max(np.linalg.norm(H[:, :2] - h[:2], axis=1)))
    reach = radius + clearance_m
    dist, t = _segment_params(S[:, :2], h[:2], g[:2])
    near_goal = np.linalg.norm(S[:, :2] - g[:2], axis=1) <= reach + goal_margin_m
    near_start = np.linalg.norm(S[:, :2] - h[:2], axis=1) <= reach
    corridor = (dist <= reach) & ~near_goal & ~near_start
    if not corridor.any():
        return [goal], info
    need = S[corridor, 2] + clearance_m - below  # the hand height each corridor point asks
    line = h[2] + t[corridor] * (g[2] - h[2])
    short = float(np.max(need - line))
    info = {"corridor_points": float(corridor.sum()), "shortfall_m": round(short, 4)}
    if short <= min_detour_m:
        return [goal], info
    z_safe = max(h[2], g[2], float(need.max()))
    info["safe_height_m"] = round(z_safe, 4)
    R0, R1 = np.asarray(start.rotation), np.asarray(goal.rotation)
    out = []
    if z_safe - h[2] > 1e-3:
        out.append(Pose(R0, np.array([h[0], h[1], z_safe])))
    out.append(Pose(R1, np.array([g[0], g[1], z_safe])))
    out.append(goal)
    return out, info
