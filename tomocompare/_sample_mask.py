"""The sample's own boundary in a stack: a mask file, the field of view of a cylindrical reconstruction, an ROI.

Densities are fractions of the sample's volume, never of the box: :func:`sample_mask` turns what the
user gives into one boolean mask (the voxels that are sample), the logical AND of

* ``mask``: a stack in any format :func:`tomocompare.io.read_volume` reads (or a Volume / array) of
  the same shape; non-zero voxels are sample;
* ``fov="auto"``: the field of view of a reconstruction about the z axis (:func:`fov_cylinder`);
* ``roi_um = (x0, x1, y0, y1, z0, z1)``: the voxels whose centres lie in that box (µm).

Field of view (:func:`fov_cylinder`)
------------------------------------
Outside the reconstructed cylinder a stack is constant (zero, or a fill value). On up to 32 evenly
spaced z slices, a column (y, x) is *outside* when it holds one value on every slice and that value
is the one of the constant corner columns (the most common among them). The cylinder's axis is the
centroid of the other columns and its radius ``R = √(A/π)`` from their area ``A``; the mask keeps
``r ≤ R − margin`` (default 1.5 voxels, which leaves out the reconstruction's blurred rim). Without a
constant corner the whole slice is reconstructed: no mask (and a note says so).

Ring artefacts and cupping (:func:`radial_flatten`)
---------------------------------------------------
Both are functions of the distance ``r`` to the rotation axis. In rings one voxel wide about the
axis (the field of view's centre, else the centre of the x–y extent), the background of a ring is
the mode of the grey values of its sample voxels on up to 64 evenly spaced z slices (histogram of
about 256 bins, at least one grey level wide, smoothed by a Gaussian of 2 bins, peak refined by a
parabola): the matrix, wherever it is the most common phase of the ring, as between a lamellar
sample's walls (a median would be pulled up by the solid's share of the ring under noise). Each
ring is shifted by its background minus a target level (the matrix grey value when known, else
the median of the ring backgrounds), so the background is flat before the threshold or the
partial-volume estimate.

Default (:func:`default_flatten`): a grayscale stack whose cylindrical field of view was found
(``fov="auto"`` and a disk detected) is flattened unless ``flatten="none"``: the field of view says
the stack is a reconstruction about that axis, and cupping then darkens its centre against its rim by
a good part of the contrast (0.05 of the range on ``benchmarks/bench_walls.py``'s stacks: 13 of 255
grey levels, about 8 % of the matrix–solid contrast), so one global threshold, or one pair of grey
levels, cuts the centre and the rim at different solid fractions. Measured on those stacks (80³ and
112³, four seeds, four normals): the partial-volume density without flattening misses the exact
table by up to −0.063 at 80³ (the matrix level, measured far from the walls, is the rim's), with it
−0.029…+0.015; voxel counts at the default threshold: the walls' peak density within −0.010…+0.022
of the table without, −0.011…+0.014 with (112³). Without a field of view (a stack cut inside the
reconstruction, or a mask) the axis is not known and nothing is flattened unless asked. Cost: a
float32 copy of the stack (4 B a voxel).

One way for every command (:func:`prepare_stack`): ``profile`` and ``report`` cut a stack to its sample
and flatten it by the same call; :func:`particles_in_sample` keeps the particles segmented from it
whose centre lies in the sample.

Memory: the mask is one byte a voxel; the field-of-view test reads the sampled slices only;
flattening returns a float32 copy of the stack.
"""

from __future__ import annotations

import numpy as np

from analysis import InputError, ParticleTable, Volume

__all__ = ["sample_mask", "fov_cylinder", "fov_not_given_note", "radial_flatten", "prepare_stack",
           "default_flatten", "particles_in_sample", "check_sample_options", "FOV_MODES", "FLATTEN_MODES"]

#: What ``fov`` accepts.
FOV_MODES = ("auto", "none")
#: What ``flatten`` accepts (None: the default of :func:`default_flatten`; ``none``: never).
FLATTEN_MODES = ("radial", "none")


def prepare_stack(volume: Volume, *, mask=None, fov=None, roi_um=None, flatten=None,
                  grey_levels=None) -> tuple[Volume, np.ndarray | None, dict]:
    """The stack as every command measures it within its sample: the sample mask, then (``flatten``) rings
    and cupping removed within it.

    ``profile`` and ``report`` (its density and its segmentation) both call this, so a stack is cut
    and flattened one way.

    Parameters
    ----------
    volume : Volume
    mask, fov, roi_um
        As :func:`sample_mask`.
    flatten : {"radial", "none"} or None
        ``radial``: :func:`radial_flatten` within the sample mask, about the field of view's centre
        when one was found (grayscale stacks); ``none``: never; None: :func:`default_flatten`
        (radial when a cylindrical field of view was found).
    grey_levels : (background, solid), optional
        The flattening's target is then the background grey value.

    Returns
    -------
    volume : Volume
        ``volume`` itself, or its flattened float32 copy.
    mask : ndarray of bool (nz, ny, nx) or None
        :func:`sample_mask`'s.
    info : dict
        :func:`sample_mask`'s, with ``flatten``: ``"radial"`` when the stack was flattened, else None.

    Raises
    ------
    InputError
        An unknown ``flatten``, and what :func:`sample_mask` and :func:`radial_flatten` raise.
    """
    check_sample_options(flatten=flatten)
    smask, info = sample_mask(volume, mask=mask, fov=fov, roi_um=roi_um)
    flatten = default_flatten(flatten, volume, info)
    info["flatten"] = flatten
    if flatten == "radial":
        centre = (info.get("fov") or {}).get("centre_xy_um")
        volume = radial_flatten(volume, mask=smask, centre_xy_um=centre,
                                target=None if grey_levels is None else float(grey_levels[0]))
    return volume, smask, info


def default_flatten(flatten, volume: Volume, info: dict) -> str | None:
    """``"radial"`` or None: whether :func:`prepare_stack` flattens the stack (module notes, "Default").

    Parameters
    ----------
    flatten : {"radial", "none"} or None
        As given by the user; None asks for the default.
    volume : Volume
    info : dict
        :func:`sample_mask`'s (its ``fov``).

    Returns
    -------
    str or None
        ``"radial"`` when asked, or by default for a grayscale stack whose cylindrical field of view
        was found; None otherwise (``"none"``, another kind of stack, no field of view).
    """
    if flatten is None:
        fov = info.get("fov") or {}
        found = fov.get("radius_um") is not None and fov.get("reason") is None
        return "radial" if found and volume.kind == "grayscale" else None
    return "radial" if flatten == "radial" else None


def fov_cylinder(volume: Volume, *, margin_voxels: float = 1.5, max_slices: int = 32) -> dict:
    """The cylindrical field of view of a reconstruction about z (criterion in the module notes).

    Parameters
    ----------
    volume : Volume
    margin_voxels : float
        Kept off the detected edge, voxels (of the smaller x–y voxel size).
    max_slices : int
        z slices read for the test.

    Returns
    -------
    dict
        ``mask_yx`` (ny, nx) bool or None, ``centre_xy_um`` (x, y), ``radius_um``, ``outside_value``,
        ``reason`` (None, or why there is no field-of-view mask).
    """
    data = volume.data
    nz, ny, nx = data.shape
    idx = np.unique(np.linspace(0, nz - 1, min(nz, max_slices)).round().astype(int))
    stack = np.stack([np.asarray(data[int(i)]) for i in idx])
    lo, hi = stack.min(axis=0), stack.max(axis=0)
    const = lo == hi
    corners = [(0, 0), (0, nx - 1), (ny - 1, 0), (ny - 1, nx - 1)]
    values = [lo[c] for c in corners if const[c]]
    none = dict(mask_yx=None, centre_xy_um=None, radius_um=None, outside_value=None)
    if not values:
        return {**none, "reason": "no constant corner columns: the whole slice is reconstructed (no field-of-view mask)"}
    vals, counts = np.unique(np.asarray(values), return_counts=True)
    outside_value = vals[int(np.argmax(counts))]
    outside = const & (lo == outside_value)
    inside = ~outside
    if not inside.any():
        raise InputError(f"the stack is constant ({outside_value!r}) on every sampled slice: no field of view",
                         file=volume.meta.get("source"))
    vz, vy, vx = volume.voxel_size_um
    yy, xx = np.nonzero(inside)
    cy, cx = (float(yy.mean()) + 0.5) * vy, (float(xx.mean()) + 0.5) * vx
    radius = float(np.sqrt(inside.sum() * vy * vx / np.pi))
    y = (np.arange(ny) + 0.5) * vy - cy
    x = (np.arange(nx) + 0.5) * vx - cx
    r = np.sqrt(y[:, None] ** 2 + x[None, :] ** 2)
    disk = r <= radius
    agree = float(np.mean(disk == inside))
    if agree < 0.97:  # constant columns that do not bound a disk: uniform regions of the sample, not a field of view
        return {**none, "reason": f"the constant columns do not bound a circular field of view ({agree:.0%} of the "
                                  "columns agree with the fitted disk): no field-of-view mask"}
    mask = r <= radius - margin_voxels * min(vy, vx)
    oz, oy, ox = volume.origin_um
    return dict(mask_yx=mask, centre_xy_um=(ox + cx, oy + cy), radius_um=radius,
                outside_value=outside_value.item() if hasattr(outside_value, "item") else outside_value, reason=None)


def fov_not_given_note(volume: Volume, *, mask=None, fov=None, roi_um=None) -> str | None:
    """The warning for a stack that looks like a cylindrical reconstruction measured without ``fov``.

    When neither ``fov`` nor ``mask`` was given and :func:`fov_cylinder` finds a field of view (a
    constant outside a disk), the voxels outside the disk (within ``roi_um`` when given) count as
    sample, diluting every density and entering the threshold's histogram and the grey levels. The
    result is not changed: the note says so and how to measure within the field of view.

    Returns
    -------
    str or None
        One line, or None (``fov`` or ``mask`` given, no field of view found, or none of the
        sample's columns outside it).
    """
    if fov is not None or mask is not None:
        return None
    try:
        f = fov_cylinder(volume, margin_voxels=0.0)
    except InputError:  # constant on every sampled slice: nothing to say about a field of view
        return None
    if f["mask_yx"] is None:
        return None
    outside = ~f["mask_yx"]
    if roi_um is not None:
        outside &= _roi(volume, roi_um).any(axis=0)
    share = float(np.count_nonzero(outside)) / outside.size
    if share == 0:
        return None
    cx, cy = f["centre_xy_um"]
    return (f"the stack looks like a cylindrical reconstruction (constant {f['outside_value']!r} outside a disk of "
            f"radius {f['radius_um']:.4g} µm about x, y = {cx:.4g}, {cy:.4g} µm: {share:.0%} of the columns "
            "measured) and no field of view was given: those voxels count as sample (densities, threshold, grey "
            "levels); give --fov auto (fov='auto') to measure within it")


def check_sample_options(*, mask=None, fov=None, roi_um=None, flatten=None) -> None:
    """The checks of the sample options that need no stack (a command calls it before measuring anything):
    a mask path that exists, ``fov`` of :data:`FOV_MODES`, ``roi_um`` six finite µm with X0 < X1, Y0 < Y1,
    Z0 < Z1, ``flatten`` of :data:`FLATTEN_MODES` or None.

    Raises
    ------
    InputError
        The first option that fails, with its value and what is valid.
    """
    if isinstance(mask, (str, bytes)) or hasattr(mask, "__fspath__"):
        from .io import split_dataset_path

        file, _ = split_dataset_path(mask)
        if not file.exists():
            raise InputError("mask: no such file or folder", file=file)
    if fov is not None and (not isinstance(fov, str) or fov.strip().lower() not in FOV_MODES):
        raise InputError(f"fov must be one of {list(FOV_MODES)}, got {fov!r}")
    if roi_um is not None:
        _roi_values(roi_um)
    if flatten is not None and flatten not in FLATTEN_MODES:
        raise InputError(f"flatten must be one of {list(FLATTEN_MODES)} or None, got {flatten!r}")


def _roi_values(roi_um, source=None) -> np.ndarray:
    try:
        roi = np.asarray(roi_um, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        roi = np.zeros(0)
    if roi.size != 6 or not np.all(np.isfinite(roi)) or np.any(roi[1::2] <= roi[0::2]):
        raise InputError(f"roi must be X0 X1 Y0 Y1 Z0 Z1 (µm) with X0 < X1 ..., got {roi_um!r}", file=source)
    return roi


def _roi(volume: Volume, roi_um) -> np.ndarray:
    roi = _roi_values(roi_um, volume.meta.get("source"))
    sel = []
    for arr_axis, ax in ((0, 2), (1, 1), (2, 0)):
        c = volume.axis_centers_um(arr_axis)
        sel.append((c >= roi[2 * ax]) & (c <= roi[2 * ax + 1]))
    return sel[0][:, None, None] & sel[1][None, :, None] & sel[2][None, None, :]


def _mask_of(volume: Volume, mask) -> np.ndarray:
    if isinstance(mask, Volume):
        data = mask.data
    elif isinstance(mask, np.ndarray):
        data = mask
    else:
        from .io import read_volume

        data = read_volume(mask, voxel_size=volume.voxel_size_um).data
    if tuple(data.shape) != tuple(volume.shape):
        raise InputError(f"mask shape {tuple(data.shape)} (z, y, x) differs from the stack's {tuple(volume.shape)}",
                         file=mask if isinstance(mask, (str, bytes)) or hasattr(mask, "__fspath__") else None)
    return np.asarray(data) != 0


def sample_mask(volume: Volume, *, mask=None, fov=None, roi_um=None) -> tuple[np.ndarray | None, dict]:
    """Which voxels are sample (module notes).

    Parameters
    ----------
    volume : Volume
    mask : path, Volume or ndarray, optional
        Non-zero = sample; same shape as ``volume``.
    fov : {"auto", "none"} or None
        ``auto``: the cylindrical field of view about z (:func:`fov_cylinder`).
    roi_um : (x0, x1, y0, y1, z0, z1), optional
        µm.

    Returns
    -------
    mask : ndarray of bool (nz, ny, nx) or None
        None when nothing restricts the sample (every voxel counts).
    info : dict
        ``sample_fraction`` (of the box), ``fov`` (the :func:`fov_cylinder` result without its
        mask, or None), ``notes`` (list of str).

    Raises
    ------
    InputError
        Unknown ``fov``, a mask of another shape, a bad ROI, or an empty sample.
    """
    check_sample_options(fov=fov)
    out = None
    info = {"fov": None, "notes": []}

    def add(m):
        nonlocal out
        out = m if out is None else (out & m)

    if mask is not None:
        add(_mask_of(volume, mask))
    if fov is not None and fov.strip().lower() == "auto":
        f = fov_cylinder(volume)
        info["fov"] = {k: v for k, v in f.items() if k != "mask_yx"}
        if f["mask_yx"] is None:
            info["notes"].append(f["reason"])
        else:
            add(np.broadcast_to(f["mask_yx"][None], volume.shape))
    if roi_um is not None:
        add(_roi(volume, roi_um))
    if out is None:
        info["sample_fraction"] = 1.0
        return None, info
    out = np.ascontiguousarray(out)
    n = int(np.count_nonzero(out))
    if n == 0:
        raise InputError("the sample mask (mask ∧ field of view ∧ roi) holds no voxel", file=volume.meta.get("source"))
    info["sample_fraction"] = n / out.size
    return out, info


def radial_flatten(volume: Volume, *, mask=None, centre_xy_um=None, target=None, max_slices: int = 64) -> Volume:
    """Remove ring artefacts and cupping: each one-voxel ring about the rotation axis shifted to a common
    median (module notes).

    Parameters
    ----------
    volume : Volume
        Grayscale stack.
    mask : ndarray of bool (nz, ny, nx), optional
        The sample (its voxels alone set the ring medians; the others are left as they are).
    centre_xy_um : (x, y), optional
        The rotation axis, µm (default the centre of the x–y extent).
    target : float, optional
        The grey value every ring's median is moved to (default the median of the ring medians);
        give the matrix level when it is known (e.g. with ``grey_levels``).

    Returns
    -------
    Volume
        float32 grayscale, same calibration; ``meta["radial_flatten"]`` holds the ring offsets.
    """
    if volume.kind != "grayscale":
        raise InputError(f"radial flattening applies to grayscale stacks, not {volume.kind!r}",
                         file=volume.meta.get("source"))
    data = np.asarray(volume.data)
    nz, ny, nx = data.shape
    vz, vy, vx = volume.voxel_size_um
    oz, oy, ox = volume.origin_um
    if centre_xy_um is None:
        centre_xy_um = (ox + 0.5 * nx * vx, oy + 0.5 * ny * vy)
    y = oy + (np.arange(ny) + 0.5) * vy - centre_xy_um[1]
    x = ox + (np.arange(nx) + 0.5) * vx - centre_xy_um[0]
    ring = (np.sqrt(y[:, None] ** 2 + x[None, :] ** 2) / min(vx, vy)).astype(np.int64)
    idx = np.unique(np.linspace(0, nz - 1, min(nz, max_slices)).round().astype(int))
    vals = data[idx].astype(np.float32)
    rings = np.broadcast_to(ring[None], vals.shape)
    sel = np.ones(vals.shape, bool) if mask is None else np.asarray(mask)[idx].astype(bool)
    v, r = vals[sel], rings[sel]
    n_ring = int(ring.max()) + 1
    counts = np.bincount(r, minlength=n_ring)
    has = counts > 0
    if not has.any():
        raise InputError("no sample voxel to flatten", file=volume.meta.get("source"))
    # the background of each ring: the mode of its grey-value histogram (smoothed), refined by a parabola
    lo_v, hi_v = np.percentile(v, [0.5, 99.5])
    step = max((hi_v - lo_v) / 256, 1.0 if np.issubdtype(data.dtype, np.integer) else 0.0) or 1.0
    nbin = int((hi_v - lo_v) / step) + 1
    gb = np.clip(((v - lo_v) / step).astype(np.int64), 0, nbin - 1)
    hist = np.bincount(r * nbin + gb, minlength=n_ring * nbin).reshape(n_ring, nbin).astype(float)
    from scipy.ndimage import gaussian_filter1d

    hist = gaussian_filter1d(hist, 2.0, axis=1, mode="constant")
    k = np.argmax(hist, axis=1)
    y0 = hist[np.arange(n_ring), np.clip(k - 1, 0, nbin - 1)]
    y1 = hist[np.arange(n_ring), k]
    y2 = hist[np.arange(n_ring), np.clip(k + 1, 0, nbin - 1)]
    den = y0 - 2 * y1 + y2
    frac = np.where(den < 0, 0.5 * (y0 - y2) / np.where(den < 0, den, -1), 0.0)
    med = (lo_v + (k + 0.5 + np.clip(frac, -0.5, 0.5)) * step).astype(np.float32)
    level = np.float32(np.median(med[has]) if target is None else target)
    offset = np.where(has, med - level, 0.0).astype(np.float32)
    shift = offset[ring]
    if mask is not None:
        out = np.where(np.asarray(mask), data.astype(np.float32) - shift[None], data.astype(np.float32))
    else:
        out = data.astype(np.float32) - shift[None]
    return volume.with_data(out, radial_flatten={"centre_xy_um": [float(c) for c in centre_xy_um],
                                                 "ring_offsets": offset.tolist()})


def particles_in_sample(table: ParticleTable, volume: Volume, mask: np.ndarray) -> ParticleTable:
    """The particles of ``table`` (e.g. segmented from ``volume``) whose centre lies in a voxel where ``mask``
    (the sample, (nz, ny, nx) bool, :func:`sample_mask`) is true; centres outside the stack are dropped."""
    zyx = table.centers_um[:, ::-1]
    idx = np.floor((zyx - np.asarray(volume.origin_um)) / np.asarray(volume.voxel_size_um)).astype(np.int64)
    inside = np.all((idx >= 0) & (idx < np.asarray(volume.shape)), axis=1)
    keep = np.zeros(len(table), bool)
    keep[inside] = np.asarray(mask)[tuple(idx[inside].T)]
    return table.select(keep)
