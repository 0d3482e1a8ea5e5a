"""The run directory as the toolkit reads it: its frames and "the wall" of a run, decided here once.

A run's wall is its jam frame when run.json records one (``jam_frame``: the wall as the fronts left it when
the suspension jammed, so the engulfed fraction is the one by then), else its ``final.csv``, else its last
trajectory frame; its meta carries run.json's λ, box, initial count and wall axis and the frame's fronts.
Every command that takes a run directory as one table (profile, report, demo, phase diagram, validate-model)
reads it through :func:`run_wall_table`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from analysis import InputError, ParticleTable, read_particles


__all__ = ["run_wall_table", "read_run_json", "frame_with_meta", "open_frames"]


def _run_key_error(file, key, value, what):
    return InputError(f"key {key!r} must be {what}, got {value!r}"[:300], file=file)


def _finite_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)


def read_run_json(run_dir) -> dict:
    """The ``run.json`` of a simulation run directory, checked; ``{}`` when the folder has none.

    The keys the measurements use are validated: ``wavelength_um`` (> 0), ``box_um`` (6 finite
    numbers, each upper bound above its lower), ``jam_frame`` and ``n_initial`` (integers >= 0),
    ``wall_axis`` (``x``, ``y`` or ``z``); each may be absent or null (null keys are dropped).

    Raises
    ------
    InputError
        Unreadable, not UTF-8, not JSON, not an object, or a key above with a bad value; one line
        naming the file (and the key).
    """
    file = Path(run_dir) / "run.json"
    if not file.exists():
        return {}
    try:
        text = file.read_bytes().decode("utf-8")
        meta = json.loads(text)
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", file=file) from None
    except UnicodeDecodeError as exc:
        raise InputError(f"not UTF-8 text (byte offset {exc.start})", file=file) from None
    except (ValueError, RecursionError) as exc:
        raise InputError(f"not valid JSON: {str(exc)[:200]}", file=file) from None
    if not isinstance(meta, dict):
        raise InputError(f"expected a JSON object, got {type(meta).__name__}", file=file)
    meta = {k: v for k, v in meta.items() if v is not None or k not in _RUN_KEYS}
    if "wavelength_um" in meta and not (_finite_number(meta["wavelength_um"]) and meta["wavelength_um"] > 0):
        raise _run_key_error(file, "wavelength_um", meta["wavelength_um"], "a length > 0 in µm")
    if "box_um" in meta:
        b = meta["box_um"]
        if not (isinstance(b, list) and len(b) == 6 and all(_finite_number(v) for v in b)
                and all(b[2 * a + 1] > b[2 * a] for a in range(3))):
            raise _run_key_error(file, "box_um", b, "[x0, x1, y0, y1, z0, z1] in µm with x1 > x0, ...")
    for key in ("jam_frame", "n_initial"):
        v = meta.get(key)
        if key in meta and not (isinstance(v, int) and not isinstance(v, bool) and v >= 0):
            raise _run_key_error(file, key, v, "an integer >= 0")
    if "wall_axis" in meta and meta["wall_axis"] not in ("x", "y", "z"):
        raise _run_key_error(file, "wall_axis", meta["wall_axis"], "'x', 'y' or 'z'")
    return meta


_RUN_KEYS = ("wavelength_um", "box_um", "jam_frame", "n_initial", "wall_axis")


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