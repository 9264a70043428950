"""The repair loop: ask, check, and on failure tell the model what was wrong.

The loop sends the conversation, hands the answer to a *validator* — any function that
returns a value or raises :class:`~geomanip.errors.GeomanipError` (a parse error, a
validation error, a sandbox refusal) — and, when the validator refuses, appends the answer
and a follow-up user turn::

    Your answer could not be used: <error>. Please answer again following the format.

It asks at most ``max_attempts`` times in all. Failures of the endpoint itself
(:class:`~geomanip.llm.client.LLMClient` raising) are not repaired; they propagate.

Every attempt is written to ``run_dir/<label>_attempt_<n>.json``: the request messages (image
data shortened to its size and SHA-256; the full request is in the cache), the raw answer,
the error if any, and the cache key.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Generic, TypeVar

from geomanip.errors import GeomanipError, LLMError
from geomanip.llm.client import LLMClient, Message

log = logging.getLogger(__name__)

T = TypeVar("T")

Validator = Callable[[str], T]
"""Turns an answer text into a value, or raises GeomanipError saying what is wrong."""

FOLLOW_UP = "Your answer could not be used: {error}. Please answer again following the format."
"""The user turn sent after an unusable answer."""


@dataclass(frozen=True)
class Attempt:
    """One question and answer of the loop.

    Attributes:
        number: 1-based attempt number.
        messages: the request messages (image data shortened, see module doc).
        answer: the raw answer text.
        error: why the answer could not be used, or None if it was accepted.
        key: the request's cache key.
        from_cache: whether the answer was replayed from the cache.
    """

    number: int
    messages: list[Message]
    answer: str
    error: str | None
    key: str
    from_cache: bool


@dataclass(frozen=True)
class RepairResult(Generic[T]):
    """The accepted value and every attempt that led to it."""

    value: T
    attempts: tuple[Attempt, ...]


def follow_up_message(error: str) -> Message:
    """The user turn that reports ``error`` back to the model."""
    return {"role": "user", "content": FOLLOW_UP.format(error=error.rstrip(". "))}


def ask_until_valid(
    client: LLMClient,
    messages: list[Message],
    validate: Validator[T],
    *,
    max_attempts: int | None = None,
    run_dir: str | Path | None = None,
    label: str = "answer",
    response_format: dict[str, Any] | None = None,
) -> RepairResult[T]:
    """Ask until ``validate`` accepts an answer, at most ``max_attempts`` times.

    Args:
        client: the endpoint.
        messages: the opening conversation (not modified).
        validate: answer text → value, raising GeomanipError when the answer is unusable.
        max_attempts: answers to ask for in all; defaults to ``client.config.repair_attempts``.
        run_dir: where attempt records go (created if missing); None records nothing.
        label: file-name prefix of the records, e.g. ``"plan"``.
        response_format: passed to every request.

    Raises:
        LLMError: every attempt was refused (the message carries the last error and where
            the attempts were recorded), or the endpoint failed.
        ConfigError: ``max_attempts`` < 1.
    """
    n = client.config.repair_attempts if max_attempts is None else max_attempts
    if n < 1:
        from geomanip.errors import ConfigError

        raise ConfigError(f"max_attempts must be >= 1, got {n}")
    out_dir = Path(run_dir) if run_dir is not None else None
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
    conversation = list(messages)
    attempts: list[Attempt] = []
    for number in range(1, n + 1):
        completion = client.complete(conversation, response_format=response_format)
        error: str | None = None
        value: T | None = None
        try:
            value = validate(completion.text)
        except GeomanipError as exc:
            error = str(exc) or type(exc).__name__
        attempt = Attempt(
            number=number,
            messages=shorten_images(conversation),
            answer=completion.text,
            error=error,
            key=completion.key,
            from_cache=completion.from_cache,
        )
        attempts.append(attempt)
        if out_dir is not None:
            _write(out_dir / f"{label}_attempt_{number}.json", attempt)
        if error is None:
            log.info("%s accepted on attempt %d of %d", label, number, n)
            return RepairResult(value=value, attempts=tuple(attempts))  # type: ignore[arg-type]
        log.warning("%s attempt %d of %d refused: %s", label, number, n, error)
        conversation = [
            *conversation,
            {"role": "assistant", "content": completion.text},
            follow_up_message(error),
        ]
    where = f"; the attempts are recorded in {out_dir}" if out_dir is not None else ""
    raise LLMError(
        f"no usable {label} after {n} attempt(s); the last error was: {attempts[-1].error}{where}"
    )


def shorten_images(messages: list[Message]) -> list[Message]:
    """A copy of the messages with each data URL replaced by its length and SHA-256."""
    out: list[Message] = []
    for m in messages:
        content = m.get("content")
        if isinstance(content, list):
            parts = []
            for part in content:
                url = part.get("image_url", {}).get("url") if isinstance(part, dict) else None
                if isinstance(url, str) and url.startswith("data:"):
                    digest = hashlib.sha256(url.encode("ascii")).hexdigest()
                    parts.append({"type": "image_url",
                                  "image_url": {"url": f"<data url, {len(url)} chars, sha256 {digest}>"}})
                else:
                    parts.append(part)
            out.append({**m, "content": parts})
        else:
            out.append(dict(m))
    return out


def _write(path: Path, attempt: Attempt) -> None:
    path.write_text(json.dumps(asdict(attempt), indent=1, ensure_ascii=False), encoding="utf-8")
