"""A process that built a MetaWorld and then a LIBERO environment exits without an EGL
traceback: the cached environments are closed before any EGL display is terminated
(mujoco and robosuite each register ``eglTerminate`` at exit when they open a display)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.slow, pytest.mark.timeout(180)]

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = """
from geomanip.execution.episode import EpisodeConfig, cached_env
from geomanip.execution.libero_episode import LiberoEpisodeConfig, cached_libero_env
cached_env(EpisodeConfig(task="button-press", seed=0))
cached_libero_env(LiberoEpisodeConfig(task="libero_goal/1", init=0))
print("built both")
"""


def test_exit_after_metaworld_then_libero_prints_no_gl_traceback() -> None:
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    out = subprocess.run([sys.executable, "-c", SCRIPT], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=170)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "built both" in out.stdout
    assert "EGLError" not in out.stderr and "Exception ignored" not in out.stderr, out.stderr[-2000:]
