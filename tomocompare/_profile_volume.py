"""``profile`` of a stack along a named axis over the whole stack, and the stack's solid threshold and
grey levels (shared with the tilted route of :mod:`tomocompare._profile_walls`)."""

from __future__ import annotations

import numpy as np

import analysis as an
from analysis import InputError, Volume

from ._profile_common import (ProfileResult, check_volume_options, empty_summary, mean_in, orientation_summary,
                              profile_columns, resolve_wavelength, wall_and_centre)
from ._profile_blocks import label_counts_blocks, volume_networks_blocks
from ._profile_walls import WINDOW_VOXELS

__all__ = ["measure_volume", "threshold_value", "stack_grey_levels", "LAZY_CHUNK_VOXELS"]

#: Peak bytes per voxel of a halo-padded structure-tensor block (analysis: ≈ 1.2 GB for 32 M voxels).
_ST_BYTES_PER_VOXEL = 40

#: Block edge (voxels) of the segmentation behind ``density="grey"`` for a lazy (out-of-core) stack.
LAZY_CHUNK_VOXELS = 256


def threshold_value(volume, threshold, warnings, *, sample: bool = False, mask=None):
    """(method, value) of the solid threshold of a grayscale stack (``value >= t`` is solid); (None, None)
    for other kinds.

    ``threshold`` None is the route's default (:func:`analysis.default_threshold`): Otsu along a named
    axis over the whole stack, ``midpoint`` for a ``sample`` route (walls along any normal, a mask,
    field of view or ROI). A method is ImageJ's ``setAutoThreshold("<Method> dark stack")`` on the
    stack histogram of the raw stack, or of the voxels where ``mask`` (the sample) is true, as Fiji
    within a selection (:func:`analysis.threshold_value`); a number is used as given. A constant
    stack has no automatic threshold: nothing is solid then (ImageJ would select every voxel), with a
    warning.
    """
    t = an.default_threshold(threshold, sample=sample)
    if volume.kind != "grayscale":
        return None, None
    if not isinstance(t, str):
        return "value", float(t)
    hist = an.stack_histogram(volume.data, source=volume.meta.get("source"), mask=mask)
    if not hist.max > hist.min:
        warnings.append(f"constant {'sample' if mask is not None else 'stack'} (every voxel = {hist.min:g}): "
                        f"no {t} threshold, nothing is solid")
        return t, float(np.nextafter(hist.max, np.inf))
    return t, an.threshold_value(t, hist)


def stack_grey_levels(volume: Volume, warnings, given=None, *, mask=None) -> dict:
    """Background and solid grey levels b, f: ``given`` (b, f), else measured where
    :func:`tomocompare.segment.segment` (its defaults: separated particles, so that unresolved gaps
    between stacked platelets stay out of the solid level) puts the background and the particles' interiors.

    Parameters
    ----------
    volume : Volume
        Grayscale stack.
    warnings : list of str
        The route's warnings; the level measurement's are appended (``grey density: ...``).
    given : (float, float), optional
        (background, solid) grey values, raw units: used as given.
    mask : ndarray of bool, shape (nz, ny, nx), optional
        The sample (:func:`tomocompare._sample_mask.prepare_stack`). The levels and the mean grey value
        come from its voxels only (:func:`tomocompare._partial_volume.grey_levels` with ``mask``), and
        the segmentation thresholds at segment's default method on the sample's histogram
        (:func:`threshold_value` with ``mask``, as the route's own threshold), so that the constant
        outside a field of view is taken neither for the matrix nor into the threshold. The labels
        still cover the stack (a particle outside the sample still bounds the distances inside).
        None: every voxel, segment's own threshold and levels.

    Returns
    -------
    dict
        :func:`tomocompare._partial_volume.grey_levels`'s result (``given``: b, f and ``given=True``).
    """
    if given is not None:
        b, f = (float(v) for v in given)
        if not f > b:
            raise InputError(f"grey_levels must be (background, solid) with solid > background, got {given!r}")
        return {"background": b, "foreground": f, "volume_fraction": True, "warnings": [], "given": True}
    from ._partial_volume import grey_levels
    from .segment import DEFAULT_THRESHOLD, segment

    lazy = not isinstance(volume.data, np.ndarray)  # dask/zarr/HDF5: segmented block by block, out of core
    chunks = LAZY_CHUNK_VOXELS if lazy else None
    if mask is None:
        levels = segment(volume, chunks=chunks).meta["grey_levels"]
    else:  # segment's whole-stack levels (meta) are not used here
        _, thr = threshold_value(volume, DEFAULT_THRESHOLD, [], mask=mask)
        labels = segment(volume, threshold=thr, chunks=chunks).labels.data
        levels = grey_levels(volume.data, labels, mean_grey=_mean_in(volume.data, mask), mask=mask)
    warnings.extend(f"grey density: {w}" for w in levels["warnings"])
    return levels


def _mean_in(data, mask, slab: int = 32) -> float:
    """Mean grey value of the voxels where ``mask`` is true, z-slab by z-slab (float64 sums)."""
    total, n = 0.0, 0
    for z0 in range(0, data.shape[0], slab):
        sel = np.asarray(mask[z0:z0 + slab], bool)
        total += float(np.asarray(data[z0:z0 + slab])[sel].sum(dtype=np.float64))
        n += int(np.count_nonzero(sel))
    return total / n


def grey_layers(volume: Volume, axis, warnings, given=None):
    """Solid fraction per layer from the grey values: (layer mean − b)/(f − b), or None when b, f fail
    (levels from :func:`stack_grey_levels`)."""
    mean_grey = an.volume_layer_profile(volume.with_data(volume.data, kind="fraction"), axis=axis)
    levels = stack_grey_levels(volume, warnings, given)
    if levels["volume_fraction"] is None:
        warnings.append("grey density unavailable: voxel counts used")
        return None, levels
    return (mean_grey - levels["background"]) / (levels["foreground"] - levels["background"]), levels


def _st_block_voxels(memory_limit):
    """Largest halo-padded structure-tensor block within the budget, voxels (the blocks' depth and y-strips
    follow from it: :func:`analysis.structure_tensor_orientation`)."""
    from ._budget import parse_memory_limit

    return max(2**20, parse_memory_limit(memory_limit) // _ST_BYTES_PER_VOXEL)


def measure_volume(volume: Volume, *, axis, wavelength, bins, connectivity, threshold, percolation, orientation,
                   sigma_window_um, density="voxels", grey_levels=None, memory_limit=None,
                   scheduler=None) -> ProfileResult:
    """A stack along the named ``axis`` over the whole stack (layer sums, structure tensor, connected
    regions; label volumes also count particles per bin); the summary holds the route's ``warnings``.
    Beyond ``memory_limit`` label counts and networks go block by block (:mod:`tomocompare._profile_blocks`,
    on the Dask ``scheduler`` when given), the structure tensor slab by slab: the same result."""
    ax = an.axis_index(axis)
    arr_axis = 2 - ax
    warnings = []
    check_volume_options(connectivity, density)
    thr_method, thr = threshold_value(volume, threshold, warnings)
    layers = None
    grey = {}
    if density == "grey" and volume.kind == "grayscale":
        layers, grey = grey_layers(volume, axis, warnings, grey_levels)
    density_used = "grey" if layers is not None else "voxels"
    if layers is None:
        layers = an.volume_layer_profile(volume, axis=axis, threshold_value=thr)
    vs = volume.voxel_size_um[arr_axis]
    a0 = volume.origin_um[arr_axis]
    fine_e = a0 + np.arange(layers.size + 1) * vs
    edges = np.linspace(fine_e[0], fine_e[-1], bins + 1)
    density = an.rebin_profile(layers, fine_e, edges)
    extent = float(fine_e[-1] - fine_e[0])
    lam = resolve_wavelength(wavelength, volume.meta, layers, fine_e, warnings)
    wall, centre = wall_and_centre(layers, fine_e, extent / bins, lam, volume.meta, warnings)
    centres = 0.5 * (edges[:-1] + edges[1:])
    s = empty_summary()
    counts = np.full(bins, np.nan)
    solid_total = float(layers.mean())
    if solid_total == 0:
        warnings.append("empty volume: no solid voxels")
    elif solid_total == 1:
        warnings.append("all-solid volume: the wall fills the box")
    if volume.kind == "labels":  # slab by slab (tomocompare._profile_blocks)
        cnt, psum = label_counts_blocks(volume.data, volume.axis_centers_um(arr_axis), arr_axis, memory_limit)
        present = np.flatnonzero(cnt[1:] > 0) + 1
        centroid = psum[present] / cnt[present]
        idx = np.searchsorted(edges, centroid, side="right") - 1
        counts = np.bincount(idx[(idx >= 0) & (idx < bins)], minlength=bins).astype(float)
        s["n_particles"] = int(present.size)
    omean = np.full(bins, np.nan)
    ofwhm = np.full(bins, np.nan)
    tilt = sec = np.zeros(0)
    if orientation and solid_total > 0:
        vmin = float(min(volume.voxel_size_um))
        sw = sigma_window_um if sigma_window_um is not None else WINDOW_VOXELS * vmin
        st = an.structure_tensor_orientation(volume, axis=axis, edges_um=edges, sigma_window_um=sw,
                                             sigma_gradient_um=vmin, threshold_value=thr, progress_bar=an.progress,
                                             max_block_voxels=_st_block_voxels(memory_limit))
        omean, ofwhm = st["mean_deg"], st["fwhm_deg"]
        tilt, sec = orientation_summary(st, s, warnings)
    labels = None
    if percolation:  # block by block beyond the memory budget (tomocompare._profile_blocks)
        net = volume_networks_blocks(volume, connectivity=connectivity, threshold_value=thr,
                                     memory_limit=memory_limit, scheduler=scheduler)
        labels = volume.with_data(net["labels"], kind="labels", connectivity=connectivity)
        s.update(largest_cluster_fraction=net["largest_cluster_fraction"], n_clusters=net["n_clusters"],
                 largest_cluster_volume_fraction=net["largest_cluster_volume_fraction"], spans=net["spans"])
    structure, details = an.classify_structure(values=layers, edges_um=fine_e, lo_um=wall["lo_um"],
                                               hi_um=wall["hi_um"])
    s.update(volume_fraction=solid_total, max_density=float(density.max()),
             mean_density=mean_in(layers, fine_e, wall["lo_um"], wall["hi_um"]),
             wall_thickness_um=wall["thickness_um"], wall_lo_um=wall["lo_um"], wall_hi_um=wall["hi_um"],
             wall_centre_um=centre, wavelength_um=lam, structure=structure, threshold_value=thr,
             threshold_method=thr_method, density_source=density_used, grey_background=grey.get("background"),
             grey_foreground=grey.get("foreground"), **details)
    s["warnings"] = warnings
    return ProfileResult(profile=profile_columns(centres, centre, lam, density, counts, omean, ofwhm), summary=s,
                         tilt_deg=tilt, section_angle_deg=sec, network_labels=labels, edges_um=edges,
                         fine=dict(edges_um=fine_e, density=layers))
