"""One exception hierarchy for safetouch, rooted in :class:`SafetouchError`.

Errors caused by bad input are also :class:`ValueError` subclasses, so callers that
already catch ``ValueError`` keep working.
"""

from __future__ import annotations


class SafetouchError(Exception):
    """Base class of every error safetouch raises on purpose."""


class RobotDescriptionError(SafetouchError, ValueError):
    """A robot description (TOML) is malformed or physically inconsistent.

    The message names the file, the field and what is wrong, e.g.
    ``cora.toml: joint[2].axis: not a unit vector (norm 1.2)``.
    """

    def __init__(self, source: str, field: str, problem: str) -> None:
        self.source = source
        self.field = field
        self.problem = problem
        where = f"{source}: {field}" if field else source
        super().__init__(f"{where}: {problem}")


class UnknownRobotError(SafetouchError, ValueError):
    """A robot name that is neither a shipped robot nor an existing file."""


class JointInputError(SafetouchError, ValueError):
    """A joint configuration of the wrong shape, or with NaN or inf in it."""
