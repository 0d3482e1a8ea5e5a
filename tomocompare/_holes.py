"""Enclosed holes of a class map filled block by block (segment's step 5a).

The background components are labelled block by block and merged across the block faces
(:func:`tomocompare._chunked.merge_label_blocks`); their sizes and boxes come from each block's own labels
and the merge, so no label volume is written. A component is a hole when its box touches no face of the
stack and it holds at most ``max_hole_voxels`` voxels; only the blocks holding a hole are labelled again, to
fill it. The result does not depend on the block plan (the same holes in the whole-volume and the chunked
pipelines).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage as ndi

from ._chunked import merge_label_blocks
from ._regions import label_boxes

__all__ = ["fill_holes_blocks"]


def fill_holes_blocks(cls, grid, empty, shape_zyx, *, max_hole_voxels: int, disable: bool = False) -> int:
    """Set the enclosed background holes of ``cls`` to solid (class 1), in place.

    Parameters
    ----------
    cls : uint8 array-like (nz, ny, nx)
        Class map (0 background, 1 solid, 2 contact), numpy or on disk; modified in place.
    grid : tomocompare._chunked.BlockGrid
    empty : ndarray of bool (n_blocks,)
        Blocks wholly background; a block that turns out to be a whole hole is set False.
    shape_zyx : tuple of 3 int
    max_hole_voxels : int
        Largest component (voxels) filled.
    disable : bool
        No progress bar.

    Returns
    -------
    int
        The number of holes filled.
    """
    counts, lows, highs, n_local = [], [], [], np.zeros(grid.n_blocks, np.int64)

    def bg_stats(blk, core, lab_block, k, offset):
        n_local[blk] = k
        if lab_block is None:  # one label: the whole block
            counts.append(np.array([np.prod([s.stop - s.start for s in core])], np.int64))
            lows.append(np.array([[s.start for s in core]], np.int64))
            highs.append(np.array([[s.stop - 1 for s in core]], np.int64))
            return
        boxes = label_boxes(lab_block, k, [s.start for s in core])
        counts.append(boxes.count)
        lows.append(boxes.bbmin)
        highs.append(boxes.bbmax)

    def bg_mask(core):
        return np.asarray(cls[core]) == 0

    merged = merge_label_blocks(bg_mask, grid, uniform=np.where(empty, 1, -1), desc="holes", disable=disable,
                                on_block=bg_stats)
    if not merged.n:
        return 0
    comp = merged.lut[1:].astype(np.int64)
    count = np.zeros(merged.n + 1, np.int64)
    np.add.at(count, comp, np.concatenate(counts))
    bbmin = np.full((merged.n + 1, 3), np.iinfo(np.int64).max)
    np.minimum.at(bbmin, comp, np.concatenate(lows))
    bbmax = np.full((merged.n + 1, 3), -1, np.int64)
    np.maximum.at(bbmax, comp, np.concatenate(highs))
    top = np.asarray(shape_zyx) - 1
    inside = ~((bbmin <= 0) | (bbmax >= top)).any(axis=1)
    inside &= count <= max_hole_voxels
    inside[0] = False
    n_holes = int(inside.sum())
    if not n_holes:
        return 0
    hole = inside[merged.lut]  # per provisional label
    structure = ndi.generate_binary_structure(3, 1)
    for blk, core in enumerate(grid.cores()):
        off, k = int(merged.offsets[blk]), int(n_local[blk])
        if not hole[off + 1:off + k + 1].any():
            continue
        if empty[blk]:  # one background label: the whole block is a hole
            cls[core] = 1
            empty[blk] = False
            continue
        lab_block, _ = ndi.label(bg_mask(core), structure=structure, output=np.uint32)
        table = np.zeros(k + 1, bool)
        table[1:] = hole[off + 1:off + k + 1]
        c = np.asarray(cls[core]).copy()
        c[table[lab_block]] = 1
        cls[core] = c
    return n_holes
