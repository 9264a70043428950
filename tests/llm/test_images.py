"""Images as PNG data URLs and videos as evenly sampled frames."""

from __future__ import annotations

import imageio.v3 as iio
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from geomanip.errors import LLMError
from geomanip.llm.images import (
    decode_data_url,
    image_data_url,
    sample_indices,
    sample_video,
    tint_mask,
    video_parts,
)


@settings(max_examples=30, deadline=None)
@given(arrays(np.uint8, st.tuples(st.integers(1, 9), st.integers(1, 9), st.just(3))))
def test_data_url_round_trip_rgb(image: np.ndarray) -> None:
    """decode ∘ encode is the identity (PNG is lossless; channel order is kept)."""
    np.testing.assert_array_equal(decode_data_url(image_data_url(image)), image)


def test_grey_and_mask_images() -> None:
    grey = np.arange(12, dtype=np.uint8).reshape(3, 4)
    np.testing.assert_array_equal(decode_data_url(image_data_url(grey)), grey)
    mask = np.array([[True, False], [False, True]])
    np.testing.assert_array_equal(decode_data_url(image_data_url(mask)), mask.astype(np.uint8) * 255)


@pytest.mark.parametrize("bad", [np.zeros((4, 4, 3), np.float32), np.zeros((4, 4, 4), np.uint8),
                                 np.zeros((0, 4, 3), np.uint8)])
def test_bad_images_are_refused(bad: np.ndarray) -> None:
    with pytest.raises(LLMError):
        image_data_url(bad)


@given(st.integers(1, 400), st.integers(1, 40))
def test_sample_indices_are_even_and_span_the_video(t: int, n: int) -> None:
    """min(n, T) distinct sorted indices, first 0 and last T-1, gaps differing by at most 1."""
    idx = sample_indices(t, n)
    assert len(idx) == min(n, t)
    assert idx == sorted(set(idx))
    assert idx[0] == 0
    if len(idx) > 1:
        assert idx[-1] == t - 1
        gaps = np.diff(idx)
        assert gaps.max() - gaps.min() <= 1


def test_sample_video_from_file(tmp_path) -> None:
    frames = np.stack([np.full((16, 16, 3), 10 * i, np.uint8) for i in range(10)])
    path = tmp_path / "v.gif"
    iio.imwrite(path, frames, loop=0)
    got = sample_video(path, 4)
    assert len(got) == 4
    assert [int(f[0, 0, 0]) for f in got] == [0, 30, 60, 90]
    parts = video_parts(frames, 3)
    assert [p["type"] for p in parts] == ["text", "image_url"] * 3


def test_tint_mask_changes_only_masked_pixels() -> None:
    image = np.full((4, 5, 3), 100, np.uint8)
    mask = np.zeros((4, 5), bool)
    mask[1:3, 2:4] = True
    out = tint_mask(image, mask)
    np.testing.assert_array_equal(out[~mask], image[~mask])
    assert (out[mask][:, 0] > 100).all() and (out[mask][:, 1:] < 100).all()
