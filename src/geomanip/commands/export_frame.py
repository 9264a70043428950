"""``geomanip export-frame``: write a simulated scene's first observation as RGB-D upload files.

    geomanip export-frame metaworld:basketball --seed 0 --camera corner --out frames/bb0
    geomanip export-frame libero:libero_goal/1 --init 0 --out frames/goal1

Writes ``rgb.png``, ``depth.npy``, ``depth.png``, ``segmentation.png``, ``labels.txt``,
``labels.json``, ``intrinsics.txt`` and ``extrinsics.json`` into ``--out`` (the formats:
:mod:`geomanip.agent.frame_export`), which the web agent's "upload an RGB-D frame" reads back.
Prints one path a line. Exit status 0; 2 for a bad target, seed, init or camera (the messages
of ``geomanip run``).
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Any

from geomanip.errors import ConfigError

log = logging.getLogger(__name__)


def register(subparsers: Any, bench_subparsers: Any) -> None:
    """Add the ``export-frame`` command."""
    from geomanip.commands.run import LIBERO_CAMERAS, PERCEPTION_CAMERAS

    p = subparsers.add_parser(
        "export-frame", help="write a scene's observation as the files of an RGB-D upload",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("target", help="<suite>:<task>, e.g. metaworld:basketball or "
                   "libero:libero_goal/1")
    p.add_argument("--seed", type=int, default=0, help="MetaWorld layout seed (default 0)")
    p.add_argument("--init", type=int, default=None,
                   help="LIBERO init state (default 0)")
    p.add_argument("--camera", default=None,
                   help=f"the camera: {', '.join(PERCEPTION_CAMERAS)} (default corner); "
                        f"LIBERO: {', '.join(LIBERO_CAMERAS)} (default agentview)")
    p.add_argument("--out", required=True, metavar="DIR", help="directory for the files")
    p.set_defaults(func=run)


def scene_spec(args: argparse.Namespace) -> Any:
    """The :class:`~geomanip.agent.scene.SceneSpec` the arguments name.

    Raises:
        ConfigError: a bad target (``geomanip run``'s messages), ``--init`` for MetaWorld.
    """
    from geomanip.agent.scene import SceneSpec
    from geomanip.commands.run import parse_target

    suite, task = parse_target(args.target)
    if suite == "libero":
        init = 0 if args.init is None else int(args.init)
        return SceneSpec("libero", task, init, args.camera or "")
    if args.init is not None:
        raise ConfigError("--init is the LIBERO init state; a MetaWorld layout is --seed S")
    return SceneSpec("metaworld", task, int(args.seed), args.camera or "")


def run(args: argparse.Namespace) -> int:
    """Load the scene, export its observation, print the paths; exit status 0."""
    from geomanip.agent.frame_export import export_frame
    from geomanip.agent.scene import load_scene

    spec = scene_spec(args)
    scene = load_scene(spec)
    try:
        files = export_frame(scene, Path(args.out))
    finally:
        scene.close()
    print(f"{spec.kind}:{scene.spec.task} seed {scene.spec.seed} camera {scene.spec.camera} → "
          f"{args.out}")
    for path in files.all():
        print(path)
    return 0


__all__ = ["register", "run", "scene_spec"]
