"""Segmentation of tomograms: grey values → particle labels → the particle table.

``segment(volume)`` turns a calibrated grey-value stack (8/16-bit integers or finite
floats) into a label volume and the particle table of docs/contracts.md (plus ``volume_um3`` and
``touches_edge``), so that ``profile`` and ``report`` treat an experiment like a
simulation.

Pipeline (each step a private module, run block by block with halos):

1. one pass over the raw values: ImageJ's 256-bin stack histogram, noise σ
   (:mod:`tomocompare._intensity`);
2. denoising (``"auto"``: a Gaussian whose σ follows the measured SNR);
3. global threshold, ImageJ's (:func:`analysis.threshold_value`; Otsu by default) on the stack that
   is thresholded: the denoised stack (float32, its own min..max, as Fiji bins a 32-bit stack after
   *Gaussian Blur 3D*) when a filter ran, else the raw stack (its 8/16-bit or float histogram,
   the value ``profile`` finds). Solid is ``value >= threshold``, ImageJ's rule;
4. separation of touching particles (:mod:`tomocompare._separation`): ``"oriented"`` (grey-
   value dips along the local normal + thickness cuts along the particle normal, then
   growth back over the cuts; then regions that are not one disk are split where the local
   sheet normal jumps, :mod:`tomocompare._junctions`; regions left mixing parts of platelets at small angles
   give their voxels to the neighbours whose slabs hold them (their detached remains as large as a platelet
   piece become regions of their own), :mod:`tomocompare._mixtures`; touching parts of one disk left in
   different regions are joined, :func:`tomocompare._pieces.merge_fragments`; and the slivers these steps
   left join the region they touch most, :func:`tomocompare._pieces.absorb_slivers`),
   ``"watershed"`` (plain distance-map watershed, whole volume only; the default for cubes) or ``"none"``
   (connected components);
5. clean-up: enclosed holes filled (:mod:`tomocompare._holes`), components below ``min_size_voxels`` dropped;
6. per-label moments in one pass (:mod:`tomocompare._regions`) → table; a platelet region whose
   moment cylinder exceeds its voxels by more than ``FIT_TOLERANCE`` is flagged ``merged`` and
   shrunk to its volume; after the grey levels (7), the platelets' thickness is corrected for the
   threshold's shift of their faces (:mod:`tomocompare._physical_fit`), and the table's density profile
   is checked against the voxels'.

With ``chunks`` the stack is processed in blocks (:mod:`tomocompare._chunked`): the labels
and the table are identical to the whole-volume result (tested), and a lazy (dask/zarr/
HDF5) source is never loaded whole; intermediates then live in temporary files.

Empty blocks: a block whose denoised core never reaches the threshold is class 0 throughout
(a voxel's class is 0 exactly where its denoised value is < the threshold, contacts included:
:func:`tomocompare._separation.dip_classes`). Every block is denoised (the threshold needs the
whole histogram); after that, an empty block skips the classes, takes one background label
without a labelling pass in the hole filling (and no moments pass there when it is larger than
the largest hole filled), and is skipped by the separation (labelling, moments, face tensors,
column profiles, cuts, growth) and the measurement: its intermediates and labels stay 0. A hole
that fills a whole empty block makes it solid, and it is processed like any other. The
grey-level step (7) still reads every voxel. ``meta["n_blocks_skipped"]`` counts the blocks
skipped.

Peak memory, whole volume: input + 1 B/voxel classes + 2 × 4 B/voxel labels + 3 × 4 B/voxel
float32 filter buffers (≈ 21 B/voxel: 2.8 GB for 512³); chunked: the same per block, and on disk
(:data:`SCRATCH_DISK_BYTES_PER_VOXEL`) the classes and labels as compressed tiles
(:class:`tomocompare._diskarray.TileArray`) and no denoised stack: each access to it denoises the raw
stack again over the window and the filter's halo (:class:`tomocompare._intensity.DenoisedArray`).
A memory budget (``memory_limit``) picks the path: the whole volume when
:data:`WHOLE_BYTES_PER_VOXEL` fits it, else blocks whose padded volume ×
:data:`BLOCK_BYTES_PER_VOXEL` fits it (edges on whole tiles, :func:`tomocompare._budget.tiled_edge`),
with the intermediates on disk (read and written one access at a time, so that they never count in
the resident memory). The stack is read block by block
(lazy TIFF, HDF5, zarr, dask); peak resident memory stays about the budget plus the interpreter,
whatever the stack's size (benchmarks/results_memory.md).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import partial

import numpy as np

import analysis as an
from analysis import InputError, ParticleTable, Volume, progress as _progress

from . import _intensity as _int
from ._blocks_dask import check_shippable, client_for, map_blocks
from ._budget import check_scratch, plan_blocks
from ._chunked import BlockGrid, Scratch, apply_lut_blocks, grow_labels_blocks, label_blocks, moments_blocks
from ._partial_volume import grey_levels
from ._holes import fill_holes_blocks
from ._regions import MomentAccumulator, QuarticAccumulator, moments_table
from ._junctions import MERGE_ANGLE_DEG, MIN_SHEET_EXTENT, split_at_junctions
from ._mixtures import split_mixtures
from ._physical_fit import DENSITY_SLACK, FIT_TOLERANCE, physical_fit
from ._pieces import absorb_slivers, merge_fragments, smallest_piece_voxels, typical_thickness
from ._segment_options import (DEFAULT_SEPARATION, DEFAULT_THRESHOLD, DENOISE_METHODS, SEPARATIONS, THRESHOLD_METHODS,
                               check_options)
from ._separation import (DIP_KAPPA, DIP_Z, FaceTensorAccumulator, curvature_noise, dip_classes, distance_watershed,
                          parent_labels, plan_thickness_split)

__all__ = ["segment", "SegmentResult", "SEPARATIONS", "THRESHOLD_METHODS", "DENOISE_METHODS", "DEFAULT_THRESHOLD",
           "FIT_TOLERANCE", "DENSITY_SLACK"]

#: Growth rounds over removed boundary voxels (voxels); also the halo of the growth step.
GROW_ITERATIONS = 8
#: Hessian smoothing: grey values reach the Hessian smoothed by at least this σ (voxels).
HESSIAN_SIGMA = 0.7
#: A dip in a component's mean grey profile along its axis counts when deeper than this × contrast.
PROFILE_DIP = 0.02
#: Enclosed background cavities up to this many × min_size_voxels are filled (larger ones are real
#: gaps, e.g. between the faces of stacked platelets).
MAX_HOLE_FACTOR = 10
#: Benchmark hook (benchmarks/bench_skip.py): False processes blocks without foreground like any other
#: block (same result, for measuring what the skip saves). Not an option: leave it True.
_SKIP_EMPTY_BLOCKS = True
#: Peak bytes per voxel of the whole-volume path (beside the input).
WHOLE_BYTES_PER_VOXEL = 24
#: Peak bytes per voxel of one halo-padded block (filters, Hessian, classes, labels of the block).
BLOCK_BYTES_PER_VOXEL = 64
#: Bytes per voxel of the intermediates in memory (denoised, classes ×2, labels ×2, output labels).
SCRATCH_BYTES_PER_VOXEL = 16
#: Bytes per voxel of the intermediates on disk, as compressed tiles (classes ×2, labels ×2, output labels;
#: the denoised stack is recomputed): ≈ 0.3 measured for 5 % solid (benchmarks/results_memory.md), with a
#: margin for denser stacks, whose labels compress less. The free space checked before reading a lazy stack.
SCRATCH_DISK_BYTES_PER_VOXEL = 2


@dataclass
class SegmentResult:
    """What :func:`segment` returns.

    Attributes
    ----------
    labels : Volume
        ``kind="labels"``, uint16 (uint32 above 65 534 particles), 0 = background; label
        value = ``table["id"]``. Same calibration as the input.
    table : ParticleTable
        One row per particle: ``id, shape, x, y, z`` (µm, centroid), ``radius``,
        ``thickness`` (µm, equivalent cylinder / cube half-edge / sphere radius), ``nx, ny,
        nz`` (normal: inertia axis of largest moment), ``qw..qz`` for cubes,
        ``volume_um3``, ``touches_edge`` (0/1), ``fit_ratio`` (equivalent cylinder volume /
        voxel volume) and ``merged`` (0/1: not one whole disk — platelets left merged, or one
        missing a part; its radius is reduced so that
        the cylinder holds the region's volume). Platelet thicknesses are corrected for the
        threshold's shift of their faces, so that the cylinders hold the grey values' solid
        volume (:mod:`tomocompare._physical_fit`; ``meta["thickness_offset_um"]``).
    threshold : float
        Global threshold in raw grey units (solid ``>=``, as ImageJ).
    meta : dict
        Parameters used and measured: noise σ, SNR, denoising, τ, thickness used, timings;
        the junction split's counts (and the mixtures': ``n_mixture_candidates``, ``n_mixtures_split``,
        ``n_mixture_voxels``); ``n_merged``, ``table_density_max``,
        ``voxel_density_max``, ``density_excess_max`` and ``warnings`` (the density check).
    """

    labels: Volume
    table: ParticleTable
    threshold: float
    meta: dict = field(default_factory=dict)
    _scratch: object = field(default=None, repr=False)

    def __repr__(self) -> str:
        return (f"SegmentResult(n_particles={len(self.table)}, threshold={self.threshold:g}, "
                f"separation={self.meta.get('separation')!r})")


def segment(volume: Volume, *, threshold=DEFAULT_THRESHOLD, denoise: str = "auto", denoise_strength: float | None = None,
            separation: str | None = None, shape: str = "platelet", min_size_voxels: int | None = None,
            fill_holes: bool = True, thickness_um: float | None = None, junctions: bool = True, chunks=None,
            on_disk: bool | None = None, memory_limit=None, scheduler=None, progress: bool = True) -> SegmentResult:
    """Segment a grey-value stack into particles.

    Parameters
    ----------
    volume : Volume
        Grey values (z, y, x), 8/16-bit integers or finite floats, voxel size in µm; the
        data may be numpy or lazy (dask, zarr, h5py).
    threshold : str or float
        A method of :data:`analysis.THRESHOLD_METHODS` — ImageJ's Auto Threshold names
        (``"default"``, ``"otsu"``, ``"isodata"``, ``"li"``, ``"triangle"``, ...) computed as ImageJ
        does (``setAutoThreshold("<Method> dark stack")``) on the stack that is thresholded: the
        denoised float32 stack when a filter runs, else the raw stack — or a grey value (raw
        units). Solid is ``value >= threshold``. ``"otsu"`` (default) sits between the class
        means and, for a few % solid, overestimates the solid volume by ~4–5 % at SNR 5;
        ``"midpoint"`` (ours: half-way between the class peaks) preserves volume within 1 %
        (benchmarks/results_segment.md). ``meta["threshold_histogram"]`` says which stack.
    denoise : {"auto", "none", "gaussian", "median", "nl-means"}
        ``"auto"``: Gaussian of σ = :func:`tomocompare._intensity.auto_gaussian_sigma`
        (SNR) — none above SNR 30, ≈0.7 voxel at SNR 5.
    denoise_strength : float, optional
        Gaussian σ (voxels), median half-width (voxels), or nl-means ``h`` in noise σ.
        Default: from the SNR (auto/gaussian), 1 (median), 0.8 (nl-means).
    separation : {"oriented", "watershed", "none"}, optional
        See :mod:`tomocompare._separation`. Default by ``shape``
        (:data:`tomocompare._segment_options.DEFAULT_SEPARATION`): ``"oriented"`` for platelets and
        spheres, ``"watershed"`` for cubes (their centres are the distance map's maxima; seeds at least
        the cubes' half-edge apart, estimated from the distance map).
    shape : {"platelet", "cube", "sphere"}
        How sizes and orientation are derived from the moments.
    min_size_voxels : int, optional
        Smaller components are merged into a touching neighbour when one is within reach,
        else dropped. Default 64 voxels.
    fill_holes : bool
        Fill background cavities that do not reach the stack's faces, up to 10 × the minimum
        size (larger enclosed cavities are real gaps, e.g. between stacked platelets).
    thickness_um : float, optional
        Platelet thickness for the thickness cuts; default estimated from the data.
    junctions : bool
        With ``separation="oriented"``: split regions that are not one disk where the local
        sheet normal jumps (platelets touching at angles; :mod:`tomocompare._junctions`); platelets only.
    chunks : int or (z, y, x) ints, optional
        Block edge in voxels for out-of-core processing; None = one block, unless the
        whole-volume path would exceed ``memory_limit`` (then blocks sized from it).
    on_disk : bool, optional
        Keep intermediates in temporary files (:class:`tomocompare._diskarray.FileArray`),
        default: when chunked and the data are not a numpy array, or when the intermediates
        (:data:`SCRATCH_BYTES_PER_VOXEL`) would exceed ``memory_limit``.
    memory_limit : int or str, optional
        Budget in bytes (or ``"4G"``, ``"25%"``: :func:`tomocompare._budget.parse_memory_limit`);
        default :func:`tomocompare._budget.default_memory_limit`. The result does not depend on it.
    scheduler : str, optional
        Address of a Dask scheduler: the denoising pass (the bulk of the filtering) runs on its
        workers, block by block in the same plan; the result is identical.
    progress : bool
        Progress bars on stderr.

    Returns
    -------
    SegmentResult

    Raises
    ------
    InputError
        NaN/inf values, a constant stack (no threshold), unknown options, a threshold
        outside the data range — naming the source file.
    """
    t_start = time.perf_counter()
    if separation is None:
        separation = DEFAULT_SEPARATION.get(shape, "oriented")
    source, thr_arg = check_options(volume, threshold, denoise, denoise_strength, separation, shape, min_size_voxels, chunks)
    if thickness_um is not None and not (isinstance(thickness_um, (int, float, np.number))
                                         and np.isfinite(thickness_um) and thickness_um > 0):
        raise InputError(f"platelet thickness must be a finite length > 0 µm, got {thickness_um!r}", file=source)
    disable = (not progress) or None
    data = volume.data
    if not isinstance(data, np.ndarray):  # a lazy stack may need its intermediates on disk: refuse it now if they cannot fit
        check_scratch(volume.shape, SCRATCH_DISK_BYTES_PER_VOXEL, source=source)
    if np.dtype(data.dtype).kind == "b":
        data = data.astype(np.uint8) if isinstance(data, np.ndarray) else data
    shape_zyx = tuple(int(s) for s in volume.shape)
    vs = volume.voxel_size_um
    min_size = 64 if min_size_voxels is None else int(min_size_voxels)
    timings = {}

    # 1: raw histogram (NaN/inf and constant checks), noise, SNR ------------------------------
    stats = _int.histogram_stats(data, source=source)
    if not isinstance(thr_arg, str) and not stats["min"] < thr_arg <= stats["max"]:
        raise InputError(f"threshold {thr_arg:g} lies outside the data range ({stats['min']:g}, {stats['max']:g}]:"
                         " every voxel would be one class", file=source)
    raw_thr = an.threshold_value("otsu", stats["hist"]) if isinstance(thr_arg, str) else thr_arg
    r0, r1 = _int.class_means(stats["hist"], raw_thr)
    noise = stats["noise_sigma"]
    snr = (r1 - r0) / noise if noise > 0 else np.inf
    timings["histogram_s"] = time.perf_counter() - t_start

    # 2: denoising parameters -------------------------------------------------------------
    method = denoise
    if denoise == "auto":
        strength = _int.auto_gaussian_sigma(snr) if denoise_strength is None else float(denoise_strength)
        method = "gaussian" if strength > 0 else "none"
    elif denoise == "gaussian":
        strength = (_int.auto_gaussian_sigma(snr) or 1.0) if denoise_strength is None else float(denoise_strength)
    elif denoise == "median":
        strength = 1.0 if denoise_strength is None else float(denoise_strength)
    elif denoise == "nl-means":
        strength = 0.8 if denoise_strength is None else float(denoise_strength)
    else:
        strength = 0.0
    extra = float(np.sqrt(max(0.0, HESSIAN_SIGMA ** 2 - strength ** 2))) if method == "gaussian" else HESSIAN_SIGMA
    oriented = separation == "oriented"

    def den_block(raw):
        return _int.denoise_block(raw, method, strength, noise)

    def smooth_block(den):
        return _int.gaussian3d(den, extra) if extra > 0 else den

    halo_d = _int.denoise_radius(method, strength)
    halo_h = _int.gaussian_radius(extra) + 1 if oriented else 0
    try:
        chunks, on_disk = plan_blocks(shape_zyx, data, chunks, on_disk, memory_limit, halo=max(halo_d, halo_h, GROW_ITERATIONS),
                                      whole=WHOLE_BYTES_PER_VOXEL, block=BLOCK_BYTES_PER_VOXEL,
                                      scratch=SCRATCH_BYTES_PER_VOXEL, whole_only=separation == "watershed")
    except InputError as exc:
        raise InputError(str(exc), file=source) from None
    grid = BlockGrid(shape_zyx, chunks)
    try:
        grid.min_chunk(max(halo_d, halo_h, GROW_ITERATIONS))
    except ValueError as exc:
        raise InputError(str(exc), file=source) from None
    scratch = Scratch(on_disk=on_disk)

    # 3: denoise, and the threshold on the histogram of the stack thresholded (as one thresholds a
    # filtered stack in Fiji)
    t0 = time.perf_counter()
    cores = list(grid.cores())
    windows = [grid.padded(core, halo_d) for core in cores]
    if scheduler is not None:
        check_shippable(data, source=source)
    filtered = method != "none" and strength > 0
    den_opts = dict(method=method, strength=strength, noise_sigma=noise)
    with client_for(scheduler) as client:
        src = client.scatter(data, broadcast=True) if client is not None and isinstance(data, np.ndarray) else data
        if on_disk:
            # the denoised stack is not stored (4 B/voxel): each later access recomputes it from the raw
            # stack (DenoisedArray); here, each block's range, then (the threshold's histogram) its counts
            ranges = list(map_blocks(partial(_int.denoise_window, **den_opts, reduce=_int.block_range), windows,
                                     client=client, args=(src,)))
            den_all = _int.DenoisedArray(data, method, strength, noise)
        else:
            den_all = scratch.empty(shape_zyx, np.float32)
            ranges = []
            work = partial(_int.denoise_window, **den_opts)
            for core, d in zip(_progress(cores, desc="denoising", unit="block", disable=disable),
                               map_blocks(work, windows, client=client, args=(src,))):
                den_all[core] = d
                ranges.append(_int.block_range(d))
        block_max = np.array([r.max for r in ranges], np.float32)  # denoised maximum of each core
        block_min = np.array([r.min for r in ranges], np.float32)
        hist = stats["hist"]
        if filtered:  # ImageJ's histogram of the denoised stack over its own range, summed block by block
            value_range = (float(block_min.min()), float(block_max.max()))
            if on_disk:
                counts = sum(map_blocks(partial(_int.denoise_window, **den_opts,
                                                reduce=partial(_int.block_counts, value_range=value_range)),
                                        windows, client=client, args=(src,)))
            else:
                counts = sum(_int.block_counts(den_all[core], value_range=value_range) for core in cores)
            hist = an.StackHistogram(np.asarray(counts, np.int64), *value_range, 32, float32=True)
    thr = an.threshold_value(thr_arg, hist)
    m0, m1 = _int.class_means(hist, thr)
    contrast = m1 - m0
    timings["denoise_s"] = time.perf_counter() - t0
    # blocks with no voxel at or above the threshold (the same float32 comparison as the classes): class 0
    empty = (block_max < np.float32(thr)) if _SKIP_EMPTY_BLOCKS else np.zeros(grid.n_blocks, bool)

    tau = np.inf
    if oriented:
        sigma_lambda = curvature_noise(lambda b: smooth_block(den_block(b)), noise)
        tau = max(DIP_KAPPA * contrast, DIP_Z * sigma_lambda)

    # 4a: classes (0 background, 1 solid, 2 contact) --------------------------------------
    t0 = time.perf_counter()
    cls = scratch.empty(shape_zyx, np.uint8)  # zeros: empty blocks are left at class 0
    for blk, core in enumerate(_progress(cores, desc="classes", unit="block", disable=disable)):
        if empty[blk]:
            continue
        if oriented:
            outer, inner = grid.padded(core, halo_h)
            den = np.asarray(den_all[outer])
            c = dip_classes(den, smooth_block(den), threshold=thr, tau=tau, level=m1)[inner]
        else:
            c = (np.asarray(den_all[core]) >= np.float32(thr)).view(np.uint8)
        cls[core] = c
        del c
    timings["classes_s"] = time.perf_counter() - t0

    # 5a: fill enclosed holes -------------------------------------------------------------
    t0 = time.perf_counter()
    lab = scratch.empty(shape_zyx, np.uint32)
    n_holes = fill_holes_blocks(cls, grid, empty, shape_zyx, max_hole_voxels=MAX_HOLE_FACTOR * min_size,
                                disable=disable) if fill_holes else 0
    timings["holes_s"] = time.perf_counter() - t0

    # 4b: separation --------------------------------------------------------------------
    t0 = time.perf_counter()
    t_used = thickness_um
    n_cut_components = 0
    n_reverted = 0
    junction_info = {}
    if separation == "watershed":
        mask = np.asarray(cls) > 0
        if thickness_um or shape == "platelet":  # seeds half a platelet thickness apart (10 voxels when unknown)
            t_vox = (thickness_um / min(vs)) if thickness_um else 10.0
            min_distance = max(1, int(round(t_vox / 2)))
        else:  # convex bodies: seeds a half-size apart, from the distance map
            min_distance = None
        final_src = distance_watershed(mask, voxel_size_um=vs, min_distance_vox=min_distance)
        n = int(final_src.max())
        del mask
    elif separation == "none":
        n = label_blocks(lambda core: np.asarray(cls[core]) > 0, grid, lab, uniform=np.where(empty, 0, -1),
                         disable=disable)
        final_src = lab
    else:
        solid = [core for blk, core in enumerate(cores) if not empty[blk]]  # label 0 is ignored below
        n1 = label_blocks(lambda core: np.asarray(cls[core]) == 1, grid, lab, uniform=np.where(empty, 0, -1),
                          disable=disable)
        acc1 = MomentAccumulator(n1)
        faces = FaceTensorAccumulator(n1, vs)
        for core in solid:  # one read of each block's labels for both
            lb = np.asarray(lab[core])
            acc1.add(lb, [s.start for s in core])
            outer, inner = grid.padded(core, 1)
            faces.add(lb, den_all[outer], [s.start for s in inner])
        plan, t_used = plan_thickness_split(acc1, vs, faces=faces, thickness_um=thickness_um, min_voxels=min_size)
        small = acc1.count < min_size
        small[0] = False
        if plan is not None:
            for core in solid:  # the blocks no candidate reaches add nothing: not denoised again
                if plan.reaches(core):
                    plan.add_columns(lab[core], den_all[core], [s.start for s in core])
            if not np.isfinite(plan.t):
                t_used = plan.estimate_thickness(PROFILE_DIP * contrast)
            if plan.active.any():
                plan.find_cuts(PROFILE_DIP * contrast)
                n_cut_components = int(plan.active.sum())
            else:
                plan = None
        grown = scratch.empty(shape_zyx, np.uint32)
        core_lab, free = lab, grown
        if plan is not None or small.any():
            cls0 = None
            if plan is not None:
                cls0 = scratch.empty(shape_zyx, np.uint8)
                for core in solid:
                    cls0[core] = cls[core]

            def mark(only=None):
                """Cuts and released fragments into ``cls`` (from ``cls0``); ``only``: labels to redo."""
                if plan is not None:
                    plan.reset_counts()
                for core in solid:  # empty blocks: label 0 only, nothing to mark
                    lb = np.asarray(lab[core])
                    sel = None if only is None else only[lb]
                    if sel is not None and not sel.any():
                        continue
                    c = np.asarray(cls0[core] if cls0 is not None else cls[core]).copy()
                    if plan is not None:
                        plan.mark_cuts(lb, [s.start for s in core], c)
                    c[small[lb] & (c == 1)] = 2
                    if sel is not None:
                        c = np.where(sel, c, np.asarray(cls[core]))
                    cls[core] = c

            mark()
            bad = plan.slicing() if plan is not None else np.zeros(0, np.int64)
            if bad.size:  # no stack after all: put the cuts back before labelling
                n_reverted = int(bad.size)
                plan.disable(bad)
                redo = np.zeros(n1 + 1, bool)
                redo[np.nonzero(np.isin(plan.slot_of, bad))[0]] = True
                mark(redo)
            n_new = label_blocks(lambda core: np.asarray(cls[core]) == 1, grid, grown,
                                 uniform=np.where(empty, 0, -1), disable=disable)
            if plan is not None:
                parent = np.zeros(n_new + 1, np.int64)
                acc2 = MomentAccumulator(n_new)
                for core in solid:
                    parent_labels(grown[core], lab[core], parent)
                    acc2.add(grown[core], [s.start for s in core])
                bad = plan.check_pieces(acc2, parent, min_voxels=min_size)
                if bad.size:
                    # pieces that are no platelets: the component is restored uncut, under one new label
                    n_reverted += int(bad.size)
                    plan.disable(bad)
                    bad_labels = np.nonzero(np.isin(plan.slot_of, bad))[0]
                    redo = np.zeros(n1 + 1, bool)
                    redo[bad_labels] = True
                    mark(redo)
                    new_id = np.zeros(n1 + 1, np.uint32)
                    new_id[bad_labels] = n_new + 1 + np.arange(bad_labels.size, dtype=np.uint32)
                    for core in solid:
                        lb = np.asarray(lab[core])
                        sel = redo[lb]
                        if sel.any():
                            g = np.asarray(grown[core]).copy()
                            g[sel] = np.where(np.asarray(cls[core])[sel] == 1, new_id[lb[sel]], 0)
                            grown[core] = g
                    n_new += int(bad_labels.size)
                del cls0
            core_lab, free, n1 = grown, lab, n_new
        grow_labels_blocks(core_lab, cls, grid, free, GROW_ITERATIONS, zero_blocks=empty, disable=disable)
        grown = free
        final_src, n = grown, n1
        if junctions and shape == "platelet":
            t_j = time.perf_counter()
            acc_j = moments_blocks(final_src, solid, n)
            t_split = t_used if t_used else typical_thickness(acc_j, vs, min_size)
            if t_split:
                n, junction_info = split_at_junctions(final_src, den_all, acc_j, voxel_size_um=vs,
                                                      thickness_um=t_split, min_size=min_size)
                # regions left mixing parts of platelets at small angles give their voxels to the neighbours
                # whose slabs hold them
                acc_x = moments_blocks(final_src, solid, n)
                n, mix_info = split_mixtures(final_src, acc_x, grid, empty, voxel_size_um=vs, thickness_um=t_split,
                                             min_size=min_size)
                junction_info.update(mix_info)
                # parts of one platelet left in different regions (cut apart by a dip, or by the splits of two
                # regions) are joined again
                acc_m = moments_blocks(final_src, solid, n)
                junction_info["n_fragments_merged"] = merge_fragments(
                    final_src, acc_m, grid, empty, voxel_size_um=vs, thickness_um=t_split, max_angle_deg=MERGE_ANGLE_DEG)
                # the slivers the last steps left (regions smaller than the smallest platelet piece, strips, wedges)
                # join the region they touch most, as those before the junction split did
                junction_info["n_slivers_absorbed"] += absorb_slivers(
                    final_src, acc_m, max_voxels=smallest_piece_voxels(min_size, t_split, vs), voxel_size_um=vs,
                    min_extent_um=MIN_SHEET_EXTENT * t_split)
            timings["junctions_s"] = time.perf_counter() - t_j
    timings["separation_s"] = time.perf_counter() - t0
    del den_all

    # 5b–6: drop small, renumber, measure -------------------------------------------------
    t0 = time.perf_counter()
    fgrid = grid if separation != "watershed" else BlockGrid(shape_zyx, None)
    zero = empty if fgrid is grid else np.zeros(fgrid.n_blocks, bool)  # final_src is 0 in empty blocks
    fcores = [core for blk, core in enumerate(fgrid.cores()) if not zero[blk]]
    acc = moments_blocks(final_src, fcores, n)
    keep = np.nonzero(acc.count >= min_size)[0]
    keep = keep[keep > 0]
    n_final = int(keep.size)
    out_dtype = np.uint16 if n_final < 65535 else np.uint32
    lut = np.zeros(n + 1, out_dtype)
    lut[keep] = np.arange(1, n_final + 1, dtype=out_dtype)
    labels = scratch.empty(shape_zyx, out_dtype) if on_disk else np.zeros(shape_zyx, out_dtype)
    apply_lut_blocks(final_src, lut, fgrid, labels, zero_blocks=zero)
    facc = MomentAccumulator(n_final)
    for name in ("count", "s1", "s2", "bbmin", "bbmax"):
        getattr(facc, name)[1:] = getattr(acc, name)[keep]
    quartic = None
    if shape == "cube":
        quartic = QuarticAccumulator(facc.centroid_index(), vs)
        for core in fcores:
            quartic.add(labels[core], [s.start for s in core])
    table = moments_table(facc, voxel_size_um=vs, origin_um=volume.origin_um, shape_zyx=shape_zyx,
                          particle_shape=shape, quartic=quartic)
    timings["measure_s"] = time.perf_counter() - t0

    # 7: solid fraction from the grey values (partial volume), the labels telling where b and f lie;
    # the fit takes the solid volume from it (the threshold's shift of the platelets' faces)
    t0 = time.perf_counter()
    levels = grey_levels(data, labels, mean_grey=stats["mean"],
                         progress_bar=lambda it: _progress(it, desc="grey levels", unit="slab", disable=disable))
    timings["grey_levels_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    phi = levels["volume_fraction"]
    table, fit_meta = physical_fit(table, facc, labels, fgrid, zero, vs, volume.origin_um, shape,
                                   solid_volume_um3=None if phi is None else
                                   phi * float(np.prod(np.asarray(shape_zyx) * np.asarray(vs))))
    timings["measure_s"] += time.perf_counter() - t0
    timings["total_s"] = time.perf_counter() - t_start
    lab = None  # release the first-pass labels (the closure above is done with them)
    meta = {"source": source, "threshold_method": thr_arg if isinstance(thr_arg, str) else "value",
            "threshold": thr, "threshold_histogram": "denoised" if filtered else "raw", "background_mean": m0, "foreground_mean": m1, "noise_sigma": noise,
            "snr": float(snr), "denoise": method, "denoise_strength": strength, "separation": separation,
            "dip_tau": float(tau), "thickness_um_used": t_used, "junctions": bool(junctions and oriented),
            **junction_info,
            "n_thickness_cut_components": n_cut_components - n_reverted, "n_cuts_reverted": n_reverted,
            "holes_filled": n_holes, "min_size_voxels": min_size, "chunks": grid.chunks,
            "n_blocks": grid.n_blocks, "n_blocks_skipped": int(empty.sum()),
            "volume_fraction_binary": float(facc.count[1:].sum()) / float(np.prod(shape_zyx)),
            "volume_fraction_grey": levels["volume_fraction"], "grey_levels": levels, **fit_meta,
            "timings_s": timings}
    table.meta.update({k: v for k, v in meta.items() if k != "timings_s"})
    table.meta["voxel_size_um"] = list(vs)
    lab_vol = Volume(labels, vs, volume.origin_um, "labels", {"source": source, "segment": meta})
    return SegmentResult(lab_vol, table, thr, meta, scratch if on_disk else None)
