"""The LIBERO vocabulary covers every object and fixture of the four standard suites, and the
words of the suites' instructions name the objects they mean."""

from __future__ import annotations

from pathlib import Path

import pytest

from geomanip.envs.libero_scene import CATEGORIES, bddl_declarations, category_of, libero_vocabulary
from geomanip.errors import EnvError, PerceptionError
from geomanip.perception.selection import LabelSelector
from geomanip.program.ir import PartRef

SUITES = ("libero_spatial", "libero_object", "libero_goal", "libero_10")


def _bddl_root() -> Path:
    libero = pytest.importorskip("libero.libero")
    return Path(libero.get_libero_path("bddl_files"))


def _files() -> list[Path]:
    root = _bddl_root()
    return sorted(f for s in SUITES for f in (root / s).glob("*.bddl"))


def test_the_four_suites_have_forty_problems() -> None:
    assert len(_files()) == 40


def test_every_declared_object_and_fixture_has_names_and_maps_back_to_itself() -> None:
    """For each of the 40 BDDL files: every declared instance has a vocabulary entry with at
    least one name, and each of its names selects an instance of its own category."""
    seen: set[str] = set()
    for f in _files():
        decl = bddl_declarations(f.read_text())
        vocab = libero_vocabulary(list(decl))
        sel = LabelSelector.from_vocabulary(vocab)
        for obj, inst in zip(vocab.objects, decl, strict=True):
            assert obj.names, inst
            assert obj.default == (inst,)
            assert category_of(inst) in CATEGORIES
            seen.add(decl[inst])
            for name in obj.names:
                m = sel.match_object(name)
                sharing = {o.category for o in vocab.objects if name in o.names}
                # a name of its own category only selects that category; a name two categories
                # of the scene share ("mug") selects one of them, recorded as a choice
                assert m.obj.category in sharing, (f.name, inst, name, m.obj.names[0])
                if len(sharing) > 1:
                    assert m.fuzzy and "chosen over" in m.how, (f.name, name, m.how)
    # the BDDL category names the vocabulary's entry (the main table's is "table")
    assert seen <= set(CATEGORIES)
    assert {"akita_black_bowl", "table", "wooden_cabinet", "flat_stove", "moka_pot",
            "white_yellow_mug", "black_book", "desk_caddy"} <= seen


def test_instances_of_one_category_share_names_and_fixtures_do_not_move() -> None:
    vocab = libero_vocabulary(["akita_black_bowl_1", "akita_black_bowl_2", "plate_1",
                               "wooden_cabinet_1", "main_table"])
    b1, b2, plate, cabinet, table = vocab.objects
    assert b1.names == b2.names and b1.default != b2.default
    assert {"black bowl", "bowl", "akita bowl"} <= set(b1.names)
    assert b1.movable and plate.movable and not cabinet.movable and not table.movable
    assert table.support_op == "top surface" and b1.support_op is None
    assert cabinet.parts["top drawer"] == ("wooden_cabinet_1",)


@pytest.mark.parametrize(("words", "category"), [
    ("black bowl", "akita_black_bowl"), ("akita black bowl", "akita_black_bowl"),
    ("bowl", "akita_black_bowl"), ("ramekin", "glazed_rim_porcelain_ramekin"),
    ("cookie box", "cookies"), ("cookies box", "cookies"), ("cookies", "cookies"),
    ("wooden cabinet", "wooden_cabinet"), ("cabinet", "wooden_cabinet"), ("stove", "flat_stove"),
    ("flat stove", "flat_stove"), ("plate", "plate"), ("table", "table"),
])
def test_spatial_words(words: str, category: str) -> None:
    vocab = libero_vocabulary(["akita_black_bowl_1", "akita_black_bowl_2", "cookies_1",
                               "glazed_rim_porcelain_ramekin_1", "plate_1", "wooden_cabinet_1",
                               "flat_stove_1", "main_table"])
    assert LabelSelector.from_vocabulary(vocab).match_object(words).obj.category == category


@pytest.mark.parametrize(("labels", "words", "category"), [
    (["porcelain_mug_1", "white_yellow_mug_1", "plate_1", "plate_2", "living_room_table"],
     "white mug", "porcelain_mug"),
    (["porcelain_mug_1", "white_yellow_mug_1", "plate_1", "plate_2", "living_room_table"],
     "yellow and white mug", "white_yellow_mug"),
    (["alphabet_soup_1", "cream_cheese_1", "tomato_sauce_1", "ketchup_1", "orange_juice_1",
      "milk_1", "butter_1", "basket_1", "living_room_table"], "cream cheese box", "cream_cheese"),
    (["alphabet_soup_1", "tomato_sauce_1", "basket_1", "living_room_table"], "alphabet soup",
     "alphabet_soup"),
    (["black_book_1", "desk_caddy_1", "study_table"], "book", "black_book"),
    (["black_book_1", "desk_caddy_1", "study_table"], "caddy", "desk_caddy"),
    (["moka_pot_1", "moka_pot_2", "flat_stove_1", "kitchen_table"], "moka pot", "moka_pot"),
    (["white_yellow_mug_1", "microwave_1", "kitchen_table"], "microwave", "microwave"),
    (["wine_bottle_1", "wine_rack_1", "wooden_cabinet_1", "main_table"], "wine bottle", "wine_bottle"),
    (["wine_bottle_1", "wine_rack_1", "wooden_cabinet_1", "main_table"], "rack", "wine_rack"),
    (["wine_bottle_1", "wine_rack_1", "wooden_cabinet_1", "main_table"], "top drawer", "wooden_cabinet"),
    (["chocolate_pudding_1", "porcelain_mug_1", "plate_1", "living_room_table"],
     "chocolate pudding", "chocolate_pudding"),
])
def test_instruction_words_of_the_other_suites(labels: list[str], words: str, category: str) -> None:
    sel = LabelSelector.from_vocabulary(libero_vocabulary(labels))
    assert sel.match_object(words).obj.category == category


def test_the_table_is_a_support_and_a_cabinet_drawer_is_its_part() -> None:
    sel = LabelSelector.from_vocabulary(libero_vocabulary(["akita_black_bowl_1", "wooden_cabinet_1",
                                                           "main_table"]))
    res = sel.resolve_part(PartRef("surface", "table"))
    assert res.labels == ("main_table",) and res.op == "top surface"
    res = sel.resolve_part(PartRef("top drawer", "wooden cabinet"))
    assert res.labels == ("wooden_cabinet_1",) and not res.fallback


def test_unknown_instances_and_names_are_errors_that_list_the_valid_ones() -> None:
    with pytest.raises(EnvError, match="akita_black_bowl"):
        libero_vocabulary(["flux_capacitor_1"])
    sel = LabelSelector.from_vocabulary(libero_vocabulary(["plate_1", "main_table"]))
    with pytest.raises(PerceptionError, match="plate"):
        sel.match_object("flux capacitor")
    with pytest.raises(EnvError):
        bddl_declarations("(define (problem x))")
