"""Selecting the candidate mask that shows a named part: the "select" half of the scheme.

A :class:`PartSelector` gets a part ("the rim of the hoop"), the observation and the candidate
masks, and answers with a :class:`Selection`: the mask (possibly a union of candidates) and an
optional *geometry hint*, the name of a mask operation (:mod:`geomanip.perception.mask_ops`)
that turns the mask into the geometric component ("left edge").

:class:`LabelSelector` is the offline selector: it matches the program's object and part
words against a vocabulary of the scene's part labels. The vision-language selector of the
paper (image + highlighted masks → "image i") plugs into the same protocol.

Matching rules of :class:`LabelSelector`, on normalised text (lower case, single spaces, no
leading article), first hit wins:

1. the object: an exact object name, else the longest object name contained in the text as
   whole words ("the red button" → "button");
2. the part: an exact part word of that object → its labels;
3. a generic part word ("body", "surface", "object", the object's own name, …) → the
   object's default labels;
4. a mask-operation phrase in the part ("left edge", "left edge of door") → the rest of the
   text resolved by rules 2, 3 and 5 (empty rest = default), with the operation as hint;
5. a part word contained in the text as whole words (longest first) → its labels.

Nothing matched → :class:`~geomanip.errors.PerceptionError` listing the candidate labels and
the known part words.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from geomanip.envs.base import CandidatePart, Observation
from geomanip.envs.metaworld_scene import SCENES, SceneObject
from geomanip.errors import PerceptionError
from geomanip.perception.candidates import CandidateMask, union
from geomanip.perception.mask_ops import canonical_op_name, mask_op_names
from geomanip.program.ir import PartRef

GENERIC_PART_WORDS = frozenset(
    {"body", "object", "whole", "whole body", "entire body", "surface", "area", "itself", "shape", "part"}
)
"""Part words that mean the object as a whole (its default parts)."""


@dataclass(frozen=True)
class Selection:
    """The answer of a selector.

    Attributes:
        candidate: the selected mask; a union when several candidates were merged. May be
            empty when the part is known but not visible (the parser then falls back).
        geometry_hint: a mask-operation name to apply to the mask, or None.
        members: segment ids of the candidates that make up ``candidate``.
        reason: how the selection was made, for reports.
    """

    candidate: CandidateMask
    geometry_hint: str | None = None
    members: tuple[int, ...] = ()
    reason: str = ""


class PartSelector(Protocol):
    """Chooses the candidate mask that shows ``part``."""

    def select(self, part: PartRef, obs: Observation, candidates: Sequence[CandidateMask]) -> Selection: ...


def normalise(text: str) -> str:
    """Lower case, single spaces, no leading article, ``_``/``-`` as spaces."""
    t = " ".join(text.lower().replace("_", " ").replace("-", " ").split())
    return re.sub(r"^(the|a|an) ", "", t)


def _contains_words(text: str, phrase: str) -> bool:
    return re.search(rf"(^| ){re.escape(phrase)}( |$)", text) is not None


class LabelSelector:
    """Offline selector: program words → scene part labels via a vocabulary.

    Args:
        objects: the scene's objects with their names, part words and default parts.
        all_parts: every candidate the scene can show (segment id, label), visible or not;
            with it, a known but hidden part gives an empty selection (for the parser's
            ground-truth fallback) instead of an error.
    """

    def __init__(self, objects: Sequence[SceneObject], all_parts: Sequence[CandidatePart] = ()) -> None:
        if not objects:
            raise PerceptionError("a LabelSelector needs at least one vocabulary object")
        self.objects = tuple(objects)
        self.all_parts = tuple(all_parts)

    @classmethod
    def for_metaworld(cls, task: str, all_parts: Sequence[CandidatePart] = ()) -> LabelSelector:
        """The vocabulary of a MetaWorld task (see :mod:`geomanip.envs.metaworld_scene`)."""
        short = task.removesuffix("-v3")
        if short not in SCENES:
            raise PerceptionError(f"no vocabulary for task {task!r}; valid tasks: {', '.join(SCENES)}")
        return cls(SCENES[short].objects, all_parts)

    # -------------------------------------------------------------- resolving words
    def find_object(self, obj: str) -> SceneObject:
        text = normalise(obj)
        for o in self.objects:
            if text in o.names:
                return o
        best: tuple[int, SceneObject] | None = None
        for o in self.objects:
            for name in o.names:
                if _contains_words(text, name) and (best is None or len(name) > best[0]):
                    best = (len(name), o)
        if best is None:
            known = "; ".join(", ".join(o.names) for o in self.objects)
            raise PerceptionError(f"no object in this scene is called {obj!r}; known objects: {known}")
        return best[1]

    def _resolve_part(self, o: SceneObject, text: str) -> tuple[str, ...] | None:
        if text in o.parts:
            return o.parts[text]
        if not text or text in GENERIC_PART_WORDS or text in o.names:
            return o.default
        for word in sorted(o.parts, key=len, reverse=True):
            if _contains_words(text, word):
                return o.parts[word]
        return None

    def resolve(self, part: PartRef) -> tuple[tuple[str, ...], str | None, str]:
        """(labels, geometry hint, reason) for ``part``, without looking at an image."""
        o = self.find_object(part.obj)
        text = normalise(part.part)
        if text in o.parts:
            return o.parts[text], None, f"part word {text!r}"
        if text in GENERIC_PART_WORDS or text in o.names:
            return o.default, None, f"generic part {text!r} → default parts of {o.names[0]!r}"
        hint, rest = self._split_op(text)
        if hint is not None:
            labels = self._resolve_part(o, rest)
            if labels is not None:
                return labels, hint, f"mask operation {hint!r} of {rest or 'the default parts'!r}"
        labels = self._resolve_part(o, text)
        if labels is not None:
            return labels, None, f"part word contained in {text!r}"
        known = ", ".join(sorted(o.parts))
        raise PerceptionError(
            f"no part {part.part!r} of {part.obj!r} in this scene; part words of {o.names[0]!r}: {known}; "
            f"generic words: {', '.join(sorted(GENERIC_PART_WORDS))}; mask operations: {', '.join(mask_op_names())}"
        )

    @staticmethod
    def _split_op(text: str) -> tuple[str | None, str]:
        """The longest mask-op phrase at the start of ``text`` and the rest ("of X" stripped)."""
        words = text.split()
        for n in range(len(words), 0, -1):
            op = canonical_op_name(" ".join(words[:n]))
            if op is not None:
                rest = " ".join(words[n:])
                rest = re.sub(r"^of (the )?", "", rest)
                return op, rest
        return None, text

    # -------------------------------------------------------------- selecting
    def select(self, part: PartRef, obs: Observation, candidates: Sequence[CandidateMask]) -> Selection:
        if part.is_robot:
            raise PerceptionError(f"{part.key!r} is a robot part: its geometry comes from the gripper pose")
        labels, hint, reason = self.resolve(part)
        chosen = [c for c in candidates if c.label in labels]
        if chosen:
            merged = union(chosen) if len(chosen) > 1 else chosen[0]
            return Selection(merged, hint, tuple(c.segment_id for c in chosen), reason)
        hidden = [p for p in self.all_parts if p.label in labels]
        if hidden:
            shape = candidates[0].mask.shape if candidates else obs.segmentation.shape
            empty = CandidateMask(hidden[0].segment_id, "+".join(p.label for p in hidden), np.zeros(shape, bool))
            return Selection(empty, hint, tuple(p.segment_id for p in hidden), reason + " (not visible)")
        visible = ", ".join(c.label for c in candidates) or "(none)"
        raise PerceptionError(
            f"{part.key!r} means the part(s) {', '.join(labels)}, but none is among the candidates of "
            f"camera {obs.camera!r}; candidate labels: {visible}"
        )
