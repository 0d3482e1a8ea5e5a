"""Particle fitting that cannot exceed physics: a segmented region's equivalent shape never holds more
solid than its voxels, the platelets' thickness is corrected for the threshold's shift of their faces,
and the segmented table's density profile is checked against the voxels' (used by
:func:`tomocompare.segment.segment`).

Threshold shift of the faces. A blurred face (PSF and the voxels' own extent, effective width σ) crosses
a threshold at the normalised grey level τ (0 background, 1 solid) at ``σ Φ⁻¹(1 − τ)`` outside the true
face: the same offset δ for every face, whatever its orientation. Thin platelets make the histogram's
solid mode dim (few voxels are wholly solid), so the automatic threshold sits below mid-grey and every
segmented platelet is ``2 δ`` too thick: at 0.25 µm voxels (4 per thickness, PSF σ 0.2 µm) the moment
thickness came out 17–26 % above the true 1 µm, the region volumes 10–15 % above, the radius within
1–4 % (below, not above: the blur rounds the rim's corners), so that the table's density profile stood
0.03–0.04 above the true one (benchmarks/results_roundtrip.md). The grey values themselves carry the
solid volume V (:mod:`tomocompare._partial_volume`: blur, halo and noise preserve the mean), so the
common offset follows from the volume balance of the fitted cylinders,
``Σ π R² (t − Δt) = V``, i.e. ``Δt = (Σ π R² t − V) / Σ π R²`` (:func:`thickness_offset_um`), and
every platelet's thickness is reduced by it (never below ``MIN_THICKNESS_SHARE`` of its moment
thickness). The radius is left as fitted (its bias is the rim's, not the faces').
"""

from __future__ import annotations

import numpy as np

from analysis import ParticleTable

__all__ = ["physical_fit", "density_check", "thickness_offset_um", "FIT_TOLERANCE", "DENSITY_SLACK",
           "MIN_THICKNESS_SHARE"]

#: Largest relative excess of a fitted platelet cylinder over its region's voxel volume (the fit error
#: of one disk at ≥ 4 voxels per thickness is below it); beyond it the region is flagged ``merged``.
FIT_TOLERANCE = 0.12
#: Absolute slack (solid fraction) of the density check per slab.
DENSITY_SLACK = 0.01
#: The threshold-shift correction leaves each platelet at least this share of its moment thickness.
MIN_THICKNESS_SHARE = 0.5


def thickness_offset_um(radius_um, thickness_um, solid_volume_um3):
    """Common thickness excess Δt (µm) of fitted platelet cylinders over the solid they stand for.

    Every face of a blurred image thresholded away from mid-grey moves by the same offset, so the
    fitted cylinders ``(R_i, t_i)`` are ``t_i = t_true,i + Δt`` with one Δt; the solid volume measured
    from the grey values fixes it: ``Σ π R_i² (t_i − Δt) = solid_volume_um3``.

    Parameters
    ----------
    radius_um, thickness_um : array_like (n,)
        Fitted radii and thicknesses, µm.
    solid_volume_um3 : float
        Solid volume of the same particles, µm³ (the partial-volume estimate).

    Returns
    -------
    float
        Δt in µm (negative when the cylinders hold less than the solid); 0 for an empty table.
    """
    r = np.asarray(radius_um, float)
    t = np.asarray(thickness_um, float)
    face_um2 = float(np.sum(np.pi * r**2))
    if not face_um2 > 0:
        return 0.0
    return float((np.sum(np.pi * r**2 * t) - float(solid_volume_um3)) / face_um2)


def physical_fit(table, acc, labels, grid, zero, vs, origin_um, shape, *, solid_volume_um3=None):
    """Equivalent shapes that cannot exceed the solid they stand for, and the density check.

    Platelets: ``fit_ratio`` = volume of the moment cylinder / voxel volume (1 for one solid disk,
    :func:`tomocompare._junctions.fit_ratio`). A region with ``fit_ratio > 1 + FIT_TOLERANCE``
    is not one disk (platelets left merged, or cut by the stack's faces): it is flagged
    ``merged = 1`` and its radius shrunk so that its cylinder holds exactly its voxel volume.
    Cubes and spheres are volume-equivalent by construction (``fit_ratio`` 1).

    With ``solid_volume_um3`` (the grey-value solid volume of the labelled particles, µm³; None or
    non-finite: no correction), the platelets' thicknesses are then reduced by the common threshold
    offset of their faces, :func:`thickness_offset_um` (module notes), each to at least
    ``MIN_THICKNESS_SHARE`` of its moment thickness; ``meta["thickness_offset_um"]`` is the offset
    applied (None when none was).

    Then the table's own solid-fraction profiles across x, y and z (exact slab volumes, bins of 1 µm
    or 4 voxels) are compared with the voxels' (:func:`density_check`): slabs where the table exceeds
    the voxels by more than ``FIT_TOLERANCE`` × the voxel fraction + ``DENSITY_SLACK`` add one line to
    ``meta["warnings"]``. Returns the table and the meta entries ``n_merged``, ``table_density_max``,
    ``voxel_density_max``, ``density_excess_max``, ``density_excess_axis``, ``thickness_offset_um``,
    ``warnings``.
    """
    from ._junctions import fit_ratio as _fit_ratio

    cols = {c: np.asarray(table[c]) for c in table.columns}
    ids = cols["id"].astype(np.int64)
    n = len(ids)
    ratio = np.ones(n)
    merged = np.zeros(n, np.int8)
    if shape == "platelet" and n:
        ratio = _fit_ratio(acc.count[ids], acc.covariance_um2(vs)[ids], float(np.prod(vs)))
        merged = (ratio > 1.0 + FIT_TOLERANCE).astype(np.int8)
        big = merged == 1
        cols["radius"] = np.where(big, np.sqrt(cols["volume_um3"] / (np.pi * cols["thickness"])), cols["radius"])
    offset = None
    if shape == "platelet" and n and solid_volume_um3 is not None and np.isfinite(solid_volume_um3):
        offset = thickness_offset_um(cols["radius"], cols["thickness"], solid_volume_um3)
        cols["thickness"] = np.maximum(cols["thickness"] - offset, MIN_THICKNESS_SHARE * cols["thickness"])
    cols["fit_ratio"] = ratio
    cols["merged"] = merged
    out = ParticleTable(cols, meta=dict(table.meta))
    warnings = []
    if shape == "platelet" and np.any(merged):
        warnings.append(f"{int(merged.sum())} of {n} regions are not one whole disk (fit_ratio > {1 + FIT_TOLERANCE:g}:"
                        f" platelets left merged, or one that lost a part to a neighbour or the stack's faces):"
                        f" flagged merged, radius reduced to the region's volume")
    check = density_check(out, labels, grid, zero, vs, origin_um)
    if check["warning"]:
        warnings.append(check["warning"])
    meta = {"n_merged": int(merged.sum()), "table_density_max": check["table_density_max"],
            "voxel_density_max": check["voxel_density_max"], "density_excess_max": check["density_excess_max"],
            "density_excess_axis": check["axis"], "thickness_offset_um": offset, "warnings": warnings}
    return out, meta


def density_check(table, labels, grid, zero, vs, origin_um):
    """The table's solid-fraction profiles against the labelled voxels', across x, y and z.

    Parameters
    ----------
    table : ParticleTable
        The segmented table (µm).
    labels : array-like (nz, ny, nx)
        Its label volume (0 background), read block by block over ``grid``'s cores; blocks where
        ``zero`` is True are all background.
    grid, zero
        :class:`tomocompare._chunked.BlockGrid` and its per-block "all background" flags.
    vs, origin_um : (z, y, x)
        Voxel size and the volume's lower corner, µm.

    Returns
    -------
    dict
        ``table_density_max``, ``voxel_density_max`` (the largest slab value of either over the three
        axes), ``density_excess_max`` (largest table − voxels of one slab), ``axis`` (where it is) and
        ``warning`` (one line, or None): slabs of 1 µm (at least 4 voxels) where the table exceeds the
        voxels by more than ``FIT_TOLERANCE`` × the voxel fraction + ``DENSITY_SLACK`` — fitted shapes that
        stick out of their regions. A wall's profile is taken along its normal, which any of the three
        axes may be; one pass over the labels gives all three voxel profiles.
    """
    from analysis import table_density_profile

    shape = labels.shape
    layers = [np.zeros(s, np.int64) for s in shape]  # solid voxels per layer along z, y, x
    for blk, core in enumerate(grid.cores()):
        if zero[blk]:
            continue
        solid = np.asarray(labels[core]) != 0
        for a in range(3):
            layers[a][core[a]] += np.count_nonzero(solid, axis=tuple(b for b in range(3) if b != a))
    best = {"table_density_max": 0.0, "voxel_density_max": 0.0, "density_excess_max": 0.0, "axis": None,
            "warning": None}
    worst = None
    for a, name in ((2, "x"), (1, "y"), (0, "z")):
        bin_vox = max(4, int(round(1.0 / vs[a])))
        if shape[a] < bin_vox:
            continue
        nb = shape[a] // bin_vox
        area_vox = float(np.prod([shape[b] for b in range(3) if b != a]))
        area_um2 = area_vox * float(np.prod([vs[b] for b in range(3) if b != a]))
        edges = origin_um[a] + np.arange(nb + 1) * bin_vox * vs[a]
        vox = layers[a][:nb * bin_vox].reshape(nb, bin_vox).sum(axis=1) / (area_vox * bin_vox)
        tab = table_density_profile(table, edges, axis=name, cross_section_um2=area_um2) if len(table) else np.zeros(nb)
        excess = tab - vox
        best["table_density_max"] = max(best["table_density_max"], float(tab.max(initial=0.0)))
        best["voxel_density_max"] = max(best["voxel_density_max"], float(vox.max(initial=0.0)))
        k = int(np.argmax(excess))
        if best["axis"] is None or excess[k] > best["density_excess_max"]:
            best["density_excess_max"], best["axis"] = float(max(excess[k], 0.0)), name
        bad = excess > FIT_TOLERANCE * vox + DENSITY_SLACK
        if bad.any() and (worst is None or excess[k] > worst[0]):
            worst = (float(excess[k]), name, int(bad.sum()), nb, float(tab[k]), float(vox[k]),
                     0.5 * float(edges[k] + edges[k + 1]))
    if worst is not None:
        _, name, n_bad, nb, t_k, v_k, at = worst
        best["warning"] = (f"the particle table's density exceeds the voxels' by more than the fit error in {n_bad} of "
                           f"{nb} slabs across {name} (worst {t_k:.3f} against {v_k:.3f} at {name} = {at:.2f} µm): "
                           "fitted shapes stick out of their regions")
    return best
