"""The exception hierarchy. Every error geomanip raises derives from :class:`GeomanipError`.

Errors are written for two readers: a person at a terminal and a language model in a repair
loop. Each says what was wrong and what would have been right; errors about names list the
valid names.
"""

from __future__ import annotations


class GeomanipError(Exception):
    """Root of every error raised by geomanip."""


class ConfigError(GeomanipError):
    """A configuration value or command-line argument is invalid."""


class ProgramError(GeomanipError):
    """A constraint program could not be parsed or is malformed.

    Attributes:
        line: 1-based line of the offending text (0 when unknown).
        column: 1-based column of the offending text (0 when unknown).
        expected: what the parser expected at that position.
    """

    def __init__(self, message: str, line: int = 0, column: int = 0, expected: str = "") -> None:
        self.line = line
        self.column = column
        self.expected = expected
        where = f"line {line}, column {column}: " if line else ""
        tail = f" (expected {expected})" if expected else ""
        super().__init__(f"{where}{message}{tail}")


class RelationError(GeomanipError):
    """A constraint description does not map to any supported relation."""


class GeometryError(GeomanipError):
    """A point cloud is degenerate (empty, too few points, collinear, non-finite)."""


class SolverError(GeomanipError):
    """A solver was given an invalid problem or failed in a way the caller must handle."""


class FlowError(GeomanipError):
    """A flow constraint is invalid or a stage machine ran away."""


class PerceptionError(GeomanipError):
    """A part could not be found or back-projected from the observation."""


class PartUnseenError(PerceptionError):
    """A part the scene has is not seen by the camera now (no visible pixel with valid depth:
    hidden behind another object, the hand or the fingers). Unlike a name no object answers
    to, it may be seen again, or be remembered from an earlier view."""


class EnvError(GeomanipError):
    """An environment could not be created, reset or stepped."""


class SandboxError(GeomanipError):
    """Model-written code was refused or failed inside the sandbox."""


class LLMError(GeomanipError):
    """A language-model endpoint failed, or its answer could not be used."""


class AgentError(GeomanipError):
    """The interactive agent (``geomanip serve``): a bad upload, a scene that cannot be
    loaded, an action that needs something the session does not have yet."""


class UploadError(AgentError):
    """An uploaded file is not what was asked for (the message says what was wrong and what
    would be right)."""
