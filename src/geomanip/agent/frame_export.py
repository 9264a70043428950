"""Write a simulated scene's observation as the files of an RGB-D upload.

:func:`export_frame` turns a :class:`~geomanip.agent.scene.Scene`'s observation into exactly
the files :func:`~geomanip.agent.scene.load_uploaded_scene` reads (``geomanip export-frame``
on the command line). A user with a real camera writes the same files from their own sensor:

=================== =========================================================================
file                format
=================== =========================================================================
``rgb.png``         8-bit RGB PNG, (H, W), in the camera's **own** orientation — the one the
                    depth, segmentation and intrinsics refer to (MetaWorld's ``corner*``
                    cameras are upside down; their image is *not* turned for display here,
                    since an upload is shown as it is).
``depth.npy``       ``numpy.save`` of an (H, W) float32 array: metres along the optical axis
                    (OpenCV z), 0 where there is no depth.
``depth.png``       the same depth as a 16-bit single-channel PNG in millimetres,
                    ``round(1000 d)``; 0 where there is no depth or ``d`` > 65.535 m. Either
                    depth file may be uploaded (the PNG is within 0.5 mm of the ``.npy``).
``segmentation.png`` 16-bit single-channel PNG of instance ids, (H, W): 0 the background,
                    ``k`` ≥ 1 the ``k``-th candidate of the observation (in its order).
``labels.txt``      one line per id, ``"k: object"`` or ``"k: object.part"`` (below).
``labels.json``     the same names as JSON ``{"k": "object.part", ...}`` plus
                    ``"gripper": [x, y, z]``, the observed gripper position (world, metres),
                    where stage 1 starts from. The upload format carries the gripper's
                    *position* only: its rotation is always the downward one (approach −z,
                    MetaWorld's fixed gripper rotation); without ``gripper`` (``labels.txt``)
                    the gripper is 0.3 m above the centroid of the labelled points.
``intrinsics.txt``  ``"fx fy cx cy"`` in pixels (pinhole; ``u = fx x/z + cx``).
``extrinsics.json`` JSON 4×4 nested list, ``T_world_camera``: OpenCV camera frame (x right,
                    y down, z forward) → world, world +z up.
=================== =========================================================================

**The names** (:func:`upload_labels`). An upload's vocabulary is built from its labels alone
(one object per object name, one part word per id), so the exporter writes each candidate in
the scene vocabulary's own words: the object whose default labels or part words contain the
candidate's label; its name is the object's first name that is one word (else its first
name: ``"basketball hoop"``/``"hoop"`` → ``hoop``; ``"table"``), made unique among the
scene's objects (``bowl 2``); a candidate that is one of its object's default labels is
written as the object itself (``3: hoop``) — so "the hoop", "the surface of the table" (the
table's top layer) mean what they mean in simulation —, any other as
``object.<its first part word>`` (``4: hoop.backboard``). What the format cannot say, and so
may resolve differently in an upload: several part words of one label ("the rim of the hoop"
is the hoop's label in simulation; in an upload "rim" is the geometry word, the boundary band
of the hoop's mask), other names of an object ("the basketball hoop" is found fuzzily), the
colours and categories of LIBERO instances, and parts carved from one segment (drawers, a
stove's knob) — the simulator's segmentation is exported, not the carve.
"""

from __future__ import annotations

import json
import logging
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from geomanip.agent.scene import Scene
from geomanip.envs.base import CandidatePart, Observation
from geomanip.envs.vocabulary import SceneObject, SceneVocabulary
from geomanip.errors import UploadError

log = logging.getLogger(__name__)

MAX_PNG_MM = 65535
"""The largest depth a 16-bit millimetre PNG holds (65.535 m)."""


@dataclass(frozen=True)
class FrameFiles:
    """The files of one exported frame (see the module docstring for their formats).

    Attributes:
        rgb: ``rgb.png``.
        depth_npy: ``depth.npy`` (float32 metres).
        depth_png: ``depth.png`` (uint16 millimetres).
        segmentation: ``segmentation.png`` (uint16 ids, 0 the background).
        labels: ``labels.txt`` (``"id: object.part"`` lines).
        labels_json: ``labels.json`` (the same names and the gripper position).
        intrinsics: ``intrinsics.txt`` (``"fx fy cx cy"``).
        extrinsics: ``extrinsics.json`` (the 4×4 ``T_world_camera``).
    """

    rgb: Path
    depth_npy: Path
    depth_png: Path
    segmentation: Path
    labels: Path
    labels_json: Path
    intrinsics: Path
    extrinsics: Path

    def all(self) -> tuple[Path, ...]:
        """Every file, in the order of the attributes."""
        return (self.rgb, self.depth_npy, self.depth_png, self.segmentation, self.labels,
                self.labels_json, self.intrinsics, self.extrinsics)

    def upload_arguments(self, *, depth_png: bool = False, gripper: bool = True) -> dict[str, Any]:
        """The keyword arguments of :func:`~geomanip.agent.scene.load_uploaded_scene` and
        :meth:`~geomanip.agent.session.AgentSession.load_upload` for these files (the text
        fields read): the ``.npy`` depth (or the PNG with ``depth_png``), ``labels.json``
        with the gripper position (or ``labels.txt`` without it, ``gripper=False``)."""
        labels = self.labels_json if gripper else self.labels
        return {"rgb": self.rgb, "depth": self.depth_png if depth_png else self.depth_npy,
                "intrinsics": self.intrinsics.read_text(encoding="utf-8"),
                "extrinsics": self.extrinsics.read_text(encoding="utf-8"),
                "segmentation": self.segmentation,
                "labels": labels.read_text(encoding="utf-8")}


# --------------------------------------------------------------------------- names


def _owner(label: str, objects: tuple[SceneObject, ...]) -> SceneObject | None:
    """The object a candidate label shows: one listing it as a default label, else as a part."""
    for o in objects:
        if label in o.default:
            return o
    for o in objects:
        if any(label in labels for labels in o.parts.values()):
            return o
    return None


def _clean(text: str) -> str:
    """Lower case, single spaces, no ``.`` or ``:`` (they separate the fields of a label)."""
    return re.sub(r"\s+", " ", re.sub(r"[.:]", " ", text.lower().replace("_", " "))).strip()


def _object_name(o: SceneObject) -> str:
    """The object's first one-word name (what programs mostly say), else its first name."""
    names = [_clean(n) for n in o.names if _clean(n)]
    single = [n for n in names if " " not in n]
    return (single or names or ["object"])[0]


def upload_labels(vocabulary: SceneVocabulary,
                  candidates: tuple[CandidatePart, ...]) -> dict[int, str]:
    """Upload id (``k`` ≥ 1, the ``k``-th candidate) → ``"object"`` / ``"object.part"`` in the
    vocabulary's words (the rules are in the module docstring).

    A candidate of no vocabulary object keeps its own label as the object name.
    """
    objects = tuple(vocabulary.objects)
    names: dict[int, str] = {}
    used: dict[str, int] = {}
    for obj_ in objects:
        base = _object_name(obj_)
        n = used.get(base, 0) + 1
        used[base] = n
        names[id(obj_)] = base if n == 1 else f"{base} {n}"
    owners = {c.label: _owner(c.label, objects) for c in candidates}
    shown: dict[int, set[str]] = {}
    for label, owner in owners.items():
        if owner is not None:
            shown.setdefault(id(owner), set()).add(label)
    out: dict[int, str] = {}
    for k, cand in enumerate(candidates, start=1):
        o = owners[cand.label]
        if o is None:
            obj, part = (_clean(w) for w in (cand.label.partition(".")[0],
                                             cand.label.partition(".")[2]))
            out[k] = f"{obj or 'object'}.{part}" if part else (obj or "object")
            continue
        name = names[id(o)]
        word = _part_word(o, cand.label)
        # a default label is written as the object itself unless every shown label of the
        # object is a default one (then the upload's default, all its labels, is the same)
        all_default = shown[id(o)] <= set(o.default)
        if word is None or (cand.label in o.default and not all_default):
            out[k] = name
        else:
            out[k] = f"{name}.{word}"
    return out


def _part_word(o: SceneObject, label: str) -> str | None:
    """The object's first part word meaning exactly ``label`` (else one including it), not
    one of the object's own names (those mean the object anyway)."""
    own = {_clean(n) for n in o.names}
    for exact in (True, False):
        for w, labels in o.parts.items():
            word = _clean(w)
            if word and word not in own and (labels == (label,) if exact else label in labels):
                return word
    return None


# --------------------------------------------------------------------------- files


def upload_segmentation(obs: Observation) -> NDArray[np.uint16]:
    """The observation's segmentation as upload ids: 0 the background (and any pixel of no
    listed candidate), ``k`` the ``k``-th candidate's pixels."""
    seg = np.asarray(obs.segmentation)
    out = np.zeros(seg.shape, dtype=np.uint16)
    for k, cand in enumerate(obs.candidates, start=1):
        out[seg == cand.segment_id] = k
    return out


def depth_millimetres(depth_m: NDArray[np.floating]) -> NDArray[np.uint16]:
    """Metres → 16-bit millimetres, ``round(1000 d)``; 0 where ``d`` is 0, negative,
    non-finite or beyond :data:`MAX_PNG_MM` mm."""
    d = np.asarray(depth_m, dtype=np.float64)
    mm = np.where(np.isfinite(d) & (d > 0), np.round(d * 1000.0), 0.0)
    mm = np.where(mm > MAX_PNG_MM, 0.0, mm)
    return mm.astype(np.uint16)


def _write_png(path: Path, image: NDArray[Any]) -> None:
    from PIL import Image

    arr = np.ascontiguousarray(image)
    # PIL writes a uint16 (H, W) array as a 16-bit greyscale PNG (mode "I;16")
    im = Image.fromarray(arr if arr.dtype == np.uint16 else arr.astype(np.uint8))
    im.save(path, format="PNG")


def export_frame(scene: Scene, out_dir: Path) -> FrameFiles:
    """Write ``scene``'s observation as upload files under ``out_dir`` (created).

    Raises:
        UploadError: the observation has no colour image or no candidate to label.
    """
    obs = scene.observation
    if obs.rgb is None:
        raise UploadError("the observation has no colour image; observe with rgb=True")
    if not obs.candidates:
        raise UploadError("the observation shows no candidate part: nothing to label")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = FrameFiles(rgb=out / "rgb.png", depth_npy=out / "depth.npy",
                       depth_png=out / "depth.png", segmentation=out / "segmentation.png",
                       labels=out / "labels.txt", labels_json=out / "labels.json",
                       intrinsics=out / "intrinsics.txt", extrinsics=out / "extrinsics.json")
    rgb = np.asarray(obs.rgb, dtype=np.uint8)
    _write_png(files.rgb, rgb)
    depth = np.asarray(obs.depth_m, dtype=np.float32)
    depth = np.where(np.isfinite(depth) & (depth > 0), depth, np.float32(0.0)).astype(np.float32)
    np.save(files.depth_npy, depth, allow_pickle=False)
    _write_png(files.depth_png, depth_millimetres(depth))
    _write_png(files.segmentation, upload_segmentation(obs))
    labels = upload_labels(scene.vocabulary, tuple(obs.candidates))
    files.labels.write_text("".join(f"{k}: {name}\n" for k, name in sorted(labels.items())),
                            encoding="utf-8")
    doc: dict[str, Any] = {str(k): name for k, name in sorted(labels.items())}
    doc["gripper"] = [float(v) for v in np.asarray(obs.ee_pose.translation, dtype=np.float64)]
    files.labels_json.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    K = obs.intrinsics
    files.intrinsics.write_text(" ".join(repr(float(v)) for v in (K.fx, K.fy, K.cx, K.cy))
                                + "\n", encoding="utf-8")
    T = np.asarray(obs.T_world_camera, dtype=np.float64)
    files.extrinsics.write_text(json.dumps([[float(v) for v in row] for row in T]) + "\n",
                                encoding="utf-8")
    log.info("exported %s to %s (%d labelled ids)", scene, out, len(labels))
    return files


__all__ = ["FrameFiles", "MAX_PNG_MM", "depth_millimetres", "export_frame", "upload_labels",
           "upload_segmentation"]
