"""Per-task part labels of the MetaWorld scenes: which rendered geoms form which candidate mask,
and which words name them.

Each task's objects are split into *parts*, the unit a class-agnostic segmenter would give
(the door panel, its handle, its hinge pins). A part is a set of visual geoms read from the
model: the geoms of one body whose mesh or geom name is listed, or, with ``rest=True``, the
body's visual geoms that no other part of that body claims. Labels are the body name, or
``"<body>.<mesh>"`` where a body is split, so each label can be traced to the XML.

The robot (every body under ``base``, plus the mocap), the floor and the retaining walls are
not candidates: their pixels are background. The table (``tablelink``) is a candidate.

The vocabulary is offline knowledge for :class:`geomanip.perception.selection.LabelSelector`:
object words, part words and each object's default part (what "the body of the hoop" means).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType


@dataclass(frozen=True)
class ScenePart:
    """A candidate part of a scene.

    Attributes:
        label: the candidate's label, e.g. ``"hooplink"`` or ``"door_link.handle"``.
        body: the body whose visual geoms (that body only, not its children) form the part.
        meshes: mesh or geom names selecting the body's geoms; empty with ``rest=False``
            means the whole body.
        rest: also take the body's visual geoms that no other part of the body lists.
        subtree: take the visual geoms of the body and all its descendants (for objects
            whose geoms sit in unnamed child bodies); ``meshes`` and ``rest`` are then unused.
        carve_from: the label of an earlier part whose pixels this part takes over where their
            surface point lies in ``region`` (a region of one mesh, e.g. one shelf level).
        region: ``(centre, half_size)`` of a box in ``body``'s frame, metres (with
            ``carve_from``).
    """

    label: str
    body: str
    meshes: tuple[str, ...] = ()
    rest: bool = False
    subtree: bool = False
    carve_from: str | None = None
    region: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None


@dataclass(frozen=True)
class SceneObject:
    """An object of a scene and the words that name it and its parts.

    Attributes:
        names: words for the object (normalised: lower case, no article), most specific first.
        parts: part word → labels of the parts it means.
        default: labels meant by a generic part word ("body", "surface", the object's name).
    """

    names: tuple[str, ...]
    parts: Mapping[str, tuple[str, ...]]
    default: tuple[str, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "parts", MappingProxyType(dict(self.parts)))


@dataclass(frozen=True)
class SceneSpec:
    """All candidate parts of one task's scene and their vocabulary."""

    parts: tuple[ScenePart, ...]
    objects: tuple[SceneObject, ...]
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(p.label for p in self.parts)


TABLE_PART = ScenePart("tablelink", "tablelink")
TABLE_OBJECT = SceneObject(
    names=("table", "tabletop", "table top"),
    parts={"surface": ("tablelink",), "top": ("tablelink",), "tabletop": ("tablelink",)},
    default=("tablelink",),
)


def _spec(parts: tuple[ScenePart, ...], objects: tuple[SceneObject, ...]) -> SceneSpec:
    return SceneSpec(parts=(*parts, TABLE_PART), objects=(*objects, TABLE_OBJECT))


_BUTTON = _spec(
    (
        ScenePart("button", "button", ("stopbutton",)),
        ScenePart("button.rod", "button", rest=True),
        ScenePart("buttonbox", "buttonbox"),
    ),
    (
        SceneObject(
            names=("red button", "button"),
            parts={
                "button": ("button",),
                "face": ("button",),
                "top": ("button",),
                "cap": ("button",),
                "rod": ("button.rod",),
                "stem": ("button.rod",),
            },
            default=("button",),
        ),
        SceneObject(
            names=("button box", "buttonbox", "box", "frame", "housing"),
            parts={"box": ("buttonbox",), "frame": ("buttonbox",)},
            default=("buttonbox",),
        ),
    ),
)

_DOOR = _spec(
    (
        ScenePart("door_link.door", "door_link", ("door",)),
        ScenePart("door_link.handle", "door_link", ("door_handle", "handle_base")),
        ScenePart("door_link.hinge", "door_link", rest=True),
        ScenePart("doorlockB", "doorlockB"),
    ),
    (
        SceneObject(
            names=("door",),
            parts={
                "door": ("door_link.door",),
                "panel": ("door_link.door",),
                "handle": ("door_link.handle",),
                "knob": ("door_link.handle",),
                "hinge": ("door_link.hinge",),
                "axis": ("door_link.hinge",),
            },
            default=("door_link.door",),
        ),
        SceneObject(
            names=("safe", "cabinet", "frame", "box"),
            parts={"frame": ("doorlockB",), "body": ("doorlockB",)},
            default=("doorlockB",),
        ),
    ),
)

_FAUCET = _spec(
    (
        ScenePart("faucet_link2.head", "faucet_link2", ("faucethead",)),
        ScenePart("faucet_link2.handle", "faucet_link2", ("faucethandle1",), rest=True),
        ScenePart("faucet_link", "faucet_link"),
    ),
    (
        SceneObject(
            names=("faucet", "tap"),
            parts={
                "handle": ("faucet_link2.handle",),
                "lever": ("faucet_link2.handle",),
                "knob": ("faucet_link2.handle",),
                "head": ("faucet_link2.head",),
                "spout": ("faucet_link2.head",),
                "top": ("faucet_link2.head",),
                "axis": ("faucet_link2.head",),
                "base": ("faucet_link",),
            },
            default=("faucet_link2.head", "faucet_link2.handle", "faucet_link"),
        ),
    ),
)

SCENES: Mapping[str, SceneSpec] = MappingProxyType(
    {
        "basketball": _spec(
            (
                ScenePart("basketball", "basketball"),
                ScenePart("hooplink", "hooplink"),
                ScenePart("backboardlink.pole", "backboardlink", ("pole",)),
                ScenePart("backboardlink.backboard", "backboardlink", rest=True),
            ),
            (
                SceneObject(
                    names=("basketball", "ball"),
                    parts={"ball": ("basketball",)},
                    default=("basketball",),
                ),
                SceneObject(
                    names=("basketball hoop", "hoop", "basket", "net", "goal"),
                    parts={
                        "rim": ("hooplink",),
                        "hoop": ("hooplink",),
                        "ring": ("hooplink",),
                        "opening": ("hooplink",),
                        "hole": ("hooplink",),
                        "backboard": ("backboardlink.backboard",),
                        "board": ("backboardlink.backboard",),
                        "pole": ("backboardlink.pole",),
                        "stand": ("backboardlink.pole",),
                        "post": ("backboardlink.pole",),
                    },
                    default=("hooplink",),
                ),
            ),
        ),
        "shelf-place": _spec(
            (
                ScenePart("obj", "obj"),
                ScenePart("shelf", "shelf", subtree=True),
                # The middle level: its board (top at z = 0.25 m in the shelf frame, from the
                # collision box) and the space above it, where the goal is (z = 0.30 m).
                ScenePart(
                    "shelf.middle",
                    "shelf",
                    carve_from="shelf",
                    region=((0.0, -0.015, 0.30), (0.11, 0.10, 0.07)),
                ),
            ),
            (
                SceneObject(
                    names=("blue cube", "cube", "block", "box", "object"),
                    parts={"cube": ("obj",), "block": ("obj",)},
                    default=("obj",),
                ),
                SceneObject(
                    names=("shelf", "rack"),
                    parts={
                        "middle stack": ("shelf.middle",),
                        "middle shelf": ("shelf.middle",),
                        "middle level": ("shelf.middle",),
                        "middle layer": ("shelf.middle",),
                        "middle": ("shelf.middle",),
                        "stack": ("shelf.middle",),
                        "frame": ("shelf",),
                    },
                    default=("shelf", "shelf.middle"),
                ),
            ),
        ),
        "button-press": _BUTTON,
        "button-press-topdown": _BUTTON,
        "handle-press": _spec(
            (
                ScenePart("handle_link.grip", "handle_link", ("handle_press_grip",)),
                ScenePart("handle_link.lever", "handle_link", rest=True),
                ScenePart("hdlprs", "hdlprs"),
            ),
            (
                SceneObject(
                    names=("red handle", "handle", "lever"),
                    parts={
                        "grip": ("handle_link.grip",),
                        "end": ("handle_link.grip",),
                        "top": ("handle_link.grip",),
                        "handle": ("handle_link.grip",),
                        "lever": ("handle_link.lever",),
                        "arm": ("handle_link.lever",),
                    },
                    default=("handle_link.grip",),
                ),
                SceneObject(
                    names=("handle press", "box", "base", "housing"),
                    parts={"base": ("hdlprs",), "box": ("hdlprs",)},
                    default=("hdlprs",),
                ),
            ),
        ),
        "assembly": _spec(
            (
                ScenePart("asmbly_peg.ring", "asmbly_peg", ("assembly_peg_ring",)),
                ScenePart("asmbly_peg.handle", "asmbly_peg", ("WrenchHandle",)),
                ScenePart("asmbly_peg.neck", "asmbly_peg", rest=True),
                ScenePart("peg", "peg"),
            ),
            (
                SceneObject(
                    names=("round ring", "ring", "nut", "round nut", "wrench"),
                    parts={
                        "ring": ("asmbly_peg.ring",),
                        "round ring": ("asmbly_peg.ring",),
                        "hole": ("asmbly_peg.ring",),
                        "opening": ("asmbly_peg.ring",),
                        "rim": ("asmbly_peg.ring",),
                        "handle": ("asmbly_peg.handle",),
                        "green handle": ("asmbly_peg.handle",),
                        "neck": ("asmbly_peg.neck",),
                    },
                    default=("asmbly_peg.ring",),
                ),
                SceneObject(
                    names=("red stick", "stick", "peg", "red peg", "pole", "rod"),
                    parts={"stick": ("peg",), "top": ("peg",), "axis": ("peg",)},
                    default=("peg",),
                ),
            ),
        ),
        "door-open": _DOOR,
        "door-close": _DOOR,
        "faucet-open": _FAUCET,
        "faucet-close": _FAUCET,
        "hammer": _spec(
            (
                ScenePart("hammer.handle", "hammer", ("HammerHandle",)),
                ScenePart("hammer.head", "hammer", rest=True),
                ScenePart("nail_link", "nail_link"),
                ScenePart("hammerblock", "hammerblock"),
            ),
            (
                SceneObject(
                    names=("hammer",),
                    parts={
                        "handle": ("hammer.handle",),
                        "grip": ("hammer.handle",),
                        "head": ("hammer.head",),
                        "face": ("hammer.head",),
                        "striking face": ("hammer.head",),
                    },
                    default=("hammer.handle", "hammer.head"),
                ),
                SceneObject(
                    names=("nail", "peg", "pin"),
                    parts={"head": ("nail_link",), "nail": ("nail_link",)},
                    default=("nail_link",),
                ),
                SceneObject(
                    names=("block", "box", "wall", "wooden block"),
                    parts={"block": ("hammerblock",), "surface": ("hammerblock",)},
                    default=("hammerblock",),
                ),
            ),
        ),
    }
)
"""Task name (without ``-v3``) → its scene's parts and vocabulary."""
