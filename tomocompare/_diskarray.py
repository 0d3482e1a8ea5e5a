"""Arrays in raw files read and written through short-lived memory maps: bounded resident memory.

A ``numpy.memmap`` held open keeps every page it has touched in the process's resident set
(VmRSS counts mapped file pages), so a 4 GB memmap written once makes a 4 GB process. A
:class:`FileArray` maps only the z-planes one access needs, at most ``max_map_bytes`` at a time,
and unmaps them before returning: the pages stay in the kernel's page cache (which the kernel
reclaims at will) and the process's peak resident memory stays at the size of one access.

Used for reading uncompressed contiguous TIFF stacks (:func:`tomocompare.io.read_volume` with ``lazy``).
Zero writes onto a region never written are skipped (the file is created sparse), so the
intermediates of empty blocks cost no disk.

:class:`TileArray` is the same array kept as a folder of losslessly compressed tiles (Blosc's
BloscLZ, :data:`TILE_EDGE`³ voxels each; all-zero tiles are no file): the out-of-core
intermediates of :mod:`tomocompare.segment` and :mod:`tomocompare.profile`
(:class:`tomocompare._chunked.Scratch`). Labels and classes of a few % solid shrink 25–60×
(compressed at ≈ 6 GB/s, decompressed at ≈ 10 GB/s on one core), and an access moves the compressed
bytes only, so the intermediates of a 2048³ stack fit the disk and mostly the page cache. (Grey values
do not shrink: a denoised float32 stack compresses about 1.3×; segment recomputes it instead.)
"""

from __future__ import annotations

import os

import numpy as np

__all__ = ["FileArray", "TileArray", "MAX_MAP_BYTES", "TILE_EDGE"]

#: Largest mapping of one access (bytes); an access spanning more planes is done in batches.
MAX_MAP_BYTES = 32 * 2**20
#: Edge (voxels) of the tiles of the written-region map that lets zero writes onto clean files be skipped.
_TILE = 16


def _without_axes(out: np.ndarray, drop) -> np.ndarray:
    """``out`` without the axes an integer index took (a scalar when none is left), as numpy indexing gives."""
    if drop:
        out = out.reshape([n for a, n in enumerate(out.shape) if a not in drop])
        if out.ndim == 0:
            return out[()]
    return out


class FileArray:
    """A C-ordered 3-D array in a file, sliced like numpy (basic indexing: ints and unit-step slices).

    Parameters
    ----------
    path : str or Path
        The file. With ``create`` it is created (sparse, all zeros) or truncated.
    shape : tuple of 3 int
    dtype : numpy dtype
        The file's dtype (may be non-native byte order); reads return native-order arrays.
    offset : int
        Byte offset of element (0, 0, 0) in the file.
    writable : bool
    create : bool
    """

    def __init__(self, path, shape, dtype, *, offset: int = 0, writable: bool = False, create: bool = False):
        self.path = str(path)
        self.shape = tuple(int(s) for s in shape)
        self._file_dtype = np.dtype(dtype)
        self.dtype = self._file_dtype.newbyteorder("=")
        self.offset = int(offset)
        self.writable = bool(writable or create)
        self._plane = self.shape[1] * self.shape[2] * self._file_dtype.itemsize
        self._clean = None
        self.owner = None  # whatever must live as long as the file (a scratch folder)
        if create:
            with open(self.path, "wb") as f:
                f.truncate(self.offset + self.nbytes)
            self._clean = np.ones([-(-s // _TILE) for s in self.shape], bool)

    ndim = 3

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    @property
    def nbytes(self) -> int:
        return self.size * self._file_dtype.itemsize

    def __len__(self) -> int:
        return self.shape[0]

    def __repr__(self) -> str:
        return f"FileArray({self.path!r}, shape={self.shape}, dtype={self.dtype})"

    def _key(self, key):
        """(slices (3), axes to drop) of a basic index."""
        if not isinstance(key, tuple):
            key = (key,)
        if any(k is Ellipsis for k in key):
            i = next(i for i, k in enumerate(key) if k is Ellipsis)
            key = key[:i] + (slice(None),) * (3 - len(key) + 1) + key[i + 1:]
        key = key + (slice(None),) * (3 - len(key))
        if len(key) != 3:
            raise IndexError(f"too many indices for a 3-D array: {key!r}")
        out, drop = [], []
        for a, (k, n) in enumerate(zip(key, self.shape)):
            if isinstance(k, slice):
                start, stop, step = k.indices(n)
                if step != 1:
                    raise IndexError("FileArray takes unit-step slices only")
                out.append(slice(start, max(start, stop)))
            else:
                i = int(k)
                i = i + n if i < 0 else i
                if not 0 <= i < n:
                    raise IndexError(f"index {k} out of range for axis {a} of size {n}")
                out.append(slice(i, i + 1))
                drop.append(a)
        return tuple(out), tuple(drop)

    def _window(self, key, value):
        """(slices (3), ``value`` broadcast to their 3-D shape) of an assignment; the value is None for an empty
        window."""
        sl, drop = self._key(key)
        shape = tuple(s.stop - s.start for s in sl)
        if not all(shape):
            return sl, None
        value = np.asarray(value)
        if drop and value.ndim == 3 - len(drop):
            value = np.expand_dims(value, drop)
        return sl, np.broadcast_to(value, shape)

    def _batches(self, zs):
        step = max(1, MAX_MAP_BYTES // max(1, self._plane))
        for b0 in range(zs.start, zs.stop, step):
            yield b0, min(zs.stop, b0 + step)

    def _map(self, b0, b1, mode):
        return np.memmap(self.path, dtype=self._file_dtype, mode=mode, offset=self.offset + b0 * self._plane,
                         shape=(b1 - b0,) + self.shape[1:])

    def __getitem__(self, key):
        sl, drop = self._key(key)
        zs, ys, xs = sl
        out = np.empty([s.stop - s.start for s in sl], self.dtype)
        if out.size:
            for b0, b1 in self._batches(zs):
                m = self._map(b0, b1, "r")
                out[b0 - zs.start:b1 - zs.start] = m[:, ys, xs]
                del m
        return _without_axes(out, drop)

    def __setitem__(self, key, value):
        if not self.writable:
            raise ValueError(f"{self.path} is opened read-only")
        sl, value = self._window(key, value)
        if value is None:
            return
        tiles = None
        if self._clean is not None:
            tiles = tuple(slice(s.start // _TILE, -(-s.stop // _TILE)) for s in sl)
            if self._clean[tiles].all() and not value.any():
                return  # zeros onto a region never written: the sparse file already reads 0
        zs, ys, xs = sl
        for b0, b1 in self._batches(zs):
            m = self._map(b0, b1, "r+")
            m[:, ys, xs] = value[b0 - zs.start:b1 - zs.start]
            del m
        if tiles is not None:
            self._clean[tiles] = False

    def __getstate__(self):  # pickled for Dask workers: the path and layout, not the owner
        return {**self.__dict__, "owner": None}

    def __array__(self, dtype=None, copy=None):
        a = self[...]
        return a if dtype is None else a.astype(dtype, copy=False)

    def remove(self) -> None:
        """Delete the file (a scratch array's end)."""
        try:
            os.unlink(self.path)
        except FileNotFoundError:
            pass


#: Edge (voxels) of the compressed tiles of a :class:`TileArray`.
TILE_EDGE = 64


_POOL = None


def _each(fn, jobs):
    """``fn(job)`` for every job (tiles: disjoint files and windows), on 2 threads from the main thread (the
    codec, the file reads and the copies release the GIL), in this thread elsewhere (a block worker)."""
    import threading

    global _POOL
    if len(jobs) < 4 or threading.current_thread() is not threading.main_thread() or (os.cpu_count() or 1) < 2:
        for job in jobs:
            fn(job)
        return
    if _POOL is None:
        from concurrent.futures import ThreadPoolExecutor

        _POOL = ThreadPoolExecutor(2, thread_name_prefix="tiles")
    for _ in _POOL.map(fn, jobs):
        pass


def _codec():
    import numcodecs

    return numcodecs.Blosc(cname="blosclz", clevel=1, shuffle=numcodecs.Blosc.NOSHUFFLE)


class TileArray(FileArray):
    """A C-ordered 3-D array kept as a folder of compressed tiles, sliced like numpy (basic indexing).

    Each tile of ``tile_edge``³ voxels (smaller at the far edges) is one file, ``z_y_x`` (tile
    indices), compressed losslessly (Blosc's BloscLZ); a tile never written, or written all
    zeros, is no file and reads 0. Reads decompress the tiles a window overlaps; writes recompress
    them (a tile partly covered is read, updated and rewritten). Nothing is kept in memory between
    accesses, so the array pickles as its folder and layout (Dask workers read it).

    Parameters
    ----------
    path : str or Path
        The folder; created empty (an existing one is emptied).
    shape : tuple of 3 int
    dtype : numpy dtype
    tile_edge : int
        Tile edge in voxels.
    """

    def __init__(self, path, shape, dtype, *, tile_edge: int = TILE_EDGE):
        import shutil

        self.path = str(path)
        self.shape = tuple(int(s) for s in shape)
        self._file_dtype = np.dtype(dtype).newbyteorder("=")
        self.dtype = self._file_dtype
        self.offset = 0
        self.writable = True
        self._clean = None
        self.owner = None
        self.tile_edge = int(tile_edge)
        self._plane = self.shape[1] * self.shape[2] * self.dtype.itemsize
        if os.path.isdir(self.path):
            shutil.rmtree(self.path)
        os.makedirs(self.path)

    def __repr__(self) -> str:
        return f"TileArray({self.path!r}, shape={self.shape}, dtype={self.dtype})"

    def _tiles(self, sl):
        """(tile file name, tile window (3 slices, global), window within the tile, window within the access)."""
        t = self.tile_edge
        ranges = [range(s.start // t, -(-s.stop // t)) for s in sl]
        for iz in ranges[0]:
            for iy in ranges[1]:
                for ix in ranges[2]:
                    idx = (iz, iy, ix)
                    tile = tuple(slice(i * t, min((i + 1) * t, n)) for i, n in zip(idx, self.shape))
                    both = [slice(max(a.start, b.start), min(a.stop, b.stop)) for a, b in zip(tile, sl)]
                    in_tile = tuple(slice(b.start - a.start, b.stop - a.start) for a, b in zip(tile, both))
                    in_access = tuple(slice(b.start - a.start, b.stop - a.start) for a, b in zip(sl, both))
                    yield f"{iz}_{iy}_{ix}", tile, in_tile, in_access

    def _read_tile(self, name, tile):
        """The tile's values (a new writable array), or None where it is no file (zeros)."""
        try:
            with open(os.path.join(self.path, name), "rb") as f:
                buf = f.read()
        except FileNotFoundError:
            return None
        out = np.empty(tuple(s.stop - s.start for s in tile), self.dtype)
        _codec().decode(buf, out=out)
        return out

    def _write_tile(self, name, values):
        fname = os.path.join(self.path, name)
        if not values.any():
            try:
                os.unlink(fname)
            except FileNotFoundError:
                pass
            return
        with open(fname, "wb") as f:
            f.write(_codec().encode(np.ascontiguousarray(values)))

    def __getitem__(self, key):
        sl, drop = self._key(key)
        out = np.empty([s.stop - s.start for s in sl], self.dtype)
        if out.size:
            def get(job):
                name, tile, in_tile, in_access = job
                vals = self._read_tile(name, tile)
                out[in_access] = 0 if vals is None else vals[in_tile]

            _each(get, list(self._tiles(sl)))
        return _without_axes(out, drop)

    def __setitem__(self, key, value):
        sl, value = self._window(key, value)
        if value is None:
            return

        def put(job):
            name, tile, in_tile, in_access = job
            part = value[in_access]
            if all(a.stop - a.start == b.stop - b.start for a, b in zip(in_tile, tile)):  # the whole tile
                self._write_tile(name, part.astype(self.dtype, copy=False))
                return
            vals = self._read_tile(name, tile)
            if vals is None:
                if not part.any():
                    return
                vals = np.zeros(tuple(s.stop - s.start for s in tile), self.dtype)
            vals[in_tile] = part
            self._write_tile(name, vals)

        _each(put, list(self._tiles(sl)))

    @property
    def stored_bytes(self) -> int:
        """Bytes of the tile files (what the array takes on disk, before the file system's rounding)."""
        return sum(e.stat().st_size for e in os.scandir(self.path))

    def remove(self) -> None:
        """Delete the folder (a scratch array's end)."""
        import shutil

        shutil.rmtree(self.path, ignore_errors=True)
