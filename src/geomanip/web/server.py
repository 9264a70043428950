"""The web agent's server lifecycle: start on a host and port, close and free the port.

:func:`start_server` builds the Gradio app (:func:`geomanip.web.app.build_app`), launches it on
a background thread and returns a :class:`ServerHandle`; :meth:`ServerHandle.close` stops the
HTTP server, closes every browser session's :class:`~geomanip.agent.session.AgentSession` and
frees the port (a test binds it again). :func:`serve_forever` is ``geomanip serve``'s loop:
it blocks until Ctrl-C or SIGTERM, then closes.

Nothing is fetched from the internet: Gradio's analytics are off (the environment variable
is set before Gradio is imported), there is no share link, the fonts are system fonts, and
server-side rendering (a Node process) is off.
"""

from __future__ import annotations

import errno
import logging
import os
import signal
import socket
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

from geomanip.errors import ConfigError
from geomanip.web import trajectory_view

if TYPE_CHECKING:
    from geomanip.llm.config import LLMConfig
    from geomanip.web.sessions import SessionPool

log = logging.getLogger(__name__)

LOOPBACK = "127.0.0.1"
"""The default host: only this machine can reach the page."""

DEFAULT_PORT = 7860
"""Gradio's customary port."""

DEFAULT_RUNS = Path("runs/serve")
"""Where each browser session's runs, archives and datasets are written."""

COST_MODES = ("typed", "auto", "code")
"""The cost modes of :attr:`ServerConfig.cost_mode`."""

DEFAULT_MAX_UPLOAD_MB = 64.0
"""The largest uploaded file the page accepts (MB, 10^6 bytes); a larger one is refused
with a message in the page. Gradio itself refuses anything over :data:`HARD_UPLOAD_FACTOR`
times this before it reaches the disk."""

HARD_UPLOAD_FACTOR = 4
"""Gradio's own upload limit is this many times ``max_upload_mb``."""


def _quiet_gradio_environment() -> None:
    """No telemetry, no version check, no Node server: set before Gradio is imported."""
    os.environ["GRADIO_ANALYTICS_ENABLED"] = "False"
    os.environ.setdefault("GRADIO_SSR_MODE", "False")
    os.environ.setdefault("HF_HUB_DISABLE_TELEMETRY", "1")


@dataclass(frozen=True)
class ServerConfig:
    """How ``geomanip serve`` runs.

    Attributes:
        host: the address to bind (``127.0.0.1``: this machine only; ``0.0.0.0``: every
            interface, logged as a warning).
        port: the TCP port; 0 picks a free one (tests, the benchmark).
        runs_root: the folder under which each browser session writes its runs.
        llm: the model endpoint; ``None`` works offline (library programs, the offline
            failure analyser; the chat, ask and demonstration buttons say a model is needed).
        max_upload_mb: the largest uploaded file accepted (MB).
        concurrency: how many events (of all browser sessions together) run at once.
        max_sessions: how many browser sessions may hold an agent at once (each builds its
            own simulator: about 0.2 GB for MetaWorld, 2 GB for LIBERO); one more is told so
            in its page until another closes.
        cost_mode: how every session turns constraints into costs: ``"typed"`` (the typed
            compiler only), ``"auto"`` (a constraint it cannot read becomes model-written cost
            code, run in the sandbox) or ``"code"`` (every constraint does); the code modes
            need ``llm`` (:data:`COST_MODES`).

    Raises:
        ConfigError: a bad port, host, upload limit or concurrency; an unknown cost mode, or
            a code mode without a model endpoint (refused here, before anything is served).
    """

    host: str = LOOPBACK
    port: int = DEFAULT_PORT
    runs_root: Path = DEFAULT_RUNS
    llm: LLMConfig | None = None
    max_upload_mb: float = DEFAULT_MAX_UPLOAD_MB
    concurrency: int = 4
    max_sessions: int = 8
    cost_mode: str = "typed"

    def __post_init__(self) -> None:
        if not 0 <= self.port <= 65535:
            raise ConfigError(f"port must be in 0..65535 (0: any free port), got {self.port}")
        if not self.host.strip():
            raise ConfigError("host must be an address such as 127.0.0.1 or 0.0.0.0")
        if not self.max_upload_mb > 0:
            raise ConfigError(f"max_upload_mb must be > 0, got {self.max_upload_mb}")
        if self.concurrency < 1:
            raise ConfigError(f"concurrency must be >= 1, got {self.concurrency}")
        if self.max_sessions < 1:
            raise ConfigError(f"max_sessions must be >= 1, got {self.max_sessions}")
        from geomanip.agent.session import SessionConfig

        # the sessions' own check, so that it fails at startup and not at the first click
        SessionConfig(runs_root=self.runs_root, llm=self.llm, cost_mode=self.cost_mode)


@dataclass
class ServerHandle:
    """A running server. :meth:`close` is idempotent and frees the port.

    Attributes:
        url: the page's address, e.g. ``http://127.0.0.1:7860/``.
        host: the bound address.
        port: the bound port.
        pool: the browser sessions' agent sessions (closed with the server).
    """

    url: str
    host: str
    port: int
    pool: SessionPool
    _blocks: Any = field(repr=False)
    _closed: bool = field(default=False, repr=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Stop serving, close every agent session, wait until the port is free (<= 5 s)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        log.info("closing the web agent at %s", self.url)
        try:
            self._blocks.close(verbose=False)
        finally:
            self.pool.close_all()
        deadline = time.monotonic() + 5.0
        while not port_free(self.host, self.port) and time.monotonic() < deadline:
            time.sleep(0.05)

    def __enter__(self) -> ServerHandle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def port_free(host: str, port: int) -> bool:
    """Whether ``port`` can be bound on ``host`` now (a listening socket holds it)."""
    bind_host = LOOPBACK if host in ("0.0.0.0", "localhost") else host
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((bind_host, port))
        except OSError:
            return False
    return True


def pick_free_port(host: str = LOOPBACK) -> int:
    """A port the kernel says is free on ``host`` now (another process may take it later)."""
    bind_host = LOOPBACK if host in ("0.0.0.0", "localhost") else host
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((bind_host, 0))
        return int(s.getsockname()[1])


def _port_in_use(host: str, port: int) -> ConfigError:
    return ConfigError(
        f"port {port} on {host} is in use (another geomanip serve or program listens there); "
        f"pick another with --port, e.g. --port {port + 1}, or stop what holds it"
    )


def start_server(config: ServerConfig) -> ServerHandle:
    """Build the app and serve it on a background thread.

    Raises:
        ConfigError: the port is in use, or the host cannot be bound.
    """
    _quiet_gradio_environment()
    from geomanip.web.app import build_app

    if config.host not in (LOOPBACK, "localhost", "::1"):
        log.warning("the web agent listens on %s: anyone who can reach this machine on port %s "
                    "can drive its simulator and model endpoint", config.host,
                    config.port or "(free)")  # fmt: skip
    runs_root = config.runs_root.expanduser().resolve()
    runs_root.mkdir(parents=True, exist_ok=True)
    tries = 5 if config.port == 0 else 1
    last: ConfigError | None = None
    for _ in range(tries):
        port = pick_free_port(config.host) if config.port == 0 else config.port
        if not port_free(config.host, port):
            last = _port_in_use(config.host, port)
            continue
        app = build_app(config, runs_root)
        try:
            app.blocks.launch(
                server_name=config.host,
                server_port=port,
                prevent_thread_lock=True,
                share=False,
                inbrowser=False,
                quiet=True,
                show_error=False,
                ssr_mode=False,
                mcp_server=False,
                pwa=False,
                enable_monitoring=False,
                footer_links=[],
                allowed_paths=[str(runs_root), str(trajectory_view.plotly_js())],
                max_file_size=int(config.max_upload_mb * HARD_UPLOAD_FACTOR * 1e6),
                theme=app.theme,
                css=app.css,
                head=app.head,
            )
        except OSError as exc:
            app.pool.close_all()
            if exc.errno in (errno.EADDRINUSE, None) or "port" in str(exc).lower():
                last = _port_in_use(config.host, port)
                continue
            raise ConfigError(f"cannot serve on {config.host}:{port}: {exc}") from exc
        host = "localhost" if config.host == "0.0.0.0" else config.host
        url = f"http://{host}:{port}/"
        log.info("the web agent is at %s (runs under %s)", url, runs_root)
        return ServerHandle(url=url, host=config.host, port=port, pool=app.pool, _blocks=app.blocks)
    assert last is not None
    raise last


@contextmanager
def running(config: ServerConfig) -> Iterator[ServerHandle]:
    """``with running(config) as handle:`` — a server closed on leaving the block."""
    handle = start_server(config)
    try:
        yield handle
    finally:
        handle.close()


def serve_forever(config: ServerConfig,
                  announce: Callable[[ServerHandle], None] | None = None) -> int:
    """Start the server and block until Ctrl-C or SIGTERM; then close it (the port is freed).

    Args:
        config: how to serve.
        announce: called once the page is up (``geomanip serve`` prints the address).

    Returns:
        0 after a clean shutdown.
    """
    handle = start_server(config)
    stop = threading.Event()

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        log.info("signal %s: shutting down", signal.Signals(signum).name)
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        if announce is not None:
            announce(handle)
        while not stop.wait(0.2):
            pass
    finally:
        handle.close()
        for s, h in previous.items():
            signal.signal(s, h)
    return 0
