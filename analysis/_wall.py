"""Where the wall is: half-maximum limits, thickness, and the structural wavelength λ of a profile.

Wall limits (documented criterion)
----------------------------------
The fine solid-fraction profile is smoothed with a boxcar of ``smooth_um`` (one output bin; a
symmetric boxcar turns a sharp step into a ramp centred on the step, so the half-maximum crossing
of a step lands on the step itself). Bins at or above half of the smoothed maximum form runs;
runs separated by gaps narrower than ``merge_um`` (default a quarter of λ) are merged, so a
sandwich wall whose inner density dips below half maximum stays one wall. The wall is the merged
run holding the most solid; its limits are the half-maximum crossings, linearly interpolated
between bin centres; thickness = hi − lo.

Several walls (:func:`find_walls`)
----------------------------------
The same criterion run over the whole profile: every merged run at or above half the smoothed
maximum is a wall (runs holding less than a quarter of the median run's solid are dropped as
noise). Bins marked invalid (no or too little sample volume, e.g. outside a cylindrical field of
view) count as empty; a wall whose run reaches an invalid bin or the end of the range is not
``complete`` (its limits are where the sample ends).

Wavelength (``auto``)
---------------------
λ is the lag of the first peak (within 80 % of the highest, so not a harmonic) of the unbiased
autocorrelation of the mean-removed profile after its first zero crossing, refined by a parabola
through the peak and its neighbours, accepted when the peak's *biased* correlation (the overlap
of the profile with its shifted copy, before the 1/(1 − k/n) normalisation, which would amplify
the baseline overlap of a single wall at long lags) is at least 0.3; so a period must repeat
about 1.4 times in the box. A profile flat up to rounding (peak-to-peak ≤ 1e-9 of its largest
value) and a box holding one wall have no such peak: λ falls back to the box extent along the axis and a warning
says so.
"""

from __future__ import annotations

import numpy as np

from ._errors import InputError

__all__ = ["wall_limits", "estimate_wavelength", "find_walls"]



def _runs(idx: np.ndarray):
    """First and last index of each run of consecutive integers in the sorted, non-empty ``idx``."""
    splits = np.flatnonzero(np.diff(idx) > 1)
    return np.concatenate([[idx[0]], idx[splits + 1]]), np.concatenate([idx[splits], [idx[-1]]])

def _boxcar(values, width_bins: int):
    if width_bins <= 1:
        return np.asarray(values, dtype=float)
    k = np.ones(width_bins) / width_bins
    padded = np.pad(np.asarray(values, dtype=float), (width_bins // 2, width_bins - 1 - width_bins // 2),
                    mode="edge")
    return np.convolve(padded, k, mode="valid")


def wall_limits(values, edges_um, *, smooth_um: float = 0.0, merge_um: float = 0.0) -> dict:
    """Half-maximum wall limits of a solid-fraction profile.

    Parameters
    ----------
    values : array_like, shape (B,)
        Solid fraction per bin.
    edges_um : array_like, shape (B + 1,)
        Bin edges along the wall axis, µm.
    smooth_um : float
        Boxcar width for smoothing before detection, µm (0: none).
    merge_um : float
        Runs above half maximum closer than this (µm) are one wall.

    Returns
    -------
    dict
        ``lo_um, hi_um, thickness_um, centre_um`` (None when the profile is empty, i.e. its
        maximum is 0), ``max_smoothed``, ``reason`` (None or why no wall was found).
    """
    v = np.asarray(values, dtype=float)
    e = np.asarray(edges_um, dtype=float)
    if v.size == 0 or v.size + 1 != e.size:
        raise InputError(f"profile of {v.size} bins needs {v.size + 1} edges, got {e.size}")
    width = float(np.mean(np.diff(e)))
    sm = _boxcar(v, int(round(smooth_um / width)) | 1 if smooth_um > width else 1)
    vmax = float(sm.max())
    none = dict(lo_um=None, hi_um=None, thickness_um=None, centre_um=None, max_smoothed=vmax)
    if not vmax > 0:
        return {**none, "reason": "no solid in the profile"}
    half = 0.5 * vmax
    above = sm >= half
    starts, ends = _runs(np.flatnonzero(above))  # runs of consecutive bins above half max
    centres = 0.5 * (e[:-1] + e[1:])
    runs = [[int(starts[0]), int(ends[0])]]
    for s, t in zip(starts[1:], ends[1:]):
        if centres[s] - centres[runs[-1][1]] <= merge_um + 1e-9 * width:
            runs[-1][1] = int(t)
        else:
            runs.append([int(s), int(t)])
    solid = [float(v[a:b + 1].sum()) for a, b in runs]
    a, b = runs[int(np.argmax(solid))]

    def crossing(i_in, i_out):
        if i_out < 0 or i_out >= v.size:  # the wall reaches the end of the range
            return float(e[0] if i_out < 0 else e[-1])
        y_in, y_out = sm[i_in], sm[i_out]
        f = (y_in - half) / (y_in - y_out) if y_in != y_out else 0.5
        return float(centres[i_in] + f * (centres[i_out] - centres[i_in]))

    lo, hi = crossing(a, a - 1), crossing(b, b + 1)
    return dict(lo_um=lo, hi_um=hi, thickness_um=hi - lo, centre_um=0.5 * (lo + hi), max_smoothed=vmax,
                reason=None)


def estimate_wavelength(values, edges_um, *, min_correlation: float = 0.3) -> tuple[float, str | None]:
    """Period (µm) of a solid-fraction profile from its autocorrelation.

    Parameters
    ----------
    values : array_like, shape (B,)
    edges_um : array_like, shape (B + 1,)
        Uniform bin edges, µm.
    min_correlation : float
        Smallest normalised autocorrelation accepted as a period.

    Returns
    -------
    wavelength_um : float
        The period, or the extent of ``edges_um`` when no period is found.
    warning : str or None
        Why the fallback was used.
    """
    v = np.asarray(values, dtype=float)
    e = np.asarray(edges_um, dtype=float)
    extent = float(e[-1] - e[0])
    width = extent / v.size
    x = v - v.mean()
    # flat up to rounding (a uniform profile summed in floating point has a ptp of ~1e-16)
    if v.size < 8 or np.ptp(v) <= 1e-9 * max(float(np.abs(v).max()), 1e-300):
        return extent, "no period in a flat or too short profile: λ set to the box extent along the axis"
    n = v.size
    f = np.fft.rfft(x, 2 * n)
    ac = np.fft.irfft(f * np.conj(f))[:n]
    biased = ac / ac[0]
    ac = biased / (1 - np.arange(n) / n)  # unbiased: fewer overlapping samples at long lags
    neg = np.flatnonzero(ac < 0)
    limit = int(0.75 * n)  # lags beyond 3/4 of the range have too few samples
    if neg.size == 0 or neg[0] >= limit:
        return extent, "one wall and no period in the box: λ set to the box extent along the axis"
    seg = ac[neg[0]:limit]
    # candidate peaks: local maxima of the unbiased ACF whose biased ACF (the overlap of the profile
    # with its shifted copy, not amplified by 1/(1 - k/n)) reaches min_correlation: the long-lag
    # baseline overlap of a single wall is no period
    peak = (seg[1:-1] >= seg[:-2]) & (seg[1:-1] >= seg[2:]) & (biased[neg[0] + 1:limit - 1] >= min_correlation)
    cand = np.flatnonzero(peak) + 1
    if cand.size == 0:
        return extent, "one wall and no period in the box: λ set to the box extent along the axis"
    best = float(seg[cand].max())
    # the first candidate within 80 % of the highest one (later peaks are its harmonics)
    lag = neg[0] + int(cand[np.flatnonzero(seg[cand] >= 0.8 * best)[0]])
    if lag <= 0 or lag >= limit - 1:
        return extent, "one wall and no period in the box: λ set to the box extent along the axis"
    y0, y1, y2 = ac[lag - 1], ac[lag], ac[lag + 1]
    denom = y0 - 2 * y1 + y2
    shift = 0.5 * (y0 - y2) / denom if denom != 0 else 0.0
    return float((lag + np.clip(shift, -0.5, 0.5)) * width), None


def find_walls(values, edges_um, *, smooth_um: float = 0.0, merge_um: float = 0.0, valid=None) -> list[dict]:
    """Every wall of a solid-fraction profile (criterion in the module notes).

    Parameters
    ----------
    values : array_like, shape (B,)
        Solid fraction per bin (NaN where there is no sample).
    edges_um : array_like, shape (B + 1,)
        Uniform bin edges, µm.
    smooth_um, merge_um : float
        As :func:`wall_limits`.
    valid : array_like of bool, shape (B,), optional
        Bins with enough sample (default: the finite values).

    Returns
    -------
    list of dict
        In increasing position: ``lo_um, hi_um, centre_um, thickness_um``, ``solid_um`` (integral
        of the density over the wall, µm), ``complete`` (bool). Empty for a profile without solid.
    """
    v = np.asarray(values, dtype=float)
    e = np.asarray(edges_um, dtype=float)
    if v.size == 0 or v.size + 1 != e.size:
        raise InputError(f"profile of {v.size} bins needs {v.size + 1} edges, got {e.size}")
    ok = np.isfinite(v) if valid is None else (np.asarray(valid, bool) & np.isfinite(v))
    v0 = np.where(ok, v, 0.0)
    width = float(np.mean(np.diff(e)))
    sm = _boxcar(v0, int(round(smooth_um / width)) | 1 if smooth_um > width else 1)
    sm = np.where(ok, sm, 0.0)
    vmax = float(sm.max())
    if not vmax > 0:
        return []
    half = 0.5 * vmax
    starts, ends = _runs(np.flatnonzero(sm >= half))
    centres = 0.5 * (e[:-1] + e[1:])
    runs = [[int(starts[0]), int(ends[0])]]
    for s, t in zip(starts[1:], ends[1:]):
        gap_ok = ok[runs[-1][1] + 1:s].all()
        if gap_ok and centres[s] - centres[runs[-1][1]] <= merge_um + 1e-9 * width:
            runs[-1][1] = int(t)
        else:
            runs.append([int(s), int(t)])
    solid = np.array([float(v0[a:b + 1].sum()) * width for a, b in runs])
    keep = solid >= 0.25 * float(np.median(solid))

    def crossing(i_in, i_out):
        if i_out < 0:
            return float(e[0]), False
        if i_out >= v.size:
            return float(e[-1]), False
        if not ok[i_out]:  # the sample ends at the outer edge of the last valid bin
            return float(e[i_in] if i_out < i_in else e[i_in + 1]), False
        y_in, y_out = sm[i_in], sm[i_out]
        f = (y_in - half) / (y_in - y_out) if y_in != y_out else 0.5
        return float(centres[i_in] + f * (centres[i_out] - centres[i_in])), True

    walls = []
    for (a, b), s_, k in zip(runs, solid, keep):
        if not k:
            continue
        (lo, c_lo), (hi, c_hi) = crossing(a, a - 1), crossing(b, b + 1)
        walls.append(dict(lo_um=lo, hi_um=hi, centre_um=0.5 * (lo + hi), thickness_um=hi - lo, solid_um=s_,
                          complete=bool(c_lo and c_hi)))
    return walls
