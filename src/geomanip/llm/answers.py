"""Reading the parts of a model's answer that are not constraint programs.

* :func:`extract_code` pulls Python source out of an answer (fenced blocks, or the whole
  answer when it is bare code) and checks that it parses and defines the functions asked for.
  It only *reads* the code (``ast.parse``); running it is the sandbox's job.
* :func:`parse_mask_choice` reads the mask-selection answer ``image <i>, <geometry>``.

Each failure is an :class:`~geomanip.errors.LLMError` worded for the model, so the repair
loop can send it back.
"""

from __future__ import annotations

import ast
import re
from collections.abc import Iterable
from dataclasses import dataclass

from geomanip.errors import LLMError

_FENCE = re.compile(r"```[ \t]*([A-Za-z0-9_+-]*)[^\n]*\n(.*?)(?:```|\Z)", re.DOTALL)
_CHOICE = re.compile(r"\bimage\s*(?:#|no\.?|number)?\s*(\d+)\b", re.IGNORECASE)


def code_blocks(text: str) -> list[tuple[str, str]]:
    """The fenced code blocks of a Markdown answer as (language, body) pairs, in order."""
    return [(m.group(1).lower(), m.group(2)) for m in _FENCE.finditer(text)]


@dataclass(frozen=True)
class ExtractedCode:
    """Python source from an answer.

    Attributes:
        source: the code, fenced blocks joined by blank lines.
        functions: names of the top-level functions it defines, in order.
        assignments: names assigned at top level (e.g. ``object_to_segment``).
    """

    source: str
    functions: tuple[str, ...]
    assignments: tuple[str, ...]


def extract_code(
    text: str,
    required: Iterable[str] = (),
    required_pattern: str | None = None,
) -> ExtractedCode:
    """The Python code in an answer.

    Fenced blocks tagged ``python``/``py`` (or untagged) are joined in order; an answer
    with no fences is taken as code entire.

    Args:
        text: the answer.
        required: function names that must be defined, e.g. ``("segment_object",)``.
        required_pattern: a regular expression at least one defined function must match,
            e.g. ``r"stage_\\d+_(subgoal|path)_constraint\\d+"``.

    Raises:
        LLMError: no code, a syntax error (with its line), or a required function missing.
    """
    blocks = [body for lang, body in code_blocks(text) if lang in ("", "python", "py", "python3")]
    source = "\n\n".join(b.strip("\n") for b in blocks) if blocks else text.strip()
    if not source.strip():
        raise LLMError("the answer holds no Python code; put the code in a ```python block")
    try:
        tree = ast.parse(source)
    except SyntaxError as exc:
        raise LLMError(
            f"the Python code does not parse: {exc.msg} at line {exc.lineno}"
            f" of the code: {(exc.text or '').strip()!r}"
        ) from None
    functions = tuple(n.name for n in tree.body if isinstance(n, ast.FunctionDef))
    assigned: list[str] = []
    for node in tree.body:
        if isinstance(node, ast.Assign):
            assigned.extend(t.id for t in node.targets if isinstance(t, ast.Name))
    missing = [name for name in required if name not in functions]
    if missing:
        have = ", ".join(functions) or "none"
        raise LLMError(
            f"the code must define {', '.join(f'{m}()' for m in missing)}; it defines: {have}"
        )
    if required_pattern is not None and not any(re.fullmatch(required_pattern, f) for f in functions):
        have = ", ".join(functions) or "none"
        raise LLMError(
            f"the code defines no function named like {required_pattern}; it defines: {have}"
        )
    return ExtractedCode(source=source + "\n", functions=functions, assignments=tuple(assigned))


@dataclass(frozen=True)
class MaskChoice:
    """The mask-selection answer.

    Attributes:
        index: 0-based index of the chosen image/mask pair.
        geometry: the geometry the model named after the index (e.g. ``"left edge"``), in
            lower case without a trailing full stop; ``""`` when it named none.
    """

    index: int
    geometry: str


def parse_mask_choice(text: str, n_candidates: int | None = None) -> MaskChoice:
    """Read ``image <i>, <geometry>`` from the last line of the answer that has it.

    Args:
        text: the answer; reasoning may precede the final line.
        n_candidates: how many pairs were shown; the index must be below it.

    Raises:
        LLMError: no ``image <i>`` found, or ``i`` out of range (the message gives the range).
    """
    for line in reversed([ln.strip() for ln in text.strip().splitlines() if ln.strip()]):
        clean = line.strip("*`_> -").strip()
        found = list(_CHOICE.finditer(clean))
        if not found:
            continue
        m = found[-1]  # the last "image i" on the line is the answer
        index = int(m.group(1))
        geometry = clean[m.end():].strip(" \t,:;-–()[]*`_.\"'").lower()
        geometry = re.sub(r"\s+", " ", geometry)
        geometry = re.sub(r"^(the|a|an) ", "", geometry)
        if n_candidates is not None and not 0 <= index < n_candidates:
            raise LLMError(
                f"image {index} does not exist; answer with one of image 0 .. image"
                f" {n_candidates - 1}"
            )
        return MaskChoice(index=index, geometry=geometry)
    raise LLMError(
        "the answer does not end with a line 'image <i>, <geometry>'"
        " (for example 'image 2, left edge')"
    )
