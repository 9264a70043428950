"""The sandbox for model-written code: a static allow-list check, then isolated execution.

Model-written code is hostile until proven otherwise and never runs in our process. It is
first parsed (never executed) and checked against an allow-list; code that passes runs in a
fresh worker process with resource limits; answers cross back only as plain data.

Refusal categories of the static check (:func:`check_code`), each reported with its line:

1. **Syntax errors** — reported with the line and the offending text.
2. **Imports** — every ``import`` and ``from … import`` is refused, except exactly
   ``import numpy as np``, ``import cv2`` and ``import math``, which are tolerated (replaced
   by ``pass``) because those names are pre-bound anyway.
3. **Dunder names and attributes** — any name starting with ``__`` and any attribute starting
   with ``_`` (``__class__``, ``__subclasses__``, ``__globals__``, ``__builtins__``,
   ``__import__``, ``__dict__``, ``__loader__``, ``_core`` …).
4. **Dangerous builtins** — ``open``, ``exec``, ``eval``, ``compile``, ``globals``, ``locals``,
   ``vars``, ``dir``, ``getattr``/``setattr``/``delattr``/``hasattr`` (refused entirely:
   attributes must be written literally), ``input``, ``breakpoint``, ``help``, ``memoryview``,
   ``bytearray``, ``id``, ``hash``, ``exit``/``quit``, ``object``, ``super``, ``classmethod``,
   ``staticmethod``, ``property``, ``SystemExit``/``KeyboardInterrupt``/``BaseException``,
   and ``type`` with anything but one argument. Any other name that is neither defined in the
   code, nor a safe builtin, nor ``np``/``cv2``/``math``/a provided function, is refused as
   undefined (so a typo is caught before a run).
5. **Introspection attributes** on any value — frame, generator, coroutine, traceback and
   code attributes (prefixes ``gi_``, ``ag_``, ``cr_``, ``f_``, ``tb_``, ``co_``, ``func_``,
   ``im_``), ``mro``, and ``format``/``format_map`` (``"{0.__class__}".format(x)`` reads
   attributes; f-strings are allowed because their expressions are checked like any code).
6. **File, memory and process attributes** on any value — ``tofile``, ``dump(s)``,
   ``load(s)``, ``save*``, ``resize`` (in place, under views), ``savetxt``, ``loadtxt``, ``genfromtxt``, ``fromfile``, ``memmap``,
   ``ctypes``, ``ctypeslib``, ``lib``, ``distutils``, ``f2py``, ``testing``, ``DataSource``,
   ``imwrite``/``imread``/``imdecode``/``imencode``, ``VideoCapture``/``VideoWriter``,
   ``utils``, ``system``, ``popen``, ``fork``, ``spawn``, ``modules``, ``os``, ``sys``, …
7. **Module attributes outside the allow-list** — ``np.X``, ``np.linalg.X``, ``cv2.X`` and
   ``math.X`` must be listed in :mod:`geomanip.sandbox.policy` (array maths, linear algebra,
   image processing on arrays; no I/O, no submodules but ``np.linalg``, no ``np.random``).
   A module may only appear as ``np.<name>`` — never as a value (``m = np``, ``f(np)``), and
   its attributes can never be assigned or deleted; ``np``, ``cv2``, ``math`` and the provided
   functions cannot be rebound.
8. **Memory and load time** — assigning to or deleting any attribute (``a.strides = …``);
   the memory attributes ``strides``, ``data``, ``base``, ``view``, ``getfield``/``setfield``,
   ``frombuffer`` …; object dtypes (a string numpy reads as holding objects, ``"O"``,
   ``"object"``, ``"i8,O"``, and builtin classes such as ``list`` given to ``np.*`` or
   ``.astype``); non-constant default values and annotations (they run when the ``def``
   runs).
9. **Statements** — ``class``, ``global``, ``nonlocal``, ``async``/``await``, generators
   (``yield``; generator *expressions* are fine), ``with``, ``match``, ``except*``,
   decorators. Lambdas, comprehensions, loops, ``try``/``except``, f-strings, nested helper
   functions are all allowed.
10. **Module level** — only function definitions, docstrings/literals, ``pass`` and
   assignments of constants (literals, containers and arithmetic of them, ``np.pi``); any other
   statement must move into a function. A function defined twice is refused.
11. **Required functions** — names the caller requires but the code does not define.

Refusals and failures at run time (each a :class:`~geomanip.errors.SandboxError`, the worker
killed where noted, the parent untouched):

* an exception in the code (with the type, message and the line in the model's code);
* a cost that is not a finite number ≥ 0 (NaN, inf, negative, None, a string, an array of
  more than one element, a bool), or a mask of the wrong shape or a non-numeric dtype;
* a CPU-time overrun (RLIMIT_CPU per request → SIGXCPU, killed), a wall-clock overrun
  (process group killed), memory beyond RLIMIT_AS (MemoryError, or killed), too-deep
  recursion, a crash, or a malformed reply (killed).

Isolation (see :mod:`geomanip.sandbox.jail` and :mod:`geomanip.sandbox.process`). The worker
is designed as if model code ran as arbitrary native code in it (numpy hands out
memory-unsafe operations, so the checks above are only the first wall):

* **the kernel jail**, on by default: bubblewrap's PID, mount, network, IPC and UTS namespaces
  (the worker dies with its parent, and every process of its namespace with it); after the
  imports and before the first line of model code, ``chroot`` into an empty directory, an
  unprivileged uid/gid (65534 under a root parent; ``setgroups([])``; no capabilities),
  ``no_new_privs`` and a seccomp allow-list (read/write/close on held descriptors, memory,
  futex, clocks, signal return, its own CPU limit, exit): open/stat and friends fail with
  EPERM, anything else — create, delete, rename, socket, connect, fork, clone, exec, kill,
  ptrace, prlimit of another process, setuid, mount, unshare — kills the worker (SIGSYS, a
  :class:`~geomanip.errors.SandboxError`). Where the jail cannot be set up no model code runs;
  ``Limits(jail=False)`` / ``--unsafe-no-jail`` is the loud opt-out;
* a fresh ``python -I -B`` worker in its own session with a minimal environment; restricted
  builtins (``print`` is a no-op) and ``np``/``cv2``/``math`` bound to namespaces holding only
  the allowed attributes, numpy's functions refusing object-array results; ``np.ndarray`` and
  ``type(array)`` a stand-in class that refuses ``buffer``/``offset``/``strides``;
* RLIMIT_AS, RLIMIT_CPU, RLIMIT_NOFILE = 4, RLIMIT_FSIZE = 0, RLIMIT_NPROC = 0,
  RLIMIT_CORE = 0.

The boundary: inputs are sent as raw bytes (copies); replies are JSON parsed with hard limits
(:mod:`geomanip.sandbox.reply`: size per request, at most 8 containers, depth 3, integers of
at most 20 digits, finite floats, typed fields) and raw bytes whose length the parent chose. The parent never imports, unpickles or evaluates
anything from the worker, and re-validates every cost.

Public API:

* :func:`check_code` — the static check alone.
* :func:`load_functions` → :class:`SandboxModule` (a context manager; ``.functions[name]``,
  ``.call``, ``.evaluate`` (batched poses), ``.call_mask``, ``.directive``, ``.close``).
* :class:`CostCodeSession` — the paper's cost-code mode: clouds shipped once, ``evaluate``
  many poses (B, 4, 4) or decision vectors (B, 6) per request.
* :func:`run_mask_function` — the paper's ``segment_object(mask)``.
* :class:`CloudData`, :class:`Directive`, :class:`Limits`.
"""

from geomanip.sandbox.check import CheckedCode, check_code
from geomanip.sandbox.costcode import CostCodeSession, poses_from_x
from geomanip.sandbox.limits import Limits
from geomanip.sandbox.mask import run_mask_function
from geomanip.sandbox.module import CloudData, Directive, SandboxModule, load_functions

__all__ = [
    "CheckedCode",
    "CloudData",
    "CostCodeSession",
    "Directive",
    "Limits",
    "SandboxModule",
    "check_code",
    "load_functions",
    "poses_from_x",
    "run_mask_function",
]
