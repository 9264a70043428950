"""Reading code and mask choices out of answers."""

from __future__ import annotations

import pytest

from geomanip.errors import LLMError
from geomanip.llm.answers import code_blocks, extract_code, parse_mask_choice


@pytest.mark.parametrize(
    ("text", "index", "geometry"),
    [
        ("image 2, left edge", 2, "left edge"),
        ("Image 0: the red part is the handle.\nImage 1: the lid.\nimage 1, area", 1, "area"),
        ("Comparing image 0 and image 3, the answer is image 3, the top edge.", 3, "top edge"),
        ("**image 4, center**", 4, "center"),
        ("image 5", 5, ""),
        ("Answer: image 2 (right edge)\n", 2, "right edge"),
        ("image 1, Tip Point.\n\n", 1, "tip point"),
    ],
)
def test_mask_choice(text: str, index: int, geometry: str) -> None:
    choice = parse_mask_choice(text, n_candidates=6)
    assert (choice.index, choice.geometry) == (index, geometry)


def test_mask_choice_out_of_range_gives_the_range() -> None:
    with pytest.raises(LLMError, match=r"image 0 \.\. image 2"):
        parse_mask_choice("image 3, area", n_candidates=3)


def test_mask_choice_missing() -> None:
    with pytest.raises(LLMError, match="image <i>, <geometry>"):
        parse_mask_choice("the handle, I think")


MASK_ANSWER = """Here is the function.

```python
def segment_object(mask):
    \"\"\"Keep the left edge.\"\"\"
    out = np.zeros_like(mask)
    cols = np.argmax(mask, axis=1)
    rows = np.nonzero(mask.any(axis=1))[0]
    out[rows, cols[rows]] = True
    return out
```
"""


def test_extract_mask_code() -> None:
    code = extract_code(MASK_ANSWER, required=("segment_object",))
    assert code.functions == ("segment_object",)
    assert code.source.startswith("def segment_object(mask):")
    assert "Here is" not in code.source and "```" not in code.source


def test_bare_code_and_joined_blocks() -> None:
    bare = extract_code("def f():\n    return 1\n")
    assert bare.functions == ("f",)
    two = extract_code("```python\ndef a():\n    return 0\n```\ntext\n```\nb = [1]\n```")
    assert two.functions == ("a",) and two.assignments == ("b",)
    assert [lang for lang, _ in code_blocks("```json\n{}\n```")] == ["json"]


def test_code_errors_are_reported_for_the_model() -> None:
    with pytest.raises(LLMError, match="line 1 of the code"):
        extract_code("```python\ndef f(:\n```")
    with pytest.raises(LLMError, match=r"segment_object\(\).*defines: g"):
        extract_code("def g(m):\n    return m\n", required=("segment_object",))
    with pytest.raises(LLMError, match="no function named like"):
        extract_code("def helper():\n    return 0\n", required_pattern=r"stage_\d+_path_constraint\d+")
    with pytest.raises(LLMError, match="no Python code"):
        extract_code("   ")
