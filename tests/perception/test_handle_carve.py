"""A vessel's handle is what stands out of its round body; a plain cylinder has none."""

from __future__ import annotations

import numpy as np

from geomanip.perception.handle_carve import handle_points, largest_linked_group

RNG = np.random.default_rng(3)


def _cylinder(n: int = 2000, r: float = 0.04, h: float = 0.1) -> np.ndarray:
    a = RNG.uniform(-np.pi / 2, np.pi / 2, n)  # the half a camera at +x sees
    return np.stack([r * np.cos(a), r * np.sin(a), RNG.uniform(0, h, n)], 1)


def test_the_handle_is_found_on_its_side() -> None:
    body = _cylinder()
    t = RNG.uniform(0, np.pi, 300)  # a loop standing out at +y, from 3 to 8 cm up
    handle = np.stack([RNG.normal(0, 0.003, 300), 0.04 + 0.025 * np.sin(t), 0.055 + 0.025 * np.cos(t)], 1)
    keep = handle_points(np.concatenate([body, handle]))
    assert keep is not None
    found = np.concatenate([body, handle])[keep]
    assert found[:, 1].mean() > 0.055  # on the handle's side, out of the body
    assert keep[len(body):].mean() > 0.5 and keep[:len(body)].mean() < 0.02


def test_a_plain_cylinder_has_no_handle() -> None:
    assert handle_points(_cylinder()) is None


def test_largest_linked_group() -> None:
    a = RNG.normal(0, 0.002, (50, 3))
    b = RNG.normal(0, 0.002, (20, 3)) + [0.2, 0, 0]
    g = largest_linked_group(np.concatenate([a, b]), 0.015)
    assert g[:50].all() and not g[50:].any()
    assert largest_linked_group(np.zeros((0, 3)), 0.01).shape == (0,)
