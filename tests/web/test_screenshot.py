"""The README's screenshot, taken by a real browser on the paper's basketball task.

Written to docs/web-agent.png only with GEOMANIP_WRITE_SCREENSHOT=1 (``make test`` leaves the
tree clean); otherwise to a temporary file.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from PIL import Image

from tests.web.conftest import AgentPage

REPO = Path(__file__).resolve().parents[2]


def test_screenshot_of_the_planned_basketball_task(offline_page: AgentPage, tmp_path: Path) -> None:
    ap = offline_page
    ap.load_scene("basketball", seed=0)
    assert ap.plan().startswith("planned 4 stages")
    ap.page.locator("#trajectory-plot .js-plotly-plot").wait_for(timeout=20_000)
    ap.page.wait_for_timeout(800)  # the 3D view's first draw
    write = os.environ.get("GEOMANIP_WRITE_SCREENSHOT") == "1"
    out = REPO / "docs" / "web-agent.png" if write else tmp_path / "web-agent.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    raw = tmp_path / "raw.png"
    ap.page.screenshot(path=str(raw), full_page=True)
    with Image.open(raw) as im:
        rgb = im.convert("RGB")
    # a 256-colour palette keeps the committed file small
    rgb.quantize(256, dither=Image.Dither.NONE).save(out, optimize=True)
    w, h = rgb.size
    colours = len(np.unique(np.asarray(rgb.resize((64, 64))).reshape(-1, 3), axis=0))
    assert w >= 1200 and h >= 1500, (w, h)
    assert colours > 50, "the screenshot is nearly blank"
