"""The run directory's resumable state: ``checkpoint.json`` (validated against the files) and ``trajectory.h5``.

A checkpoint is written after every frame, once that frame's restart file and trajectory entry exist: it is
the frame a resumed run continues from. It holds numbers and one file name of a fixed pattern only;
:func:`read_checkpoint` refuses anything else with one line naming the file and the key, and checks it
against ``trajectory.h5`` and the restart file, so a resumed run never starts from a state the directory
does not hold (no silently dropped frames).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from analysis import InputError, ParticleTable, atomic_path

__all__ = ["Checkpoint", "read_checkpoint", "write_checkpoint", "CHECKPOINT_VERSION", "h5_append_frame",
           "h5_set_jam", "h5_truncate", "h5_frame_count", "read_frame"]

#: Version 2: production steps count from 0 (``reset_timestep`` after compression), frames on a fixed step
#: grid, the LAMMPS system reloaded from every frame's restart file (so resumed = uninterrupted).
CHECKPOINT_VERSION = 2
_RESTART_NAME = re.compile(r"^restart/frame_(\d{6})\.restart$")
STOP_REASONS = ("jammed", "fronts_met", "all_engulfed", "max_time")


@dataclass
class Checkpoint:
    """The state after frame ``frame``: what a resumed run needs besides the restart file."""

    frame: int
    step: int
    restart: str                    # restart/frame_NNNNNN.restart, relative to the run directory
    engulfed_time_s: np.ndarray     # per body; NaN while free
    phi_free: list                  # φ_free of frames 0..frame
    compression: dict
    status: str                     # "running" | "complete"
    stop_reason: str | None = None  # set with status "complete"

    def to_json(self) -> dict:
        return {"version": CHECKPOINT_VERSION, "frame": self.frame, "step": self.step, "restart": self.restart,
                "engulfed_time_s": [None if not math.isfinite(v) else float(v) for v in self.engulfed_time_s],
                "phi_free": [float(v) for v in self.phi_free], "compression": self.compression,
                "status": self.status, "stop_reason": self.stop_reason}


def write_checkpoint(path: Path, ck: Checkpoint) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(ck.to_json(), indent=1))


def _bad(path, key, what):
    return InputError(f"{key}: {what} (cannot resume; rerun without --resume)", file=path)


def _int(path, ck, key, lo=0):
    v = ck.get(key)
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise _bad(path, key, f"must be an integer >= {lo}, got {v!r}")
    return v


def read_checkpoint(run_dir: Path, *, n_bodies: int, frame_steps: int) -> Checkpoint:
    """Read and validate ``run_dir/checkpoint.json`` against the run's files.

    Parameters
    ----------
    run_dir : Path
    n_bodies : int
        Bodies in the run (bodies.npz).
    frame_steps : int
        Production steps between frames.

    Raises
    ------
    InputError
        Unreadable or inconsistent checkpoint, missing restart file, or a trajectory that does not hold
        the checkpoint's frames (one line naming the file).
    """
    path = Path(run_dir) / "checkpoint.json"
    try:
        ck = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"unreadable checkpoint ({type(exc).__name__}: {exc}); rerun without --resume",
                         file=path) from None
    if not isinstance(ck, dict):
        raise _bad(path, "checkpoint", f"must be a JSON object, got {type(ck).__name__}")
    if ck.get("version") != CHECKPOINT_VERSION:
        raise _bad(path, "version", f"written by another version of tomocompare ({ck.get('version')!r}, "
                                    f"this one writes {CHECKPOINT_VERSION})")
    frame = _int(path, ck, "frame")
    step = _int(path, ck, "step")
    if step != frame * frame_steps and ck.get("status") != "complete":
        raise _bad(path, "step", f"{step} is not frame {frame} × {frame_steps} steps per frame")
    restart = ck.get("restart")
    m = _RESTART_NAME.match(restart) if isinstance(restart, str) else None
    if m is None or int(m.group(1)) != frame:
        raise _bad(path, "restart", f"must be 'restart/frame_{frame:06d}.restart', got {restart!r}")
    if not (Path(run_dir) / restart).is_file():
        raise _bad(path, "restart", f"the restart file {restart} is missing")
    times = ck.get("engulfed_time_s")
    if not isinstance(times, list) or len(times) != n_bodies:
        raise _bad(path, "engulfed_time_s", f"must be a list of {n_bodies} values")
    if any(not (t is None or (isinstance(t, (int, float)) and not isinstance(t, bool) and math.isfinite(t)
                              and t >= 0)) for t in times):
        raise _bad(path, "engulfed_time_s", "values must be null or finite times >= 0")
    phi = ck.get("phi_free")
    if (not isinstance(phi, list) or len(phi) != frame + 1
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) for v in phi)):
        raise _bad(path, "phi_free", f"must be a list of {frame + 1} finite numbers (frames 0..{frame})")
    status = ck.get("status")
    if status not in ("running", "complete"):
        raise _bad(path, "status", f"must be 'running' or 'complete', got {status!r}")
    stop_reason = ck.get("stop_reason")
    if status == "complete" and stop_reason not in STOP_REASONS:
        raise _bad(path, "stop_reason", f"must be one of {list(STOP_REASONS)}, got {stop_reason!r}")
    compression = ck.get("compression", {})
    if not isinstance(compression, dict):
        raise _bad(path, "compression", "must be an object")
    traj = Path(run_dir) / "trajectory.h5"
    n = h5_frame_count(traj)
    if n < frame + 1:
        raise InputError(f"holds {n} frames but checkpoint.json continues from frame {frame}: "
                         "cannot resume without losing frames; rerun without --resume", file=traj)
    return Checkpoint(frame=frame, step=step, restart=restart,
                      engulfed_time_s=np.array([np.nan if t is None else float(t) for t in times]),
                      phi_free=[float(v) for v in phi], compression=compression, status=status,
                      stop_reason=stop_reason if status == "complete" else None)


# ----------------------------------------------------------------------------- trajectory file
def h5_frame_count(path: Path) -> int:
    """Frames held by ``trajectory.h5`` (0 when it is missing or unreadable)."""
    import h5py

    if not Path(path).is_file():
        return 0
    try:
        with h5py.File(path, "r") as h:
            if "frames" not in h:
                return 0
            keys = sorted(int(k) for k in h["frames"].keys())
    except (OSError, ValueError):
        return 0
    n = 0
    while n < len(keys) and keys[n] == n:
        n += 1
    return n


@contextlib.contextmanager
def _h5_edit(path: Path):
    """Edit ``trajectory.h5`` crash-safely: yield an open copy that replaces the file only when complete, so a
    run killed at any instant leaves a readable trajectory (HDF5 itself is not safe against a kill mid-write)."""
    import h5py

    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    if path.exists():
        shutil.copyfile(path, tmp)
    elif tmp.exists():
        tmp.unlink()
    try:
        with h5py.File(tmp, "a") as h:
            yield h
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def h5_append_frame(path: Path, index: int, table: ParticleTable, fronts: tuple[float, float]) -> None:
    """Append one frame, laid out exactly as :func:`analysis.write_particles` writes a group."""
    with _h5_edit(path) as h:
        key = f"/frames/{index:06d}"
        if key in h:
            del h[key]
        g = h.create_group(key)
        for k, v in table.to_dict().items():
            g.create_dataset(k, data=v.astype("S") if k == "shape" else v)
        g.attrs["meta"] = json.dumps(table.meta, default=float)
        for name, row in (("times_s", [table.meta["time_s"]]), ("fronts_um", list(fronts))):
            ds = h[name] if name in h else h.create_dataset(
                name, shape=(0,) if name == "times_s" else (0, 2),
                maxshape=(None,) if name == "times_s" else (None, 2), dtype="f8")
            ds.resize(index + 1, axis=0)
            ds[index] = row if name == "fronts_um" else row[0]
        h.attrs["n_frames"] = index + 1


def h5_set_jam(path: Path, jam: dict) -> None:
    """The jam frame, its time and engulfed fraction as top-level attributes (absent when there is none)."""
    with _h5_edit(path) as h:
        for k, v in jam.items():
            if v is None:
                h.attrs.pop(k, None)
            else:
                h.attrs[k] = v


def h5_truncate(path: Path, n_frames: int) -> None:
    """Drop frames ``n_frames`` and later (written after the checkpoint a resumed run continues from)."""
    if not Path(path).exists():
        return
    with _h5_edit(path) as h:
        if "frames" in h:
            for key in list(h["frames"].keys()):
                if int(key) >= n_frames:
                    del h["frames"][key]
        for name in ("times_s", "fronts_um"):
            if name in h and h[name].shape[0] > n_frames:
                h[name].resize(n_frames, axis=0)
        h.attrs["n_frames"] = n_frames


def read_frame(traj: Path, frame: int) -> ParticleTable:
    from analysis import read_particles

    return read_particles(f"{traj}:/frames/{frame:06d}")
