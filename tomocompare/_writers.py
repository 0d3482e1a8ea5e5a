"""Volumes out: TIFF stacks with ImageJ calibration (and LUTs), HDF5, zarr (OME-Zarr layout) and VTI export.

Every writer writes to a temporary name and renames, so an interrupted write leaves nothing behind;
:func:`write_volume` is reached through :mod:`tomocompare.io` (readers and writers in one place for users).
Streaming (slab by slab) writers: :mod:`tomocompare._stream_io`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from analysis import InputError, Volume, atomic_path, split_dataset_path

__all__ = ["write_volume", "write_vti", "volume_format", "WRITE_FORMATS", "hdf5_attributes", "label_lut", "VTI_ARRAYS",
           "ZARR_COMPRESSORS"]


def volume_format(path) -> str:
    """Format name of a volume path: ``tiff``, ``folder``, ``hdf5``, ``zarr`` or ``vti``."""
    file, _ = split_dataset_path(path)
    name = file.name.lower()
    if name.endswith(".zarr"):
        return "zarr"
    if name.endswith((".tif", ".tiff")):
        return "tiff"
    if name.endswith((".h5", ".hdf5")):
        return "hdf5"
    if name.endswith(".vti"):
        return "vti"
    if file.is_dir():
        return "folder"
    known = ["*.tif/*.tiff", "folder of *.tif slices", "*.h5[:/dataset]", "*.zarr", "*.vti (write only)"]
    raise InputError(f"unknown volume format; known: {known}", file=file)



def _imagej_dtype(data):
    """ImageJ holds 8-bit, 16-bit and 32-bit float: map other dtypes without loss where possible."""
    if data.dtype == np.bool_:
        return data.astype(np.uint8)
    if data.dtype in (np.uint8, np.uint16, np.float32):
        return data
    if data.dtype.kind in "iu" and data.size and data.min() >= 0 and data.max() <= 65535:
        return data.astype(np.uint16)
    if data.dtype.kind in "iu" and (not data.size or np.abs(data).max() < 2**24):
        return data.astype(np.float32)  # exact for |value| < 2**24 (label ids)
    if data.dtype.kind == "f":
        return data.astype(np.float32)
    raise InputError(f"cannot store {data.dtype} values up to {data.max()} in an ImageJ TIFF; use HDF5 or zarr")


def _info(volume) -> dict:
    return {"kind": volume.kind, "origin_um": list(volume.origin_um)}


def label_lut(n: int = 256) -> np.ndarray:
    """A glasbey-like lookup table for label images: 0 black, neighbours in very different colours.

    Hues step by the golden angle, with lightness and saturation cycling on three levels, so that
    consecutive labels never look alike (deterministic, no colour repeats within 256 entries).

    Returns
    -------
    ndarray of uint8, shape (3, n)
        Red, green, blue rows, as ImageJ's LUT (``tifffile`` metadata ``LUTs``) holds them.
    """
    import colorsys

    lut = np.zeros((3, n), np.uint8)
    for i in range(1, n):
        h = (i * 0.618033988749895) % 1.0
        v = (1.0, 0.75, 0.55)[i % 3]
        sat = (0.95, 0.6, 0.8)[(i // 3) % 3]
        lut[:, i] = np.round(np.array(colorsys.hsv_to_rgb(h, sat, v)) * 255).astype(np.uint8)
    return lut


def _imagej_metadata(volume, data) -> dict:
    """ImageJ's description keys: calibration in µm, the origin (ImageJ's pixels), our Info, LUT."""
    vz, vy, vx = volume.voxel_size_um
    oz, oy, ox = volume.origin_um
    meta = {"spacing": vz, "unit": "micron", "axes": "ZYX"}
    # ImageJ: x_um = (i − xorigin)·pixelWidth for the corner of pixel i, so xorigin = −x0/pixelWidth
    for key, o, v in (("xorigin", ox, vx), ("yorigin", oy, vy), ("zorigin", oz, vz)):
        if o != 0:
            meta[key] = -o / v
    meta["Info"] = json.dumps(_info(volume))
    if volume.kind == "labels":
        meta["LUTs"] = [label_lut()]
        # one LUT entry per label up to 255; beyond, ImageJ spreads the LUT over the range
        meta["min"], meta["max"] = 0.0, float(max(255, data.max() if data.size else 0))
    elif volume.kind == "binary":
        meta["min"], meta["max"] = 0.0, 255.0
    return meta


def _write_tiff(volume, path, key, compression, max_value=None):
    import tifffile

    if not isinstance(volume.data, np.ndarray):
        from ._stream_io import write_tiff_slabs

        return write_tiff_slabs(volume, path, compression, max_value=max_value)
    data = _imagej_dtype(np.asarray(volume.data))
    if volume.kind == "binary":
        data = _binary_255(data)
    vz, vy, vx = volume.voxel_size_um
    extratags = []
    if volume.kind == "labels":
        # ImageJ shows a single-channel stack in the LUT of the TIFF ColorMap tag (256 × 3 16-bit entries,
        # the high byte used), for 16-bit images too; the IJMetadata LUT is for composites
        extratags.append((320, "H", 768, (label_lut().astype(np.uint16) * 257).ravel(), True))
    with atomic_path(path) as tmp:
        tifffile.imwrite(tmp, data, imagej=True, resolution=(1.0 / vx, 1.0 / vy),
                         metadata=_imagej_metadata(volume, data), compression=compression, extratags=extratags)


def _binary_255(data):
    """A mask as ImageJ's binary image: uint8, 0 and 255 (any non-zero voxel is solid; dask stays lazy)."""
    if not isinstance(data, np.ndarray) and not hasattr(data, "compute"):  # a file array: lazily, by slabs
        import dask.array as da

        from ._stream_io import slab_planes_for

        data = da.from_array(data, chunks=(slab_planes_for(data.shape, data.dtype),) + tuple(data.shape[1:]))
    if hasattr(data, "compute"):
        return (data != 0).astype(np.uint8) * np.uint8(255)
    return np.where(np.asarray(data) != 0, np.uint8(255), np.uint8(0))


def hdf5_attributes(voxel_size_um, kind: str, origin_um) -> dict:
    """Attributes of a volume dataset in HDF5: numbers (z, y, x) in µm, the kind, the unit.

    ``element_size_um`` is the name Fiji's HDF5 plugins read the voxel size from.
    """
    vs = np.asarray(voxel_size_um, dtype=np.float64)
    return {"voxel_size_um": vs, "element_size_um": vs, "kind": kind,
            "origin_um": np.asarray(origin_um, dtype=np.float64), "unit": "µm"}


def _write_hdf5(volume, path, key, compression, max_value=None):  # max_value: only TIFF needs it
    import h5py

    key = key or "/volume"
    with atomic_path(path, keep=True) as tmp:  # keep the other datasets of an existing file
        with h5py.File(tmp, "a") as h:
            if key in h:
                del h[key]
            data = volume.data
            chunks = tuple(min(s, 64) for s in data.shape) if all(data.shape) else None
            ds = h.create_dataset(key, shape=data.shape, dtype=data.dtype, chunks=chunks,
                                  compression="gzip" if compression else None)
            _store_blocks(_binary_255(data) if volume.kind == "binary" else data, ds)
            ds.attrs.update(hdf5_attributes(volume.voxel_size_um, volume.kind, volume.origin_um))


def _store_blocks(data, target):
    """Copy ``data`` (numpy, dask or any sliceable array) into ``target`` slab by slab along z (bounded memory)."""
    if not isinstance(data, np.ndarray) and not hasattr(data, "compute"):
        from ._stream_io import iter_slabs

        for z0, slab in iter_slabs(data):
            target[z0:z0 + len(slab)] = slab
    elif hasattr(data, "compute"):
        import dask.array as da

        da.store(data, target, lock=True)
    else:
        target[...] = data


#: ``compression`` values of the zarr writer → codec (zarr v3 ``compressors``).
ZARR_COMPRESSORS = ("zstd", "gzip", "zlib", "blosc")


def _zarr_compressors(compression, path):
    """The zarr codecs for ``compression``: None/False → uncompressed (as TIFF and HDF5), True → gzip."""
    from zarr import codecs

    if compression is None or compression is False:
        return None
    name = "gzip" if compression is True else str(compression).strip().lower()
    if name not in ZARR_COMPRESSORS:
        raise InputError(f"unknown zarr compression {compression!r}; known: {list(ZARR_COMPRESSORS)} or True",
                         file=path)
    if name == "zstd":
        return codecs.ZstdCodec()
    if name == "blosc":
        return codecs.BloscCodec()
    return codecs.GzipCodec()


def _write_zarr(volume, path, key, compression, max_value=None):  # max_value: only TIFF needs it
    """Write a zarr store: OME-Zarr (a multiscale group, the array at ``0``:
    :func:`tomocompare._stream_io.write_slabs`), or the array at ``key`` (``store.zarr:/name``) beside the
    store's other arrays (an existing store is copied, then the array replaced, then renamed back)."""
    import shutil

    import zarr

    key = (key or "").strip("/") or None
    compressors = _zarr_compressors(compression, path)
    if key is None:
        from ._stream_io import iter_slabs, write_volume_slabs

        return write_volume_slabs(path, volume.shape, volume.data.dtype, iter_slabs(volume.data),
                                  voxel_size_um=volume.voxel_size_um, kind=volume.kind, origin_um=volume.origin_um,
                                  compression=compression)
    with atomic_path(path, directory=True, kind="zarr") as tmp:
        if key is not None and Path(path).is_dir():
            shutil.copytree(path, tmp, dirs_exist_ok=True)
        data = volume.data
        chunks = tuple(min(s, 128) for s in data.shape)
        arr = zarr.create_array(store=str(tmp), name=key, shape=data.shape, dtype=data.dtype, chunks=chunks,
                                compressors=compressors, overwrite=True)
        _store_blocks(data, arr)
        arr.attrs.update({"voxel_size_um": list(volume.voxel_size_um), "kind": volume.kind,
                          "origin_um": list(volume.origin_um)})


#: Point-data array name and unit of each volume kind in ``.vti`` files.
VTI_ARRAYS = {"grayscale": ("grey_value", "raw grey value"), "binary": ("solid", "0/255 mask"),
              "fraction": ("solid_fraction", "1"), "labels": ("label", "particle id")}


def write_vti(volume: Volume, path) -> Path:
    """Export a volume as VTK ImageData (``.vti``) for ParaView: one value per voxel centre (point data).

    The points sit at the voxel centres (origin = the first voxel's centre, spacing = voxel size, µm),
    so ParaView's *Contour* and *Slice* work on the array directly. The array is named after the
    kind (:data:`VTI_ARRAYS`: ``grey_value``, ``solid``, ``solid_fraction`` or ``label``); field data
    ``length_unit`` ("um": VTK strings are ASCII), ``<array>_unit`` and ``kind`` say what the numbers are.
    """
    import pyvista as pv

    data = np.asarray(volume.data)
    if volume.kind == "binary":
        data = _binary_255(data)
    nz, ny, nx = data.shape
    vz, vy, vx = volume.voxel_size_um
    oz, oy, ox = volume.origin_um
    grid = pv.ImageData(dimensions=(nx, ny, nz), spacing=(vx, vy, vz),
                        origin=(ox + 0.5 * vx, oy + 0.5 * vy, oz + 0.5 * vz))
    name, unit = VTI_ARRAYS[volume.kind]
    grid.point_data[name] = data.ravel(order="C")  # x fastest, as VTK expects
    grid.field_data["length_unit"] = np.array(["um"])  # VTK strings are ASCII
    grid.field_data[f"{name}_unit"] = np.array([unit])
    grid.field_data["kind"] = np.array([volume.kind])
    path = Path(path)
    with atomic_path(path) as tmp:
        grid.save(str(tmp))
    return path


WRITE_FORMATS = {"tiff": _write_tiff, "hdf5": _write_hdf5, "zarr": _write_zarr}


def write_volume(volume: Volume, path, *, compression=None, max_value=None) -> Path:
    """Write a calibrated volume; the format follows the file name.

    Parameters
    ----------
    volume : Volume
    path : str or Path
        ``*.tif`` (ImageJ hyperstack, voxel size and unit ``micron`` so Fiji shows µm, the
        origin as ImageJ's ``xorigin/yorigin/zorigin``, a glasbey-like LUT on labels;
        8/16-bit and 32-bit float; wider integer labels are stored as float32, exact
        below 2**24), ``file.h5[:/dataset]`` (:func:`hdf5_attributes`: numeric ``voxel_size_um``,
        ``element_size_um``, ``origin_um``, ``kind``, ``unit``), ``store.zarr[:/name]`` (the same
        attributes; with a name the array is stored at that path of the store, beside its other arrays)
        or ``*.vti`` (:func:`write_vti`). Binary masks are written as ImageJ's 0/255 (TIFF, HDF5, VTI).
    compression : str, optional
        TIFF compression (e.g. ``"zlib"``), any true value for gzip in HDF5, and for zarr one of
        :data:`ZARR_COMPRESSORS` (``True``: gzip). ``None``: uncompressed in every format.
    max_value : int, optional
        The volume's largest value when the caller knows it (a label volume: its number of labels). An
        on-disk volume written to TIFF then needs no pass to find its type and display range; every slab is
        checked against it as it is written (a larger value is an error, nothing is left written).

    Returns
    -------
    Path
    """
    file, key = split_dataset_path(path)
    fmt = "vti" if file.suffix.lower() == ".vti" else volume_format(file) if file.suffix else "folder"
    if fmt == "vti":
        return write_vti(volume, file)
    if fmt not in WRITE_FORMATS:
        raise InputError(f"cannot write format {fmt!r}; writable: {sorted(WRITE_FORMATS) + ['vti']}", file=file)
    WRITE_FORMATS[fmt](volume, file, key, compression, max_value=max_value)
    return file
