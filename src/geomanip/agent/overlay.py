"""The geometric-component block: the parts' masks drawn over the scene image.

Each part's mask is tinted in the part's colour, ``out = (1 − α)·image + α·colour`` with
``α = ALPHA`` (0.5), on every pixel of the mask; the mask's outline (the pixels of the mask
within ``w`` 4-steps of a pixel outside it, ``mask ∧ ¬erodeʷ(mask)``, ``w = max(1,
round(min(H, W) / 240))`` pixels; the picture's border counts as inside) is painted in the
full colour. Pixels
outside every mask are left exactly as they were. Overlapping masks are blended in drawing
order (the later part on top). Below the image a legend strip names each drawn part in its
colour, one line per part: a filled swatch, then ``"the rim of the hoop -> hoop.rim"`` (the
part, then the scene label its mask was selected as, when the label says something else).
OpenCV's Hershey fonts are ASCII only, so the arrow is ``->``; a line too wide for the image
is cut with ``...``.

**Orientation.** The observation's masks are in the camera's natural orientation; the page
shows the image upright (:func:`geomanip.envs.render.upright`). A MetaWorld ``corner`` camera
is upside down (:func:`geomanip.envs.render.is_upside_down`): its picture is turned by π
(``np.rot90(img, 2)``, a rotation, not a mirror) for display. With ``upside_down=True`` the
image given is taken to be the upright display image and each *mask* is turned the same way,
``np.rot90(mask, 2)``, before it is drawn: a mask at the camera image's top-left is drawn at
the display's bottom-right. The image itself is never turned.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from geomanip.agent.lookup import find_stage
from geomanip.agent.palette import RGB, part_colours, preview_colours
from geomanip.agent.types import ProgramPreview
from geomanip.errors import AgentError
from geomanip.program.ir import PartRef

ALPHA = 0.5
"""Weight of a part's colour in the tint of its mask's pixels."""

LEGEND_BACKGROUND: RGB = (250, 250, 250)
"""The legend strip's background (near white: the palette's colours read well on it)."""

NOTE_COLOUR: RGB = (90, 90, 90)
"""Colour of the legend's note when there is no part to show."""

_FONT = cv2.FONT_HERSHEY_SIMPLEX


@dataclass(frozen=True)
class LegendEntry:
    """One line of the legend.

    Attributes:
        part: the part drawn.
        text: what the line says (``"the rim of the hoop -> hoop.rim"``), before any cut.
        colour: the part's colour.
        pixels: how many pixels its mask has (``0``: drawn, but nothing of it was seen).
    """

    part: PartRef
    text: str
    colour: RGB
    pixels: int


@dataclass(frozen=True)
class _LegendLayout:
    """Font scale and line geometry of the legend for an image ``width`` pixels wide."""

    scale: float
    thickness: int
    line_h: int
    swatch: int
    pad: int

    @staticmethod
    def for_width(width: int) -> _LegendLayout:
        scale = float(np.clip(width / 900.0, 0.35, 0.6))
        (_, text_h), baseline = cv2.getTextSize("Ag", _FONT, scale, 1)
        line_h = text_h + baseline + 8
        return _LegendLayout(scale, 1, line_h, max(line_h - 8, 4), 4)


def legend_text(part: PartRef, label: str | None) -> str:
    """The legend's words for ``part``: its key, then ``-> label`` when the label differs."""
    if label and label.strip() and label.strip() != part.key:
        return f"{part.key} -> {label.strip()}"
    return part.key


def legend_entries(
    masks: Mapping[PartRef, NDArray[np.bool_]],
    labels: Mapping[PartRef, str] | None = None,
    colours: Mapping[PartRef, RGB] | None = None,
) -> tuple[LegendEntry, ...]:
    """The legend of :func:`mask_overlay`: one entry per mask, in the mapping's order."""
    colours = part_colours(masks) if colours is None else colours
    labels = labels or {}
    out = []
    for part, mask in masks.items():
        if part not in colours:
            raise AgentError(
                f"no colour for {part.key!r}; the colours given cover "
                f"{sorted(p.key for p in colours)} — pass a colour for every part drawn"
            )
        text = legend_text(part, labels.get(part))
        n = int(np.count_nonzero(mask))
        if n == 0:
            text += " (no pixels)"
        c = colours[part]
        out.append(LegendEntry(part, text, (int(c[0]), int(c[1]), int(c[2])), n))
    return tuple(out)


def _check_image(image: NDArray[np.uint8]) -> NDArray[np.uint8]:
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise AgentError(
            f"the scene image must be an (H, W, 3) uint8 RGB array, got shape {img.shape} "
            f"of {img.dtype}"
        )
    return img


def _check_mask(part: PartRef, mask: NDArray[np.bool_], shape: tuple[int, int]) -> NDArray[np.bool_]:
    m = np.asarray(mask)
    if m.shape != shape:
        raise AgentError(
            f"the mask of {part.key!r} has shape {m.shape}; it must have the image's "
            f"(H, W) = {shape}"
        )
    return m.astype(bool, copy=False)


def _fit(text: str, max_w: int, layout: _LegendLayout) -> str:
    """``text`` cut with ``...`` to at most ``max_w`` pixels wide."""

    def width(s: str) -> int:
        return cv2.getTextSize(s, _FONT, layout.scale, layout.thickness)[0][0]

    if width(text) <= max_w:
        return text
    lo, hi = 0, len(text)
    while lo < hi:  # the longest prefix that fits with the ellipsis
        mid = (lo + hi + 1) // 2
        if width(text[:mid] + "...") <= max_w:
            lo = mid
        else:
            hi = mid - 1
    return text[:lo] + "..."


def _legend_strip(entries: Sequence[LegendEntry], width: int) -> NDArray[np.uint8]:
    """The legend as an (h, width, 3) RGB strip: a swatch and the words per entry."""
    layout = _LegendLayout.for_width(width)
    rows = max(len(entries), 1)
    strip = np.empty((rows * layout.line_h + layout.pad, width, 3), np.uint8)
    strip[:] = LEGEND_BACKGROUND
    x_text = layout.pad + layout.swatch + 6
    if not entries:
        y = layout.pad + layout.line_h - 8
        text = _fit("no part masks to show", width - layout.pad - 2, layout)
        cv2.putText(strip, text, (layout.pad, y), _FONT, layout.scale, NOTE_COLOUR,
                    layout.thickness, cv2.LINE_AA)
        return strip
    for i, e in enumerate(entries):
        top = layout.pad + i * layout.line_h
        strip[top : top + layout.swatch, layout.pad : layout.pad + layout.swatch] = e.colour
        text = _fit(e.text, width - x_text - 2, layout)
        cv2.putText(strip, text, (x_text, top + layout.swatch - 2), _FONT, layout.scale,
                    e.colour, layout.thickness, cv2.LINE_AA)
    return strip


def mask_overlay(
    image: NDArray[np.uint8],
    masks: Mapping[PartRef, NDArray[np.bool_]],
    labels: Mapping[PartRef, str] | None = None,
    *,
    upside_down: bool = False,
    colours: Mapping[PartRef, RGB] | None = None,
) -> NDArray[np.uint8]:
    """The image with each part's mask tinted and outlined, and a legend strip below it.

    Args:
        image: (H, W, 3) uint8 RGB, as displayed (upright).
        masks: each part's (H, W) boolean mask, in the camera's orientation; drawn in the
            mapping's order, each listed in the legend.
        labels: each part's selected scene label (the legend says ``part -> label``).
        upside_down: the camera is upside down: each mask is turned by π
            (``np.rot90(mask, 2)``) to match the upright image (see the module docstring).
        colours: each part's colour (default: :func:`~geomanip.agent.palette.part_colours`
            over ``masks``); pass the preview's colours to keep them across stages.

    Returns:
        (H + h, W, 3) uint8 RGB: the tinted image above an ``h`` pixels high legend strip.
        The input is not modified.
    """
    img = _check_image(image)
    shape = (int(img.shape[0]), int(img.shape[1]))
    entries = legend_entries(masks, labels, colours)
    out = img.astype(np.float32)
    outline_px = np.zeros(shape, bool)
    outline_rgb = np.zeros((*shape, 3), np.float32)
    kernel = np.ones((3, 3), np.uint8)
    kernel[0, 0] = kernel[0, 2] = kernel[2, 0] = kernel[2, 2] = 0  # 4-neighbourhood
    outline_px_wide = max(1, round(min(shape) / 240))  # 1 px up to 360 px, 2 px at 480
    for e in entries:
        m = _check_mask(e.part, masks[e.part], shape)
        if upside_down:
            m = np.rot90(m, 2)
        if e.pixels == 0:
            continue
        colour = np.asarray(e.colour, np.float32)
        out[m] = (1.0 - ALPHA) * out[m] + ALPHA * colour
        eroded = cv2.erode(m.astype(np.uint8), kernel, iterations=outline_px_wide,
                           borderType=cv2.BORDER_REPLICATE).astype(bool)
        edge = m & ~eroded
        outline_px &= ~m  # a later part on top hides an earlier outline under it
        outline_px |= edge
        outline_rgb[edge] = colour
    out[outline_px] = outline_rgb[outline_px]
    tinted = np.clip(np.rint(out), 0, 255).astype(np.uint8)
    return np.concatenate([tinted, _legend_strip(entries, shape[1])], axis=0)


def stage_parts(preview: ProgramPreview, stage: int | None) -> tuple[PartRef, ...]:
    """The parts whose masks are drawn: the stage's parts that have a mask (robot parts have
    none), in the stage's order; every masked part (sorted) when ``stage`` is ``None``."""
    if stage is None:
        return tuple(sorted(preview.masks))
    s = find_stage(preview, stage)
    seen: dict[PartRef, None] = {}
    for p in s.parts:
        if p in preview.masks:
            seen.setdefault(p)
    return tuple(seen)


def stage_overlay(
    image: NDArray[np.uint8],
    preview: ProgramPreview,
    stage: int | None = None,
    *,
    upside_down: bool = False,
) -> NDArray[np.uint8]:
    """:func:`mask_overlay` of the masks of the parts ``stage`` reads (all parts when
    ``None``), in the preview's colours (one colour per part in every stage and in the 3D
    view) and with the preview's labels."""
    parts = stage_parts(preview, stage)
    return mask_overlay(
        image,
        {p: preview.masks[p] for p in parts},
        preview.labels,
        upside_down=upside_down,
        colours=preview_colours(preview),
    )
