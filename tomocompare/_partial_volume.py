"""Solid volume fraction from grey values: the partial-volume estimate.

A binary segmentation cannot be more accurate than its voxels: a gap of 0.05 µm between two
platelet faces imaged at 0.1 µm voxels and blurred by the PSF stays above any threshold and is
counted as solid, and every threshold other than the exact mid-grey moves each surface. The
grey values themselves carry the volume: for an imaging model that is linear in the solid
fraction — PSF blur and a zero-sum phase halo preserve the mean, noise has zero mean — the mean
grey value of the stack is ``b + φ (f − b)``, with ``b`` and ``f`` the grey levels of pure
background and pure solid. So

    φ = (mean grey − b) / (f − b),

with ``b`` and ``f`` measured where the image is flat: background voxels farther than
``FAR_VOXELS`` from any segmented particle, and the brightest shell of particle voxels at
chessboard distance ≥ 3 from the background and from any other particle's label that holds
enough voxels (shallower shells are dimmed by the blur or brightened by a phase fringe;
deeper, darker ones come from merged regions whose unresolved gaps pull them down). The
segmentation only decides *where* the two levels are measured, not the volume, so a threshold
shift or gaps closed by the blur do not bias φ. The levels are measured on evenly spaced z-slabs
of ``SAMPLE_VOXELS`` core voxels, more where those hold too few voxels of either level (levels,
unlike fractions, do not need every voxel); the mean grey value comes from the histogram pass
over every voxel.

Narrow matrix, thin particles, a sample (measured on ``benchmarks/bench_walls.py``'s lamellar
reconstructions: gaps between walls ≈ 12 voxels, platelets 3 voxels thick): when fewer than
``MIN_LEVEL_VOXELS`` background voxels lie farther than ``FAR_VOXELS``, ``b`` comes from the voxels
farther than the largest distance that leaves that many (at least 2: shell 1 touches the surface);
when no shell ≥ 3 deep holds enough voxels, ``f`` comes from the brightest shell ≥ 2 deep holding
``MIN_SHELL_VOXELS`` (the surface shell, half blurred, is the last resort); each with a warning.
With ``mask`` (the sample: a field of view, a mask, an ROI) only the sample's voxels enter the
shells, so that the constant outside a reconstruction's field of view is not taken for the matrix.

The shell means (mean grey value against the distance to the particle surface, outside and
inside) are returned too: they are the measured edge-spread profile, and they tell whether the
levels were reached (``warnings``).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np

from analysis import njit

__all__ = ["grey_levels", "FAR_VOXELS", "SAMPLE_VOXELS", "MIN_LEVEL_VOXELS", "MIN_SHELL_VOXELS"]

#: Background level: voxels at chessboard distance > FAR_VOXELS from every particle.
FAR_VOXELS = 8
#: Most core voxels read to measure the levels (evenly spaced z-slabs).
SAMPLE_VOXELS = 2**23
#: Each level is measured on at least this many voxels.
MIN_LEVEL_VOXELS = 5000
#: Thin particles (no shell FRINGE_VOXELS deep holds enough voxels): a shell 2 or more deep holding this many
#: voxels gives the solid level (the standard error of its mean under 5 % of the noise sd).
MIN_SHELL_VOXELS = 500
#: A shell counts for the solid level when it holds this share of the surface shell's voxels.
SHELL_SHARE = 0.05
#: Inside shells shallower than this (voxels) are passed over for the solid level when deeper ones exist.
FRINGE_VOXELS = 3
#: Core thickness (slices) of one sampled z-slab.
SLAB_SLICES = 16
#: A level counts as reached when the last two shells differ by less than this × (f − b).
CONVERGED = 0.01


@njit(cache=True, nogil=True)
def _chessboard(seed, kmax):
    """Chessboard distance (voxels) to the nearest ``seed`` voxel, clamped at ``kmax + 1`` (≤ 254).

    Two raster passes over the 26-neighbourhood with unit weights (exact for this metric), on a
    copy padded by one far voxel so that the 13 causal neighbours need no bounds checks. Per row, the
    minimum of the 12 neighbours in rows already final is taken first (a loop that vectorises), then
    the scan along the row adds the 13th.
    """
    nz, ny, nx = seed.shape
    d = np.full((nz + 2, ny + 2, nx + 2), np.uint8(kmax + 1), np.uint8)
    for z in range(nz):
        for y in range(ny):
            for x in range(nx):
                if seed[z, y, x]:
                    d[z + 1, y + 1, x + 1] = 0
    m12 = np.empty(nx + 2, np.uint8)  # per row, the 12 causal neighbours outside the row (vectorised)
    for z in range(1, nz + 1):
        for y in range(1, ny + 1):
            a, b, c, e, r = d[z - 1, y - 1], d[z - 1, y], d[z - 1, y + 1], d[z, y - 1], d[z, y]
            for x in range(1, nx + 1):
                m12[x] = min(min(min(a[x - 1], a[x]), min(a[x + 1], b[x - 1])),
                             min(min(b[x], b[x + 1]), min(c[x - 1], c[x])),
                             min(min(c[x + 1], e[x - 1]), min(e[x], e[x + 1])))
            for x in range(1, nx + 1):
                if r[x] == 0:
                    continue
                m = min(m12[x], r[x - 1]) + 1
                if m < r[x]:
                    r[x] = m
    for z in range(nz, 0, -1):
        for y in range(ny, 0, -1):
            a, b, c, e, r = d[z + 1, y - 1], d[z + 1, y], d[z + 1, y + 1], d[z, y + 1], d[z, y]
            for x in range(1, nx + 1):
                m12[x] = min(min(min(a[x - 1], a[x]), min(a[x + 1], b[x - 1])),
                             min(min(b[x], b[x + 1]), min(c[x - 1], c[x])),
                             min(min(c[x + 1], e[x - 1]), min(e[x], e[x + 1])))
            for x in range(nx, 0, -1):
                if r[x] == 0:
                    continue
                m = min(m12[x], r[x + 1]) + 1
                if m < r[x]:
                    r[x] = m
    return d[1:-1, 1:-1, 1:-1]


@njit(cache=True, nogil=True)
def _surface_seeds(labels):
    """Seeds of the inside distance: background voxels and voxels 6-adjacent to another label."""
    nz, ny, nx = labels.shape
    s = np.zeros(labels.shape, np.bool_)
    for z in range(nz):
        for y in range(ny):
            for x in range(nx):
                v = labels[z, y, x]
                if v == 0:
                    s[z, y, x] = True
                    continue
                if ((z > 0 and labels[z - 1, y, x] != v and labels[z - 1, y, x] != 0)
                        or (z < nz - 1 and labels[z + 1, y, x] != v and labels[z + 1, y, x] != 0)
                        or (y > 0 and labels[z, y - 1, x] != v and labels[z, y - 1, x] != 0)
                        or (y < ny - 1 and labels[z, y + 1, x] != v and labels[z, y + 1, x] != 0)
                        or (x > 0 and labels[z, y, x - 1] != v and labels[z, y, x - 1] != 0)
                        or (x < nx - 1 and labels[z, y, x + 1] != v and labels[z, y, x + 1] != 0)):
                    s[z, y, x] = True
    return s


@njit(cache=True, nogil=True)
def _shell_sums(raw, labels, d_out, d_in, sample, z0, z1, sums_out, counts_out, sums_in, counts_in):
    """Accumulate grey sums and counts per distance shell over slices z0:z1 of the slab, the voxels where
    ``sample`` is true only."""
    ny, nx = raw.shape[1], raw.shape[2]
    for z in range(z0, z1):
        for y in range(ny):
            for x in range(nx):
                if not sample[z, y, x]:
                    continue
                g = np.float64(raw[z, y, x])
                if labels[z, y, x] == 0:
                    k = d_out[z, y, x]
                    sums_out[k] += g
                    counts_out[k] += 1
                else:
                    k = d_in[z, y, x]
                    sums_in[k] += g
                    counts_in[k] += 1


def _slab_order(nz: int, slab: int) -> list[int]:
    """First slices of every z-slab, ordered so that each prefix is spread evenly over the stack."""
    n = -(-nz // slab)
    order, seen = [], set()
    for level in range(max(1, n).bit_length() + 1):
        step = 2 ** level
        for k in range(step):
            i = int((k + 0.5) * n / step)
            if i not in seen:
                seen.add(i)
                order.append(i * slab)
    return order


def _enough(counts_out, counts_in, kmax) -> bool:
    """Both levels measurable from these shell counts (see :func:`grey_levels`).

    Thin particles (no shell ``FRINGE_VOXELS`` or more deep holds ``SHELL_SHARE`` of the surface shell's
    voxels: 4-voxel platelets have none) are done once a shell ≥ 2 deep holds ``MIN_SHELL_VOXELS``:
    reading on adds voxels to every shell in the same proportion, so it would not make a deep shell count.
    """
    if counts_out[-1] < MIN_LEVEL_VOXELS:
        return False
    deep = counts_in[FRINGE_VOXELS:kmax + 1]
    if (deep >= max(MIN_LEVEL_VOXELS, SHELL_SHARE * counts_in[1])).any():
        return True
    thin = not (deep >= SHELL_SHARE * counts_in[1]).any()
    return thin and bool((counts_in[2:kmax + 1] >= MIN_SHELL_VOXELS).any())


def grey_levels(data, labels, *, mean_grey: float, far_voxels: int = FAR_VOXELS,
                sample_voxels: int = SAMPLE_VOXELS, mask=None, progress_bar=None) -> dict:
    """Background and solid grey levels, and the partial-volume solid fraction.

    Parameters
    ----------
    data : array_like, shape (nz, ny, nx)
        Raw grey values (numpy, dask, zarr, h5py; read slab by slab), not denoised.
    labels : array_like, shape (nz, ny, nx)
        Particle labels of the same stack (0 = background).
    mean_grey : float
        Mean raw grey value over every voxel of the stack (of the sample, with ``mask``).
    far_voxels : int
        Background voxels farther than this (chessboard, voxels) from every particle give ``b``.
    sample_voxels : int
        This many core voxels are read (evenly spaced z-slabs of 16 slices), more when the
        sample holds too few voxels for either level.
    mask : array_like of bool, shape (nz, ny, nx), optional
        The sample (:func:`tomocompare._sample_mask.sample_mask`): only its voxels enter the shells
        and the levels; the distances still see every label (a particle outside the sample is a
        particle). None: every voxel.
    progress_bar : callable, optional
        Wraps the slab iterator (e.g. ``analysis.progress``).

    Returns
    -------
    dict
        ``volume_fraction`` (φ, None when a level could not be measured), ``background``
        and ``foreground`` (b, f in raw units), ``foreground_depth_voxels`` (inside shell used
        for f), ``background_distance_voxels`` (b is the mean of the voxels at least this far
        from every particle: ``far_voxels + 1``, or less in a narrow matrix), ``shells_out`` / ``shells_in`` (mean grey value at chessboard distance
        1…far_voxels+1 outside / inside the particles: the edge-spread profile; the last one
        holds every voxel farther), ``counts_in`` (voxels per inside shell),
        ``n_background`` / ``n_foreground`` (voxels behind each level), ``sampled_fraction``
        and ``warnings`` (list of str).
    """
    nz, ny, nx = (int(s) for s in data.shape)
    kmax = int(far_voxels)
    pad = kmax + 1
    order = _slab_order(nz, SLAB_SLICES)
    sums_out = np.zeros(kmax + 2)
    counts_out = np.zeros(kmax + 2, np.int64)
    sums_in = np.zeros(kmax + 2)
    counts_in = np.zeros(kmax + 2, np.int64)
    it = order if progress_bar is None else progress_bar(order)
    n_read = 0
    with ThreadPoolExecutor(1) as pool:
        for z0 in it:
            if n_read * SLAB_SLICES * ny * nx >= sample_voxels and _enough(counts_out, counts_in, kmax):
                break  # a sparse stack reads on until both levels have their voxels
            n_read += 1
            z1 = min(nz, z0 + SLAB_SLICES)
            a, b = max(0, z0 - pad), min(nz, z1 + pad)
            lab = np.ascontiguousarray(labels[a:b])
            raw = np.ascontiguousarray(data[a:b])
            sample = np.ones(lab.shape, np.bool_) if mask is None else np.ascontiguousarray(mask[a:b], np.bool_)
            # the two distances at once (numba releases the GIL): the same values as one after the other
            inside = pool.submit(lambda lab_slab: _chessboard(_surface_seeds(lab_slab), kmax), lab)
            d_out = _chessboard(lab != 0, kmax)
            d_in = inside.result()
            _shell_sums(raw, lab, d_out, d_in, sample, z0 - a, z1 - a, sums_out, counts_out, sums_in, counts_in)
    sampled = n_read * SLAB_SLICES / max(nz, 1)
    shells_out = np.where(counts_out > 0, sums_out / np.maximum(counts_out, 1), np.nan)[1:]
    shells_in = np.where(counts_in > 0, sums_in / np.maximum(counts_in, 1), np.nan)[1:]
    warnings = []
    out = {"volume_fraction": None, "background": None, "foreground": None, "foreground_depth_voxels": None,
           "shells_out": shells_out.tolist(), "shells_in": shells_in.tolist(),
           "counts_in": counts_in[1:].tolist(), "n_background": int(counts_out[-1]),
           "background_distance_voxels": None,
           "n_foreground": 0, "sampled_fraction": float(min(1.0, sampled)), "warnings": warnings}
    # the background: the voxels farther than far_voxels from every particle; where fewer lie that far
    # (the matrix of a lamellar sample between its walls, a sample cut to a mask), the voxels farther
    # than the largest distance ≥ 1 beyond which MIN_LEVEL_VOXELS remain (shell 1 touches the surface)
    far_n = np.cumsum(counts_out[::-1])[::-1]  # voxels at distance >= k, k = 0..kmax+1
    far_s = np.cumsum(sums_out[::-1])[::-1]
    reach = [k for k in range(kmax + 1, 1, -1) if far_n[k] >= MIN_LEVEL_VOXELS]
    if not reach:
        warnings.append(f"background level not measured: fewer than {MIN_LEVEL_VOXELS} voxels lie farther than "
                        f"1 voxel from every particle")
        return out
    b_from = reach[0]
    bg = float(far_s[b_from] / far_n[b_from])
    out.update(n_background=int(far_n[b_from]), background_distance_voxels=b_from)
    if b_from <= kmax:
        warnings.append(f"background level measured {b_from} or more voxels from the particles: fewer than "
                        f"{MIN_LEVEL_VOXELS} voxels lie farther than {kmax} (a narrow matrix, e.g. between walls)")
    # the brightest inside shell at least FRINGE_VOXELS deep that holds enough voxels: shallower shells
    # are dimmed by the blur or brightened by a phase fringe; darker deeper ones come from merged regions
    # whose unresolved gaps pull them down; the last bin (everything deeper) is left out for that reason.
    need = max(MIN_LEVEL_VOXELS, SHELL_SHARE * counts_in[1])
    common = np.nonzero(counts_in[1:kmax + 1] >= need)[0] + 1
    if common.size == 0:
        warnings.append(f"solid level not measured: fewer than {MIN_LEVEL_VOXELS} particle voxels in the sample")
        return out
    deep = common[common >= FRINGE_VOXELS]
    # thin particles (no shell FRINGE_VOXELS deep holds enough voxels): the shells below the surface
    # shell (≥ 2 deep) that hold MIN_SHELL_VOXELS; the surface shell itself is half blurred
    thin = np.nonzero(counts_in[2:kmax + 1] >= MIN_SHELL_VOXELS)[0] + 2
    candidates = deep if deep.size else (thin if thin.size else common[-1:])
    if not deep.size:
        warnings.append(f"solid level measured only {int(candidates.max())} voxels inside the particles (thin "
                        "particles or a sparse stack): the solid fraction may be biased high")
    depth = int(candidates[np.argmax(sums_in[candidates] / counts_in[candidates])])
    fg = float(sums_in[depth] / counts_in[depth])
    if not fg > bg:
        warnings.append(f"solid level {fg:g} not above the background level {bg:g}")
        return out
    contrast = fg - bg
    if b_from >= 2 and abs(shells_out[b_from - 2] - bg) > CONVERGED * contrast:
        warnings.append(f"background not flat at {b_from - 1} voxels from the particles (the edge profile is wider): "
                        "the solid fraction is biased")
    rising = depth >= 2 and counts_in[depth - 1] and shells_in[depth - 1] - shells_in[depth - 2] > CONVERGED * contrast
    if depth == common[-1] and rising:
        warnings.append(f"solid level not reached {depth} voxels inside the particles (particles thin against "
                        "the blur): the solid fraction is biased high")
    out.update(volume_fraction=float((mean_grey - bg) / contrast), background=bg, foreground=fg,
               foreground_depth_voxels=depth, n_foreground=int(counts_in[depth]))
    return out
