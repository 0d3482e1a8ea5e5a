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
from pathlib import Path

import numpy as np

from analysis import CalibrationError, InputError, Volume, atomic_path, split_dataset_path, validate_voxel_size

__all__ = ["read_volume", "write_volume", "write_vti", "volume_format", "READ_FORMATS", "WRITE_FORMATS",
           "split_dataset_path", "read_run_json"]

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
    return _finish(data, vs, voxel_size, path, meta)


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
        meta = {"tomocompare": {k: (json.loads(ds.attrs[k]) if k == "origin_um" else ds.attrs[k])
                                for k in ("kind", "origin_um") if k in ds.attrs}}
        if isinstance(meta["tomocompare"].get("kind"), bytes):
            meta["tomocompare"]["kind"] = meta["tomocompare"]["kind"].decode()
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


def _read_zarr(path, key, voxel_size, lazy):
    import zarr

    try:
        node = zarr.open(str(path), mode="r")
    except Exception as exc:
        raise InputError(f"cannot open zarr store ({type(exc).__name__}: {exc})", file=path) from None
    if key is not None:
        if not hasattr(node, "arrays"):
            raise InputError(f"the store is one array: no {key!r} inside it (read it without ':{key}')", file=path)
        try:
            node = node[key.strip("/")]
        except (KeyError, ValueError):
            raise InputError(f"no array {key!r}; arrays: {[k for k, _ in node.arrays()]}", file=path) from None
        if not hasattr(node, "shape"):
            raise InputError(f"{key!r} is a group, not an array: name the stack's array", file=path)
    elif not hasattr(node, "shape"):
        arrays = [k for k, _ in node.arrays()]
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


def _write_tiff(volume, path, key, compression):
    import tifffile

    data = _imagej_dtype(np.asarray(volume.data))
    vz, vy, vx = volume.voxel_size_um
    with atomic_path(path) as tmp:
        tifffile.imwrite(tmp, data, imagej=True, resolution=(1.0 / vx, 1.0 / vy),
                         metadata={"spacing": vz, "unit": "micron", "axes": "ZYX", "Info": json.dumps(_info(volume))},
                         compression=compression)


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
            _store_blocks(data, ds)
            ds.attrs["voxel_size_um"] = np.asarray(volume.voxel_size_um)
            ds.attrs["element_size_um"] = np.asarray(volume.voxel_size_um)
            ds.attrs["kind"] = volume.kind
            ds.attrs["origin_um"] = json.dumps(list(volume.origin_um))


def _store_blocks(data, target):
    """Copy ``data`` (numpy or dask) into ``target`` slab by slab along z (bounded memory for dask)."""
    if hasattr(data, "compute"):
        import dask.array as da

        da.store(data, target, lock=True)
    else:
        target[...] = data


def _write_zarr(volume, path, key, compression):
    import zarr

    with atomic_path(path, directory=True, kind="zarr") as tmp:
        data = volume.data
        chunks = tuple(min(s, 128) for s in data.shape)
        arr = zarr.create_array(store=str(tmp), shape=data.shape, dtype=data.dtype, chunks=chunks, overwrite=True)
        _store_blocks(data, arr)
        arr.attrs.update({"voxel_size_um": list(volume.voxel_size_um), "kind": volume.kind,
                          "origin_um": list(volume.origin_um)})


def write_vti(volume: Volume, path) -> Path:
    """Export a volume as VTK ImageData (``.vti``) for ParaView, cell data named ``values``, µm."""
    import pyvista as pv

    data = np.asarray(volume.data)
    nz, ny, nx = data.shape
    vz, vy, vx = volume.voxel_size_um
    oz, oy, ox = volume.origin_um
    grid = pv.ImageData(dimensions=(nx + 1, ny + 1, nz + 1), spacing=(vx, vy, vz), origin=(ox, oy, oz))
    grid.cell_data["values"] = data.ravel(order="C")  # x fastest, as VTK expects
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
        ``*.tif`` (ImageJ hyperstack, voxel size and unit ``micron`` so Fiji shows µm;
        8/16-bit and 32-bit float; wider integer labels are stored as float32, exact
        below 2**24), ``file.h5[:/dataset]`` (attributes ``voxel_size_um``,
        ``element_size_um``, ``kind``, ``origin_um``), ``store.zarr`` (same attributes) or ``*.vti``.
    compression : str, optional
        TIFF compression (e.g. ``"zlib"``) or any true value for gzip in HDF5.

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
