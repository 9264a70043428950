"""Camera errors of a real RGB-D camera, applied to what an environment's cameras report.

:class:`CameraPerturbation` is a value (parsed from and printed to a spec string such as
``depth-noise=0.01,depth-dropout=0.3,depth-scale=1.03,extrinsic-rot-deg=3,extrinsic-trans-cm=2``);
:class:`PerturbedEnv` wraps an :class:`~geomanip.envs.base.EnvAdapter` and perturbs ONLY what
``observe()`` returns — the depth image and the reported camera pose. RGB, segmentation,
proprioception (``ee_pose``, ``gripper_opening``), acting and scoring (``success``) are the
wrapped environment's, untouched.

The model, per camera and episode (true depth ``d`` > 0 at a pixel, true ``T_world_camera``
= ``[R c; 0 1]`` with camera centre ``c``):

* depth: ``d' = s·d + ε``, ``ε ~ N(0, σ²)`` independent per pixel and frame (``s`` =
  ``depth_scale``, ``σ`` = ``depth_noise_m``; ``d'`` is kept ≥ 0.1 mm); then exactly
  ``round(p · n)`` of the ``n`` pixels with depth (``p`` = ``depth_dropout``, drawn anew each
  frame, uniformly without replacement) report 0 ("no return"). Pixels with no depth (0) stay 0.
* extrinsics (a miscalibrated camera, CONSTANT over the episode): the reported pose is the true
  one rotated about the camera centre by exactly ``θ`` = ``extrinsic_rot_deg`` about a unit
  axis ``a`` and its centre moved by exactly ``t`` = ``extrinsic_trans_m`` along a unit
  direction ``u`` (``a``, ``u`` uniform on the sphere, world frame):
  ``R' = R_a(θ) R``, ``c' = c + t u``. Equivalently ``T' = D T`` with the world transform
  ``D = [R_a(θ), c + t u − R_a(θ) c; 0 1]``: a pixel back-projected with the reported pose
  lands at ``D`` applied to where the true pose puts it.

Reproducibility: ``a`` and ``u`` come from a generator seeded by (episode seed, camera name)
alone, and each camera's per-frame noise and dropout from a generator seeded by the same pair
at :meth:`PerturbedEnv.reset`; the same seed and the same sequence of calls give the same
images and poses.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from geomanip.envs.base import Observation
from geomanip.errors import ConfigError, EnvError

MIN_REPORTED_DEPTH_M = 1e-4
"""A noisy depth is clipped up to this (a return never reads as "no return" by noise)."""

_STREAM_EXTRINSIC = 0
_STREAM_FRAMES = 1


@dataclass(frozen=True)
class _Key:
    key: str
    field: str
    unit: str
    low: float
    high: float
    default: float
    to_field: float  # spec value × to_field = field value (cm → m: 0.01)

    def describe(self) -> str:
        return f"{self.key} ({self.unit}, {_fmt(self.low)}…{_fmt(self.high)})"


_KEYS: tuple[_Key, ...] = (
    _Key("depth-noise", "depth_noise_m", "Gaussian σ per pixel, metres", 0.0, 0.1, 0.0, 1.0),
    _Key("depth-dropout", "depth_dropout", "fraction of depth pixels set to 0", 0.0, 0.95, 0.0, 1.0),
    _Key("depth-scale", "depth_scale", "reported = scale × true depth", 0.5, 2.0, 1.0, 1.0),
    _Key("extrinsic-rot-deg", "extrinsic_rot_deg", "rotation of the reported camera pose "
         "about its centre, degrees", 0.0, 45.0, 0.0, 1.0),
    _Key("extrinsic-trans-cm", "extrinsic_trans_m", "shift of the reported camera centre, "
         "centimetres", 0.0, 50.0, 0.0, 0.01),
)
_BY_KEY = {k.key: k for k in _KEYS}
NONE_SPEC = "none"
"""The spec (and row label) of no perturbation; the empty string means the same."""


def _fmt(x: float) -> str:
    """The shortest decimal that reads back as ``x``, without exponent or trailing zeros."""
    return _fmt_decimal(Decimal(repr(float(x))))


def _fmt_decimal(d: Decimal) -> str:
    text = format(d.normalize(), "f")
    return "0" if text in ("-0", "0") else text


def valid_keys() -> str:
    """The spec keys with their units and ranges, for error messages and ``--help``."""
    return "; ".join(k.describe() for k in _KEYS)


@dataclass(frozen=True)
class CameraPerturbation:
    """What a camera reports wrong (see the module docstring for the model).

    Attributes:
        depth_noise_m: σ of the per-pixel Gaussian depth noise, metres.
        depth_dropout: fraction of the pixels with depth whose depth is reported as 0.
        depth_scale: reported depth = ``depth_scale`` × true depth (1 = exact).
        extrinsic_rot_deg: rotation of the reported camera pose about its centre, degrees.
        extrinsic_trans_m: displacement of the reported camera centre, metres.
    """

    depth_noise_m: float = 0.0
    depth_dropout: float = 0.0
    depth_scale: float = 1.0
    extrinsic_rot_deg: float = 0.0
    extrinsic_trans_m: float = 0.0

    def __post_init__(self) -> None:
        for k in _KEYS:
            value = getattr(self, k.field)
            spec_value = value / k.to_field
            if not isinstance(value, (int, float)) or not math.isfinite(value) or not (
                k.low <= spec_value <= k.high
            ):
                raise ConfigError(
                    f"camera perturbation {k.key}={value!r} is out of range; valid: {k.describe()}"
                )
            object.__setattr__(self, k.field, float(value))

    @property
    def is_identity(self) -> bool:
        """Whether nothing is perturbed."""
        return all(getattr(self, k.field) == k.default for k in _KEYS)

    @property
    def touches_depth(self) -> bool:
        return self.depth_noise_m > 0 or self.depth_dropout > 0 or self.depth_scale != 1.0

    @property
    def touches_extrinsics(self) -> bool:
        return self.extrinsic_rot_deg > 0 or self.extrinsic_trans_m > 0

    @classmethod
    def parse(cls, spec: str) -> CameraPerturbation:
        """``"depth-noise=0.01,extrinsic-rot-deg=3"`` → a perturbation; ``""`` and
        ``"none"`` → no perturbation. Keys (any order, each at most once) and ranges:
        :func:`valid_keys`.

        Raises:
            ConfigError: an unknown or repeated key, a value that is not a number, or a value
                out of range; the message lists the valid keys and ranges.
        """
        text = spec.strip()
        if text in ("", NONE_SPEC):
            return cls()
        values: dict[str, float] = {}
        for chunk in text.split(","):
            item = chunk.strip()
            if "=" not in item:
                raise ConfigError(
                    f"bad camera perturbation {spec!r}: {item!r} is not KEY=VALUE; valid keys: "
                    f"{valid_keys()}; e.g. 'depth-noise=0.01,extrinsic-rot-deg=3', or 'none'"
                )
            name, raw = (s.strip() for s in item.split("=", 1))
            k = _BY_KEY.get(name)
            if k is None:
                raise ConfigError(
                    f"bad camera perturbation {spec!r}: unknown key {name!r}; valid keys: {valid_keys()}"
                )
            if k.field in values:
                raise ConfigError(f"bad camera perturbation {spec!r}: key {name!r} is given twice")
            try:
                number = Decimal(raw)
            except InvalidOperation:
                raise ConfigError(
                    f"bad camera perturbation {spec!r}: {name}={raw!r} is not a number; valid: "
                    f"{k.describe()}"
                ) from None
            if not number.is_finite() or not (Decimal(repr(k.low)) <= number <= Decimal(repr(k.high))):
                raise ConfigError(
                    f"bad camera perturbation {spec!r}: {name}={raw} is out of range; valid: "
                    f"{k.describe()}"
                )
            # Decimal arithmetic, so that printing and parsing again gives the same float.
            values[k.field] = float(number * Decimal(repr(k.to_field)))
        return cls(**values)

    @property
    def spec(self) -> str:
        """The canonical spec string (keys in a fixed order, defaults left out; ``""`` when
        nothing is perturbed). ``CameraPerturbation.parse(p.spec) == p``."""
        parts = []
        for k in _KEYS:
            value = getattr(self, k.field)
            if value != k.default:
                shown = Decimal(repr(value)) / Decimal(repr(k.to_field))  # exact
                parts.append(f"{k.key}={_fmt_decimal(shown)}")
        return ",".join(parts)

    @property
    def label(self) -> str:
        """:attr:`spec`, or ``"none"`` when nothing is perturbed (a table's row name)."""
        return self.spec or NONE_SPEC

    def __str__(self) -> str:
        return self.label


def canonical_spec(spec: str) -> str:
    """The canonical form of ``spec`` (``""`` for no perturbation); raises ConfigError."""
    return CameraPerturbation.parse(spec).spec


def rotation_about(axis: NDArray[np.float64], angle_rad: float) -> NDArray[np.float64]:
    """Rodrigues: the rotation by ``angle_rad`` about the unit ``axis``."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + math.sin(angle_rad) * K + (1.0 - math.cos(angle_rad)) * (K @ K)


@dataclass(frozen=True)
class ExtrinsicError:
    """One camera's drawn calibration error for one episode.

    Attributes:
        camera: the camera's name.
        axis: unit rotation axis, world frame.
        angle_rad: rotation angle about the camera centre, radians.
        direction: unit direction of the centre's displacement, world frame.
        distance_m: displacement of the centre, metres.
    """

    camera: str
    axis: NDArray[np.float64]
    angle_rad: float
    direction: NDArray[np.float64]
    distance_m: float

    @property
    def rotation(self) -> NDArray[np.float64]:
        """``R_a(θ)``, world frame."""
        return rotation_about(self.axis, self.angle_rad)

    def reported(self, T_true: NDArray[np.float64]) -> NDArray[np.float64]:
        """The reported ``T_world_camera`` for the true one: ``R' = R_a(θ) R``, ``c' = c + t u``."""
        T = np.asarray(T_true, dtype=np.float64)
        out = np.eye(4)
        out[:3, :3] = self.rotation @ T[:3, :3]
        out[:3, 3] = T[:3, 3] + self.distance_m * self.direction
        return out

    def world_transform(self, T_true: NDArray[np.float64]) -> NDArray[np.float64]:
        """``D`` (4, 4), true → reported world points: ``reported(T) = D @ T``."""
        T = np.asarray(T_true, dtype=np.float64)
        return np.asarray(self.reported(T) @ np.linalg.inv(T), dtype=np.float64)


def _unit(rng: np.random.Generator) -> NDArray[np.float64]:
    while True:
        v = rng.standard_normal(3)
        n = float(np.linalg.norm(v))
        if n > 1e-9:
            return np.asarray(v / n, dtype=np.float64)


def _rng(seed: int, camera: str, stream: int) -> np.random.Generator:
    return np.random.default_rng([int(seed) & 0xFFFFFFFF, zlib.crc32(camera.encode()), stream])


class PerturbedEnv:
    """An environment whose cameras report ``perturbation``'s errors (module docstring).

    Everything but :meth:`observe` is the wrapped environment's own: attributes and methods not defined here are forwarded unchanged — the wrapped object's own
    bound methods, with their own signatures.
    """

    def __init__(self, env: Any, perturbation: CameraPerturbation) -> None:
        self.env = env
        self.perturbation = perturbation
        self._seed: int | None = None
        self._drawn: dict[str, ExtrinsicError] = {}
        self._frame_rngs: dict[str, np.random.Generator] = {}
        self._observe_takes_rgb: bool | None = None

    # -- the adapter interface: forwarded
    @property
    def name(self) -> str:
        return str(self.env.name)

    @property
    def cameras(self) -> tuple[str, ...]:
        return tuple(self.env.cameras)

    @property
    def translation_only(self) -> bool:
        return bool(self.env.translation_only)

    @property
    def steps(self) -> int:
        return int(self.env.steps)

    @property
    def max_steps(self) -> int:
        return int(self.env.max_steps)

    def reset(self, seed: int) -> None:
        """Reset the wrapped environment and draw this episode's camera errors afresh."""
        self.env.reset(seed)
        self._seed = int(seed)
        self._drawn = {}
        self._frame_rngs = {}

    # Acting, proprioception and scoring (execute, grasp, release, hold, holding, ee_pose,
    # success, close, …) are NOT wrapped: :meth:`__getattr__` hands out the wrapped
    # environment's own bound methods, so that their signatures — which callers inspect, e.g.
    # the executor passes ``tolerance_m`` only to an ``execute`` that takes it — are the same.

    def __enter__(self) -> PerturbedEnv:
        return self

    def __exit__(self, *exc: object) -> None:
        self.env.close()

    def __getattr__(self, name: str) -> Any:
        # Only reached for names not found on the wrapper itself.
        if name in ("env", "perturbation", "_seed", "_drawn", "_frame_rngs", "_observe_takes_rgb"):
            raise AttributeError(name)
        return getattr(self.env, name)

    def __repr__(self) -> str:
        return f"PerturbedEnv({self.env!r}, {self.perturbation.label!r})"

    # -- the perturbation
    @property
    def drawn(self) -> Mapping[str, ExtrinsicError]:
        """The extrinsic errors drawn this episode so far, by camera (see :meth:`extrinsic_error`)."""
        return MappingProxyType(dict(self._drawn))

    def extrinsic_error(self, camera: str) -> ExtrinsicError:
        """``camera``'s calibration error this episode (drawn from (seed, camera) on first use)."""
        if self._seed is None:
            raise EnvError("call reset(seed) before observing a perturbed environment")
        err = self._drawn.get(camera)
        if err is None:
            rng = _rng(self._seed, camera, _STREAM_EXTRINSIC)
            axis, direction = _unit(rng), _unit(rng)
            err = ExtrinsicError(camera, axis, math.radians(self.perturbation.extrinsic_rot_deg),
                                 direction, self.perturbation.extrinsic_trans_m)
            self._drawn[camera] = err
        return err

    def observe(self, camera: str, *, rgb: bool = True) -> Observation:
        """The wrapped observation with perturbed depth and reported camera pose (``rgb`` is
        passed on when the wrapped ``observe`` takes it)."""
        if self._seed is None:
            raise EnvError("call reset(seed) before observing a perturbed environment")
        if self._observe_takes_rgb is None:
            try:
                self._observe_takes_rgb = "rgb" in inspect.signature(self.env.observe).parameters
            except (TypeError, ValueError):
                self._observe_takes_rgb = False
        obs: Observation = (self.env.observe(camera, rgb=rgb) if self._observe_takes_rgb
                            else self.env.observe(camera))
        changes: dict[str, Any] = {}
        if self.perturbation.touches_depth:
            changes["depth_m"] = self.perturb_depth(camera, obs.depth_m)
        if self.perturbation.touches_extrinsics:
            changes["T_world_camera"] = self.extrinsic_error(camera).reported(obs.T_world_camera)
        return dataclasses.replace(obs, **changes) if changes else obs

    def perturb_depth(self, camera: str, depth_m: NDArray[np.floating]) -> NDArray[np.float32]:
        """One frame's reported depth for ``camera`` (advances its frame generator)."""
        if self._seed is None:
            raise EnvError("call reset(seed) before observing a perturbed environment")
        rng = self._frame_rngs.get(camera)
        if rng is None:
            rng = self._frame_rngs[camera] = _rng(self._seed, camera, _STREAM_FRAMES)
        p = self.perturbation
        depth = np.asarray(depth_m, dtype=np.float64)
        valid = np.isfinite(depth) & (depth > 0.0)
        out = np.where(valid, depth * p.depth_scale, depth)
        if p.depth_noise_m > 0.0:
            noise = rng.standard_normal(depth.shape) * p.depth_noise_m
            out = np.where(valid, np.maximum(out + noise, MIN_REPORTED_DEPTH_M), out)
        if p.depth_dropout > 0.0:
            index = np.flatnonzero(valid)
            k = int(round(p.depth_dropout * index.size))
            if k:
                out.flat[rng.choice(index, size=k, replace=False)] = 0.0
        return out.astype(np.float32)
