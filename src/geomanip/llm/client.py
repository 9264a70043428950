"""The chat client: one OpenAI-compatible endpoint, our own retries, and the cache.

:meth:`LLMClient.complete` sends a list of chat messages and returns the answer text. The
``openai`` package does the HTTP (with its own retries off, ``max_retries=0``); this module
retries timeouts, HTTP 5xx, 429 and malformed answers itself with exponential backoff —
wait ``min(backoff_max_s, backoff_s · 2^k)`` before retry ``k + 1`` — logging each one, and
turns every other failure into an :class:`~geomanip.errors.LLMError` that names the endpoint.

Every answer is written to the :class:`~geomanip.llm.cache.ResponseCache`; with
``replay=True`` the endpoint is never contacted and answers come from the cache alone.
"""

from __future__ import annotations

import copy
import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from geomanip.errors import LLMError
from geomanip.llm.cache import CachedAnswer, ResponseCache, request_key
from geomanip.llm.config import LLMConfig

log = logging.getLogger(__name__)

Message = dict[str, Any]
"""One chat message: ``{"role": "system" | "user" | "assistant", "content": str | list}``."""


@dataclass(frozen=True)
class Completion:
    """One answer.

    Attributes:
        text: the assistant message content, exactly as the endpoint sent it.
        key: the request's cache key (SHA-256 hex).
        from_cache: True when the answer came from the cache instead of the endpoint.
        tries: HTTP requests made for this answer (0 when cached).
        finish_reason: why the model stopped, if reported.
    """

    text: str
    key: str
    from_cache: bool
    tries: int
    finish_reason: str | None = None


class _Retryable(Exception):
    """Internal: a failure worth another try (timeout, 5xx, 429, malformed answer)."""


class LLMClient:
    """A client for one endpoint as configured by an :class:`LLMConfig`.

    Args:
        config: endpoint, model, sampling parameters, retries, cache and replay settings.
        cache: where answers are recorded; defaults to ``config.resolved_cache_dir``.
        sleep: the function that waits between retries (seconds); tests may pass a recorder.

    Raises:
        ConfigError: the API key variable is named but unset (not in replay mode).
    """

    def __init__(
        self,
        config: LLMConfig,
        cache: ResponseCache | None = None,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.config = config
        self.cache = cache if cache is not None else ResponseCache(config.resolved_cache_dir)
        self._sleep = sleep
        self._openai: Any = None
        if not config.replay:
            import openai

            self._openai = openai.OpenAI(
                base_url=config.base_url,
                api_key=config.api_key(),
                timeout=config.timeout_s,
                max_retries=0,
            )

    def params(self, response_format: dict[str, Any] | None = None) -> dict[str, Any]:
        """The sampling parameters of a request (part of its cache key)."""
        return {
            "temperature": self.config.temperature,
            "max_tokens": self.config.max_tokens,
            "response_format": response_format,
        }

    def key(self, messages: list[Message], response_format: dict[str, Any] | None = None) -> str:
        """The cache key of a request."""
        return request_key(self.config.model, _plain(messages), self.params(response_format))

    def complete(
        self, messages: list[Message], response_format: dict[str, Any] | None = None
    ) -> Completion:
        """Send ``messages`` and return the answer.

        Args:
            messages: chat messages; contents are strings or lists of text/image parts.
            response_format: e.g. ``{"type": "json_schema", "json_schema": {...}}``, or None.

        Raises:
            LLMError: the endpoint cannot be reached, refused the request (4xx), or kept
                failing after ``max_retries`` retries; in replay mode, a cache miss.
        """
        plain = _plain(messages)
        params = self.params(response_format)
        key = request_key(self.config.model, plain, params)
        if self.config.replay:
            hit = self.cache.require(key)
            log.info("replayed answer %s from %s", key[:12], self.cache.directory)
            return Completion(hit.text, key, True, 0, hit.finish_reason)
        if self.config.reuse_cache:
            found = self.cache.get(key)
            if found is not None:
                log.info("reused cached answer %s", key[:12])
                return Completion(found.text, key, True, 0, found.finish_reason)
        text, finish, model, tries = self._ask(plain, response_format)
        request = {"model": self.config.model, "messages": plain, "params": params,
                   "base_url": self.config.base_url}
        self.cache.put(key, request, CachedAnswer(key, text, finish, model))
        return Completion(text, key, False, tries, finish)

    def _ask(
        self, messages: list[Message], response_format: dict[str, Any] | None
    ) -> tuple[str, str | None, str | None, int]:
        url = self.config.chat_url
        last = ""
        for attempt in range(self.config.max_retries + 1):
            if attempt:
                wait = min(self.config.backoff_max_s, self.config.backoff_s * 2 ** (attempt - 1))
                log.warning(
                    "%s: %s; retry %d of %d in %.2f s",
                    url, last, attempt, self.config.max_retries, wait,
                )
                self._sleep(wait)
            try:
                text, finish, model = self._once(messages, response_format)
                return text, finish, model, attempt + 1
            except _Retryable as exc:
                last = str(exc)
        raise LLMError(
            f"the endpoint {url} kept failing ({last}) after {self.config.max_retries} retries;"
            " check that the server is healthy, or raise max_retries / timeout_s"
        )

    def _once(
        self, messages: list[Message], response_format: dict[str, Any] | None
    ) -> tuple[str, str | None, str | None]:
        import openai

        url = self.config.chat_url
        kwargs: dict[str, Any] = {
            "model": self.config.model,
            "messages": messages,
            "temperature": self.config.temperature,
            "max_tokens": self.config.max_tokens,
        }
        if response_format is not None:
            kwargs["response_format"] = response_format
        try:
            response = self._openai.chat.completions.create(**kwargs)
        except openai.APITimeoutError as exc:
            raise _Retryable(f"no answer within {self.config.timeout_s} s") from exc
        except openai.APIConnectionError as exc:
            cause = exc.__cause__ or exc
            raise LLMError(
                f"cannot reach the language-model endpoint {url}: {cause}; is the server"
                " running and is base_url (--endpoint) right?"
            ) from exc
        except openai.APIStatusError as exc:
            detail = _error_detail(exc)
            if exc.status_code >= 500 or exc.status_code == 429:
                raise _Retryable(f"HTTP {exc.status_code}: {detail}") from exc
            raise LLMError(
                f"the endpoint {url} refused the request with HTTP {exc.status_code}: {detail}"
                f" (model {self.config.model!r})"
            ) from exc
        except ValueError as exc:  # the body was not JSON
            raise _Retryable(f"malformed answer body ({exc})") from exc
        choices = getattr(response, "choices", None)
        if not choices:
            raise _Retryable("malformed answer: no choices")
        message = getattr(choices[0], "message", None)
        content = getattr(message, "content", None)
        if not isinstance(content, str):
            raise _Retryable("malformed answer: the first choice has no text content")
        finish = getattr(choices[0], "finish_reason", None)
        if finish == "length":
            log.warning("%s: the answer was cut at max_tokens=%d", url, self.config.max_tokens)
        return content, finish, getattr(response, "model", None)


def _plain(messages: list[Message]) -> list[Message]:
    """A JSON-clean deep copy of the messages (what is sent is what is keyed and stored)."""
    try:
        return list(json.loads(json.dumps(copy.deepcopy(messages))))
    except (TypeError, ValueError) as exc:
        raise LLMError(f"chat messages must be plain JSON values: {exc}") from exc


def _error_detail(exc: Any) -> str:
    body = getattr(exc, "body", None)
    if isinstance(body, dict):
        inner = body.get("error", body)
        if isinstance(inner, dict) and "message" in inner:
            return str(inner["message"])
        if "message" in body:
            return str(body["message"])
    return str(getattr(exc, "message", exc))
