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
        super().__init__(f"{path}: record {record}: field {field}: {problem}")


class SchemaVersionError(GoalnetError):
    """An artifact carries a schema version this code does not support."""


class MapError(GoalnetError):
    """A lane map cannot be used (no lanes, broken connectivity that cannot be repaired)."""
