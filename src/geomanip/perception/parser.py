"""The geometry parser: parts named by a program → world-frame point clouds (select-process).

For each part, on one camera's observation (one camera per episode, as the paper):

1. candidates: class-agnostic masks of the observation (:mod:`.candidates`);
2. select: the selector picks the mask showing the part (:mod:`.selection`);
3. process: the processor turns it into the geometric component (:mod:`.mask_ops`);
4. back-project the processed mask's depth to world points (:mod:`.backproject`).

Tiny parts (the paper: "we use the ground-truth mask for objects that are too small to be
identified"): when the selected mask has fewer than ``min_pixels`` pixels but some, the part
keeps exactly those pixels — the segmentation render's mask of what this camera sees of it in
the episode's own image, never a render of the part alone (nothing is seen through an
occluder). The report records every such part (``gt_mask_fallback``, "tiny part, visible
pixels"). A part with no visible pixel with valid depth is *unseen*: :class:`PartUnseenError`
(a :class:`PerceptionError`), or, with ``unseen_ok``, left out of the clouds and listed under
``unseen`` so that the caller may use what it remembers of it. Robot parts (object
``"robot"``) get no cloud: their features come from the gripper pose.

Every part's report says which mapping the selector made from the program's words to the
scene (``mapping``: e.g. "'the round ring of the green object' → object 'round ring' (colour
'green' of a vague noun 'object'), part 'round ring' (part word 'round ring') → labels
asmbly_peg.ring"). Parts asked for as *optional* (:meth:`GeometryParser.parse`) that cannot be
selected are left out and listed under ``unresolved`` with the reason, instead of failing the
whole parse.
"""

from __future__ import annotations

import logging
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from geomanip.envs.base import Observation
from geomanip.errors import PartUnseenError, PerceptionError
from geomanip.geometry.clouds import PartClouds
from geomanip.perception.articulated_parts import carve_selection
from geomanip.perception.backproject import backproject, voxel_downsample
from geomanip.perception.candidates import CandidateSource, candidates
from geomanip.perception.mask_ops import MaskOpProcessor, MaskProcessor
from geomanip.perception.selection import PartSelector, Selection
from geomanip.program.ir import PartRef

logger = logging.getLogger(__name__)

DEFAULT_MIN_PIXELS = 30
"""A selected mask smaller than this (but not empty) is a tiny part: it keeps its visible
pixels and is recorded as the ground-truth-mask case."""

TINY_PART_NOTE = "tiny part, visible pixels"
"""The note of a part parsed from fewer than ``min_pixels`` visible pixels."""


@dataclass(frozen=True)
class PartParse:
    """How one part was parsed.

    Attributes:
        part: the part.
        label: the selected candidate's label ("" for robot parts).
        geometry_hint: the mask operation applied, if any.
        selected_pixels: pixels of the selected mask in the observation.
        processed_pixels: pixels after processing.
        points: points in the cloud (after downsampling).
        used_fallback: a tiny part: fewer than ``min_pixels`` visible pixels, kept as they are
            (the ground-truth mask of the visible pixels, :data:`TINY_PART_NOTE`).
        note: selection reason and remarks.
        mapping: the selector's account of how the program's words were mapped to the scene.
        carve: the carve kind the scene's vocabulary declares for the selected object
            (``"drawers"``, ``"knob"``, ``"handle"``; ``""`` when none).
    """

    part: PartRef
    label: str
    geometry_hint: str | None
    selected_pixels: int
    processed_pixels: int
    points: int
    used_fallback: bool = False
    note: str = ""
    mapping: str = ""
    carve: str = ""


@dataclass(frozen=True)
class ParseReport:
    """What the parser did on one observation.

    Attributes:
        camera: the camera parsed.
        parts: one entry per part parsed.
        unresolved: optional parts left out, with the reason (part, error message).
        unseen: parts not seen now (no visible pixel with valid depth), with the reason; only
            with ``parse(..., unseen_ok=True)``.
        bindings: the selector's instance bindings so far in the episode (which of several
            look-alike instances an object phrase means, chosen from geometry, with every
            instance's score and any ambiguity warning: ``Binding.to_json()``); empty for
            scenes without look-alikes.
        masks: each parsed part's processed mask in the observation's image, (H, W) bool
            (the pixels its cloud was back-projected from; for display, not in
            :meth:`to_json`).
    """

    camera: str
    parts: tuple[PartParse, ...] = field(default_factory=tuple)
    unresolved: tuple[tuple[PartRef, str], ...] = field(default_factory=tuple)
    unseen: tuple[tuple[PartRef, str], ...] = field(default_factory=tuple)
    bindings: tuple[dict[str, Any], ...] = field(default_factory=tuple)
    masks: Mapping[PartRef, NDArray[np.bool_]] = field(default_factory=dict, repr=False,
                                                       compare=False)

    @property
    def fallback_parts(self) -> tuple[PartRef, ...]:
        """Tiny parts: clouds from fewer than ``min_pixels`` visible pixels."""
        return tuple(p.part for p in self.parts if p.used_fallback)

    @property
    def robot_parts(self) -> tuple[PartRef, ...]:
        return tuple(p.part for p in self.parts if p.part.is_robot)

    def to_json(self) -> dict[str, Any]:
        """Plain-data form for run records: per part its key, label, hint, pixel and point
        counts, ``gt_mask_fallback`` (a tiny part: its visible pixels only) and ``mapping``;
        ``gt_mask_parts`` lists the tiny parts, ``unresolved`` the optional parts left out
        and why, ``unseen`` the parts not seen now and why."""
        return {
            "camera": self.camera,
            "parts": [
                {
                    "part": p.part.key,
                    "label": p.label,
                    "geometry_hint": p.geometry_hint,
                    "selected_pixels": p.selected_pixels,
                    "processed_pixels": p.processed_pixels,
                    "points": p.points,
                    "gt_mask_fallback": p.used_fallback,
                    "note": p.note,
                    "mapping": p.mapping,
                    **({"carve": p.carve} if p.carve else {}),
                }
                for p in self.parts
            ],
            "gt_mask_parts": [p.key for p in self.fallback_parts],
            "unresolved": [{"part": part.key, "error": why} for part, why in self.unresolved],
            "unseen": [{"part": part.key, "why": why} for part, why in self.unseen],
            **({"bindings": list(self.bindings)} if self.bindings else {}),
        }


class GeometryParser:
    """Select-process geometry parsing of program parts into :class:`PartClouds`.

    Args:
        selector: picks the mask of a part (offline: ``LabelSelector``; later a VLM).
        processor: turns the selected mask into the geometric component.
        candidate_source: proposes class-agnostic masks (default: the segmentation render).
        min_pixels: below this many pixels of the *selected* mask a part is tiny (kept, and
            recorded as such).
        voxel_m: voxel edge for downsampling the clouds (0: keep every point).
    """

    def __init__(
        self,
        selector: PartSelector,
        processor: MaskProcessor | None = None,
        *,
        candidate_source: CandidateSource = candidates,
        min_pixels: int = DEFAULT_MIN_PIXELS,
        voxel_m: float = 0.0,
    ) -> None:
        self.selector = selector
        self.processor: MaskProcessor = processor if processor is not None else MaskOpProcessor()
        self.candidate_source = candidate_source
        self.min_pixels = int(min_pixels)
        self.voxel_m = float(voxel_m)

    def parse(
        self, parts: Sequence[PartRef], obs: Observation, *, optional: Collection[PartRef] = (),
        unseen_ok: bool = False,
    ) -> tuple[PartClouds, ParseReport]:
        """Clouds for every non-robot part of ``parts`` (duplicates parsed once).

        Args:
            parts: the parts to parse.
            obs: the observation.
            optional: parts that may fail: one that cannot be selected or has an empty cloud
                is left out of the clouds and listed in the report's ``unresolved``.
            unseen_ok: a part that is not seen now (:class:`PartUnseenError`) is left out of
                the clouds and listed in the report's ``unseen`` instead of raising.

        Raises:
            PartUnseenError: a part not in ``optional`` is not seen (no visible pixel with
                valid depth) and ``unseen_ok`` is False.
            PerceptionError: a part not in ``optional`` cannot be selected.
        """
        cands = self.candidate_source(obs)
        clouds: dict[PartRef, NDArray[np.float64]] = {}
        masks: dict[PartRef, NDArray[np.bool_]] = {}
        report: list[PartParse] = []
        unresolved: list[tuple[PartRef, str]] = []
        unseen: list[tuple[PartRef, str]] = []
        for part in dict.fromkeys(parts):
            if part.is_robot:
                report.append(PartParse(part, "", None, 0, 0, 0, note="robot part: from the gripper pose"))
                continue
            try:
                selection = self.selector.select(part, obs, cands)
                selection = carve_selection(part, selection, obs)  # drawers, handles, knobs
                points, parsed, masks[part] = self._cloud(part, selection, obs)
            except PartUnseenError as exc:
                if unseen_ok:
                    logger.info("%s is not seen now: %s", part.key, exc)
                    unseen.append((part, str(exc)))
                    continue
                if part not in optional:
                    raise
                unresolved.append((part, str(exc)))
                continue
            except PerceptionError as exc:
                if part not in optional:
                    raise
                logger.info("optional part %s left out: %s", part.key, exc)
                unresolved.append((part, str(exc)))
                continue
            clouds[part] = points
            report.append(parsed)
            logger.debug("parsed %s: %s", part.key, parsed)
        bindings = tuple(b.to_json() for b in getattr(self.selector, "bindings", ()))
        return PartClouds(current=clouds), ParseReport(
            camera=obs.camera, parts=tuple(report), unresolved=tuple(unresolved),
            unseen=tuple(unseen), bindings=bindings, masks=masks,
        )

    def _cloud(self, part: PartRef, selection: Selection, obs: Observation
               ) -> tuple[NDArray[np.float64], PartParse, NDArray[np.bool_]]:
        """The part's cloud from its selected mask in ``obs`` (its visible pixels only), its
        parse record and the processed mask it was back-projected from.

        Raises:
            PartUnseenError: the selected mask is empty, or none of its processed pixels has
                valid depth.
        """
        mask = np.asarray(selection.candidate.mask, dtype=bool)
        n_selected = int(mask.sum())
        note = selection.reason
        if n_selected == 0:
            raise PartUnseenError(
                f"{part.key!r} (candidate {selection.candidate.label!r}) has no visible pixel on "
                f"camera {obs.camera!r} (hidden behind something); it is unseen now: {note}"
            )
        tiny = n_selected < self.min_pixels
        if tiny:
            note += f"; {n_selected} px < {self.min_pixels}: {TINY_PART_NOTE}"
        processed = np.asarray(self.processor.process(mask, selection, obs), dtype=bool)
        if processed.shape != mask.shape:
            raise PerceptionError(
                f"the mask processor returned shape {processed.shape} for {part.key!r}; it must keep {mask.shape}"
            )
        processed &= mask
        points = backproject(processed, np.asarray(obs.depth_m), obs.intrinsics, obs.T_world_camera)
        if self.voxel_m > 0:
            points = voxel_downsample(points, self.voxel_m)
        if len(points) == 0:
            raise PartUnseenError(
                f"{part.key!r} (candidate {selection.candidate.label!r}, hint {selection.geometry_hint!r}) "
                f"has no valid depth pixels on camera {obs.camera!r}; it is unseen now: {note}"
            )
        return points, PartParse(
            part=part,
            label=selection.candidate.label,
            geometry_hint=selection.geometry_hint,
            selected_pixels=n_selected,
            processed_pixels=int(processed.sum()),
            points=len(points),
            used_fallback=tiny,
            note=note,
            mapping=selection.reason,
            carve=selection.carve,
        ), processed
