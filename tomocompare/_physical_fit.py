"""Particle fitting that cannot exceed physics: a segmented region's equivalent shape never holds more
solid than its voxels, and the segmented table's density profile is checked against the voxels'
(used by :func:`tomocompare.segment.segment`)."""

from __future__ import annotations

import numpy as np

from analysis import ParticleTable

__all__ = ["physical_fit", "typical_thickness", "FIT_TOLERANCE", "DENSITY_SLACK"]

#: Largest relative excess of a fitted platelet cylinder over its region's voxel volume (the fit error
#: of one disk at ≥ 4 voxels per thickness is below it); beyond it the region is flagged ``merged``.
FIT_TOLERANCE = 0.12
#: Absolute slack (solid fraction) of the density check per slab.
DENSITY_SLACK = 0.01

def physical_fit(table, acc, labels, grid, zero, vs, origin_um, shape):
    """Equivalent shapes that cannot exceed the solid they stand for, and the density check.

    Platelets: ``fit_ratio`` = volume of the moment cylinder / voxel volume (1 for one solid disk,
    :func:`tomocompare._junctions.fit_ratio`). A region with ``fit_ratio > 1 + FIT_TOLERANCE``
    is not one disk (platelets left merged, or cut by the stack's faces): it is flagged
    ``merged = 1`` and its radius shrunk so that its cylinder holds exactly its voxel volume.
    Cubes and spheres are volume-equivalent by construction (``fit_ratio`` 1).

    Then the table's own solid-fraction profile along x (exact slab volumes, bins of 1 µm or
    4 voxels) is compared with the voxels': a bin where the table exceeds the voxels by more than
    ``FIT_TOLERANCE`` × the voxel fraction + ``DENSITY_SLACK`` adds a line to ``meta["warnings"]``.
    Returns the table and the meta entries ``n_merged``, ``table_density_max``,
    ``voxel_density_max``, ``density_excess_max``, ``warnings``.
    """
    from analysis import table_density_profile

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
    cols["fit_ratio"] = ratio
    cols["merged"] = merged
    out = ParticleTable(cols, meta=dict(table.meta))
    warnings = []
    if shape == "platelet" and np.any(merged):
        warnings.append(f"{int(merged.sum())} of {n} regions are not one platelet (fit_ratio > {1 + FIT_TOLERANCE:g}):"
                        f" flagged merged, radius reduced to the region's volume")
    # density check: the table's profile against the voxels', across x
    nx = labels.shape[2]
    layer = np.zeros(nx, np.int64)
    for blk, core in enumerate(grid.cores()):
        if not zero[blk]:
            layer[core[2]] += np.count_nonzero(np.asarray(labels[core]), axis=(0, 1))
    area = float(labels.shape[0] * labels.shape[1])
    bin_vox = max(4, int(round(1.0 / vs[2])))
    nb = max(1, nx // bin_vox)
    edges = origin_um[2] + np.arange(nb + 1) * bin_vox * vs[2]
    vox_prof = layer[:nb * bin_vox].reshape(nb, bin_vox).sum(axis=1) / (area * bin_vox)
    tab_prof = (table_density_profile(out, edges, axis="x", cross_section_um2=area * vs[0] * vs[1])
                if n else np.zeros(nb))
    excess = tab_prof - vox_prof
    bad = excess > FIT_TOLERANCE * vox_prof + DENSITY_SLACK
    if bad.any():
        k = int(np.argmax(excess))
        warnings.append(f"the particle table's density exceeds the voxels' in {int(bad.sum())} of {nb} slabs across x "
                        f"(worst {tab_prof[k]:.3f} against {vox_prof[k]:.3f} at x = {0.5 * (edges[k] + edges[k + 1]):.2f}"
                        f" µm): fitted shapes stick out of their regions")
    meta = {"n_merged": int(merged.sum()), "table_density_max": float(tab_prof.max(initial=0.0)),
            "voxel_density_max": float(vox_prof.max(initial=0.0)),
            "density_excess_max": float(excess.max(initial=0.0)), "warnings": warnings}
    return out, meta


def typical_thickness(acc, vs, min_size):
    """Thickness (µm) of the thinnest quarter of the regions, when no platelet thickness is known."""
    ids = np.nonzero(acc.count >= min_size)[0]
    ids = ids[ids > 0]
    if ids.size == 0:
        return None
    w = np.linalg.eigvalsh(acc.covariance_um2(vs)[ids])
    return float(np.percentile(np.sqrt(12.0 * np.maximum(w[:, 0], 0.0)), 25))
