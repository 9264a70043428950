"""One agent per browser session, created on first use and closed when the session ends.

Gradio gives every page load its own ``session_hash``; the page's ``gr.State`` holds that
session's :class:`BrowserSession` (returned by each handler, never deep-copied: its initial
value is ``None``). The :class:`SessionPool` also keeps each one by ``session_hash`` so that
the page's unload event (the tab closed or reloaded) and the server's shutdown close the
agent (its simulator) at once rather than when Gradio's state expires.
"""

from __future__ import annotations

import dataclasses
import logging
import re
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from geomanip.agent.session import AgentSession, SessionConfig
    from geomanip.agent.types import Diagnosis
    from geomanip.llm.config import LLMConfig

log = logging.getLogger(__name__)

_SAFE = re.compile(r"[^A-Za-z0-9_-]")


@dataclass
class BrowserSession:
    """What one browser session has: its agent and what the page last showed.

    Attributes:
        key: the Gradio session hash (in the name of its run folder).
        agent: the agent session (simulator, program, runs).
        outcome: the last run (``RunOutcome``), for the failure and demonstration buttons.
        diagnosis: the last offline diagnosis, whose proposal the accept button applies.
        events: how many events of this session were handled (the page's ``#event-seq``).
    """

    key: str
    agent: AgentSession
    outcome: Any = None
    diagnosis: Diagnosis | None = None
    events: int = 0
    closed: bool = False
    lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def close(self) -> None:
        """Close the agent (idempotent)."""
        with self.lock:
            if self.closed:
                return
            self.closed = True
        try:
            self.agent.close()
        except Exception:  # noqa: BLE001 - closing must not raise into Gradio's cleanup
            log.exception("closing the agent session %s failed", self.key)


class SessionPool:
    """The server's browser sessions by session hash.

    Args:
        runs_root: each session writes under ``runs_root/session-<time>-<session hash>``.
        llm: the model endpoint every agent uses (``None``: offline).
        max_upload_bytes: the largest uploaded file a session reads (``None``: the
            session's default).
        cost_mode: how every session compiles constraints (``"typed"``, ``"auto"``,
            ``"code"``; see :class:`~geomanip.agent.session.SessionConfig`).
        max_sessions: the most sessions open at once (each holds its own simulator); one
            more is refused with an :class:`~geomanip.errors.AgentError` until one closes.

    Raises:
        ConfigError: an unknown cost mode, or a code mode without ``llm`` (checked here, when
            the server starts, not at a browser's first click).
    """

    def __init__(self, runs_root: Path, llm: LLMConfig | None,
                 max_upload_bytes: int | None = None, cost_mode: str = "typed",
                 max_sessions: int = 8) -> None:
        self.runs_root = runs_root
        self.max_sessions = int(max_sessions)
        self.llm = llm
        self.max_upload_bytes = max_upload_bytes
        self.session_config = _session_config(runs_root, llm, max_upload_bytes, cost_mode)
        self._sessions: dict[str, BrowserSession] = {}
        self._lock = threading.Lock()
        self._closed = False

    @property
    def cost_mode(self) -> str:
        """The cost mode every new agent session gets."""
        return self.session_config.cost_mode

    def keys(self) -> tuple[str, ...]:
        """The open sessions' keys (sanitised session hashes), in the order they opened."""
        with self._lock:
            return tuple(self._sessions)

    def __len__(self) -> int:
        with self._lock:
            return len(self._sessions)

    def open(self, current: BrowserSession | None, session_hash: str | None) -> BrowserSession:
        """The browser session's state, created now when ``current`` is ``None``.

        Raises:
            AgentError: the server is shutting down, or it holds ``max_sessions`` sessions.
        """
        if current is not None and not current.closed:
            return current
        from geomanip.agent.session import AgentSession
        from geomanip.errors import AgentError

        key = _SAFE.sub("_", session_hash or "anonymous")[:40] or "anonymous"
        with self._lock:
            if self._closed:
                raise AgentError("the server is shutting down; reload the page when it is back")
            existing = self._sessions.get(key)
            if existing is not None and not existing.closed:
                return existing
            open_now = sum(1 for s in self._sessions.values() if not s.closed)
            if open_now >= self.max_sessions:
                raise AgentError(
                    f"this server already holds {open_now} sessions, its limit (each has its "
                    "own simulator); close another tab, or start the server with a larger "
                    "--max-sessions")
            agent = AgentSession(self.session_config, session_id=key)
            session = BrowserSession(key=key, agent=agent)
            self._sessions[key] = session
        log.info("browser session %s opened (%d open)", key, len(self))
        return session

    def close(self, session_hash: str | None) -> None:
        """Close the session of ``session_hash`` (the page was closed or reloaded)."""
        key = _SAFE.sub("_", session_hash or "anonymous")[:40] or "anonymous"
        with self._lock:
            session = self._sessions.pop(key, None)
        if session is not None:
            session.close()
            log.info("browser session %s closed (%d open)", key, len(self))

    def discard(self, session: BrowserSession | None) -> None:
        """Gradio's state delete callback: close a session whose state expired."""
        if session is None:
            return
        with self._lock:
            if self._sessions.get(session.key) is session:
                del self._sessions[session.key]
        session.close()

    def close_all(self) -> None:
        """Close every session; later :meth:`open` calls fail (the server is stopping)."""
        with self._lock:
            self._closed = True
            sessions = list(self._sessions.values())
            self._sessions.clear()
        for s in sessions:
            s.close()


def _session_config(runs_root: Path, llm: LLMConfig | None, max_upload_bytes: int | None,
                    cost_mode: str) -> SessionConfig:
    """The settings every agent session of the pool gets (validated now)."""
    from geomanip.agent.session import SessionConfig

    cfg = SessionConfig(runs_root=runs_root, llm=llm, cost_mode=cost_mode)
    if max_upload_bytes is not None:
        cfg = dataclasses.replace(cfg, max_upload_bytes=max_upload_bytes)
    return cfg
