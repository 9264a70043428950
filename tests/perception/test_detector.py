"""The detector interface and the crop step before selection."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from geomanip.envs.base import Observation
from geomanip.errors import ConfigError, PerceptionError
from geomanip.llm.client import LLMClient
from geomanip.perception.candidates import CandidateMask
from geomanip.perception.detector import (
    Box,
    ColorDetector,
    CroppedSelector,
    box_of_mask,
    crop_candidates,
    load_detector,
)
from geomanip.perception.selection import Selection
from geomanip.perception.vlm_selector import VLMSelector
from geomanip.program.ir import PartRef
from tests.llm.server import ScriptedServer
from tests.perception.vlm_scene import BOX, DOOR, client, make_observation, scene_candidates, server

__all__ = ["client", "server"]  # fixtures


class Recorder:
    """A selector that records the candidates it was offered and picks the first."""

    def __init__(self) -> None:
        self.offered: list[int] = []

    def select(self, part: PartRef, obs: Observation, candidates: Sequence[CandidateMask]) -> Selection:
        self.offered = [c.segment_id for c in candidates]
        return Selection(candidates[0], None, (candidates[0].segment_id,), "first")


def test_color_detector_boxes_the_named_colour() -> None:
    """'the red door' → one box exactly around the red pixels; 'blue box' → around the box."""
    obs = make_observation()
    det = ColorDetector()
    (red,) = det.detect(obs.rgb, "the red door")
    red_px = np.all(obs.rgb == (200, 30, 30), axis=-1)
    assert red == box_of_mask(red_px)
    assert (red.x0, red.y0, red.x1, red.y1) == (DOOR[1].start, DOOR[0].start, DOOR[1].stop, DOOR[0].stop)
    (blue,) = det.detect(obs.rgb, "Blue box")
    assert (blue.x0, blue.y0, blue.x1, blue.y1) == (BOX[1].start, BOX[0].start, BOX[1].stop, BOX[0].stop)
    assert red.iou(blue) == 0.0 and red.iou(red) == 1.0
    assert det.detect(obs.rgb, "the door") == []  # no colour word, no boxes
    assert det.detect(obs.rgb, "the green door") == []  # nothing green


def test_crop_keeps_candidates_inside_the_box() -> None:
    """A candidate is kept when at least min_inside of its pixels are in the box."""
    obs = make_observation()
    cands = scene_candidates(obs)
    door_box = Box(10, 10, 40, 50)
    assert [c.segment_id for c in crop_candidates(cands, door_box)] == [1, 2]
    half = Box(10, 10, 25, 50)  # half of the door, none of the handle
    assert [c.segment_id for c in crop_candidates(cands, half, min_inside=0.4)] == [1]
    assert [c.segment_id for c in crop_candidates(cands, half, min_inside=0.6)] == []


def test_cropped_selector_restricts_candidates() -> None:
    """The crop step offers the inner selector only the candidates in the detected box."""
    obs = make_observation()
    inner = Recorder()
    sel = CroppedSelector(inner, ColorDetector(), margin_px=2)
    sel.select(PartRef("body", "blue box"), obs, scene_candidates(obs))
    assert inner.offered == [3]
    sel.select(PartRef("handle", "red door"), obs, scene_candidates(obs))
    assert inner.offered == [1, 2]
    sel.select(PartRef("handle", "door"), obs, scene_candidates(obs))  # nothing detected
    assert inner.offered == [1, 2, 3] and sel.last_box is None


def test_crop_then_vlm_shows_fewer_pairs(server: ScriptedServer, client: LLMClient) -> None:
    """With the crop step the model sees only the pairs inside the object's box."""
    obs = make_observation()
    server.push("image 1, area")
    sel = CroppedSelector(VLMSelector(client), ColorDetector()).select(
        PartRef("handle", "red door"), obs, scene_candidates(obs)
    )
    images = [p for p in server.requests[0]["messages"][-1]["content"] if p.get("type") == "image_url"]
    assert len(images) == 4
    assert sel.candidate.segment_id == 2


def test_box_validation() -> None:
    with pytest.raises(PerceptionError, match="x1 > x0"):
        Box(5, 0, 5, 3)
    with pytest.raises(PerceptionError, match="score"):
        Box(0, 0, 1, 1, score=1.5)
    b = Box(2, 3, 6, 8).padded(5, width=10, height=9)
    assert (b.x0, b.y0, b.x1, b.y1) == (0, 0, 10, 9)
    assert Box(1, 1, 3, 4).mask((5, 5)).sum() == 6


def test_load_detector_needs_existing_paths(tmp_path: Path) -> None:
    """A missing checkpoint is a clear error that says nothing is downloaded."""
    with pytest.raises(ConfigError, match="never downloads"):
        load_detector(tmp_path / "missing.pth", tmp_path / "missing.py")
    ckpt = tmp_path / "weights.pth"
    ckpt.write_bytes(b"not really weights")
    with pytest.raises(ConfigError, match="config"):
        load_detector(ckpt, tmp_path / "missing.py")
    cfg = tmp_path / "model.py"
    cfg.write_text("# config\n")
    with pytest.raises(ConfigError, match="box_threshold"):
        load_detector(ckpt, cfg, box_threshold=2.0)
    import importlib.util

    if importlib.util.find_spec("groundingdino") is None:
        with pytest.raises(ConfigError, match="groundingdino"):
            load_detector(ckpt, cfg)
