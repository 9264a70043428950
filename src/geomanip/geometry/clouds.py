"""Part point clouds: what perception hands to the constraint compiler.

``PartClouds`` maps a :class:`~geomanip.program.ir.PartRef` to its world-frame points at two
timestamps, as the paper's ``get_point_cloud(name, t)``:

* ``t = -1`` — the current observation;
* ``t = -2`` — the clouds recorded when the stage began (or at the grasp), used by relations
  that refer to a part's earlier pose ("rotate the door about its hinge by 60°").

Arrays are copied on the way in and returned read-only, so nothing downstream can change
what perception saw.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray

from geomanip.errors import PerceptionError
from geomanip.program.ir import PartRef

CURRENT = -1
"""Timestamp of the current observation."""
INITIAL = -2
"""Timestamp of the clouds recorded at the stage start (or at the grasp)."""


def _frozen(points: NDArray[np.float64]) -> NDArray[np.float64]:
    arr = np.array(points, dtype=np.float64, copy=True)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise PerceptionError(f"a part cloud must have shape (N, 3), got {arr.shape}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class PartClouds:
    """World-frame point clouds per part, now and at the stage start.

    Attributes:
        current: part → points_world (N, 3), metres, at ``t = -1``.
        initial: part → points_world (N, 3), metres, at ``t = -2``; parts missing here fall
            back to ``current``.
    """

    current: Mapping[PartRef, NDArray[np.float64]]
    initial: Mapping[PartRef, NDArray[np.float64]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "current", MappingProxyType({k: _frozen(v) for k, v in self.current.items()})
        )
        object.__setattr__(
            self, "initial", MappingProxyType({k: _frozen(v) for k, v in self.initial.items()})
        )

    def get(self, part: PartRef, timestamp: int = CURRENT) -> NDArray[np.float64]:
        """Points of ``part`` at ``timestamp`` (-1 current, -2 stage start)."""
        if timestamp not in (CURRENT, INITIAL):
            raise PerceptionError(f"timestamp must be -1 (current) or -2 (initial), got {timestamp}")
        if timestamp == INITIAL and part in self.initial:
            return self.initial[part]
        if part not in self.current:
            valid = ", ".join(sorted(p.key for p in self.current)) or "(none)"
            raise PerceptionError(f"no point cloud for {part.key!r}; known parts: {valid}")
        return self.current[part]

    def __contains__(self, part: object) -> bool:
        return part in self.current

    def with_initial(self, initial: Mapping[PartRef, NDArray[np.float64]]) -> PartClouds:
        """A copy whose ``t = -2`` clouds are ``initial``."""
        return PartClouds(current=dict(self.current), initial=dict(initial))
