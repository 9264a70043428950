"""Fixtures of the browser tests: real servers on ephemeral ports, real headless Chromium.

* ``offline_server``: ``geomanip serve`` without a model (library programs, the offline
  failure analyser); small upload limit (:data:`UPLOAD_MB`) for the huge-file test.
* ``model_server``: with a model endpoint — the scripted local OpenAI-compatible
  :class:`~geomanip.bench.answer_server.AnswerServer`; a test sets the next answer with
  ``answers.answers[MODEL] = text`` before it clicks.
* ``browser``: Debian's Chromium (``/usr/bin/chromium``) through Playwright's sync API.
* :class:`AgentPage`: one browser context and page on a server, with the page's actions
  (each waits until its event was handled: the hidden ``#event-seq`` counts them).
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
playwright_sync = pytest.importorskip("playwright.sync_api")

CHROMIUM = "/usr/bin/chromium"
MODEL = "web-agent-test"
UPLOAD_MB = 1.0
EVENT_TIMEOUT_MS = 60_000


def pytest_configure(config: pytest.Config) -> None:
    # Gradio's queue sets pandas options that pandas 3 deprecates (not ours to fix)
    config.addinivalue_line("filterwarnings", "ignore:.*no_silent_downcasting:Warning")
    config.addinivalue_line("filterwarnings", "ignore:The copy keyword is deprecated:Warning")


@pytest.fixture(scope="session")
def browser() -> Iterator[Any]:
    if not Path(CHROMIUM).exists():
        pytest.skip(f"{CHROMIUM} is missing (scripts/ensure-system-packages.sh installs it)")
    with playwright_sync.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"], headless=True)
        yield b
        b.close()


@pytest.fixture(scope="session")
def offline_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    from geomanip.web import ServerConfig, start_server

    runs = tmp_path_factory.mktemp("web-offline")
    handle = start_server(ServerConfig(port=0, runs_root=runs, max_upload_mb=UPLOAD_MB))
    handle.runs_root = runs  # type: ignore[attr-defined]
    yield handle
    handle.close()


@pytest.fixture(scope="session")
def answers() -> Iterator[Any]:
    from geomanip.bench.answer_server import AnswerServer

    with AnswerServer({MODEL: ""}) as server:
        yield server


@pytest.fixture(scope="session")
def model_server(tmp_path_factory: pytest.TempPathFactory, answers: Any) -> Iterator[Any]:
    from geomanip.llm.config import LLMConfig
    from geomanip.web import ServerConfig, start_server

    runs = tmp_path_factory.mktemp("web-model")
    llm = LLMConfig(base_url=answers.base_url, model=MODEL, api_key_env="", max_retries=0,
                    repair_attempts=1, timeout_s=20.0, cache_dir=runs / "llm-cache")
    handle = start_server(ServerConfig(port=0, runs_root=runs, llm=llm))
    handle.runs_root = runs  # type: ignore[attr-defined]
    yield handle
    handle.close()


@dataclass
class AgentPage:
    """One browser session on the page, with its actions."""

    page: Any
    context: Any
    url: str
    requests: list[str] = field(default_factory=list)
    seq: int = 0

    # ------------------------------------------------------------------ reading

    def text(self, elem_id: str) -> str:
        """A textbox's value (input or textarea)."""
        return str(self.page.locator(f"#{elem_id} textarea, #{elem_id} input").first.input_value())

    def status(self) -> str:
        return self.text("status")

    def program(self) -> str:
        return str(self.page.locator("#program .cm-content").inner_text())

    def poses(self) -> dict[int, tuple[float, float, float]]:
        from geomanip.web.views import parse_pose_readout

        return parse_pose_readout(self.text("pose-readout"))

    def table(self, elem_id: str) -> list[list[str]]:
        """A Dataframe's data rows as cell texts (Gradio draws them as ARIA grid rows)."""
        rows: list[list[str]] = self.page.evaluate(
            """(id) => Array.from(document.querySelectorAll(`#${id} [role=row]`))
                 .map(r => Array.from(r.querySelectorAll('[role=gridcell]'))
                              .map(c => c.innerText.trim()))
                 .filter(cells => cells.length > 0)""", elem_id)
        return rows

    # ------------------------------------------------------------------ waiting

    def event_count(self) -> int:
        try:
            return int(self.text("event-seq") or 0)
        except ValueError:
            return 0

    def wait_event(self, timeout_ms: int = EVENT_TIMEOUT_MS) -> None:
        """Wait until the session handled one more event than before."""
        target = self.seq + 1
        self.page.wait_for_function(
            """([target]) => { const el = document.querySelector('#event-seq textarea, #event-seq input');
                               return el && parseInt(el.value || '0') >= target; }""",
            arg=[target], timeout=timeout_ms)
        self.seq = self.event_count()

    def wait_until(self, check: Any, what: str, timeout_s: float = EVENT_TIMEOUT_MS / 1000) -> None:
        """Poll ``check()`` until it is true (for updates that are not counted events)."""
        import time

        deadline = time.monotonic() + timeout_s
        while not check():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out waiting for {what}")
            self.page.wait_for_timeout(100)

    def wait_status(self, pattern: str, timeout_ms: int = EVENT_TIMEOUT_MS) -> str:
        from playwright.sync_api import expect

        expect(self.page.locator("#status textarea")).to_have_value(
            re.compile(pattern, re.S), timeout=timeout_ms)
        return self.status()

    # ------------------------------------------------------------------ acting

    def click(self, elem_id: str, timeout_ms: int = EVENT_TIMEOUT_MS) -> str:
        """Click a button and wait for its event; returns the status."""
        self.page.locator(f"#{elem_id}").click()
        self.wait_event(timeout_ms)
        return self.status()

    def pick(self, elem_id: str, label_prefix: str) -> None:
        """Choose the dropdown option whose label starts with ``label_prefix``."""
        self.page.locator(f"#{elem_id} input").click()
        self.page.locator(f'#{elem_id} li[role=option][aria-label^="{label_prefix}"]').first.click()

    def fill(self, elem_id: str, value: str) -> None:
        self.page.locator(f"#{elem_id} textarea, #{elem_id} input").first.fill(value)

    def load_scene(self, task: str = "button-press", seed: int = 0, suite: str = "MetaWorld") -> str:
        if suite != "MetaWorld":
            self.page.get_by_label(suite).check()
        self.pick("task", f"{task}:")
        self.fill("seed", str(seed))
        status = self.click("load-scene")
        assert status.startswith("loaded"), status
        return status

    def plan(self, command: str | None = None) -> str:
        if command is not None:
            self.fill("command", command)
        return self.click("plan")

    def set_program(self, text: str, timeout_ms: int = EVENT_TIMEOUT_MS) -> None:
        """Replace the editor's text as typed input; wait for the live check of it."""
        editor = self.page.locator("#program .cm-content")
        editor.click()
        self.page.keyboard.press("Control+A")
        self.page.keyboard.insert_text(text)
        self.wait_event(timeout_ms)

    def upload(self, elem_id: str, path: Path, tries: int = 3) -> None:
        """Give ``path`` to a file component; wait until the component lists it (Gradio has
        stored it). A component re-drawn while the file was set drops it: set it again."""
        shown = self.page.locator(f"#{elem_id}", has_text=path.name)
        for attempt in range(tries):
            self.page.locator(f"#{elem_id} input[type=file]").set_input_files(str(path))
            try:
                shown.wait_for(timeout=EVENT_TIMEOUT_MS // tries)
                return
            except playwright_sync.TimeoutError:
                if attempt == tries - 1:
                    raise


def open_page(browser: Any, url: str, **context_args: Any) -> AgentPage:
    """A new browser context (its own Gradio session) on ``url``, ready for input."""
    context = browser.new_context(viewport={"width": 1400, "height": 1000}, **context_args)
    page = context.new_page()
    ap = AgentPage(page=page, context=context, url=url)
    page.on("request", lambda r: ap.requests.append(r.url))
    page.goto(url)
    page.locator("#load-scene").wait_for(timeout=EVENT_TIMEOUT_MS)
    page.locator("#program .cm-content").wait_for(timeout=EVENT_TIMEOUT_MS)
    return ap


@pytest.fixture
def offline_page(browser: Any, offline_server: Any) -> Iterator[AgentPage]:
    ap = open_page(browser, offline_server.url)
    yield ap
    ap.context.close()


@pytest.fixture
def model_page(browser: Any, model_server: Any) -> Iterator[AgentPage]:
    ap = open_page(browser, model_server.url)
    yield ap
    ap.context.close()
