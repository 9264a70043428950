"""Fixtures: a scripted OpenAI-compatible server on 127.0.0.1 and configs pointing at it."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from geomanip.llm.config import LLMConfig
from tests.llm.server import ScriptedServer, config_for


@pytest.fixture
def llm_server() -> Iterator[ScriptedServer]:
    """A started server; stopped (and its port freed) after the test."""
    with ScriptedServer() as server:
        yield server


@pytest.fixture
def llm_config(llm_server: ScriptedServer, tmp_path: Path) -> LLMConfig:
    """A config for the test server: no key, short timeout, tiny backoff, cache in tmp."""
    return config_for(llm_server, tmp_path / "cache")
