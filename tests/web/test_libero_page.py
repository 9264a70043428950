"""A LIBERO scene in a real browser (real LIBERO/robosuite MuJoCo): pick LIBERO, a task, an
init state and a camera; load it; plan the library program; every block shows it — the
program, the stage table with every stage solved, the parts' masks and the 3D view. The
session is closed at the end (a LIBERO environment holds about 2 GB)."""

from __future__ import annotations

import time
from typing import Any

import pytest

from tests.web.conftest import open_page

pytestmark = [pytest.mark.slow, pytest.mark.timeout(180)]

TASK = "libero_goal/1"
COMMAND = "put the bowl on the stove"
CAMERA = "agentview"
BUDGET_S = 90.0
"""The whole test's wall time (about 30 s on 2 cores; the brief allows ~60 s)."""


def test_libero_scene_loads_plans_and_shows_every_block(browser: Any,
                                                        offline_server: Any) -> None:
    from geomanip.envs.libero_tasks import resolve_task
    from geomanip.execution.libero_episode import libero_library_program

    t0 = time.monotonic()
    library = libero_library_program(resolve_task(TASK))
    n = len(library.program.stages)
    before = set(offline_server.pool.keys())
    ap = open_page(browser, offline_server.url)
    try:
        ap.page.get_by_label("LIBERO").check()
        # the task list is LIBERO's now (the suite's change event), the seed an init state
        ap.pick("task", f"{TASK}:")
        ap.pick("camera", CAMERA)
        ap.fill("seed", "0")
        assert "init state" in ap.page.locator("#seed").inner_text()
        status = ap.click("load-scene", timeout_ms=120_000)
        assert status == f"loaded LIBERO {TASK}, init 0, camera {CAMERA}", status
        assert ap.text("command") == COMMAND
        assert ap.page.locator("#scene-image img").count() == 1
        ours = set(offline_server.pool.keys()) - before
        assert len(ours) == 1, (before, ours)

        status = ap.plan()
        assert status == f"planned {n} stages by the program library (no model configured)", \
            status
        assert ap.program().strip() == library.text.strip()
        assert ap.text("issues").startswith(f"valid: {n} stages")
        rows = ap.table("stage-table")
        assert [r[0] for r in rows] == [str(k) for k in range(1, n + 1)], rows
        assert all(r[4] == "✓" and not r[7].startswith("error") for r in rows), rows
        kinds = [r[2] for r in rows]
        assert "grasp" in kinds and "move" in kinds and "release" in kinds, kinds
        assert sorted(ap.poses()) == list(range(1, n + 1))
        assert ap.page.locator("#mask-image img").count() == 1
        ap.page.locator("#trajectory-plot .js-plotly-plot").wait_for(timeout=30_000)
        legend = ap.page.locator("#trajectory-plot .legend").text_content() or ""
        assert f"stage {n}:" in legend, legend
    finally:
        ap.context.close()
        # close this browser session's agent now (its LIBERO environment, ~2 GB), whether or
        # not the page's unload event already did
        for key in set(offline_server.pool.keys()) - before:
            offline_server.pool.close(key)
    assert set(offline_server.pool.keys()) <= before
    assert time.monotonic() - t0 < BUDGET_S
