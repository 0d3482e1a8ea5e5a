"""Error types shared by every package: one place, one message format."""

from __future__ import annotations

__all__ = ["InputError", "CalibrationError", "format_location"]


def format_location(file=None, row=None, column=None, slice_=None) -> str:
    """Return ``"file, row 3, column 'x'"``-style text for the parts that are given."""
    parts = []
    if file is not None:
        parts.append(str(file))
    if row is not None:
        parts.append(f"row {row}")
    if slice_ is not None:
        parts.append(f"slice {slice_}")
    if column is not None:
        parts.append(f"column {column!r}")
    return ", ".join(parts)


class InputError(ValueError):
    """Bad user input: a file, row, column or value that cannot be used.

    The message is one line that names where the problem is and what is wrong,
    so that the command line can print it as it is.
    """

    def __init__(self, message: str, *, file=None, row=None, column=None, slice_=None):
        where = format_location(file, row, column, slice_)
        self.file, self.row, self.column, self.slice = file, row, column, slice_
        super().__init__(f"{where}: {message}" if where else message)


class CalibrationError(InputError):
    """A voxel size is missing, zero, negative or not finite."""
