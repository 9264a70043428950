"""geomanip.program — the constraint-program language.

* :mod:`~geomanip.program.ir` — the typed IR (``TaskProgram`` → ``Stage`` → ``Constraint`` →
  ``GeometricRef``).
* :mod:`~geomanip.program.text` — the paper's text form: :func:`parse_program`,
  :func:`parse_programs`, :func:`print_program`.
* :mod:`~geomanip.program.markdown` — :func:`extract_program` / :func:`read_answer` for model
  answers in any layout (text, Markdown, flows at the end, cost code, JSON); :func:`layout_of`.
* :mod:`~geomanip.program.codeform` — programs recovered from the paper's cost-code form.
* :mod:`~geomanip.program.refs` — :func:`parse_ref`, :func:`parse_part`.
* :mod:`~geomanip.program.jsonform` — JSON form and its published JSON Schema.
* :mod:`~geomanip.program.normalize`, :mod:`~geomanip.program.validate` — normalisation and
  well-formedness.
"""

from geomanip.program.ir import (
    DEFAULT_GEOMETRY,
    DEFAULT_PART,
    ROBOT_OBJECT,
    Constraint,
    ConstraintKind,
    FlowConstraint,
    GeometricRef,
    PartRef,
    Stage,
    StageKind,
    TaskProgram,
)
from geomanip.program.jsonform import (
    check_json,
    from_json_text,
    program_from_json,
    program_schema,
    program_to_json,
    to_json_text,
)
from geomanip.program.markdown import (
    LAYOUTS,
    Reading,
    extract_program,
    extract_programs,
    layout_of,
    read_answer,
)
from geomanip.program.normalize import normalize_program, normalize_segment, normalize_text
from geomanip.program.refs import (
    GEOMETRY_WORDS,
    is_canonical_part,
    is_canonical_ref,
    is_geometry_word,
    parse_part,
    parse_ref,
)
from geomanip.program.text import parse_program, parse_programs, print_program, print_programs
from geomanip.program.validate import validate_program
from geomanip.program.vocab import TUPLE_TYPES, TupleType, resolve_tuple_type

__all__ = [
    "DEFAULT_GEOMETRY",
    "DEFAULT_PART",
    "GEOMETRY_WORDS",
    "LAYOUTS",
    "ROBOT_OBJECT",
    "TUPLE_TYPES",
    "Constraint",
    "ConstraintKind",
    "FlowConstraint",
    "GeometricRef",
    "PartRef",
    "Reading",
    "Stage",
    "StageKind",
    "TaskProgram",
    "TupleType",
    "check_json",
    "extract_program",
    "extract_programs",
    "from_json_text",
    "is_canonical_part",
    "is_canonical_ref",
    "is_geometry_word",
    "layout_of",
    "normalize_program",
    "normalize_segment",
    "normalize_text",
    "parse_part",
    "parse_program",
    "parse_programs",
    "parse_ref",
    "print_program",
    "program_from_json",
    "program_schema",
    "program_to_json",
    "read_answer",
    "print_programs",
    "resolve_tuple_type",
    "to_json_text",
    "validate_program",
]
