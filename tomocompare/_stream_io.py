"""Volumes read and written slab by slab: the streaming half of :mod:`tomocompare.io`.

:func:`iter_slabs` reads any array that slices (numpy, :class:`tomocompare._diskarray.FileArray`,
zarr, h5py, dask) in z-slabs of bounded size; :func:`write_slabs` writes a volume slab by slab
into a TIFF (ImageJ hyperstack, page by page; BigTIFF beyond 4 GB), an HDF5 dataset or a zarr
store (chunked, OME-Zarr layout: a multiscale group whose level ``0`` is the array, so that
napari and Fiji's N5/Zarr readers open it), atomically (:func:`analysis.atomic_path`: nothing
half-written is ever seen under the target's name). Resident memory is one slab whatever the
volume's size.
"""

from __future__ import annotations

import json
import warnings

import numpy as np

from analysis import InputError, Volume, atomic_path, split_dataset_path

from . import _writers as _io

__all__ = ["iter_slabs", "slab_planes_for", "value_range", "write_slabs", "write_volume_slabs", "write_tiff_slabs",
           "lazy_tiff", "ome_zarr_attrs", "SLAB_BYTES"]

#: Size of one slab read or written (bytes of the stored type).
SLAB_BYTES = 32 * 2**20
#: Largest slab of an array kept in tiles (read one tile deep; a 2048² uint32 label volume: 1 GiB).
TILED_SLAB_BYTES = 2**30
#: Above this many bytes of pixel data a TIFF is written as BigTIFF.
_BIGTIFF_BYTES = 2**32 - 2**25


def slab_planes_for(shape, dtype, slab_bytes: int = SLAB_BYTES) -> int:
    """z-planes of a slab of about ``slab_bytes`` (at least 1)."""
    plane = int(shape[1]) * int(shape[2]) * np.dtype(dtype).itemsize
    return int(max(1, min(int(shape[0]), slab_bytes // max(1, plane))))


def iter_slabs(data, planes: int | None = None):
    """Yield ``(z0, numpy slab)`` over the z-axis of a sliceable 3-D array.

    By default (``planes`` not given) a slab is :data:`SLAB_BYTES`; an array kept in compressed tiles
    (:class:`tomocompare._diskarray.TileArray`, ``tile_edge``) is read a whole number of tiles deep (up to
    :data:`TILED_SLAB_BYTES`), so that each tile is decompressed once rather than once per slab.
    """
    nz = int(data.shape[0])
    if not planes:
        planes = slab_planes_for(data.shape, data.dtype)
        edge = int(getattr(data, "tile_edge", 0) or 0)
        plane = int(data.shape[1]) * int(data.shape[2]) * np.dtype(data.dtype).itemsize
        if edge and planes % edge and edge * plane <= TILED_SLAB_BYTES:
            planes = edge * max(1, planes // edge)
    for z0 in range(0, nz, planes):
        slab = data[z0:min(nz, z0 + planes)]
        yield z0, np.asarray(slab.compute() if hasattr(slab, "compute") else slab)


def value_range(data):
    """(min, max) of a sliceable array, slab by slab (numpy arrays directly)."""
    if isinstance(data, np.ndarray):
        return (data.min(), data.max()) if data.size else (0, 0)
    lo, hi = None, None
    for _, s in iter_slabs(data):
        if s.size:
            lo = s.min() if lo is None else min(lo, s.min())
            hi = s.max() if hi is None else max(hi, s.max())
    return (lo, hi) if lo is not None else (0, 0)


def ome_zarr_attrs(voxel_size_um, origin_um, name="volume") -> dict:
    """OME-NGFF 0.4 ``multiscales`` attributes of one level ``0`` in µm (z, y, x)."""
    return {"multiscales": [{"version": "0.4", "name": name,
                             "axes": [{"name": a, "type": "space", "unit": "micrometer"} for a in "zyx"],
                             "datasets": [{"path": "0", "coordinateTransformations": [
                                 {"type": "scale", "scale": [float(v) for v in voxel_size_um]},
                                 {"type": "translation", "translation": [float(v) for v in origin_um]}]}]}]}


def write_slabs(path, key, shape, dtype, slabs, *, attrs=None, tiff=None, chunks=None, compressors=None,
                hdf5_compression=None, ome=True):
    """Write a (nz, ny, nx) volume from an iterable of ``(z0, slab)`` to TIFF, HDF5 or zarr, atomically.

    Slabs come in increasing z (planes never given are 0). TIFF pages are written as they come
    (tifffile pulls them: one slab is resident); on an error nothing is left under ``path``.

    Parameters
    ----------
    path : Path
        The target file (``.tif``/``.tiff``, ``.h5``/``.hdf5``, ``.zarr``).
    key : str or None
        HDF5 dataset (default ``/volume``); for zarr, None (OME-Zarr group, the array at ``0``)
        or an array name (``store.zarr:/name``, plain zarr v3 array).
    shape, dtype :
        Of the stored volume.
    slabs : iterable of (int, ndarray)
    attrs : dict
        HDF5/zarr attributes of the array.
    tiff : dict
        For TIFF: ``resolution``, ``metadata`` (ImageJ), ``extratags``, ``compression``.
    chunks : tuple of 3 int, optional
        HDF5/zarr chunks (default (min(nz, 64), min(ny, 256), min(nx, 256))).
    """
    from pathlib import Path

    path = Path(path)
    shape = tuple(int(s) for s in shape)
    dtype = np.dtype(dtype)
    attrs = dict(attrs or {})
    chunks = chunks or (min(shape[0], 64), min(shape[1], 256), min(shape[2], 256))
    name = path.name.lower()
    if name.endswith((".tif", ".tiff")):
        import tifffile

        t = dict(tiff or {})

        def pages():
            nxt = 0
            for z0, slab in slabs:
                for _ in range(nxt, z0):
                    yield np.zeros(shape[1:], dtype)
                for plane in slab:  # converted plane by plane: a slab of the stored type stays the one copy
                    yield np.asarray(plane, dtype=dtype)
                nxt = z0 + len(slab)
            for _ in range(nxt, shape[0]):
                yield np.zeros(shape[1:], dtype)

        big = int(np.prod(shape)) * dtype.itemsize > _BIGTIFF_BYTES
        with atomic_path(path) as tmp, warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*nonconformant BigTIFF ImageJ.*")
            tifffile.imwrite(tmp, data=pages(), shape=shape, dtype=dtype, imagej=True, bigtiff=big,
                             resolution=t.get("resolution"), metadata=t.get("metadata", {}),
                             compression=t.get("compression"), extratags=t.get("extratags", ()))
        return path
    if name.endswith(".zarr"):
        import zarr

        with atomic_path(path, directory=True, kind="zarr") as tmp:
            if key is not None and path.is_dir():  # the store's other arrays stay (copied, then renamed back)
                import shutil

                shutil.copytree(path, tmp, dirs_exist_ok=True)
            if key is None and ome:
                group = zarr.open_group(str(tmp), mode="w", zarr_format=2)
                group.attrs.update(ome_zarr_attrs(attrs.get("voxel_size_um", (1, 1, 1)),
                                                  attrs.get("origin_um", (0, 0, 0))))
                target = group.create_array("0", shape=shape, dtype=dtype, chunks=chunks, fill_value=0,
                                            compressors=compressors, chunk_key_encoding={"name": "v2", "separator": "/"})
            else:
                target = zarr.create_array(store=str(tmp), name=key, shape=shape, dtype=dtype, chunks=chunks,
                                           fill_value=0, compressors=compressors, overwrite=True)
            for z0, slab in slabs:
                target[z0:z0 + len(slab)] = slab
            target.attrs.update(attrs)
        return path
    import h5py

    with atomic_path(path, keep=True) as tmp:  # keep the other datasets of an existing file
        with h5py.File(tmp, "a") as h:
            key = key or "/volume"
            if key in h:
                del h[key]
            target = h.create_dataset(key, shape=shape, dtype=dtype, chunks=chunks, fillvalue=0,
                                      compression=hdf5_compression)
            for z0, slab in slabs:
                target[z0:z0 + len(slab)] = slab
            target.attrs.update(attrs)
    return path


def write_tiff_slabs(volume, path, compression, *, max_value=None):
    """A lazy or on-disk volume written page by page (:func:`write_volume_slabs`).

    Labels and integers wider than 16 bits need their largest value (the TIFF type and display range): a
    pass over the volume finds it, unless ``max_value`` gives it; then every slab is checked to lie in
    0..``max_value`` as it is written.
    """
    data = volume.data
    dtype = np.dtype(data.dtype)
    hi = None
    slabs = iter_slabs(data)
    if dtype.kind in "iu" and dtype not in (np.uint8, np.uint16) or volume.kind == "labels":
        if max_value is not None:
            hi = max_value
            slabs = _within(slabs, max_value, path)
        else:
            lo, hi = value_range(data)
            if lo < 0 and dtype.kind == "i" and max(-int(lo), int(hi)) >= 2**24:
                raise InputError(f"cannot store {dtype} values down to {lo} in an ImageJ TIFF; use HDF5 or zarr")
    if volume.kind == "binary":
        slabs = ((z0, _io._binary_255(s)) for z0, s in slabs)
    write_volume_slabs(path, volume.shape, np.uint8 if volume.kind == "binary" else dtype, slabs,
                       voxel_size_um=volume.voxel_size_um, kind=volume.kind, origin_um=volume.origin_um,
                       max_value=hi, compression=compression)


def _within(slabs, max_value, path):
    """The slabs, each checked to hold values in 0..``max_value`` (the stated range of what is written)."""
    for z0, slab in slabs:
        if slab.size and (slab.min() < 0 or slab.max() > max_value):
            raise InputError(f"slices {z0}–{z0 + len(slab) - 1}: values outside the stated range 0..{max_value}",
                             file=path)
        yield z0, slab


def _tiff_dtype(dtype, max_value):
    """ImageJ's type for values of ``dtype`` up to ``max_value`` (uint8, uint16, float32)."""
    dtype = np.dtype(dtype)
    if dtype == np.bool_:
        return np.dtype(np.uint8)
    if dtype in (np.uint8, np.uint16, np.float32):
        return dtype
    if dtype.kind in "iu" and max_value is not None and 0 <= max_value <= 65535:
        return np.dtype(np.uint16)
    if dtype.kind == "f" or (dtype.kind in "iu" and max_value is not None and abs(max_value) < 2**24):
        return np.dtype(np.float32)
    raise InputError(f"cannot store {dtype} values up to {max_value} in an ImageJ TIFF; use HDF5 or zarr")


def write_volume_slabs(path, shape, dtype, slabs, *, voxel_size_um, kind: str, origin_um=(0.0, 0.0, 0.0),
                       max_value=None, meta=None, compression=None):
    """Write a volume given as z-slabs, with the attributes of :func:`write_volume`; one slab resident.

    Parameters
    ----------
    path : str or Path
        ``*.tif`` (ImageJ hyperstack, BigTIFF beyond 4 GB, pages written as they come),
        ``file.h5[:/dataset]`` (chunked) or ``store.zarr`` (OME-Zarr: a multiscale group, the array at
        ``0``; ``store.zarr:/name``: a zarr array at that name).
    shape, dtype :
        Of the volume (TIFF converts to ImageJ's types: wider labels to float32, exact below 2**24).
    slabs : iterable of (z0, ndarray)
        In increasing z; planes never given are 0.
    kind : str
        ``Volume.kind`` (binary slabs must hold ImageJ's 0/255 already).
    max_value : number, optional
        Largest value (labels: the TIFF display range; integer types wider than 16 bits: the TIFF type).
    meta : dict, optional
        HDF5: stored as the JSON attribute ``meta``.
    """
    file, key = split_dataset_path(path)
    fmt = _io.volume_format(file)
    vs = tuple(float(v) for v in voxel_size_um)
    if fmt == "tiff":
        out = _tiff_dtype(dtype, max_value)
        probe = np.full((1, 1, 1), max_value if max_value is not None else 0, out)
        info = Volume(probe, vs, origin_um, kind)
        extratags = [(320, "H", 768, (_io.label_lut().astype(np.uint16) * 257).ravel(), True)] if kind == "labels" else []
        return write_slabs(file, None, shape, out, slabs, tiff={
            "resolution": (1.0 / vs[2], 1.0 / vs[1]), "metadata": _io._imagej_metadata(info, probe),
            "compression": compression, "extratags": extratags})
    if fmt == "hdf5":
        attrs = _io.hdf5_attributes(vs, kind, origin_um)
        if meta is not None:
            attrs["meta"] = json.dumps(meta)
        return write_slabs(file, key or "/volume", shape, dtype, slabs, attrs=attrs,
                           hdf5_compression="gzip" if compression else None)
    if fmt == "zarr":
        attrs = {"voxel_size_um": list(vs), "kind": kind, "origin_um": [float(v) for v in origin_um]}
        return write_slabs(file, (key or "").strip("/") or None, shape, dtype, slabs, attrs=attrs,
                           compressors=_io._zarr_compressors(compression, file))
    raise InputError(f"cannot write format {fmt!r} slab by slab; writable: tiff, hdf5, zarr", file=file)


def lazy_tiff(tf, series, path):
    """A TIFF series read page by page: uncompressed contiguous data as a
    :class:`tomocompare._diskarray.FileArray` (mapped one access at a time), else tifffile's zarr
    interface; None when the series is not 3-D."""
    shape = tuple(int(s) for s in series.shape if s != 1) if len(series.shape) > 3 else tuple(series.shape)
    if len(shape) != 3:
        return None
    offset = series.dataoffset
    if offset is not None:
        from ._diskarray import FileArray

        return FileArray(path, shape, series.dtype, offset=offset)
    import tifffile
    import zarr

    keep = tifffile.TiffFile(path)  # stays open with the store (``tf`` closes when the reader returns)
    arr = zarr.open(keep.series[0].aszarr(), mode="r")
    if arr.ndim != 3:
        keep.close()
        return None
    return arr
