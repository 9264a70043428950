"""An on-disk record of every request and answer, and offline replay from it.

A request is keyed by ``sha256(canonical_json({"model", "messages", "params"}))`` where
canonical JSON has sorted keys, no insignificant whitespace and UTF-8 text, so the same
request always gets the same key on any machine. Each entry is one JSON file
``<dir>/<key[:2]>/<key>.json`` holding the request and the answer text exactly as the
endpoint sent it; a replayed run therefore gets byte-for-byte the same answers.

Files are written atomically (a temporary file renamed into place), so a crash leaves either
the old entry or the new one, never half of one.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from geomanip.errors import LLMError

log = logging.getLogger(__name__)

CACHE_FORMAT = 1
"""Version of the entry layout; entries of another version are not read."""


def canonical_json(value: Any) -> str:
    """Deterministic JSON text: sorted keys, compact separators, non-ASCII kept as is."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=False)


def request_key(model: str, messages: list[dict[str, Any]], params: dict[str, Any]) -> str:
    """The SHA-256 hex digest that identifies one request."""
    payload = {"model": model, "messages": messages, "params": params}
    return hashlib.sha256(canonical_json(payload).encode("utf-8")).hexdigest()


@dataclass(frozen=True)
class CachedAnswer:
    """One stored answer.

    Attributes:
        key: the request key.
        text: the answer text exactly as the endpoint returned it.
        finish_reason: why the model stopped (``"stop"``, ``"length"``, …), if reported.
        response_model: the model name the endpoint reported.
    """

    key: str
    text: str
    finish_reason: str | None
    response_model: str | None


class ResponseCache:
    """Requests and answers stored as JSON files under ``directory``."""

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory).expanduser()

    def path(self, key: str) -> Path:
        """The file of ``key`` (it may not exist)."""
        return self.directory / key[:2] / f"{key}.json"

    def get(self, key: str) -> CachedAnswer | None:
        """The stored answer for ``key``, or ``None`` when there is none."""
        p = self.path(key)
        try:
            entry = json.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            return None
        except (OSError, json.JSONDecodeError) as exc:
            raise LLMError(f"cache entry {p} is unreadable ({exc}); delete it to ask again") from exc
        if entry.get("format") != CACHE_FORMAT or entry.get("key") != key:
            raise LLMError(
                f"cache entry {p} has format {entry.get('format')!r} and key"
                f" {entry.get('key')!r}; expected format {CACHE_FORMAT} and key {key}"
            )
        answer = entry["response"]
        return CachedAnswer(
            key=key,
            text=answer["text"],
            finish_reason=answer.get("finish_reason"),
            response_model=answer.get("model"),
        )

    def require(self, key: str) -> CachedAnswer:
        """The stored answer for ``key``; a miss is an error (used in replay)."""
        found = self.get(key)
        if found is None:
            raise LLMError(
                f"replay: no cached answer for request {key} in {self.directory}"
                f" (looked for {self.path(key)}); run once without --replay against an"
                " endpoint to record it, or point --cache-dir at the cache of that run"
            )
        return found

    def put(self, key: str, request: dict[str, Any], answer: CachedAnswer) -> Path:
        """Store ``request`` and ``answer`` under ``key``; returns the file written."""
        p = self.path(key)
        p.parent.mkdir(parents=True, exist_ok=True)
        entry = {
            "format": CACHE_FORMAT,
            "key": key,
            "request": request,
            "response": {
                "text": answer.text,
                "finish_reason": answer.finish_reason,
                "model": answer.response_model,
            },
        }
        fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{key[:8]}-", suffix=".tmp")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                json.dump(entry, fh, ensure_ascii=False, indent=1, sort_keys=True)
            os.replace(tmp, p)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        log.debug("cached answer %s in %s", key, p)
        return p
