"""``tomocompare profile``: density, orientation, percolation and structure of any input.

Reads a particle table, a calibrated volume, a run directory or a trajectory, calls the shared
measurements of :mod:`analysis` and writes the profile CSV, the summary JSON, a Results table and
plots. The measurements themselves live in ``analysis``; this module only routes and writes.

Conventions
-----------
* Bins: ``bins`` equal slabs over the box (tables: ``box_um`` argument, else ``meta['box_um']``,
  else the particles' bounds; volumes: the stack) along the wall axis.
  ``reduced_position = (bin centre − wall centre) / λ``.
* Wall centre: the midpoint of the ice fronts when the input carries them (``front_lo_um``,
  ``front_hi_um`` in the meta), else the midpoint of the detected wall limits, else the box centre.
* λ (``wavelength``): a number (µm); ``None`` → the input's ``wavelength_um`` (table/volume meta or
  run.json), else estimated; ``"auto"`` → always estimated from the period of the profile
  (:func:`analysis.estimate_wavelength`; one wall in the box → the box extent, with a warning).
  A λ larger than the box is accepted with a warning (the profile then spans less than one period).
* ``volume_fraction`` is the solid fraction of the whole binned range, ``mean_density`` the mean
  density between the wall limits, ``max_density`` the largest bin of the profile.
* ``n_particles`` per bin counts particle centres (tables) or label centroids (label volumes).
* Orientation from tables uses the platelets only; from volumes the structure tensor
  (:func:`analysis.structure_tensor_orientation`, Gaussian derivatives of 1 voxel, window
  ``sigma_window_um``, default 2 voxels), weighted by the solid fraction. Fraction volumes are
  solid for percolation where ≥ 0.5.
* Memory: the volume profile streams z-slabs; the structure tensor works on slabs of about
  32 M voxels (≈ 1.2 GB peak); connected regions load the solid mask (1 B a voxel) and the labels
  (4 B a voxel) whole, as ``scipy.ndimage.label`` needs.
* Time-lapse: ``interface_position_um`` Δ is the distance each front has travelled,
  ``((hi₀ − lo₀) − (hi − lo)) / 2`` from the fronts of the first frame.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import analysis as an
from analysis import InputError, ParticleTable, Volume, atomic_path

from . import _profile_blocks as _blocks
from . import _profile_walls as pw
from .io import read_run_json

__all__ = ["ProfileResult", "measure", "measure_trajectory", "open_frames", "check_time_lapse", "PROFILE_COLUMNS", "SUMMARY_KEYS",
           "write_profile_csv", "write_summary_json", "write_results_csv", "plot_profile", "plot_timelapse",
           "results_row", "wall_results_rows", "write_walls_csv", "SETTINGS_COLUMNS", "DEFAULT_THRESHOLD"]

PROFILE_COLUMNS = ("reduced_position", "position_um", "density", "n_particles", "orientation_mean_deg",
                   "orientation_fwhm_deg")
SUMMARY_KEYS = ("n_particles", "volume_fraction", "max_density", "wall_thickness_um", "wavelength_um",
                "orientation_mean_deg", "orientation_fwhm_deg", "tilt_mean_deg", "order_parameter_S",
                "percolation_threshold_estimate", "largest_cluster_fraction", "n_clusters", "spans", "structure",
                "wall_normal", "wall_normal_uncertainty_deg", "n_walls", "wavelength_sd_um")
#: Threshold of grayscale stacks when none is given (ImageJ's Otsu on the raw stack histogram).
DEFAULT_THRESHOLD = "otsu"
#: Where a grayscale stack's density profile comes from (``measure(density=...)``).
DENSITY_SOURCES = ("voxels", "grey")
#: Block edge (voxels) of the segmentation behind ``density="grey"`` for a lazy (out-of-core) stack.
LAZY_CHUNK_VOXELS = 256
#: Peak bytes per voxel of a structure-tensor slab (analysis: ≈ 1.2 GB for 32 M voxels).
_ST_BYTES_PER_VOXEL = 40
_FINE_WIDTH_UM = 0.25
_MAX_FINE = 4000


@dataclass
class ProfileResult:
    """What :func:`measure` found.

    Attributes
    ----------
    profile : dict of str → ndarray, each shape (bins,)
        The profile CSV columns (float; NaN where a value does not apply).
    summary : dict
        docs/contracts.md summary keys (None where not applicable) plus ``mean_density``,
        ``largest_cluster_volume_fraction``, ``wall_lo_um``, ``wall_hi_um``, ``wall_centre_um``,
        ``cos2_mean``, ``engulfed_fraction``, ``inner_border_ratio``, ``axis``, ``warnings``.
    tilt_deg, section_angle_deg : ndarray
        Per platelet (tables) or per voxel sample (volumes), deg.
    network_labels : ndarray or Volume or None
        Network id per particle, or a label Volume (uint32), or None when percolation was not asked.
    edges_um : ndarray, shape (bins + 1,)
    fine : dict
        ``edges_um`` and ``density`` of the fine profile used for wall limits and λ.
    walls : dict
        Every wall along the normal (:mod:`tomocompare._profile_walls`): ``table`` (one dict per
        wall), ``xi_edges`` (bins + 1,), ``density`` (complete walls, bins) reduced profiles,
        ``mean`` and ``sd`` across complete walls, ``complete`` (indices into ``table``).
    """

    profile: dict
    summary: dict
    tilt_deg: np.ndarray = field(default_factory=lambda: np.zeros(0))
    section_angle_deg: np.ndarray = field(default_factory=lambda: np.zeros(0))
    network_labels: object = None
    edges_um: np.ndarray = field(default_factory=lambda: np.zeros(0))
    fine: dict = field(default_factory=dict)
    source: str | None = None
    walls: dict = field(default_factory=dict)

    def __repr__(self):
        s = self.summary
        return (f"ProfileResult(source={self.source!r}, bins={len(self.profile['density'])}, "
                f"max_density={s.get('max_density')}, structure={s.get('structure')!r})")


# ----------------------------------------------------------------------------- helpers
def _clean(x):
    """JSON-safe: NaN/inf → None, numpy scalars → Python."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


def _finite_or_none(x):
    return float(x) if x is not None and math.isfinite(x) else None


def _check_bins(bins):
    if isinstance(bins, bool) or not isinstance(bins, (int, np.integer)) or not 1 <= bins <= an.MAX_BINS:
        raise InputError(f"bins must be an integer in 1..{an.MAX_BINS}, got {bins!r}")
    return int(bins)


def _check_tolerance(contact_tolerance_um):
    try:
        tol = float(contact_tolerance_um)
    except (TypeError, ValueError):
        tol = math.nan
    if not math.isfinite(tol) or tol < 0:
        raise InputError(f"contact tolerance must be a finite number >= 0 µm, got {contact_tolerance_um!r}")
    return tol


def _wavelength_arg(wavelength):
    if wavelength is None or (isinstance(wavelength, str) and wavelength.strip().lower() == "auto"):
        return None if wavelength is None else "auto"
    try:
        lam = float(wavelength)
    except (TypeError, ValueError):
        raise InputError(f"wavelength must be a length in µm or 'auto', got {wavelength!r}") from None
    if not math.isfinite(lam) or lam <= 0:
        raise InputError(f"wavelength must be positive and finite, got {wavelength!r} µm")
    return lam


def _resolve_wavelength(wavelength, meta, fine_v, fine_e, warnings):
    extent = float(fine_e[-1] - fine_e[0])
    lam = _wavelength_arg(wavelength)
    if lam is None and meta.get("wavelength_um") is not None:
        lam = float(meta["wavelength_um"])
    if lam is None or lam == "auto":
        lam, warn = an.estimate_wavelength(fine_v, fine_e)
        if warn:
            warnings.append(warn)
    elif lam > extent * (1 + 1e-9):
        warnings.append(f"wavelength {lam:g} µm is larger than the box ({extent:g} µm along the axis): "
                        "the profile spans less than one period")
    return float(lam)


def _fine_factor(extent_um, bins):
    width = extent_um / bins
    k = max(1, int(math.ceil(width / _FINE_WIDTH_UM)))
    return max(1, min(k, _MAX_FINE // bins))


def _wall_and_centre(fine_v, fine_e, coarse_width, lam, meta, warnings):
    wall = an.wall_limits(fine_v, fine_e, smooth_um=coarse_width, merge_um=0.25 * lam)
    if wall["reason"]:
        warnings.append(wall["reason"])
    if meta.get("front_lo_um") is not None and meta.get("front_hi_um") is not None:
        centre = 0.5 * (float(meta["front_lo_um"]) + float(meta["front_hi_um"]))
    elif wall["centre_um"] is not None:
        centre = wall["centre_um"]
    else:
        centre = 0.5 * (fine_e[0] + fine_e[-1])
    return wall, centre


def _mean_in(values, edges, lo, hi):
    if lo is None or not hi > lo:
        return None
    return float(an.rebin_profile(values, edges, [lo, hi])[0])


def _empty_summary():
    s = {k: None for k in SUMMARY_KEYS}
    s["spans"] = {"x": None, "y": None, "z": None}
    return s


# ----------------------------------------------------------------------------- table route
def _box_of(table, box_um):
    if box_um is None:
        box_um = table.meta.get("box_um")
    if box_um is not None:
        box = np.asarray(box_um, dtype=float).reshape(-1)
        if box.size != 6 or np.any(box[1::2] <= box[0::2]) or not np.all(np.isfinite(box)):
            raise InputError(f"box must be (x0, x1, y0, y1, z0, z1) with x0 < x1 ..., got {box_um!r}",
                             file=table.source)
        return box, False
    if len(table) == 0:
        raise InputError("an empty particle table needs a box (meta box_um or box_um=)", file=table.source)
    c = table.centers_um
    lo = np.array([(c[:, a] - an._density._axis_extent(table, a)).min() for a in range(3)])
    hi = np.array([(c[:, a] + an._density._axis_extent(table, a)).max() for a in range(3)])
    return np.column_stack([lo, hi]).reshape(-1), True


def _measure_table(table: ParticleTable, *, axis, wavelength, bins, contact_tolerance_um, box_um, percolation,
                   orientation):
    ax = an.axis_index(axis)
    warnings = []
    box, from_bounds = _box_of(table, box_um)
    if from_bounds:
        warnings.append("no box in the input: the particles' bounds are used as the box")
    a0, a1 = box[2 * ax], box[2 * ax + 1]
    others = [a for a in range(3) if a != ax]
    area = float(np.prod([box[2 * a + 1] - box[2 * a] for a in others]))
    extent = a1 - a0
    k = _fine_factor(extent, bins)
    fine_e = np.linspace(a0, a1, bins * k + 1)
    fine_v = an.table_density_profile(table, fine_e, axis=axis, cross_section_um2=area)
    edges = fine_e[::k]
    density = fine_v.reshape(bins, k).mean(axis=1)
    lam = _resolve_wavelength(wavelength, table.meta, fine_v, fine_e, warnings)
    wall, centre = _wall_and_centre(fine_v, fine_e, extent / bins, lam, table.meta, warnings)
    centres = 0.5 * (edges[:-1] + edges[1:])
    n = len(table)
    pos = table.centers_um[:, ax] if n else np.zeros(0)
    idx = np.searchsorted(edges, pos, side="right") - 1
    inside = (idx >= 0) & (idx < bins)
    counts = np.bincount(idx[inside], minlength=bins).astype(float)
    omean = np.full(bins, np.nan)
    ofwhm = np.full(bins, np.nan)
    s = _empty_summary()
    tilt = sec = np.zeros(0)
    plate = table["shape"] == "platelet" if n else np.zeros(0, bool)
    if orientation and plate.any():
        normals = table.normals[plate]
        tilt = an.tilt_deg(normals, axis=axis)
        sec = an.section_angle_deg(normals, axis=axis)
        omean, ofwhm, _ = an.binned_orientation(pos[plate], sec, edges)
        pw.platelet_orientation_summary(s, table, plate, tilt, sec, warnings)
    elif orientation and n:
        warnings.append("no platelets: orientation statistics need platelet normals")
    labels = None
    if percolation:
        if n == 1:
            warnings.append("one particle: one network of one particle")
        net = an.table_networks(table, box_um=None if from_bounds else box, contact_tolerance_um=contact_tolerance_um)
        labels = net["labels"]
        s.update(largest_cluster_fraction=net["largest_cluster_fraction"], n_clusters=net["n_clusters"],
                 largest_cluster_volume_fraction=net["largest_cluster_volume_fraction"], spans=net["spans"],
                 n_contacts=net.get("n_contacts"))
    eng = an.engulfed_fraction(table)
    structure, details = an.classify_structure(engulfed_frac=eng, values=fine_v, edges_um=fine_e,
                                               lo_um=wall["lo_um"], hi_um=wall["hi_um"])
    s.update(n_particles=n, volume_fraction=float(np.mean(fine_v)), max_density=float(density.max()),
             mean_density=_mean_in(fine_v, fine_e, wall["lo_um"], wall["hi_um"]),
             wall_thickness_um=wall["thickness_um"], wall_lo_um=wall["lo_um"], wall_hi_um=wall["hi_um"],
             wall_centre_um=centre, wavelength_um=lam, structure=structure, **details)
    profile = dict(reduced_position=(centres - centre) / lam, position_um=centres, density=density,
                   n_particles=counts, orientation_mean_deg=omean, orientation_fwhm_deg=ofwhm)
    return profile, s, warnings, tilt, sec, labels, edges, dict(edges_um=fine_e, density=fine_v)


# ----------------------------------------------------------------------------- volume route
def _threshold_value(volume, threshold, warnings):
    """(method, value) of the solid threshold of a grayscale stack (``value >= t`` is solid); (None, None)
    for other kinds.

    A method is ImageJ's ``setAutoThreshold("<Method> dark stack")`` on the whole raw stack
    (:func:`analysis.threshold_value`); a number is used as given. A constant stack has no automatic
    threshold: nothing is solid then (ImageJ would select every voxel), with a warning.
    """
    t = an.parse_threshold(threshold)
    if volume.kind != "grayscale":
        return None, None
    if not isinstance(t, str):
        return "value", float(t)
    hist = an.stack_histogram(volume.data, source=volume.meta.get("source"))
    if not hist.max > hist.min:
        warnings.append(f"constant stack (every voxel = {hist.min:g}): no {t} threshold, nothing is solid")
        return t, float(np.nextafter(hist.max, np.inf))
    return t, an.threshold_value(t, hist)


def _grey_levels(volume: Volume, warnings, given=None) -> dict:
    """Background and solid grey levels b, f: ``given`` (b, f), else measured where
    :func:`tomocompare.segment.segment` (its defaults: separated particles, so that unresolved gaps
    between stacked platelets stay out of the solid level) puts the background and the particles' interiors."""
    if given is not None:
        b, f = (float(v) for v in given)
        if not f > b:
            raise InputError(f"grey_levels must be (background, solid) with solid > background, got {given!r}")
        return {"background": b, "foreground": f, "volume_fraction": True, "warnings": [], "given": True}
    from .segment import segment

    lazy = not isinstance(volume.data, np.ndarray)  # dask/zarr/HDF5: segmented block by block, out of core
    levels = segment(volume, chunks=LAZY_CHUNK_VOXELS if lazy else None).meta["grey_levels"]
    warnings.extend(f"grey density: {w}" for w in levels["warnings"])
    return levels


def _grey_layers(volume: Volume, axis, warnings, given=None):
    """Solid fraction per layer from the grey values: (layer mean − b)/(f − b), or None when b, f fail
    (levels from :func:`_grey_levels`)."""
    mean_grey = an.volume_layer_profile(volume.with_data(volume.data, kind="fraction"), axis=axis)
    levels = _grey_levels(volume, warnings, given)
    if levels["volume_fraction"] is None:
        warnings.append("grey density unavailable: voxel counts used")
        return None, levels
    return (mean_grey - levels["background"]) / (levels["foreground"] - levels["background"]), levels


def _st_chunk_z(volume, memory_limit):
    """z-slices per structure-tensor slab within the budget (None: the default ≈ 32 M voxels, 1.2 GB)."""
    from ._budget import parse_memory_limit

    plane = int(volume.shape[1]) * int(volume.shape[2])
    fit = parse_memory_limit(memory_limit) // (_ST_BYTES_PER_VOXEL * plane)
    return None if fit * plane >= 32 * 2**20 else int(max(1, fit))


def _measure_volume(volume: Volume, *, axis, wavelength, bins, connectivity, threshold, percolation, orientation,
                    sigma_window_um, density="voxels", grey_levels=None, memory_limit=None, scheduler=None):
    ax = an.axis_index(axis)
    arr_axis = 2 - ax
    warnings = []
    if connectivity not in an.CONNECTIVITY:
        raise InputError(f"connectivity must be one of {sorted(an.CONNECTIVITY)}, got {connectivity!r}")
    if density not in DENSITY_SOURCES:
        raise InputError(f"density must be one of {list(DENSITY_SOURCES)}, got {density!r}")
    thr_method, thr = _threshold_value(volume, threshold, warnings)
    layers = None
    grey = {}
    if density == "grey" and volume.kind == "grayscale":
        layers, grey = _grey_layers(volume, axis, warnings, grey_levels)
    density_used = "grey" if layers is not None else "voxels"
    if layers is None:
        layers = an.volume_layer_profile(volume, axis=axis, threshold_value=thr)
    vs = volume.voxel_size_um[arr_axis]
    a0 = volume.origin_um[arr_axis]
    fine_e = a0 + np.arange(layers.size + 1) * vs
    edges = np.linspace(fine_e[0], fine_e[-1], bins + 1)
    density = an.rebin_profile(layers, fine_e, edges)
    extent = float(fine_e[-1] - fine_e[0])
    lam = _resolve_wavelength(wavelength, volume.meta, layers, fine_e, warnings)
    wall, centre = _wall_and_centre(layers, fine_e, extent / bins, lam, volume.meta, warnings)
    centres = 0.5 * (edges[:-1] + edges[1:])
    s = _empty_summary()
    counts = np.full(bins, np.nan)
    solid_total = float(layers.mean())
    if solid_total == 0:
        warnings.append("empty volume: no solid voxels")
    elif solid_total == 1:
        warnings.append("all-solid volume: the wall fills the box")
    if volume.kind == "labels":  # slab by slab (tomocompare._profile_blocks)
        cnt, psum = _blocks.label_counts_blocks(volume.data, volume.axis_centers_um(arr_axis), arr_axis, memory_limit)
        present = np.flatnonzero(cnt[1:] > 0) + 1
        centroid = psum[present] / cnt[present]
        idx = np.searchsorted(edges, centroid, side="right") - 1
        counts = np.bincount(idx[(idx >= 0) & (idx < bins)], minlength=bins).astype(float)
        s["n_particles"] = int(present.size)
    omean = np.full(bins, np.nan)
    ofwhm = np.full(bins, np.nan)
    tilt = sec = np.zeros(0)
    if orientation and solid_total > 0:
        vmin = float(min(volume.voxel_size_um))
        sw = sigma_window_um if sigma_window_um is not None else 2.0 * vmin
        st = an.structure_tensor_orientation(volume, axis=axis, edges_um=edges, sigma_window_um=sw,
                                             sigma_gradient_um=vmin, threshold_value=thr, progress_bar=an.progress,
                                             chunk_z=_st_chunk_z(volume, memory_limit))
        omean, ofwhm = st["mean_deg"], st["fwhm_deg"]
        tilt, sec = pw.orientation_summary(st, s, warnings)
    labels = None
    if percolation:  # block by block beyond the memory budget (tomocompare._profile_blocks)
        net = _blocks.volume_networks_blocks(volume, connectivity=connectivity, threshold_value=thr,
                                             memory_limit=memory_limit, scheduler=scheduler)
        labels = volume.with_data(net["labels"], kind="labels", connectivity=connectivity)
        s.update(largest_cluster_fraction=net["largest_cluster_fraction"], n_clusters=net["n_clusters"],
                 largest_cluster_volume_fraction=net["largest_cluster_volume_fraction"], spans=net["spans"])
    structure, details = an.classify_structure(values=layers, edges_um=fine_e, lo_um=wall["lo_um"],
                                               hi_um=wall["hi_um"])
    s.update(volume_fraction=solid_total, max_density=float(density.max()),
             mean_density=_mean_in(layers, fine_e, wall["lo_um"], wall["hi_um"]),
             wall_thickness_um=wall["thickness_um"], wall_lo_um=wall["lo_um"], wall_hi_um=wall["hi_um"],
             wall_centre_um=centre, wavelength_um=lam, structure=structure, threshold_value=thr,
             threshold_method=thr_method, density_source=density_used, grey_background=grey.get("background"),
             grey_foreground=grey.get("foreground"), **details)
    profile = dict(reduced_position=(centres - centre) / lam, position_um=centres, density=density,
                   n_particles=counts, orientation_mean_deg=omean, orientation_fwhm_deg=ofwhm)
    return profile, s, warnings, tilt, sec, labels, edges, dict(edges_um=fine_e, density=layers)


# ----------------------------------------------------------------------------- reading inputs
def _h5_kind(file: Path, key):
    import h5py

    try:
        with h5py.File(file, "r") as h:
            if key:
                node = h[key] if key in h else None
                if node is None:
                    raise InputError(f"no group or dataset {key!r} (has {list(h.keys())})", file=file)
                return "table" if isinstance(node, h5py.Group) and "id" in node else "volume"
            if "frames" in h:
                return "trajectory"
            if "particles" in h and isinstance(h["particles"], h5py.Group):
                return "table"
            return "volume"
    except OSError as exc:
        raise InputError(f"cannot read HDF5: {exc}", file=file) from None


def input_kind(path) -> str:
    """``table``, ``volume``, ``trajectory`` or ``run`` for an input path."""
    from .io import split_dataset_path

    file, key = split_dataset_path(path)
    if not file.exists():
        raise InputError("no such file or folder", file=file)
    if file.is_dir() and not file.name.lower().endswith(".zarr"):
        if (file / "trajectory.h5").exists() or (file / "run.json").exists():
            return "run"
        return "volume"
    suffix = file.suffix.lower()
    if suffix in (".csv", ".npz"):
        return "table"
    if suffix in (".h5", ".hdf5"):
        return _h5_kind(file, key)
    return "volume"


def _load(source, voxel_size, memory_limit=None):
    """A ParticleTable or Volume from a path / object (a stack beyond a quarter of the budget stays on disk)."""
    if isinstance(source, (ParticleTable, Volume)):
        if isinstance(source, Volume) and voxel_size is not None:
            return Volume(source.data, voxel_size, source.origin_um, source.kind, source.meta)
        return source
    kind = input_kind(source)
    if kind == "table":
        return an.read_particles(source)
    if kind == "run":
        run = Path(source)
        final = run / "final.csv"
        meta = read_run_json(run)  # checked before the trajectory reader sees it
        jam = meta.get("jam_frame")
        last = at_jam = None
        if (run / "trajectory.h5").exists():
            traj = open_frames(run)
            if jam is not None and 0 <= int(jam) < traj.n_frames:  # the wall as the fronts left it at jamming
                last = at_jam = _frame_with_meta(traj, int(jam))
            elif traj.n_frames:
                last = _frame_with_meta(traj, traj.n_frames - 1)
        if at_jam is not None:
            t = at_jam
        elif final.exists():
            t = an.read_particles(final)
        elif last is not None:
            t = last
        else:
            raise InputError("run directory has neither final.csv nor trajectory frames", file=run)
        frame_meta = last.meta if last is not None else {}
        t.meta = {**{k: meta[k] for k in ("wavelength_um", "box_um", "n_initial", "wall_axis") if k in meta},
                  **frame_meta, **t.meta}
        return t
    if kind == "trajectory":
        raise InputError("a trajectory has many frames: use measure_trajectory (or the CLI's time-lapse)",
                         file=source)
    from ._budget import parse_memory_limit
    from .io import read_volume

    vol = read_volume(source, voxel_size=voxel_size, lazy=True)
    if not isinstance(vol.data, np.ndarray) and 4 * int(vol.data.nbytes) <= parse_memory_limit(memory_limit):
        vol = vol.with_data(np.asarray(vol.data))
    elif not isinstance(vol.data, np.ndarray):  # networks block by block: 4 B/voxel of labels on disk
        from ._budget import check_scratch

        check_scratch(vol.shape, 4, source=vol.meta.get("source"))
    return vol


def measure(source, *, axis="x", wavelength=None, bins: int = 40, connectivity: int = 26, voxel_size=None,
            threshold=DEFAULT_THRESHOLD, contact_tolerance_um: float = an.DEFAULT_CONTACT_TOLERANCE_UM, box_um=None,
            percolation: bool = True, orientation: bool = True, sigma_window_um=None,
            density: str = "voxels", mask=None, fov=None, roi_um=None, flatten=None,
            grey_levels=None, memory_limit=None, scheduler=None) -> ProfileResult:
    """Density profile, orientation, percolation and structure of one input.

    Parameters
    ----------
    source : path, ParticleTable or Volume
        Particle table (csv/h5/npz), stack (tiff/folder/h5/zarr), or a run directory: its jam frame
        when run.json has one (``jam_frame``: the wall as the fronts left it when the suspension jammed,
        so the engulfed criterion uses the fraction engulfed by then), else its ``final.csv``, else its
        last frame; with run.json's λ and box and that frame's fronts.
    axis : {"x", "y", "z", "auto"}, "NX,NY,NZ" or (3,) floats
        Wall normal: a named axis, detected from the data (``auto``: the solid fraction's spectral
        peak, refined, with an uncertainty), or a vector (x, y, z). Anything but a named axis (or a
        mask, field of view or ROI) takes the routes of :mod:`tomocompare._profile_walls`: every
        wall along the normal, λ as their mean spacing, densities as fractions of the sample.
    wavelength : float (µm), "auto" or None
        See the module notes.
    bins : int
        Profile bins over the box along ``axis``.
    connectivity : {6, 18, 26}
        Volume connected regions.
    voxel_size : float or (z, y, x), optional
        µm; overrides or supplies a stack's calibration.
    threshold : str or float
        Grayscale stacks: voxels at or above the threshold are solid (ImageJ's rule). A method of
        :data:`analysis.THRESHOLD_METHODS` — ImageJ's Auto Threshold names (``"default"``, ``"otsu"``,
        ``"isodata"``, ``"li"``, ``"triangle"``, ``"huang"``, ``"mean"``, ``"maxentropy"``, ...), computed
        as ImageJ does on the 256-bin histogram of the whole raw stack with *Stack histogram* and a dark
        background, so the value equals Fiji's — or a grey value (raw units). Default ``"otsu"``.
        The method and the value are in the summary (``threshold_method``, ``threshold_value``).
    density : {"voxels", "grey"}
        Grayscale stacks: the density profile from the voxels above the threshold (default), or
        from the grey values — each layer's mean grey value between the measured background and
        solid levels (the partial-volume estimate of :mod:`tomocompare._partial_volume`: unbiased
        by the threshold's position and by sub-voxel gaps). Networks and orientation use the
        threshold either way; other inputs ignore it.
    grey_levels : (background, solid), optional
        ``density="grey"``: the grey values of pure matrix and pure solid (e.g. measured on reference
        regions, or known from the imaging model) instead of measuring them on the segmentation.
    memory_limit : int or str, optional
        Budget (:func:`tomocompare._budget.parse_memory_limit`): a stack beyond a quarter of it is
        read slab by slab and its networks labelled block by block (:mod:`tomocompare._profile_blocks`).
    scheduler : str, optional
        Address of a Dask scheduler: the network blocks of a stack read from disk are labelled on
        its workers; the result is the same.
    contact_tolerance_um : float
        Table networks: bodies closer than this touch (µm).
    box_um : (x0, x1, y0, y1, z0, z1), optional
        Table box (default meta ``box_um``, else the particles' bounds).
    percolation, orientation : bool
        Compute only what is asked.
    sigma_window_um : float, optional
        Structure-tensor window for volumes (default 2 voxels).
    mask : path, Volume or ndarray, optional
        Stacks: the sample (non-zero voxels), same shape (:func:`tomocompare._sample_mask.sample_mask`).
    fov : {"auto", "none"}, optional
        Stacks: ``auto`` keeps the cylindrical field of view about z (constant outside).
    roi_um : (x0, x1, y0, y1, z0, z1), optional
        The sample's box, µm (tables: particles whose centre is inside).
    flatten : {"radial"}, optional
        Grayscale stacks: remove ring artefacts and cupping about the rotation axis before the
        threshold (:func:`tomocompare._sample_mask.radial_flatten`).

    Returns
    -------
    ProfileResult

    Raises
    ------
    InputError
        Unreadable input, wrong axis, bins, wavelength, connectivity, threshold, mask, fov or roi.
    """
    mode, normal, axis_name = an.parse_wall_normal(axis)
    bins = _check_bins(bins)
    _wavelength_arg(wavelength)
    an.parse_threshold(threshold)
    contact_tolerance_um = _check_tolerance(contact_tolerance_um)
    data = _load(source, voxel_size, memory_limit)
    name = str(source) if not isinstance(source, (ParticleTable, Volume)) else getattr(source, "source", None)
    if flatten not in (None, "radial"):
        raise InputError(f"flatten must be 'radial' or None, got {flatten!r}")
    bounded = (mask is not None or (fov is not None and str(fov).strip().lower() != "none") or roi_um is not None
               or flatten is not None)
    if mode == "axis" and not bounded:  # a named axis over the whole box
        if isinstance(data, ParticleTable):
            out = _measure_table(data, axis=axis_name, wavelength=wavelength, bins=bins,
                                 contact_tolerance_um=contact_tolerance_um, box_um=box_um, percolation=percolation,
                                 orientation=orientation)
        else:
            out = _measure_volume(data, axis=axis_name, wavelength=wavelength, bins=bins, connectivity=connectivity,
                                  threshold=threshold, percolation=percolation, orientation=orientation,
                                  sigma_window_um=sigma_window_um, density=density, grey_levels=grey_levels,
                                  memory_limit=memory_limit, scheduler=scheduler)
        walls = _named_axis_walls(out, normal, bins)
    else:
        out, walls = _measure_walls(data, mode=mode, normal=normal, name=axis_name, wavelength=wavelength, bins=bins,
                                    connectivity=connectivity, threshold=threshold, percolation=percolation,
                                    orientation=orientation, sigma_window_um=sigma_window_um, density=density,
                                    contact_tolerance_um=contact_tolerance_um, box_um=box_um, mask=mask, fov=fov,
                                    roi_um=roi_um, flatten=flatten, grey_levels=grey_levels)
    profile, summary, warnings, tilt, sec, labels, edges, fine = out
    summary["axis"] = axis_name if mode == "axis" else ("auto" if mode == "auto" else summary["wall_normal"])
    summary["walls"] = walls["table"]
    table = isinstance(data, ParticleTable)
    summary.setdefault("threshold_method", None)
    summary.setdefault("threshold_value", None)
    summary.update(bins=bins, connectivity=None if table else connectivity,
                   contact_tolerance_um=contact_tolerance_um if table else None,
                   voxel_size_um=None if table else list(data.voxel_size_um))
    summary["warnings"] = warnings
    return ProfileResult(profile=profile, summary=_clean(summary), tilt_deg=np.asarray(tilt),
                         section_angle_deg=np.asarray(sec), network_labels=labels, edges_um=edges, fine=fine,
                         source=name, walls=walls)


def _named_axis_walls(out, normal, bins):
    """The walls along a named axis (whole box): the per-wall keys filled from the fine profile, λ unchanged."""
    from ._profile_walls import _walls_dict, walls_of_profile

    _, s, _, _, _, _, _, fine = out
    e = np.asarray(fine["edges_um"], float)
    v = np.nan_to_num(np.asarray(fine["density"], float))
    width = np.diff(e)
    lam = s["wavelength_um"]
    wr = walls_of_profile(v * width, width, e, bins=bins, wavelength=lam, meta={}, lam_hint=lam, warnings=[],
                          normal=normal, centre_xyz=np.zeros(3))
    s.update(wall_normal=[float(c) for c in normal], wall_normal_uncertainty_deg=0.0, n_walls=len(wr["walls"]),
             wavelength_sd_um=wr["wavelength_sd_um"])
    return _walls_dict(wr)


def _measure_walls(data, *, mode, normal, name, wavelength, bins, connectivity, threshold, percolation, orientation,
                   sigma_window_um, density, contact_tolerance_um, box_um, mask, fov, roi_um, flatten=None,
                   grey_levels=None):
    """Any wall normal, several walls, the sample's own boundary (:mod:`tomocompare._profile_walls`)."""
    if isinstance(data, ParticleTable):
        if mask is not None or flatten is not None or (fov is not None and str(fov).strip().lower() != "none"):
            raise InputError("mask, fov and flatten apply to a stack; give a particle table its sample as roi_um (--roi) or box_um",
                             file=data.source)
        return pw.measure_table_walls(data, mode=mode, normal=normal, name=name, wavelength=wavelength, bins=bins,
                                      box_um=box_um, roi_um=roi_um, percolation=percolation, orientation=orientation,
                                      contact_tolerance_um=contact_tolerance_um)
    from ._sample_mask import radial_flatten, sample_mask

    if connectivity not in an.CONNECTIVITY:
        raise InputError(f"connectivity must be one of {sorted(an.CONNECTIVITY)}, got {connectivity!r}")
    if density not in DENSITY_SOURCES:
        raise InputError(f"density must be one of {list(DENSITY_SOURCES)}, got {density!r}")
    smask, info = sample_mask(data, mask=mask, fov=fov, roi_um=roi_um)
    if flatten == "radial":
        centre = (info.get("fov") or {}).get("centre_xy_um")
        data = radial_flatten(data, mask=smask, centre_xy_um=centre,
                              target=None if grey_levels is None else float(grey_levels[0]))
    warnings = []
    thr_method, thr = _threshold_value(data, threshold, warnings)
    grey = None
    if density == "grey" and data.kind == "grayscale":
        grey = _grey_levels(data, warnings, grey_levels)
        if grey["volume_fraction"] is None:
            warnings.append("grey density unavailable: voxel counts used")
            grey = None
    return pw.measure_volume_walls(data, mode=mode, normal=normal, name=name, wavelength=wavelength, bins=bins,
                                   connectivity=connectivity, thr=thr, percolation=percolation, orientation=orientation,
                                   sigma_window_um=sigma_window_um, mask=smask, mask_info=info, warnings=warnings,
                                   grey=grey)


# ----------------------------------------------------------------------------- time-lapse
def _frame_with_meta(traj, i):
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


def check_time_lapse(path, kind: str, time_lapse: bool) -> None:
    """Refuse ``time_lapse`` for inputs that have no frames (only runs and trajectories have them).

    A run directory is measured at its jam frame (see :func:`measure`) unless a time-lapse is asked;
    a trajectory file is always a time-lapse.
    """
    if not time_lapse:
        return
    if kind not in ("run", "trajectory"):
        raise InputError(f"--time-lapse needs a run directory or a trajectory, this input is a {kind}", file=path)
    if kind == "run" and not (Path(path) / "trajectory.h5").exists():
        raise InputError("--time-lapse: the run directory has no trajectory.h5", file=path)


def open_frames(path):
    """The run's trajectory reader, :func:`sim.open_trajectory` (the one place that reads frames)."""
    from sim import open_trajectory

    return open_trajectory(path)


def measure_trajectory(path, *, axis=None, wavelength=None, bins: int = 40,
                       contact_tolerance_um: float = an.DEFAULT_CONTACT_TOLERANCE_UM, frames=None,
                       percolation: bool = True, orientation: bool = True) -> dict:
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
    dict
        Arrays of shape (F,): ``frame``, ``time_s``, ``interface_position_um`` (Δ),
        ``engulfed_fraction``, ``largest_network_fraction``, ``max_density``, ``n_clusters``,
        ``wall_thickness_um``; lists ``structure``, ``summaries`` and ``profiles`` (ProfileResult.profile
        dicts), and ``results`` (ProfileResult objects); ``jam_frame``: the trajectory frame index at which
        the run jammed (int, or None when it did not or the run does not record it).
    """
    bins = _check_bins(bins)
    _wavelength_arg(wavelength)
    contact_tolerance_um = _check_tolerance(contact_tolerance_um)
    read_run_json(Path(path) if Path(path).is_dir() else Path(path).parent)  # a bad run.json: one clear line
    traj = open_frames(path)
    idx = list(range(traj.n_frames)) if frames is None else [int(i) for i in frames]
    rows = []
    fronts0 = None
    for i in an.progress(idx, desc="frames", unit="frame"):
        table = _frame_with_meta(traj, i)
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
    return dict(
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


# ----------------------------------------------------------------------------- writing
def _fmt(v):
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return "1" if v else "0"
    if isinstance(v, (float, np.floating)):
        return "" if not math.isfinite(v) else f"{float(v):.9g}"
    return str(v)


def write_profile_csv(profile: dict, path, *, extra: dict | None = None) -> Path:
    """Write the profile columns (plus leading ``extra`` columns) atomically; NaN → empty cell."""
    cols = dict(extra or {})
    cols.update({k: profile[k] for k in PROFILE_COLUMNS})
    n = len(profile["density"])
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(list(cols))
            for i in range(n):
                row = []
                for k, v in cols.items():
                    x = v[i] if np.ndim(v) else v
                    if k == "n_particles" and isinstance(x, (float, np.floating)) and math.isfinite(x):
                        x = int(x)
                    row.append(_fmt(x))
                w.writerow(row)
    return Path(path)


def write_walls_csv(walls: dict, path) -> Path:
    """Write the per-wall reduced profiles: ``reduced_position``, ``density_mean``, ``density_sd`` and one
    ``density_wall_I`` column per complete wall (I its index in the summary's ``walls``)."""
    xi = np.asarray(walls["xi_edges"], float)
    cols = {"reduced_position": 0.5 * (xi[:-1] + xi[1:]), "density_mean": walls["mean"], "density_sd": walls["sd"]}
    for j, i in enumerate(walls["complete"]):
        cols[f"density_wall_{i}"] = walls["density"][j]
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(list(cols))
            for k in range(xi.size - 1):
                w.writerow([_fmt(v[k]) for v in cols.values()])
    return Path(path)


def write_summary_json(summary, path) -> Path:
    """Write a summary dict (or a list of them) as JSON; NaN never appears (null)."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(_clean(summary), indent=2, allow_nan=False) + "\n")
    return Path(path)


#: Results columns that record how the numbers were made (the settings that change them).
SETTINGS_COLUMNS = ("axis", "bins", "threshold_method", "threshold_value", "connectivity", "contact_tolerance_um",
                    "voxel_size_z_um", "voxel_size_y_um", "voxel_size_x_um")


def results_row(summary: dict, **front) -> dict:
    """One Results-table row, as ImageJ's Results tables are laid out.

    Columns: ``Label`` (the input's file name, ``:frame`` for a time-lapse row: what a macro's
    ``getResultLabel`` returns), the ``front`` columns, the settings (:data:`SETTINGS_COLUMNS`), then
    the scalar summary keys, spans as ``span_x/y/z``.
    """
    label = Path(str(front.get("input", ""))).name or str(front.get("input", ""))
    if front.get("frame") is not None:
        label = f"{label}:{front['frame']}"
    row = {"Label": label, **front}
    vs = summary.get("voxel_size_um") or [None, None, None]
    settings = {k: summary.get(k) for k in SETTINGS_COLUMNS[:6]}
    settings.update(voxel_size_z_um=vs[0], voxel_size_y_um=vs[1], voxel_size_x_um=vs[2])
    row.update(settings)
    for k in SUMMARY_KEYS + ("mean_density", "largest_cluster_volume_fraction", "engulfed_fraction",
                             "inner_border_ratio", "wall_lo_um", "wall_hi_um"):
        if k == "spans":
            for a in ("x", "y", "z"):
                row[f"span_{a}"] = (summary.get("spans") or {}).get(a)
        elif k == "wall_normal":
            for a, c in zip(("x", "y", "z"), summary.get("wall_normal") or (None, None, None)):
                row[f"wall_normal_{a}"] = c
        else:
            row[k] = summary.get(k)
    return row


def wall_results_rows(summary: dict, **front) -> list[dict]:
    """One Results row per wall of ``summary["walls"]``: :func:`results_row` with the wall's own
    centre, limits, thickness, densities and orientation in place of the input's."""
    rows = []
    walls = summary.get("walls") or []
    for w in walls:
        row = results_row(summary, **front, wall=w["wall"], wall_complete=w["complete"])
        if len(walls) > 1:  # one Label per row, as ImageJ's Results table has it
            row["Label"] = f"{row['Label']}:wall{w['wall']}"
        row.update(wall_centre_um=w["centre_um"], wall_lo_um=w["lo_um"], wall_hi_um=w["hi_um"],
                   wall_thickness_um=w["thickness_um"], max_density=w["max_density"], mean_density=w["mean_density"],
                   orientation_mean_deg=w["orientation_mean_deg"], orientation_fwhm_deg=w["orientation_fwhm_deg"])
        rows.append(row)
    return rows


def write_results_csv(rows, path) -> Path:
    """Write Results rows (dicts with the same keys) atomically; booleans as 1/0, missing values empty."""
    rows = list(rows)
    keys = list(rows[0]) if rows else []
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(keys)
            for r in rows:
                w.writerow([_fmt(r.get(k)) for k in keys])
    return Path(path)


def _savefig(fig, path):
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")


def plot_profile(result: ProfileResult, directory, *, name: str = "profile") -> list[Path]:
    """PNGs: density vs ξ, orientation mean ± FWHM/2 vs ξ, histogram of section angles."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    d = Path(directory)  # created when the first plot is committed
    p = result.profile
    xi = p["reduced_position"]
    out = []
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot(xi, p["density"], "o-", ms=3)
    ax.set_xlabel("reduced position ξ = (x − centre)/λ")
    ax.set_ylabel("solid volume fraction")
    ax.set_title(f"density — {name}", fontsize=9)
    fig.tight_layout()
    out.append(d / f"{name}_density.png")
    _savefig(fig, out[-1])
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(5, 3.5))
    m, f = p["orientation_mean_deg"], p["orientation_fwhm_deg"]
    ax.errorbar(xi, m, yerr=np.where(np.isfinite(f), f / 2, 0), fmt="o", ms=3, capsize=2)
    ax.axhline(0, color="0.7", lw=0.8)
    ax.set_xlabel("reduced position ξ")
    ax.set_ylabel("section angle mean ± FWHM/2 (deg)")
    ax.set_ylim(-90, 90)
    fig.tight_layout()
    out.append(d / f"{name}_orientation.png")
    _savefig(fig, out[-1])
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(5, 3.5))
    if result.section_angle_deg.size:
        ax.hist(result.section_angle_deg, bins=90, range=(-90, 90), color="C1")
    ax.set_xlabel("signed section angle (deg)")
    ax.set_ylabel("count")
    fig.tight_layout()
    out.append(d / f"{name}_angles.png")
    _savefig(fig, out[-1])
    plt.close(fig)
    return out


def plot_timelapse(tl: dict, directory, *, name: str = "timelapse") -> list[Path]:
    """PNGs: engulfed fraction vs time, largest-network fraction vs Δ, density profiles over time."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    d = Path(directory)  # created when the first plot is committed
    out = []
    for y, x, xl, yl, tag in (("engulfed_fraction", "time_s", "time (s)", "engulfed fraction", "engulfed"),
                              ("largest_network_fraction", "interface_position_um", "interface position Δ (µm)",
                               "fraction in the largest network", "network")):
        fig, ax = plt.subplots(figsize=(5, 3.5))
        ax.plot(tl[x], tl[y], "o-", ms=3)
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        fig.tight_layout()
        out.append(d / f"{name}_{tag}.png")
        _savefig(fig, out[-1])
        plt.close(fig)
    fig, ax = plt.subplots(figsize=(5, 3.5))
    cmap = plt.get_cmap("viridis")
    nf = max(1, len(tl["profiles"]) - 1)
    for i, prof in enumerate(tl["profiles"]):
        ax.plot(prof["position_um"], prof["density"], color=cmap(i / nf), lw=1)
    ax.set_xlabel("position (µm)")
    ax.set_ylabel("solid volume fraction")
    ax.set_title("density profile over time (dark → light)", fontsize=9)
    fig.tight_layout()
    out.append(d / f"{name}_density_timelapse.png")
    _savefig(fig, out[-1])
    plt.close(fig)
    return out
