"""Parsing a worker's reply header with hard limits: the parent trusts nothing it receives.

A reply header is a small JSON object (see :mod:`geomanip.sandbox.process`). A hostile worker
may send anything, so before and after ``json.loads`` the text is held to limits that keep
the parent's memory and time bounded:

* **size before parsing**: at most the ``max_bytes`` the caller allows for this request
  (a batch of B costs needs about 25·B bytes), refused before it is read;
* **structure before parsing**: at most :data:`MAX_CONTAINERS` objects/arrays in all and
  nesting depth :data:`MAX_DEPTH`, counted on the text with its strings blanked, so a reply of
  millions of ``{}`` is refused without building one of them;
* **numbers**: integers of at most :data:`MAX_INT_DIGITS` digits (a 4000-digit integer never
  becomes a Python int), floats finite (``1e999`` and ``NaN``/``Infinity`` refused);
* **shape after parsing**: an object whose keys are among :data:`FIELDS`, each of its type
  (``values`` numbers only, ``functions`` strings only, ``directive`` a flat object of strings),
  at most ``max_items`` elements in any array.

Every violation is a :class:`ReplyError` (a :class:`~geomanip.errors.SandboxError`).
"""

from __future__ import annotations

import json
import math
import re
from typing import Any

from geomanip.errors import SandboxError

MAX_CONTAINERS = 8
"""Most JSON objects and arrays in one reply (the richest reply has 3)."""
MAX_DEPTH = 3
"""Deepest nesting of objects/arrays (``{"directive": {...}}`` is 2)."""
MAX_INT_DIGITS = 20
"""Longest integer literal accepted (int64 has 19 digits)."""
MAX_STRING = 4096
"""Longest string field kept (an error message is cut to this)."""

_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"', re.DOTALL)
_BRACKET = re.compile(rb"[\[\]{}]")


class ReplyError(SandboxError):
    """A worker's reply broke the protocol's limits."""


def _parse_int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise ReplyError(f"an integer of {len(text)} digits (at most {MAX_INT_DIGITS})")
    return int(text)


def _parse_float(text: str) -> float:
    if len(text) > 64:
        raise ReplyError(f"a number literal of {len(text)} characters")
    value = float(text)
    if not math.isfinite(value):
        raise ReplyError(f"a non-finite number {text[:30]}")
    return value


def _reject_constant(name: str) -> float:
    raise ReplyError(f"the non-finite constant {name}")


def _check_structure(raw: bytes) -> None:
    skeleton = _STRING.sub(b'""', raw)
    depth = count = 0
    for m in _BRACKET.finditer(skeleton):
        if m.group() in (b"{", b"["):
            count += 1
            depth += 1
            if count > MAX_CONTAINERS:
                raise ReplyError(f"more than {MAX_CONTAINERS} objects or arrays")
            if depth > MAX_DEPTH:
                raise ReplyError(f"nesting deeper than {MAX_DEPTH}")
        else:
            depth -= 1


def _number(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _list_of(v: object, ok: Any, max_items: int, what: str) -> None:
    if not isinstance(v, list):
        raise ReplyError(f"'{what}' is {type(v).__name__}, not a list")
    if len(v) > max_items:
        raise ReplyError(f"'{what}' has {len(v)} elements (at most {max_items})")
    if not all(ok(x) for x in v):
        raise ReplyError(f"'{what}' holds an element of the wrong type")


def _check_fields(reply: object, max_items: int) -> dict[str, Any]:
    if not isinstance(reply, dict):
        raise ReplyError(f"the reply is {type(reply).__name__}, not an object")
    unknown = sorted(set(reply) - set(FIELDS))
    if unknown:
        raise ReplyError(f"unknown fields {unknown[:5]}; expected some of {sorted(FIELDS)}")
    if not isinstance(reply.get("ok"), bool):
        raise ReplyError("no boolean 'ok' field")
    for key, value in reply.items():
        if key == "error":
            if not isinstance(value, str):
                raise ReplyError("'error' is not a string")
            reply[key] = value[:MAX_STRING]
        elif key == "values":
            _list_of(value, _number, max_items, key)
        elif key == "payload":
            _list_of(value, lambda x: isinstance(x, int) and not isinstance(x, bool) and x >= 0,
                     max_items, key)
        elif key == "functions":
            _list_of(value, lambda x: isinstance(x, str) and len(x) <= 256, max_items, key)
        elif key == "nbytes":
            if not isinstance(value, int) or isinstance(value, bool):
                raise ReplyError("'nbytes' is not an integer")
        elif key == "directive" and value is not None:
            if not isinstance(value, dict) or set(value) - {"kind", "part"}:
                raise ReplyError("'directive' is not an object of kind and part")
            if not all(v is None or (isinstance(v, str) and len(v) <= 1000) for v in value.values()):
                raise ReplyError("'directive' holds something other than short strings")
    return reply


FIELDS: tuple[str, ...] = ("ok", "error", "values", "payload", "functions", "nbytes", "directive")
"""The fields a reply header may have."""


def parse_reply(raw: bytes, *, max_items: int) -> dict[str, Any]:
    """The reply header ``raw`` (already held to its byte limit), parsed and checked.

    Args:
        raw: the header's bytes.
        max_items: most elements allowed in any array of the reply.

    Raises:
        ReplyError: the text is not JSON, or breaks a limit of this module.
    """
    _check_structure(raw)
    try:
        reply = json.loads(
            raw.decode("utf-8"), parse_int=_parse_int, parse_float=_parse_float,
            parse_constant=_reject_constant,
        )
    except ReplyError:
        raise
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise ReplyError(f"not JSON: {type(exc).__name__}: {str(exc)[:200]}") from None
    return _check_fields(reply, max_items)
