"""The colours of the parts, shared by the mask overlay and the 3D view.

A part gets the same colour in every drawing of one preview: the colours are assigned over
the *sorted* set of all the preview's parts (:func:`preview_colours`), not over the parts one
drawing happens to show. The palette has no pure red or green: the 3D view keeps those for
the gripper's approach (red) and binormal (green) axes.
"""

from __future__ import annotations

from collections.abc import Iterable

from geomanip.agent.lookup import preview_parts
from geomanip.agent.types import ProgramPreview
from geomanip.program.ir import PartRef

RGB = tuple[int, int, int]
"""A colour as 8-bit red, green, blue."""

PALETTE: tuple[RGB, ...] = (
    (31, 119, 180),  # blue
    (255, 127, 14),  # orange
    (148, 103, 189),  # purple
    (23, 190, 207),  # cyan
    (227, 119, 194),  # pink
    (188, 189, 34),  # olive
    (140, 86, 75),  # brown
    (57, 59, 121),  # navy
    (230, 171, 2),  # gold
    (102, 166, 130),  # sage
)
"""The part colours, in assignment order (cycled when there are more parts)."""


def part_colours(parts: Iterable[PartRef]) -> dict[PartRef, RGB]:
    """Colour ``PALETTE[i % len(PALETTE)]`` for the ``i``-th of the sorted distinct parts."""
    ordered = sorted(set(parts))
    return {p: PALETTE[i % len(PALETTE)] for i, p in enumerate(ordered)}


def preview_colours(preview: ProgramPreview) -> dict[PartRef, RGB]:
    """:func:`part_colours` over :func:`preview_parts`: one colour per part in every view."""
    return part_colours(preview_parts(preview))


def rgba(rgb: RGB, alpha: float) -> str:
    """``"rgba(r,g,b,a)"`` of a colour (CSS, as plotly takes it); ``alpha`` in [0, 1]."""
    return f"rgba({rgb[0]},{rgb[1]},{rgb[2]},{alpha:.3g})"
