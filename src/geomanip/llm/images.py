"""Images and videos as chat-message content.

An image travels as a ``data:image/png;base64,…`` URL (lossless PNG, encoded with
``cv2.imencode``); a video travels as ``n`` frames sampled evenly over its length, frame
indices ``round(linspace(0, T - 1, n))``, each as its own image part.

Images are RGB (H, W, 3) uint8, or grey (H, W) uint8, as :class:`~geomanip.envs.base.Observation`
carries them; a boolean mask is sent as black (False) and white (True).
"""

from __future__ import annotations

import base64
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from geomanip.errors import LLMError

PNG_DATA_URL_PREFIX = "data:image/png;base64,"


def _as_uint8(image: NDArray[Any]) -> NDArray[np.uint8]:
    arr = np.asarray(image)
    if arr.dtype == np.bool_:
        return arr.astype(np.uint8) * 255
    if arr.dtype != np.uint8:
        raise LLMError(
            f"an image to send must be uint8 (or a boolean mask), got dtype {arr.dtype};"
            " convert with (image * 255).astype(np.uint8) if it is float in [0, 1]"
        )
    return arr


def encode_png(image: NDArray[Any]) -> bytes:
    """PNG bytes of an RGB (H, W, 3) or grey (H, W) uint8 image (or a boolean mask)."""
    arr = _as_uint8(image)
    if arr.ndim >= 2 and (arr.shape[0] == 0 or arr.shape[1] == 0):
        raise LLMError(f"an image to send must not be empty, got shape {arr.shape}")
    if arr.ndim == 3 and arr.shape[2] == 3:
        bgr = cv2.cvtColor(arr, cv2.COLOR_RGB2BGR)
    elif arr.ndim == 2:
        bgr = arr
    else:
        raise LLMError(
            f"an image to send must have shape (H, W, 3) or (H, W), got {arr.shape}"
        )
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(bgr))
    if not ok:  # pragma: no cover - cv2 fails only on exotic inputs
        raise LLMError(f"cv2 could not encode an image of shape {arr.shape} as PNG")
    return bytes(buf.tobytes())


def image_data_url(image: NDArray[Any]) -> str:
    """The image as a ``data:image/png;base64,`` URL."""
    return PNG_DATA_URL_PREFIX + base64.b64encode(encode_png(image)).decode("ascii")


def decode_data_url(url: str) -> NDArray[np.uint8]:
    """The RGB (or grey) image inside a PNG data URL; the inverse of :func:`image_data_url`."""
    if not url.startswith(PNG_DATA_URL_PREFIX):
        raise LLMError(f"not a PNG data URL (it must start with {PNG_DATA_URL_PREFIX!r})")
    raw = base64.b64decode(url[len(PNG_DATA_URL_PREFIX):], validate=True)
    decoded = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_UNCHANGED)
    if decoded is None:
        raise LLMError("the data URL does not hold a decodable PNG")
    if decoded.ndim == 3:
        return np.asarray(cv2.cvtColor(decoded, cv2.COLOR_BGR2RGB), dtype=np.uint8)
    return np.asarray(decoded, dtype=np.uint8)


def image_part(image: NDArray[Any]) -> dict[str, Any]:
    """One ``image_url`` content part of a chat message."""
    return {"type": "image_url", "image_url": {"url": image_data_url(image)}}


def text_part(text: str) -> dict[str, Any]:
    """One ``text`` content part of a chat message."""
    return {"type": "text", "text": text}


def sample_indices(n_frames: int, n: int) -> list[int]:
    """``n`` evenly spaced indices into ``n_frames`` frames, first and last included.

    Fewer than ``n`` are returned (each frame once) when the video is shorter than ``n``.
    """
    if n_frames <= 0:
        raise LLMError("a video to send has no frames")
    if n <= 0:
        raise LLMError(f"the number of frames to sample must be >= 1, got {n}")
    if n >= n_frames:
        return list(range(n_frames))
    if n == 1:
        return [0]
    return sorted({int(round(i)) for i in np.linspace(0, n_frames - 1, n)})


def read_video(path: str | Path) -> list[NDArray[np.uint8]]:
    """All frames of a video file as RGB uint8 arrays (read with imageio)."""
    import imageio.v3 as iio

    p = Path(path)
    if not p.exists():
        raise LLMError(f"video file {p} does not exist")
    try:
        frames = iio.imread(p, index=None)
    except Exception as exc:  # imageio raises many kinds; report the file
        raise LLMError(f"could not read video {p}: {exc}") from exc
    return [np.asarray(f, dtype=np.uint8)[..., :3] for f in frames]


def sample_video(
    video: Sequence[NDArray[Any]] | NDArray[Any] | str | Path, n: int
) -> list[NDArray[Any]]:
    """``n`` evenly spaced frames of a video given as frames (T, H, W, 3), a list, or a file."""
    frames: Sequence[NDArray[Any]] | NDArray[Any]
    frames = read_video(video) if isinstance(video, str | Path) else video
    return [np.asarray(frames[i]) for i in sample_indices(len(frames), n)]


def video_parts(
    video: Sequence[NDArray[Any]] | NDArray[Any] | str | Path, n: int
) -> list[dict[str, Any]]:
    """Content parts for a video: ``n`` sampled frames, each labelled with its order."""
    frames = sample_video(video, n)
    parts: list[dict[str, Any]] = []
    for k, frame in enumerate(frames):
        parts.append(text_part(f"Frame {k + 1} of {len(frames)}:"))
        parts.append(image_part(frame))
    return parts


def tint_mask(
    image: NDArray[Any], mask: NDArray[Any], alpha: float = 0.55
) -> NDArray[np.uint8]:
    """The RGB image with the pixels of ``mask`` blended towards red by ``alpha``."""
    rgb = _as_uint8(image)
    m = np.asarray(mask, dtype=bool)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or m.shape != rgb.shape[:2]:
        raise LLMError(
            f"tint_mask needs an (H, W, 3) image and an (H, W) mask, got {rgb.shape} and {m.shape}"
        )
    out = rgb.astype(np.float32)
    red = np.array([255.0, 0.0, 0.0], dtype=np.float32)
    out[m] = (1.0 - alpha) * out[m] + alpha * red
    return np.clip(np.round(out), 0, 255).astype(np.uint8)
