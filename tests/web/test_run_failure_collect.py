"""Block (v) and the offline features in a real browser: run, learn from a failure, collect."""

from __future__ import annotations

import re
import urllib.request

from tests.web.conftest import AgentPage


def _download(ap: AgentPage, elem_id: str) -> bytes:
    href = ap.page.locator(f"#{elem_id} a").first.get_attribute("href")
    assert href, f"#{elem_id} has no link"
    url = href if href.startswith("http") else ap.url.rstrip("/") + "/" + href.lstrip("/")
    with urllib.request.urlopen(url, timeout=30) as r:
        return bytes(r.read())


def test_run_succeeds_shows_the_video_and_the_archive_downloads(offline_page: AgentPage) -> None:
    """Run executes the planned program: SUCCESS, the video plays from our server, the run
    archive is a zip."""
    ap = offline_page
    ap.load_scene("button-press", seed=0)
    ap.plan()
    status = ap.click("run", timeout_ms=120_000)
    assert status.startswith("run finished: success"), status
    summary = ap.text("run-summary")
    assert re.match(r"SUCCESS: \d+ steps", summary), summary
    src = ap.page.locator("#run-video video").get_attribute("src")
    assert src and src.endswith(".mp4"), src
    assert _download(ap, "run-archive")[:2] == b"PK"


def test_failure_is_diagnosed_proposal_applied_only_on_accept_then_succeeds(
        offline_page: AgentPage) -> None:
    """A goal 60 cm behind the button is out of reach: the run fails, the offline analyser
    names it and proposes a shorter distance; the program is unchanged until Accept; after it
    the re-run succeeds."""
    ap = offline_page
    ap.load_scene("button-press", seed=0)
    ap.plan()
    ap.set_program(ap.program().replace("by 8 cm", "by 60 cm"))
    assert "by 60 cm" in ap.program()
    assert ap.click("run", timeout_ms=120_000).startswith("run finished: failed")
    status = ap.click("analyse")
    assert "unreachable" in status and "proposed" in status, status
    diagnosis = ap.text("diagnosis")
    assert "failure: unreachable in stage 2" in diagnosis and "Accept proposal" in diagnosis
    assert "by 60 cm" in ap.program(), "the proposal was applied before the click"
    ap.click("accept")
    program = ap.program()
    assert "by 60 cm" not in program and re.search(r"behind .* by \d+(\.\d+)? cm", program)
    assert "accepted proposal" in ap.text("diff")
    assert ap.click("run", timeout_ms=120_000).startswith("run finished: success")


def test_collect_data_over_seeds_gives_a_dataset(offline_page: AgentPage) -> None:
    """Collect data over seeds 0-1: a dataset archive to download."""
    ap = offline_page
    ap.load_scene("button-press", seed=0)
    ap.plan()
    ap.fill("collect-seeds", "0-1")
    status = ap.click("collect", timeout_ms=180_000)
    assert status.startswith("collected 2 episodes"), status
    assert _download(ap, "collect-file")[:2] == b"PK"
