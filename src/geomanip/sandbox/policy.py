"""What model-written code may name: the allow-lists and deny-lists of the sandbox.

The static checker (:mod:`geomanip.sandbox.check`) and the worker
(:mod:`geomanip.sandbox.worker`, which builds its namespace from :func:`worker_policy`) read
the same tables, so what passes the check is exactly what exists at run time.

Module attributes are an **allow-list only**: ``np.X`` is usable when ``X`` is listed here,
and nothing else of numpy exists in the worker (the worker binds ``np`` to a plain namespace
holding only these attributes, not to the numpy module). A deny-list on top of numpy's
public names would silently admit whatever a future numpy adds (``np.lib``, ``np.ctypeslib``,
``np.memmap`` are public and each reaches the file system or raw memory). ``math`` is pure,
so every public ``math`` name is allowed.

Attributes of values (``arr.T``, ``arr.mean(0)``, ``x.real``) cannot be typed statically;
those pass unless their name is on :data:`DENIED_ATTRIBUTES`, starts with one of
:data:`DENIED_ATTRIBUTE_PREFIXES`, or starts with an underscore.
"""

from __future__ import annotations

import math

MODULE_NAMES: frozenset[str] = frozenset({"np", "cv2", "math"})
"""Names pre-bound in the worker's namespace to curated module namespaces."""

TOLERATED_IMPORTS: dict[str, str] = {
    "import numpy as np": "np",
    "import cv2": "cv2",
    "import math": "math",
}
"""Import lines that are accepted (and dropped) because the name is pre-bound anyway."""

NUMPY_ATTRIBUTES: frozenset[str] = frozenset(
    ["abs", "absolute", "add", "all", "allclose", "amax", "amin", "any", "append", "arange", "arccos", "arccosh", "arcsin", "arcsinh", "arctan", "arctan2", "arctanh", "argmax", "argmin", "argpartition", "argsort", "argwhere", "around", "array", "array_equal", "asarray", "atleast_1d", "atleast_2d", "atleast_3d", "average", "bincount", "bool_", "broadcast_to", "cbrt", "ceil", "clip", "column_stack", "concatenate", "copy", "corrcoef", "cos", "cosh", "count_nonzero", "cov", "cross", "cumprod", "cumsum", "deg2rad", "degrees", "delete", "diag", "diagonal", "diff", "digitize", "divide", "dot", "dstack", "e", "einsum", "empty", "empty_like", "equal", "exp", "expand_dims", "eye", "fabs", "flatnonzero", "flip", "fliplr", "flipud", "float32", "float64", "floor", "floor_divide", "fmax", "fmin", "fmod", "full", "full_like", "greater", "greater_equal", "histogram", "hstack", "hypot", "identity", "inf", "inner", "insert", "int8", "int16", "int32", "int64", "interp", "intersect1d", "isclose", "isfinite", "isin", "isinf", "isnan", "kron", "less", "less_equal", "linspace", "log", "log10", "log1p", "log2", "logical_and", "logical_not", "logical_or", "logical_xor", "matmul", "max", "maximum", "mean", "median", "meshgrid", "min", "minimum", "mod", "moveaxis", "multiply", "nan", "nan_to_num", "nanargmax", "nanargmin", "nanmax", "nanmean", "nanmin", "nanstd", "nansum", "ndarray", "negative", "newaxis", "nonzero", "not_equal", "ones", "ones_like", "outer", "pad", "percentile", "pi", "polyfit", "polyval", "power", "prod", "ptp", "quantile", "rad2deg", "radians", "ravel", "reciprocal", "remainder", "repeat", "reshape", "roll", "rot90", "round", "searchsorted", "sign", "sin", "sinh", "sort", "sqrt", "square", "squeeze", "stack", "std", "subtract", "sum", "swapaxes", "take", "tan", "tanh", "tensordot", "tile", "trace", "transpose", "trapezoid", "tril", "triu", "true_divide", "uint8", "uint16", "uint32", "union1d", "unique", "unravel_index", "var", "vdot", "vstack", "where", "zeros", "zeros_like", "int_", "uint", "bool"]
)
"""``np.X`` names model code may use (functions, constants, dtypes)."""

NUMPY_SUBMODULES: dict[str, frozenset[str]] = {
    "linalg": frozenset(
        ["norm", "eig", "eigh", "eigvals", "eigvalsh", "svd", "det", "inv", "pinv", "solve", "lstsq", "qr", "matrix_rank", "cond", "cross", "matrix_power", "slogdet", "LinAlgError"]
    ),
}
"""``np.<sub>.X`` names model code may use. ``np.random`` is left out: costs must be
deterministic for a deterministic solver."""

CV2_ATTRIBUTES: frozenset[str] = frozenset(
    ["Canny", "findContours", "drawContours", "contourArea", "boundingRect", "minAreaRect", "boxPoints", "moments", "dilate", "erode", "morphologyEx", "getStructuringElement", "connectedComponents", "connectedComponentsWithStats", "threshold", "GaussianBlur", "blur", "medianBlur", "bitwise_and", "bitwise_or", "bitwise_not", "bitwise_xor", "resize", "convexHull", "convexityDefects", "isContourConvex", "approxPolyDP", "arcLength", "fillPoly", "fillConvexPoly", "line", "rectangle", "circle", "Sobel", "Laplacian", "distanceTransform", "HoughLines", "HoughLinesP", "fitLine", "pointPolygonTest", "minEnclosingCircle", "fitEllipse", "findNonZero", "countNonZero", "flip", "warpAffine", "getRotationMatrix2D", "inRange", "absdiff", "add", "subtract", "RETR_EXTERNAL", "RETR_TREE", "RETR_LIST", "RETR_CCOMP", "CHAIN_APPROX_SIMPLE", "CHAIN_APPROX_NONE", "MORPH_RECT", "MORPH_ELLIPSE", "MORPH_CROSS", "MORPH_OPEN", "MORPH_CLOSE", "MORPH_GRADIENT", "MORPH_DILATE", "MORPH_ERODE", "THRESH_BINARY", "THRESH_BINARY_INV", "THRESH_OTSU", "CC_STAT_AREA", "CC_STAT_LEFT", "CC_STAT_TOP", "CC_STAT_WIDTH", "CC_STAT_HEIGHT", "DIST_L2", "DIST_L1", "DIST_MASK_PRECISE", "DIST_MASK_5", "INTER_NEAREST", "INTER_LINEAR", "LINE_8", "LINE_4", "LINE_AA", "FILLED", "CV_8U", "CV_32F", "CV_64F", "BORDER_CONSTANT"]
)
"""``cv2.X`` names model code may use: image processing on arrays, never image or video I/O."""

MATH_ATTRIBUTES: frozenset[str] = frozenset(n for n in dir(math) if not n.startswith("_"))
"""Every public ``math`` name: the module is pure computation."""

MODULE_ATTRIBUTES: dict[str, frozenset[str]] = {
    "np": NUMPY_ATTRIBUTES,
    "cv2": CV2_ATTRIBUTES,
    "math": MATH_ATTRIBUTES,
}
MODULE_SUBMODULES: dict[str, dict[str, frozenset[str]]] = {"np": NUMPY_SUBMODULES}

SAFE_BUILTINS: frozenset[str] = frozenset(
    ["abs", "all", "any", "bool", "callable", "chr", "complex", "dict", "divmod", "enumerate", "filter", "float", "frozenset", "int", "isinstance", "issubclass", "iter", "len", "list", "map", "max", "min", "next", "ord", "pow", "print", "range", "repr", "reversed", "round", "set", "slice", "sorted", "str", "sum", "tuple", "type", "zip", "ArithmeticError", "AssertionError", "Exception", "FloatingPointError", "IndexError", "KeyError", "LookupError", "NotImplementedError", "OverflowError", "RuntimeError", "StopIteration", "TypeError", "ValueError", "ZeroDivisionError"]
)
"""Builtins present in the worker. ``print`` is a no-op there; ``type`` takes one argument."""

FORBIDDEN_NAMES: dict[str, str] = {
    "open": "code may not touch files",
    "exec": "code may not run other code",
    "eval": "code may not run other code",
    "compile": "code may not run other code",
    "globals": "code may not inspect namespaces",
    "locals": "code may not inspect namespaces",
    "vars": "code may not inspect namespaces",
    "dir": "code may not inspect namespaces",
    "getattr": "attributes must be written out literally (obj.name)",
    "setattr": "attributes must be written out literally (obj.name)",
    "delattr": "attributes must be written out literally (obj.name)",
    "hasattr": "attributes must be written out literally (obj.name)",
    "input": "code may not read input",
    "breakpoint": "code may not start a debugger",
    "help": "code may not start the help system",
    "memoryview": "code may not view raw memory",
    "exit": "return a value instead of exiting",
    "quit": "return a value instead of exiting",
    "object": "code may not use the object base class",
    "super": "classes are not allowed",
    "classmethod": "classes are not allowed",
    "staticmethod": "classes are not allowed",
    "property": "classes are not allowed",
    "id": "code may not inspect object identities",
    "hash": "hash() of an object can reveal its memory address; compare values instead",
    "bytearray": "code may not build raw byte buffers",
    "SystemExit": "return a value instead of exiting",
    "KeyboardInterrupt": "raise an ordinary exception such as ValueError",
    "BaseException": "raise an ordinary exception such as ValueError",
    "GeneratorExit": "raise an ordinary exception such as ValueError",
    "os": "modules other than np, cv2 and math are unavailable",
    "sys": "modules other than np, cv2 and math are unavailable",
    "builtins": "modules other than np, cv2 and math are unavailable",
    "numpy": "numpy is available as np",
}
"""Names refused with a specific reason (all other unknown names are simply undefined)."""

MEMORY_ATTRIBUTES: frozenset[str] = frozenset(
    ["strides", "data", "base", "ctypes", "view", "getfield", "setfield", "itemset",
     "frombuffer", "from_buffer", "fromstring", "tostring", "array_interface", "array_struct",
     "byteswap", "newbyteorder", "object_", "dtype_object"]
)
"""Attributes of arrays that expose or reinterpret raw memory (``a.strides = ...`` over an
object field forges pointers; ``a.data`` is a memoryview; ``a.view``/``getfield``/``setfield``
reinterpret bytes; ``a.base`` reaches the buffer behind a view)."""

OBJECT_DTYPE_CLASSES: frozenset[str] = frozenset(
    n for n in SAFE_BUILTINS if n not in ("bool", "int", "float", "complex", "str")
    and n[:1].islower()
) | frozenset(n for n in SAFE_BUILTINS if n.endswith("Error") or n.endswith("Exception"))
"""Builtin names that, given as a dtype to numpy, make an object array (``np.zeros(3, list)``,
``a.astype(tuple)``): refused as arguments of ``np.*`` calls and of ``.astype``."""

DENIED_ATTRIBUTES: frozenset[str] = frozenset(
    ["mro", "format", "format_map", "resize", "tofile", "dump", "dumps", "load", "loads", "save", "savez", "savez_compressed", "savetxt", "loadtxt", "genfromtxt", "fromfile", "memmap", "ctypes", "ctypeslib", "lib", "distutils", "f2py", "testing", "DataSource", "imwrite", "imread", "imreadmulti", "imdecode", "imencode", "VideoCapture", "VideoWriter", "utils", "system", "popen", "spawn", "fork", "modules", "builtins", "os", "sys", "subprocess", "importlib", "open", "exec", "eval", "compile"]
)
"""Attribute names refused on any value (file I/O, raw memory, introspection, formatting).
``resize`` is ``ndarray.resize``: with ``refcheck=False`` it frees memory that views still
read (a use-after-free); ``cv2.resize`` is a module attribute and stays allowed."""

DENIED_ATTRIBUTE_PREFIXES: tuple[str, ...] = ("_", "gi_", "ag_", "cr_", "f_", "tb_", "co_", "func_", "im_")
"""Attribute prefixes refused on any value: private/dunder names and the frame, generator,
coroutine, traceback and code-object attributes that lead back to a module's globals."""


def denied_attribute_reason(name: str) -> str | None:
    """Why attribute ``name`` is refused on any value, or None when it may be used."""
    if name.startswith("__"):
        return "dunder attributes are not allowed"
    if name.startswith("_"):
        return "private attributes (leading underscore) are not allowed"
    for prefix in DENIED_ATTRIBUTE_PREFIXES[1:]:
        if name.startswith(prefix):
            return "frame, generator, traceback and code-object attributes are not allowed"
    if name in ("format", "format_map"):
        return "str.format can read attributes; use an f-string or % formatting"
    if name == "resize":
        return (
            "ndarray.resize changes an array in place under its views; use arr.reshape, "
            "np.pad or np.concatenate for a new array (cv2.resize scales images)"
        )
    if name in MEMORY_ATTRIBUTES:
        return (
            "array memory attributes (strides, data, base, ctypes, view, ...) are not allowed; "
            "use np.reshape, np.transpose, slicing and np.copy"
        )
    if name in DENIED_ATTRIBUTES:
        return "file, memory and introspection attributes are not allowed"
    return None


def worker_policy() -> dict[str, object]:
    """The tables the worker needs, as JSON-ready plain data."""
    return {
        "modules": {k: sorted(v) for k, v in MODULE_ATTRIBUTES.items()},
        "submodules": {
            m: {s: sorted(names) for s, names in subs.items()} for m, subs in MODULE_SUBMODULES.items()
        },
        "builtins": sorted(SAFE_BUILTINS),
    }
