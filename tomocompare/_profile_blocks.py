"""The stack measurements of ``profile`` that need every voxel at once, done block by block.

``profile`` reads a stack slab by slab for its histogram, density layers and structure tensor
(:mod:`analysis`). Two measurements held the whole volume: the connected regions of the solid
(percolation) and the per-label centroids of a label volume. Here they run over a
:class:`tomocompare._chunked.BlockGrid` sized from the memory budget, labels merged across block
faces with the connectivity asked (6, 18, 26; :func:`tomocompare._chunked.label_blocks`), so the
labels are those of ``scipy.ndimage.label`` on the whole volume, voxel for voxel, and the counts,
spans and fractions are the same (volumes of fraction weights are summed per block: equal to
1e-12). Intermediates of a stack beyond the budget live on disk
(:class:`tomocompare._diskarray.FileArray`).
"""

from __future__ import annotations

from functools import partial

import numpy as np

import analysis as an

from ._blocks_dask import check_shippable, client_for
from ._budget import parse_memory_limit, plan_blocks
from ._chunked import BlockGrid, Scratch, label_blocks

__all__ = ["volume_networks_blocks", "label_counts_blocks", "NETWORK_BYTES_PER_VOXEL"]

#: Peak bytes per voxel of the whole-volume network labelling (mask, int32 labels, weights, bincount).
NETWORK_BYTES_PER_VOXEL = 14
#: Peak bytes per voxel of one block (mask, labels, amounts, ndimage's work).
BLOCK_BYTES_PER_VOXEL = 24


def _mask_of(block, kind, thr):
    amount = an.solid_mask(block, kind, thr)
    mask = (amount >= 0.5) if kind == "fraction" else amount.astype(bool)
    return mask, amount


def _block_mask(data, kind, thr, core):
    """The solid mask of one block (picklable: Dask workers read their blocks)."""
    return _mask_of(np.asarray(data[core]), kind, thr)[0]


def volume_networks_blocks(volume, *, connectivity: int, threshold_value=None, memory_limit=None,
                           scheduler=None) -> dict:
    """:func:`analysis.volume_networks` of the solid of ``volume``, within the memory budget.

    With ``scheduler`` (a Dask scheduler's address) the blocks are labelled on its workers, which
    read them from the stack (a file array, zarr or HDF5 source); the result is the same.

    Returns
    -------
    dict
        As :func:`analysis.volume_networks`: ``labels`` (uint32 numpy array, or a
        :class:`tomocompare._diskarray.FileArray` beyond the budget), ``n_clusters``,
        ``largest_cluster_fraction``, ``largest_cluster_volume_fraction``, ``spans``; plus
        ``chunks`` (the block edge used, None for one block).
    """
    data, kind = volume.data, volume.kind
    shape = tuple(int(s) for s in data.shape)
    chunks, on_disk = plan_blocks(shape, data, None, None, memory_limit, halo=0, whole=NETWORK_BYTES_PER_VOXEL,
                                  block=BLOCK_BYTES_PER_VOXEL, scratch=4)
    if chunks is None and scheduler is None:
        block = np.asarray(data)
        mask, amount = _mask_of(block, kind, threshold_value)
        net = an.volume_networks(mask, connectivity=connectivity, weights=amount if kind == "fraction" else None)
        net["chunks"] = None
        return net
    grid = BlockGrid(shape, chunks)  # one block when it fits: the same labels as scipy's
    scratch = Scratch(on_disk=on_disk)
    labels = scratch.empty(shape, np.uint32)
    if scheduler is not None:
        check_shippable(data, source=volume.meta.get("source"))
    with client_for(scheduler if not isinstance(data, np.ndarray) else None) as client:  # numpy: labelled here
        n = label_blocks(partial(_block_mask, data, kind, threshold_value), grid, labels, connectivity=connectivity,
                         disable=True, client=client)
    sizes = np.zeros(n + 1, np.int64)
    vols = np.zeros(n + 1, np.float64)
    for core in grid.cores():
        lab = np.asarray(labels[core]).reshape(-1)
        top = int(lab.max()) + 1 if lab.size else 1
        sizes[:top] += np.bincount(lab, minlength=top)
        if kind == "fraction":
            w = an.solid_mask(data[core], kind, threshold_value).reshape(-1).astype(np.float64)
            vols[:top] += np.bincount(lab, weights=w, minlength=top)
    sizes, vols = sizes[1:], (vols[1:] if kind == "fraction" else sizes[1:].astype(float))
    spans = {}
    for name, arr_axis in zip(an.AXES, (2, 1, 0)):
        first = [slice(None)] * 3
        last = [slice(None)] * 3
        first[arr_axis], last[arr_axis] = 0, shape[arr_axis] - 1
        common = np.intersect1d(np.unique(labels[tuple(first)]), np.unique(labels[tuple(last)]))
        spans[name] = bool((common > 0).any())
    net = an.network_summary(sizes, vols, spans, labels)
    net["chunks"] = grid.chunks  # on disk, the labels keep their scratch folder alive (Scratch.empty)
    return net


def label_counts_blocks(data, coord_um, arr_axis: int, memory_limit=None):
    """Per label of a label volume: voxel count and the sum of the voxel positions along ``arr_axis`` (µm).

    Slab by slab along z, the slabs sized from the budget; the sums are those of the whole-volume
    bincount to floating-point rounding.

    Returns
    -------
    (counts int64 (n+1,), position sums float64 (n+1,))
    """
    from ._budget import slab_planes

    nz, ny, nx = (int(s) for s in data.shape)
    planes = slab_planes(ny * nx, 24, parse_memory_limit(memory_limit), most=nz)
    cnt = np.zeros(1, np.int64)
    psum = np.zeros(1, np.float64)
    shape = [1, 1, 1]
    shape[arr_axis] = -1
    for z0 in range(0, nz, planes):
        lab = np.asarray(data[z0:z0 + planes]).astype(np.int64)
        c = coord_um if arr_axis != 0 else coord_um[z0:z0 + planes]
        pos = np.broadcast_to(np.asarray(c).reshape(shape), lab.shape).reshape(-1)
        flat = lab.reshape(-1)
        top = int(flat.max()) + 1 if flat.size else 1
        if top > cnt.size:
            cnt = np.concatenate([cnt, np.zeros(top - cnt.size, np.int64)])
            psum = np.concatenate([psum, np.zeros(top - psum.size, np.float64)])
        cnt[:top] += np.bincount(flat, minlength=top)
        psum[:top] += np.bincount(flat, weights=pos, minlength=top)
    return cnt, psum
