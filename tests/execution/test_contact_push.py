"""Pushing what the gripper touches: parts that are not held, moved by contact.

Unit properties of the contact geometry (:func:`contact_offset`, :func:`free_ahead`, the grasp
point of a bar handle), the compiler's contact attachment, and real MetaWorld episodes of
plans written the paper's way (the gripper closed and put against a handle, then a sub-goal
on the handle itself). Each episode takes a few seconds.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from geomanip.constraints.compile import IMPLIED_ARC, compile_stage  # noqa: E402
from geomanip.execution.episode import (  # noqa: E402
    EpisodeConfig,
    close_cached_envs,
    run_metaworld_episode,
)
from geomanip.execution.executor import contact_offset, free_ahead, grasp_point  # noqa: E402
from geomanip.geometry.clouds import PartClouds  # noqa: E402
from geomanip.geometry.pose import Pose  # noqa: E402
from geomanip.program.text import parse_program  # noqa: E402

RNG = np.random.default_rng(0)


@pytest.fixture(scope="module", autouse=True)
def _close_envs():
    yield
    close_cached_envs()


def _box(lo: list[float], hi: list[float], n: int = 400) -> np.ndarray:
    return RNG.uniform(lo, hi, size=(n, 3))


# --------------------------------------------------------------------------- geometry

def test_contact_offset_is_just_behind_a_solid_part() -> None:
    """Behind a solid block the contact spot is the first free one behind its near face."""
    block = _box([-0.02, -0.02, -0.02], [0.02, 0.02, 0.02])
    d = np.array([1.0, 0.0, 0.0])
    s = contact_offset(block, np.zeros(3), d, 0.02, 0.02)
    assert -0.045 <= s <= -0.035  # near face at -0.02, 2 cm clear of it
    assert np.min(np.abs(block @ d - s)) >= 0.02 - 1e-9


def test_contact_offset_stays_in_a_bar_handles_gap() -> None:
    """The centroid of a bar and its posts lies in the gap; pushing away from the bar the
    hand stays in the gap (hooking the bar) instead of going through the door behind."""
    bar = _box([-0.06, -0.005, -0.01], [0.06, 0.005, 0.01])
    posts = np.vstack([_box([-0.06, 0.0, -0.01], [-0.05, 0.12, 0.01]),
                       _box([0.05, 0.0, -0.01], [0.06, 0.12, 0.01])])
    handle = np.vstack([bar, posts])
    p = handle.mean(axis=0)  # in the gap, y ≈ 0.05
    d = np.array([0.0, -1.0, 0.0])  # pull the bar towards -y
    s = contact_offset(handle, p, d, 0.02, 0.02)
    c = p + s * d
    assert 0.02 < c[1] < 0.12  # between the bar (y≈0) and the door (y=0.12)
    ahead = free_ahead(handle, p, d, s, 0.02)
    assert 0.0 < ahead < c[1]  # the bar is ahead, closer than the spot's distance to it


def test_grasp_point_of_a_bar_handle_is_on_the_bar() -> None:
    """A bar handle's grasp point lies on the bar (within 1.5 cm of a point), not in the gap;
    a solid part keeps its centre."""
    # shaped like MetaWorld's door handle: a 16 cm bar on two 12 cm posts
    bar = _box([-0.08, -0.005, -0.01], [0.08, 0.005, 0.01])
    posts = np.vstack([_box([-0.08, 0.0, -0.01], [-0.07, 0.12, 0.01]),
                       _box([0.07, 0.0, -0.01], [0.08, 0.12, 0.01])])
    g = grasp_point(np.vstack([bar, posts]))
    assert abs(g[1]) < 0.02 and abs(g[0]) < 0.02
    cube = _box([-0.02, -0.02, -0.02], [0.02, 0.02, 0.02])
    np.testing.assert_allclose(grasp_point(cube)[:2], [0.0, 0.0], atol=0.005)


# --------------------------------------------------------------------------- compile

_DOOR = """- "open the door":
  - "turn the handle" stage: (stage 1)
    - <"sub-goal constraints", "the center of the handle of the door", "the axis of the hinge of the door", "the center of the handle of the door rotates around the axis of the hinge of the door by 90 degrees">
    - <"path constraints", "the center of the handle of the door", "the axis of the hinge of the door", "the distance between the center of the handle of the door and the axis of the hinge of the door remains unchanged">
"""


def _door_clouds() -> PartClouds:
    handle = _box([0.28, -0.02, 0.14], [0.32, 0.02, 0.16])
    hinge = _box([-0.005, -0.005, 0.0], [0.005, 0.005, 0.3])
    prog = parse_program(_DOOR)
    refs = {r.part_ref for c in prog.stages[0].constraints for r in c.refs}
    h = next(p for p in refs if p.part == "handle")
    g = next(p for p in refs if p.part == "hinge")
    cur = {h: handle, g: hinge}
    return PartClouds(current=cur, initial=cur)


def test_a_pushed_turn_moves_the_gripper_along_the_parts_arc() -> None:
    """With contact_pushes, the handle's turn about the hinge is the gripper's: zero cost
    where the start position turned by 90° about the axis lies, positive at the start; the
    handle moves, the hinge does not; the part-to-axis path is replaced by the gripper's arc."""
    prog = parse_program(_DOOR)
    clouds = _door_clouds()
    start = Pose(np.eye(3), np.array([0.3, -0.05, 0.15]))
    off = compile_stage(prog.stages[0], clouds, start, None)
    assert off.contact is None
    x0 = np.concatenate([start.translation, np.zeros(3)])
    assert off.subgoal[0].value(x0) == off.subgoal[0].value(x0 + 0.1)  # constant
    cs = compile_stage(prog.stages[0], clouds, start, None, contact_pushes=True)
    assert cs.contact is not None and cs.contact.part.part == "handle"
    assert not cs.contact.sense_given and cs.contact.direction is not None
    assert [p.part for p in cs.moving_parts if p.obj != "robot"] == ["handle"]
    axis_pt, u, _angle = cs.contact.arc  # type: ignore[misc]
    t0 = start.translation
    r = t0 - axis_pt
    r_par = (r @ u) * u
    r_perp = r - r_par
    turned = axis_pt + r_par + np.cross(u, r_perp)  # +90° about u
    assert cs.subgoal[0].value(np.concatenate([turned, np.zeros(3)])) < 1e-9
    assert cs.subgoal[0].value(x0) > 0.1
    assert [t.name for t in cs.path] == [IMPLIED_ARC]
    assert cs.path[0].value(np.concatenate([turned, np.zeros(3)])) < 1e-6
    # the arc tangent at the handle points along u × (p − c)
    tangent = np.cross(u, cs.contact.point - axis_pt)
    assert float(tangent @ cs.contact.direction) > 0.99 * np.linalg.norm(tangent)
    rev = compile_stage(prog.stages[0], clouds, start, None, contact_pushes=True,
                        reverse_open_turns=True)
    assert rev.contact is not None and rev.contact.reversed
    assert float(rev.contact.direction @ cs.contact.direction) < -0.99  # type: ignore[operator]


# --------------------------------------------------------------------------- episodes

def _run(task: str, seed: int, text: str):
    prog = parse_program(text, task)
    return run_metaworld_episode(EpisodeConfig(task=task, seed=seed, camera="corner"),
                                 program=prog, program_text=text)


def _contact(res) -> list[dict]:
    return [so["contact"] for s in res.stages for so in s["solves"] if "contact" in so]


DOOR_OPEN_HOOK = """- "open the door":
  - "close the gripper" stage: (stage 1)
    - <"grasp", "">
  - "touch the handle" stage: (stage 2)
    - <"sub-goal constraints", "the center of the gripper of the robot", "the center of the handle of the door", "the center of the gripper of the robot touches the center of the handle of the door">
  - "swing the door open" stage: (stage 3)
    - <"sub-goal constraints", "the center of the handle of the door", "the axis of the hinge of the door", "the center of the handle of the door rotates around the axis of the hinge of the door by 90 degrees">
"""


@pytest.mark.parametrize("seed", [0, 1])
def test_door_open_by_turning_the_touched_handle(seed: int) -> None:
    """Closed gripper on the handle, then the handle's turn about the hinge (no sense word):
    the push into the frame is blocked, the replan turns it the other way, the door opens;
    the record says a contact attachment was used and why."""
    res = _run("door-open", seed, DOOR_OPEN_HOOK)
    assert res.success, [(s["stage"], s["message"]) for s in res.stages]
    contacts = _contact(res)
    assert contacts and contacts[0]["part"] == "the handle of the door"
    assert "rotates around the axis of the hinge" in contacts[0]["why"][0]
    assert any(c.get("reversed") for c in contacts)


FAUCET_OPEN = """- "turn the faucet on":
  - "close the gripper" stage: (stage 1)
    - <"grasp", "">
  - "get beside the handle" stage: (stage 2)
    - <"sub-goal constraints", "the center of the gripper of the robot", "the center of the handle of the faucet", "the center of the gripper of the robot is directly to the left of the center of the handle of the faucet by 4 cm">
  - "turn it" stage: (stage 3)
    - <"sub-goal constraints", "the center of the handle of the faucet", "the axis of the base of the faucet", "the center of the handle of the faucet rotates around the axis of the base of the faucet by 90 degrees">
"""


def test_faucet_open_by_turning_the_handle_about_the_base() -> None:
    """The closed gripper beside the handle turns it about the base's axis (a pushed turn
    along the arc, the arc path implied): the faucet opens."""
    res = _run("faucet-open", 0, FAUCET_OPEN)
    assert res.success, [(s["stage"], s["message"]) for s in res.stages]
    assert _contact(res)[0]["part"] == "the handle of the faucet"


HANDLE_PRESS = """- "press the handle":
  - "put the gripper on the handle" stage: (stage 1)
    - <"sub-goal constraints", "the center of the gripper of the robot", "the center of the red handle", "the center of the gripper of the robot is directly above the center of the red handle by 5 cm">
  - "press it down" stage: (stage 2)
    - <"sub-goal constraints", "the center of the red handle", "the center of the red handle moves down by 10 cm">
"""


def test_handle_press_by_moving_the_touched_handle_down() -> None:
    """The gripper resting on the handle (no approach) presses it by moving it down."""
    res = _run("handle-press", 0, HANDLE_PRESS)
    assert res.success, [(s["stage"], s["message"]) for s in res.stages]
    c = _contact(res)[0]
    assert c["approach"].startswith("skipped") and c["direction"][2] < -0.99


DOOR_CLOSE = """- "close the door":
  - "push the door shut" stage: (stage 1)
    - <"sub-goal constraints", "the center of the handle of the door", "the axis of the hinge of the door", "the center of the handle of the door rotates around the axis of the hinge of the door by 90 degrees">
"""


def test_door_close_by_turning_the_handle() -> None:
    """From the start pose the executor approaches the open door's handle from above on the
    side opposite to its arc and pushes it shut."""
    res = _run("door-close", 1, DOOR_CLOSE)
    assert res.success, [(s["stage"], s["message"]) for s in res.stages]
    c = _contact(res)[0]
    assert c["approach"] == "from above, then lowered"
    assert np.dot(np.subtract(c["point_m"], c["contact_point_m"]), c["direction"]) > 0


DOOR_GRASP = """- "open the door":
  - "grasp the handle" stage: (stage 1)
    - <"grasp", "the handle of the door">
  - "release" stage: (stage 2)
    - <"release">
"""


def test_grasping_a_hinged_handle_needs_no_lift() -> None:
    """A door's handle cannot be lifted: the grasp holds when the fingers close on the bar
    (the grasp point is on the bar, not in the gap behind it), without the lift check."""
    res = _run("door-open", 0, DOOR_GRASP)
    grasp = res.stages[0]
    assert grasp["ok"], grasp["message"]
    verify = grasp["solves"][-1]["verify"]
    assert verify["part_lifts"] is False
    assert verify["fingers_closed_on_object"] and "fallback" not in verify
