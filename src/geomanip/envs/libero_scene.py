"""The LIBERO scene vocabulary: what a person calls each object and fixture of the LIBERO
suites (``libero_spatial``, ``libero_object``, ``libero_goal``, ``libero_10``).

A LIBERO scene declares its objects and fixtures in the task's BDDL file as *instances* of
*categories* (``akita_black_bowl_1 akita_black_bowl_2 - akita_black_bowl``); the adapter's
candidate labels are the instance names (``akita_black_bowl_2``, ``main_table``). For each
instance, :func:`libero_vocabulary` builds a :class:`~geomanip.envs.vocabulary.SceneObject`
from its category's entry in :data:`CATEGORIES`:

* ``names``: the words people use ("black bowl", "bowl", "akita bowl"; "ramekin"; "cookie
  box"), most specific first; every instance of one category has the same names — which of
  two black bowls "the black bowl next to the plate" means is decided from geometry by
  :mod:`geomanip.perception.referring`, not here;
* ``colours``, ``movable`` (objects are movable, fixtures are not: the cabinet, the stove, the
  rack, the microwave, the tables), ``category`` (the BDDL category);
* ``parts``: part words → candidate labels. The segmentation gives one candidate per instance,
  so every part word of an instance means its own label (a drawer, a knob or a handle is the
  whole cabinet or stove until the adapter segments finer); a candidate labelled
  ``"<instance>.<part>"`` (if the adapter ever gives one) becomes the part word ``<part>``.
* the tables (``main_table``, ``kitchen_table``, …) and the floor are supports
  (``support_op = "top surface"``, as MetaWorld's table): "the table" is its top layer.

:func:`bddl_declarations` reads a BDDL file's ``(:objects …)`` and ``(:fixtures …)``
declarations (instance → category), for the vocabulary tests and for a caller that knows the
task's file but has no environment yet.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

from geomanip.envs.base import CandidatePart
from geomanip.envs.vocabulary import SceneObject, SceneVocabulary
from geomanip.errors import EnvError

__all__ = ["CATEGORIES", "Category", "bddl_declarations", "category_of", "libero_object",
           "libero_vocabulary"]


@dataclass(frozen=True)
class Category:
    """The words for one LIBERO object category.

    Attributes:
        names: names of an instance, most specific first (normal form: lower case, singular,
            no article).
        colours: colour and material words of how it looks.
        movable: an object (grasped, moved) rather than a fixture.
        parts: extra part words of the instance (all meaning the instance's own label unless
            the adapter gives ``"<instance>.<part>"`` candidates).
        support: a support surface (a table, the floor): references to it as a whole mean its
            top layer (``support_op = "top surface"``).
        part_names: part words (of ``parts``) that name the instance's part when used as an
            object name ("the top drawer" = the cabinet's top drawer).
        carve: how perception carves its parts (:attr:`SceneObject.carve`).
    """

    names: tuple[str, ...]
    colours: tuple[str, ...] = ()
    movable: bool = True
    parts: tuple[str, ...] = ()
    support: bool = False
    part_names: tuple[str, ...] = ()
    carve: str = ""


_TABLE_NAMES = ("table", "tabletop", "table top", "table surface", "wooden table", "brown table",
                "workspace", "work surface", "counter", "countertop", "desk")
_TABLE_PARTS = ("surface", "top", "tabletop", "table top", "top surface", "plane", "center",
                "centre", "table center", "middle")
_CABINET_PARTS = ("drawer", "top drawer", "middle drawer", "bottom drawer", "top layer",
                  "middle layer", "bottom layer", "handle", "drawer handle", "top", "top side",
                  "top surface", "door", "shelf", "compartment")
_DRAWER_NAMES = ("drawer", "top drawer", "middle drawer", "bottom drawer", "top layer",
                 "middle layer", "bottom layer")
_BOX_PARTS = ("lid", "top", "side", "label")
_BOTTLE_PARTS = ("cap", "neck", "body", "lid", "top", "label")
_MUG_PARTS = ("handle", "rim", "opening", "inside", "body")

CATEGORIES: Mapping[str, Category] = MappingProxyType({
    # ---------------------------------------------------------------- fixtures
    "table": Category(_TABLE_NAMES + ("main table",), ("brown", "wooden", "wood"), False,
                      _TABLE_PARTS, support=True),
    "kitchen_table": Category(_TABLE_NAMES + ("kitchen table",), ("brown", "wooden", "wood"), False,
                              _TABLE_PARTS, support=True),
    "living_room_table": Category(_TABLE_NAMES + ("living room table", "coffee table"),
                                  ("brown", "wooden", "wood"), False, _TABLE_PARTS, support=True),
    "study_table": Category(_TABLE_NAMES + ("study table", "study desk"), ("brown", "wooden", "wood"),
                            False, _TABLE_PARTS, support=True),
    "floor": Category(("floor", "ground"), (), False, ("surface", "top"), support=True),
    "wooden_cabinet": Category(("wooden cabinet", "cabinet", "brown cabinet", "wood cabinet",
                                "drawer cabinet", "chest of drawers", "dresser", "drawers",
                                "drawer unit"),
                               ("brown", "wooden", "wood"), False, _CABINET_PARTS,
                               part_names=_DRAWER_NAMES, carve="drawers"),
    "white_cabinet": Category(("white cabinet", "cabinet", "drawer cabinet", "chest of drawers",
                               "drawers", "drawer unit"),
                              ("white",), False, _CABINET_PARTS, part_names=_DRAWER_NAMES,
                              carve="drawers"),
    "flat_stove": Category(("flat stove", "stove", "stovetop", "stove top", "cooktop", "burner",
                            "hob", "cooker", "electric stove", "black stove"),
                           ("black", "grey", "gray"), False,
                           ("burner", "stove burner", "cooking area", "cook region", "hotplate", "knob", "stove knob",
                            "button", "switch", "dial", "top", "surface"),
                           part_names=("burner", "knob", "stove knob", "stove burner"), carve="knob"),
    "wine_rack": Category(("wine rack", "rack", "bottle rack", "wooden rack", "wine holder"),
                          ("brown", "wooden", "wood"), False, ("slot", "top", "opening", "holder")),
    "microwave": Category(("microwave", "microwave oven", "oven", "white microwave"),
                          ("white", "grey", "gray"), False,
                          ("door", "handle", "inside", "interior", "opening", "top")),
    "desk_caddy": Category(("desk caddy", "caddy", "desk organizer", "organizer", "organiser",
                            "pen holder", "holder"),
                           ("brown", "wooden", "wood"), True,
                           ("compartment", "back compartment", "front compartment",
                            "left compartment", "right compartment", "slot", "opening")),
    # ---------------------------------------------------------------- objects
    "akita_black_bowl": Category(("akita black bowl", "black bowl", "bowl", "akita bowl",
                                  "dark bowl"),
                                 ("black", "dark"), True, ("rim", "opening", "inside", "bottom")),
    "plate": Category(("plate", "white plate", "dish", "dinner plate", "round plate"),
                      ("white",), True, ("rim", "edge", "center", "surface", "top")),
    "glazed_rim_porcelain_ramekin": Category(("glazed rim porcelain ramekin", "porcelain ramekin",
                                              "ramekin", "glazed ramekin", "white ramekin"),
                                             ("white",), True, ("rim", "opening", "top")),
    "cookies": Category(("cookie box", "cookies box", "box of cookies", "cookie", "cookies",
                         "biscuit box", "cracker box"),
                        ("red", "blue"), True, _BOX_PARTS),
    "cream_cheese": Category(("cream cheese box", "cream cheese", "cheese box", "cheese",
                              "cream cheese package"),
                             ("blue", "white"), True, _BOX_PARTS),
    "butter": Category(("butter", "butter box", "box of butter", "butter package"),
                       ("yellow", "white"), True, _BOX_PARTS),
    "chocolate_pudding": Category(("chocolate pudding", "pudding", "pudding box",
                                   "chocolate pudding box", "chocolate box"),
                                  ("brown",), True, _BOX_PARTS),
    "alphabet_soup": Category(("alphabet soup", "alphabet soup can", "soup can", "soup", "can of soup"),
                              ("red", "white"), True, ("lid", "top", "label", "side")),
    "tomato_sauce": Category(("tomato sauce", "tomato sauce can", "sauce can", "can of tomato sauce",
                              "tomato can"),
                             ("red",), True, ("lid", "top", "label", "side")),
    "ketchup": Category(("ketchup", "ketchup bottle", "bottle of ketchup"),
                        ("red",), True, _BOTTLE_PARTS),
    "bbq_sauce": Category(("bbq sauce", "barbecue sauce", "bbq sauce bottle", "barbecue sauce bottle",
                           "bbq bottle"),
                          ("brown",), True, _BOTTLE_PARTS),
    "salad_dressing": Category(("salad dressing", "salad dressing bottle", "dressing", "dressing bottle"),
                               ("white", "green"), True, _BOTTLE_PARTS),
    "milk": Category(("milk", "milk carton", "milk box", "carton of milk", "carton"),
                     ("white", "blue"), True, ("cap", "top", "spout", "side")),
    "orange_juice": Category(("orange juice", "orange juice carton", "juice carton", "juice",
                              "juice box", "carton of orange juice"),
                             ("orange",), True, ("cap", "top", "spout", "side")),
    "wine_bottle": Category(("wine bottle", "bottle", "bottle of wine", "wine", "dark bottle",
                             "green bottle"),
                            ("dark", "green", "black"), True, _BOTTLE_PARTS),
    "basket": Category(("basket", "wicker basket", "woven basket", "bin"),
                       ("brown", "beige"), True, ("rim", "opening", "inside", "handle", "bottom")),
    "moka_pot": Category(("moka pot", "moka", "coffee pot", "espresso pot", "coffee maker", "pot",
                          "silver pot"),
                         ("silver", "metal", "metallic", "grey", "gray"), True,
                         ("handle", "lid", "spout", "base", "top", "bottom"), carve="handle"),
    "white_yellow_mug": Category(("yellow and white mug", "white and yellow mug", "yellow white mug",
                                  "white yellow mug", "yellow mug", "yellow cup", "mug", "cup"),
                                 ("yellow", "white"), True, _MUG_PARTS, carve="handle"),
    "porcelain_mug": Category(("white mug", "porcelain mug", "white cup", "porcelain cup", "mug",
                               "cup"),
                              ("white",), True, _MUG_PARTS, carve="handle"),
    "red_coffee_mug": Category(("red coffee mug", "red mug", "coffee mug", "red cup", "mug", "cup"),
                               ("red",), True, _MUG_PARTS, carve="handle"),
    "chefmate_8_frypan": Category(("frying pan", "frypan", "fry pan", "pan", "skillet",
                                   "chefmate frypan", "black pan"),
                                  ("black", "dark"), True, ("handle", "rim", "inside", "surface")),
    "black_book": Category(("black book", "book", "notebook", "dark book"),
                           ("black", "dark"), True, ("spine", "cover", "edge", "side")),
})
"""BDDL category → its words. Every category of the four standard suites' BDDL files."""

_INSTANCE = re.compile(r"^(?P<category>.+?)_(?P<n>\d+)$")


def category_of(label: str) -> str:
    """The BDDL category of an instance label: ``akita_black_bowl_2`` → ``akita_black_bowl``,
    ``main_table`` → ``table``; a ``"<instance>.<part>"`` label gives its instance's category.

    Raises:
        EnvError: no known category; lists the known ones.
    """
    inst = label.split(".", 1)[0]
    if inst in CATEGORIES:
        return inst
    if inst == "main_table":
        return "table"
    m = _INSTANCE.match(inst)
    if m is not None and m.group("category") in CATEGORIES:
        return m.group("category")
    raise EnvError(f"no LIBERO vocabulary for the instance {label!r}; known categories: "
                   f"{', '.join(sorted(CATEGORIES))}")


def libero_object(instance: str, sub_labels: Sequence[str] = ()) -> SceneObject:
    """The :class:`SceneObject` of one instance (see the module docstring).

    Args:
        instance: the instance name, e.g. ``"akita_black_bowl_2"``.
        sub_labels: candidate labels ``"<instance>.<part>"`` the adapter gives for its parts.
    """
    cat = CATEGORIES[category_of(instance)]
    own = (instance,)
    parts: dict[str, tuple[str, ...]] = {w: own for w in cat.parts}
    for name in cat.names:
        parts.setdefault(name, own)
    for sub in sub_labels:
        word = sub.split(".", 1)[1].replace("_", " ")
        parts[word] = (sub,)
    return SceneObject(
        names=cat.names,
        parts=parts,
        part_names={w: w for w in cat.part_names},
        default=own,
        colours=cat.colours,
        movable=cat.movable,
        support_op="top surface" if cat.support else None,
        category=category_of(instance),
        carve=cat.carve,
    )


def libero_vocabulary(labels: Sequence[str], all_parts: Sequence[CandidatePart] = ()) -> SceneVocabulary:
    """The vocabulary of a LIBERO scene whose candidates are ``labels`` (instance names, in scene
    order; ``"<instance>.<part>"`` labels are parts of their instance).

    Args:
        labels: the scene's candidate labels (``env.candidate_parts()``'s labels, or the BDDL
            file's declared instances, :func:`bddl_declarations`).
        all_parts: the candidates with their segment ids, when an environment is built (a known
            but hidden instance then selects an empty mask instead of failing).

    Raises:
        EnvError: a label of no known category.
    """
    instances = list(dict.fromkeys(lbl.split(".", 1)[0] for lbl in labels))
    objects = tuple(libero_object(inst, [lbl for lbl in labels if lbl.startswith(inst + ".")])
                    for inst in instances)
    return SceneVocabulary(objects, tuple(all_parts))


_SECTION = re.compile(r"\(:(objects|fixtures)\s+(.*?)\)", re.S)


def bddl_declarations(text: str) -> dict[str, str]:
    """Instance → category of every object and fixture a BDDL problem declares (its
    ``(:objects …)`` and ``(:fixtures …)`` sections: lines ``name1 name2 - category``).

    Raises:
        EnvError: the text declares nothing.
    """
    out: dict[str, str] = {}
    for _kind, body in _SECTION.findall(text):
        for line in body.splitlines():
            if " - " not in line:
                continue
            names, category = line.rsplit(" - ", 1)
            for name in names.split():
                out[name] = category.strip()
    if not out:
        raise EnvError("the BDDL text declares no (:objects …) or (:fixtures …)")
    return out
