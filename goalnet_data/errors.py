"""The goalnet exception hierarchy.

Messages name the file, record and field (or value) that could not be used. Bad *arguments* to a library
function raise plain ``ValueError``; bad *data* raise a subclass of :class:`GoalnetError`.
"""

from __future__ import annotations


class GoalnetError(Exception):
    """Base class of every error goalnet raises about data or artifacts."""


class SourceFormatError(GoalnetError):
    """An input file (nuScenes table, map, MCAP log) does not match its format."""

    def __init__(self, path: str, record: str, field: str, problem: str) -> None:
        """Build a one-line message naming ``path``, ``record`` and ``field``."""
        self.path = path
        self.record = record
        self.field = field
        self.problem = problem
        parts = (_one_line(path, 4096), _one_line(record, 200), _one_line(field, 200), _one_line(problem, 4000))
        super().__init__("{}: record {}: field {}: {}".format(*parts))


def _one_line(text: str, limit: int) -> str:
    """``text`` with line breaks escaped and cut to ``limit`` characters: input-borne names stay on one line."""
    out = str(text).replace("\r", "\\r").replace("\n", "\\n")
    return out if len(out) <= limit else out[:limit] + "..."


class SchemaVersionError(GoalnetError):
    """An artifact carries a schema version this code does not support."""


class MapError(GoalnetError):
    """A lane map cannot be used (no lanes, broken connectivity that cannot be repaired)."""


class InputLimitError(SourceFormatError):
    """An input field asks for more than :class:`goalnet_data.limits.InputLimits` allows (checked before allocating).

    A subclass of :class:`SourceFormatError`: the scene or log that holds it is skipped and recorded like any
    other bad input, and the rest of the build goes on.
    """


class PhysicalValueError(GoalnetError):
    """A shard row would carry a non-physical value.

    NaN/inf where the schema forbids it, or a size or speed out of range: the row check of
    :mod:`goalnet_data.pipeline.physical` refused it.
    """
