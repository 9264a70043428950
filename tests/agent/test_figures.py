"""The agent's drawings and tables: mask overlay, 3D trajectory figure, term/stage tables.

Previews are built here from synthetic clouds, masks and poses (no simulator).
"""

from __future__ import annotations

import dataclasses
import json
import time
from typing import Any

import numpy as np
import plotly.graph_objects as go
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from geomanip.agent.figure3d import (
    APPROACH_LENGTH_M,
    BINORMAL_LENGTH_M,
    FADED,
    LABEL_CHARS,
    stage_label,
)
from geomanip.agent.figures import (
    STAGE_HEADERS,
    TERM_HEADERS,
    code_text,
    format_cost,
    legend_entries,
    mask_overlay,
    part_colours,
    preview_colours,
    stage_overlay,
    stage_rows,
    subsample,
    term_rows,
    trajectory_figure,
)
from geomanip.agent.overlay import ALPHA
from geomanip.agent.types import ProgramPreview, StagePreview, TermRow
from geomanip.errors import AgentError
from geomanip.geometry.pose import Pose, so3_exp
from geomanip.program.ir import PartRef

BALL = PartRef("body", "ball")
RIM = PartRef("rim", "hoop")
TABLE = PartRef("surface", "table")
GRIPPER = PartRef("gripper approach", "robot")
H, W = 60, 80
DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # approach = −z


def _image() -> np.ndarray:
    rng = np.random.default_rng(3)
    return rng.integers(0, 256, size=(H, W, 3), dtype=np.uint8)


def _masks() -> dict[PartRef, np.ndarray]:
    ball = np.zeros((H, W), bool)
    ball[5:20, 5:25] = True  # top-left in the camera's orientation
    rim = np.zeros((H, W), bool)
    rim[30:50, 40:70] = True
    table = np.zeros((H, W), bool)
    table[52:60, 0:30] = True
    return {BALL: ball, RIM: rim, TABLE: table}


def _clouds() -> dict[PartRef, np.ndarray]:
    rng = np.random.default_rng(1)
    sphere = rng.normal(size=(2500, 3))
    sphere = 0.03 * sphere / np.linalg.norm(sphere, axis=1, keepdims=True) + [0.0, 0.6, 0.03]
    th = rng.uniform(0, 2 * np.pi, 1800)
    rim = np.stack([0.1 + 0.08 * np.cos(th), 0.8 + 0.08 * np.sin(th), 0.25 + 0 * th], axis=1)
    table = np.concatenate([rng.uniform(-0.3, 0.3, (4000, 2)), np.zeros((4000, 1))], axis=1)
    table[:, 1] += 0.7
    return {BALL: sphere, RIM: rim, TABLE: table}


def _path(a: Pose, b: Pose, n: int = 6) -> tuple[Pose, ...]:
    return tuple(
        Pose(a.rotation if i < n - 1 else b.rotation,
             (1 - s) * a.translation + s * b.translation)
        for i, s in enumerate(np.linspace(0.0, 1.0, n))
    )


def _term(stage: int, name: str, cost: float, tol: float = 1e-3, code: str | None = None,
          kind: str = "sub-goal") -> TermRow:
    relation = "" if code is not None else f"Positional({name})"
    return TermRow(stage, kind, name, relation, cost, tol, code)


def demo_preview(n_stages: int = 4) -> ProgramPreview:
    """A basketball-like program: grasp the ball, lift it, carry it above the hoop, release.

    Stages 2-4 hold the ball; the goals turn the gripper so that the rigid carrying of the
    ball (goal ∘ start⁻¹, chained) is not a pure translation."""
    p0 = Pose(DOWN, np.array([0.0, 0.4, 0.3]))
    goals = [
        Pose(DOWN, np.array([0.0, 0.6, 0.05])),
        Pose(so3_exp(np.array([0.0, 0.0, 0.4])) @ DOWN, np.array([0.0, 0.6, 0.3])),
        Pose(so3_exp(np.array([0.2, 0.0, 0.8])) @ DOWN, np.array([0.1, 0.8, 0.4])),
        Pose(so3_exp(np.array([0.2, 0.0, 0.8])) @ DOWN, np.array([0.1, 0.8, 0.38])),
        Pose(DOWN, np.array([0.1, 0.7, 0.4])),
        Pose(DOWN, np.array([0.0, 0.5, 0.4])),
    ]
    names = ["grasp the ball", "lift the ball", "carry it above the hoop", "release the ball",
             "back off", "go home"]
    kinds = ["grasp", "move", "move", "release", "move", "move"]
    code = "def cost(pose, clouds):\n    return float(abs(pose[2] - 0.4))\n"
    stages = []
    start = p0
    for i in range(n_stages):
        n = i + 1
        goal = goals[i % len(goals)]
        terms = (
            _term(n, f"gripper near {names[i % 6]}", 2e-5 * n),
            _term(n, "above the rim by 10 cm", 0.5 if n == 3 else 1.5e-4,
                  code=code if n == 3 else None),
            _term(n, "keep the ball upright", 3e-4, kind="path"),
        )
        held = BALL if 2 <= n <= 4 else None
        parts = (BALL, GRIPPER) if n in (1, 2) else (BALL, RIM, GRIPPER)
        stages.append(StagePreview(
            number=n, name=names[i % 6], kind=kinds[i % 6], start=start, goal=goal,
            waypoints=_path(start, goal), terms=terms, parts=parts, held=held,
            satisfied=all(t.satisfied for t in terms), solve_s=0.0 if n == 2 else 0.0123 * n,
            reused=n == 2, message="grasp at the narrowest width" if n == 1 else "",
            error="the pose is out of reach" if n == 5 else None,
        ))
        start = goal
    return ProgramPreview(
        stages=tuple(stages), clouds=_clouds(), masks=_masks(),
        labels={BALL: "ball", RIM: "hoop.rim", TABLE: "table"},
        perception={}, solve_s=0.1, resolved=tuple(s.number for s in stages if not s.reused),
    )


def _trace(fig: go.Figure, name: str) -> Any:
    found = [t for t in fig.data if t.name == name]
    assert len(found) == 1, f"{len(found)} traces named {name!r}: {[t.name for t in fig.data]}"
    return found[0]


def _xyz(trace: Any) -> np.ndarray:
    return np.stack([np.asarray(trace.x, float), np.asarray(trace.y, float),
                     np.asarray(trace.z, float)], axis=1)


# ---------------------------------------------------------------- overlay


def test_mask_pixels_move_toward_the_part_colour_and_others_are_unchanged() -> None:
    img, masks = _image(), _masks()
    colours = part_colours(masks)
    out = mask_overlay(img, masks)
    top = out[:H].astype(int)
    inside_any = np.zeros((H, W), bool)
    for part, m in masks.items():
        c = np.array(colours[part])
        before = np.abs(img[m].astype(int) - c).sum(axis=1)
        after = np.abs(top[m] - c).sum(axis=1)
        assert (after <= before).all() and (after < before).mean() > 0.95
        # interior pixels (not on the outline) are the alpha blend exactly (to rounding)
        # (the image's border continues the mask: no outline along the picture's edge)
        e = np.pad(m, 1, mode="edge")
        inner = m & e[:-2, 1:-1] & e[2:, 1:-1] & e[1:-1, :-2] & e[1:-1, 2:]
        expected = np.rint((1 - ALPHA) * img[inner] + ALPHA * c)
        assert np.abs(top[inner] - expected).max() <= 1
        # the outline is painted in the full colour
        outline = m & ~inner
        assert (top[outline] == c).all()
        inside_any |= m
    assert np.array_equal(out[:H][~inside_any], img[~inside_any])


def test_overlay_does_not_modify_its_input() -> None:
    img, masks = _image(), _masks()
    copy = img.copy()
    mask_overlay(img, masks, upside_down=True)
    assert np.array_equal(img, copy)


def test_the_legend_lists_exactly_the_parts_drawn() -> None:
    img, masks = _image(), _masks()
    colours = part_colours(masks)
    drawn = {BALL: masks[BALL], TABLE: masks[TABLE]}
    labels = {BALL: "ball", RIM: "hoop.rim", TABLE: "table"}
    entries = legend_entries(drawn, labels, colours)
    assert [e.part for e in entries] == [BALL, TABLE]
    assert entries[0].text == "the body of the ball -> ball"
    out = mask_overlay(img, drawn, labels, colours=colours)
    strip = out[H:].reshape(-1, 3)
    present = {tuple(int(v) for v in px) for px in np.unique(strip, axis=0)}
    assert colours[BALL] in present and colours[TABLE] in present
    assert colours[RIM] not in present
    # a label equal to the key is not repeated; an empty mask is still listed, marked
    empty = legend_entries({RIM: np.zeros((H, W), bool)}, {RIM: RIM.key})
    assert empty[0].text == "the rim of the hoop (no pixels)" and empty[0].pixels == 0


def test_stage_overlay_draws_the_stage_parts_in_the_preview_colours() -> None:
    preview, img = demo_preview(), _image()
    colours = preview_colours(preview)
    # stage 1 reads the ball and the gripper (a robot part, no mask): only the ball is drawn
    one = stage_overlay(img, preview, 1)
    three = stage_overlay(img, preview, 3)
    every = stage_overlay(img, preview, None)
    rim = preview.masks[RIM]
    assert np.array_equal(one[:H][rim], img[rim])  # rim not read by stage 1
    assert not np.array_equal(three[:H][rim], img[rim])
    ball = preview.masks[BALL]
    assert np.array_equal(one[:H][ball], three[:H][ball])  # one colour per part across stages
    table = preview.masks[TABLE]
    assert not np.array_equal(every[:H][table], img[table])
    assert one.shape[0] < three.shape[0] < every.shape[0]  # 1, 2 and 3 legend lines
    strip = {tuple(int(v) for v in px) for px in np.unique(one[H:].reshape(-1, 3), axis=0)}
    assert colours[BALL] in strip and colours[RIM] not in strip


def test_an_upside_down_camera_mask_at_the_top_is_drawn_at_the_bottom() -> None:
    img = np.full((H, W, 3), 40, np.uint8)
    m = np.zeros((H, W), bool)
    m[0:10, 0:15] = True  # the camera image's top-left
    out = mask_overlay(img, {BALL: m}, upside_down=True)[:H]
    changed = (out != img).any(axis=2)
    assert np.array_equal(changed, np.rot90(m, 2))  # the display's bottom-right
    assert changed[-1, -1] and not changed[0, 0]
    plain = mask_overlay(img, {BALL: m})[:H]
    assert np.array_equal((plain != img).any(axis=2), m)


def test_no_masks_gives_the_image_unchanged_with_a_note() -> None:
    img = _image()
    out = mask_overlay(img, {})
    assert out.shape[0] > H and np.array_equal(out[:H], img)


def test_bad_inputs_are_refused_with_what_was_expected() -> None:
    img, masks = _image(), _masks()
    with pytest.raises(AgentError, match=r"shape \(10, 10\).*\(60, 80\)"):
        mask_overlay(img, {BALL: np.zeros((10, 10), bool)})
    with pytest.raises(AgentError, match="uint8"):
        mask_overlay(img.astype(np.float32), masks)
    with pytest.raises(AgentError, match=r"no stage 9.*\[1, 2, 3, 4\]"):
        stage_overlay(img, demo_preview(), 9)


# ---------------------------------------------------------------- 3D figure


def test_each_stage_has_a_path_from_its_start_to_its_goal() -> None:
    preview = demo_preview()
    fig = trajectory_figure(preview)
    for s in preview.stages:
        path = _xyz(_trace(fig, stage_label(s)))
        assert np.allclose(path[0], s.start.translation) and np.allclose(path[-1], s.goal.translation)
        assert len(path) == len(s.waypoints)
        assert list(_trace(fig, stage_label(s)).text)[-1] == str(s.number)
        assert np.allclose(_xyz(_trace(fig, f"stage {s.number} goal"))[0], s.goal.translation)


def test_gripper_axes_start_at_the_pose_and_point_along_its_columns() -> None:
    preview = demo_preview()
    fig = trajectory_figure(preview)
    for s in preview.stages:
        for which, pose in (("goal", s.goal), ("start", s.start)):
            a = _xyz(_trace(fig, f"stage {s.number} {which} approach"))
            b = _xyz(_trace(fig, f"stage {s.number} {which} binormal"))
            assert np.allclose(a[0], pose.translation) and np.allclose(b[0], pose.translation)
            assert np.allclose(a[1] - a[0], APPROACH_LENGTH_M * pose.rotation[:, 2])
            assert np.allclose(b[1] - b[0], BINORMAL_LENGTH_M * pose.rotation[:, 1])


def test_held_part_moves_rigidly_with_the_gripper() -> None:
    """In the gripper's frame the held cloud is where it was when the holding began."""
    preview = demo_preview()
    fig = trajectory_figure(preview)
    observed = _xyz(_trace(fig, BALL.key))
    first = preview.stages[1]  # stage 2 is the first holding the ball
    in_gripper = first.start.inverse().apply(observed)
    for s in preview.stages[1:4]:
        moved = _xyz(_trace(fig, f"{BALL.key} at stage {s.number} goal"))
        assert np.allclose(s.goal.inverse().apply(moved), in_gripper, atol=1e-5)
    names = {t.name for t in fig.data}
    assert f"{BALL.key} at stage 1 goal" not in names  # not held in the grasp stage
    assert not any(n.startswith(RIM.key + " at") for n in names)


def test_the_legend_has_one_entry_per_part_and_per_stage_grouping_its_traces() -> None:
    """Clicking a stage's entry toggles its group: the path, markers, axes and the held
    cloud at its goal are all in ``"stage k"``; only the path is listed, by the stage's name."""
    preview = demo_preview()
    fig = trajectory_figure(preview)
    listed = [t.name for t in fig.data if t.showlegend is not False]
    parts = sorted(preview.clouds)
    assert listed == [p.key for p in parts] + [stage_label(s) for s in preview.stages]
    assert stage_label(preview.stages[2]) == "stage 3: carry it above the hoop"
    assert fig.layout.legend.groupclick == "togglegroup"
    for s in preview.stages:
        group = [t for t in fig.data if t.legendgroup == f"stage {s.number}"]
        names = {t.name for t in group}
        assert {f"stage {s.number} {w}{a}" for w in ("goal", "start")
                for a in ("", " approach", " binormal")} | {stage_label(s)} <= names
        held = f"{BALL.key} at stage {s.number} goal"
        assert (held in names) == (s.held == BALL)
        assert sum(t.showlegend is not False for t in group) == 1
    for p in parts:  # an observed cloud is its own group, apart from the stages
        assert _trace(fig, p.key).legendgroup == p.key


def test_a_long_stage_name_is_cut_in_the_legend() -> None:
    s = demo_preview(1).stages[0]
    label = stage_label(dataclasses.replace(s, name="move the ball " + "a" * 80))
    assert len(label) == LABEL_CHARS and label.startswith("stage 1: move the ball a")
    assert label[-1] == "…"
    assert stage_label(dataclasses.replace(s, name="")) == "stage 1"


@settings(max_examples=25, deadline=None)
@given(n=st.integers(0, 3000), k=st.integers(0, 800), seed=st.integers(0, 5))
def test_subsampling_caps_points_and_is_deterministic(n: int, k: int, seed: int) -> None:
    cloud = np.random.default_rng(seed).normal(size=(n, 3))
    a, b = subsample(cloud, k), subsample(cloud.copy(), k)
    assert len(a) == min(n, k) and np.array_equal(a, b)
    if len(a):  # rows of the cloud, in its order
        idx = [int(np.flatnonzero((cloud == row).all(axis=1))[0]) for row in a[:20]]
        assert idx == sorted(idx)


def test_subsampling_drops_non_finite_points_and_refuses_bad_shapes() -> None:
    cloud = np.zeros((10, 3))
    cloud[3, 1] = np.nan
    assert len(subsample(cloud, 100)) == 9
    with pytest.raises(AgentError, match=r"\(N, 3\)"):
        subsample(np.zeros((5, 2)), 3)


def test_the_figure_respects_the_point_budget_and_is_reproducible() -> None:
    preview = demo_preview()
    fig = trajectory_figure(preview, max_points_per_part=600, max_points_total=5000)
    clouds = [t for t in fig.data if t.name.startswith("the ")]
    assert len(clouds) == 3 + 3  # three parts, the ball at three goals
    assert all(len(t.x) <= 600 for t in clouds)
    tight = trajectory_figure(preview, max_points_total=1200)
    assert sum(len(t.x) for t in tight.data if t.name.startswith("the ")) <= 1200
    assert fig.to_json() == trajectory_figure(preview).to_json()


def test_the_figure_serialises_small_with_equal_axes_and_a_kept_camera() -> None:
    fig = trajectory_figure(demo_preview(), stage=3)
    text = fig.to_json()
    assert len(text.encode()) < 1_000_000
    layout = json.loads(text)["layout"]
    assert layout["scene"]["aspectmode"] == "data"
    assert layout["uirevision"] == layout["scene"]["uirevision"] != ""
    assert layout["scene"]["xaxis"]["title"]["text"] == "x (m)"


def test_the_selected_stage_is_highlighted_and_the_others_faded() -> None:
    fig = trajectory_figure(demo_preview(), stage=3)
    assert _trace(fig, "stage 3: carry it above the hoop").opacity == 1.0
    assert _trace(fig, "stage 2: lift the ball").opacity == pytest.approx(FADED)
    assert _trace(fig, "stage 3 start").opacity < _trace(fig, "stage 3 goal").opacity
    assert "stage 3: carry it above the hoop" in _trace(fig, "stage 3 goal").hovertext[0]
    with pytest.raises(AgentError, match="no stage 7"):
        trajectory_figure(demo_preview(), stage=7)


def test_an_empty_preview_draws_an_empty_figure() -> None:
    empty = ProgramPreview((), {}, {}, {}, {}, 0.0, ())
    fig = trajectory_figure(empty)
    assert len(fig.data) == 0 and fig.layout.annotations


def test_a_four_stage_three_part_figure_builds_quickly() -> None:
    preview = demo_preview()
    trajectory_figure(preview)
    t0 = time.perf_counter()
    trajectory_figure(preview, stage=2).to_json()
    assert time.perf_counter() - t0 < 0.5


# ---------------------------------------------------------------- tables


def test_term_rows_have_one_row_per_term_with_met_iff_below_tolerance() -> None:
    preview = demo_preview()
    rows = term_rows(preview)
    assert len(rows) == sum(len(s.terms) for s in preview.stages)
    assert all(len(r) == len(TERM_HEADERS) for r in rows)
    col = {h: i for i, h in enumerate(TERM_HEADERS)}
    terms = [t for s in preview.stages for t in s.terms]
    for r, t in zip(rows, terms, strict=True):
        assert r[col["met"]] == ("✓" if t.cost < t.tolerance else "✗")
        assert r[col["cost"]] == format_cost(t.cost)
        assert r[col["code"]] == ("yes" if t.code else "")
    three = term_rows(preview, 3)
    assert {r[0] for r in three} == {3} and len(three) == 3
    coded = [r for r in three if r[col["code"]] == "yes"]
    assert coded[0][col["reading"]] == "model-written code" and coded[0][col["met"]] == "✗"
    with pytest.raises(AgentError):
        term_rows(preview, 0)


@pytest.mark.parametrize(
    ("x", "text"),
    [(0.123456, "0.123"), (12.0, "12.0"), (100.0, "100"), (1234.5, "1.23e+03"),
     (0.001, "0.00100"), (4.5678e-5, "4.57e-05"), (0.0, "0"), (float("inf"), "inf")],
)
def test_costs_are_formatted_with_three_significant_digits(x: float, text: str) -> None:
    assert format_cost(x) == text


def test_stage_rows_show_reuse_time_and_errors() -> None:
    rows = stage_rows(demo_preview(5))
    col = {h: i for i, h in enumerate(STAGE_HEADERS)}
    assert [r[col["stage"]] for r in rows] == [1, 2, 3, 4, 5]
    assert rows[1][col["solve"]] == "reused" and rows[0][col["solve"]] == "solved now"
    assert rows[2][col["solve ms"]] == "37"
    assert rows[1][col["held"]] == BALL.key and rows[0][col["held"]] == ""
    assert rows[2][col["satisfied"]] == "✗" and rows[0][col["satisfied"]] == "✓"
    assert rows[4][col["satisfied"]] == "error"
    assert rows[4][col["message"]] == "error: the pose is out of reach"
    assert rows[0][col["message"]] == "grasp at the narrowest width"


def test_code_text_gives_the_model_written_code_per_stage() -> None:
    preview = demo_preview()
    text = code_text(preview)
    assert text.startswith("# stage 3: carry it above the hoop\n# sub-goal: above the rim by 10 cm\n")
    assert "def cost(pose, clouds):" in text and text.count("# stage") == 1
    compile(text, "<code>", "exec")  # the text is Python
    plain = ProgramPreview(preview.stages[:2], {}, {}, {}, {}, 0.0, ())
    assert code_text(plain) == ""
