"""The scripted test server itself: it answers in the OpenAI shape, records, and frees its port."""

from __future__ import annotations

import json
import socket
import urllib.error
import urllib.request

import pytest

from tests.llm.server import ScriptedServer, error


def _post(url: str, body: dict) -> tuple[int, dict]:
    req = urllib.request.Request(url, data=json.dumps(body).encode(), method="POST",
                                 headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=5) as resp:
            return resp.status, json.loads(resp.read())
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read())


def test_answers_in_order_and_records_requests() -> None:
    """Steps are served first-in first-out and every body is recorded."""
    with ScriptedServer() as server:
        server.push("first", error(503, "busy"), "second")
        url = server.base_url + "/chat/completions"
        s1, b1 = _post(url, {"model": "m", "messages": [{"role": "user", "content": "a"}]})
        s2, b2 = _post(url, {"model": "m", "messages": []})
        s3, b3 = _post(url, {"model": "m", "messages": []})
        s4, b4 = _post(url, {"model": "m", "messages": []})
    assert (s1, b1["choices"][0]["message"]["content"]) == (200, "first")
    assert (s2, b2["error"]["message"]) == (503, "busy")
    assert (s3, b3["choices"][0]["message"]["content"]) == (200, "second")
    assert s4 == 400 and "no scripted answer" in b4["error"]["message"]
    assert len(server.requests) == 4
    assert server.requests[0]["messages"][0]["content"] == "a"


def test_stop_frees_the_port() -> None:
    """After stop, nothing listens on the port and it can be bound again."""
    server = ScriptedServer().start()
    port = server.port
    assert port > 0
    with socket.create_connection(("127.0.0.1", port), timeout=2):
        pass  # listening while running
    server.stop()
    assert not server.running
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", port), timeout=2).close()
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        sock.bind(("127.0.0.1", port))  # would raise EADDRINUSE if still held
    finally:
        sock.close()


_FIXTURE_PORTS: list[int] = []


def test_fixture_gives_running_server(llm_server: ScriptedServer) -> None:
    """The fixture hands out a running server on an ephemeral port of 127.0.0.1."""
    assert llm_server.running
    assert llm_server.base_url.startswith("http://127.0.0.1:")
    _FIXTURE_PORTS.append(llm_server.port)


def test_fixture_freed_its_port() -> None:
    """Once the previous test's fixture is torn down, its port is free (runs after it)."""
    assert _FIXTURE_PORTS, "test_fixture_gives_running_server must run first"
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        sock.bind(("127.0.0.1", _FIXTURE_PORTS[-1]))
    finally:
        sock.close()
