"""Block processing with halos, and connected-component labels merged across block borders.

A stack larger than memory is cut into blocks of ``chunks`` voxels per axis. A local
operation (filter, Hessian, label growth) runs on each block padded by a halo at least as
wide as its support and keeps the core, so its result equals the whole-volume result
voxel for voxel (at the stack's own borders both see the same reflected data). Labels are
made per block, joined across each block face with a union–find over the face pairs
(``scipy.sparse.csgraph.connected_components``) and renumbered by the raster position of
each component's first voxel — the numbering ``scipy.ndimage.label`` gives the whole
volume, so chunked and whole-volume labels are identical, not merely equivalent.

Blocks whose mask is known to be uniform (no foreground: all False, or all background: all
True) can be declared to :func:`label_blocks`, and blocks known to hold only label 0 to
:func:`grow_labels_blocks` and :func:`apply_lut_blocks`: they are then written without a
per-voxel pass (or not at all), with the same result.

The source may be any array that slices to numpy (numpy, dask, zarr, h5py);
intermediates are numpy arrays, or folders of compressed tiles in a temporary folder when
``on_disk`` (out-of-core; :class:`tomocompare._diskarray.TileArray`, read one access at a time).
The labels of the block faces are kept compressed in memory while the blocks are labelled, so the
merge reads no plane back. This plays the part of ``dask.array.map_overlap`` with a deterministic
block order and exact label merging, which map_overlap does not provide.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass
import os
import tempfile

import numpy as np
from scipy import ndimage as ndi

from analysis import progress
from analysis import njit

from ._diskarray import TileArray

__all__ = ["BlockGrid", "Scratch", "BlockMerge", "merge_label_blocks", "label_blocks", "grow_labels_blocks",
           "apply_lut_blocks", "moments_blocks", "lut_take"]



class BlockGrid:
    """Cores of a block decomposition of ``shape`` and their halo-padded read windows.

    Parameters
    ----------
    shape : tuple of 3 int
    chunks : int, tuple of 3 int or None
        Block edge in voxels; None = one block (the whole volume).
    """

    def __init__(self, shape, chunks=None):
        self.shape = tuple(int(s) for s in shape)
        if chunks is None:
            c = self.shape
        else:
            c = tuple(int(v) for v in np.broadcast_to(np.asarray(chunks, int), (3,)))
            if min(c) < 1:
                raise ValueError(f"chunks must be positive, got {chunks!r}")
        self.chunks = tuple(min(ci, si) for ci, si in zip(c, self.shape))
        self.starts = [list(range(0, s, ci)) for s, ci in zip(self.shape, self.chunks)]

    @property
    def n_blocks(self) -> int:
        return int(np.prod([len(s) for s in self.starts]))

    def cores(self):
        """Yield core windows as tuples of 3 slices, in raster order of blocks."""
        for z0, y0, x0 in itertools.product(*self.starts):
            yield tuple(slice(a, min(a + c, s)) for a, c, s in zip((z0, y0, x0), self.chunks, self.shape))

    def padded(self, core, halo: int):
        """(outer window, core window relative to the outer array) for a halo of ``halo`` voxels."""
        outer = tuple(slice(max(0, s.start - halo), min(n, s.stop + halo)) for s, n in zip(core, self.shape))
        inner = tuple(slice(s.start - o.start, s.stop - o.start) for s, o in zip(core, outer))
        return outer, inner

    def min_chunk(self, halo: int) -> None:
        """Reflecting filters need each block's core ≥ its halo for exactness at the stack border."""
        if self.n_blocks > 1 and min(self.chunks) < halo:
            raise ValueError(f"chunks {self.chunks} must be at least the halo ({halo} voxels)")


class Scratch:
    """Allocates intermediate arrays in memory, or on disk as :class:`tomocompare._diskarray.TileArray`
    folders of compressed tiles in one temporary folder (read and written one access at a time: the
    process's resident memory does not grow with them, and the disk holds their compressed bytes)."""

    def __init__(self, on_disk: bool = False):
        self.on_disk = on_disk
        self._dir = tempfile.TemporaryDirectory(prefix="tomocompare-segment-") if on_disk else None
        self._n = 0

    def empty(self, shape, dtype):
        """A zero-filled array (numpy, or compressed tiles on disk, none stored until written non-zero)."""
        if not self.on_disk:
            return np.zeros(shape, dtype)
        self._n += 1
        arr = TileArray(os.path.join(self._dir.name, f"a{self._n}"), shape, dtype)
        arr.owner = self  # the folder lives as long as any of its arrays
        return arr

    def close(self):
        if self._dir is not None:
            self._dir.cleanup()


@njit(cache=True, nogil=True)
def _offset_first_occurrence(flat, n, offset):
    """Flat index of the first voxel of each label 1..n (int64, n), and ``offset`` added to every label > 0 in
    place (one pass)."""
    out = np.full(n, -1, np.int64)
    for i in range(flat.size):
        v = flat[i]
        if v > 0:
            if out[v - 1] < 0:
                out[v - 1] = i
            flat[i] = v + offset
    return out


@njit(cache=True, nogil=True)
def _take3(lut, src, out):
    nz, ny, nx = src.shape
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                out[k, j, i] = lut[src[k, j, i]]


def lut_take(lut, src):
    """``lut[src]`` of a 3-D block of labels, in one pass without numpy's int64 index copy.

    Parameters
    ----------
    lut : 1-D ndarray
        Indexed by label; its dtype is the result's.
    src : 3-D array of unsigned labels (any layout)
        Every value must index ``lut`` (labels 0..len(lut) − 1, as the label merges make them): it is
        not checked.

    Returns
    -------
    ndarray, ``src``'s shape, ``lut``'s dtype
    """
    src = np.asarray(src)
    out = np.empty(src.shape, lut.dtype)
    _take3(lut, src, out)
    return out


def _face_shifts(connectivity: int):
    """In-plane offsets (d0, d1) of the neighbours across a face: 6 → the voxel opposite, 18 → and its
    4 edge neighbours, 26 → and the 4 corner neighbours too."""
    if connectivity == 6:
        return [(0, 0)]
    edge = [(0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)]
    return edge if connectivity == 18 else edge + [(1, 1), (1, -1), (-1, 1), (-1, -1)]


def _shifted(a, b, d0, d1):
    """``a[i, j]`` and ``b[i + d0, j + d1]`` where both exist (flattened views)."""
    n0, n1 = a.shape
    sa = (slice(max(0, -d0), n0 - max(0, d0)), slice(max(0, -d1), n1 - max(0, d1)))
    sb = (slice(max(0, d0), n0 + min(0, d0)), slice(max(0, d1), n1 + min(0, d1)))
    return a[sa].ravel(), b[sb].ravel()


class _Faces:
    """The labels of the block faces that border other blocks, kept compressed in memory as the blocks are
    labelled, so that the merge across faces reads no plane back from the (on-disk) output."""

    def __init__(self, grid: BlockGrid):
        from ._diskarray import _codec

        self.grid = grid
        self.codec = _codec()
        self.pieces = {}  # (axis, index) -> [(in-plane window, compressed labels, shape)]

    def keep(self, core, lab=None, *, value=None):
        """Store the faces of one block's labels that border other blocks: ``lab`` (uint32, the core's
        shape), or ``value`` for a block of one label."""
        for axis in range(3):
            rest = tuple(c for a, c in enumerate(core) if a != axis)
            width = core[axis].stop - core[axis].start
            for index, local, inside in ((core[axis].start, 0, core[axis].start > 0),
                                         (core[axis].stop - 1, width - 1, core[axis].stop < self.grid.shape[axis])):
                if not inside:
                    continue
                if lab is None:
                    face = np.full([c.stop - c.start for c in rest], value, np.uint32)
                else:
                    face = np.ascontiguousarray(np.take(lab, local, axis=axis))
                if face.any():
                    self.pieces.setdefault((axis, index), []).append((rest, self.codec.encode(face), face.shape))

    def plane(self, axis, index):
        """The labels of the whole plane ``index`` along ``axis`` (zeros where no block kept a face)."""
        shape = tuple(n for a, n in enumerate(self.grid.shape) if a != axis)
        out = np.zeros(shape, np.uint32)
        for rest, buf, face_shape in self.pieces.pop((axis, index), []):
            face = np.empty(face_shape, np.uint32)
            self.codec.decode(buf, out=face)
            out[rest] = face
        return out


def _label_task(get_mask, structure, core):
    """ndimage's labels of one block's mask (a Dask task when :func:`label_blocks` has a client)."""
    return ndi.label(get_mask(core), structure=structure, output=np.uint32)


@dataclass
class BlockMerge:
    """Block labels merged across faces (:func:`merge_label_blocks`).

    Attributes
    ----------
    n : int
        Number of components.
    lut : uint32 ndarray (total + 1,)
        Provisional label → component label 1..n, numbered as ``scipy.ndimage.label`` numbers the
        whole volume (``lut[0] = 0``).
    offsets : int64 ndarray (n_blocks,)
        Per block (order of ``grid.cores()``): the provisional label of its local label k is
        ``offsets[blk] + k`` (a block of one known label: that label is ``offsets[blk] + 1``).
    """

    n: int
    lut: np.ndarray
    offsets: np.ndarray


def merge_label_blocks(get_mask, grid: BlockGrid, *, out=None, uniform=None, desc="labelling", disable=None,
                       connectivity: int = 6, client=None, on_block=None) -> BlockMerge:
    """Label a mask block by block and merge the labels across block faces, without writing the final labels.

    Parameters are those of :func:`label_blocks`; ``out`` (optional) receives the provisional labels
    (then :func:`label_blocks` maps them through the lut). ``on_block(blk, core, lab, k, offset)``, when
    given, is called for each block not known to be all False, with its local labels ``lab`` (uint32,
    1..k; None for a block known to be all True, which is one label: k = 1) and its provisional offset.

    Returns
    -------
    BlockMerge
    """
    structure = ndi.generate_binary_structure(3, {6: 1, 18: 2, 26: 3}[connectivity])
    shifts = _face_shifts(connectivity)
    total = 0
    firsts = []
    cores = list(grid.cores())
    offsets = np.full(len(cores), -1, np.int64)
    todo = [core for blk, core in enumerate(cores) if uniform is None or int(uniform[blk]) == -1]
    from ._blocks_dask import LOCAL_THREADS, map_blocks

    # scipy's labelling releases the GIL: two blocks at a time here, at most 2 ahead (bounded memory)
    labelled = map_blocks(functools.partial(_label_task, get_mask, structure), todo, client=client,
                          threads=LOCAL_THREADS, window=2)
    faces = _Faces(grid)
    for blk, core in enumerate(progress(cores, desc=desc, unit="block", disable=disable)):
        known = -1 if uniform is None else int(uniform[blk])
        if known == 0:
            if out is not None:
                out[core] = 0
            continue
        offsets[blk] = total
        if known == 1:
            if on_block is not None:
                on_block(blk, core, None, 1, total)
            if out is not None:
                out[core] = np.uint32(total + 1)
            if grid.n_blocks > 1:
                firsts.append(np.array([np.ravel_multi_index([s.start for s in core], grid.shape)], np.int64))
                faces.keep(core, value=total + 1)
            total += 1
            continue
        lab, n = next(labelled)
        if on_block is not None:
            on_block(blk, core, lab, n, total)
        if n and grid.n_blocks > 1:
            local = np.unravel_index(_offset_first_occurrence(lab.reshape(-1), n, np.uint32(total)), lab.shape)
            firsts.append(np.ravel_multi_index([local[a] + core[a].start for a in range(3)], grid.shape))
            faces.keep(core, lab)
        if out is not None:
            out[core] = lab
        total += n
    if total == 0 or grid.n_blocks == 1:  # scipy already numbers by first voxel in raster order
        return BlockMerge(total, np.arange(total + 1, dtype=np.uint32), offsets)
    first = np.concatenate(firsts)
    # union across block faces
    pairs = []
    for axis in range(3):
        for s in grid.starts[axis][1:]:
            plane_a, plane_b = faces.plane(axis, s - 1), faces.plane(axis, s)
            for d0, d1 in shifts:
                a, b = _shifted(plane_a, plane_b, d0, d1)
                both = (a > 0) & (b > 0)
                if both.any():  # distinct pairs as one key each, < total² ≤ 2⁶⁴ (a 1-D sort, not a row sort)
                    ka, kb = a[both].astype(np.uint64) - np.uint64(1), b[both].astype(np.uint64) - np.uint64(1)
                    pairs.append(np.unique(ka * np.uint64(total) + kb))
    if pairs:
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        p = np.unique(np.concatenate(pairs))
        rows, cols = (p // np.uint64(total)).astype(np.int64), (p % np.uint64(total)).astype(np.int64)
        g = coo_matrix((np.ones(len(p), np.int8), (rows, cols)), shape=(total, total))
        _, comp = connected_components(g, directed=False)
    else:
        comp = np.arange(total)
    n_comp = int(comp.max()) + 1
    comp_first = np.full(n_comp, np.iinfo(np.int64).max)
    np.minimum.at(comp_first, comp, first)
    rank = np.empty(n_comp, np.int64)
    rank[np.argsort(comp_first, kind="stable")] = np.arange(1, n_comp + 1)
    lut = np.zeros(total + 1, np.uint32)
    lut[1:] = rank[comp]
    return BlockMerge(n_comp, lut, offsets)


def label_blocks(get_mask, grid: BlockGrid, out, *, uniform=None, desc="labelling", disable=None,
                 connectivity: int = 6, client=None) -> int:
    """Label 6- (18-, 26-) connected components of a mask block by block, merged across borders.

    Across each block face, a voxel is joined to its neighbours on the other side within the
    connectivity; since the faces are whole planes of the volume, the pairs across block edges
    and corners are among them.

    Parameters
    ----------
    get_mask : callable
        ``get_mask(core_slices) -> bool ndarray`` of the block.
    grid : BlockGrid
    out : ndarray (uint32), shape ``grid.shape``
        Receives labels 1..N numbered as ``scipy.ndimage.label`` numbers the whole volume.
    uniform : int ndarray (grid.n_blocks,), optional
        Per block, in the order of ``grid.cores()``: 0 where the mask is known to be False
        throughout (the block is written 0), 1 where it is known to be True throughout (one
        label, as ``scipy.ndimage.label`` gives an all-True block), -1 elsewhere. Known blocks
        are neither passed to ``get_mask`` nor labelled voxel by voxel; the result is the same.
    connectivity : {6, 18, 26}
    client : dask.distributed.Client, optional
        Label the blocks on its workers (``get_mask`` must then be picklable); the merge is here,
        the result the same (:func:`tomocompare._blocks_dask.map_blocks`).

    Returns
    -------
    int
        N, the number of components.
    """
    merged = merge_label_blocks(get_mask, grid, out=out, uniform=uniform, desc=desc, disable=disable,
                                connectivity=connectivity, client=client)
    if merged.n == 0 or grid.n_blocks == 1:
        return merged.n
    for blk, core in enumerate(grid.cores()):
        if uniform is not None and uniform[blk] == 1:
            out[core] = merged.lut[merged.offsets[blk] + 1]
        elif uniform is None or uniform[blk] != 0:
            out[core] = lut_take(merged.lut, out[core])
    return merged.n


def moments_blocks(labels, cores, n_labels: int):
    """Moments of labels 1..``n_labels`` over the blocks ``cores``, two blocks at a time.

    Each block is read once; two threads take every other block into their own accumulator (the
    numba kernel releases the GIL), and the two are summed. The moments are integer sums and the
    boxes minima and maxima, so the result is the one of a single pass in block order.

    Parameters
    ----------
    labels : 3-D array-like of labels (numpy, :class:`tomocompare._diskarray.TileArray`, ...)
    cores : list of tuples of 3 slices
        The blocks read (e.g. those not known to be empty).
    n_labels : int

    Returns
    -------
    tomocompare._regions.MomentAccumulator
    """
    from ._blocks_dask import LOCAL_THREADS
    from ._regions import MomentAccumulator

    def run(part):
        acc = MomentAccumulator(n_labels)
        for core in part:
            acc.add(np.asarray(labels[core]), [s.start for s in core])
        return acc

    cores = list(cores)
    if LOCAL_THREADS < 2 or len(cores) < 2:
        return run(cores)
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(2) as pool:
        a, b = pool.map(run, [cores[0::2], cores[1::2]])
    a.count += b.count
    a.s1 += b.s1
    a.s2 += b.s2
    np.minimum(a.bbmin, b.bbmin, out=a.bbmin)
    np.maximum(a.bbmax, b.bbmax, out=a.bbmax)
    return a


def apply_lut_blocks(src, lut, grid: BlockGrid, out, *, zero_blocks=None):
    """``out[...] = lut[src]`` block by block.

    ``zero_blocks`` (bool per block, in the order of ``grid.cores()``): blocks where ``src``
    is known to be 0 throughout and ``out`` already holds ``lut[0]``; they are not touched.
    """
    from ._blocks_dask import LOCAL_THREADS, map_blocks

    todo = [core for blk, core in enumerate(grid.cores()) if zero_blocks is None or not zero_blocks[blk]]
    # read and mapped on 2 threads (the gather releases the GIL), written here in block order
    mapped = map_blocks(lambda core: lut_take(lut, src[core]), todo, threads=LOCAL_THREADS, window=2)
    for core, values in zip(todo, mapped):
        out[core] = values


@njit(cache=True, nogil=True)
def _grow(labels, cls, n_iter):
    """Synchronous growth of labels into voxels with ``cls == 2`` (6-neighbours, smallest label wins).

    Each round, every still-unlabelled candidate adjacent to labelled voxels takes the
    smallest neighbouring label of the previous round: a geodesic Voronoi split of the
    removed boundary layers, independent of scan order. Modifies ``labels`` in place.
    """
    nz, ny, nx = labels.shape
    cand = np.flatnonzero((cls.ravel() == 2) & (labels.ravel() == 0))
    flat = labels.ravel()
    new = np.zeros(cand.size, np.uint32)
    sxy = ny * nx
    for _ in range(n_iter):
        changed = 0
        for c in range(cand.size):
            i = cand[c]
            new[c] = 0
            if i < 0:
                continue
            z = i // sxy
            y = (i // nx) % ny
            x = i % nx
            best = np.uint32(0)
            if z > 0:
                v = flat[i - sxy]
                if v > 0 and (best == 0 or v < best):
                    best = v
            if z < nz - 1:
                v = flat[i + sxy]
                if v > 0 and (best == 0 or v < best):
                    best = v
            if y > 0:
                v = flat[i - nx]
                if v > 0 and (best == 0 or v < best):
                    best = v
            if y < ny - 1:
                v = flat[i + nx]
                if v > 0 and (best == 0 or v < best):
                    best = v
            if x > 0:
                v = flat[i - 1]
                if v > 0 and (best == 0 or v < best):
                    best = v
            if x < nx - 1:
                v = flat[i + 1]
                if v > 0 and (best == 0 or v < best):
                    best = v
            new[c] = best
        for c in range(cand.size):
            if new[c] > 0:
                flat[cand[c]] = new[c]
                cand[c] = -1
                changed += 1
        if changed == 0:
            break
    return labels


def grow_labels_blocks(labels, cls, grid: BlockGrid, out, n_iter: int, *, zero_blocks=None, disable=None):
    """Grow labels over the removed boundary voxels (``cls == 2``), block by block with an ``n_iter`` halo.

    ``zero_blocks`` (bool per block, in the order of ``grid.cores()``): blocks whose core has
    ``labels == 0`` and ``cls == 0`` throughout. Nothing grows into such a core, whatever its
    halo holds, so it is written 0 without reading the halo.
    """
    from ._blocks_dask import LOCAL_THREADS, map_blocks

    def grow(core):
        outer, inner = grid.padded(core, n_iter)
        lab = np.array(labels[outer], dtype=np.uint32, copy=True)
        _grow(lab, np.asarray(cls[outer]), n_iter)
        return lab[inner]

    cores = list(grid.cores())
    todo = [core for blk, core in enumerate(cores) if zero_blocks is None or not zero_blocks[blk]]
    grown = map_blocks(grow, todo, threads=LOCAL_THREADS, window=2)  # 2 blocks at a time (numba releases the GIL)
    for blk, core in enumerate(progress(cores, desc="growing", unit="block", disable=disable)):
        out[core] = 0 if zero_blocks is not None and zero_blocks[blk] else next(grown)
