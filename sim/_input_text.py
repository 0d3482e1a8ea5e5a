"""LAMMPS input text from validated values only: numbers formatted by :func:`_num` / :func:`_int` (finite reals
and integers, anything else refused) and run-directory paths through :class:`lammps_safe_dir` (one word of
``[A-Za-z0-9_./+-]``), so no text read from a file can reach LAMMPS (no ``shell``, ``$``, ``#`` or quotes)."""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ._lammps import SimulationError

__all__ = ["lammps_safe_dir"]

_SAFE_PATH = re.compile(r"^[A-Za-z0-9_./+-]+$")


def _num(value) -> str:
    """A finite real number as LAMMPS input text (anything else is refused: no text reaches LAMMPS)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise SimulationError(f"internal: a non-number {value!r} was about to be written into LAMMPS input")
    v = float(value)
    if not np.isfinite(v):
        raise SimulationError(f"internal: a non-finite value {v!r} was about to be written into LAMMPS input")
    return f"{v:.12g}"


def _int(value) -> str:
    if isinstance(value, (bool, np.bool_)) or int(value) != value:
        raise SimulationError(f"internal: a non-integer {value!r} was about to be written into LAMMPS input")
    return str(int(value))


class lammps_safe_dir:
    """A path to ``run_dir`` that LAMMPS can read as one word: the directory's own absolute path when it is
    made of ``[A-Za-z0-9_./+-]`` only, else a symbolic link to it in a private temporary directory (removed by
    :meth:`close`). Paths with spaces, ``$``, ``#`` or quotes therefore work and cannot alter the input."""

    def __init__(self, run_dir: Path):
        real = Path(run_dir).resolve()
        self._tmp = None
        if _SAFE_PATH.match(real.as_posix()):
            self.path = real.as_posix()
        else:
            self._tmp = tempfile.mkdtemp(prefix="tomocompare-lammps-")
            link = Path(self._tmp) / "run"
            os.symlink(real, link)
            self.path = link.as_posix()
            if not _SAFE_PATH.match(self.path):
                self.close()
                raise SimulationError(f"the temporary directory {self._tmp!r} has characters LAMMPS cannot read; "
                                      "set TMPDIR to a plain path")

    def __call__(self, name: str) -> str:
        """``run_dir/name`` for LAMMPS (``name``: a file name of ours, checked)."""
        if not _SAFE_PATH.match(name) or ".." in name.split("/"):
            raise SimulationError(f"internal: unsafe run-directory file name {name!r}")
        return f"{self.path}/{name}"

    def close(self) -> None:
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None
