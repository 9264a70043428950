"""One LIBERO episode: the same episode loop as MetaWorld's
(:func:`~geomanip.execution.episode.run_metaworld_episode`), with the LIBERO adapter, its
scene vocabulary and the task's library program ``programs/libero/<suite>/<NN_words>.txt``.

The executor is the one :class:`~geomanip.execution.executor.StageExecutor`; the adapter
declares the robot (6-DoF, its reach and shoulder, :meth:`LiberoEnv.executor_settings`).
Success is LIBERO's own check, read after every step (scoring only).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from geomanip.errors import ConfigError
from geomanip.execution.episode import EpisodeConfig, EpisodeResult, run_metaworld_episode
from geomanip.program.ir import TaskProgram

DEFAULT_CAMERA = "agentview"
DEFAULT_IMAGE_SIZE = (256, 256)


@dataclass(frozen=True)
class LiberoEpisodeConfig:
    """One LIBERO episode.

    Attributes:
        task: ``"<suite>/<task number or words>"`` (e.g. ``"libero_goal/7"``).
        init: the benchmark's init state number (0-based).
        camera: the one camera perceived through.
        max_replans: replans allowed.
        image_size: (width, height) of the perception images, pixels.
        video: record frames of ``camera`` for a video.
        self_calibrate: correct the camera online from the robot seen in it.
        max_steps: the budget (default: the suite's protocol limit).
    """

    task: str
    init: int
    camera: str = DEFAULT_CAMERA
    max_replans: int = 5
    image_size: tuple[int, int] = DEFAULT_IMAGE_SIZE
    video: bool = False
    self_calibrate: bool = True
    max_steps: int | None = None


def libero_library_program(task: Any) -> Any:
    """The library program of a :class:`~geomanip.envs.libero_tasks.LiberoTask`
    (``programs/libero/<suite>/<program_name>.txt``)."""
    from geomanip.planning.library import load_program

    return load_program(f"libero/{task.suite}", task.program_name)


_CACHE: dict[tuple[str, tuple[int, int], bool], Any] = {}


def _close_all() -> None:
    for env in list(_CACHE.values()):
        env.close()
    _CACHE.clear()


def cached_libero_env(config: LiberoEpisodeConfig) -> Any:
    """This process's LIBERO environment for ``config``'s task (built once, reused across init
    states; one environment per process at a time)."""
    from geomanip.envs.libero import LiberoEnv
    from geomanip.envs.libero_tasks import resolve_task

    task = resolve_task(config.task)
    key = (task.key, (int(config.image_size[0]), int(config.image_size[1])), bool(config.video))
    env = _CACHE.get(key)
    if env is None:
        _close_all()
        env = LiberoEnv(task, camera_size=key[1], max_steps=config.max_steps,
                        record_video=config.video, video_camera=config.camera)
        _CACHE[key] = env
        from geomanip.envs.render import close_before_gl_teardown

        close_before_gl_teardown(_close_all)  # before any EGL display is terminated
    return env


def run_libero_episode(
    config: LiberoEpisodeConfig,
    *,
    program: TaskProgram | None = None,
    program_text: str | None = None,
    program_source: str | None = None,
    env: Any | None = None,
) -> EpisodeResult:
    """Run one LIBERO episode and return its record (``result.json`` is ``to_json()``; its
    ``task`` is ``<suite>/<index>`` and its ``seed`` the init state).

    Raises:
        ConfigError: unknown suite, task, init state or camera, or no library program.
    """
    from geomanip.envs.libero_tasks import resolve_task
    from geomanip.perception.selection import LabelSelector

    task = resolve_task(config.task)
    env = env if env is not None else cached_libero_env(config)
    if config.camera not in env.cameras:
        raise ConfigError(f"unknown camera {config.camera!r}; valid cameras: {', '.join(env.cameras)}")
    n = len(task.init_states())
    if not 0 <= config.init < n:
        raise ConfigError(f"{task.key} has init states 0..{n - 1}, got {config.init}")
    if program is None:
        lib = libero_library_program(task)
        program, program_text, program_source = lib.program, lib.text, lib.source
    ep = EpisodeConfig(task=task.key, seed=int(config.init), camera=config.camera,
                       max_replans=config.max_replans, max_steps=int(env.max_steps),
                       image_size=(int(config.image_size[0]), int(config.image_size[1])),
                       video=False, self_calibrate=config.self_calibrate)
    from geomanip.geometry.features import side_directions

    scene = LabelSelector.from_vocabulary(env.scene_vocabulary())
    sides = getattr(env, "side_directions", None)
    with side_directions(sides() if callable(sides) else None):
        # "right of", "in front of" mean the scene's directions (LIBERO: the viewer's)
        result = run_metaworld_episode(ep, program=program, program_text=program_text,
                                       program_source=program_source, env=env, scene=scene)
    if config.video:
        # the environment recorded this episode (it stays open for the next one)
        result = dataclasses.replace(result, config=dataclasses.replace(ep, video=True),
                                     frames=list(env.frames))
    return result
