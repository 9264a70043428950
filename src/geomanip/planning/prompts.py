"""Assembling the planner's chat messages from the prompt files in ``planning/prompts/``.

The prompt texts follow the paper's structure (appendix A) in our own words:

=====================  =========================================================
file                   role
=====================  =========================================================
``plan_rules.md``      scheme: stages, tuple format, sub-goal vs path, flow, grasp
``plan_examples.md``   worked example programs
``plan_json.md``       the JSON answer format (structured output), with ``{{schema}}``
``plan_query.md``      the task, with ``{{task}}``
``code_rules.md``      cost-code scheme, with ``{{task}}`` and ``{{program}}``
``code_knowledge.md``  geometric knowledge for cost code
``mask_select.md``     mask-selection scheme (``{{count}}``, ``{{object}}``, ``{{part}}``)
``mask_process.md``    mask-processing scheme (``segment_object``)
``mask_knowledge.md``  knowledge for mask selection and processing
=====================  =========================================================

Templates mark their slots as ``{{name}}``; :func:`render` fills them and refuses a template
with a slot left empty or a value with no slot, so a prompt never goes out half filled.
"""

from __future__ import annotations

import functools
import json
import re
from collections.abc import Sequence
from importlib import resources
from typing import Any

import numpy as np
from numpy.typing import NDArray

from geomanip.errors import ConfigError
from geomanip.llm.client import Message
from geomanip.llm.images import image_part, text_part, tint_mask, video_parts

PROMPT_NAMES: tuple[str, ...] = (
    "plan_rules",
    "plan_examples",
    "plan_json",
    "plan_query",
    "code_rules",
    "code_knowledge",
    "code_request",
    "mask_select",
    "mask_process",
    "mask_knowledge",
)
"""Every prompt file, without the ``.md`` suffix."""

_SLOT = re.compile(r"\{\{([a-z_]+)\}\}")


@functools.cache
def load_prompt(name: str) -> str:
    """The text of prompt file ``name`` (one of :data:`PROMPT_NAMES`)."""
    if name not in PROMPT_NAMES:
        raise ConfigError(f"no prompt named {name!r}; valid names are {', '.join(PROMPT_NAMES)}")
    return (resources.files("geomanip.planning") / "prompts" / f"{name}.md").read_text("utf-8")


def slots(template: str) -> set[str]:
    """The ``{{name}}`` slots of a template."""
    return set(_SLOT.findall(template))


def render(template: str, **values: str) -> str:
    """Fill every ``{{name}}`` slot of ``template`` with ``values[name]``.

    Raises:
        ConfigError: a slot has no value, or a value has no slot (both are named).
    """
    wanted = slots(template)
    missing = sorted(wanted - set(values))
    extra = sorted(set(values) - wanted)
    if missing or extra:
        raise ConfigError(
            f"prompt template slots {sorted(wanted)} do not match the values given"
            f" (missing: {missing or 'none'}; unused: {extra or 'none'})"
        )
    return _SLOT.sub(lambda m: values[m.group(1)], template)


def _user(text: str, images: Sequence[NDArray[Any]] = (), video: Any = None,
          video_frames: int = 8) -> Message:
    if not images and video is None:
        return {"role": "user", "content": text}
    content: list[dict[str, Any]] = [text_part(text)]
    content.extend(image_part(im) for im in images)
    if video is not None:
        content.extend(video_parts(video, video_frames))
    return {"role": "user", "content": content}


def planner_system_prompt(structured: bool = False, schema: dict[str, Any] | None = None) -> str:
    """Rules and worked examples; with ``structured``, the JSON answer format too."""
    parts = [load_prompt("plan_rules"), load_prompt("plan_examples")]
    if structured:
        if schema is None:
            raise ConfigError("structured output needs the program JSON schema (schema=None)")
        parts.append(render(load_prompt("plan_json"), schema=json.dumps(schema, indent=1)))
    return "\n\n".join(p.strip() for p in parts) + "\n"


def planner_messages(
    task: str,
    image: NDArray[Any] | None = None,
    *,
    video: Any = None,
    video_frames: int = 8,
    structured: bool = False,
    schema: dict[str, Any] | None = None,
) -> list[Message]:
    """The conversation that asks for a constraint program.

    Args:
        task: the task in words.
        image: the current scene, RGB (H, W, 3) uint8, or None.
        video: frames (T, H, W, 3), a list of frames, or a video file; sampled evenly.
        video_frames: how many frames of the video to send.
        structured: ask for the JSON form (needs ``schema``).
        schema: the program JSON schema.
    """
    if not task.strip():
        raise ConfigError("the task text is empty; say what the robot should do")
    query = render(load_prompt("plan_query"), task=task.strip())
    images = [image] if image is not None else []
    return [
        {"role": "system", "content": planner_system_prompt(structured, schema)},
        _user(query, images, video, video_frames),
    ]


def cost_code_messages(
    task: str, program_text: str, image: NDArray[Any] | None = None
) -> list[Message]:
    """The conversation that asks for Python cost functions of a program (code mode)."""
    rules = render(load_prompt("code_rules"), task=task.strip(), program=program_text.strip())
    system = load_prompt("code_knowledge").strip() + "\n"
    return [
        {"role": "system", "content": system},
        _user(rules, [image] if image is not None else []),
    ]


def mask_selection_messages(
    part: str,
    obj: str,
    image: NDArray[Any],
    masks: Sequence[NDArray[np.bool_]],
) -> list[Message]:
    """The conversation that asks which candidate mask shows ``part`` of ``obj``.

    Each candidate ``i`` goes as a pair: the scene with the mask tinted red, then the
    mask in white on black, labelled "image i".
    """
    if not masks:
        raise ConfigError("mask selection needs at least one candidate mask")
    text = render(load_prompt("mask_select"), count=str(len(masks)), object=f"the {obj}",
                  part=f"the {part} of the {obj}")
    knowledge = load_prompt("mask_knowledge").strip()
    content: list[dict[str, Any]] = [text_part(text + "\n\n" + knowledge)]
    for i, mask in enumerate(masks):
        content.append(text_part(f"image {i}:"))
        content.append(image_part(tint_mask(image, mask)))
        content.append(image_part(np.asarray(mask, dtype=bool)))
    return [{"role": "user", "content": content}]


def mask_code_messages(
    part: str, obj: str, index: int, geometry: str, mask: NDArray[np.bool_] | None = None
) -> list[Message]:
    """The conversation that asks for ``segment_object(mask)`` cutting the part out."""
    text = render(load_prompt("mask_process"), index=str(index), object=f"the {obj}",
                  part=f"the {part} of the {obj}", geometry=geometry or "area")
    knowledge = load_prompt("mask_knowledge").strip()
    masks = [np.asarray(mask, dtype=bool)] if mask is not None else []
    return [
        {"role": "system", "content": knowledge + "\n"},
        _user(text, masks),
    ]
