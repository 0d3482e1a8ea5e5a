"""Separating touching platelets: grey-value dips along the local normal, and thickness cuts.

Platelets in a wall lie face to face. Where two faces nearly touch, the imaging blur (and a
phase halo) leaves a thin sheet whose grey value along the local normal dips below the
plateau of the solid, even though it is still at or above the global threshold. A plain
distance-transform watershed cannot see this: the distance map of a stack of k platelets
has one ridge in the middle of the stack (over-merging), and the flat mid-plane ridge of a
large disk yields many maxima (over-splitting). The ``"oriented"`` separation therefore:

1. **Dip cut** (local, per voxel): the Hessian ``H`` of the lightly smoothed grey values;
   its largest eigenvalue ``λ1`` is the curvature along the direction where the grey value
   is most convex — the local normal of a dark sheet. A voxel inside the mask is a contact
   voxel when ``λ1 > τ`` and its grey value lies below the solid's mean level.
   ``τ = max(κ·C, z·σ_λ)`` with C the foreground–background contrast and σ_λ the noise of
   the curvature, measured by running the same filter chain on pure noise of the measured
   σ (so the criterion adapts to noise and blur; κ = 0.02, z = 3.5).
2. **Thickness cut** (per component, for contacts with no grey-value dip at all): for each
   component whose extent along its stacking axis exceeds 1.4 platelet thicknesses (``t``
   given or estimated as the 25th percentile of the equivalent thickness of disk-like
   components; stacking axis = the isolated eigenvector of the component's grey-gradient
   tensor, :class:`FaceTensorAccumulator`, which in-plane offsets do not tilt; only components
   whose tensor is nearly uniaxial — parallel platelets — are cut), the mean grey value
   along that axis is profiled over the whole component (thousands
   of voxels per bin, so gap dips far below the per-voxel noise show) and cut planes are put
   at its dips; stretches longer than 1.5 t without a dip (faces in full contact) are divided
   evenly by the thickness. Each plane is removed as a band max(‖n‖₁ voxels, 0.4 t) thick
   across the component (faces exposed at the plane lose a layer that growth gives back).
   A component gets its cuts back when its planes would slice columns holding a single
   platelet (> 5 % of the band), or when its pieces are not disks parallel to its axis
   (a cluster of platelets at random orientations is no stack).
3. The remaining core is labelled (6-connectivity), fragments below the minimum size are
   released, and labels grow back over the removed voxels (a geodesic Voronoi split
   restricted to the mask, :func:`tomocompare._chunked.grow_labels_blocks`).

Kernels are numba, raster loops without checks; the wrapper in :mod:`tomocompare.segment`
validates and drives them block by block.
"""

from __future__ import annotations

import numba
import numpy as np

from analysis import njit

__all__ = ["FaceTensorAccumulator", "parent_labels", "dip_classes", "curvature_noise", "ThicknessPlan",
           "plan_thickness_split", "distance_watershed", "DIP_KAPPA", "DIP_Z", "DIP_SPACING_SPREAD"]

from ._thickness_cuts import (DIP_SPACING_SPREAD, FaceTensorAccumulator, ThicknessPlan, parent_labels,  # noqa: E402
                              plan_thickness_split)

DIP_KAPPA = 0.02
DIP_Z = 3.5


@njit(cache=True, nogil=True, inline="always")
def _lambda_max(a, b, c, d, e, f):
    """Largest eigenvalue of the symmetric matrix [[a, d, e], [d, b, f], [e, f, c]]."""
    p1 = d * d + e * e + f * f
    q = (a + b + c) / 3.0
    p2 = (a - q) ** 2 + (b - q) ** 2 + (c - q) ** 2 + 2.0 * p1
    if p2 <= 1e-30:
        return q
    p = np.sqrt(p2 / 6.0)
    ba, bb, bc = (a - q) / p, (b - q) / p, (c - q) / p
    bd, be, bf = d / p, e / p, f / p
    det = ba * (bb * bc - bf * bf) - bd * (bd * bc - bf * be) + be * (bd * bf - bb * be)
    r = det / 2.0
    if r <= -1.0:
        phi = np.pi / 3.0
    elif r >= 1.0:
        phi = 0.0
    else:
        phi = np.arccos(r) / 3.0
    return q + 2.0 * p * np.cos(phi)


@njit(cache=True, nogil=True, parallel=True)
def _dip_kernel(den, smooth, threshold, tau, level, out):
    nz, ny, nx = den.shape
    for k in numba.prange(nz):
        for j in range(ny):
            for i in range(nx):
                v = den[k, j, i]
                if v < threshold:
                    out[k, j, i] = 0
                    continue
                out[k, j, i] = 1
                g = smooth[k, j, i]
                if g >= level or k == 0 or j == 0 or i == 0 or k == nz - 1 or j == ny - 1 or i == nx - 1:
                    continue
                a = smooth[k + 1, j, i] - 2 * g + smooth[k - 1, j, i]
                b = smooth[k, j + 1, i] - 2 * g + smooth[k, j - 1, i]
                c = smooth[k, j, i + 1] - 2 * g + smooth[k, j, i - 1]
                d = 0.25 * (smooth[k + 1, j + 1, i] - smooth[k + 1, j - 1, i] - smooth[k - 1, j + 1, i]
                            + smooth[k - 1, j - 1, i])
                e = 0.25 * (smooth[k + 1, j, i + 1] - smooth[k + 1, j, i - 1] - smooth[k - 1, j, i + 1]
                            + smooth[k - 1, j, i - 1])
                f = 0.25 * (smooth[k, j + 1, i + 1] - smooth[k, j + 1, i - 1] - smooth[k, j - 1, i + 1]
                            + smooth[k, j - 1, i - 1])
                if _lambda_max(a, b, c, d, e, f) > tau:
                    out[k, j, i] = 2


def dip_classes(denoised, smooth, *, threshold, tau, level):
    """Voxel classes of one block: 0 background, 1 solid, 2 solid on a grey-value dip (contact).

    Parameters
    ----------
    denoised : float32 ndarray (nz, ny, nx)
        Denoised grey values; solid is ``denoised >= threshold`` (ImageJ's rule).
    smooth : float32 ndarray, same shape
        Grey values smoothed for the Hessian (σ ≥ 1 voxel).
    threshold, tau, level : float
        Raw-unit threshold, curvature threshold (raw units per voxel²), grey level below
        which a dip may be a contact.
    """
    out = np.empty(denoised.shape, np.uint8)
    _dip_kernel(np.ascontiguousarray(denoised, np.float32), np.ascontiguousarray(smooth, np.float32),
                np.float32(threshold), float(tau), np.float32(level), out)
    return out


def curvature_noise(chain, noise_sigma: float, *, size: int = 40, seed: int = 0) -> float:
    """Sd (raw units / voxel²) of the second difference that ``chain`` leaves of white noise.

    ``chain(block) -> smoothed block`` is the filter chain that feeds the Hessian; it is run on
    a ``size³`` cube of Gaussian noise of sd ``noise_sigma`` (seeded, deterministic) and the
    sd of the x second difference in the interior is returned.
    """
    if noise_sigma <= 0:
        return 0.0
    rng = np.random.default_rng(seed)
    cube = rng.normal(0.0, noise_sigma, (size, size, size)).astype(np.float32)
    s = np.asarray(chain(cube), np.float64)
    m = size // 4
    core = s[m:-m, m:-m, m:-m]
    d2 = core[:, :, 2:] - 2 * core[:, :, 1:-1] + core[:, :, :-2]
    return float(d2.std())


# ------------------------------------------------------------------- plain watershed
def distance_watershed(mask, *, voxel_size_um, min_distance_vox: int | None):
    """Plain separation: Euclidean distance map → its maxima as seeds → watershed in the mask.

    The scikit-image recipe (``distance_transform_edt`` → ``peak_local_max`` →
    ``watershed``); whole volume only. ``min_distance_vox`` (voxels): least distance between
    seeds; None: the bodies' half-size, the median of the connected components' distance-map
    maxima weighted by their voxels (a cube's largest distance to its surface is its half-edge,
    and two touching cubes' centres are at least an edge apart). Returns uint32 labels.
    """
    from scipy import ndimage as ndi
    from skimage.feature import peak_local_max
    from skimage.segmentation import watershed

    dist = ndi.distance_transform_edt(mask, sampling=voxel_size_um).astype(np.float32)
    cc, n_cc = ndi.label(mask)
    if min_distance_vox is None:
        min_distance_vox = 1
        if n_cc:
            top = np.asarray(ndi.maximum(dist, cc, np.arange(1, n_cc + 1)), np.float64)
            size = np.bincount(cc.ravel(), minlength=n_cc + 1)[1:].astype(np.float64)
            order = np.argsort(top)
            cum = np.cumsum(size[order])
            half_um = top[order][int(np.searchsorted(cum, 0.5 * cum[-1]))]
            min_distance_vox = max(1, int(round(half_um / float(np.min(voxel_size_um)))))
    peaks = peak_local_max(dist, min_distance=max(1, int(min_distance_vox)), labels=cc, exclude_border=False)
    markers = np.zeros(mask.shape, np.int32)
    markers[tuple(peaks.T)] = np.arange(1, len(peaks) + 1)
    return watershed(-dist, markers, mask=mask).astype(np.uint32)
