"""The report's figures: per-side curves, cross-sections and the run's dynamics, drawn with
:mod:`tomocompare._figures` (matplotlib, Agg). Every ξ is about the side's one origin
(:attr:`~tomocompare.report.Side.xi_origin_um`)."""

from __future__ import annotations

import importlib
from pathlib import Path

import numpy as np

from analysis import InputError

from .. import _figures
from ._metrics import orientation_profile
from ._sides import Side, _angles
from ._verdict import impossible

__all__ = ["REPORT_FIGURES", "make_figures", "captions"]

#: File name → caption of every figure a full report can contain; ``{model}`` / ``{experiment}``
#: stand for the labels of the two sides (:func:`captions` fills them in).
REPORT_FIGURES = {
    "density.png": "Packing density vs reduced thickness ξ, {model} and {experiment} (study Fig. 3c/g).",
    "orientation.png": "Axial mean section angle ± FWHM/2 and FWHM vs ξ (study Fig. 3d/h); overlapping bands "
                       "are darker.",
    "section_angle_hist.png": "Distribution of the signed section angle atan(n_y/n_x) seen in x–y cross-sections.",
    "tilt_hist.png": "Distribution of the tilt θ between platelet normal and wall normal (0° = parallel to the wall).",
    "model_network.png": "{model}, 3D: particles coloured by network of touching particles (largest first).",
    "model_tilt.png": "{model}, 3D: particles coloured by tilt.",
    "experiment_network.png": "{experiment}, 3D: particles coloured by network.",
    "experiment_tilt.png": "{experiment}, 3D: particles coloured by tilt.",
    "experiment_volume.png": "{experiment}, 3D: isosurface of the solid in the stack.",
    "model_volume.png": "{model}, 3D: isosurface of the solid in the stack.",
    "cross_sections.png": "Matching cross-sections through the middle of the box (study Fig. 1b–d); wall normal "
                          "horizontal (a tilted normal: the axis nearest to it).",
    "percolation.png": "Fraction of particles in the largest network vs interface position Δ (study Fig. 5g).",
    "density_timelapse.png": "Density profile time-lapse through the wall thickness (study Fig. 5h).",
    "engulfed.png": "Fraction of the initially present particles engulfed by the fronts vs time (study Fig. 5f).",
}


def captions(made, labels: dict) -> dict:
    """Caption of every figure in ``made``, with the sides' labels filled in."""
    return {f: REPORT_FIGURES[f].format(**labels) for f in made}


def make_figures(sides, tmp: Path, metrics: dict, *, axis: str, orientation_bins: int,
                 section_voxel_um=None) -> tuple[list, dict | None, list]:
    """Draw every 2D figure of the report into ``tmp``.

    Returns
    -------
    made : list of str
        File names written.
    trajectory : dict or None
        The run's series (time, Δ, engulfed and largest-network fractions) for report.json.
    curves : list of dict
        Per side: profile and orientation curves (``orientation`` goes into report.json).
    """
    made: list[str] = []
    curves = [_side_curves(s, orientation_bins) for s in sides]
    dens_curves = list(curves)
    for s in sides:
        if s.voxel_result is not None:
            pp = s.particle_profile
            label = f"{s.label} (segmented particles)"
            peak = float(np.nanmax(pp["density"])) if np.isfinite(pp["density"]).any() else None
            if impossible("density", peak):
                label += f" ⚠ peak {peak:.3g} > 1: overlapping fits"
            dens_curves.append({"name": f"{s.name}_particles", "label": label, "xi": pp["reduced_position"],
                                "density": pp["density"]})
    for c, s in zip(curves, sides):
        if s.per_wall:
            k = s.n_complete_walls
            c["label"] = f"{s.label}: mean ± sd of {k} walls" if k > 1 else f"{s.label}: its one complete wall"
    _figures.density_figure(dens_curves, tmp / "density.png")
    made.append("density.png")
    if any(np.isfinite(c["mean_deg"]).any() for c in curves):
        _figures.orientation_figure([dict(c, xi=c["orientation"]["xi"]) for c in curves], tmp / "orientation.png")
        made.append("orientation.png")
    if any(c["section_angle_deg"].size for c in curves):
        _figures.orientation_histogram_figure(curves, tmp / "section_angle_hist.png", key="section_angle_deg",
                                              title=_ks_title("section angle", metrics["section_angle"]))
        made.append("section_angle_hist.png")
    if any(c["tilt_deg"].size for c in curves):
        _figures.orientation_histogram_figure(curves, tmp / "tilt_hist.png", key="tilt_deg", range_deg=(0, 90),
                                              bins=18, xlabel="tilt θ (deg)", title=_ks_title("tilt", metrics["tilt"]))
        made.append("tilt_hist.png")
    panels = [_cross_section(s, s.named_axis, section_voxel_um) for s in sides if s.table is not None or s.volume]
    _figures.cross_section_figure(panels, tmp / "cross_sections.png")
    made.append("cross_sections.png")
    traj_json = None
    for s in sides:
        if s.trajectory is not None:
            traj_json = _dynamics(s, tmp, made)
            break
    return made, traj_json, curves


def _dynamics(s: Side, tmp: Path, made: list) -> dict:
    t, delta, eng, perc, xi, dens = _trajectory_curves(s.trajectory)
    if delta is not None and perc is not None:
        _figures.percolation_figure([{"label": s.label, "interface_position_um": delta,
                                      "largest_network_fraction": perc}], tmp / "percolation.png")
        made.append("percolation.png")
    if dens is not None and t is not None and dens.ndim == 2 and dens.shape[0] == t.size:
        _figures.density_timelapse_figure(xi, dens, t, tmp / "density_timelapse.png")
        made.append("density_timelapse.png")
    if t is not None and eng is not None:
        _figures.engulfed_figure([{"label": s.label, "time_s": t, "engulfed_fraction": eng}], tmp / "engulfed.png")
        made.append("engulfed.png")
    return {"side": s.name, "time_s": t, "interface_position_um": delta, "engulfed_fraction": eng,
            "largest_network_fraction": perc}


def _ks_title(what, d):
    if d.get("ks_statistic") is None:
        return f"{what}: no two-sample distance (one side has no angles)"
    return (f"{what}: KS D = {d['ks_statistic']:.2f} (p = {d['ks_pvalue']:.2g}), "
            f"W₁ = {d['wasserstein_deg']:.1f}°")


def _side_curves(side: Side, orientation_bins: int) -> dict:
    p = side.profile
    o = orientation_profile(side, bins=orientation_bins)
    return {"name": side.name, "label": side.label, "xi": p["reduced_position"], "density": p["density"],
            "density_sd": p.get("density_sd"), "orientation": o, "mean_deg": o["mean_deg"], "fwhm_deg": o["fwhm_deg"],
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
    lam, xc = side.wavelength_um, side.xi_origin_um
    if side.tilted:  # ξ is along a normal that is no axis of the section: the whole slice
        lam = None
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


def _trajectory_curves(tl):
    """(time, Δ, engulfed fraction, largest-network fraction, ξ, density) of a
    :class:`tomocompare.profile.TimeLapse`; ξ and density shape (F, bins), None without frames."""
    return (np.asarray(tl.time_s, float), np.asarray(tl.interface_position_um, float),
            np.asarray(tl.engulfed_fraction, float), np.asarray(tl.largest_network_fraction, float),
            tl.profile_matrix("reduced_position"), tl.profile_matrix("density"))


