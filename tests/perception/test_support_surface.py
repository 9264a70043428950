"""A support's surface is its top: "the surface of the table" (and "the top of the table",
"the tabletop", "the plane of the table", "the table") selects the table's top layer, so its
centre lies on the top and its plane normal is +z — not the whole table, legs included, whose
centre lies below the top (a lift "above the surface of the table by 10 cm" would end low)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from geomanip.envs.metaworld import MetaWorldEnv
from geomanip.geometry.features import compute_feature
from geomanip.perception.parser import GeometryParser
from geomanip.perception.selection import LabelSelector
from geomanip.program.ir import PartRef
from geomanip.program.refs import parse_ref

SURFACE_WORDS = ["the surface of the table", "the top of the table", "the tabletop",
                 "the plane of the table", "the plane of the surface of the table", "the table",
                 "the area of the table surface"]


@pytest.mark.parametrize("text", SURFACE_WORDS)
def test_a_generic_reference_to_the_table_is_its_top_layer(text: str) -> None:
    """Every whole-table phrase maps to the table with op 'top surface', recorded."""
    res = LabelSelector.for_metaworld("hammer").resolve_part(parse_ref(text).part_ref)
    assert (res.labels, res.op, res.fallback) == (("tablelink",), "top surface", False), res.text
    assert "support" in res.part_how


def test_a_side_of_the_table_keeps_its_own_operation() -> None:
    """'the bottom of the table' is its bottom layer, not the top."""
    res = LabelSelector.for_metaworld("hammer").resolve_part(PartRef("bottom", "table"))
    assert res.op == "bottom surface", res.text


def test_objects_that_are_no_support_are_unchanged() -> None:
    """The whole of a non-support object has no operation."""
    res = LabelSelector.for_metaworld("hammer").resolve_part(PartRef("body", "nail"))
    assert res.op is None and res.whole, res.text


@pytest.fixture(scope="module")
def env() -> Iterator[MetaWorldEnv]:
    e = MetaWorldEnv("hammer", camera_size=(320, 240))
    e.reset(0)
    yield e
    e.close()


@pytest.mark.parametrize("camera", ["corner", "corner2", "corner3"])
def test_the_table_surface_cloud_lies_on_the_top_with_an_upward_normal(env: MetaWorldEnv, camera: str) -> None:
    """Perceived from the cameras: the centre within 1 cm of the table top (z = 0) and the
    plane normal within 3° of +z."""
    part = PartRef("surface", "table")
    sel = LabelSelector.for_metaworld("hammer", env.candidate_parts())
    clouds, _ = GeometryParser(sel).parse([part], env.observe(camera))
    pts = clouds.current[part]
    assert abs(float(pts[:, 2].mean())) < 0.01
    n = np.asarray(compute_feature(pts, "normal").direction)
    assert abs(float(n[2])) > np.cos(np.radians(3.0))
