"""Regions that mix parts of two or three platelets lying at small angles: their voxels go back to the neighbours
whose slabs hold them.

The junction split (:mod:`tomocompare._junctions`) grows pieces of one normal from coherent seeds. Where two or
three platelets touch at 10–20°, the structure tensor blurs their normals into one another near the contact, and a
region can be left that holds parts of each, while the rest of each platelet lies in a neighbouring region. Such a
region is no disk: its equivalent cylinder is far larger than its voxels (:func:`tomocompare._pieces.fit_ratio`
above ``MIX_FIT_RATIO``; a whole disk fits at 1, one cut in half along a diameter at 1.28). Its parts are not
separated by their own normals (clustering the normals of the region's voxels and fitting k = 2, 3 planes to them
gave pieces as mixed as the region, on the platelets 10 % wall at 0.1 µm: the parts are small and their normals
blurred), but each part continues a neighbour's slab. So, for each such region, in order of decreasing fit ratio:

1. every voxel is offered to the touching regions that are not candidates themselves: a neighbour may take it
   when the voxel lies within ``1 + PLANE_MARGIN`` half-thicknesses (the neighbour's moment thickness, at least
   the platelet thickness) of the neighbour's mid-plane and within its moment radius plus one thickness of its
   centre in the plane; the neighbour of the smallest relative offset wins;
2. a neighbour's claim is refused when the neighbour would become thicker than ``SPLIT_THICKNESS`` platelet
   thicknesses (a platelet stacked on it) or a worse disk (fit ratio above the larger of its own and
   ``MERGE_FIT_RATIO``);
3. when the claims left take at least ``MIN_CLAIMED`` of the region, they are given; what is left is cut into
   its connected parts (26-connected): a particle is one connected solid, so the largest part keeps the
   region's label, every other part at least as large as the smallest platelet piece
   (:func:`tomocompare._pieces.smallest_piece_voxels`: a disk of radius and thickness t) becomes a region of
   its own (a small platelet that the mixture held beside the parts it gave back), and smaller parts go to the
   nearest region. Otherwise the region is mostly its own — a platelet that lost a part to a neighbour, flagged
   ``merged`` later — and is left.

Decided from the moments of all regions and each candidate's box, so the chunked and the whole-volume pipelines
agree. Cost: one pass for the touching pairs (:func:`tomocompare._pieces.touching_pairs`) and a few passes over the
voxels of the candidates (a handful per wall): 1.3–1.7 s, with the moments pass before it, on the 31 M-voxel
platelets 10 % wall at 0.1 µm (shared 2-core machine; benchmarks/results_roundtrip.md).
"""

from __future__ import annotations

import numpy as np

from ._pieces import MERGE_FIT_RATIO, SPLIT_THICKNESS, fit_ratio, smallest_piece_voxels, touching_pairs

__all__ = ["split_mixtures", "MIX_FIT_RATIO", "PLANE_MARGIN", "MIN_CLAIMED"]

#: Regions whose equivalent cylinder exceeds their voxels by more than this factor are candidates.
MIX_FIT_RATIO = 1.6
#: A neighbour's slab reaches this fraction of its half-thickness beyond the half-thickness (a sliver of a face
#: left on it lies just outside its moment slab).
PLANE_MARGIN = 0.5
#: Least fraction of a candidate's voxels its neighbours must take for the candidate to be given away.
MIN_CLAIMED = 0.5


def _union(count, mean_um, cov_um2, pts_um, vs):
    """Fit ratio and moment thickness (µm) of a region (voxel count, centroid µm, covariance µm² with the voxel
    extent) joined by the voxels at ``pts_um`` (m, 3)."""
    m = len(pts_um)
    mu = pts_um.mean(axis=0)
    c = (np.cov(pts_um.T, bias=True) if m > 1 else np.zeros((3, 3))) + np.diag(vs ** 2 / 12.0)
    tot = count + m
    mean_u = (count * mean_um + m * mu) / tot
    dm, dp = mean_um - mean_u, mu - mean_u
    cu = (count * (cov_um2 + np.outer(dm, dm)) + m * (c + np.outer(dp, dp))) / tot
    ratio = float(fit_ratio(np.array([tot]), cu[None], float(np.prod(vs)))[0])
    return ratio, float(np.sqrt(12.0 * max(np.linalg.eigvalsh(cu)[0], 0.0)))


def split_mixtures(labels, acc, grid, zero, *, voxel_size_um, thickness_um, min_size):
    """Give the voxels of regions that mix parts of platelets to the neighbours whose slabs hold them (in place).

    Parameters
    ----------
    labels : uint32 array-like (nz, ny, nx)
        Labels 1..n (numpy or memmap), modified in place; detached parts of a split region take new labels
        n+1, ...
    acc : tomocompare._regions.MomentAccumulator
        Moments of ``labels`` (not updated: recompute them after).
    grid : tomocompare._chunked.BlockGrid
        Blocks over which the touching pairs are found.
    zero : bool ndarray (n_blocks,)
        Blocks that are all background.
    voxel_size_um : (z, y, x) µm
    thickness_um : float
        Platelet thickness, µm.
    min_size : int
        Smallest region, voxels.

    Returns
    -------
    (int, dict)
        The new number of labels, and ``n_mixture_candidates`` (regions with fit ratio above ``MIX_FIT_RATIO``),
        ``n_mixtures_split`` (those given away), ``n_mixture_voxels`` (voxels that changed label) and
        ``n_mixture_parts`` (detached parts that became regions of their own).
    """
    from scipy import ndimage as ndi

    vs = np.asarray(voxel_size_um, np.float64)
    n = acc.n
    info = {"n_mixture_candidates": 0, "n_mixtures_split": 0, "n_mixture_voxels": 0, "n_mixture_parts": 0}
    ids = np.nonzero(acc.count >= min_size)[0]
    ids = ids[ids > 0]
    if ids.size == 0:
        return n, info
    cov = acc.covariance_um2(vs)
    ratio = np.zeros(n + 1)
    ratio[ids] = fit_ratio(acc.count[ids], cov[ids], float(np.prod(vs)))
    cand = ids[ratio[ids] > MIX_FIT_RATIO]
    info["n_mixture_candidates"] = int(cand.size)
    if cand.size == 0:
        return n, info
    min_part = smallest_piece_voxels(min_size, thickness_um, vs)
    n_new = n
    w, v = np.linalg.eigh(cov)
    nrm = v[:, :, 0]
    half = 0.5 * np.maximum(np.sqrt(12.0 * np.maximum(w[:, 0], 0.0)), thickness_um)
    rad = 2.0 * np.sqrt(np.maximum(0.5 * (w[:, 1] + w[:, 2]), 0.0))
    cen = acc.centroid_index() * vs
    pairs = touching_pairs(labels, grid, zero)
    is_cand = np.zeros(n + 1, bool)
    is_cand[cand] = True
    shape = np.asarray(labels.shape)
    for lab_id in cand[np.argsort(-ratio[cand], kind="stable")]:
        nb = np.concatenate([pairs[pairs[:, 0] == lab_id, 1], pairs[pairs[:, 1] == lab_id, 0]])
        nb = nb[~is_cand[nb]]
        if nb.size == 0:
            continue
        lo, box = acc.halo_box(lab_id, shape)
        lab_box = np.asarray(labels[box])
        region = lab_box == lab_id
        idx = np.nonzero(region)
        pts = (np.stack(idx, axis=1) + lo) * vs
        best = np.full(len(pts), np.inf)
        to = np.zeros(len(pts), np.int64)
        for b in nb:
            d = pts - cen[b]
            off = np.abs(d @ nrm[b])
            inplane = np.sqrt(np.maximum((d * d).sum(axis=1) - off ** 2, 0.0))
            score = off / half[b]
            ok = (score <= 1.0 + PLANE_MARGIN) & (inplane <= rad[b] + thickness_um) & (score < best)
            best[ok] = score[ok]
            to[ok] = b
        for b in np.unique(to[to > 0]):
            u_ratio, u_thick = _union(acc.count[b], cen[b], cov[b], pts[to == b], vs)
            if u_thick > SPLIT_THICKNESS * thickness_um or u_ratio > max(MERGE_FIT_RATIO, ratio[b]):
                to[to == b] = 0
        if (to > 0).mean() < MIN_CLAIMED:
            continue
        new = np.zeros(region.shape, np.int64)
        new[idx] = np.where(to > 0, to, lab_id)
        rest, n_rest = ndi.label(new == lab_id, structure=np.ones((3, 3, 3), bool))
        if n_rest:
            size = np.bincount(rest.ravel(), minlength=n_rest + 1)
            size[0] = 0
            big = int(np.argmax(size))
            small = size < min_part
            small[0] = small[big] = False
            for part in np.nonzero((size >= min_part) & (np.arange(n_rest + 1) != big))[0]:
                n_new += 1  # a detached part as large as a platelet piece: a region of its own
                new[rest == part] = n_new
                info["n_mixture_parts"] += 1
            drop = small[rest]
            if drop.any():  # the region's small leftovers go to the nearest region
                keep = np.where(region, np.where(drop, 0, new), lab_box)
                _, near = ndi.distance_transform_edt(keep == 0, sampling=vs, return_indices=True)
                new[drop] = keep[tuple(a[drop] for a in near)]
        out = lab_box.copy()
        out[region] = new[region].astype(out.dtype)
        labels[box] = out
        info["n_mixtures_split"] += 1
        info["n_mixture_voxels"] += int((new[region] != lab_id).sum())
    return n_new, info
