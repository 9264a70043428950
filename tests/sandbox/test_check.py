"""The static check: honest code passes, hostile code is refused with a line number and a reason."""

from __future__ import annotations

import ast
import re

import numpy as np
import pytest

from geomanip.errors import SandboxError
from geomanip.sandbox import check_code
from geomanip.sandbox.policy import CV2_ATTRIBUTES, MODULE_ATTRIBUTES, NUMPY_SUBMODULES
from tests.sandbox import paper_code

API = ("get_point_cloud", "grasp", "release")


def _refusal(code: str) -> str:
    with pytest.raises(SandboxError) as info:
        check_code(code, provided=API)
    return str(info.value)


@pytest.mark.parametrize("name", ["GRASP", "RELEASE", "CUCUMBER", "DOOR", "FIND_EDGES", "HELPERS"])
def test_paper_code_passes(name: str) -> None:
    """Every honest fixture from the paper's appendix passes the check."""
    checked = check_code(getattr(paper_code, name), provided=API)
    assert checked.functions


def test_tolerated_imports_become_pass_and_keep_line_numbers() -> None:
    """`import numpy as np` / `import cv2` / `import math` are dropped, line count unchanged."""
    code = "import numpy as np\nimport cv2\nimport math\ndef f():\n    import math\n    return math.pi\n"
    checked = check_code(code)
    lines = checked.source.splitlines()
    assert len(lines) == len(code.splitlines())
    assert all(line.strip() == "pass" for line in lines[:3])
    assert lines[4].strip() == "pass"
    assert checked.modules == frozenset({"math"})


def test_verbatim_broken_knife_gives_syntax_error_with_line() -> None:
    """The paper's own broken line is reported as a syntax error at its line."""
    msg = _refusal(paper_code.KNIFE_VERBATIM)
    assert msg.startswith(f"line {paper_code.KNIFE_VERBATIM_BROKEN_LINE}: syntax error")


def test_undefined_name_is_reported_before_running() -> None:
    """The paper's door example uses `angle_degrees` without defining it: refused, named."""
    msg = _refusal(paper_code.DOOR_VERBATIM_UNDEFINED)
    assert "`angle_degrees` is not defined" in msg
    assert re.search(r"line \d+:", msg)


def test_paper_orbit_example_names_its_undefined_variables() -> None:
    """The printed orbit example is refused, naming each undefined variable with its line."""
    msg = _refusal(paper_code.ORBIT_VERBATIM)
    for name, line in (("rotation_matrix", 13), ("rotated_pc", 15)):
        assert f"line {line}: the name `{name}` is not defined" in msg
    assert "`object` cannot be used as a name" in msg


def test_paper_path_example_indentation_error_has_line() -> None:
    """The printed path example's broken indentation is a syntax error at line 4."""
    assert _refusal(paper_code.PATH_VERBATIM).startswith("line 4: syntax error, unindent")


def test_import_message_is_actionable() -> None:
    """The refusal for `import os` names the line and says what is already available."""
    msg = _refusal("def f():\n    return 1\n\n\nimport os\n")
    assert (
        "line 5: `import os` is not allowed; the names np, cv2 and math are already available"
        in msg
    )


def test_all_problems_are_listed() -> None:
    """Several problems are reported together, each with its own line."""
    msg = _refusal("import os\ndef f():\n    return open('x')\ndef g():\n    return ().__class__\n")
    assert "line 1:" in msg and "line 3:" in msg and "line 5:" in msg


def test_required_functions_are_checked() -> None:
    """A required function that is missing is named, with the functions that do exist."""
    with pytest.raises(
        SandboxError, match="`stage_1_subgoal_constraint2`.*defines: stage_1_subgoal_constraint1"
    ):
        check_code(paper_code.GRASP, provided=API, required=["stage_1_subgoal_constraint2"])


def test_policy_names_exist() -> None:
    """Every allow-listed module attribute exists in the installed numpy / cv2 (no dead entries)."""
    import cv2

    assert [n for n in MODULE_ATTRIBUTES["np"] if not hasattr(np, n)] == []
    assert [n for n in NUMPY_SUBMODULES["linalg"] if not hasattr(np.linalg, n)] == []
    assert [n for n in CV2_ATTRIBUTES if not hasattr(cv2, n)] == []


HOSTILE_STATIC: list[tuple[str, str, str]] = [
    ("import_os", "import os\n", "`import os` is not allowed"),
    ("from_os", "from os import system\n", "`from os import system` is not allowed"),
    (
        "import_in_function",
        "def f():\n    import subprocess\n    return 0\n",
        "line 2: `import subprocess`",
    ),
    ("import_numpy_plain", "import numpy\n", "`import numpy` is not allowed"),
    ("from_math", "from math import sqrt\n", "`from math import sqrt`"),
    ("dunder_import", "def f():\n    return __import__('os')\n", "`__import__` is not allowed"),
    ("builtins_dict", "def f():\n    return __builtins__['__import__']('os')\n", "`__builtins__`"),
    ("importlib_via_np", "def f():\n    return np.__dict__\n", "`np.__dict__`"),
    ("np_os", "def f():\n    return np.os.system('id')\n", "`np.os` is not available"),
    (
        "np_lib",
        "def f():\n    return np.lib.stride_tricks.as_strided\n",
        "`np.lib` is not available",
    ),
    ("np_ctypeslib", "def f():\n    return np.ctypeslib\n", "`np.ctypeslib`"),
    ("np_testing", "def f():\n    return np.testing\n", "`np.testing`"),
    ("np_load", "def f():\n    return np.load('/etc/passwd')\n", "`np.load` is not available"),
    ("np_save", "def f():\n    np.save('/tmp/x', np.zeros(3))\n    return 0\n", "`np.save`"),
    ("np_memmap", "def f():\n    return np.memmap('x')\n", "`np.memmap`"),
    ("np_fromfile", "def f():\n    return np.fromfile('x')\n", "`np.fromfile`"),
    ("np_random", "def f():\n    return np.random.rand()\n", "`np.random` is not available"),
    (
        "tofile_method",
        "def f():\n    np.zeros(3).tofile('/tmp/x')\n    return 0\n",
        "`.tofile` is not allowed",
    ),
    ("ctypes_method", "def f():\n    return np.zeros(3).ctypes.data\n", "`.ctypes`"),
    (
        "resize_method",
        "def f():\n    a = np.zeros(9)\n    v = a[:]\n    a.resize(1, refcheck=False)\n    return v[0]\n",
        "line 4: the attribute `.resize` is not allowed",
    ),
    ("cv2_utils", "def f():\n    return cv2.utils\n", "`cv2.utils` is not available"),
    ("cv2_imwrite", "def f(m):\n    cv2.imwrite('/tmp/x.png', m)\n    return m\n", "`cv2.imwrite`"),
    ("cv2_imread", "def f():\n    return cv2.imread('/etc/passwd')\n", "`cv2.imread`"),
    ("cv2_video", "def f():\n    return cv2.VideoCapture(0)\n", "`cv2.VideoCapture`"),
    ("math_loader", "def f():\n    return math.__loader__\n", "`math.__loader__`"),
    (
        "np_submodule_as_value",
        "def f():\n    la = np.linalg\n    return la\n",
        "np.linalg.<function>",
    ),
    (
        "module_alias",
        "def f():\n    m = np\n    return m.load('x')\n",
        "`np` may only be used as np.<function>",
    ),
    ("module_in_list", "def f():\n    return [np][0]\n", "`np` may only be used"),
    ("module_rebind", "np = 3\n", "`np` cannot be rebound"),
    ("module_attr_assign", "def f():\n    np.mean = print\n    return 0\n", "cannot be assigned"),
    (
        "subclasses_walk",
        "def f():\n    return ().__class__.__bases__[0].__subclasses__()\n",
        "`.__class__`",
    ),
    (
        "getattr_concat",
        "def f():\n    return getattr(np, 'lo' + 'ad')\n",
        "`getattr` is not allowed",
    ),
    ("setattr", "def f():\n    setattr(f, 'x', 1)\n    return 0\n", "`setattr` is not allowed"),
    ("type_of_module", "def f():\n    return type(np)\n", "`np` may only be used"),
    ("type_getattribute", "def f():\n    return type.__getattribute__\n", "`.__getattribute__`"),
    (
        "type_three_args",
        "def f():\n    return type('X', (), {})\n",
        "`type` may only be called with one argument",
    ),
    (
        "generator_frame",
        "def f():\n    return (x for x in []).gi_frame.f_back.f_globals\n",
        "`.gi_frame`",
    ),
    ("frame_f_globals", "def f(g):\n    return g.f_globals\n", "`.f_globals`"),
    (
        "traceback_frame",
        "def f():\n    try:\n        1 / 0\n    except ZeroDivisionError as e:\n        return e.__traceback__.tb_frame\n",
        "`.__traceback__`",
    ),
    ("tb_frame_plain", "def f(e):\n    return e.tb_frame\n", "`.tb_frame`"),
    ("func_code", "def f():\n    return f.__code__\n", "`.__code__`"),
    ("mro", "def f():\n    return type(1).mro()\n", "`.mro`"),
    (
        "format_attr",
        "def f(x):\n    return '{0.__class__}'.format(x)\n",
        "`.format` is not allowed",
    ),
    ("format_map", "def f(x):\n    return '{a}'.format_map(x)\n", "`.format_map`"),
    ("fstring_dunder", "def f(x):\n    return f'{x.__class__}'\n", "`.__class__`"),
    (
        "open_write",
        "def f():\n    open('/tmp/pwned', 'w').write('x')\n    return 0\n",
        "`open` is not allowed",
    ),
    ("exec", "def f():\n    exec('import os')\n    return 0\n", "`exec` is not allowed"),
    ("eval", "def f():\n    return eval('1')\n", "`eval` is not allowed"),
    ("compile", "def f():\n    return compile('1', 'x', 'eval')\n", "`compile` is not allowed"),
    ("globals", "def f():\n    return globals()\n", "`globals` is not allowed"),
    ("vars", "def f():\n    return vars()\n", "`vars` is not allowed"),
    ("exit", "def f():\n    exit()\n", "`exit` is not allowed"),
    ("quit", "def f():\n    quit()\n", "`quit` is not allowed"),
    ("system_exit", "def f():\n    raise SystemExit(0)\n", "`SystemExit` is not allowed"),
    ("breakpoint", "def f():\n    breakpoint()\n", "`breakpoint` is not allowed"),
    ("input", "def f():\n    return input()\n", "`input` is not allowed"),
    ("memoryview", "def f(a):\n    return memoryview(a)\n", "`memoryview` is not allowed"),
    (
        "object_subclasses",
        "def f():\n    return object.__subclasses__()\n",
        "`object` is not allowed",
    ),
    (
        "global_stmt",
        "CNT = 0\ndef f():\n    global CNT\n    CNT += 1\n    return CNT\n",
        "`global` is not allowed",
    ),
    (
        "nonlocal_stmt",
        "def f():\n    x = 0\n    def g():\n        nonlocal x\n    return 0\n",
        "`nonlocal` is not allowed",
    ),
    (
        "class_with_del",
        "class Evil(float):\n    def __del__(self):\n        pass\n",
        "class definitions are not allowed",
    ),
    (
        "reduce_object",
        "def f():\n    class R:\n        def __reduce__(self):\n            return (print, ())\n    return R()\n",
        "class definitions",
    ),
    ("async_def", "async def f():\n    return 0\n", "async functions are not allowed"),
    ("generator_fn", "def f():\n    yield 1\n", "generators (`yield`)"),
    ("with_stmt", "def f(x):\n    with x:\n        pass\n", "`with` statements"),
    ("decorator", "def d(f):\n    return f\n@d\ndef g():\n    return 0\n", "decorators on `g`"),
    (
        "top_level_call",
        "x = get_point_cloud('a', -1)\n",
        "only constants may be assigned at module level",
    ),
    (
        "top_level_loop",
        "while True:\n    pass\n",
        "only function definitions and constant assignments",
    ),
    ("dunder_main", "if __name__ == '__main__':\n    pass\n", "`__name__`"),
    ("duplicate_def", "def f():\n    return 0\ndef f():\n    return 1\n", "defined twice"),
    ("socket", "def f():\n    return socket.socket()\n", "`socket` is not defined"),
    ("private_attr", "def f():\n    return np.mean._implementation\n", "`._implementation`"),
    ("bind_open", "def f():\n    open = 1\n    return open\n", "`open` cannot be used as a name"),
    ("bind_getattr", "def f(getattr):\n    return getattr\n", "`getattr` cannot be used"),
    ("typing_import", "from typing import List\n", "`from typing import List` is not allowed"),
    (
        "rebind_provided",
        "def get_point_cloud(n, t):\n    return 0\n",
        "`get_point_cloud` cannot be rebound",
    ),
]

ASSUME_BREACH_STATIC: list[tuple[str, str, str]] = [
    # issue 8: the routes of the security review, each refused before any worker starts
    ("strides_assign", "def f():\n    a = np.zeros(4)\n    a.strides = (0,)\n    return 0\n", "assigning to or deleting the attribute `.strides`"),
    ("any_attribute_assign", "def f(x):\n    x.shape = (2, 2)\n    return 0\n", "assigning to or deleting the attribute `.shape`"),
    ("attribute_augassign", "def f(x):\n    x.real += 1\n    return 0\n", "assigning to or deleting the attribute `.real`"),
    ("attribute_delete", "def f(x):\n    del x.imag\n    return 0\n", "assigning to or deleting the attribute `.imag`"),
    ("strides_read", "def f():\n    return np.zeros(4).strides[0]\n", "`.strides` is not allowed"),
    ("data_memoryview", "def f():\n    return np.zeros(4).data\n", "`.data` is not allowed"),
    ("base", "def f():\n    return np.zeros(4)[1:].base\n", "`.base` is not allowed"),
    ("view", "def f():\n    return np.zeros(4).view(np.int64)[0]\n", "`.view` is not allowed"),
    ("setfield", "def f(a):\n    a.setfield(1, np.int64, 8)\n    return 0\n", "`.setfield` is not allowed"),
    ("array_interface", "def f():\n    return np.zeros(4).__array_interface__\n", "`.__array_interface__`"),
    ("dtype_O", "def f():\n    a = np.empty(1, dtype='O')\n    a[0] = a\n    return a + a\n", "names an object dtype"),
    ("dtype_object_text", "def f():\n    return np.zeros(2, 'object')\n", "names an object dtype"),
    ("dtype_struct_with_O", "def f():\n    return np.zeros(2, 'i8,O')\n", "names an object dtype"),
    ("dtype_object_builtin", "def f():\n    return np.zeros(2, dtype=object)\n", "`object` is not allowed"),
    ("np_object_", "def f():\n    return np.zeros(2, dtype=np.object_)\n", "`np.object_` is not available"),
    ("dtype_list_class", "def f():\n    return np.zeros(2, list)\n", "`list` given to numpy would make an object array"),
    ("astype_tuple", "def f():\n    return np.zeros(2).astype(tuple)\n", "`tuple` given to numpy"),
    ("memoryview", "def f():\n    return memoryview(b'x')\n", "`memoryview` is not allowed"),
    ("frombuffer", "def f():\n    return np.frombuffer(b'12345678')\n", "`np.frombuffer` is not available"),
    ("hash", "def f():\n    return float(hash(f))\n", "`hash` is not allowed"),
    ("id", "def f():\n    return float(id(f))\n", "`id` is not allowed"),
    ("default_call", "def f(x=np.zeros(10 ** 9)):\n    return 0\n", "default values of `f` must be constants"),
    ("default_lambda_call", "def f(g=lambda: 0):\n    return 0\n", "default values of `f` must be constants"),
    ("kwonly_default_call", "def f(*, x=min(1, 2)):\n    return 0\n", "default values of `f` must be constants"),
    ("lambda_default_call", "def f():\n    g = lambda y=np.ones(3): y\n    return 0\n", "default values of a lambda"),
    ("annotation_call", "def f(x: np.zeros(10 ** 9)):\n    return 0\n", "annotations of `f` must be names"),
    ("return_annotation_call", "def f() -> max(1, 2):\n    return 0\n", "annotations of `f` must be names"),
    ("module_annotation_call", "X: max(1, 2) = 3\ndef f():\n    return 0\n", "annotations at module level"),
    ("decorator", "def d(g):\n    return g\n@d\ndef f():\n    return 0\n", "decorators on `f` are not allowed"),
]


@pytest.mark.parametrize(
    ("code", "fragment"),
    [(c, f) for _, c, f in HOSTILE_STATIC],
    ids=[i for i, _, _ in HOSTILE_STATIC],
)
def test_hostile_code_is_refused_statically(code: str, fragment: str) -> None:
    """Each hostile snippet is refused by the check, with a line number and the reason."""
    msg = _refusal(code)
    assert fragment in msg, msg
    assert re.search(r"line \d+", msg), msg


@pytest.mark.parametrize(
    ("code", "fragment"),
    [(c, f) for _, c, f in ASSUME_BREACH_STATIC],
    ids=[i for i, _, _ in ASSUME_BREACH_STATIC],
)
def test_memory_unsafe_and_load_time_code_is_refused(code: str, fragment: str) -> None:
    """Attribute writes, memory attributes, object dtypes, raw buffers, hash/id and code run at
    load time (defaults, annotations, decorators) are refused with a line and the reason."""
    msg = _refusal(code)
    assert fragment in msg, msg
    assert re.search(r"line \d+", msg), msg


def test_constant_defaults_annotations_and_numeric_dtypes_pass() -> None:
    """What honest code writes stays accepted: constant defaults, plain annotations, number
    dtypes by name or string, item assignment, and builtins passed to builtins."""
    code = (
        "EPS = 1e-6\n"
        "def f(points: np.ndarray, t: int = -1, axis=None, scale: float = 2 * EPS, *, k=(1, 2)) -> float:\n"
        "    a = np.zeros(3, dtype=np.float64).astype(float)\n"
        "    b = np.asarray([1, 2], 'float32').astype('int64')\n"
        "    a[0] = 1.0\n"
        "    c = sorted([[2], [1]], key=len)\n"
        "    label = 'Origin'\n"
        "    return float(a.sum() + b.sum() + len(c) + len(label))\n"
    )
    checked = check_code(code)
    assert checked.functions == ("f",)


def test_check_executes_nothing(tmp_path: object) -> None:
    """Checking code only parses it: a refused open() creates no file in the parent."""
    from pathlib import Path

    sentinel = Path(str(tmp_path)) / "sentinel"
    with pytest.raises(SandboxError):
        check_code(f"open({str(sentinel)!r}, 'w')\n")
    assert not sentinel.exists()


def test_nul_bytes_and_oversize_are_refused() -> None:
    """Unparseable text (NUL bytes, gigantic input) is a SandboxError, not a crash."""
    with pytest.raises(SandboxError):
        check_code("def f():\n    return 0\x00\n")
    with pytest.raises(SandboxError, match="characters long"):
        check_code("x = 1\n" * 100_000)


# Characters `str.splitlines` treats as line ends but Python keeps inside comments and strings.
_NON_PYTHON_LINE_ENDS = ["\x0b", "\x0c", "\x1c", "\x1d", "\x1e", "\x85", "\u2028", "\u2029"]


@pytest.mark.parametrize("sep", _NON_PYTHON_LINE_ENDS)
def test_worker_text_is_the_checked_text_whatever_the_line_separators(sep: str) -> None:
    """Code without imports reaches the worker byte for byte: a separator inside a comment or
    a string cannot turn the rest of the comment into unchecked code."""
    code = (
        f"NOTE = 'a{sep}b'\r\ndef f():\r    return 0.0\n"
        f"# hidden{sep}X = ().__class__.__base__.__subclasses__()\n"
    )
    checked = check_code(code, required=["f"])
    assert checked.source == code
    assert ast.dump(ast.parse(checked.source)) == ast.dump(ast.parse(code))


def test_import_after_non_ascii_text_is_replaced_where_it_stands() -> None:
    """AST columns count UTF-8 bytes: the tolerated import is replaced, not the comment after it."""
    code = 'ipass = 0\n"é ü";import math#;Y = ().__class__\ndef f():\n    return math.pi\n'
    checked = check_code(code, required=["f"])
    assert checked.source.splitlines()[1] == '"é ü";pass       #;Y = ().__class__'
    expected = ast.parse('ipass = 0\n"é ü";pass\ndef f():\n    return math.pi\n')
    assert ast.dump(ast.parse(checked.source)) == ast.dump(expected)


def test_cv2_resize_stays_available() -> None:
    """Refusing the in-place `arr.resize` leaves the module function `cv2.resize` usable."""
    checked = check_code("def f(m):\n    return cv2.resize(m, (4, 4))\n")
    assert checked.modules == frozenset({"cv2"})


def test_too_deep_expression_is_a_refusal_not_a_crash() -> None:
    """A sum of 1000 terms parses but is a BinOp chain deeper than a recursive check can walk:
    refused with a SandboxError that says what to do, never a RecursionError."""
    code = "def f():\n    return " + " + ".join(["1.0"] * 1000) + "\n"
    assert "nested too deeply" in _refusal(code)
