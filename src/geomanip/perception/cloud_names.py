"""The cloud a name written in model code means: ``get_point_cloud("the red hoop", -1)``.

Cost code is served the perceived parts under their canonical keys ("the body of the red
hoop"), but a model writes the names it has in mind: the tuple's reference ("the center of the
red hoop"), the object alone ("the red hoop"), a synonym ("the basket"), another case or
spacing. :func:`resolve_cloud_name` maps such a name onto one of the served keys, in this
order (first hit wins):

1. the same text in normal form (case, articles, plurals, hyphens:
   :func:`~geomanip.perception.names.normal_form`);
2. the part the name reads as — a reference ("the center of the rim of the hoop" → the rim of
   the hoop) or a part ("the red hoop" → the body of the red hoop) — when that key is served;
3. a robot word ("the gripper", "end effector", "… of the robot"): the served robot part
   (``approach`` / ``binormal`` when the name says so, else the gripper);
4. with a :class:`~geomanip.perception.selection.LabelSelector`: the served part whose
   mapping onto the scene is the same as the name's — same labels and mask operation, else
   same labels; for a name that means the whole object, else the object's default parts,
   else the object's only served part;
5. without one: the served part of the same object (normal form; one containing the other),
   preferring the same part word, else a generic part, else the only one.

Nothing fits → None (the name stays unknown and the worker's error lists the served names).
"""

from __future__ import annotations

import ast
import logging
from collections.abc import Sequence

from geomanip.errors import GeomanipError
from geomanip.perception.names import GENERIC_PART_WORDS, is_robot_name, normal_form
from geomanip.perception.selection import LabelSelector, Resolution
from geomanip.program.ir import PartRef
from geomanip.program.refs import parse_part, parse_ref

log = logging.getLogger(__name__)


def string_constants(code: str) -> tuple[str, ...]:
    """Every distinct string literal of ``code`` in order (names passed to
    ``get_point_cloud`` directly or through a variable); () when the code does not parse."""
    try:
        tree = ast.parse(code)
    except (SyntaxError, ValueError, RecursionError, MemoryError):
        return ()
    found: dict[str, None] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and 0 < len(node.value) <= 200:
            found[node.value] = None
    return tuple(found)


def _readings(name: str) -> list[PartRef]:
    """The parts ``name`` can be read as (as a reference, then as a part), without repeats."""
    out: list[PartRef] = []
    for read in (lambda t: parse_ref(t).part_ref, parse_part):
        try:
            p = read(name)
        except GeomanipError:
            continue
        if p not in out:
            out.append(p)
    return out


def _robot_key(name: str, served: Sequence[PartRef]) -> PartRef | None:
    robots = [p for p in served if p.is_robot]
    text = normal_form(name)
    for word in ("approach", "binormal"):
        if word in text:
            hits = [p for p in robots if word in p.part]
            if hits:
                return hits[0]
    plain = [p for p in robots if "approach" not in p.part and "binormal" not in p.part]
    return plain[0] if plain else (robots[0] if robots else None)


def _by_selector(reading: PartRef, served: Sequence[PartRef], selector: LabelSelector) -> PartRef | None:
    try:
        want = selector.resolve_part(reading)
    except GeomanipError:
        return None
    same: list[tuple[PartRef, Resolution]] = []
    for s in served:
        if s.is_robot:
            continue
        try:
            r = selector.resolve_part(s)
        except GeomanipError:
            continue
        if r.object_name == want.object_name:
            same.append((s, r))
    tiers = (
        [s for s, r in same if r.labels == want.labels and r.op == want.op],
        [s for s, r in same if r.labels == want.labels],
        [s for s, r in same if r.whole] if want.whole else [],
        [s for s, _ in same] if want.whole and len(same) == 1 else [],
    )
    for tier in tiers:
        if tier:
            return tier[0]
    return None


def _by_text(reading: PartRef, served: Sequence[PartRef]) -> PartRef | None:
    obj = normal_form(reading.obj)
    part = normal_form(reading.part)

    def same_obj(s: PartRef) -> bool:
        o = normal_form(s.obj)
        return o == obj or (f" {obj} " in f" {o} ") or (f" {o} " in f" {obj} ")

    same = [s for s in served if not s.is_robot and same_obj(s)]
    for tier in (
        [s for s in same if normal_form(s.part) == part],
        [s for s in same if normal_form(s.part) in GENERIC_PART_WORDS] if part in GENERIC_PART_WORDS else [],
        same if len(same) == 1 else [],
    ):
        if tier:
            return tier[0]
    return None


def resolve_cloud_name(
    name: str, served: Sequence[PartRef], selector: LabelSelector | None = None
) -> PartRef | None:
    """The served part that ``name`` (as written in cost code) means, or None (see the module
    docstring for the rules)."""
    keys = {p.key: p for p in served}
    if name in keys:
        return keys[name]
    text = normal_form(name)
    for p in served:
        if normal_form(p.key) == text:
            return p
    readings = _readings(name)
    for r in readings:
        if r.key in keys:
            return keys[r.key]
    robot = any(r.is_robot or is_robot_name(normal_form(r.obj)) for r in readings) or is_robot_name(text)
    if robot and not (selector is not None and _scene_names(name, selector)):
        return _robot_key(name, served)
    for r in readings:
        hit = _by_selector(r, served, selector) if selector is not None else _by_text(r, served)
        if hit is not None:
            return hit
    return None


def _scene_names(name: str, selector: LabelSelector) -> bool:
    """Whether a scene object answers to ``name`` (e.g. "arm" is the handle-press lever)."""
    for r in _readings(name):
        if r.is_robot:
            continue
        try:
            selector.match_object(r.obj)
            return True
        except GeomanipError:
            continue
    return False


def cloud_aliases(
    code: str, served: Sequence[PartRef], selector: LabelSelector | None = None
) -> dict[str, PartRef]:
    """Alias → served part for every string literal of ``code`` that is not a served key but
    names a served part (:func:`resolve_cloud_name`)."""
    keys = {p.key for p in served}
    out: dict[str, PartRef] = {}
    for s in string_constants(code):
        if s in keys:
            continue
        hit = resolve_cloud_name(s, served, selector)
        if hit is not None:
            out[s] = hit
    if out:
        log.info("cost code names served under aliases: %s",
                 "; ".join(f"{a!r} → {p.key!r}" for a, p in out.items()))
    return out
