"""Turning a grasped part that cannot be lifted (a door's handle, a faucet's lever), and the
direction words that choose a turn's sense.

Unit properties of the sense words and the lead of a pushed turn (compile_stage), and real
MetaWorld episodes written the way models write them: grasp the handle, then rotate it about
the hinge / the base. Each episode takes a few seconds.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from geomanip.constraints.compile import compile_stage  # noqa: E402
from geomanip.constraints.relations import turn_toward  # noqa: E402
from geomanip.execution.episode import (  # noqa: E402
    EpisodeConfig,
    close_cached_envs,
    run_metaworld_episode,
)
from geomanip.geometry.clouds import PartClouds  # noqa: E402
from geomanip.geometry.pose import Pose  # noqa: E402
from geomanip.program.text import parse_program  # noqa: E402

RNG = np.random.default_rng(1)


@pytest.fixture(scope="module", autouse=True)
def _close_envs():
    yield
    close_cached_envs()


# --------------------------------------------------------------------------- sense words

@pytest.mark.parametrize("text, cut, sign", [
    ("the handle rotates around the axis of the base by 90 degrees to the left",
     "the handle rotates around the axis of the base by 90 degrees", -1.0),
    ("the handle rotates to the right around the axis of the base by 90 degrees",
     "the handle rotates around the axis of the base by 90 degrees", 1.0),
    ("the handle turns leftwards around the base by 30 degrees",
     "the handle turns around the base by 30 degrees", -1.0),
])
def test_turn_direction_words_are_cut_and_signed(text: str, cut: str, sign: float) -> None:
    """A turn's world direction word is cut from the text and gives the x sign."""
    rest, side = turn_toward(text)
    assert rest == cut and side is not None and side.vector[0] == sign


@pytest.mark.parametrize("text", [
    "the gripper is to the right of the handle by 4 cm",
    "the right end of the handle rotates around the base by 30 degrees",
    "the handle is to the left side of the base",
])
def test_side_words_of_parts_are_not_turn_directions(text: str) -> None:
    """'to the right of B', 'the right end', 'the left side of' name places, not a sense."""
    assert turn_toward(text) == (text, None)


def _faucet(desc: str):
    text = f"""- "turn":
  - "turn it" stage: (stage 1)
    - <"sub-goal constraints", "the center of the handle of the faucet", "the axis of the base of the faucet", "{desc}">
"""
    prog = parse_program(text)
    refs = {r.part_ref for c in prog.stages[0].constraints for r in c.refs}
    h = next(p for p in refs if p.part == "handle")
    b = next(p for p in refs if p.part == "base")
    # the lever points from the base towards the robot (−y); the base stands upright
    cur = {h: RNG.uniform([-0.01, -0.12, 0.19], [0.01, -0.02, 0.21], (300, 3)),
           b: RNG.uniform([-0.02, -0.02, 0.0], [0.02, 0.02, 0.2], (300, 3))}
    return prog.stages[0], PartClouds(current=cur, initial=cur)


@pytest.mark.parametrize("word, x_sign", [("to the left", -1.0), ("to the right", 1.0)])
def test_a_direction_word_chooses_the_pushed_turns_sense(word: str, x_sign: float) -> None:
    """'…by 90 degrees to the left' moves the lever's point towards −x at the start (right:
    +x), whatever the axis's sign, and counts as a given sense (no probe)."""
    stage, clouds = _faucet(f"the center of the handle of the faucet rotates around the axis of the base of the faucet by 90 degrees {word}")
    start = Pose(np.eye(3), np.array([0.0, -0.07, 0.3]))
    cs = compile_stage(stage, clouds, start, None, contact_pushes=True)
    assert cs.contact is not None and cs.contact.direction is not None
    assert cs.contact.sense_given
    assert float(cs.contact.direction[0]) * x_sign > 0.9
    plain = compile_stage(_faucet("the center of the handle of the faucet rotates around the axis of the base of the faucet by 90 degrees")[0],
                          clouds, start, None, contact_pushes=True)
    assert plain.contact is not None and not plain.contact.sense_given


def test_a_pushed_turn_is_lengthened_by_the_gap_before_contact() -> None:
    """contact_gap_m = g lengthens the pushed turn by g / r (r the gripper's distance from the
    axis): the gripper's goal lies at θ + g/r about the axis."""
    stage, clouds = _faucet("the center of the handle of the faucet rotates around the axis of the base of the faucet by 60 degrees to the left")
    start = Pose(np.eye(3), np.array([0.03, -0.08, 0.2]))
    base = compile_stage(stage, clouds, start, None, contact_pushes=True)
    led = compile_stage(stage, clouds, start, None, contact_pushes=True, contact_gap_m=0.02)
    t_base = base.subgoal[0].info["targets"][0]
    t_led = led.subgoal[0].info["targets"][0]
    c0 = base.contact.arc[0]  # type: ignore[union-attr]
    r = float(np.linalg.norm((start.translation - c0)[:2]))

    def angle(p: np.ndarray) -> float:
        return float(np.arctan2(p[1] - c0[1], p[0] - c0[0]))

    extra = abs(angle(t_led) - angle(t_base))
    assert extra == pytest.approx(0.02 / r, rel=0.05)
    assert abs(angle(t_led) - angle(start.translation)) > abs(angle(t_base) - angle(start.translation))


# --------------------------------------------------------------------------- episodes

def _run(task: str, seed: int, text: str):
    prog = parse_program(text, task)
    return run_metaworld_episode(EpisodeConfig(task=task, seed=seed, camera="corner"),
                                 program=prog, program_text=text)


def _solves(res) -> list[dict]:
    return [so for s in res.stages for so in s["solves"]]


DOOR_GRASP_TURN = """- "open the door":
  - "grasp the handle" stage: (stage 1)
    - <"grasp", "the handle of the door">
  - "open the door" stage: (stage 2)
    - <"sub-goal constraints", "the handle of the door", "the hinge of the door", "the handle of the door rotates around the hinge of the door by 90 degrees">
"""


@pytest.mark.parametrize("seed", [0, 3])
def test_door_open_grasp_then_turn_about_the_hinge(seed: int) -> None:
    """Grasp the door's handle (no lift), then turn it about the hinge (no sense word): the
    hand lets go, hooks the closed gripper behind the bar, the blocked sense is reversed, and
    the door opens."""
    res = _run("door-open", seed, DOOR_GRASP_TURN)
    assert res.success, [(s["stage"], s["message"]) for s in res.stages]
    solves = _solves(res)
    assert any("unclamp" in so for so in solves)
    assert any(so.get("contact", {}).get("reversed") for so in solves)


FAUCET_GRASP_TURN = """- "turn the faucet {state}":
  - "grasp the handle" stage: (stage 1)
    - <"grasp", "the handle of the faucet">
  - "turn the handle" stage: (stage 2)
    - <"sub-goal constraints", "the handle of the faucet", "the axis of the base of the faucet", "the handle of the faucet rotates around the axis of the base of the faucet by 90 degrees to the {word}">
"""


@pytest.mark.parametrize("task, word, seed", [
    ("faucet-close", "left", 2),   # MetaWorld closes the faucet by turning the lever to −x
    ("faucet-open", "right", 1),   # … and opens it by turning it to +x
])
def test_faucet_grasp_then_turn_the_way_the_words_say(task: str, word: str, seed: int) -> None:
    """Grasp the lever, then '…rotates around the axis of the base by 90 degrees to the
    left / right': the turn goes that way at once (a given sense, no reversal) and the task
    succeeds."""
    text = FAUCET_GRASP_TURN.format(state="off" if task == "faucet-close" else "on", word=word)
    res = _run(task, seed, text)
    assert res.success, [(s["stage"], s["message"]) for s in res.stages]
    contacts = [so["contact"] for so in _solves(res) if "contact" in so]
    assert contacts and all(c["sense_given"] and not c["reversed"] for c in contacts)
    assert contacts[0]["direction"][0] * (-1 if word == "left" else 1) > 0.9


def test_the_wrong_direction_word_does_not_close_the_faucet() -> None:
    """The same program turning the lever to the right on faucet-close (the opening sense)
    does not succeed: the word, not a probe, chose the sense."""
    res = _run("faucet-close", 2, FAUCET_GRASP_TURN.format(state="off", word="right"))
    assert not res.success


DOOR_CLOSE_ANGLE = """- "close the door":
  - "shut the door" stage: (stage 1)
    - <"sub-goal constraints", "the plane of the door", "the plane of the front of the cabinet", "the plane of the door is parallel to the plane of the front of the cabinet">
"""


def test_door_close_by_an_angle_goal_on_the_door() -> None:
    """'the plane of the door is parallel to the plane of the front of the cabinet' with
    nothing held: the door's hinge is perceived, the angle goal becomes a ~90° turn about it
    (recorded), the gripper pushes the door shut. (In MetaWorld the two senses score within
    SENSE_TIE_M — the perceived safe front gives no side — so the sense is left to the probe
    and the smaller turn goes first.)"""
    res = _run("door-close", 0, DOOR_CLOSE_ANGLE)
    assert res.success, [(s["stage"], s["message"]) for s in res.stages]
    notes = [n for so in _solves(res) for n in so.get("hinged_angles", ())]
    assert notes and "about the axis of the hinge of the door" in notes[0]
    contact = next(so["contact"] for so in _solves(res) if "contact" in so)
    assert abs(abs(contact["angle_deg"]) - 90.0) < 10.0
