"""The paper's mask-processing mode, sandboxed: ``segment_object(mask) -> mask``.

The model writes a function over a boolean (H, W) mask using numpy and cv2 (find an edge,
shift it, keep the largest component). It runs in a worker; the result comes back as H·W raw
bytes that the parent asked for, coerced to bool in the worker (any nonzero value is True).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from geomanip.sandbox.limits import DEFAULT_LIMITS, Limits
from geomanip.sandbox.module import load_functions

MASK_FUNCTION = "segment_object"
"""The function name the paper's mask prompt asks for."""


def run_mask_function(
    code: str,
    mask: NDArray[Any],
    *,
    function_name: str = MASK_FUNCTION,
    limits: Limits = DEFAULT_LIMITS,
) -> NDArray[np.bool_]:
    """Run model-written ``function_name(mask)`` on a copy of ``mask`` in a fresh worker.

    Args:
        code: the model's code defining ``function_name``.
        mask: (H, W) mask; sent as bool.
        function_name: the function to call.
        limits: worker limits.

    Returns:
        The (H, W) bool mask the function returned.

    Raises:
        SandboxError: the code was refused, failed, timed out, or returned a wrong shape.
    """
    with load_functions(code, required=[function_name], limits=limits) as module:
        return module.call_mask(function_name, mask)
