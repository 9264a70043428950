"""The per-task part specs cover the model's visual geoms exactly once, and the vocabulary
only names labels that exist."""

from __future__ import annotations

import pytest

from geomanip.envs.metaworld import MetaWorldEnv, _subtree, _visual_geoms, resolve_parts
from geomanip.envs.metaworld_scene import SCENES
from geomanip.envs.render import mujoco

NOT_CANDIDATES = {"world", "RetainingWall", "mocap"}


@pytest.mark.parametrize("task", sorted(SCENES))
def test_parts_partition_the_object_geoms(task: str) -> None:
    env = MetaWorldEnv(task, camera_size=(16, 12))
    try:
        model = env._mw.model
        parts = [p for p in resolve_parts(model, SCENES[task]) if p.carve_from is None]
        claimed = [g for p in parts for g in p.geom_ids]
        assert len(claimed) == len(set(claimed)), "a geom belongs to two parts"
        robot = set(_subtree(model, model.body("base").id))
        expected = set()
        for b in range(model.nbody):
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)
            if b in robot or name in NOT_CANDIDATES:
                continue
            expected |= set(_visual_geoms(model, b))
        assert set(claimed) == expected
    finally:
        env.close()


@pytest.mark.parametrize("task", sorted(SCENES))
def test_vocabulary_names_existing_labels(task: str) -> None:
    spec = SCENES[task]
    labels = set(spec.labels)
    for obj in spec.objects:
        assert set(obj.default) <= labels
        for part_labels in obj.parts.values():
            assert set(part_labels) <= labels


@pytest.mark.parametrize("task", sorted(SCENES))
def test_no_name_means_two_objects_of_one_scene(task: str) -> None:
    """Within a scene every object name and part name (in normal form) belongs to one object,
    so an exact name never needs a tie-break."""
    from geomanip.perception.names import normal_form

    owner: dict[str, str] = {}
    for obj in SCENES[task].objects:
        for name in (*obj.names, *obj.part_names):
            key = normal_form(name)
            assert owner.setdefault(key, obj.names[0]) == obj.names[0], (task, name)


def test_part_names_must_name_part_words() -> None:
    from geomanip.envs.metaworld_scene import SceneObject
    from geomanip.errors import EnvError

    with pytest.raises(EnvError, match="part words: .*rim"):
        SceneObject(names=("hoop",), parts={"rim": ("hooplink",)}, default=("hooplink",),
                    part_names={"backboard": "backboard"})
