"""Volumes in and out: TIFF stacks (ImageJ calibration), slice folders, HDF5, zarr; VTI export.

Readers register under a format name; an unknown format error lists the known
ones. Every reader returns a :class:`analysis.Volume` whose voxel size is in µm,
converted here from the file's unit. Every writer writes to a temporary name and
renames, so an interrupted write leaves nothing behind.

Calibration rules: an explicit ``voxel_size`` wins over the file's; a file
without calibration and no ``voxel_size`` is an error (never a silent 1 µm).
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import warnings
from pathlib import Path

import numpy as np

from analysis import CalibrationError, InputError, Volume, atomic_path, split_dataset_path, validate_voxel_size

__all__ = ["read_volume", "write_volume", "write_vti", "volume_format", "READ_FORMATS", "WRITE_FORMATS",
           "split_dataset_path", "hdf5_attributes", "label_lut", "VTI_ARRAYS", "read_run_json"]

_UNIT_TO_UM = {"um": 1.0, "µm": 1.0, "\\u00b5m": 1.0, "micron": 1.0, "microns": 1.0, "micrometer": 1.0,
               "micrometre": 1.0, "nm": 1e-3, "nanometer": 1e-3, "mm": 1e3, "millimeter": 1e3, "m": 1e6,
               "cm": 1e4, "μm": 1.0}


def _unit_factor(unit, source) -> float | None:
    if unit is None:
        return None
    key = str(unit).strip().lower()
    if key in ("", "pixel", "pixels", "px"):
        return None
    if key not in _UNIT_TO_UM:
        raise CalibrationError(f"unknown length unit {unit!r}; known: {sorted(_UNIT_TO_UM)}", file=source)
    return _UNIT_TO_UM[key]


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


# ------------------------------------------------------------------- readers
def _tiff_calibration(tf, source):
    """Voxel size (z, y, x) µm from ImageJ metadata and resolution tags, or None."""
    ij = tf.imagej_metadata or {}
    page = tf.pages[0]
    factor = _unit_factor(ij.get("unit"), source)
    try:
        xres = page.tags["XResolution"].value
        yres = page.tags["YResolution"].value
        px = xres[1] / xres[0] if xres[0] else None
        py = yres[1] / yres[0] if yres[0] else None
    except KeyError:
        px = py = None
    if factor is None:
        return None, ij
    pz = ij.get("spacing", px)
    if px is None or py is None or pz is None:
        return None, ij
    return (float(pz) * factor, float(py) * factor, float(px) * factor), ij


def _check_array(data, source):
    if data.ndim == 4 and data.shape[-1] in (3, 4):
        raise InputError(f"RGB/RGBA stack of shape {data.shape}: convert to one grayscale channel", file=source)
    if data.ndim == 2:
        raise InputError(f"a single 2D image of shape {data.shape}: expected a 3D stack (z, y, x)", file=source)
    if data.ndim != 3:
        raise InputError(f"expected a 3D stack (z, y, x), got shape {data.shape}", file=source)
    if data.dtype.kind not in "biuf":
        raise InputError(f"unsupported pixel type {data.dtype}", file=source)


def _physical_memory_bytes():
    """This machine's physical memory in bytes, or None where the OS does not say."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def _check_fits(shape, dtype, source, *, lazy_hint: bool = True) -> None:
    """Refuse, before allocating, an array that would not fit in this machine's memory."""
    try:
        n = 1
        for s in shape:
            n *= int(s)
        nbytes = n * np.dtype(dtype).itemsize
    except (TypeError, ValueError):
        raise InputError(f"unusable array shape {shape!r} or type {dtype!r}", file=source) from None
    mem = _physical_memory_bytes()
    if mem is not None and nbytes > mem:
        hint = ": read it out of core (segment --chunks, or an HDF5/zarr copy)" if lazy_hint else ""
        raise InputError(f"array of shape {tuple(int(s) for s in shape)} ({np.dtype(dtype)}) needs "
                         f"{nbytes / 2**30:.3g} GiB, more than this machine's {mem / 2**30:.3g} GiB{hint}",
                         file=source)


def _check_finite(data, source) -> None:
    """A float stack with NaN or inf is refused, naming the first such slice (scanned slab by slab)."""
    if data.dtype.kind != "f" or hasattr(data, "compute"):
        return
    step = max(1, (1 << 24) // max(1, data[0].size)) if data.shape[0] else 1
    for z0 in range(0, data.shape[0], step):
        bad = ~np.isfinite(data[z0:z0 + step])
        if bad.any():
            z, y, x = (int(v[0]) for v in np.nonzero(bad))
            value = data[z0 + z, y, x]
            raise InputError(f"value {value} at voxel (z, y, x) = ({z0 + z}, {y}, {x}) is not finite "
                             "(a float stack must hold finite grey values)", file=source, slice_=z0 + z)


def _finish(data, vs_file, voxel_size, source, meta) -> Volume:
    _check_finite(data, source)
    vs = validate_voxel_size(voxel_size if voxel_size is not None else vs_file, source=source)
    info = meta.pop("tomocompare", {}) if isinstance(meta.get("tomocompare"), dict) else {}
    kind = info.get("kind", "grayscale")
    origin = info.get("origin_um", (0.0, 0.0, 0.0))
    return Volume(data, vs, origin, kind if kind in Volume.KINDS else "grayscale", {"source": str(source), **meta})


@contextlib.contextmanager
def _quiet_tifffile():
    """tifffile logs its complaints about a corrupt file; the InputError that follows says it in one line."""
    logger = logging.getLogger("tifffile")
    level = logger.level
    logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        logger.setLevel(level)


def _read_tiff(path, key, voxel_size, lazy):
    import tifffile

    try:
        with _quiet_tifffile(), tifffile.TiffFile(path) as tf:
            vs, ij = _tiff_calibration(tf, path)
            if not tf.series:
                raise InputError("TIFF holds no image", file=path)
            series = tf.series[0]
            if series.keyframe.samplesperpixel > 1:
                raise InputError(f"RGB/multi-channel TIFF ({series.keyframe.samplesperpixel} samples per pixel):"
                                 " convert to one grayscale channel", file=path)
            data = None
            if lazy:
                from ._stream_io import lazy_tiff

                data = lazy_tiff(tf, series, path)
            if data is None:
                _check_fits(series.shape, series.dtype, path, lazy_hint=False)
                data = series.asarray()
    except InputError:
        raise
    except Exception as exc:  # tifffile raises many types for corrupt files
        raise InputError(f"cannot read TIFF ({type(exc).__name__}: {exc})", file=path) from None
    data = np.squeeze(data) if data.ndim > 3 else data
    _check_array(data, path)
    meta = {}
    if "Info" in ij:
        try:
            meta["tomocompare"] = json.loads(ij["Info"])
        except (TypeError, ValueError):
            pass
    origin = _imagej_origin_um(ij, vs if voxel_size is None else validate_voxel_size(voxel_size, source=path))
    if origin is not None and "origin_um" not in meta.get("tomocompare", {}):
        meta.setdefault("tomocompare", {})["origin_um"] = origin
    return _finish(data, vs, voxel_size, path, meta)


def _imagej_origin_um(ij: dict, vs):
    """Origin (z, y, x) µm from ImageJ's ``xorigin/yorigin/zorigin`` (pixels; ``x_um = (i − xorigin)·pw``)."""
    if vs is None or not any(k in ij for k in ("xorigin", "yorigin", "zorigin")):
        return None
    return [-float(ij.get(k, 0.0)) * v for k, v in zip(("zorigin", "yorigin", "xorigin"), vs)]


def _read_folder(path, key, voxel_size, lazy):
    import tifffile

    files = sorted(p for p in Path(path).iterdir() if p.suffix.lower() in (".tif", ".tiff"))
    if not files:
        raise InputError("folder holds no .tif/.tiff slices", file=path)
    slices, vs = [], None
    for i, f in enumerate(files):
        try:
            with _quiet_tifffile(), tifffile.TiffFile(f) as tf:
                if i == 0:
                    vs, _ = _tiff_calibration(tf, f)
                img = tf.asarray()
        except Exception as exc:
            raise InputError(f"cannot read slice ({type(exc).__name__}: {exc})", file=f, slice_=i) from None
        if img.ndim != 2:
            raise InputError(f"slice is not a 2D grayscale image (shape {img.shape})", file=f, slice_=i)
        if slices and img.shape != slices[0].shape:
            raise InputError(f"slice shape {img.shape} differs from the first slice's {slices[0].shape}",
                             file=f, slice_=i)
        if i == 0:
            _check_fits((len(files),) + img.shape, img.dtype, path, lazy_hint=False)
        slices.append(img)
    return _finish(np.stack(slices), vs, voxel_size, path, {})


def _attrs_calibration(attrs, source):
    for name in ("voxel_size_um", "element_size_um"):
        if name in attrs:
            return tuple(float(v) for v in np.broadcast_to(np.asarray(attrs[name], float), (3,)))
    return None


def _read_hdf5(path, key, voxel_size, lazy):
    import h5py

    try:
        h = h5py.File(path, "r")
    except OSError as exc:
        raise InputError(f"cannot read HDF5 ({exc})", file=path) from None
    try:
        if key is None:
            names = []
            h.visititems(lambda n, o: names.append(n) if isinstance(o, h5py.Dataset) and o.ndim >= 2 else None)
            if len(names) != 1:
                raise InputError(f"name the dataset as file.h5:/path; datasets: {names}", file=path)
            key = names[0]
        if key not in h:
            raise InputError(f"no dataset {key!r} (top level has {sorted(h.keys())})", file=path)
        if not isinstance(h[key], h5py.Dataset):
            inside = sorted(h[key].keys()) if isinstance(h[key], h5py.Group) else []
            raise InputError(f"{key!r} is a group, not a dataset (it holds {inside}): name the stack's dataset",
                             file=path)
        ds = h[key]
        if ds.dtype.kind not in "biuf" or ds.shape is None:
            raise InputError(f"dataset {key!r} holds {ds.dtype} values, not numbers of a grey-value stack",
                             file=path)
        source = f"{path}:{key}"
        vs = _attrs_calibration(ds.attrs, source)
        meta = {"tomocompare": {k: ds.attrs[k] for k in ("kind", "origin_um") if k in ds.attrs}}
        if isinstance(meta["tomocompare"].get("kind"), bytes):
            meta["tomocompare"]["kind"] = meta["tomocompare"]["kind"].decode()
        if "origin_um" in meta["tomocompare"]:
            meta["tomocompare"]["origin_um"] = _origin_attr(meta["tomocompare"]["origin_um"], source)
        if lazy:
            import dask.array as da

            data = da.from_array(ds, chunks=ds.chunks or "auto")
            meta["_h5file"] = h  # keep the file open for the lazy array
        else:
            _check_array(ds, source)  # shape and type first: a dataset is not read to be refused
            _check_fits(ds.shape, ds.dtype, source)
            data = ds[()]
            h.close()
        _check_array(data, source)
        return _finish(data, vs, voxel_size, source, meta)
    except BaseException:
        h.close()
        raise


def _zarr_arrays(group, prefix=""):
    """Paths of every array in a zarr group, nested ones as ``a/b``."""
    with warnings.catch_warnings():  # the output marker of analysis.atomic_path is no zarr node
        warnings.filterwarnings("ignore", message=".*not recognized as a component of a Zarr hierarchy.*")
        out = [f"{prefix}{k}" for k, _ in group.arrays()]
        groups = list(group.groups())
    for k, g in groups:
        out += _zarr_arrays(g, f"{prefix}{k}/")
    return out


def _origin_attr(value, source) -> list[float]:
    """An ``origin_um`` attribute: numbers (z, y, x), or the JSON string older files hold."""
    if isinstance(value, bytes):
        value = value.decode()
    if isinstance(value, str):
        try:
            value = json.loads(value)
        except ValueError:
            raise InputError(f"origin_um attribute {value!r} is not (z, y, x) numbers", file=source) from None
    origin = np.asarray(value, dtype=float).reshape(-1)
    if origin.size != 3 or not np.all(np.isfinite(origin)):
        raise InputError(f"origin_um attribute {value!r} is not three finite numbers (z, y, x)", file=source)
    return [float(v) for v in origin]


def _read_zarr(path, key, voxel_size, lazy):
    import zarr

    try:
        node = zarr.open(str(path), mode="r")
    except Exception as exc:
        raise InputError(f"cannot open zarr store ({type(exc).__name__}: {exc})", file=path) from None
    key = (key or "").strip("/") or None
    if key is not None:
        arrays = [] if hasattr(node, "shape") else _zarr_arrays(node)
        if key not in arrays:
            raise InputError(f"no array {key!r} in the zarr store; arrays: {arrays}", file=path)
        node = node[key]
    elif not hasattr(node, "shape"):
        arrays = _zarr_arrays(node)
        if len(arrays) != 1:
            raise InputError(f"name the array as store.zarr:/name; arrays: {arrays}", file=path)
        node = node[arrays[0]]
    _check_array(node, path)
    if not lazy:
        _check_fits(node.shape, node.dtype, path)
    attrs = dict(node.attrs)
    vs = _attrs_calibration(attrs, path)
    meta = {"tomocompare": {k: attrs[k] for k in ("kind", "origin_um") if k in attrs}}
    if lazy:
        import dask.array as da

        data = da.from_zarr(node)
    else:
        data = node[...]
    _check_array(data, path)
    return _finish(data, vs, voxel_size, path, meta)


READ_FORMATS = {"tiff": _read_tiff, "folder": _read_folder, "hdf5": _read_hdf5, "zarr": _read_zarr}


def read_volume(path, *, voxel_size=None, lazy: bool = False) -> Volume:
    """Read a calibrated volume.

    Parameters
    ----------
    path : str or Path
        ``stack.tif``, a folder of slice TIFFs, ``file.h5[:/dataset]`` or ``store.zarr[:/array]``.
    voxel_size : float or (z, y, x) tuple, optional
        Voxel size in µm; overrides the file's calibration. Required when the file has none.
    lazy : bool
        Return a dask array for HDF5 and zarr (out-of-core); TIFF and folders are read whole.

    Returns
    -------
    Volume
        Data in (z, y, x) order, voxel size in µm.

    Raises
    ------
    InputError
        Missing, corrupt, 2D or RGB input, unknown format.
    CalibrationError
        No calibration in the file and no ``voxel_size``, or a non-positive one.
    """
    file, key = split_dataset_path(path)
    if not file.exists():
        raise InputError("no such file or folder", file=file)
    fmt = volume_format(path)
    if fmt not in READ_FORMATS:
        raise InputError(f"cannot read format {fmt!r}; readable: {sorted(READ_FORMATS)}", file=file)
    return READ_FORMATS[fmt](file, key, voxel_size, lazy)


# ------------------------------------------------------------------- writers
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


def _write_tiff(volume, path, key, compression):
    import tifffile

    if not isinstance(volume.data, np.ndarray):
        from ._stream_io import write_tiff_slabs

        return write_tiff_slabs(volume, path, compression)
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


def _write_hdf5(volume, path, key, compression):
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


def _write_zarr(volume, path, key, compression):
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


def write_volume(volume: Volume, path, *, compression=None) -> Path:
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
    WRITE_FORMATS[fmt](volume, file, key, compression)
    return file


# ------------------------------------------------------------------- run metadata
def _run_key_error(file, key, value, what):
    return InputError(f"key {key!r} must be {what}, got {value!r}"[:300], file=file)


def _finite_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)


def read_run_json(run_dir) -> dict:
    """The ``run.json`` of a simulation run directory, checked; ``{}`` when the folder has none.

    The keys the measurements use are validated: ``wavelength_um`` (> 0), ``box_um`` (6 finite
    numbers, each upper bound above its lower), ``jam_frame`` and ``n_initial`` (integers >= 0),
    ``wall_axis`` (``x``, ``y`` or ``z``); each may be absent or null (null keys are dropped).

    Raises
    ------
    InputError
        Unreadable, not UTF-8, not JSON, not an object, or a key above with a bad value; one line
        naming the file (and the key).
    """
    file = Path(run_dir) / "run.json"
    if not file.exists():
        return {}
    try:
        text = file.read_bytes().decode("utf-8")
        meta = json.loads(text)
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", file=file) from None
    except UnicodeDecodeError as exc:
        raise InputError(f"not UTF-8 text (byte offset {exc.start})", file=file) from None
    except (ValueError, RecursionError) as exc:
        raise InputError(f"not valid JSON: {str(exc)[:200]}", file=file) from None
    if not isinstance(meta, dict):
        raise InputError(f"expected a JSON object, got {type(meta).__name__}", file=file)
    meta = {k: v for k, v in meta.items() if v is not None or k not in _RUN_KEYS}
    if "wavelength_um" in meta and not (_finite_number(meta["wavelength_um"]) and meta["wavelength_um"] > 0):
        raise _run_key_error(file, "wavelength_um", meta["wavelength_um"], "a length > 0 in µm")
    if "box_um" in meta:
        b = meta["box_um"]
        if not (isinstance(b, list) and len(b) == 6 and all(_finite_number(v) for v in b)
                and all(b[2 * a + 1] > b[2 * a] for a in range(3))):
            raise _run_key_error(file, "box_um", b, "[x0, x1, y0, y1, z0, z1] in µm with x1 > x0, ...")
    for key in ("jam_frame", "n_initial"):
        v = meta.get(key)
        if key in meta and not (isinstance(v, int) and not isinstance(v, bool) and v >= 0):
            raise _run_key_error(file, key, v, "an integer >= 0")
    if "wall_axis" in meta and meta["wall_axis"] not in ("x", "y", "z"):
        raise _run_key_error(file, "wall_axis", meta["wall_axis"], "'x', 'y' or 'z'")
    return meta


_RUN_KEYS = ("wavelength_um", "box_um", "jam_frame", "n_initial", "wall_axis")
