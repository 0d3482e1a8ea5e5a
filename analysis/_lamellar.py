"""Synthetic lamellar samples: platelets aligned in parallel walls of given normal, thickness and period.

What a freeze-cast sample looks like (study section 3): walls of platelets, period λ (one wall plus
one ice lamella), the platelets lying in the walls. :func:`lamellar_packing` builds one as a
particle table, the ground truth for tests and benchmarks of the wall measurements at any
orientation (voxelize it, render it with :func:`tomocompare.imaging.synthetic_tomogram`, measure
both).

Construction: the walls are the slabs ``|r·w − c_k| ≤ T/2`` with ``c_k = s₀ + offset + kλ`` (``s₀``
the box centre's position along ``w``), every wall that meets the box. In each wall, candidate
platelets get a centre uniform in the slab (``|r·w − c_k| ≤ (T − t)/2``, so that a platelet lying
flat stays inside) and over the box (grown by ``margin_um``), a radius from a Gaussian (truncated below at
``max(R/4, t/2)`` by redrawing) and a normal tilted from ``w`` by ``|N(0, spread)|`` at a uniform
azimuth. Candidates are accepted in random order when they are farther than ``min_gap_um`` from
every accepted platelet (exact convex test, GJK, on the pairs of a k-d tree), until the wall holds
``volume_fraction`` of its slab's volume inside the box, or the candidates run out (the achieved
fractions are in the meta). Platelets may stick out of the box: a voxelized box cuts them, the
exact table profile counts them whole, so for a like-for-like comparison generate with a margin
(the walls then go on past the faces, as in a real sample) and measure the table over
``roi_um`` = the box: the parts of inside-centred platelets outside balance on average the parts of
outside-centred ones that reach in.
"""

from __future__ import annotations

import numpy as np

from ._convex import pair_overlaps
from ._errors import InputError
from ._geometry import normal_to_quaternion
from ._table import ParticleTable
from ._walls import _canonical, box_slab_volumes, wall_frame

__all__ = ["lamellar_packing"]


def lamellar_packing(*, box_um, normal, wavelength_um: float, wall_thickness_um: float,
                     volume_fraction: float = 0.35, radius_mean_um: float = 2.0, radius_sd_um: float = 0.3,
                     thickness_um: float = 1.0, spread_deg: float = 8.0, offset_um: float = 0.0,
                     min_gap_um: float = 0.05, candidates: float = 6.0, margin_um: float = 0.0,
                     seed=None) -> ParticleTable:
    """Platelets in parallel walls (construction in the module notes).

    Parameters
    ----------
    box_um : (x0, x1, y0, y1, z0, z1)
        µm.
    normal : array_like (3,)
        Wall normal (x, y, z; normalised, sign canonical).
    wavelength_um, wall_thickness_um : float
        Period λ and wall thickness T, µm (T < λ).
    volume_fraction : float
        Target solid fraction inside each wall's slab.
    radius_mean_um, radius_sd_um, thickness_um : float
        Platelet sizes, µm.
    spread_deg : float
        Sd of the tilt of the platelet normals from the wall normal, deg.
    offset_um : float
        Shift of the walls along the normal from the box centre, µm.
    min_gap_um : float
        Smallest gap between platelets, µm.
    candidates : float
        Candidates drawn per platelet of the target.
    margin_um : float
        Centres fill the box grown by this on every side (µm): with a margin of the largest
        platelet radius a voxelized box is full up to its faces (the walls go on beyond it); then
        measure the table with ``roi_um`` = the box (particles centred inside, counted whole).
    seed : int or numpy Generator, optional

    Returns
    -------
    ParticleTable
        With quaternions and ``wall`` (index of the wall of each platelet); ``meta`` holds
        ``box_um``, ``wall_normal``, ``wavelength_um``, ``wall_thickness_um``,
        ``wall_centres_um`` (positions ``r·w`` of the walls, µm), ``wall_volume_fractions``
        (achieved, per wall), ``generator`` and ``seed``.

    Raises
    ------
    InputError
        Bad box, sizes, or a wall thinner than the platelets.
    """
    box = np.asarray(box_um, float).reshape(-1)
    if box.size != 6 or not np.all(np.isfinite(box)) or np.any(box[1::2] <= box[0::2]):
        raise InputError(f"box must be 6 finite numbers x0 < x1, y0 < y1, z0 < z1 (µm), got {box_um!r}")
    lam, T, t = float(wavelength_um), float(wall_thickness_um), float(thickness_um)
    if not (lam > 0 and 0 < T < lam and 0 < t <= T and radius_mean_um > 0 and radius_sd_um >= 0):
        raise InputError(f"need λ > T ≥ t > 0 and a positive radius, got λ={wavelength_um}, T={wall_thickness_um}, "
                         f"t={thickness_um}, R={radius_mean_um}")
    if not 0 < volume_fraction < 1:
        raise InputError(f"volume_fraction must be in (0, 1), got {volume_fraction}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    w, u = wall_frame(_canonical(normal))
    v = np.cross(w, u)
    if not margin_um >= 0:
        raise InputError(f"margin_um must be >= 0, got {margin_um!r}")
    lo, hi = box[0::2] - margin_um, box[1::2] + margin_um
    centre = 0.5 * (lo + hi)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    s_corner = corners @ w
    s0 = float(centre @ w) + float(offset_um)
    k_lo = int(np.ceil((s_corner.min() - T / 2 - s0) / lam))
    k_hi = int(np.floor((s_corner.max() + T / 2 - s0) / lam))
    half_u = 0.5 * float(np.abs((hi - lo) * u).sum())
    half_v = 0.5 * float(np.abs((hi - lo) * v).sum())
    r_min = max(radius_mean_um / 4, t / 2)
    mean_vol = np.pi * radius_mean_um**2 * t
    cols = {k: [] for k in ("c", "r", "n", "wall")}
    wall_centres, targets = [], []
    for k in range(k_lo, k_hi + 1):
        c_k = s0 + k * lam
        grown = np.column_stack([lo, hi]).reshape(-1)
        slab = float(box_slab_volumes(grown, w, [c_k - T / 2, c_k + T / 2])[0])
        if slab <= 0:
            continue
        target = volume_fraction * slab
        n_cand = int(np.ceil(candidates * target / mean_vol)) + 1
        # draw in the box's projection on the wall plane, keep the centres inside the box
        pts = np.zeros((0, 3))
        for _ in range(50):
            m = 4 * n_cand
            p = (centre + (c_k - float(centre @ w)) * w + rng.uniform(-half_u, half_u, m)[:, None] * u
                 + rng.uniform(-half_v, half_v, m)[:, None] * v
                 + rng.uniform(-(T - t) / 2, (T - t) / 2, m)[:, None] * w)
            pts = np.vstack([pts, p[np.all((p >= lo) & (p <= hi), axis=1)]])
            if len(pts) >= n_cand:
                break
        pts = pts[:n_cand]
        r = rng.normal(radius_mean_um, radius_sd_um, len(pts))
        while np.any(r < r_min):
            bad = r < r_min
            r[bad] = rng.normal(radius_mean_um, radius_sd_um, int(bad.sum()))
        tilt = np.radians(np.abs(rng.normal(0.0, spread_deg, len(pts)))) if spread_deg > 0 else np.zeros(len(pts))
        phi = rng.uniform(0, 2 * np.pi, len(pts))
        n = (np.cos(tilt)[:, None] * w + np.sin(tilt)[:, None] * (np.cos(phi)[:, None] * u
                                                                  + np.sin(phi)[:, None] * v))
        cols["c"].append(pts)
        cols["r"].append(r)
        cols["n"].append(n)
        cols["wall"].append(np.full(len(pts), len(wall_centres)))
        wall_centres.append(c_k)
        targets.append(target)
    if not wall_centres:
        raise InputError(f"no wall meets the box {tuple(box)}")
    c, r, n, wall = (np.concatenate(cols[k]) for k in ("c", "r", "n", "wall"))
    q = normal_to_quaternion(n)
    nc = len(c)
    cand = ParticleTable({"id": np.arange(nc), "shape": np.full(nc, "platelet"), "x": c[:, 0], "y": c[:, 1],
                          "z": c[:, 2], "radius": r, "thickness": np.full(nc, t), "nx": n[:, 0], "ny": n[:, 1],
                          "nz": n[:, 2], "qw": q[:, 0], "qx": q[:, 1], "qy": q[:, 2], "qz": q[:, 3]})
    from scipy.spatial import cKDTree

    bound = np.hypot(r, t / 2)
    pairs = np.array(sorted(cKDTree(c).query_pairs(2 * bound.max() + min_gap_um)), dtype=np.int64).reshape(-1, 2)
    if len(pairs):
        near = np.linalg.norm(c[pairs[:, 0]] - c[pairs[:, 1]], axis=1) <= bound[pairs[:, 0]] + bound[pairs[:, 1]] + min_gap_um
        pairs = pairs[near]
        pairs = pairs[pair_overlaps(cand, pairs, gap_um=min_gap_um)]
    clash = [[] for _ in range(nc)]
    for i, j in pairs:
        clash[max(i, j)].append(min(i, j))  # candidates are accepted in index order
    accepted = np.zeros(nc, bool)
    filled = np.zeros(len(wall_centres))
    vol = np.pi * r**2 * t
    for i in range(nc):
        if filled[wall[i]] >= targets[wall[i]] or any(accepted[j] for j in clash[i]):
            continue
        accepted[i] = True
        filled[wall[i]] += vol[i]
    keep = np.flatnonzero(accepted)
    out = cand.select(keep).with_columns(id=np.arange(keep.size), wall=wall[keep])
    grown = np.column_stack([lo, hi]).reshape(-1)
    slabs = np.array([float(box_slab_volumes(grown, w, [ck - T / 2, ck + T / 2])[0]) for ck in wall_centres])
    out.meta = {"box_um": box.tolist(), "wall_normal": w.tolist(), "wavelength_um": lam, "wall_thickness_um": T,
                "wall_centres_um": [float(x) for x in wall_centres],
                "wall_volume_fractions": (filled / slabs).tolist(), "margin_um": float(margin_um),
                "generator": "lamellar_packing",
                "seed": seed if isinstance(seed, int) else None}
    return out
