"""Finding and loading the LAMMPS Python module of the ``lammps[mpi]`` wheel.

The wheel's ``liblammps.so`` links ``libmpi.so.12``, which the ``mpich`` wheel
installs in the environment's ``lib/`` where the dynamic loader does not look.
Loading that file by its exact path with ``RTLD_GLOBAL`` before importing
:mod:`lammps` makes the import work without the user setting
``LD_LIBRARY_PATH``, serially and under the wheel's ``mpiexec``.
"""

from __future__ import annotations

import ctypes
import functools
import importlib.metadata
import os
import shutil
import sys
from pathlib import Path

__all__ = ["SimulationError", "lammps_class", "mpiexec_path", "new_lammps", "lammps_version"]


class SimulationError(RuntimeError):
    """A simulation that failed after its input was accepted (LAMMPS error, blow-up, missing library)."""


def _mpich_file(suffix: str) -> Path | None:
    try:
        files = importlib.metadata.files("mpich") or []
        dist = importlib.metadata.distribution("mpich")
    except importlib.metadata.PackageNotFoundError:
        return None
    for f in files:
        if str(f).endswith(suffix):
            p = Path(dist.locate_file(f)).resolve()
            if p.exists():
                return p
    return None


@functools.cache
def _load_mpi() -> None:
    lib = _mpich_file("libmpi.so.12")  # the real library; the plain libmpi.so beside it is a linker script
    if lib is None:
        return  # no mpich wheel: rely on a system MPI (or a serial LAMMPS build)
    ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)


def lammps_class():
    """The :class:`lammps.lammps` class, with the wheel's MPI library preloaded.

    Raises
    ------
    SimulationError
        When the LAMMPS module cannot be imported (with the reason).
    """
    try:
        _load_mpi()
        from lammps import lammps
    except (ImportError, OSError) as exc:
        raise SimulationError(f"cannot load LAMMPS (pip install 'lammps[mpi]'): {exc}") from None
    return lammps


def new_lammps(log_path=None, *, append: bool = False):
    """A new LAMMPS instance writing its log to ``log_path`` (or nowhere) and nothing to the screen."""
    lammps = lammps_class()
    lmp = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    if log_path is not None:
        lmp.command(f"log {Path(log_path).as_posix()}{' append' if append else ''}")
    return lmp


@functools.cache
def lammps_version() -> dict:
    """LAMMPS version number (YYYYMMDD), the PyPI package version and the MPI it runs on."""
    lmp = new_lammps()
    try:
        number = int(lmp.version())
    finally:
        lmp.close()
    try:
        pkg = importlib.metadata.version("lammps")
    except importlib.metadata.PackageNotFoundError:
        pkg = None
    try:
        mpich = importlib.metadata.version("mpich")
    except importlib.metadata.PackageNotFoundError:
        mpich = None
    return {"lammps": number, "lammps_python_package": pkg, "mpich_package": mpich}


def mpiexec_path() -> str:
    """The ``mpiexec`` of the mpich wheel (falling back to one on ``PATH``).

    Raises
    ------
    SimulationError
        When no launcher is found.
    """
    exe = _mpich_file("bin/mpiexec")
    if exe is None:
        candidate = Path(sys.executable).parent / "mpiexec"
        exe = candidate if candidate.exists() else None
    if exe is None:
        found = shutil.which("mpiexec")
        exe = Path(found) if found else None
    if exe is None or not os.access(exe, os.X_OK):
        raise SimulationError("no mpiexec found (the mpich wheel provides one: pip install mpich)")
    return str(exe)
