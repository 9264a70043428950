"""The response cache: stable keys, exact round trip, atomic files, clear misses."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from geomanip.errors import LLMError
from geomanip.llm.cache import CachedAnswer, ResponseCache, canonical_json, request_key

MSGS = [{"role": "user", "content": "hi"}]
PARAMS = {"temperature": 0.0, "max_tokens": 10, "response_format": None}


def test_key_ignores_dict_order_but_not_content() -> None:
    a = request_key("m", MSGS, PARAMS)
    b = request_key("m", [{"content": "hi", "role": "user"}], dict(reversed(list(PARAMS.items()))))
    assert a == b and len(a) == 64
    assert request_key("m2", MSGS, PARAMS) != a
    assert request_key("m", MSGS, {**PARAMS, "temperature": 0.1}) != a
    assert request_key("m", [{"role": "user", "content": "hi "}], PARAMS) != a


def test_canonical_json_is_compact_and_sorted() -> None:
    assert canonical_json({"b": 1, "a": [1, "é"]}) == '{"a":[1,"é"],"b":1}'


@given(st.text())
def test_round_trip_is_exact(text: str) -> None:
    """Whatever the answer text (any unicode, whitespace), get returns it unchanged."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        cache = ResponseCache(d)
        key = request_key("m", [{"role": "user", "content": text}], PARAMS)
        cache.put(key, {"messages": MSGS}, CachedAnswer(key, text, "stop", "m"))
        got = cache.get(key)
        assert got is not None and got.text == text


def test_miss_and_require(tmp_path: Path) -> None:
    cache = ResponseCache(tmp_path / "c")
    key = "ab" + "0" * 62
    assert cache.get(key) is None
    with pytest.raises(LLMError) as info:
        cache.require(key)
    assert key in str(info.value) and str(tmp_path / "c") in str(info.value)


def test_no_temporary_files_left(tmp_path: Path) -> None:
    cache = ResponseCache(tmp_path)
    key = request_key("m", MSGS, PARAMS)
    path = cache.put(key, {}, CachedAnswer(key, "x", None, None))
    assert path == cache.path(key)
    assert [p.name for p in path.parent.iterdir()] == [path.name]


def test_corrupt_entry_is_reported(tmp_path: Path) -> None:
    cache = ResponseCache(tmp_path)
    key = request_key("m", MSGS, PARAMS)
    cache.path(key).parent.mkdir(parents=True)
    cache.path(key).write_text("{not json")
    with pytest.raises(LLMError, match="unreadable"):
        cache.get(key)
