"""``geomanip serve``: the embodied agent in the browser (the paper's five blocks).

    geomanip serve                                   # http://127.0.0.1:7860/, offline
    geomanip serve --port 8080 --runs runs/web
    geomanip serve --endpoint http://127.0.0.1:8000/v1 --model my-vlm --api-key-env ""
    geomanip serve --host 0.0.0.0                    # every interface (a warning is logged)
    geomanip serve --endpoint http://127.0.0.1:8000/v1 --model my-vlm --cost-mode auto

Without ``--endpoint`` (or ``--llm-config``) the page works offline: planning uses the program
library, edits are direct, failures go to the offline analyser; the chat, "ask the model" and
demonstration buttons say that they need a model. Each browser session writes its runs
under ``--runs`` (default runs/serve). Ctrl-C or SIGTERM stops the server and frees the port.

``--cost-mode {typed,auto,code}`` (default typed) says how the constraints of every session's
program become costs: typed, the typed compiler only (a description it cannot read is an
error at its line); auto, a constraint the typed compiler cannot read becomes cost code the
model writes, run in the sandbox and shown in block (iii) (such a constraint is a warning,
not an error); code, every constraint does. auto and code need ``--endpoint`` (or
``--llm-config``): without one the command stops at once with exit status 2.

Exit status 0 after a clean stop; 2 for a bad argument, a code mode without an endpoint, or
a port in use.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Any

from geomanip.errors import ConfigError
from geomanip.llm.config import LLMConfig, add_llm_arguments

log = logging.getLogger(__name__)

_MODEL_FLAGS = ("model", "api_key_env", "llm_timeout", "temperature", "max_tokens",
                "llm_retries", "structured_output", "repair_attempts", "cache_dir", "replay",
                "reuse_cache", "strict_program")


def register(subparsers: Any, bench_subparsers: Any) -> None:
    """Add the ``serve`` command."""
    from geomanip.web.server import (
        COST_MODES,
        DEFAULT_MAX_UPLOAD_MB,
        DEFAULT_PORT,
        DEFAULT_RUNS,
        LOOPBACK,
    )

    p = subparsers.add_parser(
        "serve", help="the embodied agent as a web page (Gradio), on 127.0.0.1 by default",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("--host", default=LOOPBACK,
                   help=f"address to bind (default {LOOPBACK}: this machine only; 0.0.0.0: "
                        "every interface)")
    p.add_argument("--port", type=int, default=DEFAULT_PORT,
                   help=f"TCP port (default {DEFAULT_PORT}; 0: any free port)")
    p.add_argument("--runs", default=str(DEFAULT_RUNS), metavar="DIR",
                   help=f"where each browser session's runs go (default {DEFAULT_RUNS})")
    p.add_argument("--max-sessions", type=int, default=8, metavar="N",
                   help="browser sessions open at once (default 8; each builds its own "
                        "simulator: about 0.2 GB for MetaWorld, 2 GB for LIBERO)")
    p.add_argument("--max-upload-mb", type=float, default=DEFAULT_MAX_UPLOAD_MB, metavar="MB",
                   help=f"largest uploaded file (default {DEFAULT_MAX_UPLOAD_MB:g} MB)")
    p.add_argument("--cost-mode", choices=COST_MODES, default="typed",
                   help="how constraints become costs: typed (default): the typed compiler "
                        "only; auto: a constraint the typed compiler cannot read becomes "
                        "model-written cost code, run in the sandbox; code: every constraint "
                        "does (auto and code need --endpoint)")
    add_llm_arguments(p)
    p.set_defaults(func=run)


def llm_from_args(args: argparse.Namespace) -> LLMConfig | None:
    """The model endpoint the flags name, or ``None`` (offline) when neither ``--endpoint``
    nor ``--llm-config`` is given.

    Raises:
        ConfigError: model flags without an endpoint (they would silently do nothing).
    """
    if getattr(args, "endpoint", None) is None and getattr(args, "llm_config", None) is None:
        given = [f"--{f.replace('_', '-')}" for f in _MODEL_FLAGS
                 if getattr(args, f, None) is not None]
        if given:
            raise ConfigError(f"{', '.join(given)} given without --endpoint URL (or "
                              "--llm-config FILE); name the model endpoint, or drop them to "
                              "serve offline")
        return None
    return LLMConfig.from_args(args)


def cost_mode_from_args(args: argparse.Namespace) -> str:
    """``--cost-mode`` (default typed).

    Raises:
        ConfigError: auto or code without ``--endpoint`` / ``--llm-config`` (checked before
            the server starts).
    """
    mode = str(getattr(args, "cost_mode", None) or "typed")
    if mode != "typed" and getattr(args, "endpoint", None) is None \
            and getattr(args, "llm_config", None) is None:
        raise ConfigError(f"--cost-mode {mode} asks the model to write cost code, so it needs "
                          "a model endpoint: add --endpoint URL --model NAME (or --llm-config "
                          "FILE), or use --cost-mode typed to serve offline")
    return mode


def run(args: argparse.Namespace) -> int:
    """Serve until Ctrl-C or SIGTERM."""
    from geomanip.web.server import ServerConfig, ServerHandle, serve_forever

    config = ServerConfig(host=args.host, port=args.port, runs_root=Path(args.runs),
                          llm=llm_from_args(args), max_upload_mb=args.max_upload_mb,
                          max_sessions=args.max_sessions,
                          cost_mode=cost_mode_from_args(args))

    def announce(handle: ServerHandle) -> None:
        model = f"model {config.llm.model} at {config.llm.base_url}" if config.llm else \
            "offline (no model endpoint)"
        print(f"geomanip agent at {handle.url} ({model}, cost mode {config.cost_mode}); "
              "Ctrl-C to stop", flush=True)

    return serve_forever(config, announce)
