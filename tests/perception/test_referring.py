"""Referring expressions: phrase parsing, scoring from clouds (property tests: moving the
candidate changes the choice accordingly), the selector's binding for the episode, and the
LIBERO-Spatial check against the BDDL goal's object."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from numpy.typing import NDArray

from geomanip.envs.base import BACKGROUND, CameraIntrinsics, CandidatePart, Observation
from geomanip.envs.libero_scene import libero_vocabulary
from geomanip.geometry.pose import Pose
from geomanip.perception.candidates import candidates
from geomanip.perception.object_names import unify_object_names
from geomanip.perception.parser import GeometryParser
from geomanip.perception.referring import (
    ReferringError,
    ReferringPhrase,
    Relation,
    parse_referring,
    score_candidates,
    view_axes,
)
from geomanip.perception.selection import LabelSelector
from geomanip.program.ir import PartRef

# ------------------------------------------------------------------------------ parsing

PHRASES = [
    ("the black bowl between the plate and the ramekin", "black bowl", "between", ("plate", "ramekin"), None),
    ("the black bowl next to the ramekin", "black bowl", "next_to", ("ramekin",), None),
    ("the black bowl from table center", "black bowl", "table_center", (), None),
    ("the black bowl at the center of the table", "black bowl", "table_center", (), None),
    ("the black bowl on the cookie box", "black bowl", "on", ("cookie box",), None),
    ("the black bowl in the top drawer of the wooden cabinet", "black bowl", "drawer", ("wooden cabinet",), "top"),
    ("the akita black bowl in the top layer of the wooden cabinet", "akita black bowl", "drawer",
     ("wooden cabinet",), "top"),
    ("the bowl in the bottom drawer", "bowl", "drawer", ("cabinet",), "bottom"),
    ("the black bowl on the ramekin", "black bowl", "on", ("ramekin",), None),
    ("the black bowl on top of the stove", "black bowl", "on", ("stove",), None),
    ("the black bowl near the plate", "black bowl", "next_to", ("plate",), None),
    ("the black bowl beside the plate", "black bowl", "next_to", ("plate",), None),
    ("the bowl nearest to the plate", "bowl", "next_to", ("plate",), None),
    ("the mug inside the basket", "mug", "in", ("basket",), None),
    ("the mug in the basket", "mug", "in", ("basket",), None),
    ("the bowl to the left of the plate", "bowl", "left_of", ("plate",), None),
    ("the bowl right of the plate", "bowl", "right_of", ("plate",), None),
    ("the bowl in front of the plate", "bowl", "front_of", ("plate",), None),
    ("the bowl behind the plate", "bowl", "behind", ("plate",), None),
    ("the left plate", "plate", "extreme", (), "left"),
    ("the right plate", "plate", "extreme", (), "right"),
    ("the rightmost plate", "plate", "extreme", (), "right"),
    ("the plate on the left", "plate", "extreme", (), "left"),
    ("the front bowl", "bowl", "extreme", (), "front"),
    ("both moka pots", "moka pots", "all", (), None),
]


@pytest.mark.parametrize(("text", "head", "kind", "landmarks", "level"), PHRASES)
def test_phrases_parse_and_print_back(text: str, head: str, kind: str, landmarks: tuple[str, ...],
                                      level: str | None) -> None:
    p = parse_referring(text)
    assert p.head == head and p.relation is not None
    assert (p.relation.kind, p.relation.landmarks, p.relation.level) == (kind, landmarks, level)
    assert parse_referring(p.text) == p  # round trip through the canonical text


@pytest.mark.parametrize("name", ["black bowl", "wooden cabinet", "the cookie box", "moka pot",
                                  "living room table", "box of cookies"])
def test_plain_names_have_no_relation(name: str) -> None:
    assert parse_referring(name).relation is None


def test_a_known_name_with_a_relation_word_is_not_split() -> None:
    assert parse_referring("bowl on stand", names=("bowl on stand",)).relation is None


def test_an_unknown_relation_word_lists_the_known_relations() -> None:
    with pytest.raises(ReferringError, match="under") as info:
        parse_referring("the black bowl under the plate")
    assert "between X and Y" in str(info.value) and "next to X" in str(info.value)


# ------------------------------------------------------------------------------ scoring

def box(centre: tuple[float, float, float], half: tuple[float, float, float], n: int = 400,
        seed: int = 0) -> NDArray[np.float64]:
    """Points filling an axis-aligned box (a stand-in for an object's visible surface)."""
    rng = np.random.default_rng(seed)
    return np.asarray(centre) + (rng.random((n, 3)) * 2 - 1) * np.asarray(half)


def bowl(x: float, y: float, z0: float = 0.0) -> NDArray[np.float64]:
    return box((x, y, z0 + 0.03), (0.06, 0.06, 0.03))


# a camera in front of the table (at +x) looking toward the robot (−x), as LIBERO's agentview
LOOK_MINUS_X = np.array([[0.0, 0.0, -1.0, 1.0], [1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 1.0],
                         [0.0, 0.0, 0.0, 1.0]])
"""Camera → world: camera x (right) = world +y, camera y (down) = world −z, camera z (view) = −x."""


def choose(rel: Relation, cands: dict[str, NDArray[np.float64]], lms: list[NDArray[np.float64]] | None = None,
           **kw: object) -> str:
    return score_candidates(rel, cands, lms or [], T_world_camera=LOOK_MINUS_X, **kw)[0].label  # type: ignore[arg-type]


def test_view_axes_of_a_camera_looking_along_minus_x() -> None:
    axes = view_axes(LOOK_MINUS_X)
    np.testing.assert_allclose(axes["right"], [0, 1, 0])
    np.testing.assert_allclose(axes["left"], [0, -1, 0])
    np.testing.assert_allclose(axes["front"], [1, 0, 0])  # toward the camera
    np.testing.assert_allclose(axes["back"], [-1, 0, 0])


@pytest.mark.parametrize("t", np.linspace(0.1, 0.9, 5))
def test_between_follows_the_candidate_onto_the_segment(t: float) -> None:
    a, b = np.array([0.0, -0.3]), np.array([0.0, 0.3])
    on = a + t * (b - a)
    rel = Relation("between", ("plate", "ramekin"))
    lms = [bowl(*a), bowl(*b)]
    cands = {"bowl_1": bowl(on[0], on[1]), "bowl_2": bowl(on[0] + 0.2, on[1])}
    assert choose(rel, cands, lms) == "bowl_1"
    cands = {"bowl_1": bowl(on[0] + 0.2, on[1]), "bowl_2": bowl(on[0] + 0.02, on[1])}
    assert choose(rel, cands, lms) == "bowl_2"


@pytest.mark.parametrize("d", [0.12, 0.2, 0.35])
def test_next_to_picks_the_nearer(d: float) -> None:
    rel = Relation("next_to", ("ramekin",))
    lm = [bowl(0.0, 0.0)]
    assert choose(rel, {"bowl_1": bowl(d, 0.0), "bowl_2": bowl(d + 0.1, 0.1)}, lm) == "bowl_1"
    assert choose(rel, {"bowl_1": bowl(d + 0.1, 0.1), "bowl_2": bowl(0.0, d)}, lm) == "bowl_2"


def test_on_needs_the_footprint_and_the_top() -> None:
    rel = Relation("on", ("cookie box",))
    cookie = box((0.0, 0.0, 0.03), (0.08, 0.05, 0.03))  # top at 6 cm
    on_top = bowl(0.01, 0.0, z0=0.06)
    beside = bowl(0.2, 0.0)
    assert choose(rel, {"bowl_1": on_top, "bowl_2": beside}, [cookie]) == "bowl_1"
    assert choose(rel, {"bowl_1": beside, "bowl_2": on_top}, [cookie]) == "bowl_2"
    # right above the footprint but on the table (e.g. in front, seen overlapping): not on it
    low = bowl(0.0, 0.0, z0=0.0)
    high = bowl(0.05, 0.02, z0=0.06)
    assert choose(rel, {"bowl_1": low, "bowl_2": high}, [cookie]) == "bowl_2"


def test_in_the_drawer_by_level() -> None:
    cabinet = box((0.0, 0.0, 0.15), (0.15, 0.12, 0.15))  # 0 … 0.30 m
    top_in = bowl(0.0, 0.0, z0=0.21)
    bottom_in = bowl(0.0, 0.0, z0=0.01)
    on_top = bowl(0.0, 0.0, z0=0.30)
    c = {"bowl_1": top_in, "bowl_2": bottom_in, "bowl_3": on_top}
    assert choose(Relation("drawer", ("cabinet",), "top", "drawer"), c, [cabinet]) == "bowl_1"
    assert choose(Relation("drawer", ("cabinet",), "bottom", "drawer"), c, [cabinet]) == "bowl_2"
    assert choose(Relation("in", ("cabinet",)), {"a": on_top, "b": bottom_in}, [cabinet]) == "b"
    assert choose(Relation("on", ("cabinet",)), c, [cabinet]) == "bowl_3"


@pytest.mark.parametrize("y", [-0.3, -0.1, 0.2])
def test_left_and_right_are_the_cameras(y: float) -> None:
    """The camera looks along −x, so its right is world +y: the plate at larger y is right."""
    c = {"plate_1": bowl(0.0, y), "plate_2": bowl(0.0, y + 0.3)}
    assert choose(Relation("extreme", level="right"), c) == "plate_2"
    assert choose(Relation("extreme", level="left"), c) == "plate_1"
    assert choose(Relation("right_of", ("mug",)), c, [bowl(0.0, y + 0.15)]) == "plate_2"
    assert choose(Relation("left_of", ("mug",)), c, [bowl(0.0, y + 0.15)]) == "plate_1"
    # front is toward the camera (+x here)
    c = {"plate_1": bowl(0.2, y), "plate_2": bowl(-0.2, y)}
    assert choose(Relation("extreme", level="front"), c) == "plate_1"
    assert choose(Relation("behind", ("mug",)), c, [bowl(0.0, y)]) == "plate_2"


@pytest.mark.parametrize("x", [-0.2, 0.0, 0.15])
def test_table_center_is_the_visible_tops_centre(x: float) -> None:
    table = box((x, 0.0, -0.02), (0.5, 0.6, 0.02), n=4000)
    c = {"bowl_1": bowl(x + 0.3, 0.3), "bowl_2": bowl(x + 0.03, -0.02)}
    assert choose(Relation("table_center"), c, table=table) == "bowl_2"


def test_an_unseen_candidate_loses_and_a_missing_landmark_is_an_error() -> None:
    rel = Relation("next_to", ("ramekin",))
    s = score_candidates(rel, {"a": np.zeros((0, 3)), "b": bowl(0.3, 0.0)}, [bowl(0.0, 0.0)])
    assert s[0].label == "b" and s[1].score == np.inf
    with pytest.raises(ReferringError, match="landmark"):
        score_candidates(rel, {"a": bowl(0, 0)}, [np.zeros((0, 3))])


# ------------------------------------------------------------------------------ selector

SPATIAL = ["akita_black_bowl_1", "akita_black_bowl_2", "cookies_1", "glazed_rim_porcelain_ramekin_1",
           "plate_1", "wooden_cabinet_1", "flat_stove_1", "main_table"]


def raycast_observation(boxes: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]],
                        *, width: int = 160, height: int = 120) -> Observation:
    """An RGB-less observation of axis-aligned boxes (label → (centre, half size)) seen by a
    camera at (1.2, 0, 1.0) looking at the table centre along −x, tilted down (as LIBERO's
    agentview). Depth and segmentation come from ray–box intersection."""
    eye = np.array([1.2, 0.0, 1.0])
    target = np.array([0.0, 0.0, 0.0])
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], axis=1)
    T[:3, 3] = eye
    f = 0.5 * height / np.tan(np.radians(45) / 2)
    K = CameraIntrinsics(f, f, width / 2, height / 2, width, height)
    u, v = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    rays_c = np.stack([(u - K.cx) / f, (v - K.cy) / f, np.ones_like(u)], axis=-1)
    rays_w = rays_c @ T[:3, :3].T
    depth = np.full((height, width), np.inf)
    seg = np.full((height, width), BACKGROUND, dtype=np.int32)
    parts = []
    for i, (label, (c, h)) in enumerate(boxes.items()):
        parts.append(CandidatePart(i, label))
        lo, hi = np.asarray(c) - h, np.asarray(c) + h
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (lo - eye) / rays_w
            t2 = (hi - eye) / rays_w
        tmin = np.nanmax(np.minimum(t1, t2), axis=-1)
        tmax = np.nanmin(np.maximum(t1, t2), axis=-1)
        hit = (tmax >= tmin) & (tmin > 0)
        d = tmin * rays_c[..., 2]  # depth along the optical axis
        closer = hit & (d < depth)
        depth[closer] = d[closer]
        seg[closer] = i
    depth[~np.isfinite(depth)] = 0.0
    return Observation("agentview", None, depth.astype(np.float32), seg, tuple(parts), K, T,
                       Pose.identity(), 1.0)


def spatial_scene(bowl1: tuple[float, float], bowl2: tuple[float, float]) -> Observation:
    def b(xy: tuple[float, float]) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        return (xy[0], xy[1], 0.03), (0.05, 0.05, 0.03)
    return raycast_observation({
        "main_table": ((0.0, 0.0, -0.02), (0.5, 0.6, 0.02)),
        "plate_1": ((0.0, 0.25, 0.005), (0.08, 0.08, 0.005)),
        "glazed_rim_porcelain_ramekin_1": ((0.0, -0.25, 0.025), (0.04, 0.04, 0.025)),
        "akita_black_bowl_1": b(bowl1),
        "akita_black_bowl_2": b(bowl2),
    })


def spatial_selector() -> LabelSelector:
    return LabelSelector.from_vocabulary(libero_vocabulary(SPATIAL))


@pytest.mark.parametrize("swap", [False, True])
def test_the_selector_binds_the_chosen_instance_for_the_episode(swap: bool) -> None:
    between, elsewhere = (0.0, 0.0), (0.2, -0.3)
    obs = spatial_scene(*((elsewhere, between) if swap else (between, elsewhere)))
    want = "akita_black_bowl_2" if swap else "akita_black_bowl_1"
    sel = spatial_selector()
    phrase = "black bowl between the plate and the ramekin"
    s = sel.select(PartRef("body", phrase), obs, candidates(obs))
    assert s.candidate.label == want, s.reason
    assert "bound to " + want in s.reason and "between" in s.reason
    # the bowls move (the chosen one is carried); the phrase and the bare head keep the binding
    moved = spatial_scene(*((elsewhere, (0.3, 0.4)) if swap else ((0.3, 0.4), elsewhere)))
    for obj in (phrase, "black bowl", "bowl", "akita black bowl"):
        assert sel.select(PartRef("body", obj), moved, candidates(moved)).candidate.label == want
    (b,) = sel.bindings
    assert b.label == want and b.relation == "between" and len(b.scores) == 2 and not b.warning
    sel.reset_bindings()
    assert sel.bindings == ()


def test_a_new_selector_with_no_relation_takes_the_first_and_warns() -> None:
    obs = spatial_scene((0.0, 0.0), (0.2, -0.3))
    sel = spatial_selector()
    s = sel.select(PartRef("body", "black bowl"), obs, candidates(obs))
    assert s.candidate.label == "akita_black_bowl_1"
    assert "nothing told them apart" in sel.bindings[0].warning


def test_close_scores_are_a_recorded_ambiguity() -> None:
    obs = spatial_scene((0.0, 0.1), (0.0, -0.1))  # both bowls next to nothing in particular
    sel = spatial_selector()
    sel.select(PartRef("body", "black bowl between the plate and the ramekin"), obs, candidates(obs))
    assert "ambiguous" in sel.bindings[0].warning


def test_the_parse_report_records_bindings() -> None:
    obs = spatial_scene((0.2, -0.3), (0.0, 0.0))
    parser = GeometryParser(spatial_selector())
    _clouds, report = parser.parse([PartRef("body", "black bowl next to the ramekin")], obs)
    (b,) = report.to_json()["bindings"]
    assert b["label"] == "akita_black_bowl_1" and b["relation"] == "next_to"
    assert [s["label"] for s in b["scores"]] == ["akita_black_bowl_1", "akita_black_bowl_2"]


def test_left_and_right_plates_are_two_objects_for_the_program() -> None:
    from geomanip.program.text import parse_program

    text = """- "put the mugs on the plates":
  - "grasp the white mug" stage: (stage 1)
    - <"grasp", "the body of the white mug">
  - "over the left plate" stage: (stage 2)
    - <"sub-goal constraints", "the center of the body of the white mug", "the center of the body of the left plate", "the center of the body of the white mug is above the center of the body of the left plate by 5 cm">
  - "over the right plate" stage: (stage 3)
    - <"sub-goal constraints", "the center of the body of the white mug", "the center of the body of the right plate", "the center of the body of the white mug is above the center of the body of the right plate by 5 cm">
"""
    sel = LabelSelector.from_vocabulary(libero_vocabulary(
        ["porcelain_mug_1", "white_yellow_mug_1", "plate_1", "plate_2", "living_room_table"]))
    out = unify_object_names(parse_program(text), sel)
    assert "right plate" not in out.renames and "left plate" not in out.renames


def test_metaworld_names_are_unchanged() -> None:
    """A MetaWorld object phrase with no look-alike resolves as before (no binding)."""
    sel = LabelSelector.for_metaworld("basketball")
    assert sel.resolve_part(PartRef("body", "basketball")).labels == ("basketball",)
    assert sel.match_object("ball").referring is None
    assert isinstance(parse_referring("ball"), ReferringPhrase)


def test_a_bare_name_after_one_referring_expression_is_renamed_to_it() -> None:
    from geomanip.program.text import parse_program

    text = """- "pick up the black bowl next to the ramekin and place it on the plate":
  - "grasp the bowl" stage: (stage 1)
    - <"grasp", "the body of the black bowl next to the ramekin">
  - "over the plate" stage: (stage 2)
    - <"sub-goal constraints", "the center of the body of the black bowl", "the center of the body of the plate", "the center of the body of the black bowl is above the center of the body of the plate by 5 cm">
"""
    out = unify_object_names(parse_program(text), spatial_selector())
    assert out.renames == {"black bowl": "black bowl next to the ramekin"}


# ------------------------------------------------------------------------------ LIBERO

SPATIAL_INITS = range(5)


def _goal_object(bddl: str) -> str:
    """The object the BDDL goal moves: the first argument of its first predicate."""
    import re

    m = re.search(r"\(:goal\s*\(And\s*\(\w+\s+(\w+)", bddl)
    assert m is not None
    return m.group(1)


@pytest.fixture(scope="module")
def spatial_picks() -> list[tuple[int, int, str, str, str, float]]:
    """(task, init, phrase, chosen, expected, gap between the best two scores) for init
    states 0..4 of the 10 spatial tasks.
    The simulator's state is read here only as ground truth (the BDDL goal's object)."""
    import re

    pytest.importorskip("libero.libero")
    from geomanip.envs.libero import LiberoEnv

    out = []
    for task in range(10):
        env = LiberoEnv(f"libero_spatial/{task}", camera_size=(128, 128))
        try:
            phrase_m = re.search(r"pick up the (.+?) and place", env.task.language)
            assert phrase_m is not None, env.task.language
            phrase = phrase_m.group(1)
            want = _goal_object(env.task.bddl_file.read_text())
            assert want == env.ground_truth.objects_of_interest()[0]
            for init in SPATIAL_INITS:
                env.reset(init)
                obs = env.observe("agentview", rgb=False)
                sel = LabelSelector.from_vocabulary(env.scene_vocabulary())
                got = sel.select(PartRef("body", phrase), obs, candidates(obs)).candidate.label
                (b,) = sel.bindings
                gap = b.scores[1].score - b.scores[0].score
                out.append((task, init, phrase, got, want, gap))
        finally:
            env.close()
    return out


def test_libero_spatial_phrases_pick_the_goals_bowl(
        spatial_picks: list[tuple[int, int, str, str, str, float]]) -> None:
    wrong = [p for p in spatial_picks if p[3] != p[4]]
    for task in range(10):
        gaps = [p[5] for p in spatial_picks if p[0] == task]
        logging.getLogger(__name__).info("spatial task %d %r: smallest score gap %.3f",
                                         task, spatial_picks[task * len(SPATIAL_INITS)][2], min(gaps))
    assert len(spatial_picks) == 10 * len(SPATIAL_INITS)
    assert not wrong, f"{len(spatial_picks) - len(wrong)}/{len(spatial_picks)} right; wrong: {wrong}"


def test_libero_10_left_and_right_plates() -> None:
    """LIVING_ROOM_SCENE5: "the left plate" is the goal's plate for the white mug (plate_1),
    "the right plate" the yellow-and-white mug's (plate_2): the camera's left and right."""
    pytest.importorskip("libero.libero")
    from geomanip.envs.libero import LiberoEnv

    env = LiberoEnv("libero_10/4", camera_size=(128, 128))
    try:
        for init in range(3):
            env.reset(init)
            obs = env.observe("agentview", rgb=False)
            sel = LabelSelector.from_vocabulary(env.scene_vocabulary())
            left = sel.select(PartRef("body", "left plate"), obs, candidates(obs)).candidate.label
            right = sel.select(PartRef("body", "right plate"), obs, candidates(obs)).candidate.label
            both = sel.select(PartRef("body", "both plates"), obs, candidates(obs)).candidate.label
            assert (left, right) == ("plate_1", "plate_2"), init
            assert set(both.split("+")) == {"plate_1", "plate_2"}
    finally:
        env.close()


def test_a_referring_expression_split_by_of_is_put_back_together() -> None:
    """"the rim of the black bowl in the top drawer of the wooden cabinet" reads as part
    "rim of black bowl in the top drawer" of the cabinet; the selector reads the bowl."""
    from geomanip.program.refs import parse_part, parse_ref

    sel = spatial_selector()
    lifted = sel.lift_referring(parse_part("the rim of the black bowl in the top drawer of the wooden cabinet"))
    assert lifted.part == "rim" and parse_referring(lifted.obj).relation is not None
    assert parse_referring(lifted.obj).head == "black bowl"
    ref = parse_ref("the center of the black bowl in the top drawer of the wooden cabinet").part_ref
    assert sel.resolve_part(ref).labels[0].startswith("akita_black_bowl")
    # a part of the cabinet itself is left alone
    assert sel.lift_referring(PartRef("handle of top drawer", "wooden cabinet")) == \
        PartRef("handle of top drawer", "wooden cabinet")
