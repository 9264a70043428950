"""The server's pool of browser sessions, without a browser: one agent per session hash,
a limit on how many hold a simulator at once, and nothing opened while shutting down."""

from __future__ import annotations

from pathlib import Path

import pytest

from geomanip.errors import AgentError, ConfigError
from geomanip.web.server import ServerConfig
from geomanip.web.sessions import SessionPool


def test_one_agent_per_session_hash(tmp_path: Path) -> None:
    pool = SessionPool(tmp_path, None)
    a = pool.open(None, "abc")
    assert pool.open(None, "abc") is a and pool.open(a, "abc") is a
    b = pool.open(None, "def")
    assert b is not a and b.agent is not a.agent and b.agent.dir != a.agent.dir
    pool.close_all()


def test_the_session_limit_is_a_clear_message_and_frees_with_a_close(tmp_path: Path) -> None:
    pool = SessionPool(tmp_path, None, max_sessions=2)
    pool.open(None, "one")
    pool.open(None, "two")
    with pytest.raises(AgentError, match="holds 2 sessions.*--max-sessions"):
        pool.open(None, "three")
    pool.open(None, "two")  # an open session is still served
    pool.close("one")
    assert pool.open(None, "three").key == "three"
    pool.close_all()
    with pytest.raises(AgentError, match="shutting down"):
        pool.open(None, "four")


def test_a_bad_session_limit_is_refused_at_startup() -> None:
    with pytest.raises(ConfigError, match="max_sessions must be >= 1"):
        ServerConfig(max_sessions=0)
