"""Grey values before segmentation: histogram, noise estimate, denoising.

Everything here works on raw voxel values (8/16-bit integers or finite floats). The
histogram and the noise estimate are one global pass (block by block, so that lazy
stacks larger than memory work); denoising is local (a filter with a finite support,
applied with halos by :mod:`tomocompare._chunked`). Thresholds are ImageJ's, computed in
one place for every tool: :func:`analysis.threshold_value` on :func:`analysis.stack_histogram`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

import analysis as an
from analysis import InputError
from analysis import njit

__all__ = ["histogram_stats", "estimate_noise_sigma", "gaussian3d", "denoise_block", "DENOISE_METHODS",
           "auto_gaussian_sigma", "class_means", "DenoisedArray", "BlockRange", "block_range", "block_counts"]

DENOISE_METHODS = ("auto", "none", "gaussian", "median", "nl-means")


def _iter_slabs(data, slab: int = 32):
    nz = data.shape[0]
    for z0 in range(0, nz, slab):
        yield z0, np.asarray(data[z0:min(nz, z0 + slab)])


def histogram_stats(data, *, source=None) -> dict:
    """One pass over the stack (two for floats): ImageJ's stack histogram, the mean, a noise estimate.

    Parameters
    ----------
    data : array_like, shape (nz, ny, nx)
        numpy, dask, zarr or h5py array of raw values.
    source : str, optional
        Named in error messages.

    Returns
    -------
    dict
        ``hist`` (:class:`analysis.StackHistogram`, ImageJ's 256 bins), ``min``, ``max`` (raw
        units), ``mean`` (of every voxel), ``noise_sigma`` (raw units).

    Raises
    ------
    InputError
        NaN or inf values (naming the first slice holding one), or a constant stack.
    """
    hist = an.stack_histogram(data, source=source)
    if not hist.max > hist.min:
        raise InputError(f"constant image (every voxel = {hist.min:g}): no threshold exists", file=source)
    total = 0.0
    for _, slab in _iter_slabs(data):
        total += float(slab.sum(dtype=np.float64))
    nz = data.shape[0]
    zs = np.unique(np.linspace(0, nz - 1, min(nz, 16)).round().astype(int))
    noise = estimate_noise_sigma(np.stack([np.asarray(data[z]) for z in zs]))
    return {"hist": hist, "min": hist.min, "max": hist.max, "mean": total / float(np.prod(data.shape)),
            "noise_sigma": noise}


def class_means(hist, threshold: float) -> tuple[float, float]:
    """Mean raw value below ``threshold`` and at or above it, from an :class:`analysis.StackHistogram`.

    Bins count at their centre's grey value; a bin whose centre is at or above the threshold is solid.
    """
    centers = hist.centers()
    h = hist.counts.astype(np.float64)
    lo = centers < threshold
    m0 = float((h[lo] * centers[lo]).sum() / max(h[lo].sum(), 1))
    m1 = float((h[~lo] * centers[~lo]).sum() / max(h[~lo].sum(), 1))
    return m0, m1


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


@njit(cache=True, nogil=True, fastmath=True, error_model="numpy")
def _row_x(row, w, buf, out):
    # one row along x: copied into ``buf`` with its reflected ends, then tap by tap over the whole row
    # (contiguous, vectorised)
    nx = row.size
    r = (w.size - 1) // 2
    for x in range(nx):
        buf[x + r] = row[x]
    for x in range(r):
        buf[r - 1 - x] = row[_reflect(-1 - x, nx)]
        buf[nx + r + x] = row[_reflect(nx + x, nx)]
    for x in range(nx):
        out[x] = w[0] * buf[x]
    for k in range(1, w.size):
        wk = w[k]
        for x in range(nx):
            out[x] += wk * buf[x + k]


@njit(cache=True, nogil=True)
def _plane_y(plane, w, out):
    ny, nx = plane.shape
    r = (w.size - 1) // 2
    for y in range(ny):
        dst = out[y]
        for x in range(nx):
            dst[x] = 0.0
        for k in range(w.size):
            src = plane[_reflect(y + k - r, ny)]
            wk = w[k]
            for x in range(nx):
                dst[x] += wk * src[x]


@njit(cache=True, nogil=True, parallel=True)
def _conv_xy(a, w, out, n_parts):
    # x then y, plane by plane: the x-filtered plane stays in a buffer of the thread (in cache), not in a
    # volume written and read back; z in ``n_parts`` runs, each with its buffers allocated once
    nz, ny, nx = a.shape
    r = (w.size - 1) // 2
    for part in numba.prange(n_parts):
        buf = np.empty(nx + 2 * r, np.float32)
        plane = np.empty((ny, nx), np.float32)
        for z in range(part * nz // n_parts, (part + 1) * nz // n_parts):
            for y in range(ny):
                _row_x(a[z, y], w, buf, plane[y])
            _plane_y(plane, w, out[z])


def gaussian3d(a: np.ndarray, sigma: float) -> np.ndarray:
    """Separable Gaussian of σ voxels (kernel ±3σ, reflecting borders), float32 in and out.

    Same boundary rule as ``scipy.ndimage.gaussian_filter(mode="reflect")`` (same half-width); 5–7× faster
    on two cores (benchmarks/results_gaussian.md) because the kernels run over whole contiguous rows and x and
    y go plane by plane, the x-filtered plane in a buffer of the thread: two passes over the volume's memory
    instead of three.
    """
    a = np.ascontiguousarray(a, dtype=np.float32)
    if sigma <= 0:
        return a.copy()
    w = _gauss_weights(float(sigma))
    if min(a.shape) <= (w.size - 1) // 2:
        from scipy import ndimage as ndi

        # the same half-width (scipy's truncate would round 3σ to the nearest instead)
        return ndi.gaussian_filter(a, sigma, radius=(w.size - 1) // 2, mode="reflect").astype(np.float32)
    xy = np.empty_like(a)
    out = np.empty_like(a)
    _conv_xy(a, w, xy, min(a.shape[0], 4 * numba.get_num_threads()))
    _conv_axis0(xy, w, out)
    return out


def denoise_window(data, window, *, method: str, strength: float, noise_sigma: float, reduce=None):
    """The denoised core of one block: ``window`` = (outer slices, core slices within them)
    of :meth:`tomocompare._chunked.BlockGrid.padded`; ``data`` any sliceable array (picklable: Dask workers
    run it). ``reduce`` (optional, picklable): what is returned instead of the block, ``reduce(block)``
    (:func:`block_range`, :func:`block_counts`)."""
    outer, inner = window
    den = denoise_block(np.asarray(data[outer]), method, strength, noise_sigma)[inner]
    return den if reduce is None else reduce(den)


class DenoisedArray:
    """The denoised stack as a read-only array, recomputed from the raw stack for each access.

    ``a[box]`` (basic slices, unit step) denoises the raw values of ``box`` padded by the filter's
    halo (clipped at the stack's faces, where the filter reflects as on the whole volume) and returns
    the box: the same float32 values as denoising the whole volume, voxel for voxel. It stands for a
    stored denoised stack where that would be 4 B/voxel of scratch (a 2048³ stack: 34 GB): the raw
    stack (a lazy TIFF, HDF5, zarr or numpy) is read instead, at the cost of one filtering per access.

    Parameters
    ----------
    data : array-like (nz, ny, nx)
        Raw grey values; anything that slices to numpy.
    method, strength, noise_sigma :
        As :func:`denoise_block`.
    """

    ndim = 3
    dtype = np.dtype(np.float32)

    def __init__(self, data, method: str, strength: float, noise_sigma: float):
        self.data = data
        self.shape = tuple(int(s) for s in data.shape)
        self.method, self.strength, self.noise_sigma = method, float(strength), float(noise_sigma)
        self.halo_vox = denoise_radius(method, strength)

    def __getitem__(self, key):
        if not isinstance(key, tuple):
            key = (key,)
        key = key + (slice(None),) * (3 - len(key))
        if len(key) != 3 or not all(isinstance(k, slice) and k.step in (None, 1) for k in key):
            raise IndexError(f"DenoisedArray takes 3 unit-step slices, got {key!r}")
        core = tuple(slice(*k.indices(n)[:2]) for k, n in zip(key, self.shape))
        h = self.halo_vox
        outer = tuple(slice(max(0, c.start - h), min(n, c.stop + h)) for c, n in zip(core, self.shape))
        inner = tuple(slice(c.start - o.start, c.stop - o.start) for c, o in zip(core, outer))
        return denoise_window(self.data, (outer, inner), method=self.method, strength=self.strength,
                              noise_sigma=self.noise_sigma)

    def __array__(self, dtype=None, copy=None):
        a = self[...]
        return a if dtype is None else a.astype(dtype, copy=False)


@dataclass(frozen=True)
class BlockRange:
    """Smallest and largest denoised value of one block's core (raw units)."""

    min: float
    max: float


def block_range(den: np.ndarray) -> BlockRange:
    """:class:`BlockRange` of a denoised block (a ``reduce`` of :func:`denoise_window`)."""
    return BlockRange(float(den.min()), float(den.max()))


def block_counts(den: np.ndarray, *, value_range) -> np.ndarray:
    """ImageJ's 256-bin counts (:func:`analysis.stack_histogram` over ``value_range``) of a denoised block (a
    ``reduce`` of :func:`denoise_window`); summed over the blocks they are the whole denoised stack's counts."""
    return an.stack_histogram(den, value_range=value_range).counts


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
