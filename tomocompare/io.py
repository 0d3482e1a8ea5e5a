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

from analysis import CalibrationError, InputError, Volume, split_dataset_path, validate_voxel_size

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

from ._run_dir import read_run_json  # noqa: E402  (run.json is read with the run directory: tomocompare._run_dir)
from ._writers import (VTI_ARRAYS, WRITE_FORMATS, hdf5_attributes, label_lut, volume_format,  # noqa: E402
                       write_volume, write_vti)

