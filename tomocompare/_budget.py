"""The memory budget of a stage: ``--memory-limit SIZE`` parsed, its default, and block sizes that keep it.

Every large-volume stage (voxelize with imaging, segment, profile) is given a budget in bytes.
When the whole-volume path would need more, the stage goes block by block (z-slabs or cubes)
with blocks sized from the budget and the stage's bytes per voxel; the results are the same as
the whole-volume path's (tested). The budget covers the arrays of the work; the interpreter and
its libraries (about 0.3 GB) come on top.
"""

from __future__ import annotations

import os
import re

from analysis import InputError

__all__ = ["DEFAULT_FRACTION", "default_memory_limit", "parse_memory_limit", "slab_planes", "block_edge", "tiled_edge",
           "plan_blocks", "check_scratch"]

#: Default budget: this fraction of the machine's physical memory (3 GiB of 24).
DEFAULT_FRACTION = 0.125
_UNITS = {"": 1, "b": 1, "k": 2**10, "kb": 2**10, "kib": 2**10, "m": 2**20, "mb": 2**20, "mib": 2**20,
          "g": 2**30, "gb": 2**30, "gib": 2**30, "t": 2**40, "tb": 2**40, "tib": 2**40}
#: Smallest budget accepted (bytes): below it one slab of a small stack does not fit.
MIN_LIMIT = 2**20


def _physical_memory_bytes():
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def default_memory_limit() -> int:
    """:data:`DEFAULT_FRACTION` of physical memory (2 GiB where the OS does not say)."""
    mem = _physical_memory_bytes()
    return int(DEFAULT_FRACTION * mem) if mem else 2 * 2**30


def parse_memory_limit(value) -> int:
    """Bytes of a budget: an int, ``"512M"``, ``"4G"``, ``"2.5GiB"`` (binary units) or ``"25%"`` of RAM; None → default.

    Raises
    ------
    InputError
        Not a size, or below 1 MiB.
    """
    if value is None:
        return default_memory_limit()
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        nbytes = int(value)
    else:
        text = str(value).strip().lower()
        m = re.fullmatch(r"([0-9]*\.?[0-9]+(?:e[0-9]+)?)\s*(%|[kmgt]?i?b?)", text)
        if not m or m.group(2) not in _UNITS and m.group(2) != "%":
            raise InputError(f"memory limit must be a size such as 512M, 4G or 25%, got {value!r}")
        num = float(m.group(1))
        if m.group(2) == "%":
            mem = _physical_memory_bytes() or 8 * 2**30
            nbytes = int(num / 100.0 * mem)
        else:
            nbytes = int(num * _UNITS[m.group(2)])
    if nbytes < MIN_LIMIT:
        raise InputError(f"memory limit {value!r} is below 1 MiB: no block fits")
    return nbytes


def slab_planes(plane_voxels: int, bytes_per_voxel: float, limit_bytes: int, *, halo: int = 0, most: int = 64) -> int:
    """z-planes per slab so that (planes + 2 halo) × plane × bytes/voxel stays within the budget (≥ 1)."""
    fit = int(limit_bytes // max(1.0, plane_voxels * bytes_per_voxel)) - 2 * int(halo)
    return int(max(1, min(most, fit)))


def block_edge(bytes_per_voxel: float, limit_bytes: int, *, halo: int = 0, least: int = 8, most: int = 512) -> int:
    """Edge of cubic blocks whose halo-padded volume × bytes/voxel stays within the budget (≥ max(least, halo))."""
    edge = int((limit_bytes / max(1.0, bytes_per_voxel)) ** (1.0 / 3.0)) - 2 * int(halo)
    return int(max(least, int(halo), min(most, edge)))


def tiled_edge(shape_zyx, edge: int, tile_edge: int) -> int:
    """The block edge that cuts the stack into the fewest blocks on whole tiles.

    Parameters
    ----------
    shape_zyx : tuple of 3 int
    edge : int
        Largest block edge the budget allows (voxels).
    tile_edge : int
        Edge of the tiles of the on-disk intermediates (:class:`tomocompare._diskarray.TileArray`).

    Returns
    -------
    int
        The smallest multiple of ``tile_edge`` that is ≤ ``edge`` and cuts the longest axis into as few
        blocks as such a multiple can (the blocks' cores then cover whole tiles: no tile is read and
        rewritten when a block is written); ``edge`` itself when it is below one tile.
    """
    edge = int(edge)
    if edge < tile_edge:
        return edge
    longest = int(max(shape_zyx))
    n = -(-longest // edge)
    while True:
        balanced = -(-(-(-longest // n)) // tile_edge) * tile_edge
        if balanced <= edge:
            return balanced
        n += 1


def plan_blocks(shape_zyx, data, chunks, on_disk, memory_limit, *, halo: int, whole: float, block: float,
                scratch: float, whole_only: bool = False):
    """(chunks, on_disk) of a block-wise stage that keep the budget.

    Parameters
    ----------
    shape_zyx : tuple of 3 int
    data : array-like
        The input (a numpy array is already in memory; anything else is read block by block).
    chunks, on_disk : given values (None: choose)
    memory_limit : int, str or None
        :func:`parse_memory_limit`.
    halo : int
        Halo of the blocks (voxels): blocks are at least this large.
    whole, block, scratch : float
        Peak bytes per voxel of the whole-volume path, of one padded block, and of the
        intermediates kept for the whole volume.
    whole_only : bool
        The stage has no block path: refuse a volume beyond the budget.

    Blocks chosen here are cubes whose edge is a multiple of the tiles of the on-disk intermediates
    where they are at least one tile (:func:`tiled_edge`).
    """
    import numpy as np

    limit = parse_memory_limit(memory_limit)
    nvox = float(np.prod(shape_zyx))
    if chunks is None and nvox * whole > limit:
        if whole_only:
            raise InputError(f"this method needs the whole volume ({nvox * whole / 2**30:.2f} GiB), more than the "
                             f"memory limit ({limit / 2**30:.2f} GiB)")
        from ._diskarray import TILE_EDGE

        edge = tiled_edge(shape_zyx, block_edge(block, limit, halo=halo, least=max(8, halo)), TILE_EDGE)
        chunks = edge if edge < max(shape_zyx) else None
    if on_disk is None:
        on_disk = chunks is not None and (not isinstance(data, np.ndarray) or nvox * scratch > limit)
    return chunks, bool(on_disk)


def check_scratch(shape_zyx, bytes_per_voxel: float, *, source=None) -> None:
    """Refuse, before reading anything, a stack whose on-disk intermediates would not fit the temporary folder.

    Raises
    ------
    InputError
        Naming the need and the free space (GiB) of ``tempfile.gettempdir()``.
    """
    import shutil
    import tempfile

    import numpy as np

    need = float(np.prod([float(s) for s in shape_zyx])) * bytes_per_voxel
    where = tempfile.gettempdir()
    free = shutil.disk_usage(where).free
    if need > free:
        raise InputError(f"a stack of shape {tuple(int(s) for s in shape_zyx)} needs {need / 2**30:.3g} GiB of scratch "
                         f"disk, more than the {free / 2**30:.3g} GiB free in {where} (set TMPDIR)", file=source)
