"""Scoring a segmented particle table against the table it was imaged from (the round trip).

voxelize → synthetic tomogram → segment is how the toolkit shows that an experiment is measured
the way the model is; :func:`match_tables` says how close the segmented table came back:
one-to-one matching (nearest centres first) of a found particle to a true one when their
centres are closer than half the true radius and their normals (axial) within
``max_normal_deg``; recall over the true particles wholly inside the imaged box, precision over
the found particles that do not touch the stack's faces.
"""

from __future__ import annotations

import numpy as np

from analysis import ParticleTable, table_density_profile

__all__ = ["match_tables", "inside_box", "density_profile_rms"]


def _axial_angle_deg(a, b):
    return np.degrees(np.arccos(np.clip(np.abs(np.sum(a * b, axis=-1)), 0.0, 1.0)))


def _cube_angle_deg(ra, rb):
    """Misorientation of cubes up to their symmetry: the largest angle between a body axis of ``ra``
    and the nearest body axis of ``rb``, degrees; ``ra``, ``rb`` (..., 3, 3) rotations (axes as columns)."""
    c = np.abs(np.einsum("...ki,...kj->...ij", ra, rb))  # |cos| between axis i of a and axis j of b
    return np.degrees(np.arccos(np.clip(c.max(axis=-1), 0.0, 1.0))).max(axis=-1)


def _angles_deg(true, found, ti, fi):
    """Axial normal angles (platelets), cube misorientation (both tables of cubes with quaternions)."""
    cubes = (len(true) and np.all(np.asarray(true["shape"]) == "cube") and true.has_quaternions
             and found.has_quaternions)
    if cubes:
        return _cube_angle_deg(true.rotation_matrices[ti], found.rotation_matrices[fi])
    return _axial_angle_deg(true.normals[ti], found.normals[fi])


def inside_box(table: ParticleTable, box_um) -> np.ndarray:
    """True where a particle's axis-aligned extent lies inside ``box_um`` (x0, x1, y0, y1, z0, z1), µm.

    Platelets: half extent along axis e is ``R sqrt(1 − n_e²) + t/2 |n_e|``; cubes and spheres:
    the bounding sphere (conservative).
    """
    c = table.centers_um
    n = table.normals
    r = np.asarray(table["radius"], float)
    t = np.asarray(table["thickness"], float)
    ext = r[:, None] * np.sqrt(np.maximum(0.0, 1.0 - n**2)) + 0.5 * t[:, None] * np.abs(n)
    other = np.asarray(table["shape"]) != "platelet"
    ext[other] = table.bounding_radius_um[other, None]
    box = np.asarray(box_um, float).reshape(3, 2)
    return np.all((c - ext >= box[:, 0] - 1e-9) & (c + ext <= box[:, 1] + 1e-9), axis=1)


def match_tables(true: ParticleTable, found: ParticleTable, *, box_um=None, max_normal_deg: float = 10.0,
                 centre_factor: float = 0.5) -> dict:
    """Recall, precision and errors of ``found`` against ``true``.

    Parameters
    ----------
    true, found : ParticleTable
        The imaged table and the segmented one (µm).
    box_um : (x0, x1, y0, y1, z0, z1), optional
        Imaged box, µm: recall counts only true particles wholly inside it; precision skips found
        particles with ``touches_edge`` = 1. None: every particle counts.
    max_normal_deg : float
        Largest axial angle between matched normals, degrees (cubes with quaternions in both tables:
        the misorientation up to the cube's symmetry, the largest angle between a true body axis
        and the nearest found one).
    centre_factor : float
        Largest centre distance as a fraction of the true radius.

    Returns
    -------
    dict
        ``n_true, n_found`` (counted), ``n_matched, recall, precision``, ``normal_err_median_deg``,
        ``normal_err_p90_deg`` (cubes: misorientation), ``radius_err_median`` (relative, |R_found/R_true − 1|),
        ``centre_err_median_um``, and ``pairs`` ((k, 2) row indices true, found).
    """
    ti = np.arange(len(true)) if box_um is None else np.nonzero(inside_box(true, box_um))[0]
    if box_um is None or "touches_edge" not in found.columns:
        fi = np.arange(len(found))
    else:
        fi = np.nonzero(np.asarray(found["touches_edge"]) == 0)[0]
    tc, fc = true.centers_um, found.centers_um
    pairs = []
    if len(true) and len(found):
        d = np.linalg.norm(tc[:, None, :] - fc[None, :, :], axis=2)
        ang = _angles_deg(true, found, np.arange(len(true))[:, None], np.arange(len(found))[None, :])
        ok = (d < centre_factor * np.asarray(true["radius"])[:, None]) & (ang <= max_normal_deg)
        cand = np.argwhere(ok)
        order = np.argsort(d[ok], kind="stable")
        used_t, used_f = set(), set()
        for a, b in cand[order]:
            if a in used_t or b in used_f:
                continue
            used_t.add(a)
            used_f.add(b)
            pairs.append((a, b))
    pairs = np.asarray(pairs, np.int64).reshape(-1, 2)
    in_t = np.isin(pairs[:, 0], ti)
    in_f = np.isin(pairs[:, 1], fi)
    n_true, n_found = len(ti), len(fi)
    recall = float(in_t.sum() / n_true) if n_true else float("nan")
    precision = float(in_f.sum() / n_found) if n_found else float("nan")
    m = pairs[in_t]
    if len(m):
        nerr = _angles_deg(true, found, m[:, 0], m[:, 1])
        rerr = np.abs(np.asarray(found["radius"])[m[:, 1]] / np.asarray(true["radius"])[m[:, 0]] - 1.0)
        cerr = np.linalg.norm(tc[m[:, 0]] - fc[m[:, 1]], axis=1)
        stats = (float(np.median(nerr)), float(np.percentile(nerr, 90)), float(np.median(rerr)),
                 float(np.median(cerr)))
    else:
        stats = (float("nan"),) * 4
    return {"n_true": n_true, "n_found": n_found, "n_matched": int(in_t.sum()), "recall": recall,
            "precision": precision, "normal_err_median_deg": stats[0], "normal_err_p90_deg": stats[1],
            "radius_err_median": stats[2], "centre_err_median_um": stats[3], "pairs": pairs}


def density_profile_rms(true: ParticleTable, found: ParticleTable, *, box_um, bin_um: float = 1.0,
                        axis: str = "x") -> dict:
    """RMS difference of the two tables' solid-fraction profiles across ``axis`` (exact slab volumes).

    Bins of ``bin_um`` over the box along ``axis``; the cross-section is the box's. Returns
    ``rms`` over the bins where either table has solid, ``max_true``, ``max_found`` and both profiles.
    """
    box = np.asarray(box_um, float).reshape(3, 2)
    a = "xyz".index(axis)
    edges = np.arange(box[a, 0], box[a, 1] + 0.5 * bin_um, bin_um)
    cross = float(np.prod([box[k, 1] - box[k, 0] for k in range(3) if k != a]))
    pt = table_density_profile(true, edges, axis=axis, cross_section_um2=cross)
    pf = table_density_profile(found, edges, axis=axis, cross_section_um2=cross)
    sel = (pt > 0) | (pf > 0)
    rms = float(np.sqrt(np.mean((pt[sel] - pf[sel]) ** 2))) if sel.any() else 0.0
    return {"rms": rms, "max_true": float(pt.max(initial=0)), "max_found": float(pf.max(initial=0)),
            "true": pt, "found": pf, "edges_um": edges}
