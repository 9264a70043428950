"""Programs and scripted model answers the agent's tests share (ours, written for the tests):
the basketball library program and its variants, a long-horizon program with a loop, and a
constraint the typed compiler cannot read with the cost code a model would write for it."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BASKETBALL = (ROOT / "programs" / "metaworld" / "basketball.txt").read_text()
"""The library's basketball program (stage 3: the ball 5 cm directly above the rim)."""

BY_5 = "directly above the center of the rim of the hoop by 5 cm"
BY_20 = BASKETBALL.replace(BY_5, BY_5.replace("5 cm", "20 cm"))
BY_10 = BASKETBALL.replace(BY_5, BY_5.replace("5 cm", "10 cm"))
OUT_OF_REACH = BASKETBALL.replace(BY_5, BY_5.replace("5 cm", "120 cm"))

LONG_COMMAND = ("Pick up the basketball. Raise it and lower it twice. "
                "Then put it into the hoop.")
LONG_PROGRAM = """- "pick up the basketball, raise and lower it twice, then put it into the hoop":
  - "grasp the basketball" stage: (stage 1)
    - <"grasp", "the body of the basketball">
  - "raise the basketball" stage: (stage 2)
    - <"sub-goal constraints", "the center of the body of the basketball", "the center of the body of the basketball is above its initial position by 12 cm">
  - "lower the basketball" stage: (stage 3)
    - <"sub-goal constraints", "the center of the body of the basketball", "the center of the body of the basketball is below its initial position by 6 cm">
    - <"flow constraints", "repeat stages 2 to 3 for 2 times">
  - "move the basketball over the hoop" stage: (stage 4)
    - <"sub-goal constraints", "the center of the body of the basketball", "the center of the rim of the hoop", "the center of the body of the basketball is directly above the center of the rim of the hoop by 5 cm">
  - "release the basketball" stage: (stage 5)
    - <"release">
"""
"""Five stages for :data:`LONG_COMMAND`, stages 2–3 repeated twice."""

TYPED = ("the center of the body of the basketball is directly above the center of the rim of "
         "the hoop by 5 cm")
UNREAD = ("the center of the body of the basketball sits on the vertical line through the "
          "center of the rim of the hoop, 5 cm higher")
"""Stage 3's goal in words no typed relation reads (a code mode writes it as cost code)."""
CODE_PROGRAM = BASKETBALL.replace(TYPED, UNREAD)
COST_CODE = '''The ball on the hoop's vertical axis, 5 cm higher.

```python
def stage_3_subgoal_constraint1():
    ball = get_point_cloud("the body of the basketball", -1).mean(axis=0)
    rim = get_point_cloud("the rim of the hoop", -1).mean(axis=0)
    return float(np.linalg.norm(ball[:2] - rim[:2]) + abs(ball[2] - rim[2] - 0.05))
```
'''
"""The cost code a model answers for :data:`UNREAD`."""
