"""The vision-language selector, through the real openai client against the scripted server."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from geomanip.errors import LLMError, PerceptionError
from geomanip.llm.client import LLMClient
from geomanip.llm.images import decode_data_url
from geomanip.perception.vlm_selector import VLMSelection, VLMSelector, geometry_hint
from geomanip.program.ir import PartRef
from tests.llm.server import ScriptedServer
from tests.perception.vlm_scene import client, make_observation, scene_candidates, server

__all__ = ["client", "server"]  # fixtures

DOOR = PartRef("left edge", "door")


def _images(request: dict[str, Any]) -> list[np.ndarray]:
    content = request["messages"][-1]["content"]
    return [decode_data_url(p["image_url"]["url"]) for p in content if p.get("type") == "image_url"]


def _texts(request: dict[str, Any]) -> list[str]:
    content = request["messages"][0]["content"]
    return [p["text"] for p in content if p.get("type") == "text"]


def test_answer_names_candidate_and_geometry(server: ScriptedServer, client: LLMClient) -> None:
    """'image 1, the left edge' selects the second candidate shown, with the left-edge hint."""
    obs = make_observation()
    cands = scene_candidates(obs)
    server.push("Image 0 is the red door.\nImage 1 is the handle.\nImage 2 is a blue box.\nimage 1, the left edge")
    sel = VLMSelector(client).select(DOOR, obs, cands)
    assert isinstance(sel, VLMSelection)
    assert sel.candidate.segment_id == cands[1].segment_id
    assert np.array_equal(sel.candidate.mask, cands[1].mask)
    assert sel.geometry == "left edge" and sel.geometry_hint == "left edge"
    assert sel.index == 1 and sel.shown == (1, 2, 3) and len(sel.attempts) == 1


def test_request_carries_one_image_pair_per_candidate(server: ScriptedServer, client: LLMClient) -> None:
    """The server gets N pairs: the scene tinted red on the candidate, then the mask in white."""
    obs = make_observation()
    cands = scene_candidates(obs)
    server.push("image 0, area")
    VLMSelector(client).select(DOOR, obs, cands)
    (request,) = server.requests
    images = _images(request)
    assert len(images) == 2 * len(cands)
    labels = [t for t in _texts(request) if t.startswith("image ")]
    assert labels == [f"image {i}:" for i in range(len(cands))]
    for i, c in enumerate(cands):
        tinted, mask = images[2 * i], images[2 * i + 1]
        assert np.array_equal(mask > 127, c.mask)
        red_gain = tinted[..., 0].astype(int) - tinted[..., 2].astype(int)
        original = obs.rgb[..., 0].astype(int) - obs.rgb[..., 2].astype(int)
        assert np.all(red_gain[c.mask] > original[c.mask])  # tinted towards red on the candidate
        assert np.array_equal(tinted[~c.mask], obs.rgb[~c.mask])  # untouched elsewhere


def test_invalid_index_is_repaired(server: ScriptedServer, client: LLMClient) -> None:
    """An index past the candidates goes back to the model with the valid range."""
    obs = make_observation()
    cands = scene_candidates(obs)
    server.push("image 7, area", "Sorry.\nimage 2, area")
    sel = VLMSelector(client, max_attempts=3).select(PartRef("body", "box"), obs, cands)
    assert sel.candidate.segment_id == 3 and sel.geometry_hint is None
    assert len(server.requests) == 2
    follow_up = server.requests[1]["messages"][-1]["content"]
    assert "image 7 does not exist" in follow_up and "image 2" in follow_up


def test_no_usable_answer_raises(server: ScriptedServer, client: LLMClient) -> None:
    """Answers that never name a pair exhaust the repair loop."""
    obs = make_observation()
    server.push("the door", "the door again")
    with pytest.raises(LLMError, match="after 2 attempt"):
        VLMSelector(client, max_attempts=2).select(DOOR, obs, scene_candidates(obs))


def test_upside_down_camera_is_shown_upright(server: ScriptedServer, client: LLMClient) -> None:
    """An upside-down camera's pictures are turned by π; the selected mask is not."""
    obs = make_observation(upside_down=True)
    cands = scene_candidates(obs)
    server.push("image 0, left edge")
    sel = VLMSelector(client).select(DOOR, obs, cands)
    images = _images(server.requests[0])
    assert np.array_equal(images[1] > 127, np.rot90(cands[0].mask, 2))
    assert np.array_equal(sel.candidate.mask, cands[0].mask)


def test_crop_view_and_candidate_cap(server: ScriptedServer, client: LLMClient) -> None:
    """crop_view cuts the pictures to the candidates' box; max_candidates keeps the largest."""
    obs = make_observation()
    cands = scene_candidates(obs)
    server.push("image 0, area")
    sel = VLMSelector(client, crop_view=True, crop_margin=0.0, max_candidates=2).select(DOOR, obs, cands)
    images = _images(server.requests[0])
    assert len(images) == 4  # the handle (smallest) is left out
    assert isinstance(sel, VLMSelection) and sel.shown == (1, 3)
    assert images[1].shape == (40, 80)  # rows 10..49, cols 10..89


def test_robot_part_and_no_candidates_are_refused(client: LLMClient) -> None:
    obs = make_observation()
    with pytest.raises(PerceptionError, match="robot part"):
        VLMSelector(client).select(PartRef("gripper", "robot"), obs, scene_candidates(obs))
    with pytest.raises(PerceptionError, match="no non-empty candidate"):
        VLMSelector(client).select(DOOR, obs, [])


@pytest.mark.parametrize(
    ("words", "hint"),
    [("left edge", "left edge"), ("the door's left edge", "left edge"), ("area", None),
     ("center", "center region"), ("something odd", None), ("", None)],
)
def test_geometry_hint(words: str, hint: str | None) -> None:
    """Geometry words map to mask operations; the whole mask gives no hint."""
    assert geometry_hint(words) == hint
