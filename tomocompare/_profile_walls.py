"""``profile`` for walls at any orientation, several walls per stack and the sample's own boundary.

The routes of :func:`tomocompare.profile.measure` taken when the wall normal is ``auto`` or a
vector, or when a mask, field of view or ROI bounds the sample (the named-axis routes over the
whole box are :mod:`tomocompare._profile_table` and :mod:`tomocompare._profile_volume`). The measurements are those of :mod:`analysis`
(``detect_wall_normal``, ``projected_profile``, ``find_walls``, ``reduced_wall_profiles``); this
module routes them and fills the summary.

Conventions (beyond those of :mod:`tomocompare.profile`)
--------------------------------------------------------
* Bins: ``bins`` equal slabs normal to ``w`` over the sample's extent along ``w`` (``r·w``, µm,
  ``position_um``); the density of a slab is its solid volume over its *sample* volume (exact for
  the voxel field, :func:`analysis.projected_profile`; for tables the exact slab volumes of the
  particles over the exact slab ∩ box volume). Slabs whose sample volume is under 5 % of the
  largest are not used to find walls.
* Walls: :func:`analysis.find_walls`; ``n_walls`` counts every wall found, the means use the
  complete ones (not cut by the end of the sample). λ (unless given): the mean spacing of the
  complete walls, with ``wavelength_sd_um``; with fewer than two, the spectral period (``auto``)
  or the autocorrelation estimate. ``reduced_position`` of the profile CSV is relative to the
  complete wall holding the most solid.
* Per-wall reduced profile: ``bins`` bins over ``ξ ∈ [−½, ½)`` about each complete wall's centre;
  their mean (``walls["mean"]``, the profile CSV's ``density_mean``) is pooled: per bin the complete
  walls' solid over their sample volume (:func:`analysis.pooled_wall_profile`, the mean of the walls
  weighted by their sample in that bin), so a wall that the sample's outline cuts to a sliver (the
  corners of a box along a tilted normal, the rim of a cylindrical field of view) counts by its
  sample, not as a whole wall; ``density_sd`` is the spread of the walls' own profiles (unweighted,
  wall to wall). ``max_density`` is the largest bin of the pooled mean (the largest profile bin when
  no wall is complete), ``mean_density`` the mean over complete walls of solid / sample volume
  between their limits, ``wall_thickness_um`` the mean thickness of the complete walls. On the scenes
  of ``benchmarks/bench_walls.py`` the unweighted mean put the stack's peak −0.025…+0.033 from the
  exact table's (both unweighted), the pooled one −0.010…+0.022 (both pooled; 112³, four seeds):
  most of the rest is the field of view's own sample (the exact voxel field within the same disk
  differs from the table over the box by −0.017…+0.015).
* Orientation: tilt and section angle in the frame of :func:`analysis.wall_frame`. Tables: the
  platelets, at their centre's position ``c·w``; volumes: the structure tensor, weighted by the
  solid inside the sample, binned at ``r·w``.
* Tables and masks: a table's sample is its box, or ``roi_um`` (then only particles whose centre is
  inside count, whole); masks and fields of view are for stacks.
* ``density="grey"``: each voxel's solid amount is ``(grey − b)/(f − b)`` (the partial-volume
  estimate, unclipped so that noise averages out; levels given, or measured as the named-axis route
  does but on the sample's voxels only, :func:`tomocompare._profile_volume.stack_grey_levels` with the
  sample mask); thin platelets (a few voxels thick) lose volume to any threshold (their blurred rims fall
  below it), their grey values keep it. Networks and orientation use the threshold either way.
* Memory: detection and percolation hold the solid amount of the stack in memory (1 or 4 B a
  voxel) and the mask (1 B a voxel); the tilted profile streams z-slabs.
"""

from __future__ import annotations

import warnings as warnings_module

import numpy as np

import analysis as an
from analysis import InputError

from ._profile_common import (ProfileResult, box_of, empty_summary, fine_factor, orientation_summary,
                              platelet_orientation_summary, profile_columns, table_networks_into, volume_networks_into,
                              wavelength_arg)

__all__ = ["measure_table_walls", "measure_volume_walls", "walls_of_profile", "walls_dict", "WALL_COLUMNS",
           "WINDOW_VOXELS"]

#: Columns of the per-wall table (``ProfileResult.walls["table"]``, the summary's ``walls``).
WALL_COLUMNS = ("wall", "centre_um", "lo_um", "hi_um", "thickness_um", "max_density", "mean_density",
                "orientation_mean_deg", "orientation_fwhm_deg", "complete", "centre_xyz_um")
_MIN_SUPPORT = 0.05
#: Default structure-tensor window σ of volumes, voxels (every route). It has to lie between the
#: platelets' thickness and their radius: a smaller window sees their rims and broadens the FWHM,
#: a larger one averages neighbouring platelets and narrows it. On the scenes of
#: benchmarks/bench_walls.py (t = 3 voxels, R = 6 voxels; ``--windows``) the FWHM error against the
#: exact table is +2.7…+5.0° at 2 voxels, +0.4…+1.6° at 4, −1.2…+1.1° at 8, −1.5…−4.7° at 12.
WINDOW_VOXELS = 4.0
_ORIENT_BINS = 400


def _fine_edges(s_lo, s_hi, bins):
    k = fine_factor(s_hi - s_lo, bins)
    return np.linspace(s_lo, s_hi, bins * k + 1), k


def _coarse(solid, sample, k):
    cs, cv = solid.reshape(-1, k).sum(axis=1), sample.reshape(-1, k).sum(axis=1)
    return np.where(cv > 0, cs / np.where(cv > 0, cv, 1), np.nan)


def _hint_wavelength(fine_v, fine_e, valid, lam_detected, warnings):
    if lam_detected:
        return float(lam_detected)
    v = np.where(valid, fine_v, np.nanmean(np.where(valid, fine_v, np.nan)))
    lam, warn = an.estimate_wavelength(v, fine_e)
    if warn:
        warnings.append(warn)
    return float(lam)


def walls_of_profile(solid, sample, fine_e, *, bins, wavelength, meta, lam_hint, warnings, normal, centre_xyz):
    """Walls, λ and the reduced per-wall profiles of a fine (solid, sample) profile along ``normal``.

    Returns
    -------
    dict
        ``walls`` (list of dicts, :data:`WALL_COLUMNS` but orientation), ``complete`` (their indices),
        ``wavelength_um``, ``wavelength_sd_um``, ``xi_edges``, ``density`` (W_complete, bins), ``mean``,
        ``sd`` (bins,), ``main`` (index in ``walls`` of the reference wall or None), ``fine_v``, ``valid``.
    """
    solid = np.asarray(solid, float)
    sample = np.asarray(sample, float)
    fine_v = np.where(sample > 0, solid / np.where(sample > 0, sample, 1), np.nan)
    valid = sample >= _MIN_SUPPORT * sample.max()
    extent = float(fine_e[-1] - fine_e[0])
    walls = an.find_walls(fine_v, fine_e, smooth_um=extent / bins, merge_um=0.25 * lam_hint, valid=valid)
    complete = [i for i, w in enumerate(walls) if w["complete"]]
    mean_spacing, sd_spacing = an.wall_spacing([walls[i]["centre_um"] for i in complete], lam_hint)
    lam = wavelength_arg(wavelength)
    if lam is None and meta.get("wavelength_um") is not None:
        lam = float(meta["wavelength_um"])
    if lam is None or lam == "auto":
        lam = mean_spacing if mean_spacing is not None else lam_hint
        if mean_spacing is None:
            warnings.append(f"fewer than two complete walls: λ = {lam:g} µm from the period of the profile")
    cs = np.concatenate([[0.0], np.cumsum(solid)])
    cv = np.concatenate([[0.0], np.cumsum(sample)])
    s_centre = float(np.asarray(centre_xyz) @ normal)
    for i, w in enumerate(walls):
        a, b = np.interp([w["lo_um"], w["hi_um"]], fine_e, cs), np.interp([w["lo_um"], w["hi_um"]], fine_e, cv)
        w.update(wall=i, mean_density=float((a[1] - a[0]) / (b[1] - b[0])) if b[1] > b[0] else None,
                 centre_xyz_um=(np.asarray(centre_xyz) + (w["centre_um"] - s_centre) * normal).tolist())
    centres = [walls[i]["centre_um"] for i in complete]
    xi, dens = an.reduced_wall_profiles(solid, sample, fine_e, centres, lam, bins)
    for j, i in enumerate(complete):
        walls[i]["max_density"] = float(np.nanmax(dens[j])) if np.isfinite(dens[j]).any() else None
    for w in walls:
        w.setdefault("max_density", None)
    mean = an.pooled_wall_profile(solid, sample, fine_e, centres, lam, bins)[1] if complete else np.full(bins, np.nan)
    with warnings_module.catch_warnings():  # bins without sample in every wall are NaN, on purpose
        warnings_module.simplefilter("ignore", RuntimeWarning)
        sd = np.nanstd(dens, axis=0, ddof=1) if len(complete) > 1 else np.full(bins, np.nan)
    main = max(complete, key=lambda i: walls[i]["solid_um"]) if complete else (
        max(range(len(walls)), key=lambda i: walls[i]["solid_um"]) if walls else None)
    return dict(walls=walls, complete=complete, wavelength_um=float(lam), wavelength_sd_um=sd_spacing,
                xi_edges=xi, density=dens, mean=mean, sd=sd, main=main, fine_v=fine_v, valid=valid)


def _orient_rows(hist_rows):
    """(mean, FWHM) of a summed section-angle histogram (0.1° bins on (−90, 90])."""
    h = np.asarray(hist_rows, float)
    if not h.sum() > 0:
        return None, None
    step = 180.0 / h.size
    centres = -90 + (np.arange(h.size) + 0.5) * step
    f, _, _ = an.fwhm_from_histogram(h, step_deg=step, bandwidth_deg=0.5)
    return float(np.average(centres, weights=h)), f


def _summary(w_res, coarse, bins, normal, uncertainty, warnings):
    walls, complete = w_res["walls"], w_res["complete"]
    main = walls[w_res["main"]] if w_res["main"] is not None else None
    if complete:
        max_density = float(np.nanmax(w_res["mean"])) if np.isfinite(w_res["mean"]).any() else None
        md = [walls[i]["mean_density"] for i in complete if walls[i]["mean_density"] is not None]
        mean_density = float(np.mean(md)) if md else None
        thickness = float(np.mean([walls[i]["thickness_um"] for i in complete]))
    else:
        max_density = float(np.nanmax(coarse)) if np.isfinite(coarse).any() else None
        mean_density = main["mean_density"] if main else None
        thickness = main["thickness_um"] if main else None
        if walls:
            warnings.append("no complete wall: every wall found reaches the end of the sample")
    return dict(max_density=max_density, mean_density=mean_density, wall_thickness_um=thickness,
                wall_lo_um=main["lo_um"] if main else None, wall_hi_um=main["hi_um"] if main else None,
                wall_centre_um=main["centre_um"] if main else None, wavelength_um=w_res["wavelength_um"],
                wavelength_sd_um=w_res["wavelength_sd_um"], n_walls=len(walls), n_walls_complete=len(complete),
                wall_normal=[float(v) for v in normal],
                wall_normal_uncertainty_deg=uncertainty)


def walls_dict(w_res):
    """``ProfileResult.walls`` of a :func:`walls_of_profile` result."""
    keep = [{k: w.get(k) for k in WALL_COLUMNS} for w in w_res["walls"]]
    return dict(table=keep, xi_edges=w_res["xi_edges"], density=w_res["density"], mean=w_res["mean"],
                sd=w_res["sd"], complete=list(w_res["complete"]))


def _s_range(box, w):
    corners = np.array([[x, y, z] for x in box[0:2] for y in box[2:4] for z in box[4:6]]) @ w
    return float(corners.min()), float(corners.max())


# ----------------------------------------------------------------------------- tables
def _table_grid(table, box, max_grid=128):
    """Particle volumes deposited at their centres on a grid over the box: (amount zyx, voxel size zyx, origin zyx)."""
    ext = np.array([box[1] - box[0], box[3] - box[2], box[5] - box[4]])
    h = float(ext.max()) / max_grid
    n = np.maximum(1, np.ceil(ext / h).astype(int))
    c = table.centers_um
    hist, _ = np.histogramdd(c[:, ::-1], bins=[n[2], n[1], n[0]],
                             range=[(box[4], box[4] + n[2] * h), (box[2], box[2] + n[1] * h), (box[0], box[0] + n[0] * h)],
                             weights=table.volumes_um3)
    return hist, (h, h, h), (box[4], box[2], box[0])


def _detect_normal(amount, *, voxel_size, origin_um, warnings, mask=None):
    """(normal, uncertainty_deg, wavelength_um) of ``--axis auto`` from a solid-amount grid; x when none is found."""
    det = an.detect_wall_normal(amount, voxel_size=voxel_size, origin_um=origin_um, mask=mask)
    if det["normal"] is None:
        warnings.append(f"wall normal not detected ({det['reason']}): x used")
        return np.array([1.0, 0.0, 0.0]), None, None
    return det["normal"], det["uncertainty_deg"], det["wavelength_um"]


def measure_table_walls(table, *, mode, normal, name, wavelength, bins, box_um, roi_um, percolation, orientation,
                        contact_tolerance_um):
    """The table route at any wall normal: a ProfileResult with ``walls``, the route's ``warnings`` in its summary."""
    warnings = []
    box, from_bounds = box_of(table, box_um)
    if from_bounds:
        warnings.append("no box in the input: the particles' bounds are used as the box")
    if roi_um is not None:
        roi = np.asarray(roi_um, float).reshape(-1)
        if roi.size != 6 or not np.all(np.isfinite(roi)) or np.any(roi[1::2] <= roi[0::2]):
            raise InputError(f"roi must be X0 X1 Y0 Y1 Z0 Z1 (µm) with X0 < X1 ..., got {roi_um!r}", file=table.source)
        c = table.centers_um
        inside = np.all((c >= roi[0::2]) & (c <= roi[1::2]), axis=1)
        table = table.select(inside)
        box, from_bounds = roi, False
    n = len(table)
    uncertainty = 0.0 if mode != "auto" else None
    lam_det = None
    if mode == "auto":
        amount, vs, origin = _table_grid(table, box)
        normal, uncertainty, lam_det = _detect_normal(amount, voxel_size=vs, origin_um=origin, warnings=warnings)
    w, u = an.wall_frame(normal, name)
    s_lo, s_hi = _s_range(box, w)
    fine_e, k = _fine_edges(s_lo, s_hi, bins)
    _, b_idx, vol = an.slab_volumes(table, fine_e, axis=w)
    solid = np.bincount(b_idx, weights=vol, minlength=fine_e.size - 1)
    sample = an.box_slab_volumes(box, w, fine_e)
    edges = fine_e[::k]
    coarse = _coarse(solid, sample, k)
    fine_v0 = np.where(sample > 0, solid / np.where(sample > 0, sample, 1), np.nan)
    lam_hint = _hint_wavelength(fine_v0, fine_e, sample >= _MIN_SUPPORT * sample.max(), lam_det, warnings)
    centre_xyz = 0.5 * (box[0::2] + box[1::2])
    wr = walls_of_profile(solid, sample, fine_e, bins=bins, wavelength=wavelength, meta=table.meta, lam_hint=lam_hint,
                          warnings=warnings, normal=w, centre_xyz=centre_xyz)
    s = empty_summary()
    s.update(_summary(wr, coarse, bins, w, uncertainty, warnings))
    centres = 0.5 * (edges[:-1] + edges[1:])
    pos = table.centers_um @ w if n else np.zeros(0)
    idx = np.searchsorted(edges, pos, side="right") - 1
    counts = np.bincount(idx[(idx >= 0) & (idx < bins)], minlength=bins).astype(float)
    omean = np.full(bins, np.nan)
    ofwhm = np.full(bins, np.nan)
    tilt = sec = np.zeros(0)
    plate = table["shape"] == "platelet" if n else np.zeros(0, bool)
    if orientation and plate.any():
        tilt, sec = an.frame_angles(table.normals[plate], w, u)
        omean, ofwhm, _ = an.binned_orientation(pos[plate], sec, edges)
        platelet_orientation_summary(s, table, plate, tilt, sec, warnings)
        pp = pos[plate]
        for wall in wr["walls"]:
            sel = (pp >= wall["lo_um"]) & (pp <= wall["hi_um"])
            if sel.any():
                wall["orientation_mean_deg"] = float(an.axial_mean_deg(sec[sel]))
                wall["orientation_fwhm_deg"] = an.fwhm_deg(sec[sel])[0]
    elif orientation and n:
        warnings.append("no platelets: orientation statistics need platelet normals")
    labels = None
    if percolation:
        labels = table_networks_into(s, table, box_um=None if from_bounds else box,
                                     contact_tolerance_um=contact_tolerance_um)
    fv = np.where(wr["valid"], wr["fine_v"], 0.0)
    eng = an.engulfed_fraction(table)
    structure, details = an.classify_structure(engulfed_frac=eng, values=fv, edges_um=fine_e,
                                               lo_um=s["wall_lo_um"], hi_um=s["wall_hi_um"])
    centre = s["wall_centre_um"] if s["wall_centre_um"] is not None else 0.5 * (s_lo + s_hi)
    s.update(n_particles=n, volume_fraction=float(solid.sum() / sample.sum()), structure=structure, **details)
    s["warnings"] = warnings
    return ProfileResult(profile=profile_columns(centres, centre, wr["wavelength_um"], coarse, counts, omean, ofwhm),
                         summary=s, tilt_deg=tilt, section_angle_deg=sec, network_labels=labels, edges_um=edges,
                         fine=dict(edges_um=fine_e, density=wr["fine_v"], solid_um3=solid, sample_um3=sample),
                         walls=walls_dict(wr))


# ----------------------------------------------------------------------------- volumes
def measure_volume_walls(volume, *, mode, normal, name, wavelength, bins, connectivity, thr, percolation,
                         orientation, sigma_window_um, mask, mask_info, warnings, grey=None, thr_method=None):
    """The volume route at any wall normal within the sample mask: a ProfileResult with ``walls``, the route's
    ``warnings`` (appended to the list given) in its summary."""
    vs = volume.voxel_size_um
    box = np.asarray(volume.box_um(), float)
    amount = None
    uncertainty = 0.0 if mode != "auto" else None
    lam_det = None
    if mode == "auto":
        amount = an.solid_mask(np.asarray(volume.data), volume.kind, thr)
        normal, uncertainty, lam_det = _detect_normal(amount, voxel_size=vs, origin_um=volume.origin_um,
                                                      warnings=warnings, mask=mask)
    w, u = an.wall_frame(normal, name)
    s_lo, s_hi = _s_range(box, w)
    if mask is not None:  # the sample's extent along w: a coarse pass, then the edges of its non-empty slabs
        e0 = np.linspace(s_lo, s_hi, 513)
        _, v0 = an.projected_profile(volume, w, e0, threshold_value=thr, mask=mask)
        nz = np.flatnonzero(v0 > 0)
        s_lo, s_hi = float(e0[nz[0]]), float(e0[nz[-1] + 1])
    fine_e, k = _fine_edges(s_lo, s_hi, bins)
    if grey is not None:  # partial volume: each voxel's solid amount is (grey − b)/(f − b), unclipped
        b, f = grey["background"], grey["foreground"]
        linear = volume.with_data(((np.asarray(volume.data, np.float32) - np.float32(b)) / np.float32(f - b)),
                                  kind="fraction")
        solid, sample = an.projected_profile(linear, w, fine_e, mask=mask)
    else:
        solid, sample = an.projected_profile(volume, w, fine_e, threshold_value=thr, mask=mask)
    edges = fine_e[::k]
    coarse = _coarse(solid, sample, k)
    fine_v0 = np.where(sample > 0, solid / np.where(sample > 0, sample, 1), np.nan)
    lam_hint = _hint_wavelength(fine_v0, fine_e, sample >= _MIN_SUPPORT * sample.max(), lam_det, warnings)
    if mask_info and mask_info.get("fov") and mask_info["fov"].get("centre_xy_um"):
        cx, cy = mask_info["fov"]["centre_xy_um"]
        centre_xyz = np.array([cx, cy, 0.5 * (box[4] + box[5])])
    else:
        centre_xyz = 0.5 * (box[0::2] + box[1::2])
    wr = walls_of_profile(solid, sample, fine_e, bins=bins, wavelength=wavelength, meta=volume.meta,
                          lam_hint=lam_hint, warnings=warnings, normal=w, centre_xyz=centre_xyz)
    s = empty_summary()
    s.update(_summary(wr, coarse, bins, w, uncertainty, warnings))
    solid_total = float(solid.sum() / sample.sum())
    if solid_total == 0:
        warnings.append("empty volume: no solid voxels in the sample")
    omean = np.full(bins, np.nan)
    ofwhm = np.full(bins, np.nan)
    tilt = sec = np.zeros(0)
    if orientation and solid_total > 0:
        vmin = float(min(vs))
        sw = sigma_window_um if sigma_window_um is not None else WINDOW_VOXELS * vmin
        m = max(1, min(8, _ORIENT_BINS // bins))
        o_edges = np.linspace(edges[0], edges[-1], bins * m + 1)
        st = an.structure_tensor_orientation(volume, edges_um=o_edges, sigma_window_um=sw, sigma_gradient_um=vmin,
                                             threshold_value=thr, progress_bar=an.progress, frame=(w, u), mask=mask)
        hist = st["hist"]
        for b in range(bins):
            omean[b], f = _orient_rows(hist[b * m:(b + 1) * m].sum(axis=0))
            ofwhm[b] = np.nan if f is None else f
        oc = 0.5 * (o_edges[:-1] + o_edges[1:])
        for wall in wr["walls"]:
            sel = (oc >= wall["lo_um"]) & (oc <= wall["hi_um"])
            wall["orientation_mean_deg"], wall["orientation_fwhm_deg"] = _orient_rows(hist[sel].sum(axis=0))
        tilt, sec = orientation_summary(st, s, warnings)
    labels = None
    if percolation:
        labels = volume_networks_into(s, volume, threshold_value=thr, connectivity=connectivity, amount=amount,
                                      mask=mask)
    fv = np.where(wr["valid"], wr["fine_v"], 0.0)
    structure, details = an.classify_structure(values=fv, edges_um=fine_e, lo_um=s["wall_lo_um"],
                                               hi_um=s["wall_hi_um"])
    centres = 0.5 * (edges[:-1] + edges[1:])
    centre = s["wall_centre_um"] if s["wall_centre_um"] is not None else 0.5 * (s_lo + s_hi)
    s.update(volume_fraction=solid_total, structure=structure, threshold_value=thr, threshold_method=thr_method,
             density_source="grey" if grey is not None else "voxels",
             grey_background=grey["background"] if grey else None, grey_foreground=grey["foreground"] if grey else None,
             sample_fraction=(mask_info or {}).get("sample_fraction", 1.0), flatten=(mask_info or {}).get("flatten"),
             field_of_view=(mask_info or {}).get("fov"), **details)
    for note in (mask_info or {}).get("notes", []):
        warnings.append(note)
    s["warnings"] = warnings
    return ProfileResult(profile=profile_columns(centres, centre, wr["wavelength_um"], coarse, np.full(bins, np.nan),
                                                 omean, ofwhm),
                         summary=s, tilt_deg=tilt, section_angle_deg=sec, network_labels=labels, edges_um=edges,
                         fine=dict(edges_um=fine_e, density=wr["fine_v"], solid_um3=solid, sample_um3=sample),
                         walls=walls_dict(wr))
