"""Dev base plans: other engineers may read these while developing (see the corpus README).

Each plan is one way a model might plan the task, written in a model's words; the layout
printers render each in several answer styles. Geometry follows what works in our scenes
(the built-in programs in ``programs/metaworld/``), varied in stage count, strategy, numbers,
units, synonyms and wording.
"""

from __future__ import annotations

from tests.corpus.plan import APPROACH_DOWN, Flow, G, M, P, Plan, R, S

GRIPPER = "the center of the gripper of the robot"
APPROACH = "the heading direction of the gripper approach of the robot"
A_DOWN = S(*APPROACH_DOWN)
A_PERP = S(APPROACH, "the plane of the surface of the table",
           f"{APPROACH} is perpendicular to the plane of the surface of the table")
A_NORMAL = S(APPROACH, "the normal of the surface of the table",
             f"{APPROACH} is parallel to the normal of the surface of the table")
A_VERTICAL = S(APPROACH, "the vertical axis of the table",
               f"{APPROACH} is parallel to the vertical axis of the table")

PLANS: tuple[Plan, ...] = (
    # ------------------------------------------------------------------ basketball
    Plan("basketball-01", "basketball", (
        G("grasp the basketball", "the body of the basketball", A_DOWN),
        M("lift the basketball up", S(
            "the center of the body of the basketball", "the center of the rim of the hoop",
            "the center of the body of the basketball is above the center of the rim of the hoop by 10 centimeters")),
        M("move the basketball over the hoop", S(
            "the center of the body of the basketball", "the center of the rim of the hoop",
            "the center of the body of the basketball is directly above the center of the rim of the hoop by 5 centimeters")),
        R("release the basketball"),
    ), intro="The ball sits on the table and the hoop stands behind it, so I pick the ball up, carry it above the rim and let it drop."),
    Plan("basketball-02", "basketball", (
        M("hover above the ball", S(
            GRIPPER, "the center of the ball",
            f"{GRIPPER} is directly above the center of the ball by 0.1 m")),
        G("grasp the ball", "the ball", A_PERP),
        M("raise the ball", S(
            "the center of the ball", "the center of the basket",
            "the center of the ball is above the center of the basket by 0.12 m")),
        M("bring the ball over the basket", S(
            "the center of the ball", "the center of the basket",
            "the center of the ball is directly above the center of the basket by 0.05 m")),
        R("let go of the ball"),
    ), intro="I will first hover over the ball so the gripper comes straight down on it."),
    Plan("basketball-04", "basketball", (
        G("grasp the basketball", "the body of the basketball", A_NORMAL),
        M("lift the basketball", S(
            "the center of the body of the basketball", "the center of the rim of the hoop",
            "the center of the body of the basketball is above the center of the rim of the hoop by ten centimeters")),
        M("move the ball above the hoop",
          S("the center of the body of the basketball", "the center of the rim of the hoop",
            "the center of the body of the basketball is directly above the center of the rim of the hoop by 4 cm"),
          P("the center of the body of the basketball", "the backboard of the hoop",
            "the center of the body of the basketball stays at least 5 cm away from the backboard of the hoop")),
        R("drop the basketball into the hoop"),
    ), outro="The path constraint keeps the ball clear of the backboard while it travels."),
    Plan("basketball-05", "basketball", (
        G("grasp the ball", "the body of the ball", A_DOWN,
          flow=Flow("the ball is grasped", "go to stage 2 if satisfied; go to stage 1 if not satisfied")),
        M("lift", S(
            "the center of the body of the ball", "the center of the ring of the hoop",
            "the center of the body of the ball is above the center of the ring of the hoop by 100 mm")),
        M("align above the hoop", S(
            "the center of the body of the ball", "the center of the ring of the hoop",
            "the center of the body of the ball is directly above the center of the ring of the hoop by 30 to 60 mm")),
        R("release"),
    ), layouts=("compact", "headings", "flows_end", "stage_lines", "fenced", "bold")),
    # ------------------------------------------------------------------ shelf-place
    Plan("shelf-place-01", "shelf-place", (
        G("grasp the blue cube", "the body of the blue cube", A_DOWN),
        M("lift the blue cube", S(
            "the center of the body of the blue cube", "the bottom of the middle stack of the shelf",
            "the center of the body of the blue cube is above the bottom of the middle stack of the shelf by 10 centimeters")),
        M("bring the cube in front of the middle stack",
          S("the center of the body of the blue cube", "the left edge of the middle stack of the shelf",
            "the center of the body of the blue cube is to the right of the left edge of the middle stack of the shelf by 10 centimeters"),
          S("the center of the body of the blue cube", "the bottom of the middle stack of the shelf",
            "the center of the body of the blue cube is above the bottom of the middle stack of the shelf by 7 centimeters"),
          S("the center of the body of the blue cube", "the back of the middle stack of the shelf",
            "the center of the body of the blue cube is behind the back of the middle stack of the shelf by 8 centimeters")),
        M("push the cube into the middle stack",
          S("the center of the body of the blue cube", "the left edge of the middle stack of the shelf",
            "the center of the body of the blue cube is to the right of the left edge of the middle stack of the shelf by 10 centimeters"),
          S("the center of the body of the blue cube", "the bottom of the middle stack of the shelf",
            "the center of the body of the blue cube is above the bottom of the middle stack of the shelf by 7 centimeters"),
          S("the center of the body of the blue cube", "the back of the middle stack of the shelf",
            "the center of the body of the blue cube is in front of the back of the middle stack of the shelf by 7 centimeters")),
        R("release the blue cube"),
    ), intro="The middle stack is open towards the robot, so the cube has to go in from the front, not from above."),
    Plan("shelf-place-02", "shelf-place", (
        M("hover over the block", S(
            GRIPPER, "the center of the block", f"{GRIPPER} is directly above the center of the block by 0.08 m")),
        G("grasp the block", "the block", A_VERTICAL),
        M("raise the block", S(
            "the center of the block", "the bottom of the middle shelf of the shelf",
            "the center of the block is above the bottom of the middle shelf of the shelf by 0.1 m")),
        M("line the block up with the middle shelf",
          S("the center of the block", "the left edge of the middle shelf of the shelf",
            "the center of the block is to the right of the left edge of the middle shelf of the shelf by 0.1 m"),
          S("the center of the block", "the bottom of the middle shelf of the shelf",
            "the center of the block is above the bottom of the middle shelf of the shelf by 0.07 m"),
          S("the center of the block", "the back of the middle shelf of the shelf",
            "the center of the block is behind the back of the middle shelf of the shelf by 0.1 m")),
        M("slide the block onto the middle shelf",
          S("the center of the block", "the left edge of the middle shelf of the shelf",
            "the center of the block is to the right of the left edge of the middle shelf of the shelf by 0.1 m"),
          S("the center of the block", "the bottom of the middle shelf of the shelf",
            "the center of the block is above the bottom of the middle shelf of the shelf by 0.07 m"),
          S("the center of the block", "the back of the middle shelf of the shelf",
            "the center of the block is in front of the back of the middle shelf of the shelf by 0.07 m")),
        R("let go of the block"),
    )),
    Plan("shelf-place-04", "shelf-place", (
        G("pick up the cube", "the body of the blue cube", A_DOWN,
          flow=Flow("the blue cube is grasped", "go to stage 2 if satisfied; retry stage 1 if not satisfied")),
        M("lift the cube to the middle level", S(
            "the center of the body of the blue cube", "the bottom of the middle level of the shelf",
            "the center of the body of the blue cube is above the bottom of the middle level of the shelf by 100 mm")),
        M("move the cube before the middle level",
          S("the center of the body of the blue cube", "the left edge of the middle level of the shelf",
            "the center of the body of the blue cube is to the right of the left edge of the middle level of the shelf by 100 mm"),
          S("the center of the body of the blue cube", "the bottom of the middle level of the shelf",
            "the center of the body of the blue cube is above the bottom of the middle level of the shelf by 70 mm"),
          S("the center of the body of the blue cube", "the back of the middle level of the shelf",
            "the center of the body of the blue cube is behind the back of the middle level of the shelf by 90 mm")),
        M("insert the cube",
          S("the center of the body of the blue cube", "the left edge of the middle level of the shelf",
            "the center of the body of the blue cube is to the right of the left edge of the middle level of the shelf by 100 mm"),
          S("the center of the body of the blue cube", "the bottom of the middle level of the shelf",
            "the center of the body of the blue cube is above the bottom of the middle level of the shelf by 70 mm"),
          S("the center of the body of the blue cube", "the back of the middle level of the shelf",
            "the center of the body of the blue cube is in front of the back of the middle level of the shelf by 70 mm")),
        R("open the gripper"),
        M("move the gripper back", S(GRIPPER, f"{GRIPPER} moves backward by 10 cm")),
    ), outro="After letting go the gripper backs out so it does not knock the cube."),
    Plan("shelf-place-05", "shelf-place", (
        G("grasp the cube", "the cube", A_NORMAL),
        M("lift the cube", S(
            "the center of the cube", "the bottom of the middle stack of the shelf",
            "the center of the cube is above the bottom of the middle stack of the shelf by ten centimeters")),
        M("place the cube in front of the opening",
          S("the center of the cube", "the left edge of the middle stack of the shelf",
            "the center of the cube is to the right of the left edge of the middle stack of the shelf by ten centimeters"),
          S("the center of the cube", "the bottom of the middle stack of the shelf",
            "the center of the cube is above the bottom of the middle stack of the shelf by seven centimeters"),
          S("the center of the cube", "the back of the middle stack of the shelf",
            "the center of the cube is behind the back of the middle stack of the shelf by eight centimeters")),
        M("slide the cube in",
          S("the center of the cube", "the left edge of the middle stack of the shelf",
            "the center of the cube is to the right of the left edge of the middle stack of the shelf by ten centimeters"),
          S("the center of the cube", "the bottom of the middle stack of the shelf",
            "the center of the cube is above the bottom of the middle stack of the shelf by seven centimeters"),
          S("the center of the cube", "the back of the middle stack of the shelf",
            "the center of the cube is in front of the back of the middle stack of the shelf by seven centimeters")),
        R("release the cube"),
    )),
    # ------------------------------------------------------------------ button-press
    Plan("button-press-01", "button-press", (
        G("close the gripper", ""),
        M("move to the ready-to-press position", S(
            GRIPPER, "the center of the button of the red button",
            f"{GRIPPER} is directly behind the center of the button of the red button by 8 cm")),
        M("press the button", S(
            GRIPPER, "the center of the button of the red button",
            f"{GRIPPER} is directly in front of the center of the button of the red button by 10 cm")),
    ), intro="The button faces the robot, so the closed gripper pushes it forward along the table."),
    Plan("button-press-02", "button-press", (
        G("close the gripper", ""),
        M("get ready in front of the button", S(
            GRIPPER, "the center of the red button",
            f"{GRIPPER} is directly behind the center of the red button by 0.08 m")),
        M("push the button", S(GRIPPER, f"{GRIPPER} moves forward by 0.18 m")),
        M("retract the gripper", S(GRIPPER, f"{GRIPPER} returns to its initial position")),
    )),
    Plan("button-press-04", "button-press", (
        G("close the fingers", ""),
        M("move in front of the button", S(
            GRIPPER, "the center of the face of the button",
            f"{GRIPPER} is directly behind the center of the face of the button by 10 cm")),
        M("touch the button", S(
            GRIPPER, "the center of the face of the button",
            f"{GRIPPER} is in contact with the center of the face of the button")),
        M("press the button in", S(GRIPPER, f"{GRIPPER} moves forward by 10 cm"),
          flow=Flow("the button is pressed", "end the task if satisfied; repeat stage 4 if not satisfied")),
    )),
    Plan("button-press-05", "button-press", (
        G("close gripper", ""),
        M("align with the button", S(
            GRIPPER, "the center of the button of the red button",
            f"{GRIPPER} is directly behind the center of the button of the red button by 80 mm")),
        M("press", S(
            GRIPPER, "the center of the button of the red button",
            f"{GRIPPER} is directly in front of the center of the button of the red button by 100 mm")),
    )),
    # ------------------------------------------------------------------ button-press-topdown
    Plan("button-press-topdown-01", "button-press-topdown", (
        G("close the gripper", ""),
        M("move above the button", S(
            GRIPPER, "the center of the button of the red button",
            f"{GRIPPER} is directly above the center of the button of the red button by 6 cm")),
        M("press the button down", S(
            GRIPPER, "the center of the button of the red button",
            f"{GRIPPER} is directly below the center of the button of the red button by 10 cm")),
    )),
    Plan("button-press-topdown-02", "button-press-topdown", (
        G("close the gripper", ""),
        M("go above the red button", S(
            GRIPPER, "the top of the red button",
            f"{GRIPPER} is directly above the top of the red button by 0.06 m")),
        M("push down", S(GRIPPER, f"{GRIPPER} moves down by 0.16 m")),
    ), intro="Pressing from the top only needs a closed gripper and a straight push down."),
    Plan("button-press-topdown-04", "button-press-topdown", (
        G("close the gripper", ""),
        M("position the gripper over the button", S(
            GRIPPER, "the center of the button of the red button",
            f"{GRIPPER} is directly above the center of the button of the red button by ten centimeters")),
        M("press down on the button", S(
            GRIPPER, "the center of the button of the red button",
            f"{GRIPPER} is directly below the center of the button of the red button by twelve centimeters")),
        M("return to the start", S(GRIPPER, f"{GRIPPER} returns to its initial position")),
    )),
    Plan("button-press-topdown-05", "button-press-topdown", (
        G("close the gripper", ""),
        M("hover over the button",
          S(GRIPPER, "the center of the red button",
            f"{GRIPPER} is at a height of 6 cm above the center of the red button"),
          S(GRIPPER, "the center of the red button", f"{GRIPPER} is aligned with the center of the red button")),
        M("press the button", S(
            GRIPPER, "the center of the red button",
            f"{GRIPPER} is directly below the center of the red button by 10 cm"),
          flow=Flow("the red button is pressed", "end task if satisfied; go to stage 2 if not satisfied")),
    )),
    # ------------------------------------------------------------------ handle-press
    Plan("handle-press-01", "handle-press", (
        M("move above the handle", S(
            GRIPPER, "the center of the grip of the red handle",
            f"{GRIPPER} is directly above the center of the grip of the red handle by 6 cm")),
        M("press the handle down", S(
            GRIPPER, "the center of the grip of the red handle",
            f"{GRIPPER} is directly below the center of the grip of the red handle by 12 cm")),
    )),
    Plan("handle-press-02", "handle-press", (
        G("close the gripper", ""),
        M("go over the end of the handle", S(
            GRIPPER, "the center of the end of the red handle",
            f"{GRIPPER} is directly above the center of the end of the red handle by 0.06 m")),
        M("push the handle down", S(GRIPPER, f"{GRIPPER} moves down by 0.18 m")),
    ), intro="A closed gripper gives a flat fist to push the lever with."),
    Plan("handle-press-04", "handle-press", (
        M("approach the handle from above", S(
            GRIPPER, "the center of the grip of the red handle",
            f"{GRIPPER} is directly above the center of the grip of the red handle by 80 mm")),
        M("press it down", S(
            GRIPPER, "the center of the grip of the red handle",
            f"{GRIPPER} is directly below the center of the grip of the red handle by 130 mm")),
        M("go back", S(GRIPPER, f"{GRIPPER} returns to its initial position")),
    )),
    Plan("handle-press-05", "handle-press", (
        M("hover above the grip", S(
            GRIPPER, "the center of the grip of the handle",
            f"{GRIPPER} is directly above the center of the grip of the handle by 5 to 8 cm")),
        M("push the grip down", S(
            GRIPPER, "the center of the grip of the handle",
            f"{GRIPPER} is directly below the center of the grip of the handle by 0.12 m"),
          flow=Flow("the handle is pressed down", "end the task if satisfied; retry stage 2 if not satisfied")),
    )),
    # ------------------------------------------------------------------ door-close
    Plan("door-close-01", "door-close", (
        G("close the gripper", ""),
        M("move beside the outer face of the door", S(
            GRIPPER, "the center of the door of the door",
            f"{GRIPPER} is directly to the left of the center of the door of the door by 6 cm")),
        M("swing the door closed around its hinge",
          S(GRIPPER, "the center of the hinge of the door",
            f"{GRIPPER} orbits the center of the hinge of the door by 90 degrees"),
          P(GRIPPER, "the center of the hinge of the door",
            f"the distance between {GRIPPER} and the center of the hinge of the door remains unchanged")),
    )),
    Plan("door-close-02", "door-close", (
        G("make a fist", ""),
        M("go to the outside of the panel", S(
            GRIPPER, "the center of the panel of the door",
            f"{GRIPPER} is directly to the left of the center of the panel of the door by 0.06 m")),
        M("push the panel shut",
          S(GRIPPER, "the center of the hinge of the door",
            f"{GRIPPER} orbits the center of the hinge of the door by 90 degrees"),
          P(GRIPPER, "the center of the hinge of the door",
            f"the distance between {GRIPPER} and the center of the hinge of the door remains the same")),
    ), intro="The door is open towards the left; pushing its outer face around the hinge closes it."),
    Plan("door-close-04", "door-close", (
        G("close the gripper", ""),
        M("get to the left of the door", S(
            GRIPPER, "the center of the door of the door",
            f"{GRIPPER} is directly to the left of the center of the door of the door by 7 cm")),
        M("rotate the door shut",
          S(GRIPPER, "the center of the hinge of the door",
            f"{GRIPPER} orbits the center of the hinge of the door by 95 degrees"),
          P(GRIPPER, "the center of the hinge of the door",
            f"the distance between {GRIPPER} and the center of the hinge of the door remains unchanged")),
    )),
    Plan("door-close-05", "door-close", (
        G("close the gripper", "", flow=Flow("go to stage 2 after closing the gripper")),
        M("move next to the door", S(
            GRIPPER, "the center of the door of the door",
            f"{GRIPPER} is directly to the left of the center of the door of the door by 6 centimeters")),
        M("close the door",
          S(GRIPPER, "the center of the hinge of the door",
            f"{GRIPPER} orbits the center of the hinge of the door by ninety degrees"),
          P(GRIPPER, "the center of the hinge of the door",
            f"the distance between {GRIPPER} and the center of the hinge of the door remains unchanged"),
          flow=Flow("the door is closed", "end the task if satisfied; repeat stage 3 if not satisfied")),
    )),
    # ------------------------------------------------------------------ door-open
    Plan("door-open-01", "door-open", (
        G("close the gripper", ""),
        M("move above the bar of the handle", S(
            GRIPPER, "the back of the handle of the door",
            f"{GRIPPER} is directly above the back of the handle of the door by 12 cm")),
        M("move over the gap between the bar and the door", S(GRIPPER, f"{GRIPPER} moves forward by 9 cm")),
        M("lower the gripper into the handle", S(GRIPPER, f"{GRIPPER} moves down by 12 cm")),
        M("swing the door open around its hinge",
          S(GRIPPER, "the center of the hinge of the door",
            f"{GRIPPER} orbits the center of the hinge of the door by 100 degrees clockwise"),
          P(GRIPPER, "the center of the hinge of the door",
            f"the distance between {GRIPPER} and the center of the hinge of the door remains unchanged")),
    ), intro="The handle is a bar standing off the door; I hook the closed fingers behind it and pull the door around its hinge."),
    Plan("door-open-02", "door-open", (
        G("close the fingers", ""),
        M("hover over the door handle", S(
            GRIPPER, "the back of the door handle of the door",
            f"{GRIPPER} is directly above the back of the door handle of the door by 0.12 m")),
        M("move past the handle bar", S(GRIPPER, f"{GRIPPER} moves forward by 0.09 m")),
        M("drop into the handle", S(GRIPPER, f"{GRIPPER} moves down by 0.12 m")),
        M("pull the door open",
          S(GRIPPER, "the center of the hinge of the door",
            f"{GRIPPER} orbits the center of the hinge of the door by 100 degrees clockwise"),
          P(GRIPPER, "the center of the hinge of the door",
            f"the distance between {GRIPPER} and the center of the hinge of the door remains unchanged")),
    )),
    Plan("door-open-04", "door-open", (
        G("close the gripper", ""),
        M("go above the handle", S(
            GRIPPER, "the back of the handle of the door",
            f"{GRIPPER} is directly above the back of the handle of the door by 10 cm")),
        M("move over the gap", S(GRIPPER, f"{GRIPPER} moves forward by 8 cm")),
        M("go down behind the bar", S(GRIPPER, f"{GRIPPER} moves down by 11 cm")),
        M("open the door",
          S(GRIPPER, "the center of the hinge of the door",
            f"{GRIPPER} orbits the center of the hinge of the door by 100 degrees clockwise"),
          P(GRIPPER, "the center of the hinge of the door",
            f"the distance between {GRIPPER} and the center of the hinge of the door remains unchanged")),
    )),
    Plan("door-open-05", "door-open", (
        G("close the gripper", ""),
        M("position above the handle", S(
            GRIPPER, "the back of the handle of the door",
            f"{GRIPPER} is directly above the back of the handle of the door by 120 mm")),
        M("shift forward over the gap", S(GRIPPER, f"{GRIPPER} moves forward by 90 mm")),
        M("lower into the handle", S(GRIPPER, f"{GRIPPER} moves down by 120 mm")),
        M("swing the door",
          S(GRIPPER, "the center of the hinge of the door",
            f"{GRIPPER} orbits the center of the hinge of the door by 110 degrees clockwise"),
          P(GRIPPER, "the center of the hinge of the door",
            f"the distance between {GRIPPER} and the center of the hinge of the door remains unchanged"),
          flow=Flow("the door is open", "end the task if satisfied; repeat stage 5 if not satisfied")),
    )),
    # ------------------------------------------------------------------ faucet-open
    Plan("faucet-open-01", "faucet-open", (
        G("close the gripper", ""),
        M("move above the left of the handle", S(
            GRIPPER, "the left end of the handle of the faucet",
            f"{GRIPPER} is directly above the left end of the handle of the faucet by 8 cm")),
        M("get beside the handle", S(
            GRIPPER, "the center of the handle of the faucet",
            f"{GRIPPER} is directly to the left of the center of the handle of the faucet by 4 cm")),
        M("turn the handle around the faucet",
          S(GRIPPER, "the center of the base of the faucet",
            f"{GRIPPER} orbits the center of the base of the faucet by 110 degrees"),
          P(GRIPPER, "the center of the base of the faucet",
            f"the distance between {GRIPPER} and the center of the base of the faucet remains unchanged")),
    )),
    Plan("faucet-open-02", "faucet-open", (
        G("close the gripper", ""),
        M("hover over the left end of the lever", S(
            GRIPPER, "the left end of the lever of the faucet",
            f"{GRIPPER} is directly above the left end of the lever of the faucet by 0.08 m")),
        M("come down beside the lever", S(
            GRIPPER, "the center of the lever of the faucet",
            f"{GRIPPER} is directly to the left of the center of the lever of the faucet by 0.04 m")),
        M("push the lever to the right",
          S(GRIPPER, "the center of the base of the faucet",
            f"{GRIPPER} orbits the center of the base of the faucet by 110 degrees"),
          P(GRIPPER, "the center of the base of the faucet",
            f"the distance between {GRIPPER} and the center of the base of the faucet remains unchanged")),
    ), intro="Turning the faucet on means sweeping its lever to the right around the faucet body."),
    Plan("faucet-open-04", "faucet-open", (
        G("close the gripper", ""),
        M("move over the left side of the handle", S(
            GRIPPER, "the left end of the handle of the tap",
            f"{GRIPPER} is directly above the left end of the handle of the tap by 8 cm")),
        M("lower next to the handle", S(
            GRIPPER, "the center of the handle of the tap",
            f"{GRIPPER} is directly to the left of the center of the handle of the tap by 4 cm")),
        M("rotate the handle",
          S(GRIPPER, "the center of the base of the tap",
            f"{GRIPPER} orbits the center of the base of the tap by 110 degrees"),
          P(GRIPPER, "the center of the base of the tap",
            f"the distance between {GRIPPER} and the center of the base of the tap remains unchanged")),
    )),
    Plan("faucet-open-05", "faucet-open", (
        G("close the gripper", "", flow=Flow("the gripper is closed", "go to stage 2 if satisfied; go to stage 1 if not satisfied")),
        M("go above the handle's left end", S(
            GRIPPER, "the left end of the handle of the faucet",
            f"{GRIPPER} is directly above the left end of the handle of the faucet by 80 mm")),
        M("go to the left of the handle", S(
            GRIPPER, "the center of the handle of the faucet",
            f"{GRIPPER} is directly to the left of the center of the handle of the faucet by 40 mm")),
        M("sweep the handle to the right",
          S(GRIPPER, "the center of the base of the faucet",
            f"{GRIPPER} orbits the center of the base of the faucet by 100 degrees"),
          P(GRIPPER, "the center of the base of the faucet",
            f"the distance between {GRIPPER} and the center of the base of the faucet remains the same")),
    )),
    # ------------------------------------------------------------------ faucet-close
    Plan("faucet-close-01", "faucet-close", (
        G("close the gripper", ""),
        M("move above the right of the handle", S(
            GRIPPER, "the right end of the handle of the faucet",
            f"{GRIPPER} is directly above the right end of the handle of the faucet by 8 cm")),
        M("get beside the handle", S(
            GRIPPER, "the center of the handle of the faucet",
            f"{GRIPPER} is directly to the right of the center of the handle of the faucet by 4 cm")),
        M("turn the handle around the faucet",
          S(GRIPPER, "the center of the base of the faucet",
            f"{GRIPPER} orbits the center of the base of the faucet by 110 degrees clockwise"),
          P(GRIPPER, "the center of the base of the faucet",
            f"the distance between {GRIPPER} and the center of the base of the faucet remains unchanged")),
    )),
    Plan("faucet-close-02", "faucet-close", (
        G("close the gripper", ""),
        M("hover over the right end of the lever", S(
            GRIPPER, "the right end of the lever of the faucet",
            f"{GRIPPER} is directly above the right end of the lever of the faucet by 0.08 m")),
        M("drop beside the lever", S(
            GRIPPER, "the center of the lever of the faucet",
            f"{GRIPPER} is directly to the right of the center of the lever of the faucet by 0.04 m")),
        M("sweep the lever to the left",
          S(GRIPPER, "the center of the base of the faucet",
            f"{GRIPPER} orbits the center of the base of the faucet by 110 degrees clockwise"),
          P(GRIPPER, "the center of the base of the faucet",
            f"the distance between {GRIPPER} and the center of the base of the faucet remains unchanged")),
    )),
    Plan("faucet-close-04", "faucet-close", (
        G("close the gripper", ""),
        M("move over the right side of the handle", S(
            GRIPPER, "the right end of the handle of the tap",
            f"{GRIPPER} is directly above the right end of the handle of the tap by 8 cm")),
        M("lower next to the handle", S(
            GRIPPER, "the center of the handle of the tap",
            f"{GRIPPER} is directly to the right of the center of the handle of the tap by 4 cm")),
        M("rotate the handle back",
          S(GRIPPER, "the center of the base of the tap",
            f"{GRIPPER} orbits the center of the base of the tap by 110 degrees clockwise"),
          P(GRIPPER, "the center of the base of the tap",
            f"the distance between {GRIPPER} and the center of the base of the tap remains unchanged")),
    ), intro="Closing is the mirror image of opening: start on the right of the lever and sweep it left."),
    Plan("faucet-close-05", "faucet-close", (
        G("close the gripper", ""),
        M("above the right end", S(
            GRIPPER, "the right end of the handle of the faucet",
            f"{GRIPPER} is directly above the right end of the handle of the faucet by 80 mm")),
        M("right of the handle", S(
            GRIPPER, "the center of the handle of the faucet",
            f"{GRIPPER} is directly to the right of the center of the handle of the faucet by 40 mm")),
        M("turn it off",
          S(GRIPPER, "the center of the base of the faucet",
            f"{GRIPPER} orbits the center of the base of the faucet by 100 degrees clockwise"),
          P(GRIPPER, "the center of the base of the faucet",
            f"the distance between {GRIPPER} and the center of the base of the faucet stays unchanged"),
          flow=Flow("the faucet is closed", "end the task if satisfied; repeat stage 4 if not satisfied")),
    )),
    # ------------------------------------------------------------------ hammer
    Plan("hammer-01", "hammer", (
        G("grasp the handle of the hammer", "the handle of the hammer", A_DOWN),
        M("lift the hammer vertically", S(
            "the center of the head of the hammer", "the center of the head of the nail",
            "the center of the head of the hammer is above the center of the head of the nail by 2 cm")),
        M("hold the hammer head in front of the nail", S(
            "the center of the head of the hammer", "the center of the head of the nail",
            "the center of the head of the hammer is directly behind the center of the head of the nail by 10 cm")),
        M("strike the nail", S(
            "the center of the head of the hammer", "the center of the head of the nail",
            "the center of the head of the hammer is directly in front of the center of the head of the nail by 2 cm")),
    )),
    Plan("hammer-02", "hammer", (
        G("pick up the hammer by its grip", "the grip of the hammer", A_PERP),
        M("raise the hammer", S(
            "the center of the striking face of the hammer", "the center of the head of the nail",
            "the center of the striking face of the hammer is above the center of the head of the nail by 0.02 m")),
        M("wind up behind the nail", S(
            "the center of the striking face of the hammer", "the center of the head of the nail",
            "the center of the striking face of the hammer is directly behind the center of the head of the nail by 0.1 m")),
        M("hit the nail", S(
            "the center of the striking face of the hammer", "the center of the head of the nail",
            "the center of the striking face of the hammer is directly in front of the center of the head of the nail by 0.02 m")),
    ), intro="The nail sticks out of the block towards the robot, so the hammer swings forward into it."),
    Plan("hammer-04", "hammer", (
        G("grasp the hammer", "the handle of the hammer", A_DOWN),
        M("lift the hammer off the table", S(
            "the center of the head of the hammer",
            "the center of the head of the hammer is above its initial position by 10 cm")),
        M("bring the head to the height of the nail", S(
            "the center of the head of the hammer", "the center of the head of the nail",
            "the center of the head of the hammer is above the center of the head of the nail by 2 cm")),
        M("line up behind the nail", S(
            "the center of the head of the hammer", "the center of the head of the nail",
            "the center of the head of the hammer is directly behind the center of the head of the nail by 10 cm")),
        M("drive the nail in", S(
            "the center of the head of the hammer", "the center of the head of the nail",
            "the center of the head of the hammer is directly in front of the center of the head of the nail by 2 cm")),
    )),
    Plan("hammer-05", "hammer", (
        G("grasp the hammer handle", "the handle of the hammer", A_NORMAL,
          flow=Flow("the hammer is grasped", "go to stage 2 if satisfied; retry stage 1 if not satisfied")),
        M("lift the hammer", S(
            "the center of the head of the hammer", "the center of the head of the nail",
            "the center of the head of the hammer is above the center of the head of the nail by 20 mm")),
        M("move behind the nail", S(
            "the center of the head of the hammer", "the center of the head of the nail",
            "the center of the head of the hammer is directly behind the center of the head of the nail by 100 mm")),
        M("swing forward", S(
            "the center of the head of the hammer",
            "the center of the head of the hammer moves forward by 12 cm")),
    )),
    # ------------------------------------------------------------------ assembly
    Plan("assembly-01", "assembly", (
        G("grasp the green handle of the round ring", "the handle of the round ring", A_DOWN),
        M("lift the round ring vertically", S(
            "the center of the ring of the round ring", "the top of the stick of the red stick",
            "the center of the ring of the round ring is above the top of the stick of the red stick by 8 cm")),
        M("align the hole of the ring with the red stick", S(
            "the center of the ring of the round ring", "the top of the stick of the red stick",
            "the center of the ring of the round ring is directly above the top of the stick of the red stick by 5 cm")),
        M("put the ring down around the red stick", S(
            "the center of the ring of the round ring", "the top of the stick of the red stick",
            "the center of the ring of the round ring is directly below the top of the stick of the red stick by 6 cm")),
        R("release the round ring"),
    )),
    Plan("assembly-02", "assembly", (
        G("grasp the ring by its handle", "the green handle of the ring", A_VERTICAL),
        M("lift the ring", S(
            "the center of the hole of the ring", "the top end of the red stick",
            "the center of the hole of the ring is above the top end of the red stick by 0.08 m")),
        M("hold the ring over the stick", S(
            "the center of the hole of the ring", "the top end of the red stick",
            "the center of the hole of the ring is directly above the top end of the red stick by 0.05 m")),
        M("slide the ring down the stick", S(
            "the center of the hole of the ring", "the top end of the red stick",
            "the center of the hole of the ring is directly below the top end of the red stick by 0.06 m")),
        R("let go of the ring"),
    ), intro="The ring has a handle sticking out; gripping the handle leaves the hole free to go over the stick."),
    Plan("assembly-04", "assembly", (
        G("grasp the handle of the ring", "the handle of the round ring", A_DOWN),
        M("raise the ring", S(
            "the center of the ring of the round ring", "the top of the stick of the red stick",
            "the center of the ring of the round ring is above the top of the stick of the red stick by 10 cm")),
        M("align the ring with the stick",
          S("the center of the ring of the round ring", "the top of the stick of the red stick",
            "the center of the ring of the round ring is aligned with the top of the stick of the red stick"),
          S("the center of the ring of the round ring", "the top of the stick of the red stick",
            "the center of the ring of the round ring is above the top of the stick of the red stick by 4 cm")),
        M("lower the ring onto the stick", S(
            "the center of the ring of the round ring", "the top of the stick of the red stick",
            "the center of the ring of the round ring is directly below the top of the stick of the red stick by 6 cm")),
        R("release the ring"),
    )),
    Plan("assembly-05", "assembly", (
        G("grasp the round ring", "the handle of the round ring", A_NORMAL,
          flow=Flow("the round ring is grasped", "go to stage 2 if satisfied; go to stage 1 if not satisfied")),
        M("lift it", S(
            "the center of the ring of the round ring", "the top of the stick of the red stick",
            "the center of the ring of the round ring is above the top of the stick of the red stick by eight centimeters")),
        M("move it over the stick", S(
            "the center of the ring of the round ring", "the top of the stick of the red stick",
            "the center of the ring of the round ring is directly above the top of the stick of the red stick by five centimeters")),
        M("put it around the stick", S(
            "the center of the ring of the round ring", "the top of the stick of the red stick",
            "the center of the ring of the round ring is directly below the top of the stick of the red stick by six centimeters")),
        R("open the gripper"),
    )),
)
