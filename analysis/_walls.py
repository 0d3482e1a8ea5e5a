"""Walls at any orientation: the wall normal of a stack or table, every wall along it, profiles on a tilted axis.

Normal and cross-section frame
------------------------------
A wall normal is a unit vector ``w`` in (x, y, z) order, its sign fixed so that its largest component
is positive (``w`` and ``−w`` are the same wall). Orientation is measured in a frame ``(w, u)``:
tilt θ = angle between a platelet normal and ``w``; signed section angle = ``atan2(n·u, n·w)`` folded
to (−90°, 90°]. Named axes keep their cross-sections (x → x–y, y → y–z, z → z–x: ``u`` the next
axis). A normal given as a vector or detected uses ``u = ẑ × w / |ẑ × w|``: the direction across
the wall inside a z slice of the reconstruction (z is the rotation axis, and the freezing direction
of a freeze-cast sample), where Fiji measures; ``u = x̂`` when ``w`` is along z. For ``w = x̂`` both
frames are the x–y section.

Detection (:func:`detect_wall_normal`)
--------------------------------------
The solid fraction ``f`` (its mean inside the sample removed, zero outside the sample mask) is
block-averaged to at most ``max_grid`` voxels per axis; the highest peak of its power spectrum
``|FFT(f)|²`` (lags of one grid step around zero, which hold the sample's own outline, and
wavelengths under 4 grid steps excluded) gives the wave vector ``k₀`` of the lamellae. ``k₀`` is
refined by maximising ``|F(k)|² = |Σ f(r) e^{−2πi k·r}|²`` over continuous ``k`` (Nelder–Mead; the
sum is separable in x, y, z), so the direction is not limited by the FFT's grid. The normal is
``k/|k|`` and ``1/|k|`` the period (µm). Uncertainty: the same refinement on each of the 2×2×2
octants of the grid (those holding at least 5 % of the sample) gives one normal per octant; the
reported uncertainty is their rms angle to the global normal divided by √(number of octants), the
standard error of a mean of that many independent estimates.

Tilted profiles (:func:`projected_profile`)
-------------------------------------------
Each voxel is a uniform cuboid of its solid amount (fraction, 0/1 of a binary or label voxel, or of
a grey value above the threshold). The part of a cuboid of edges ``v_x, v_y, v_z`` between two planes
normal to ``w`` is the exact volume of a box below a plane (the inclusion–exclusion sum over its
vertices, ``Σ ± (t − Σ_S a)₊^k / (k! Π a)`` with ``a = v·|w|`` per axis, projections below 1e-5 of
the voxel treated as zero and the sum taken over the ``k`` others); so every slab gets the exact solid
volume and the exact sample volume of the piecewise-constant voxel field: no interpolation, no
aliasing of voxel centres. For ``w`` along an axis this is the layer-overlap rebinning of
:func:`analysis.rebin_profile`. Density = solid / sample volume per slab; the sample is the mask
(default: every voxel of the box).

Several walls (:func:`analysis.find_walls`)
-------------------------------------------
Walls are the runs of the smoothed profile at or above half its maximum (gaps under a quarter of λ
merged), each with half-maximum limits, centre and thickness; a wall that reaches the end of the
sample along ``w`` (or a stretch where the slab's sample volume is under ``min_support`` of its
largest) is ``complete = False`` and stays out of the means. λ = mean spacing of consecutive
complete walls (each spacing divided by the whole number of periods it spans), with its sd.
"""

from __future__ import annotations

import math


from ._numba import njit
import numpy as np

from ._density import AXES
from ._errors import InputError
from ._orientation import fold_angle_deg

__all__ = ["parse_wall_normal", "wall_frame", "frame_angles", "detect_wall_normal", "projected_profile",
           "box_slab_volumes",
           "reduced_wall_profiles", "pooled_wall_profile", "wall_spacing", "axial_angle_deg"]

_DEGENERATE = 1e-5  # projections of a voxel edge below this fraction of the voxel count as zero


# ----------------------------------------------------------------------------- normal and frame
def _canonical(v) -> np.ndarray:
    v = np.asarray(v, dtype=float).reshape(-1)
    n = float(np.linalg.norm(v)) if v.size == 3 and np.all(np.isfinite(v)) else 0.0
    if not n > 1e-12:
        raise InputError(f"a wall normal must be 3 finite numbers, not all zero, got {v.tolist()!r}")
    v = v / n
    return -v if v[int(np.argmax(np.abs(v)))] < 0 else v


def parse_wall_normal(axis):
    """What ``axis`` asks for.

    Parameters
    ----------
    axis : {"x", "y", "z", "auto"}, "NX,NY,NZ" or sequence of 3 floats
        A named axis, detection from the data, or a normal (x, y, z order; normalised).

    Returns
    -------
    mode : {"axis", "vector", "auto"}
    normal : ndarray (3,) or None
        Unit vector (x, y, z), sign canonical; None for ``auto``.
    name : str or None
        The axis name for ``mode == "axis"``.

    Raises
    ------
    InputError
        Anything else.
    """
    if axis is None:
        axis = "x"
    if isinstance(axis, str):
        a = axis.strip().lower()
        if a in AXES:
            return "axis", np.eye(3)[AXES.index(a)], a
        if a == "auto":
            return "auto", None, None
        parts = [p for p in a.replace(";", ",").split(",")]
        if len(parts) == 3:
            try:
                return "vector", _canonical([float(p) for p in parts]), None
            except ValueError:
                pass
        raise InputError(f"axis must be one of {list(AXES)}, 'auto' or a normal NX,NY,NZ, got {axis!r}")
    try:
        vec = np.asarray(axis, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"axis must be one of {list(AXES)}, 'auto' or a normal NX,NY,NZ, got {axis!r}") from None
    if vec.size != 3:
        raise InputError(f"a wall normal needs 3 components (x, y, z), got {axis!r}")
    return "vector", _canonical(vec), None


def wall_frame(normal, name: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(w, u)``: the unit wall normal and the in-section direction of the section angle (module notes)."""
    if name is not None:
        a = AXES.index(name)
        return np.eye(3)[a], np.eye(3)[(a + 1) % 3]
    w = _canonical(normal)
    u = np.cross([0.0, 0.0, 1.0], w)
    norm = float(np.linalg.norm(u))
    if norm < 1e-6:
        return w, np.array([1.0, 0.0, 0.0])
    return w, u / norm


def frame_angles(normals, w, u) -> tuple[np.ndarray, np.ndarray]:
    """Tilt to ``w`` (deg, [0, 90]) and signed section angle ``atan2(n·u, n·w)`` (deg, (−90, 90]) of (N, 3) normals."""
    n = np.asarray(normals, dtype=float).reshape(-1, 3)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    c = n @ np.asarray(w, float)
    tilt = np.degrees(np.arccos(np.clip(np.abs(c), 0.0, 1.0)))
    return tilt, fold_angle_deg(np.degrees(np.arctan2(n @ np.asarray(u, float), c)))


def axial_angle_deg(a, b) -> float:
    """Angle (deg, [0, 90]) between two axes (the sign of either vector does not matter)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    c = abs(float(a @ b)) / (np.linalg.norm(a) * np.linalg.norm(b))
    return float(np.degrees(np.arccos(min(1.0, c))))


# ----------------------------------------------------------------------------- detection
def _block_mean(a, b):
    if b == 1:
        return a.astype(np.float64)
    nz, ny, nx = (-(-n // b) * b for n in a.shape)
    pad = np.zeros((nz, ny, nx))
    pad[:a.shape[0], :a.shape[1], :a.shape[2]] = a
    return pad.reshape(nz // b, b, ny // b, b, nx // b, b).mean(axis=(1, 3, 5))


def _dft_power(g, coords, k):
    """|Σ g e^{−2πi k·r}|², separable: coords = (z, y, x) voxel-centre coordinates (µm)."""
    zc, yc, xc = coords
    px, py, pz = (2 * np.pi * k[0] * xc, 2 * np.pi * k[1] * yc, 2 * np.pi * k[2] * zc)
    flat = g.reshape(-1, g.shape[2])
    gx = (flat @ np.cos(px) - 1j * (flat @ np.sin(px))).reshape(g.shape[0], g.shape[1])
    gy = gx @ np.exp(-1j * py)
    return float(abs(gy @ np.exp(-1j * pz)) ** 2)


def _refine(g, coords, k0, step):
    from scipy.optimize import minimize

    scale = float(np.linalg.norm(k0))
    p0 = _dft_power(g, coords, k0)
    if not p0 > 0:
        return np.asarray(k0, float)
    simplex = [np.asarray(k0, float) / scale] + [np.asarray(k0, float) / scale + np.eye(3)[i] * step[i] / scale
                                                 for i in range(3)]
    res = minimize(lambda q: -_dft_power(g, coords, q * scale) / p0, simplex[0], method="Nelder-Mead",
                   options=dict(initial_simplex=np.array(simplex), xatol=1e-5, fatol=1e-9, maxiter=400))
    return res.x * scale


def detect_wall_normal(amount, *, voxel_size, origin_um=(0.0, 0.0, 0.0), mask=None, max_grid: int = 128,
                       octants: bool = True) -> dict:
    """Wall normal and period of a lamellar solid-fraction field (method in the module notes).

    Parameters
    ----------
    amount : ndarray, shape (nz, ny, nx)
        Solid amount per voxel (fraction in [0, 1] or 0/1).
    voxel_size : float or (z, y, x)
        µm.
    origin_um : (z, y, x)
        Lower corner of voxel (0, 0, 0), µm.
    mask : ndarray of bool, shape (nz, ny, nx), optional
        The sample (default: every voxel).
    max_grid : int
        Largest grid edge (voxels) after block averaging.
    octants : bool
        Estimate the uncertainty from the 8 octants.

    Returns
    -------
    dict
        ``normal`` (3,) unit vector (x, y, z), ``uncertainty_deg`` (None without octants or with
        fewer than 2 usable), ``wavelength_um`` (1/|k|), ``wavevector_per_um`` (x, y, z),
        ``octant_normals`` (list), ``reason`` (None, or why no lamellae were found: then
        ``normal`` is None).
    """
    from ._volume import validate_voxel_size

    vs = np.asarray(validate_voxel_size(voxel_size), float)
    a = np.asarray(amount, dtype=np.float64)
    m = np.ones(a.shape) if mask is None else np.asarray(mask, dtype=np.float64)
    b = max(1, int(math.ceil(max(a.shape) / max_grid)))
    mb = _block_mean(m, b)
    fb = np.where(mb > 0, _block_mean(a * m, b) / np.where(mb > 0, mb, 1), 0.0)
    vsb = vs * b
    coords = tuple(float(origin_um[i]) + (np.arange(fb.shape[i]) + 0.5) * vsb[i] for i in range(3))
    wsum = mb.sum()
    none = dict(normal=None, uncertainty_deg=None, wavelength_um=None, wavevector_per_um=None, octant_normals=[])
    if not wsum > 0:
        return {**none, "reason": "empty sample"}
    mean = float((fb * mb).sum() / wsum)
    g = mb * (fb - mean)
    if not np.any(np.abs(g) > 1e-12):
        return {**none, "reason": "uniform solid fraction: no lamellae"}
    power = np.abs(np.fft.rfftn(g)) ** 2
    kz = np.fft.fftfreq(g.shape[0], vsb[0])
    ky = np.fft.fftfreq(g.shape[1], vsb[1])
    kx = np.fft.rfftfreq(g.shape[2], vsb[2])
    iz = np.abs(np.fft.fftfreq(g.shape[0]) * g.shape[0])
    iy = np.abs(np.fft.fftfreq(g.shape[1]) * g.shape[1])
    ix = np.arange(kx.size)
    near_dc = (iz[:, None, None] <= 1) & (iy[None, :, None] <= 1) & (ix[None, None, :] <= 1)
    kk = np.sqrt(kz[:, None, None] ** 2 + ky[None, :, None] ** 2 + kx[None, None, :] ** 2)
    power[near_dc | (kk > 0.25 / vsb.max())] = 0
    if not power.max() > 0:
        return {**none, "reason": "no spectral peak"}
    pz, py, px = np.unravel_index(int(np.argmax(power)), power.shape)
    k0 = np.array([kx[px], ky[py], kz[pz]])
    step = 0.5 / (np.array(g.shape[::-1]) * vsb[::-1])  # half an FFT bin, (x, y, z)
    k = _refine(g, coords, k0, step)
    normal = _canonical(k)
    if k @ normal < 0:
        k = -k
    out = dict(normal=normal, wavelength_um=float(1.0 / np.linalg.norm(k)), wavevector_per_um=k,
               uncertainty_deg=None, octant_normals=[], reason=None)
    if octants:
        angles = []
        halves = [(slice(0, n // 2), slice(n // 2, n)) for n in g.shape]
        for sz in halves[0]:
            for sy in halves[1]:
                for sx in halves[2]:
                    mo = mb[sz, sy, sx]
                    if mo.sum() < 0.05 * wsum or min(mo.shape) < 2:
                        continue
                    fo = fb[sz, sy, sx]
                    go = mo * (fo - (fo * mo).sum() / mo.sum())
                    ko = _refine(go, (coords[0][sz], coords[1][sy], coords[2][sx]), k, 2 * step)
                    out["octant_normals"].append(_canonical(ko).tolist())
                    angles.append(axial_angle_deg(ko, normal))
        if len(angles) >= 2:
            out["uncertainty_deg"] = float(np.sqrt(np.mean(np.square(angles)) / len(angles)))
    return out


# ----------------------------------------------------------------------------- tilted binning
@njit(cache=True)
def _box_cdf(t, a, k):
    """Fraction of a box (k non-zero edge projections ``a``) below the plane ``t`` from its lowest vertex."""
    total = 0.0
    for i in range(k):
        total += a[i]
    if t <= 0.0:
        return 0.0
    if t >= total:
        return 1.0
    acc = 0.0
    for v in range(1 << k):
        shift = 0.0
        sign = 1.0
        for i in range(k):
            if (v >> i) & 1:
                shift += a[i]
                sign = -sign
        d = t - shift
        if d > 0.0:
            p = d
            for _ in range(k - 1):
                p *= d
            acc += sign * p
    denom = 1.0
    for i in range(k):
        denom *= a[i] * (i + 1)
    return acc / denom


@njit(cache=True)
def _project_kernel(amount, mask, has_mask, z0, c0, vs, w, a, k, e0, h, solid, vol):
    """Accumulate the exact slab overlaps of every voxel of a (nz, ny, nx) block (module notes)."""
    nz, ny, nx = amount.shape
    nb = solid.size
    span = 0.0
    for i in range(k):
        span += a[i]
    for zi in range(nz):
        sz = (c0[0] + (z0 + zi) * vs[0]) * w[2]
        for yi in range(ny):
            sy = sz + (c0[1] + yi * vs[1]) * w[1]
            for xi in range(nx):
                if has_mask and mask[zi, yi, xi] == 0:
                    continue
                f = float(amount[zi, yi, xi])
                lo = sy + (c0[2] + xi * vs[2]) * w[0] - 0.5 * span
                b0 = int(math.floor((lo - e0) / h))
                b1 = int(math.floor((lo + span - e0) / h))
                if b1 < 0 or b0 >= nb:
                    continue
                if b0 < 0:
                    b0 = 0
                if b1 > nb - 1:
                    b1 = nb - 1
                prev = _box_cdf(e0 + b0 * h - lo, a, k)
                for b in range(b0, b1 + 1):
                    cur = _box_cdf(e0 + (b + 1) * h - lo, a, k)
                    frac = cur - prev
                    prev = cur
                    if frac > 0.0:
                        vol[b] += frac
                        solid[b] += frac * f
    return solid, vol


def projected_profile(volume, normal, edges_um, *, threshold_value=None, mask=None, chunk_z: int = 32):
    """Exact solid and sample volume of a voxel field in slabs normal to ``normal`` (module notes).

    Parameters
    ----------
    volume : Volume
        Binary, fraction, labels or grayscale (then ``threshold_value``: voxels >= it are solid, as ImageJ).
    normal : array_like (3,)
        Unit slab normal (x, y, z).
    edges_um : array_like, shape (B + 1,)
        Uniform slab edges along ``normal`` (position ``r·w``, µm).
    mask : ndarray of bool/uint8 (nz, ny, nx), optional
        The sample; default every voxel.

    Returns
    -------
    solid_um3, sample_um3 : ndarray of float64, shape (B,)
        Solid volume and sample volume of each slab, µm³.
    """
    from ._density import solid_mask

    w = np.asarray(normal, dtype=float).reshape(3)
    w = w / np.linalg.norm(w)
    edges = np.asarray(edges_um, dtype=float)
    nb = edges.size - 1
    h = float(edges[-1] - edges[0]) / nb
    if nb < 1 or not np.allclose(np.diff(edges), h, rtol=1e-6, atol=0):
        raise InputError("tilted slab edges must be uniform and increasing")
    vs = np.asarray(volume.voxel_size_um, float)  # z, y, x
    proj = np.abs(w) * vs[::-1]  # x, y, z edge projections
    ok = proj > _DEGENERATE * vs.max()
    a = np.ascontiguousarray(np.sort(proj[ok])[::-1])
    c0 = np.asarray(volume.origin_um, float) + 0.5 * vs
    solid = np.zeros(nb)
    vol = np.zeros(nb)
    data = volume.data
    dummy = np.ones((1, 1, 1), np.uint8)
    for z0 in range(0, data.shape[0], chunk_z):
        block = np.asarray(data[z0:z0 + chunk_z])
        amount = solid_mask(block, volume.kind, threshold_value)
        m = dummy if mask is None else np.ascontiguousarray((np.asarray(mask[z0:z0 + chunk_z]) != 0).view(np.uint8))
        _project_kernel(np.ascontiguousarray(amount), m, mask is not None, z0, c0, vs, w, a, a.size,
                        float(edges[0]), h, solid, vol)
    vv = float(np.prod(vs))
    return solid * vv, vol * vv


def box_slab_volumes(box_um, normal, edges_um) -> np.ndarray:
    """Exact volume (µm³) of the box ``(x0, x1, y0, y1, z0, z1)`` between consecutive planes ``r·w = edges``."""
    box = np.asarray(box_um, float).reshape(3, 2)
    w = np.asarray(normal, float).reshape(3)
    w = w / np.linalg.norm(w)
    ext = box[:, 1] - box[:, 0]
    proj = ext * np.abs(w)
    ok = proj > _DEGENERATE * ext.max()
    a = np.ascontiguousarray(np.sort(proj[ok])[::-1])
    low = float(np.minimum(box[:, 0] * w, box[:, 1] * w).sum())
    cdf = np.array([_box_cdf(float(e) - low, a, a.size) for e in np.asarray(edges_um, float)])
    return np.diff(cdf) * float(np.prod(ext))


# ----------------------------------------------------------------------------- several walls
def wall_spacing(centres_um, wavelength_hint_um=None):
    """Mean period and its sd from consecutive wall centres (µm).

    Each spacing is divided by the whole number of periods it spans (``round(spacing / hint)``, at
    least 1) so that a missed wall does not double a period. Returns ``(mean, sd)``; ``(None, None)``
    for fewer than two centres, sd None for one spacing.
    """
    c = np.sort(np.asarray(centres_um, float))
    if c.size < 2:
        return None, None
    d = np.diff(c)
    if wavelength_hint_um:
        d = d / np.maximum(1, np.rint(d / wavelength_hint_um))
    return float(d.mean()), (float(d.std(ddof=1)) if d.size > 1 else None)


def _reduced_sums(solid, sample, edges_um, centres_um, wavelength_um: float, bins: int):
    """(ξ edges (bins + 1,), solid (W, bins), sample (W, bins)) of each wall's period about its centre."""
    e = np.asarray(edges_um, float)
    cs = np.concatenate([[0.0], np.cumsum(solid)])
    cv = np.concatenate([[0.0], np.cumsum(sample)])
    xi = np.linspace(-0.5, 0.5, bins + 1)
    pos = np.asarray(centres_um, float).reshape(-1, 1) + xi * wavelength_um
    ds = np.diff(np.interp(pos, e, cs), axis=1)
    dv = np.diff(np.interp(pos, e, cv), axis=1)
    tiny = 1e-9 * max(float(cv[-1]), 1e-300) / max(1, e.size - 1)
    keep = dv > tiny
    return xi, np.where(keep, ds, 0.0), np.where(keep, dv, 0.0)


def reduced_wall_profiles(solid, sample, edges_um, centres_um, wavelength_um: float, bins: int):
    """Per-wall density on one period ``ξ ∈ [−½, ½)`` about each centre.

    Parameters
    ----------
    solid, sample : array_like, shape (F,)
        Solid and sample volume (or any common unit) of each fine slab.
    edges_um : array_like, shape (F + 1,)
    centres_um : array_like, shape (W,)
    wavelength_um : float
    bins : int

    Returns
    -------
    xi_edges : ndarray (bins + 1,)
    density : ndarray (W, bins)
        Solid / sample volume per reduced bin (linear within a fine slab); NaN without sample.
    """
    xi, ds, dv = _reduced_sums(solid, sample, edges_um, centres_um, wavelength_um, bins)
    out = np.full(ds.shape, np.nan)
    np.divide(ds, dv, out=out, where=dv > 0)
    return xi, out


def pooled_wall_profile(solid, sample, edges_um, centres_um, wavelength_um: float, bins: int):
    """The walls' mean density on one period ``ξ ∈ [−½, ½)``: their solid over their sample volume, per bin.

    The mean of the per-wall densities of :func:`reduced_wall_profiles` weighted by each wall's sample
    volume in the bin (a ratio of sums: every µm³ of sample counts once). A wall that the sample's
    outline cuts to a sliver (the corner of a box along a tilted normal, the rim of a cylindrical
    field of view) holds few particles and a noisy density; an unweighted mean gives it the weight
    of a whole wall, this one the weight of its sample.

    Parameters
    ----------
    solid, sample, edges_um, centres_um, wavelength_um, bins
        As :func:`reduced_wall_profiles`.

    Returns
    -------
    xi_edges : ndarray (bins + 1,)
    density : ndarray (bins,)
        Σ solid / Σ sample over the walls per reduced bin; NaN where no wall has sample.
    """
    xi, ds, dv = _reduced_sums(solid, sample, edges_um, centres_um, wavelength_um, bins)
    s, v = ds.sum(axis=0), dv.sum(axis=0)
    out = np.full(bins, np.nan)
    np.divide(s, v, out=out, where=v > 0)
    return xi, out
