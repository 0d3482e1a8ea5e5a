"""Thickness cuts of the oriented separation (step 2 of :mod:`tomocompare._separation`): face tensors per
component, grey-value columns along the component's axis, their dips and the planes that cut a stack of
parallel platelets; the parent of each piece. Numba kernels, driven block by block by
:mod:`tomocompare.segment`."""

from __future__ import annotations

import numpy as np

from analysis import njit

__all__ = ["FaceTensorAccumulator", "ThicknessPlan", "plan_thickness_split", "parent_labels"]

#: Only components whose face tensor is this close to uniaxial (parallel platelets) get thickness cuts.
MAX_NON_UNIAXIAL = 0.35
#: Longest stacking period (µm) the thickness estimate looks for (platelets of the study: 1 µm).
MAX_PERIOD_UM = 3.0
#: Dip spacings whose interquartile range exceeds this share of their median do not give the thickness.
DIP_SPACING_SPREAD = 0.25
#: Shortest stacking period (voxels): thinner platelets cannot be cut apart anyway.
MIN_PERIOD_VOXELS = 4
#: A flat piece whose smallest covariance eigenvalue is below this fraction of the middle one is at least
#: twice as wide as thick (a rectangular section w × t: (t/w)²), so its smallest extent is its thickness: a
#: strip of platelet cut by the field of view measures t as well as a whole disk does.
SHEET_PIECE_RATIO = 0.25


@njit(cache=True, nogil=True)
def _face_tensor_kernel(labels, den, oz, oy, ox, vz, vy, vx, out):
    """Σ g gᵀ per label of the grey-value gradient (central differences, µm⁻¹), (zz, yy, xx, zy, zx, yx).

    ``labels`` is the block core, ``den`` the same block padded by ``(oz, oy, ox)`` voxels
    (0 or 1 per side; where 0, one-sided differences at the stack border).
    """
    nz, ny, nx = labels.shape
    pz, py, px = den.shape
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                lab = labels[k, j, i]
                if lab == 0:
                    continue
                a, b, c = k + oz, j + oy, i + ox
                a0, a1 = max(a - 1, 0), min(a + 1, pz - 1)
                b0, b1 = max(b - 1, 0), min(b + 1, py - 1)
                c0, c1 = max(c - 1, 0), min(c + 1, px - 1)
                gz = (den[a1, b, c] - den[a0, b, c]) / ((a1 - a0) * vz) if a1 > a0 else 0.0
                gy = (den[a, b1, c] - den[a, b0, c]) / ((b1 - b0) * vy) if b1 > b0 else 0.0
                gx = (den[a, b, c1] - den[a, b, c0]) / ((c1 - c0) * vx) if c1 > c0 else 0.0
                out[lab, 0] += gz * gz
                out[lab, 1] += gy * gy
                out[lab, 2] += gx * gx
                out[lab, 3] += gz * gy
                out[lab, 4] += gz * gx
                out[lab, 5] += gy * gx


class FaceTensorAccumulator:
    """Per-label tensor of grey-value gradients: its isolated eigenvector is the stacking axis.

    A stack of parallel disks has faces (normal n: area A_f) and rims (normals spread evenly
    round n: area A_r), so ``T = A_f n nᵀ + A_r/2 (I − n nᵀ)``: n is the eigenvector whose
    eigenvalue stands apart from the degenerate in-plane pair — the largest for a disk-like
    stack, the smallest for a rod-like one. In-plane offsets of the platelets only add
    faces; the inertia axis, by contrast, tilts with them.
    """

    def __init__(self, n_labels, voxel_size_um):
        self.t = np.zeros((int(n_labels) + 1, 6))
        self.vs = tuple(float(v) for v in voxel_size_um)

    def add(self, labels_core, den_padded, pad):
        _face_tensor_kernel(np.ascontiguousarray(labels_core), np.ascontiguousarray(den_padded, np.float32),
                            int(pad[0]), int(pad[1]), int(pad[2]), *self.vs, self.t)

    def axes(self, ids):
        """Stacking axis (z, y, x), shape (len(ids), 3), and the non-uniaxiality (len(ids),).

        The axis is the eigenvector with the isolated eigenvalue; non-uniaxiality is the spread
        of the other pair over the distance to the isolated one: ≈ 0 for a stack of parallel
        disks, of order 1 for a cluster of platelets at random orientations.
        """
        t = self.t[ids]
        m = np.empty((len(ids), 3, 3))
        for col, (a, b) in enumerate([(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]):
            m[:, a, b] = t[:, col]
            m[:, b, a] = t[:, col]
        w, v = np.linalg.eigh(m)
        d_low, d_high = w[:, 1] - w[:, 0], w[:, 2] - w[:, 1]
        low_isolated = d_low > d_high
        axis = np.where(low_isolated[:, None], v[:, :, 0], v[:, :, 2])
        non_uniaxial = np.minimum(d_low, d_high) / np.maximum(np.maximum(d_low, d_high), 1e-30)
        return axis, non_uniaxial


@njit(cache=True, nogil=True, inline="always")
def _column_of(k, j, i, c, cz, cy, cx, nrm, e1, e2, vz, vy, vx, h, umin, vmin, nu, nv, offset):
    """Voxel (k, j, i) of component ``c``: its position ``s`` along the component's normal (µm) and the
    index ``q`` of its column on the in-plane grid of spacing ``h`` (-1 outside the grid)."""
    pz = (k - cz[c]) * vz
    py = (j - cy[c]) * vy
    px = (i - cx[c]) * vx
    s = pz * nrm[c, 0] + py * nrm[c, 1] + px * nrm[c, 2]
    iu = int(np.floor((pz * e1[c, 0] + py * e1[c, 1] + px * e1[c, 2]) / h + 0.5)) - umin[c]
    iv = int(np.floor((pz * e2[c, 0] + py * e2[c, 1] + px * e2[c, 2]) / h + 0.5)) - vmin[c]
    if iu < 0 or iv < 0 or iu >= nu[c] or iv >= nv[c]:
        return s, -1
    return s, offset[c] + iu * nv[c] + iv


@njit(cache=True, nogil=True)
def _columns_kernel(labels, den, z0, y0, x0, slot_of, cz, cy, cx, nrm, e1, e2, vz, vy, vx, h,
                    umin, vmin, nu, nv, offset, smin, smax, slo, hb, nb, poff, psum, pcnt):
    nz, ny, nx = labels.shape
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                lab = labels[k, j, i]
                if lab == 0 or lab >= slot_of.size:
                    continue
                c = slot_of[lab]
                if c < 0:
                    continue
                s, q = _column_of(k + z0, j + y0, i + x0, c, cz, cy, cx, nrm, e1, e2, vz, vy, vx, h,
                                  umin, vmin, nu, nv, offset)
                if q < 0:
                    continue
                if s < smin[q]:
                    smin[q] = s
                if s > smax[q]:
                    smax[q] = s
                b = int(np.floor((s - slo[c]) / hb + 0.5))
                if 0 <= b < nb[c]:
                    psum[poff[c] + b] += den[k, j, i]
                    pcnt[poff[c] + b] += 1


@njit(cache=True, nogil=True)
def _cut_kernel(labels, z0, y0, x0, slot_of, cz, cy, cx, nrm, e1, e2, vz, vy, vx, h,
                umin, vmin, nu, nv, offset, smin, smax, cut_off, cut_pos, t, width, cls, n_cut, n_slice):
    nz, ny, nx = labels.shape
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                lab = labels[k, j, i]
                if lab == 0 or lab >= slot_of.size:
                    continue
                c = slot_of[lab]
                if c < 0 or cut_off[c + 1] == cut_off[c]:
                    continue
                s, q = _column_of(k + z0, j + y0, i + x0, c, cz, cy, cx, nrm, e1, e2, vz, vy, vx, h,
                                  umin, vmin, nu, nv, offset)
                if q < 0:
                    continue
                length = smax[q] - smin[q] + h
                for m in range(cut_off[c], cut_off[c + 1]):
                    sc = cut_pos[m]
                    if abs(s - sc) < 0.5 * width[c]:
                        if length < 1.5 * t and sc - smin[q] > 0.3 * t and smax[q] - sc > 0.3 * t:
                            n_slice[c] += 1  # the plane slices a one-platelet column in two
                        n_cut[c] += 1
                        cls[k, j, i] = 2
                        break


def _profile(psum, pcnt):
    ok = pcnt > 0
    if ok.sum() < 3:
        return None, 0, 0
    idx = np.nonzero(ok)[0]
    lo_b, hi_b = idx[0], idx[-1]
    prof = np.where(ok, psum / np.maximum(pcnt, 1), np.nan)[lo_b:hi_b + 1]
    prof = np.where(np.isnan(prof), np.nanmin(prof), prof)
    if prof.size >= 3:
        prof = np.convolve(np.pad(prof, 1, mode="edge"), np.ones(3) / 3, mode="valid")
    return prof, lo_b, hi_b


def _dips(prof, w, depth):
    """Bins of local minima deeper than ``depth`` below the maxima within ``w`` bins on both sides."""
    cuts = []
    for b in range(1, prof.size - 1):
        left = prof[max(0, b - w):b]
        right = prof[b + 1:b + 1 + w]
        if prof[b] <= prof[b - 1] and prof[b] <= prof[b + 1] and left.size and right.size:
            if left.max() - prof[b] > depth and right.max() - prof[b] > depth:
                if prof[b] <= np.min(prof[max(0, b - w // 2):b + w // 2 + 1]):
                    cuts.append(b)
    return cuts


def _profile_cuts(psum, pcnt, s0, hb, t, depth):
    """Cut positions (µm along the axis) from a component's mean grey profile.

    Dips: local minima of the profile (3-bin smoothed) deeper than ``depth`` below the
    maxima on both sides within one thickness, at least 0.6 t apart. Stretches between
    consecutive cuts (or the ends) longer than 1.5 t — contacts without a dip — are divided
    evenly into ``round(length / t)`` platelets.
    """
    prof, lo_b, hi_b = _profile(psum, pcnt)
    if prof is None:
        return np.zeros(0)
    cuts = _dips(prof, max(1, int(round(t / hb))), depth)
    pos = [s0 + (lo_b + b) * hb for b in cuts]
    merged = []
    for p in pos:
        if merged and p - merged[-1] < 0.6 * t:
            continue
        merged.append(p)
    ends = [s0 + (lo_b - 0.5) * hb - 0.0] + merged + [s0 + (hi_b + 0.5) * hb]
    out = list(merged)
    for a, b in zip(ends[:-1], ends[1:]):
        length = b - a
        if length > 1.5 * t:
            k = int(round(length / t))
            out += [a + j * length / k for j in range(1, k)]
    return np.sort(np.asarray(out, np.float64))


class ThicknessPlan:
    """Per-candidate geometry for the thickness cut: frames, column grids, column extents."""

    def __init__(self, labels_idx, centroid_idx, normals_zyx, bbmin, bbmax, voxel_size_um, t_um, n_labels,
                 along_um=None):
        vs = np.asarray(voxel_size_um, np.float64)
        self.vs = vs
        self.h = float(vs.min())
        self.t = float(t_um)
        n = len(labels_idx)
        self.active = np.ones(n, bool)
        self.along = np.full(n, np.inf) if along_um is None else np.asarray(along_um, np.float64)
        self.slot_of = np.full(n_labels + 1, -1, np.int64)
        self.slot_of[labels_idx] = np.arange(n)
        self.c = np.ascontiguousarray(centroid_idx, np.float64)
        nrm = np.asarray(normals_zyx, np.float64)
        helper = np.where(np.abs(nrm[:, 2:3]) < 0.9, np.array([[0.0, 0.0, 1.0]]), np.array([[0.0, 1.0, 0.0]]))
        e1 = np.cross(nrm, helper)
        e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
        e2 = np.cross(nrm, e1)
        self.nrm, self.e1, self.e2 = (np.ascontiguousarray(a) for a in (nrm, e1, e2))
        corners = np.array([[a, b, c] for a in (0, 1) for b in (0, 1) for c in (0, 1)], np.float64)
        pts = (bbmin[:, None, :] + corners[None] * (bbmax - bbmin)[:, None, :] - self.c[:, None, :]) * vs
        u = np.einsum("nki,ni->nk", pts, e1) / self.h
        v = np.einsum("nki,ni->nk", pts, e2) / self.h
        self.umin = np.floor(u.min(1)).astype(np.int64) - 1
        self.vmin = np.floor(v.min(1)).astype(np.int64) - 1
        self.nu = np.ceil(u.max(1)).astype(np.int64) + 2 - self.umin
        self.nv = np.ceil(v.max(1)).astype(np.int64) + 2 - self.vmin
        sizes = self.nu * self.nv
        self.offset = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
        total = int(sizes.sum())
        self.smin = np.full(total, np.inf)
        self.smax = np.full(total, -np.inf)
        # ‖n‖₁ voxel lengths is a 26-separating digital plane; 0.4 t absorbs a misplaced dip and the
        # surface roughness of faces exposed at the plane (± 0.2 t)
        self.width = np.maximum(np.abs(nrm * vs).sum(axis=1), 0.4 * self.t if np.isfinite(self.t) else 0.0)
        sproj = np.einsum("nki,ni->nk", pts, nrm)
        self.hb = 0.5 * self.h
        self.slo = sproj.min(1) - self.h
        self.nb = (np.ceil((sproj.max(1) + self.h - self.slo) / self.hb) + 2).astype(np.int64)
        self.poff = np.concatenate([[0], np.cumsum(self.nb)[:-1]]).astype(np.int64)
        self.psum = np.zeros(int(self.nb.sum()))
        self.pcnt = np.zeros(int(self.nb.sum()), np.int64)
        self.bbmin = np.asarray(bbmin, np.int64)
        self.bbmax = np.asarray(bbmax, np.int64)
        self.cut_off = np.zeros(n + 1, np.int64)
        self.cut_pos = np.zeros(0)
        self.reset_counts()

    def _args(self):
        return (self.slot_of, self.c[:, 0].copy(), self.c[:, 1].copy(), self.c[:, 2].copy(), self.nrm, self.e1,
                self.e2, self.vs[0], self.vs[1], self.vs[2], self.h, self.umin, self.vmin, self.nu, self.nv,
                self.offset, self.smin, self.smax)

    def reaches(self, core) -> bool:
        """Whether a candidate's bounding box meets the block ``core`` (slices): a block that no candidate
        reaches adds nothing to the columns, and its grey values need not be read."""
        lo = np.array([c.start for c in core])
        hi = np.array([c.stop for c in core])
        return bool(np.any(np.all((self.bbmin < hi) & (self.bbmax >= lo), axis=1)))

    def add_columns(self, labels_block, den_block, offset):
        """Accumulate column extents and the grey profile along the axis (pass 1)."""
        _columns_kernel(np.ascontiguousarray(labels_block), np.ascontiguousarray(den_block, np.float32),
                        int(offset[0]), int(offset[1]), int(offset[2]), *self._args(), self.slo, self.hb, self.nb,
                        self.poff, self.psum, self.pcnt)

    def estimate_thickness(self, depth):
        """Platelet thickness (µm) from the stacking period of the candidates, when no single platelet gave it.

        First from the spacing of profile dips deeper than ``depth`` (window 3 voxels): their median is
        the pitch, thickness + mean gap. When those spacings disagree (interquartile range above
        ``DIP_SPACING_SPREAD`` of the median: a phase halo's fringes put a second, shallower dip in
        every platelet, or dips were missed), the period comes from the first strong peak of the
        summed autocorrelation of the profiles instead, which a halo does not halve. Fewer than three
        spacings: no stack, no thickness. Candidates thinner than 1.4 t along their axis are then
        dropped. Returns None without a thickness.
        """
        t, spread = self._period_from_dips(depth)
        if t is not None and spread > DIP_SPACING_SPREAD:  # no dips at all: no stack to cut
            t = self._period_from_autocorrelation() or t
        if t is None:
            self.active[:] = False
            return None
        self.t = float(t)
        self.width = np.maximum(self.width, 0.4 * self.t)
        self.active &= self.along > 1.4 * self.t
        return self.t

    def _profiles(self):
        for o, n in zip(self.poff, self.nb):
            prof, _, _ = _profile(self.psum[o:o + n], self.pcnt[o:o + n])
            if prof is not None:
                yield prof

    def _period_from_autocorrelation(self, max_lag_um=MAX_PERIOD_UM, min_peak=0.1):
        max_lag = int(round(max_lag_um / self.hb))
        acf = np.zeros(max_lag + 1)
        pairs = np.zeros(max_lag + 1)
        for prof in self._profiles():
            x = prof - prof.mean()
            n_lag = min(max_lag, x.size // 2)  # lags up to half a profile: enough pairs for each
            acf[:n_lag + 1] += [np.dot(x[:x.size - k], x[k:]) for k in range(n_lag + 1)]
            pairs[:n_lag + 1] += x.size - np.arange(n_lag + 1)
        if not pairs[0] or not acf[0] > 0:
            return None
        acf = np.where(pairs > 0, acf / np.maximum(pairs, 1), 0.0)  # unbiased: no taper towards long lags
        acf /= acf[0]
        below = np.nonzero(acf < 0)[0]
        if below.size == 0:
            return None
        k0 = max(int(below[0]), int(np.ceil(MIN_PERIOD_VOXELS * self.h / self.hb)))
        peaks = [k for k in range(k0, max_lag) if acf[k] > acf[k - 1] and acf[k] >= acf[k + 1]]
        if not peaks or max(acf[k] for k in peaks) < min_peak:
            return None
        top = max(acf[k] for k in peaks)
        k = next(k for k in peaks if acf[k] >= 0.8 * top)
        a, b, c = acf[k - 1], acf[k], acf[k + 1]
        shift = 0.5 * (a - c) / (a - 2 * b + c) if a - 2 * b + c < 0 else 0.0
        return (k + shift) * self.hb

    def _period_from_dips(self, depth):
        """(median spacing of consecutive dips in µm, interquartile range / median), (None, inf) if < 3."""
        w = max(1, int(round(3 * self.h / self.hb)))
        spacings = []
        for prof in self._profiles():
            d = np.diff(np.asarray(_dips(prof, w, depth), float)) * self.hb
            spacings += list(d[d > 2 * self.h])
        if len(spacings) < 3:
            return None, np.inf
        q1, med, q3 = np.percentile(spacings, [25, 50, 75])
        return float(med), float((q3 - q1) / med)

    def find_cuts(self, depth):
        """Cut positions per component from the profiles (after every block went through pass 1)."""
        cuts = [_profile_cuts(self.psum[o:o + n], self.pcnt[o:o + n], self.slo[c], self.hb, self.t, depth)
                if self.active[c] else np.zeros(0) for c, (o, n) in enumerate(zip(self.poff, self.nb))]
        self.cut_off = np.concatenate([[0], np.cumsum([len(c) for c in cuts])]).astype(np.int64)
        self.cut_pos = np.concatenate(cuts) if cuts else np.zeros(0)
        return self

    def mark_cuts(self, labels_block, offset, cls_block):
        """Set ``cls_block`` to 2 on the cut planes (in place, pass 2).

        Voxels where a plane crosses the interior of a column holding one platelet only are
        counted (``n_slice``): a parallel stack has its planes at interfaces, so a component
        with many such voxels is no stack (see :meth:`slicing`).
        """
        _cut_kernel(np.ascontiguousarray(labels_block), int(offset[0]), int(offset[1]), int(offset[2]),
                    *self._args(), self.cut_off, self.cut_pos, self.t, self.width, cls_block, self.n_cut,
                    self.n_slice)

    def reset_counts(self):
        self.n_cut = np.zeros(len(self.nb), np.int64)
        self.n_slice = np.zeros(len(self.nb), np.int64)

    def slicing(self, max_fraction=0.05):
        """Candidate slots whose planes would slice one-platelet columns in more than ``max_fraction`` of their band."""
        return np.nonzero(self.n_slice > max_fraction * np.maximum(self.n_cut, 1))[0]


    def check_pieces(self, acc_pieces, parent, *, min_voxels, max_angle_deg=20.0, min_thickness=0.45):
        """Components whose cut pieces are not whole platelets parallel to the stacking axis.

        ``acc_pieces`` holds the moments of the labels after cutting, ``parent[p]`` the label
        each piece came from. A parallel stack falls apart into disks whose normals (smallest
        covariance axis) follow the stacking axis; a cluster of platelets at random
        orientations, cut by mistake, gives pieces at large angles to it, or slices of a
        platelet thinner than ``min_thickness`` × t (pieces are measured before they grow back
        over the removed bands, so a whole platelet between two bands is ≈ 0.6 t thick).
        """
        pieces = np.nonzero(acc_pieces.count >= max(1, min_voxels))[0]
        pieces = pieces[pieces > 0]
        slots = self.slot_of[parent[pieces]]
        inside = slots >= 0
        pieces, slots = pieces[inside], slots[inside]
        if pieces.size == 0:
            return np.zeros(0, np.int64)
        w, v = np.linalg.eigh(acc_pieces.covariance_um2(self.vs)[pieces])
        cosang = np.abs(np.einsum("ni,ni->n", v[:, :, 0], self.nrm[slots]))
        thick = np.sqrt(12.0 * np.maximum(w[:, 0], 0.0))
        bad = (cosang < np.cos(np.radians(max_angle_deg))) | (thick < min_thickness * self.t)
        return np.unique(slots[bad])

    def disable(self, slots):
        """Drop the cuts of candidate ``slots``."""
        keep = np.ones(len(self.nb), bool)
        keep[np.asarray(slots, np.int64)] = False
        cuts = [self.cut_pos[self.cut_off[c]:self.cut_off[c + 1]] if keep[c] else np.zeros(0)
                for c in range(len(self.nb))]
        self.cut_off = np.concatenate([[0], np.cumsum([len(c) for c in cuts])]).astype(np.int64)
        self.cut_pos = np.concatenate(cuts) if cuts else np.zeros(0)


@njit(cache=True, nogil=True)
def _parent_kernel(child, par, out):
    for i in range(child.size):
        c = child.flat[i]
        if c > 0:
            out[c] = par.flat[i]


def parent_labels(child_block, parent_block, out):
    """``out[child] = parent`` for every voxel of the block (labels nested in the parent's)."""
    _parent_kernel(np.ascontiguousarray(child_block), np.ascontiguousarray(parent_block), out)




def plan_thickness_split(acc, voxel_size_um, *, faces=None, thickness_um=None, min_voxels=1):
    """Choose the components to cut by thickness and the platelet thickness t (µm).

    Parameters
    ----------
    acc : tomocompare._regions.MomentAccumulator
        Moments of the first labelling.
    faces : FaceTensorAccumulator, optional
        Gradient tensors of the same labels: stacking axis of every component. Without it,
        the inertia axis of disk-like components (ambiguous ones are left alone).
    thickness_um : float, optional
        Known platelet thickness; default: the 25th percentile of the equivalent (moment)
        thickness of single-looking disks (smallest covariance eigenvalue < 0.1 × the middle
        one) holding at least a quarter of the median voxel count of those; with fewer than three,
        of the pieces of sheets (< ``SHEET_PIECE_RATIO`` × the middle one: the strips a small field
        of view cuts out of a wall's platelets), and only without those from the stacking period.

    Returns
    -------
    (ThicknessPlan or None, float or None)
        The plan (None when nothing needs cutting) and the thickness used.
    """
    ids = np.nonzero(acc.count >= max(1, min_voxels))[0]
    ids = ids[ids > 0]
    if ids.size == 0:
        return None, thickness_um
    cov = acc.covariance_um2(voxel_size_um)[ids]
    w, v = np.linalg.eigh(cov)
    w = np.maximum(w, 0.0)
    thick = np.sqrt(12.0 * w[:, 0])
    disk = w[:, 0] < 0.35 * w[:, 1]
    if faces is not None:
        axis, non_uniaxial = faces.axes(ids)
        usable = non_uniaxial < MAX_NON_UNIAXIAL
    else:
        axis, usable = v[:, :, 0], disk
    along = np.sqrt(12.0 * np.einsum("ni,nij,nj->n", axis, cov, axis))
    if thickness_um is None:
        single = disk & (w[:, 0] < 0.1 * w[:, 1])
        if single.sum() < 3:  # no three whole disks: pieces of sheets, at least twice as wide as thick, will do
            single = disk & (w[:, 0] < SHEET_PIECE_RATIO * w[:, 1])
        t = np.nan
        if single.sum() >= 3:
            big = single & (acc.count[ids] >= 0.25 * np.median(acc.count[ids][single]))
            t = float(np.percentile(thick[big], 25))
    else:
        t = float(thickness_um)
    h = float(np.min(voxel_size_um))
    # thickness unknown (no single platelets in view): every uniaxial component at least 6 voxels
    # along its axis is profiled, and t comes from its dip spacing (ThicknessPlan.estimate_thickness)
    cand = usable & (along > (1.4 * t if np.isfinite(t) else 6 * h))
    if not cand.any():
        return None, (t if np.isfinite(t) else None)
    plan = ThicknessPlan(ids[cand], acc.centroid_index()[ids[cand]], axis[cand], acc.bbmin[ids[cand]],
                         acc.bbmax[ids[cand]], voxel_size_um, t, acc.n, along_um=along[cand])
    return plan, (t if np.isfinite(t) else None)
