"""The paper's mask mode: segment_object(mask) runs in a worker and comes back as a bool mask."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from geomanip.errors import SandboxError
from geomanip.sandbox import run_mask_function
from tests.sandbox import paper_code


def _square() -> np.ndarray:
    m = np.zeros((40, 50), dtype=bool)
    m[10:30, 15:35] = True
    return m


def test_find_edges_matches_our_own_edge_maths() -> None:
    """The paper's find_edges (Canny, shift down by 3) equals the same steps written here."""
    mask = _square()
    before = mask.copy()
    out = run_mask_function(paper_code.FIND_EDGES, mask)
    edges = cv2.Canny(mask.astype(np.uint8) * 255, 100, 200)
    edges = np.roll(edges, 3, axis=0)
    edges[:3, :] = 0
    assert out.dtype == np.bool_ and out.shape == mask.shape
    np.testing.assert_array_equal(out, edges > 0)
    assert out.sum() > 0 and not out[:3].any()
    np.testing.assert_array_equal(mask, before)


def test_identity_mask_passes_through() -> None:
    """A function that returns its input returns the same mask."""
    mask = _square()
    np.testing.assert_array_equal(
        run_mask_function("def segment_object(mask):\n    return mask\n", mask), mask
    )


def test_cv2_components_keep_largest() -> None:
    """cv2 connected components in model code: keep the biggest blob."""
    mask = _square()
    mask[0:3, 0:3] = True
    code = (
        "def segment_object(mask):\n"
        "    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8))\n"
        "    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))\n"
        "    return labels == best\n"
    )
    np.testing.assert_array_equal(run_mask_function(code, mask), _square())


def test_missing_function_and_wrong_shape() -> None:
    """No segment_object → refused by name; a wrong shape → says the shape required."""
    with pytest.raises(SandboxError, match="`segment_object`"):
        run_mask_function("def find(mask):\n    return mask\n", _square())
    with pytest.raises(SandboxError, match=r"must have shape \(40, 50\)"):
        run_mask_function("def segment_object(mask):\n    return mask.T\n", _square())


def test_image_io_is_refused() -> None:
    """cv2.imwrite in mask code is refused before any worker starts."""
    with pytest.raises(SandboxError, match="cv2.imwrite"):
        run_mask_function(
            "def segment_object(mask):\n    cv2.imwrite('x.png', mask)\n    return mask\n",
            _square(),
        )
