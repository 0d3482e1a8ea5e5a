"""Regions as solids: their moments, the fit ratio of their equivalent cylinder, slivers and fragments.

Shared by the junction split (:mod:`tomocompare._junctions`) and the stack split
(:mod:`tomocompare._stacks`): moments of the pieces of one region's box (``np.bincount``, one
pass), the fit ratio that says whether a solid is one disk, and the clean-up of what cuts leave
behind — slivers against a larger region, small fragments that are no disk.
"""

from __future__ import annotations

import numpy as np

from analysis import njit

__all__ = ["fit_ratio", "piece_moments", "piece_cov", "thick_and_ratio", "dissolve_fragments", "reclaim_fragments",
           "absorb_slivers", "keep_pieces", "fill_from_nearest", "typical_thickness", "disk_axes", "coplanar_union_ratio", "touching_pairs",
           "merge_fragments", "smallest_piece_voxels",
           "SPLIT_FIT_RATIO", "SPLIT_THICKNESS", "MERGE_FIT_RATIO", "MAX_SLAB_FACTOR", "LAYER_OFFSET"]

#: Regions whose equivalent cylinder exceeds their voxel volume by this factor are split.
SPLIT_FIT_RATIO = 1.12
#: ... and so are regions thicker than this many platelet thicknesses (stacks at small angles).
SPLIT_THICKNESS = 1.4
#: The thickest a segmented slab of one platelet is, in platelet thicknesses (the blur widens it; two platelets
#: face to face make one of 2 t or more).
MAX_SLAB_FACTOR = 1.5
#: Two layers of one platelet have their centres at most this many platelet thicknesses apart (half of one, and
#: the scatter of the layers' own normals and thicknesses; two platelets face to face: one).
LAYER_OFFSET = 0.75
#: Three or more parts of one platelet, none of them a disk, no two of them one (a platelet crossed by several
#: others), are merged when all of them are more compact than two equal whole disks lying rim to rim (1.5: what
#: two distinct platelets side by side give at the least) — :func:`merge_fragments`, second pass.
PARTS_FIT_RATIO = 1.5
#: Pieces are merged only when their union's equivalent cylinder is within this factor of its voxels
#: (two halves of a disk of radius R crossed by a platelet of thickness t: ≈ 1 / (1 − 2t/(πR))).
MERGE_FIT_RATIO = 1.3


def smallest_piece_voxels(min_size, thickness_um, voxel_size_um) -> int:
    """Smallest piece of a platelet that may stand as a region, voxels: a disk of radius and thickness
    ``thickness_um`` (a platelet is wider than it is thick), and at least ``min_size``."""
    return max(int(min_size), int(np.pi * thickness_um**3 / float(np.prod(np.asarray(voxel_size_um, float)))))


def fit_ratio(count, cov_um2, voxel_volume_um3):
    """Equivalent-cylinder volume over voxel volume, per region.

    Parameters
    ----------
    count : int array (n,)
        Voxels per region.
    cov_um2 : float array (n, 3, 3)
        Covariance of each region's solid, µm² (:meth:`MomentAccumulator.covariance_um2`).
    voxel_volume_um3 : float

    Returns
    -------
    ndarray (n,)
        ``π R² t / V`` with ``t = sqrt(12 c_min)``, ``R = 2 sqrt(mean of the other two)``: 1 for a
        solid cylinder of any size, > 1 for solids that are not one disk (an L, T, X of disks).
    """
    w = np.maximum(np.linalg.eigvalsh(cov_um2), 0.0)
    t = np.sqrt(12.0 * w[:, 0])
    r2 = 4.0 * 0.5 * (w[:, 1] + w[:, 2])
    vol = np.maximum(np.asarray(count, np.float64), 1.0) * float(voxel_volume_um3)
    return np.pi * r2 * t / vol


def piece_moments(lab, n, vs):
    """count (n+1,), centroid µm (n+1, 3), second-moment sums µm² (n+1, 3, 3) about the origin."""
    idx = np.nonzero(lab)
    l = lab[idx]
    p = np.stack(idx, axis=1).astype(np.float64) * np.asarray(vs)
    cnt = np.bincount(l, minlength=n + 1).astype(np.float64)
    s1 = np.stack([np.bincount(l, p[:, a], minlength=n + 1) for a in range(3)], axis=1)
    s2 = np.zeros((n + 1, 3, 3))
    for a in range(3):
        for b in range(a, 3):
            s2[:, a, b] = s2[:, b, a] = np.bincount(l, p[:, a] * p[:, b], minlength=n + 1)
    return cnt, s1, s2


def piece_cov(cnt, s1, s2, vs):
    """Centroids µm (n+1, 3) and covariances µm² (n+1, 3, 3) from :func:`piece_moments` (voxel extent included)."""
    m = np.maximum(cnt, 1.0)
    c = s1 / m[..., None]
    cov = s2 / m[..., None, None] - c[..., :, None] * c[..., None, :]
    cov = cov + np.diag(np.asarray(vs, np.float64) ** 2 / 12.0)
    return c, cov


def thick_and_ratio(pieces, n, vs):
    """Voxel counts, moment thickness ``sqrt(12 λ_min)`` (µm) and :func:`fit_ratio` of pieces 1..n (index 0 unused)."""
    cnt, s1, s2 = piece_moments(pieces, n, vs)
    _, cov = piece_cov(cnt, s1, s2, vs)
    thick = np.sqrt(12.0 * np.maximum(np.linalg.eigvalsh(cov)[:, 0], 0.0))
    return cnt, thick, fit_ratio(cnt, cov, float(np.prod(vs)))


def dissolve_fragments(pieces, region, n, vs, min_piece):
    """Pieces below 4 × ``min_piece`` that are no disk (fit ratio > ``MERGE_FIT_RATIO``) go to the nearest piece."""
    if n < 2:
        return pieces, n
    cnt, s1, s2 = piece_moments(pieces, n, vs)
    _, cov = piece_cov(cnt, s1, s2, vs)
    ratio = fit_ratio(cnt, cov, float(np.prod(vs)))
    keep = ~((cnt < 4 * min_piece) & (ratio > MERGE_FIT_RATIO))
    keep[0] = False
    if keep[1:].all() or not keep.any():
        return pieces, n
    return keep_pieces(pieces, keep, region, vs)


def _fragment_groups(pieces, frags, cnt, s1, s2, vs, slab_um, max_angle_deg):
    """Fragments that touch (6-neighbours) and are parallel and coplanar (:func:`coplanar_union_ratio`), joined
    into groups: a list of label arrays, the smallest group first, every fragment in one."""
    keys = _touching_block(np.ascontiguousarray(pieces))
    is_frag = np.zeros(cnt.size, bool)
    is_frag[frags] = True
    root = np.arange(cnt.size)
    for a, b in zip(keys >> 32, keys & 0xFFFFFFFF):
        if is_frag[a] and is_frag[b] and coplanar_union_ratio(cnt, s1, s2, int(a), int(b), vs, slab_um,
                                                               max_angle_deg=max_angle_deg) is not None:
            root[_find(root, int(a))] = _find(root, int(b))
    groups = {}
    for f in frags:
        groups.setdefault(_find(root, int(f)), []).append(int(f))
    out = [np.array(g, np.int64) for g in groups.values()]
    return sorted(out, key=lambda g: float(cnt[g].sum()))


def reclaim_fragments(pieces, region, n, vs, min_piece, slab_um, *, max_angle_deg):
    """Fragments take back the voxels of their neighbours that lie on their own plane; returns (pieces, count).

    The growth of a large piece runs on into a small platelet tilted by less than its angle bound near
    their contact, and leaves the rest of the small one a fragment (a piece below 4 × ``min_piece``
    that is no disk, fit ratio > ``MERGE_FIT_RATIO``) that :func:`dissolve_fragments` would give to
    the large piece. A platelet between two others of a stack, offset by less than a thickness from each,
    loses its voxels to both growths and is left in pieces that are no disk even together: pieces that are no
    disk, touch and are coplanar are one group here, of any size (alone, a fragment). Before the dissolve,
    each group takes the voxels of other pieces that lie in its own
    slab (within ``0.5 slab_um`` of its mid-plane, within twice its in-plane radius of its centre) and
    nearer its plane than their own piece's by at least a quarter slab, and that connect to it
    (6-connected). A group takes nothing from a piece it may be one disk with
    (:func:`coplanar_union_ratio` with ``max_angle_deg``: parts of one platelet are left to the merge);
    the voxels move, and the group becomes one piece, only when the group and what it takes are a disk
    (fit ratio ≤ ``MERGE_FIT_RATIO``: no fragment any more) at least 0.6 slab thick (not a face layer of a
    neighbour); else nothing moves and the fragments are dissolved as before. Pieces left empty are
    dropped (the count shrinks). Cost: one labelling of the group's box per group that takes voxels.
    """
    from scipy import ndimage as ndi

    if n < 2:
        return pieces, n
    cnt, s1, s2 = piece_moments(pieces, n, vs)
    c, cov = piece_cov(cnt, s1, s2, vs)
    nrm = np.linalg.eigh(cov)[1][..., :, 0]
    ratio = fit_ratio(cnt, cov, float(np.prod(vs)))
    frags = np.nonzero((cnt >= 1) & (ratio > MERGE_FIT_RATIO))[0]
    frags = frags[frags > 0]
    if frags.size == 0:
        return pieces, n
    groups = [g for g in _fragment_groups(pieces, frags, cnt, s1, s2, vs, slab_um, max_angle_deg)
              if len(g) > 1 or cnt[g[0]] < 4 * min_piece]
    vs = np.asarray(vs, np.float64)
    idx = np.nonzero(region)
    p_um = np.stack(idx, axis=1) * vs
    lab = pieces[idx]
    half = 0.5 * float(slab_um)
    merged = False
    for group in groups:
        # the group's moments as one more row (index n + 1), so that the coplanar test sees it as one piece
        g_cnt = np.append(cnt, cnt[group].sum())
        g_s1 = np.concatenate([s1, s1[group].sum(axis=0)[None]])
        g_s2 = np.concatenate([s2, s2[group].sum(axis=0)[None]])
        gc, gcov = piece_cov(g_cnt[-1:], g_s1[-1:], g_s2[-1:], vs)
        gw, gv = np.linalg.eigh(gcov[0])
        g_c, g_n = gc[0], gv[:, 0]
        reach = 2.0 * 2.0 * np.sqrt(max(gw[2], 0.0))  # twice the radius of a disk with this extent
        mine = np.isin(lab, group)
        # the voxels within reach: a run of the list (C order, z first), then the box
        z0, z1 = np.searchsorted(idx[0], [(g_c[0] - reach) / vs[0] - 1, (g_c[0] + reach) / vs[0] + 1])
        near = np.zeros(lab.size, bool)
        near[z0:z1] = np.all(np.abs(p_um[z0:z1] - g_c) <= reach, axis=1)
        near &= ~mine & (lab > 0)
        if not near.any():
            continue
        dn = p_um[near] - g_c
        own = np.abs(dn @ g_n)
        inplane = np.linalg.norm(dn - np.outer(dn @ g_n, g_n), axis=1)
        other = lab[near]
        tilted = np.zeros(n + 1, bool)
        for b in np.unique(other):
            tilted[b] = coplanar_union_ratio(g_cnt, g_s1, g_s2, n + 1, int(b), vs, slab_um,
                                             max_angle_deg=max_angle_deg) is None
        allowed = tilted[other]
        theirs = np.abs(np.einsum("ij,ij->i", p_um[near] - c[other], nrm[other]))
        take = allowed & (own <= half) & (inplane <= reach) & (own + 0.5 * half <= theirs)
        if not take.any():
            continue
        # within the box of the group and the voxels it may take (C order: the region's voxel order)
        at = np.nonzero(near)[0][take]
        both = np.concatenate([at, np.nonzero(mine)[0]])
        lo = [int(a[both].min()) for a in idx]
        sub = tuple(slice(m, int(a[both].max()) + 1) for m, a in zip(lo, idx))
        at_sub = tuple(a[at] - m for a, m in zip(idx, lo))
        moved = np.zeros(tuple(x.stop - x.start for x in sub), bool)
        moved[at_sub] = True
        members = np.isin(pieces[sub], group)
        comp, _ = ndi.label(moved | members)
        keep = np.unique(comp[members])
        ok = moved & np.isin(comp, keep[keep > 0])
        if not ok.any():
            continue
        # kept only when the group and what it takes are a disk, a slab as thick as a platelet
        cnt_f, s1_f, s2_f = piece_moments((members | ok).astype(np.uint8), 1, vs)
        _, cov_f = piece_cov(cnt_f, s1_f, s2_f, vs)
        _, _, thick_f = disk_axes(cnt_f, s1_f, s2_f, vs)
        if fit_ratio(cnt_f[1:], cov_f[1:], float(np.prod(vs)))[0] <= MERGE_FIT_RATIO and \
                thick_f[1] >= 0.6 * float(slab_um):
            pieces[sub][ok | members] = group[0]
            lab[at[ok[at_sub]]] = group[0]
            lab[mine] = group[0]
            merged |= len(group) > 1
    if not merged:
        return pieces, n
    keep = np.bincount(pieces.ravel(), minlength=n + 1) > 0
    keep[0] = False
    return keep_pieces(pieces, keep, region, vs)


def fill_from_nearest(pieces, region, vs):
    """Voxels of ``region`` without a piece take the nearest piece's label (in place; µm distances)."""
    from scipy import ndimage as ndi

    miss = region & (pieces == 0)
    if miss.any():
        _, near = ndi.distance_transform_edt(pieces == 0, sampling=vs, return_indices=True)
        pieces[miss] = pieces[tuple(a[miss] for a in near)]
    return pieces


def keep_pieces(pieces, keep, region, vs):
    """Pieces where ``keep`` (indexed by label, ``keep[0]`` False) renumbered 1..k; the others' voxels in
    ``region`` go to the nearest kept piece. Returns (uint32 pieces, k)."""
    lut = np.zeros(keep.size, np.uint32)
    lut[keep] = np.arange(1, int(keep.sum()) + 1, dtype=np.uint32)
    return fill_from_nearest(lut[pieces], region, vs), int(keep.sum())


def absorb_slivers(labels, acc, *, max_voxels, voxel_size_um, min_extent_um):
    """Slivers that touch another region join the one they touch most (in place).

    Cuts leave slivers (a band of a contact, the wedge between two tilted faces) that are no
    platelet: regions below ``max_voxels``, and, below 4 × ``max_voxels``, strips (second extent,
    sqrt(12 × middle covariance eigenvalue), below ``min_extent_um``) and regions that are no disk
    (:func:`fit_ratio` above ``MERGE_FIT_RATIO``: a wedge). Regions touching the volume's
    faces are left (a platelet cut by the field of view). ``labels`` is modified and ``acc``
    (:class:`tomocompare._regions.MomentAccumulator`) updated (moments are additive). Returns the
    number of regions absorbed.
    """
    from scipy import ndimage as ndi

    shape = np.asarray(labels.shape)
    ids = np.nonzero((acc.count > 0) & (acc.count < 4 * max_voxels))[0]
    ids = ids[ids > 0]
    ext = np.sqrt(12.0 * np.maximum(np.linalg.eigvalsh(acc.covariance_um2(voxel_size_um)[ids])[:, 1], 0.0))
    inner = np.all((acc.bbmin[ids] > 0) & (acc.bbmax[ids] < shape - 1), axis=1)
    cov = acc.covariance_um2(voxel_size_um)[ids]
    ratio = fit_ratio(acc.count[ids], cov, float(np.prod(voxel_size_um)))
    small = ids[inner & ((acc.count[ids] < max_voxels) | (ext < min_extent_um) | (ratio > MERGE_FIT_RATIO))]
    done = 0
    for s in small[np.argsort(acc.count[small], kind="stable")]:
        if acc.count[s] == 0:
            continue
        _, box = acc.halo_box(s, shape)
        lab_box = np.asarray(labels[box])
        reg = lab_box == s
        ring = lab_box[ndi.binary_dilation(reg) & ~reg]
        ring = ring[(ring > 0) & (ring != s)]
        if ring.size == 0:
            continue
        vals, cnt = np.unique(ring, return_counts=True)
        to = int(vals[np.argmax(cnt)])
        out = lab_box.copy()
        out[reg] = to
        labels[box] = out
        acc.absorb(to, s)
        done += 1
    return done


def typical_thickness(acc, vs, min_size):
    """Thickness (µm) of the thinnest quarter of the regions, when no platelet thickness is known."""
    ids = np.nonzero(acc.count >= min_size)[0]
    ids = ids[ids > 0]
    if ids.size == 0:
        return None
    w = np.linalg.eigvalsh(acc.covariance_um2(vs)[ids])
    return float(np.percentile(np.sqrt(12.0 * np.maximum(w[:, 0], 0.0)), 25))


def disk_axes(cnt, s1, s2, vs):
    """Centres µm (k, 3), unit normals (smallest inertia axis, (k, 3)) and moment thicknesses µm (k,) of pieces
    given by :func:`piece_moments` rows."""
    c, cov = piece_cov(cnt, s1, s2, vs)
    w, v = np.linalg.eigh(cov)
    return c, v[..., :, 0], np.sqrt(12.0 * np.maximum(w[..., 0], 0.0))


def coplanar_union_ratio(cnt, s1, s2, a, b, vs, thickness_um, *, max_angle_deg, axes=None, layers=False):
    """:func:`fit_ratio` of the union of pieces ``a`` and ``b`` when they are parallel and coplanar, else None.

    ``cnt, s1, s2``: :func:`piece_moments` (index = piece). Parallel: the smallest inertia axes within
    ``max_angle_deg``; coplanar: centres within half a thickness (the larger of ``thickness_um`` and
    the two pieces' moment thicknesses) along the mean normal, or, with ``layers`` — two layers of one
    platelet, as a split through its thickness leaves them — within ``LAYER_OFFSET`` ``thickness_um`` with a
    union of one slab (moment thickness at most ``MAX_SLAB_FACTOR`` ``thickness_um``). Layers have their
    centres half a platelet thickness apart, two platelets face to face a whole one and a union twice as
    thick. Not inside a split region, whose stack split cuts platelets lying on one another on purpose.
    ``axes``: (centres, normals, thicknesses) of the two pieces from :func:`disk_axes`, when the caller has
    them. The one test of "these two pieces may be one disk", used by the merge inside a split region and by
    :func:`merge_fragments` across regions.
    """
    c, nrm, thick = disk_axes(cnt[[a, b]], s1[[a, b]], s2[[a, b]], vs) if axes is None else axes
    na, nb = nrm[0], nrm[1]
    if abs(float(na @ nb)) < np.cos(np.radians(max_angle_deg)):
        return None
    nm = na + np.sign(na @ nb) * nb
    nm /= np.linalg.norm(nm)
    _, ucov = piece_cov(cnt[a] + cnt[b], s1[a] + s1[b], s2[a] + s2[b], vs)
    offset = abs(float((c[0] - c[1]) @ nm))
    if offset > 0.5 * max(thickness_um, thick[0], thick[1]) and not (
            layers and offset <= LAYER_OFFSET * thickness_um and
            np.sqrt(12.0 * max(float(np.linalg.eigvalsh(ucov)[0]), 0.0)) <= MAX_SLAB_FACTOR * thickness_um):
        return None
    return float(fit_ratio(np.array([cnt[a] + cnt[b]]), ucov[None], float(np.prod(vs)))[0])


@njit(cache=True, nogil=True)
def _touching_keys(lab, count_only, keys):
    """Keys min·2³² + max of the 6-neighbour voxel pairs of different non-zero labels in a block (each pair as
    often as it occurs); with ``count_only`` only their number."""
    nz, ny, nx = lab.shape
    m = 0
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                a = lab[k, j, i]
                if a == 0:
                    continue
                for d in range(3):
                    if d == 0:
                        if k + 1 >= nz:
                            continue
                        b = lab[k + 1, j, i]
                    elif d == 1:
                        if j + 1 >= ny:
                            continue
                        b = lab[k, j + 1, i]
                    else:
                        if i + 1 >= nx:
                            continue
                        b = lab[k, j, i + 1]
                    if b == 0 or b == a:
                        continue
                    if not count_only:
                        lo, hi = (a, b) if a < b else (b, a)
                        keys[m] = (np.int64(lo) << 32) | np.int64(hi)
                    m += 1
    return m


def _touching_block(lab):
    """Unique keys min·2³² + max of the pairs of different non-zero labels that are 6-neighbours in ``lab``."""
    keys = np.empty(_touching_keys(lab, True, np.zeros(0, np.int64)), np.int64)
    if keys.size:
        _touching_keys(lab, False, keys)
    return np.unique(keys)


def touching_pairs(labels, grid, zero):
    """Pairs (a < b) of labels that touch (6-neighbours), over the blocks of ``grid`` (cores + 1 voxel, so that
    pairs across block faces are found; ``zero``: blocks that are all background). Returns an (m, 2) int64 array."""
    found = [np.zeros(0, np.int64)]
    for blk, core in enumerate(grid.cores()):
        if zero[blk]:
            continue
        outer, _ = grid.padded(core, 1)
        found.append(_touching_block(np.ascontiguousarray(labels[outer])))
    keys = np.unique(np.concatenate(found))
    return np.stack([keys >> 32, keys & 0xFFFFFFFF], axis=1).astype(np.int64).reshape(-1, 2)


def _find(parent, x):
    while parent[x] != x:
        x = parent[x]
    return x


def _ratio_of(cnt, s1, s2, x, vs):
    _, cov = piece_cov(cnt[[x]], s1[[x]], s2[[x]], vs)
    return float(fit_ratio(cnt[[x]], cov, float(np.prod(vs)))[0])


def _greedy_merge(pairs, cnt, s1, s2, parent, vs, thickness_um, max_angle_deg, *, parts):
    """Greedy merge of touching ``pairs`` (labels), best union first (``parent``, moments updated in place).

    A pair is merged when its groups are parallel and coplanar or two layers of one slab
    (:func:`coplanar_union_ratio` with ``layers``) and their union fits better than either; without
    ``parts``, when at least one is no disk (fit ratio > ``SPLIT_FIT_RATIO``) and the union is one (≤
    ``MERGE_FIT_RATIO``); with ``parts``, when both are no disk, whatever the union. Returns the merges made.
    """
    n_merged = 0
    _, cov = piece_cov(cnt, s1, s2, vs)
    ratio = fit_ratio(cnt, cov, float(np.prod(vs)))
    while True:
        best = None
        seen = set()
        for a, b in pairs:
            ra_, rb_ = _find(parent, a), _find(parent, b)
            key = (min(ra_, rb_), max(ra_, rb_))
            if ra_ == rb_ or key in seen:
                continue
            seen.add(key)
            fa, fb = ratio[ra_], ratio[rb_]
            if (min(fa, fb) if parts else max(fa, fb)) <= SPLIT_FIT_RATIO:
                continue
            u = coplanar_union_ratio(cnt, s1, s2, ra_, rb_, vs, thickness_um, max_angle_deg=max_angle_deg,
                                     layers=True)
            if u is None or (not parts and u > MERGE_FIT_RATIO) or u >= min(fa, fb):
                continue
            if best is None or u < best[0]:
                best = (u, ra_, rb_)
        if best is None:
            return n_merged
        _, a, b = best
        keep, gone = (a, b) if cnt[a] >= cnt[b] else (b, a)
        parent[gone] = keep
        cnt[keep] += cnt[gone]
        s1[keep] += s1[gone]
        s2[keep] += s2[gone]
        ratio[keep] = _ratio_of(cnt, s1, s2, keep, vs)
        n_merged += 1


def merge_fragments(labels, acc, grid, zero, *, voxel_size_um, thickness_um, max_angle_deg):
    """Touching regions that are fragments of one disk become one region (in place); returns the merges made.

    Cuts and splits in different regions can leave the two parts of one platelet apart (a dip where a
    neighbour crossed it, a junction split of each of two regions). A pair is merged when both touch, at
    least one is no disk by itself (:func:`fit_ratio` > ``SPLIT_FIT_RATIO``: a part of a disk), they are
    parallel and coplanar, or two layers of one slab (:func:`coplanar_union_ratio` with ``layers``: the two
    regions of a platelet split through its thickness), and their union is a disk (ratio ≤
    ``MERGE_FIT_RATIO``) that fits better than either part (two whole disks side by side make a worse one:
    they stay apart). Greedy, best union first, moments updated after each merge. A second pass joins the
    parts of a platelet cut into three or more, of which no two make a disk: touching groups that are both no
    disk, coplanar, and whose union fits better than either, whatever the union (greedy again); each group it
    makes is kept where it is more compact than ``PARTS_FIT_RATIO`` (fit ratio), else undone. ``acc``
    (:class:`tomocompare._regions.MomentAccumulator` of ``labels``) is updated; merged labels are left empty
    (their voxels take the surviving label).
    """
    vs = np.asarray(voxel_size_um, np.float64)
    n = acc.n
    pairs = touching_pairs(labels, grid, zero)
    if pairs.size == 0:
        return 0
    cnt = acc.count.astype(np.float64)  # moments about the origin in µm, as piece_moments gives them
    s1 = acc.s1.astype(np.float64) * vs
    s2 = np.zeros((n + 1, 3, 3))
    for col, a, b in ((0, 0, 0), (1, 1, 1), (2, 2, 2), (3, 0, 1), (4, 0, 2), (5, 1, 2)):  # the accumulator's columns
        s2[:, a, b] = s2[:, b, a] = acc.s2[:, col] * vs[a] * vs[b]
    parent = np.arange(n + 1)
    n_merged = _greedy_merge(pairs, cnt, s1, s2, parent, vs, thickness_um, max_angle_deg, parts=False)
    # a platelet cut into three or more parts: no two of them make a disk, all of them do
    p2, c2, t1, t2 = parent.copy(), cnt.copy(), s1.copy(), s2.copy()
    if _greedy_merge(pairs, c2, t1, t2, p2, vs, thickness_um, max_angle_deg, parts=True):
        r1 = np.array([_find(parent, x) for x in range(n + 1)])
        r2 = np.array([_find(p2, x) for x in range(n + 1)])
        for r in np.unique(r2[r1 != r2]):  # the groups pass 2 made: kept where they are a disk
            if _ratio_of(c2, t1, t2, r, vs) <= PARTS_FIT_RATIO:
                members = np.setdiff1d(np.unique(r1[r2 == r]), [r])
                parent[members] = r
                cnt[r], s1[r], s2[r] = c2[r], t1[r], t2[r]
                n_merged += members.size
    if not n_merged:
        return 0
    lut = np.array([_find(parent, x) for x in range(n + 1)], np.int64)
    for blk, core in enumerate(grid.cores()):
        if zero[blk]:
            continue
        lab = np.asarray(labels[core])
        new = lut[lab].astype(lab.dtype)
        if (new != lab).any():
            labels[core] = new
    for x in np.nonzero(lut != np.arange(n + 1))[0]:
        acc.absorb(lut[x], x)
    return n_merged
