"""The drawings and tables of the web agent's blocks, in one import.

* :mod:`geomanip.agent.overlay`: the parts' masks over the scene image (geometric components);
* :mod:`geomanip.agent.figure3d`: poses, paths and clouds in 3D (trajectory);
* :mod:`geomanip.agent.tables`: the compiled cost terms, the stages and the model-written code;
* :mod:`geomanip.agent.palette`: one colour per part, shared by the overlay and the 3D view.
"""

from __future__ import annotations

from geomanip.agent.figure3d import subsample, trajectory_figure
from geomanip.agent.overlay import LegendEntry, legend_entries, mask_overlay, stage_overlay
from geomanip.agent.palette import PALETTE, part_colours, preview_colours
from geomanip.agent.tables import (
    STAGE_HEADERS,
    TERM_HEADERS,
    code_text,
    format_cost,
    stage_rows,
    term_rows,
)

__all__ = [
    "PALETTE",
    "STAGE_HEADERS",
    "TERM_HEADERS",
    "LegendEntry",
    "code_text",
    "format_cost",
    "legend_entries",
    "mask_overlay",
    "part_colours",
    "preview_colours",
    "stage_overlay",
    "stage_rows",
    "subsample",
    "term_rows",
    "trajectory_figure",
]
