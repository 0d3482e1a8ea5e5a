"""Numba kernels of :func:`tomocompare.voxelize.voxelize` (private: no checks here).

Geometry conventions (all lengths in µm, lab axes x, y, z):

* a particle is given by its kind code (0 platelet, 1 cube, 2 sphere), its centre, its body→lab
  rotation ``rot`` (3×3, columns = body axes; the platelet normal is column 2), ``radius`` and
  half-thickness ``half`` (platelets only);
* the grid is C-ordered (z, y, x); voxel ``(k, j, i)`` has its centre at
  ``origin + (index + 0.5) * voxel`` per axis; ``ax, ay, az`` are the voxel edges along x, y, z.

Coverage of one voxel (``_cell``): every face of a particle is a plane (cube, platelet caps) or a
surface with an exact signed distance (platelet rim, sphere). A voxel whose centre is farther than
its half-extent along the face normal from every face is fully inside or outside. A voxel cut by a
single face gets the *exact* volume of the voxel below that plane (Scardovelli & Zaleski 2000,
J. Comput. Phys. 164, 228, eq. for 3D cuboids; curved faces use their tangent plane, an error of
order ``voxel / (24 · radius of curvature)`` of that voxel; spheres smaller than 32 voxel
half-diagonals are subdivided instead). A voxel cut by two or more faces (near edges and corners)
is split adaptively: 2×2×2 sub-voxels, each treated the same way, and only those still cut by
several faces are split again, down to ``nsub`` sub-voxels per axis, where the remaining ones get
the product, over the orthogonal face directions, of the exact fraction between each pair of
parallel faces (platelet caps × rim tangent plane; the three face pairs of a cube): exact for
voxel-aligned faces, and, unlike a centre point test, continuous in the particle's position and
orientation (spheres: centre point test). The work per edge voxel grows about linearly with ``nsub``.
``nsub`` is per particle (the wrapper raises it for bodies thinner than the voxel, so that the
last-level sub-voxels are at most half the body's smallest dimension). A face closer than 1e-6 of
the voxel half-extent to a voxel side counts as lying on it (the sliver it would cut off is below
1e-6 of the voxel): faces on grid planes up to rounding do not make the result jump.

Rows along x are clipped analytically to the interval where the (dilated) particle can be, and
the (eroded) interval where voxels are surely inside is filled without evaluating coverage, so
the work per particle is close to the number of voxels it covers.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from analysis import njit

__all__ = ["plane_fraction", "coverage", "voxelize_slab", "KIND_CODES", "MODE_CODES"]

KIND_CODES = {"platelet": 0, "cube": 1, "sphere": 2}
MODE_CODES = {"binary": 0, "fraction": 1, "labels": 2}

_INF = 1e300
#: Faces closer than (1 - _SLIVER) of the voxel half-extent to a voxel side are treated as on it.
_SLIVER = 1.0 - 1e-6


@njit(cache=True, nogil=True)
def _sz_volume(m1, m2, m3, alpha):
    """Volume of the unit cube under m·u <= alpha; m sorted ascending, sum 1, 0 <= alpha <= 1/2."""
    m12 = m1 + m2
    if alpha < m1:
        return alpha * alpha * alpha / (6.0 * m1 * m2 * m3)
    if alpha < m2:
        return alpha * (alpha - m1) / (2.0 * m2 * m3) + m1 * m1 / (6.0 * m2 * m3)
    if alpha < min(m12, m3):
        return (alpha * alpha * (3.0 * m12 - alpha) + m1 * m1 * (m1 - 3.0 * alpha)
                + m2 * m2 * (m2 - 3.0 * alpha)) / (6.0 * m1 * m2 * m3)
    if m3 < m12:
        return (alpha * alpha * (3.0 - 2.0 * alpha) + m1 * m1 * (m1 - 3.0 * alpha)
                + m2 * m2 * (m2 - 3.0 * alpha) + m3 * m3 * (m3 - 3.0 * alpha)) / (6.0 * m1 * m2 * m3)
    return (alpha - 0.5 * m12) / m3


@njit(cache=True, nogil=True)
def _sorted_coefficients(mx, my, mz, ax, ay, az):
    """|m_i|·a_i normalised to sum 1, clamped away from 0, sorted ascending (scale-invariant in a)."""
    k1 = abs(mx) * ax
    k2 = abs(my) * ay
    k3 = abs(mz) * az
    kk = k1 + k2 + k3
    # clamp tiny coefficients (a plane within 1e-7 rad of a voxel face): avoids 0/0 in the
    # closed form, changes the volume by < 1e-7 of a voxel
    eps = 1e-7
    k1 = max(k1 / kk, eps)
    k2 = max(k2 / kk, eps)
    k3 = max(k3 / kk, eps)
    s = k1 + k2 + k3
    k1 /= s
    k2 /= s
    k3 /= s
    if k1 > k2:
        k1, k2 = k2, k1
    if k2 > k3:
        k2, k3 = k3, k2
    if k1 > k2:
        k1, k2 = k2, k1
    return k1, k2, k3


@njit(cache=True, nogil=True)
def _alpha_fraction(k1, k2, k3, alpha):
    """Volume of the unit cube under k·u <= alpha for sorted normalised k, any alpha."""
    if alpha <= 0.0:
        return 0.0
    if alpha >= 1.0:
        return 1.0
    if alpha > 0.5:
        return 1.0 - _sz_volume(k1, k2, k3, 1.0 - alpha)
    return _sz_volume(k1, k2, k3, alpha)


@njit(cache=True, nogil=True)
def plane_fraction(mx, my, mz, d0, ax, ay, az):
    """Fraction of a voxel (edges ax, ay, az) on the inside of a plane.

    The plane has unit normal ``m`` (pointing outwards) and the voxel centre lies at signed
    distance ``d0`` from it (positive outside): inside is ``m·(x − centre) <= −d0``.
    """
    kk = abs(mx) * ax + abs(my) * ay + abs(mz) * az
    if kk <= 0.0:
        return 1.0 if d0 <= 0.0 else 0.0
    k1, k2, k3 = _sorted_coefficients(mx, my, mz, ax, ay, az)
    return _alpha_fraction(k1, k2, k3, 0.5 - d0 / kk)


@njit(cache=True, nogil=True)
def face_coefficients(kind, rot, ax, ay, az, fm):
    """Fill fm (3, 3) with the sorted coefficients of the flat face normals (platelet: row 0)."""
    if kind == 0:
        fm[0, 0], fm[0, 1], fm[0, 2] = _sorted_coefficients(rot[0, 2], rot[1, 2], rot[2, 2], ax, ay, az)
    elif kind == 1:
        for c in range(3):
            fm[c, 0], fm[c, 1], fm[c, 2] = _sorted_coefficients(rot[0, c], rot[1, c], rot[2, c], ax, ay, az)


@njit(cache=True, nogil=True)
def _inside(kind, px, py, pz, rot, r, h):
    """Is the point p (relative to the particle centre) inside the particle?"""
    if kind == 0:
        nx, ny, nz = rot[0, 2], rot[1, 2], rot[2, 2]
        zb = nx * px + ny * py + nz * pz
        if abs(zb) > h:
            return 0.0
        qx, qy, qz = px - zb * nx, py - zb * ny, pz - zb * nz
        return 1.0 if qx * qx + qy * qy + qz * qz <= r * r else 0.0
    if kind == 1:
        for c in range(3):
            b = rot[0, c] * px + rot[1, c] * py + rot[2, c] * pz
            if abs(b) > r:
                return 0.0
        return 1.0
    return 1.0 if px * px + py * py + pz * pz <= r * r else 0.0


@njit(cache=True, nogil=True)
def _cell(kind, px, py, pz, rot, r, h, ax, ay, az, hd, fm):
    """Coverage of the voxel centred at p (relative to the particle), or −1 when >1 face cuts it.

    ``hd`` is the voxel's half-diagonal, ``fm[c]`` the sorted coefficients of face normal ``c``
    (:func:`_sorted_coefficients`; platelet caps in row 0).
    """
    if kind == 0:
        nx, ny, nz = rot[0, 2], rot[1, 2], rot[2, 2]
        zb = nx * px + ny * py + nz * pz
        kn = 0.5 * (abs(nx) * ax + abs(ny) * ay + abs(nz) * az)
        dt = zb - h
        db = -zb - h
        qx, qy, qz = px - zb * nx, py - zb * ny, pz - zb * nz
        rho = math.sqrt(qx * qx + qy * qy + qz * qz)
        dr = rho - r
        # a face within 1e-6 of the half-extent from a voxel's far side cuts off a sliver of less
        # than 1e-6 of the voxel: ignore it, so that faces lying on grid planes (up to rounding)
        # do not flip a voxel between 'one face' (closed form) and 'several faces' (subdivided)
        tk = kn * _SLIVER
        th = hd * _SLIVER
        if dt >= tk or db >= tk or dr >= th:
            return 0.0
        act = 0
        face = -1
        if dt > -tk:
            act += 1
            face = 0
        if db > -tk:
            act += 1
            face = 1
        if dr > -th:
            act += 1
            face = 2
        if act == 0:
            return 1.0
        if act > 1:
            return -1.0
        if face == 0:
            return _alpha_fraction(fm[0, 0], fm[0, 1], fm[0, 2], 0.5 - 0.5 * dt / kn)
        if face == 1:
            return _alpha_fraction(fm[0, 0], fm[0, 1], fm[0, 2], 0.5 - 0.5 * db / kn)
        if rho < 1e-12 * (r + hd):
            return -1.0
        return plane_fraction(qx / rho, qy / rho, qz / rho, dr, ax, ay, az)
    if kind == 1:
        act = 0
        fc = 0
        fd = 0.0
        fk = 1.0
        for c in range(3):
            ux, uy, uz = rot[0, c], rot[1, c], rot[2, c]
            b = ux * px + uy * py + uz * pz
            kc = 0.5 * (abs(ux) * ax + abs(uy) * ay + abs(uz) * az)
            dp = b - r
            dm = -b - r
            tc = kc * _SLIVER  # see the platelet branch
            if dp >= tc or dm >= tc:
                return 0.0
            if dp > -tc:
                act += 1
                fc, fd, fk = c, dp, kc
            if dm > -tc:
                act += 1
                fc, fd, fk = c, dm, kc
        if act == 0:
            return 1.0
        if act > 1:
            return -1.0
        return _alpha_fraction(fm[fc, 0], fm[fc, 1], fm[fc, 2], 0.5 - 0.5 * fd / fk)
    rho = math.sqrt(px * px + py * py + pz * pz)
    d = rho - r
    if d >= hd:
        return 0.0
    if d <= -hd:
        return 1.0
    if r < 32.0 * hd or rho < 1e-12 * (r + hd):
        return -1.0  # curved within the voxel (tangent-plane error > ~0.1 %): supersample
    return plane_fraction(px / rho, py / rho, pz / rho, d, ax, ay, az)


@njit(cache=True, nogil=True)
def _several_faces(kind, px, py, pz, rot, r, h, ax, ay, az, hd, fm):
    """Estimate of the coverage of a last-level (sub-)voxel cut by several faces, continuous in
    the particle's position and orientation: the faces of platelets and cubes are pairwise parallel
    or orthogonal, so the coverage is the product over the orthogonal directions of the exact
    fraction between each pair of parallel faces, ``max(0, f₊ + f₋ − 1)`` (exact for one pair;
    the product is exact for voxel-aligned faces). Spheres: centre point test."""
    if kind == 0:
        nx, ny, nz = rot[0, 2], rot[1, 2], rot[2, 2]
        zb = nx * px + ny * py + nz * pz
        kn = 0.5 * (abs(nx) * ax + abs(ny) * ay + abs(nz) * az)
        ft = _alpha_fraction(fm[0, 0], fm[0, 1], fm[0, 2], 0.5 - 0.5 * (zb - h) / kn)
        fb = _alpha_fraction(fm[0, 0], fm[0, 1], fm[0, 2], 0.5 - 0.5 * (-zb - h) / kn)
        fz = ft + fb - 1.0
        if fz <= 0.0:
            return 0.0
        qx, qy, qz = px - zb * nx, py - zb * ny, pz - zb * nz
        rho = math.sqrt(qx * qx + qy * qy + qz * qz)
        dr = rho - r
        if dr <= -hd:
            return fz
        if dr >= hd:
            return 0.0
        if rho < 1e-12 * (r + hd):
            return fz * _inside(kind, px, py, pz, rot, r, h)
        return fz * plane_fraction(qx / rho, qy / rho, qz / rho, dr, ax, ay, az)
    if kind == 1:
        acc = 1.0
        for c in range(3):
            ux, uy, uz = rot[0, c], rot[1, c], rot[2, c]
            b = ux * px + uy * py + uz * pz
            kc = 0.5 * (abs(ux) * ax + abs(uy) * ay + abs(uz) * az)
            fp = _alpha_fraction(fm[c, 0], fm[c, 1], fm[c, 2], 0.5 - 0.5 * (b - r) / kc)
            fq = _alpha_fraction(fm[c, 0], fm[c, 1], fm[c, 2], 0.5 - 0.5 * (-b - r) / kc)
            g = fp + fq - 1.0
            if g <= 0.0:
                return 0.0
            acc *= g
        return acc
    return _inside(kind, px, py, pz, rot, r, h)


@njit(cache=True, nogil=True)
def coverage(kind, px, py, pz, rot, r, h, ax, ay, az, hd, fm, levels, stack):
    """Partial-volume coverage of one voxel in [0, 1] (see the module notes).

    ``levels`` halvings at most (supersample = 2**levels sub-voxels per axis): a voxel cut by
    several faces is split into 2×2×2, and only the sub-voxels still cut by several faces are split
    again; those left at the last level get :func:`_several_faces`. ``hd``: half-diagonal of the voxel;
    ``fm``: sorted face coefficients (see :func:`face_coefficients`); ``stack``: scratch space of
    shape (8 * levels + 8, 4).
    """
    f = _cell(kind, px, py, pz, rot, r, h, ax, ay, az, hd, fm)
    if f >= 0.0:
        return f
    if levels <= 0:
        return _several_faces(kind, px, py, pz, rot, r, h, ax, ay, az, hd, fm)
    acc = 0.0
    top = 0
    stack[0, 0], stack[0, 1], stack[0, 2], stack[0, 3] = px, py, pz, 0.0
    top = 1
    while top > 0:
        top -= 1
        qx, qy, qz, lev = stack[top, 0], stack[top, 1], stack[top, 2], stack[top, 3]
        level = int(lev) + 1  # children's level
        scale = 0.5 ** level
        sx, sy, sz = ax * scale, ay * scale, az * scale
        w = scale * scale * scale
        for c in range(8):
            cx = qx + (0.5 * sx if c & 1 else -0.5 * sx)
            cy = qy + (0.5 * sy if c & 2 else -0.5 * sy)
            cz = qz + (0.5 * sz if c & 4 else -0.5 * sz)
            g = _cell(kind, cx, cy, cz, rot, r, h, sx, sy, sz, hd * scale, fm)
            if g < 0.0:
                if level < levels:
                    stack[top, 0], stack[top, 1], stack[top, 2], stack[top, 3] = cx, cy, cz, float(level)
                    top += 1
                    continue
                g = _several_faces(kind, cx, cy, cz, rot, r, h, sx, sy, sz, hd * scale, fm)
            acc += w * g
    return acc


@njit(cache=True, nogil=True)
def _clip_linear(lo, hi, a, b, lim):
    """Intersect [lo, hi] with {t : |a + b t| <= lim}."""
    if lim < 0.0:
        return 1.0, -1.0
    if abs(b) < 1e-12:
        if abs(a) > lim:
            return 1.0, -1.0
        return lo, hi
    t1 = (-lim - a) / b
    t2 = (lim - a) / b
    if t1 > t2:
        t1, t2 = t2, t1
    return max(lo, t1), min(hi, t2)


@njit(cache=True, nogil=True)
def _clip_quadratic(lo, hi, qa, qb, qc, lim):
    """Intersect [lo, hi] with {t : qa t² + qb t + qc <= lim²} (qa >= 0)."""
    if lim <= 0.0:
        return 1.0, -1.0
    c = qc - lim * lim
    if qa < 1e-12:
        if abs(qb) < 1e-12:
            if c > 0.0:
                return 1.0, -1.0
            return lo, hi
        t = -c / qb
        if qb > 0.0:
            return lo, min(hi, t)
        return max(lo, t), hi
    disc = qb * qb - 4.0 * qa * c
    if disc < 0.0:
        return 1.0, -1.0
    s = math.sqrt(disc)
    return max(lo, (-qb - s) / (2.0 * qa)), min(hi, (qb * -1.0 + s) / (2.0 * qa))


@njit(cache=True, nogil=True)
def _row_interval(kind, px, py, pz, rot, r, h, ax, ay, az, sign):
    """Interval of t (µm along +x from p) where p + t·e_x is inside the particle grown by ``sign``
    times the voxel band (+1: every voxel centre that may touch it; −1: centres of voxels surely
    inside; 0: the particle itself)."""
    hd = 0.5 * math.sqrt(ax * ax + ay * ay + az * az) * sign
    lo, hi = -_INF, _INF
    if kind == 0:
        nx, ny, nz = rot[0, 2], rot[1, 2], rot[2, 2]
        kn = 0.5 * (abs(nx) * ax + abs(ny) * ay + abs(nz) * az) * sign
        zb = nx * px + ny * py + nz * pz
        lo, hi = _clip_linear(lo, hi, zb, nx, h + kn)
        # rho²(t) = |p + t e|² − (zb + nx t)²
        qa = 1.0 - nx * nx
        qb = 2.0 * (px - zb * nx)
        qc = px * px + py * py + pz * pz - zb * zb
        lo, hi = _clip_quadratic(lo, hi, qa, qb, qc, r + hd)
        return lo, hi
    if kind == 1:
        for c in range(3):
            ux, uy, uz = rot[0, c], rot[1, c], rot[2, c]
            kc = 0.5 * (abs(ux) * ax + abs(uy) * ay + abs(uz) * az) * sign
            lo, hi = _clip_linear(lo, hi, ux * px + uy * py + uz * pz, ux, r + kc)
        return lo, hi
    return _clip_quadratic(lo, hi, 1.0, 2.0 * px, px * px + py * py + pz * pz, r + hd)


@njit(cache=True, nogil=True)
def _index_range(lo, hi, gx, ax, i0, i1, inner):
    """Voxel indices i in [i0, i1] whose centre t_i = gx + i·ax lies in [lo, hi]."""
    if lo > hi:
        return 1, 0
    eps = 1e-9 if inner else -1e-9
    a = (lo - gx) / ax + eps
    b = (hi - gx) / ax - eps
    if a > i1 + 1.0 or b < i0 - 1.0:
        return 1, 0
    return max(i0, int(math.ceil(a))), min(i1, int(math.floor(b)))


@njit(cache=True, parallel=True)
def voxelize_slab(out, best, z_first, kinds, centers, rots, radii, halves, labels, bbox,
                  origin, vsize, mode, levels_p):
    """Voxelize particles into one slab of z-planes ``z_first .. z_first + out.shape[0] - 1``.

    Parameters
    ----------
    out : ndarray (nzs, ny, nx)
        uint8 (binary), float32 (fraction, accumulated and clipped at 1) or uint16/uint32
        (labels); modified in place.
    best : ndarray (nzs, ny, nx) float32
        Labels mode: largest coverage so far per voxel (in place); other modes: any array.
    kinds, centers (N, 3 [x, y, z]), rots (N, 3, 3), radii, halves, labels :
        Per-particle data (label values already offset).
    bbox : ndarray (N, 6) int64
        Inclusive index ranges (k0, k1, j0, j1, i0, i1) of each particle's voxels in the full grid.
    origin, vsize : (3,) float64, x, y, z order
        Lower grid corner and voxel edges, µm.
    mode : int
        0 binary (centre inside), 1 fraction, 2 labels (largest coverage wins, then < 0.5 → 0).
    levels_p : ndarray (N,) int64
        Per particle, the number of octree halvings at most (2**levels sub-voxels per axis) in
        voxels cut by several faces.
    """
    nzs, ny, nx = out.shape
    ox, oy, oz = origin[0], origin[1], origin[2]
    ax, ay, az = vsize[0], vsize[1], vsize[2]
    n = kinds.shape[0]
    max_levels = 0
    for p in range(n):
        max_levels = max(max_levels, levels_p[p])
    hd = 0.5 * math.sqrt(ax * ax + ay * ay + az * az)
    for kk in prange(nzs):
        stack = np.empty((8 * max_levels + 8, 4))
        fm = np.empty((3, 3))
        k = z_first + kk
        pz_abs = oz + (k + 0.5) * az
        for p in range(n):
            if k < bbox[p, 0] or k > bbox[p, 1]:
                continue
            kind = kinds[p]
            rot = rots[p]
            r = radii[p]
            h = halves[p]
            lab = labels[p]
            levels = levels_p[p]
            cx, cy, cz = centers[p, 0], centers[p, 1], centers[p, 2]
            if mode != 0:
                face_coefficients(kind, rot, ax, ay, az, fm)
            pz = pz_abs - cz
            gx = ox + 0.5 * ax - cx
            i_lo, i_hi = bbox[p, 4], bbox[p, 5]
            # rows of this plane within the bounding sphere (grown by the voxel band)
            if kind == 0:
                rb = math.sqrt(r * r + h * h) + hd
            elif kind == 1:
                rb = math.sqrt(3.0) * r + hd
            else:
                rb = r + hd
            rem = rb * rb - pz * pz
            if rem < 0.0:
                continue
            yh = math.sqrt(rem)
            j_lo = max(bbox[p, 2], int(math.floor((cy - yh - oy) / ay - 0.5)))
            j_hi = min(bbox[p, 3], int(math.ceil((cy + yh - oy) / ay - 0.5)))
            for j in range(j_lo, j_hi + 1):
                py = oy + (j + 0.5) * ay - cy
                row = out[kk, j]
                if mode == 0:
                    lo, hi = _row_interval(kind, 0.0, py, pz, rot, r, h, ax, ay, az, 0.0)
                    a, b = _index_range(lo, hi, gx, ax, i_lo, i_hi, True)
                    for i in range(a, b + 1):  # the interval is exact for convex bodies
                        row[i] = 255  # ImageJ's binary: 0/255
                    continue
                lo, hi = _row_interval(kind, 0.0, py, pz, rot, r, h, ax, ay, az, 1.0)
                a, b = _index_range(lo, hi, gx, ax, i_lo, i_hi, False)
                if a > b:
                    continue
                lo2, hi2 = _row_interval(kind, 0.0, py, pz, rot, r, h, ax, ay, az, -1.0)
                c, d = _index_range(lo2, hi2, gx, ax, a, b, True)
                if c > d:
                    c, d = b + 1, b
                brow = best[kk, j]
                for i in range(a, b + 1):
                    if c <= i <= d:
                        f = 1.0
                    else:
                        f = coverage(kind, gx + i * ax, py, pz, rot, r, h, ax, ay, az, hd, fm, levels, stack)
                    if f <= 0.0:
                        continue
                    if mode == 1:
                        v = row[i] + f
                        row[i] = v if v < 1.0 else 1.0
                    elif f > brow[i]:
                        brow[i] = f
                        row[i] = lab
        if mode == 2:
            for j in range(ny):
                for i in range(nx):
                    if best[kk, j, i] < 0.5:
                        out[kk, j, i] = 0
    return out


def empty_best(shape, mode):
    """The coverage buffer the kernel needs (labels) or a 1-element placeholder."""
    if mode == MODE_CODES["labels"]:
        return np.zeros(shape, np.float32)
    return np.zeros((1, 1, 1), np.float32)
