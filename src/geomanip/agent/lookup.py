"""Looking things up in a :class:`~geomanip.agent.types.ProgramPreview` (stages by number,
every part it knows), shared by the overlay, the 3D view and the tables."""

from __future__ import annotations

from geomanip.agent.types import ProgramPreview, StagePreview
from geomanip.errors import AgentError
from geomanip.program.ir import PartRef


def find_stage(preview: ProgramPreview, stage: int) -> StagePreview:
    """The stage numbered ``stage`` (1-based); :class:`AgentError` naming the valid numbers."""
    for s in preview.stages:
        if s.number == stage:
            return s
    numbers = [s.number for s in preview.stages]
    if not numbers:
        raise AgentError(f"there is no stage {stage}: the program has no stages")
    raise AgentError(f"there is no stage {stage}; the program's stages are {numbers}")


def preview_parts(preview: ProgramPreview) -> tuple[PartRef, ...]:
    """Every part the preview knows (sorted): perceived (clouds, masks), read by a stage, or
    held."""
    parts: set[PartRef] = set(preview.clouds) | set(preview.masks)
    for s in preview.stages:
        parts.update(s.parts)
        if s.held is not None:
            parts.add(s.held)
    return tuple(sorted(parts))
