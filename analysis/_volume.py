"""Volumes with their calibration: arrays in (z, y, x) order plus voxel size in µm."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._errors import CalibrationError

__all__ = ["Volume", "validate_voxel_size"]


def validate_voxel_size(voxel_size, *, ndim: int = 3, source=None) -> tuple[float, ...]:
    """Check a voxel size and return it per axis in (z, y, x) order, µm.

    Parameters
    ----------
    voxel_size : float or sequence of float
        One value for cubic voxels or one per axis in (z, y, x) order, µm.
    ndim : int
        Number of axes.
    source : str, optional
        Named in the error message.

    Raises
    ------
    CalibrationError
        ``None`` (a voxel size is never guessed), wrong length, zero, negative or non-finite.
    """
    if voxel_size is None:
        raise CalibrationError("no voxel size: the input carries no calibration; give --voxel-size (µm)",
                               file=source)
    try:
        vs = np.asarray(voxel_size, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise CalibrationError(f"voxel size {voxel_size!r} is not a number", file=source) from None
    if vs.size == 1:
        vs = np.repeat(vs, ndim)
    if vs.size != ndim:
        raise CalibrationError(f"voxel size needs 1 or {ndim} values (z, y, x), got {vs.size}", file=source)
    if not np.all(np.isfinite(vs)) or np.any(vs <= 0):
        raise CalibrationError(f"voxel size must be positive and finite, got {tuple(vs.tolist())} µm",
                               file=source)
    return tuple(float(v) for v in vs)


@dataclass
class Volume:
    """A 3D array and where its voxels are, in µm.

    Attributes
    ----------
    data : ndarray or dask/zarr array, shape (nz, ny, nx)
        Voxel values (grayscale, binary mask, fraction in [0, 1] or labels).
    voxel_size_um : tuple of 3 float
        Voxel edge lengths (z, y, x) in µm.
    origin_um : tuple of 3 float
        Physical position (z, y, x) in µm of the *lower corner* of voxel (0, 0, 0);
        voxel ``(k, j, i)`` has its centre at ``origin + (index + 0.5) * voxel_size``.
    kind : str
        What the values are: ``"grayscale"``, ``"binary"``, ``"fraction"`` or ``"labels"``.
    meta : dict
        Free metadata (source file, imaging model parameters, ...).
    """

    data: object
    voxel_size_um: tuple
    origin_um: tuple = (0.0, 0.0, 0.0)
    kind: str = "grayscale"
    meta: dict = field(default_factory=dict)

    KINDS = ("grayscale", "binary", "fraction", "labels")

    def __post_init__(self):
        if getattr(self.data, "ndim", None) != 3:
            raise CalibrationError(f"a volume must be 3D (z, y, x), got shape {getattr(self.data, 'shape', None)}",
                                   file=self.meta.get("source"))
        self.voxel_size_um = validate_voxel_size(self.voxel_size_um, source=self.meta.get("source"))
        self.origin_um = tuple(float(v) for v in np.broadcast_to(np.asarray(self.origin_um, float), (3,)))
        if self.kind not in self.KINDS:
            raise ValueError(f"kind must be one of {self.KINDS}, got {self.kind!r}")

    @property
    def shape(self) -> tuple:
        return tuple(self.data.shape)

    @property
    def extent_um(self) -> tuple:
        """Physical size (z, y, x) in µm."""
        return tuple(n * v for n, v in zip(self.shape, self.voxel_size_um))

    @property
    def voxel_volume_um3(self) -> float:
        return float(np.prod(self.voxel_size_um))

    def axis_centers_um(self, axis: int) -> np.ndarray:
        """Physical coordinates (µm) of voxel centres along array ``axis`` (0 = z, 1 = y, 2 = x)."""
        return self.origin_um[axis] + (np.arange(self.shape[axis]) + 0.5) * self.voxel_size_um[axis]

    def box_um(self) -> tuple:
        """Physical bounds ``(x0, x1, y0, y1, z0, z1)`` in µm, as ``--box`` takes them."""
        (z0, y0, x0), (ez, ey, ex) = self.origin_um, self.extent_um
        return (x0, x0 + ex, y0, y0 + ey, z0, z0 + ez)

    def with_data(self, data, *, kind: str | None = None, **meta) -> "Volume":
        """Same calibration, new values."""
        return Volume(data, self.voxel_size_um, self.origin_um, kind or self.kind, {**self.meta, **meta})
