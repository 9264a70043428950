"""Consumers of the colour image refuse an observation rendered without one.

``Observation.rgb`` is ``None`` when an adapter rendered geometry only (``observe(camera,
rgb=False)``); the planner's display image, the vision-language selector and the detector crop
step need colour and must say so, never work on a made-up image.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from geomanip.errors import PerceptionError
from geomanip.llm.client import LLMClient
from geomanip.perception.detector import ColorDetector, CroppedSelector
from geomanip.perception.vlm_selector import VLMSelector
from geomanip.planning.planner import display_image
from geomanip.program.ir import PartRef
from tests.llm.server import ScriptedServer, config_for
from tests.perception.vlm_scene import make_observation, scene_candidates


def test_geometry_only_observation_is_still_usable_for_geometry() -> None:
    """Dropping the colour image keeps depth and segmentation: it is a valid observation."""
    obs = dataclasses.replace(make_observation(), rgb=None)
    assert obs.rgb is None and obs.depth_m.shape == obs.segmentation.shape


def test_display_image_needs_colour() -> None:
    obs = make_observation()
    assert display_image(obs).shape == obs.rgb.shape  # type: ignore[union-attr]
    with pytest.raises(PerceptionError, match="colour image.*'test'"):
        display_image(dataclasses.replace(obs, rgb=None))


def test_vlm_selector_needs_colour(tmp_path: Path) -> None:
    """The selector refuses before asking the model anything (the server sees no request)."""
    obs = dataclasses.replace(make_observation(), rgb=None)
    with ScriptedServer() as server:
        selector = VLMSelector(LLMClient(config_for(server, tmp_path / "cache")))
        with pytest.raises(PerceptionError, match="rgb=True"):
            selector.select(PartRef("door", "door"), obs, scene_candidates(obs))
        assert not server.requests


def test_detector_crop_step_needs_colour() -> None:
    obs = make_observation()

    class First:
        def select(self, part, o, candidates):  # noqa: ANN001, ANN202
            from geomanip.perception.selection import Selection

            return Selection(candidates[0], None, (candidates[0].segment_id,), "first")

    crop = CroppedSelector(First(), ColorDetector())
    kept = crop.crop(PartRef("door", "red door"), obs, scene_candidates(obs))
    assert kept and all(np.any(c.mask) for c in kept)
    with pytest.raises(PerceptionError, match="detector crop step needs the colour image"):
        crop.crop(PartRef("door", "red door"), dataclasses.replace(obs, rgb=None), scene_candidates(obs))
