"""Resource limits of one sandbox worker."""

from __future__ import annotations

from dataclasses import dataclass, field

from geomanip.errors import ConfigError
from geomanip.sandbox.jail import unsafe_no_jail_requested


@dataclass(frozen=True)
class Limits:
    """What one sandbox worker may use.

    Attributes:
        cpu_s: CPU seconds per request (one call, or one batch of poses); enforced with
            RLIMIT_CPU, so a runaway loop is killed by SIGXCPU. The kernel limit is in whole
            seconds of cumulative CPU, so the budget is rounded up (a request gets between
            ``cpu_s`` and ``cpu_s + 1`` s).
        session_cpu_s: CPU seconds over the worker's whole life (the RLIMIT_CPU hard limit).
        wall_s: wall-clock seconds per request; past it the worker's process group is killed.
        start_s: wall-clock seconds for starting the worker and loading the code.
        memory_mb: address-space limit (RLIMIT_AS) of the worker, MiB. numpy and cv2 alone take
            about 300 MiB of address space.
        recursion: Python recursion limit inside the worker.
        network_namespace: without the jail, run the worker in a fresh network namespace
            (``unshare -rn``) when the system allows it; silently skipped where it does not.
            (The jail always has its own network namespace.)
        jail: run the worker in the kernel jail of :mod:`geomanip.sandbox.jail` (namespaces,
            unprivileged uid, seccomp). True unless this process was started with
            ``--unsafe-no-jail`` (``GEOMANIP_UNSAFE_NO_JAIL=1``); where the jail cannot be set
            up, no model code runs. False is unsafe: a warning is logged at every start.
    """

    cpu_s: float = 5.0
    session_cpu_s: float = 600.0
    wall_s: float = 10.0
    start_s: float = 30.0
    memory_mb: int = 1024
    recursion: int = 400
    network_namespace: bool = True
    jail: bool = field(default_factory=lambda: not unsafe_no_jail_requested())

    def __post_init__(self) -> None:
        for name in ("cpu_s", "session_cpu_s", "wall_s", "start_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"Limits.{name} must be > 0, got {getattr(self, name)}")
        if self.memory_mb < 400:
            raise ConfigError(
                f"Limits.memory_mb must be >= 400 (numpy and cv2 need ~300), got {self.memory_mb}"
            )
        if self.recursion < 50:
            raise ConfigError(f"Limits.recursion must be >= 50, got {self.recursion}")

    def as_plain(self) -> dict[str, float | int]:
        """The limits the worker applies itself, as JSON-ready data."""
        return {
            "cpu_s": self.cpu_s,
            "session_cpu_s": self.session_cpu_s,
            "memory_mb": self.memory_mb,
            "recursion": self.recursion,
        }


DEFAULT_LIMITS = Limits()
"""The limits used when none are given."""
