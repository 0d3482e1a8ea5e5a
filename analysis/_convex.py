"""Exact overlap tests between convex particles (cylinder, cube, sphere) by GJK.

The Gilbert–Johnson–Keerthi test works on support functions only, so one
kernel serves every pair of shapes. A ``gap`` inflates one body by a sphere of
that radius (a Minkowski sum), so ``overlap(..., gap=g)`` is true when the
bodies are closer than ``g``. Kernels are numba-compiled and check nothing; the
callers validate.

Shape codes: 0 platelet (cylinder: radius, half-thickness, axis = column 2 of R),
1 cube (half-edge = radius, faces along the columns of R), 2 sphere (radius).
"""

from __future__ import annotations

import numpy as np

from ._numba import njit

__all__ = ["SHAPE_CODES", "overlaps", "pair_overlaps"]

SHAPE_CODES = {"platelet": 0, "cube": 1, "sphere": 2}


@njit(cache=True, inline="always")
def _support(kind, c, R, radius, half_t, inflate, d):
    dn = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    out = c.copy()
    if kind == 0:
        a0, a1, a2 = R[0, 2], R[1, 2], R[2, 2]
        dax = d[0] * a0 + d[1] * a1 + d[2] * a2
        s = half_t if dax >= 0 else -half_t
        out[0] += s * a0
        out[1] += s * a1
        out[2] += s * a2
        p0, p1, p2 = d[0] - dax * a0, d[1] - dax * a1, d[2] - dax * a2
        pn = np.sqrt(p0 * p0 + p1 * p1 + p2 * p2)
        if pn > 1e-12 * (dn + 1e-300):
            out[0] += radius * p0 / pn
            out[1] += radius * p1 / pn
            out[2] += radius * p2 / pn
    elif kind == 1:
        for i in range(3):
            dax = d[0] * R[0, i] + d[1] * R[1, i] + d[2] * R[2, i]
            s = radius if dax >= 0 else -radius
            out[0] += s * R[0, i]
            out[1] += s * R[1, i]
            out[2] += s * R[2, i]
    else:
        inflate = inflate + radius
    if inflate != 0.0 and dn > 0:
        out[0] += inflate * d[0] / dn
        out[1] += inflate * d[1] / dn
        out[2] += inflate * d[2] / dn
    return out


@njit(cache=True, inline="always")
def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@njit(cache=True, inline="always")
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, inline="always")
def _line(simplex, ao):
    """Simplex [a, b]: keep the edge or the point nearest the origin; returns (size, search direction)."""
    ab = simplex[1] - simplex[0]
    if _dot(ab, ao) > 0:
        return 2, _cross(_cross(ab, ao), ab)
    return 1, ao


@njit(cache=True, inline="always")
def _triangle(simplex, ao):
    """Simplex [a, b, c] (a newest): reduce to the feature nearest the origin; returns (size, direction)."""
    a, b, c = simplex[0].copy(), simplex[1].copy(), simplex[2].copy()
    ab, ac = b - a, c - a
    abc = _cross(ab, ac)
    if _dot(_cross(abc, ac), ao) > 0:
        if _dot(ac, ao) > 0:
            simplex[1] = c
            return 2, _cross(_cross(ac, ao), ac)
        return _line(simplex, ao)
    if _dot(_cross(ab, abc), ao) > 0:
        return _line(simplex, ao)
    if _dot(abc, ao) > 0:
        return 3, abc
    simplex[1], simplex[2] = c, b  # origin below the face: flip the winding
    return 3, -abc


@njit(cache=True)
def _gjk(ka, ca, Ra, ra, ha, kb, cb, Rb, rb, hb, gap):
    """True when body A inflated by ``gap`` intersects body B (touching counts).

    The simplex is kept newest-first; each step reduces it to the feature nearest the origin
    and searches towards the origin from there.
    """
    simplex = np.zeros((4, 3))
    d = cb - ca
    if _dot(d, d) < 1e-24:
        return True
    scale = ra + rb + ha + hb + gap + np.sqrt(_dot(ca, ca)) + 1.0
    eps = 1e-12 * scale
    simplex[0] = _support(ka, ca, Ra, ra, ha, gap, d) - _support(kb, cb, Rb, rb, hb, 0.0, -d)
    n = 1
    d = -simplex[0]
    for _ in range(128):
        if _dot(d, d) < eps * eps:
            return True  # origin on the current simplex: touching
        a = _support(ka, ca, Ra, ra, ha, gap, d) - _support(kb, cb, Rb, rb, hb, 0.0, -d)
        if _dot(a, d) < 0.0:
            return False  # a separating direction exists
        for i in range(n, 0, -1):
            simplex[i] = simplex[i - 1]
        simplex[0] = a
        n += 1
        ao = -a
        if n == 2:
            n, d = _line(simplex, ao)
        elif n == 3:
            n, d = _triangle(simplex, ao)
        else:  # tetrahedron a, b, c, d: origin inside, or continue from the face it lies beyond
            b, c, dd = simplex[1].copy(), simplex[2].copy(), simplex[3].copy()
            ab, ac, ad = b - a, c - a, dd - a
            if _dot(_cross(ab, ac), ao) > 0:
                simplex[1], simplex[2] = b, c
            elif _dot(_cross(ac, ad), ao) > 0:
                simplex[1], simplex[2] = c, dd
            elif _dot(_cross(ad, ab), ao) > 0:
                simplex[1], simplex[2] = dd, b
            else:
                return True
            n, d = _triangle(simplex, ao)
    return True  # no decision after many iterations: treat as touching (conservative)


@njit(cache=True)
def _pairs_kernel(ii, jj, kind, centers, rot, radius, half_t, gap):
    out = np.zeros(ii.size, dtype=np.bool_)
    for p in range(ii.size):
        i, j = ii[p], jj[p]
        out[p] = _gjk(kind[i], centers[i], rot[i], radius[i], half_t[i],
                      kind[j], centers[j], rot[j], radius[j], half_t[j], gap)
    return out


def pair_overlaps(table, pairs, *, gap_um: float = 0.0) -> np.ndarray:
    """Exact overlap (closer than ``gap_um``) of the given particle pairs.

    Parameters
    ----------
    table : ParticleTable
    pairs : ndarray, shape (M, 2)
        Row indices into ``table``.
    gap_um : float
        Bodies closer than this (µm) count as overlapping/touching.

    Returns
    -------
    ndarray of bool, shape (M,)
    """
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    kind = np.array([SHAPE_CODES[s] for s in table["shape"]], dtype=np.int64)
    return _pairs_kernel(pairs[:, 0].copy(), pairs[:, 1].copy(), kind,
                         np.ascontiguousarray(table.centers_um), np.ascontiguousarray(table.rotation_matrices),
                         np.ascontiguousarray(table["radius"]), np.ascontiguousarray(table["thickness"] / 2),
                         float(gap_um))


def overlaps(table, *, gap_um: float = 0.0) -> np.ndarray:
    """All pairs of particles closer than ``gap_um`` (bounding-sphere pre-filter, then GJK).

    Returns
    -------
    ndarray, shape (M, 2)
        Row-index pairs ``i < j`` of overlapping (or touching within ``gap_um``) particles.
    """
    from scipy.spatial import cKDTree

    if len(table) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    br = table.bounding_radius_um
    tree = cKDTree(table.centers_um)
    cand = tree.query_pairs(2 * br.max() + gap_um, output_type="ndarray")
    if cand.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    dist = np.linalg.norm(table.centers_um[cand[:, 0]] - table.centers_um[cand[:, 1]], axis=1)
    cand = cand[dist <= br[cand[:, 0]] + br[cand[:, 1]] + gap_um]
    hit = pair_overlaps(table, cand, gap_um=gap_um)
    return cand[hit]
