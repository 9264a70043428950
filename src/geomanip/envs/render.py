"""Fast headless MuJoCo rendering: RGB, metric depth and per-geom segmentation of one camera.

Importing this module picks the OpenGL back end before MuJoCo is imported: ``MUJOCO_GL=egl``
unless the variable is already set, falling back to ``osmesa`` when no EGL library is found.

Camera model (MuJoCo has no intrinsics of its own): a camera with vertical field of view
``fovy`` rendering ``W × H`` pixels has ``f = 0.5 H / tan(fovy / 2)`` (square pixels) and its
optical axis through the image centre, ``(W / 2, H / 2)`` in continuous image coordinates.
In the OpenCV convention pixel (u, v) has its centre at integer (u, v), so the principal point
is ``c = ((W − 1) / 2, (H − 1) / 2)``; with ``W / 2`` a back-projected sphere lands 3–8 mm off,
with ``(W − 1) / 2`` within 0.2 mm. MuJoCo's camera frame has x right, y up and looks along −z; the OpenCV
frame (x right, y down, z forward) is the MuJoCo frame turned by π about x, so
``R_world_cv = R_world_mj · diag(1, −1, −1)``.
"""

from __future__ import annotations

import atexit
import ctypes.util
import logging
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from geomanip.envs.base import CameraIntrinsics
from geomanip.errors import EnvError

logger = logging.getLogger(__name__)


_MUJOCO_IMPORTED_FIRST = "mujoco" in sys.modules and "MUJOCO_GL" not in os.environ


def _choose_gl_backend() -> None:
    """Set ``MUJOCO_GL`` (egl, else osmesa) unless the user already chose one."""
    if "MUJOCO_GL" in os.environ:
        return
    if ctypes.util.find_library("EGL") is not None or ctypes.util.find_library("EGL_mesa"):
        os.environ["MUJOCO_GL"] = "egl"
    else:
        os.environ["MUJOCO_GL"] = "osmesa"
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])


_choose_gl_backend()

import mujoco  # noqa: E402  (the GL back end must be chosen first)

MJ_TO_CV = np.diag([1.0, -1.0, -1.0])
"""Rotation from the OpenCV camera frame to MuJoCo's camera frame (and back: it is its own
inverse)."""

GEOM_OBJTYPE = int(mujoco.mjtObj.mjOBJ_GEOM)


@dataclass(frozen=True)
class RenderedView:
    """One camera's raw render.

    Attributes:
        rgb: (H, W, 3) uint8, natural camera orientation (row 0 is the camera's top); ``None``
            when the colour image was not asked for (it is never faked).
        depth_m: (H, W) float32, metres along the optical axis; 0 where nothing was hit.
        geom_ids: (H, W) int32 geom id per pixel, −1 where no geom was hit.
    """

    rgb: NDArray[np.uint8] | None
    depth_m: NDArray[np.float32]
    geom_ids: NDArray[np.int32]


_GL_CLEANUPS: list[Callable[[], None]] = []


def close_before_gl_teardown(cleanup: Callable[[], None]) -> None:
    """Run ``cleanup`` (closing cached environments) at interpreter exit, before any EGL
    display is terminated.

    mujoco and robosuite each register ``eglTerminate`` with :mod:`atexit` when they first
    open a display, and atexit runs hooks last-registered first; a cleanup registered before a
    later display opened would run after that display's terminate and fail in
    ``eglDestroyContext``. So the cleanups run from one hook that is registered again after
    every renderer is made (:func:`keep_gl_cleanups_first`, called by :class:`SceneRenderer`).
    """
    if cleanup not in _GL_CLEANUPS:
        _GL_CLEANUPS.append(cleanup)
    keep_gl_cleanups_first()


def keep_gl_cleanups_first() -> None:
    """Register the cleanup hook again, so that it runs before every hook registered so far."""
    if _GL_CLEANUPS:
        atexit.unregister(_run_gl_cleanups)
        atexit.register(_run_gl_cleanups)


def _run_gl_cleanups() -> None:
    for cleanup in reversed(_GL_CLEANUPS):
        try:
            cleanup()
        except Exception as exc:  # noqa: BLE001 - at exit nothing is left to protect
            logger.debug("a GL cleanup at exit failed: %s: %s", type(exc).__name__, exc)


def depth_from_zbuffer(zbuffer: NDArray[np.float32], znear_m: float, zfar_m: float) -> NDArray[np.float32]:
    """Metric depth along the optical axis from MuJoCo's reverse-Z depth buffer, as
    ``mujoco.Renderer`` converts it.

    With ``n``, ``f`` the clipping distances (in float32, as ``glFrustum`` has them), the
    OpenGL projection's ``c = −(f + n)/(f − n)`` and ``d = −2 f n/(f − n)`` become, in reverse-Z
    mode, ``c' = −c/2 − 1/2`` and ``d' = −d/2``, and a window depth ``z`` (which equals the
    NDC depth in reverse-Z mode) is at distance ``d' / (z + c')``, computed in float64 and
    returned as float32.
    """
    zfar = np.float32(zfar_m)
    znear = np.float32(znear_m)
    c_coef = -(zfar + znear) / (zfar - znear)
    d_coef = -(np.float32(2) * zfar * znear) / (zfar - znear)
    c_coef = np.float32(-0.5) * c_coef - np.float32(0.5)
    d_coef = np.float32(-0.5) * d_coef
    z64 = np.asarray(zbuffer).astype(np.float64)
    return np.asarray(d_coef / (z64 + c_coef), dtype=np.float32)


def camera_id(model: mujoco.MjModel, camera: str) -> int:
    """The id of ``camera``; raises :class:`EnvError` listing the model's cameras."""
    cid = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera))
    if cid < 0:
        raise EnvError(f"unknown camera {camera!r}; valid cameras: {', '.join(camera_names(model))}")
    return cid


def camera_names(model: mujoco.MjModel) -> tuple[str, ...]:
    """All named cameras of the model, in model order."""
    names = (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam))
    return tuple(n for n in names if n)


def camera_intrinsics(model: mujoco.MjModel, camera: str, width: int, height: int) -> CameraIntrinsics:
    """Pinhole intrinsics ``f = 0.5 H / tan(fovy / 2)``, ``c = ((W − 1) / 2, (H − 1) / 2)``
    (OpenCV: integer pixel centres), in pixels."""
    fovy_rad = np.deg2rad(float(model.cam_fovy[camera_id(model, camera)]))
    f = 0.5 * height / np.tan(0.5 * fovy_rad)
    return CameraIntrinsics(
        fx=f, fy=f, cx=(width - 1) / 2.0, cy=(height - 1) / 2.0, width=width, height=height
    )


def camera_pose_cv(model: mujoco.MjModel, data: mujoco.MjData, camera: str) -> NDArray[np.float64]:
    """``T_world_camera`` (4, 4) with the OpenCV camera frame, from ``cam_xpos``/``cam_xmat``."""
    cid = camera_id(model, camera)
    T = np.eye(4)
    T[:3, :3] = np.asarray(data.cam_xmat[cid], dtype=np.float64).reshape(3, 3) @ MJ_TO_CV
    T[:3, 3] = data.cam_xpos[cid]
    return T


def is_upside_down(T_world_camera: NDArray[np.float64]) -> bool:
    """True when the image's "down" (OpenCV +y) points up in the world (world +z).

    Such a camera (MetaWorld's ``corner*``) shows the scene rotated by π; turn the image by
    π (``np.rot90(img, 2)``) for display. The turn is a rotation, not a mirror, so left and
    right in the turned image are left and right as a person would see them.
    """
    return bool(np.asarray(T_world_camera)[2, 1] > 0.0)


def upright(image: NDArray[np.generic], T_world_camera: NDArray[np.float64]) -> NDArray[np.generic]:
    """``image`` turned for display (by π when the camera is upside down); a copy."""
    if is_upside_down(T_world_camera):
        return np.ascontiguousarray(np.rot90(image, 2))
    return np.array(image, copy=True)


class SceneRenderer:
    """A reusable ``mujoco.Renderer`` with the fast settings, for one model and image size.

    Anti-aliasing samples (``offsamples``), shadows and reflections are turned off (about 5×
    faster RGB on a software GL); sites are hidden, so goal markers never reach perception.
    ``hidden_geom_groups`` are not drawn (robosuite keeps its collision geoms in group 0 and
    draws only the visual ones). Use as a context manager or call :meth:`close`.
    """

    def __init__(self, model: mujoco.MjModel, width: int, height: int, *,
                 hidden_geom_groups: tuple[int, ...] = ()) -> None:
        if width <= 0 or height <= 0:
            raise EnvError(f"image size must be positive, got width={width}, height={height}")
        model.vis.quality.offsamples = 0
        if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            model.vis.global_.offwidth = max(width, int(model.vis.global_.offwidth))
            model.vis.global_.offheight = max(height, int(model.vis.global_.offheight))
        self.model = model
        self.width = width
        self.height = height
        try:
            self._renderer: mujoco.Renderer | None = mujoco.Renderer(model, height=height, width=width)
        except Exception as exc:  # the GL back end could not start
            raise EnvError(
                f"could not create a MuJoCo renderer with MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}: "
                f"{exc}; set MUJOCO_GL to egl or osmesa (osmesa needs libosmesa6)"
                + (
                    "; mujoco was imported before geomanip.envs.render could choose a back end:"
                    " import geomanip's environments first or set MUJOCO_GL yourself"
                    if _MUJOCO_IMPORTED_FIRST
                    else ""
                )
            ) from exc
        keep_gl_cleanups_first()  # this renderer may have opened the EGL display just now
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self._option = mujoco.MjvOption()
        self._option.sitegroup[:] = 0
        for group in hidden_geom_groups:
            self._option.geomgroup[group] = 0

    @property
    def renderer(self) -> mujoco.Renderer:
        if self._renderer is None:
            raise EnvError("the renderer is closed; create a new SceneRenderer for this model")
        return self._renderer

    def render(
        self,
        data: mujoco.MjData,
        camera: str,
        *,
        rgb: bool = True,
    ) -> RenderedView:
        """Render ``camera``: the whole scene, as the camera sees it (there is no way to render
        a part alone: nothing is ever seen through what hides it).

        Depth and segmentation come from ONE render in segmentation mode (flat per-geom id
        colours, ``mjRND_SEGMENT | mjRND_IDCOLOR``): its colour buffer holds the ids and its
        depth buffer the depth — the same two buffers ``mujoco.Renderer`` reads in two separate
        passes, both of which draw in segmentation mode. The colour image is a second, normal
        render, made only when ``rgb`` is true (``RenderedView.rgb`` is ``None`` otherwise).
        """
        camera_id(self.model, camera)
        r = self.renderer
        r.update_scene(data, camera=camera, scene_option=self._option)
        colour = np.asarray(r.render(), dtype=np.uint8).copy() if rgb else None
        depth, geom_ids = self._depth_and_ids()
        depth[geom_ids < 0] = 0.0
        return RenderedView(rgb=colour, depth_m=depth, geom_ids=geom_ids)

    def _depth_and_ids(self) -> tuple[NDArray[np.float32], NDArray[np.int32]]:
        """Draw the updated scene once in segmentation mode and read both of its buffers.

        Ids: each pixel's colour ``r + 256 g + 65536 b`` is ``segid + 1`` of the scene geom
        drawn there (0: nothing); scene geom ``segid`` maps to its model object
        (``objid``, ``objtype``), and only geoms (``objtype == mjOBJ_GEOM``) are kept. Depth:
        :func:`depth_from_zbuffer`. Both images are flipped to row 0 = the camera's top.
        """
        r = self.renderer
        scene = r.scene
        context = r._mjr_context
        rect = r._rect
        gl = r._gl_context
        if gl is not None:
            gl.make_current()
        ids_rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)
        zbuf = np.empty((self.height, self.width), dtype=np.float32)
        saved = scene.flags.copy()
        scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = 1
        scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 1
        try:
            mujoco.mjr_render(rect, scene, context)
            mujoco.mjr_readPixels(ids_rgb, zbuf, rect, context)
        finally:
            np.copyto(scene.flags, saved)
        extent = float(self.model.stat.extent)
        depth = depth_from_zbuffer(zbuf, self.model.vis.map.znear * extent,
                                   self.model.vis.map.zfar * extent)
        segid = ids_rgb[..., 0].astype(np.int32)
        if ids_rgb[..., 1:].any():  # more than 255 scene geoms
            segid += (ids_rgb[..., 1].astype(np.int32) << 8) + (ids_rgb[..., 2].astype(np.int32) << 16)
        ngeom = int(scene.ngeom)
        lookup = np.full(ngeom + 1, -1, dtype=np.int32)
        for g in scene.geoms[:ngeom]:
            if g.segid >= 0 and int(g.objtype) == GEOM_OBJTYPE:
                lookup[g.segid + 1] = g.objid
        geom_ids = lookup[np.clip(segid, 0, ngeom)]
        geom_ids[segid > ngeom] = -1
        return np.ascontiguousarray(depth[::-1]), np.ascontiguousarray(geom_ids[::-1])

    def close(self) -> None:
        """Free the GL context (idempotent)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
