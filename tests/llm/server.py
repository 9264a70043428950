"""A local OpenAI-compatible chat endpoint for tests, serving scripted answers.

:class:`ScriptedServer` listens on 127.0.0.1 at an ephemeral port and implements
``POST /v1/chat/completions`` in the OpenAI response shape. Each request takes the next
:class:`Step` from a queue — an answer, an HTTP error, a delay, or a malformed body — and
every request body is recorded, so a test can check what the real ``openai`` client sent.
Standard library only (``http.server``); one thread per request.
"""

from __future__ import annotations

import json
import threading
import time
from collections import deque
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

from geomanip.bench.answer_server import completion as completion_body
from geomanip.llm.config import LLMConfig

CHAT_PATH = "/v1/chat/completions"


@dataclass(frozen=True)
class Step:
    """One scripted reaction to a request.

    Attributes:
        text: the assistant message content to answer with (when ``status`` is 200 and
            ``raw`` is None).
        status: HTTP status to answer with; non-200 sends an OpenAI-style error body.
        delay_s: seconds to wait before answering (longer than the client timeout to
            provoke a timeout).
        raw: a body to send verbatim instead of a well-formed completion (malformed answers).
    """

    text: str = ""
    status: int = 200
    delay_s: float = 0.0
    raw: bytes | None = None


def answer(text: str) -> Step:
    """A well-formed completion whose message content is ``text``."""
    return Step(text=text)


def error(status: int, message: str = "scripted failure") -> Step:
    """An HTTP error with an OpenAI-style error body."""
    return Step(text=message, status=status)


def delayed(seconds: float, text: str) -> Step:
    """A completion sent only after ``seconds``."""
    return Step(text=text, delay_s=seconds)


def malformed(body: bytes = b'{"choices": [') -> Step:
    """A 200 answer whose body is not a usable completion."""
    return Step(raw=body)


class ScriptedServer:
    """The server; use as a context manager or call :meth:`start` / :meth:`stop`.

    Attributes:
        requests: every JSON body received on the chat path, in arrival order.
        headers: the headers of those requests, same order.
    """

    def __init__(self) -> None:
        self._steps: deque[Step] = deque()
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self.requests: list[dict[str, Any]] = []
        self.headers: list[dict[str, str]] = []
        self._httpd: ThreadingHTTPServer | None = None
        self._thread: threading.Thread | None = None
        self.port = 0

    # -- script ------------------------------------------------------------------
    def push(self, *steps: Step | str) -> None:
        """Queue steps; a bare string is an answer."""
        with self._lock:
            for s in steps:
                self._steps.append(answer(s) if isinstance(s, str) else s)

    @property
    def pending(self) -> int:
        """Steps not used yet."""
        with self._lock:
            return len(self._steps)

    def _next(self, body: dict[str, Any], headers: dict[str, str]) -> tuple[Step | None, int]:
        with self._lock:
            self.requests.append(body)
            self.headers.append(headers)
            step = self._steps.popleft() if self._steps else None
            return step, len(self.requests)

    # -- lifecycle -----------------------------------------------------------------
    @property
    def base_url(self) -> str:
        """The API root to give the client, e.g. ``http://127.0.0.1:43121/v1``."""
        return f"http://127.0.0.1:{self.port}/v1"

    def start(self) -> ScriptedServer:
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, format: str, *args: Any) -> None:  # noqa: A002
                pass  # keep test output quiet

            def _send(self, status: int, body: bytes) -> None:
                try:
                    self.send_response(status)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(body)))
                    self.end_headers()
                    self.wfile.write(body)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up (a timeout test); nothing to do

            def do_POST(self) -> None:  # noqa: N802 - http.server's naming
                length = int(self.headers.get("Content-Length", "0"))
                raw = self.rfile.read(length)
                if self.path != CHAT_PATH:
                    self._send(404, json.dumps({"error": {"message": f"no route {self.path}"}}).encode())
                    return
                body = json.loads(raw or b"{}")
                step, number = server._next(body, {k.lower(): v for k, v in self.headers.items()})
                if step is None:
                    msg = "test server: no scripted answer left for this request"
                    self._send(400, json.dumps({"error": {"message": msg, "type": "test"}}).encode())
                    return
                if step.delay_s and server._stopping.wait(step.delay_s):
                    return  # shutting down
                if step.raw is not None:
                    self._send(200, step.raw)
                elif step.status != 200:
                    err = {"error": {"message": step.text, "type": "scripted", "code": step.status}}
                    self._send(step.status, json.dumps(err).encode())
                else:
                    reply = completion_body(step.text, str(body.get("model", "")), number)
                    self._send(200, json.dumps(reply).encode())

        class Server(ThreadingHTTPServer):
            daemon_threads = True
            allow_reuse_address = False

        self._httpd = Server(("127.0.0.1", 0), Handler)
        self.port = int(self._httpd.server_address[1])
        self._thread = threading.Thread(
            target=self._httpd.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True
        )
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving, wake delayed handlers, and close the listening socket."""
        self._stopping.set()
        if self._httpd is not None:
            self._httpd.shutdown()
            self._httpd.server_close()
            self._httpd = None
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None
        time.sleep(0)  # let woken handler threads return

    @property
    def running(self) -> bool:
        return self._httpd is not None

    def __enter__(self) -> ScriptedServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def config_for(server: ScriptedServer, cache_dir: Path) -> LLMConfig:
    """A config for ``server``: no key, short timeouts, tiny backoff, cache in ``cache_dir``."""
    return LLMConfig(
        base_url=server.base_url,
        model="test-model",
        api_key_env="",
        timeout_s=5.0,
        max_retries=2,
        backoff_s=0.01,
        backoff_max_s=0.05,
        cache_dir=cache_dir,
    )
