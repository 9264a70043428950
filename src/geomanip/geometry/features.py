"""Geometric features of a part's point cloud: centre, axis, normal, binormal, plane, extremes.

All inputs are world-frame point clouds ``points (N, 3)`` in metres. The principal directions
come from the eigen-decomposition of the covariance ``C = (P − c)ᵀ (P − c) / N`` (``c`` the
mean), as in the paper:

* **heading direction** — eigenvector of the largest eigenvalue (long objects);
* **axis** — the same, except for *fat* objects (the paper: "for fat-shaped objects like a
  bowl or a nut, the axis is the min PCA component"): when the two largest eigenvalues are
  comparable (``λ_mid ≥ FAT_RATIO · λ_max``) and the smallest is clearly below them
  (``λ_min < FAT_RATIO · λ_mid``), the axis is the eigenvector of the smallest eigenvalue
  (:func:`symmetry_axis`). "long axis", "principal axis", "heading" always take the largest;
* **normal** — eigenvector of the smallest eigenvalue (flat objects, surfaces);
* **binormal** — eigenvector of the middle eigenvalue (± ``axis × normal``).

Sign rule (the paper's): a direction is flipped so that its largest-magnitude component is
positive (ties go to the first such component, x before y before z). Directions are unit.

Extreme points (``left`` −x, ``right`` +x, ``front`` +y, ``back`` −y, ``top`` +z, ``bottom``
−z) are the **mean of the points within a band** of the extreme along that world axis. The
band is ``max(EXTREME_BAND_FRACTION · extent, EXTREME_BAND_MIN_M)`` wide, ``extent`` the
cloud's spread along the axis. The mean (rather than the single extreme point) is robust to
one stray depth pixel and does not depend on point order.

Degenerate inputs raise :class:`~geomanip.errors.GeometryError`: empty or non-(N, 3) arrays,
NaN/inf, fewer than :data:`MIN_POINTS_DIRECTION` points for any direction, all points at one
place for an axis, all points on one line for a normal/binormal/plane.

**Side surfaces** ("top surface", "bottom face", "front face", "left side", …) are planes of
the extreme band on that side: the point is the band's mean (as for "top"), the normal the
PCA normal of the band's points oriented towards the side (``n · u_side ≥ 0``), or ``u_side``
itself when the band is too thin or too few points to fit a plane.

**World directions** ("vertical axis", "vertical direction", "z axis", "up direction", "x
axis", "y axis") are the world's axes anchored at the cloud centre ("the vertical axis of the
table" is +z through the table's centre); "horizontal plane" / "horizontal surface" is the
plane through the centre with normal +z.

**Outward normals** (:func:`orient_outward`): a PCA normal's sign is only the sign rule; where
the side matters (a point "colinear with the normal of the surface by 10 cm", a clearance from
a plane) the constraint compiler flips it to point out of its object, into free space: away
from the interior (the centroid of the whole object's perceived clouds) when that lies clearly
off the surface's plane, else towards a point known to be in free space (the gripper at the
stage start), else the sign rule stands.

**Regions** (:func:`region_box`, :func:`opening_disk`): the robust axis-aligned box of a cloud
(per-axis percentiles :data:`BOX_PERCENTILE` … 100 − it, so one stray depth pixel does not
grow it) and the disk of an opening or ring (centre, unit axis, in-plane radius = the median
distance of the points from the centre in the ring's plane).

Geometry words (``GeometricRef.geometry``) map to a :class:`FeatureKind` with
:func:`geometry_kind`; :func:`compute_feature` evaluates a word on a cloud.
"""

from __future__ import annotations

import contextlib
import contextvars
import enum
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from geomanip.errors import GeometryError

FAT_RATIO = 0.5
"""Eigenvalue ratio that makes a cloud *fat* (disc-like) for :func:`symmetry_axis`."""
MIN_POINTS_DIRECTION = 3
"""Fewest points for an axis, normal, binormal or plane."""
EXTREME_BAND_FRACTION = 0.1
"""Width of the extreme-point band as a fraction of the cloud's extent along the axis."""
EXTREME_BAND_MIN_M = 0.002
"""Smallest extreme-point band, metres."""
_REL_EIG_TOL = 1e-10
"""An eigenvalue below this fraction of the largest counts as zero (degenerate spread)."""
OUTWARD_MIN_M = 0.005
"""A reference point must lie this far off a surface's plane to decide its outward side."""
BOX_PERCENTILE = 2.0
"""Per-axis percentile that bounds a region box (2 … 98 %)."""


class FeatureKind(enum.Enum):
    """What a geometry word denotes."""

    POINT = "point"
    DIRECTION = "direction"
    PLANE = "plane"


class Side(enum.Enum):
    """A world direction (paper convention: +x right, +y front — away from the robot —, +z
    up). A scene whose world axes differ declares its own directions
    (:func:`side_directions`, e.g. LIBERO's: right +y, front +x)."""

    LEFT = "left"
    RIGHT = "right"
    FRONT = "front"
    BACK = "back"
    TOP = "top"
    BOTTOM = "bottom"

    @property
    def vector(self) -> NDArray[np.float64]:
        """The unit world vector of this side (the scene's, inside :func:`side_directions`)."""
        scene = _SCENE_SIDES.get()
        if scene is not None and self in scene:
            return np.array(scene[self], dtype=np.float64)
        return np.array(_SIDE_VECTORS[self], dtype=np.float64)


_SCENE_SIDES: contextvars.ContextVar[dict[Side, tuple[float, float, float]] | None] = (
    contextvars.ContextVar("scene_sides", default=None))


@contextlib.contextmanager
def side_directions(sides: Mapping[str, Sequence[float]] | None) -> Iterator[None]:
    """Within the block, the side words mean the scene's world directions ``sides``
    (``{"right": (0, 1, 0), "front": (1, 0, 0), …}``; the words of :class:`Side`, unit
    vectors, horizontal for the four horizontal sides). ``None`` or empty: the paper's axes.

    Raises:
        GeometryError: an unknown side word or a vector that is not a unit vector.
    """
    table: dict[Side, tuple[float, float, float]] = {}
    for word, vec in (sides or {}).items():
        try:
            side = Side(word)
        except ValueError:
            raise GeometryError(f"unknown side {word!r}; sides: {', '.join(s.value for s in Side)}") from None
        v = np.asarray(vec, dtype=np.float64).reshape(-1)
        if v.shape != (3,) or abs(float(np.linalg.norm(v)) - 1.0) > 1e-6:
            raise GeometryError(f"the direction of side {word!r} must be a unit 3-vector, got {vec!r}")
        table[side] = (float(v[0]), float(v[1]), float(v[2]))
    token = _SCENE_SIDES.set(table or None)
    try:
        yield
    finally:
        _SCENE_SIDES.reset(token)


_SIDE_VECTORS: dict[Side, tuple[float, float, float]] = {
    Side.LEFT: (-1.0, 0.0, 0.0),
    Side.RIGHT: (1.0, 0.0, 0.0),
    Side.FRONT: (0.0, 1.0, 0.0),
    Side.BACK: (0.0, -1.0, 0.0),
    Side.TOP: (0.0, 0.0, 1.0),
    Side.BOTTOM: (0.0, 0.0, -1.0),
}


@dataclass(frozen=True)
class Feature:
    """A geometric feature of a cloud.

    Attributes:
        kind: point, direction or plane.
        point: (3,) metres: the point itself (POINT), or the anchor the direction passes
            through (the cloud centre) for DIRECTION and PLANE.
        direction: (3,) unit vector for DIRECTION (the direction) and PLANE (its normal);
            ``None`` for POINT.
    """

    kind: FeatureKind
    point: NDArray[np.float64]
    direction: NDArray[np.float64] | None = None


def check_cloud(points: NDArray[np.float64], min_points: int = 1) -> NDArray[np.float64]:
    """``points`` as a float (N, 3) array; raise GeometryError when it is unusable."""
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise GeometryError(f"a point cloud must have shape (N, 3), got {arr.shape}")
    if arr.shape[0] == 0:
        raise GeometryError("the point cloud is empty; a feature needs at least one point")
    if arr.shape[0] < min_points:
        raise GeometryError(
            f"the point cloud has {arr.shape[0]} point(s); this feature needs at least {min_points}"
        )
    if not np.all(np.isfinite(arr)):
        bad = int(np.count_nonzero(~np.all(np.isfinite(arr), axis=1)))
        raise GeometryError(f"the point cloud has {bad} point(s) with NaN or inf coordinates")
    return arr


def apply_sign_rule(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """``v`` normalised and flipped so that its largest-magnitude component is positive."""
    v = np.asarray(v, dtype=np.float64)
    n = float(np.linalg.norm(v))
    if not np.isfinite(n) or n == 0.0:
        raise GeometryError("cannot apply the sign rule to a zero or non-finite vector")
    v = v / n
    k = int(np.argmax(np.abs(v)))
    return -v if v[k] < 0 else v


def center(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """The mean of the points, metres."""
    return check_cloud(points).mean(axis=0)


def _principal(points: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Eigenvalues (ascending) and eigenvectors (columns) of the cloud's covariance."""
    P = check_cloud(points, MIN_POINTS_DIRECTION)
    Q = P - P.mean(axis=0)
    C = Q.T @ Q / P.shape[0]
    vals, vecs = np.linalg.eigh(C)
    return vals, vecs


def axis(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit eigenvector of the largest covariance eigenvalue (sign rule applied)."""
    vals, vecs = _principal(points)
    if vals[2] <= 1e-24:
        raise GeometryError("all points coincide; an axis needs points spread along a line")
    return apply_sign_rule(vecs[:, 2])


def symmetry_axis(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """The axis of an object: :func:`axis` for long clouds, :func:`normal` for fat ones.

    Fat: ``λ_mid ≥ FAT_RATIO · λ_max`` and ``λ_min < FAT_RATIO · λ_mid`` (a disc, a bowl, a
    nut). A can taller than wide is long; a cube is long (its axis is then arbitrary).
    """
    vals, vecs = _principal(points)
    if vals[2] <= 1e-24:
        raise GeometryError("all points coincide; an axis needs points spread along a line")
    if vals[1] >= FAT_RATIO * vals[2] and vals[0] < FAT_RATIO * vals[1]:
        return apply_sign_rule(vecs[:, 0])
    return apply_sign_rule(vecs[:, 2])


def _check_not_collinear(vals: NDArray[np.float64], what: str) -> None:
    if vals[2] <= 1e-24 or vals[1] <= _REL_EIG_TOL * vals[2]:
        raise GeometryError(
            f"the points are collinear (or coincide); a {what} needs points spread over a surface"
        )


def normal(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit eigenvector of the smallest covariance eigenvalue (sign rule applied)."""
    vals, vecs = _principal(points)
    _check_not_collinear(vals, "normal")
    return apply_sign_rule(vecs[:, 0])


def binormal(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit eigenvector of the middle covariance eigenvalue, ±(axis × normal) (sign rule)."""
    vals, vecs = _principal(points)
    _check_not_collinear(vals, "binormal")
    return apply_sign_rule(vecs[:, 1])


@dataclass(frozen=True)
class Plane:
    """A plane through ``point`` with unit ``normal`` (metres)."""

    point: NDArray[np.float64]
    normal: NDArray[np.float64]


def plane(points: NDArray[np.float64]) -> Plane:
    """The least-squares plane: through the centre, normal = :func:`normal`."""
    return Plane(center(points), normal(points))


def extreme_point(points: NDArray[np.float64], side: Side) -> NDArray[np.float64]:
    """Mean of the points within the extreme band on ``side`` (see module docstring)."""
    P = check_cloud(points)
    u = side.vector
    s = P @ u
    hi = float(s.max())
    extent = hi - float(s.min())
    band = max(EXTREME_BAND_FRACTION * extent, EXTREME_BAND_MIN_M)
    return P[s >= hi - band].mean(axis=0)


# --------------------------------------------------------------------------- geometry words

_CENTER_WORDS = (
    "center", "centre", "center point", "centre point", "centroid", "middle", "middle point",
    "area", "point", "position", "location", "edge", "tip", "end", "rim", "hole", "opening",
    "body", "part", "handle", "region", "spot", "mass center", "center of mass",
    "ring", "mouth", "loop", "annulus", "rim center", "opening center", "midpoint", "corner",
)  # fmt: skip
_AXIS_WORDS = (
    "heading direction", "heading", "direction", "long axis", "main axis", "principal axis",
    "line", "orientation", "length", "lengthwise direction", "vector",
)  # fmt: skip
_SYMMETRY_AXIS_WORDS = ("axis", "axis of rotation", "rotation axis", "symmetry axis", "axis of symmetry")
_NORMAL_WORDS = ("normal", "normal direction", "normal vector", "surface normal")
_BINORMAL_WORDS = ("binormal", "binormal direction")
_PLANE_WORDS = ("plane", "surface", "face", "flat surface", "side", "side surface", "side face")
_SIDE_ALIASES: dict[str, Side] = {
    "left": Side.LEFT, "leftmost": Side.LEFT, "right": Side.RIGHT, "rightmost": Side.RIGHT,
    "front": Side.FRONT, "frontmost": Side.FRONT, "back": Side.BACK, "rear": Side.BACK,
    "top": Side.TOP, "topmost": Side.TOP, "upper": Side.TOP, "highest": Side.TOP,
    "bottom": Side.BOTTOM, "lower": Side.BOTTOM, "lowest": Side.BOTTOM,
}  # fmt: skip
_SIDE_NOUNS = ("", "edge", "point", "area", "end", "corner", "part", "tip", "region")
_SIDE_PLANE_NOUNS = ("surface", "face", "plane", "layer", "side", "wall", "panel")
"""Nouns that make "<side> <noun>" a plane of the side's extreme band ("top surface")."""
_WORLD_DIRECTIONS: dict[str, tuple[float, float, float]] = {
    "vertical axis": (0.0, 0.0, 1.0), "vertical direction": (0.0, 0.0, 1.0),
    "vertical line": (0.0, 0.0, 1.0),
    "z axis": (0.0, 0.0, 1.0), "z direction": (0.0, 0.0, 1.0), "world z axis": (0.0, 0.0, 1.0),
    "up direction": (0.0, 0.0, 1.0), "upward direction": (0.0, 0.0, 1.0),
    "gravity direction": (0.0, 0.0, 1.0), "gravity axis": (0.0, 0.0, 1.0), "x axis": (1.0, 0.0, 0.0), "x direction": (1.0, 0.0, 0.0),
    "y axis": (0.0, 1.0, 0.0), "y direction": (0.0, 1.0, 0.0),
}  # fmt: skip
"""World directions a geometry word can name (anchored at the cloud centre)."""
_HORIZONTAL_PLANE_WORDS = ("horizontal plane", "horizontal surface", "horizontal face", "level surface")


class _Extract(enum.Enum):
    CENTER = "center"
    AXIS = "axis"
    SYMMETRY_AXIS = "symmetry axis"
    NORMAL = "normal"
    BINORMAL = "binormal"
    PLANE = "plane"
    HORIZONTAL_PLANE = "horizontal plane"


@dataclass(frozen=True)
class _World:
    """A world direction named by a geometry word."""

    vector: tuple[float, float, float]


_How = _Extract | Side | _World


def _build_vocabulary() -> dict[str, tuple[FeatureKind, _How]]:
    vocab: dict[str, tuple[FeatureKind, _How]] = {}
    for w in _CENTER_WORDS:
        vocab[w] = (FeatureKind.POINT, _Extract.CENTER)
    for w in _AXIS_WORDS:
        vocab[w] = (FeatureKind.DIRECTION, _Extract.AXIS)
    for w in _SYMMETRY_AXIS_WORDS:
        vocab[w] = (FeatureKind.DIRECTION, _Extract.SYMMETRY_AXIS)
    for w in _NORMAL_WORDS:
        vocab[w] = (FeatureKind.DIRECTION, _Extract.NORMAL)
    for w in _BINORMAL_WORDS:
        vocab[w] = (FeatureKind.DIRECTION, _Extract.BINORMAL)
    for w in _PLANE_WORDS:
        vocab[w] = (FeatureKind.PLANE, _Extract.PLANE)
    for adj, side in _SIDE_ALIASES.items():
        for noun in _SIDE_NOUNS:
            vocab[f"{adj} {noun}".strip()] = (FeatureKind.POINT, side)
        for noun in _SIDE_PLANE_NOUNS:
            vocab[f"{adj} {noun}"] = (FeatureKind.PLANE, side)
    for w, vec in _WORLD_DIRECTIONS.items():
        vocab[w] = (FeatureKind.DIRECTION, _World(vec))
    for w in _HORIZONTAL_PLANE_WORDS:
        vocab[w] = (FeatureKind.PLANE, _Extract.HORIZONTAL_PLANE)
    return vocab


GEOMETRY_WORDS: dict[str, tuple[FeatureKind, _How]] = _build_vocabulary()
"""Every known geometry word → (kind, how it is computed)."""


def normalize_geometry_word(word: str) -> str:
    """Lower case, single spaces, no leading article, ``-most``/``'s`` kept as written."""
    w = " ".join(word.lower().replace("-", " ").split())
    for art in ("the ", "a ", "an "):
        if w.startswith(art):
            w = w[len(art) :]
    return w


def known_geometry_words() -> tuple[str, ...]:
    """The geometry words :func:`geometry_kind` accepts, sorted."""
    return tuple(sorted(GEOMETRY_WORDS))


def _lookup(word: str) -> tuple[FeatureKind, _How]:
    w = normalize_geometry_word(word)
    found = GEOMETRY_WORDS.get(w)
    if found is None and w.endswith("s") and w[:-1] in GEOMETRY_WORDS:
        found = GEOMETRY_WORDS[w[:-1]]
    if found is None:
        raise GeometryError(
            f"unknown geometry word {word!r}; known words are: " + ", ".join(known_geometry_words())
        )
    return found


_GEOMETRY_FILLERS = frozenset(
    {
        "exact", "precise", "actual", "very", "geometric", "geometrical", "approximate", "true",
        "whole", "entire", "main", "its", "own", "same",
    }
)  # fmt: skip
"""Words dropped from an unknown geometry phrase before it is read again ("exact center")."""
_PLANE_LIKE_NOUNS = frozenset(
    {
        *_SIDE_PLANE_NOUNS, "board", "plate", "shelf", "slab", "deck", "tier", "level", "floor",
        "ceiling", "lid", "cover", "sheet", "ledge", "platform", "tray",
    }
)  # fmt: skip
"""Nouns that make "<side> <noun>" that side's surface ("bottom board" = bottom surface)."""


def canonical_geometry_word(word: str) -> str | None:
    """A geometry word :func:`compute_feature` knows that ``word`` means, or ``None``.

    ``word`` itself when it is known; else, in order, with the filler words
    (:data:`_GEOMETRY_FILLERS`) dropped: the phrase if known ("exact center" → "center"); a
    side adjective then a noun — a flat noun (:data:`_PLANE_LIKE_NOUNS`) is that side's
    surface ("bottom board" → "bottom surface"), any other noun that side's extreme point
    ("top knob" → "top"); the longest known tail ("hinge axis" → "axis", "door center" →
    "center"); the longest known head ("center spot area" → "center"). ``None`` when no word
    of it is known ("wobble"): callers take the centre (see
    :func:`geomanip.constraints.relations.known_geometry`)."""
    w = normalize_geometry_word(word)
    if is_geometry_word(w):
        return w
    words = [x for x in w.replace("'s", "").split() if x not in _GEOMETRY_FILLERS]
    if not words:
        return None
    phrase = " ".join(words)
    if is_geometry_word(phrase):
        return phrase
    if len(words) > 1 and words[0] in _SIDE_ALIASES:
        noun = words[-1].removesuffix("s") if words[-1] not in _PLANE_LIKE_NOUNS else words[-1]
        return f"{words[0]} surface" if noun in _PLANE_LIKE_NOUNS else words[0]
    for k in range(1, len(words)):
        tail = " ".join(words[k:])
        if is_geometry_word(tail):
            return tail
    for k in range(len(words) - 1, 0, -1):
        head = " ".join(words[:k])
        if is_geometry_word(head):
            return head
    return None


def is_geometry_word(word: str) -> bool:
    """True when :func:`geometry_kind` knows ``word``."""
    try:
        _lookup(word)
    except GeometryError:
        return False
    return True


def geometry_kind(word: str) -> FeatureKind:
    """The feature kind of a geometry word; raises GeometryError listing the known words."""
    return _lookup(word)[0]


def geometry_side(word: str) -> Side | None:
    """The extreme side a geometry word names ("left edge" → LEFT, "top surface" → TOP), or
    ``None``."""
    how = _lookup(word)[1]
    return how if isinstance(how, Side) else None


def world_direction(word: str) -> NDArray[np.float64] | None:
    """The world direction a geometry word names ("vertical axis" → +z), or ``None``."""
    try:
        how = _lookup(word)[1]
    except GeometryError:
        return None
    return np.array(how.vector, dtype=np.float64) if isinstance(how, _World) else None


def is_normal_word(word: str) -> bool:
    """True for words whose direction is a surface normal (normal and plane words): their
    sign can be oriented outward (:func:`orient_outward`)."""
    try:
        kind, how = _lookup(word)
    except GeometryError:
        return False
    return how is _Extract.NORMAL or (kind is FeatureKind.PLANE and how is _Extract.PLANE)


def compute_feature(points: NDArray[np.float64], word: str) -> Feature:
    """Evaluate geometry ``word`` on ``points``.

    POINT words give the centre or an extreme point; DIRECTION words give the direction with
    the cloud centre as anchor; PLANE words give the centre and the normal.
    """
    kind, how = _lookup(word)
    if isinstance(how, Side):
        if kind is FeatureKind.PLANE:
            return side_surface(points, how)
        return Feature(FeatureKind.POINT, extreme_point(points, how))
    c = center(points)
    if isinstance(how, _World):
        return Feature(FeatureKind.DIRECTION, c, np.array(how.vector, dtype=np.float64))
    if how is _Extract.HORIZONTAL_PLANE:
        return Feature(FeatureKind.PLANE, c, np.array([0.0, 0.0, 1.0]))
    if how is _Extract.CENTER:
        return Feature(FeatureKind.POINT, c)
    if how is _Extract.AXIS:
        return Feature(FeatureKind.DIRECTION, c, axis(points))
    if how is _Extract.SYMMETRY_AXIS:
        return Feature(FeatureKind.DIRECTION, c, symmetry_axis(points))
    if how is _Extract.NORMAL:
        return Feature(FeatureKind.DIRECTION, c, normal(points))
    if how is _Extract.BINORMAL:
        return Feature(FeatureKind.DIRECTION, c, binormal(points))
    return Feature(kind, c, normal(points))


def side_surface(points: NDArray[np.float64], side: Side) -> Feature:
    """The plane of the extreme band on ``side`` ("the top surface"): the band's mean, and the
    band's PCA normal oriented towards ``side`` — or the side's vector when the band does not
    span a plane (fewer than :data:`MIN_POINTS_DIRECTION` points, or collinear)."""
    P = check_cloud(points)
    u = side.vector
    s = P @ u
    hi = float(s.max())
    band = max(EXTREME_BAND_FRACTION * (hi - float(s.min())), EXTREME_BAND_MIN_M)
    layer = P[s >= hi - band]
    c = layer.mean(axis=0)
    n = u.copy()
    if layer.shape[0] >= MIN_POINTS_DIRECTION:
        Q = layer - c
        vals, vecs = np.linalg.eigh(Q.T @ Q / layer.shape[0])
        if vals[2] > 1e-24 and vals[1] > _REL_EIG_TOL * vals[2]:
            n = vecs[:, 0]
            n = -n if float(n @ u) < 0.0 else n
    return Feature(FeatureKind.PLANE, c, n / float(np.linalg.norm(n)))


def orient_outward(
    direction: NDArray[np.float64],
    anchor: NDArray[np.float64],
    interior: NDArray[np.float64] | None = None,
    free_point: NDArray[np.float64] | None = None,
    min_offset: float = OUTWARD_MIN_M,
) -> NDArray[np.float64]:
    """A surface normal flipped to point out of its object (towards free space).

    With the normal ``n`` of the plane through ``anchor``: if ``interior`` (a point inside the
    object, e.g. the centroid of all of the object's perceived clouds) lies at least
    ``min_offset`` off the plane, ``n`` is chosen with ``n · (anchor − interior) > 0``;
    otherwise, if ``free_point`` (a point in free space, e.g. the gripper) lies that far off
    the plane, ``n · (free_point − anchor) > 0``; otherwise ``n`` is returned as it is (the
    sign rule).
    """
    n = np.asarray(direction, dtype=np.float64)
    a = np.asarray(anchor, dtype=np.float64)
    if interior is not None:
        s = float(n @ (a - np.asarray(interior, dtype=np.float64)))
        if abs(s) >= min_offset:
            return n if s > 0 else -n
    if free_point is not None:
        s = float(n @ (np.asarray(free_point, dtype=np.float64) - a))
        if abs(s) >= min_offset:
            return n if s > 0 else -n
    return n


@dataclass(frozen=True)
class Box:
    """An axis-aligned box: ``center`` and non-negative ``half`` extents (metres)."""

    center: NDArray[np.float64]
    half: NDArray[np.float64]


def region_box(points: NDArray[np.float64], percentile: float = BOX_PERCENTILE) -> Box:
    """The robust axis-aligned box of a cloud: per axis, from the ``percentile``-th to the
    ``(100 − percentile)``-th percentile of the coordinates."""
    P = check_cloud(points)
    lo = np.percentile(P, percentile, axis=0)
    hi = np.percentile(P, 100.0 - percentile, axis=0)
    return Box((lo + hi) / 2.0, (hi - lo) / 2.0)


@dataclass(frozen=True)
class Disk:
    """The disk of an opening or ring: ``center``, unit ``axis`` (its normal) and ``radius``."""

    center: NDArray[np.float64]
    axis: NDArray[np.float64]
    radius: float


def opening_disk(points: NDArray[np.float64]) -> Disk:
    """The disk spanned by a ring / rim / opening cloud: centre = the mean, axis = the PCA
    normal (sign rule), radius = the median in-plane distance of the points from the centre."""
    c = center(points)
    n = normal(points)
    Q = np.asarray(points, dtype=np.float64) - c
    inplane = Q - np.outer(Q @ n, n)
    return Disk(c, n, float(np.median(np.linalg.norm(inplane, axis=1))))
