"""Code mode in a real browser: ``geomanip serve --cost-mode auto`` against the scripted local
OpenAI-compatible endpoint. The model's program has one constraint the typed compiler cannot
read; the same endpoint then writes its cost function, which block (iii) shows and the solver
meets. A code mode without an endpoint is refused when the server starts, not at a click."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from geomanip.cli import main
from geomanip.errors import ConfigError
from tests.agent.programs import CODE_PROGRAM, COST_CODE, UNREAD
from tests.web.conftest import AgentPage, open_page

pytestmark = pytest.mark.timeout(300)

CODE_MODEL = "web-code-test"
TERM_COLUMNS = ("stage", "kind", "constraint", "reading", "cost", "tolerance", "met", "code")
"""The term table's columns (:data:`geomanip.agent.tables.TERM_HEADERS`)."""


@pytest.fixture(scope="module")
def code_answers() -> Iterator[Any]:
    """The plan's answer first, then the cost code (the last answer repeats)."""
    from geomanip.bench.answer_server import AnswerServer

    with AnswerServer({CODE_MODEL: ["```\n" + CODE_PROGRAM + "```", COST_CODE]}) as server:
        yield server


@pytest.fixture(scope="module")
def auto_server(tmp_path_factory: pytest.TempPathFactory, code_answers: Any) -> Iterator[Any]:
    from geomanip.llm.config import LLMConfig
    from geomanip.web import ServerConfig, start_server

    runs = tmp_path_factory.mktemp("web-auto")
    llm = LLMConfig(base_url=code_answers.base_url, model=CODE_MODEL, api_key_env="",
                    max_retries=0, repair_attempts=1, timeout_s=20.0, cache_dir=runs / "llm")
    handle = start_server(ServerConfig(port=0, runs_root=runs, llm=llm, cost_mode="auto"))
    yield handle
    handle.close()


@pytest.fixture
def auto_page(browser: Any, auto_server: Any) -> Iterator[AgentPage]:
    ap = open_page(browser, auto_server.url)
    yield ap
    ap.context.close()


def _unread_line(text: str) -> int:
    """The 1-based line of ``text`` that holds the unread constraint."""
    return next(i for i, line in enumerate(text.splitlines(), start=1) if UNREAD in line)


def test_auto_mode_shows_the_model_written_cost_and_meets_it(auto_page: AgentPage,
                                                             code_answers: Any) -> None:
    """Plan: the program's unread constraint is a warning at its line; block (iii) shows the
    model's function; its term row reads "model-written code", is code and is met."""
    ap = auto_page
    assert ap.page.locator("#cost-code").count() == 1
    ap.load_scene("basketball", seed=0)
    status = ap.plan("put the basketball into the hoop")
    assert status.startswith("planned 4 stages by the model"), status
    program = ap.program()
    assert UNREAD in program
    assert code_answers.requests.get(CODE_MODEL, 0) >= 2, "no cost code was asked for"
    code = ap.page.locator("#cost-code .cm-content").inner_text()
    assert "def stage_3_subgoal_constraint1" in code and "get_point_cloud" in code, code
    assert "# stage 3:" in code
    col = {h: i for i, h in enumerate(TERM_COLUMNS)}
    rows = ap.table("term-table")
    coded = [r for r in rows if r[col["code"]] == "yes"]
    assert len(coded) == 1, rows
    (row,) = coded
    assert row[col["stage"]] == "3" and UNREAD in row[col["constraint"]], row
    assert row[col["reading"]] == "model-written code" and row[col["met"]] == "✓", row
    typed = [r for r in rows if r is not row]
    assert typed and all(r[col["reading"]] != "model-written code" for r in typed), rows
    issues = ap.text("issues")
    assert issues.startswith("valid: 4 stages"), issues
    assert f"line {_unread_line(program)}," in issues and "warning" in issues, issues
    assert "model-written cost code" in issues and ": error:" not in issues, issues
    stages = {r[0]: r for r in ap.table("stage-table")}
    assert stages["3"][4] == "✓", stages


def test_the_same_constraint_is_an_error_in_typed_mode(offline_page: AgentPage) -> None:
    """Without code mode the typed compiler's refusal is an error at that line, and the
    program is not applied (so the warning above comes from the mode, not the text)."""
    ap = offline_page
    ap.load_scene("basketball", seed=0)
    ap.plan()
    ap.set_program(CODE_PROGRAM)
    issues = ap.text("issues")
    assert "problem" in issues and f"line {_unread_line(CODE_PROGRAM)}," in issues, issues
    assert ": error:" in issues and "model-written" not in issues, issues
    assert UNREAD not in " ".join(" ".join(r) for r in ap.table("term-table"))


@pytest.mark.parametrize("mode", ["auto", "code"])
def test_a_code_mode_without_an_endpoint_is_refused_at_startup(
        mode: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["serve", "--cost-mode", mode, "--port", "0", "--runs", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"--cost-mode {mode}" in err and "--endpoint" in err, err
    from geomanip.web import ServerConfig

    with pytest.raises(ConfigError, match="endpoint"):
        ServerConfig(port=0, runs_root=tmp_path, cost_mode=mode)
    with pytest.raises(ConfigError, match="typed, auto, code"):
        ServerConfig(port=0, runs_root=tmp_path, cost_mode="magic")
    assert not any(tmp_path.iterdir())  # nothing was started, nothing written


def test_the_server_gives_its_sessions_its_cost_mode(auto_server: Any) -> None:
    assert auto_server.pool.cost_mode == "auto"
