"""Grey values before segmentation: histogram, noise estimate, denoising and global thresholds.

Everything here works on raw voxel values (8/16-bit integers or finite floats). The
histogram and the noise estimate are one global pass (block by block, so that lazy
stacks larger than memory work); denoising is local (a filter with a finite support,
applied with halos by :mod:`tomocompare._chunked`).

Relation to ImageJ
------------------
ImageJ's ``setAutoThreshold("Otsu dark")`` builds a 256-bin histogram of the 8-bit image
(for 16-bit data: 256 bins between the stack's min and max) and picks the bin ``k`` that
maximises the between-class variance ``w0 w1 (mu0 - mu1)^2``; voxels in bins ``> k`` are
foreground. :func:`skimage.filters.threshold_otsu` on the same 256-bin histogram returns
the centre of that same bin ``k`` (foreground is ``value > threshold``), so the two agree
to the bin. ImageJ's *Default* method is IsoData (iterative intermeans), available here as
``"isodata"``. :func:`tomocompare.segment.segment` computes the threshold on the 256-bin
histogram of the *denoised* stack (bins spanning the raw min..max, as ImageJ bins a 32-bit
image after a Gaussian blur) and applies it to the denoised values.
"""

from __future__ import annotations

import numba
import numpy as np

from analysis import InputError
from analysis._numba import njit

__all__ = ["histogram_stats", "compute_threshold", "estimate_noise_sigma", "gaussian3d", "denoise_block",
           "THRESHOLD_METHODS", "DENOISE_METHODS", "auto_gaussian_sigma", "hist_block", "class_means"]

THRESHOLD_METHODS = ("otsu", "midpoint", "isodata", "li", "triangle")
DENOISE_METHODS = ("auto", "none", "gaussian", "median", "nl-means")
NBINS = 256


def _iter_slabs(data, slab: int = 32):
    nz = data.shape[0]
    for z0 in range(0, nz, slab):
        yield z0, np.asarray(data[z0:min(nz, z0 + slab)])


def histogram_stats(data, *, source=None, progress_bar=None) -> dict:
    """One pass over the stack: min, max, 256-bin histogram, a subsample, a noise estimate.

    Parameters
    ----------
    data : array_like, shape (nz, ny, nx)
        numpy, dask, zarr or h5py array of raw values.
    source : str, optional
        Named in error messages.

    Returns
    -------
    dict
        ``min``, ``max`` (raw units), ``hist`` (int64, 256), ``edges`` (257), ``sample``
        (float32 subsample of ≤ 2**22 values, deterministic), ``mean`` (of every voxel),
        ``noise_sigma`` (raw units).

    Raises
    ------
    InputError
        NaN or inf values (naming the first slice holding one), or a constant stack.
    """
    nz = data.shape[0]
    lo, hi = np.inf, -np.inf
    step = max(1, int(round((np.prod(data.shape) / 2**22) ** (1 / 3))))
    samples = []
    for z0, slab in _iter_slabs(data):
        if slab.dtype.kind == "f":
            bad = ~np.isfinite(slab)
            if bad.any():
                z = z0 + int(np.nonzero(bad.any(axis=(1, 2)))[0][0])
                v = slab[z - z0][bad[z - z0]][0]
                raise InputError(f"value {v} is not finite (NaN/inf in a float stack)", file=source, slice_=z)
        lo, hi = min(lo, float(slab.min())), max(hi, float(slab.max()))
        first = (-z0) % step
        samples.append(slab[first::step, ::step, ::step].astype(np.float32).ravel())
    if not hi > lo:
        raise InputError(f"constant image (every voxel = {lo:g}): no threshold exists", file=source)
    hist = np.zeros(NBINS, np.int64)
    edges = np.linspace(lo, hi, NBINS + 1)
    total = 0.0
    for _, slab in _iter_slabs(data):
        hist += _hist256(slab.reshape(-1), lo, hi)
        total += float(slab.sum(dtype=np.float64))
    zs = np.unique(np.linspace(0, nz - 1, min(nz, 16)).round().astype(int))
    noise = estimate_noise_sigma(np.stack([np.asarray(data[z]) for z in zs]))
    return {"min": lo, "max": hi, "hist": hist, "edges": edges, "sample": np.concatenate(samples),
            "mean": total / float(np.prod(data.shape)), "noise_sigma": noise}


@njit(cache=True, nogil=True)
def _hist256(values, lo, hi):
    out = np.zeros(256, np.int64)
    scale = 256.0 / (hi - lo)
    for i in range(values.size):
        b = int((values[i] - lo) * scale)
        if b >= 256:
            b = 255
        elif b < 0:
            b = 0
        out[b] += 1
    return out


def hist_block(values, lo: float, hi: float) -> np.ndarray:
    """256-bin histogram (int64) of ``values`` over [lo, hi]; values outside go to the end bins."""
    return _hist256(np.ascontiguousarray(values).reshape(-1), float(lo), float(hi))


def estimate_noise_sigma(slices) -> float:
    """Standard deviation of white noise in raw units, from 2D slices (z, y, x).

    Immerkaer's Laplacian-difference mask ``[[1,-2,1],[-2,4,-2],[1,-2,1]]`` cancels
    linear grey-value trends; its response to white noise of sd σ has sd 6σ. The median
    absolute response (×1.4826 for a Gaussian) instead of Immerkaer's mean makes edges of
    particles count as outliers rather than noise.
    """
    a = np.asarray(slices, dtype=np.float64)
    if a.shape[1] < 3 or a.shape[2] < 3:
        return 0.0
    r = (a[:, :-2, :-2] - 2 * a[:, :-2, 1:-1] + a[:, :-2, 2:]
         - 2 * a[:, 1:-1, :-2] + 4 * a[:, 1:-1, 1:-1] - 2 * a[:, 1:-1, 2:]
         + a[:, 2:, :-2] - 2 * a[:, 2:, 1:-1] + a[:, 2:, 2:])
    return float(1.4826 * np.median(np.abs(r)) / 6.0)


def compute_threshold(method, stats: dict, *, source=None) -> float:
    """Global threshold in raw units; foreground is ``value > threshold``.

    Parameters
    ----------
    method : {"otsu", "midpoint", "isodata", "li", "triangle"} or float
        Otsu, midpoint (half-way between the class modes, volume-preserving for blurred
        edges), IsoData (ImageJ *Default*) and triangle work on the 256-bin histogram of
        :func:`histogram_stats`; Li iterates on the deterministic subsample.
    stats : dict
        From :func:`histogram_stats`.
    """
    from skimage import filters

    centers = 0.5 * (stats["edges"][:-1] + stats["edges"][1:])
    hist = (stats["hist"], centers)
    if isinstance(method, str):
        m = method.lower()
        if m == "otsu":
            t = filters.threshold_otsu(hist=hist, nbins=NBINS)
        elif m == "midpoint":
            t = _midpoint(stats["hist"], centers, filters.threshold_otsu(hist=hist, nbins=NBINS))
        elif m == "isodata":
            t = filters.threshold_isodata(hist=hist, nbins=NBINS)
        elif m == "li":
            t = filters.threshold_li(stats["sample"])
        elif m == "triangle":
            t = _triangle(stats["hist"], centers)
        else:
            try:
                t = float(method)
            except ValueError:
                raise InputError(f"unknown threshold {method!r}; valid: {list(THRESHOLD_METHODS)} or a number",
                                 file=source) from None
    else:
        t = float(method)
    if not np.isfinite(t):
        raise InputError(f"threshold {t!r} is not finite", file=source)
    if not stats["min"] <= t < stats["max"]:
        raise InputError(f"threshold {t:g} lies outside the data range [{stats['min']:g}, {stats['max']:g}):"
                         " every voxel would be one class", file=source)
    return float(t)


def _midpoint(hist, centers, split) -> float:
    """Half-way between the modes (peaks) of the two classes that ``split`` (Otsu) separates.

    A blurred step edge crosses the level half-way between its plateaus at the true edge
    (symmetric PSF, flat face), so this threshold preserves volume; Otsu and IsoData put the
    threshold between the class *means*, which partial-volume voxels pull towards each other
    and which follow the class sizes. The histogram is smoothed over 5 bins before peak picking.
    """
    h = np.convolve(hist.astype(np.float64), np.ones(5) / 5, mode="same")
    lo = centers <= split
    if not lo.any() or lo.all():
        return float(split)
    p0 = centers[lo][int(np.argmax(h[lo]))]
    p1 = centers[~lo][int(np.argmax(h[~lo]))]
    return float(0.5 * (p0 + p1))


def _triangle(hist, centers) -> float:
    """Zack's triangle method on a histogram (as skimage's, without needing the image)."""
    hist = hist.astype(np.float64)
    nz = np.nonzero(hist)[0]
    first, last = int(nz[0]), int(nz[-1])
    peak = int(np.argmax(hist))
    flip = (peak - first) < (last - peak)  # long tail on the right: flip so the tail is on the left
    if flip:
        hist = hist[::-1]
        first, last, peak = hist.size - 1 - last, hist.size - 1 - first, hist.size - 1 - peak
    width = peak - first
    if width <= 0:
        return float(centers[peak])
    x = np.arange(width)
    y = hist[x + first]
    h = hist[peak]
    # distance of (x, y) to the line from (0, 0) to (width, h), up to a constant factor
    d = h * x - width * y
    k = int(np.argmax(d)) + first
    if flip:
        k = hist.size - 1 - k
    return float(centers[k])


def class_means(stats: dict, threshold: float) -> tuple[float, float]:
    """Mean raw value below and above ``threshold`` from the histogram."""
    centers = 0.5 * (stats["edges"][:-1] + stats["edges"][1:])
    h = stats["hist"].astype(np.float64)
    lo = centers <= threshold
    m0 = float((h[lo] * centers[lo]).sum() / max(h[lo].sum(), 1))
    m1 = float((h[~lo] * centers[~lo]).sum() / max(h[~lo].sum(), 1))
    return m0, m1


def auto_gaussian_sigma(snr: float) -> float:
    """Gaussian σ (voxels) that lifts a per-voxel SNR to about 20.

    A normalised 3D Gaussian of σ voxels lowers white noise by ``(2 sqrt(pi) σ)^1.5``;
    σ = (20/SNR)^(2/3) / (2 sqrt(pi)), clipped to [0.5, 3]. Returns 0 (no filter) when
    SNR ≥ 30.
    """
    if not np.isfinite(snr) or snr >= 30:
        return 0.0
    return float(np.clip((20.0 / max(snr, 1e-3)) ** (2 / 3) / (2 * np.sqrt(np.pi)), 0.5, 3.0))


# ------------------------------------------------------------------- filters
def _gauss_weights(sigma: float) -> np.ndarray:
    r = max(1, int(np.ceil(3.0 * sigma)))
    x = np.arange(-r, r + 1, dtype=np.float64)
    w = np.exp(-0.5 * (x / sigma) ** 2)
    return (w / w.sum()).astype(np.float32)


def gaussian_radius(sigma: float) -> int:
    """Half-width in voxels of the kernel :func:`gaussian3d` uses (3σ, at least 1)."""
    return 0 if sigma <= 0 else max(1, int(np.ceil(3.0 * sigma)))


@njit(cache=True, nogil=True, inline="always")
def _reflect(i, n):
    # scipy 'reflect' (d c b a | a b c d), valid for |overhang| <= n
    if i < 0:
        return -i - 1
    if i >= n:
        return 2 * n - i - 1
    return i


@njit(cache=True, nogil=True, parallel=True)
def _conv_axis0(a, w, out):
    nz, ny, nx = a.shape
    r = (w.size - 1) // 2
    for z in numba.prange(nz):
        for y in range(ny):
            for x in range(nx):
                out[z, y, x] = 0.0
        for k in range(w.size):
            zz = _reflect(z + k - r, nz)
            wk = w[k]
            for y in range(ny):
                for x in range(nx):
                    out[z, y, x] += wk * a[zz, y, x]


@njit(cache=True, nogil=True, parallel=True)
def _conv_axis1(a, w, out):
    nz, ny, nx = a.shape
    r = (w.size - 1) // 2
    for z in numba.prange(nz):
        for y in range(ny):
            for x in range(nx):
                out[z, y, x] = 0.0
            for k in range(w.size):
                yy = _reflect(y + k - r, ny)
                wk = w[k]
                for x in range(nx):
                    out[z, y, x] += wk * a[z, yy, x]


@njit(cache=True, nogil=True, parallel=True, fastmath=True, error_model="numpy")
def _conv_axis2(a, w, out):
    nz, ny, nx = a.shape
    r = (w.size - 1) // 2
    m = nx - 2 * r
    for z in numba.prange(nz):
        for y in range(ny):
            row = a[z, y]
            dst = out[z, y]
            for x in range(nx):
                dst[x] = 0.0
            if m > 0:  # interior: contiguous slices, vectorised
                d = dst[r: nx - r]
                for k in range(w.size):
                    wk = w[k]
                    src = row[k: k + m]
                    for x in range(m):
                        d[x] += wk * src[x]
            for x in range(nx):
                if r <= x < nx - r:
                    continue
                s = np.float32(0.0)
                for k in range(w.size):
                    s += w[k] * row[_reflect(x + k - r, nx)]
                dst[x] = s


def gaussian3d(a: np.ndarray, sigma: float) -> np.ndarray:
    """Separable Gaussian of σ voxels (kernel ±3σ, reflecting borders), float32 in and out.

    Same boundary rule as ``scipy.ndimage.gaussian_filter(mode="reflect")``; about 3× faster
    on two cores because the kernels run over whole contiguous rows.
    """
    a = np.ascontiguousarray(a, dtype=np.float32)
    if sigma <= 0:
        return a.copy()
    w = _gauss_weights(float(sigma))
    if min(a.shape) <= (w.size - 1) // 2:
        from scipy import ndimage as ndi

        return ndi.gaussian_filter(a, sigma, truncate=3.0, mode="reflect").astype(np.float32)
    t1 = np.empty_like(a)
    t2 = np.empty_like(a)
    _conv_axis2(a, w, t1)
    _conv_axis1(t1, w, t2)
    _conv_axis0(t2, w, t1)
    return t1


def denoise_block(block: np.ndarray, method: str, strength: float, noise_sigma: float) -> np.ndarray:
    """Denoise one block (float32 out).

    Parameters
    ----------
    method : {"none", "gaussian", "median", "nl-means"}
    strength : float
        Gaussian σ in voxels; median: half-width in voxels (size 2·round(s)+1);
        nl-means: filtering parameter ``h`` in units of the noise σ.
    noise_sigma : float
        Noise sd in raw units (nl-means needs it).
    """
    b = np.asarray(block, dtype=np.float32)
    if method == "none" or strength <= 0:
        return np.ascontiguousarray(b)
    if method == "gaussian":
        return gaussian3d(b, strength)
    if method == "median":
        from scipy import ndimage as ndi

        return ndi.median_filter(b, size=2 * max(1, int(round(strength))) + 1, mode="reflect")
    if method == "nl-means":
        from skimage.restoration import denoise_nl_means

        return denoise_nl_means(b, h=strength * max(noise_sigma, 1e-12), sigma=noise_sigma, patch_size=3,
                                patch_distance=3, fast_mode=True, channel_axis=None).astype(np.float32)
    raise ValueError(method)


def denoise_radius(method: str, strength: float) -> int:
    """Halo (voxels) a block needs so that :func:`denoise_block` is exact in its core."""
    if method == "none" or strength <= 0:
        return 0
    if method == "gaussian":
        return gaussian_radius(strength)
    if method == "median":
        return max(1, int(round(strength)))
    return 5  # nl-means: patch 3 + search distance 3 → 1 + 3 (+1 for safety)
