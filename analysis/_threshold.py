"""Global thresholds of grey-value stacks, as ImageJ's *Image ▸ Adjust ▸ Threshold* computes them.

One place for every automatic threshold of the toolkit: ``profile`` and ``segment`` both call
:func:`threshold_value`. The numbers are ImageJ's (1.53t, ``ij.process.AutoThresholder`` and the
``setAutoThreshold("<Method> dark stack")`` macro call behind *Threshold ▸ Stack histogram* with a
dark background), tested against ImageJ itself:

1. **Stack histogram, 256 bins** (:func:`stack_histogram`), as ``ij.process.StackStatistics``:

   * 8-bit: the 256 grey levels themselves (bin ``k`` holds the value ``k``), whatever the range;
   * 16-bit (unsigned): bins over the stack's ``min..max``, value ``v`` in bin
     ``int((v − min) · (1 / ((max − min) / 256)))``, the last bin closed;
   * 32-bit float (and any other type): bins over ``min..max``, bin ``int((v − min) · 256/(max − min))``.

2. **A level** ``k`` (0..255) from the histogram by the named method (:func:`threshold_level`;
   the methods themselves are in :mod:`analysis._imagej_methods`), Java's integer arithmetic
   included (``isodata`` and ``minerror`` sum in 32-bit ints, as ImageJ).

3. **The solid is ``value >= t``** with ``t = min + (k + 1)/255 · (max − min)`` — ImageJ divides by
   255 here, not by the 256 bins, so ``t`` is *not* a bin edge. 8-bit: ``min, max = 0, 255``, so
   ``t = k + 1``; 16-bit: ``t`` is rounded half up to an integer; float32: ``t`` is rounded to float32
   (Convert to Mask compares float32 values). ``k = 255`` gives ``t = 255`` (8-bit) or ``max``.

Names are ImageJ's method names, lower case: ``default`` is ImageJ's *Default* (its original
IsoData variant, ``ij_isodata``, on the histogram whose mode is clipped to 1.5× the second-highest
bin when it exceeds twice that), ``isodata`` is Ridler–Calvard's IsoData as ImageJ implements it,
and so on for ``huang, intermodes, li, maxentropy, mean, minerror, minimum, moments, otsu,
percentile, renyientropy, shanbhag, triangle, yen``. ``midpoint`` (ours, not ImageJ's) is half-way
between the grey values of the two class peaks on either side of Otsu's level: it preserves the
volume of blurred step edges.

Defaults (:func:`default_threshold`): a command measuring a whole stack the way Fiji does (``profile``
along x, y or z over every voxel) thresholds by ``otsu`` (:data:`DEFAULT_METHOD`), the value Fiji
shows. A route that measures fractions of a *sample* — walls along any normal, inside a mask, a
cylindrical field of view or an ROI — thresholds by ``midpoint`` (:data:`SAMPLE_METHOD`) on the
histogram of the sample's voxels only (``stack_histogram(mask=...)``, as Fiji's stack histogram
within a selection). Why: the solid of a lamellar sample is a minority phase (≈ 20–30 % of it) and
its thin platelets are mostly rim; Otsu's split between the class *means* follows the class sizes
and the partial-volume voxels and sits near the matrix (on the 8-bit reconstructions of
``benchmarks/bench_walls.py``: 104 of 255 with the pure levels at 51 and 204, the walls' peak
density over by up to 0.044); the class *peaks* do not move with the class sizes, and half-way
between them a blurred face is cut where it was. Outside the field of view a reconstruction is
constant (often 0): that peak is not the sample's matrix, so the histogram is the sample's.
Half-way between the *measured pure levels* instead (matrix far from any particle, solid 2+ voxels
deep, :mod:`tomocompare._partial_volume`; 117–124 of 255 on those stacks) was measured and not
taken: against the exact voxel field within the same field of view it undercounts the walls' peak
density by 0.004–0.018 (mean −0.008 at 112³, −0.011 at 80³, four seeds, unflattened), the peaks'
midpoint (108–116) is off by −0.005…+0.014 (mean +0.004 and +0.003; flattened, as by default within
a field of view: +0.001 and +0.003): platelets 3 voxels thick are mostly rim and edge, and a
convex body blurred by the PSF shrinks at its edges below the half-contrast level, so the volume-
preserving cut sits below the pure levels' midpoint — where the solid peak of such a sample is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._errors import InputError
from ._imagej_methods import INT_MAX, METHODS, java_round
from ._numba import njit

__all__ = ["THRESHOLD_METHODS", "IMAGEJ_METHODS", "StackHistogram", "stack_histogram", "threshold_level",
           "threshold_value", "parse_threshold", "DEFAULT_METHOD", "SAMPLE_METHOD", "default_threshold"]

#: ImageJ's Auto Threshold names (``AutoThresholder.Method``), lower case, in ImageJ's order.
IMAGEJ_METHODS = ("default", "huang", "intermodes", "isodata", "ij_isodata", "li", "maxentropy", "mean",
                  "minerror", "minimum", "moments", "otsu", "percentile", "renyientropy", "shanbhag",
                  "triangle", "yen")
#: Every method name :func:`threshold_value` accepts (ImageJ's, then ours).
THRESHOLD_METHODS = IMAGEJ_METHODS + ("midpoint",)
NBINS = 256
#: The default method of a whole stack measured as Fiji measures it (module notes).
DEFAULT_METHOD = "otsu"
#: The default method inside a sample: walls along any normal, a mask, field of view or ROI (module notes).
SAMPLE_METHOD = "midpoint"


def default_threshold(threshold=None, *, sample: bool = False):
    """``threshold`` when given, else the default of the route (module notes).

    Parameters
    ----------
    threshold : str, float or None
        A method, a grey value, or None for the default.
    sample : bool
        The route measures fractions of a sample (walls along any normal, a mask, field of view or
        ROI): :data:`SAMPLE_METHOD` on the sample's histogram; else :data:`DEFAULT_METHOD`, Fiji's.

    Returns
    -------
    str or float
        As :func:`parse_threshold` returns it.
    """
    if threshold is None:
        return SAMPLE_METHOD if sample else DEFAULT_METHOD
    return parse_threshold(threshold)


# ----------------------------------------------------------------------------- histogram
@dataclass(frozen=True)
class StackHistogram:
    """ImageJ's 256-bin stack histogram of a stack, with what maps its levels back to grey values.

    Attributes
    ----------
    counts : ndarray of int64, shape (256,)
        Voxels per bin.
    min, max : float
        Smallest and largest voxel value (raw units).
    bit_depth : {8, 16, 32}
        ImageJ's image type the stack maps to: 8 (uint8, bool), 16 (uint16), 32 (anything else).
    float32 : bool
        32-bit only: the values are float32 (thresholds are rounded to float32 as ImageJ does).
    """

    counts: np.ndarray
    min: float
    max: float
    bit_depth: int
    float32: bool = True

    @property
    def java_counts(self) -> list[int]:
        """The counts as ImageJ's ``int[]`` histogram holds them (clipped to 2**31 − 1)."""
        return [int(min(c, INT_MAX)) for c in self.counts]

    @property
    def lo_hi(self) -> tuple[float, float]:
        """The grey-value range the 256 bins span: (0, 255) for 8-bit, else (min, max)."""
        return (0.0, 255.0) if self.bit_depth == 8 else (self.min, self.max)

    def centers(self) -> np.ndarray:
        """Grey value of each bin's centre (raw units; 8-bit: the level itself)."""
        if self.bit_depth == 8:
            return np.arange(NBINS, dtype=np.float64)
        w = (self.max - self.min) / NBINS
        return self.min + (np.arange(NBINS) + 0.5) * w

    def value_of_level(self, level: int) -> float:
        """The grey value ``t`` of ImageJ's lower threshold for level ``level``: solid is ``value >= t``.

        ``t = min + (level + 1)/255 · (max − min)`` (``level + 1`` capped at 255), rounded half up for
        16-bit, to float32 for float32 stacks; 8-bit: ``level + 1``.
        """
        lower = min(float(int(level) + 1), 255.0)
        lo, hi = self.lo_hi
        if hi > lo:
            t = lo + (lower / 255.0) * (hi - lo)
        else:
            t = lo
        if self.bit_depth == 16:
            return float(java_round(max(t, 0.0)))
        if self.bit_depth == 8:
            return float(t)
        return float(np.float32(t)) if self.float32 else float(t)

    def level_of_value(self, value: float) -> int:
        """The 256-bin level a grey value falls in (for class statistics of a numeric threshold)."""
        lo, hi = self.lo_hi
        if self.bit_depth == 8:
            return int(np.clip(math.floor(value), 0, NBINS - 1))
        if not hi > lo:
            return 0
        return int(np.clip(math.floor((value - lo) * NBINS / (hi - lo)), 0, NBINS - 1))


def _bit_depth(dtype) -> int:
    dtype = np.dtype(dtype)
    if dtype in (np.uint8, np.bool_):
        return 8
    if dtype == np.uint16:
        return 16
    return 32


def _slabs(data, slab: int, mask=None):
    """(z0, values) per z-slab: the slab, or (``mask`` given) its voxels where the mask is true, 1-D."""
    nz = data.shape[0]
    for z0 in range(0, nz, slab):
        block = np.asarray(data[z0:min(nz, z0 + slab)])
        if mask is not None:
            block = block[np.asarray(mask[z0:min(nz, z0 + slab)], bool)]
        yield z0, block


def _bins_of_levels(levels: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """16-bit binning of ImageJ (``StackStatistics.get16BitStatistics``): bin of each grey level."""
    scale = 1.0 / ((hi - lo) / NBINS)
    idx = np.floor(scale * (levels.astype(np.float64) - float(int(lo)))).astype(np.int64)
    return np.minimum(idx, NBINS - 1)


@njit(cache=True, nogil=True)
def _float_hist(values, lo, scale, out):
    """ImageJ's 32-bit binning (``StackStatistics.doCalculations``): ``(int)(scale·(v − min))``, last bin closed."""
    for i in range(values.size):
        b = int(scale * (np.float64(values[i]) - lo))
        if b >= 256:
            b = 255
        elif b < 0:
            b = 0
        out[b] += 1


@njit(cache=True, nogil=True)
def _level_counts(values, out):
    """``out[v] += 1`` for every value (8/16-bit levels; no conversion to a wider type as ``np.bincount``)."""
    for i in range(values.size):
        out[values[i]] += 1


def stack_histogram(data, *, source=None, value_range=None, slab: int = 32, mask=None) -> StackHistogram:
    """ImageJ's 256-bin stack histogram of a stack (numpy, dask, zarr or h5py array).

    One pass over z-slabs for 8/16-bit (per-level counts, then binned), two for float (range, then
    bins; one when ``value_range`` is given). Peak memory: one slab (and 512 KiB of level counts).
    With ``mask``, the voxels where it is true only (their min, max and counts), as ImageJ's stack
    histogram within a selection.

    Parameters
    ----------
    data : array_like, shape (nz, ny, nx)
        Raw grey values.
    source : str, optional
        Named in error messages.
    value_range : (float, float), optional
        Float stacks: the stack's known (min, max), which saves the first pass (not checked; the
        finiteness check is skipped too).
    mask : array_like of bool, shape (nz, ny, nx), optional
        The voxels counted (the sample); None: every voxel.

    Returns
    -------
    StackHistogram

    Raises
    ------
    InputError
        NaN or inf in a float stack (naming the slice), an empty stack, a mask of another shape or an
        empty mask.
    """
    dtype = np.dtype(getattr(data, "dtype", np.float64))
    if int(np.prod(data.shape)) == 0:
        raise InputError(f"empty stack of shape {tuple(data.shape)}: no histogram", file=source)
    if mask is not None:
        if tuple(np.shape(mask)) != tuple(data.shape):
            raise InputError(f"histogram mask shape {tuple(np.shape(mask))} differs from the stack's "
                             f"{tuple(data.shape)}", file=source)
        if not np.any(mask):
            raise InputError("the histogram mask holds no voxel", file=source)
    depth = _bit_depth(dtype)
    if depth in (8, 16):
        n = 256 if depth == 8 else 65536
        per_level = np.zeros(n, np.int64)
        for _, block in _slabs(data, slab, mask):
            values = np.ascontiguousarray(block).reshape(-1)
            _level_counts(values.view(np.uint8) if values.dtype == np.bool_ else values, per_level)
        present = np.flatnonzero(per_level)
        lo, hi = float(present[0]), float(present[-1])
        if depth == 8:
            return StackHistogram(per_level, lo, hi, 8)
        counts = np.zeros(NBINS, np.int64)
        if hi > lo:
            np.add.at(counts, _bins_of_levels(present, lo, hi), per_level[present])
        else:
            counts[0] = per_level[present].sum()
        return StackHistogram(counts, lo, hi, 16)
    if value_range is not None:
        lo, hi = float(value_range[0]), float(value_range[1])
    else:
        lo, hi = math.inf, -math.inf
        for z0, block in _slabs(data, slab):
            sel = None if mask is None else np.asarray(mask[z0:z0 + block.shape[0]], bool)
            if block.dtype.kind == "f":
                bad = ~np.isfinite(block) if sel is None else ~np.isfinite(block) & sel
                if bad.any():
                    z = z0 + int(np.nonzero(bad.any(axis=(1, 2)))[0][0])
                    v = block[z - z0][bad[z - z0]][0]
                    raise InputError(f"value {v} is not finite (NaN/inf in a float stack)", file=source,
                                     slice_=z)
            values = block if sel is None else block[sel]
            if values.size:
                lo, hi = min(lo, float(values.min())), max(hi, float(values.max()))
    counts = np.zeros(NBINS, np.int64)
    for _, block in _slabs(data, slab, mask):
        if hi > lo:
            values = np.ascontiguousarray(block).reshape(-1)
            if values.dtype.kind not in "f":
                values = values.astype(np.float64)
            _float_hist(values, lo, NBINS / (hi - lo), counts)
        else:
            counts[0] += block.size
    return StackHistogram(counts, lo, hi, 32, float32=dtype == np.float32)


def threshold_level(method: str, counts) -> int:
    """ImageJ's threshold level (0..255) of a 256-bin histogram by an Auto Threshold method.

    Parameters
    ----------
    method : str
        One of :data:`IMAGEJ_METHODS` (case-insensitive).
    counts : array_like of int, shape (256,)
        Bin counts (clipped to 2**31 − 1, as ImageJ's ``int[]`` histogram).

    Returns
    -------
    int
        The level ``k``: ImageJ's background is bins ``0..k``, the (bright) solid bins ``k+1..255``.
        A method that fails (ImageJ's −1) gives 0, as in ImageJ.
    """
    m = str(method).strip().lower()
    if m not in METHODS:
        raise InputError(f"unknown threshold method {method!r}; valid: {list(IMAGEJ_METHODS)}")
    h = [int(min(max(c, 0), INT_MAX)) for c in np.asarray(counts).reshape(-1)]
    if len(h) != NBINS:
        raise InputError(f"a threshold histogram has 256 bins, got {len(h)}")
    if not any(h):
        return 0
    level = METHODS[m](h)
    return 0 if level == -1 else int(level)


def _midpoint_value(hist: StackHistogram) -> float:
    """Half-way between the grey values of the class peaks on either side of Otsu's level.

    A blurred step edge crosses the level half-way between its plateaus at the true edge
    (symmetric PSF, flat face), so this threshold preserves volume; Otsu and IsoData put the
    threshold between the class *means*, which partial-volume voxels pull towards each other and
    which follow the class sizes. The histogram is smoothed over 5 bins before the peaks are picked.
    """
    k = threshold_level("otsu", hist.counts)
    h = np.convolve(hist.counts.astype(np.float64), np.ones(5) / 5, mode="same")
    c = hist.centers()
    below, above = slice(0, k + 1), slice(k + 1, NBINS)
    if k + 1 >= NBINS:
        return hist.value_of_level(k)
    p0 = c[below][int(np.argmax(h[below]))]
    p1 = c[above][int(np.argmax(h[above]))]
    t = 0.5 * (p0 + p1)
    if hist.bit_depth in (8, 16):
        return float(math.ceil(t))  # solid is value >= t: the first integer at or above the midpoint
    return float(np.float32(t)) if hist.float32 else float(t)


def parse_threshold(threshold):
    """A method name (lower case) or a finite grey value, from a name, a number or a numeric string.

    Raises
    ------
    InputError
        Neither a known method nor a finite number, naming the valid methods.
    """
    if isinstance(threshold, str):
        m = threshold.strip().lower()
        if m in THRESHOLD_METHODS:
            return m
        try:
            value = float(m)
        except ValueError:
            raise InputError(f"unknown threshold {threshold!r}; valid: {list(THRESHOLD_METHODS)} "
                             "or a grey value") from None
    elif isinstance(threshold, (bool, np.bool_)) or threshold is None:
        raise InputError(f"threshold must be a method name or a grey value, got {threshold!r}")
    else:
        try:
            value = float(threshold)
        except (TypeError, ValueError):
            raise InputError(f"threshold must be a method name or a grey value, got {threshold!r}") from None
    if not math.isfinite(value):
        raise InputError(f"threshold {threshold!r} is not finite")
    return value


def threshold_value(threshold, hist: StackHistogram) -> float:
    """The grey value ``t`` of a threshold: solid voxels are ``value >= t`` (ImageJ's rule).

    Parameters
    ----------
    threshold : str or float
        A method of :data:`THRESHOLD_METHODS` (ImageJ's ``setAutoThreshold("<Method> dark stack")``
        on ``hist``; ``midpoint`` is ours), or a grey value in raw units (returned as given).
    hist : StackHistogram
        From :func:`stack_histogram` of the stack being thresholded.

    Returns
    -------
    float
        Raw units.
    """
    t = parse_threshold(threshold)
    if not isinstance(t, str):
        return float(t)
    if t == "midpoint":
        return _midpoint_value(hist)
    return hist.value_of_level(threshold_level(t, hist.counts))
