"""Orientation statistics: tilt to the wall normal, signed section angle, FWHM, order parameter.

Definitions (docs/contracts.md, "Measurement definitions")
----------------------------------------------------------
* tilt θ = angle between the platelet normal and the wall normal, in [0°, 90°]; 0° is a platelet
  lying parallel to the wall (its normal along the wall-normal axis).
* signed section angle = ``atan(n_b / n_a)`` folded to (−90°, 90°], seen in the cross-section that
  holds the wall axis ``a`` and the next axis ``b`` (x → x–y: ``atan(n_y/n_x)``, what Fiji measures
  on z slices; y → y–z; z → z–x).
* per bin: the axial mean of the signed angles and the FWHM of their distribution. Angles of
  normals are axial (θ and θ + 180° are one orientation), so the mean is the doubled-angle circular
  mean ``½·atan2(Σ sin 2θ, Σ cos 2θ)`` folded to (−90°, 90°] (:func:`axial_mean_deg`): a population
  centred at 90° has mean 90° (≡ −90°), not the 0° an arithmetic mean of ±90° gives. For the FWHM
  the angles are first re-centred on that mean (folded ``θ − mean``, so the peak sits at 0 and no
  population is split by the fold), histogrammed at 0.1°, smoothed with a periodic Gaussian kernel of
  bandwidth ``h`` (twice Silverman's rule, at least 0.5°: a noisy peak height biases the width low,
  e.g. −3 % at N = 1000 with Silverman's h, −1.3 % with twice it; measured over 30 seeds), and the
  half-maximum crossings either side of the highest peak are interpolated linearly. The kernel
  widens a distribution in quadrature, so the reported FWHM is ``√(FWHM_smoothed² − (2.3548 h)²)``
  (exact for a Gaussian; a Gaussian of sd s gives 2.3548 s). A distribution that never falls to
  half its peak (flat) has no FWHM: None and the reason.
* order parameter ``S = (3⟨cos²θ⟩ − 1)/2``; percolation threshold estimate
  ``φ_p = 2/(3S + 1) · (W/L) · 0.718`` (study section 2.3) with W the mean thickness and L the mean
  diameter of the platelets.
"""

from __future__ import annotations

import numpy as np

from ._density import axis_index
from ._errors import InputError

__all__ = ["tilt_deg", "section_angle_deg", "fold_angle_deg", "axial_mean_deg", "fwhm_deg", "fwhm_from_histogram",
           "order_parameter", "percolation_threshold_estimate", "binned_orientation", "FWHM_GAUSSIAN"]

#: FWHM of a Gaussian in units of its standard deviation, 2√(2 ln 2).
FWHM_GAUSSIAN = 2.0 * np.sqrt(2.0 * np.log(2.0))
_HIST_STEP_DEG = 0.1
_MIN_SAMPLES = 5


def _normals(normals) -> np.ndarray:
    n = np.asarray(normals, dtype=float)
    if n.ndim != 2 or n.shape[1] != 3:
        raise InputError(f"normals must have shape (N, 3), got {n.shape}")
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    if np.any(norm < 1e-12) or not np.all(np.isfinite(n)):
        raise InputError("normals must be finite and non-zero")
    return n / norm


def tilt_deg(normals, *, axis="x") -> np.ndarray:
    """Angle (deg, [0, 90]) between each normal (N, 3) and the wall-normal ``axis``."""
    n = _normals(normals)
    c = np.clip(np.abs(n[:, axis_index(axis)]), 0.0, 1.0)
    return np.degrees(np.arccos(c))


def fold_angle_deg(angle_deg) -> np.ndarray:
    """Fold axial angles (deg) into (−90, 90]."""
    a = np.mod(np.asarray(angle_deg, dtype=float) + 90.0, 180.0) - 90.0  # [−90, 90)
    return np.where(a <= -90.0, a + 180.0, a)


def axial_mean_deg(angles_deg, weights=None, *, axis=None):
    """Axial mean (deg, (−90, 90]) of angles with period 180°: the doubled-angle circular mean, halved.

    Parameters
    ----------
    angles_deg : array_like
        Axial angles, deg (any range; θ and θ + 180° are the same orientation).
    weights : array_like, optional
        Same shape as ``angles_deg`` (or broadcastable along ``axis``).
    axis : int, optional
        Reduce along this axis (default: over all values).

    Returns
    -------
    float or ndarray
        NaN where there are no angles, no weight, or the doubled angles cancel (resultant length
        below 1e-9 of the total weight: an isotropic or exactly bimodal-at-90° population has no mean).
    """
    a = np.radians(2.0 * np.asarray(angles_deg, dtype=float))
    w = np.ones_like(a) if weights is None else np.broadcast_to(np.asarray(weights, dtype=float), a.shape)
    c, s_ = np.sum(w * np.cos(a), axis=axis), np.sum(w * np.sin(a), axis=axis)
    total = np.sum(w, axis=axis)
    return _axial_from_sums(c, s_, total)


def _axial_from_sums(c, s_, total):
    """Axial mean (deg) from Σw·cos 2θ, Σw·sin 2θ and Σw (scalars or arrays)."""
    c, s_, total = np.asarray(c, float), np.asarray(s_, float), np.asarray(total, float)
    ok = (total > 0) & (np.hypot(c, s_) > 1e-9 * np.where(total > 0, total, 1.0))
    mean = np.where(ok, fold_angle_deg(0.5 * np.degrees(np.arctan2(s_, c))), np.nan)
    return float(mean) if mean.ndim == 0 else mean


def section_angle_deg(normals, *, axis="x") -> np.ndarray:
    """Signed angle (deg, (−90, 90]) of each normal in the cross-section of the wall axis and the next axis."""
    n = _normals(normals)
    a = axis_index(axis)
    b = (a + 1) % 3
    return fold_angle_deg(np.degrees(np.arctan2(n[:, b], n[:, a])))


def fwhm_from_histogram(counts, *, step_deg: float = _HIST_STEP_DEG, bandwidth_deg: float = 2.0):
    """FWHM (deg) of an axial angle histogram on (−90, 90] of bin width ``step_deg``.

    Parameters
    ----------
    counts : array_like, shape (round(180 / step_deg),)
        Counts or weights per bin, starting at −90°.
    step_deg : float
    bandwidth_deg : float
        Sd of the periodic Gaussian smoothing kernel, deg (corrected for in quadrature).

    Returns
    -------
    fwhm_deg : float or None
    reason : str or None
        Why there is no FWHM.
    peak_deg : float or None
        Position of the highest peak of the smoothed distribution.
    """
    from scipy.ndimage import gaussian_filter1d

    counts = np.asarray(counts, dtype=float)
    if not counts.sum() > 0:
        return None, "no angles", None
    sm = gaussian_filter1d(counts, bandwidth_deg / step_deg, mode="wrap", truncate=6.0)
    m = sm.size
    ipk = int(np.argmax(sm))
    half = 0.5 * sm[ipk]
    if sm.min() > half:
        return None, "flat distribution: it never falls to half its maximum, no FWHM", None

    def walk(direction):
        for k in range(1, m):
            j = (ipk + direction * k) % m
            if sm[j] < half:
                jp = (ipk + direction * (k - 1)) % m
                frac = (sm[jp] - half) / (sm[jp] - sm[j])
                return (k - 1 + frac) * step_deg
        return None

    left, right = walk(-1), walk(+1)
    width = left + right
    if width >= 180.0:
        return None, "flat distribution: no FWHM", None
    corrected = width**2 - (FWHM_GAUSSIAN * bandwidth_deg) ** 2
    fwhm = float(np.sqrt(corrected)) if corrected > 0 else 0.0
    peak_deg = float(-90.0 + (ipk + 0.5) * step_deg)
    return fwhm, None, peak_deg


def _bandwidth(angles, weights=None) -> float:
    n_eff = (weights.sum() ** 2 / np.sum(weights**2)) if weights is not None else angles.size
    if weights is None:
        sd = np.std(angles)
        q75, q25 = np.percentile(angles, [75, 25])
    else:
        mean = np.average(angles, weights=weights)
        sd = np.sqrt(np.average((angles - mean) ** 2, weights=weights))
        order = np.argsort(angles)
        cw = np.cumsum(weights[order]) / weights.sum()
        q25, q75 = np.interp([0.25, 0.75], cw, angles[order])
    spread = min(sd, (q75 - q25) / 1.349) if q75 > q25 else sd
    return float(max(0.5, 2 * 0.9 * spread * n_eff ** (-0.2)))  # twice Silverman's rule, see the module notes


def fwhm_deg(angles_deg, weights=None):
    """FWHM (deg) of a distribution of signed axial angles (deg), see the module notes.

    The angles are re-centred on their axial mean before the histogram, the bandwidth and the
    half-maximum crossings are taken, so a population centred near ±90° is measured as one peak.

    Returns ``(fwhm_deg or None, reason or None)``.
    """
    a = fold_angle_deg(np.asarray(angles_deg, dtype=float).reshape(-1))
    w = None if weights is None else np.asarray(weights, dtype=float).reshape(-1)
    if a.size < _MIN_SAMPLES:
        return None, f"too few angles ({a.size} < {_MIN_SAMPLES}) for a FWHM"
    centre = axial_mean_deg(a, w)
    if np.isfinite(centre):
        a = fold_angle_deg(a - centre)  # the wrapped distribution about its axial mean
    nbin = int(round(180.0 / _HIST_STEP_DEG))
    counts, _ = np.histogram(a, bins=nbin, range=(-90.0, 90.0), weights=w)
    fwhm, reason, _ = fwhm_from_histogram(counts, step_deg=_HIST_STEP_DEG, bandwidth_deg=_bandwidth(a, w))
    return fwhm, reason


def order_parameter(tilt) -> float | None:
    """S = (3⟨cos²θ⟩ − 1)/2 from tilts θ (deg); None for no angles."""
    t = np.asarray(tilt, dtype=float)
    if t.size == 0:
        return None
    return float((3 * np.mean(np.cos(np.radians(t)) ** 2) - 1) / 2)


def percolation_threshold_estimate(S, thickness_um, diameter_um) -> float | None:
    """φ_p = 2/(3S+1)·(W/L)·0.718 (study section 2.3); None when S, W or L is missing."""
    if S is None or thickness_um is None or diameter_um is None or diameter_um <= 0 or 3 * S + 1 <= 0:
        return None
    return float(2.0 / (3.0 * S + 1.0) * (thickness_um / diameter_um) * 0.718)


def binned_orientation(positions, angles_deg, edges, weights=None):
    """Axial mean and FWHM of signed angles per bin of ``positions`` (see the module notes).

    Parameters
    ----------
    positions : array_like, shape (N,)
        Where each sample is (same unit as ``edges``).
    angles_deg : array_like, shape (N,)
        Signed section angles, deg.
    edges : array_like, shape (B + 1,)
    weights : array_like, shape (N,), optional

    Returns
    -------
    mean_deg, fwhm_deg : ndarray of float, shape (B,)
        NaN where a bin has too few samples (the caller writes null/empty).
    count : ndarray of int64, shape (B,)
    """
    pos = np.asarray(positions, dtype=float)
    ang = np.asarray(angles_deg, dtype=float)
    w = None if weights is None else np.asarray(weights, dtype=float)
    edges = np.asarray(edges, dtype=float)
    nb = edges.size - 1
    idx = np.searchsorted(edges, pos, side="right") - 1
    inside = (idx >= 0) & (idx < nb)
    mean = np.full(nb, np.nan)
    fwhm = np.full(nb, np.nan)
    count = np.bincount(idx[inside], minlength=nb).astype(np.int64)
    for b in np.flatnonzero(count):
        sel = inside & (idx == b)
        wb = None if w is None else w[sel]
        if wb is not None and not wb.sum() > 0:
            continue
        mean[b] = axial_mean_deg(ang[sel], wb)
        f, _ = fwhm_deg(ang[sel], wb)
        if f is not None:
            fwhm[b] = f
    return mean, fwhm, count
