"""Agreement metrics of a report: the two sides measured the same way, compared on a common ξ grid.

Metrics (model − experiment where a difference is given)
--------------------------------------------------------
``density_rms_difference``
    root-mean-square difference of the two density profiles, each linearly interpolated onto a
    common grid of 101 points spanning the ξ range both profiles cover (bins without a value are
    left out);
``max_density``, ``wall_thickness_um``, ``reduced_wall_thickness`` (= wall thickness / λ),
``orientation_mean_deg``, ``orientation_fwhm_deg``, ``volume_fraction``, ``tilt_mean_deg``,
``order_parameter_S``, ``largest_cluster_fraction``
    both values and their difference, from the two profile summaries;
``section_angle`` / ``tilt``
    two-sample distances between the per-particle angle distributions: the Kolmogorov–Smirnov
    statistic D and its p-value (:func:`scipy.stats.ks_2samp`) and the 1-Wasserstein distance in
    degrees (:func:`scipy.stats.wasserstein_distance`, the mean shift needed to turn one
    distribution into the other). Section angles are axial: both samples are first re-centred on
    their pooled axial mean (folded into (−90°, 90°] about it), so two populations near ±90° are
    not measured as 180° apart;
``walls``
    per side: the wall normal (x, y, z), its uncertainty (deg; 0 when given), how it was found
    (``named axis``, ``given`` or ``detected``), the walls found and complete, λ and its sd across
    the walls' spacings; ``aligned_on_walls``: both sides compared on their walls' mean reduced
    profile (ξ about each wall's own centre; :func:`~tomocompare.report.align_on_walls`), and
    ``normal_angle_deg``, the angle between the two normals (for the record: each side's
    orientation is measured relative to its own);
``structure``
    the one structure comparison: both classes (compact / sandwich / engulfed) when both sides
    record engulfment, else the wall's shape alone (compact / sandwich from the density profile; a
    stack has no engulfed flags). ``same_structure`` is its outcome; ``wall_structure`` keeps the
    shape of both sides.
"""

from __future__ import annotations

import numpy as np

from ._sides import Side, _angles, _per_particle

__all__ = ["common_grid_rms", "agreement_metrics", "orientation_profile", "structure_comparison", "wall_record"]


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


def _distances(a, b, *, axial: bool = False) -> dict:
    """KS statistic, p-value and 1-Wasserstein distance (deg) of two angle samples.

    ``axial``: the angles have period 180°; both samples are re-centred on their pooled axial mean
    first (distances are unchanged by a common shift, and the fold no longer splits a population).
    """
    from scipy import stats

    a = np.asarray(a if a is not None else [], float)
    b = np.asarray(b if b is not None else [], float)
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    if axial and a.size and b.size:
        from analysis import axial_mean_deg, fold_angle_deg

        centre = axial_mean_deg(np.concatenate([a, b]))
        if np.isfinite(centre):
            a, b = fold_angle_deg(a - centre), fold_angle_deg(b - centre)
    if a.size == 0 or b.size == 0:
        return {"ks_statistic": None, "ks_pvalue": None, "wasserstein_deg": None, "n_model": int(a.size),
                "n_experiment": int(b.size)}
    ks = stats.ks_2samp(a, b)
    return {"ks_statistic": float(ks.statistic), "ks_pvalue": float(ks.pvalue),
            "wasserstein_deg": float(stats.wasserstein_distance(a, b)),
            "n_model": int(a.size), "n_experiment": int(b.size)}


def _num(v):
    return None if v is None or not np.isfinite(float(v)) else float(v)




def wall_record(side: Side) -> dict:
    """The walls of one side (see ``walls`` in the module notes)."""
    s = side.density_result.summary
    asked = str(side.options.get("axis") or "x").strip().lower()
    how = "named axis" if not side.tilted else "detected" if s.get("axis") == "auto" else "given"
    if asked == "auto" and not side.tilted:
        how = "recorded wall axis" if side.kind == "run" else how
    return {"wall_normal": [float(v) for v in side.wall_normal], "normal_from": how,
            "wall_normal_uncertainty_deg": _num(s.get("wall_normal_uncertainty_deg"))
            if s.get("wall_normal_uncertainty_deg") is not None else None,
            "n_walls": s.get("n_walls"), "n_walls_complete": side.n_complete_walls,
            "wavelength_um": side.wavelength_um, "wavelength_sd_um": _num(s.get("wavelength_sd_um"))
            if s.get("wavelength_sd_um") is not None else None,
            "per_wall": side.per_wall}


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
    if out["orientation_mean_deg"]["difference"] is not None:  # axial angles: the shortest way round
        from analysis import fold_angle_deg

        out["orientation_mean_deg"]["difference"] = float(fold_angle_deg(out["orientation_mean_deg"]["difference"]))
    rw = []
    for s in (sm, se):
        w, lam = _num(s.get("wall_thickness_um")), _num(s.get("wavelength_um"))
        rw.append(None if w is None or not lam else w / lam)
    out["reduced_wall_thickness"] = {"model": rw[0], "experiment": rw[1],
                                     "difference": None if None in rw else rw[0] - rw[1]}
    out["section_angle"] = _distances(_angles(model.result, "section_angle_deg"),
                                      _angles(experiment.result, "section_angle_deg"), axial=True)
    out["tilt"] = _distances(_angles(model.result, "tilt_deg"), _angles(experiment.result, "tilt_deg"))
    out["walls"] = {side.name: wall_record(side) for side in (model, experiment)}
    out["aligned_on_walls"] = bool(model.per_wall or experiment.per_wall)
    from analysis import axial_angle_deg

    out["normal_angle_deg"] = float(axial_angle_deg(model.wall_normal, experiment.wall_normal))
    out.update(structure_comparison(sm, se))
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


def structure_comparison(sm: dict, se: dict) -> dict:
    """One structure comparison of two summaries (see the module notes).

    Returns
    -------
    dict
        ``structure``: ``model`` / ``experiment`` (each side's class, compact / sandwich / engulfed),
        ``compared`` (``"structure"`` when both sides record engulfment, else ``"wall shape"``) and
        ``model_compared`` / ``experiment_compared`` (the values compared); ``same_structure`` (bool,
        False when either is unknown); ``wall_structure`` (the shape of both sides).
    """
    from analysis import wall_structure

    shape = {"model": wall_structure(sm.get("inner_border_ratio")),
             "experiment": wall_structure(se.get("inner_border_ratio"))}
    both_engulfment = sm.get("engulfed_fraction") is not None and se.get("engulfed_fraction") is not None
    if both_engulfment:
        compared, a, b = "structure", sm.get("structure"), se.get("structure")
    else:
        compared, a, b = "wall shape", shape["model"], shape["experiment"]
    return {"structure": {"model": sm.get("structure"), "experiment": se.get("structure"), "compared": compared,
                          "model_compared": a, "experiment_compared": b},
            "same_structure": a is not None and a == b,
            "wall_structure": shape,
            "same_wall_structure": shape["model"] is not None and shape["model"] == shape["experiment"]}


def orientation_profile(side: "Side", *, bins: int = 10) -> dict:
    """Axial mean and FWHM of the platelets' section angle in ``bins`` coarse bins of ξ.

    The profile's own bins are too thin for an orientation distribution of a few tens of
    platelets; these bins span the same ξ range, about the side's one ξ origin
    (:attr:`Side.xi_origin_um`), positions taken along the side's own normal; with
    :attr:`Side.per_wall`, ξ ∈ [−½, ½) about the complete wall nearest each platelet. Uses :func:`analysis.binned_orientation`
    (FWHM from half-maximum crossings of a smoothed histogram; NaN where a bin has too few).

    Returns
    -------
    dict
        ``xi`` (bin centres), ``mean_deg``, ``fwhm_deg``, ``count``, arrays of shape (bins,).
    """
    from analysis import binned_orientation

    nan = np.full(bins, np.nan)
    lam, centre = side.wavelength_um, side.xi_origin_um
    edges_um = np.asarray(getattr(side.result, "edges_um", np.zeros(0)), float)
    sec = _per_particle(side.result, side.table, "section_angle_deg")
    if sec is None or not lam or centre is None or edges_um.size < 2:
        return {"xi": nan.copy(), "mean_deg": nan.copy(), "fwhm_deg": nan.copy(), "count": np.zeros(bins, int)}
    ok = np.isfinite(sec)
    pos = side.table.centers_um[ok] @ side.wall_normal
    if side.per_wall:  # every platelet onto its nearest complete wall, one period about it
        centres = side.complete_wall_centres_um
        near = centres[np.argmin(np.abs(pos[:, None] - centres[None, :]), axis=1)]
        xi = (pos - near) / lam
        xi_edges = np.linspace(-0.5, 0.5, bins + 1)
    else:
        xi_edges = np.linspace(edges_um[0] - centre, edges_um[-1] - centre, bins + 1) / lam
        xi = (pos - centre) / lam
    mean, fwhm, count = binned_orientation(xi, sec[ok], xi_edges)
    return {"xi": 0.5 * (xi_edges[:-1] + xi_edges[1:]), "mean_deg": mean, "fwhm_deg": fwhm, "count": count}
