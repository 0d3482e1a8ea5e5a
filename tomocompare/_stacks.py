"""Splitting platelets stacked face to face with no gap: the planes of their visible faces.

Platelets that lie on one another at small angles (0–25°) with no gap between them show no
grey-value dip and too small a jump of the sheet normal for :mod:`tomocompare._junctions`
(which joins normals within 9°). What is left to see is their geometry: each platelet is a
slab of known thickness ``t`` and at least part of each of its faces is exposed — the top
of the stack, the bottom, the overhangs. A region thicker than one platelet is split by:

1. **Face planes**: the region's surface voxels (6-neighbour outside it) with their local
   sheet normals (the structure tensor that :func:`tomocompare._junctions.local_normals`
   already computed) are clustered greedily into planes — seeds in order of decreasing
   coherence; a surface voxel joins when its normal is within ``FACE_ANGLE_DEG`` of the plane's
   and it lies within ``FACE_OFFSET`` t of it; the plane is refitted to its members (PCA) twice.
   A plane is kept when its area is at least ``MIN_FACE_AREA`` t² and it is a sheet (second
   in-plane extent ≥ ``MIN_FACE_EXTENT`` t): strips of rim (curved, one thickness wide) are not.
2. **Seeds**: from every point of a face plane, a column ``SEED_DEPTH`` t deep is marched into
   the solid along the face's inward normal (stopping where it leaves the region). Faces of one
   platelet are joined: parts of one plane with the same inward side, and two opposite faces
   between 0.5 t and ``ONE_SLAB`` t apart (the outer faces of two stacked platelets are 2 t apart,
   the two sides of a contact plane none); every other face gives a platelet of its own. Voxels
   seeded by two platelets are left to step 3.
3. **Growth**: the seeds' 6-connected pieces larger than a few voxels are kept; every other voxel
   of the region goes to the nearest piece (Euclidean), so the cut falls half way between the
   seeded depths — at the contact for two stacked platelets.

The pieces then go through the same merge of coplanar pieces as the junction split.
Cost: one pass over the region's surface per plane tried (numpy), a ``SEED_DEPTH`` t march per
surface point, one distance transform of the piece's box; no extra filtering (the normals are the
junction split's). Measured (benchmarks/results_roundtrip.md, half-scale study walls at 0.25 µm,
2M voxels): segment 1.5 / 2.5 s against 1.1 / 1.8 s without it, recall 0.91 / 0.97 against 0.69 / 0.76.

A region of k platelets stacked exactly parallel with no visible face of a middle one gives
k − 1 pieces; platelets side by side in one layer are split in their plane by :func:`split_layer`.
"""

from __future__ import annotations

import numpy as np

from ._pieces import SPLIT_FIT_RATIO, SPLIT_THICKNESS, fill_from_nearest, keep_pieces, thick_and_ratio

__all__ = ["face_planes", "split_stack", "split_layer", "split_merged_pieces", "FACE_ANGLE_DEG", "FACE_OFFSET", "SEED_DEPTH"]

#: Largest angle between a surface voxel's normal and its face plane's (degrees).
FACE_ANGLE_DEG = 4.0
#: Largest distance of a surface voxel from its face plane, in platelet thicknesses (at least 0.75 voxel).
FACE_OFFSET = 0.3
#: Smallest face kept, in t² (a platelet of radius 2 t shows ≥ this much of one face).
MIN_FACE_AREA = 3.0
#: Smallest second in-plane extent of a face (sqrt(12 × middle covariance eigenvalue)), in t.
MIN_FACE_EXTENT = 1.5
#: Depth of the seed columns marched in from each face, in t (< 1: a column never reaches the next platelet).
SEED_DEPTH = 0.7
#: Two opposite faces (normals within 2 × FACE_ANGLE_DEG) at most this many t apart are one platelet.
ONE_SLAB = 1.7
#: Lowest coherence of a face seed; members need half of it.
SEED_COHERENCE = 0.6


def _extent(points):
    """sqrt(12 λ) of the covariance eigenvalues of ``points`` (ascending), and the eigenvectors."""
    c = points - points.mean(axis=0)
    w, v = np.linalg.eigh(c.T @ c / max(len(points), 1))
    return np.sqrt(12.0 * np.maximum(w, 0.0)), v


def face_planes(points_um, normals, coherence, *, thickness_um, h_um):
    """Planar faces among surface points: list of (unit normal, offset µm, member indices).

    Parameters
    ----------
    points_um : float (M, 3)
        Surface voxel centres, µm (any origin).
    normals, coherence : float (M, 3), (M,)
        Local sheet normal (axial) and coherence at each point.
    thickness_um, h_um : float
        Platelet thickness and (smallest) voxel edge, µm.
    """
    p = np.asarray(points_um, np.float64)
    nn = np.asarray(normals, np.float64)
    coh = np.asarray(coherence, np.float64)
    cos_max = np.cos(np.radians(FACE_ANGLE_DEG))
    tol = max(FACE_OFFSET * thickness_um, 0.75 * h_um)
    free = coh >= 0.5 * SEED_COHERENCE
    seedable = free & (coh >= SEED_COHERENCE)
    min_count = MIN_FACE_AREA * thickness_um**2 / h_um**2  # a face of that area holds at least as many
    planes = []
    for s in np.argsort(-coh, kind="stable"):
        if not seedable[s]:
            continue
        n = nn[s].copy()
        d = float(p[s] @ n)
        sel = None
        for _ in range(3):
            cand = free & (np.abs(nn @ n) >= cos_max) & (np.abs(p @ n - d) <= tol)
            if cand.sum() < min_count:
                seedable[cand] = False  # too few to be a face: nor is any plane seeded among them
                break
            sel = cand
            ext, v = _extent(p[sel])
            m = v[:, 0] if v[:, 0] @ n >= 0 else -v[:, 0]
            if m @ n < cos_max:  # the members do not lie in a plane of this normal (a curved rim)
                break
            n = m
            d = float(np.mean(p[sel] @ n))
        seedable[s] = False
        if sel is None:
            continue
        seedable[sel] = False
        area = sel.sum() * h_um**2 / max(float(np.abs(n).sum()), 1.0)
        ext, _ = _extent(p[sel])
        if area < MIN_FACE_AREA * thickness_um**2 or ext[1] < MIN_FACE_EXTENT * thickness_um:
            continue
        free[sel] = False
        planes.append((n, d, np.nonzero(sel)[0]))
    return planes


def split_stack(region, normals, coherence, *, voxel_size_um, thickness_um, min_piece, solid=None):
    """Split one region (bool mask in its box) into the platelets its faces show.

    ``normals``, ``coherence``: at the voxels ``np.nonzero(region)``, in that order
    (:func:`tomocompare._junctions.local_normals`). ``solid`` (bool, same box; default
    ``region``): every solid voxel; only surface voxels next to background are faces (not those
    against another region). Returns (uint32 pieces, 0 outside the region; count), or (None, 1)
    when the faces show one platelet only.
    """
    from scipy import ndimage as ndi

    vs = np.asarray(voxel_size_um, np.float64)
    h = float(vs.min())
    t = float(thickness_um)
    surf = region & ~ndi.binary_erosion(region if solid is None else solid, border_value=0)
    flat_r = np.flatnonzero(region)
    flat_s = np.flatnonzero(surf)
    pos = np.searchsorted(flat_r, flat_s)
    idx = np.stack(np.unravel_index(flat_s, region.shape), axis=1)
    pts = idx * vs
    planes = face_planes(pts, normals[pos], coherence[pos], thickness_um=t, h_um=h)
    if len(planes) < 2:
        return None, 1
    shape = np.asarray(region.shape)
    depths = np.arange(0.0, SEED_DEPTH * t + 1e-9, 0.5 * h)
    # inward side of each member (a plane may hold the two sides of a contact plane: the underside of an
    # overhang and the top of the platelet below it); each side with enough area is a face
    faces = []
    min_count = MIN_FACE_AREA * t**2 / h**2
    for n, _, mem in planes:
        base = idx[mem]
        ins = []
        for sgn in (1.0, -1.0):
            q = np.clip(np.rint(base + sgn * n * 0.5 * t / vs).astype(np.int64), 0, shape - 1)
            ins.append(region[tuple(q.T)])
        for side, n_in in ((ins[0] & ~ins[1], n), (ins[1] & ~ins[0], -n)):
            if side.sum() >= min_count:
                m = mem[side]
                faces.append((n_in, m))
    if len(faces) < 2:
        return None, 1
    # faces of one platelet: two parts of one face plane (same inward normal, offsets within t / 2), or its
    # two faces (opposite inward normals, the second between 0.5 t and ONE_SLAB t inward of the first:
    # the outer faces of two stacked platelets are 2 t apart, the two sides of a contact plane 0)
    root = list(range(len(faces)))

    def find(a):
        while root[a] != a:
            a = root[a]
        return a

    cos_same = np.cos(np.radians(2 * FACE_ANGLE_DEG))
    for a in range(len(faces)):
        for b in range(a):
            na, ma = faces[a]
            nb, mb = faces[b]
            c = float(na @ nb)
            if abs(c) < cos_same:
                continue
            depth = float(np.mean(pts[mb] @ na) - np.mean(pts[ma] @ na))
            if (c > 0 and abs(depth) <= 0.5 * t) or (c < 0 and 0.5 * t < depth + h <= ONE_SLAB * t):
                root[find(a)] = find(b)
    owner = [find(a) for a in range(len(faces))]
    # seeds: columns marched in from each face
    seed = np.zeros(region.shape, np.int32)
    clash = np.zeros(region.shape, bool)
    for f, (n_in, mem) in enumerate(faces):
        col = idx[mem][:, None, :] + depths[None, :, None] * (n_in / vs)[None, None, :]
        q = np.clip(np.rint(col).astype(np.int64), 0, shape - 1)
        inside = region[q[..., 0], q[..., 1], q[..., 2]]
        inside = np.cumprod(inside, axis=1).astype(bool)
        q = q[inside]
        lab = owner[f] + 1
        cur = seed[tuple(q.T)]
        clash[tuple(q[(cur > 0) & (cur != lab)].T)] = True
        seed[tuple(q.T)] = lab
    seed[clash] = 0
    pieces = np.zeros(region.shape, np.uint32)
    n_p = 0
    small = max(8, int(min_piece) // 8)
    for lab in np.unique(seed[seed > 0]):
        comp, k = ndi.label(seed == lab)
        sizes = np.bincount(comp.ravel(), minlength=k + 1)
        keep = np.nonzero(sizes >= small)[0]
        keep = keep[keep > 0]
        lut = np.zeros(k + 1, np.uint32)
        lut[keep] = n_p + 1 + np.arange(keep.size, dtype=np.uint32)
        m = comp > 0
        pieces[m] = lut[comp[m]]
        n_p += int(keep.size)
    for _ in range(2):  # grow; pieces that stay below the smallest platelet are given to their neighbours
        if n_p < 2:
            return None, 1
        fill_from_nearest(pieces, region, vs)
        pieces[~region] = 0
        sizes = np.bincount(pieces.ravel(), minlength=n_p + 1)
        keep = sizes >= min_piece
        keep[0] = False
        if keep[1:].all():
            break
        lut = np.zeros(n_p + 1, np.uint32)
        lut[keep] = np.arange(1, int(keep.sum()) + 1, dtype=np.uint32)
        pieces = lut[pieces]
        n_p = int(keep.sum())
    return (pieces, n_p) if n_p >= 2 else (None, 1)


def split_layer(region, *, voxel_size_um, thickness_um, min_piece):
    """Split one layer of platelets lying side by side (rim on rim, overlapping rims) in its plane.

    The region (bool mask in its box, one platelet thick) is projected onto its plane (the two
    largest axes of its covariance) at the voxel pitch; the projection's distance map has one
    maximum per disk, and a neck between two disks. Seeds: maxima at least ``1.5 t`` apart and
    ``t`` deep (scikit-image ``peak_local_max``); the plane is divided by a watershed of the
    negated distance map; each voxel takes the label of its pixel. Returns (uint32 pieces, count)
    or (None, 1) when the projection shows one disk.
    """
    from scipy import ndimage as ndi
    from skimage.feature import peak_local_max
    from skimage.segmentation import watershed

    vs = np.asarray(voxel_size_um, np.float64)
    h = float(vs.min())
    t = float(thickness_um)
    idx = np.nonzero(region)
    p = np.stack(idx, axis=1) * vs
    _, v = _extent(p)
    uv = (p - p.mean(axis=0)) @ v[:, 1:]
    pix = np.floor((uv - uv.min(axis=0)) / h).astype(np.int64)
    img = np.zeros(tuple(pix.max(axis=0) + 3), bool)
    img[pix[:, 0] + 1, pix[:, 1] + 1] = True
    img = ndi.binary_fill_holes(ndi.binary_closing(img, iterations=1) | img)
    dist = ndi.distance_transform_edt(img) * h
    peaks = peak_local_max(dist, min_distance=max(2, int(round(1.5 * t / h))), threshold_abs=t,
                           exclude_border=False)
    if len(peaks) < 2:
        return None, 1
    markers = np.zeros(img.shape, np.int32)
    markers[tuple(peaks.T)] = np.arange(1, len(peaks) + 1)
    lab2 = watershed(-dist, markers, mask=img)
    pieces = np.zeros(region.shape, np.uint32)
    pieces[idx] = lab2[pix[:, 0] + 1, pix[:, 1] + 1]
    sizes = np.bincount(pieces[idx], minlength=len(peaks) + 1)
    keep = sizes >= min_piece
    keep[0] = False
    if keep.sum() < 2:
        return None, 1
    if not keep[1:].all():  # pieces below the smallest platelet go to the nearest kept one
        return keep_pieces(pieces, keep, region, vs)
    return pieces, int(keep.sum())


def split_merged_pieces(pieces, region, normals, coh, *, voxel_size_um, thickness_um, min_piece, solid):
    """Split the pieces of one region that are no single platelet; returns (uint32 pieces, count).

    Pieces thicker than ``SPLIT_THICKNESS`` platelets, or whose cylinder exceeds their voxels by
    ``SPLIT_FIT_RATIO``, are split at their faces (:func:`split_stack`); what the faces show as
    one platelet and is still no disk is split in its plane (:func:`split_layer`). ``pieces``
    (uint32, 0 outside ``region``) come with ``normals``, ``coh`` at ``np.nonzero(region)``;
    ``solid``: every solid voxel of the box. New pieces are numbered after the existing ones.
    """
    from scipy import ndimage as ndi

    vs = np.asarray(voxel_size_um, np.float64)
    n = int(pieces.max())
    cnt, thick, ratio = thick_and_ratio(pieces, n, vs)
    in_region = pieces[region]
    out = pieces.copy()
    n_out = n
    shape = np.asarray(pieces.shape)
    t_max = SPLIT_THICKNESS * thickness_um
    for p, sl in enumerate(ndi.find_objects(pieces), start=1):
        if sl is None or cnt[p] < 2 * min_piece or not (thick[p] > t_max or ratio[p] > SPLIT_FIT_RATIO):
            continue
        # the piece's box with one voxel of margin (C order within it is the order within ``region``)
        box = tuple(slice(max(a.start - 1, 0), min(a.stop + 1, int(m))) for a, m in zip(sl, shape))
        mask = pieces[box] == p
        here = in_region == p
        sub, k = split_stack(mask, normals[here], coh[here], voxel_size_um=vs, thickness_um=thickness_um,
                             min_piece=min_piece, solid=solid[box])
        if sub is None:
            sub, k = mask.astype(np.uint32), 1
        # layers side by side: the pieces that are still no disk (what the faces show as one platelet)
        c2, _, r2 = thick_and_ratio(sub, k, vs)
        for q in range(1, k + 1):
            if c2[q] < 2 * min_piece or r2[q] <= SPLIT_FIT_RATIO:
                continue
            part = sub == q
            lay, m = split_layer(part, voxel_size_um=vs, thickness_um=thickness_um, min_piece=min_piece)
            if lay is not None:
                sub[part] = np.where(lay[part] == 1, q, lay[part] - 1 + k).astype(sub.dtype)
                k += m - 1
        if k < 2:
            continue
        o = out[box]
        o[mask] = np.where(sub[mask] == 1, p, sub[mask] - 1 + n_out).astype(o.dtype)
        n_out += k - 1
    return out, n_out
