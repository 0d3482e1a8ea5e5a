"""Solid volume fraction per slab across the wall: exact slab volumes from tables, voxel sums from volumes.

Table route
-----------
Each particle's volume between two planes ``s = a`` and ``s = b`` perpendicular to the wall axis is
``V(b) - V(a)`` with ``V(s)`` the particle volume below the plane ``s``:

* sphere: the spherical cap, ``V = π d² (3R − d) / 3`` with ``d = s − (c − R)`` (exact);
* cube (any rotation): the volume of a parallelepiped below a plane, the inclusion–exclusion sum
  over the 8 vertices ``Σ ± max(0, s − e·v)³ / (6 a₁a₂a₃)`` with ``aᵢ`` the projections of the edge
  vectors on the axis (exact; edges closer than 1e-6 rad to the plane are treated as lying in it,
  the 2-D or 1-D form of the same sum is used, relative error < 1e-6);
* platelet (cylinder of radius R, half-thickness h, axis n at angle θ to the wall axis): the area
  of a plane cut ``A(u)`` (``u`` the plane's offset from the centre) is analytic, an ellipse of
  semi-axes ``R/cosθ`` and ``R`` clipped by the two end caps:
  ``A(u) = [G(w₂) − G(w₁)] / cosθ`` with ``w₁,₂ = (∓h cosθ − u)/sinθ`` and
  ``G(w) = ∫_{−R}^{w} 2√(R² − t²) dt``; each slab volume ``∫_a^b A`` is integrated directly
  between the slab's own edges (not as a difference of cumulative integrals, whose error is a
  fraction of the whole particle), by 10-point Gauss–Legendre after the substitution
  ``u = a + (b − a)(1 − cos φ)/2`` on each part of the slab between the kinks of ``A`` at
  ``u = ±|h cosθ − R sinθ|`` and the ends ``±(h cosθ + R sinθ)``. ``A`` is smooth inside each
  part and has only ``(·)^{1/2}`` or ``(·)^{3/2}`` kinks at the part ends, which the substitution
  smooths, so the relative error of a slab volume is below 1e-5, tip slabs of nearly edge-on
  platelets included (tests check the sum of all slabs against ``πR²t`` and single slabs against
  adaptive quadrature).

Lateral directions: the full particle volume is counted (periodic boundaries, or particles kept
inside the box laterally); along the axis only the part inside the binned range counts.

Volume route: voxel layers perpendicular to the axis are summed (binary: solid voxels, fraction:
the fractions; grayscale: voxels at or above the threshold, ImageJ's rule) in one pass over z-chunks (numpy, dask, zarr
or HDF5 arrays) by a numba kernel with no intermediate mask (serial: the pass is memory-bound) and
rebinned exactly: each layer contributes to a bin in proportion to the overlap of its extent with
the bin.
"""

from __future__ import annotations

import math

import numpy as np

from ._errors import InputError
from ._numba import njit

__all__ = ["AXES", "axis_index", "slab_volumes", "table_density_profile", "volume_layer_profile",
           "rebin_profile", "solid_mask", "MAX_BINS"]

#: Most profile bins accepted: more is noise, and each bin costs memory in every column.
MAX_BINS = 100_000

#: Axis names and their column index in a particle table (x, y, z).
AXES = ("x", "y", "z")
_GL_X, _GL_W = np.polynomial.legendre.leggauss(10)
_PHI, _PHI_W = 0.5 * np.pi * (_GL_X + 1), 0.5 * np.pi * _GL_W  # Gauss–Legendre on φ ∈ [0, π]


def axis_index(axis) -> int:
    """Column index (x=0, y=1, z=2) of an axis name; InputError on anything else."""
    if isinstance(axis, str) and axis.strip().lower() in AXES:
        return AXES.index(axis.strip().lower())
    raise InputError(f"axis must be one of {list(AXES)}, got {axis!r}")


def _direction(axis):
    """``(w, ax)``: unit vector (x, y, z) of an axis name or a 3-vector, and the column index (None for a vector)."""
    if isinstance(axis, str):
        ax = axis_index(axis)
        return np.eye(3)[ax], ax
    w = np.asarray(axis, dtype=float).reshape(-1)
    norm = float(np.linalg.norm(w)) if w.size == 3 and np.all(np.isfinite(w)) else 0.0
    if not norm > 1e-12:
        raise InputError(f"axis must be one of {list(AXES)} or a non-zero 3-vector (x, y, z), got {axis!r}")
    return w / norm, None


# ----------------------------------------------------------------------------- table route
def _cumulative_sphere(s, c, r):
    d = np.clip(s - (c - r), 0.0, 2 * r)
    return np.pi * d * d * (3 * r - d) / 3.0


def _g_segment(w, r):
    """∫_{−r}^{w} 2√(r² − t²) dt, clipped: area of a circle of radius r left of the chord at w."""
    x = np.clip(w / r, -1.0, 1.0)
    return r * r * (x * np.sqrt(1 - x * x) + np.arcsin(x) + np.pi / 2)


def _cylinder_area(u, r, h, cos_t, sin_t):
    """Area (µm²) of the cut of a cylinder by the plane at offset ``u`` from its centre."""
    small = sin_t < 1e-12
    sin_safe = np.where(small, 1.0, sin_t)
    perp = cos_t < 1e-9
    cos_safe = np.where(perp, 1.0, cos_t)
    w1 = (-h * cos_t - u) / sin_safe
    w2 = (h * cos_t - u) / sin_safe
    general = (_g_segment(w2, r) - _g_segment(w1, r)) / cos_safe
    flat = np.where(np.abs(u) <= h, np.pi * r * r, 0.0)  # normal along the axis
    edge_on = 4 * h * np.sqrt(np.clip(r * r - u * u, 0, None))  # normal perpendicular to the axis
    return np.where(small, flat, np.where(perp, edge_on, general))


def _slab_cylinder(lo, hi, c, r, h, cos_t, sin_t):
    """Volume (µm³) of each cylinder between the planes ``lo`` < ``hi`` (arrays of equal shape)."""
    ext = h * cos_t + r * sin_t
    k = np.abs(h * cos_t - r * sin_t)
    u0, u1 = lo - c, hi - c
    breaks = (-ext, -k, k, ext)
    total = np.zeros_like(u0)
    for a, b in zip(breaks[:-1], breaks[1:]):
        x0 = np.clip(u0, a, b)
        half = 0.5 * (np.clip(u1, a, b) - x0)
        acc = np.zeros_like(u0)
        for phi, wg in zip(_PHI, _PHI_W):  # clusters the nodes at both part ends (kinks)
            acc += wg * np.sin(phi) * _cylinder_area(x0 + half * (1 - np.cos(phi)), r, h, cos_t, sin_t)
        total += half * acc
    return total


def _cumulative_cube(s, c, half_edge, proj):
    """Volume below plane ``s`` of cubes with edge projections ``proj`` (M, 3) = 2·half_edge·(R·e)."""
    a = np.abs(proj)
    edge = 2 * half_edge
    low = c - 0.5 * a.sum(axis=1)  # lowest vertex along the axis
    t = s - low
    tiny = a < 1e-6 * edge[:, None]
    ndeg = tiny.sum(axis=1)
    out = np.zeros_like(t)
    # sort so that degenerate (in-plane) edges come last
    order = np.argsort(tiny, axis=1, kind="stable")
    a_sorted = np.take_along_axis(a, order, axis=1)
    for nd in (0, 1, 2):
        m = ndeg == nd
        if not m.any():
            continue
        k = 3 - nd
        aa = a_sorted[m, :k]
        tt = t[m]
        acc = np.zeros_like(tt)
        for v in range(1 << k):
            shift = np.zeros_like(tt)
            sign = 1.0
            for i in range(k):
                if v >> i & 1:
                    shift += aa[:, i]
                    sign = -sign
            acc += sign * np.clip(tt - shift, 0, None) ** k
        fact = (1.0, 1.0, 2.0, 6.0)[k]
        out[m] = acc / (fact * np.prod(aa, axis=1)) * edge[m] ** 3
    return np.clip(out, 0.0, edge**3)


def _along(vectors, w, ax):
    """Components of (N, 3) vectors along ``w`` (the column itself for a named axis)."""
    return vectors[:, ax] if ax is not None else vectors @ w


def _rot_along(rot, w, ax):
    """(N, 3): components along ``w`` of each body's three axes (rows ``ax`` of the rotation matrices)."""
    return rot[:, ax, :] if ax is not None else np.einsum("i,mij->mj", w, rot)


def axis_extent(table, ax):
    """Half-extent (µm) of each particle along table axis ``ax`` (an index, or a unit 3-vector)."""
    w, ax = (None, ax) if isinstance(ax, (int, np.integer)) else (np.asarray(ax, float), None)
    shape, r, h = table["shape"], table["radius"], table["thickness"] / 2
    ext = np.array(r, dtype=float)
    plate = shape == "platelet"
    if plate.any():
        cos_t = np.abs(_along(table.normals[plate], w, ax))
        sin_t = np.sqrt(np.clip(1 - cos_t**2, 0, None))
        ext[plate] = h[plate] * cos_t + r[plate] * sin_t
    cube = shape == "cube"
    if cube.any():
        rot = table.select(cube).rotation_matrices
        ext[cube] = r[cube] * np.abs(_rot_along(rot, w, ax)).sum(axis=1)
    return ext


def slab_volumes(table, edges_um, *, axis="x") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact volume of every particle in every slab between consecutive ``edges_um``.

    Parameters
    ----------
    table : ParticleTable
    edges_um : array_like, shape (B + 1,)
        Increasing slab boundaries along ``axis``, µm (positions ``r·w`` for a vector axis).
    axis : {"x", "y", "z"} or array_like (3,)
        Slab normal: an axis name or any non-zero vector (x, y, z; normalised). The formulas above
        hold for any slab normal: only the projections of the centres, normals and edge vectors on it change.

    Returns
    -------
    rows, bins, volume_um3 : ndarray, shape (M,)
        Sparse (particle row, slab index, volume in µm³) triples of the non-zero overlaps.
    """
    w, ax = _direction(axis)
    edges = np.asarray(edges_um, dtype=float)
    if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0):
        raise InputError("slab edges must be an increasing 1-D array of at least two values")
    n = len(table)
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
    c = _along(table.centers_um, w, ax)
    ext = axis_extent(table, ax if ax is not None else w)
    lo_e = np.searchsorted(edges, c - ext, side="right") - 1  # last edge at or below the particle start
    hi_e = np.searchsorted(edges, c + ext, side="left")  # first edge at or above the particle end
    lo_e = np.clip(lo_e, 0, edges.size - 1)
    hi_e = np.clip(hi_e, 0, edges.size - 1)
    count = np.maximum(hi_e - lo_e + 1, 0)
    rows = np.repeat(np.arange(n), count)
    start = np.repeat(lo_e, count)
    offs = np.arange(rows.size) - np.repeat(np.cumsum(count) - count, count)
    eidx = start + offs
    s = edges[eidx]
    cum = np.zeros(rows.size)
    shape = table["shape"]
    r, h = table["radius"], table["thickness"] / 2
    sph = shape[rows] == "sphere"
    if sph.any():
        cum[sph] = _cumulative_sphere(s[sph], c[rows[sph]], r[rows[sph]])
    pl = shape[rows] == "platelet"
    cu = shape[rows] == "cube"
    if cu.any():
        ic = rows[cu]
        rot = table.rotation_matrices[ic]
        proj = 2 * r[ic, None] * _rot_along(rot, w, ax)
        cum[cu] = _cumulative_cube(s[cu], c[ic], r[ic], proj)
    # slab volume = difference of consecutive cumulative values of the same particle
    same = np.zeros(rows.size, dtype=bool)
    same[1:] = rows[1:] == rows[:-1]
    vol = np.where(same, cum - np.roll(cum, 1), 0.0)
    # platelets: each slab integrated directly between its edges (accurate relative to the slab)
    ps = pl & same
    if ps.any():
        ip = rows[ps]
        cos_t = np.abs(_along(table.normals[ip], w, ax))
        sin_t = np.sqrt(np.clip(1 - cos_t**2, 0, None))
        vol[ps] = _slab_cylinder(edges[eidx[ps] - 1], s[ps], c[ip], r[ip], h[ip], cos_t, sin_t)
    keep = same & (vol > 0)
    return rows[keep], eidx[keep] - 1, vol[keep]


def table_density_profile(table, edges_um, *, axis="x", cross_section_um2: float) -> np.ndarray:
    """Solid volume fraction in each slab from exact slab volumes.

    Parameters
    ----------
    table : ParticleTable
    edges_um : array_like, shape (B + 1,)
        Slab boundaries along ``axis``, µm.
    axis : {"x", "y", "z"} or array_like (3,)
        As :func:`slab_volumes`.
    cross_section_um2 : float
        Area of a slab perpendicular to the axis (box extent in the other two axes), µm².

    Returns
    -------
    ndarray of float64, shape (B,)
        Volume fraction per slab (solid volume / slab volume).
    """
    edges = np.asarray(edges_um, dtype=float)
    if not np.isfinite(cross_section_um2) or cross_section_um2 <= 0:
        raise InputError(f"slab cross-section must be positive, got {cross_section_um2!r} µm²")
    _, bins, vol = slab_volumes(table, edges, axis=axis)
    solid = np.bincount(bins, weights=vol, minlength=edges.size - 1)
    return solid / (np.diff(edges) * cross_section_um2)


# ----------------------------------------------------------------------------- volume route
def solid_mask(block, kind: str, threshold_value=None) -> np.ndarray:
    """Solid amount per voxel of a block: float32 fraction or uint8 0/1 (binary, labels, thresholded)."""
    block = np.asarray(block)
    if kind == "fraction":
        return block.astype(np.float32, copy=False)
    if kind == "binary":
        return (block != 0).view(np.uint8) if block.dtype == np.bool_ else (block != 0).astype(np.uint8)
    if kind == "labels":
        return (block > 0).astype(np.uint8)
    if threshold_value is None:
        raise InputError("a grayscale volume needs a threshold (a method or a value)")
    t = _threshold_for(block.dtype, threshold_value)
    if t is None:
        return np.zeros(block.shape, np.uint8)
    return (block >= t).astype(np.uint8)


def _threshold_for(dtype, threshold_value):
    """The threshold in ``dtype`` such that ``value >= it`` ⇔ ``value >= threshold_value`` (ImageJ's rule).

    Integers: the first integer at or above it, clipped to the type's range plus one beyond the top
    (returned as a Python int then: nothing is solid); floats: rounded to the type, as ImageJ compares
    float32 pixels with the threshold cast to float.
    """
    dtype = np.dtype(dtype)
    if dtype == np.bool_:
        dtype = np.dtype(np.uint8)
    if dtype.kind in "iu":
        info = np.iinfo(dtype)
        t = math.ceil(float(threshold_value))
        if t > info.max:
            return None
        return dtype.type(max(t, info.min))
    return dtype.type(threshold_value)


@njit(cache=True)
def _layer_counts_kernel(block, arr_axis, threshold):
    """Per-(z, layer) counts of voxels at or above ``threshold`` in a (nz, ny, nx) block.

    Serial on purpose: a vectorised single pass is memory-bound, threads only add overhead.
    """
    nz, ny, nx = block.shape
    n_layers = nz if arr_axis == 0 else (ny if arr_axis == 1 else nx)
    part = np.zeros((nz, n_layers), dtype=np.int64)
    acc = np.zeros(nx, dtype=np.int32)
    rows = np.zeros(ny, dtype=np.int32)
    for z in range(nz):
        plane = block[z]
        if arr_axis == 2:
            acc[:] = 0
            for y in range(ny):
                for x in range(nx):
                    acc[x] += np.int32(plane[y, x] >= threshold)
            for x in range(nx):
                part[z, x] = acc[x]
        else:
            for y in range(ny):
                cnt = np.int32(0)
                for x in range(nx):
                    cnt += np.int32(plane[y, x] >= threshold)
                rows[y] = cnt
            if arr_axis == 1:
                for y in range(ny):
                    part[z, y] = rows[y]
            else:
                part[z, 0] = rows.sum()
    return part


@njit(cache=True)
def _layer_values_kernel(block, arr_axis):
    """Per-(z, layer) sums of the values of a (nz, ny, nx) block."""
    nz, ny, nx = block.shape
    n_layers = nz if arr_axis == 0 else (ny if arr_axis == 1 else nx)
    part = np.zeros((nz, n_layers), dtype=np.float64)
    acc = np.zeros(nx, dtype=np.float64)
    for z in range(nz):
        acc[:] = 0.0
        for y in range(ny):
            row = block[z, y]
            if arr_axis == 2:
                for x in range(nx):
                    acc[x] += row[x]
            else:
                tot = 0.0
                for x in range(nx):
                    tot += row[x]
                if arr_axis == 1:
                    part[z, y] = tot
                else:
                    part[z, 0] += tot
        if arr_axis == 2:
            for x in range(nx):
                part[z, x] = acc[x]
    return part


def _block_sums(block, kind, threshold_value, arr_axis):
    """Layer sums (float64) of one z-block without intermediate masks."""
    block = np.ascontiguousarray(block)
    if block.dtype == np.bool_:
        block = block.view(np.uint8)
    if kind == "fraction":
        part = _layer_values_kernel(block, arr_axis)
    elif kind in ("binary", "labels"):
        if block.dtype.kind == "f" or block.dtype.kind == "i":  # any non-zero value is solid
            block = (block != 0).view(np.uint8)
        part = _layer_counts_kernel(block, arr_axis, block.dtype.type(1))
    else:
        if threshold_value is None:
            raise InputError("a grayscale volume needs a threshold (a method or a value)")
        thr = _threshold_for(block.dtype, threshold_value)
        if thr is None:
            return np.zeros(block.shape[arr_axis])
        part = _layer_counts_kernel(block, arr_axis, thr)
    if arr_axis == 0:
        return part[:, 0].astype(np.float64)
    return part.sum(axis=0).astype(np.float64)


def volume_layer_profile(volume, *, axis="x", threshold_value=None, chunk_z: int = 64) -> np.ndarray:
    """Mean solid fraction of every voxel layer perpendicular to ``axis``.

    One pass over the data in z-chunks (numpy, dask, zarr or h5py arrays).

    Parameters
    ----------
    volume : Volume
        Kind binary, fraction, labels, or grayscale (then ``threshold_value`` is required:
        voxels at or above it are solid, as in ImageJ).
    axis : {"x", "y", "z"}
    threshold_value : float, optional

    Returns
    -------
    ndarray of float64, shape (n_layers,)
        Fraction per layer, layers in increasing coordinate order.
    """
    ax = axis_index(axis)
    arr_axis = 2 - ax
    data = volume.data
    nz = data.shape[0]
    sums = np.zeros(data.shape[arr_axis], dtype=np.float64)
    for z0 in range(0, nz, chunk_z):
        block = np.asarray(data[z0:z0 + chunk_z])
        part = _block_sums(block, volume.kind, threshold_value, arr_axis)
        if arr_axis == 0:
            sums[z0:z0 + block.shape[0]] += part
        else:
            sums += part
    per_layer = np.prod(data.shape) / data.shape[arr_axis]
    return sums / per_layer


def rebin_profile(values, layer_edges_um, edges_um) -> np.ndarray:
    """Average a piecewise-constant profile onto new bins (exact overlap weights).

    Parameters
    ----------
    values : array_like, shape (L,)
        Value on each layer.
    layer_edges_um : array_like, shape (L + 1,)
    edges_um : array_like, shape (B + 1,)

    Returns
    -------
    ndarray, shape (B,)
        Overlap-weighted mean of ``values`` over each bin (parts of a bin outside the layers count as 0).
    """
    values = np.asarray(values, dtype=float)
    le = np.asarray(layer_edges_um, dtype=float)
    e = np.asarray(edges_um, dtype=float)
    cum = np.concatenate([[0.0], np.cumsum(values * np.diff(le))])  # integral up to each layer edge
    integral = np.interp(e, le, cum, left=0.0, right=cum[-1])
    return np.diff(integral) / np.diff(e)
