"""Configuration of an OpenAI-compatible chat endpoint.

An :class:`LLMConfig` names the endpoint (``base_url``), the model, and the *name* of the
environment variable that holds the API key; the key itself never appears in a config file,
on the command line or in a log. Values come from a TOML file (read with :mod:`tomllib`),
either at top level or under an ``[llm]`` table, and command-line flags override them::

    [llm]
    base_url = "http://127.0.0.1:8000/v1"
    model = "Qwen2-VL-7B-Instruct"
    api_key_env = ""          # empty: the endpoint needs no key (a dummy one is sent)
    timeout_s = 120
    structured_output = false

Units: every duration is in seconds (``_s``).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from geomanip.errors import ConfigError

DUMMY_API_KEY = "not-needed"
"""The key sent when ``api_key_env`` is empty (local servers ignore it; the client needs one)."""

DEFAULT_CACHE_DIR = Path("~/.cache/geomanip/llm")
"""Where requests and responses are cached when no cache directory is configured."""


@dataclass(frozen=True)
class LLMConfig:
    """Everything needed to talk to one OpenAI-compatible chat-completions endpoint.

    Attributes:
        base_url: the endpoint's API root, e.g. ``"http://127.0.0.1:8000/v1"``; the client
            posts to ``{base_url}/chat/completions``.
        model: the model name the endpoint serves.
        api_key_env: the NAME of the environment variable holding the key; ``""`` means the
            endpoint needs no key and a dummy one is sent.
        timeout_s: seconds to wait for one HTTP answer before it counts as a timeout.
        temperature: sampling temperature, in [0, 2].
        max_tokens: the most tokens the model may write per answer (> 0).
        max_retries: how many times a timed-out or 5xx request is retried (>= 0).
        backoff_s: the wait before the first retry; it doubles on each further retry.
        backoff_max_s: the longest wait between two retries.
        structured_output: ask for JSON that follows the program schema
            (``response_format = {"type": "json_schema", ...}``) instead of the text format.
        repair_attempts: how many answers the repair loop asks for in all (>= 1).
        video_frames: how many evenly spaced frames stand for a video (>= 1).
        cache_dir: where every request and answer is stored; ``None`` means
            :data:`DEFAULT_CACHE_DIR`.
        replay: answer only from the cache, never contacting the endpoint; a request that
            is not cached is an error.
        reuse_cache: outside replay, serve a cached answer instead of asking again.
        strict_program: refuse a program whose last allowed answer still has a constraint
            the typed compiler cannot read or a flow no predicate decides, instead of
            accepting it with those left out (``geomanip.planning.llm_planner``).
    """

    base_url: str = "https://api.openai.com/v1"
    model: str = "gpt-4o"
    api_key_env: str = "OPENAI_API_KEY"
    timeout_s: float = 60.0
    temperature: float = 0.0
    max_tokens: int = 4096
    max_retries: int = 3
    backoff_s: float = 1.0
    backoff_max_s: float = 30.0
    structured_output: bool = False
    repair_attempts: int = 3
    video_frames: int = 8
    cache_dir: Path | None = None
    replay: bool = False
    reuse_cache: bool = False
    strict_program: bool = False

    def __post_init__(self) -> None:
        _check_type(self)
        if not self.base_url.startswith(("http://", "https://")):
            raise ConfigError(
                f"base_url must start with http:// or https://, got {self.base_url!r}"
            )
        if not self.model.strip():
            raise ConfigError("model must be a non-empty model name")
        if self.api_key_env and not self.api_key_env.replace("_", "").isalnum():
            raise ConfigError(
                f"api_key_env must be the NAME of an environment variable (letters, digits,"
                f" underscores) or empty, got {self.api_key_env!r}; never put the key itself here"
            )
        _check_range("timeout_s", self.timeout_s, low=0.0, low_open=True)
        _check_range("temperature", self.temperature, low=0.0, high=2.0)
        _check_range("max_tokens", self.max_tokens, low=1)
        _check_range("max_retries", self.max_retries, low=0)
        _check_range("backoff_s", self.backoff_s, low=0.0)
        _check_range("backoff_max_s", self.backoff_max_s, low=0.0)
        _check_range("repair_attempts", self.repair_attempts, low=1)
        _check_range("video_frames", self.video_frames, low=1)

    @property
    def chat_url(self) -> str:
        """The full URL requests go to, for messages about the endpoint."""
        return self.base_url.rstrip("/") + "/chat/completions"

    @property
    def resolved_cache_dir(self) -> Path:
        """The cache directory, with ``~`` expanded."""
        return (self.cache_dir or DEFAULT_CACHE_DIR).expanduser()

    def api_key(self) -> str:
        """The API key, read from the environment variable ``api_key_env`` now.

        Raises:
            ConfigError: the variable is named but not set (or empty).
        """
        if not self.api_key_env:
            return DUMMY_API_KEY
        value = os.environ.get(self.api_key_env, "")
        if not value:
            raise ConfigError(
                f"the environment variable {self.api_key_env} (api_key_env) holds no API key;"
                f" set it, name another variable with --api-key-env, or pass --api-key-env ''"
                f" for an endpoint that needs no key"
            )
        return value

    def replace(self, **changes: Any) -> LLMConfig:
        """A copy with some fields changed (validated again)."""
        return from_mapping({**self.as_dict(), **changes})

    def as_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (``cache_dir`` stays a Path or None)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_toml(cls, path: str | Path) -> LLMConfig:
        """Read a config file: top-level keys, or the keys of its ``[llm]`` table."""
        return from_mapping(read_toml(path))

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> LLMConfig:
        """The config a command line asks for: ``--llm-config`` file, then flag overrides.

        Expects the attributes :func:`add_llm_arguments` adds; a flag left at ``None`` keeps
        the file's (or the default) value.
        """
        base: dict[str, Any] = {}
        config_path = getattr(args, "llm_config", None)
        if config_path is not None:
            base = read_toml(config_path)
        for flag_dest, field_name in _FLAG_FIELDS.items():
            value = getattr(args, flag_dest, None)
            if value is not None:
                base[field_name] = value
        return from_mapping(base)


FIELD_NAMES: tuple[str, ...] = tuple(f.name for f in fields(LLMConfig))
"""Every configurable key, in declaration order."""

_FLAG_FIELDS: dict[str, str] = {
    "endpoint": "base_url",
    "model": "model",
    "api_key_env": "api_key_env",
    "llm_timeout": "timeout_s",
    "temperature": "temperature",
    "max_tokens": "max_tokens",
    "llm_retries": "max_retries",
    "structured_output": "structured_output",
    "repair_attempts": "repair_attempts",
    "cache_dir": "cache_dir",
    "replay": "replay",
    "reuse_cache": "reuse_cache",
    "strict_program": "strict_program",
}


def read_toml(path: str | Path) -> dict[str, Any]:
    """The LLM keys of a TOML file (its ``[llm]`` table if it has one)."""
    p = Path(path).expanduser()
    try:
        with p.open("rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"LLM config file {p} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"LLM config file {p} is not valid TOML: {exc}") from None
    table = data.get("llm", data)
    if not isinstance(table, dict):
        raise ConfigError(f"[llm] in {p} must be a table of keys, got {type(table).__name__}")
    return dict(table)


def from_mapping(values: Mapping[str, Any]) -> LLMConfig:
    """Build and validate a config from plain values (a TOML table, a dict).

    Raises:
        ConfigError: an unknown key (the message lists the valid keys) or a bad value (the
            message names the field).
    """
    unknown = sorted(set(values) - set(FIELD_NAMES))
    if unknown:
        raise ConfigError(
            f"unknown LLM config key(s) {', '.join(unknown)}; valid keys are {', '.join(FIELD_NAMES)}"
        )
    clean = dict(values)
    if clean.get("cache_dir") is not None and not isinstance(clean["cache_dir"], Path):
        if not isinstance(clean["cache_dir"], str):
            raise ConfigError(
                f"cache_dir must be a path string, got {type(clean['cache_dir']).__name__}"
            )
        clean["cache_dir"] = Path(clean["cache_dir"]) if clean["cache_dir"] else None
    for name in ("timeout_s", "temperature", "backoff_s", "backoff_max_s"):
        # TOML and argparse may give ints for float fields; that is not an error.
        if isinstance(clean.get(name), int) and not isinstance(clean.get(name), bool):
            clean[name] = float(clean[name])
    return LLMConfig(**clean)


def _check_type(config: LLMConfig) -> None:
    expected: dict[str, tuple[type, ...]] = {
        "base_url": (str,),
        "model": (str,),
        "api_key_env": (str,),
        "timeout_s": (float, int),
        "temperature": (float, int),
        "max_tokens": (int,),
        "max_retries": (int,),
        "backoff_s": (float, int),
        "backoff_max_s": (float, int),
        "structured_output": (bool,),
        "repair_attempts": (int,),
        "video_frames": (int,),
        "cache_dir": (Path, type(None)),
        "replay": (bool,),
        "reuse_cache": (bool,),
        "strict_program": (bool,),
    }
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        kinds = expected[f.name]
        is_bool = isinstance(value, bool)
        if not isinstance(value, kinds) or (is_bool and bool not in kinds):
            names = " or ".join(k.__name__ for k in kinds)
            raise ConfigError(f"{f.name} must be {names}, got {value!r}")


def _check_range(
    name: str,
    value: float,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
) -> None:
    if not math.isfinite(value):
        raise ConfigError(f"{name} must be finite, got {value!r}")
    if low is not None and (value <= low if low_open else value < low):
        bound = f"> {low}" if low_open else f">= {low}"
        raise ConfigError(f"{name} must be {bound}, got {value!r}")
    if high is not None and value > high:
        raise ConfigError(f"{name} must be <= {high}, got {value!r}")


def add_llm_arguments(
    parser: argparse.ArgumentParser,
    config_flags: tuple[str, ...] = ("--llm-config", "--config"),
) -> None:
    """Add the flags that override an :class:`LLMConfig` (read back by ``from_args``).

    Every flag defaults to ``None`` ("keep the config file's value"). ``config_flags`` are
    the spellings of the config-file flag; a command with its own ``--config`` passes
    ``("--llm-config",)``.
    """
    g = parser.add_argument_group("language model endpoint")
    g.add_argument(*config_flags, dest="llm_config", metavar="FILE",
                   help="TOML file with the endpoint settings (top level or an [llm] table)")
    g.add_argument("--endpoint", metavar="URL",
                   help="base URL of an OpenAI-compatible API, e.g. http://127.0.0.1:8000/v1")
    g.add_argument("--model", metavar="NAME", help="model name the endpoint serves")
    g.add_argument("--api-key-env", metavar="NAME",
                   help="name of the environment variable holding the API key ('' for none)")
    g.add_argument("--llm-timeout", type=float, metavar="SECONDS",
                   help="seconds to wait for one answer")
    g.add_argument("--temperature", type=float, help="sampling temperature")
    g.add_argument("--max-tokens", type=int, help="most tokens per answer")
    g.add_argument("--llm-retries", type=int, metavar="N",
                   help="retries on timeouts and server errors")
    g.add_argument("--structured-output", action=argparse.BooleanOptionalAction, default=None,
                   help="ask for JSON following the program schema")
    g.add_argument("--repair-attempts", type=int, metavar="N",
                   help="answers to ask for in all when an answer cannot be used")
    g.add_argument("--cache-dir", metavar="DIR", help="directory of cached requests and answers")
    g.add_argument("--replay", action="store_true", default=None,
                   help="answer from the cache only, offline")
    g.add_argument("--reuse-cache", action="store_true", default=None,
                   help="serve cached answers instead of asking the endpoint again")
    g.add_argument("--strict-program", action="store_true", default=None,
                   help="refuse a program whose last allowed answer still has a constraint the "
                        "typed compiler cannot read or an undecidable flow (default: accept it "
                        "with those left out, recorded as program.dropped)")
