"""Particle tables → calibrated volumes: binary masks, partial-volume fractions, label images.

One public function, :func:`voxelize`. The arithmetic is in the private numba kernels of
:mod:`tomocompare._voxelize_kernels`; this wrapper validates, lays out the grid, and writes
out-of-core volumes slab by slab.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path

import numpy as np

from analysis import InputError, ParticleTable, Volume, current_path, progress, validate_voxel_size

from . import _voxelize_kernels as _k
from ._blocks_dask import client_for, map_blocks
from .io import _physical_memory_bytes, read_volume, split_dataset_path

__all__ = ["voxelize", "MODES", "DEFAULT_SUPERSAMPLE"]

#: Output modes and their dtype.
MODES = {"binary": "uint8, 255 where the voxel centre is inside a particle, else 0 (ImageJ's binary)",
         "fraction": "float32 in [0, 1], partial-volume occupancy (overlaps summed, clipped at 1)",
         "labels": "uint16/uint32 particle label (id + label_offset) of the largest coverage ≥ 0.5, 0 = background"}
#: Sub-voxels per axis in voxels cut by two or more faces, when ``supersample`` is not given.
DEFAULT_SUPERSAMPLE = 4
_SUPERSAMPLE_LEVELS = (1, 2, 4, 8, 16, 32)
#: Most octree halvings for bodies much thinner than the voxel (2**20 sub-voxels per axis).
_MAX_LEVELS = 20
#: Target size of one out-of-core slab (bytes of output per slab).
_SLAB_BYTES = 256 * 2**20


def _grid(table: ParticleTable, vs, box_um, margin_um):
    """(origin_um (z, y, x), shape (nz, ny, nx), box (x0, x1, y0, y1, z0, z1)) of the grid."""
    if box_um is not None:
        if margin_um is not None:
            raise InputError("give either box_um (--box) or margin_um (--margin), not both: "
                             "the margin only pads the default box around the particles")
        box = np.asarray(box_um, dtype=float).reshape(-1)
        if box.size != 6 or not np.all(np.isfinite(box)):
            raise InputError(f"box must be 6 finite numbers x0 x1 y0 y1 z0 z1 (µm), got {box_um!r}")
    else:
        margin = 2.0 * max(vs) if margin_um is None else float(margin_um)
        if not np.isfinite(margin) or margin < 0:
            raise InputError(f"margin must be a finite number >= 0 µm, got {margin_um!r}")
        c, br = table.centers_um, table.bounding_radius_um
        lo, hi = (c - br[:, None]).min(axis=0) - margin, (c + br[:, None]).max(axis=0) + margin
        box = np.array([lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]])
    for a, name in enumerate("xyz"):
        if not box[2 * a + 1] > box[2 * a]:
            raise InputError(f"box {name}1 = {box[2 * a + 1].item()!r} must exceed "
                             f"{name}0 = {box[2 * a].item()!r} (µm)")
    lo_xyz = box[0::2]
    ext_xyz = box[1::2] - lo_xyz
    vs_xyz = np.asarray(vs[::-1])
    n_xyz = np.maximum(1, np.ceil(ext_xyz / vs_xyz - 1e-9).astype(np.int64))
    return tuple(lo_xyz[::-1].tolist()), tuple(int(v) for v in n_xyz[::-1]), tuple(box.tolist())


def _particle_arrays(table: ParticleTable, mode: str):
    kinds = np.array([_k.KIND_CODES[s] for s in table["shape"]], dtype=np.int64)
    rots = np.ascontiguousarray(table.rotation_matrices, dtype=np.float64)
    rots[kinds == 2] = np.eye(3)
    centers = np.ascontiguousarray(table.centers_um, dtype=np.float64)
    radii = np.ascontiguousarray(table["radius"], dtype=np.float64)
    halves = np.ascontiguousarray(0.5 * table["thickness"], dtype=np.float64)
    # lab half-extents of each body's axis-aligned bounding box
    ext = np.empty((len(table), 3))
    cyl, cube = kinds == 0, kinds == 1
    n = rots[:, :, 2]
    ext[cyl] = radii[cyl, None] * np.sqrt(np.clip(1 - n[cyl] ** 2, 0, None)) + halves[cyl, None] * np.abs(n[cyl])
    ext[cube] = radii[cube, None] * np.abs(rots[cube]).sum(axis=2)
    ext[kinds == 2] = radii[kinds == 2, None]
    return kinds, rots, centers, radii, halves, ext


def _bbox(centers, ext, origin_zyx, shape_zyx, vs_zyx):
    """Inclusive voxel index ranges (k0, k1, j0, j1, i0, i1), conservative by one voxel band."""
    vs_xyz = np.asarray(vs_zyx[::-1])
    o_xyz = np.asarray(origin_zyx[::-1])
    n_xyz = np.asarray(shape_zyx[::-1])
    band = 0.5 * np.sqrt((vs_xyz ** 2).sum())
    lo = np.floor((centers - ext - band - o_xyz) / vs_xyz - 0.5).astype(np.int64)
    hi = np.ceil((centers + ext + band - o_xyz) / vs_xyz - 0.5).astype(np.int64)
    lo = np.clip(lo, 0, n_xyz - 1)
    hi = np.clip(hi, -1, n_xyz - 1)
    inside = np.all((centers + ext + band > o_xyz) & (centers - ext - band < o_xyz + n_xyz * vs_xyz), axis=1)
    inside &= np.all(hi >= lo, axis=1)
    bbox = np.stack([lo[:, 2], hi[:, 2], lo[:, 1], hi[:, 1], lo[:, 0], hi[:, 0]], axis=1)
    return np.ascontiguousarray(bbox), inside


def _levels(nsub: int, kinds, radii, halves, voxel_max_um: float):
    """Octree halvings per particle: those of ``nsub``, raised for bodies thinner than the voxel so
    that the last-level sub-voxels are at most half the smallest body dimension (a body smaller
    than a sub-voxel would otherwise be lost or counted as whole sub-voxels at the last level)."""
    base = int(round(np.log2(nsub)))
    smallest = np.where(kinds == 0, np.minimum(2.0 * halves, 2.0 * radii), 2.0 * radii)
    with np.errstate(divide="ignore"):
        need = np.ceil(np.log2(2.0 * voxel_max_um / smallest))
    need = np.nan_to_num(need, nan=0.0, posinf=_MAX_LEVELS)
    return np.ascontiguousarray(np.clip(need, base, max(base, _MAX_LEVELS)).astype(np.int64))


def _labels_of(table: ParticleTable):
    ids = np.asarray(table["id"], dtype=np.int64)
    offset = int(1 - ids.min()) if ids.min() < 1 else 0
    labels = ids + offset
    if labels.max() >= 2**32 - 1:
        raise InputError(f"particle ids up to {ids.max()} do not fit a uint32 label image")
    dtype = np.uint16 if labels.max() < 65535 else np.uint32
    return labels, offset, dtype


def _slab_planes(shape, dtype) -> int:
    """z-planes per slab: at most 64 and about _SLAB_BYTES of output."""
    nz, ny, nx = shape
    return int(max(1, min(nz, 64, _SLAB_BYTES // max(1, ny * nx * np.dtype(dtype).itemsize))))


def voxelize(table: ParticleTable, *, voxel_size, box_um=None, margin_um=None, mode: str = "binary",
             supersample: int | None = None, out=None, memory_limit=None, imaging: dict | None = None,
             scheduler=None) -> Volume:
    """Voxelize a particle table on a regular grid.

    Platelets are cylinders (``radius``, ``thickness``, normal), cubes have half-edge ``radius``
    and the full orientation of their quaternion, spheres have ``radius``. Only the voxels inside
    each particle's bounding box are visited, and along every row of x only the interval where
    the particle can be; voxels surely inside are filled without further arithmetic.

    Parameters
    ----------
    table : ParticleTable
        Particles; lengths in µm.
    voxel_size : float or (z, y, x) tuple
        Voxel edge(s) in µm, keyword-only, required (validated by ``analysis.validate_voxel_size``).
    box_um : (x0, x1, y0, y1, z0, z1), optional
        Grid bounds in µm. The grid starts at the lower corner; its shape is
        ``ceil(extent / voxel)`` per axis (the upper side rounds up to whole voxels). Particles
        that stick out of the box are cut at its faces.
    margin_um : float, optional
        Without ``box_um``: the grid spans the particles' bounding spheres plus this margin on
        every side (default: two voxels). Giving both ``box_um`` and ``margin_um`` is an error.
    mode : {"binary", "fraction", "labels"}
        ``"binary"``: uint8, 255 where the voxel centre is inside a particle, else 0 (ImageJ's binary
        mask, which Fiji's binary commands expect; readers accept 0/1 masks too).
        ``"fraction"``: float32 partial-volume occupancy in [0, 1]; exact for voxels cut by one flat
        face (closed-form cuboid/plane volume), tangent-plane for voxels cut by one curved face,
        adaptive octree subdivision down to ``supersample`` per axis for voxels cut by several
        faces (edges, corners); overlapping particles add up, clipped at 1. A face within 1e-6
        of a voxel half-extent from a voxel side counts as lying on it (slivers below 1e-6 of a
        voxel are ignored), so faces on grid planes give the same values as faces 1e-12 µm off.
        ``"labels"``: the label of the particle with the largest coverage of the voxel, when that
        coverage is at least 0.5, else 0 (background); ties go to the earlier row. The label is
        ``id + label_offset``, with ``label_offset = 1 - min(id)`` when some id is below 1 (so
        that 0 stays background), else 0; uint16 when the largest label is below 65535, else uint32.
    supersample : {1, 2, 4, 8, 16, 32}, optional
        Finest subdivision (sub-voxels per axis) of voxels cut by two or more faces, in fraction
        and labels modes (default 4; 1 = no subdivision). The sub-voxels left at the finest level
        get the product of the exact fractions between each pair of parallel faces (platelet caps
        × rim tangent plane, the three face pairs of a cube; spheres: centre point test), which
        is continuous in position and orientation. The subdivision is adaptive
        (octree): only sub-voxels still cut by several faces are split again, so the cost grows
        about linearly with it. For a body thinner than the voxel it is raised, for that body
        only, until the finest sub-voxel is at most half the body's smallest dimension (thickness
        or diameter), so that bodies smaller than a voxel keep their volume (up to 2**20).
        Ignored in binary mode.
    out : str or Path, optional
        ``stack.tif``, ``file.h5[:/dataset]`` or ``store.zarr``: voxelize out-of-core, slab by slab
        along z (only the particles meeting each slab are visited), written as it goes
        (:func:`tomocompare._stream_io.write_volume_slabs`: TIFF page by page, BigTIFF beyond 4 GB;
        HDF5 chunked; OME-Zarr) with the attributes of :func:`tomocompare.io.write_volume`. Peak
        memory is about one slab (within ``memory_limit``) plus the particle table. Written
        atomically: an error leaves nothing.
    memory_limit : int or str, optional
        Budget of the out-of-core slabs (:func:`tomocompare._budget.parse_memory_limit`).
    imaging : dict, optional
        Keyword arguments of :func:`tomocompare.imaging.synthetic_tomogram` (fraction mode only):
        the result is the synthetic grayscale stack of the fraction volume. With ``out`` it is
        rendered slab by slab as the fractions are made (:func:`tomocompare.imaging.render_slabs`,
        each fraction plane voxelized once) and written as it goes; the stack is the same, bit for
        bit, as ``synthetic_tomogram(voxelize(...), **imaging)``.
    scheduler : str, optional
        With ``out``: address of a Dask scheduler whose workers voxelize (and image) the slabs, in
        the same plan; the file is the same, bit for bit (:mod:`tomocompare._blocks_dask`).

    Returns
    -------
    Volume
        ``data`` shape (nz, ny, nx); ``kind`` = ``mode``; ``origin_um`` the grid's lower corner
        (z, y, x). With ``out``, ``data`` is a lazy dask array reading the written file.
        ``meta`` holds ``mode``, ``supersample``, ``box_um``, ``n_particles``,
        ``n_particles_in_box``, ``label_offset`` (labels) and ``particle_volume_um3`` (analytic
        volume of all particles, whether or not inside the box).

    Raises
    ------
    CalibrationError
        Missing, zero, negative or non-finite voxel size.
    InputError
        Empty table, unknown mode, bad box or margin, a box that contains no particle (nothing to
        voxelize: an all-zero volume is never written silently), bad ``supersample``, an ``out``
        that is not HDF5/zarr, or an in-memory volume larger than half the machine's memory.

    Notes
    -----
    Accuracy (benchmarks/results_voxelize.md): fraction-mode total volume of platelets is within
    0.2 % of the analytic volume at voxel = thickness / 10 in any orientation; binary mode's error
    is of the order of the voxel/thickness ratio.
    """
    if not isinstance(table, ParticleTable):
        raise InputError(f"expected a ParticleTable, got {type(table).__name__}")
    source = table.source
    vs = validate_voxel_size(voxel_size, source=source)
    if mode not in MODES:
        raise InputError(f"unknown mode {mode!r}; modes: {list(MODES)}")
    if len(table) == 0:
        raise InputError("the particle table is empty: nothing to voxelize", file=source)
    if supersample is None:
        nsub = DEFAULT_SUPERSAMPLE
    else:
        if supersample not in _SUPERSAMPLE_LEVELS or isinstance(supersample, bool):
            raise InputError(f"supersample must be one of {_SUPERSAMPLE_LEVELS} (sub-voxels per axis), "
                             f"got {supersample!r}")
        nsub = int(supersample)
    if mode != "fraction" and float(table.bounding_radius_um.max()) < 0.5 * min(vs):
        raise InputError(f"every particle is smaller than half a voxel (largest bounding radius "
                         f"{float(table.bounding_radius_um.max()):.3g} µm, voxel {min(vs):g} µm): the {mode} volume "
                         "would be empty; use a finer voxel size or mode='fraction'", file=source)
    if imaging is not None and mode != "fraction":
        raise InputError(f"a synthetic stack renders the fraction volume, not mode {mode!r}")
    grid = _Grid(table, vs, box_um, margin_um, mode, nsub, source)
    if imaging is not None and out is not None:
        return _render_to_file(out, grid, imaging, memory_limit, scheduler)
    if out is None:
        nbytes = int(np.prod(grid.shape)) * (np.dtype(grid.dtype).itemsize + (4 if mode == "labels" else 0))
        mem = _physical_memory_bytes()
        if mem is not None and nbytes > mem // 2:
            raise InputError(f"the volume {grid.shape} needs {nbytes / 2**30:.1f} GiB, more than half this machine's "
                             f"memory: give out=stack.tif, file.h5 or store.zarr to voxelize out-of-core")
        data = np.zeros(grid.shape, grid.dtype)
        planes = _slab_planes(grid.shape, grid.dtype)
        starts = range(0, grid.shape[0], planes)
        for z0 in progress(starts, desc=f"voxelize ({mode})", unit="slab", disable=None if len(starts) > 4 else True):
            grid.fill(data[z0:z0 + planes], z0)
        vol = Volume(data, vs, grid.origin, mode, grid.meta)
        if imaging is not None:
            from .imaging import synthetic_tomogram

            return synthetic_tomogram(vol, memory_limit=memory_limit, **imaging)
        return vol
    return _voxelize_to_file(out, grid, memory_limit, scheduler)


class _Grid:
    """A table laid out on a grid: shape, origin, the per-particle arrays; voxelizes any z-slab."""

    def __init__(self, table, vs, box_um, margin_um, mode, nsub, source):
        self.vs, self.mode = vs, mode
        self.origin, self.shape, self.box = _grid(table, vs, box_um, margin_um)
        kinds, rots, centers, radii, halves, ext = _particle_arrays(table, mode)
        bbox, inside = _bbox(centers, ext, self.origin, self.shape, vs)
        if not inside.any():
            raise InputError(f"the box {self.box} µm contains no particle (of {len(table)}): nothing to voxelize",
                             file=source)
        self.mode_code = _k.MODE_CODES[mode]
        offset = None
        if mode == "labels":
            labels, offset, dtype = _labels_of(table)
            self.dtype = np.dtype(dtype)
        else:
            labels = np.zeros(len(table), np.int64)
            self.dtype = np.dtype(np.uint8 if mode == "binary" else np.float32)
        sel = np.nonzero(inside)[0]
        self.max_label = int(labels[sel].max()) if mode == "labels" else None
        self.levels_p = _levels(nsub, kinds[sel], radii[sel], halves[sel], max(vs))
        self.parts = (kinds[sel], centers[sel], rots[sel], radii[sel], halves[sel], labels[sel], bbox[sel])
        self.origin_xyz = np.asarray(self.origin[::-1], dtype=np.float64)
        self.vs_xyz = np.asarray(vs[::-1], dtype=np.float64)
        self.meta = {"mode": mode, "supersample": nsub if mode != "binary" else None, "box_um": list(self.box),
                     "n_particles": len(table), "n_particles_in_box": int(sel.size),
                     "particle_volume_um3": float(table.volumes_um3.sum())}
        if source is not None:
            self.meta["source"] = source
        if offset is not None:
            self.meta["label_offset"] = offset

    def hits(self, z0: int, z1: int):
        """Particles whose box meets planes z0..z1 (bool per particle)."""
        bz = self.parts[6][:, :2]
        return (bz[:, 1] >= z0) & (bz[:, 0] < z1)

    def fill(self, buf, z0: int) -> bool:
        """Voxelize planes ``z0 .. z0 + len(buf)`` into the zeroed ``buf``; False when no particle meets them."""
        hit = self.hits(z0, z0 + len(buf))
        if not hit.any():
            return False
        best = _k.empty_best(buf.shape, self.mode_code)
        k_, c_, r_, ra_, h_, l_, b_ = (p[hit] for p in self.parts)
        _k.voxelize_slab(buf, best, z0, k_, c_, r_, ra_, h_, l_, b_, self.origin_xyz, self.vs_xyz, self.mode_code,
                         self.levels_p[hit])
        return True

    def planes(self, z0: int, z1: int) -> np.ndarray:
        """Planes z0..z1 as a new array."""
        buf = np.zeros((z1 - z0,) + tuple(self.shape[1:]), self.dtype)
        self.fill(buf, z0)
        return buf


def _slab_task(grid, window):
    """One slab of the plan (a Dask task): ``(z0, planes)``, planes None where no particle meets them."""
    z0, z1 = window
    return z0, (grid.planes(z0, z1) if grid.hits(z0, z1).any() else None)


def _render_task(grid, model, window):
    """One blurred slab (a Dask task): fraction planes lo..hi voxelized, contrast, PSF and halo (float32)."""
    z0, z1, lo, hi = window
    return z0, model.blur(grid.planes(lo, hi), lo, z0, z1)


def _voxelize_to_file(out, grid, memory_limit=None, scheduler=None) -> Volume:
    """Slab-by-slab voxelization into a TIFF, an HDF5 dataset or a zarr store (attributes as io.write_volume);
    slabs that meet no particle are never written (HDF5 and zarr read them back as 0)."""
    from ._budget import parse_memory_limit, slab_planes
    from ._stream_io import write_volume_slabs

    file, key = split_dataset_path(out)
    name = file.name.lower()
    if not name.endswith((".h5", ".hdf5", ".zarr", ".tif", ".tiff")):
        raise InputError("out-of-core output must be stack.tif, file.h5[:/dataset] or store.zarr", file=file)
    nz, ny, nx = grid.shape
    per_voxel = 2 * (grid.dtype.itemsize + (4 if grid.mode == "labels" else 0))
    planes = min(_slab_planes(grid.shape, grid.dtype), slab_planes(ny * nx, per_voxel, parse_memory_limit(memory_limit)))

    windows = [(z0, min(nz, z0 + planes)) for z0 in range(0, nz, planes)]

    def slabs(client):
        done = map_blocks(partial(_slab_task, grid), windows, client=client)
        for z0, slab in progress(done, total=len(windows), desc=f"voxelize ({grid.mode}) → {file.name}", unit="slab"):
            if slab is not None:
                yield z0, slab

    with client_for(scheduler) as client:
        write_volume_slabs(out, grid.shape, grid.dtype, slabs(client), voxel_size_um=grid.vs, kind=grid.mode,
                           origin_um=grid.origin, max_value=grid.max_label, meta=grid.meta)
    where = current_path(file)  # inside a command's output set, the staged file until all outputs are written
    vol = read_volume(str(where) if key is None else f"{where}:{key}", lazy=True)
    vol.meta.update(grid.meta)
    vol.meta["path"] = str(Path(out))
    return vol


def _render_to_file(out, grid, imaging: dict, memory_limit=None, scheduler=None) -> Volume:
    """Fraction slabs → synthetic grayscale slabs → the file, one slab (plus its halo) resident."""
    from ._stream_io import write_volume_slabs
    from .imaging import imaging_model, render_slabs, slab_planes_for_render

    file, key = split_dataset_path(out)
    if not file.name.lower().endswith((".h5", ".hdf5", ".zarr", ".tif", ".tiff")):
        raise InputError("out-of-core output must be stack.tif, file.h5[:/dataset] or store.zarr", file=file)
    model, record = imaging_model(grid.shape, grid.vs, grid.origin, **imaging)
    meta = {**grid.meta, "imaging": record}
    with client_for(scheduler) as client:
        if client is None:  # here: each fraction plane voxelized once (halo planes kept for the next slab)
            slabs = render_slabs(grid.planes, model, memory_limit=memory_limit)
        else:  # on the workers: each slab voxelizes its own halo planes
            windows = list(model.windows(slab_planes_for_render(model, memory_limit)))
            rngs = model.generators()  # the noise here, in z order: the same stream as a local run
            slabs = ((z0, model.finish(img, rngs))
                     for z0, img in map_blocks(partial(_render_task, grid, model), windows, client=client))
        shown = progress(slabs, desc=f"voxelize + imaging → {file.name}", unit="slab")
        write_volume_slabs(out, grid.shape, model.out_dtype, shown, voxel_size_um=grid.vs, kind="grayscale",
                           origin_um=grid.origin, meta=meta)
    where = current_path(file)
    vol = read_volume(str(where) if key is None else f"{where}:{key}", lazy=True)
    vol.meta.update(meta)
    vol.meta["path"] = str(Path(out))
    return vol
