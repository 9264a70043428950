"""Static check of model-written code: parse to an AST and walk it against an allow-list.

The check runs in the parent and never executes anything: it only parses. Every problem found
is reported (up to :data:`MAX_REPORTED`) with its line number, in words a model can act on::

    line 4: `import os` is not allowed; the names np, cv2 and math are already available

See :mod:`geomanip.sandbox` for the full list of refusal categories.
"""

from __future__ import annotations

import ast
import functools
import re
from collections.abc import Collection, Sequence
from dataclasses import dataclass

from geomanip.errors import SandboxError
from geomanip.sandbox.policy import (
    FORBIDDEN_NAMES,
    MODULE_ATTRIBUTES,
    MODULE_NAMES,
    MODULE_SUBMODULES,
    OBJECT_DTYPE_CLASSES,
    SAFE_BUILTINS,
    TOLERATED_IMPORTS,
    denied_attribute_reason,
)

MAX_CODE_CHARS = 200_000
"""Longest code text accepted (characters)."""
MAX_REPORTED = 12
"""Most problems listed in one refusal."""

_LINE = re.compile(r"[^\r\n]*(?:\r\n|\r|\n)|[^\r\n]+\Z")
"""One source line with its end, split exactly where Python's tokenizer ends lines (``\r\n``,
``\r``, ``\n``). ``str.splitlines`` also splits at form feeds, ``\x1c``-``\x1e``, ``\x85`` and
``\u2028``/``\u2029``, which Python keeps inside comments and strings: rejoining such pieces
with newlines would turn a checked comment into unchecked code."""

_REFUSED_NODES: dict[type[ast.AST], str] = {
    ast.Import: "imports are not allowed; the names np, cv2 and math are already available",
    ast.ImportFrom: "imports are not allowed; the names np, cv2 and math are already available",
    ast.Global: "`global` is not allowed; pass values as arguments and return results",
    ast.Nonlocal: "`nonlocal` is not allowed; pass values as arguments and return results",
    ast.ClassDef: "class definitions are not allowed; write plain functions",
    ast.AsyncFunctionDef: "async functions are not allowed; write plain functions",
    ast.Await: "`await` is not allowed",
    ast.AsyncFor: "`async for` is not allowed",
    ast.AsyncWith: "`async with` is not allowed",
    ast.Yield: "generators (`yield`) are not allowed; return a value (a list if needed)",
    ast.YieldFrom: "generators (`yield from`) are not allowed; return a value",
    ast.With: "`with` statements are not allowed",
    ast.Match: "`match` statements are not allowed; use if/elif",
    ast.TryStar: "`except*` is not allowed; use a plain try/except",
}

_ALLOWED_NODES: tuple[type[ast.AST], ...] = (
    ast.Module,
    ast.FunctionDef,
    ast.arguments,
    ast.arg,
    ast.Return,
    ast.Delete,
    ast.Assign,
    ast.AugAssign,
    ast.AnnAssign,
    ast.For,
    ast.While,
    ast.If,
    ast.Raise,
    ast.Try,
    ast.Assert,
    ast.Expr,
    ast.Pass,
    ast.Break,
    ast.Continue,
    ast.BoolOp,
    ast.NamedExpr,
    ast.BinOp,
    ast.UnaryOp,
    ast.Lambda,
    ast.IfExp,
    ast.Dict,
    ast.Set,
    ast.ListComp,
    ast.SetComp,
    ast.DictComp,
    ast.GeneratorExp,
    ast.Compare,
    ast.Call,
    ast.FormattedValue,
    ast.JoinedStr,
    ast.Constant,
    ast.Attribute,
    ast.Subscript,
    ast.Starred,
    ast.Name,
    ast.List,
    ast.Tuple,
    ast.Slice,
    ast.keyword,
    ast.comprehension,
    ast.ExceptHandler,
    ast.expr_context,
    ast.operator,
    ast.unaryop,
    ast.cmpop,
    ast.boolop,
)


@dataclass(frozen=True)
class CheckedCode:
    """Code that passed the static check.

    Attributes:
        source: the text the worker executes: the original with each tolerated import
            statement replaced by ``pass`` (line numbers unchanged).
        functions: names of the top-level functions, in order of definition.
        modules: which of ``np``, ``cv2``, ``math`` the code uses.
    """

    source: str
    functions: tuple[str, ...]
    modules: frozenset[str]


def _import_text(node: ast.Import | ast.ImportFrom) -> str:
    if isinstance(node, ast.Import):
        parts = [a.name + (f" as {a.asname}" if a.asname else "") for a in node.names]
        return "import " + ", ".join(parts)
    parts = [a.name + (f" as {a.asname}" if a.asname else "") for a in node.names]
    return f"from {'.' * node.level}{node.module or ''} import " + ", ".join(parts)


def _attribute_chain(node: ast.Attribute) -> tuple[ast.Name, list[str]] | None:
    """``np.linalg.norm`` → (Name np, ["linalg", "norm"]); None when not rooted at a name."""
    parts: list[str] = []
    cur: ast.expr = node
    while isinstance(cur, ast.Attribute):
        parts.append(cur.attr)
        cur = cur.value
    if isinstance(cur, ast.Name):
        return cur, parts[::-1]
    return None


def _is_constant_expr(node: ast.expr) -> bool:
    """Literals, containers of literals, arithmetic on them, names and module constants."""
    if isinstance(node, ast.Constant | ast.Name):
        return True
    if isinstance(node, ast.Tuple | ast.List | ast.Set):
        return all(_is_constant_expr(e) for e in node.elts)
    if isinstance(node, ast.Dict):
        return all(k is not None and _is_constant_expr(k) for k in node.keys) and all(
            _is_constant_expr(v) for v in node.values
        )
    if isinstance(node, ast.UnaryOp):
        return _is_constant_expr(node.operand)
    if isinstance(node, ast.BinOp):
        return _is_constant_expr(node.left) and _is_constant_expr(node.right)
    if isinstance(node, ast.Attribute):
        chain = _attribute_chain(node)
        return chain is not None and chain[0].id in MODULE_NAMES
    return False


def _is_static_annotation(node: ast.expr) -> bool:
    """Annotations are evaluated when the ``def`` runs: only names, module attributes,
    constants and subscripts/unions/tuples of them."""
    if isinstance(node, ast.Constant | ast.Name):
        return True
    if isinstance(node, ast.Attribute):
        return _attribute_chain(node) is not None
    if isinstance(node, ast.Subscript):
        return _is_static_annotation(node.value) and _is_static_annotation(node.slice)
    if isinstance(node, ast.Tuple | ast.List):
        return all(_is_static_annotation(e) for e in node.elts)
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.BitOr):
        return _is_static_annotation(node.left) and _is_static_annotation(node.right)
    return False


@functools.lru_cache(maxsize=4096)
def _is_object_dtype_text(text: str) -> bool:
    """Whether numpy reads ``text`` as a dtype holding Python objects ("O", "object", "i4,O")."""
    if len(text) > 64 or not text.strip():
        return False
    import warnings

    import numpy as np

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return bool(np.dtype(text).hasobject)
        except (TypeError, ValueError, SyntaxError, KeyError, OverflowError, MemoryError):
            return False


class _Checker(ast.NodeVisitor):
    def __init__(self, provided: Collection[str], skip: Collection[int] = ()) -> None:
        self.skip = frozenset(skip)
        self.problems: list[tuple[int, str]] = []
        self.provided = frozenset(provided)
        self.bound: set[str] = set()
        self.module_roots: set[int] = set()
        self.modules_used: set[str] = set()

    def refuse(self, node: ast.AST, message: str) -> None:
        self.problems.append((getattr(node, "lineno", 0), message))

    # --- names -------------------------------------------------------------------------------
    def _check_binding(self, node: ast.AST, name: str) -> None:
        if name.startswith("__"):
            self.refuse(node, f"the name `{name}` is not allowed (dunder names are reserved)")
        elif name in MODULE_NAMES:
            self.refuse(node, f"`{name}` cannot be rebound; it is the pre-imported module")
        elif name in self.provided:
            self.refuse(node, f"`{name}` cannot be rebound; it is a provided function")
        elif name in FORBIDDEN_NAMES or name == "type":
            self.refuse(node, f"`{name}` cannot be used as a name; choose another")

    def collect_bindings(self, tree: ast.AST) -> None:
        for node in ast.walk(tree):
            if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store | ast.Del):
                self.bound.add(node.id)
                self._check_binding(node, node.id)
            elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                self.bound.add(node.name)
                self._check_binding(node, node.name)
            elif isinstance(node, ast.arg):
                self.bound.add(node.arg)
                self._check_binding(node, node.arg)
            elif isinstance(node, ast.ExceptHandler) and node.name:
                self.bound.add(node.name)
                self._check_binding(node, node.name)

    def visit_Name(self, node: ast.Name) -> None:
        name = node.id
        if not isinstance(node.ctx, ast.Load):
            return
        if name in MODULE_NAMES:
            if id(node) not in self.module_roots:
                self.refuse(node, f"`{name}` may only be used as {name}.<function>, not as a value")
            return
        if name.startswith("__"):
            self.refuse(node, f"the name `{name}` is not allowed (dunder names are reserved)")
            return
        if name in self.bound or name in SAFE_BUILTINS or name in self.provided:
            return
        if name in FORBIDDEN_NAMES:
            self.refuse(node, f"`{name}` is not allowed: {FORBIDDEN_NAMES[name]}")
            return
        available = ", ".join(sorted(MODULE_NAMES | self.provided))
        self.refuse(
            node,
            f"the name `{name}` is not defined; define it in the code, or use one of: {available} "
            "and the basic builtins (abs, min, max, sum, len, range, float, ...)",
        )

    # --- attributes ----------------------------------------------------------------------------
    def visit_Attribute(self, node: ast.Attribute) -> None:
        if not isinstance(node.ctx, ast.Load):
            self.refuse(
                node,
                f"assigning to or deleting the attribute `.{node.attr}` is not allowed; build a "
                "new value (np.reshape, np.copy, a new array) instead of changing an object",
            )
        chain = _attribute_chain(node)
        if chain is not None and chain[0].id in MODULE_NAMES and chain[0].id not in self.bound:
            root, parts = chain
            self.module_roots.add(id(root))
            self._check_module_chain(node, root.id, parts)
            if not isinstance(node.ctx, ast.Load):
                self.refuse(node, f"`{root.id}.{'.'.join(parts)}` cannot be assigned or deleted")
            return
        reason = denied_attribute_reason(node.attr)
        if reason is not None:
            self.refuse(node, f"the attribute `.{node.attr}` is not allowed: {reason}")
        self.generic_visit(node)

    def _check_module_chain(self, node: ast.AST, module: str, parts: list[str]) -> None:
        self.modules_used.add(module)
        first = parts[0]
        subs = MODULE_SUBMODULES.get(module, {})
        if first in subs:
            if len(parts) < 2:
                self.refuse(
                    node, f"`{module}.{first}` may only be used as {module}.{first}.<function>"
                )
                return
            if parts[1] not in subs[first]:
                names = ", ".join(sorted(subs[first]))
                self.refuse(
                    node,
                    f"`{module}.{first}.{parts[1]}` is not available; {module}.{first} offers: {names}",
                )
                return
            rest = parts[2:]
        elif first in MODULE_ATTRIBUTES[module]:
            rest = parts[1:]
        else:
            self.refuse(node, self._module_attr_message(module, first))
            return
        for attr in rest:
            reason = denied_attribute_reason(attr)
            if reason is not None:
                self.refuse(node, f"the attribute `.{attr}` is not allowed: {reason}")

    @staticmethod
    def _module_attr_message(module: str, attr: str) -> str:
        if attr.startswith("_"):
            return f"`{module}.{attr}` is not allowed (private and dunder attributes are refused)"
        hint = {
            "np": "np offers array maths (np.mean, np.cov, np.linalg.norm, np.cross, ...), no file, "
            "memory or submodule access",
            "cv2": "cv2 offers image processing on arrays (cv2.Canny, cv2.findContours, cv2.dilate, "
            "...), no image or video I/O",
            "math": "math offers its public functions and constants",
        }[module]
        return f"`{module}.{attr}` is not available; {hint}"

    # --- statements and calls ------------------------------------------------------------------
    def visit_Call(self, node: ast.Call) -> None:
        is_type = isinstance(node.func, ast.Name) and node.func.id == "type"
        if is_type and (len(node.args) != 1 or node.keywords):
            self.refuse(node, "`type` may only be called with one argument, type(x)")
        self._check_dtype_arguments(node)
        self.generic_visit(node)

    def _check_dtype_arguments(self, node: ast.Call) -> None:
        """Object arrays hold raw pointers: refuse the ways to ask numpy for one by name."""
        func = node.func
        chain = _attribute_chain(func) if isinstance(func, ast.Attribute) else None
        to_numpy = (chain is not None and chain[0].id in MODULE_NAMES) or (
            isinstance(func, ast.Attribute) and func.attr == "astype"
        )
        values = [*node.args, *(k.value for k in node.keywords)]
        for v in values:
            if (
                to_numpy
                and isinstance(v, ast.Name)
                and v.id in OBJECT_DTYPE_CLASSES
                and v.id not in self.bound
            ):
                self.refuse(
                    v,
                    f"`{v.id}` given to numpy would make an object array, which is not allowed; "
                    "use a number dtype (float, int, bool, np.float64, ...)",
                )

    def visit_Constant(self, node: ast.Constant) -> None:
        if isinstance(node.value, str) and _is_object_dtype_text(node.value):
            self.refuse(
                node,
                f"the string {node.value!r} names an object dtype, which is not allowed; use a "
                "number dtype (\"float64\", \"int32\", \"bool\", ...)",
            )

    def _check_signature(self, node: ast.FunctionDef | ast.Lambda, what: str) -> None:
        """Defaults and annotations run when the ``def`` runs (at load time): constants only."""
        args = node.args
        for default in [*args.defaults, *(d for d in args.kw_defaults if d is not None)]:
            if not _is_constant_expr(default):
                self.refuse(
                    default,
                    f"default values of {what} must be constants (numbers, strings, None, tuples "
                    "of them); compute the value inside the function instead",
                )
        if isinstance(node, ast.FunctionDef):
            every = [*args.posonlyargs, *args.args, *args.kwonlyargs, args.vararg, args.kwarg]
            notes = [a.annotation for a in every if a is not None and a.annotation is not None]
            if node.returns is not None:
                notes.append(node.returns)
            for note in notes:
                if not _is_static_annotation(note):
                    self.refuse(
                        note,
                        f"annotations of {what} must be names or constants (float, np.ndarray); "
                        "they run when the function is defined",
                    )

    def visit_FunctionDef(self, node: ast.FunctionDef) -> None:
        if node.decorator_list:
            self.refuse(node, f"decorators on `{node.name}` are not allowed (they run at load time)")
        self._check_signature(node, f"`{node.name}`")
        self.generic_visit(node)

    def visit_Lambda(self, node: ast.Lambda) -> None:
        self._check_signature(node, "a lambda")
        self.generic_visit(node)

    def visit_comprehension(self, node: ast.comprehension) -> None:
        if node.is_async:
            self.refuse(node.target, "async comprehensions are not allowed")
        self.generic_visit(node)

    def generic_visit(self, node: ast.AST) -> None:
        if id(node) in self.skip:
            return
        refused = _REFUSED_NODES.get(type(node))
        if refused is not None:
            if isinstance(node, ast.Import | ast.ImportFrom):
                self.refuse(
                    node,
                    f"`{_import_text(node)}` is not allowed; the names np, cv2 and "
                    "math are already available (write np.sqrt, math.pi, cv2.Canny)",
                )
            else:
                self.refuse(node, refused)
            return
        if not isinstance(node, _ALLOWED_NODES):
            self.refuse(node, f"`{type(node).__name__}` syntax is not allowed")
            return
        super().generic_visit(node)


def _strip_tolerated_imports(tree: ast.Module, lines: list[str]) -> list[ast.stmt]:
    """Replace each tolerated import with ``pass`` in ``lines``; returns the ones replaced.

    ``lines`` are Python's lines (see :data:`_LINE`); AST column offsets count UTF-8 bytes, so
    the replacement is made on the line's bytes (a character slice would land elsewhere when
    non-ASCII text precedes the import on its line).
    """
    stripped: list[ast.stmt] = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Import) or node.lineno != node.end_lineno:
            continue
        if _import_text(node) not in TOLERATED_IMPORTS or node.end_col_offset is None:
            continue
        i = node.lineno - 1
        line = lines[i].encode("utf-8")
        start, end = node.col_offset, node.end_col_offset
        lines[i] = (line[:start] + b"pass".ljust(end - start) + line[end:]).decode("utf-8")
        stripped.append(node)
    return stripped


class _PassForStripped(ast.NodeTransformer):
    """The checked tree as the worker's text must parse: each stripped import a ``pass``."""

    def __init__(self, stripped: Collection[int]) -> None:
        self.stripped = stripped

    def visit_Import(self, node: ast.Import) -> ast.AST:
        return ast.Pass() if id(node) in self.stripped else node


def check_code(
    code: str, *, provided: Collection[str] = (), required: Sequence[str] | None = None
) -> CheckedCode:
    """Parse ``code`` and check it against the sandbox policy.

    Args:
        code: model-written Python text.
        provided: names of the functions the worker provides (``get_point_cloud``, ...).
        required: top-level functions the code must define.

    Returns:
        The checked code, ready to send to a worker.

    Raises:
        SandboxError: listing every refused construct with its line number.
    """
    try:
        return _check(code, provided, required)
    except RecursionError:
        # ast.parse accepts a few hundred levels more than a recursive walk of the tree can
        # visit (a sum of ~1000 terms is a BinOp chain that deep).
        raise SandboxError(
            "model-written code was refused: an expression is nested too deeply to check; "
            "split long sums and chains into several statements"
        ) from None


def _check(
    code: str, provided: Collection[str], required: Sequence[str] | None
) -> CheckedCode:
    """:func:`check_code` without the guard against too-deep trees."""
    if not isinstance(code, str):
        raise SandboxError(f"code must be a string, got {type(code).__name__}")
    if len(code) > MAX_CODE_CHARS:
        raise SandboxError(
            f"code is {len(code)} characters long; at most {MAX_CODE_CHARS} are accepted"
        )
    try:
        tree = ast.parse(code, filename="<model code>", mode="exec")
    except SyntaxError as exc:
        text = (exc.text or "").strip()
        where = f": `{text}`" if text else ""
        raise SandboxError(f"line {exc.lineno or 0}: syntax error, {exc.msg}{where}") from None
    except (ValueError, RecursionError, MemoryError) as exc:
        raise SandboxError(f"code could not be parsed: {type(exc).__name__}: {exc}") from None

    lines = _LINE.findall(code)
    stripped = {id(n) for n in _strip_tolerated_imports(tree, lines)}
    checker = _Checker(provided, stripped)
    checker.collect_bindings(tree)

    functions: list[str] = []
    first_line: dict[str, int] = {}
    for stmt in tree.body:
        if id(stmt) in stripped:
            continue
        if isinstance(stmt, ast.FunctionDef):
            if stmt.name in first_line:
                checker.refuse(
                    stmt,
                    f"function `{stmt.name}` is defined twice (first on line {first_line[stmt.name]}); "
                    "give each function its own name",
                )
            else:
                first_line[stmt.name] = stmt.lineno
                functions.append(stmt.name)
        elif isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant):
            pass  # a docstring or a bare literal
        elif isinstance(stmt, ast.Pass):
            pass
        elif isinstance(stmt, ast.Assign | ast.AnnAssign) and stmt.value is not None:
            if isinstance(stmt, ast.AnnAssign) and not _is_static_annotation(stmt.annotation):
                checker.refuse(
                    stmt, "annotations at module level must be names or constants; they run at load"
                )
            if not _is_constant_expr(stmt.value):
                checker.refuse(
                    stmt,
                    "only constants may be assigned at module level (numbers, strings, lists of "
                    "them, np.pi); move computations into a function",
                )
        elif type(stmt) not in _REFUSED_NODES:
            checker.refuse(
                stmt,
                "only function definitions and constant assignments are allowed at module level; "
                "move this statement into a function",
            )
        checker.visit(stmt)

    if required is not None:
        missing = [name for name in required if name not in first_line]
        if missing:
            have = ", ".join(functions) or "(no functions)"
            checker.problems.append(
                (
                    0,
                    f"required function(s) {', '.join(f'`{m}`' for m in missing)} not defined; the code defines: {have}",
                )
            )

    if checker.problems:
        problems = sorted(set(checker.problems))
        shown: list[str] = [
            f"line {ln}: {msg}" if ln else msg for ln, msg in problems[:MAX_REPORTED]
        ]
        more = len(problems) - MAX_REPORTED
        if more > 0:
            shown.append(f"... and {more} more problem(s)")
        raise SandboxError("model-written code was refused:\n" + "\n".join(shown))

    source = "".join(lines)
    # The worker runs ``source``, not the tree checked above: it must parse to that tree.
    expected = ast.dump(_PassForStripped(stripped).visit(tree))
    try:
        same = ast.dump(ast.parse(source, filename="<model code>", mode="exec")) == expected
    except (SyntaxError, ValueError):
        same = False
    if not same:
        raise SandboxError(
            "model-written code was refused: its text could not be prepared for the worker "
            "without changing what it does; remove the imports (np, cv2 and math are already "
            "available)"
        )
    return CheckedCode(
        source=source, functions=tuple(functions), modules=frozenset(checker.modules_used)
    )
