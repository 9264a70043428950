"""Label selection: program words → MetaWorld part labels, with errors that list the names."""

from __future__ import annotations

import numpy as np
import pytest

from geomanip.envs.base import CameraIntrinsics, CandidatePart, Observation
from geomanip.envs.metaworld_scene import SCENES
from geomanip.errors import PerceptionError
from geomanip.geometry.pose import Pose
from geomanip.perception.candidates import CandidateMask, candidates
from geomanip.perception.selection import LabelSelector
from geomanip.program.ir import PartRef

# Parts as the MetaWorld programs name them → the label they must select.
EXPECTED = [
    ("basketball", "body", "basketball", "basketball"),
    ("basketball", "rim", "hoop", "hooplink"),
    ("basketball", "backboard", "basketball hoop", "backboardlink.backboard"),
    ("shelf-place", "body", "blue cube", "obj"),
    ("shelf-place", "middle stack", "shelf", "shelf.middle"),
    ("button-press", "button", "red button", "button"),
    ("button-press-topdown", "button", "red button", "button"),
    ("handle-press", "grip", "red handle", "handle_link.grip"),
    ("assembly", "ring", "round ring", "asmbly_peg.ring"),
    ("assembly", "handle", "round ring", "asmbly_peg.handle"),
    ("assembly", "stick", "red stick", "peg"),
    ("assembly", "surface", "table", "tablelink"),
    ("door-open", "handle", "door", "door_link.handle"),
    ("door-open", "hinge", "door", "door_link.hinge"),
    ("door-close", "hinge", "door", "door_link.hinge"),
    ("faucet-open", "handle", "faucet", "faucet_link2.handle"),
    ("faucet-close", "base", "faucet", "faucet_link"),
    ("hammer", "head", "hammer", "hammer.head"),
    ("hammer", "head", "nail", "nail_link"),
    ("hammer", "handle", "hammer", "hammer.handle"),
]


def fake_obs(labels: list[str], shape: tuple[int, int] = (8, 12)) -> Observation:
    """An observation whose candidate i covers column block i."""
    seg = np.full(shape, -1, np.int32)
    for i in range(len(labels)):
        seg[:, i] = i
    return Observation(
        camera="cam",
        rgb=np.zeros((*shape, 3), np.uint8),
        depth_m=np.ones(shape, np.float32),
        segmentation=seg,
        candidates=tuple(CandidatePart(i, label) for i, label in enumerate(labels)),
        intrinsics=CameraIntrinsics(10.0, 10.0, shape[1] / 2 - 0.5, shape[0] / 2 - 0.5, shape[1], shape[0]),
        T_world_camera=np.eye(4),
        ee_pose=Pose.identity(),
        gripper_opening=1.0,
    )


@pytest.mark.parametrize(("task", "part", "obj", "label"), EXPECTED)
def test_program_parts_select_the_right_label(task: str, part: str, obj: str, label: str) -> None:
    labels = list(SCENES[task].labels)
    obs = fake_obs(labels)
    selector = LabelSelector.for_metaworld(task)
    sel = selector.select(PartRef(part, obj), obs, candidates(obs))
    assert sel.candidate.label == label
    np.testing.assert_array_equal(sel.candidate.mask, obs.segmentation == labels.index(label))
    assert sel.members == (labels.index(label),)


def test_spelling_variants_match() -> None:
    selector = LabelSelector.for_metaworld("basketball-v3")
    assert selector.resolve(PartRef("rim", "the basketball hoop"))[0] == ("hooplink",)
    assert selector.resolve(PartRef("surface", "ball"))[0] == ("basketball",)
    assert selector.resolve(PartRef("basketball", "basketball"))[0] == ("basketball",)
    door = LabelSelector.for_metaworld("door-open")
    assert door.resolve(PartRef("door handle", "door"))[0] == ("door_link.handle",)


def test_geometry_phrase_becomes_a_hint() -> None:
    door = LabelSelector.for_metaworld("door-open")
    labels, hint, _ = door.resolve(PartRef("left edge", "door"))
    assert labels == ("door_link.door",) and hint == "left edge"
    labels, hint, _ = door.resolve(PartRef("right end of the handle", "door"))
    assert labels == ("door_link.handle",) and hint == "rightmost point"


def test_default_with_several_parts_is_their_union() -> None:
    labels = list(SCENES["hammer"].labels)
    obs = fake_obs(labels)
    sel = LabelSelector.for_metaworld("hammer").select(PartRef("body", "hammer"), obs, candidates(obs))
    assert set(sel.members) == {labels.index("hammer.handle"), labels.index("hammer.head")}
    assert sel.candidate.pixel_count == 2 * obs.segmentation.shape[0]


def test_unknown_part_is_the_whole_object_recorded_and_unknown_object_lists_objects() -> None:
    selector = LabelSelector.for_metaworld("door-open")
    window = selector.resolve_part(PartRef("window", "door"))
    assert window.labels == ("door_link.door",) and window.fallback
    assert "unknown part word 'window'" in window.text
    with pytest.raises(PerceptionError) as info:
        selector.resolve(PartRef("body", "teapot"))
    assert "door" in str(info.value) and "safe" in str(info.value)
    with pytest.raises(PerceptionError, match="shelf-place"):
        LabelSelector.for_metaworld("juggle")


def test_hidden_part_is_empty_with_all_parts_and_an_error_without() -> None:
    labels = list(SCENES["door-open"].labels)
    visible = [label for label in labels if label != "door_link.hinge"]
    obs = fake_obs(visible)
    cands = [CandidateMask(i, label, obs.segmentation == i) for i, label in enumerate(visible)]
    all_parts = [CandidatePart(99, "door_link.hinge")]
    sel = LabelSelector.for_metaworld("door-open", all_parts).select(PartRef("hinge", "door"), obs, cands)
    assert sel.candidate.pixel_count == 0 and sel.members == (99,)
    with pytest.raises(PerceptionError) as info:
        LabelSelector.for_metaworld("door-open").select(PartRef("hinge", "door"), obs, cands)
    assert "door_link.handle" in str(info.value)  # lists the visible candidates


def test_robot_parts_are_refused() -> None:
    obs = fake_obs(["basketball"])
    with pytest.raises(PerceptionError, match="gripper pose"):
        LabelSelector.for_metaworld("basketball").select(PartRef("gripper approach", "robot"), obs, candidates(obs))
