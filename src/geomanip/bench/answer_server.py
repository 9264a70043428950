"""A local OpenAI-compatible chat endpoint that serves fixed answers, one per model name.

The corpus benchmark (:mod:`geomanip.bench.corpus_runner`) starts one :class:`AnswerServer`
on 127.0.0.1 at an ephemeral port and points the real ``openai`` client at it; each corpus
entry is a "model" of its own (``corpus:<entry id>``), and ``POST /v1/chat/completions`` for
that model answers with the entry's text — every time, so a repair loop asking again gets the
same answer, as from a model that repeats itself. An unknown model is an HTTP 404 with an
OpenAI-style error body naming the known models' count. Standard library only
(``http.server``, one thread per request).

For scripted conversations (the agent's tests) a model may instead have a *list* of answers,
served in turn, the last one repeated once the list is used up (a malformed first answer and
its repair). Every request body (the parsed JSON) is kept per model in :attr:`AnswerServer.bodies`
so a test can check what the real client sent.
"""

from __future__ import annotations

import json
import logging
import threading
from collections.abc import Mapping, Sequence
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

from geomanip.errors import ConfigError

log = logging.getLogger(__name__)

CHAT_PATH = "/v1/chat/completions"


def completion(text: str, model: str, number: int) -> dict[str, Any]:
    """The OpenAI chat-completion response shape for one answer (also the test server's)."""
    return {
        "id": f"chatcmpl-geomanip-{number}",
        "object": "chat.completion",
        "created": 1_700_000_000 + number,
        "model": model,
        "choices": [{"index": 0, "message": {"role": "assistant", "content": text},
                     "finish_reason": "stop", "logprobs": None}],
        "usage": {"prompt_tokens": 1, "completion_tokens": 1, "total_tokens": 2},
    }


class AnswerServer:
    """Serves ``answers[model]`` to every chat request for ``model``.

    ``answers[model]`` is one text (served every time) or a sequence of texts (the k-th
    request gets the k-th, the last one again after the end; an empty sequence is refused).
    Use as a context manager (or :meth:`start` / :meth:`stop`); :attr:`base_url` is the API
    root to give the client. :attr:`requests` counts the chat requests served per model;
    :attr:`bodies` holds each request's parsed JSON body per model, in order.

    Raises:
        ConfigError: a model with an empty list of answers.
    """

    def __init__(self, answers: Mapping[str, str | Sequence[str]]) -> None:
        self.answers: dict[str, str | tuple[str, ...]] = {}
        for model, value in answers.items():
            if isinstance(value, str):
                self.answers[model] = value
            else:
                texts = tuple(str(v) for v in value)
                if not texts:
                    raise ConfigError(f"model {model!r} has an empty list of answers; give at "
                                      "least one answer text")
                self.answers[model] = texts
        self.requests: dict[str, int] = {}
        self.bodies: dict[str, list[Any]] = {}
        self._lock = threading.Lock()
        self._httpd: ThreadingHTTPServer | None = None
        self._thread: threading.Thread | None = None
        self.port = 0

    @property
    def base_url(self) -> str:
        """e.g. ``http://127.0.0.1:43121/v1``."""
        if self._httpd is None:
            raise ConfigError("the answer server is not running; call start() first")
        return f"http://127.0.0.1:{self.port}/v1"

    def _answer(self, model: str, body: Any = None) -> tuple[str | None, int]:
        with self._lock:
            n = self.requests[model] = self.requests.get(model, 0) + 1
            self.bodies.setdefault(model, []).append(body)
            value = self.answers.get(model)
            if isinstance(value, tuple):
                value = value[min(n, len(value)) - 1]
            return value, sum(self.requests.values()) + n

    def start(self) -> AnswerServer:
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, format: str, *args: Any) -> None:  # noqa: A002
                pass  # one line per request would drown the benchmark's log

            def _send(self, status: int, doc: dict[str, Any]) -> None:
                body = json.dumps(doc).encode()
                try:
                    self.send_response(status)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(body)))
                    self.end_headers()
                    self.wfile.write(body)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up

            def do_POST(self) -> None:  # noqa: N802 - http.server's naming
                raw = self.rfile.read(int(self.headers.get("Content-Length", "0")))
                if self.path != CHAT_PATH:
                    self._send(404, {"error": {"message": f"no route {self.path}; the chat "
                                               f"route is {CHAT_PATH}"}})
                    return
                try:
                    body = json.loads(raw or b"{}")
                    model = str(body.get("model", ""))
                except (json.JSONDecodeError, UnicodeDecodeError, AttributeError):
                    self._send(400, {"error": {"message": "the request body is not a JSON object"}})
                    return
                text, number = server._answer(model, body)
                if text is None:
                    self._send(404, {"error": {
                        "message": f"no answer for model {model!r}; this server knows "
                                   f"{len(server.answers)} models named 'corpus:<entry id>'",
                        "type": "not_found"}})
                    return
                self._send(200, completion(text, model, number))

        class Server(ThreadingHTTPServer):
            daemon_threads = True
            allow_reuse_address = False

        self._httpd = Server(("127.0.0.1", 0), Handler)
        self.port = int(self._httpd.server_address[1])
        self._thread = threading.Thread(target=self._httpd.serve_forever,
                                        kwargs={"poll_interval": 0.05}, daemon=True)
        self._thread.start()
        log.info("answer server with %d answers at %s", len(self.answers), self.base_url)
        return self

    def stop(self) -> None:
        """Stop serving and close the socket."""
        if self._httpd is not None:
            self._httpd.shutdown()
            self._httpd.server_close()
            self._httpd = None
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None

    def __enter__(self) -> AnswerServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
