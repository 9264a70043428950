"""The geometry parser on real MetaWorld renders: clouds agree with the simulator."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import numpy as np
import pytest

from geomanip.envs.base import BACKGROUND, Observation
from geomanip.envs.metaworld import MetaWorldEnv
from geomanip.errors import PartUnseenError, PerceptionError
from geomanip.perception.mask_ops import apply_mask_op
from geomanip.perception.parser import TINY_PART_NOTE, GeometryParser
from geomanip.perception.selection import LabelSelector, Selection
from geomanip.program.ir import PartRef

BALL = PartRef("body", "basketball")
RIM = PartRef("rim", "hoop")
APPROACH = PartRef("gripper approach", "robot")


def sphere_fit(points: np.ndarray) -> np.ndarray:
    A = np.c_[2.0 * points, np.ones(len(points))]
    x, *_ = np.linalg.lstsq(A, (points**2).sum(axis=1), rcond=None)
    return np.asarray(x[:3])


@pytest.fixture(scope="module")
def env() -> Iterator[MetaWorldEnv]:
    e = MetaWorldEnv("basketball", camera_size=(320, 240))
    e.reset(0)
    yield e
    e.close()


def parser_for(env: MetaWorldEnv, **kwargs: object) -> GeometryParser:
    selector = LabelSelector.for_metaworld(env.name, env.candidate_parts())
    return GeometryParser(selector, **kwargs)  # type: ignore[arg-type]


@pytest.mark.parametrize("camera", ["corner", "corner2", "corner3"])
def test_ball_and_rim_clouds_match_the_simulator(env: MetaWorldEnv, camera: str) -> None:
    env.reset(0)
    clouds, report = parser_for(env).parse([BALL, RIM, APPROACH], env.observe(camera))
    ball = clouds.get(BALL)
    assert np.linalg.norm(sphere_fit(ball) - env.ground_truth.body_position("bsktball")) < 0.002
    rim = clouds.get(RIM)
    box_centre = 0.5 * (rim.min(axis=0) + rim.max(axis=0))
    hoop_centre = env.ground_truth.body_position("hooplink")
    assert np.linalg.norm(box_centre[:2] - hoop_centre[:2]) < 0.015
    assert abs(box_centre[2] - hoop_centre[2]) < 0.01
    assert APPROACH not in clouds and report.robot_parts == (APPROACH,)
    assert report.fallback_parts == ()
    assert [p.label for p in report.parts[:2]] == ["basketball", "hooplink"]


def test_tiny_parts_keep_exactly_their_visible_pixels_and_say_so(env: MetaWorldEnv) -> None:
    """A part below ``min_pixels`` is recorded as the tiny-part case and its cloud is exactly
    the one its visible pixels give (nothing rendered alone, nothing added)."""
    env.reset(0)
    obs = env.observe("corner")
    clouds, report = parser_for(env, min_pixels=10**6).parse([BALL, RIM], obs)
    assert set(report.fallback_parts) == {BALL, RIM}
    assert all(TINY_PART_NOTE in p.note for p in report.parts)
    record = report.to_json()
    assert sorted(record["gt_mask_parts"]) == sorted([BALL.key, RIM.key])
    assert all(entry["gt_mask_fallback"] for entry in record["parts"])
    plain, plain_report = parser_for(env).parse([BALL, RIM], obs)
    assert plain_report.fallback_parts == ()
    for part in (BALL, RIM):
        np.testing.assert_array_equal(clouds.get(part), plain.get(part))
    assert all(len(clouds.get(p.part)) <= p.selected_pixels for p in report.parts)


def test_a_part_hidden_behind_the_arm_keeps_only_what_the_camera_sees() -> None:
    """From corner3 the arm hides most of the handle-press grip: the part is tiny, and every
    point of its cloud is one of its visible pixels (no more points than pixels), on the grip."""
    env = MetaWorldEnv("handle-press", camera_size=(320, 240))
    try:
        env.reset(0)
        grip = PartRef("grip", "red handle")
        obs = env.observe("corner3")
        clouds, report = parser_for(env).parse([grip], obs)
        (parsed,) = report.parts
        assert 0 < parsed.selected_pixels < 30 and parsed.used_fallback
        assert 0 < len(clouds.get(grip)) <= parsed.selected_pixels
        truth = env.ground_truth.geom_position("handle_link.grip")
        assert np.linalg.norm(clouds.get(grip) - truth, axis=1).max() < 0.12
    finally:
        env.close()


def test_a_part_with_no_visible_pixel_is_unseen_never_rendered_alone(env: MetaWorldEnv) -> None:
    """A part none of whose pixels the camera sees raises :class:`PartUnseenError` (or, with
    ``unseen_ok``, is left out and listed under ``unseen``); the other parts are parsed."""
    env.reset(0)
    obs = env.observe("corner")
    ball_id = next(c.segment_id for c in obs.candidates if c.label == "basketball")
    seg = np.where(obs.segmentation == ball_id, BACKGROUND, obs.segmentation)
    hidden = dataclasses.replace(
        obs, segmentation=seg, candidates=tuple(c for c in obs.candidates if c.segment_id != ball_id))
    with pytest.raises(PartUnseenError, match="unseen"):
        parser_for(env).parse([BALL, RIM], hidden)
    clouds, report = parser_for(env).parse([BALL, RIM], hidden, unseen_ok=True)
    assert BALL not in clouds and RIM in clouds
    assert [u["part"] for u in report.to_json()["unseen"]] == [BALL.key]
    assert report.fallback_parts == ()


def test_door_hinge_cloud_lies_on_the_hinge() -> None:
    env = MetaWorldEnv("door-open", camera_size=(320, 240))
    try:
        env.reset(0)
        hinge = PartRef("hinge", "door")
        handle = PartRef("handle", "door")
        clouds, _ = parser_for(env).parse([hinge, handle], env.observe("corner3"))
        truth = env.ground_truth.geom_position("door_link.hinge")
        assert np.linalg.norm(np.median(clouds.get(hinge), axis=0)[:2] - truth[:2]) < 0.02
        # the handle is far from the hinge (the opposite side of the door)
        assert np.linalg.norm(clouds.get(handle).mean(axis=0)[:2] - truth[:2]) > 0.2
    finally:
        env.close()


class LeftEdgeProcessor:
    """A plug-in processor: always the left edge (stands in for model-written code)."""

    def process(self, mask: np.ndarray, selection: Selection, obs: Observation) -> np.ndarray:
        return apply_mask_op("left edge", mask)


class BadShapeProcessor:
    def process(self, mask: np.ndarray, selection: Selection, obs: Observation) -> np.ndarray:
        return np.ones((3, 3), bool)


def test_processors_plug_in_and_their_output_is_checked(env: MetaWorldEnv) -> None:
    env.reset(0)
    obs = env.observe("corner")
    whole, _ = parser_for(env).parse([PartRef("backboard", "hoop")], obs)
    edge, report = GeometryParser(
        LabelSelector.for_metaworld("basketball"), LeftEdgeProcessor()
    ).parse([PartRef("backboard", "hoop")], obs)
    part = PartRef("backboard", "hoop")
    assert 0 < len(edge.get(part)) < len(whole.get(part))
    whole_rows = {tuple(p) for p in np.round(whole.get(part), 9)}
    assert all(tuple(p) in whole_rows for p in np.round(edge.get(part), 9))
    with pytest.raises(PerceptionError, match="shape"):
        GeometryParser(LabelSelector.for_metaworld("basketball"), BadShapeProcessor()).parse([part], obs)


def test_geometry_hint_from_the_part_words(env: MetaWorldEnv) -> None:
    env.reset(0)
    obs = env.observe("corner")
    board = PartRef("backboard", "hoop")
    top = PartRef("top edge of the backboard", "hoop")
    clouds, report = parser_for(env).parse([board, top], obs)
    assert report.parts[1].geometry_hint == "top edge"
    # "top" in the displayed image is up in the world for this (upside-down) camera
    assert clouds.get(top)[:, 2].mean() > clouds.get(board)[:, 2].mean() + 0.03


def test_voxel_downsampling_reduces_points(env: MetaWorldEnv) -> None:
    env.reset(0)
    obs = env.observe("corner")
    full, _ = parser_for(env).parse([PartRef("surface", "table")], obs)
    coarse, _ = parser_for(env, voxel_m=0.02).parse([PartRef("surface", "table")], obs)
    part = PartRef("surface", "table")
    assert len(coarse.get(part)) < len(full.get(part)) / 4


# --------------------------------------------------------------------------- open vocabulary


@pytest.mark.parametrize("camera", ["corner", "corner2", "corner3"])
def test_the_round_ring_of_the_green_object_is_the_ring_in_the_simulator(camera: str) -> None:
    """A model's name for the assembly ring ("the green object": its handle is green) gives the
    cloud of the ring itself: every point on the annulus around the true ring centre, none on
    the handle; the report records the mapping."""
    env = MetaWorldEnv("assembly", camera_size=(320, 240))
    try:
        env.reset(0)
        ring = PartRef("round ring", "green object")
        clouds, report = parser_for(env).parse([ring], env.observe(camera))
        pts = clouds.get(ring)
        centre = env.ground_truth.geom_position("asmbly_peg.ring")
        radius = np.linalg.norm(pts[:, :2] - centre[:2], axis=1)
        assert radius.max() < 0.075  # the ring's outer radius is 6.6 cm
        assert np.all(np.abs(pts[:, 2] - centre[2]) < 0.025)
        handle = env.ground_truth.geom_position("asmbly_peg.handle")
        assert np.linalg.norm(pts[:, :2] - handle[:2], axis=1).min() > 0.02
        (entry,) = report.to_json()["parts"]
        assert entry["label"] == "asmbly_peg.ring"
        assert "green object" in entry["mapping"] and "asmbly_peg.ring" in entry["mapping"]
    finally:
        env.close()


@pytest.mark.parametrize("camera", ["corner", "corner2", "corner3"])
def test_bottom_and_top_surface_of_the_blue_cube_are_its_bottom_and_top(camera: str) -> None:
    """'the bottom surface of the blue cube' is a layer of the cube's own points at its true
    bottom (and the top surface at its true top): inside the cube, within a layer's thickness
    of the face."""
    env = MetaWorldEnv("shelf-place", camera_size=(320, 240))
    try:
        env.reset(0)
        bottom = PartRef("bottom surface", "blue cube")
        top = PartRef("top surface", "blue cube")
        clouds, report = parser_for(env).parse([bottom, top], env.observe(camera))
        centre = env.ground_truth.body_position("obj")
        half = float(env._mw.model.geom_size[env._part_by_label("obj").geom_ids[0]][0])
        for part, face_z in ((bottom, centre[2] - half), (top, centre[2] + half)):
            pts = clouds.get(part)
            assert len(pts) > 0
            assert np.all(np.abs(pts - centre).max(axis=1) < half + 0.004)  # the cube's own points
            assert np.all(np.abs(pts[:, 2] - face_z) < 0.009), part.key  # a layer at that face
        assert [p.geometry_hint for p in report.parts] == ["bottom surface", "top surface"]
        assert all("blue cube" in p.mapping and "op" in p.mapping for p in report.parts)
    finally:
        env.close()


def test_shelf_opening_is_the_middle_stack_and_an_optional_unknown_part_is_left_out() -> None:
    """'the shelf opening of the shelf' is the middle stack's cloud; a part no object answers
    to, asked for as optional, is left out and reported instead of failing the parse."""
    env = MetaWorldEnv("shelf-place", camera_size=(320, 240))
    try:
        env.reset(0)
        opening = PartRef("shelf opening", "shelf")
        stack = PartRef("middle stack", "shelf")
        ghost = PartRef("spout", "teapot")
        obs = env.observe("corner")
        clouds, report = parser_for(env).parse([opening, stack, ghost], obs, optional=[ghost])
        np.testing.assert_array_equal(clouds.get(opening), clouds.get(stack))
        assert ghost not in clouds
        record = report.to_json()
        assert [u["part"] for u in record["unresolved"]] == [ghost.key]
        assert "known objects" in record["unresolved"][0]["error"]
        with pytest.raises(PerceptionError, match="teapot"):
            parser_for(env).parse([opening, ghost], obs)
    finally:
        env.close()
