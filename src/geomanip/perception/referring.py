"""Referring expressions: which of several look-alike instances an object phrase means,
decided from the point clouds alone.

LIBERO scenes hold several instances of one category (two black bowls, two plates, two moka
pots), and the instruction tells them apart by where they are: "the black bowl between the
plate and the ramekin", "the black bowl in the top drawer of the wooden cabinet", "the left
plate". This module

1. parses an object phrase into a *head* ("black bowl"), a *relation* and its *landmark*
   phrases (:func:`parse_referring`, printed back by :meth:`ReferringPhrase.text`), and
2. scores every candidate instance against the relation from world-frame clouds
   (:func:`score_candidates`; lower is better, the best wins), given each candidate's cloud and
   each landmark's cloud back-projected from the observation's depth and segmentation.

Frames and conventions. Clouds are in the calibrated world frame, metres, with ``z`` up; the
*table plane* is ``xy``. A cloud's *centre* is the middle of its 2nd–98th percentile box per
axis (robust to stray pixels); its *footprint* the same box in ``xy``; its *top* and *bottom*
the 98th and 2nd percentile of ``z``. Directions are the **camera's** (the viewer of the
image): *right* is the camera's ``x`` axis (OpenCV: image right) projected onto the table
plane, *front* points from the scene toward the camera (the viewing direction projected onto
the table, negated). In LIBERO the agentview camera looks from the far side of the table
toward the robot (along world −x), so camera-left is world −y — the robot's right — and "in
front of" means nearer the camera; LIBERO's own instructions follow the camera ("the left
plate" is ``plate_1`` at y ≈ −0.3 m in LIVING_ROOM_SCENE5).

Relations (the score ``s`` of a candidate with centre ``c``, per landmark centres ``a``, ``b``):

* **between A and B** — ``s = dist(c, [a, b]) / |a − b|`` in the plane: the distance from the
  candidate's centre to the segment between the landmarks' centres, relative to the segment.
* **next to / near / beside / by / close to / nearest to A** — ``s = |c − a|`` in the plane.
* **on / on top of / atop A** — ``s = out(c, F_A) + max(0, top_A − bottom − 2 cm) +
  max(0, bottom − top_A − 5 cm)``: the plane distance of the centre outside A's footprint
  ``F_A``, plus how far the candidate's bottom sits below A's top (beyond a 2 cm tolerance: a
  bowl sinks into a ramekin's rim) or floats above it (beyond 5 cm).
* **in / inside / within A** — ``s = out(c, F_A) + max(0, bottom − (top_A − 2 cm))``: inside
  the footprint, its bottom below A's top.
* **in the top | middle | bottom drawer (layer, shelf) of A** — as *in*, plus how far the
  candidate's top sticks out above A's top (a drawer's contents stay below the cabinet's
  top), plus the distance of the candidate's bottom from the band of A's height
  ``[bottom_A, top_A]`` the level names (upper, middle or lower third).
* **left of / right of / in front of / behind A** — ``s = −(c − a)·d`` for the direction
  ``d`` (the camera's left, right, front, back in the plane): the farther that way, the better.
* **at / from / in the table center** (``the center of the table``, ``the middle of the
  table``) — ``s = |c − t|`` in the plane, ``t`` the centre of the table's visible top (the
  landmark is the scene's support, the table).
* **the left / right / front / back / leftmost / rightmost … X**, **X on the left**, **the
  left one** — ``s = −c·d``: the extreme instance along ``d``.
* **both / all / every X** — every instance (no scoring, :attr:`Relation.kind` ``"all"``).

A relation word the parser does not know after a head ("the bowl under the plate") is a
:class:`ReferringError` listing the known relations. A phrase with no relation word at all is
a plain name (:attr:`ReferringPhrase.relation` is ``None``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from geomanip.errors import PerceptionError
from geomanip.perception.names import ARTICLES

__all__ = [
    "AMBIGUITY_MARGIN",
    "KNOWN_RELATIONS",
    "ReferringError",
    "ReferringPhrase",
    "Relation",
    "Score",
    "parse_referring",
    "score_candidates",
    "view_axes",
]


class ReferringError(PerceptionError):
    """An object phrase has a relation no rule knows, or its landmarks cannot be scored."""


KNOWN_RELATIONS = (
    "between X and Y", "next to X", "near X", "beside X", "by X", "close to X", "nearest to X",
    "closest to X", "on X", "on top of X", "atop X", "in X", "inside X", "within X",
    "in the top|middle|bottom drawer|layer|shelf of X", "left of X", "to the left of X",
    "right of X", "to the right of X", "in front of X", "behind X", "at|from|in the table center",
    "the left|right|front|back|leftmost|rightmost|frontmost|backmost X", "X on the left|right",
    "both|all X",
)
"""The relation forms the parser reads, for error messages."""

AMBIGUITY_MARGIN: Mapping[str, float] = {
    "between": 0.1, "next_to": 0.02, "on": 0.02, "in": 0.02, "drawer": 0.02, "left_of": 0.02,
    "right_of": 0.02, "front_of": 0.02, "behind": 0.02, "table_center": 0.02, "extreme": 0.02,
}
"""Best two scores closer than this (metres; ``between`` is relative) are ambiguous: the best
is taken and a warning recorded."""

LEVELS = ("top", "middle", "bottom")
DIRECTIONS = ("left", "right", "front", "back")

ON_SINK_M = 0.02
"""How far a candidate's bottom may sit below a landmark's top and still be *on* it."""
ON_FLOAT_M = 0.05
"""How far above a landmark's top a candidate's bottom may float and still be *on* it."""
IN_TOP_TOLERANCE_M = 0.02
"""How far below a container's top a candidate's bottom must be to be *in* it (a bowl standing
on a cabinet's top has its bottom at the top, a bowl in its top drawer several cm below)."""


@dataclass(frozen=True)
class Relation:
    """A spatial relation of a referring expression.

    Attributes:
        kind: ``between``, ``next_to``, ``on``, ``in``, ``drawer``, ``left_of``, ``right_of``,
            ``front_of``, ``behind``, ``table_center``, ``extreme`` or ``all``.
        landmarks: the landmark phrases in normal words ("plate", "ramekin"); none for
            ``table_center``, ``extreme`` and ``all``.
        level: ``top``/``middle``/``bottom`` for ``drawer``; the direction
            (``left``/``right``/``front``/``back``) for ``extreme``; else None.
        word: the relation's words as written ("next to", "on top of", "drawer"), for printing.
    """

    kind: str
    landmarks: tuple[str, ...] = ()
    level: str | None = None
    word: str = ""


@dataclass(frozen=True)
class ReferringPhrase:
    """An object phrase split into head and relation.

    Attributes:
        head: the head noun phrase ("black bowl"), normal words without articles.
        relation: the relation, or None for a plain name.
    """

    head: str
    relation: Relation | None = None

    @property
    def text(self) -> str:
        """The phrase printed back in a canonical form that :func:`parse_referring` reads to
        the same value (``parse_referring(p.text) == p``)."""
        r = self.relation
        if r is None:
            return self.head
        if r.kind == "between":
            return f"{self.head} between {r.landmarks[0]} and {r.landmarks[1]}"
        if r.kind == "drawer":
            return f"{self.head} in {r.level} {r.word} of {r.landmarks[0]}"
        if r.kind == "table_center":
            return f"{self.head} at table center"
        if r.kind == "extreme":
            return f"{r.word} {self.head}"
        if r.kind == "all":
            return f"{r.word} {self.head}"
        return f"{self.head} {r.word} {r.landmarks[0]}"


# ------------------------------------------------------------------------------ parsing

_WORD = re.compile(r"[a-z0-9]+")
_LEVEL_NOUNS = ("drawer", "layer", "shelf", "compartment", "level")
_TABLE_CENTRE = re.compile(
    r"^(?P<head>.+?) (?:at|from|in|on|near) (?:(?:table (?:center|centre|middle))|"
    r"(?:(?:center|centre|middle) of table))$")
_DRAWER = re.compile(
    rf"^(?P<head>.+?) (?:in|inside|from|within) (?P<level>top|middle|bottom|upper|lower) "
    rf"(?P<noun>{'|'.join(_LEVEL_NOUNS)})(?: of (?P<lm>.+))?$")
_EXTREME_PREFIX = re.compile(
    r"^(?P<dir>left|right|front|back|leftmost|rightmost|frontmost|backmost|rear)"
    r" (?P<head>.+)$")
_EXTREME_SUFFIX = re.compile(r"^(?P<head>.+?) (?:on|at|to|in) (?P<dir>left|right|front|back)(?: side)?$")
_ALL = re.compile(r"^(?P<q>both|all|every|each) (?:of )?(?P<head>.+)$")
_BINARY: tuple[tuple[str, str, str], ...] = (
    # (regex of the relation words, kind, canonical word) — longest forms first
    (r"between (?P<a>.+?) and (?P<b>.+)", "between", "between"),
    (r"(?:to |on |at )?left (?:side )?of", "left_of", "left of"),
    (r"(?:to |on |at )?right (?:side )?of", "right_of", "right of"),
    (r"(?:in front of|at front of|to front of)", "front_of", "in front of"),
    (r"(?:behind|in back of|at back of|to back of)", "behind", "behind"),
    (r"on top of", "on", "on top of"),
    (r"(?:next to|close to|nearest to|closest to|nearest|closest|near|beside|by)", "next_to", "next to"),
    (r"(?:on|atop|upon|onto)", "on", "on"),
    (r"(?:inside of|inside|within|in)", "in", "in"),
)
_CANONICAL = {
    "next to": "next to", "close to": "next to", "nearest to": "next to", "closest to": "next to",
    "nearest": "next to", "closest": "next to", "near": "next to", "beside": "next to", "by": "next to",
    "on top of": "on top of", "on": "on", "atop": "on", "upon": "on", "onto": "on",
    "inside of": "in", "inside": "in", "within": "in", "in": "in",
}
_RELATION_WORDS = frozenset({"between", "next", "near", "beside", "by", "close", "closest",
                             "nearest", "on", "atop", "upon", "onto", "in", "inside", "within",
                             "left", "right", "front", "behind", "under", "below", "beneath",
                             "above", "over", "underneath", "from", "at", "around", "across",
                             "opposite", "against", "outside", "beyond", "among", "past", "toward",
                             "towards", "far"})
_DIRECTION_OF = {"left": "left", "leftmost": "left", "right": "right", "rightmost": "right",
                 "front": "front", "frontmost": "front", "back": "back", "backmost": "back",
                 "rear": "back"}
_LEVEL_OF = {"top": "top", "upper": "top", "middle": "middle", "bottom": "bottom", "lower": "bottom"}


def _clean(text: str) -> str:
    words = _WORD.findall(text.lower().replace("_", " ").replace("-", " "))
    return " ".join(w for w in words if w not in ARTICLES)


def parse_referring(text: str, *, names: Sequence[str] = ()) -> ReferringPhrase:
    """Split an object phrase into head + relation + landmarks.

    Args:
        text: the phrase ("the black bowl next to the ramekin").
        names: names the scene knows (normal form); a phrase that *is* one of them is a plain
            name even when it contains a relation word ("box of cookies" has none, but a name
            like "living room table" or "stove top" must not be split).

    Raises:
        ReferringError: a relation word follows a head but no known relation form matches;
            the message lists :data:`KNOWN_RELATIONS`.
    """
    t = _clean(text)
    if not t or t in names:
        return ReferringPhrase(t)
    m = _ALL.match(t)
    if m:
        return ReferringPhrase(m["head"], Relation("all", word=m["q"]))
    m = _TABLE_CENTRE.match(t)
    if m:
        return ReferringPhrase(m["head"], Relation("table_center", word="at table center"))
    m = _DRAWER.match(t)
    if m:
        lm = m["lm"] or "cabinet"
        return ReferringPhrase(m["head"], Relation("drawer", (lm,), _LEVEL_OF[m["level"]], m["noun"]))
    m = _EXTREME_SUFFIX.match(t)
    if m:
        d = m["dir"]
        return ReferringPhrase(m["head"], Relation("extreme", level=d, word=d))
    for pattern, kind, word in _BINARY:
        m = re.match(rf"^(?P<head>.+?) {pattern} (?P<lm>.+)$" if kind != "between"
                     else rf"^(?P<head>.+?) {pattern}$", t)
        if m is None:
            continue
        head = m["head"]
        if kind == "between":
            return ReferringPhrase(head, Relation(kind, (m["a"], m["b"]), word=word))
        lm = m["lm"]
        if kind in ("next_to", "on", "in"):
            said = t[len(head) + 1:len(t) - len(lm) - 1]
            word = _CANONICAL.get(said, word)
        return ReferringPhrase(head, Relation(kind, (lm,), word=word))
    m = _EXTREME_PREFIX.match(t)
    if m and m["dir"] in _DIRECTION_OF and m["head"] not in ("of", "side"):
        head = m["head"]
        if head.endswith(" one") and head != "one":
            head = head[: -len(" one")]
        return ReferringPhrase(head, Relation("extreme", level=_DIRECTION_OF[m["dir"]], word=m["dir"]))
    words = t.split()
    odd = [w for w in words[1:] if w in _RELATION_WORDS]
    if odd:
        raise ReferringError(
            f"the object phrase {text!r} has the relation word {odd[0]!r}, which no known "
            f"relation uses here; known relations: {'; '.join(KNOWN_RELATIONS)}")
    return ReferringPhrase(t)


# ------------------------------------------------------------------------------ geometry

def _box(points: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(low, high) corners of the 2nd–98th percentile box of ``points``."""
    lo = np.percentile(points, 2.0, axis=0)
    hi = np.percentile(points, 98.0, axis=0)
    return lo, hi


def centre(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """The middle of the 2nd–98th percentile box of ``points`` (3,), metres."""
    lo, hi = _box(points)
    return np.asarray(0.5 * (lo + hi), dtype=np.float64)


def _outside(c: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64]) -> float:
    """Plane distance from ``c`` (xy) to the box ``[lo, hi]`` (xy), 0 inside."""
    d = np.maximum(0.0, np.maximum(lo[:2] - c[:2], c[:2] - hi[:2]))
    return float(np.hypot(d[0], d[1]))


def view_axes(T_world_camera: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
    """The camera's left/right/front/back as unit vectors in the table plane (z = 0).

    ``right`` is the camera's x axis (OpenCV, image right) with its z dropped; ``back`` is
    the viewing direction (camera z) with its z dropped, ``front`` its negation (toward the
    camera). A camera looking straight down takes ``back`` as image up (camera −y).

    Raises:
        ReferringError: the camera's x axis is vertical (no horizontal direction).
    """
    R = np.asarray(T_world_camera, dtype=np.float64)[:3, :3]
    right = np.array([R[0, 0], R[1, 0], 0.0])
    view = np.array([R[0, 2], R[1, 2], 0.0])
    if np.linalg.norm(view) < 1e-6:  # a top view: "back" is image up (camera −y)
        view = np.array([-R[0, 1], -R[1, 1], 0.0])
    if np.linalg.norm(right) < 1e-6 or np.linalg.norm(view) < 1e-6:
        raise ReferringError("the camera has no horizontal axis: left/right/front/back are undefined")
    right /= np.linalg.norm(right)
    view /= np.linalg.norm(view)
    return {"right": right, "left": -right, "back": view, "front": -view}


@dataclass(frozen=True)
class Score:
    """One candidate's score against a relation.

    Attributes:
        label: the candidate instance's label.
        score: lower is better (metres, ``between`` relative); ``inf`` when unseen.
        detail: the terms in words, for reports.
    """

    label: str
    score: float
    detail: str = ""

    def to_json(self) -> dict[str, object]:
        return {"label": self.label, "score": None if math.isinf(self.score) else round(self.score, 4),
                "detail": self.detail}


def _seg_distance(c: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    ab = b[:2] - a[:2]
    L2 = float(ab @ ab)
    t = 0.0 if L2 < 1e-12 else float(np.clip((c[:2] - a[:2]) @ ab / L2, 0.0, 1.0))
    p = a[:2] + t * ab
    return float(np.linalg.norm(c[:2] - p))


def _score_one(rel: Relation, pts: NDArray[np.float64], lms: Sequence[NDArray[np.float64]],
               axes: Mapping[str, NDArray[np.float64]] | None,
               table: NDArray[np.float64] | None) -> tuple[float, str]:
    c = centre(pts)
    lo, hi = _box(pts)
    bottom = float(lo[2])
    k = rel.kind
    if k == "between":
        a, b = centre(lms[0]), centre(lms[1])
        L = float(np.linalg.norm(b[:2] - a[:2]))
        if L < 1e-6:
            raise ReferringError(f"the landmarks {rel.landmarks} of 'between' share one centre")
        d = _seg_distance(c, a, b)
        return d / L, f"{d:.3f} m from the segment of {L:.3f} m"
    if k == "next_to":
        d = float(np.linalg.norm(c[:2] - centre(lms[0])[:2]))
        return d, f"{d:.3f} m from {rel.landmarks[0]!r} in the plane"
    if k in ("on", "in", "drawer"):
        llo, lhi = _box(lms[0])
        top = float(lhi[2])
        out = _outside(c, llo, lhi)
        if k == "on":
            sink = max(0.0, top - bottom - ON_SINK_M)
            flt = max(0.0, bottom - top - ON_FLOAT_M)
            return out + sink + flt, (f"{out:.3f} m outside the footprint, bottom {bottom - top:+.3f} m "
                                      f"from its top")
        above = max(0.0, bottom - (top - IN_TOP_TOLERANCE_M))
        s = out + above
        detail = f"{out:.3f} m outside the footprint, bottom {bottom - top:+.3f} m from its top"
        if k == "drawer":
            lb = float(llo[2])
            h = (top - lb) / 3.0
            i = LEVELS.index(rel.level or "top")
            band_hi, band_lo = top - i * h, top - (i + 1) * h
            off = max(0.0, bottom - band_hi, band_lo - bottom)
            out_top = max(0.0, float(hi[2]) - top)
            s += off + out_top
            detail += (f", top {out_top:.3f} m above it, {off:.3f} m off the {rel.level} third "
                       f"[{band_lo:.3f}, {band_hi:.3f}] m")
        return s, detail
    if k in ("left_of", "right_of", "front_of", "behind"):
        assert axes is not None
        way = axes[{"left_of": "left", "right_of": "right", "front_of": "front", "behind": "back"}[k]]
        v = float((c - centre(lms[0])) @ way)
        return -v, f"{v:+.3f} m {rel.word} {rel.landmarks[0]!r}"
    if k == "table_center":
        if table is None:
            raise ReferringError("'table center' needs the table's cloud (the scene's support)")
        t = table_top_centre(table)
        d = float(np.linalg.norm(c[:2] - t[:2]))
        return d, f"{d:.3f} m from the table's visible top centre ({t[0]:.3f}, {t[1]:.3f})"
    if k == "extreme":
        assert axes is not None
        v = float(c @ axes[rel.level or "left"])
        return -v, f"{v:+.3f} m along the camera's {rel.level}"
    raise ReferringError(f"no scoring for relation {k!r}")


def table_top_centre(table: NDArray[np.float64]) -> NDArray[np.float64]:
    """The centre of a table's visible top: the 2nd–98th percentile box centre of its points
    within 1 cm of its top height (the 98th percentile of z)."""
    top = float(np.percentile(table[:, 2], 98.0))
    layer = table[table[:, 2] >= top - 0.01]
    return centre(layer if len(layer) >= 3 else table)


def score_candidates(
    rel: Relation,
    candidates: Mapping[str, NDArray[np.float64]],
    landmarks: Sequence[NDArray[np.float64]] = (),
    *,
    T_world_camera: NDArray[np.float64] | None = None,
    table: NDArray[np.float64] | None = None,
) -> tuple[Score, ...]:
    """Every candidate's score against ``rel``, best (lowest) first.

    Args:
        rel: the relation (not ``all``).
        candidates: instance label → its world cloud (N, 3); an empty cloud scores ``inf``.
        landmarks: the landmarks' clouds, in the order of ``rel.landmarks``.
        T_world_camera: the camera pose (for left/right/front/back).
        table: the support's cloud (for ``table_center``).

    Raises:
        ReferringError: a landmark cloud is missing or empty, the camera is needed and not
            given, or no candidate is given.
    """
    if not candidates:
        raise ReferringError(f"no candidate instances to score for {rel.kind!r}")
    if rel.kind == "all":
        raise ReferringError("'both/all' means every instance: nothing to score")
    need = {"between": 2, "next_to": 1, "on": 1, "in": 1, "drawer": 1, "left_of": 1, "right_of": 1,
            "front_of": 1, "behind": 1}.get(rel.kind, 0)
    lms = [np.asarray(x, dtype=np.float64).reshape(-1, 3) for x in landmarks]
    if len(lms) < need or any(len(x) == 0 for x in lms[:need]):
        raise ReferringError(
            f"the relation {rel.word or rel.kind!r} needs {need} seen landmark(s) {rel.landmarks}; "
            f"got {sum(len(x) > 0 for x in lms)} with points")
    axes = None
    if rel.kind in ("left_of", "right_of", "front_of", "behind", "extreme"):
        if T_world_camera is None:
            raise ReferringError(f"{rel.word!r} is from the camera's view: the camera pose is needed")
        axes = view_axes(T_world_camera)
    out: list[Score] = []
    for label, pts in candidates.items():
        p = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
        if len(p) == 0:
            out.append(Score(label, math.inf, "unseen"))
            continue
        s, detail = _score_one(rel, p, lms, axes, table)
        out.append(Score(label, s, detail))
    return tuple(sorted(out, key=lambda s: s.score))
