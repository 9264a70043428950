"""Open-vocabulary detection as an optional crop step before mask selection.

The paper locates the target object with Grounding DINO and crops to it before the geometry
parser runs, so the selector is not overwhelmed by candidate masks of the whole scene. Here:

* :class:`Box` — an axis-aligned pixel box ``[x0, x1) × [y0, y1)`` (x = column, to the right;
  y = row, downwards) with a detection score in [0, 1];
* :class:`Detector` — the protocol ``detect(image, phrase) -> list[Box]``, best first;
* :class:`ColorDetector` — a classical detector (HSV thresholds on a colour word of the
  phrase, connected components); no weights, usable anywhere, exercised by the tests;
* :func:`load_detector` — a Grounding-DINO-style model from a checkpoint *path the user
  gives*. No weights are bundled and nothing is ever downloaded: a missing path, or a missing
  model package, is a :class:`~geomanip.errors.ConfigError` that says what to provide;
* :func:`crop_candidates` and :class:`CroppedSelector` — keep only the candidates lying
  mostly inside the best box, then select among them with any
  :class:`~geomanip.perception.selection.PartSelector`.

A candidate is *inside* a box when at least ``min_inside`` of its pixels are
(``|M ∩ B| / |M| ≥ min_inside``).
"""

from __future__ import annotations

import logging
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, Protocol

import cv2
import numpy as np
from numpy.typing import NDArray

from geomanip.envs.base import Observation
from geomanip.errors import ConfigError, PerceptionError
from geomanip.perception.candidates import CandidateMask
from geomanip.perception.selection import PartSelector, Selection
from geomanip.program.ir import PartRef

log = logging.getLogger(__name__)

DEFAULT_MIN_INSIDE = 0.5
"""Fraction of a candidate's pixels that must lie in the box for it to be kept."""


@dataclass(frozen=True)
class Box:
    """A detection: the pixel box ``[x0, x1) × [y0, y1)`` and its score.

    Attributes:
        x0: first column inside the box.
        y0: first row inside the box.
        x1: first column past the box (exclusive), ``x1 > x0``.
        y1: first row past the box (exclusive), ``y1 > y0``.
        score: detection confidence in [0, 1].
    """

    x0: int
    y0: int
    x1: int
    y1: int
    score: float = 1.0

    def __post_init__(self) -> None:
        for name in ("x0", "y0", "x1", "y1"):
            object.__setattr__(self, name, int(getattr(self, name)))
        if self.x1 <= self.x0 or self.y1 <= self.y0:
            raise PerceptionError(
                f"a box needs x1 > x0 and y1 > y0, got ({self.x0}, {self.y0}, {self.x1}, {self.y1})"
            )
        if not 0.0 <= float(self.score) <= 1.0:
            raise PerceptionError(f"a box score must be in [0, 1], got {self.score}")
        object.__setattr__(self, "score", float(self.score))

    @property
    def area(self) -> int:
        """Pixels in the box."""
        return (self.x1 - self.x0) * (self.y1 - self.y0)

    def padded(self, margin_px: int, width: int, height: int) -> Box:
        """The box grown by ``margin_px`` on every side and clipped to a ``width × height`` image."""
        x0, y0 = max(0, self.x0 - margin_px), max(0, self.y0 - margin_px)
        x1, y1 = min(width, self.x1 + margin_px), min(height, self.y1 + margin_px)
        if x1 <= x0 or y1 <= y0:
            raise PerceptionError(f"the box {self} lies outside the {width}×{height} image")
        return Box(x0, y0, x1, y1, self.score)

    def mask(self, shape: tuple[int, int]) -> NDArray[np.bool_]:
        """An (H, W) bool mask that is True inside the box."""
        out = np.zeros(shape, dtype=bool)
        out[max(0, self.y0):max(0, self.y1), max(0, self.x0):max(0, self.x1)] = True
        return out

    def iou(self, other: Box) -> float:
        """Intersection over union with ``other``."""
        ix = max(0, min(self.x1, other.x1) - max(self.x0, other.x0))
        iy = max(0, min(self.y1, other.y1) - max(self.y0, other.y0))
        inter = ix * iy
        return inter / float(self.area + other.area - inter)


def box_of_mask(mask: NDArray[np.bool_], score: float = 1.0) -> Box:
    """The tightest box around the True pixels of ``mask``."""
    m = np.asarray(mask, dtype=bool)
    if m.ndim != 2 or not m.any():
        raise PerceptionError("the box of a mask needs a non-empty (H, W) mask")
    rows, cols = np.nonzero(m)
    return Box(int(cols.min()), int(rows.min()), int(cols.max()) + 1, int(rows.max()) + 1, score)


class Detector(Protocol):
    """Finds the object a phrase names in an RGB image."""

    def detect(self, image: NDArray[np.uint8], phrase: str) -> list[Box]:
        """Boxes of ``phrase`` in ``image`` (H, W, 3) uint8 RGB, best (highest score) first;
        an empty list when nothing is found."""
        ...


HueRange = tuple[int, int]

COLOR_HUES: Mapping[str, tuple[HueRange, ...]] = MappingProxyType(
    {
        "red": ((0, 8), (170, 179)),
        "orange": ((9, 20),),
        "yellow": ((21, 34),),
        "green": ((35, 85),),
        "cyan": ((86, 99),),
        "blue": ((100, 130),),
        "purple": ((131, 155),),
        "pink": ((156, 169),),
    }
)
"""Colour word → OpenCV hue ranges (H in 0..179), inclusive."""

GREY_COLORS = ("white", "black", "grey", "gray")
"""Colour words matched on value and saturation instead of hue."""


class ColorDetector:
    """A classical detector: a colour word of the phrase → HSV threshold → one box per blob.

    The first colour word of the phrase (whole words; see :data:`COLOR_HUES` and
    :data:`GREY_COLORS`) is thresholded in HSV (chromatic colours need saturation ≥
    ``min_saturation`` and value ≥ ``min_value``); each 8-connected blob of at least
    ``min_area_px`` pixels is a box scored by its share of the matching pixels. A phrase with
    no colour word gives no boxes.

    Args:
        min_area_px: smallest blob reported, pixels.
        min_saturation: saturation threshold of chromatic colours (0..255).
        min_value: value threshold of chromatic colours (0..255).
    """

    def __init__(self, min_area_px: int = 20, min_saturation: int = 90, min_value: int = 60) -> None:
        if min_area_px < 1:
            raise ConfigError(f"min_area_px must be >= 1, got {min_area_px}")
        self.min_area_px = int(min_area_px)
        self.min_saturation = int(min_saturation)
        self.min_value = int(min_value)

    @staticmethod
    def color_word(phrase: str) -> str | None:
        """The first colour word of ``phrase``, or None."""
        words = re.findall(r"[a-z]+", phrase.lower())
        for w in words:
            if w in COLOR_HUES or w in GREY_COLORS:
                return w
        return None

    def color_mask(self, image: NDArray[np.uint8], color: str) -> NDArray[np.bool_]:
        """Pixels of ``image`` (RGB) having colour ``color``."""
        rgb = _check_image(image)
        hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
        h, s, v = hsv[..., 0].astype(int), hsv[..., 1].astype(int), hsv[..., 2].astype(int)
        if color == "white":
            return np.asarray((s < 40) & (v > 200))
        if color == "black":
            return np.asarray(v < 50)
        if color in ("grey", "gray"):
            return np.asarray((s < 40) & (v >= 50) & (v <= 200))
        if color not in COLOR_HUES:
            valid = ", ".join((*COLOR_HUES, *GREY_COLORS))
            raise PerceptionError(f"unknown colour {color!r}; valid colours: {valid}")
        hue = np.zeros(h.shape, dtype=bool)
        for lo, hi in COLOR_HUES[color]:
            hue |= (h >= lo) & (h <= hi)
        return np.asarray(hue & (s >= self.min_saturation) & (v >= self.min_value))

    def detect(self, image: NDArray[np.uint8], phrase: str) -> list[Box]:
        color = self.color_word(phrase)
        if color is None:
            log.info("ColorDetector: no colour word in %r; no boxes", phrase)
            return []
        mask = self.color_mask(image, color)
        total = int(mask.sum())
        if total == 0:
            return []
        n, _, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
        boxes = []
        for i in range(1, n):
            x, y, w, hgt, area = (int(v) for v in stats[i])
            if area >= self.min_area_px:
                boxes.append(Box(x, y, x + w, y + hgt, area / total))
        return sorted(boxes, key=lambda b: -b.score)


def _check_image(image: NDArray[Any]) -> NDArray[np.uint8]:
    arr = np.asarray(image)
    if arr.dtype != np.uint8 or arr.ndim != 3 or arr.shape[2] != 3:
        raise PerceptionError(f"a detector needs an (H, W, 3) uint8 RGB image, got {arr.dtype} {arr.shape}")
    return np.ascontiguousarray(arr)


class CheckpointDetector:
    """A Grounding-DINO-style detector loaded from files the user provides.

    Built by :func:`load_detector`; needs the ``groundingdino`` package (not a dependency of
    geomanip). Hub access is switched off before loading (``HF_HUB_OFFLINE=1``,
    ``TRANSFORMERS_OFFLINE=1``), so a model that would fetch anything fails instead.

    Args:
        model: the loaded model.
        predict: ``groundingdino.util.inference.predict``.
        box_threshold: boxes below this score are dropped.
        text_threshold: the phrase-token threshold of the model.
    """

    def __init__(self, model: Any, predict: Any, box_threshold: float, text_threshold: float) -> None:
        self._model = model
        self._predict = predict
        self.box_threshold = float(box_threshold)
        self.text_threshold = float(text_threshold)

    def detect(self, image: NDArray[np.uint8], phrase: str) -> list[Box]:  # pragma: no cover - needs weights
        import torch

        rgb = _check_image(image)
        height, width = rgb.shape[:2]
        mean = np.array([0.485, 0.456, 0.406])
        std = np.array([0.229, 0.224, 0.225])
        tensor = torch.from_numpy(((rgb / 255.0 - mean) / std).transpose(2, 0, 1).astype(np.float32))
        boxes, logits, _ = self._predict(
            model=self._model, image=tensor, caption=phrase,
            box_threshold=self.box_threshold, text_threshold=self.text_threshold, device="cpu",
        )
        out = []
        for (cx, cy, w, h), score in zip(boxes.tolist(), logits.tolist(), strict=True):
            x0, x1 = (cx - w / 2) * width, (cx + w / 2) * width
            y0, y1 = (cy - h / 2) * height, (cy + h / 2) * height
            x0i, y0i = max(0, int(np.floor(x0))), max(0, int(np.floor(y0)))
            x1i, y1i = min(width, int(np.ceil(x1))), min(height, int(np.ceil(y1)))
            if x1i > x0i and y1i > y0i:
                out.append(Box(x0i, y0i, x1i, y1i, min(1.0, max(0.0, float(score)))))
        return sorted(out, key=lambda b: -b.score)


def load_detector(
    checkpoint: str | Path,
    config: str | Path,
    *,
    box_threshold: float = 0.35,
    text_threshold: float = 0.25,
) -> CheckpointDetector:
    """A Grounding-DINO detector from a checkpoint and its model config, both paths you give.

    Args:
        checkpoint: the weights file (e.g. ``groundingdino_swint_ogc.pth``) on local disk.
        config: the model's Python config file (e.g. ``GroundingDINO_SwinT_OGC.py``).
        box_threshold: score below which boxes are dropped, in [0, 1].
        text_threshold: the phrase-token threshold, in [0, 1].

    Raises:
        ConfigError: a path does not exist or is not a file (geomanip ships no weights and
            downloads none), or the ``groundingdino`` package is not installed.
    """
    for what, p in (("checkpoint", checkpoint), ("config", config)):
        path = Path(p).expanduser()
        if not path.is_file():
            raise ConfigError(
                f"detector {what} {str(path)!r} does not exist or is not a file; geomanip bundles no"
                " detector weights and never downloads any: pass the path of a Grounding DINO"
                f" {what} already on this machine, or use ColorDetector / no detector"
            )
    for name, value in (("box_threshold", box_threshold), ("text_threshold", text_threshold)):
        if not 0.0 <= value <= 1.0:
            raise ConfigError(f"{name} must be in [0, 1], got {value}")
    os.environ["HF_HUB_OFFLINE"] = "1"
    os.environ["TRANSFORMERS_OFFLINE"] = "1"
    try:
        from groundingdino.util.inference import load_model, predict
    except ImportError as exc:
        raise ConfigError(
            "loading a Grounding DINO checkpoint needs the 'groundingdino' package (and torch),"
            f" which is not installed ({exc}); install it, or use ColorDetector / no detector"
        ) from None
    model = load_model(str(Path(config).expanduser()), str(Path(checkpoint).expanduser()), device="cpu")
    return CheckpointDetector(model, predict, box_threshold, text_threshold)


def crop_candidates(
    candidates: Sequence[CandidateMask], box: Box, *, min_inside: float = DEFAULT_MIN_INSIDE
) -> list[CandidateMask]:
    """The candidates with at least ``min_inside`` of their pixels inside ``box``, in order.

    Empty candidates are dropped. Masks are returned whole (not clipped to the box), so a
    selected mask still covers the part entirely.
    """
    if not 0.0 < min_inside <= 1.0:
        raise ConfigError(f"min_inside must be in (0, 1], got {min_inside}")
    kept = []
    for c in candidates:
        n = c.pixel_count
        if n == 0:
            continue
        inside = int(c.mask[max(0, box.y0):box.y1, max(0, box.x0):box.x1].sum())
        if inside / n >= min_inside:
            kept.append(c)
    return kept


class CroppedSelector:
    """The crop step: detect the part's object, keep the candidates inside its best box, and
    let ``inner`` select among them.

    When the detector finds nothing, or no candidate lies in the box, every candidate is
    passed on (logged), so the crop step never makes a part unselectable.

    Args:
        inner: the selector that chooses among the kept candidates.
        detector: finds the object.
        margin_px: pixels added around the best box before cropping.
        min_inside: see :func:`crop_candidates`.
    """

    def __init__(
        self,
        inner: PartSelector,
        detector: Detector,
        *,
        margin_px: int = 4,
        min_inside: float = DEFAULT_MIN_INSIDE,
    ) -> None:
        self.inner = inner
        self.detector = detector
        self.margin_px = int(margin_px)
        self.min_inside = float(min_inside)
        self.last_box: Box | None = None

    def phrase(self, part: PartRef) -> str:
        """What is looked for: the whole object (the part is chosen by ``inner``)."""
        return part.obj

    def crop(self, part: PartRef, obs: Observation, candidates: Sequence[CandidateMask]) -> list[CandidateMask]:
        """The candidates the crop step keeps for ``part``.

        Raises:
            PerceptionError: the observation has no colour image (rendered without RGB).
        """
        rgb = obs.require_rgb("the detector crop step")
        boxes = self.detector.detect(np.asarray(rgb), self.phrase(part))
        self.last_box = None
        if not boxes:
            log.info("crop step: no box for %r; keeping all %d candidates", self.phrase(part), len(candidates))
            return list(candidates)
        height, width = np.asarray(obs.rgb).shape[:2]
        box = boxes[0].padded(self.margin_px, width, height)
        self.last_box = box
        kept = crop_candidates(candidates, box, min_inside=self.min_inside)
        if not kept:
            log.info("crop step: no candidate inside %s; keeping all %d candidates", box, len(candidates))
            return list(candidates)
        log.debug("crop step: %d of %d candidates inside %s", len(kept), len(candidates), box)
        return kept

    def select(self, part: PartRef, obs: Observation, candidates: Sequence[CandidateMask]) -> Selection:
        return self.inner.select(part, obs, self.crop(part, obs, candidates))
