"""The built-in program library: hand-written constraint programs, one text file per task.

Programs live at ``programs/<suite>/<task>.txt`` in the paper's text format and are parsed
with the core parser (:func:`geomanip.program.text.parse_program`). They are generic in the
paper's sense — parts and relations between them, no coordinates and no simulator state — so
one program serves every layout (seed) and every camera of a task.

The library root is, in order: the ``root`` argument, the ``GEOMANIP_PROGRAMS`` environment
variable, or the repository's ``programs/`` folder.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from geomanip.errors import ConfigError, ProgramError
from geomanip.program.ir import TaskProgram

LIBRARY_SOURCE = "library"
"""The ``source`` of every library program (an LLM planner's is ``"llm"``)."""


def library_root(root: str | Path | None = None) -> Path:
    """The folder holding ``<suite>/<task>.txt``."""
    if root is not None:
        return Path(root)
    env = os.environ.get("GEOMANIP_PROGRAMS")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[3] / "programs"


@dataclass(frozen=True)
class LibraryProgram:
    """A program from the library.

    Attributes:
        suite: e.g. ``"metaworld"``.
        task: e.g. ``"basketball"``.
        program: the parsed program.
        text: the file's text, as written.
        path: where it was read from.
        source: always ``"library"``.
    """

    suite: str
    task: str
    program: TaskProgram
    text: str
    path: Path
    source: str = LIBRARY_SOURCE


def suites(root: str | Path | None = None) -> tuple[str, ...]:
    """The suites in the library, sorted."""
    base = library_root(root)
    if not base.is_dir():
        return ()
    return tuple(sorted(p.name for p in base.iterdir() if p.is_dir() and any(p.glob("*.txt"))))


def library_tasks(suite: str, root: str | Path | None = None) -> tuple[str, ...]:
    """The tasks with a program in ``suite``, sorted.

    Raises:
        ConfigError: the suite does not exist (the message lists the suites).
    """
    folder = library_root(root) / suite
    if not folder.is_dir():
        valid = ", ".join(suites(root)) or "(none)"
        raise ConfigError(
            f"no program suite {suite!r} under {library_root(root)}; suites: {valid}. "
            "Point GEOMANIP_PROGRAMS at the folder holding <suite>/<task>.txt (the "
            "repository's programs/ folder)"
        )
    return tuple(sorted(p.stem for p in folder.glob("*.txt")))


def load_program(suite: str, task: str, root: str | Path | None = None) -> LibraryProgram:
    """Read and parse ``programs/<suite>/<task>.txt``.

    Raises:
        ConfigError: no such suite or task (the message lists the valid ones).
        ProgramError: the file does not parse (with its path, line and column).
    """
    from geomanip.program.text import parse_program

    short = task.removesuffix("-v3")
    tasks = library_tasks(suite, root)
    if short not in tasks:
        raise ConfigError(
            f"no {suite} program for task {task!r}; tasks with a program: {', '.join(tasks)}"
        )
    path = library_root(root) / suite / f"{short}.txt"
    text = path.read_text(encoding="utf-8")
    try:
        program = parse_program(text)
    except ProgramError as exc:
        err = ProgramError(f"{path}: {exc}")
        err.line, err.column, err.expected = exc.line, exc.column, exc.expected
        raise err from exc
    return LibraryProgram(suite=suite, task=short, program=program, text=text, path=path)
