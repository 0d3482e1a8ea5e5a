"""A synthetic X-ray holo-tomography model: fraction volume → grayscale stack with known truth.

The imaging model of :func:`synthetic_tomogram`, in the order it is applied (intensities on a
normalised scale where 0 and 1 are the ends of the output range):

1. **Contrast.** ``C = background + (foreground − background) · f``, ``f`` the partial-volume
   fraction in [0, 1] (:func:`tomocompare.voxelize.voxelize` in ``fraction`` mode).
2. **Blur.** ``B = G_σ * C``, a Gaussian point-spread function of standard deviation
   ``psf_sigma_um`` µm, converted to voxels per axis with the volume's voxel size (anisotropic
   voxels get anisotropic kernels). The 10–90 % rise of a blurred step edge is 2.563 σ.
3. **Phase-contrast halo.** Propagation-based (holo-)tomography shows bright/dark fringes at
   interfaces, proportional to the Laplacian of the projected phase (transport-of-intensity
   equation). Modelled as ``I = B − halo · s² · ∇²(G_s * C)`` with ``s = max(psf_sigma_um,
   one voxel)`` µm: the scale-normalised Laplacian of Gaussian, so that ``halo`` is dimensionless.
   The second-derivative kernels are made exactly zero-sum (a truncated sampled Gaussian's is
   not), so a uniform stack has no halo.
   At a step of height Δ = foreground − background the fringes reach ±halo·Δ/√(2πe) ≈ ±0.242·halo·Δ
   at ±s from the interface (bright on the dense side, dark on the light side for halo > 0).
4. **Noise.** Poisson photon noise first, when ``poisson_photons`` = N is given: ``I ← Poisson(N·I)/N``
   (N photons per unit intensity), then additive Gaussian (detector) noise of sd ``noise_sigma``.
   Before the noise, the reconstruction's artefacts about the rotation axis (the z axis through
   ``rotation_axis_um`` = (x, y), default the centre of the x–y extent; ``r`` the distance to it):
   **cupping** ``I ← I − cupping · (1 − (r/R)²)`` for ``r < R`` (a darker centre, 0 at the edge; ``R``
   the field-of-view radius, default half the smaller x–y extent), and **ring artefacts**
   ``I ← I + o_⌊r/v⌋``, one offset per ring of one voxel (``v`` the smaller of the x and y voxel
   sizes), ``o ~ N(0, rings)`` from a stream of its own (the noise of a seed does not change when
   rings are added).
5. **Quantisation.** ``bit_depth`` 8 or 16: ``round(clip(I, 0, 1) · (2**bit_depth − 1))`` as uint8 /
   uint16; 32: float32 ``I`` unclipped.
6. **Field of view.** With ``fov_radius_um`` = R, voxels with ``r > R`` are set to ``outside_value``
   (on the normalised scale, quantised like the rest: 0 → 0): a cylindrical reconstruction, constant
   outside.

Signal-to-noise ratio, recorded in ``meta["snr"]``: ``(foreground − background) / σ_noise`` with
``σ_noise² = noise_sigma² + I_mid / N`` the noise variance at the mid grey level
``I_mid = (foreground + background)/2`` (the Poisson term only with ``poisson_photons``); ``inf``
when there is no noise.

Large volumes: when ``fraction.data`` is a dask array (``read_volume(..., lazy=True)`` or an
out-of-core ``voxelize``), the filters run block by block with ``map_overlap`` (halos of 4 σ, plus
the halo scale) and the noise per block from seeds spawned from ``seed`` and the block index, so
the result is a lazy dask array reproducible for a given seed and chunking (its noise differs from
the in-memory result's; the noise-free part agrees).
"""

from __future__ import annotations

import math

import numpy as np

from analysis import InputError, Volume

__all__ = ["synthetic_tomogram", "BIT_DEPTHS"]

BIT_DEPTHS = (8, 16, 32)


def _check(name, value, *, low=0.0, allow_none=False):
    if value is None and allow_none:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < low:
        raise InputError(f"{name} must be finite and >= {low}, got {value!r}")
    return v


def _log_kernel_1d(sigma_vox: float, truncate: float = 4.0) -> np.ndarray:
    """Second derivative of a sampled Gaussian (per voxel², radius ``int(truncate·σ + 0.5)``),
    made exactly zero-sum: the truncated kernel's sum (−3.6e-5/σ² at σ = 1 voxel, growing with σ)
    is removed as that multiple of the normalised Gaussian, so that ∇² of a constant is 0."""
    radius = int(truncate * float(sigma_vox) + 0.5)
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    phi = np.exp(-0.5 * (x / sigma_vox) ** 2)
    phi /= phi.sum()
    k = phi * (x * x / sigma_vox**4 - 1.0 / sigma_vox**2)
    k -= k.sum() * phi
    return k


def _blur_and_halo(block, sigma_vox, halo, halo_vox, vs, halo_scale_um, background, foreground):
    """Contrast, Gaussian PSF and LoG halo of one float block (numpy, float32 in, float32 out)."""
    from scipy import ndimage as ndi

    c = background + (foreground - background) * block.astype(np.float32)
    img = ndi.gaussian_filter(c, sigma_vox, mode="nearest") if any(s > 0 for s in sigma_vox) else c.copy()
    if halo != 0.0:
        lap = np.zeros_like(c)
        for axis in range(3):
            # G_s'' along `axis` (zero-sum kernel), G_s along the others
            part = ndi.correlate1d(c, _log_kernel_1d(halo_vox[axis]), axis=axis, mode="nearest")
            for other in range(3):
                if other != axis:
                    part = ndi.gaussian_filter1d(part, halo_vox[other], axis=other, mode="nearest")
            lap += part / np.float32(vs[axis] ** 2)
        img -= np.float32(halo * halo_scale_um ** 2) * lap
    return img


def _radial_maps(shape_yx, vs, origin, axis_xy, fov_radius, cupping, rings, ring_rng):
    """(additive map (ny, nx) float32 or None, outside mask (ny, nx) bool or None) of the radial artefacts."""
    ny, nx = shape_yx
    y = origin[1] + (np.arange(ny) + 0.5) * vs[1] - axis_xy[1]
    x = origin[2] + (np.arange(nx) + 0.5) * vs[2] - axis_xy[0]
    r = np.sqrt(y[:, None] ** 2 + x[None, :] ** 2)
    ref = fov_radius if fov_radius is not None else 0.5 * min(ny * vs[1], nx * vs[2])
    add = None
    if cupping:
        add = (-cupping * np.clip(1.0 - (r / ref) ** 2, 0.0, None)).astype(np.float32)
    if rings:
        step = min(vs[1], vs[2])
        idx = (r / step).astype(np.int64)
        offsets = ring_rng.normal(0.0, rings, int(idx.max()) + 1).astype(np.float32)
        add = offsets[idx] if add is None else add + offsets[idx]
    outside = (r > fov_radius) if fov_radius is not None else None
    return add, outside


def _noise_and_quantise(img, rng, noise_sigma, photons, bit_depth, add=None, outside=None, outside_value=0.0):
    if add is not None:
        img = img + add
    if photons is not None:
        img = rng.poisson(np.clip(img, 0, None).astype(np.float64) * photons).astype(np.float32) / np.float32(photons)
    if noise_sigma > 0:
        img = img + rng.normal(0.0, noise_sigma, img.shape).astype(np.float32)
    if outside is not None:
        img = np.where(outside, np.float32(outside_value), img)
    if bit_depth == 32:
        return img.astype(np.float32, copy=False)
    top = 2**bit_depth - 1
    q = np.rint(np.clip(img, 0.0, 1.0) * top)
    return q.astype(np.uint8 if bit_depth == 8 else np.uint16)


def synthetic_tomogram(fraction: Volume, *, psf_sigma_um: float = 0.0, halo: float = 0.0,
                       noise_sigma: float = 0.0, poisson_photons: float | None = None, bit_depth: int = 16,
                       background: float = 0.2, foreground: float = 0.8, seed=None, rings: float = 0.0,
                       cupping: float = 0.0, fov_radius_um: float | None = None, outside_value: float = 0.0,
                       rotation_axis_um=None) -> Volume:
    """Render a grayscale holo-tomography-like stack from a partial-volume fraction volume.

    The model (contrast, Gaussian PSF, phase-contrast halo, Poisson and Gaussian noise,
    quantisation) is described in the module docstring.

    Parameters
    ----------
    fraction : Volume
        Solid fraction in [0, 1], shape (nz, ny, nx) (kind ``fraction``, or ``binary``: non-zero is solid;
        numpy or dask data).
    psf_sigma_um : float
        Standard deviation of the Gaussian PSF in µm (0: no blur).
    halo : float
        Amplitude of the edge fringe (scale-normalised Laplacian of Gaussian), dimensionless (0: none).
    noise_sigma : float
        Standard deviation of additive Gaussian noise, on the normalised intensity scale.
    poisson_photons : float, optional
        Photons per unit intensity for Poisson noise (None: no Poisson noise).
    bit_depth : {8, 16, 32}
        uint8, uint16 (clipped to [0, 1] and scaled to the full range) or float32.
    background, foreground : float
        Intensities of fraction 0 and 1 on the normalised scale.
    seed : int or numpy SeedSequence, optional
        Passed to ``np.random.default_rng``.
    rings : float
        Sd of the ring-artefact offsets (one per ring of one voxel about the rotation axis), on the
        normalised intensity scale (0: none).
    cupping : float
        Intensity lost at the rotation axis, falling to 0 at the field-of-view radius (0: none).
    fov_radius_um : float, optional
        Radius (µm) of the cylindrical field of view about the rotation axis; outside it every
        voxel is ``outside_value`` (None: the whole box is reconstructed).
    outside_value : float
        Intensity outside the field of view, normalised scale.
    rotation_axis_um : (x, y), optional
        Where the rotation axis (parallel to z) crosses the x–y plane, µm (default the centre of the box).

    Returns
    -------
    Volume
        kind ``grayscale``, same shape, voxel size and origin. ``meta["imaging"]`` holds every
        parameter, ``intensity_scale`` (output value of intensity 1.0) and ``snr``.

    Raises
    ------
    InputError
        Not a Volume, negative/non-finite parameters, unknown bit depth, background ≥ foreground.
    """
    if not isinstance(fraction, Volume):
        raise InputError(f"expected a Volume of solid fraction, got {type(fraction).__name__}")
    psf = _check("psf_sigma_um", psf_sigma_um)
    halo = _check("halo", halo, low=-math.inf)
    noise = _check("noise_sigma", noise_sigma)
    photons = _check("poisson_photons", poisson_photons, allow_none=True)
    if photons is not None and photons <= 0:
        raise InputError(f"poisson_photons must be positive, got {poisson_photons!r}")
    if bit_depth not in BIT_DEPTHS:
        raise InputError(f"bit_depth must be one of {BIT_DEPTHS}, got {bit_depth!r}")
    bg, fg = _check("background", background, low=-math.inf), _check("foreground", foreground, low=-math.inf)
    if not fg > bg:
        raise InputError(f"foreground ({foreground}) must exceed background ({background})")
    if bit_depth != 32 and not (0.0 <= bg and fg <= 1.0):
        raise InputError(f"background ({background}) and foreground ({foreground}) must lie in [0, 1]: a "
                         f"{bit_depth}-bit stack maps [0, 1] onto its full range and clips the rest")
    vs = fraction.voxel_size_um
    extent_um = max(n * v for n, v in zip(fraction.shape, vs))
    if psf > extent_um:
        raise InputError(f"psf_sigma_um = {psf:g} µm exceeds the volume's largest extent ({extent_um:g} µm): "
                         "the blur would erase every particle")
    rings = _check("rings", rings)
    cupping = _check("cupping", cupping, low=-math.inf)
    fov = _check("fov_radius_um", fov_radius_um, allow_none=True)
    if fov is not None and fov <= 0:
        raise InputError(f"fov_radius_um must be positive, got {fov_radius_um!r}")
    outside_value = _check("outside_value", outside_value, low=-math.inf)
    vs = fraction.voxel_size_um
    org = fraction.origin_um
    nz_, ny_, nx_ = fraction.data.shape
    if rotation_axis_um is None:
        axis_xy = (org[2] + 0.5 * nx_ * vs[2], org[1] + 0.5 * ny_ * vs[1])
    else:
        axis_xy = tuple(float(v) for v in np.asarray(rotation_axis_um, float).reshape(2))
    entropy = seed.entropy if isinstance(seed, np.random.SeedSequence) else seed
    ring_rng = np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=(2**31,)))
    add, outside = (_radial_maps((ny_, nx_), vs, org, axis_xy, fov, cupping, rings, ring_rng)
                    if (rings or cupping or fov is not None) else (None, None))
    sigma_vox = tuple(psf / v for v in vs)
    halo_scale_um = max(psf, max(vs)) if halo != 0.0 else 0.0
    halo_vox = tuple(halo_scale_um / v for v in vs)
    mid = 0.5 * (bg + fg)
    var = noise**2 + (mid / photons if photons is not None else 0.0)
    snr = (fg - bg) / math.sqrt(var) if var > 0 else math.inf
    data = fraction.data
    if fraction.kind == "binary":  # 0/255 (ImageJ's binary) or 0/1: any non-zero voxel is solid
        data = (data != 0).astype(np.float32)
    if hasattr(data, "map_overlap"):
        reach = [int(math.ceil(4.0 * max(s, h))) + 1 for s, h in zip(sigma_vox, halo_vox)]
        depth = {a: min(reach[a], max(0, data.shape[a] - 1)) for a in range(3)}
        blurred = data.map_overlap(_blur_and_halo, depth=depth, boundary="nearest", dtype=np.float32,
                                   sigma_vox=sigma_vox, halo=halo, halo_vox=halo_vox, vs=vs,
                                   halo_scale_um=halo_scale_um, background=bg, foreground=fg)
        seeds = np.random.SeedSequence(seed)
        n_blocks = int(np.prod(blurred.numblocks))
        children = seeds.spawn(n_blocks)
        numblocks = blurred.numblocks
        out_dtype = np.float32 if bit_depth == 32 else (np.uint8 if bit_depth == 8 else np.uint16)

        def finish(block, block_id=None, block_info=None):
            flat = int(np.ravel_multi_index(block_id, numblocks))
            loc = block_info[0]["array-location"] if block_info else None
            cut = (slice(*loc[1]), slice(*loc[2])) if loc else (slice(None), slice(None))
            return _noise_and_quantise(block, np.random.default_rng(children[flat]), noise, photons, bit_depth,
                                       None if add is None else add[cut], None if outside is None else outside[cut],
                                       outside_value)

        out = blurred.map_blocks(finish, dtype=out_dtype)
    else:
        rng = np.random.default_rng(seed)
        img = _blur_and_halo(np.asarray(data), sigma_vox, halo, halo_vox, vs, halo_scale_um, bg, fg)
        out = _noise_and_quantise(img, rng, noise, photons, bit_depth, add, outside, outside_value)
    imaging = {"model": "contrast + gaussian psf + LoG halo + cupping + rings + poisson + gaussian noise + "
                        "quantisation + cylindrical field of view",
               "psf_sigma_um": psf, "halo": halo, "halo_scale_um": halo_scale_um, "noise_sigma": noise,
               "poisson_photons": photons, "bit_depth": int(bit_depth), "background": bg, "foreground": fg,
               "seed": None if seed is None else (int(seed) if np.isscalar(seed) else str(seed)),
               "intensity_scale": float(2**bit_depth - 1) if bit_depth != 32 else 1.0,
               "snr": snr, "lazy": hasattr(data, "map_overlap"), "rings": rings, "cupping": cupping,
               "fov_radius_um": fov, "outside_value": outside_value,
               "rotation_axis_um": [float(axis_xy[0]), float(axis_xy[1])]}
    meta = {k: v for k, v in fraction.meta.items() if not k.startswith("_")}
    meta["imaging"] = imaging
    if "_h5file" in fraction.meta:
        meta["_h5file"] = fraction.meta["_h5file"]  # keeps a lazy HDF5 source open
    return Volume(out, vs, fraction.origin_um, "grayscale", meta)
