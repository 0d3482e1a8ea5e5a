"""The model next to the experiment: one report folder with figures, metrics and provenance.

``build_report(model, experiment, out_dir)`` loads each side — a simulation run
directory, a particle table or an image stack (segmented on the fly with
:func:`tomocompare.segment.segment`) — measures both with
:func:`tomocompare.profile.measure` on the same reduced coordinate
ξ = (x − wall centre)/λ and the same number of bins, and writes

* ``report.html``: self-contained (images embedded as base64), opens offline;
* the PNGs: density vs ξ (study Fig. 3c/g), orientation mean ± FWHM vs ξ (3d/h), angle
  histograms, 3D renderings of both sides coloured by network and by tilt, matching x–y
  cross-sections (Fig. 1b–d) and, when the model is a run with a trajectory, the largest-network
  fraction vs interface position (5g), the density time-lapse (5h) and the engulfed fraction vs
  time (5f);
* ``report.json``: the agreement metrics, both summaries and profiles, the trajectory series and
  the provenance (inputs, parameters, versions).

Agreement metrics (model − experiment where a difference is given)
------------------------------------------------------------------
``density_rms_difference``
    root-mean-square difference of the two density profiles, each linearly interpolated onto a
    common grid of 101 points spanning the ξ range both profiles cover (bins without a value are
    left out);
``max_density``, ``wall_thickness_um``, ``reduced_wall_thickness`` (= wall thickness / λ),
``orientation_mean_deg``, ``orientation_fwhm_deg``, ``volume_fraction``
    both values and their difference, from the two profile summaries;
``section_angle`` / ``tilt``
    two-sample distances between the per-particle angle distributions: the Kolmogorov–Smirnov
    statistic D and its p-value (:func:`scipy.stats.ks_2samp`) and the 1-Wasserstein distance in
    degrees (:func:`scipy.stats.wasserstein_distance`, the mean shift needed to turn one
    distribution into the other);
``same_structure``
    whether both summaries name the same structure (compact / sandwich / engulfed).

The report folder is written into a temporary folder beside ``out_dir`` and renamed when complete;
an existing ``out_dir`` is replaced only when it is an earlier report (has ``report.json``) or empty.
"""

from __future__ import annotations

import datetime as _dt
import importlib
import importlib.metadata
import json
import platform
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from analysis import InputError, ParticleTable, Volume, atomic_path, check_output, progress, read_particles

from . import _figures, _html
from .io import read_run_json

__all__ = ["build_report", "load_side", "agreement_metrics", "orientation_profile", "Side", "common_grid_rms",
           "REPORT_FIGURES"]

#: Summary keys that describe the density profile (taken from the voxels of a stack).
DENSITY_KEYS = ("volume_fraction", "max_density", "mean_density", "wall_thickness_um", "wall_lo_um", "wall_hi_um",
                "wall_centre_um", "wavelength_um", "structure", "inner_border_ratio", "threshold_value")

_TABLE_SUFFIXES = (".csv", ".npz")
_STACK_SUFFIXES = (".tif", ".tiff", ".zarr")
_H5_SUFFIXES = (".h5", ".hdf5")

#: File name → caption of every figure a full report can contain.
REPORT_FIGURES = {
    "density.png": "Packing density vs reduced thickness ξ, model and experiment (study Fig. 3c/g).",
    "orientation.png": "Mean section angle ± FWHM/2 and FWHM vs ξ (study Fig. 3d/h); overlapping bands are darker.",
    "section_angle_hist.png": "Distribution of the signed section angle atan(n_y/n_x) seen in x–y cross-sections.",
    "tilt_hist.png": "Distribution of the tilt θ between platelet normal and wall normal (0° = parallel to the wall).",
    "model_network.png": "Model, 3D: particles coloured by network of touching particles (largest first).",
    "model_tilt.png": "Model, 3D: particles coloured by tilt.",
    "experiment_network.png": "Experiment, 3D: particles coloured by network.",
    "experiment_tilt.png": "Experiment, 3D: particles coloured by tilt.",
    "experiment_volume.png": "Experiment stack, 3D: isosurface of the solid.",
    "model_volume.png": "Model stack, 3D: isosurface of the solid.",
    "cross_sections.png": "Matching x–y cross-sections through the middle of z (study Fig. 1b–d); wall normal horizontal.",
    "percolation.png": "Fraction of particles in the largest network vs interface position Δ (study Fig. 5g).",
    "density_timelapse.png": "Density profile time-lapse through the wall thickness (study Fig. 5h).",
    "engulfed.png": "Fraction of the initially present particles engulfed by the fronts vs time (study Fig. 5f).",
}


@dataclass
class Side:
    """One side of a report, loaded and measured.

    Attributes
    ----------
    name : {"model", "experiment"}
    label : str
        Shown in legends.
    kind : {"run", "table", "stack"}
    source : str
        Path or description of the input.
    table : ParticleTable or None
        The particles measured (final frame of a run, the table, or the segmented stack).
    volume : Volume or None
        The stack as read (stacks only).
    labels : Volume or None
        Segmentation labels (stacks only).
    result : ProfileResult
        From :func:`tomocompare.profile.measure` on ``table`` (or the run directory): orientation,
        networks and, for runs and tables, the density.
    voxel_result : ProfileResult or None
        Stacks: :func:`tomocompare.profile.measure` of the stack itself (voxel counts above the
        threshold, connected regions), on the same λ. It is the stack's density source.
    trajectory : dict or None
        :func:`tomocompare.profile.measure_trajectory` of a run.
    fronts_um : (lo, hi) or None
        Final ice-front positions along the axis (runs), µm.
    run_meta : dict or None
        ``run.json`` of a run.
    options : dict
        Parameters used to load and measure this side.
    """

    name: str
    label: str
    kind: str
    source: str
    table: ParticleTable | None
    result: object
    volume: Volume | None = None
    labels: Volume | None = None
    voxel_result: object = None
    trajectory: dict | None = None
    run_meta: dict | None = None
    options: dict = field(default_factory=dict)
    fronts_um: tuple | None = None

    @property
    def density_result(self):
        """Where the density comes from: the stack's voxels for stacks, else the particles."""
        return self.voxel_result if self.voxel_result is not None else self.result

    @property
    def summary(self) -> dict:
        """The particle summary, with the density keys taken from :attr:`density_result`."""
        out = dict(self.result.summary)
        if self.voxel_result is not None:
            vs = self.voxel_result.summary
            out.update({k: vs.get(k) for k in DENSITY_KEYS})
            out["density_source"] = "stack voxels"
            out["particle_density"] = {k: self.result.summary.get(k) for k in DENSITY_KEYS}
        else:
            out["density_source"] = "particles"
        return out

    @property
    def comparison_centre_um(self) -> float | None:
        """The centre both sides are compared about: the midpoint of the detected wall limits, µm.

        A run's own profile is centred on its fronts, a stack's on its wall (it has no fronts);
        comparing a run with a stack on those two definitions shifts one profile against the other
        (by 0.27 µm in the demo). The report therefore re-centres both sides on the same
        definition, the half-maximum wall limits of their density profiles.
        """
        s = self.summary
        lo, hi = s.get("wall_lo_um"), s.get("wall_hi_um")
        return None if lo is None or hi is None else 0.5 * (float(lo) + float(hi))

    def _recentred(self, prof: dict) -> dict:
        prof = {k: np.asarray(v) for k, v in prof.items()}
        c, lam = self.comparison_centre_um, self.wavelength_um
        if c is not None and lam and "position_um" in prof:
            prof["reduced_position"] = (np.asarray(prof["position_um"], float) - c) / lam
        return prof

    @property
    def profile(self) -> dict:
        """The density profile (the DESIGN.md profile columns) of :attr:`density_result`, ξ about
        :attr:`comparison_centre_um`."""
        return self._recentred(self.density_result.profile)

    @property
    def particle_profile(self) -> dict:
        """The profile of the particles (for stacks: of the segmented particles), ξ as :attr:`profile`."""
        return self._recentred(self.result.profile)

    @property
    def wavelength_um(self) -> float | None:
        w = self.summary.get("wavelength_um")
        return None if w is None else float(w)

    @property
    def wall_centre_um(self) -> float | None:
        """Wall centre along the axis, µm (the summary's, else from positions and reduced positions)."""
        if self.summary.get("wall_centre_um") is not None:
            return float(self.summary["wall_centre_um"])
        prof, lam = self.profile, self.wavelength_um
        if lam is None or "position_um" not in prof or "reduced_position" not in prof:
            return None
        c = np.asarray(prof["position_um"], float) - np.asarray(prof["reduced_position"], float) * lam
        c = c[np.isfinite(c)]
        return float(np.median(c)) if c.size else None


# --------------------------------------------------------------------------- loading
def _profile_module():
    try:
        return importlib.import_module("tomocompare.profile")
    except ModuleNotFoundError as exc:  # pragma: no cover - only while the stage is being built
        raise InputError(f"the profile stage is not available ({exc})") from None


def _segment_module():
    try:
        return importlib.import_module("tomocompare.segment")
    except ModuleNotFoundError as exc:  # pragma: no cover
        raise InputError(f"stacks need the segment stage, which is not available ({exc})") from None


def _classify_path(path: Path) -> str:
    """``run``, ``table`` or ``stack`` for an input path (raises InputError when unusable)."""
    text = str(path)
    file = Path(text.split(".h5:")[0] + ".h5") if ".h5:" in text else Path(text.split(".hdf5:")[0] + ".hdf5") \
        if ".hdf5:" in text else Path(text)
    if not file.exists():
        raise InputError("no such file or directory", file=file)
    if file.is_dir():
        if (file / "run.json").exists():
            return "run"
        if file.name.lower().endswith(".zarr"):
            return "stack"
        if any(p.suffix.lower() in (".tif", ".tiff") for p in file.iterdir()):
            return "stack"
        raise InputError("directory is neither a run directory (no run.json) nor a folder of TIFF slices",
                         file=file)
    suffix = file.suffix.lower()
    if suffix in _TABLE_SUFFIXES:
        return "table"
    if suffix in _STACK_SUFFIXES:
        return "stack"
    if suffix in _H5_SUFFIXES:
        import h5py

        key = text.partition(f"{suffix}:")[2] or None
        try:
            with h5py.File(file, "r") as h:
                obj = h[key] if key else None
                if key and key not in h:
                    raise InputError(f"no group or dataset {key!r} (has {list(h.keys())})", file=file)
                if key is None:
                    if "particles" in h and isinstance(h["particles"], h5py.Group):
                        return "table"
                    if "frames" in h:
                        return "trajectory"
                    return "stack"
                return "table" if isinstance(obj, h5py.Group) else "stack"
        except OSError as exc:
            raise InputError(f"cannot read HDF5: {exc}", file=file) from None
    known = ["run directory (run.json)", "*.csv", "*.npz", "*.h5[:/group] (table)", "*.tif/*.tiff",
             "folder of TIFF slices", "*.h5:/dataset (stack)", "*.zarr"]
    raise InputError(f"unknown input format {suffix!r}; known: {known}", file=file)


def _per_particle(result, table, *names):
    """First attribute of ``result`` among ``names`` as one value per row of ``table``, else None.

    Orientation arrays of :func:`tomocompare.profile.measure` hold the platelets only; they are
    spread onto the table rows (NaN for cubes and spheres).
    """
    if table is None:
        return None
    n = len(table)
    plate = np.asarray(table["shape"]) == "platelet"
    for name in names:
        v = getattr(result, name, None)
        if v is None or isinstance(v, Volume):
            continue
        v = np.asarray(v, dtype=float).reshape(-1)
        if v.size == n:
            return v
        if v.size == int(plate.sum()) and v.size:
            out = np.full(n, np.nan)
            out[plate] = v
            return out
    return None


def _angles(result, name):
    """Per-platelet (or per-sample) angles of a result, deg, as a float array (may be empty)."""
    v = getattr(result, name, None)
    return np.zeros(0) if v is None or isinstance(v, Volume) else np.asarray(v, dtype=float).reshape(-1)


def load_side(source, *, name: str = "model", label: str | None = None, axis: str = "x", bins: int = 40,
              wavelength=None, voxel_size=None, threshold="otsu", connectivity: int = 26,
              contact_tolerance_um=None, segment_options: dict | None = None,
              trajectory: bool = True, max_frames: int = 24) -> Side:
    """Load one input and measure it.

    Parameters
    ----------
    source : str, Path, ParticleTable or Volume
        A run directory (``run.json`` inside), a particle table (``.csv``, ``.npz``,
        ``file.h5[:/group]``), a stack (``.tif``, folder of slices, ``file.h5:/dataset``, ``.zarr``)
        or an in-memory table / volume.
    name : {"model", "experiment"}
        Which side (sets colours and file names).
    axis : {"x", "y", "z"}
        Wall-normal axis.
    bins : int
        Profile bins over the box along the axis.
    wavelength : float, "auto" or None
        Structural wavelength λ in µm; ``None``: the one recorded in a run / table / stack meta,
        else estimated from the period of the density profile; ``"auto"``: always estimated.
    voxel_size : float or (z, y, x), optional
        For stacks without calibration, µm.
    threshold : "otsu" or float
        Solid threshold for the voxel-count density of a grayscale stack.
    connectivity : {6, 18, 26}
        For connected regions of a volume.
    contact_tolerance_um : float, optional
        Gap below which two particles touch (networks); ``None`` keeps the profile default.
    segment_options : dict, optional
        Keyword arguments of :func:`tomocompare.segment.segment` for stacks.
    trajectory : bool
        Measure the trajectory of a run (for the dynamics figures).
    max_frames : int
        At most this many frames of the trajectory are measured, evenly spaced, first and last included.

    Returns
    -------
    Side

    Raises
    ------
    InputError
        Missing path, unknown format, unreadable or invalid content.
    """
    profile = _profile_module()
    mopts = {"axis": axis, "bins": bins, "wavelength": wavelength, "connectivity": connectivity}
    if contact_tolerance_um is not None:
        mopts["contact_tolerance_um"] = float(contact_tolerance_um)
    options = {"axis": axis, "bins": bins, "wavelength": wavelength, "connectivity": connectivity,
               "contact_tolerance_um": contact_tolerance_um, "threshold": threshold,
               "voxel_size": voxel_size, "segment_options": dict(segment_options or {})}
    label = label or name
    if isinstance(source, ParticleTable):
        result = profile.measure(source, **mopts)
        return Side(name, label, "table", f"<ParticleTable n={len(source)}>", source, result, options=options)
    if isinstance(source, Volume):
        return _load_stack(source, name, label, f"<Volume {source.shape}>", mopts, options)
    path = Path(source)
    kind = _classify_path(path)
    if kind == "run":
        run_meta = read_run_json(path)  # checked before anything else reads the run
        table = _run_table(path)
        result = profile.measure(path, **mopts)
        traj = fronts = None
        if (path / "trajectory.h5").exists():
            frames = profile.open_frames(path)
            if trajectory:
                n_frames = frames.n_frames
                picked = np.unique(np.round(np.linspace(0, n_frames - 1, min(n_frames, max_frames))).astype(int))
                traj = profile.measure_trajectory(path, frames=picked.tolist(),
                                                  **{k: v for k, v in mopts.items()
                                                     if k in ("axis", "bins", "wavelength", "contact_tolerance_um")})
            jam = run_meta.get("jam_frame")
            last = frames.frame(frames.n_frames - 1 if jam is None else int(jam)).meta
            if last.get("front_lo_um") is not None and last.get("front_hi_um") is not None:
                fronts = (float(last["front_lo_um"]), float(last["front_hi_um"]))
        return Side(name, label, "run", str(path), table, result, trajectory=traj, run_meta=run_meta,
                    options=options, fronts_um=fronts)
    if kind == "trajectory":
        raise InputError("a trajectory file: give its run directory (the folder holding run.json) instead",
                         file=path)
    if kind == "table":
        table = read_particles(path)
        result = profile.measure(table, **mopts)
        return Side(name, label, "table", str(path), table, result, options=options)
    from .io import read_volume

    volume = read_volume(path, voxel_size=voxel_size)
    return _load_stack(volume, name, label, str(path), mopts, options)


def _run_table(run_dir: Path) -> ParticleTable:
    """The run's wall: the jam frame when the run jammed (``jammed.csv``), else the last frame."""
    final = run_dir / "jammed.csv" if (run_dir / "jammed.csv").exists() else run_dir / "final.csv"
    if final.exists():
        table = read_particles(final)
    else:
        sim = importlib.import_module("sim")
        traj = sim.open_trajectory(run_dir)
        table = traj.frame(traj.n_frames - 1)
    meta = read_run_json(run_dir)
    extra = {k: meta[k] for k in ("box_um", "wavelength_um", "wall_axis") if k in meta and k not in table.meta}
    if extra:
        table = ParticleTable(table.to_dict(), source=table.source, meta={**table.meta, **extra})
    return table


def _load_stack(volume: Volume, name, label, source, mopts, options) -> Side:
    """Measure a stack twice on one λ: its voxels (density, connected regions) and its segmented particles."""
    profile = _profile_module()
    segment = _segment_module()
    vopts = dict(mopts)
    if volume.kind == "grayscale":
        vopts["threshold"] = options["threshold"]
    voxel_result = profile.measure(volume, orientation=False, **vopts)
    lam = voxel_result.summary.get("wavelength_um")
    seg = segment.segment(volume, **options["segment_options"])
    table = seg.table
    if len(table) == 0:
        raise InputError("segmentation found no particles (try --seg-threshold or --min-size)", file=source)
    meta = dict(table.meta)
    meta.setdefault("box_um", tuple(volume.box_um()))
    table = ParticleTable(table.to_dict(), source=table.source, meta=meta)
    result = profile.measure(table, **dict(mopts, wavelength=lam if lam is not None else mopts["wavelength"]))
    options = dict(options, segmentation={k: v for k, v in seg.meta.items() if not isinstance(v, (dict, list))}
                   if isinstance(seg.meta, dict) else {})
    return Side(name, label, "stack", source, table, result, volume=volume, labels=seg.labels,
                voxel_result=voxel_result, options=options)


# --------------------------------------------------------------------------- metrics
def common_grid_rms(xi_a, y_a, xi_b, y_b, *, n: int = 101) -> float | None:
    """RMS difference of two profiles on a common grid of the ξ range both cover.

    Parameters
    ----------
    xi_a, y_a, xi_b, y_b : array_like, shape (Ba,), (Bb,)
        Bin positions (reduced) and values; NaN values are dropped.
    n : int
        Points of the common grid.

    Returns
    -------
    float or None
        ``sqrt(mean((a − b)²))`` over the grid, ``None`` when the ranges do not overlap.
    """
    def clean(x, y):
        x, y = np.asarray(x, float), np.asarray(y, float)
        ok = np.isfinite(x) & np.isfinite(y)
        order = np.argsort(x[ok])
        return x[ok][order], y[ok][order]

    xa, ya = clean(xi_a, y_a)
    xb, yb = clean(xi_b, y_b)
    if xa.size < 2 or xb.size < 2:
        return None
    lo, hi = max(xa[0], xb[0]), min(xa[-1], xb[-1])
    if not hi > lo:
        return None
    grid = np.linspace(lo, hi, n)
    d = np.interp(grid, xa, ya) - np.interp(grid, xb, yb)
    return float(np.sqrt(np.mean(d**2)))


def _distances(a, b) -> dict:
    from scipy import stats

    a = np.asarray(a if a is not None else [], float)
    b = np.asarray(b if b is not None else [], float)
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    if a.size == 0 or b.size == 0:
        return {"ks_statistic": None, "ks_pvalue": None, "wasserstein_deg": None, "n_model": int(a.size),
                "n_experiment": int(b.size)}
    ks = stats.ks_2samp(a, b)
    return {"ks_statistic": float(ks.statistic), "ks_pvalue": float(ks.pvalue),
            "wasserstein_deg": float(stats.wasserstein_distance(a, b)),
            "n_model": int(a.size), "n_experiment": int(b.size)}


def _num(v):
    return None if v is None or not np.isfinite(float(v)) else float(v)


def agreement_metrics(model: Side, experiment: Side) -> dict:
    """The agreement metrics of the module docstring, as a JSON-ready dict."""
    pm, pe = model.profile, experiment.profile
    sm, se = model.summary, experiment.summary
    out = {"density_rms_difference": common_grid_rms(pm["reduced_position"], pm["density"],
                                                     pe["reduced_position"], pe["density"])}
    for key in ("max_density", "wall_thickness_um", "orientation_mean_deg", "orientation_fwhm_deg",
                "volume_fraction", "tilt_mean_deg", "order_parameter_S", "largest_cluster_fraction"):
        a, b = _num(sm.get(key)), _num(se.get(key))
        out[key] = {"model": a, "experiment": b, "difference": None if a is None or b is None else a - b}
    rw = []
    for s in (sm, se):
        w, lam = _num(s.get("wall_thickness_um")), _num(s.get("wavelength_um"))
        rw.append(None if w is None or not lam else w / lam)
    out["reduced_wall_thickness"] = {"model": rw[0], "experiment": rw[1],
                                     "difference": None if None in rw else rw[0] - rw[1]}
    out["section_angle"] = _distances(_angles(model.result, "section_angle_deg"),
                                      _angles(experiment.result, "section_angle_deg"))
    out["tilt"] = _distances(_angles(model.result, "tilt_deg"), _angles(experiment.result, "tilt_deg"))
    out["structure"] = {"model": sm.get("structure"), "experiment": se.get("structure")}
    out["same_structure"] = (sm.get("structure") is not None and sm.get("structure") == se.get("structure"))
    # the wall's own shape, without the engulfment criterion (a stack has no engulfed flags)
    out["wall_structure"] = {"model": _wall_structure(sm), "experiment": _wall_structure(se)}
    out["same_wall_structure"] = (out["wall_structure"]["model"] is not None
                                  and out["wall_structure"]["model"] == out["wall_structure"]["experiment"])
    # a stack's density is its voxels'; how far its segmented particles are from them (and from the
    # other side) says how much the particle fits add or lose
    out["segmented_particles"] = None
    for stack_side, other in ((experiment, model), (model, experiment)):
        if stack_side.voxel_result is None:
            continue
        pp, po = stack_side.particle_profile, other.profile
        a, b = _num(stack_side.result.summary.get("max_density")), _num(stack_side.summary.get("max_density"))
        out["segmented_particles"] = {
            "side": stack_side.name,
            "density_rms_difference_to_voxels": common_grid_rms(pp["reduced_position"], pp["density"],
                                                                stack_side.profile["reduced_position"],
                                                                stack_side.profile["density"]),
            f"density_rms_difference_to_{other.name}": common_grid_rms(pp["reduced_position"], pp["density"],
                                                                       po["reduced_position"], po["density"]),
            "max_density": {"particles": a, "voxels": b, "difference": None if a is None or b is None else a - b},
            "n_particles": len(stack_side.table)}
        break
    return out


def _wall_structure(summary: dict):
    """compact / sandwich from the summary's inner/border density ratio alone (None when undecided)."""
    from analysis import wall_structure

    return wall_structure(summary.get("inner_border_ratio"))


def orientation_profile(side: "Side", *, bins: int = 10) -> dict:
    """Mean and FWHM of the platelets' section angle in ``bins`` coarse bins of ξ.

    The profile's own bins are too thin for an orientation distribution of a few tens of
    platelets; these bins span the same ξ range. Uses :func:`analysis.binned_orientation`
    (FWHM from half-maximum crossings of a smoothed histogram; NaN where a bin has too few).

    Returns
    -------
    dict
        ``xi`` (bin centres), ``mean_deg``, ``fwhm_deg``, ``count``, arrays of shape (bins,).
    """
    from analysis import binned_orientation

    nan = np.full(bins, np.nan)
    lam, centre = side.wavelength_um, side.wall_centre_um
    edges_um = np.asarray(getattr(side.result, "edges_um", np.zeros(0)), float)
    sec = _per_particle(side.result, side.table, "section_angle_deg")
    if sec is None or not lam or centre is None or edges_um.size < 2:
        return {"xi": nan.copy(), "mean_deg": nan.copy(), "fwhm_deg": nan.copy(), "count": np.zeros(bins, int)}
    k = "xyz".index(side.summary.get("axis") or side.options.get("axis", "x"))
    xi_edges = np.linspace(edges_um[0] - centre, edges_um[-1] - centre, bins + 1) / lam
    ok = np.isfinite(sec)
    xi = (side.table.centers_um[ok, k] - centre) / lam
    mean, fwhm, count = binned_orientation(xi, sec[ok], xi_edges)
    return {"xi": 0.5 * (xi_edges[:-1] + xi_edges[1:]), "mean_deg": mean, "fwhm_deg": fwhm, "count": count}


# --------------------------------------------------------------------------- pictures
def _side_curves(side: Side, orientation_bins: int) -> dict:
    p = side.profile
    o = orientation_profile(side, bins=orientation_bins)
    return {"name": side.name, "label": side.label, "xi": p["reduced_position"], "density": p["density"],
            "orientation": o, "mean_deg": o["mean_deg"], "fwhm_deg": o["fwhm_deg"],
            "section_angle_deg": _angles(side.result, "section_angle_deg"),
            "tilt_deg": _angles(side.result, "tilt_deg")}


def _section_window(side: Side, axis: str):
    """x–y window (x0, x1, y0, y1) µm, z of the cut, and the ξ extent, one wavelength wide."""
    box = side.table.meta.get("box_um") if side.table is not None else None
    if side.volume is not None:
        box = side.volume.box_um()
    if box is None and side.table is not None and len(side.table):
        c, r = side.table.centers_um, side.table.bounding_radius_um[:, None]
        lo, hi = (c - r).min(0), (c + r).max(0)
        box = (lo[0], hi[0], lo[1], hi[1], lo[2], hi[2])
    box = [float(v) for v in box]
    k = "xyz".index(axis)
    # the section plane contains the wall normal: (axis, next axis), cut through the middle of the third
    u, v = k, (k + 1) % 3
    w = 3 - u - v
    lam, xc = side.wavelength_um, side.wall_centre_um
    a0, a1 = box[2 * u], box[2 * u + 1]
    if lam and xc is not None:
        a0, a1 = max(a0, xc - lam / 2), min(a1, xc + lam / 2)
    xi = ((a0 - xc) / lam, (a1 - xc) / lam) if lam and xc is not None else None
    cut = 0.5 * (box[2 * w] + box[2 * w + 1])
    return (a0, a1, box[2 * v], box[2 * v + 1]), (u, v, w), cut, xi


def _cross_section(side: Side, axis: str, voxel_um: float | None):
    (a0, a1, b0, b1), (u, v, w), cut, xi = _section_window(side, axis)
    if side.volume is not None:
        vol = side.volume
        zyx = {0: 2, 1: 1, 2: 0}  # physical axis index (x, y, z) → array axis (z, y, x)
        centres = vol.axis_centers_um(zyx[w])
        j = int(np.clip(np.argmin(np.abs(centres - cut)), 0, vol.shape[zyx[w]] - 1))
        sl = [slice(None)] * 3
        sl[zyx[w]] = j
        img = np.asarray(vol.data[tuple(sl)], dtype=np.float32)
        # remaining array axes in order (z, y, x) minus w; put v rows, u columns
        rest = [ax for ax in (0, 1, 2) if ax != zyx[w]]
        if rest.index(zyx[u]) == 0:
            img = img.T
        cu, cv = vol.axis_centers_um(zyx[u]), vol.axis_centers_um(zyx[v])
        iu = (cu >= a0) & (cu <= a1)
        iv = (cv >= b0) & (cv <= b1)
        img = img[np.ix_(iv, iu)]
        du, dv = vol.voxel_size_um[zyx[u]], vol.voxel_size_um[zyx[v]]
        extent = (cu[iu][0] - du / 2, cu[iu][-1] + du / 2, cv[iv][0] - dv / 2, cv[iv][-1] + dv / 2)
        return {"label": f"{side.label}: stack slice", "image": img, "extent_um": extent, "cmap": "gray",
                "xi_extent": xi}
    voxelize = importlib.import_module("tomocompare.voxelize").voxelize
    thick = float(np.median(side.table["thickness"])) if len(side.table) else 1.0
    vs = float(voxel_um) if voxel_um else max(0.05, min(0.25, thick / 4, (a1 - a0) / 400))
    box = [0.0] * 6
    box[2 * u], box[2 * u + 1] = a0, a1
    box[2 * v], box[2 * v + 1] = b0, b1
    box[2 * w], box[2 * w + 1] = cut - vs / 2, cut + vs / 2
    zyx = {0: 2, 1: 1, 2: 0}
    try:
        vol = voxelize(side.table, voxel_size=vs, box_um=tuple(box), mode="fraction")
        img = np.asarray(vol.data, dtype=np.float32).take(0, axis=zyx[w])
        rest = [ax for ax in (0, 1, 2) if ax != zyx[w]]
        if rest.index(zyx[u]) == 0:
            img = img.T
    except InputError:  # no particle crosses the plane: an empty section
        img = np.zeros((max(1, int(np.ceil((b1 - b0) / vs))), max(1, int(np.ceil((a1 - a0) / vs)))), np.float32)
    (x0, x1, y0, y1) = (a0, a0 + img.shape[1] * vs, b0, b0 + img.shape[0] * vs)
    return {"label": f"{side.label}: particles cut at {'xyz'[w]} = {cut:.1f} µm", "image": img,
            "extent_um": (x0, x1, y0, y1), "cmap": "gray", "xi_extent": xi}


def _render_side(side: Side, tmp: Path, axis: str, made: list):
    from . import _render

    if side.table is None or len(side.table) == 0:
        return
    nets = _per_particle(side.result, side.table, "network_labels")
    tilt = _per_particle(side.result, side.table, "tilt_deg")
    fronts = side.fronts_um
    if nets is not None:
        _render.render_particles(side.table, tmp / f"{side.name}_network.png", color_by="network", scalars=nets,
                                 axis=axis, fronts_um=fronts, title=f"{side.label}: networks")
        made.append(f"{side.name}_network.png")
    if tilt is not None:
        _render.render_particles(side.table, tmp / f"{side.name}_tilt.png", color_by="tilt", scalars=tilt,
                                 axis=axis, fronts_um=fronts, title=f"{side.label}: tilt")
        made.append(f"{side.name}_tilt.png")
    if side.volume is not None:
        _render.render_volume(side.volume, tmp / f"{side.name}_volume.png", axis=axis,
                              level=side.options.get("threshold") if not isinstance(
                                  side.options.get("threshold"), str) else None,
                              title=f"{side.label}: stack isosurface")
        made.append(f"{side.name}_volume.png")


def _renders(sides, tmp: Path, axis: str):
    """3D renderings of every side → (file names made, note or None)."""
    made, note = [], None
    for s in sides:
        try:
            _render_side(s, tmp, axis, made)
        except (RuntimeError, OSError, ImportError) as exc:  # no OpenGL context (EGL/OSMesa missing)
            note = (f"3D rendering failed ({type(exc).__name__}: {str(exc).splitlines()[0][:200]}); "
                    "offscreen VTK needs EGL (Debian: libegl1 libegl-mesa0) or OSMesa")
            break
    return made, note


def _render_child(sides, tmp: Path, axis: str, conn):
    try:
        conn.send(_renders(sides, tmp, axis))
    except BaseException as exc:  # noqa: BLE001 — whatever happens, the parent gets an answer
        conn.send(([], f"3D rendering failed ({type(exc).__name__}: {str(exc)[:200]})"))
    finally:
        conn.close()


def _renders_in_background(sides, tmp: Path, axis: str):
    """Start the 3D renderings in a forked child, so that VTK overlaps the matplotlib figures.

    The child inherits the sides (nothing is pickled) and sends back the file names it wrote.
    Returns a function that waits for it and gives ``(made, note)``. Without ``fork`` or with one
    core, the renderings run in this process when that function is called.
    """
    import multiprocessing as mp
    import os

    if (os.cpu_count() or 1) < 2 or "fork" not in mp.get_all_start_methods():
        return lambda: _renders(sides, tmp, axis)
    ctx = mp.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_render_child, args=(sides, tmp, axis, send), daemon=True)
    proc.start()
    send.close()

    def wait():
        try:
            made, note = recv.recv()
        except EOFError:  # the child died without answering (a crash inside the OpenGL driver)
            made, note = [], "3D rendering process died"
        proc.join()
        if proc.exitcode not in (0, None) and note is None:
            note = f"3D rendering process exited with code {proc.exitcode}"
        return made, note

    return wait


def _trajectory_curves(traj: dict):
    def arr(*keys):
        for k in keys:
            if k in traj and traj[k] is not None:
                return np.asarray(traj[k], dtype=float)
        return None

    t = arr("time_s")
    delta = arr("interface_position_um")
    eng = arr("engulfed_fraction")
    perc = arr("largest_network_fraction")
    profiles = traj.get("profiles")
    xi = dens = None
    if isinstance(profiles, dict):
        xi = profiles.get("reduced_position")
        dens = profiles.get("density")
    elif isinstance(profiles, (list, tuple)) and profiles and isinstance(profiles[0], dict):
        xi = np.array([np.asarray(p["reduced_position"], float) for p in profiles])
        dens = np.array([np.asarray(p["density"], float) for p in profiles])
    if dens is None and "density" in traj:
        dens = traj["density"]
        xi = traj.get("reduced_position")
    return t, delta, eng, perc, (None if xi is None else np.asarray(xi, float)), \
        (None if dens is None else np.asarray(dens, float))


# --------------------------------------------------------------------------- provenance
def _versions(model: Side, experiment: Side) -> dict:
    def ver(dist):
        try:
            return importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            return None

    from . import __version__

    out = {"tomocompare": __version__, "python": sys.version.split()[0], "platform": platform.platform()}
    for dist in ("numpy", "scipy", "scikit-image", "matplotlib", "pyvista", "vtk", "dask", "h5py", "tifffile"):
        out[dist] = ver(dist)
    out["lammps_package"] = ver("lammps")
    for side in (model, experiment):
        if side.run_meta:
            for key in ("lammps_version", "lammps"):
                if key in side.run_meta:
                    out[f"lammps_run_{side.name}"] = side.run_meta[key]
                    break
    return out


def _describe_input(side: Side) -> dict:
    d = {"source": side.source, "kind": side.kind, "n_particles": None if side.table is None else len(side.table)}
    if side.volume is not None:
        d.update(shape_zyx=list(side.volume.shape), voxel_size_um_zyx=list(side.volume.voxel_size_um),
                 volume_kind=side.volume.kind)
        if side.volume.meta.get("imaging"):
            d["imaging"] = side.volume.meta["imaging"]
    if side.run_meta:
        d["run"] = {k: side.run_meta[k] for k in side.run_meta if not isinstance(side.run_meta[k], (list, dict))
                    or k in ("box_um", "scene")}
    return d


# --------------------------------------------------------------------------- report
def _check_out_dir(out_dir: Path):
    """The report folder may be written: missing, empty or an earlier report (never another folder)."""
    check_output(out_dir, kind="report")


def build_report(model, experiment, out_dir, *, axis: str = "x", bins: int = 40, wavelength=None,
                 model_wavelength=None, experiment_wavelength=None, voxel_size=None, model_voxel_size=None,
                 experiment_voxel_size=None, threshold="otsu", connectivity: int = 26,
                 contact_tolerance_um=None, segment_options: dict | None = None,
                 model_label: str = "model", experiment_label: str = "experiment",
                 section_voxel_um: float | None = None, orientation_bins: int = 10, render: bool = True,
                 title: str | None = None) -> Path:
    """Measure a model and an experiment the same way and write the comparison report.

    Parameters
    ----------
    model, experiment : str, Path, ParticleTable or Volume
        Each a run directory, a particle table (file or object) or a stack (file or Volume);
        stacks are segmented with ``segment_options``.
    out_dir : str or Path
        Report folder (created; an earlier report there is replaced).
    axis : {"x", "y", "z"}
        Wall-normal axis, both sides.
    bins : int
        Profile bins, both sides.
    wavelength : float, "auto" or None
        λ in µm for both sides unless ``model_wavelength`` / ``experiment_wavelength`` is given
        (``None``: recorded in the input, else estimated; ``"auto"``: estimated).
    voxel_size : float or (z, y, x), optional
        Voxel size (µm) for uncalibrated stacks, unless the per-side value is given.
    threshold : "otsu" or float
        Solid threshold for the voxel-count density of grayscale stacks.
    connectivity : {6, 18, 26}
        Connected-region connectivity for volumes.
    contact_tolerance_um : float, optional
        Contact tolerance for particle networks (default of :mod:`tomocompare.profile`).
    segment_options : dict, optional
        Keyword arguments of :func:`tomocompare.segment.segment` (``threshold``, ``denoise``,
        ``separation``, ``shape``, ``min_size_voxels``, ``chunks``).
    section_voxel_um : float, optional
        Pixel size of the cross-sections drawn from particle tables (default ≈ thickness/4).
    orientation_bins : int
        Coarse ξ bins of the orientation-vs-thickness figure (see :func:`orientation_profile`).
    render : bool
        Make the 3D renderings (pyvista offscreen).

    Returns
    -------
    Path
        The report folder; ``report.html``, ``report.json`` and the PNGs inside.

    Raises
    ------
    InputError
        Missing or unreadable inputs, unknown formats, an ``out_dir`` that is not an earlier report.
    """
    out_dir = Path(out_dir)
    _check_out_dir(out_dir)
    if isinstance(orientation_bins, bool) or not isinstance(orientation_bins, (int, np.integer)) \
            or orientation_bins < 1:
        raise InputError(f"orientation_bins must be a positive integer, got {orientation_bins!r}")
    common = {"axis": axis, "bins": bins, "threshold": threshold, "connectivity": connectivity,
              "contact_tolerance_um": contact_tolerance_um, "segment_options": segment_options}
    steps = progress(total=5, desc="report", unit="step")
    try:
        m = load_side(model, name="model", label=model_label,
                      wavelength=wavelength if model_wavelength is None else model_wavelength,
                      voxel_size=voxel_size if model_voxel_size is None else model_voxel_size, **common)
        steps.update()
        e = load_side(experiment, name="experiment", label=experiment_label,
                      wavelength=wavelength if experiment_wavelength is None else experiment_wavelength,
                      voxel_size=voxel_size if experiment_voxel_size is None else experiment_voxel_size, **common)
        steps.update()
        sides = [m, e]
        with atomic_path(out_dir, directory=True, kind="report") as tmp:
            tmp.chmod(0o755)  # mkdtemp makes it private; a report is for sharing
            made: list[str] = []
            renders = _renders_in_background(sides, tmp, axis) if render else None
            metrics = agreement_metrics(m, e)
            curves = [_side_curves(s, orientation_bins) for s in sides]
            dens_curves = list(curves)
            for s_ in sides:
                if s_.voxel_result is not None:
                    pp = s_.particle_profile
                    dens_curves.append({"name": f"{s_.name}_particles", "label": f"{s_.label} (segmented particles)",
                                        "xi": pp["reduced_position"], "density": pp["density"]})
            _figures.density_figure(dens_curves, tmp / "density.png")
            made.append("density.png")
            if any(np.isfinite(c["mean_deg"]).any() for c in curves):
                _figures.orientation_figure([dict(c, xi=c["orientation"]["xi"]) for c in curves],
                                            tmp / "orientation.png")
                made.append("orientation.png")
            sa, ti = metrics["section_angle"], metrics["tilt"]
            if any(c["section_angle_deg"].size for c in curves):
                _figures.orientation_histogram_figure(
                    curves, tmp / "section_angle_hist.png", key="section_angle_deg",
                    title=_ks_title("section angle", sa))
                made.append("section_angle_hist.png")
            if any(c["tilt_deg"].size for c in curves):
                _figures.orientation_histogram_figure(curves, tmp / "tilt_hist.png", key="tilt_deg", range_deg=(0, 90),
                                                      bins=18, xlabel="tilt θ (deg)", title=_ks_title("tilt", ti))
                made.append("tilt_hist.png")
            steps.update()
            panels = [_cross_section(s, axis, section_voxel_um) for s in sides if s.table is not None or s.volume]
            _figures.cross_section_figure(panels, tmp / "cross_sections.png")
            made.append("cross_sections.png")
            traj_json = None
            for s in sides:
                if s.trajectory is None:
                    continue
                t, delta, eng, perc, xi, dens = _trajectory_curves(s.trajectory)
                traj_json = {"side": s.name, "time_s": t, "interface_position_um": delta, "engulfed_fraction": eng,
                             "largest_network_fraction": perc}
                if delta is not None and perc is not None:
                    _figures.percolation_figure([{"label": s.label, "interface_position_um": delta,
                                                  "largest_network_fraction": perc}], tmp / "percolation.png")
                    made.append("percolation.png")
                if dens is not None and t is not None and dens.ndim == 2 and dens.shape[0] == t.size:
                    _figures.density_timelapse_figure(xi, dens, t, tmp / "density_timelapse.png")
                    made.append("density_timelapse.png")
                if t is not None and eng is not None:
                    _figures.engulfed_figure([{"label": s.label, "time_s": t, "engulfed_fraction": eng}],
                                             tmp / "engulfed.png")
                    made.append("engulfed.png")
                break
            render_note = None
            if renders is not None:
                rendered, render_note = renders()
                made += rendered
            steps.update()
            provenance = {
                "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                "command": " ".join(sys.argv) if sys.argv and "tomocompare" in sys.argv[0] else None,
                "inputs": {"model": _describe_input(m), "experiment": _describe_input(e)},
                "parameters": {"axis": axis, "bins": bins, "model": m.options, "experiment": e.options,
                               "section_voxel_um": section_voxel_um, "orientation_bins": orientation_bins},
                "versions": _versions(m, e),
            }
            report = {
                "title": title or "tomocompare report: model vs experiment",
                "metrics": metrics,
                "summary": {"model": m.summary, "experiment": e.summary},
                "profile": {"model": m.profile, "experiment": e.profile,
                            **{f"{s_.name}_particles": s_.particle_profile for s_ in sides if s_.voxel_result is not None}},
                "orientation_profile": {c["name"]: c["orientation"] for c in curves},
                "trajectory": traj_json,
                "notes": [n for n in (render_note,) if n],
                "figures": {f: REPORT_FIGURES[f] for f in made},
                "provenance": provenance,
            }
            (tmp / "report.json").write_text(_html.json_text(report))
            _html.write_html(tmp / "report.html", report["title"], _sections(report, m, e, made, tmp),
                             subtitle=f"{m.label}: {m.source}  ·  {e.label}: {e.source}  ·  "
                                      f"{provenance['created_utc']}")
            steps.update()
    finally:
        steps.close()  # also on errors: the one-line message is not glued to a half bar
    return out_dir


def _ks_title(what, d):
    if d.get("ks_statistic") is None:
        return f"{what}: no two-sample distance (one side has no angles)"
    return (f"{what}: KS D = {d['ks_statistic']:.3f} (p = {d['ks_pvalue']:.2g}), "
            f"W₁ = {d['wasserstein_deg']:.2f}°")


def _fmt_pair(d):
    return [d.get("model"), d.get("experiment"), d.get("difference")]


def _sections(report, m: Side, e: Side, made, tmp: Path):
    met = report["metrics"]
    rows = [["density RMS difference (common ξ grid)", None, None, met["density_rms_difference"]]]
    names = {"max_density": "max density", "wall_thickness_um": "wall thickness (µm)",
             "reduced_wall_thickness": "wall thickness / λ", "orientation_mean_deg": "orientation mean (deg)",
             "orientation_fwhm_deg": "orientation FWHM (deg)", "volume_fraction": "volume fraction",
             "tilt_mean_deg": "mean tilt (deg)", "order_parameter_S": "order parameter S",
             "largest_cluster_fraction": "largest network fraction"}
    for k, label in names.items():
        rows.append([label] + _fmt_pair(met[k]))
    for k, label in (("section_angle", "section angle"), ("tilt", "tilt")):
        d = met[k]
        rows.append([f"{label}: KS statistic D (p-value)", None, None,
                     None if d["ks_statistic"] is None else f"{d['ks_statistic']:.3f} (p = {d['ks_pvalue']:.2g})"])
        rows.append([f"{label}: 1-Wasserstein distance (deg)", None, None, d["wasserstein_deg"]])
    rows.append(["structure", met["structure"]["model"], met["structure"]["experiment"],
                 "same" if met["same_structure"] else "different"])
    rows.append(["wall structure (density shape only)", met["wall_structure"]["model"],
                 met["wall_structure"]["experiment"], "same" if met["same_wall_structure"] else "different"])
    sp = met.get("segmented_particles")
    if sp:
        rows.append([f"segmented particles ({sp['side']}): density RMS difference to the stack voxels", None, None,
                     sp["density_rms_difference_to_voxels"]])
        md = sp["max_density"]
        rows.append([f"segmented particles ({sp['side']}): max density (particles − voxels)", None, None,
                     md["difference"]])
    rows.append(["wavelength λ (µm)", m.wavelength_um, e.wavelength_um, None])
    rows.append(["particles", len(m.table) if m.table is not None else None,
                 len(e.table) if e.table is not None else None, None])

    def imgs(*names):
        return [(tmp / n, REPORT_FIGURES[n]) for n in names if n in made]

    sections = [{"title": "Summary and agreement", "table": {"header": ["quantity", m.label, e.label,
                                                                        "difference / distance"], "rows": rows},
                 "note": "Differences are model − experiment. Profiles are compared on the ξ range both cover. "
                         "The density of a stack is that of its thresholded voxels; its orientations and "
                         "networks are those of its segmented particles (the 'segmented particles' rows compare "
                         "the particles' own density with the voxels'). 'structure' includes the "
                         "engulfment criterion (> 30 % of the initial particles engulfed), which only a "
                         "simulation records; 'wall structure' compares the density profiles alone."}]
    sections.append({"title": "Packing density across the wall", "images": imgs("density.png")})
    sections.append({"title": "Orientation", "images": imgs("orientation.png", "section_angle_hist.png",
                                                            "tilt_hist.png")})
    sections.append({"title": "3D views", "images": imgs("model_network.png", "experiment_network.png",
                                                        "model_tilt.png", "experiment_tilt.png",
                                                        "model_volume.png", "experiment_volume.png"),
                     "note": " ".join(report.get("notes") or []) or None})
    sections.append({"title": "Cross-sections", "images": [im + ("wide",) for im in imgs("cross_sections.png")]})
    dyn = imgs("percolation.png", "density_timelapse.png", "engulfed.png")
    if dyn:
        sections.append({"title": "Dynamics of the run", "images": dyn})
    prov = report["provenance"]
    sections.append({"title": "Provenance",
                     "table": {"header": ["item", "value"],
                               "rows": [["created (UTC)", prov["created_utc"]],
                                        [f"{m.label} input", f"{m.kind}: {m.source}"],
                                        [f"{e.label} input", f"{e.kind}: {e.source}"]]
                               + [[k, v] for k, v in prov["versions"].items()]},
                     "pre": json.dumps(_html._plain(prov["parameters"]), indent=2)})
    return sections
