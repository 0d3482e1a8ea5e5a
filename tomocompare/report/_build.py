""":func:`build_report`: load both sides, measure, draw, judge, write — the orchestration only."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from analysis import InputError, atomic_path, check_output, parse_threshold, progress

from .._sample_mask import check_sample_options
from ._figures import make_figures
from ._metrics import agreement_metrics
from ._page import assemble, write_report
from ._provenance import provenance
from ._renders import renders_in_background
from ._sides import axis_text, load_side, segmentation_notes

__all__ = ["build_report", "align_on_walls"]


def align_on_walls(*sides) -> bool:
    """Compare ``sides`` on their walls' mean reduced profiles when any side is tilted or multi-wall.

    Sets :attr:`Side.per_wall` on every side with a complete wall when some side's normal is not a
    named axis or holds more than one complete wall; returns whether the walls are lined up.
    """
    wanted = any(s.tilted or s.n_complete_walls > 1 for s in sides)
    for s in sides:
        s.per_wall = bool(wanted and s.n_complete_walls > 0)
    return wanted


def _check_out_dir(out_dir: Path):
    """The report folder may be written: missing, empty or an earlier report (never another folder)."""
    check_output(out_dir, kind="report")


def build_report(model, experiment, out_dir, *, axis="x", model_axis=None, experiment_axis=None,
                 bins: int = 40, wavelength=None,
                 model_wavelength=None, experiment_wavelength=None, voxel_size=None, model_voxel_size=None,
                 experiment_voxel_size=None, threshold=None, connectivity: int = 26,
                 contact_tolerance_um=None, segment_options: dict | None = None,
                 model_label: str = "model", experiment_label: str = "experiment",
                 section_voxel_um: float | None = None, orientation_bins: int = 10, render: bool = True,
                 title: str | None = None, mask=None, fov=None, roi_um=None, flatten=None, density: str = "voxels",
                 grey_levels=None) -> Path:
    """Measure a model and an experiment the same way and write the comparison report.

    Parameters
    ----------
    model, experiment : str, Path, ParticleTable or Volume
        Each a run directory, a particle table (file or object) or a stack (file or Volume);
        stacks are segmented with ``segment_options``.
    out_dir : str or Path
        Report folder (created; an earlier report there is replaced).
    axis : {"x", "y", "z", "auto"}, "NX,NY,NZ" or (3,) floats
        Wall normal of both sides unless ``model_axis`` / ``experiment_axis`` is given: a named
        axis, a vector (x, y, z) or ``auto`` (detected from the data; a run's recorded
        ``wall_axis``). Each side's orientation is measured relative to its own normal. When a
        side's normal is not a named axis, or a side holds several complete walls, both sides are
        compared on their walls' mean reduced profile (ξ about each wall's own centre, scaled by
        λ; :func:`align_on_walls`).
    model_axis, experiment_axis : optional
        The normal of one side, as ``axis``.
    bins : int
        Profile bins, both sides (with several walls: over one period ξ ∈ [−½, ½) of each wall).
    wavelength : float, "auto" or None
        λ in µm for both sides unless ``model_wavelength`` / ``experiment_wavelength`` is given
        (``None``: recorded in the input, else estimated; ``"auto"``: estimated).
    voxel_size : float or (z, y, x), optional
        Voxel size (µm) for uncalibrated stacks, unless the per-side value is given.
    threshold : str, float or None
        Solid threshold of grayscale stacks, as :func:`tomocompare.profile.measure` (None: its default for
        the route: Otsu along a named axis over the whole stack, midpoint on the sample's histogram along
        any other normal or within a sample boundary).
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
    model_label, experiment_label : str
        The one name of each side, used everywhere in the report (verdict, tables, legends, captions).
    title : str, optional
        Report title (default ``"tomocompare report: MODEL_LABEL vs EXPERIMENT_LABEL"``).
    mask, fov, roi_um, flatten : optional
        Stacks (either side), applied as :func:`tomocompare.profile.measure` applies them: ``mask`` (a
        stack of the same shape, non-zero = sample), ``fov="auto"`` (the cylindrical field of view),
        ``roi_um`` (x0, x1, y0, y1, z0, z1 µm) bound the sample, whose fractions the densities are, and
        the segmented particles are those centred in it; ``flatten="radial"`` removes rings and cupping
        first. Runs and tables ignore them.
    density, grey_levels : optional
        Stacks: ``density="grey"`` takes the density from the grey values between ``grey_levels``
        (background, solid; else measured), as :func:`tomocompare.profile.measure`.

    Returns
    -------
    Path
        The report folder; ``report.html`` (the verdict on its first screen), ``report.json`` (with
        ``verdict``, ``regimes``, ``metrics``, ``summary``, ``profile``, ``provenance``) and the PNGs.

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
    if threshold is not None:
        parse_threshold(threshold)
    check_sample_options(mask=mask, fov=fov, roi_um=roi_um, flatten=flatten)  # before either side is measured
    common = {"bins": bins, "threshold": threshold, "connectivity": connectivity,
              "contact_tolerance_um": contact_tolerance_um, "segment_options": segment_options, "mask": mask,
              "fov": fov, "roi_um": roi_um, "flatten": flatten, "density": density, "grey_levels": grey_levels}
    steps = progress(total=5, desc="report", unit="step")
    try:
        m = load_side(model, name="model", label=model_label, axis=axis if model_axis is None else model_axis,
                      wavelength=wavelength if model_wavelength is None else model_wavelength,
                      voxel_size=voxel_size if model_voxel_size is None else model_voxel_size, **common)
        steps.update()
        e = load_side(experiment, name="experiment", label=experiment_label,
                      axis=axis if experiment_axis is None else experiment_axis,
                      wavelength=wavelength if experiment_wavelength is None else experiment_wavelength,
                      voxel_size=voxel_size if experiment_voxel_size is None else experiment_voxel_size, **common)
        steps.update()
        align_on_walls(m, e)
        with atomic_path(out_dir, directory=True, kind="report") as tmp:
            tmp.chmod(0o755)  # mkdtemp makes it private; a report is for sharing
            renders = renders_in_background([m, e], tmp, axis) if render else None
            metrics = agreement_metrics(m, e)
            made, trajectory, curves = make_figures([m, e], tmp, metrics, axis=axis, orientation_bins=orientation_bins,
                                                    section_voxel_um=section_voxel_um)
            steps.update()
            rendered, render_note = renders() if renders is not None else ([], None)
            steps.update()
            prov = provenance(m, e, {"axis": axis_text(axis), "model_axis": axis_text(model_axis),
                                     "experiment_axis": axis_text(experiment_axis), "bins": bins, "section_voxel_um": section_voxel_um,
                                     "orientation_bins": orientation_bins})
            report = assemble(m, e, metrics, made + rendered, curves, trajectory, provenance=prov,
                              notes=[render_note, *segmentation_notes(m, e)], title=title)
            write_report(tmp, report, m, e)
            steps.update()
    finally:
        steps.close()  # also on errors: the one-line message is not glued to a half bar
    return out_dir
