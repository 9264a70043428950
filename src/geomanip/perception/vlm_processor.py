"""The model-written mask processor of the paper: ``segment_object(mask) -> mask``, sandboxed.

After selection, the model is shown the selected mask and the geometry it named and asked for
a function ``segment_object(mask)`` over numpy and cv2 that keeps only the geometric component
(prompt ``mask_process.md`` with ``mask_knowledge.md``, built by
:func:`geomanip.planning.prompts.mask_code_messages`). Each answer is

1. extracted from its code fence (:func:`geomanip.llm.answers.extract_code`);
2. run on a copy of the mask in a fresh sandbox worker
   (:func:`geomanip.sandbox.run_mask_function`) — never in this process;
3. validated (:func:`check_processed_mask`): same shape (the sandbox enforces it), at least
   ``min_pixels`` pixels inside the input mask, and at least ``min_inside`` of its pixels
   within ``tolerance_px`` of the input mask (a shifted edge may leave the mask by a pixel or
   two; a mask of the whole image may not).

A refusal of the static check, an exception or time-out in the worker, or a failed validation
goes back to the model through the repair loop with its message. The mask is processed in
display orientation (turned by π for a camera mounted upside down), the same orientation the
selector showed.

When the geometry is the whole mask ("area", "whole", or none), no question is asked and the
mask comes back unchanged, as the prompt itself instructs the model to do.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from geomanip.envs.base import Observation
from geomanip.errors import ConfigError, PerceptionError
from geomanip.llm.answers import extract_code
from geomanip.llm.client import LLMClient
from geomanip.llm.repair import Attempt, ask_until_valid
from geomanip.perception.mask_ops import canonical_op_name, is_upside_down
from geomanip.perception.selection import Selection
from geomanip.perception.vlm_selector import VLMSelection
from geomanip.planning.prompts import mask_code_messages
from geomanip.sandbox import Limits, run_mask_function
from geomanip.sandbox.mask import MASK_FUNCTION

log = logging.getLogger(__name__)

Mask = NDArray[np.bool_]


def check_processed_mask(
    processed: NDArray[np.bool_],
    mask: NDArray[np.bool_],
    *,
    min_pixels: int = 1,
    min_inside: float = 0.9,
    tolerance_px: int = 3,
) -> Mask:
    """Validate a processed mask against the mask it came from; returns it as bool.

    Rules: the shapes agree; ``|P ∩ M| ≥ min_pixels``; and
    ``|P ∩ dilate(M, tolerance_px)| / |P| ≥ min_inside`` (square structuring element of side
    ``2·tolerance_px + 1``).

    Raises:
        PerceptionError: a rule is broken; the message says which and by how much, worded for
            the model that wrote the function.
    """
    p = np.asarray(processed, dtype=bool)
    m = np.asarray(mask, dtype=bool)
    if p.shape != m.shape:
        raise PerceptionError(
            f"segment_object returned a mask of shape {p.shape}; it must keep the input shape {m.shape}"
        )
    total = int(p.sum())
    inside = int((p & m).sum())
    if inside < min_pixels:
        raise PerceptionError(
            f"segment_object returned {total} True pixels, {inside} of them on the input mask;"
            f" at least {min_pixels} must lie on it (the part is a piece of the input mask)"
        )
    if tolerance_px > 0:
        k = 2 * tolerance_px + 1
        near_m = cv2.dilate(m.astype(np.uint8), np.ones((k, k), np.uint8)).astype(bool)
    else:
        near_m = m
    near = int((p & near_m).sum())
    if near < min_inside * total:
        raise PerceptionError(
            f"segment_object returned {total} True pixels but only {near} ({100.0 * near / total:.0f}%)"
            f" lie within {tolerance_px} px of the input mask; at least {100.0 * min_inside:.0f}% must"
            " (return a piece of the input mask, not new regions)"
        )
    return p


@dataclass(frozen=True)
class ProcessedMask:
    """The last processing result, for reports.

    Attributes:
        mask: the processed mask (H, W), in the observation's orientation.
        code: the accepted ``segment_object`` source ("" when no question was asked).
        attempts: the repair loop's questions and answers (empty when none was asked).
    """

    mask: Mask
    code: str
    attempts: tuple[Attempt, ...]


class VLMProcessor:
    """Processes a selected mask with a model-written ``segment_object`` (a ``MaskProcessor``).

    Args:
        client: the model endpoint.
        max_attempts: answers asked for in all (repair loop); default from the client config.
        run_dir: where attempt records go; None records nothing.
        limits: sandbox worker limits for each run of the function (default ``Limits()``).
        min_pixels, min_inside, tolerance_px: see :func:`check_processed_mask`.
        send_mask: attach the selected mask as a picture to the question.
    """

    def __init__(
        self,
        client: LLMClient,
        *,
        max_attempts: int | None = None,
        run_dir: str | Path | None = None,
        limits: Limits | None = None,
        min_pixels: int = 1,
        min_inside: float = 0.9,
        tolerance_px: int = 3,
        send_mask: bool = True,
    ) -> None:
        if min_pixels < 1:
            raise ConfigError(f"min_pixels must be >= 1, got {min_pixels}")
        if not 0.0 < min_inside <= 1.0:
            raise ConfigError(f"min_inside must be in (0, 1], got {min_inside}")
        if tolerance_px < 0:
            raise ConfigError(f"tolerance_px must be >= 0, got {tolerance_px}")
        self.client = client
        self.max_attempts = max_attempts
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.limits = limits if limits is not None else Limits()
        self.min_pixels = int(min_pixels)
        self.min_inside = float(min_inside)
        self.tolerance_px = int(tolerance_px)
        self.send_mask = send_mask
        self.last: ProcessedMask | None = None
        self._asked = 0

    @staticmethod
    def describe(selection: Selection) -> tuple[str, str, int, str]:
        """(part, object, shown index, geometry words) of a selection.

        A :class:`VLMSelection` carries all four; for any other selection the part words are
        the candidate's label, the object is unknown ("scene"), the index 0 and the geometry
        the selection's hint.
        """
        if isinstance(selection, VLMSelection) and selection.part is not None:
            geometry = selection.geometry or (selection.geometry_hint or "area")
            return selection.part.part, selection.part.obj, max(0, selection.index), geometry
        label = selection.candidate.label or "region"
        return label, "scene", 0, selection.geometry_hint or "area"

    def _dir(self) -> Path | None:
        if self.run_dir is None:
            return None
        self._asked += 1
        return self.run_dir / f"mask_code_{self._asked:03d}"

    def process(self, mask: Mask, selection: Selection, obs: Observation) -> Mask:
        """The mask of the geometric component of ``selection`` (same shape as ``mask``).

        Raises:
            PerceptionError: ``mask`` is not 2-D or is empty.
            LLMError: the endpoint failed, or no function passed the sandbox and the checks
                within the repair attempts.
        """
        m = np.asarray(mask, dtype=bool)
        if m.ndim != 2:
            raise PerceptionError(f"a mask must be a 2-D (H, W) array, got shape {m.shape}")
        if not m.any():
            raise PerceptionError("the selected mask is empty; there is nothing to process")
        part, obj, index, geometry = self.describe(selection)
        if not geometry.strip() or canonical_op_name(geometry) == "whole":
            self.last = ProcessedMask(m.copy(), "", ())
            return m.copy()
        flip = is_upside_down(obs)
        shown = np.ascontiguousarray(np.rot90(m, 2)) if flip else m
        messages = mask_code_messages(part, obj, index, geometry, shown if self.send_mask else None)

        def validate(answer: str) -> tuple[str, Mask]:
            code = extract_code(answer, required=(MASK_FUNCTION,))
            out = run_mask_function(code.source, shown, limits=self.limits)
            checked = check_processed_mask(
                out, shown, min_pixels=self.min_pixels, min_inside=self.min_inside,
                tolerance_px=self.tolerance_px,
            )
            return code.source, checked

        result = ask_until_valid(
            self.client, messages, validate, max_attempts=self.max_attempts,
            run_dir=self._dir(), label="mask_code",
        )
        source, out = result.value
        if flip:
            out = np.ascontiguousarray(np.rot90(out, 2))
        log.info(
            "processed %r of %r (%s): %d -> %d px after %d attempt(s)",
            part, obj, geometry, int(m.sum()), int(out.sum()), len(result.attempts),
        )
        self.last = ProcessedMask(out.copy(), source, result.attempts)
        return out
