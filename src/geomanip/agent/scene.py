"""The scene a browser session works on: a simulator task it owns, or an uploaded RGB-D frame.

A :class:`Scene` holds one observation (rendered *with* colour) that the program preview is
solved from, the scene's vocabulary and label selector, the default command, and — for a
simulated scene — its own environment on its own :class:`~geomanip.agent.sim_worker.
SimWorker` thread. Each scene builds its own environment (never the process-wide
``cached_env``, which closes the others), so two sessions may hold different tasks at once.

Simulated scenes (:func:`load_scene`):

* ``SceneSpec("metaworld", "basketball", seed=0, camera="corner")``: a MetaWorld task with a
  library program (:func:`geomanip.planning.library.library_tasks`), a layout seed ≥ 0, a
  camera of :data:`~geomanip.commands.run.PERCEPTION_CAMERAS`; the command is the library
  program's task line. MetaWorld's ``corner*`` cameras are upside down: ``display_rgb`` is the
  image turned by π (:func:`~geomanip.envs.render.upright`, as the videos are), while
  ``observation`` and every mask computed from it stay in the camera's own orientation; use
  :meth:`Scene.to_display` to turn a mask or overlay the same way.
* ``SceneSpec("libero", "libero_goal/7", seed=3, camera="agentview")``: a LIBERO task
  (``<suite>/<number or words>``), ``seed`` the init state; the command is the task's
  instruction.

Uploaded RGB-D frames (:func:`load_uploaded_scene`; ``can_run`` is False — there is no robot
to run on; the program can be planned, edited and previewed). Formats:

* **rgb**: a PNG or JPEG colour image (H, W); greyscale and RGBA are converted to RGB. It is
  shown as it is (taken to be upright already).
* **depth**: ``.npy`` of shape (H, W), float, metres along the optical axis; or a 16-bit
  single-channel PNG in millimetres. 0, negative or non-finite values mean "no depth".
* **intrinsics** (text): ``"fx fy cx cy"`` (four numbers, pixels), or JSON
  ``{"fx": .., "fy": .., "cx": .., "cy": ..}``, or a 3×3 camera matrix as JSON
  ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``.
* **extrinsics** (text): the 4×4 camera → world matrix ``T_world_camera`` with the *OpenCV*
  camera frame (x right, y down, z forward), as JSON (a nested list, or
  ``{"T_world_camera": [[..]]}``) or 16 numbers in row order. Its rotation must be a proper
  rotation (orthonormal within 1e-3, determinant +1) and its last row ``0 0 0 1``.
  World +z is up (the gripper's default pose points down along −z).
* **segmentation**: a single-channel PNG (8- or 16-bit) or ``.npy`` (H, W) of integer
  instance ids, 0 the background. It stands in for a class-agnostic segmenter, as the
  simulator's segmentation render does.
* **labels** (text): JSON ``{"1": "red bowl", "2": "mug.handle", ...}`` or lines
  ``"1: red bowl"`` / ``"2: mug.handle"`` naming every id of the segmentation: ``object`` or
  ``object.part``; ids sharing an object name are one object (its parts by part word). JSON
  may add ``"gripper": [x, y, z]``: the gripper's position (world, metres) that stage 1 starts
  from; without it the gripper is 0.3 m above the centroid of the labelled points, pointing
  down (approach −z), open.

Each file may be at most ``max_bytes`` (default 20 MB). Every bad input raises
:class:`~geomanip.errors.UploadError` saying what was wrong and what would be right.
"""

from __future__ import annotations

import io
import json
import logging
import re
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from geomanip.agent.sim_worker import SimWorker
from geomanip.envs.base import BACKGROUND, CameraIntrinsics, CandidatePart, Observation
from geomanip.envs.vocabulary import SceneObject, SceneVocabulary
from geomanip.errors import ConfigError, UploadError
from geomanip.geometry.pose import Pose

log = logging.getLogger(__name__)

KINDS = ("metaworld", "libero", "upload")
"""The scene kinds."""

METAWORLD_IMAGE_SIZE = (320, 240)
"""(width, height) of MetaWorld perception images (the AVDC protocol's)."""

LIBERO_IMAGE_SIZE = (256, 256)
"""(width, height) of LIBERO perception images."""

MAX_UPLOAD_BYTES = 20 * 1024 * 1024
"""The default largest uploaded file, bytes."""

DOWN_ROTATION = np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])
"""A gripper rotation with the approach (third column) pointing down, −z."""

DEFAULT_GRIPPER_HEIGHT_M = 0.3
"""An uploaded scene's default gripper height above the labelled points' centroid."""


@dataclass(frozen=True)
class SceneSpec:
    """What scene to load.

    Attributes:
        kind: ``"metaworld"``, ``"libero"`` or ``"upload"``.
        task: MetaWorld task (``"basketball"``), LIBERO ``"<suite>/<task>"``, or the uploaded
            frame's name.
        seed: MetaWorld layout seed; LIBERO init state.
        camera: the one camera perceived through (``""``: the kind's default, ``corner`` /
            ``agentview``).
        image_size: (width, height) of the rendered images, pixels (``None``: the kind's
            default, :data:`METAWORLD_IMAGE_SIZE` / :data:`LIBERO_IMAGE_SIZE`).

    A loaded :class:`Scene`'s ``spec`` has every default filled in.
    """

    kind: str
    task: str
    seed: int = 0
    camera: str = ""
    image_size: tuple[int, int] | None = None


class Scene:
    """A loaded scene (see the module docstring).

    Attributes:
        spec: what was loaded (a LIBERO task's ``task`` is its resolved key).
        observation: the observation the preview is solved from (with ``rgb``).
        display_rgb: the colour image turned upright for display.
        vocabulary: the scene's objects and part words.
        selector: the label selector of ``vocabulary``.
        command: the default task words.
        can_run: a program can be executed (False for uploads).
        env: the scene's own environment (``None`` for uploads); touch it only through
            ``worker``.
        worker: the thread that owns ``env`` (``None`` for uploads).
        flipped: ``display_rgb`` is the observation's image turned by π.
        version: increases each time ``observation`` is replaced (:meth:`reset`).
    """

    def __init__(self, spec: SceneSpec, observation: Observation, vocabulary: SceneVocabulary,
                 command: str, *, env: Any = None, worker: SimWorker | None = None,
                 flipped: bool = False) -> None:
        from geomanip.perception.selection import LabelSelector

        self.spec = spec
        self.vocabulary = vocabulary
        self.selector = LabelSelector.from_vocabulary(vocabulary)
        self.command = command
        self.env = env
        self.worker = worker
        self.flipped = bool(flipped)
        self.version = 0
        self._lock = threading.Lock()
        self.observation = observation
        self.display_rgb = self.to_display(observation.require_rgb("the scene's display"))

    @property
    def can_run(self) -> bool:
        return self.env is not None and self.worker is not None and not self.worker.closed

    @property
    def lock(self) -> threading.Lock:
        """Held while a run uses the environment (a preview waits for the reset after it)."""
        return self._lock

    def to_display(self, image: NDArray[Any]) -> NDArray[Any]:
        """``image`` (in the observation's orientation: rgb, a mask) as shown upright."""
        arr = np.asarray(image)
        return np.ascontiguousarray(np.rot90(arr, 2)) if self.flipped else np.array(arr)

    def sim(self, fn: Any, *args: Any, **kwargs: Any) -> Any:
        """Run ``fn(*args, **kwargs)`` on the scene's simulator thread.

        Raises:
            AgentError: an uploaded scene has no simulator.
        """
        from geomanip.errors import AgentError

        if self.worker is None:
            raise AgentError(f"the scene {self.spec.task!r} is an uploaded frame: it has no "
                             "simulator to run on (pick a MetaWorld or LIBERO scene to run)")
        return self.worker.call(fn, *args, **kwargs)

    def reset(self) -> Observation:
        """Reset the environment to the scene's seed and observe again (after a run, so the
        preview's observation is the initial one again); an uploaded scene keeps its frame."""
        if self.env is None:
            return self.observation
        env, spec = self.env, self.spec

        def _do() -> Observation:
            env.reset(int(spec.seed))
            return env.observe(spec.camera, rgb=True)

        obs = self.sim(_do)
        self.observation = obs
        self.display_rgb = self.to_display(obs.require_rgb("the scene's display"))
        self.version += 1
        return obs

    def close(self) -> None:
        """Close the environment (on its thread) and stop the thread (idempotent)."""
        if self.worker is not None:
            self.worker.close()

    def __repr__(self) -> str:
        return (f"Scene({self.spec.kind}:{self.spec.task} seed {self.spec.seed} camera "
                f"{self.spec.camera}, can_run={self.can_run})")


# --------------------------------------------------------------------------- the catalogue


@dataclass(frozen=True)
class SceneCatalogue:
    """The scene choices of the page.

    Attributes:
        metaworld_tasks: (task, task words) of every MetaWorld task with a library program.
        metaworld_cameras: MetaWorld's perception cameras.
        libero_tasks: (``<suite>/<index>``, instruction) of every LIBERO task with a library
            program.
        libero_cameras: LIBERO's perception cameras.
    """

    metaworld_tasks: tuple[tuple[str, str], ...]
    metaworld_cameras: tuple[str, ...]
    libero_tasks: tuple[tuple[str, str], ...]
    libero_cameras: tuple[str, ...]

    @property
    def libero_suites(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(k.split("/")[0] for k, _ in self.libero_tasks))


_TASK_LINE = re.compile(r'^-\s+"(.*)"\s*:\s*$')


def _task_line(path: Path) -> str:
    """The task words of a program file (its first ``- "task":`` line), "" when none."""
    try:
        for line in path.read_text(encoding="utf-8").splitlines():
            m = _TASK_LINE.match(line.strip())
            if m:
                return m.group(1)
    except OSError:
        pass
    return ""


def scene_catalogue() -> SceneCatalogue:
    """The scenes the page offers, read from the program library (imports neither MuJoCo nor
    LIBERO)."""
    from geomanip.commands.run import LIBERO_CAMERAS, PERCEPTION_CAMERAS
    from geomanip.planning.library import library_root, library_tasks, suites

    root = library_root(None)
    mw: tuple[tuple[str, str], ...] = ()
    if "metaworld" in suites():
        mw = tuple((t, _task_line(root / "metaworld" / f"{t}.txt"))
                   for t in library_tasks("metaworld"))
    lib: list[tuple[str, str]] = []
    folder = root / "libero"
    if folder.is_dir():
        for suite_dir in sorted(p for p in folder.iterdir() if p.is_dir()):
            for f in sorted(suite_dir.glob("*.txt")):
                m = re.match(r"^(\d+)_(.*)$", f.stem)
                if not m:
                    continue
                words = _task_line(f) or m.group(2).replace("_", " ")
                lib.append((f"{suite_dir.name}/{int(m.group(1))}", words))
    return SceneCatalogue(metaworld_tasks=mw, metaworld_cameras=tuple(PERCEPTION_CAMERAS),
                          libero_tasks=tuple(lib), libero_cameras=tuple(LIBERO_CAMERAS))


# --------------------------------------------------------------------------- simulated scenes


def load_scene(spec: SceneSpec) -> Scene:
    """Build the scene's own environment on a new simulator thread, reset it to the seed and
    observe it.

    Raises:
        ConfigError: unknown kind, task, camera or seed (the message lists the valid ones).
    """
    if spec.kind == "metaworld":
        return _metaworld_scene(spec)
    if spec.kind == "libero":
        return _libero_scene(spec)
    if spec.kind == "upload":
        raise ConfigError("an uploaded scene is loaded with load_uploaded_scene(rgb, depth, ...)")
    raise ConfigError(f"unknown scene kind {spec.kind!r}; valid kinds: {', '.join(KINDS)}")


def _check_size(size: tuple[int, int] | None, default: tuple[int, int]) -> tuple[int, int]:
    if size is None:
        return default
    try:
        w, h = int(size[0]), int(size[1])
    except (TypeError, ValueError, IndexError):
        raise ConfigError(f"image size {size!r}: expected (width, height) in pixels") from None
    if not (16 <= w <= 1024 and 16 <= h <= 1024):
        raise ConfigError(f"image size {w}x{h}: width and height must be in 16..1024")
    return w, h


def _start(spec: SceneSpec, build: Any, command: str) -> Scene:
    """Build the environment with ``build()`` on a new worker, reset and observe there."""
    from geomanip.envs.render import is_upside_down

    worker = SimWorker(f"sim-{spec.kind}-{spec.task}-{spec.seed}")
    try:
        env = worker.call(build)
        worker.on_close(env.close)

        def _first() -> tuple[Observation, SceneVocabulary]:
            env.reset(int(spec.seed))
            return env.observe(spec.camera, rgb=True), env.scene_vocabulary()

        obs, vocab = worker.call(_first)
    except BaseException:
        worker.close()
        raise
    return Scene(spec, obs, vocab, command, env=env, worker=worker,
                 flipped=is_upside_down(obs.T_world_camera))


def _metaworld_scene(spec: SceneSpec) -> Scene:
    from geomanip.commands.run import PERCEPTION_CAMERAS, parse_target
    from geomanip.planning.library import load_program

    _suite, task = parse_target(f"metaworld:{spec.task}")
    camera = spec.camera or "corner"
    if camera not in PERCEPTION_CAMERAS:
        raise ConfigError(f"unknown camera {camera!r}; valid cameras: "
                          f"{', '.join(PERCEPTION_CAMERAS)}")
    if int(spec.seed) < 0:
        raise ConfigError(f"a MetaWorld layout seed is an integer ≥ 0, got {spec.seed}")
    size = _check_size(spec.image_size, METAWORLD_IMAGE_SIZE)
    spec = SceneSpec("metaworld", task, int(spec.seed), camera, size)
    command = load_program("metaworld", task).program.task

    def build() -> Any:
        from geomanip.envs.metaworld import MetaWorldEnv

        return MetaWorldEnv(task, camera_size=size, max_steps=500, record_video=True,
                            video_camera=spec.camera)

    return _start(spec, build, command)


def _libero_scene(spec: SceneSpec) -> Scene:
    from geomanip.commands.run import check_libero_camera
    from geomanip.envs.libero_tasks import resolve_task

    task = resolve_task(spec.task)
    camera = spec.camera or "agentview"
    check_libero_camera(camera)
    n = len(task.init_states())
    if not 0 <= int(spec.seed) < n:
        raise ConfigError(f"{task.key} has init states 0..{n - 1}, got {spec.seed}")
    size = _check_size(spec.image_size, LIBERO_IMAGE_SIZE)
    spec = SceneSpec("libero", task.key, int(spec.seed), camera, size)

    def build() -> Any:
        from geomanip.envs.libero import LiberoEnv

        return LiberoEnv(task, camera_size=size, record_video=True, video_camera=spec.camera)

    return _start(spec, build, task.language)


# --------------------------------------------------------------------------- uploads


def check_upload_file(path: str | Path, what: str, max_bytes: int) -> Path:
    """``path`` when it is a readable file of at most ``max_bytes`` bytes (checked before
    anything is read).

    Raises:
        UploadError: it cannot be read, or it is too large (its size and the limit, in MB).
    """
    p = Path(path)
    try:
        size = p.stat().st_size
    except OSError as exc:
        raise UploadError(f"the {what} file {p.name!r} cannot be read ({exc.strerror}); "
                          "upload it again") from None
    if size > max_bytes:
        raise UploadError(f"the {what} file {p.name!r} is {size / 1e6:.1f} MB, over the "
                          f"{max_bytes / 1e6:.1f} MB limit; upload a smaller file")
    return p


def _read(path: str | Path, what: str, max_bytes: int) -> bytes:
    return check_upload_file(path, what, max_bytes).read_bytes()


def _image(data: bytes, name: str, what: str) -> NDArray[Any]:
    """A decoded PNG/JPEG as an array (any mode)."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(data)) as im:
            fmt = im.format
            im.load()
            if fmt not in ("PNG", "JPEG", "MPO"):
                raise UploadError(f"the {what} file {name!r} is a {fmt} image; upload a PNG or "
                                  "JPEG")
            if what == "colour image":
                return np.asarray(im.convert("RGB"), dtype=np.uint8)
            return np.asarray(im)
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError):
        raise UploadError(f"the {what} file {name!r} is not an image (it could not be decoded "
                          "as PNG or JPEG); upload a PNG or JPEG file") from None


def _npy(data: bytes, name: str, what: str) -> NDArray[Any]:
    try:
        arr = np.load(io.BytesIO(data), allow_pickle=False)
    except (ValueError, OSError, EOFError):
        raise UploadError(f"the {what} file {name!r} is not a readable .npy array; save it "
                          "with numpy.save") from None
    if not isinstance(arr, np.ndarray):
        raise UploadError(f"the {what} file {name!r} holds several arrays; save one (H, W) "
                          "array with numpy.save")
    return arr


def _numbers(text: str, what: str) -> Any:
    """JSON, or whitespace/comma-separated numbers."""
    text = (text or "").strip()
    if not text:
        raise UploadError(f"the {what} is empty")
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        pass
    try:
        return [float(v) for v in re.split(r"[\s,;]+", text) if v]
    except ValueError:
        raise UploadError(f"the {what} {text[:80]!r} is not numbers or JSON") from None


def parse_intrinsics(text: str, width: int, height: int) -> CameraIntrinsics:
    """``"fx fy cx cy"``, ``{"fx":..,"fy":..,"cx":..,"cy":..}`` or a 3×3 matrix (JSON).

    Raises:
        UploadError: unreadable, or non-positive / non-finite focal lengths.
    """
    val = _numbers(text, "intrinsics")
    try:
        if isinstance(val, Mapping):
            fx, fy, cx, cy = (float(val[k]) for k in ("fx", "fy", "cx", "cy"))
        else:
            arr = np.asarray(val, dtype=np.float64)
            if arr.shape == (3, 3):
                fx, fy, cx, cy = arr[0, 0], arr[1, 1], arr[0, 2], arr[1, 2]
            elif arr.shape == (4,):
                fx, fy, cx, cy = arr
            else:
                raise UploadError(f"the intrinsics have shape {arr.shape}; give 'fx fy cx cy' "
                                  "or a 3x3 camera matrix")
    except (KeyError, TypeError, ValueError):
        raise UploadError("the intrinsics must be 'fx fy cx cy', JSON {\"fx\": .., \"fy\": .., "
                          "\"cx\": .., \"cy\": ..} or a 3x3 matrix") from None
    vals = np.array([fx, fy, cx, cy], dtype=np.float64)
    if not np.all(np.isfinite(vals)) or fx <= 0 or fy <= 0:
        raise UploadError(f"the intrinsics fx={fx}, fy={fy} must be finite and positive (pixels)")
    return CameraIntrinsics(float(fx), float(fy), float(cx), float(cy), int(width), int(height))


def parse_extrinsics(text: str) -> NDArray[np.float64]:
    """The 4×4 camera → world matrix (JSON or 16 numbers), checked rigid.

    Raises:
        UploadError: unreadable, wrong shape, or not a rigid transform.
    """
    val = _numbers(text, "extrinsics")
    if isinstance(val, Mapping):
        val = val.get("T_world_camera", val.get("matrix"))
    try:
        T = np.asarray(val, dtype=np.float64)
    except (TypeError, ValueError):
        raise UploadError("the extrinsics must be a 4x4 matrix (JSON) or 16 numbers") from None
    if T.size == 16:
        T = T.reshape(4, 4)
    if T.shape != (4, 4):
        raise UploadError(f"the extrinsics have {T.size} numbers; give the 4x4 camera→world "
                          "matrix (16 numbers)")
    if not np.all(np.isfinite(T)):
        raise UploadError("the extrinsics contain non-finite numbers")
    R = T[:3, :3]
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if err > 1e-3 or np.linalg.det(R) < 0 or not np.allclose(T[3], [0, 0, 0, 1], atol=1e-6):
        raise UploadError(
            "the extrinsics are not a rigid transform: the 3x3 rotation must be orthonormal "
            f"(|RᵀR − I| = {err:.3g}, must be ≤ 1e-3) with determinant +1 "
            f"(it is {np.linalg.det(R):.3f}) and the last row 0 0 0 1 (it is "
            f"{' '.join(f'{v:g}' for v in T[3])})")
    return T


def parse_labels(text: str) -> tuple[dict[int, tuple[str, str]], NDArray[np.float64] | None]:
    """id → (object, part word or ""), and the optional gripper position.

    Raises:
        UploadError: unreadable lines or ids.
    """
    text = (text or "").strip()
    if not text:
        raise UploadError("the labels are empty; name each segmentation id, e.g. '1: red bowl'")
    entries: dict[str, Any]
    gripper: NDArray[np.float64] | None = None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError:
        doc = None
    if isinstance(doc, Mapping):
        entries = dict(doc)
        if "gripper" in entries:
            g = entries.pop("gripper")
            try:
                gripper = np.asarray(g, dtype=np.float64).reshape(3)
            except (TypeError, ValueError):
                raise UploadError(f"the labels' 'gripper' must be [x, y, z] in metres, got "
                                  f"{g!r}") from None
            if not np.all(np.isfinite(gripper)):
                raise UploadError("the labels' 'gripper' position must be finite")
    elif doc is not None:
        raise UploadError("the labels JSON must be an object {\"1\": \"red bowl\", ...}")
    else:
        entries = {}
        for k, line in enumerate(text.splitlines(), start=1):
            if not line.strip() or line.strip().startswith("#"):
                continue
            key, sep, name = line.partition(":")
            if not sep:
                raise UploadError(f"labels line {k} {line.strip()!r}: expected 'id: object name' "
                                  "or 'id: object.part'")
            entries[key.strip()] = name
    out: dict[int, tuple[str, str]] = {}
    for key, name in entries.items():
        try:
            i = int(str(key).strip())
        except ValueError:
            raise UploadError(f"label id {key!r} is not an integer segmentation id") from None
        if i <= 0:
            raise UploadError(f"label id {i}: ids are ≥ 1 (0 is the background)")
        words = re.sub(r"\s+", " ", str(name).strip().lower())
        obj, _sep, part = words.partition(".")
        obj, part = obj.strip(), part.strip()
        obj = re.sub(r"^(the|a|an) ", "", obj)
        if not obj:
            raise UploadError(f"label id {i} has no object name; write e.g. '{i}: red bowl'")
        out[i] = (obj, part)
    return out, gripper


def _vocabulary(labels: Mapping[int, tuple[str, str]]) -> tuple[SceneVocabulary,
                                                               dict[int, str]]:
    """One SceneObject per object name; candidate labels ``object`` / ``object.part``."""
    by_obj: dict[str, list[tuple[int, str]]] = {}
    for i, (obj, part) in sorted(labels.items()):
        by_obj.setdefault(obj, []).append((i, part))
    objects = []
    label_of: dict[int, str] = {}
    for obj, items in by_obj.items():
        parts: dict[str, tuple[str, ...]] = {}
        whole: list[str] = []
        for i, part in items:
            label = f"{obj}.{part}" if part else obj
            label_of[i] = label
            if part:
                parts[part] = (*parts.get(part, ()), label)
            else:
                whole.append(label)
        default = tuple(whole) or tuple(label_of[i] for i, _ in items)
        parts.setdefault("body", default)
        support = obj in ("table", "tabletop", "desk")
        objects.append(SceneObject(names=(obj,), parts=parts, default=default,
                                   movable=not support,
                                   support_op="top surface" if support else None))
    cands = tuple(CandidatePart(i, label_of[i]) for i in sorted(label_of))
    return SceneVocabulary(tuple(objects), cands), label_of


def load_uploaded_scene(
    rgb: str | Path,
    depth: str | Path,
    intrinsics: str,
    extrinsics: str,
    segmentation: str | Path,
    labels: str,
    *,
    max_bytes: int = MAX_UPLOAD_BYTES,
    name: str = "upload",
    command: str = "",
) -> Scene:
    """An uploaded RGB-D frame as a scene (``can_run`` False); formats in the module docstring.

    Raises:
        UploadError: a file too large or unreadable, not an image, shapes that do not match
            the colour image's, unreadable numbers, non-rigid extrinsics, ids without labels.
    """
    rgb_path, depth_path, seg_path = Path(rgb), Path(depth), Path(segmentation)
    image = _image(_read(rgb_path, "colour image", max_bytes), rgb_path.name, "colour image")
    H, W = image.shape[:2]
    raw = _read(depth_path, "depth", max_bytes)
    if depth_path.suffix.lower() == ".npy":
        d = _npy(raw, depth_path.name, "depth")
        if not np.issubdtype(d.dtype, np.number):
            raise UploadError(f"the depth {depth_path.name!r} has dtype {d.dtype}; give float metres")
        depth_m = np.asarray(d, dtype=np.float64)
        if d.ndim == 3 and d.shape[2] == 1:
            depth_m = depth_m[:, :, 0]
    else:
        d = _image(raw, depth_path.name, "depth")
        # PIL gives 16-bit PNGs as uint16 ("I;16") or int32 ("I" mode)
        if d.ndim != 2 or d.dtype not in (np.int32, np.uint16) or int(d.max(initial=0)) > 65535:
            raise UploadError(f"the depth PNG {depth_path.name!r} must be a 16-bit "
                              f"single-channel image in millimetres (got {d.dtype} with "
                              f"shape {d.shape}); or upload a .npy of float metres")
        depth_m = np.asarray(d, dtype=np.float64) / 1000.0
    if depth_m.shape != (H, W):
        raise UploadError(f"the depth has shape {depth_m.shape[0]}×{depth_m.shape[1]}"
                          f"{'' if depth_m.ndim == 2 else ' (' + str(depth_m.shape) + ')'}, but "
                          f"the colour image is {H}×{W} (H×W); they must be the same size")
    depth32 = np.where(np.isfinite(depth_m) & (depth_m > 0), depth_m, 0.0).astype(np.float32)
    K = parse_intrinsics(intrinsics, W, H)
    T = parse_extrinsics(extrinsics)
    raw = _read(seg_path, "segmentation", max_bytes)
    seg = (_npy(raw, seg_path.name, "segmentation") if seg_path.suffix.lower() == ".npy"
           else _image(raw, seg_path.name, "segmentation"))
    if seg.ndim != 2 or not np.issubdtype(seg.dtype, np.integer):
        raise UploadError(f"the segmentation {seg_path.name!r} must be a single-channel image "
                          f"of integer ids (got {seg.dtype} with shape {seg.shape})")
    if seg.shape != (H, W):
        raise UploadError(f"the segmentation has shape {seg.shape[0]}×{seg.shape[1]}, but the "
                          f"colour image is {H}×{W} (H×W); they must be the same size")
    ids = sorted(int(i) for i in np.unique(seg) if int(i) != 0)
    if int(seg.min()) < 0:
        raise UploadError("the segmentation has negative ids; ids are ≥ 1, 0 the background")
    names, gripper = parse_labels(labels)
    missing = [i for i in ids if i not in names]
    if missing:
        raise UploadError(f"segmentation ids {missing} have no label; name every id, e.g. "
                          f"'{missing[0]}: red bowl' (labelled ids: {sorted(names) or 'none'})")
    if not ids:
        raise UploadError("the segmentation has no object (every pixel is 0, the background)")
    vocab, label_of = _vocabulary({i: names[i] for i in ids})
    seg_ids = np.where(seg == 0, BACKGROUND, seg).astype(np.int32)
    if gripper is None:
        from geomanip.perception.backproject import backproject

        pts = backproject(seg_ids != BACKGROUND, depth32, K, T)
        if len(pts) == 0:
            raise UploadError("no labelled pixel has a valid depth; check the depth units "
                              "(.npy: metres, PNG: millimetres)")
        gripper = pts.mean(axis=0) + np.array([0.0, 0.0, DEFAULT_GRIPPER_HEIGHT_M])
    obs = Observation(
        camera="upload", rgb=image, depth_m=depth32, segmentation=seg_ids,
        candidates=tuple(CandidatePart(i, label_of[i]) for i in ids), intrinsics=K,
        T_world_camera=T, ee_pose=Pose(DOWN_ROTATION.copy(), np.asarray(gripper, dtype=np.float64)),
        gripper_opening=1.0,
    )
    spec = SceneSpec("upload", name, 0, "upload", (W, H))
    from geomanip.envs.render import is_upside_down

    # shown upright, as a simulated scene is: a camera whose image "down" points up in the
    # world is turned by π for display (its masks are turned with it, Scene.to_display)
    return Scene(spec, obs, vocab, command, flipped=is_upside_down(T))


__all__ = ["KINDS", "MAX_UPLOAD_BYTES", "Scene", "SceneCatalogue", "SceneSpec", "check_upload_file",
           "load_scene", "load_uploaded_scene", "parse_extrinsics", "parse_intrinsics",
           "parse_labels", "scene_catalogue"]
