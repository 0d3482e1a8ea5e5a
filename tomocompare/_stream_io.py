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

import warnings

import numpy as np

from analysis import atomic_path

__all__ = ["iter_slabs", "slab_planes_for", "value_range", "write_slabs", "ome_zarr_attrs", "SLAB_BYTES"]

#: Size of one slab read or written (bytes of the stored type).
SLAB_BYTES = 32 * 2**20
#: Above this many bytes of pixel data a TIFF is written as BigTIFF.
_BIGTIFF_BYTES = 2**32 - 2**25


def slab_planes_for(shape, dtype, slab_bytes: int = SLAB_BYTES) -> int:
    """z-planes of a slab of about ``slab_bytes`` (at least 1)."""
    plane = int(shape[1]) * int(shape[2]) * np.dtype(dtype).itemsize
    return int(max(1, min(int(shape[0]), slab_bytes // max(1, plane))))


def iter_slabs(data, planes: int | None = None):
    """Yield ``(z0, numpy slab)`` over the z-axis of a sliceable 3-D array."""
    nz = int(data.shape[0])
    planes = planes or slab_planes_for(data.shape, data.dtype)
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
                for plane in np.asarray(slab, dtype=dtype):
                    yield plane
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
