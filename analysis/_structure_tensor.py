"""Orientation without segmentation: the structure tensor of a grayscale stack.

For every voxel the gradient ``g`` (Sobel derivatives of the stack as scikit-image does, or
Gaussian derivatives of sd ``sigma_gradient_um``: finite differences attenuate a gradient by
about sin(kh)/(kh) per axis, which bends the normal of fine layers by a few degrees at a 6-voxel
period; Gaussian derivatives of σ ≥ 1 voxel respond isotropically) gives the tensor
``T = G_ρ * (g gᵀ)`` smoothed by a Gaussian of ``sigma_window_um``. Across a platelet the grey
value changes along its normal, so the local normal is the eigenvector of the largest eigenvalue.

Implementation, chosen for memory and speed: the stack is processed in z-slabs with a halo of
4σ voxels, all in float32. Gradients: Sobel (numpy slices) or Gaussian derivatives (numba passes).
The six tensor components are smoothed by 1-D passes (numba, parallel) evaluated only on every
``stride``-th voxel of their axis (exact values on the sampled grid; the products are formed
inside the first pass). Only sampled voxels with solid weight > 0 are decomposed (closed-form
eigenvalues of a symmetric 3×3 matrix, trigonometric method, then the eigenvector as the largest
cross product of two rows of ``T − λI``; tilt and section angle in the same numba kernel).
Statistics are accumulated per slab as weighted angle histograms per position bin, so the full
orientation field is never held. Peak memory ≈ 6 float32 copies of one block (halo included; at most
``max_block_voxels``, blocks about as deep in z as wide in y, x whole) plus the input: 0.9 GB traced at
512³ (benchmarks/results_profile.md, with the earlier 32 M-voxel slabs).
Compared with ``skimage.feature.structure_tensor`` + ``numpy.linalg.eigh`` on the same σ and
Sobel derivatives (``sigma_gradient_um = 0``) the angles agree within float32 rounding away
from the stack borders (benchmarks/bench_profile.py measures both).
"""

from __future__ import annotations

import numba
import numpy as np

from ._density import axis_index, solid_mask
from ._errors import InputError
from ._numba import njit
from ._orientation import _axial_from_sums, fwhm_from_histogram

__all__ = ["structure_tensor_orientation", "structure_tensor_normals"]

_STEP_DEG = 0.1


@njit(cache=True, parallel=True)
def _largest_eigvec(t):  # t: (M, 6) float32 as (zz, zy, zx, yy, yx, xx) → (M, 3) float32 (z, y, x)
    """Unit eigenvector of the largest eigenvalue; NaN where it is undefined: a zero tensor (no
    gradient within the window: inside a uniform region), an isotropic one, or a repeated largest
    eigenvalue."""
    m = t.shape[0]
    out = np.empty((m, 3), dtype=np.float32)
    for i in numba.prange(m):
        a00, a01, a02 = float(t[i, 0]), float(t[i, 1]), float(t[i, 2])
        a11, a12, a22 = float(t[i, 3]), float(t[i, 4]), float(t[i, 5])
        p1 = a01 * a01 + a02 * a02 + a12 * a12
        q = (a00 + a11 + a22) / 3.0
        b00, b11, b22 = a00 - q, a11 - q, a22 - q
        p2 = b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * p1
        if not q > 0.0 or p2 <= 1e-30 * (q * q + 1e-300):
            out[i, 0] = np.nan
            out[i, 1] = np.nan
            out[i, 2] = np.nan
            continue
        p = np.sqrt(p2 / 6.0)
        det = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02))
        r = det / (2.0 * p * p * p)
        r = min(1.0, max(-1.0, r))
        lam = q + 2.0 * p * np.cos(np.arccos(r) / 3.0)  # largest eigenvalue
        r0 = (a00 - lam, a01, a02)
        r1 = (a01, a11 - lam, a12)
        r2 = (a02, a12, a22 - lam)
        c01 = (r0[1] * r1[2] - r0[2] * r1[1], r0[2] * r1[0] - r0[0] * r1[2], r0[0] * r1[1] - r0[1] * r1[0])
        c02 = (r0[1] * r2[2] - r0[2] * r2[1], r0[2] * r2[0] - r0[0] * r2[2], r0[0] * r2[1] - r0[1] * r2[0])
        c12 = (r1[1] * r2[2] - r1[2] * r2[1], r1[2] * r2[0] - r1[0] * r2[2], r1[0] * r2[1] - r1[1] * r2[0])
        d01 = c01[0] * c01[0] + c01[1] * c01[1] + c01[2] * c01[2]
        d02 = c02[0] * c02[0] + c02[1] * c02[1] + c02[2] * c02[2]
        d12 = c12[0] * c12[0] + c12[1] * c12[1] + c12[2] * c12[2]
        if d01 >= d02 and d01 >= d12:
            v, d = c01, d01
        elif d02 >= d12:
            v, d = c02, d02
        else:
            v, d = c12, d12
        if not d > 0.0:
            out[i, 0] = np.nan
            out[i, 1] = np.nan
            out[i, 2] = np.nan
            continue
        s = 1.0 / np.sqrt(d)
        out[i, 0] = v[0] * s
        out[i, 1] = v[1] * s
        out[i, 2] = v[2] * s
    return out


def _sigmas_vox(sigma_um, voxel_size_um):
    return tuple(float(sigma_um) / v for v in voxel_size_um)


def _gaussian_weights(sigma: float, truncate: float = 4.0) -> np.ndarray:
    """1-D Gaussian weights exactly as ``scipy.ndimage.gaussian_filter1d`` builds them."""
    if sigma <= 0:
        return np.ones(1)
    radius = int(truncate * float(sigma) + 0.5)
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    w = np.exp(-0.5 / (sigma * sigma) * x * x)
    return w / w.sum()


@njit(cache=True, parallel=True)
def _pass_x_product(ga, gb, w, stride):
    """Smooth ``ga·gb`` along x (edge values repeated) and keep every ``stride``-th x."""
    nz, ny, nx = ga.shape
    r = (w.size - 1) // 2
    nxo = (nx + stride - 1) // stride
    out = np.empty((nz, ny, nxo), dtype=np.float32)
    for z in numba.prange(nz):
        row = np.empty(nx, dtype=np.float64)
        for y in range(ny):
            for x in range(nx):
                row[x] = np.float64(ga[z, y, x]) * np.float64(gb[z, y, x])
            for i in range(nxo):
                c = i * stride
                acc = 0.0
                for k in range(-r, r + 1):
                    xx = min(max(c + k, 0), nx - 1)
                    acc += w[k + r] * row[xx]
                out[z, y, i] = acc
    return out


@njit(cache=True, parallel=True)
def _pass_y(a, w, stride):
    """Smooth along y (edge values repeated) and keep every ``stride``-th y."""
    nz, ny, nx = a.shape
    r = (w.size - 1) // 2
    nyo = (ny + stride - 1) // stride
    out = np.empty((nz, nyo, nx), dtype=np.float32)
    for z in numba.prange(nz):
        acc = np.empty(nx, dtype=np.float64)
        for j in range(nyo):
            c = j * stride
            acc[:] = 0.0
            for k in range(-r, r + 1):
                yy = min(max(c + k, 0), ny - 1)
                wk = w[k + r]
                for x in range(nx):
                    acc[x] += wk * a[z, yy, x]
            for x in range(nx):
                out[z, j, x] = acc[x]
    return out


@njit(cache=True, parallel=True)
def _pass_z(a, w, start, stop, stride):
    """Smooth along z (edge values repeated) and keep z = start, start + stride, … < stop."""
    nz, ny, nx = a.shape
    r = (w.size - 1) // 2
    nzo = (stop - start + stride - 1) // stride
    out = np.empty((nzo, ny, nx), dtype=np.float32)
    for m in numba.prange(nzo):
        c = start + m * stride
        acc = np.zeros((ny, nx), dtype=np.float64)
        for k in range(-r, r + 1):
            zz = min(max(c + k, 0), nz - 1)
            wk = w[k + r]
            for y in range(ny):
                for x in range(nx):
                    acc[y, x] += wk * a[zz, y, x]
        for y in range(ny):
            for x in range(nx):
                out[m, y, x] = acc[y, x]
    return out


@njit(cache=True, parallel=True)
def _pass_x(a, w):
    """Correlate along x with weights ``w`` (edge values repeated)."""
    nz, ny, nx = a.shape
    r = (w.size - 1) // 2
    out = np.empty((nz, ny, nx), dtype=np.float32)
    for z in numba.prange(nz):
        for y in range(ny):
            for i in range(nx):
                acc = 0.0
                for k in range(-r, r + 1):
                    acc += w[k + r] * a[z, y, min(max(i + k, 0), nx - 1)]
                out[z, y, i] = acc
    return out


def _derivative_weights(sigma: float, truncate: float = 4.0) -> np.ndarray:
    """Correlation weights of the first derivative of a Gaussian, as ``gaussian_filter1d(order=1)``."""
    radius = int(truncate * float(sigma) + 0.5)
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    phi = np.exp(-0.5 / (sigma * sigma) * x * x)
    phi /= phi.sum()
    return x / (sigma * sigma) * phi


def _sobel3(f):
    """Sobel derivatives (gz, gy, gx) with repeated edges, as ``scipy.ndimage.sobel(mode="nearest")``."""
    fp = np.pad(f, 1, mode="edge")
    sx = fp[:, :, :-2] + 2 * fp[:, :, 1:-1] + fp[:, :, 2:]
    dx = fp[:, :, 2:] - fp[:, :, :-2]
    del fp
    t = dx[:, :-2] + 2 * dx[:, 1:-1] + dx[:, 2:]
    del dx
    gx = t[:-2] + 2 * t[1:-1] + t[2:]
    t = sx[:, 2:] - sx[:, :-2]
    gy = t[:-2] + 2 * t[1:-1] + t[2:]
    t = sx[:, :-2] + 2 * sx[:, 1:-1] + sx[:, 2:]
    del sx
    gz = t[2:] - t[:-2]
    return [gz, gy, gx]


def _gaussian_gradient(f, sg):
    """Gaussian-derivative gradient (gz, gy, gx): derivative weights along one axis, Gaussian along the others."""
    nz = f.shape[0]
    g = []
    for axis in range(3):
        w = [(_derivative_weights(s) if a == axis else _gaussian_weights(s)) for a, s in enumerate(sg)]
        c = _pass_x(f, w[2])
        c = _pass_y(c, w[1], 1)
        g.append(_pass_z(c, w[0], 0, nz, 1))
    return g


def _tensor_block(block, sg, sw, stride: int = 1, core: slice | None = None):
    """Six smoothed tensor components (zz, zy, zx, yy, yx, xx) of a float32 block.

    The window is three 1-D Gaussian passes (x, y, z; weights and edge handling as
    ``scipy.ndimage.gaussian_filter(mode="nearest", truncate=4)``), each evaluated only on every
    ``stride``-th sample of its axis (and z only inside ``core``). A 1-D pass acts along its own
    axis, so the values kept are exactly those of the full-resolution smoothed tensor, at a cost of
    N/s + N/s² + N/s³ instead of 3N; the products ``g_a g_b`` are formed inside the x pass and never
    stored at full resolution.
    """
    f = np.ascontiguousarray(block, dtype=np.float32)
    core = core or slice(0, f.shape[0])
    if all(s > 0 for s in sg):  # Gaussian derivatives: isotropic response, no direction bias
        g = _gaussian_gradient(f, sg)
    else:  # Sobel, as skimage.feature.structure_tensor
        g = _sobel3(f)
    wz, wy, wx = (_gaussian_weights(s) for s in sw)
    comps = []
    for a, b in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)):
        c = _pass_x_product(g[a], g[b], wx, stride)
        c = _pass_y(c, wy, stride)
        comps.append(_pass_z(c, wz, core.start, core.stop, stride))
    return comps


@njit(cache=True, parallel=True)
def _orient_kernel(t, w_zyx, u_zyx):
    """Tilt (deg, to the unit wall normal ``w_zyx``) and folded section angle ``atan2(v·u, v·w)`` (deg)
    of each tensor (M, 6); NaN where the normal is undefined (see :func:`_largest_eigvec`)."""
    v = _largest_eigvec(t)
    m = v.shape[0]
    tilt = np.empty(m, dtype=np.float32)
    sec = np.empty(m, dtype=np.float32)
    for i in numba.prange(m):
        na = float(v[i, 0]) * w_zyx[0] + float(v[i, 1]) * w_zyx[1] + float(v[i, 2]) * w_zyx[2]
        nb = float(v[i, 0]) * u_zyx[0] + float(v[i, 1]) * u_zyx[1] + float(v[i, 2]) * u_zyx[2]
        if np.isnan(na):
            tilt[i] = np.nan
            sec[i] = np.nan
            continue
        c = min(1.0, abs(na))
        tilt[i] = np.degrees(np.arccos(c))
        a = np.degrees(np.arctan2(nb, na))
        a = (a + 90.0) % 180.0 - 90.0
        if a <= -90.0:
            a += 180.0
        sec[i] = a
    return tilt, sec


def structure_tensor_normals(data, *, voxel_size, sigma_window_um: float, sigma_gradient_um: float = 0.0,
                             mask=None) -> np.ndarray:
    """Per-voxel normals (x, y, z components), shape (M, 3), of the voxels where ``mask`` is set.

    Whole-array version (for tests and small stacks); see :func:`structure_tensor_orientation`
    for the chunked statistics. Rows are NaN where the normal is undefined (no gradient within the
    window, e.g. inside a uniform region, or an isotropic tensor).
    """
    from ._volume import validate_voxel_size

    vs = validate_voxel_size(voxel_size)
    comps = _tensor_block(np.asarray(data), _sigmas_vox(sigma_gradient_um, vs), _sigmas_vox(sigma_window_um, vs))
    sel = np.ones(np.shape(data), bool) if mask is None else np.asarray(mask, bool)
    t = np.stack([c[sel] for c in comps], axis=1)
    v = _largest_eigvec(np.ascontiguousarray(t))
    return v[:, ::-1].astype(np.float64)  # (z, y, x) → (x, y, z)


def structure_tensor_orientation(volume, *, axis="x", edges_um, sigma_window_um: float = 2.0,
                                 sigma_gradient_um: float = 0.0, threshold_value=None, weights_kind=None,
                                 chunk_z: int | None = None, stride: int | None = None,
                                 max_samples: int = 200_000, progress_bar=None, frame=None, mask=None,
                                 max_block_voxels: int = 2**26) -> dict:
    """Orientation statistics of a grayscale stack from its structure tensor, weighted by solid fraction.

    Parameters
    ----------
    volume : Volume
        Grayscale (or fraction/binary) stack.
    axis : {"x", "y", "z"}
        Wall-normal axis.
    edges_um : array_like, shape (B + 1,)
        Position bins along ``axis`` (or ``frame``'s normal: positions ``r·w``), µm.
    sigma_window_um, sigma_gradient_um : float
        Tensor window and gradient pre-smoothing (Gaussian sd), µm.
    threshold_value : float, optional
        Grey value above which a voxel is solid (weight 1); grayscale stacks need it.
    weights_kind : str, optional
        Override ``volume.kind`` for the weights (``fraction`` uses the values as weights).
    chunk_z : int, optional
        z-slices per slab (default: blocks about as deep in z as wide in y, within ``max_block_voxels``).
    max_block_voxels : int
        Largest block read at once, halos included: a slab whose halo-padded size exceeds it goes in
        y-strips (with the same halo), so that memory does not grow with the stack's cross-section
        (a 2048² plane: 44 halo-padded slices are 185 M voxels). The tensor at every sample is the same
        bit for bit (the halo covers both filters' support); the sums differ at round-off and the
        per-sample arrays are another random draw.
    stride : int, optional
        Orientation evaluated on every ``stride``-th voxel per axis (exact tensor values there, see
        ``_tensor_block``); default ``floor(σ_window)`` voxels clipped to 1–4: the smoothed field
        varies on the scale of its window, so sampling at ≤ σ loses nothing of the statistics.
    max_samples : int
        Voxel samples kept for the per-sample tilt / section-angle arrays.
    frame : (w, u), optional
        Unit wall normal and in-section direction (x, y, z) for a wall at any orientation
        (:func:`analysis.wall_frame`); overrides ``axis``.
    mask : array (nz, ny, nx), optional
        The sample: voxels where it is 0 carry no weight.

    Returns
    -------
    dict
        ``weight`` (B,), ``mean_deg`` (B,), ``fwhm_deg`` (B,) (NaN where undefined), ``hist`` (B, 1800)
        weighted histograms of the section angle on (−90, 90], global ``tilt_mean_deg``,
        ``cos2_mean``, ``order_parameter_S``, ``section_mean_deg``, ``section_fwhm_deg``,
        ``fwhm_reason``; ``mean_deg`` and ``section_mean_deg`` are axial (doubled-angle) means of the
        section angle (:func:`analysis.axial_mean_deg`); and ``tilt_deg`` / ``section_angle_deg`` samples. Only samples with an
        interface within the window count (a zero or isotropic tensor has no normal); with none
        the global values are None and ``fwhm_reason`` starts with "no interfaces".
    """
    if frame is None:
        ax = axis_index(axis)
        w_xyz, u_xyz = np.eye(3)[ax], np.eye(3)[(ax + 1) % 3]
    else:
        ax = None
        w_xyz, u_xyz = (np.asarray(v, dtype=float).reshape(3) for v in frame)
    w_zyx, u_zyx = np.ascontiguousarray(w_xyz[::-1]), np.ascontiguousarray(u_xyz[::-1])
    edges = np.asarray(edges_um, dtype=float)
    nb = edges.size - 1
    vs = volume.voxel_size_um
    if sigma_window_um <= 0:
        raise InputError(f"structure-tensor window must be > 0 µm, got {sigma_window_um!r}")
    sg, sw = _sigmas_vox(sigma_gradient_um, vs), _sigmas_vox(sigma_window_um, vs)
    if stride is None:
        stride = int(max(1, min(4, np.floor(min(sw)))))
    halo = int(np.ceil(4.0 * (sg[0] + sw[0]))) + 2
    data = volume.data
    nz, ny, nx = (int(n) for n in data.shape)
    halo_y = -(-halo // stride) * stride
    if chunk_z is None:
        # blocks square in z and y (the fewest halo voxels per core voxel) within max_block_voxels; a thin
        # slab of a large plane spends most of its filtering on its halos (8 slices + 2 × 18 at 2048²)
        edge = int(np.sqrt(max_block_voxels / max(1, nx))) - 2 * max(halo, halo_y)
        chunk_z = int(min(nz, max(8, edge)))
    chunk_z = max(stride, chunk_z - chunk_z % stride)  # slabs start on the sampling grid
    kind = weights_kind or volume.kind
    if kind == "grayscale" and threshold_value is None:
        raise InputError("a grayscale stack needs a threshold for the solid weights")
    nang = int(round(180 / _STEP_DEG))
    hist = np.zeros(nb * nang)
    wsum = np.zeros(nb)
    csum = np.zeros(nb)  # Σ w cos 2θ and Σ w sin 2θ per bin: the axial (doubled-angle) mean
    ssum = np.zeros(nb)
    tot_w = tot_cos2 = tot_tilt = 0.0
    n_solid = 0
    samples_tilt, samples_sec = [], []
    rng = np.random.default_rng(0)
    if ax is not None:
        arr_axis = 2 - ax
        bin_of = np.searchsorted(edges, volume.axis_centers_um(arr_axis), side="right") - 1
        bin_of[(bin_of < 0) | (bin_of >= nb)] = -1
    n_samples_est = max(1, int(np.prod([-(-n // stride) for n in data.shape])))
    keep_p = min(1.0, 2.0 * max_samples / n_samples_est)
    # y-strips when a halo-padded slab is too large: strip edges and halos on the sampling grid
    rows = max(1, max_block_voxels // max(1, (chunk_z + 2 * halo) * nx) - 2 * halo_y)
    chunk_y = ny if (chunk_z + 2 * halo) * ny * nx <= max_block_voxels else max(stride, rows - rows % stride)
    blocks = [(z0, y0) for z0 in range(0, nz, chunk_z) for y0 in range(0, ny, chunk_y)]
    if progress_bar is not None:
        blocks = progress_bar(blocks, desc="structure tensor", unit="block")
    for z0, y0 in blocks:
        z1, y1 = min(nz, z0 + chunk_z), min(ny, y0 + chunk_y)
        a0, a1 = max(0, z0 - halo), min(nz, z1 + halo)
        b0, b1 = max(0, y0 - halo_y), min(ny, y1 + halo_y)
        raw = np.asarray(data[a0:a1, b0:b1])
        core = slice(z0 - a0, z1 - a0)
        w = solid_mask(raw[core, y0 - b0:y1 - b0][::stride, ::stride, ::stride], kind,
                       threshold_value).astype(np.float32)
        if mask is not None:
            w *= (np.asarray(mask[z0:z1, y0:y1])[::stride, ::stride, ::stride] != 0)
        sel = w > 0
        if not sel.any():
            continue
        comps = _tensor_block(raw, sg, sw, stride, core)
        ys = slice((y0 - b0) // stride, (y0 - b0) // stride + w.shape[1])  # the strip's core samples
        t = np.empty((int(sel.sum()), 6), dtype=np.float32)
        for j, c in enumerate(comps):
            t[:, j] = c[:, ys][sel]
        del comps
        tilt, sec = _orient_kernel(t, w_zyx, u_zyx)
        del t
        ok = np.isfinite(tilt)  # samples with an interface within the window
        n_solid += int(ok.size)
        ww = w[sel].astype(np.float64)[ok]
        where = np.nonzero(sel)
        tilt, sec = tilt[ok], sec[ok]
        if tilt.size == 0:
            continue
        if ax is not None:
            b = bin_of[(where[arr_axis] * stride + (z0, y0, 0)[arr_axis])[ok]]
        else:  # position r·w of each sample's voxel centre
            s_pos = np.zeros(int(ok.sum()))
            for i, off in enumerate((z0, y0, 0)):
                centre = volume.origin_um[i] + ((where[i][ok] * stride + off) + 0.5) * vs[i]
                s_pos += centre * w_zyx[i]
            b = np.searchsorted(edges, s_pos, side="right") - 1
            b[(b < 0) | (b >= nb)] = -1
        inside = b >= 0
        ai = np.minimum(((sec + 90.0) / _STEP_DEG).astype(np.int64), nang - 1)
        hist += np.bincount(b[inside] * nang + ai[inside], weights=ww[inside], minlength=nb * nang)
        wsum += np.bincount(b[inside], weights=ww[inside], minlength=nb)
        two = np.radians(2.0 * sec.astype(np.float64))
        csum += np.bincount(b[inside], weights=(ww * np.cos(two))[inside], minlength=nb)
        ssum += np.bincount(b[inside], weights=(ww * np.sin(two))[inside], minlength=nb)
        cos_t = np.cos(np.radians(tilt.astype(np.float64)))
        tot_w += ww.sum()
        tot_cos2 += float(np.dot(ww, cos_t * cos_t))
        tot_tilt += float(np.dot(ww, tilt))
        keep = rng.random(tilt.size) < keep_p
        samples_tilt.append(tilt[keep].astype(np.float64))
        samples_sec.append(sec[keep].astype(np.float64))
    hist = hist.reshape(nb, nang)
    mean = np.asarray(_axial_from_sums(csum, ssum, wsum), dtype=float).reshape(nb)
    fwhm = np.full(nb, np.nan)
    for i in np.flatnonzero(wsum > 0):
        f, _, _ = fwhm_from_histogram(hist[i], step_deg=_STEP_DEG, bandwidth_deg=0.5)
        if f is not None:
            fwhm[i] = f
    total_hist = hist.sum(axis=0)
    sec_fwhm, reason, _ = fwhm_from_histogram(total_hist, step_deg=_STEP_DEG, bandwidth_deg=0.5)
    if not tot_w > 0 and n_solid > 0:
        reason = "no interfaces: the structure tensor is zero at every solid sample (uniform stack), no orientation"
    centres = -90 + (np.arange(nang) + 0.5) * _STEP_DEG
    has = tot_w > 0
    cos2 = tot_cos2 / tot_w if has else None
    return dict(
        weight=wsum, mean_deg=mean, fwhm_deg=fwhm, hist=hist,
        tilt_mean_deg=tot_tilt / tot_w if has else None,
        cos2_mean=cos2,
        order_parameter_S=(3 * cos2 - 1) / 2 if has else None,
        section_mean_deg=_global_axial_mean(centres, total_hist) if has else None,
        section_fwhm_deg=sec_fwhm, fwhm_reason=reason,
        tilt_deg=np.concatenate(samples_tilt) if samples_tilt else np.zeros(0),
        section_angle_deg=np.concatenate(samples_sec) if samples_sec else np.zeros(0),
    )


def _global_axial_mean(centres_deg, hist):
    """Axial mean (deg) of a weighted histogram of section angles, None when it cancels (isotropic)."""
    two = np.radians(2.0 * centres_deg)
    m = _axial_from_sums(np.dot(hist, np.cos(two)), np.dot(hist, np.sin(two)), hist.sum())
    return None if not np.isfinite(m) else float(m)
