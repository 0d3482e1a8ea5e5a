"""Reading a run's trajectory: frames as particle tables, fronts and times."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from analysis import InputError, ParticleTable, read_particles

__all__ = ["Trajectory", "open_trajectory"]


class Trajectory:
    """Lazy view of ``trajectory.h5``: frames are read on demand.

    Layout: ``/frames/NNNNNN`` groups, each a particle table exactly as :func:`analysis.write_particles`
    writes one (a dataset per column, ``shape`` as bytes, attribute ``meta`` JSON with ``time_s``,
    ``front_lo_um``, ``front_hi_um``, ``wavelength_um``, ``wall_axis``, ``box_um``, ``n_initial``, ``step``,
    ``engulfed_fraction``, ``min_sphere_distance_um``, ``free_fraction_between_fronts`` (φ_free, see
    :mod:`sim._jam`)); columns id, shape, x, y, z, radius, thickness,
    nx, ny, nz, qw, qx, qy, qz, engulfed (0/1), time (s), engulfed_time_s (s, −1 while free). Top-level
    ``/times_s`` (n_frames,) and ``/fronts_um`` (n_frames, 2); top-level attributes ``n_frames`` and, for a run
    that jammed, ``jam_frame``, ``jam_time_s``, ``engulfed_fraction_at_jam``.

    Attributes
    ----------
    n_frames : int
    times_s : ndarray, shape (n_frames,)
    fronts_um : ndarray, shape (n_frames, 2)
        Lower and upper front position along the wall axis (x), µm.
    wavelength_um : float
        λ, the initial front separation, µm.
    run_meta : dict
        run.json of the run (empty when the file is not in a run directory).
    jam_frame : int or None
        Frame index at which the suspension jammed (None: not jammed, or not recorded).
    """

    def __init__(self, path):
        import h5py

        self.path = Path(path)
        if not self.path.exists():
            raise InputError("no such trajectory", file=self.path)
        try:
            with h5py.File(self.path, "r") as h:
                if "frames" not in h or "times_s" not in h:
                    raise InputError("not a tomocompare trajectory (no /frames, /times_s)", file=self.path)
                self.times_s = h["times_s"][()]
                self.fronts_um = h["fronts_um"][()]
                self._keys = sorted(h["frames"].keys())
                self.jam_frame = int(h.attrs["jam_frame"]) if "jam_frame" in h.attrs else None
        except OSError as exc:
            raise InputError(f"cannot read HDF5: {exc}", file=self.path) from None
        self.n_frames = len(self._keys)
        if self.n_frames != len(self.times_s):
            raise InputError(f"{self.n_frames} frames but {len(self.times_s)} times", file=self.path)
        rj = self.path.parent / "run.json"
        self.run_meta = json.loads(rj.read_text()) if rj.exists() else {}
        self.wavelength_um = float(self.run_meta.get("wavelength_um", np.nan)) if self.run_meta else (
            float(self.frame(0).meta.get("wavelength_um", np.nan)) if self.n_frames else float("nan"))

    def __len__(self) -> int:
        return self.n_frames

    def frame(self, i: int) -> ParticleTable:
        """Frame ``i`` (negative counts from the end) as a particle table with its ``meta``."""
        if not -self.n_frames <= i < self.n_frames:
            raise IndexError(f"frame {i} out of range (0..{self.n_frames - 1})")
        return read_particles(f"{self.path}:/frames/{self._keys[i]}")

    def frame_path(self, i: int) -> str:
        """``file.h5:/frames/NNNNNN`` of frame ``i`` (what :func:`analysis.read_particles` takes)."""
        return f"{self.path}:/frames/{self._keys[i]}"

    def __iter__(self):
        for i in range(self.n_frames):
            yield self.frame(i)

    @property
    def engulfed_fraction(self) -> np.ndarray:
        """Engulfed fraction of the bodies initially present, per frame."""
        import h5py

        out = np.empty(self.n_frames)
        with h5py.File(self.path, "r") as h:
            for i, k in enumerate(self._keys):
                out[i] = float(np.mean(h["frames"][k]["engulfed"][()]))
        return out

    def __repr__(self) -> str:
        return f"Trajectory({str(self.path)!r}, n_frames={self.n_frames}, wavelength_um={self.wavelength_um})"


def open_trajectory(run_dir_or_h5) -> Trajectory:
    """Open a run directory's ``trajectory.h5`` (or the file itself)."""
    p = Path(run_dir_or_h5)
    if p.is_dir():
        p = p / "trajectory.h5"
    return Trajectory(p)
