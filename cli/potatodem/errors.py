"""User-facing errors: each prints as one line and makes the command exit with code 2."""

from __future__ import annotations


def _one_line(text: object) -> str:
    # A user value (a dataset name, a cell) may carry a newline; the error must stay one line.
    return str(text).replace("\r", "\\r").replace("\n", "\\n")


class PotatodemError(Exception):
    """Base: a user-facing error printed as one line, exit code 2."""


class DatasetError(PotatodemError):
    """A dataset file is missing or malformed; says which file, line and column.

    ``str()`` is ``"<path>: line <line>, column '<column>': <message>"``, leaving out the parts
    that are ``None``. ``line`` is 1-based and counts every line of the file (comments, header).
    """

    def __init__(self, path, message, line=None, column=None):
        # All four go to Exception so the error pickles (e.g. back from a Dask worker).
        super().__init__(path, message, line, column)
        self.path = path
        self.message = message
        self.line = line
        self.column = column

    def __str__(self) -> str:
        where = [f"line {self.line}"] if self.line is not None else []
        if self.column is not None:
            where.append(f"column '{self.column}'")
        head = _one_line(self.path)
        if where:
            head += ": " + ", ".join(where)
        return f"{head}: {_one_line(self.message)}"


class EngineError(PotatodemError):
    """LIGGGHTS could not be found, failed, or left outputs that cannot be parsed."""


class DeckValueError(PotatodemError):
    """A value destined for a LIGGGHTS deck is unsafe or out of range."""
