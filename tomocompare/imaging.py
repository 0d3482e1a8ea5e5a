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

Large volumes, and the same stack whatever the blocks: the model runs z-slab by z-slab
(:func:`render_slabs`), each slab read with a halo of z-planes as wide as the widest kernel (PSF
and halo Gaussians, 4 σ), so every voxel sees the same neighbours as in the whole volume (the
y and x passes cover whole planes) and is computed by the same operations. The noise is one
stream drawn in raster order (numpy's generators give the same values drawn at once or in
pieces), the slabs finished in z order (a chain of tasks on dask), so a seed gives the same stack
bit for bit whatever the slab size: in memory, from dask blocks (``read_volume(..., lazy=True)``:
a lazy result), streamed to a file (``tomocompare voxelize`` with imaging options) or blurred on
Dask workers. With Poisson noise the Gaussian noise has a stream of its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from analysis import InputError, Volume

__all__ = ["synthetic_tomogram", "imaging_model", "render_slabs", "slab_planes_for_render", "BIT_DEPTHS"]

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


def _noise_and_quantise(img, rng, noise_sigma, photons, bit_depth, add=None, outside=None, outside_value=0.0, *,
                        normal_rng=None):
    if add is not None:
        img = img + add
    if photons is not None:
        img = rng.poisson(np.clip(img, 0, None).astype(np.float64) * photons).astype(np.float32) / np.float32(photons)
    if noise_sigma > 0:
        img = img + (normal_rng or rng).normal(0.0, noise_sigma, img.shape).astype(np.float32)
    if outside is not None:
        img = np.where(outside, np.float32(outside_value), img)
    if bit_depth == 32:
        return img.astype(np.float32, copy=False)
    top = 2**bit_depth - 1
    q = np.rint(np.clip(img, 0.0, 1.0) * top)
    return q.astype(np.uint8 if bit_depth == 8 else np.uint16)


#: Peak bytes per voxel of rendering one slab (contrast, blur, Laplacian passes, noise in float64).
RENDER_BYTES_PER_VOXEL = 40


@dataclass
class _Model:
    """The imaging model's parameters, prepared once for a grid; renders any z-slab of it."""

    shape: tuple
    vs: tuple
    sigma_vox: tuple
    halo: float
    halo_vox: tuple
    halo_scale_um: float
    bg: float
    fg: float
    noise: float
    photons: float | None
    bit_depth: int
    seed_seq: object
    add: np.ndarray | None
    outside: np.ndarray | None
    outside_value: float
    axis_xy: tuple
    snr: float

    @classmethod
    def build(cls, shape, vs, org, *, psf, halo, noise, photons, bit_depth, bg, fg, seed, rings, cupping, fov,
              outside_value, rotation_axis_um):
        nz_, ny_, nx_ = (int(v) for v in shape)
        if rotation_axis_um is None:
            axis_xy = (org[2] + 0.5 * nx_ * vs[2], org[1] + 0.5 * ny_ * vs[1])
        else:
            axis_xy = tuple(float(v) for v in np.asarray(rotation_axis_um, float).reshape(2))
        seed_seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        entropy = seed_seq.entropy
        ring_rng = np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=(2**31,)))
        add, outside = (_radial_maps((ny_, nx_), vs, org, axis_xy, fov, cupping, rings, ring_rng)
                        if (rings or cupping or fov is not None) else (None, None))
        halo_scale_um = max(psf, max(vs)) if halo != 0.0 else 0.0
        mid = 0.5 * (bg + fg)
        var = noise**2 + (mid / photons if photons is not None else 0.0)
        return cls(tuple(int(v) for v in shape), tuple(vs), tuple(psf / v for v in vs), halo,
                   tuple(halo_scale_um / v for v in vs), halo_scale_um, bg, fg, noise, photons, int(bit_depth),
                   seed_seq, add, outside, outside_value, axis_xy, (fg - bg) / math.sqrt(var) if var > 0 else math.inf)

    @property
    def out_dtype(self):
        return np.dtype(np.float32 if self.bit_depth == 32 else (np.uint8 if self.bit_depth == 8 else np.uint16))

    @property
    def reach(self) -> int:
        """Halo (z-planes) of a slab: the radius of the widest z-kernel (``int(4 σ + 0.5)``, scipy's)."""
        return max(int(4.0 * self.sigma_vox[0] + 0.5) if self.sigma_vox[0] > 0 else 0,
                   int(4.0 * self.halo_vox[0] + 0.5) if self.halo != 0.0 else 0)

    def windows(self, planes: int):
        """(z0, z1, lo, hi): each output slab z0..z1 and the fraction planes lo..hi it reads."""
        nz, h = self.shape[0], self.reach
        for z0 in range(0, nz, planes):
            z1 = min(nz, z0 + planes)
            yield z0, z1, max(0, z0 - h), min(nz, z1 + h)

    def blur(self, frac, lo: int, z0: int, z1: int, binary: bool = False) -> np.ndarray:
        """Contrast, PSF and halo (float32) of planes z0..z1 from fraction planes ``lo .. lo + len(frac)``
        (they include the halo): the same values as in the whole volume."""
        if binary:
            frac = (np.asarray(frac) != 0).astype(np.float32)
        return _blur_and_halo(np.asarray(frac), self.sigma_vox, self.halo, self.halo_vox, self.vs, self.halo_scale_um,
                              self.bg, self.fg)[z0 - lo:z1 - lo]

    def generators(self):
        """(Poisson, Gaussian) generators at the start of the stack: one stream drawn in raster order, so
        that the slabs, finished in z order, draw what the whole volume draws (the Gaussian noise has a
        stream of its own when there is Poisson noise too)."""
        rng = np.random.default_rng(self.seed_seq)
        if self.photons is None:
            return rng, rng
        own = np.random.SeedSequence(self.seed_seq.entropy, spawn_key=tuple(self.seed_seq.spawn_key) + (2**31 + 1,))
        return rng, np.random.default_rng(own)

    def finish(self, img, rngs) -> np.ndarray:
        """Noise and quantisation of blurred planes, drawing from ``rngs`` (:meth:`generators`) in order."""
        return _noise_and_quantise(img, rngs[0], self.noise, self.photons, self.bit_depth, self.add, self.outside,
                                   self.outside_value, normal_rng=rngs[1])

    def finish_from(self, img, states):
        """:meth:`finish` from generator states (a Dask task of a chain); returns (slab, states after)."""
        rngs = self.generators() if states is None else _restore(states)
        out = self.finish(img, rngs)
        return out, tuple(r.bit_generator.state for r in rngs) if rngs[0] is not rngs[1] else (rngs[0].bit_generator.state,)


def _restore(states):
    gens = []
    for st in states:
        bg = np.random.PCG64()
        bg.state = st
        gens.append(np.random.Generator(bg))
    return (gens[0], gens[0]) if len(gens) == 1 else tuple(gens)


def slab_planes_for_render(model, memory_limit=None) -> int:
    """z-planes per rendered slab within the budget (:data:`RENDER_BYTES_PER_VOXEL`, the halo on both sides)."""
    from ._budget import parse_memory_limit, slab_planes

    return slab_planes(model.shape[1] * model.shape[2], RENDER_BYTES_PER_VOXEL, parse_memory_limit(memory_limit),
                       halo=model.reach)


def render_slabs(get_fraction, model, *, memory_limit=None, binary: bool = False):
    """Yield ``(z0, quantised slab)`` of the stack, reading fraction planes through ``get_fraction(lo, hi)``.

    Each plane is read once: a slab's halo planes are kept for the next slab. The slabs are
    those :func:`synthetic_tomogram` computes, value for value.
    """
    planes = slab_planes_for_render(model, memory_limit)
    rngs = model.generators()
    buf, b0 = None, 0
    for z0, z1, lo, hi in model.windows(planes):
        if buf is None or lo >= b0 + len(buf):
            buf, b0 = np.asarray(get_fraction(lo, hi)), lo
        else:
            keep = buf[lo - b0:]
            buf = np.concatenate([keep, np.asarray(get_fraction(b0 + len(buf), hi))]) if hi > b0 + len(buf) else keep
            b0 = lo
        yield z0, model.finish(model.blur(buf, lo, z0, z1, binary), rngs)


def imaging_model(shape, voxel_size_um, origin_um, *, psf_sigma_um=0.0, halo=0.0, noise_sigma=0.0,
                  poisson_photons=None, bit_depth=16, background=0.2, foreground=0.8, seed=None, rings=0.0,
                  cupping=0.0, fov_radius_um=None, outside_value=0.0, rotation_axis_um=None):
    """The validated model of :func:`synthetic_tomogram` for a grid, and its ``meta["imaging"]`` entry.

    Returns
    -------
    (model, dict)
        ``model.render`` renders any z-slab (see :func:`render_slabs`); the dict is the record.
    """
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
    vs = tuple(float(v) for v in voxel_size_um)
    extent_um = max(n * v for n, v in zip(shape, vs))
    if psf > extent_um:
        raise InputError(f"psf_sigma_um = {psf:g} µm exceeds the volume's largest extent ({extent_um:g} µm): "
                         "the blur would erase every particle")
    rings = _check("rings", rings)
    cupping = _check("cupping", cupping, low=-math.inf)
    fov = _check("fov_radius_um", fov_radius_um, allow_none=True)
    if fov is not None and fov <= 0:
        raise InputError(f"fov_radius_um must be positive, got {fov_radius_um!r}")
    outside_value = _check("outside_value", outside_value, low=-math.inf)
    model = _Model.build(shape, vs, origin_um, psf=psf, halo=halo, noise=noise, photons=photons, bit_depth=bit_depth,
                         bg=bg, fg=fg, seed=seed, rings=rings, cupping=cupping, fov=fov, outside_value=outside_value,
                         rotation_axis_um=rotation_axis_um)
    axis_xy = model.axis_xy
    imaging = {"model": "contrast + gaussian psf + LoG halo + cupping + rings + poisson + gaussian noise + "
                        "quantisation + cylindrical field of view",
               "psf_sigma_um": psf, "halo": halo, "halo_scale_um": model.halo_scale_um, "noise_sigma": noise,
               "poisson_photons": photons, "bit_depth": int(bit_depth), "background": bg, "foreground": fg,
               "seed": None if seed is None else (int(seed) if np.isscalar(seed) else str(seed)),
               "intensity_scale": float(2**bit_depth - 1) if bit_depth != 32 else 1.0,
               "snr": model.snr, "lazy": False, "rings": rings, "cupping": cupping,
               "noise_streams": "one stream in raster order (Gaussian: its own with Poisson)", "fov_radius_um": fov, "outside_value": outside_value,
               "rotation_axis_um": [float(axis_xy[0]), float(axis_xy[1])]}
    return model, imaging


def synthetic_tomogram(fraction: Volume, *, psf_sigma_um: float = 0.0, halo: float = 0.0,
                       noise_sigma: float = 0.0, poisson_photons: float | None = None, bit_depth: int = 16,
                       background: float = 0.2, foreground: float = 0.8, seed=None, rings: float = 0.0,
                       cupping: float = 0.0, fov_radius_um: float | None = None, outside_value: float = 0.0,
                       rotation_axis_um=None, memory_limit=None) -> Volume:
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
    memory_limit : int or str, optional
        Budget of the slabs (:func:`tomocompare._budget.parse_memory_limit`); the result does not depend on it.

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
    vs = fraction.voxel_size_um
    model, imaging = imaging_model(fraction.shape, vs, fraction.origin_um, psf_sigma_um=psf_sigma_um, halo=halo,
                                   noise_sigma=noise_sigma, poisson_photons=poisson_photons, bit_depth=bit_depth,
                                   background=background, foreground=foreground, seed=seed, rings=rings,
                                   cupping=cupping, fov_radius_um=fov_radius_um, outside_value=outside_value,
                                   rotation_axis_um=rotation_axis_um)
    data = fraction.data
    binary = fraction.kind == "binary"  # 0/255 (ImageJ's binary) or 0/1: any non-zero voxel is solid
    planes = slab_planes_for_render(model, memory_limit)
    if hasattr(data, "map_overlap"):
        import dask
        import dask.array as da

        parts, states = [], None
        for z0, z1, lo, hi in model.windows(planes):  # blur per slab in parallel; the noise in a chain, in z order
            img = dask.delayed(model.blur)(data[lo:hi], lo, z0, z1, binary)
            done = dask.delayed(model.finish_from, nout=2)(img, states)
            states = done[1]
            parts.append(da.from_delayed(done[0], shape=(z1 - z0,) + data.shape[1:], dtype=model.out_dtype))
        out = da.concatenate(parts, axis=0)
    else:
        out = np.empty(data.shape, model.out_dtype)
        rngs = model.generators()
        for z0, z1, lo, hi in model.windows(planes):
            out[z0:z1] = model.finish(model.blur(np.asarray(data[lo:hi]), lo, z0, z1, binary), rngs)
    imaging["lazy"] = hasattr(data, "map_overlap")
    meta = {k: v for k, v in fraction.meta.items() if not k.startswith("_")}
    meta["imaging"] = imaging
    if "_h5file" in fraction.meta:
        meta["_h5file"] = fraction.meta["_h5file"]  # keeps a lazy HDF5 source open
    return Volume(out, vs, fraction.origin_um, "grayscale", meta)
