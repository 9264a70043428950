"""The trajectory block: solved poses, paths and part clouds in an interactive 3D view.

What :func:`trajectory_figure` draws (world frame, metres; every trace named so that a test
or a browser can find it):

* ``"<part key>"`` (e.g. ``"the body of the ball"``): the part's perceived cloud, small
  markers in the part's colour (the same colour as in the mask overlay), subsampled.
* ``"<part key> at stage k goal"``: a held part's cloud where stage ``k`` leaves it. A held
  part moves rigidly with the gripper: over a stage from ``start`` to ``goal`` its points move
  by ``T = goal ∘ start⁻¹``; the transforms of successive holding stages compose, so the cloud
  at stage ``k``'s goal is ``T_k ∘ … ∘ T_j`` applied to the observed cloud.
* ``"stage k: <stage name>"`` (:func:`stage_label`): the stage's path, the waypoints'
  translations, ``start`` first and ``goal`` last, labelled with the stage number at the goal.
* ``"stage k goal"`` / ``"stage k start"``: the pose's centre ``t``; hover shows the stage and
  the pose. ``"stage k goal approach"``: the line from ``t`` to ``t + 0.08 m · R[:, 2]`` (red);
  ``"stage k goal binormal"``: ``t`` to ``t + 0.05 m · R[:, 1]`` (green); the same for the
  start, faded.

**Legend.** One entry per observed part cloud and one per stage (its path, named by
:func:`stage_label`). Every trace of stage ``k`` — its path, start and goal markers, gripper
axes and the held part's cloud at its goal — is in the legend group ``"stage k"``, so a click
on the stage's entry hides or shows all of them together (``groupclick="togglegroup"``).

With ``stage`` given, that stage's traces are drawn fully and the others faded. The view
keeps equal scales on the three axes (``aspectmode="data"``) and a fixed ``uirevision``, so a
redraw keeps the camera where the user turned it.

**Size.** The clouds are subsampled deterministically (a fixed-seed choice without
replacement): each drawn cloud gets at most ``max_points_per_part`` points and all of them
together at most ``max_points_total``, so a redraw stays light (the figure of a 4-stage,
3-part preview is a few hundred kB of JSON). Cloud coordinates are sent as float32.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import plotly.graph_objects as go
from numpy.typing import NDArray

from geomanip.agent.lookup import find_stage
from geomanip.agent.palette import RGB, preview_colours, rgba
from geomanip.agent.types import ProgramPreview, StagePreview
from geomanip.errors import AgentError
from geomanip.geometry.pose import APPROACH_AXIS, BINORMAL_AXIS, Pose
from geomanip.program.ir import PartRef

APPROACH_LENGTH_M = 0.08
"""Length of the drawn approach axis R[:, 2]."""
BINORMAL_LENGTH_M = 0.05
"""Length of the drawn binormal axis R[:, 1]."""
APPROACH_COLOUR = "#d62728"
BINORMAL_COLOUR = "#2ca02c"
STAGE_COLOURS: tuple[str, ...] = ("#1b3a5c", "#7a3b00", "#4b2a6b", "#00555a", "#6b2050", "#4f4f00")
"""Path colours, by stage number (cycled)."""
FADED = 0.25
"""Opacity of the stages not highlighted."""
START_FADE = 0.4
"""A start pose's opacity relative to its stage's."""
SUBSAMPLE_SEED = 0
"""Seed of the deterministic cloud subsampling."""
DEFAULT_UIREVISION = "geomanip-trajectory"
LABEL_CHARS = 60
"""The longest stage legend entry (characters); a longer stage name is cut with an ellipsis."""


def stage_group(number: int) -> str:
    """The legend group of every trace of stage ``number``: ``"stage 3"``."""
    return f"stage {number}"


def stage_label(s: StagePreview) -> str:
    """The stage's legend entry and the name of its path trace:
    ``"stage 3: move the basketball over the hoop"`` (at most :data:`LABEL_CHARS`)."""
    label = f"stage {s.number}: {s.name}" if s.name else f"stage {s.number}"
    return label if len(label) <= LABEL_CHARS else label[:LABEL_CHARS - 1].rstrip() + "…"


def finite_points(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """The finite rows of ``points`` (N, 3); :class:`AgentError` for another shape."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise AgentError(f"a part cloud must be an (N, 3) array of points, got shape {p.shape}")
    return p[np.isfinite(p).all(axis=1)]


def subsample(points: NDArray[np.float64], k: int, seed: int = SUBSAMPLE_SEED) -> NDArray[np.float64]:
    """At most ``k`` of the finite rows of ``points`` (N, 3), chosen by a fixed-seed draw
    without replacement and kept in their original order; the same input gives the same
    output. Raises :class:`AgentError` for a shape other than (N, 3)."""
    p = finite_points(points)
    if k <= 0:
        return p[:0]
    if len(p) <= k:
        return p
    idx = np.random.default_rng(seed).choice(len(p), size=k, replace=False)
    return p[np.sort(idx)]


@dataclass(frozen=True)
class _Cloud:
    """A cloud to draw: the part, the trace name, the points (world) and the stage it
    belongs to (``None``: the observed cloud)."""

    part: PartRef
    name: str
    points: NDArray[np.float64]
    stage: int | None


def _held_clouds(
    preview: ProgramPreview, clouds: Mapping[PartRef, NDArray[np.float64]]
) -> list[_Cloud]:
    """Each held part's (already subsampled) cloud at the goal of every stage holding it."""
    moved: dict[PartRef, Pose] = {}
    out = []
    for s in preview.stages:
        if s.held is None or s.held not in clouds:
            continue
        step = s.goal.compose(s.start.inverse())
        T = step.compose(moved.get(s.held, Pose.identity()))
        moved[s.held] = T
        out.append(_Cloud(s.held, f"{s.held.key} at stage {s.number} goal",
                          T.apply(clouds[s.held]), s.number))
    return out


def _budget(n_clouds: int, max_points_per_part: int, max_points_total: int) -> int:
    if n_clouds == 0:
        return max_points_per_part
    return max(1, min(max_points_per_part, max_points_total // n_clouds))


def _vec(v: NDArray[np.float64], digits: int = 3) -> str:
    return "(" + ", ".join(f"{x:.{digits}f}" for x in v) + ")"


def pose_text(s: StagePreview, which: str) -> str:
    """Hover text of a stage's ``which`` (``"start"`` or ``"goal"``) pose."""
    pose = s.goal if which == "goal" else s.start
    R = pose.rotation
    met = sum(t.satisfied for t in s.terms)
    lines = [
        f"stage {s.number}: {s.name} ({s.kind}) — {which}",
        f"t = {_vec(pose.translation)} m",
        f"approach {_vec(R[:, APPROACH_AXIS], 2)}, binormal {_vec(R[:, BINORMAL_AXIS], 2)}",
        f"quat wxyz {_vec(pose.quat_wxyz, 3)}",
    ]
    if which == "goal":
        lines.append(f"terms met {met}/{len(s.terms)}" + ("" if s.error is None else f"; error: {s.error}"))
    return "<br>".join(lines)


def _axis_trace(name: str, pose: Pose, axis: int, length: float, colour: str, opacity: float,
                group: str, width: float) -> go.Scatter3d:
    t = pose.translation
    end = t + length * pose.rotation[:, axis]
    seg = np.stack([t, end])
    return go.Scatter3d(
        x=seg[:, 0], y=seg[:, 1], z=seg[:, 2], mode="lines", name=name,
        line={"color": colour, "width": width}, opacity=opacity, legendgroup=group,
        showlegend=False, hoverinfo="skip",
    )


def _stage_traces(s: StagePreview, highlighted: bool | None) -> list[go.Scatter3d]:
    """The path, goal and start markers and the gripper axes of one stage.

    ``highlighted``: ``None`` (no stage selected, all drawn fully), ``True`` or ``False``."""
    opacity = 1.0 if highlighted is None or highlighted else FADED
    width = 7.0 if highlighted else 4.0
    group = stage_group(s.number)
    colour = STAGE_COLOURS[(s.number - 1) % len(STAGE_COLOURS)]
    ways = [w.translation for w in s.waypoints] or [s.start.translation, s.goal.translation]
    path = np.asarray(ways, dtype=np.float64)
    n = len(path)
    text = [""] * (n - 1) + [str(s.number)]
    hover = [f"stage {s.number}: {s.name}<br>waypoint {i + 1}/{n}<br>{_vec(p)} m"
             for i, p in enumerate(path)]
    traces = [
        go.Scatter3d(
            x=path[:, 0], y=path[:, 1], z=path[:, 2], mode="lines+markers+text",
            name=stage_label(s), legendgroup=group, showlegend=True, opacity=opacity,
            line={"color": colour, "width": width}, marker={"size": 2.5, "color": colour},
            text=text, textposition="top center", textfont={"color": colour, "size": 14},
            hovertext=hover, hoverinfo="text",
        )
    ]
    for which, pose, op, symbol in (
        ("goal", s.goal, opacity, "diamond" if s.error is None else "x"),
        ("start", s.start, opacity * START_FADE, "circle"),
    ):
        t = pose.translation
        traces.append(go.Scatter3d(
            x=[t[0]], y=[t[1]], z=[t[2]], mode="markers", name=f"stage {s.number} {which}",
            legendgroup=group, showlegend=False, opacity=op,
            marker={"size": 6 if which == "goal" else 4, "color": colour, "symbol": symbol},
            hovertext=[pose_text(s, which)], hoverinfo="text",
        ))
        traces.append(_axis_trace(f"stage {s.number} {which} approach", pose, APPROACH_AXIS,
                                  APPROACH_LENGTH_M, APPROACH_COLOUR, op, group, width))
        traces.append(_axis_trace(f"stage {s.number} {which} binormal", pose, BINORMAL_AXIS,
                                  BINORMAL_LENGTH_M, BINORMAL_COLOUR, op, group, width))
    return traces


def _cloud_trace(c: _Cloud, colour: RGB, label: str | None, opacity: float,
                 size: float) -> go.Scatter3d:
    p = c.points.astype(np.float32)
    where = "" if c.stage is None else f"<br>moved with the gripper to stage {c.stage}'s goal"
    said = f"<br>label: {label}" if label else ""
    return go.Scatter3d(
        x=p[:, 0], y=p[:, 1], z=p[:, 2], mode="markers", name=c.name,
        legendgroup=c.part.key if c.stage is None else stage_group(c.stage),
        showlegend=c.stage is None, opacity=opacity,
        marker={"size": size, "color": rgba(colour, 1.0)},
        hovertemplate=(f"{c.part.key}{said}{where}"
                       "<br>(%{x:.3f}, %{y:.3f}, %{z:.3f}) m<extra></extra>"),
    )


def trajectory_figure(
    preview: ProgramPreview,
    stage: int | None = None,
    *,
    max_points_per_part: int = 600,
    max_points_total: int = 5000,
    uirevision: str = DEFAULT_UIREVISION,
) -> go.Figure:
    """The 3D view of a preview (see the module docstring for what is drawn).

    Args:
        preview: the solved program.
        stage: the stage to highlight (1-based), or ``None`` for all alike.
        max_points_per_part: the most points one drawn cloud gets.
        max_points_total: the most cloud points in the whole figure (the per-cloud cap is
            lowered to ``max_points_total // number of clouds drawn`` when needed).
        uirevision: plotly's ``uirevision``; a redraw with the same value keeps the user's
            camera (pass a new value, e.g. the scene's name, to reset it).

    Raises:
        AgentError: ``stage`` is not a stage of the program, or a cloud is not (N, 3).
    """
    if stage is not None:
        find_stage(preview, stage)
    colours = preview_colours(preview)
    finite = {p: finite_points(c) for p, c in preview.clouds.items()}
    finite = {p: c for p, c in finite.items() if len(c)}
    n_held = sum(1 for s in preview.stages if s.held is not None and s.held in finite)
    k = _budget(len(finite) + n_held, max_points_per_part, max_points_total)
    drawn = {p: subsample(c, k) for p, c in finite.items()}

    fig = go.Figure()
    traces: list[go.Scatter3d] = []
    for part in sorted(drawn):
        traces.append(_cloud_trace(_Cloud(part, part.key, drawn[part], None), colours[part],
                                   preview.labels.get(part), 0.9, 1.5))
    for c in _held_clouds(preview, drawn):
        lit = stage is None or c.stage == stage
        traces.append(_cloud_trace(c, colours[c.part], preview.labels.get(c.part),
                                   0.6 if lit else 0.15, 1.5))
    for s in preview.stages:
        traces.extend(_stage_traces(s, None if stage is None else s.number == stage))
    fig.add_traces(traces)

    if stage is None:
        title = f"{len(preview.stages)} stage(s)" if preview.stages else "no stages solved yet"
    else:
        s = find_stage(preview, stage)
        title = f"stage {s.number}: {s.name} ({s.kind})"
    fig.update_layout(
        title={"text": title, "x": 0.02, "font": {"size": 14}},
        uirevision=uirevision,
        scene={
            "aspectmode": "data",
            "xaxis": {"title": {"text": "x (m)"}},
            "yaxis": {"title": {"text": "y (m)"}},
            "zaxis": {"title": {"text": "z (m)"}},
            "uirevision": uirevision,
        },
        legend={"itemsizing": "constant", "groupclick": "togglegroup", "tracegroupgap": 4},
        margin={"l": 0, "r": 0, "t": 32, "b": 0},
        showlegend=True,
    )
    if not traces:
        fig.add_annotation(text="no clouds or stages to show", showarrow=False,
                           xref="paper", yref="paper", x=0.5, y=0.5)
    return fig

