"""The vision-language selector of the paper: image/mask pairs in, ``image <i>, <geometry>`` out.

For a part ("the rim of the hoop") the selector shows the model every candidate mask as a
pair of pictures — first the scene with the candidate tinted red, then the candidate alone in
white on black — labelled ``image 0``, ``image 1``, … (prompt ``mask_select.md`` with
``mask_knowledge.md``, built by :func:`geomanip.planning.prompts.mask_selection_messages`; the
pictures travel as PNG data URLs). The model ends its answer with ``image <i>, <geometry>``;
an index out of range, or no such line, goes back to it through the repair loop with the
error (:func:`geomanip.llm.repair.ask_until_valid`).

The geometry words ("the left edge") become the selection's ``geometry_hint`` when they name
a mask operation (:func:`geomanip.perception.mask_ops.canonical_op_name`); ``area``/``whole``
give no hint. The words are kept verbatim in :class:`VLMSelection` for a model-written mask
processor (:class:`geomanip.perception.vlm_processor.VLMProcessor`).

Pictures are shown as a person would see them: a camera mounted upside down
(:func:`geomanip.perception.mask_ops.is_upside_down`) has its image and masks turned by π, so
"left" in the answer is left on the picture, as :class:`~geomanip.perception.mask_ops.MaskOpProcessor`
expects. With ``crop_view`` the pictures are cut to the box around all candidates (plus a
margin), which makes the parts larger when a crop step
(:class:`geomanip.perception.detector.CroppedSelector`) has narrowed the candidates.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from geomanip.envs.base import Observation
from geomanip.errors import ConfigError, PerceptionError
from geomanip.llm.answers import MaskChoice, parse_mask_choice
from geomanip.llm.client import LLMClient, Message
from geomanip.llm.repair import Attempt, ask_until_valid
from geomanip.perception.candidates import CandidateMask
from geomanip.perception.detector import box_of_mask
from geomanip.perception.mask_ops import canonical_op_name, is_upside_down
from geomanip.perception.selection import Selection
from geomanip.planning.prompts import mask_selection_messages
from geomanip.program.ir import PartRef

log = logging.getLogger(__name__)

DEFAULT_MAX_CANDIDATES = 16
"""Candidates shown at most (the largest ones); each costs two pictures."""


@dataclass(frozen=True)
class VLMSelection(Selection):
    """A :class:`Selection` made by the model, with what it said.

    Attributes:
        part: the part that was asked for.
        geometry: the model's geometry words after the index ("left edge"; "" when none).
        index: the chosen pair's number as shown (0-based).
        shown: segment ids of the candidates shown, in pair order.
        attempts: the questions and answers of the repair loop.
    """

    part: PartRef | None = None
    geometry: str = ""
    index: int = -1
    shown: tuple[int, ...] = ()
    attempts: tuple[Attempt, ...] = ()


def geometry_hint(geometry: str) -> str | None:
    """The mask operation the words name (all of them, else their last two, else the last),
    or None for the whole mask and for words naming no operation."""
    words = geometry.strip().lower().split()
    op = None
    for tail in (words, words[-2:], words[-1:]):  # "the door's left edge" → "left edge"
        op = canonical_op_name(" ".join(tail)) if tail else None
        if op is not None:
            break
    return None if op == "whole" else op


class VLMSelector:
    """Selects a part's mask by asking a vision-language model (a :class:`PartSelector`).

    Args:
        client: the model endpoint.
        max_attempts: answers asked for in all (repair loop); default from the client config.
        run_dir: where attempt records go (one sub-folder per question); None records nothing.
        max_candidates: show at most this many candidates (the largest by pixel count).
        crop_view: cut the pictures to the box around the shown candidates.
        crop_margin: margin of that box, as a fraction of its larger side.
    """

    def __init__(
        self,
        client: LLMClient,
        *,
        max_attempts: int | None = None,
        run_dir: str | Path | None = None,
        max_candidates: int = DEFAULT_MAX_CANDIDATES,
        crop_view: bool = False,
        crop_margin: float = 0.15,
    ) -> None:
        if max_candidates < 1:
            raise ConfigError(f"max_candidates must be >= 1, got {max_candidates}")
        if crop_margin < 0:
            raise ConfigError(f"crop_margin must be >= 0, got {crop_margin}")
        self.client = client
        self.max_attempts = max_attempts
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.max_candidates = int(max_candidates)
        self.crop_view = crop_view
        self.crop_margin = float(crop_margin)
        self._asked = 0

    def shown_candidates(self, candidates: Sequence[CandidateMask]) -> list[CandidateMask]:
        """The candidates that are shown: non-empty, at most ``max_candidates`` (largest kept),
        in their original order."""
        nonempty = [c for c in candidates if c.pixel_count > 0]
        if len(nonempty) <= self.max_candidates:
            return nonempty
        largest = sorted(range(len(nonempty)), key=lambda i: -nonempty[i].pixel_count)[: self.max_candidates]
        log.info("showing the %d largest of %d candidates", self.max_candidates, len(nonempty))
        return [nonempty[i] for i in sorted(largest)]

    def pictures(
        self, obs: Observation, shown: Sequence[CandidateMask]
    ) -> tuple[NDArray[np.uint8], list[NDArray[np.bool_]]]:
        """The image and the masks as shown to the model (display orientation, optional crop).

        Raises:
            PerceptionError: the observation has no colour image (rendered without RGB).
        """
        image = np.asarray(obs.require_rgb("the vision-language selector"), dtype=np.uint8)
        masks = [np.asarray(c.mask, dtype=bool) for c in shown]
        if is_upside_down(obs):
            image = np.ascontiguousarray(np.rot90(image, 2))
            masks = [np.ascontiguousarray(np.rot90(m, 2)) for m in masks]
        if self.crop_view and masks:
            union = np.logical_or.reduce(masks)
            box = box_of_mask(union)
            margin = int(round(self.crop_margin * max(box.x1 - box.x0, box.y1 - box.y0)))
            box = box.padded(margin, image.shape[1], image.shape[0])
            image = np.ascontiguousarray(image[box.y0:box.y1, box.x0:box.x1])
            masks = [np.ascontiguousarray(m[box.y0:box.y1, box.x0:box.x1]) for m in masks]
        return image, masks

    def messages(self, part: PartRef, obs: Observation, shown: Sequence[CandidateMask]) -> list[Message]:
        """The conversation that asks which of ``shown`` is ``part``."""
        image, masks = self.pictures(obs, shown)
        return mask_selection_messages(part.part, part.obj, image, masks)

    def _dir(self) -> Path | None:
        if self.run_dir is None:
            return None
        self._asked += 1
        return self.run_dir / f"mask_select_{self._asked:03d}"

    def select(self, part: PartRef, obs: Observation, candidates: Sequence[CandidateMask]) -> Selection:
        """Ask the model which candidate shows ``part``.

        Raises:
            PerceptionError: ``part`` is a robot part, or there is no non-empty candidate.
            LLMError: the endpoint failed, or no answer named a valid pair after the repairs.
        """
        if part.is_robot:
            raise PerceptionError(f"{part.key!r} is a robot part: its geometry comes from the gripper pose")
        shown = self.shown_candidates(candidates)
        if not shown:
            raise PerceptionError(
                f"no non-empty candidate mask to select {part.key!r} from (camera {obs.camera!r})"
            )
        n = len(shown)

        def validate(answer: str) -> MaskChoice:
            return parse_mask_choice(answer, n)

        result = ask_until_valid(
            self.client, self.messages(part, obs, shown), validate,
            max_attempts=self.max_attempts, run_dir=self._dir(), label="mask_select",
        )
        choice = result.value
        chosen = shown[choice.index]
        hint = geometry_hint(choice.geometry)
        reason = f"model chose image {choice.index} of {n}"
        if choice.geometry:
            reason += f", geometry {choice.geometry!r}"
        log.info("%s: %s (label %r, hint %r)", part.key, reason, chosen.label, hint)
        return VLMSelection(
            candidate=chosen,
            geometry_hint=hint,
            members=(chosen.segment_id,),
            reason=reason,
            part=part,
            geometry=choice.geometry,
            index=choice.index,
            shown=tuple(c.segment_id for c in shown),
            attempts=result.attempts,
        )
