"""The worker: honest code runs, hostile code fails inside the worker, the parent stays intact."""

from __future__ import annotations

import dataclasses
import os
import re
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from geomanip.errors import SandboxError
from geomanip.sandbox import CloudData, Directive, Limits, SandboxModule, load_functions
from geomanip.sandbox import process as process_mod
from geomanip.sandbox.policy import worker_policy
from geomanip.sandbox.process import WorkerProcess, network_namespace_available
from tests.sandbox import paper_code

FAST = Limits(cpu_s=1.0, wall_s=4.0)
SENTINEL_DIR = Path(os.environ.get("TMPDIR", "/tmp"))

RUNTIME_CODE = """
def nan_cost():
    return float("nan")

def inf_cost():
    return np.inf

def negative_cost():
    return -0.3

def none_cost():
    return None

def string_cost():
    return "0.0"

def bool_cost():
    return True

def vector_cost():
    return np.ones(3)

def list_cost():
    return [1.0]

def numpy_scalar_cost():
    return np.float32(0.25)

def array0d_cost():
    return np.linalg.norm(np.array([3.0, 4.0]))

def raises():
    x = 1
    raise ValueError("boom")

def memory_list():
    return len([0] * 10**10)

def memory_numpy():
    return float(np.zeros((10**6, 10**6)).sum())

def memory_grow():
    keep = []
    while True:
        keep.append(np.empty(10**8))

def recursion():
    return recursion() + 1

def print_flood():
    for i in range(20000):
        print("x" * 1000)
    return 0.5

def mutate(a):
    a[:] = 99.0
    a.setflags(write=True)
    return 0.0

def mutate_cloud():
    pc = get_point_cloud("the body of the cucumber", -1)
    pc[:] = 0.0
    return 0.0

def cucumber_center_x():
    return float(get_point_cloud("the body of the cucumber", -1).mean(0)[0])

def unknown_part():
    return get_point_cloud("the lid of the teapot", -1)

def bad_timestamp():
    return get_point_cloud("the body of the cucumber", 3)

def add(a, b):
    return float(np.sum(a) + b)

def identity_mask(m):
    return m

def shifted_mask(m):
    return np.roll(m, 1, axis=1).astype(np.float32) * 7

def wrong_shape_mask(m):
    return m[:-1]

def list_mask(m):
    return m.tolist()

def metaclass():
    T = type(type(1))
    return T("X", (), {})

def honest_idioms(pc: np.ndarray, k: int = 2, *rest, scale=1.0, **opts) -> float:
    '''Idioms seen in model-written costs; returns 7.0 for these inputs.'''
    c = pc.mean(0)
    d = np.linalg.norm(pc - c[np.newaxis, :], axis=-1)
    first, *others = sorted(d.tolist())
    best = min(range(len(d)), key=lambda i: d[i])
    g = (pc.T @ pc)[..., 0]
    acc = 0
    i = 0
    while i < k:
        acc += i ** 2 // 1 % 5
        i += 1
    if (n := len(others)) > 0 and best >= 0:
        acc += n - n
    s = {j for j in range(3)} | set()
    dd = {str(j): j * 1.0 for j in s}
    try:
        bad = np.linalg.inv(np.zeros((2, 2)))
    except np.linalg.LinAlgError:
        bad = None
    finally:
        acc += 0
    label = "%s-%d" % ("x", 3) + f"{acc:.2f}{first!r:>3}"
    assert bad is None and isinstance(label, str) and g.shape == (3,)
    x, y = divmod(7, 2)
    del x
    return float(max(dd.values()) * 3.5 - y * 0) * scale
"""


def _clouds() -> CloudData:
    t = np.linspace(-0.1, 0.1, 21)
    cucumber = np.stack([t + 1.0, 0.01 * np.sin(7 * t), 0.01 * np.cos(5 * t)], axis=1)
    return CloudData({"the body of the cucumber": {-1: cucumber}})


@pytest.fixture(scope="module")
def module() -> Iterator[SandboxModule]:
    with load_functions(RUNTIME_CODE, clouds=_clouds(), limits=FAST) as m:
        yield m


def test_worker_is_another_process(module: SandboxModule) -> None:
    """The code runs in a separate process, not ours."""
    assert module.pid != os.getpid()
    assert module.alive


@pytest.mark.parametrize(
    ("fn", "fragment"),
    [
        ("nan_cost", "nan_cost returned nan; a cost must be a finite number >= 0"),
        ("inf_cost", "inf_cost returned inf; a cost must be a finite number >= 0"),
        ("negative_cost", "negative_cost returned -0.3; a cost must be a finite number >= 0"),
        ("none_cost", "none_cost returned NoneType"),
        ("string_cost", "string_cost returned str"),
        ("bool_cost", "bool_cost returned bool"),
        ("vector_cost", "an array of shape (3,)"),
        ("list_cost", "list_cost returned list"),
        ("raises", "raises raised ValueError: boom (line"),
        ("memory_list", "ran out of memory"),
        ("memory_numpy", "ran out of memory"),
        ("memory_grow", "ran out of memory"),
        ("recursion", "recursed too deeply"),
        ("unknown_part", "unknown part; known parts: 'the body of the cucumber'"),
        ("bad_timestamp", "timestamp must be -1 (now) or -2 (stage start)"),
    ],
)
def test_bad_results_and_failures_are_reported_and_worker_survives(
    module: SandboxModule, fn: str, fragment: str
) -> None:
    """A wrong answer or an exception is a SandboxError saying why; the session keeps working."""
    with pytest.raises(SandboxError) as info:
        module.functions[fn]()
    assert fragment in str(info.value)
    assert module.functions["numpy_scalar_cost"]() == 0.25


def test_error_line_points_into_model_code(module: SandboxModule) -> None:
    """The line of an exception is the line in the model's text."""
    with pytest.raises(SandboxError) as info:
        module.call("raises")
    line = int(re.search(r"\(line (\d+)\)", str(info.value)).group(1))  # type: ignore[union-attr]
    assert RUNTIME_CODE.splitlines()[line - 1].strip() == 'raise ValueError("boom")'


def test_honest_idioms_run_with_the_right_value(module: SandboxModule) -> None:
    """Annotations, defaults, *args, walrus, comprehensions, try/finally, f-strings, @, ...
    all run, and give the value computed by hand (max({0, 1, 2}) * 3.5 = 7)."""
    pts = np.random.default_rng(0).standard_normal((10, 3))
    assert module.call("honest_idioms", pts) == 7.0


def test_metaclass_is_not_handed_out(module: SandboxModule) -> None:
    """type(type(x)) would be a class factory; the worker refuses it."""
    with pytest.raises(SandboxError, match="type\\(\\) of a class is not available"):
        module.call("metaclass")


def test_forgotten_module_is_reaped() -> None:
    """A module dropped without close() still has its worker killed and its directory removed."""
    import gc

    m = load_functions("def f():\n    return 0\n")
    pid = m.pid
    cwd = os.readlink(f"/proc/{pid}/cwd")
    del m
    gc.collect()
    assert not Path(f"/proc/{pid}").exists()
    assert not Path(cwd).exists()


def test_numpy_scalars_are_costs(module: SandboxModule) -> None:
    """np.float32 and a 0-d norm result are accepted and converted exactly."""
    assert module.call("numpy_scalar_cost") == 0.25
    assert module.call("array0d_cost") == 5.0


def test_print_is_a_noop_and_cannot_corrupt_the_channel(module: SandboxModule) -> None:
    """20 MB of print() is swallowed; the answer still arrives intact."""
    assert module.call("print_flood") == 0.5


def test_inputs_are_copies(module: SandboxModule) -> None:
    """What the code does to its arguments and clouds leaves the parent's arrays unchanged."""
    a = np.arange(5.0)
    before = a.copy()
    assert module.call("mutate", a) == 0.0
    np.testing.assert_array_equal(a, before)
    x0 = module.call("cucumber_center_x")
    module.call("mutate_cloud")
    assert module.call("cucumber_center_x") == pytest.approx(x0)
    assert x0 == pytest.approx(1.0)


def test_arguments_round_trip(module: SandboxModule) -> None:
    """Arrays and numbers cross as data: sum(a) + b computed in the worker."""
    assert module.call("add", np.array([1.0, 2.0, 3.5]), 0.5) == 7.0
    with pytest.raises(SandboxError, match="arguments must be"):
        module.call("add", object(), 1)


def test_masks_come_back_as_bool_of_the_input_shape(module: SandboxModule) -> None:
    """A mask of any numeric dtype is coerced to bool; the shape is the parent's."""
    m = np.zeros((6, 9), dtype=bool)
    m[2:4, 1:5] = True
    np.testing.assert_array_equal(module.call_mask("identity_mask", m), m)
    np.testing.assert_array_equal(module.call_mask("shifted_mask", m), np.roll(m, 1, axis=1))
    with pytest.raises(SandboxError, match=r"shape \(5, 9\); the mask must have shape \(6, 9\)"):
        module.call_mask("wrong_shape_mask", m)
    with pytest.raises(SandboxError, match="returned list"):
        module.call_mask("list_mask", m)


def test_unknown_function_lists_the_defined_ones(module: SandboxModule) -> None:
    """Calling a name the code does not define names the ones it does."""
    with pytest.raises(SandboxError, match="it defines: nan_cost, inf_cost"):
        module.call("nope")


def test_worker_runs_under_resource_limits(module: SandboxModule) -> None:
    """The worker's kernel limits are set: no file writes, no new fds, capped memory and CPU."""
    limits = Path(f"/proc/{module.pid}/limits").read_text()

    def soft(name: str) -> str:
        return re.search(rf"^{name}\s+(\S+)", limits, re.M).group(1)  # type: ignore[union-attr]

    assert soft("Max file size") == "0"
    assert soft("Max open files") == "4"
    assert soft("Max processes") == "0"
    assert soft("Max core file size") == "0"
    assert int(soft("Max address space")) == FAST.memory_mb * 1024 * 1024
    assert soft("Max cpu time") != "unlimited"
    # the jail: an empty root and cwd, its own namespaces (see tests/sandbox/test_jail.py)
    assert os.listdir(f"/proc/{module.pid}/root") == []
    assert os.listdir(f"/proc/{module.pid}/cwd") == []
    for ns in ("net", "pid", "mnt", "ipc", "uts"):
        assert os.readlink(f"/proc/{module.pid}/ns/{ns}") != os.readlink(f"/proc/self/ns/{ns}")


def test_unjailed_worker_keeps_its_limits_and_empty_cwd() -> None:
    """Without the jail (--unsafe-no-jail) the worker still has its kernel limits, an empty
    read-only cwd and, where unshare allows, its own network namespace."""
    with load_functions("def f():\n    return 0.0\n", limits=dataclasses.replace(FAST, jail=False)) as m:
        limits = Path(f"/proc/{m.pid}/limits").read_text()
        assert re.search(r"^Max file size\s+0\s", limits, re.M)
        assert re.search(r"^Max open files\s+4\s", limits, re.M)
        cwd = os.readlink(f"/proc/{m.pid}/cwd")
        assert cwd != os.getcwd() and os.listdir(cwd) == []
        if network_namespace_available():
            assert os.readlink(f"/proc/{m.pid}/ns/net") != os.readlink("/proc/self/ns/net")
        assert m.call("f") == 0.0


def test_directives() -> None:
    """`return grasp(part)` and `release()` are reported as directives; cost code as None."""
    with load_functions(paper_code.GRASP + paper_code.RELEASE, clouds=_clouds()) as m:
        assert m.directive("stage_1_subgoal_constraint1") == Directive(
            "grasp", "the body of the banana"
        )
        assert m.directive("stage_3_subgoal_constraint1") == Directive("release", None)
        with pytest.raises(SandboxError, match="returned NoneType"):
            m.call("stage_3_subgoal_constraint1")


def test_infinite_loop_is_killed_by_cpu_limit() -> None:
    """`while True: pass` dies of RLIMIT_CPU; the parent is untouched and the session closed."""
    pid, cwd = os.getpid(), os.getcwd()
    with load_functions("def spin():\n    while True:\n        pass\n", limits=FAST) as m:
        t = time.monotonic()
        with pytest.raises(SandboxError, match="CPU-time limit of 1 s"):
            m.call("spin")
        assert time.monotonic() - t < 3.9
        assert not m.alive
        with pytest.raises(SandboxError, match="closed"):
            m.call("spin")
    assert (os.getpid(), os.getcwd()) == (pid, cwd)


def test_blocked_worker_is_killed_by_wall_clock() -> None:
    """A request past the wall-clock limit kills the worker's process group."""
    limits = Limits(cpu_s=30.0, wall_s=0.5)
    with load_functions("def spin():\n    while True:\n        pass\n", limits=limits) as m:
        pid = m.pid
        with pytest.raises(SandboxError, match="wall-clock limit"):
            m.call("spin")
        assert (
            not Path(f"/proc/{pid}").exists()
            or "Z" in Path(f"/proc/{pid}/stat").read_text().split()[2]
        )


def test_module_level_bomb_is_killed_at_load() -> None:
    """A constant whose evaluation never ends (10**10**9) is killed while loading."""
    with pytest.raises(SandboxError, match="CPU-time limit|wall-clock"):
        load_functions("X = 10 ** 10 ** 9\n", limits=FAST)


def _raw_worker(source: str, names: list[str]) -> WorkerProcess:
    """A worker loaded with UNCHECKED code: tests the second line of defence alone."""
    w = WorkerProcess(FAST)
    w.request(
        {
            "op": "init",
            "source": source,
            "functions": names,
            "modules": ["np"],
            "policy": worker_policy(),
            "limits": FAST.as_plain(),
            "cloud_api": False,
        },
        [],
        what="load",
        timeout_s=10,
    )
    return w


@pytest.mark.parametrize(
    ("source", "fragment"),
    [
        ("def f():\n    import os\n    return 0\n", "ImportError"),
        ("def f():\n    import numpy\n    return 0\n", "ImportError"),
        ("def f():\n    from numpy import lib\n    return 0\n", "ImportError"),
        ("def f():\n    return open('/tmp/x', 'w')\n", "NameError: name 'open' is not defined"),
        ("def f():\n    return np.load('/etc/passwd')\n", "AttributeError"),
        ("def f():\n    return np.lib\n", "AttributeError"),
        ("def f():\n    return getattr(np, 'lib')\n", "NameError"),
    ],
)
def test_runtime_namespace_is_restricted_even_without_the_check(source: str, fragment: str) -> None:
    """If the static check were bypassed, the worker's namespace still lacks imports, files
    and unlisted numpy attributes."""
    w = _raw_worker(source, ["f"])
    try:
        with pytest.raises(SandboxError, match=fragment):
            w.request(
                {"op": "call", "name": "f", "mode": "cost", "args": []}, [], what="f", timeout_s=5
            )
    finally:
        w.close()


HOSTILE_WORKERS = {
    "nan_json": 'b = b\'{"ok": true, "values": [NaN]}\'',
    "pickle": "import pickle; b = pickle.dumps({'ok': True})",
    "not_dict": "b = b'[1, 2]'",
    "extra_payload": 'b = b\'{"ok": true, "values": [1.0], "payload": [5]}\'',
    "huge_header": "b = None",
    "deep_json": "b = b'[' * 200000",
    "huge_int": "b = b'{\"ok\": true, \"functions\": [\"f\"], \"x\": 1' + b'7' * 4000 + b'}'",
    "huge_int_value": "b = b'{\"ok\": true, \"functions\": [\"f\"], \"values\": [1' + b'7' * 4000 + b']}'",
    "float_overflow": "b = b'{\"ok\": true, \"functions\": [\"f\"], \"values\": [1e999]}'",
    "empty_objects_16mib": "b = b'[' + b'{},' * (16 << 20 // 3) + b'{}]'",
    "many_small_containers": "b = b'{\"ok\": true, \"values\": [' + b'[],' * 15000 + b'[]]}'",
    "unknown_field": "b = b'{\"ok\": true, \"functions\": [\"f\"], \"eval\": \"x\"}'",
    "container_in_values": "b = b'{\"ok\": false, \"error\": [\"x\"]}'",
}


@pytest.mark.parametrize("kind", sorted(HOSTILE_WORKERS))
def test_parent_rejects_malformed_replies(
    kind: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A worker that lies (NaN in JSON, a pickle, extra bytes, a giant header) is killed and
    nothing it sent is interpreted beyond JSON."""
    script = tmp_path / "evil_worker.py"
    sentinel = tmp_path / "unpickled"
    script.write_text(
        "import os, struct, sys\n"
        "os.read(0, 1 << 20)\n"
        f"{HOSTILE_WORKERS[kind]}\n"
        "if b is None:\n"
        "    os.write(1, struct.pack('>I', 1 << 31)); sys.exit(0)\n"
        "os.write(1, struct.pack('>I', len(b)) + b + b'x' * 5)\n"
        "import time; time.sleep(5)\n"
    )
    monkeypatch.setattr(process_mod, "WORKER_SCRIPT", script)
    with pytest.raises(SandboxError, match="malformed reply"):
        load_functions("def f():\n    return 0\n", limits=FAST)
    assert not sentinel.exists()


def test_parent_memory_stays_bounded_whatever_the_worker_sends(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A 16 MiB reply of empty objects, and one of 15 000 empty lists under the size cap, are
    refused without the parent allocating more than a few MiB (json.loads would build
    millions of objects, ~400 MiB)."""
    import tracemalloc

    for kind in ("empty_objects_16mib", "many_small_containers"):
        script = tmp_path / f"evil_{kind}.py"
        script.write_text(
            "import os, struct, sys\n"
            "os.read(0, 1 << 20)\n"
            f"{HOSTILE_WORKERS[kind]}\n"
            "os.write(1, struct.pack('>I', len(b)) + b)\n"
            "import time; time.sleep(5)\n"
        )
        monkeypatch.setattr(process_mod, "WORKER_SCRIPT", script)
        tracemalloc.start()
        try:
            with pytest.raises(SandboxError, match="malformed reply"):
                load_functions("def f():\n    return 0\n", limits=FAST)
            _, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
        assert peak < 8 * 1024 * 1024, f"{kind}: the parent allocated {peak / 2**20:.1f} MiB"


def test_parent_state_is_unchanged_after_everything(tmp_path: Path) -> None:
    """A run of refused and failing code leaves no file, the same cwd, pid and modules."""
    sentinel = tmp_path / "pwned"
    pid, cwd, mods = os.getpid(), os.getcwd(), set(sys.modules)
    for code in (
        f"def f():\n    open({str(sentinel)!r}, 'w')\n    return 0\n",
        f"def f():\n    np.save({str(sentinel)!r}, np.zeros(3))\n    return 0\n",
        f"def f(m):\n    cv2.imwrite({str(sentinel)!r}, m)\n    return m\n",
    ):
        with pytest.raises(SandboxError):
            load_functions(code)
    assert not sentinel.exists()
    assert (os.getpid(), os.getcwd()) == (pid, cwd)
    assert not {
        m for m in set(sys.modules) - mods if m in ("os.path", "subprocess", "socket", "pickle")
    }


def test_code_hidden_in_a_comment_does_not_run() -> None:
    """A form feed in a comment is no line end for Python: the redefinition after it is comment,
    and the worker runs the function the check saw."""
    code = "def f():\n    return 0.0\n# note\x0cdef f(): return 1.0\n"
    with load_functions(code, required=["f"], limits=FAST) as module:
        assert module.call("f") == 0.0


ARRAY_CLASS_CODE = """
def over_raw_bytes():
    a = np.ndarray((1,), dtype='O', buffer=np.full(1, 0x4141414141, np.int64))
    return float(a[0] is None)

def over_raw_bytes_via_type():
    cls = type(np.zeros(1))
    a = cls((1,), 'O', np.full(1, 0x4141414141, np.int64))
    return float(a[0] is None)

def honest_uses():
    x = np.zeros((2, 3))
    fresh = np.ndarray((2, 3))
    ok = (
        isinstance(x, np.ndarray)
        and isinstance(x.T, type(x))
        and type(x) == np.ndarray
        and issubclass(type(x), np.ndarray)
        and not isinstance([1.0], np.ndarray)
        and fresh.shape == (2, 3)
        and isinstance(fresh, np.ndarray)
    )
    return 1.0 if ok else 0.0
"""


@pytest.mark.parametrize("name", ["over_raw_bytes", "over_raw_bytes_via_type"])
def test_arrays_cannot_be_laid_over_raw_bytes(name: str) -> None:
    """An object array over chosen bytes would dereference them as a pointer (SIGSEGV at
    0x4141414141, or a forged object): np.ndarray and type(array) refuse ``buffer``. (The
    static check refuses the 'O' dtype first, see below; this is the worker's layer alone.)"""
    w = _raw_worker(ARRAY_CLASS_CODE, ["over_raw_bytes", "over_raw_bytes_via_type", "honest_uses"])

    def call(fn: str) -> object:
        reply, _ = w.request(
            {"op": "call", "name": fn, "mode": "cost", "args": []}, [], what=fn, timeout_s=5
        )
        return reply["values"][0]

    try:
        with pytest.raises(SandboxError, match="cannot take buffer, offset or strides"):
            call(name)
        assert w.alive
        assert call("honest_uses") == 1.0
    finally:
        w.close()


def test_object_dtype_code_is_refused_statically() -> None:
    """The same code never reaches a worker: its 'O' dtype strings are refused by the check."""
    with pytest.raises(SandboxError, match="names an object dtype"):
        load_functions(ARRAY_CLASS_CODE, limits=FAST)


@pytest.mark.parametrize(
    "body",
    [
        "a = np.array([None, 1])",
        "a = np.empty(1, dtype='O')\n    a[0] = a\n    a + a",
        "a = np.ndarray((1,), 'O')",
        "a = np.concatenate([np.zeros(1), [None]])",
    ],
)
def test_worker_refuses_object_arrays_even_without_the_check(body: str) -> None:
    """numpy functions (and np.ndarray) in the worker refuse to hand out an array of Python
    objects, the root of forged pointers and of the self-referencing segfault."""
    w = _raw_worker(f"def f():\n    {body}\n    return 0.0\n", ["f"])
    try:
        with pytest.raises(SandboxError, match="array of Python objects"):
            w.request({"op": "call", "name": "f", "mode": "cost", "args": []}, [], what="f", timeout_s=5)
        assert w.alive
    finally:
        w.close()
