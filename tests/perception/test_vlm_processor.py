"""The model-written mask processor: scripted ``segment_object`` answers run in the sandbox."""

from __future__ import annotations

import numpy as np
import pytest

from geomanip.errors import LLMError, PerceptionError
from geomanip.llm.client import LLMClient
from geomanip.perception.parser import GeometryParser
from geomanip.perception.selection import Selection
from geomanip.perception.vlm_processor import VLMProcessor, check_processed_mask
from geomanip.perception.vlm_selector import VLMSelection, VLMSelector
from geomanip.program.ir import PartRef
from tests.llm.server import ScriptedServer
from tests.perception.vlm_scene import DOOR, client, make_observation, scene_candidates, server

__all__ = ["client", "server"]  # fixtures

LEFT_HALF = '''Here is the function.
```python
def segment_object(mask):
    """Keep the left half of the region."""
    out = np.zeros_like(mask)
    cols = np.nonzero(mask.any(axis=0))[0]
    mid = (cols[0] + cols[-1]) // 2
    out[:, : mid + 1] = mask[:, : mid + 1]
    return out
```
'''

HOSTILE = '''```python
import os

def segment_object(mask):
    os.system("touch /tmp/pwned")
    return mask
```'''

RAISES = '''```python
def segment_object(mask):
    return mask[10000]
```'''

EVERYTHING = '''```python
def segment_object(mask):
    return np.ones_like(mask)
```'''


def _door_selection(geometry: str = "left half") -> VLMSelection:
    obs = make_observation()
    door = scene_candidates(obs)[0]
    return VLMSelection(candidate=door, part=PartRef("left half", "door"), geometry=geometry, index=0)


def _expected_left_half(mask: np.ndarray) -> np.ndarray:
    out = np.zeros_like(mask)
    cols = np.nonzero(mask.any(axis=0))[0]
    mid = (cols[0] + cols[-1]) // 2
    out[:, : mid + 1] = mask[:, : mid + 1]
    return out


def test_left_half_function_gives_left_half(server: ScriptedServer, client: LLMClient) -> None:
    """A scripted segment_object that keeps the left half yields exactly the left half."""
    obs = make_observation()
    sel = _door_selection()
    server.push(LEFT_HALF)
    out = VLMProcessor(client).process(sel.candidate.mask, sel, obs)
    expected = _expected_left_half(np.asarray(sel.candidate.mask))
    assert np.array_equal(out, expected)
    assert out[DOOR].any() and not out[:, 25:].any()
    # the question carried the mask as a picture and named the geometry
    content = server.requests[0]["messages"][-1]["content"]
    assert sum(p.get("type") == "image_url" for p in content) == 1
    assert "left half" in content[0]["text"]


def test_hostile_code_is_refused_then_repaired(server: ScriptedServer, client: LLMClient) -> None:
    """An import of os is refused by the sandbox; the refusal goes back; the second answer works."""
    obs = make_observation()
    sel = _door_selection()
    server.push(HOSTILE, LEFT_HALF)
    proc = VLMProcessor(client, max_attempts=3)
    out = proc.process(sel.candidate.mask, sel, obs)
    assert np.array_equal(out, _expected_left_half(np.asarray(sel.candidate.mask)))
    assert proc.last is not None and len(proc.last.attempts) == 2
    first_error = proc.last.attempts[0].error or ""
    assert "import" in first_error and "line" in first_error
    assert "could not be used" in server.requests[1]["messages"][-1]["content"]


def test_runtime_error_and_bad_mask_are_repaired(server: ScriptedServer, client: LLMClient) -> None:
    """An exception in the worker and a mask covering the whole image are both sent back."""
    obs = make_observation()
    sel = _door_selection()
    server.push(RAISES, EVERYTHING, LEFT_HALF)
    proc = VLMProcessor(client, max_attempts=3)
    proc.process(sel.candidate.mask, sel, obs)
    assert proc.last is not None
    errors = [a.error or "" for a in proc.last.attempts]
    assert "IndexError" in errors[0]
    assert "within 3 px of the input mask" in errors[1]
    assert errors[2] == ""


def test_repair_attempts_run_out(server: ScriptedServer, client: LLMClient) -> None:
    obs = make_observation()
    sel = _door_selection()
    server.push(HOSTILE, HOSTILE)
    with pytest.raises(LLMError, match="no usable mask_code after 2"):
        VLMProcessor(client, max_attempts=2).process(sel.candidate.mask, sel, obs)


def test_whole_mask_asks_nothing(server: ScriptedServer, client: LLMClient) -> None:
    """Geometry 'area' returns the mask unchanged without a request."""
    obs = make_observation()
    sel = _door_selection("area")
    out = VLMProcessor(client).process(sel.candidate.mask, sel, obs)
    assert np.array_equal(out, sel.candidate.mask) and server.requests == []


def test_check_processed_mask_rules() -> None:
    """Empty and far-away masks are refused; a piece of the mask shifted by 2 px is accepted."""
    m = np.zeros((20, 20), bool)
    m[5:15, 5:15] = True
    with pytest.raises(PerceptionError, match="at least 1 must lie on it"):
        check_processed_mask(np.zeros_like(m), m)
    far = np.zeros_like(m)
    far[0:3, 17:20] = True
    far[6, 6] = True
    with pytest.raises(PerceptionError, match="lie within"):
        check_processed_mask(far, m)
    edge = np.zeros_like(m)
    edge[5:15, 3] = True  # two columns left of the mask
    edge[5:15, 5] = True
    assert check_processed_mask(edge, m).sum() == 20
    with pytest.raises(PerceptionError, match="shape"):
        check_processed_mask(np.zeros((3, 3), bool), m)


def test_parser_with_vlm_selector_and_processor(server: ScriptedServer, client: LLMClient) -> None:
    """GeometryParser(VLMSelector, VLMProcessor): the cloud is the back-projected left half."""
    obs = make_observation()
    server.push("image 0, left half", LEFT_HALF)
    parser = GeometryParser(VLMSelector(client), VLMProcessor(client))
    part = PartRef("left half", "door")
    clouds, report = parser.parse([part], obs)
    expected = _expected_left_half(scene_candidates(obs)[0].mask)
    assert len(clouds.get(part)) == int(expected.sum())
    # depth 1 m, identity camera: x = (u - cx) / fx; every point lies left of the door's middle
    u_max = np.nonzero(expected.any(axis=0))[0].max()
    assert np.all(clouds.get(part)[:, 0] <= (u_max - obs.intrinsics.cx) / obs.intrinsics.fx + 1e-9)
    assert report.parts[0].processed_pixels == int(expected.sum())


def test_non_vlm_selection_uses_label_and_hint(server: ScriptedServer, client: LLMClient) -> None:
    """A selection from another selector is described by its label and hint."""
    obs = make_observation()
    door = scene_candidates(obs)[0]
    part, obj, index, geometry = VLMProcessor.describe(Selection(door, "left edge"))
    assert (part, obj, index, geometry) == ("door", "scene", 0, "left edge")


RUNAWAY = '''```python
def segment_object(mask):
    n = 0
    while True:
        n += 1
    return mask
```'''


def test_runaway_function_is_killed_and_repaired(server: ScriptedServer, client: LLMClient) -> None:
    """An endless loop hits the worker's CPU limit; the kill is reported back and repaired."""
    from geomanip.sandbox import Limits

    obs = make_observation()
    sel = _door_selection()
    server.push(RUNAWAY, LEFT_HALF)
    proc = VLMProcessor(client, max_attempts=2, limits=Limits(cpu_s=0.5, wall_s=3.0))
    out = proc.process(sel.candidate.mask, sel, obs)
    assert np.array_equal(out, _expected_left_half(np.asarray(sel.candidate.mask)))
    assert proc.last is not None
    assert "CPU-time limit" in (proc.last.attempts[0].error or "")


def test_upside_down_camera_is_processed_as_displayed(server: ScriptedServer, client: LLMClient) -> None:
    """On an upside-down camera 'left' is left on the displayed picture: the function sees the
    mask turned by π, and its result is turned back (the camera image's right half)."""
    obs = make_observation(upside_down=True)
    sel = _door_selection()
    server.push(LEFT_HALF)
    out = VLMProcessor(client).process(sel.candidate.mask, sel, obs)
    m = np.asarray(sel.candidate.mask)
    assert np.array_equal(out, np.rot90(_expected_left_half(np.rot90(m, 2)), 2))
    cols = np.nonzero(out.any(axis=0))[0]
    assert cols.min() > np.nonzero(m.any(axis=0))[0].min()  # the camera-left columns are gone
