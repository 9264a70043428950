"""Headless rendering helpers: intrinsics, OpenCV extrinsics, orientation, isolated renders."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from geomanip.envs.metaworld import MetaWorldEnv
from geomanip.envs.render import (
    GEOM_OBJTYPE,
    SceneRenderer,
    camera_intrinsics,
    camera_pose_cv,
    is_upside_down,
    upright,
)
from geomanip.errors import EnvError


@pytest.fixture(scope="module")
def env() -> Iterator[MetaWorldEnv]:
    e = MetaWorldEnv("button-press-topdown", camera_size=(80, 60))
    e.reset(0)
    yield e
    e.close()


def test_intrinsics_follow_the_fovy_formula(env: MetaWorldEnv) -> None:
    model = env._mw.model
    K = camera_intrinsics(model, "corner2", 320, 240)
    fovy = np.deg2rad(model.cam_fovy[model.camera("corner2").id])
    assert K.fx == K.fy == pytest.approx(120.0 / np.tan(fovy / 2))
    assert (K.cx, K.cy) == (159.5, 119.5)
    with pytest.raises(EnvError, match="corner3"):
        camera_intrinsics(model, "nope", 320, 240)


def test_opencv_pose_is_mujoco_pose_turned_about_x(env: MetaWorldEnv) -> None:
    model, data = env._mw.model, env._mw.data
    T = camera_pose_cv(model, data, "topview")
    R_mj = data.cam_xmat[model.camera("topview").id].reshape(3, 3)
    np.testing.assert_allclose(T[:3, 0], R_mj[:, 0])
    np.testing.assert_allclose(T[:3, 1], -R_mj[:, 1])
    np.testing.assert_allclose(T[:3, 2], -R_mj[:, 2])  # OpenCV looks along +z, MuJoCo along −z
    assert T[2, 2] < -0.9  # the top view looks down


def test_corner_cameras_are_upside_down_and_upright_turns_them(env: MetaWorldEnv) -> None:
    model, data = env._mw.model, env._mw.data
    assert all(is_upside_down(camera_pose_cv(model, data, c)) for c in ("corner", "corner2", "corner3"))
    image = np.arange(12).reshape(3, 4)
    T = camera_pose_cv(model, data, "corner")
    np.testing.assert_array_equal(upright(image, T), image[::-1, ::-1])
    flipped_T = T.copy()
    flipped_T[:3, 1] *= -1
    np.testing.assert_array_equal(upright(image, flipped_T), image)


def test_a_render_without_colour_gives_none_and_the_same_geometry(env: MetaWorldEnv) -> None:
    """``rgb=False`` gives no colour image (``None``, not a black one) and exactly the depth and
    geom ids of the full render; the renderer has no way to draw a part alone."""
    import inspect

    model, data = env._mw.model, env._mw.data
    with SceneRenderer(model, 80, 60) as renderer:
        full = renderer.render(data, "corner")
        bare = renderer.render(data, "corner", rgb=False)
    assert bare.rgb is None and full.rgb is not None
    np.testing.assert_array_equal(bare.depth_m, full.depth_m)
    np.testing.assert_array_equal(bare.geom_ids, full.geom_ids)
    assert set(inspect.signature(SceneRenderer.render).parameters) == {"self", "data", "camera", "rgb"}


def test_closed_renderer_refuses_to_render(env: MetaWorldEnv) -> None:
    renderer = SceneRenderer(env._mw.model, 16, 12)
    renderer.close()
    renderer.close()  # idempotent
    with pytest.raises(EnvError, match="closed"):
        renderer.render(env._mw.data, "corner")


def _separate_passes(renderer: SceneRenderer, data, camera: str):
    """Depth, ids and colour from mujoco.Renderer's own three passes (the reference)."""
    r = renderer.renderer
    option = renderer._option
    r.enable_depth_rendering()
    r.update_scene(data, camera=camera, scene_option=option)
    depth = np.asarray(r.render(), dtype=np.float32).copy()
    r.disable_depth_rendering()
    r.enable_segmentation_rendering()
    r.update_scene(data, camera=camera, scene_option=option)
    seg = np.asarray(r.render()).copy()
    r.disable_segmentation_rendering()
    r.update_scene(data, camera=camera, scene_option=option)
    colour = np.asarray(r.render()).copy()
    ids = np.where(seg[..., 1] == GEOM_OBJTYPE, seg[..., 0], -1)
    depth[ids < 0] = 0.0
    return depth, ids, colour


@pytest.mark.parametrize("task", ["basketball", "door-open"])
def test_one_pass_depth_and_ids_equal_the_separate_passes(task: str) -> None:
    """The single segmentation-mode pass gives bit-identical depth and the same geom ids as
    mujoco.Renderer's separate depth and segmentation passes, on every perception camera;
    the colour pass is unchanged and skipped on request."""
    e = MetaWorldEnv(task, camera_size=(160, 120))
    try:
        e.reset(3)
        model, data = e._mw.model, e._mw.data
        with SceneRenderer(model, 160, 120) as renderer:
            for camera in ("corner", "corner2", "corner3", "topview"):
                view = renderer.render(data, camera)
                depth, ids, colour = _separate_passes(renderer, data, camera)
                np.testing.assert_array_equal(view.geom_ids, ids)
                np.testing.assert_array_equal(view.depth_m, depth)
                np.testing.assert_array_equal(view.rgb, colour)
                assert (ids >= 0).sum() > 1000 and depth.max() > 0.5  # a real scene, not blank
                no_colour = renderer.render(data, camera, rgb=False)
                assert no_colour.rgb is None
                np.testing.assert_array_equal(no_colour.depth_m, view.depth_m)
                np.testing.assert_array_equal(no_colour.geom_ids, view.geom_ids)
    finally:
        e.close()
