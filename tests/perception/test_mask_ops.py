"""Mask operations: every result is a sub-mask, and each lies where its name says."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from geomanip.envs.base import CameraIntrinsics, Observation
from geomanip.errors import PerceptionError
from geomanip.geometry.pose import Pose
from geomanip.perception.mask_ops import (
    ALIASES,
    DEPTH_OPS,
    EDGE_FRACTION,
    MASK_OPS,
    apply_mask_op,
    canonical_op_name,
    needs_depth,
)

masks = arrays(dtype=bool, shape=st.tuples(st.integers(3, 24), st.integers(3, 24))).filter(lambda m: m.any())


def blob(h: int = 40, w: int = 60) -> np.ndarray:
    """A filled ellipse off-centre in the image."""
    rows, cols = np.mgrid[0:h, 0:w]
    return ((rows - 18) / 12.0) ** 2 + ((cols - 25) / 20.0) ** 2 <= 1.0


def centroid(mask: np.ndarray) -> np.ndarray:
    rows, cols = np.nonzero(mask)
    return np.array([rows.mean(), cols.mean()])


@settings(max_examples=40, deadline=None)
@given(mask=masks, name=st.sampled_from(sorted(MASK_OPS)), flip=st.booleans())
def test_every_op_gives_a_nonempty_submask(mask: np.ndarray, name: str, flip: bool) -> None:
    out = apply_mask_op(name, mask, upside_down=flip)
    assert out.shape == mask.shape and out.dtype == bool
    assert not np.any(out & ~mask)
    assert out.any()


@settings(max_examples=25, deadline=None)
@given(mask=masks, name=st.sampled_from(sorted(MASK_OPS)))
def test_upside_down_is_the_op_in_the_turned_image(mask: np.ndarray, name: str) -> None:
    turned = np.rot90(apply_mask_op(name, np.rot90(mask, 2)), 2)
    np.testing.assert_array_equal(apply_mask_op(name, mask, upside_down=True), turned)


@pytest.mark.parametrize(
    ("name", "axis", "sign"),
    [
        ("left edge", 1, -1),
        ("right edge", 1, +1),
        ("top edge", 0, -1),
        ("bottom edge", 0, +1),
        ("left part", 1, -1),
        ("right part", 1, +1),
        ("upper part", 0, -1),
        ("lower part", 0, +1),
        ("leftmost point", 1, -1),
        ("rightmost point", 1, +1),
        ("topmost point", 0, -1),
        ("bottommost point", 0, +1),
    ],
)
def test_directional_ops_lie_on_their_side(name: str, axis: int, sign: int) -> None:
    mask = blob()
    c = centroid(mask)
    out = apply_mask_op(name, mask)
    assert sign * (centroid(out)[axis] - c[axis]) > 3.0
    flipped = apply_mask_op(name, mask, upside_down=True)
    assert -sign * (centroid(flipped)[axis] - c[axis]) > 3.0  # left on screen is right in the raw image


def test_edges_are_thin_bands_per_line() -> None:
    mask = blob()
    left = apply_mask_op("left edge", mask)
    cols = np.nonzero(mask.any(axis=0))[0]
    band = EDGE_FRACTION * (cols[-1] - cols[0] + 1) + 1
    for row in range(mask.shape[0]):
        if mask[row].any():
            assert left[row].any()
            assert left[row].sum() <= band
            assert np.nonzero(left[row])[0][0] == np.nonzero(mask[row])[0][0]


def test_center_region_holds_the_centroid_and_rim_the_boundary() -> None:
    mask = blob()
    c = np.round(centroid(mask)).astype(int)
    inner = apply_mask_op("center region", mask)
    assert inner[c[0], c[1]]
    assert inner.sum() < mask.sum()
    ring = apply_mask_op("rim", mask)
    assert not ring[c[0], c[1]]
    assert not np.any(ring & inner)
    # every rim pixel is within the rim width of a background pixel
    from scipy import ndimage

    dist = ndimage.distance_transform_edt(np.pad(mask, 1))[1:-1, 1:-1]
    assert dist[ring].max() <= 2.0 + 1e-9


def test_tip_is_the_narrow_end() -> None:
    # A wedge: wide on the left, narrow on the right.
    rows, cols = np.mgrid[0:40, 0:80]
    wedge = np.abs(rows - 20) <= (80 - cols) * 0.25
    out = apply_mask_op("tip", wedge)
    assert np.nonzero(out)[1].min() > 60


def test_aliases_and_spellings() -> None:
    assert canonical_op_name("Centre") == "center region"
    assert canonical_op_name("center_region") == "center region"
    assert canonical_op_name("left-edge") == "left edge"
    assert canonical_op_name("right end") == "rightmost point"
    assert all(canonical_op_name(a) in MASK_OPS for a in ALIASES)
    np.testing.assert_array_equal(apply_mask_op("whole area", blob()), blob())


def test_unknown_op_lists_names() -> None:
    with pytest.raises(PerceptionError) as info:
        apply_mask_op("diagonal", blob())
    assert "left edge" in str(info.value) and "rim" in str(info.value)


def test_non_2d_mask_is_refused() -> None:
    with pytest.raises(PerceptionError, match="2-D"):
        apply_mask_op("rim", np.ones((2, 3, 4), bool))


def test_input_is_not_modified() -> None:
    mask = blob()
    before = mask.copy()
    for name in MASK_OPS:
        apply_mask_op(name, mask)
    np.testing.assert_array_equal(mask, before)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3))
def test_upside_down_agrees_with_the_renderers_test(w: list[float]) -> None:
    """mask_ops.is_upside_down (perception's copy) and render.is_upside_down agree on any
    camera rotation, and both are true for a camera turned by π about its optical axis."""
    import dataclasses

    from geomanip.envs.render import is_upside_down as render_upside_down
    from geomanip.geometry.pose import so3_exp
    from geomanip.perception.mask_ops import is_upside_down
    from tests.perception.vlm_scene import make_observation

    T = np.eye(4)
    T[:3, :3] = so3_exp(np.asarray(w))
    obs = dataclasses.replace(make_observation(), T_world_camera=T)
    assert is_upside_down(obs) == render_upside_down(T)
    assert is_upside_down(make_observation(upside_down=True))
    assert not is_upside_down(make_observation(upside_down=False))


def looking_down(depth: np.ndarray) -> Observation:
    """An observation from a camera 1 m above the origin looking straight down (world z =
    1 − depth at every pixel)."""
    h, w = depth.shape
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[2, 3] = 1.0
    return Observation(
        camera="down", rgb=None, depth_m=depth.astype(np.float32),
        segmentation=np.zeros((h, w), np.int32), candidates=(),
        intrinsics=CameraIntrinsics(50.0, 50.0, w / 2 - 0.5, h / 2 - 0.5, w, h),
        T_world_camera=T, ee_pose=Pose.identity(), gripper_opening=1.0,
    )


@settings(max_examples=30, deadline=None)
@given(mask=masks, data=st.data())
def test_depth_layers_are_nonempty_submasks_at_their_end_of_the_part(mask: np.ndarray, data: st.DataObject) -> None:
    """top/bottom surface and front/back face keep a non-empty part of the mask, and each
    lies at its end: the top layer no lower than the bottom layer, the front nearer the camera."""
    depth = data.draw(arrays(np.float64, mask.shape, elements=st.floats(0.5, 0.9)))
    obs = looking_down(depth)
    z = 1.0 - depth
    layers = {name: apply_mask_op(name, mask, obs=obs) for name in DEPTH_OPS}
    for name, out in layers.items():
        assert out.any() and not np.any(out & ~mask), name
    assert z[layers["top surface"]].min() >= z[layers["bottom surface"]].min()
    assert z[layers["top surface"]].max() >= z[layers["bottom surface"]].max()
    # front/back are by distance from the camera (not depth along the axis: an off-axis pixel
    # of smaller depth can be farther away)
    k = obs.intrinsics
    v, u = np.indices(depth.shape)
    dist = depth * np.sqrt(1.0 + ((u - k.cx) / k.fx) ** 2 + ((v - k.cy) / k.fy) ** 2)
    assert dist[layers["front face"]].min() <= dist[layers["back face"]].min()
    # the layers are measured from the 1st/99th percentiles (robust to one stray pixel), so the
    # mean they bracket is that of the distances clipped to that range
    lo, hi = np.percentile(dist[mask], [1.0, 99.0])
    robust = np.clip(dist[mask], lo, hi).mean()
    front, back = np.clip(dist[layers["front face"]], lo, hi), np.clip(dist[layers["back face"]], lo, hi)
    assert front.mean() <= robust + 1e-6 and robust <= back.mean() + 1e-6


def test_depth_layer_thickness_and_the_observation_requirement() -> None:
    """A slab 0..10 cm tall: the top layer is the pixels within 1.5 cm of the top (15 % of the
    extent); a depth operation without an observation is refused."""
    obs = looking_down(1.0 - np.tile(np.linspace(0.0, 0.10, 21), (5, 1)))
    heights = 1.0 - obs.depth_m.astype(np.float64)
    mask = np.ones(heights.shape, bool)
    top = apply_mask_op("top face", mask, obs=obs)
    hi = np.percentile(heights, 99)
    np.testing.assert_array_equal(top, heights >= hi - 0.15 * (hi - np.percentile(heights, 1)))
    assert canonical_op_name("underside") == "bottom surface" and needs_depth("underside")
    with pytest.raises(PerceptionError, match="reads depth"):
        apply_mask_op("bottom surface", mask)
