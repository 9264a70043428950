"""The web agent's responsiveness: page load, and an edit until its re-solve is on screen.

Measures, against a real server (:func:`geomanip.web.start_server`, offline) and Debian's
Chromium driven by Playwright:

* **page load**: a new browser context navigates to the page until the app is ready (the
  "Load scene" button and the program editor are drawn), ``repeats`` times;
* **edit → screen**: on MetaWorld ``button-press`` (seed 0, camera corner, the library
  program), the distance of stage 2's sub-goal is typed anew (4, 5, … cm: each a new solve)
  and the clock runs until the page shows stage 2's new solved pose (the pose readout, in
  the same server message as the stage table, the check and the diff) and the browser has
  painted it (two animation frames), ``repeats`` times;
* **edit → 3D view**: the same edits, until the plotly 3D view (the same server message;
  redrawn in place, :mod:`geomanip.web.trajectory_view`) holds the new solved pose and is
  painted — WebGL, in headless Chromium's software renderer here;
* **backend edit** (the baseline, same run): :meth:`AgentSession.edit` of the same texts
  without a browser.

Times are wall-clock seconds; each measure reports its median, 90th percentile and samples,
and the ratio of the edit's median on screen to the backend's.
"""

from __future__ import annotations

import logging
import os
import platform
import re
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from geomanip.errors import ConfigError

log = logging.getLogger(__name__)

CHROMIUM = "/usr/bin/chromium"
TASK = "button-press"
SEED = 0
CAMERA = "corner"
BASE_DISTANCE = "by 8 cm"
TARGETS_S = {"page_load": 2.0, "edit_to_screen": 1.0, "edit_to_3d_view": 1.0}
"""The issue's targets (median seconds): the page loads in under 2 s, and an edit's
re-solved trajectory is on screen — the poses and stage table, and the 3D view — in under 1 s."""
TIMEOUT_MS = 60_000


def stats(samples: Sequence[float]) -> dict[str, Any]:
    """Median, 90th percentile (linear), min, max, and the samples (seconds)."""
    a = np.asarray(samples, dtype=float)
    return {"n": int(a.size), "median_s": float(np.median(a)), "p90_s": float(np.percentile(a, 90)),
            "min_s": float(a.min()), "max_s": float(a.max()),
            "samples_s": [round(float(x), 4) for x in a]}


def edited_texts(text: str, repeats: int) -> list[str]:
    """``repeats`` programs with stage 2's distance set to 4, 5, … cm (each unlike the last)."""
    if BASE_DISTANCE not in text:
        raise ConfigError(f"the {TASK} library program has no {BASE_DISTANCE!r} to edit")
    return [text.replace(BASE_DISTANCE, f"by {4 + i % 12} cm") for i in range(repeats)]


def backend_edits(runs_root: Path, repeats: int) -> tuple[list[str], list[float], list[str]]:
    """The baseline: the edited texts through :meth:`AgentSession.edit` alone.

    Returns:
        the texts, each edit's seconds, and stage 2's solved y as the pose readout prints it
        (what the browser waits for).
    """
    from geomanip.agent.session import AgentSession, SessionConfig
    from geomanip.web.views import pose_readout

    s = AgentSession(SessionConfig(runs_root=runs_root))
    try:
        s.load_scene("metaworld", TASK, seed=SEED, camera=CAMERA)
        s.plan("")
        texts = edited_texts(s.program_text, repeats)
        times, ys = [], []
        for text in texts:
            t0 = time.perf_counter()
            res = s.edit(text)
            times.append(time.perf_counter() - t0)
            if not res.applied:
                raise ConfigError(f"the benchmark's edit was refused: {res.validation.issues}")
            y = _stage2_y(pose_readout(s.preview))
            if y is None:
                raise ConfigError("the pose readout has no stage 2")
            ys.append(y)
        return texts, times, ys
    finally:
        s.close()


_READY_JS = """() => !!document.querySelector('#load-scene') &&
                     !!document.querySelector('#program .cm-content')"""

_POSE_JS = """([expected]) => {
    const el = document.querySelector('#pose-readout textarea');
    if (!el) return false;
    const m = el.value.match(/^stage 2 .*?: x=\\S+ y=(\\S+) z=/m);
    return !!m && m[1] === expected;
}"""

_PLOT_JS = """([expected]) => {
    const gd = document.querySelector('#trajectory-plot .js-plotly-plot');
    if (!gd || !gd._fullData) return false;
    const y = parseFloat(expected);
    return gd._fullData.some(t => t.y && Array.from(t.y).some(v => Math.abs(v - y) < 6e-5));
}"""

_PAINT_JS = "() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))"


def _stage2_y(text: str) -> str | None:
    m = re.search(r"^stage 2 .*?: x=\S+ y=(\S+) z=", text, re.M)
    return m.group(1) if m else None


def browser_measures(url: str, texts: Sequence[str], repeats: int,
                     expected_y: Sequence[str]
                     ) -> tuple[list[float], list[float], list[float], str]:
    """Page loads, edits until the poses and stage table are on screen, and until the 3D
    view is redrawn with the new solve, in Chromium; and the browser's version."""
    from playwright.sync_api import sync_playwright

    if not Path(CHROMIUM).exists():
        raise ConfigError(f"{CHROMIUM} is missing; install Debian's chromium "
                          "(scripts/ensure-system-packages.sh)")
    loads: list[float] = []
    edits: list[float] = []
    plots: list[float] = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"],
                                     headless=True)
        version = str(browser.version)
        try:
            for _ in range(repeats):
                ctx = browser.new_context()
                page = ctx.new_page()
                t0 = time.perf_counter()
                page.goto(url, wait_until="commit")
                page.wait_for_function(_READY_JS, timeout=TIMEOUT_MS, polling="raf")
                page.evaluate(_PAINT_JS)
                loads.append(time.perf_counter() - t0)
                ctx.close()
            ctx = browser.new_context(viewport={"width": 1400, "height": 1000})
            page = ctx.new_page()
            page.goto(url)
            page.wait_for_function(_READY_JS, timeout=TIMEOUT_MS)
            page.locator("#task input").click()
            page.locator(f'#task li[role=option][aria-label^="{TASK}:"]').first.click()
            page.locator("#load-scene").click()
            page.wait_for_function("() => /^loaded/.test(document.querySelector('#status "
                                   "textarea').value)", timeout=TIMEOUT_MS)
            page.locator("#plan").click()
            page.wait_for_function("() => /^planned/.test(document.querySelector('#status "
                                   "textarea').value)", timeout=TIMEOUT_MS)
            editor = page.locator("#program .cm-content")
            for text, y in zip(texts, expected_y, strict=True):
                editor.click()
                page.keyboard.press("Control+A")
                t0 = time.perf_counter()
                page.keyboard.insert_text(text)
                page.wait_for_function(_POSE_JS, arg=[y], timeout=TIMEOUT_MS, polling="raf")
                page.evaluate(_PAINT_JS)
                edits.append(time.perf_counter() - t0)
                page.wait_for_function(_PLOT_JS, arg=[y], timeout=TIMEOUT_MS, polling="raf")
                page.evaluate(_PAINT_JS)
                plots.append(time.perf_counter() - t0)
            ctx.close()
        finally:
            browser.close()
    return loads, edits, plots, version


def run_benchmark(repeats: int = 10) -> dict[str, Any]:
    """Run the three measures (see the module docstring); the results document."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from geomanip.web import ServerConfig, start_server

    with tempfile.TemporaryDirectory(prefix="geomanip-web-bench-") as tmp:
        root = Path(tmp)
        texts, backend, expected = backend_edits(root / "backend", repeats)
        handle = start_server(ServerConfig(port=0, runs_root=root / "serve"))
        try:
            loads, edits, plots, version = browser_measures(handle.url, texts, repeats,
                                                            expected)
        finally:
            handle.close()
    page, screen, plot, base = stats(loads), stats(edits), stats(plots), stats(backend)
    return {
        "what": "web agent responsiveness (geomanip serve, offline, headless Chromium)",
        "task": f"metaworld:{TASK} seed {SEED} camera {CAMERA}; stage 2 sub-goal distance "
                "edited to 4, 5, ... cm",
        "repeats": repeats,
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                    "platform": platform.platform(), "browser": f"Chromium {version} "
                    "(headless, software WebGL)"},
        "page_load": page,
        "edit_to_screen": screen,
        "edit_to_3d_view": plot,
        "backend_edit": base,
        "ratio_edit_to_screen_over_backend": screen["median_s"] / max(base["median_s"], 1e-9),
        "ratio_edit_to_3d_view_over_backend": plot["median_s"] / max(base["median_s"], 1e-9),
        "targets_s": TARGETS_S,
        "meets_targets": {"page_load": page["median_s"] < TARGETS_S["page_load"],
                          "edit_to_screen": screen["median_s"] < TARGETS_S["edit_to_screen"],
                          "edit_to_3d_view": plot["median_s"] < TARGETS_S["edit_to_3d_view"]},
    }
