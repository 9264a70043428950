"""The default flow predicates: decided from clouds and proprioception, refused when unknown."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from geomanip.errors import FlowError  # noqa: E402
from geomanip.execution.conditions import (  # noqa: E402
    AskWhenUndecided,
    ConditionContext,
    PredicateRegistry,
    check_flow_conditions,
)
from geomanip.execution.predicates import (  # noqa: E402
    ROBOT,
    DefaultPredicates,
    RobotState,
    Scene,
    resolve_part,
)
from geomanip.geometry.pose import Pose  # noqa: E402
from geomanip.program.ir import FlowConstraint, PartRef, Stage, StageKind, TaskProgram  # noqa: E402

BALL = PartRef("body", "basketball")
RIM = PartRef("rim", "hoop")
TABLE = PartRef("surface", "table")
HANDLE = PartRef("grip", "red handle")
PARTS = (BALL, RIM, TABLE, HANDLE)


def sphere(centre, r=0.02, n=300, seed=0):
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(n, 3))
    return np.asarray(centre) + r * v / np.linalg.norm(v, axis=1, keepdims=True)


def ring(centre, r=0.08, n=200):
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.asarray(centre) + np.stack([r * np.cos(a), r * np.sin(a), 0 * a], axis=1)


def slab(centre, half=(0.3, 0.3, 0.005), n=400, seed=1):
    rng = np.random.default_rng(seed)
    return np.asarray(centre) + rng.uniform(-1, 1, size=(n, 3)) * np.asarray(half)


def robot(hand=(0.0, 0.6, 0.3), closed=False, opening=1.0, holding=None, touch=None):
    return RobotState(Pose(np.eye(3), np.asarray(hand, dtype=float)), opening, closed, holding,
                      touch, empty_closed_opening=0.3)


def scene(clouds, rb=None, first=None, start=None, stage=None):
    return Scene(robot=rb or robot(), clouds=clouds, stage_start=start or clouds,
                 first=first or clouds, stage=stage)


def ask(text, sc, parts=PARTS):
    reading = DefaultPredicates(parts).reading(text)
    assert reading is not None, text
    return reading(ConditionContext(stage=1, iteration=1, state={"scene": sc}))


def test_names_resolve_to_the_programs_parts():
    """Object words name the program's part; the gripper is the robot; unknown words are None."""
    assert resolve_part("the basketball", PARTS) == BALL
    assert resolve_part("the ball", PARTS) == BALL
    assert resolve_part("the hoop", PARTS) == RIM
    assert resolve_part("the handle", PARTS) == HANDLE
    assert resolve_part("the gripper", PARTS) == ROBOT
    assert resolve_part("the moon", PARTS) is None


def test_grasped_needs_fingers_closed_on_something_and_the_grasp_record():
    """'grasped' holds exactly when the fingers are closed on something and the verified grasp
    holds that object; 'released' and 'the gripper is open' are its complements here."""
    clouds = {BALL: sphere((0, 0.6, 0.1))}
    held = scene(clouds, robot(closed=True, opening=0.45, holding=BALL))
    assert ask("the basketball is grasped", held)
    assert ask("the gripper is holding the ball", held)
    assert ask("the basketball is in the gripper", held)
    assert not ask("the basketball is released", held)
    assert not ask("the gripper is open", held) and ask("the gripper is closed", held)
    assert not ask("the basketball is not grasped", held)
    closed_empty = scene(clouds, robot(closed=True, opening=0.29, holding=BALL))
    assert not ask("the basketball is grasped", closed_empty)  # fingers closed on nothing
    touching = scene(clouds, robot(closed=True, opening=0.31, holding=BALL, touch=True))
    assert ask("the basketball is grasped", touching)  # a thin part stops the fingers early
    unfelt = scene(clouds, RobotState(Pose(np.eye(3), np.array([0.0, 0.6, 0.3])), 0.29, True,
                                      BALL, False, held_unfelt=True, empty_closed_opening=0.3))
    assert ask("the basketball is grasped", unfelt)  # too thin to feel: vision verified it
    other = scene(clouds, robot(closed=True, opening=0.45, holding=HANDLE))
    assert not ask("the basketball is grasped", other) and ask("the ball is released", other)
    opened = scene(clouds, robot(closed=False, opening=1.0, holding=None))
    assert ask("the gripper is open", opened) and ask("the basketball is released", opened)


def test_inside_on_and_touching_hold_exactly_in_their_configurations():
    hoop = ring((0.0, 0.8, 0.25))
    table = slab((0.0, 0.6, 0.0))
    inside = {BALL: sphere((0.01, 0.8, 0.25)), RIM: hoop, TABLE: table}
    beside = {BALL: sphere((0.3, 0.8, 0.25)), RIM: hoop, TABLE: table}
    assert ask("the ball is in the hoop", scene(inside))
    assert ask("the basketball is inside the rim of the hoop", scene(inside))
    assert not ask("the ball is in the hoop", scene(beside))
    resting = {BALL: sphere((0.0, 0.6, 0.025)), RIM: hoop, TABLE: table}
    floating = {BALL: sphere((0.0, 0.6, 0.2)), RIM: hoop, TABLE: table}
    assert ask("the ball is on the table", scene(resting))
    assert not ask("the ball is on the table", scene(floating))
    assert ask("the ball is touching the table", scene(resting))
    assert ask("the ball is in contact with the table", scene(resting))
    assert not ask("the ball touches the table", scene(floating))
    assert ask("the gripper is touching the ball", scene(resting, robot(hand=(0, 0.6, 0.06))))
    assert not ask("the gripper is touching the ball", scene(resting, robot(hand=(0, 0.6, 0.3))))


def test_pressed_and_moved_compare_with_the_first_and_the_stage_start_observation():
    """'pressed by d' holds once the part moved at least d since the episode's first view;
    'moved by d' since the stage start; 'fully' asks for more than plain 'pressed'."""
    first = {HANDLE: sphere((0.0, 0.7, 0.20))}
    now = {HANDLE: sphere((0.0, 0.7, 0.165))}  # 3.5 cm down
    sc = scene(now, first=first, start=now)
    assert ask("the handle is pressed by 3 cm", sc)
    assert not ask("the handle is pressed by 5 cm", sc)
    assert ask("the handle is fully pressed", sc) and ask("the red handle is pressed down", sc)
    assert not ask("the handle has moved by 2 cm", sc)  # not since the stage start
    little = scene({HANDLE: sphere((0.0, 0.7, 0.185))}, first=first)  # 1.5 cm
    assert ask("the handle is pressed", little) and not ask("the handle is fully pressed", little)
    moved = scene(now, first=first, start=first)
    assert ask("the handle has moved by 2 cm", moved)
    assert ask("the handle is lowered", moved) and not ask("the handle is lifted", moved)


def test_geometric_relations_use_the_typed_cost():
    """'X is above Y by 10 cm' holds at that offset (within the relation's tolerance), not 5 cm
    off it; 'the stage succeeded' holds when the stage's sub-goal costs are within tolerance."""
    hoop = ring((0.0, 0.8, 0.25))
    at = {BALL: sphere((0.0, 0.8, 0.35)), RIM: hoop}
    off = {BALL: sphere((0.0, 0.8, 0.40)), RIM: hoop}
    text = "the center of the body of the basketball is directly above the center of the rim of the hoop by 10 cm"
    assert ask(text, scene(at)) and not ask(text, scene(off))
    assert ask("the basketball is above the hoop", scene(off))
    assert not ask("the basketball is below the hoop", scene(off))
    from geomanip.program.text import parse_program

    program = parse_program(
        '- "t":\n  - "over" stage: (stage 1)\n'
        f'    - <"sub-goal constraints", "the center of the body of the basketball", '
        f'"the center of the rim of the hoop", "{text}">\n'
    )
    stage = program.stages[0]
    assert ask("the stage succeeded", scene(at, stage=stage))
    assert ask("the constraints are satisfied", scene(at, stage=stage))
    assert not ask("the sub-goal is reached", scene(off, stage=stage))


def test_unknown_conditions_are_none_and_unknown_parts_are_errors():
    d = DefaultPredicates(PARTS)
    assert d.reading("the cup is filled with water") is None
    with pytest.raises(FlowError, match=r"names 'the moon'.*the body of the basketball"):
        d.reading("the moon is grasped")


def _program(condition: str) -> TaskProgram:
    return TaskProgram("t", (
        Stage("grasp", StageKind.GRASP, grasp_target=BALL, flow=FlowConstraint(condition)),
        Stage("release", StageKind.RELEASE),
    ))


def test_undecidable_condition_is_refused_unless_a_model_can_be_asked():
    """Planning-time check: an undecidable condition is an error naming it and the supported
    predicates; with a vision-language model configured it is accepted and asked."""
    program = _program("the crowd is happy")
    registry = PredicateRegistry(sources=(DefaultPredicates.for_program(program),))
    with pytest.raises(FlowError) as info:
        check_flow_conditions(program, registry)
    message = str(info.value)
    assert "'the crowd is happy'" in message and "supported predicates" in message
    assert "is grasped" in message and "stage 1" in message
    check_flow_conditions(program, registry, ask_model=True)
    check_flow_conditions(_program("if the ball is grasped, go to stage 2; otherwise retry stage 1"),
                          registry)
    from geomanip.execution.conditions import YesNoQuestion

    asked = []
    cond = AskWhenUndecided(registry, YesNoQuestion(lambda q, o: asked.append(q) or "yes"))
    ctx = ConditionContext(stage=1, iteration=1, observation=object())  # type: ignore[arg-type]
    assert cond.evaluate("the crowd is happy", ctx) and "the crowd is happy" in asked[0]
    with pytest.raises(FlowError, match="no vision-language model is configured"):
        AskWhenUndecided(registry).evaluate("the crowd is happy", ctx)


# --------------------------------------------------------------------------- real MetaWorld


def test_predicates_after_a_real_basketball_grasp():
    """After the basketball grasp stage of a real episode, 'the basketball is grasped' is true,
    'the gripper is open' and 'the basketball is released' false; the ball is above the table."""
    from geomanip.execution.episode import (
        EpisodeConfig,
        LabelPerceiver,
        _FlowStages,
        cached_env,
        perceived_parts,
    )
    from geomanip.execution.executor import ExecutorConfig, StageExecutor
    from geomanip.execution.stage_machine import StageContext
    from geomanip.planning.library import load_program
    from geomanip.program.text import parse_program

    text = load_program("metaworld", "basketball").text.replace(
        '<"grasp", "the body of the basketball">',
        '<"grasp", "the body of the basketball">\n    - <"flow constraints", "the basketball is grasped">',
    )
    program = parse_program(text)
    config = EpisodeConfig("basketball", 0, image_size=(240, 180))
    env = cached_env(config)
    env.reset(0)
    executor = StageExecutor(env, program, LabelPerceiver(env, "basketball"),
                             ExecutorConfig(camera="corner", observe_rgb=False),
                             parts=(*perceived_parts(program), TABLE))
    executor.begin()
    predicates = DefaultPredicates.for_program(program)
    stages = _FlowStages(executor, env, program, (BALL, TABLE))
    outcome = stages(1, program.stages[0], StageContext(1, 1, 0, None))
    assert not outcome.failed and not outcome.finished
    ctx = ConditionContext(stage=1, iteration=1, observation=outcome.observation,
                           state=outcome.state)

    def holds(t: str) -> bool:
        r = predicates.reading(t)
        assert r is not None, t
        return r(ctx)

    assert holds("the basketball is grasped") and holds("the gripper is holding the basketball")
    assert not holds("the gripper is open") and not holds("the basketball is released")
    assert holds("the basketball is above the table") and holds("the stage succeeded")


def test_success_ends_the_episode_before_an_undecidable_condition_is_asked():
    """A flow whose condition would fail if asked cannot turn a success into an error: the
    episode stops at the first success, so the condition is never asked."""
    from geomanip.execution.episode import EpisodeConfig, run_metaworld_episode
    from geomanip.planning.library import load_program
    from geomanip.program.text import parse_program

    text = load_program("metaworld", "basketball").text.replace(
        '<"release">', '<"release">\n    - <"flow constraints", "the crowd cheers"> (go to stage 1 if not satisfied)',
    ).replace(
        "by 5 cm\">", "by 5 cm\">\n    - <\"flow constraints\", \"the crowd cheers\"> (go to stage 1 if not satisfied)",
    )
    program = parse_program(text)

    def never(question: str, observation: object) -> str:
        raise AssertionError(f"asked {question!r} after success")

    result = run_metaworld_episode(EpisodeConfig("basketball", 0, image_size=(240, 180)),
                                   program=program, ask=never)
    assert result.success and not result.error, result.error
    assert "task success observed" in result.trace_message


# --------------------------------------------------------------------------- one set of thresholds


def test_predicate_thresholds_are_the_relations_constants():
    """'inside', 'on' and 'touching' use the relations' margins (one number each, imported)."""
    from geomanip.constraints import region
    from geomanip.execution import predicates

    assert predicates.INSIDE_MARGIN_M == region.INSIDE_MARGIN_M
    assert predicates.ON_BAND_M == region.REST_HEIGHT_M
    assert predicates.TOUCH_M == region.CONTACT_TOLERANCE_M


@pytest.mark.parametrize("words,container", [
    ("the basketball is inside the rim of the hoop", "ring"),
    ("the basketball is inside the handle", "box"),
    ("the basketball is in contact with the handle", "box"),
    ("the basketball is resting on the handle", "box"),
])
def test_a_satisfied_sub_goal_makes_the_flow_of_the_same_words_hold(words, container):
    """Wherever the typed sub-goal of the words is within its tolerance, the flow condition of
    the same words holds (random points around a ring and a box, both sides of the boundary)."""
    from geomanip.constraints.compile import compile_stage
    from geomanip.geometry.clouds import PartClouds
    from geomanip.program.text import parse_program

    y = RIM if container == "ring" else HANDLE
    cloud = ring((0.0, 0.8, 0.25)) if container == "ring" else slab((0.0, 0.8, 0.25), (0.05, 0.03, 0.04))
    stage = parse_program(
        '- "t":\n  - "s" stage: (stage 1)\n'
        f'    - <"sub-goal constraints", "the center of the body of the basketball", '
        f'"the area of the {y.part} of the {y.obj}", "{words}">\n').stages[0]
    rng = np.random.default_rng(7)
    satisfied = unsatisfied = 0
    for _ in range(60):
        c = np.array([0.0, 0.8, 0.25]) + rng.uniform(-0.12, 0.12, size=3)
        clouds = {BALL: sphere(c, r=0.01, n=80), y: cloud}
        compiled = compile_stage(stage, PartClouds(current=clouds, initial=clouds),
                                 Pose(np.eye(3), np.array([0.0, 0.5, 0.4])), None)
        term = compiled.subgoal[0]
        ok = float(term.value(compiled.x0.copy())) <= term.tolerance
        holds = ask(words, scene(clouds))
        if ok:
            satisfied += 1
            assert holds, (words, c)
        else:
            unsatisfied += 1
    assert satisfied > 0 and unsatisfied > 0, "the sample must straddle the boundary"


# --------------------------------------------------------------------------- scene objects in conditions

NAIL = PartRef("head", "nail")
HAMMER = PartRef("head", "hammer")


def _hammer_predicates(parts=(HAMMER, NAIL)):
    from geomanip.perception.selection import LabelSelector

    return DefaultPredicates(parts, scene=LabelSelector.for_metaworld("hammer"))


def test_conditions_may_name_scene_objects_the_program_does_not_use():
    """With the scene's vocabulary, words naming no program part but a scene object become a
    condition part of that object (listed, perceived); without it they are a FlowError. Names of
    a program object's synonyms stay the program's part; names of nothing stay errors."""
    from geomanip.perception.selection import LabelSelector

    text = "the nail is hammered into the block"
    with pytest.raises(FlowError, match="the block"):
        DefaultPredicates((HAMMER, NAIL)).reading(text)
    d = _hammer_predicates()
    reading = d.reading(text)
    assert reading is not None and reading.parts == (NAIL, PartRef("body", "block"))
    assert d.condition_parts == (PartRef("body", "block"),)
    assert "block" in d.condition_mappings["the body of the block"]
    ball, rim = PartRef("body", "basketball"), PartRef("rim", "hoop")
    b = DefaultPredicates((ball, rim), scene=LabelSelector.for_metaworld("basketball"))
    basket = b.reading("the ball is in the basket")
    assert basket is not None and basket.form == "inside"
    assert basket.parts[0] == ball, "'the ball' is the program's basketball, not a new part"
    assert basket.parts[1].obj == "hoop", "'the basket' is the hoop, spelled as the program does"
    assert b.reading("the basketball is grasped").parts == (ball,)
    with pytest.raises(FlowError, match=r"names 'the moon'.*nor an object of the scene"):
        b.reading("the moon is grasped")


@pytest.mark.parametrize("text,verb_form", [
    ("the nail is hammered into the block", "moved into"),
    ("the nail is pushed into the block", "moved into"),
    ("the nail has been driven into the wooden box", "moved into"),
    ("the nail is inserted into the block", "moved into"),
    ("the hammer drives the nail into the block", "moved into"),
    ("the robot pressed the nail into the block", "moved into"),
    ("the nail is put into the block", "inside"),
])
def test_verbs_of_motion_into_a_place_read_generally(text, verb_form):
    """'X is <verb>ed into Y' (passive or active) is one reading: X inside Y, or — for verbs
    that drive X in — X moved toward Y since the first observation; 'put into' is inside only."""
    reading = _hammer_predicates().reading(text)
    assert reading is not None and reading.form == verb_form, text
    assert reading.parts[0] == NAIL and reading.parts[1].obj in ("block", "wooden box")


def test_moved_into_holds_once_x_moved_toward_y_or_is_inside_it():
    """The nail 1.5 cm nearer the block (along the line between them) is 'hammered into' it,
    not 'fully hammered into' it (2 cm); a sideways move of 3 cm is neither; inside always is."""
    block = PartRef("body", "block")
    d = _hammer_predicates()
    box = slab((0.0, 0.85, 0.2), (0.1, 0.05, 0.1))
    first = {NAIL: sphere((0.0, 0.70, 0.2), r=0.01), block: box}

    def holds(text, nail_at):
        now = {NAIL: sphere(nail_at, r=0.01), block: box}
        r = d.reading(text)
        assert r is not None
        return r(ConditionContext(1, 1, state={"scene": scene(now, first=first, start=now)}))

    assert holds("the nail is hammered into the block", (0.0, 0.715, 0.2))
    assert not holds("the nail is fully hammered into the block", (0.0, 0.715, 0.2))
    assert holds("the nail is fully hammered into the block", (0.0, 0.725, 0.2))
    assert not holds("the nail is hammered into the block", (0.03, 0.70, 0.2))
    assert not holds("the nail is hammered into the block", (0.0, 0.69, 0.2)), "away from it"
    assert holds("the nail is pushed into the block by 1 cm", (0.0, 0.711, 0.2))
    assert not holds("the nail is pushed into the block by 3 cm", (0.0, 0.72, 0.2))
    assert holds("the nail is put into the block", (0.0, 0.85, 0.2))
    assert not holds("the nail is put into the block", (0.0, 0.725, 0.2)), "placing: inside only"
    assert not holds("the nail is not hammered into the block", (0.0, 0.725, 0.2))


def test_check_flows_with_the_scene_accepts_conditions_on_scene_objects():
    """The planner's flow check decides a condition on a scene object when given the scene,
    and refuses it (naming the words) without."""
    from geomanip.perception.selection import LabelSelector
    from geomanip.planning.library import load_program
    from geomanip.planning.llm_planner import check_flows, check_program
    from geomanip.program.text import parse_program

    text = load_program("metaworld", "hammer").text.replace(
        "by 2 cm\">\n", "by 2 cm\">\n    - <\"flow constraints\", \"the nail is hammered into the "
        "block\"> (go to stage 4 if satisfied)\n", 1)
    program = parse_program(text)
    assert program.stages[1].flow is not None
    with pytest.raises(FlowError, match="the block"):
        check_flows(program)
    check_flows(program, scene=LabelSelector.for_metaworld("hammer"))
    check_program(program, scene=LabelSelector.for_metaworld("hammer"))


def test_a_real_episode_perceives_the_object_only_a_condition_names():
    """In a real hammer episode a flow on 'the block' (no stage names it) is decided from the
    block's perceived cloud: false after the lift (the nail has not moved), so the flow goes on
    to stage 3, and the task still succeeds; the condition part is in the record."""
    from geomanip.execution.episode import EpisodeConfig, run_metaworld_episode
    from geomanip.planning.library import load_program
    from geomanip.program.text import parse_program

    text = load_program("metaworld", "hammer").text.replace(
        "by 2 cm\">\n", "by 2 cm\">\n    - <\"flow constraints\", \"the nail is hammered into the "
        "block\"> (go to stage 4 if satisfied)\n", 1)
    result = run_metaworld_episode(EpisodeConfig("hammer", 0, image_size=(240, 180)),
                                   program=parse_program(text))
    assert not result.error, result.error
    assert result.success
    assert "the body of the block" in result.condition_parts
    visit = next(v for v in result.flow if v["stage"] == 2)
    assert visit["next"] == 3, visit
    assert result.to_json()["program"]["condition_parts"] == result.condition_parts


# --------------------------------------------------------------------------- angles and directions

DOOR = PartRef("door", "door")
DOOR_HANDLE = PartRef("handle", "door")
HINGE = PartRef("hinge", "door")


def _turn(points, angle_deg, point, axis=(0.0, 0.0, 1.0)):
    """``points`` rotated rigidly by ``angle_deg`` about the line through ``point`` along
    ``axis`` (Rodrigues): the kinematic double of a part turning on its joint."""
    from scipy.spatial.transform import Rotation

    r = Rotation.from_rotvec(np.radians(angle_deg) * np.asarray(axis) / np.linalg.norm(axis))
    p = np.asarray(point, dtype=float)
    return r.apply(np.asarray(points, dtype=float) - p) + p


def _door_double(angle_deg):
    """A door panel (20 × 25 cm) and its handle hinged on a vertical pin at x = −0.1."""
    panel = slab((0.0, 0.8, 0.15), half=(0.1, 0.005, 0.125), seed=3)
    handle = sphere((0.08, 0.75, 0.15), r=0.01, n=80, seed=4)
    pin = np.stack([np.full(60, -0.1), np.full(60, 0.8), np.linspace(0.03, 0.27, 60)], axis=1)
    hinge = (-0.1, 0.8, 0.15)
    return {DOOR: _turn(panel, angle_deg, hinge), DOOR_HANDLE: _turn(handle, angle_deg, hinge),
            HINGE: pin}


@pytest.mark.parametrize("turned", [0.0, 20.0, 45.0, 70.0, 120.0])
def test_rotation_about_a_hinge_is_the_angle_turned(turned):
    """The angle of a part's centre about the hinge pin's axis is the angle the double turned
    (within 0.5°), for the panel and for its handle alike."""
    from geomanip.execution.predicates import rotation_since

    first, now = _door_double(0.0), _door_double(turned)
    for part in (DOOR, DOOR_HANDLE):
        got = np.degrees(rotation_since(first[part], now[part], first[HINGE]))
        assert got == pytest.approx(turned, abs=0.5), (part, got)


def test_opened_by_an_angle_holds_from_the_angle_less_the_tolerance():
    """'the door is opened by 45 degrees' holds once the door turned ≥ 40° (45° − the 5°
    tolerance) about its hinge since the first observation, not at 35°; the reading names
    the hinge it measures about; 'turned by ninety degrees' reads the same way."""
    from geomanip.execution.predicates import ROTATION_TOLERANCE_RAD

    assert np.degrees(ROTATION_TOLERANCE_RAD) == pytest.approx(5.0)
    parts = (DOOR, DOOR_HANDLE, HINGE)
    reading = DefaultPredicates(parts).reading("the door is opened by 45 degrees")
    assert reading is not None and HINGE in reading.parts
    first = _door_double(0.0)
    for turned, holds in ((35.0, False), (41.0, True), (60.0, True)):
        now = _door_double(turned)
        assert ask("the door is opened by 45 degrees", scene(now, first=first), parts) is holds
        assert ask("the door is not opened by 45 degrees", scene(now, first=first), parts) is not holds
    assert ask("the door is turned by ninety degrees", scene(_door_double(88.0), first=first), parts)
    assert not ask("the door is rotated by 90 degrees", scene(_door_double(80.0), first=first), parts)


def test_without_a_pivot_the_principal_horizontal_direction_measures_the_turn():
    """A lever with no hinge or base part: its principal horizontal direction's change is the
    turn (an unsigned direction, so up to 90°); a round footprint shows none (0)."""
    from geomanip.execution.predicates import rotation_since

    lever = PartRef("lever", "faucet")
    bar = np.stack([np.linspace(-0.06, 0.06, 80), np.zeros(80), np.full(80, 0.12)], axis=1)
    bar = bar + np.array([0.0, 0.7, 0.0])
    for turned in (10.0, 30.0, 60.0, 85.0):
        now = _turn(bar, turned, bar.mean(axis=0))
        assert np.degrees(rotation_since(bar, now)) == pytest.approx(turned, abs=0.5)
    ball = sphere((0.0, 0.7, 0.1))
    assert rotation_since(ball, _turn(ball, 40.0, (0.0, 0.7, 0.1))) == 0.0
    first = {lever: bar}
    assert ask("the lever of the faucet is rotated by 45 degrees",
               scene({lever: _turn(bar, 50.0, bar.mean(axis=0))}, first=first), (lever,))
    assert not ask("the lever of the faucet is rotated by 45 degrees",
                   scene({lever: _turn(bar, 20.0, bar.mean(axis=0))}, first=first), (lever,))


@pytest.mark.parametrize("words, offset", [
    ("to the left", (-1, 0, 0)), ("to the right", (1, 0, 0)), ("leftward", (-1, 0, 0)),
    ("up", (0, 0, 1)), ("down", (0, 0, -1)), ("forward", (0, 1, 0)), ("backward", (0, -1, 0)),
    ("to the front", (0, 1, 0)), ("towards the back", (0, -1, 0)),
])
def test_moved_in_a_world_direction_needs_the_default_amount_that_way(words, offset):
    """'X is rotated / turned / moved <direction>' holds when X's centre moved at least the
    default amount along that world direction (x right, y front = away from the robot, z up)
    and not when it moved as far the opposite way, or only a little."""
    from geomanip.execution.predicates import STATE_CHANGE_M

    d = np.asarray(offset, dtype=float)
    first = {HANDLE: sphere((0.0, 0.7, 0.2))}
    for verb in ("rotated", "turned", "moved"):
        text = f"the handle is {verb} {words}"
        far = {HANDLE: sphere(np.array((0.0, 0.7, 0.2)) + 2 * STATE_CHANGE_M * d)}
        back = {HANDLE: sphere(np.array((0.0, 0.7, 0.2)) - 2 * STATE_CHANGE_M * d)}
        little = {HANDLE: sphere(np.array((0.0, 0.7, 0.2)) + 0.3 * STATE_CHANGE_M * d)}
        assert ask(text, scene(far, first=first, start=first)), text
        assert not ask(text, scene(back, first=first, start=first)), text
        assert not ask(text, scene(little, first=first, start=first)), text
    by = f"the handle is moved {words} by 5 cm"
    assert ask(by, scene({HANDLE: sphere(np.array((0.0, 0.7, 0.2)) + 0.055 * d)}, first=first,
                         start=first))
    assert not ask(by, scene({HANDLE: sphere(np.array((0.0, 0.7, 0.2)) + 0.03 * d)}, first=first,
                             start=first))


def _perceive_at_reset(task, parts):
    """The clouds of ``parts`` in the first corner-camera frame of a real ``task`` episode."""
    from geomanip.execution.episode import EpisodeConfig, LabelPerceiver, cached_env
    from geomanip.execution.executor import ExecutorConfig, StageExecutor

    env = cached_env(EpisodeConfig(task, 0, image_size=(240, 180)))
    env.reset(0)
    executor = StageExecutor(env, TaskProgram("t"), LabelPerceiver(env, task),
                             ExecutorConfig(camera="corner", observe_rgb=False), parts=parts)
    executor.begin()
    _obs, clouds = executor.perceive_now(parts)
    return {p: np.asarray(clouds.current[p]) for p in parts}


def test_real_door_and_faucet_clouds_turned_by_a_kinematic_double():
    """On clouds perceived in real door-open and faucet-open frames, the hinge and the base
    give vertical axes; turning the door (the faucet handle) rigidly about that axis by 50°
    makes 'opened (turned) by 45 degrees' hold and 'by 60 degrees' not, and the untouched
    clouds read no turn. The faucet's base comes from the scene (a condition part)."""
    from geomanip.execution.predicates import fixed_axis
    from geomanip.perception.selection import LabelSelector

    door = _perceive_at_reset("door-open", (DOOR, DOOR_HANDLE, HINGE))
    point, axis = fixed_axis(door[HINGE])
    assert abs(axis[2]) > 0.99
    turned = {p: (_turn(c, 50.0, point) if p != HINGE else c) for p, c in door.items()}
    parts = (DOOR, DOOR_HANDLE, HINGE)
    assert ask("the door is opened by 45 degrees", scene(turned, first=door), parts)
    assert not ask("the door is opened by 60 degrees", scene(turned, first=door), parts)
    assert not ask("the door is opened by 10 degrees", scene(door, first=door), parts)

    handle, base = PartRef("handle", "faucet"), PartRef("base", "faucet")
    faucet = _perceive_at_reset("faucet-open", (handle, base))
    predicates = DefaultPredicates((handle,), scene=LabelSelector.for_metaworld("faucet-open"))
    reading = predicates.reading("the faucet handle is turned by 45 degrees")
    assert reading is not None and base in reading.parts and base in predicates.condition_parts
    point, axis = fixed_axis(faucet[base])
    assert abs(axis[2]) > 0.99
    now = {handle: _turn(faucet[handle], 50.0, point), base: faucet[base]}
    ctx = ConditionContext(stage=1, iteration=1, state={"scene": scene(now, first=faucet)})
    assert reading(ctx)
    late = predicates.reading("the faucet handle is turned by 60 degrees")
    assert late is not None and not late(ctx)
