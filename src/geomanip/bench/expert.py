"""MetaWorld's scripted experts (``metaworld.policies``), timed on our seeds.

The experts read the simulator's full state from the observation vector, so they are *not* a
method to compare success with; they are the wall-time yardstick: an image-based episode is
judged against the expert's wall time on the same task and seed, with the same episode rule
(stop at the first ``info['success']`` or after ``max_steps`` steps).

Layouts: the goal-observable constructors ``ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE[name](seed=s)``
give one frozen, reproducible layout per seed (MetaWorld ignores ``reset(seed=…)``), and the
experts need the goal in the observation.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import asdict, dataclass
from typing import Any

from geomanip.errors import ConfigError, EnvError

MAX_STEPS = 500
"""MetaWorld's episode length; a 501st step raises."""


@dataclass(frozen=True)
class ExpertResult:
    """One scripted-expert episode.

    Attributes:
        task: the task without the ``-v3`` suffix, e.g. ``"basketball"``.
        seed: the layout seed.
        success: whether ``info['success']`` was raised at any step.
        steps: environment steps taken (stops at the first success).
        wall_s: wall time of the episode (reset and steps; the same rule as a GeoManip
            episode, whose environment is also built once beforehand), seconds.
        construct_s: wall time of building the environment, seconds.
    """

    task: str
    seed: int
    success: bool
    steps: int
    wall_s: float
    construct_s: float = 0.0

    def to_json(self) -> dict[str, Any]:
        """A plain-JSON dict of the fields."""
        return asdict(self)


def _env_name(task: str) -> str:
    return task if task.endswith("-v3") else f"{task}-v3"


def run_expert_episode(task: str, seed: int, max_steps: int = MAX_STEPS) -> ExpertResult:
    """Run MetaWorld's scripted expert for ``task`` on the layout of ``seed``.

    Raises:
        ConfigError: ``task`` has no scripted expert (the message lists those that do).
        EnvError: the environment could not be built.
    """
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE
    from metaworld.policies import ENV_POLICY_MAP

    name = _env_name(task)
    if name not in ENV_POLICY_MAP:
        valid = ", ".join(sorted(n.removesuffix("-v3") for n in ENV_POLICY_MAP))
        raise ConfigError(f"no scripted expert for task {task!r}; valid tasks: {valid}")
    t0 = time.perf_counter()
    try:
        env = ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE[f"{name}-goal-observable"](seed=seed)  # type: ignore[call-arg]
    except Exception as exc:  # pragma: no cover - depends on the installed metaworld
        raise EnvError(f"could not build MetaWorld env {name!r}: {exc}") from exc
    policy = ENV_POLICY_MAP[name]()  # type: ignore[abstract]
    success = False
    steps = 0
    t1 = time.perf_counter()
    t2 = t1
    try:
        obs, _ = env.reset()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the experts warn about their own gains
            for _ in range(max_steps):
                obs, _r, _term, truncated, info = env.step(policy.get_action(obs))
                steps += 1
                if info.get("success", 0.0) >= 1.0:
                    success = True
                    break
                if truncated:
                    break
        t2 = time.perf_counter()  # reset and steps only: closing is not part of the episode
    finally:
        env.close()
    return ExpertResult(
        task=name.removesuffix("-v3"),
        seed=seed,
        success=success,
        steps=steps,
        wall_s=t2 - t1,
        construct_s=t1 - t0,
    )
