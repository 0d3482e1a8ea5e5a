"""``profile``'s entry point: what an input is, how it is read, and which route measures it.

:func:`measure` reads any input (:func:`load`: a table, a stack, or a run directory's wall frame),
checks the arguments once and hands the data to one route — :mod:`tomocompare._profile_table` or
:mod:`tomocompare._profile_volume` along a named axis over the whole box, else
:mod:`tomocompare._profile_walls` — then completes the route's :class:`ProfileResult`.
Conventions: :mod:`tomocompare.profile`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import analysis as an
from analysis import InputError, ParticleTable, Volume

from ._profile_common import (ProfileResult, check_bins, check_tolerance, check_volume_options,
                              clean, wavelength_arg)
from ._profile_table import measure_table
from ._profile_volume import measure_volume, stack_grey_levels, threshold_value
from ._profile_walls import measure_table_walls, measure_volume_walls, walls_dict, walls_of_profile
from ._run_dir import frame_with_meta, open_frames, run_wall_table  # noqa: F401  (re-exported)
from ._sample_mask import check_sample_options, fov_not_given_note, prepare_stack
from .io import read_volume, split_dataset_path

__all__ = ["measure", "input_kind", "load", "frame_with_meta", "open_frames", "check_time_lapse"]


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
    """``table``, ``volume``, ``trajectory`` or ``run`` for an input path: the one resolver of inputs
    (profile, report and the CLI ask it)."""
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
    if suffix in (".tif", ".tiff", ".zarr"):
        return "volume"
    known = ["run directory", "*.csv", "*.npz", "*.h5[:/group] (table or trajectory)", "*.tif/*.tiff",
             "folder of TIFF slices", "*.h5:/dataset (stack)", "*.zarr"]
    raise InputError(f"unknown input format {suffix!r}; known: {known}", file=file)


def load(source, voxel_size, memory_limit=None):
    """A ParticleTable or Volume from a path / object (a stack beyond a quarter of the budget stays on disk)."""
    if isinstance(source, (ParticleTable, Volume)):
        if isinstance(source, Volume) and voxel_size is not None:
            return Volume(source.data, voxel_size, source.origin_um, source.kind, source.meta)
        return source
    kind = input_kind(source)
    if kind == "table":
        return an.read_particles(source)
    if kind == "run":
        return run_wall_table(source)
    if kind == "trajectory":
        raise InputError("a trajectory has many frames: use measure_trajectory (or the CLI's time-lapse)",
                         file=source)
    from ._budget import check_scratch, parse_memory_limit

    vol = read_volume(source, voxel_size=voxel_size, lazy=True)
    if not isinstance(vol.data, np.ndarray) and 4 * int(vol.data.nbytes) <= parse_memory_limit(memory_limit):
        vol = vol.with_data(np.asarray(vol.data))
    elif not isinstance(vol.data, np.ndarray):  # networks block by block: 4 B/voxel of labels on disk
        check_scratch(vol.shape, 4, source=vol.meta.get("source"))
    return vol


def measure(source, *, axis="x", wavelength=None, bins: int = 40, connectivity: int = 26, voxel_size=None,
            threshold=None, contact_tolerance_um: float = an.DEFAULT_CONTACT_TOLERANCE_UM, box_um=None,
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
    threshold : str, float or None
        Grayscale stacks: voxels at or above the threshold are solid (ImageJ's rule). A method of
        :data:`analysis.THRESHOLD_METHODS` — ImageJ's Auto Threshold names (``"default"``, ``"otsu"``,
        ``"isodata"``, ``"li"``, ``"triangle"``, ``"huang"``, ``"mean"``, ``"maxentropy"``, ...), computed
        as ImageJ does on the 256-bin histogram of the raw stack with *Stack histogram* and a dark
        background (within a mask, field of view or ROI: of the sample's voxels, after ``flatten``), so
        the value equals Fiji's — or a grey value (raw units). None (default): the route's default
        (:func:`analysis.default_threshold`): ``"otsu"`` along a named axis over the whole stack (what
        Fiji shows, :data:`DEFAULT_THRESHOLD`), ``"midpoint"`` along any other normal or within a sample
        boundary (volume-preserving for a minority solid of thin platelets; the notes of
        :mod:`analysis._threshold`). The method and the value are in the summary (``threshold_method``,
        ``threshold_value``).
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
        read slab by slab and its networks labelled block by block (:mod:`tomocompare._profile_blocks`;
        stacks along a named axis; the tilted-wall routes read the stack whole).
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
        Structure-tensor window for volumes (default :data:`tomocompare._profile_walls.WINDOW_VOXELS` = 4 voxels).
    mask : path, Volume or ndarray, optional
        Stacks: the sample (non-zero voxels), same shape (:func:`tomocompare._sample_mask.sample_mask`).
    fov : {"auto", "none"}, optional
        Stacks: ``auto`` keeps the cylindrical field of view about z (constant outside).
    roi_um : (x0, x1, y0, y1, z0, z1), optional
        The sample's box, µm (tables: particles whose centre is inside).
    flatten : {"radial", "none"}, optional
        Grayscale stacks: remove ring artefacts and cupping about the rotation axis before the
        threshold and the grey levels (:func:`tomocompare._sample_mask.radial_flatten`); ``none``:
        never. None (default): flattened when ``fov="auto"`` found a cylindrical field of view
        (:func:`tomocompare._sample_mask.default_flatten`), else not; the summary's ``flatten`` says
        which.

    Returns
    -------
    ProfileResult

    Raises
    ------
    InputError
        Unreadable input, wrong axis, bins, wavelength, connectivity, threshold, mask, fov or roi.
    """
    mode, normal, axis_name = an.parse_wall_normal(axis)
    bins = check_bins(bins)
    wavelength_arg(wavelength)
    if threshold is not None:
        an.parse_threshold(threshold)
    contact_tolerance_um = check_tolerance(contact_tolerance_um)
    check_sample_options(mask=mask, fov=fov, roi_um=roi_um, flatten=flatten)
    data = load(source, voxel_size, memory_limit)
    name = str(source) if not isinstance(source, (ParticleTable, Volume)) else getattr(source, "source", None)
    bounded = (mask is not None or (fov is not None and str(fov).strip().lower() != "none") or roi_um is not None
               or flatten not in (None, "none"))
    if mode == "axis" and not bounded:  # a named axis over the whole box
        if isinstance(data, ParticleTable):
            result = measure_table(data, axis=axis_name, wavelength=wavelength, bins=bins,
                                   contact_tolerance_um=contact_tolerance_um, box_um=box_um, percolation=percolation,
                                   orientation=orientation)
        else:
            result = measure_volume(data, axis=axis_name, wavelength=wavelength, bins=bins, connectivity=connectivity,
                                    threshold=threshold, percolation=percolation, orientation=orientation,
                                    sigma_window_um=sigma_window_um, density=density, grey_levels=grey_levels,
                                    memory_limit=memory_limit, scheduler=scheduler)
        result.walls = _named_axis_walls(result, normal, bins)
    else:
        _check_walls_route_fits(data, memory_limit)
        result = _measure_walls(data, mode=mode, normal=normal, name=axis_name, wavelength=wavelength, bins=bins,
                                connectivity=connectivity, threshold=threshold, percolation=percolation,
                                orientation=orientation, sigma_window_um=sigma_window_um, density=density,
                                contact_tolerance_um=contact_tolerance_um, box_um=box_um, mask=mask, fov=fov,
                                roi_um=roi_um, flatten=flatten, grey_levels=grey_levels)
    summary = result.summary
    summary["axis"] = axis_name if mode == "axis" else ("auto" if mode == "auto" else summary["wall_normal"])
    summary["walls"] = result.walls["table"]
    table = isinstance(data, ParticleTable)
    summary.setdefault("threshold_method", None)
    summary.setdefault("threshold_value", None)
    summary.update(bins=bins, connectivity=None if table else connectivity,
                   contact_tolerance_um=contact_tolerance_um if table else None,
                   voxel_size_um=None if table else list(data.voxel_size_um))
    if not table:  # a cylindrical reconstruction measured over its box: said, not changed
        note = fov_not_given_note(data, mask=mask, fov=fov, roi_um=roi_um)
        if note is not None:
            summary["warnings"].append(note)
    summary["warnings"] = summary.pop("warnings")  # last, as the summary JSON has always shown it
    result.summary = clean(summary)
    result.tilt_deg, result.section_angle_deg = np.asarray(result.tilt_deg), np.asarray(result.section_angle_deg)
    result.source = name
    return result


def _named_axis_walls(result: ProfileResult, normal, bins):
    """The walls along a named axis (whole box): the per-wall keys filled from the fine profile, λ unchanged."""
    s, fine = result.summary, result.fine
    e = np.asarray(fine["edges_um"], float)
    v = np.nan_to_num(np.asarray(fine["density"], float))
    width = np.diff(e)
    lam = s["wavelength_um"]
    wr = walls_of_profile(v * width, width, e, bins=bins, wavelength=lam, meta={}, lam_hint=lam, warnings=[],
                          normal=normal, centre_xyz=np.zeros(3))
    s.update(wall_normal=[float(c) for c in normal], wall_normal_uncertainty_deg=0.0, n_walls=len(wr["walls"]),
             wavelength_sd_um=wr["wavelength_sd_um"])
    return walls_dict(wr)


def _check_walls_route_fits(data, memory_limit) -> None:
    """Refuse, in one line, a stack beyond a quarter of the budget that is still on disk (:func:`load`) on the
    walls route, which reads the stack whole (:func:`_measure_walls`): a clear error, not an exhausted memory."""
    if not isinstance(data, Volume) or isinstance(data.data, np.ndarray):
        return
    from ._budget import parse_memory_limit

    budget = parse_memory_limit(memory_limit)
    if 4 * int(data.data.nbytes) <= budget:
        return
    raise InputError(f"a wall normal other than x, y or z, or a sample (--mask, --fov, --roi, --flatten), reads the "
                     f"stack whole: {data.data.nbytes / 2**30:.3g} GiB of voxels is more than a quarter of the memory "
                     f"budget ({budget / 2**30:.3g} GiB); raise --memory-limit, crop the stack, or measure along a "
                     "named axis without sample options (block by block)", file=data.meta.get("source"))


def _measure_walls(data, *, mode, normal, name, wavelength, bins, connectivity, threshold, percolation, orientation,
                   sigma_window_um, density, contact_tolerance_um, box_um, mask, fov, roi_um, flatten=None,
                   grey_levels=None):
    """Any wall normal, several walls, the sample's own boundary (:mod:`tomocompare._profile_walls`); a ProfileResult
    with ``walls``."""
    if isinstance(data, ParticleTable):
        if mask is not None or flatten not in (None, "none") or (fov is not None and str(fov).strip().lower() != "none"):
            raise InputError("mask, fov and flatten apply to a stack; give a particle table its sample as roi_um (--roi) or box_um",
                             file=data.source)
        return measure_table_walls(data, mode=mode, normal=normal, name=name, wavelength=wavelength, bins=bins,
                                   box_um=box_um, roi_um=roi_um, percolation=percolation, orientation=orientation,
                                   contact_tolerance_um=contact_tolerance_um)
    check_volume_options(connectivity, density)
    data, smask, info = prepare_stack(data, mask=mask, fov=fov, roi_um=roi_um, flatten=flatten, grey_levels=grey_levels)
    warnings = []
    thr_method, thr = threshold_value(data, threshold, warnings, sample=True, mask=smask)
    grey = None
    if density == "grey" and data.kind == "grayscale":
        grey = stack_grey_levels(data, warnings, grey_levels, mask=smask)
        if grey["volume_fraction"] is None:
            warnings.append("grey density unavailable: voxel counts used")
            grey = None
    return measure_volume_walls(data, mode=mode, normal=normal, name=name, wavelength=wavelength, bins=bins,
                                connectivity=connectivity, thr=thr, percolation=percolation, orientation=orientation,
                                sigma_window_um=sigma_window_um, mask=smask, mask_info=info, warnings=warnings,
                                grey=grey, thr_method=thr_method)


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
