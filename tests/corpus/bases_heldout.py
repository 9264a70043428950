"""HELD-OUT base plans: nobody tunes code against these (see the corpus README).

They are different plans and phrasings from the dev ones (not re-layouts of them), for the
same eleven tasks. Do not read them while changing the parser, the relations, the flows or
the part names; the benchmark reports them as a split of their own.
"""

from __future__ import annotations

from tests.corpus.bases_dev import A_DOWN, A_PERP, A_VERTICAL, APPROACH, GRIPPER
from tests.corpus.plan import Flow, G, M, P, Plan, R, S

A_TOP = S(APPROACH, "the top surface of the table",
          f"{APPROACH} is perpendicular to the top surface of the table")

PLANS: tuple[Plan, ...] = (
    # ------------------------------------------------------------------ basketball
    Plan("basketball-03", "basketball", (
        G("pick up the orange ball", "the body of the orange ball", A_VERTICAL,
          flow=Flow("the orange ball is grasped", "go to stage 2 if satisfied; retry stage 1 if not satisfied")),
        M("lift the orange ball", S(
            "the center of the body of the orange ball", "the center of the rim of the hoop",
            "the center of the body of the orange ball is at a height of 10 cm above the center of the rim of the hoop")),
        M("place the ball over the hoop", S(
            "the center of the body of the orange ball", "the center of the rim of the hoop",
            "the center of the body of the orange ball is directly above the center of the rim of the hoop by 6 cm")),
        M("lower the ball into the hoop", S(
            "the center of the body of the orange ball", "the opening of the hoop",
            "the center of the body of the orange ball is inside the opening of the hoop")),
        R("release the ball"),
    ), intro="The orange ball has to end up inside the hoop; I carry it above the rim first so it does not hit the edge."),
    Plan("basketball-06", "basketball", (
        G("grasp the basketball", "the basketball", A_TOP),
        M("lift the basketball off the table", S(
            "the center of the basketball",
            "the center of the basketball is above its initial position by 5 cm")),
        M("raise the basketball above the rim", S(
            "the center of the basketball", "the center of the rim of the hoop",
            "the center of the basketball is above the center of the rim of the hoop by 12 cm")),
        M("center the basketball over the rim",
          S("the center of the basketball", "the center of the rim of the hoop",
            "the center of the basketball is aligned with the center of the rim of the hoop"),
          S("the center of the basketball", "the center of the rim of the hoop",
            "the center of the basketball is above the center of the rim of the hoop by 5 cm")),
        R("open the gripper"),
    )),
    # ------------------------------------------------------------------ shelf-place
    Plan("shelf-place-03", "shelf-place", (
        G("grasp the cube", "the body of the cube", A_VERTICAL,
          flow=Flow("the cube is grasped", "go to stage 2 if satisfied; retry stage 1 if not satisfied")),
        M("lift the cube", S(
            "the bottom surface of the cube", "the bottom of the middle stack of the shelf",
            "the bottom surface of the cube is above the bottom of the middle stack of the shelf by 8 cm")),
        M("approach the opening of the middle stack",
          S("the center of the body of the cube", "the left edge of the middle stack of the shelf",
            "the center of the body of the cube is to the right of the left edge of the middle stack of the shelf by 9 to 11 cm"),
          S("the bottom surface of the cube", "the bottom of the middle stack of the shelf",
            "the bottom surface of the cube is above the bottom of the middle stack of the shelf by 4 to 6 cm"),
          S("the center of the body of the cube", "the back of the middle stack of the shelf",
            "the center of the body of the cube is behind the back of the middle stack of the shelf by 8 cm")),
        M("insert the cube",
          S("the center of the body of the cube", "the left edge of the middle stack of the shelf",
            "the center of the body of the cube is to the right of the left edge of the middle stack of the shelf by 9 to 11 cm"),
          S("the bottom surface of the cube", "the bottom of the middle stack of the shelf",
            "the bottom surface of the cube is above the bottom of the middle stack of the shelf by 4 to 6 cm"),
          S("the center of the body of the cube", "the back of the middle stack of the shelf",
            "the center of the body of the cube is in front of the back of the middle stack of the shelf by 6 to 8 cm")),
        R("release the cube"),
    )),
    Plan("shelf-place-06", "shelf-place", (
        G("grasp the blue block", "the body of the blue block", A_DOWN),
        M("raise the blue block", S(
            "the center of the body of the blue block", "the bottom of the middle layer of the shelf",
            "the center of the body of the blue block is above the bottom of the middle layer of the shelf by 0.1 m")),
        M("get in front of the middle layer",
          S("the center of the body of the blue block", "the left edge of the middle layer of the shelf",
            "the center of the body of the blue block is to the right of the left edge of the middle layer of the shelf by 0.1 m"),
          S("the center of the body of the blue block", "the bottom of the middle layer of the shelf",
            "the center of the body of the blue block is above the bottom of the middle layer of the shelf by 0.07 m"),
          S("the center of the body of the blue block", "the back of the middle layer of the shelf",
            "the center of the body of the blue block is behind the back of the middle layer of the shelf by 0.08 m")),
        M("slide it onto the middle layer",
          S("the center of the body of the blue block", "the left edge of the middle layer of the shelf",
            "the center of the body of the blue block is to the right of the left edge of the middle layer of the shelf by 0.1 m"),
          S("the center of the body of the blue block", "the back of the middle layer of the shelf",
            "the center of the body of the blue block is in front of the back of the middle layer of the shelf by 0.07 m"),
          P("the center of the body of the blue block", "the bottom of the middle layer of the shelf",
            "the center of the body of the blue block remains at a height of 7 cm above the bottom of the middle layer of the shelf")),
        M("set the block down", S(
            "the bottom surface of the blue block", "the bottom of the middle layer of the shelf",
            "the bottom surface of the blue block is in contact with the bottom of the middle layer of the shelf")),
        R("release the blue block"),
    ), intro="The block slides in at a constant height and is set down on the board before the fingers open."),
    # ------------------------------------------------------------------ button-press
    Plan("button-press-03", "button-press", (
        G("close the gripper", "", flow=Flow("go to stage 2 after closing the gripper")),
        M("move in front of the button", S(
            GRIPPER, "the center of the face of the red button",
            f"{GRIPPER} is directly behind the center of the face of the red button by 6 cm")),
        M("press the button", S(
            GRIPPER, "the center of the face of the red button",
            f"{GRIPPER} is directly in front of the center of the face of the red button by 9 to 12 cm"),
          flow=Flow("the red button is pressed", "end the task if satisfied; repeat stage 3 if not satisfied")),
    )),
    Plan("button-press-06", "button-press", (
        G("close the gripper", ""),
        M("move to the height of the button", S(
            GRIPPER, "the center of the red button",
            f"{GRIPPER} is behind the center of the red button by 15 cm")),
        M("approach the button", S(
            GRIPPER, "the center of the red button",
            f"{GRIPPER} is directly behind the center of the red button by 5 cm")),
        M("press through the button", S(
            GRIPPER, "the center of the red button",
            f"{GRIPPER} is directly in front of the center of the red button by 11 cm")),
    ), intro="First line up with the button from a safe distance, then close in and push."),
    # ------------------------------------------------------------------ button-press-topdown
    Plan("button-press-topdown-03", "button-press-topdown", (
        G("close the gripper", ""),
        M("move above the button", S(
            GRIPPER, "the center of the button of the red button",
            f"{GRIPPER} is directly above the center of the button of the red button by 8 cm")),
        M("touch the top of the button", S(
            GRIPPER, "the top of the button of the red button",
            f"{GRIPPER} is in contact with the top of the button of the red button")),
        M("press the button down", S(GRIPPER, f"{GRIPPER} moves down by 10 cm"),
          flow=Flow("the button is pressed", "end the task if satisfied; repeat stage 4 if not satisfied")),
    )),
    Plan("button-press-topdown-06", "button-press-topdown", (
        G("close the gripper", ""),
        M("hover over the cap", S(
            GRIPPER, "the center of the cap of the red button",
            f"{GRIPPER} is directly above the center of the cap of the red button by 60 mm")),
        M("push the cap down", S(
            GRIPPER, "the center of the cap of the red button",
            f"{GRIPPER} is directly below the center of the cap of the red button by 100 mm"),
          flow=Flow("the button is pressed", "if satisfied, end the task; otherwise go back to stage 2")),
    )),
    # ------------------------------------------------------------------ handle-press
    Plan("handle-press-03", "handle-press", (
        M("move above the handle", S(
            GRIPPER, "the top of the red handle",
            f"{GRIPPER} is directly above the top of the red handle by 10 cm")),
        M("touch the top of the handle", S(
            GRIPPER, "the top of the red handle",
            f"{GRIPPER} is in contact with the top of the red handle")),
        M("push the handle down", S(GRIPPER, f"{GRIPPER} moves down by 12 cm"),
          flow=Flow("the handle is fully pressed", "end task if satisfied; retry stage 3 if not satisfied")),
    )),
    Plan("handle-press-06", "handle-press", (
        G("close the gripper", ""),
        M("go above the grip of the lever", S(
            GRIPPER, "the center of the grip of the red lever",
            f"{GRIPPER} is directly above the center of the grip of the red lever by 7 cm")),
        M("press the lever down", S(
            GRIPPER, "the center of the grip of the red lever",
            f"{GRIPPER} is directly below the center of the grip of the red lever by 12 cm")),
        M("lift the gripper away", S(GRIPPER, f"{GRIPPER} moves up by 10 cm")),
    )),
    # ------------------------------------------------------------------ door-close
    Plan("door-close-03", "door-close", (
        G("close the gripper", ""),
        M("move away to the left of the door", S(
            GRIPPER, "the center of the door of the door",
            f"{GRIPPER} is to the left of the center of the door of the door by 15 cm")),
        M("move next to the outer face", S(
            GRIPPER, "the center of the door of the door",
            f"{GRIPPER} is directly to the left of the center of the door of the door by 6 cm")),
        M("swing the door shut",
          S(GRIPPER, "the center of the hinge of the door",
            f"{GRIPPER} orbits the center of the hinge of the door by 90 degrees"),
          P(GRIPPER, "the center of the hinge of the door",
            f"the distance between {GRIPPER} and the center of the hinge of the door remains unchanged"),
          flow=Flow("the door is closed", "end the task if satisfied; repeat stage 4 if not satisfied")),
    )),
    Plan("door-close-06", "door-close", (
        G("close the gripper", ""),
        M("approach the outer side of the door",
          S(GRIPPER, "the center of the door of the door",
            f"{GRIPPER} is directly to the left of the center of the door of the door by 6 cm"),
          P(GRIPPER, "the door of the door", f"{GRIPPER} avoids collision with the door of the door")),
        M("push the door around the hinge",
          S(GRIPPER, "the center of the hinge of the door",
            f"{GRIPPER} orbits the center of the hinge of the door by 90 degrees"),
          P(GRIPPER, "the center of the hinge of the door",
            f"the distance between {GRIPPER} and the center of the hinge of the door remains unchanged")),
    ), intro="The gripper must reach the outside of the open door without bumping into it on the way."),
    # ------------------------------------------------------------------ door-open
    Plan("door-open-03", "door-open", (
        G("close the gripper", "", flow=Flow("the gripper is closed", "go to stage 2 if satisfied; retry stage 1 if not satisfied")),
        M("move above the handle bar", S(
            GRIPPER, "the back of the handle of the door",
            f"{GRIPPER} is directly above the back of the handle of the door by 12 centimeters")),
        M("move over the gap behind the bar", S(GRIPPER, f"{GRIPPER} moves forward by 9 centimeters")),
        M("lower into the handle", S(GRIPPER, f"{GRIPPER} moves down by 12 centimeters")),
        M("pull the door open around the hinge",
          S(GRIPPER, "the center of the hinge of the door",
            f"{GRIPPER} orbits the center of the hinge of the door by 100 degrees clockwise"),
          P(GRIPPER, "the center of the hinge of the door",
            f"the distance between {GRIPPER} and the center of the hinge of the door remains unchanged"),
          flow=Flow("the door is open", "end task if satisfied; repeat stage 5 if not satisfied")),
    )),
    Plan("door-open-06", "door-open", (
        G("close the gripper", ""),
        M("go over the knob", S(
            GRIPPER, "the back of the knob of the door",
            f"{GRIPPER} is directly above the back of the knob of the door by 0.12 m")),
        M("reach over the gap", S(GRIPPER, f"{GRIPPER} moves forward by 0.09 m")),
        M("hook behind the knob", S(GRIPPER, f"{GRIPPER} moves down by 0.12 m")),
        M("swing the door open",
          S(GRIPPER, "the center of the hinge of the door",
            f"{GRIPPER} orbits the center of the hinge of the door by 100 degrees clockwise"),
          P(GRIPPER, "the center of the hinge of the door",
            f"the distance between {GRIPPER} and the center of the hinge of the door remains unchanged")),
        M("back away from the door", S(GRIPPER, f"{GRIPPER} moves backward by 5 cm")),
    )),
    # ------------------------------------------------------------------ faucet-open
    Plan("faucet-open-03", "faucet-open", (
        G("close the gripper", ""),
        M("move above the left end of the handle", S(
            GRIPPER, "the left end of the handle of the faucet",
            f"{GRIPPER} is directly above the left end of the handle of the faucet by 8 cm")),
        M("move to the left side of the handle", S(
            GRIPPER, "the center of the handle of the faucet",
            f"{GRIPPER} is directly to the left of the center of the handle of the faucet by 4 cm")),
        M("turn the handle to the right",
          S(GRIPPER, "the center of the base of the faucet",
            f"{GRIPPER} orbits the center of the base of the faucet by 120 degrees"),
          P(GRIPPER, "the center of the base of the faucet",
            f"the distance between {GRIPPER} and the center of the base of the faucet remains unchanged"),
          flow=Flow("the faucet is open", "end the task if satisfied; repeat stage 4 if not satisfied")),
    )),
    Plan("faucet-open-06", "faucet-open", (
        G("close the gripper", ""),
        M("hover over the left of the knob", S(
            GRIPPER, "the left end of the knob of the faucet",
            f"{GRIPPER} is directly above the left end of the knob of the faucet by 0.08 m")),
        M("get left of the knob", S(
            GRIPPER, "the center of the knob of the faucet",
            f"{GRIPPER} is directly to the left of the center of the knob of the faucet by 0.04 m")),
        M("rotate the knob counterclockwise",
          S(GRIPPER, "the center of the base of the faucet",
            f"{GRIPPER} orbits the center of the base of the faucet by 110 degrees counterclockwise"),
          P(GRIPPER, "the center of the base of the faucet",
            f"the distance between {GRIPPER} and the center of the base of the faucet remains unchanged")),
    )),
    # ------------------------------------------------------------------ faucet-close
    Plan("faucet-close-03", "faucet-close", (
        G("close the gripper", ""),
        M("move above the right end of the handle", S(
            GRIPPER, "the right end of the handle of the faucet",
            f"{GRIPPER} is directly above the right end of the handle of the faucet by 8 cm")),
        M("move to the right side of the handle", S(
            GRIPPER, "the center of the handle of the faucet",
            f"{GRIPPER} is directly to the right of the center of the handle of the faucet by 4 cm")),
        M("turn the handle to the left",
          S(GRIPPER, "the center of the base of the faucet",
            f"{GRIPPER} orbits the center of the base of the faucet by 120 degrees clockwise"),
          P(GRIPPER, "the center of the base of the faucet",
            f"the distance between {GRIPPER} and the center of the base of the faucet remains unchanged"),
          flow=Flow("the faucet is closed", "end the task if satisfied; repeat stage 4 if not satisfied")),
    )),
    Plan("faucet-close-06", "faucet-close", (
        G("close the gripper", ""),
        M("hover high above the handle", S(
            GRIPPER, "the center of the handle of the faucet",
            f"{GRIPPER} is above the center of the handle of the faucet by 15 cm")),
        M("go above the right end of the handle", S(
            GRIPPER, "the right end of the handle of the faucet",
            f"{GRIPPER} is directly above the right end of the handle of the faucet by 8 cm")),
        M("come down right of the handle", S(
            GRIPPER, "the center of the handle of the faucet",
            f"{GRIPPER} is directly to the right of the center of the handle of the faucet by 4 cm")),
        M("turn the faucet off",
          S(GRIPPER, "the center of the base of the faucet",
            f"{GRIPPER} orbits the center of the base of the faucet by 110 degrees clockwise"),
          P(GRIPPER, "the center of the base of the faucet",
            f"the distance between {GRIPPER} and the center of the base of the faucet remains unchanged")),
    )),
    # ------------------------------------------------------------------ hammer
    Plan("hammer-03", "hammer", (
        G("grasp the hammer", "the handle of the hammer", A_DOWN,
          flow=Flow("the hammer is grasped", "go to stage 2 if satisfied; retry stage 1 if not satisfied")),
        M("lift the hammer", S(
            "the center of the head of the hammer", "the center of the head of the nail",
            "the center of the head of the hammer is above the center of the head of the nail by 2 cm")),
        M("line up with the nail", S(
            "the center of the head of the hammer", "the center of the head of the nail",
            "the center of the head of the hammer is directly behind the center of the head of the nail by 10 cm")),
        M("strike the nail", S(
            "the center of the head of the hammer", "the center of the head of the nail",
            "the center of the head of the hammer is directly in front of the center of the head of the nail by 3 cm"),
          flow=Flow("the nail is hammered into the block", "end the task if satisfied; go to stage 3 if not satisfied")),
    )),
    Plan("hammer-06", "hammer", (
        G("grab the hammer by the handle", "the handle of the hammer", A_PERP),
        M("raise the hammer head", S(
            "the center of the head of the hammer", "the center of the nail head of the nail",
            "the center of the head of the hammer is above the center of the nail head of the nail by 1 to 3 cm")),
        M("pull back behind the nail", S(
            "the center of the head of the hammer", "the center of the nail head of the nail",
            "the center of the head of the hammer is directly behind the center of the nail head of the nail by 8 to 12 cm")),
        M("hammer the nail", S(
            "the center of the head of the hammer", "the center of the nail head of the nail",
            "the center of the head of the hammer is directly in front of the center of the nail head of the nail by 2 cm")),
    ), intro="Hold the hammer level, swing it back behind the nail and drive it forward."),
    # ------------------------------------------------------------------ assembly
    Plan("assembly-03", "assembly", (
        G("grasp the green handle", "the green handle of the round ring", A_DOWN),
        M("lift the ring above the stick", S(
            "the center of the round ring of the green object", "the top of the stick of the red stick",
            "the center of the round ring of the green object is above the top of the stick of the red stick by 8 cm")),
        M("bring the ring to the top of the stick", S(
            "the center of the round ring of the green object", "the top of the stick of the red stick",
            "the center of the round ring of the green object is around the top of the stick of the red stick by 0 cm")),
        M("push the ring down the stick", S(
            "the center of the round ring of the green object", "the top of the stick of the red stick",
            "the center of the round ring of the green object is directly below the top of the stick of the red stick by 6 cm"),
          flow=Flow("the ring is around the stick", "go to stage 5 if satisfied; go to stage 3 if not satisfied")),
        R("release the ring"),
    )),
    Plan("assembly-06", "assembly", (
        G("grasp the nut by its handle", "the handle of the round nut", A_DOWN),
        M("lift the nut", S(
            "the center of the opening of the round nut", "the top of the stick of the red peg",
            "the center of the opening of the round nut is above the top of the stick of the red peg by 0.08 m")),
        M("hover over the peg", S(
            "the center of the opening of the round nut", "the top of the stick of the red peg",
            "the center of the opening of the round nut is directly above the top of the stick of the red peg by 0.05 m")),
        M("lower the nut onto the peg", S(
            "the center of the opening of the round nut", "the top of the stick of the red peg",
            "the center of the opening of the round nut is directly below the top of the stick of the red peg by 0.06 m")),
        R("release the nut"),
        M("move the gripper up", S(GRIPPER, f"{GRIPPER} moves up by 10 cm")),
    )),
)
