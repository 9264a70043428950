"""The chat client against the scripted server, through the real openai client over HTTP."""

from __future__ import annotations

import base64
import socket
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from geomanip.errors import ConfigError, LLMError
from geomanip.llm.cache import ResponseCache
from geomanip.llm.client import LLMClient
from geomanip.llm.config import LLMConfig
from geomanip.llm.images import image_part, text_part
from tests.llm.server import ScriptedServer, delayed, error, malformed

HELLO = [{"role": "user", "content": "hello"}]


def test_answer_text_and_request_fields(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    """The answer comes back verbatim and the request carries model, messages, parameters."""
    llm_server.push("  an answer\nwith two lines  ")
    client = LLMClient(llm_config.replace(temperature=0.3, max_tokens=77))
    got = client.complete(HELLO)
    assert got.text == "  an answer\nwith two lines  "
    assert (got.from_cache, got.tries) == (False, 1)
    body = llm_server.requests[0]
    assert body["model"] == "test-model"
    assert body["messages"] == HELLO
    assert body["temperature"] == pytest.approx(0.3)
    assert body["max_tokens"] == 77
    assert "response_format" not in body
    assert llm_server.headers[0]["authorization"] == "Bearer not-needed"


def test_api_key_is_read_from_the_named_variable(
    llm_server: ScriptedServer, llm_config: LLMConfig, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The key goes in the Authorization header, read from the variable the config names."""
    monkeypatch.setenv("GEOMANIP_TEST_KEY", "sk-test-123")
    llm_server.push("ok")
    LLMClient(llm_config.replace(api_key_env="GEOMANIP_TEST_KEY")).complete(HELLO)
    assert llm_server.headers[0]["authorization"] == "Bearer sk-test-123"


def test_missing_key_variable_is_named(llm_config: LLMConfig, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("GEOMANIP_ABSENT_KEY", raising=False)
    with pytest.raises(ConfigError, match="GEOMANIP_ABSENT_KEY"):
        LLMClient(llm_config.replace(api_key_env="GEOMANIP_ABSENT_KEY"))


def test_image_goes_as_base64_png_data_url(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    """The server receives a valid base64 PNG whose pixels are the image sent (RGB order)."""
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, size=(12, 17, 3), dtype=np.uint8)
    llm_server.push("seen")
    msg = {"role": "user", "content": [text_part("look"), image_part(image)]}
    LLMClient(llm_config).complete([msg])
    part = llm_server.requests[0]["messages"][0]["content"][1]
    assert part["type"] == "image_url"
    url = part["image_url"]["url"]
    assert url.startswith("data:image/png;base64,")
    raw = base64.b64decode(url.split(",", 1)[1], validate=True)
    assert raw[:8] == b"\x89PNG\r\n\x1a\n"
    bgr = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR)
    np.testing.assert_array_equal(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), image)


def test_server_error_then_success(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    """A 500 is retried after the first backoff wait, and the second answer is returned."""
    llm_server.push(error(500), "recovered")
    waits: list[float] = []
    got = LLMClient(llm_config, sleep=waits.append).complete(HELLO)
    assert got.text == "recovered"
    assert got.tries == 2
    assert waits == [pytest.approx(llm_config.backoff_s)]
    assert len(llm_server.requests) == 2


def test_backoff_doubles_and_gives_up(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    """Persistent 5xx: waits double up to the cap, then an LLMError names the endpoint."""
    cfg = llm_config.replace(max_retries=4, backoff_s=0.01, backoff_max_s=0.03)
    llm_server.push(*[error(502, "bad gateway")] * 5)
    waits: list[float] = []
    with pytest.raises(LLMError, match="kept failing") as info:
        LLMClient(cfg, sleep=waits.append).complete(HELLO)
    assert cfg.chat_url in str(info.value)
    assert waits == pytest.approx([0.01, 0.02, 0.03, 0.03])
    assert len(llm_server.requests) == 5


def test_timeout_then_retry_succeeds(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    """An answer slower than timeout_s counts as a timeout; the retry gets the next answer."""
    cfg = llm_config.replace(timeout_s=1.0)
    llm_server.push(delayed(4.0, "too late"), "in time")
    start = time.monotonic()
    got = LLMClient(cfg).complete(HELLO)
    elapsed = time.monotonic() - start
    assert got.text == "in time"
    assert got.tries == 2
    assert 1.0 <= elapsed < 4.0  # waited for the timeout, not for the slow answer


def test_malformed_body_then_good(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    """A body that is not a completion is retried like a server error."""
    llm_server.push(malformed(), malformed(b'{"object": "chat.completion"}'), "fine")
    got = LLMClient(llm_config).complete(HELLO)
    assert (got.text, got.tries) == ("fine", 3)


def test_client_error_is_not_retried(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    """A 4xx is final: one request, and the error names the endpoint and the status."""
    llm_server.push(error(404, "model test-model not found"), "never sent")
    with pytest.raises(LLMError) as info:
        LLMClient(llm_config).complete(HELLO)
    text = str(info.value)
    assert "HTTP 404" in text and llm_config.chat_url in text and "not found" in text
    assert len(llm_server.requests) == 1


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_unreachable_endpoint_names_the_url(tmp_path: Path) -> None:
    """Connection refused: a clear LLMError with the URL, without retrying."""
    url = f"http://127.0.0.1:{_free_port()}/v1"
    cfg = LLMConfig(base_url=url, model="m", api_key_env="", timeout_s=2.0, max_retries=3,
                    backoff_s=5.0, cache_dir=tmp_path)
    start = time.monotonic()
    with pytest.raises(LLMError, match="cannot reach") as info:
        LLMClient(cfg).complete(HELLO)
    assert url + "/chat/completions" in str(info.value)
    assert time.monotonic() - start < 4.0  # no 5 s backoff: refused connections are final


def test_replay_is_byte_for_byte_with_server_stopped(
    llm_server: ScriptedServer, llm_config: LLMConfig
) -> None:
    """Answers recorded online come back identical offline, with no server at all."""
    answers = ["plain", "ünïcödé ✓ and\ttabs\r\nCRLF", "  trailing spaces  \n\n"]
    llm_server.push(*answers)
    online = LLMClient(llm_config)
    convs = [[{"role": "user", "content": f"question {i}"}] for i in range(3)]
    first = [online.complete(c).text for c in convs]
    assert first == answers
    llm_server.stop()
    offline = LLMClient(llm_config.replace(replay=True))
    replayed = [offline.complete(c) for c in convs]
    assert [r.text.encode("utf-8") for r in replayed] == [a.encode("utf-8") for a in answers]
    assert all(r.from_cache and r.tries == 0 for r in replayed)


def test_replay_miss_names_key_and_directory(llm_config: LLMConfig) -> None:
    client = LLMClient(llm_config.replace(replay=True))
    key = client.key(HELLO)
    with pytest.raises(LLMError) as info:
        client.complete(HELLO)
    assert key in str(info.value)
    assert str(llm_config.cache_dir) in str(info.value)


def test_parameters_are_part_of_the_key(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    """A replay with another temperature or model misses: the key covers the parameters."""
    llm_server.push("t0")
    LLMClient(llm_config).complete(HELLO)
    with pytest.raises(LLMError, match="no cached answer"):
        LLMClient(llm_config.replace(replay=True, temperature=0.5)).complete(HELLO)
    with pytest.raises(LLMError, match="no cached answer"):
        LLMClient(llm_config.replace(replay=True, model="other")).complete(HELLO)
    assert LLMClient(llm_config.replace(replay=True)).complete(HELLO).text == "t0"


def test_reuse_cache_skips_the_endpoint(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    llm_server.push("once")
    LLMClient(llm_config).complete(HELLO)
    again = LLMClient(llm_config.replace(reuse_cache=True)).complete(HELLO)
    assert again.text == "once" and again.from_cache
    assert len(llm_server.requests) == 1


def test_response_format_is_sent_and_keyed(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    fmt = {"type": "json_schema", "json_schema": {"name": "x", "schema": {"type": "object"}}}
    llm_server.push("{}")
    client = LLMClient(llm_config)
    client.complete(HELLO, response_format=fmt)
    assert llm_server.requests[0]["response_format"] == fmt
    assert client.key(HELLO, fmt) != client.key(HELLO)
    entry = ResponseCache(llm_config.resolved_cache_dir).get(client.key(HELLO, fmt))
    assert entry is not None and entry.text == "{}"
