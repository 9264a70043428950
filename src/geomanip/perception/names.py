"""Words of free-text part names: normal forms, colours, vague nouns, geometry words, fuzziness.

A program's part names are written by a model ("the round ring of the green object", "the
bottom surface of the blue cube", "the Basketball-Hoop's rim"). :class:`LabelSelector
<geomanip.perception.selection.LabelSelector>` compares them with a scene's vocabulary in
*normal form*:

* lower case; ``_``, ``-`` and ``/`` as spaces; possessive ``'s`` dropped; other punctuation
  dropped; articles (``the``, ``a``, ``an``) dropped wherever they stand;
* every word singular (:func:`singular`: ``boxes → box``, ``shelves → shelf``,
  ``bodies → body``; ``glass``, ``bus``, ``axis`` stay);

and splits a name into *attributes* (colour and material words, :data:`COLOUR_WORDS`, and
size or shape adjectives, :data:`FILLER_WORDS`) and the *noun* (the remaining words), so that
"the small orange ball" is the noun "ball" with the colour "orange".

Geometry words of a part (:data:`PART_GEOMETRY`) name a mask operation applied to the
object's parts: "bottom surface" → ``bottom surface``, "edge" / "opening" / "ring" → ``rim``,
"side" → the whole mask. Every mask-operation name and alias of
:mod:`geomanip.perception.mask_ops` is a geometry word too.

Fuzzy matching is word by word: two words match when their edit distance
(:func:`edit_distance`, Levenshtein) is at most :func:`allowed_edits` of the shorter one
(0 below 4 letters, 1 up to 5, else 2).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from types import MappingProxyType

from geomanip.perception.mask_ops import canonical_op_name

ARTICLES = frozenset({"the", "a", "an"})

COLOUR_WORDS = frozenset(
    {
        "red", "green", "blue", "yellow", "orange", "brown", "black", "white", "grey", "gray",
        "silver", "purple", "violet", "pink", "gold", "golden", "beige", "tan", "navy", "cyan",
        "teal", "maroon", "crimson", "scarlet", "dark", "light", "bright", "pale", "wooden",
        "wood", "metal", "metallic", "steel", "plastic", "colored", "coloured", "reddish",
        "greenish", "bluish", "orangish", "brownish", "greyish", "grayish", "dark red",
    }
)  # fmt: skip
"""Colour and material words: attributes that pick an object out by how it looks."""

FILLER_WORDS = frozenset(
    {
        "small", "little", "tiny", "large", "big", "tall", "short", "long", "round", "square",
        "cylindrical", "circular", "spherical", "rectangular", "cubic", "thin", "thick", "flat",
        "vertical", "horizontal", "upright", "standing", "hollow", "shaped", "like", "looking",
        "main", "whole", "entire", "same", "given", "target", "visible", "nearby", "closest",
        "outer", "inner", "outermost", "innermost",
    }
)  # fmt: skip
"""Size and shape adjectives, ignored when nouns are compared ("round" in "round ring" still
counts in an exact name match)."""

VAGUE_NOUNS = frozenset(
    {
        "object", "thing", "item", "one", "piece", "entity", "toy", "shape", "stuff", "model",
        "element", "component", "target object", "object part",
    }
)  # fmt: skip
"""Nouns that say nothing about which object: "the green object" is chosen by its colour."""

ROBOT_WORDS = frozenset(
    {
        "robot", "gripper", "end effector", "effector", "robot arm", "robot hand", "hand",
        "finger", "fingertip", "claw", "manipulator", "tcp", "tool center point", "robotic arm",
        "sawyer", "robot gripper", "pincher", "jaw",
    }
)  # fmt: skip
"""Words for the robot itself, whose geometry comes from the gripper pose, not perception."""

GENERIC_PART_WORDS = frozenset(
    {
        "body", "object", "whole", "whole body", "entire body", "surface", "area", "itself",
        "shape", "part", "whole object", "entire object", "main body", "outer surface",
        "exterior", "outside", "overall shape", "geometry", "volume", "mass", "structure",
        "all", "entire", "point cloud", "cloud", "mesh", "center of mass", "centroid",
    }
)  # fmt: skip
"""Part words that mean the object as a whole (its default parts)."""

PROTRUDING_PART_WORDS = frozenset(
    {
        "tab", "grip", "knob", "lever", "handle", "handgrip", "hand grip", "pull", "lug", "ear",
        "nub", "tang", "toggle", "paddle", "thumb tab", "finger tab", "pull tab", "grab",
        "grab handle", "protrusion", "projection", "stem", "arm",
    }
)  # fmt: skip
"""Words for a small part sticking out of an object, by which it is taken ("the green tab of
the ring"): an object that has no part of that name but has a handle-like part
(:data:`HANDLE_PART_WORDS`) means that part. ("loop" is a geometry word, the mask's rim.)"""

HANDLE_PART_WORDS = ("handle", "grip", "lever", "knob", "tab", "handgrip")
"""An object's handle-like part words, most likely first (the part a protruding-part word
means)."""

PART_GEOMETRY: Mapping[str, str] = MappingProxyType(
    {
        # layers read from depth (mask_ops.DEPTH_OPS)
        "top": "top surface",
        "upper side": "top surface",
        "top area": "top surface",
        "top plane": "top surface",
        "top board": "top surface",
        "lid": "top surface",
        "roof": "top surface",
        "bottom": "bottom surface",
        "base": "bottom surface",
        "foot": "bottom surface",
        "bottom area": "bottom surface",
        "bottom plane": "bottom surface",
        "under side": "bottom surface",
        "lower side": "bottom surface",
        "floor": "bottom surface",
        "front": "front face",
        "front side": "front face",
        "front area": "front face",
        "front edge": "front face",
        "facade": "front face",
        "back": "back face",
        "rear": "back face",
        "back side": "back face",
        "rear side": "back face",
        "back edge": "back face",
        "back wall": "back face",
        # the boundary band of the mask
        "edge": "rim",
        "lip": "rim",
        "perimeter": "rim",
        "periphery": "rim",
        "circumference": "rim",
        "outer edge": "rim",
        "opening": "rim",
        "hole": "rim",
        "mouth": "rim",
        "ring": "rim",
        "round ring": "rim",
        "annulus": "rim",
        "loop": "rim",
        "circle": "rim",
        # sides, ends, middles
        "left face": "left edge",
        "left surface": "left edge",
        "left wall": "left edge",
        "right face": "right edge",
        "right surface": "right edge",
        "right wall": "right edge",
        "nose": "tip",
        "point end": "tip",
        "core": "center region",
        "inside": "center region",
        "middle part": "center region",
        "central part": "center region",
        "side": "whole",
        "face": "whole",
        "wall": "whole",
    }
)
"""Geometry words of a part that mean a mask operation on the object's parts (besides every
name :func:`~geomanip.perception.mask_ops.canonical_op_name` knows)."""

_IRREGULAR = MappingProxyType(
    {
        "shelves": "shelf", "knives": "knife", "leaves": "leaf", "halves": "half",
        "feet": "foot", "teeth": "tooth", "mice": "mouse", "people": "person",
        "dice": "die", "axes": "axis", "vertices": "vertex", "indices": "index",
    }
)  # fmt: skip
_KEEP_S = ("ss", "us", "is", "ous", "ics")


def singular(word: str) -> str:
    """A word's singular by simple English rules (irregulars first; ``-ies → -y``,
    ``-(ss|x|ch|sh)es → -$1``, else a final ``s`` dropped unless ``-ss``, ``-us``, ``-is``:
    ``cases → case``, ``boxes → box``)."""
    if word in _IRREGULAR:
        return _IRREGULAR[word]
    if len(word) <= 3 or not word.endswith("s") or word.endswith(_KEEP_S):
        return word
    if word.endswith("ies") and len(word) > 4:
        return word[:-3] + "y"
    if re.search(r"(ss|x|ch|sh)es$", word):
        return word[:-2]
    return word[:-1]


_PUNCT = re.compile(r"[^a-z0-9 ]+")


def words_of(text: str) -> list[str]:
    """The normal form of ``text`` as a list of words (see the module docstring)."""
    t = text.lower().replace("_", " ").replace("-", " ").replace("/", " ")
    t = re.sub(r"['’]s\b", "", t)
    t = _PUNCT.sub(" ", t)
    return [singular(w) for w in t.split() if w not in ARTICLES]


def normal_form(text: str) -> str:
    """``text`` in normal form, words joined by single spaces."""
    return " ".join(words_of(text))


def split_attributes(words: list[str]) -> tuple[tuple[str, ...], str]:
    """(colour words, noun) of a normal-form name: colours are :data:`COLOUR_WORDS`, the noun
    is what remains after colours and :data:`FILLER_WORDS` are removed."""
    colours = tuple(w for w in words if w in COLOUR_WORDS)
    noun = " ".join(w for w in words if w not in COLOUR_WORDS and w not in FILLER_WORDS)
    return colours, noun


def contains_words(text: str, phrase: str) -> bool:
    """Whether ``phrase`` occurs in ``text`` as whole words."""
    return bool(phrase) and re.search(rf"(^| ){re.escape(phrase)}( |$)", text) is not None


def edit_distance(a: str, b: str) -> int:
    """The Levenshtein distance between ``a`` and ``b`` (insertions, deletions, substitutions)."""
    if a == b:
        return 0
    if len(a) < len(b):
        a, b = b, a
    prev = list(range(len(b) + 1))
    for i, ca in enumerate(a, start=1):
        cur = [i]
        for j, cb in enumerate(b, start=1):
            cur.append(min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (ca != cb)))
        prev = cur
    return prev[-1]


def allowed_edits(a: str, b: str) -> int:
    """Edits allowed between two words for a fuzzy match: 0 below 4 letters, 1 up to 5, else 2
    (of the shorter word)."""
    n = min(len(a), len(b))
    return 0 if n < 4 else 1 if n <= 5 else 2


def words_match(a: str, b: str) -> bool:
    """Two words are equal up to :func:`allowed_edits` edits."""
    return edit_distance(a, b) <= allowed_edits(a, b)


def fuzzy_score(text: str, name: str) -> float:
    """Word overlap of two normal-form phrases with fuzzy word equality: the number of words of
    ``text`` that match a word of ``name``, over the larger word count (0 … 1)."""
    tw, nw = text.split(), name.split()
    if not tw or not nw:
        return 0.0
    hits = sum(1 for w in tw if any(words_match(w, v) for v in nw))
    return hits / max(len(tw), len(nw))


def geometry_op(phrase: str) -> str | None:
    """The mask operation a part's geometry phrase names (normal form), or None.

    :data:`PART_GEOMETRY` first, then every name :func:`canonical_op_name` knows; ``"whole"``
    for words that mean the entire mask ("side")."""
    if phrase in PART_GEOMETRY:
        return PART_GEOMETRY[phrase]
    return canonical_op_name(phrase)


def is_robot_name(text: str) -> bool:
    """Whether a normal-form object name means the robot ("the gripper", "end effector")."""
    return text in ROBOT_WORDS or any(contains_words(text, w) for w in ROBOT_WORDS)
