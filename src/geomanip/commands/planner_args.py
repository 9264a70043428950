"""Command-line flags that choose an episode's planner: ``--planner {library,llm}`` + endpoint.

    geomanip run metaworld:button-press-topdown --out runs/bpt --planner llm \\
        --endpoint http://127.0.0.1:8000/v1 --model Qwen2-VL-7B-Instruct --api-key-env ''
    geomanip run metaworld:button-press-topdown --out runs/bpt --planner llm \\
        --model Qwen2-VL-7B-Instruct --replay --cache-dir runs/llm-cache   # offline

``--planner library`` (the default) runs the built-in program; ``--planner llm`` asks the
model once per episode with the task text and the camera image. The endpoint flags are those
of :func:`geomanip.llm.config.add_llm_arguments` (``--llm-config FILE``, ``--endpoint``,
``--model``, ``--api-key-env``, ``--llm-timeout``, ``--temperature``, ``--max-tokens``,
``--llm-retries``, ``--structured-output``, ``--repair-attempts``, ``--cache-dir``,
``--replay``, ``--reuse-cache``, ``--strict-program``); a value in the ``--llm-config`` file
counts as given.

``--strict-program``: when the last allowed answer still has a constraint the typed compiler
cannot read or a flow no predicate decides, refuse it (the run records the error) instead of
running it with those left out (``program.dropped`` in result.json).

``--cost-mode {typed,auto,code}`` (default typed) says how constraints become costs: typed
mode uses only the typed compiler (a program whose descriptions it cannot read goes back to
the model for repair); auto mode accepts such a program and asks the same endpoint for
Python cost code for each constraint the typed compiler rejects; code mode asks for code for
every constraint. auto and code need ``--planner llm``.

``--unsafe-no-jail`` runs model-written code (cost code, mask code) without the sandbox's
kernel jail (:mod:`geomanip.sandbox.jail`): for machines where bubblewrap or seccomp cannot be
set up, by people who accept that code beating the static check can reach their files.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from geomanip.errors import ConfigError
from geomanip.llm.config import LLMConfig, add_llm_arguments, read_toml
from geomanip.planning.planner import (
    COST_MODES,
    PLANNER_NAMES,
    Planner,
    PlannerSpec,
    check_cost_mode,
    make_planner,
)

DEFAULT_PLANNER = "library"
DEFAULT_COST_MODE = "typed"

_LLM_FLAG_DESTS: dict[str, str] = {
    "llm_config": "--llm-config",
    "endpoint": "--endpoint",
    "model": "--model",
    "api_key_env": "--api-key-env",
    "llm_timeout": "--llm-timeout",
    "temperature": "--temperature",
    "max_tokens": "--max-tokens",
    "llm_retries": "--llm-retries",
    "structured_output": "--structured-output",
    "repair_attempts": "--repair-attempts",
    "cache_dir": "--cache-dir",
    "replay": "--replay",
    "reuse_cache": "--reuse-cache",
    "strict_program": "--strict-program",
}
"""argparse destination → flag, for every endpoint flag (to name them in messages)."""


def add_planner_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--planner`` and the endpoint flags (``--llm-config FILE`` is the config file's
    flag, so a command keeps its own ``--config``)."""
    parser.add_argument(
        "--planner", choices=PLANNER_NAMES, default=DEFAULT_PLANNER,
        help="where the program comes from: the built-in library, or a language model asked "
             "once per episode with the task text and the camera image (default library)",
    )
    add_llm_arguments(parser, config_flags=("--llm-config",))
    parser.add_argument(
        "--cost-mode", choices=COST_MODES, default=None,
        help="how constraints become costs: typed (the default) only the typed compiler; auto "
             "model-written cost code for each constraint the typed compiler cannot read; code "
             "cost code for every constraint (auto and code need --planner llm)",
    )
    parser.add_argument(
        "--unsafe-no-jail", action="store_true", default=False,
        help="UNSAFE: run model-written code without the sandbox's kernel jail (namespaces, "
             "unprivileged uid, seccomp); only the static check and resource limits remain",
    )


def cost_mode_from_args(args: argparse.Namespace) -> str:
    """``--cost-mode`` (default typed), checked against ``--planner``.

    Raises:
        ConfigError: an unknown mode, or auto / code without ``--planner llm``.
    """
    mode = getattr(args, "cost_mode", None) or DEFAULT_COST_MODE
    planner = getattr(args, "planner", DEFAULT_PLANNER) or DEFAULT_PLANNER
    try:
        check_cost_mode(mode, planner)
    except ConfigError as exc:
        if mode in COST_MODES:
            raise ConfigError(
                f"--cost-mode {mode} asks the model for cost code, so it needs --planner llm "
                "(with --endpoint and --model); or drop --cost-mode"
            ) from exc
        raise
    return mode


def _given_llm_flags(args: argparse.Namespace) -> list[str]:
    return [flag for dest, flag in _LLM_FLAG_DESTS.items() if getattr(args, dest, None) is not None]


def llm_config_from_args(args: argparse.Namespace) -> LLMConfig:
    """The endpoint config of ``--planner llm``, checked for what a planner needs.

    An endpoint (``--endpoint`` or ``base_url`` in the file) and a model (``--model`` or
    ``model``) must be given explicitly — the built-in defaults name a hosted service, never
    used by accident; with ``--replay`` the endpoint is not contacted and only the model (part
    of every cache key) is needed.

    Raises:
        ConfigError: a missing flag (named), or a bad value.
    """
    file_values: dict[str, Any] = {}
    if getattr(args, "llm_config", None) is not None:
        file_values = read_toml(args.llm_config)
    replay = bool(getattr(args, "replay", None) or file_values.get("replay", False))
    missing: list[tuple[str, str]] = []
    if getattr(args, "endpoint", None) is None and "base_url" not in file_values and not replay:
        missing.append(("--endpoint URL", "base_url"))
    if getattr(args, "model", None) is None and "model" not in file_values:
        missing.append(("--model NAME", "model"))
    if missing:
        flags = " and ".join(flag for flag, _ in missing)
        keys = " and ".join(key for _, key in missing)
        hint = "" if replay else "; with --replay (answers from the cache) no endpoint is needed"
        raise ConfigError(
            f"--planner llm needs {flags} (or an --llm-config FILE setting {keys}){hint}"
        )
    return LLMConfig.from_args(args)


def planner_spec_from_args(args: argparse.Namespace, run_dir: str | Path | None = None) -> PlannerSpec:
    """The planner the command line asks for, as plain values (picklable for workers).

    Raises:
        ConfigError: an unknown planner (valid ones listed); ``--planner llm`` without an
            endpoint or model (the missing flag named); endpoint flags with
            ``--planner library`` (they would be silently ignored); ``--cost-mode auto|code``
            without ``--planner llm``.
    """
    name = getattr(args, "planner", DEFAULT_PLANNER) or DEFAULT_PLANNER
    if name not in PLANNER_NAMES:
        raise ConfigError(f"unknown planner {name!r}; valid planners: {', '.join(PLANNER_NAMES)}")
    cost_mode = cost_mode_from_args(args)
    if getattr(args, "unsafe_no_jail", False):
        from geomanip.sandbox.jail import allow_unjailed_workers

        allow_unjailed_workers()
    if name == "library":
        given = _given_llm_flags(args)
        if given:
            raise ConfigError(
                f"{', '.join(given)} only apply to --planner llm; add --planner llm or drop them"
            )
        return PlannerSpec("library")
    return PlannerSpec("llm", llm_config_from_args(args),
                       str(run_dir) if run_dir is not None else None, cost_mode)


def planner_from_args(args: argparse.Namespace, run_dir: str | Path | None = None) -> Planner:
    """The planner the command line asks for (:func:`planner_spec_from_args`, built).

    Args:
        args: parsed flags of :func:`add_planner_arguments`.
        run_dir: where an LLM planner records its attempts, e.g. ``<out>/llm``.
    """
    spec = planner_spec_from_args(args, run_dir)
    return make_planner(spec.name, spec.llm, spec.run_dir, spec.cost_mode)
