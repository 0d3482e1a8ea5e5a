"""Splitting platelets that touch at an angle: local sheet normals, orientation-consistent regions.

The dip and thickness cuts of :mod:`tomocompare._separation` split platelets lying face to
face. Walls of the model also hold bodies touching at angles — edge-on against face-on, a rim
on a face, T- and X-junctions, bent stacks — where the grey values show no dip at all. A
platelet is a thin slab: inside one, the grey-value gradients all point along its normal, so the
structure tensor ``J = G_ρ * (∇g ∇gᵀ)`` (gradient at scale σ, integrated over ρ ≈ the
half-thickness) has one dominant eigenvalue whose eigenvector is the local normal, and a
coherence ``(λ1 − λ2)/(λ1 + λ2 + λ3)`` near 1. Where two platelets meet, the tensor mixes the
two normals: the normal jumps and the coherence drops. For each region whose equivalent
cylinder is larger than its voxels (:func:`fit_ratio`: a lone disk's moments give back its own
volume; an L, T or X of two disks gives a cylinder much larger than the solid), or that is
thicker than ``SPLIT_THICKNESS`` platelets, the split:

1. computes normals and coherence over the region's bounding box (scipy Gaussian
   derivatives, one eigen-decomposition per voxel of the region);
2. grows regions of consistent normal and plane (numba kernel): seeds in order of decreasing
   coherence, a voxel joins when its coherence is above ``min_coherence``, its normal is
   within ``max_angle_deg`` of the *seed's* normal (a fixed reference, so a chain of small
   turns cannot walk round a junction) and it lies within ``PLANE_OFFSET`` slab thicknesses of the
   piece's mean plane along that normal (one platelet is a slab; a neighbour at a small angle, or the far side of
   a junction, leaves it). The plane test lets the angle be loose enough (12°) for the noisy normals
   near rims and contacts at 4 voxels per thickness, which with the angle alone (9° before) cut one
   platelet into several pieces; pieces below the minimum size, and pieces that are no
   sheet (a strip of rim, whose tensor normal is radial: second extent < ``MIN_SHEET_EXTENT`` t),
   are given up; a second growth over the voxels left, at lower coherence, finds the platelets barely wider than
   thick, whose rims hold most of their voxels below the first growth's coherence (``SMALL_COHERENCE``; only
   whole disks that show their faces stand);
3. gives the voxels left (junctions, rims) to the nearest piece (Euclidean distance transform);
4. splits the pieces that are still thicker than ``SPLIT_THICKNESS`` platelets or no disk —
   platelets lying on one another at 0–25° with no gap, platelets side by side in one layer —
   by the planes of their visible faces and in their plane (:mod:`tomocompare._stacks`);
5. merges pieces of the same region whose normals agree, whose planes coincide and whose union
   is itself a disk (fit ratio ≤ ``MERGE_FIT_RATIO``): the two halves of a platelet crossed by
   another in an X, or a platelet cut by a rim lying on it — but a piece that is a whole disk by
   itself only with a piece that makes it a better one (a whole disk and a part of a neighbour
   tilted by less than the merge angle make a worse disk); small pieces that are no disk take back
   the voxels of their neighbours that lie on their own plane (:func:`reclaim_fragments`: the
   growth of a large piece runs on into a small platelet tilted by less than its angle bound), and so
   do the coplanar pieces of a platelet lying between two others, together (each neighbour's growth
   took the half of it next to its own face, where they overlap); what is still no disk (the wedge
   the blur fills between two tilted faces) goes to its nearest neighbour.

Before the split, slivers that earlier cuts left against a larger region (:func:`absorb_slivers`)
join it.

The split is decided from the labels and the denoised grey values of each region's box only,
so the chunked and the whole-volume pipelines give the same result.

Cost (measured in benchmarks/results_roundtrip.md): nine float32 Gaussian filters over the
boxes of the regions split plus one 3 × 3 eigen-decomposition per voxel of them; peak memory
≈ 60 B per voxel of the largest box.
"""

from __future__ import annotations


from analysis import njit
import numpy as np

from ._pieces import (MAX_SLAB_FACTOR, MERGE_FIT_RATIO, SPLIT_FIT_RATIO, SPLIT_THICKNESS, absorb_slivers,
                      coplanar_union_ratio, disk_axes, dissolve_fragments, fit_ratio, piece_cov, piece_moments,
                      reclaim_fragments, smallest_piece_voxels, thick_and_ratio, typical_thickness)
from ._stacks import split_merged_pieces

__all__ = ["fit_ratio", "local_normals", "orientation_regions", "split_at_junctions", "absorb_slivers", "SPLIT_FIT_RATIO",
           "MERGE_FIT_RATIO"]

#: Largest angle between a voxel's normal and its region seed's normal (degrees).
MAX_ANGLE_DEG = 12.0
#: Largest distance of a joining voxel from its piece's mean plane, along the seed's normal, in segmented slab
#: thicknesses (a voxel of the slab lies within half of it from its mid-plane; the rest is the margin for a
#: piece grown from a seed off the middle, whose mean plane lags behind). The segmented slab is the platelet
#: thickness widened by the blur: the moment thickness of the thinnest quarter of the regions, between t and
#: ``MAX_SLAB_FACTOR`` t.
PLANE_OFFSET = 0.6
#: Lowest coherence for a voxel to seed or join a region.
MIN_COHERENCE = 0.45
#: A piece is a sheet when its second-largest extent (sqrt(12 × middle covariance eigenvalue)) is at
#: least this many platelet thicknesses; narrower pieces (strips of rim) go to their neighbours.
MIN_SHEET_EXTENT = 1.8
#: The second growth, over the voxels the first left: a platelet barely wider than thick (R ≲ 1.6 t) has a rim
#: about as large as its faces, whose radial gradients hold most of its voxels below ``MIN_COHERENCE``, so the
#: first growth gives it no piece and its voxels go to its neighbours. Over the voxels no piece took, a growth
#: with ``SMALL_COHERENCE`` and ``SMALL_ANGLE_DEG`` (the plane test unchanged) finds it again; of its pieces
#: only whole disks stand (:func:`fit_ratio` ≤ ``SPLIT_FIT_RATIO``, at least ``SMALL_PIECE`` π t³ voxels,
#: as thick as the segmented slab within ``SMALL_THICKNESS``, and showing its faces: at least ``SMALL_EXPOSURE``
#: of the voxels around it background). The strips of rim it also grows are no disk (fit ratio 1.4–25 on the walls
#: of benchmarks/results_roundtrip.md); the disk-like blobs it finds at junctions, or inside a platelet's
#: low-coherence part, are surrounded by solid (0.10–0.26 of their surroundings background, against 0.46–0.53 for
#: the platelets of R 1.4–1.8 µm it found on the same walls).
SMALL_COHERENCE = 0.2
#: Largest angle between a voxel's normal and its seed's in the second growth (degrees).
SMALL_ANGLE_DEG = 20.0
#: Smallest piece of the second growth, in π t³ (a disk of radius t: ~0.45 of it has coherence above 0.2).
SMALL_PIECE = 0.45
#: A second-growth disk's moment thickness lies within this factor of the segmented slab (either way).
SMALL_THICKNESS = 1.35
#: Least fraction of the voxels 6-adjacent to a second-growth disk that are background.
SMALL_EXPOSURE = 0.35
#: Largest angle between the normals of two pieces that may be merged (degrees).
MERGE_ANGLE_DEG = 10.0
#: Benchmark hook (benchmarks/bench_roundtrip.py): False skips the face-plane and in-plane splits of
#: :mod:`tomocompare._stacks` (the junction split as it was before them). Not an option: leave it True.
_SPLIT_STACKS = True


def local_normals(den, mask, *, sigma_vox: float, rho_vox: float, voxel_size_um=(1.0, 1.0, 1.0)):
    """Local sheet normal and coherence at the voxels of ``mask`` (structure tensor of the grey values).

    Parameters
    ----------
    den : float32 ndarray (nz, ny, nx)
        Denoised grey values (the box of the region plus a margin of ≈ 3(σ + ρ) voxels).
    mask : bool ndarray, same shape
        Voxels where the normal is wanted.
    sigma_vox, rho_vox : float
        Gradient and integration scales, voxels.
    voxel_size_um : (z, y, x)
        For anisotropic voxels: gradients are taken in µm⁻¹.

    Returns
    -------
    normals : float32 (N, 3), (z, y, x) components, unit, for the voxels ``np.nonzero(mask)`` in order
    coherence : float32 (N,) in [0, 1]
    """
    from scipy import ndimage as ndi

    den = np.asarray(den, np.float32)
    vs = np.asarray(voxel_size_um, np.float64)
    g = []
    for a in range(3):
        order = [0, 0, 0]
        order[a] = 1
        g.append((ndi.gaussian_filter(den, sigma_vox, order=order, mode="nearest") / vs[a]).astype(np.float32))
    idx = np.nonzero(mask)
    n = idx[0].size
    t = np.empty((n, 3, 3), np.float64)
    for a, b in [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]:
        comp = ndi.gaussian_filter(g[a] * g[b], rho_vox, mode="nearest")[idx]
        t[:, a, b] = comp
        t[:, b, a] = comp
    del g
    w, v = np.linalg.eigh(t)
    coh = (w[:, 2] - w[:, 1]) / np.maximum(w.sum(axis=1), 1e-30)
    return v[:, :, 2].astype(np.float32), np.clip(coh, 0.0, 1.0).astype(np.float32)


@njit(cache=True, nogil=True)
def _grow_kernel(index, shape, vz, vy, vx, normals, coh, order, min_coh, cos_max, max_offset, min_piece, out):
    """Regions of consistent normal and plane over the voxels ``index`` (flat indices into ``shape``).

    ``order``: voxel positions in seeding order. A voxel joins a piece when its normal is within
    ``acos(cos_max)`` of the seed's and its offset along the seed's normal (µm, voxel pitch
    ``vz, vy, vx``) lies within ``max_offset`` of the mean offset of the piece's members so far
    (the piece's mid-plane). ``out`` (len(index),): 0 unassigned, else the piece (1..); pieces
    smaller than ``min_piece`` are given up (their voxels stay 0 and seed no further region).
    Returns the number of pieces.
    """
    nz, ny, nx = shape
    n = index.size
    lookup = np.full(nz * ny * nx, -1, np.int64)  # position of each flat voxel in ``index`` (-1: not in it)
    for p in range(n):
        lookup[index[p]] = p
    tried = np.zeros(n, np.bool_)
    stack = np.empty(n, np.int64)
    members = np.empty(n, np.int64)
    n_pieces = 0
    for s in range(n):
        seed = order[s]
        if out[seed] != 0 or tried[seed] or coh[seed] < min_coh:
            continue
        ref0, ref1, ref2 = normals[seed, 0] * vz, normals[seed, 1] * vy, normals[seed, 2] * vx  # offset per voxel step
        label = n_pieces + 1
        top = 0
        size = 0
        f = index[seed]
        off_sum = (f // (ny * nx)) * ref0 + ((f // nx) % ny) * ref1 + (f % nx) * ref2
        stack[top] = seed
        top += 1
        out[seed] = label
        n_in = 1
        while top > 0:
            top -= 1
            p = stack[top]
            members[size] = p
            size += 1
            f = index[p]
            k = f // (ny * nx)
            j = (f // nx) % ny
            i = f % nx
            for d in range(6):
                kk, jj, ii = k, j, i
                if d == 0:
                    kk -= 1
                elif d == 1:
                    kk += 1
                elif d == 2:
                    jj -= 1
                elif d == 3:
                    jj += 1
                elif d == 4:
                    ii -= 1
                else:
                    ii += 1
                if kk < 0 or jj < 0 or ii < 0 or kk >= nz or jj >= ny or ii >= nx:
                    continue
                q = lookup[(kk * ny + jj) * nx + ii]
                if q < 0 or out[q] != 0 or tried[q] or coh[q] < min_coh:
                    continue
                dot = normals[q, 0] * normals[seed, 0] + normals[q, 1] * normals[seed, 1] + normals[q, 2] * normals[seed, 2]
                if abs(dot) < cos_max:
                    continue
                off = kk * ref0 + jj * ref1 + ii * ref2
                if abs(off - off_sum / n_in) > max_offset:
                    continue
                off_sum += off
                n_in += 1
                out[q] = label
                stack[top] = q
                top += 1
        if size < min_piece:
            for m in range(size):
                out[members[m]] = 0
                tried[members[m]] = True
        else:
            n_pieces += 1
    return n_pieces


def orientation_regions(mask, normals, coherence, *, max_angle_deg=None, min_coherence=None, min_piece=64,
                        voxel_size_um=(1.0, 1.0, 1.0), max_offset_um=np.inf):
    """Pieces of ``mask`` with consistent normals and planes (6-connected growth from coherent seeds).

    Parameters
    ----------
    mask : bool ndarray (nz, ny, nx)
    normals, coherence : from :func:`local_normals` (voxels of ``mask`` in ``np.nonzero`` order)
    max_angle_deg : float, optional
        Largest axial angle between a voxel's normal and its piece's seed normal (default
        ``MAX_ANGLE_DEG``).
    min_coherence : float, optional
        Default ``MIN_COHERENCE``.
    min_piece : int
        Smallest piece kept, voxels.
    voxel_size_um : (z, y, x)
        Voxel pitch, µm (for the plane offsets).
    max_offset_um : float
        Largest distance, µm, along the seed's normal between a joining voxel and the mean plane of
        the piece's members so far (``inf``: normals only). One platelet is a slab: with
        ``PLANE_OFFSET`` × its segmented thickness the growth follows it and does not leak into a
        neighbour at a small angle.

    Returns
    -------
    uint32 ndarray, shape of ``mask``: 0 outside the mask and at voxels of no piece, else 1..n.
    """
    max_angle_deg = MAX_ANGLE_DEG if max_angle_deg is None else max_angle_deg
    min_coherence = MIN_COHERENCE if min_coherence is None else min_coherence
    vs = np.broadcast_to(np.asarray(voxel_size_um, np.float64), (3,))
    index = np.flatnonzero(mask).astype(np.int64)
    out = np.zeros(index.size, np.int64)
    order = np.argsort(-coherence, kind="stable").astype(np.int64)
    _grow_kernel(index, np.array(mask.shape, np.int64), float(vs[0]), float(vs[1]), float(vs[2]),
                 np.ascontiguousarray(normals, np.float32), np.ascontiguousarray(coherence, np.float32), order,
                 float(min_coherence), float(np.cos(np.radians(max_angle_deg))), float(max_offset_um), int(min_piece),
                 out)
    lab = np.zeros(mask.shape, np.uint32)
    lab.flat[index] = out
    return lab


def _merge_pieces(lab, n, vs, thickness_um):
    """Greedy merge of parallel, coplanar pieces whose union is one disk; returns relabelled ``lab``, count.

    A piece that is a whole disk by itself (fit ratio ≤ ``SPLIT_FIT_RATIO``) is merged only with a piece
    that makes it a better one: a whole disk and a part of a tilted neighbour, or two whole disks side
    by side, make a worse disk than the whole one alone.
    """
    cnt, s1, s2 = piece_moments(lab, n, vs)
    parent = np.arange(n + 1)
    while True:
        groups = [g for g in range(1, n + 1) if parent[g] == g]
        if len(groups) < 2:
            break
        c, nrm, thick = disk_axes(cnt[groups], s1[groups], s2[groups], vs)
        _, cov = piece_cov(cnt[groups], s1[groups], s2[groups], vs)
        own = fit_ratio(cnt[groups], cov, float(np.prod(vs)))
        best = None
        for a in range(len(groups)):
            for b in range(a + 1, len(groups)):
                ga, gb = groups[a], groups[b]
                ratio = coplanar_union_ratio(cnt, s1, s2, ga, gb, vs, thickness_um, max_angle_deg=MERGE_ANGLE_DEG,
                                             axes=(c[[a, b]], nrm[[a, b]], thick[[a, b]]))
                whole = min(own[a], own[b])
                if ratio is not None and ratio <= MERGE_FIT_RATIO and (whole > SPLIT_FIT_RATIO or ratio < whole) and (
                        best is None or ratio < best[0]):
                    best = (ratio, ga, gb)
        if best is None:
            break
        _, ga, gb = best
        parent[gb] = ga
        cnt[ga] += cnt[gb]
        s1[ga] += s1[gb]
        s2[ga] += s2[gb]
    root = parent.copy()
    for g in range(n + 1):
        r = g
        while root[r] != r:
            r = root[r]
        root[g] = r
    keep = np.unique(root[1:])
    lut = np.zeros(n + 1, np.uint32)
    lut[keep] = np.arange(1, keep.size + 1, dtype=np.uint32)
    return lut[root][lab], int(keep.size)


def split_region(den_box, region, *, voxel_size_um, thickness_um, min_piece, solid=None, slab_um=None):
    """Split one region (bool mask in its box) at junctions; returns uint32 pieces (0 outside) and their count.

    ``den_box`` is the denoised grey values of the box with the same margin on every side as
    ``region`` (the region is False in the margin); ``solid`` (optional, same box) every solid
    voxel, other regions included; ``slab_um`` the segmented slab thickness (µm; default
    ``thickness_um``) that sets the plane test of the growth (``PLANE_OFFSET``).
    """
    vs = np.asarray(voxel_size_um, np.float64)
    h = float(vs.min())
    t_vox = thickness_um / h
    sigma = max(0.7, 0.2 * t_vox)
    rho = max(1.0, 0.4 * t_vox)
    normals, coh = local_normals(den_box, region, sigma_vox=sigma, rho_vox=rho, voxel_size_um=vs)
    solid = region if solid is None else (solid | region)
    pieces = _orientation_pieces(region, normals, coh, vs, thickness_um, min_piece, slab_um, solid)
    if pieces is None:
        pieces = region.astype(np.uint32)
    if _SPLIT_STACKS:
        pieces, n = split_merged_pieces(pieces, region, normals, coh, voxel_size_um=vs, thickness_um=thickness_um,
                                        min_piece=min_piece, solid=solid)
    else:
        n = int(pieces.max())
    if n < 2:
        return None, 1
    pieces, n = _merge_pieces(pieces, n, vs, thickness_um)
    pieces, n = reclaim_fragments(pieces, region, n, vs, min_piece, slab_um or thickness_um,
                                  max_angle_deg=MERGE_ANGLE_DEG)
    pieces, n = dissolve_fragments(pieces, region, n, vs, min_piece)
    if n < 2:
        return None, 1
    return pieces, n


def _orientation_pieces(region, normals, coh, vs, thickness_um, min_piece, slab_um, solid):
    """Pieces of consistent normal that are sheets, every voxel of ``region`` given to one; None: fewer than 2."""
    from scipy import ndimage as ndi

    slab = slab_um or thickness_um
    pieces = orientation_regions(region, normals, coh, min_piece=min_piece, voxel_size_um=vs,
                                 max_offset_um=PLANE_OFFSET * slab)
    n = int(pieces.max())
    # pieces that are no sheet (a strip of rim: one in-plane extent about the thickness) are given up
    cnt, s1, s2 = piece_moments(pieces, n, vs)
    _, cov = piece_cov(cnt, s1, s2, vs)
    w = np.maximum(np.linalg.eigvalsh(cov), 0.0)
    sheet = np.sqrt(12.0 * w[:, 1]) >= MIN_SHEET_EXTENT * thickness_um
    sheet[0] = False
    n_sheet = int(sheet.sum())
    if n_sheet < 1:
        return None
    lut = np.zeros(n + 1, np.uint32)
    lut[sheet] = np.arange(1, n_sheet + 1, dtype=np.uint32)
    pieces = lut[pieces]
    small, n_small = _small_disks(pieces, region, solid, normals, coh, vs, thickness_um, slab)
    if n_sheet + n_small < 2:
        return None
    if n_small:
        pieces[small > 0] = small[small > 0] + np.uint32(n_sheet)
    # voxels of no piece → the nearest piece
    miss = region & (pieces == 0)
    if miss.any():
        _, near = ndi.distance_transform_edt(pieces == 0, sampling=vs, return_indices=True)
        pieces[miss] = pieces[tuple(a[miss] for a in near)]
    return pieces


def _small_disks(sheets, region, solid, normals, coh, vs, thickness_um, slab_um):
    """Whole disks among the voxels of ``region`` that no sheet took (the second growth: ``SMALL_COHERENCE``).

    ``sheets``: the first growth's pieces (0: no piece); ``solid``: every solid voxel of the box, other regions
    included; ``normals``, ``coh``: of the voxels of ``region`` in ``np.nonzero`` order, as
    :func:`local_normals` gives them. Returns (uint32 pieces 1..k, 0 elsewhere; k).
    """
    from scipy import ndimage as ndi

    left = region & (sheets == 0)
    if not left.any():
        return None, 0
    at = np.searchsorted(np.flatnonzero(region), np.flatnonzero(left))
    h3 = float(np.prod(vs))
    grown = orientation_regions(left, normals[at], coh[at], max_angle_deg=SMALL_ANGLE_DEG,
                                min_coherence=SMALL_COHERENCE,
                                min_piece=int(SMALL_PIECE * np.pi * thickness_um**3 / h3), voxel_size_um=vs,
                                max_offset_um=PLANE_OFFSET * slab_um)
    n = int(grown.max())
    if n == 0:
        return None, 0
    _, thick, ratio = thick_and_ratio(grown, n, vs)
    disk = (ratio <= SPLIT_FIT_RATIO) & (thick * SMALL_THICKNESS >= slab_um) & (thick <= SMALL_THICKNESS * slab_um)
    disk[0] = False
    objects = ndi.find_objects(grown)
    for q in np.nonzero(disk)[0]:  # a platelet shows its faces: about a third of what surrounds it is background
        sl = tuple(slice(max(d.start - 1, 0), d.stop + 1) for d in objects[q - 1])
        piece = grown[sl] == q
        ring = ndi.binary_dilation(piece) & ~piece
        disk[q] = np.count_nonzero(ring & ~solid[sl]) >= SMALL_EXPOSURE * np.count_nonzero(ring)
    k = int(disk.sum())
    if k == 0:
        return None, 0
    lut = np.zeros(n + 1, np.uint32)
    lut[disk] = np.arange(1, k + 1, dtype=np.uint32)
    return lut[grown], k


def split_at_junctions(labels, den, acc, *, voxel_size_um, thickness_um, min_size, margin_vox=None, log=None):
    """Split every region of ``labels`` whose equivalent cylinder exceeds its voxels (in place).

    Parameters
    ----------
    labels : uint32 array-like (nz, ny, nx)
        Labels 1..n (numpy or memmap), modified in place; new pieces get labels n+1, n+2, ...
    den : float32 array-like, same shape
        Denoised grey values.
    acc : tomocompare._regions.MomentAccumulator
        Moments of ``labels``.
    voxel_size_um : (z, y, x)
    thickness_um : float
        Platelet thickness (sets the tensor scales and the merge tolerance).
    min_size : int
        Smallest piece, voxels (at least a disk of radius and thickness ``thickness_um``).

    Returns
    -------
    (int, dict)
        The new number of labels, and counts ``n_split_candidates``, ``n_split``, ``n_new_pieces``,
        ``n_slivers_absorbed``, and ``slab_thickness_um`` (the segmented slab of the plane test).
    """
    vs = np.asarray(voxel_size_um, np.float64)
    n = acc.n
    min_piece = smallest_piece_voxels(min_size, thickness_um, vs)
    n_absorbed = absorb_slivers(labels, acc, max_voxels=min_piece, voxel_size_um=vs,
                                min_extent_um=MIN_SHEET_EXTENT * thickness_um)
    slab = typical_thickness(acc, vs, min_size)  # the segmented slab: t widened by the blur
    slab = float(np.clip(slab if slab else thickness_um, thickness_um, MAX_SLAB_FACTOR * thickness_um))
    ids = np.nonzero(acc.count >= 2 * min_size)[0]
    ids = ids[ids > 0]
    info = {"n_split_candidates": 0, "n_split": 0, "n_new_pieces": 0, "n_slivers_absorbed": n_absorbed,
            "slab_thickness_um": slab}
    if ids.size == 0:
        return n, info
    cov = acc.covariance_um2(vs)[ids]
    ratio = fit_ratio(acc.count[ids], cov, float(np.prod(vs)))
    thick = np.sqrt(12.0 * np.maximum(np.linalg.eigvalsh(cov)[:, 0], 0.0))
    cand = ids[(ratio > SPLIT_FIT_RATIO) | (thick > SPLIT_THICKNESS * thickness_um)]
    info["n_split_candidates"] = int(cand.size)
    t_vox = thickness_um / float(vs.min())
    margin = int(np.ceil(3 * (max(0.7, 0.2 * t_vox) + max(1.0, 0.4 * t_vox)))) + 1 if margin_vox is None else margin_vox
    shape = np.asarray(labels.shape)
    next_id = n + 1
    for lab_id in cand:
        lo = acc.bbmin[lab_id]
        hi = acc.bbmax[lab_id] + 1
        olo = np.maximum(lo - margin, 0)
        ohi = np.minimum(hi + margin, shape)
        box = tuple(slice(a, b) for a, b in zip(olo, ohi))
        lab_box = np.asarray(labels[box])
        region = lab_box == lab_id
        pieces, k = split_region(np.asarray(den[box]), region, voxel_size_um=vs, thickness_um=thickness_um,
                                 min_piece=min_piece, solid=lab_box > 0, slab_um=slab)
        if pieces is None:
            continue
        # the largest piece keeps the label, the others get new ones
        sizes = np.bincount(pieces[region], minlength=k + 1)
        big = int(np.argmax(sizes[1:])) + 1
        lut = np.zeros(k + 1, np.int64)
        others = [p for p in range(1, k + 1) if p != big]
        lut[big] = lab_id
        lut[others] = next_id + np.arange(len(others))
        next_id += len(others)
        out = lab_box.copy()
        out[region] = lut[pieces[region]].astype(out.dtype)
        labels[box] = out
        info["n_split"] += 1
        info["n_new_pieces"] += len(others)
    return next_id - 1, info
