"""Uploaded RGB-D frames in a real browser: a good frame loads; bad uploads (a non-image, a
depth of the wrong shape, a file over the limit) get a clear message in the page."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from tests.web.conftest import UPLOAD_MB, AgentPage

H, W = 48, 64
INTRINSICS = "60 60 32 24"
EXTRINSICS = json.dumps([[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 1.0], [0, 0, 0, 1]])
LABELS = "1: red bowl"


@pytest.fixture(scope="module")
def frame(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("frame")
    rgb = np.full((H, W, 3), 200, np.uint8)
    rgb[16:32, 24:40] = (220, 30, 30)
    seg = np.zeros((H, W), np.uint8)
    seg[16:32, 24:40] = 1
    Image.fromarray(rgb).save(d / "rgb.png")
    Image.fromarray(seg).save(d / "seg.png")
    np.save(d / "depth.npy", np.full((H, W), 0.9, np.float32))
    np.save(d / "depth_small.npy", np.full((H // 2, W), 0.9, np.float32))
    (d / "notes.png").write_text("this is a text file, not a picture\n")
    rng = np.random.default_rng(0)
    (d / "huge.png").write_bytes(rng.bytes(int(UPLOAD_MB * 1.5e6)))
    return {p.stem: p for p in d.iterdir()}


def _load(ap: AgentPage, rgb: Path, depth: Path, seg: Path) -> str:
    ap.page.locator("#suite label", has_text="upload RGB-D").click()
    ap.page.locator("#upload-rgb").wait_for()
    ap.upload("upload-rgb", rgb)
    ap.upload("upload-depth", depth)
    ap.upload("upload-seg", seg)
    ap.fill("intrinsics", INTRINSICS)
    ap.fill("extrinsics", EXTRINSICS)
    ap.fill("labels", LABELS)
    return ap.click("load-scene")


def test_a_good_frame_loads_for_planning_only(offline_page: AgentPage, frame: dict[str, Path]) -> None:
    status = _load(offline_page, frame["rgb"], frame["depth"], frame["seg"])
    assert status.startswith("loaded uploaded RGB-D frame") and "no simulator" in status, status


def test_a_non_image_is_refused_with_a_message(offline_page: AgentPage, frame: dict[str, Path]) -> None:
    status = _load(offline_page, frame["notes"], frame["depth"], frame["seg"])
    assert status.startswith("error:") and "notes.png" in status and "not an image" in status, status


def test_a_depth_of_the_wrong_shape_is_refused(offline_page: AgentPage, frame: dict[str, Path]) -> None:
    status = _load(offline_page, frame["rgb"], frame["depth_small"], frame["seg"])
    assert status.startswith("error:") and f"{H // 2}×{W}" in status and f"{H}×{W}" in status, status


def test_a_file_over_the_limit_is_refused(offline_page: AgentPage, frame: dict[str, Path]) -> None:
    status = _load(offline_page, frame["huge"], frame["depth"], frame["seg"])
    assert status.startswith("error:") and "limit" in status and "huge.png" in status, status
