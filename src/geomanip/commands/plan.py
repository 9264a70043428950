"""``geomanip plan "<task>" --image FILE``: ask a language model for a constraint program.

Prints the program the model wrote, in the canonical text form, to standard output. Every
attempt is recorded under the run directory and every request/answer in the cache, so
``--replay`` reproduces the run offline::

    geomanip plan "put the basketball into the hoop" --image scene.png \\
        --endpoint http://127.0.0.1:8000/v1 --model my-vlm --api-key-env ""
    geomanip plan "put the basketball into the hoop" --image scene.png --replay
"""

from __future__ import annotations

import argparse
import logging
import tempfile
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from geomanip.errors import ConfigError
from geomanip.llm.config import LLMConfig, add_llm_arguments

log = logging.getLogger(__name__)


def read_image(path: str | Path) -> NDArray[np.uint8]:
    """An image file as RGB (H, W, 3) uint8."""
    p = Path(path)
    bgr = cv2.imread(str(p), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ConfigError(f"--image {p}: not a readable image file (PNG, JPEG, ...)")
    return np.asarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), dtype=np.uint8)


def register(subparsers: Any, bench_subparsers: Any) -> None:
    """Add the ``plan`` command."""
    p = subparsers.add_parser(
        "plan", help="ask a language model for the constraint program of a task",
        description="Ask a language model for the constraint program of a task and print it.",
    )
    p.add_argument("task", help='the task in words, e.g. "put the basketball into the hoop"')
    p.add_argument("--image", metavar="FILE", help="the current scene (RGB image file)")
    p.add_argument("--video", metavar="FILE", help="a video of the scene (frames are sampled)")
    p.add_argument("--run-dir", metavar="DIR",
                   help="where attempts are recorded (default: a new temporary directory)")
    p.add_argument("--json", action="store_true", help="print the program's JSON form instead")
    p.add_argument("--raw", action="store_true", help="print the model's accepted answer verbatim")
    add_llm_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Plan the task and print the program; returns the exit status."""
    from geomanip.llm.client import LLMClient
    from geomanip.planning.llm_planner import LLMPlanner

    config = LLMConfig.from_args(args)
    image = read_image(args.image) if args.image else None
    run_dir = Path(args.run_dir) if args.run_dir else Path(tempfile.mkdtemp(prefix="geomanip-plan-"))
    planner = LLMPlanner(LLMClient(config), run_dir=run_dir)
    result = planner.plan(args.task, image, video=args.video)
    log.info("accepted after %d attempt(s); records in %s", len(result.attempts), run_dir)
    if args.raw:
        print(result.answer)
    elif args.json:
        print(_json_text(result.program))
    else:
        from geomanip.program.text import print_program

        print(print_program(result.program), end="")
    return 0


def _json_text(program: Any) -> str:
    from geomanip.program.jsonform import to_json_text

    return to_json_text(program).rstrip("\n")
