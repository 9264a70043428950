"""The page and blocks (i)-(v) in a real browser: load, pick a scene, plan, edit, check."""

from __future__ import annotations

import re
from urllib.parse import urlparse

from tests.web.conftest import AgentPage

BLOCK_IDS = ("suite", "task", "seed", "camera", "load-scene", "command", "video-upload", "plan",
             "program", "issues", "diff", "stage-table", "pose-readout", "stage-pick",
             "term-table", "cost-code", "mask-image", "trajectory-plot", "run", "run-summary",
             "chatbot", "chat-input", "analyse", "ask", "demo", "collect", "status")


def test_page_loads_every_block_and_fetches_nothing_from_elsewhere(offline_page: AgentPage) -> None:
    """Every element the features need is on the page; every request went to our server."""
    page = offline_page.page
    for elem_id in BLOCK_IDS:
        assert page.locator(f"#{elem_id}").count() == 1, elem_id
    assert "offline" in offline_page.status()
    ours = urlparse(offline_page.url).netloc
    foreign = [u for u in offline_page.requests
               if urlparse(u).scheme in ("http", "https", "ws", "wss")
               and urlparse(u).netloc != ours]
    assert offline_page.requests, "no request was recorded"
    assert not foreign, foreign


def test_pick_scene_plan_shows_program_stages_and_masks(offline_page: AgentPage) -> None:
    """Loading a MetaWorld scene shows its image and command; Plan shows the library program,
    one stage row and one pose per stage, the terms with costs, and the 3D plot."""
    ap = offline_page
    ap.load_scene("button-press", seed=0)
    assert "button" in ap.text("command").lower()
    assert ap.page.locator("#scene-image img").count() == 1
    status = ap.plan()
    assert re.search(r"planned 3 stages", status), status
    program = ap.program()
    assert "ready-to-press" in program and "by 8 cm" in program
    rows = ap.table("stage-table")
    assert [r[0] for r in rows] == ["1", "2", "3"], rows
    assert sorted(ap.poses()) == [1, 2, 3]
    terms = ap.table("term-table")
    assert len(terms) >= 2 and all(re.match(r"^[0-9.e+-]+$|^0$", r[4]) for r in terms), terms
    assert ap.text("issues").startswith("valid: 3 stages")
    assert ap.page.locator("#mask-image img").count() == 1
    ap.page.locator("#trajectory-plot .js-plotly-plot").wait_for(timeout=20_000)


def test_edit_a_constraint_moves_the_solved_pose(offline_page: AgentPage) -> None:
    """8 cm → 5 cm behind the button: stage 2's solved pose moves 3 cm towards it, only the
    stages after the change are re-solved, the diff names the change."""
    ap = offline_page
    ap.load_scene("button-press", seed=0)
    ap.plan()
    before = ap.poses()
    ap.set_program(ap.program().replace("by 8 cm", "by 5 cm"))
    after = ap.poses()
    moved = [abs(a - b) for a, b in zip(after[2], before[2], strict=True)]
    assert abs(max(moved) - 0.03) < 0.005, (before[2], after[2])
    assert after[1] == before[1]
    diff = ap.text("diff")
    assert "by 8 cm" in diff and "by 5 cm" in diff and "stages 2" in diff, diff
    assert "re-solved stage" in ap.status() and "1" not in ap.status().split("stage")[-1]


def test_a_bad_edit_is_shown_at_its_line_and_keeps_the_last_program(offline_page: AgentPage) -> None:
    """A constraint the compiler cannot read is listed with its line; the poses stay."""
    ap = offline_page
    ap.load_scene("button-press", seed=0)
    ap.plan()
    before = ap.poses()
    text = ap.program()
    lines = text.split("\n")
    bad = next(i for i, line in enumerate(lines) if "by 10 cm" in line)
    lines[bad] = lines[bad].replace("directly in front of", "wobbles around")
    ap.set_program("\n".join(lines))
    issues = ap.text("issues")
    assert re.search(rf"line {bad + 1}\b", issues), issues
    assert ap.poses() == before
    assert "last valid program" in ap.status()


def test_stage_selector_shows_that_stage_only(offline_page: AgentPage) -> None:
    """Picking stage 2 leaves only stage 2's terms in the cost table; picking stage 1 (a
    grasp of nothing: no part) redraws the mask image without the button's mask."""
    ap = offline_page
    ap.load_scene("button-press", seed=0)
    ap.plan()
    assert {r[0] for r in ap.table("term-table")} == {"2", "3"}
    ap.pick("stage-pick", "2:")
    ap.wait_until(lambda: {r[0] for r in ap.table("term-table")} == {"2"}, "stage 2's terms")
    with_button = ap.page.locator("#mask-image img").get_attribute("src")
    ap.pick("stage-pick", "1:")
    ap.wait_until(lambda: ap.page.locator("#mask-image img").get_attribute("src") != with_button,
                  "stage 1's image (no part masks)")


def test_an_action_before_a_scene_says_what_to_do(offline_page: AgentPage) -> None:
    """Run without a scene: a clear message in the status box, no traceback."""
    status = offline_page.click("run")
    assert status.startswith("error:") and "Load scene" in status, status
    assert "Traceback" not in status

