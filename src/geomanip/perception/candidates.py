"""Class-agnostic candidate masks: the first half of the select-process scheme.

In simulation the candidates are the per-part masks of the segmentation render
(``Observation.segmentation``); a learned class-agnostic segmenter (SAM) would plug in as
another :class:`CandidateSource`. A candidate knows nothing about what it shows except its
label, which a real segmenter leaves empty.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from geomanip.envs.base import Observation
from geomanip.errors import PerceptionError


@dataclass(frozen=True)
class CandidateMask:
    """One candidate mask.

    Attributes:
        segment_id: the candidate's id in ``Observation.segmentation`` (the first member's id
            for a union of candidates).
        label: the candidate's label (``""`` from a real segmenter); a union joins its
            members' labels with ``"+"``.
        mask: (H, W) bool, read-only.
    """

    segment_id: int
    label: str
    mask: NDArray[np.bool_]

    def __post_init__(self) -> None:
        m = np.array(self.mask, dtype=bool, copy=True)
        if m.ndim != 2:
            raise PerceptionError(f"a candidate mask must be (H, W), got shape {m.shape}")
        m.setflags(write=False)
        object.__setattr__(self, "mask", m)

    @property
    def pixel_count(self) -> int:
        return int(self.mask.sum())


class CandidateSource(Protocol):
    """Anything that proposes class-agnostic masks for an observation."""

    def __call__(self, obs: Observation) -> list[CandidateMask]: ...


def candidates(obs: Observation) -> list[CandidateMask]:
    """The observation's per-part segmentation masks, one per listed candidate, in order, then
    the parts carved from them (:mod:`geomanip.perception.carve`; their pixels leave their
    source's mask), each where it has pixels."""
    if not obs.carves:
        seg = np.asarray(obs.segmentation)
        return [CandidateMask(c.segment_id, c.label, seg == c.segment_id) for c in obs.candidates]
    from geomanip.perception.carve import carved_segmentation

    seg = carved_segmentation(obs)
    out = [CandidateMask(c.segment_id, c.label, seg == c.segment_id) for c in obs.candidates]
    listed = {c.segment_id for c in obs.candidates}
    for spec in obs.carves:
        mask = seg == spec.segment_id
        if spec.segment_id not in listed and mask.any():
            out.append(CandidateMask(spec.segment_id, spec.label, mask))
    return out


def union(members: Sequence[CandidateMask]) -> CandidateMask:
    """One candidate covering all ``members`` (ids from the first, labels joined by ``+``)."""
    if not members:
        raise PerceptionError("cannot merge an empty list of candidate masks")
    mask = np.zeros_like(members[0].mask)
    for m in members:
        if m.mask.shape != mask.shape:
            raise PerceptionError(f"candidate masks differ in shape: {m.mask.shape} vs {mask.shape}")
        mask |= m.mask
    return CandidateMask(members[0].segment_id, "+".join(m.label for m in members), mask)
