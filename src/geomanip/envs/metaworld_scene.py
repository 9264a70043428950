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
object words, part words and each object's default part (what "the body of the hoop" means),
served as a :class:`~geomanip.envs.vocabulary.SceneVocabulary` by
:func:`metaworld_vocabulary` (and ``MetaWorldEnv.scene_vocabulary()``). :class:`SceneObject`
lives in :mod:`geomanip.envs.vocabulary` and is re-exported here.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

from geomanip.envs.base import CandidatePart
from geomanip.envs.vocabulary import SceneObject, SceneVocabulary
from geomanip.errors import EnvError

__all__ = ["SCENES", "TABLE_OBJECT", "TABLE_PART", "SceneObject", "ScenePart", "SceneSpec",
           "metaworld_vocabulary"]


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
            surface point lies in ``region`` (a region of one mesh, e.g. one shelf level). The
            region is placed from the cameras alone: the source part's own back-projected
            points give its upright frame (:func:`geomanip.perception.frame_fit.fit_upright_frame`).
        region: ``(centre, half_size)`` of a box in the source part's *fitted* frame, metres
            (with ``carve_from``): origin at the bottom centre of the source's front face
            (centred across its width, on its front face, at the height of ``support``),
            ``x`` along the width (world ``+x`` for an unyawed object), ``y`` from the front
            face toward the back, ``z`` up. A pixel of the source is the part's when
            ``|q − centre| ≤ half_size`` per axis for its surface point ``q`` in that frame.
        support: the label of the part the source stands on (the table): the median height of
            its points near the source is the fitted frame's bottom (with ``carve_from``;
            ``None`` takes the source's own lowest points).
    """

    label: str
    body: str
    meshes: tuple[str, ...] = ()
    rest: bool = False
    subtree: bool = False
    carve_from: str | None = None
    region: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    support: str | None = None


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
    names=(
        "table", "tabletop", "table top", "table surface", "wooden table", "brown table",
        "workspace", "work space", "work surface", "worktable", "work table", "desk", "ground",
        "floor", "surface", "countertop", "counter", "workbench", "bench",
    ),
    parts={"surface": ("tablelink",), "top": ("tablelink",), "tabletop": ("tablelink",),
           "table top": ("tablelink",), "top surface": ("tablelink",), "plane": ("tablelink",)},
    default=("tablelink",),
    colours=("brown", "wooden", "wood"),
    support_op="top surface",
)


def _spec(parts: tuple[ScenePart, ...], objects: tuple[SceneObject, ...]) -> SceneSpec:
    return SceneSpec(parts=(*parts, TABLE_PART), objects=(*objects, TABLE_OBJECT))


_BUTTON_PARTS = {
    "button": ("button",),
    "face": ("button",),
    "front face": ("button",),
    "top": ("button",),
    "cap": ("button",),
    "head": ("button",),
    "surface": ("button",),
    "red button": ("button",),
    "rod": ("button.rod",),
    "stem": ("button.rod",),
    "shaft": ("button.rod",),
    "plunger": ("button.rod",),
}


def _button_box(colours: tuple[str, ...]) -> SceneObject:
    return SceneObject(
        names=(
            "button box", "buttonbox", "box", "frame", "housing", "casing", "case", "panel",
            "button housing", "button base", "base", "device", "machine", "button panel",
            *(f"{c} box" for c in colours),
        ),
        parts={"box": ("buttonbox",), "frame": ("buttonbox",), "housing": ("buttonbox",),
               "base": ("buttonbox",), "casing": ("buttonbox",)},
        default=("buttonbox",),
        colours=colours,
    )


_RED_BUTTON = SceneObject(
    names=("red button", "button", "push button", "pushbutton", "red push button", "switch",
           "red switch", "knob", "red knob", "press button", "red cap", "stop button"),
    parts=_BUTTON_PARTS,
    default=("button",),
    colours=("red",),
    movable=True,
)

_BUTTON = _spec(
    (
        ScenePart("button", "button", ("stopbutton",)),
        ScenePart("button.rod", "button", rest=True),
        ScenePart("buttonbox", "buttonbox"),
    ),
    (_RED_BUTTON, _button_box(("yellow", "black"))),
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
            names=("door", "safe door", "door panel", "panel", "cabinet door", "black door",
                   "dark door", "grey door", "gray door", "front door", "vault door"),
            parts={
                "door": ("door_link.door",),
                "panel": ("door_link.door",),
                "door panel": ("door_link.door",),
                "handle": ("door_link.handle",),
                "door handle": ("door_link.handle",),
                "knob": ("door_link.handle",),
                "door knob": ("door_link.handle",),
                "doorknob": ("door_link.handle",),
                "grip": ("door_link.handle",),
                "bar": ("door_link.handle",),
                "hinge": ("door_link.hinge",),
                "axis": ("door_link.hinge",),
                "pivot": ("door_link.hinge",),
            },
            default=("door_link.door",),
            colours=("black", "dark", "grey", "gray", "navy"),
            part_names={"handle": "handle", "door handle": "handle", "knob": "knob",
                        "door knob": "knob", "doorknob": "knob", "silver handle": "handle",
                        "grey handle": "handle", "gray handle": "handle", "metal handle": "handle",
                        "hinge": "hinge", "door hinge": "hinge"},
            movable=True,
        ),
        SceneObject(
            names=("safe", "cabinet", "frame", "box", "door frame", "safe body", "lock",
                   "locker", "vault", "black box", "black safe", "dark safe", "grey safe",
                   "strongbox", "housing"),
            parts={"frame": ("doorlockB",), "body": ("doorlockB",), "box": ("doorlockB",)},
            default=("doorlockB",),
            colours=("black", "dark", "grey", "gray", "navy"),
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
            names=("faucet", "tap", "water tap", "faucet tap", "grey faucet", "gray faucet",
                   "silver faucet", "metal faucet", "spigot", "valve"),
            parts={
                "handle": ("faucet_link2.handle",),
                "faucet handle": ("faucet_link2.handle",),
                "red handle": ("faucet_link2.handle",),
                "lever": ("faucet_link2.handle",),
                "knob": ("faucet_link2.handle",),
                "valve": ("faucet_link2.handle",),
                "grip": ("faucet_link2.handle",),
                "arm": ("faucet_link2.handle",),
                "head": ("faucet_link2.head",),
                "faucet head": ("faucet_link2.head",),
                "spout": ("faucet_link2.head",),
                "nozzle": ("faucet_link2.head",),
                "top": ("faucet_link2.head",),
                "axis": ("faucet_link2.head",),
                "hub": ("faucet_link2.head",),
                "base": ("faucet_link",),
                "stand": ("faucet_link",),
                "pipe": ("faucet_link",),
                "pillar": ("faucet_link",),
                "post": ("faucet_link",),
                "riser": ("faucet_link",),
                "column": ("faucet_link",),
                "pedestal": ("faucet_link",),
            },
            default=("faucet_link2.head", "faucet_link2.handle", "faucet_link"),
            colours=("grey", "gray", "silver", "metal", "metallic", "red"),
            part_names={"handle": "handle", "faucet handle": "faucet handle",
                        "red handle": "red handle", "lever": "lever", "red lever": "lever",
                        "knob": "knob", "red knob": "knob", "tap handle": "handle",
                        "spout": "spout", "faucet head": "faucet head", "faucet base": "base"},
            movable=True,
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
                    names=("basketball", "ball", "orange ball", "orange basketball", "sphere",
                           "orange sphere", "round ball", "small ball", "brown ball"),
                    parts={"ball": ("basketball",), "sphere": ("basketball",)},
                    default=("basketball",),
                    colours=("orange", "brown"),
                    movable=True,
                ),
                SceneObject(
                    names=("basketball hoop", "hoop", "basket", "net", "goal", "red hoop",
                           "basketball net", "basketball basket", "basketball goal", "red ring",
                           "ring", "rim", "red rim", "target"),
                    parts={
                        "rim": ("hooplink",),
                        "hoop": ("hooplink",),
                        "ring": ("hooplink",),
                        "opening": ("hooplink",),
                        "hole": ("hooplink",),
                        "net": ("hooplink",),
                        "basket": ("hooplink",),
                        "edge": ("hooplink",),
                        "mouth": ("hooplink",),
                        "circle": ("hooplink",),
                        "backboard": ("backboardlink.backboard",),
                        "board": ("backboardlink.backboard",),
                        "pole": ("backboardlink.pole",),
                        "stand": ("backboardlink.pole",),
                        "post": ("backboardlink.pole",),
                        "support": ("backboardlink.pole",),
                    },
                    default=("hooplink",),
                    colours=("red",),
                    part_names={"backboard": "backboard", "board": "board",
                                "white backboard": "backboard", "white board": "board",
                                "pole": "pole", "grey pole": "pole", "gray pole": "pole",
                                "stand": "stand", "post": "post", "hoop pole": "pole",
                                "hoop stand": "stand"},
                ),
            ),
        ),
        "shelf-place": _spec(
            (
                ScenePart("obj", "obj"),
                ScenePart("shelf", "shelf", subtree=True),
                # The middle level: its board (top at 0.248 m above the table) and the space
                # above it, where the goal is (0.30 m up, 0.11 m behind the front face), in the
                # shelf's frame fitted from its own points (origin: bottom centre of the front
                # face; the boards' front edges are the front, 0.11 m before the body origin).
                # Across: ±0.11 m, half-way between the side walls' inner (±0.10) and outer
                # (±0.12) faces; depth: the board's front edge (0) to the back wall's inner
                # face (0.19); height 0.23–0.37 m.
                ScenePart(
                    "shelf.middle",
                    "shelf",
                    carve_from="shelf",
                    region=((0.0, 0.095, 0.30), (0.11, 0.10, 0.07)),
                    support="tablelink",
                ),
            ),
            (
                SceneObject(
                    names=("blue cube", "cube", "block", "box", "object", "blue block",
                           "blue box", "blue object", "puck", "blue puck", "small cube",
                           "small block", "blue thing", "item"),
                    parts={"cube": ("obj",), "block": ("obj",), "box": ("obj",), "puck": ("obj",)},
                    default=("obj",),
                    colours=("blue",),
                    movable=True,
                ),
                SceneObject(
                    names=("shelf", "rack", "bookshelf", "book shelf", "bookcase", "shelves",
                           "shelving unit", "shelf unit", "wooden shelf", "brown shelf",
                           "cabinet", "cupboard", "wooden rack", "shelving"),
                    parts={
                        "middle stack": ("shelf.middle",),
                        "middle shelf": ("shelf.middle",),
                        "middle level": ("shelf.middle",),
                        "middle layer": ("shelf.middle",),
                        "middle compartment": ("shelf.middle",),
                        "middle tier": ("shelf.middle",),
                        "middle": ("shelf.middle",),
                        "stack": ("shelf.middle",),
                        "opening": ("shelf.middle",),
                        "shelf opening": ("shelf.middle",),
                        "compartment": ("shelf.middle",),
                        "slot": ("shelf.middle",),
                        "cavity": ("shelf.middle",),
                        "space": ("shelf.middle",),
                        "gap": ("shelf.middle",),
                        "hole": ("shelf.middle",),
                        "inside": ("shelf.middle",),
                        "interior": ("shelf.middle",),
                        "cubby": ("shelf.middle",),
                        "shelf board": ("shelf.middle",),
                        "board": ("shelf.middle",),
                        "level": ("shelf.middle",),
                        "goal": ("shelf.middle",),
                        "target": ("shelf.middle",),
                        "frame": ("shelf",),
                        "side": ("shelf",),
                    },
                    default=("shelf", "shelf.middle"),
                    colours=("brown", "wooden", "wood", "beige", "tan"),
                    part_names={"middle shelf": "middle shelf", "shelf opening": "opening",
                                "compartment": "compartment", "middle compartment": "compartment",
                                "shelf compartment": "compartment", "opening": "opening"},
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
                    names=("red handle", "handle", "lever", "red lever", "press handle",
                           "handle bar", "red grip", "red bar", "bar", "arm"),
                    parts={
                        "grip": ("handle_link.grip",),
                        "end": ("handle_link.grip",),
                        "top": ("handle_link.grip",),
                        "handle": ("handle_link.grip",),
                        "red handle": ("handle_link.grip",),
                        "red grip": ("handle_link.grip",),
                        "knob": ("handle_link.grip",),
                        "lever": ("handle_link.lever",),
                        "arm": ("handle_link.lever",),
                        "shaft": ("handle_link.lever",),
                        "stem": ("handle_link.lever",),
                    },
                    default=("handle_link.grip",),
                    colours=("red",),
                    movable=True,
                ),
                SceneObject(
                    names=("handle press", "box", "base", "housing", "grey box", "gray box",
                           "black box", "handle base", "machine", "device", "press", "casing",
                           "case", "handle box", "grey base", "gray base"),
                    parts={"base": ("hdlprs",), "box": ("hdlprs",), "housing": ("hdlprs",)},
                    default=("hdlprs",),
                    colours=("grey", "gray", "black", "dark"),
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
                    names=("round ring", "ring", "nut", "round nut", "wrench", "green object",
                           "green wrench", "grey ring", "gray ring", "silver ring", "metal ring",
                           "washer", "hex nut", "annulus", "loop"),
                    parts={
                        "ring": ("asmbly_peg.ring",),
                        "round ring": ("asmbly_peg.ring",),
                        "hole": ("asmbly_peg.ring",),
                        "opening": ("asmbly_peg.ring",),
                        "rim": ("asmbly_peg.ring",),
                        "annulus": ("asmbly_peg.ring",),
                        "loop": ("asmbly_peg.ring",),
                        "head": ("asmbly_peg.ring",),
                        "nut": ("asmbly_peg.ring",),
                        "center hole": ("asmbly_peg.ring",),
                        "handle": ("asmbly_peg.handle",),
                        "green handle": ("asmbly_peg.handle",),
                        "grip": ("asmbly_peg.handle",),
                        "green part": ("asmbly_peg.handle",),
                        "stem": ("asmbly_peg.handle",),
                        "neck": ("asmbly_peg.neck",),
                    },
                    default=("asmbly_peg.ring",),
                    colours=("green", "grey", "gray", "silver", "metal", "metallic"),
                    part_names={"green handle": "green handle", "handle": "handle",
                                "wrench handle": "handle", "ring handle": "handle",
                                "green grip": "grip", "grip": "grip"},
                    movable=True,
                ),
                SceneObject(
                    names=("red stick", "stick", "peg", "red peg", "pole", "rod", "red pole",
                           "red rod", "red cylinder", "cylinder", "post", "red post", "pin",
                           "red pin", "column", "shaft", "spindle", "target peg"),
                    parts={"stick": ("peg",), "top": ("peg",), "axis": ("peg",), "peg": ("peg",),
                           "pole": ("peg",), "rod": ("peg",), "tip": ("peg",)},
                    default=("peg",),
                    colours=("red", "maroon", "dark red"),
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
                    names=("hammer", "red hammer", "mallet", "tool"),
                    parts={
                        "handle": ("hammer.handle",),
                        "hammer handle": ("hammer.handle",),
                        "red handle": ("hammer.handle",),
                        "grip": ("hammer.handle",),
                        "shaft": ("hammer.handle",),
                        "shank": ("hammer.handle",),
                        "head": ("hammer.head",),
                        "hammer head": ("hammer.head",),
                        "face": ("hammer.head",),
                        "striking face": ("hammer.head",),
                        "striking surface": ("hammer.head",),
                        "striking end": ("hammer.head",),
                        "metal head": ("hammer.head",),
                    },
                    default=("hammer.handle", "hammer.head"),
                    colours=("red", "grey", "gray", "silver", "metal"),
                    part_names={"hammer handle": "handle", "red handle": "handle",
                                "hammer head": "head", "hammerhead": "head"},
                    movable=True,
                ),
                SceneObject(
                    names=("nail", "peg", "pin", "grey nail", "gray nail", "metal nail",
                           "silver nail", "screw", "bolt", "spike", "stud", "nail peg"),
                    parts={"head": ("nail_link",), "nail": ("nail_link",), "top": ("nail_link",),
                           "nail head": ("nail_link",), "end": ("nail_link",), "tip": ("nail_link",)},
                    default=("nail_link",),
                    colours=("grey", "gray", "silver", "metal", "metallic"),
                    part_names={"nail head": "nail head"},
                ),
                SceneObject(
                    names=("block", "box", "wall", "wooden block", "wooden box", "peg board",
                           "pegboard", "board", "wood block", "wooden board", "brown box",
                           "brown block", "crate", "nail board", "wooden wall", "target box",
                           "cube", "wooden cube"),
                    parts={"block": ("hammerblock",), "surface": ("hammerblock",),
                           "box": ("hammerblock",), "face": ("hammerblock",)},
                    default=("hammerblock",),
                    colours=("brown", "wooden", "wood", "beige", "tan"),
                ),
            ),
        ),
    }
)
"""Task name (without ``-v3``) → its scene's parts and vocabulary."""


def metaworld_vocabulary(task: str, all_parts: Sequence[CandidatePart] = ()) -> SceneVocabulary:
    """The scene vocabulary of a MetaWorld task, for callers with no environment yet (an
    environment gives the same objects, with its candidate list, through
    ``MetaWorldEnv.scene_vocabulary()``).

    Args:
        task: the task name, with or without ``-v3`` ("basketball", "door-open-v3").
        all_parts: every candidate the scene can show, when known.

    Raises:
        EnvError: an unknown task; lists the valid ones.
    """
    short = task.removesuffix("-v3")
    if short not in SCENES:
        raise EnvError(f"no vocabulary for MetaWorld task {task!r}; valid tasks: {', '.join(SCENES)}")
    return SceneVocabulary(SCENES[short].objects, tuple(all_parts))
