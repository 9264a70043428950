"""Two browser sessions at once never see each other's state; a closed tab frees its agent."""

from __future__ import annotations

import time
from typing import Any

from tests.web.conftest import open_page


def test_two_concurrent_sessions_are_isolated(browser: Any, offline_server: Any) -> None:
    """A and B load different seeds; A's plan and edit leave B's page and poses unchanged;
    each has its own agent in the pool; closing A's tab closes A's agent."""
    pool = offline_server.pool
    a = open_page(browser, offline_server.url)
    b = open_page(browser, offline_server.url)
    try:
        a.load_scene("button-press", seed=0)
        b.load_scene("button-press", seed=1)
        a.plan()
        assert "by 8 cm" in a.program()
        assert b.program().strip() == "", "B sees A's program"
        b.plan()
        b_poses = b.poses()
        assert b_poses[2] != a.poses()[2], "two seeds, one solve: the sessions share a scene"
        a.set_program(a.program().replace("by 8 cm", "by 4 cm"))
        assert "by 4 cm" in a.program()
        b.page.wait_for_timeout(300)
        assert "by 8 cm" in b.program() and "by 4 cm" not in b.program()
        assert b.poses() == b_poses
        keys = {s.key for s in pool._sessions.values()}
        assert len(keys) >= 2
        n_open = len(pool)
        a.context.close()
        deadline = time.monotonic() + 20
        while len(pool) >= n_open and time.monotonic() < deadline:
            time.sleep(0.2)
        assert len(pool) == n_open - 1, "closing the tab did not close its session"
        assert b.click("plan").startswith("planned"), "B was closed with A"
    finally:
        for p in (a, b):
            p.context.close()  # a second close is a no-op
