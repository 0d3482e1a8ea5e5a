"""The run directory as the toolkit reads it: its frames and "the wall" of a run, decided here once.

A run's wall is its jam frame when run.json records one (``jam_frame``: the wall as the fronts left it when
the suspension jammed, so the engulfed fraction is the one by then), else its ``final.csv``, else its last
trajectory frame; its meta carries run.json's λ, box, initial count and wall axis and the frame's fronts.
Every command that takes a run directory as one table (profile, report, demo, phase diagram, validate-model)
reads it through :func:`run_wall_table`.
"""

from __future__ import annotations

import math
from pathlib import Path

from analysis import InputError, ParticleTable, read_particles

from .io import read_run_json

__all__ = ["run_wall_table", "frame_with_meta", "open_frames"]


def run_wall_table(run_dir) -> ParticleTable:
    """The wall of the run in ``run_dir`` (see the module notes), with the run's meta.

    Parameters
    ----------
    run_dir : str or Path
        A simulation run directory (``run.json``, ``trajectory.h5`` and/or ``final.csv``).

    Returns
    -------
    ParticleTable

    Raises
    ------
    InputError
        A bad run.json (one line naming the key), or neither final.csv nor trajectory frames.
    """
    run = Path(run_dir)
    meta = read_run_json(run)  # checked before the trajectory reader sees it
    jam = meta.get("jam_frame")
    last = at_jam = None
    if (run / "trajectory.h5").exists():
        traj = open_frames(run)
        if jam is not None and 0 <= int(jam) < traj.n_frames:  # the wall as the fronts left it at jamming
            last = at_jam = frame_with_meta(traj, int(jam))
        elif traj.n_frames:
            last = frame_with_meta(traj, traj.n_frames - 1)
    if at_jam is not None:
        table = at_jam
    elif (run / "final.csv").exists():
        table = read_particles(run / "final.csv")
    elif last is not None:
        table = last
    else:
        raise InputError("run directory has neither final.csv nor trajectory frames", file=run)
    frame_meta = last.meta if last is not None else {}
    table.meta = {**{k: meta[k] for k in ("wavelength_um", "box_um", "n_initial", "wall_axis") if k in meta},
                  **frame_meta, **table.meta}
    return table


def frame_with_meta(traj, i):
    """Frame ``i`` with what the run knows filled into its meta (λ, box, n_initial, axis, time, fronts)."""
    t = traj.frame(i)
    run_meta = getattr(traj, "run_meta", {}) or {}
    for k in ("wavelength_um", "box_um", "n_initial", "wall_axis"):
        if t.meta.get(k) is None and run_meta.get(k) is not None:
            t.meta[k] = run_meta[k]
    lam = getattr(traj, "wavelength_um", None)
    if t.meta.get("wavelength_um") is None and lam is not None and math.isfinite(lam):
        t.meta["wavelength_um"] = float(lam)
    times, fronts = getattr(traj, "times_s", None), getattr(traj, "fronts_um", None)
    if t.meta.get("time_s") is None and times is not None:
        t.meta["time_s"] = float(times[i])
    if t.meta.get("front_lo_um") is None and fronts is not None:
        t.meta["front_lo_um"], t.meta["front_hi_um"] = float(fronts[i][0]), float(fronts[i][1])
    return t


def open_frames(path):
    """The run's trajectory reader, :func:`sim.open_trajectory` (the one place that reads frames)."""
    from sim import open_trajectory

    return open_trajectory(path)