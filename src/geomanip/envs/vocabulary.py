"""The scene vocabulary an environment adapter gives perception: what the scene's objects are
called and which candidate labels show their parts.

Perception (:class:`geomanip.perception.selection.LabelSelector`) is environment-agnostic: it
maps a program's free-text object and part words onto a :class:`SceneVocabulary`, which the
adapter provides (``MetaWorldEnv.scene_vocabulary()``, ``LiberoEnv.scene_vocabulary()``), or,
for callers that have no environment yet, a module-level function of the environment's
package (:func:`geomanip.envs.metaworld_scene.metaworld_vocabulary`,
:func:`geomanip.envs.libero_scene.libero_vocabulary`).

A vocabulary is offline knowledge (names, part words, colours, which objects move), never
geometry: where an object is comes from the cameras only.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from geomanip.envs.base import CandidatePart
from geomanip.errors import EnvError

__all__ = ["SceneObject", "SceneVocabulary"]


@dataclass(frozen=True)
class SceneObject:
    """An object of a scene and the words that name it and its parts.

    Attributes:
        names: words for the object (normalised: lower case, no article), most specific first:
            nouns and colour + noun phrases a person would use looking at the picture.
        parts: part word → labels of the parts it means.
        default: labels meant by a generic part word ("body", "surface", the object's name).
        colours: colour and material words that describe the object as rendered ("green"
            for the ring's handle): they pick the object out of a vague "green object".
        part_names: names that mean one part of the object when used as an object name
            ("the backboard" = the backboard of the hoop): name → a key of ``parts``.
        movable: the object is meant to be moved (grasped, pressed, turned); a vague name
            with no colour ("the object") means the scene's one movable object.
        support_op: for a support (the table), the mask operation a reference to the object
            as a whole means — ``"top surface"``: "the surface of the table", "the tabletop",
            "the plane of the table", "the table" are its top layer, whose centre is on the
            top and whose plane normal is +z (the whole table's centre lies below its top).
        category: the object's category when several instances of it can share one scene
            (LIBERO: ``"akita_black_bowl"`` for ``akita_black_bowl_1`` and ``_2``); instances
            of one category share their names, and a referring expression ("the black bowl
            next to the plate") chooses between them from geometry
            (:mod:`geomanip.perception.referring`). ``""`` when unused (MetaWorld).
        carve: how perception carves the parts this object's segmentation does not separate
            (:mod:`geomanip.perception.articulated_parts`): ``"drawers"`` (a cabinet's drawers,
            their handles, insides and openings), ``"knob"`` (a stove's knob), ``"handle"``
            (a round vessel's handle); ``""``: its part words mean its own labels.
    """

    names: tuple[str, ...]
    parts: Mapping[str, tuple[str, ...]]
    default: tuple[str, ...]
    colours: tuple[str, ...] = ()
    part_names: Mapping[str, str] = field(default_factory=dict)
    movable: bool = False
    support_op: str | None = None
    category: str = ""
    carve: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "parts", MappingProxyType(dict(self.parts)))
        object.__setattr__(self, "part_names", MappingProxyType(dict(self.part_names)))
        if not self.names:
            raise EnvError(f"a SceneObject needs at least one name (default parts {self.default})")
        unknown = sorted(set(self.part_names.values()) - set(self.parts))
        if unknown:
            raise EnvError(f"part_names of {self.names[0]!r} name unknown part words {unknown}; "
                             f"part words: {sorted(self.parts)}")


@dataclass(frozen=True)
class SceneVocabulary:
    """Everything a label selector needs to know about one scene.

    Attributes:
        objects: the scene's objects with their names, part words and default parts, in
            scene order (the order breaks ties between equally good name matches).
        all_parts: every candidate the scene can show (segment id, label), visible or not;
            empty when not known yet (no environment built).
    """

    objects: tuple[SceneObject, ...]
    all_parts: tuple[CandidatePart, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "objects", tuple(self.objects))
        object.__setattr__(self, "all_parts", tuple(self.all_parts))
        if not self.objects:
            raise EnvError("a SceneVocabulary needs at least one object")

    def with_parts(self, all_parts: tuple[CandidatePart, ...]) -> SceneVocabulary:
        """The same objects with the scene's candidate list ``all_parts``."""
        return SceneVocabulary(self.objects, tuple(all_parts))
