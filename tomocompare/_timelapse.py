"""``profile`` of every frame of a run: the time-lapse (study Fig. 5f–h).

Each frame is measured by :func:`tomocompare._profile_measure.measure` with what the run knows
(λ, box, fronts, time) filled into its meta; ``interface_position_um`` Δ is the distance each front
has travelled, ``((hi₀ − lo₀) − (hi − lo)) / 2`` from the fronts of the first frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

import analysis as an

from ._profile_common import check_bins, check_tolerance, wavelength_arg
from ._profile_measure import frame_with_meta, measure, open_frames
from .io import read_run_json

__all__ = ["measure_trajectory", "TimeLapse"]


@dataclass
class TimeLapse:
    """What :func:`measure_trajectory` found, one entry per measured frame (MDAnalysis' ``Results`` of a
    frame loop).

    Attributes
    ----------
    frame : ndarray of int64, shape (F,)
        Trajectory frame indices.
    time_s, interface_position_um, engulfed_fraction, largest_network_fraction, max_density, n_clusters,
    wall_thickness_um : ndarray of float, shape (F,)
        NaN where a frame has no value; ``interface_position_um`` is Δ (module notes).
    structure : list of str or None
    summaries : list of dict
        Each frame's ``ProfileResult.summary``.
    profiles : list of dict
        Each frame's ``ProfileResult.profile``.
    results : list of ProfileResult
    jam_frame : int or None
        The trajectory frame index at which the run jammed (None when it did not or the run does not
        record it).

    ``tl["frame"]`` reads the same as ``tl.frame`` (the mapping this replaces).
    """

    frame: np.ndarray
    time_s: np.ndarray
    interface_position_um: np.ndarray
    engulfed_fraction: np.ndarray
    largest_network_fraction: np.ndarray
    max_density: np.ndarray
    n_clusters: np.ndarray
    wall_thickness_um: np.ndarray
    structure: list = field(default_factory=list)
    summaries: list = field(default_factory=list)
    profiles: list = field(default_factory=list)
    results: list = field(default_factory=list)
    jam_frame: int | None = None

    def keys(self):
        return [f.name for f in fields(self)]

    def __getitem__(self, key: str):
        if key not in self.keys():
            raise KeyError(key)
        return getattr(self, key)

    def __contains__(self, key) -> bool:
        return key in self.keys()

    def profile_matrix(self, column: str):
        """One profile column of every frame, shape (F, bins) (float), or None when no frame was measured."""
        if not self.profiles:
            return None
        return np.array([np.asarray(p[column], float) for p in self.profiles])

    def __repr__(self):
        return f"TimeLapse(frames={self.frame.size}, jam_frame={self.jam_frame})"


def measure_trajectory(path, *, axis=None, wavelength=None, bins: int = 40,
                       contact_tolerance_um: float = an.DEFAULT_CONTACT_TOLERANCE_UM, frames=None,
                       percolation: bool = True, orientation: bool = True) -> TimeLapse:
    """Per-frame measurements of a simulation trajectory (study Fig. 5f–h).

    Parameters
    ----------
    path : run directory or trajectory.h5
    axis : str, optional
        Default the run's ``wall_axis`` (else x).
    frames : sequence of int, optional
        Frame indices (default all).

    Returns
    -------
    TimeLapse
    """
    bins = check_bins(bins)
    wavelength_arg(wavelength)
    contact_tolerance_um = check_tolerance(contact_tolerance_um)
    read_run_json(Path(path) if Path(path).is_dir() else Path(path).parent)  # a bad run.json: one clear line
    traj = open_frames(path)
    idx = list(range(traj.n_frames)) if frames is None else [int(i) for i in frames]
    rows = []
    fronts0 = None
    for i in an.progress(idx, desc="frames", unit="frame"):
        table = frame_with_meta(traj, i)
        ax = axis or table.meta.get("wall_axis") or "x"
        r = measure(table, axis=ax, wavelength=wavelength, bins=bins, contact_tolerance_um=contact_tolerance_um,
                    percolation=percolation, orientation=orientation)
        lo, hi = table.meta.get("front_lo_um"), table.meta.get("front_hi_um")
        if fronts0 is None and lo is not None and hi is not None:
            fronts0 = (float(lo), float(hi))
        delta = (0.5 * ((fronts0[1] - fronts0[0]) - (float(hi) - float(lo)))
                 if fronts0 is not None and lo is not None and hi is not None else None)
        rows.append((i, table.meta.get("time_s"), delta, r))
    f = lambda v: np.nan if v is None else float(v)  # noqa: E731
    return TimeLapse(
        frame=np.array([r[0] for r in rows], dtype=np.int64),
        time_s=np.array([f(r[1]) for r in rows]),
        interface_position_um=np.array([f(r[2]) for r in rows]),
        engulfed_fraction=np.array([f(r[3].summary.get("engulfed_fraction")) for r in rows]),
        largest_network_fraction=np.array([f(r[3].summary.get("largest_cluster_fraction")) for r in rows]),
        max_density=np.array([f(r[3].summary.get("max_density")) for r in rows]),
        n_clusters=np.array([f(r[3].summary.get("n_clusters")) for r in rows]),
        wall_thickness_um=np.array([f(r[3].summary.get("wall_thickness_um")) for r in rows]),
        structure=[r[3].summary.get("structure") for r in rows],
        summaries=[r[3].summary for r in rows],
        profiles=[r[3].profile for r in rows],
        results=[r[3] for r in rows],
        jam_frame=_jam_frame(traj),
    )


def _jam_frame(traj):
    jam = getattr(traj, "jam_frame", None)
    if jam is None:
        jam = (getattr(traj, "run_meta", {}) or {}).get("jam_frame")
    return None if jam is None else int(jam)
