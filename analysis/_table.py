"""The particle table: one row a particle, the contract between every stage.

Columns (docs/contracts.md): ``id, shape, x, y, z, radius, thickness, nx, ny, nz``
required; ``qw, qx, qy, qz, engulfed, time, volume_um3, touches_edge``
optional; any other numeric column is carried along. Lengths in µm.
"""

from __future__ import annotations

import csv
import io
import json
import zipfile
from pathlib import Path
from typing import Mapping

import numpy as np

from ._errors import InputError
from ._files import atomic_path, split_dataset_path
from ._geometry import normal_to_quaternion, quaternion_to_matrix

__all__ = ["ParticleTable", "read_particles", "write_particles", "SHAPES", "REQUIRED_COLUMNS", "COLUMN_UNITS",
           "OPTIONAL_COLUMNS"]

SHAPES = ("platelet", "cube", "sphere")
REQUIRED_COLUMNS = ("id", "shape", "x", "y", "z", "radius", "thickness", "nx", "ny", "nz")
OPTIONAL_COLUMNS = ("qw", "qx", "qy", "qz", "engulfed", "time", "volume_um3", "touches_edge")
#: Unit of each column (HDF5 tables carry it as each dataset's ``unit`` attribute); "1": dimensionless.
COLUMN_UNITS = {"id": "", "shape": "", "x": "µm", "y": "µm", "z": "µm", "radius": "µm", "thickness": "µm",
                "nx": "1", "ny": "1", "nz": "1", "qw": "1", "qx": "1", "qy": "1", "qz": "1", "engulfed": "0/1",
                "time": "s", "volume_um3": "µm^3", "touches_edge": "0/1"}
_QUAT = ("qw", "qx", "qy", "qz")
_INT_COLUMNS = {"id": np.int64, "engulfed": np.int8, "touches_edge": np.int8}
_MAX_EXACT_INT = 2**53  # largest integer a float64 column holds exactly
#: Smallest radius or thickness accepted, µm (1 pm: far below any particle, far above float underflow).
MIN_SIZE_UM = 1e-6


def _row_label(i: int) -> str:
    return f"{i + 1}"


class ParticleTable:
    """A validated table of particles.

    Parameters
    ----------
    columns : mapping of str to array_like
        Column name → values, all of one length. ``shape`` may be a single
        string for all rows. Missing ``thickness`` of cubes and spheres is
        2·radius; missing ``id`` is 0..N-1; missing normals are taken from the
        quaternion when present.
    source : str, optional
        File the table came from, used in error messages.
    meta : dict, optional
        Free metadata carried along (e.g. ``wavelength_um``, ``box_um``),
        written to HDF5/npz, not to CSV.

    Notes
    -----
    Validation: NaN or inf anywhere, sizes below ``MIN_SIZE_UM`` (1 pm), zero normals or zero
    quaternions, unknown shapes, duplicate ids and integer columns beyond ±2**53 raise :class:`InputError`
    naming the source, the row (1-based data row) and the column. Non-unit
    normals are normalised. When ``qw, qx, qy, qz`` are present they are the
    authoritative orientation: the normal is recomputed from them.
    """

    def __init__(self, columns: Mapping[str, object], *, source=None, meta: dict | None = None):
        self.source = None if source is None else str(source)
        self.meta = dict(meta or {})
        self._cols = self._validate(dict(columns))

    # ----------------------------------------------------------------- validation
    def _err(self, msg, row=None, column=None):
        return InputError(msg, file=self.source, row=None if row is None else _row_label(row), column=column)

    def _validate(self, raw: dict) -> dict:
        lengths = {k: np.size(v) for k, v in raw.items() if not isinstance(v, str)}
        n = max(lengths.values()) if lengths else 0
        bad = {k: m for k, m in lengths.items() if m != n}
        if bad:
            raise self._err(f"columns have different lengths: {bad} (expected {n})")
        if "shape" in raw and isinstance(raw["shape"], str):
            raw["shape"] = [raw["shape"]] * n
        if "id" not in raw:
            raw["id"] = np.arange(n)
        has_q = all(k in raw for k in _QUAT)
        if any(k in raw for k in _QUAT) and not has_q:
            raise self._err(f"quaternion needs all of {_QUAT}, got {[k for k in _QUAT if k in raw]}")
        missing = [c for c in REQUIRED_COLUMNS if c not in raw
                   and not (c == "thickness") and not (c in ("nx", "ny", "nz") and has_q)]
        if missing:
            raise self._err(f"missing required column(s) {missing}; required: {list(REQUIRED_COLUMNS)}")
        cols: dict[str, np.ndarray] = {}
        shape = np.asarray(raw["shape"]).astype(str)
        shape = np.char.strip(np.char.lower(shape))
        unknown = ~np.isin(shape, SHAPES)
        if unknown.any():
            i = int(np.argmax(unknown))
            raise self._err(f"unknown shape {shape[i].item()!r}; valid: {list(SHAPES)}", i, "shape")
        for name, values in raw.items():
            if name == "shape":
                continue
            try:
                arr = np.asarray(values, dtype=np.float64).reshape(-1)
            except (TypeError, ValueError):
                arr = np.asarray(values, dtype=object).reshape(-1)
                for i, v in enumerate(arr):
                    try:
                        float(v)
                    except (TypeError, ValueError):
                        raise self._err(f"not a number: {v!r}", i, name) from None
            nonfinite = ~np.isfinite(arr)
            if name == "thickness":
                nonfinite &= ~np.isin(shape, ("cube", "sphere"))  # derived below
            if nonfinite.any():
                i = int(np.argmax(nonfinite))
                raise self._err(f"value {arr[i].item()!r} is not finite", i, name)
            cols[name] = arr
        radius = cols["radius"]
        if (radius <= 0).any():
            i = int(np.argmax(radius <= 0))
            raise self._err(f"radius must be positive, got {radius[i].item()!r}", i, "radius")
        if (radius < MIN_SIZE_UM).any():
            i = int(np.argmax(radius < MIN_SIZE_UM))
            raise self._err(f"radius {radius[i].item()!r} µm is below {MIN_SIZE_UM:g} µm: not a particle size",
                            i, "radius")
        isotropic_size = np.isin(shape, ("cube", "sphere"))
        thickness = cols.get("thickness", np.full(n, np.nan))
        thickness = np.where(isotropic_size & ~np.isfinite(thickness), 2 * radius, thickness)
        mismatch = isotropic_size & (np.abs(thickness - 2 * radius) > 1e-6 * radius)
        if mismatch.any():
            i = int(np.argmax(mismatch))
            raise self._err(f"{shape[i]} thickness must be 2·radius = {2 * radius[i].item()!r}, got {thickness[i].item()!r}",
                            i, "thickness")
        if "thickness" not in raw and not isotropic_size.all():
            raise self._err("missing required column 'thickness' (platelets need it)")
        if (thickness <= 0).any() or np.isnan(thickness).any():
            i = int(np.argmax((thickness <= 0) | np.isnan(thickness)))
            raise self._err(f"thickness must be positive, got {thickness[i].item()!r}", i, "thickness")
        if (thickness < MIN_SIZE_UM).any():
            i = int(np.argmax(thickness < MIN_SIZE_UM))
            raise self._err(f"thickness {thickness[i].item()!r} µm is below {MIN_SIZE_UM:g} µm: not a particle size",
                            i, "thickness")
        cols["thickness"] = thickness
        if has_q:
            q = np.stack([cols[k] for k in _QUAT], axis=1)
            qn = np.linalg.norm(q, axis=1)
            if (qn < 1e-12).any():
                i = int(np.argmax(qn < 1e-12))
                raise self._err("quaternion has zero length", i, "qw")
            q = q / qn[:, None]
            for k, j in zip(_QUAT, range(4)):
                cols[k] = q[:, j]
            nrm = quaternion_to_matrix(q)[:, :, 2]
        else:
            nrm = np.stack([cols["nx"], cols["ny"], cols["nz"]], axis=1)
            nn = np.linalg.norm(nrm, axis=1)
            if (nn < 1e-12).any():
                i = int(np.argmax(nn < 1e-12))
                raise self._err("normal (nx, ny, nz) has zero length", i, "nx")
            nrm = nrm / nn[:, None]
        cols["nx"], cols["ny"], cols["nz"] = nrm[:, 0].copy(), nrm[:, 1].copy(), nrm[:, 2].copy()
        for name, dtype in _INT_COLUMNS.items():
            if name in cols:
                v = cols[name]
                if not np.all(v == np.round(v)):
                    i = int(np.argmax(v != np.round(v)))
                    raise self._err(f"must be an integer, got {v[i].item()!r}", i, name)
                if (np.abs(v) > _MAX_EXACT_INT).any():  # beyond this, float → int64 loses or overflows
                    i = int(np.argmax(np.abs(v) > _MAX_EXACT_INT))
                    raise self._err(f"must be an integer of magnitude <= 2**53, got {v[i].item()!r}", i, name)
                cols[name] = v.astype(dtype)
        for name in ("engulfed", "touches_edge"):
            if name in cols and not np.isin(cols[name], (0, 1)).all():
                i = int(np.argmax(~np.isin(cols[name], (0, 1))))
                raise self._err(f"must be 0 or 1, got {cols[name][i].item()!r}", i, name)
        ids = cols["id"]
        if np.unique(ids).size != ids.size:
            u, first, counts = np.unique(ids, return_index=True, return_counts=True)
            dup = u[counts > 1][0]
            i = int(np.nonzero(ids == dup)[0][1])
            raise self._err(f"duplicate id {dup}", i, "id")
        ordered = {"id": cols.pop("id"), "shape": shape}
        for c in REQUIRED_COLUMNS[2:] + OPTIONAL_COLUMNS:
            if c in cols:
                ordered[c] = cols.pop(c)
        ordered.update(cols)
        return ordered

    # ----------------------------------------------------------------- access
    def __len__(self) -> int:
        return int(self._cols["id"].size)

    @property
    def n(self) -> int:
        """Number of particles."""
        return len(self)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self._cols[name]
        except KeyError:
            raise KeyError(f"no column {name!r}; columns: {self.columns}") from None

    def __contains__(self, name: str) -> bool:
        return name in self._cols

    @property
    def columns(self) -> list[str]:
        """Column names in file order."""
        return list(self._cols)

    def to_dict(self) -> dict[str, np.ndarray]:
        """Copy of the columns."""
        return {k: v.copy() for k, v in self._cols.items()}

    @property
    def centers_um(self) -> np.ndarray:
        """Centres (x, y, z) in µm, shape (N, 3)."""
        return np.stack([self._cols["x"], self._cols["y"], self._cols["z"]], axis=1)

    @property
    def normals(self) -> np.ndarray:
        """Unit normals (x, y, z), shape (N, 3)."""
        return np.stack([self._cols["nx"], self._cols["ny"], self._cols["nz"]], axis=1)

    @property
    def has_quaternions(self) -> bool:
        return all(k in self._cols for k in _QUAT)

    @property
    def quaternions(self) -> np.ndarray:
        """Orientation (w, x, y, z), shape (N, 4): stored, or the shortest rotation e_z → n."""
        if self.has_quaternions:
            return np.stack([self._cols[k] for k in _QUAT], axis=1)
        return normal_to_quaternion(self.normals)

    @property
    def rotation_matrices(self) -> np.ndarray:
        """Body-to-lab rotations, shape (N, 3, 3); column 2 is the normal."""
        return quaternion_to_matrix(self.quaternions)

    @property
    def volumes_um3(self) -> np.ndarray:
        """Analytic solid volume of each particle in µm³ (cylinder, cube, sphere)."""
        r, t, s = self._cols["radius"], self._cols["thickness"], self._cols["shape"]
        return np.select([s == "platelet", s == "cube"], [np.pi * r**2 * t, (2 * r) ** 3],
                         4.0 / 3.0 * np.pi * r**3)

    @property
    def bounding_radius_um(self) -> np.ndarray:
        """Radius of the smallest centred sphere holding each particle, µm."""
        r, t, s = self._cols["radius"], self._cols["thickness"], self._cols["shape"]
        return np.select([s == "platelet", s == "cube"], [np.hypot(r, t / 2), np.sqrt(3) * r], r)

    def select(self, which) -> "ParticleTable":
        """Rows by boolean mask or integer indices, as a new table."""
        idx = np.asarray(which)
        return ParticleTable({k: v[idx] for k, v in self._cols.items()}, source=self.source, meta=self.meta)

    def with_columns(self, **columns) -> "ParticleTable":
        """A new table with columns added or replaced (validated again)."""
        cols = self.to_dict()
        cols.update(columns)
        if any(k in columns for k in ("nx", "ny", "nz")) and not any(k in columns for k in _QUAT):
            for k in _QUAT:
                cols.pop(k, None)
        return ParticleTable(cols, source=self.source, meta=self.meta)

    @classmethod
    def concat(cls, tables) -> "ParticleTable":
        """Rows of several tables; columns missing in some become NaN (ids must stay unique)."""
        tables = list(tables)
        names = []
        for t in tables:
            names += [c for c in t.columns if c not in names]
        cols = {}
        for c in names:
            parts = [t[c] if c in t else np.full(len(t), np.nan) for t in tables]
            cols[c] = np.concatenate(parts)
        return cls(cols, meta=tables[0].meta if tables else None)

    def __repr__(self) -> str:
        shapes = {s: int((self._cols["shape"] == s).sum()) for s in SHAPES if (self._cols["shape"] == s).any()}
        return f"ParticleTable(n={len(self)}, shapes={shapes}, columns={self.columns})"


# --------------------------------------------------------------------- I/O
def _split_h5(path) -> tuple[Path, str]:
    file, key = split_dataset_path(path)
    return file, key or "/particles"


def _format_of(path: Path) -> str:
    suffix = path.suffix.lower()
    formats = {".csv": "csv", ".h5": "hdf5", ".hdf5": "hdf5", ".npz": "npz"}
    if suffix not in formats:
        raise InputError(f"unknown particle-table format {suffix!r}; known: {sorted(formats)}", file=path)
    return formats[suffix]


def read_particles(path) -> ParticleTable:
    """Read a particle table from CSV (with header), HDF5 (``file.h5[:/group]``) or npz.

    Raises
    ------
    InputError
        Missing file, unknown format, unparsable or invalid values (naming file, row, column).
    """
    file, key = _split_h5(path)
    fmt = _format_of(file)
    if not file.exists():
        raise InputError("no such file", file=file)
    if fmt == "csv":
        return _read_csv(file)
    if fmt == "npz":
        try:
            with np.load(file, allow_pickle=False) as z:
                cols = {k: z[k] for k in z.files if k != "__meta__"}
                meta = json.loads(str(z["__meta__"])) if "__meta__" in z.files else {}
        except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
            raise InputError(f"cannot read npz: {exc}", file=file) from None
        if not isinstance(meta, dict):
            raise InputError("__meta__ is not a JSON object", file=file)
        return ParticleTable(cols, source=file, meta=meta)
    import h5py

    try:
        with h5py.File(file, "r") as h:
            if key not in h:
                raise InputError(f"no group {key!r} (has {list(h.keys())})", file=file)
            g = h[key]
            if not isinstance(g, h5py.Group):
                raise InputError(f"{key!r} is a dataset, not a particle-table group (one dataset per column)",
                                 file=file)
            bad = [k for k in g.keys() if not isinstance(g[k], h5py.Dataset) or g[k].ndim > 1]
            if bad:
                raise InputError(f"{key}/{bad[0]} is not a one-dimensional column dataset", file=file)
            cols = {k: g[k][()] for k in g.keys()}
            if "shape" in cols:
                cols["shape"] = np.char.decode(np.asarray(cols["shape"]).astype("S"), "utf-8")
            meta = json.loads(g.attrs.get("meta", "{}"))
    except InputError:
        raise
    except (OSError, ValueError, TypeError, KeyError) as exc:
        raise InputError(f"cannot read HDF5: {type(exc).__name__}: {exc}", file=file) from None
    if not isinstance(meta, dict):
        raise InputError(f"attribute 'meta' of {key!r} is not a JSON object", file=file)
    return ParticleTable(cols, source=f"{file}:{key}", meta=meta)


def _read_csv(file: Path) -> ParticleTable:
    try:
        raw = file.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", file=file) from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise InputError(f"line {line}: not UTF-8 text (byte {raw[exc.start]:#04x} at offset {exc.start})",
                         file=file) from None
    if "\x00" in text:
        raise InputError(f"line {text[:text.index(chr(0))].count(chr(10)) + 1}: NUL byte: not a CSV text file",
                         file=file)
    lines = [ln for ln in io.StringIO(text, newline="") if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise InputError("empty file: expected a header line", file=file)
    try:
        parsed = list(csv.reader(lines))
    except csv.Error as exc:
        raise InputError(f"not valid CSV: {exc}", file=file) from None
    header = [h.strip() for h in parsed[0]]
    rows = parsed[1:]
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise InputError(f"duplicate column(s) {dup} in the header", file=file)
    for i, r in enumerate(rows):
        if len(r) != len(header):
            raise InputError(f"has {len(r)} fields, header has {len(header)}", file=file, row=_row_label(i))
    cols: dict[str, object] = {}
    for j, name in enumerate(header):
        values = [r[j].strip() for r in rows]
        if name == "shape":
            cols[name] = values
            continue
        out = np.empty(len(values))
        for i, v in enumerate(values):
            try:
                out[i] = float(v) if v != "" else np.nan
            except ValueError:
                raise InputError(f"not a number: {v!r}", file=file, row=_row_label(i), column=name) from None
        cols[name] = out
    return ParticleTable(cols, source=file)


def write_particles(table: ParticleTable, path) -> Path:
    """Write ``table`` to CSV, HDF5 (``file.h5[:/group]``) or npz, atomically.

    Returns the file path written.
    """
    file, key = _split_h5(path)
    fmt = _format_of(file)
    cols = table.to_dict()
    with atomic_path(file, keep=fmt == "hdf5") as tmp:  # HDF5: keep the other groups of an existing file
        if fmt == "csv":
            with open(tmp, "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(cols)
                formatted = [cols["shape"] if k == "shape" else
                             (v.astype(str) if v.dtype.kind in "iu" else np.char.mod("%.9g", v))
                             for k, v in cols.items()]
                w.writerows(zip(*formatted))
        elif fmt == "npz":
            cols["shape"] = cols["shape"].astype("U8")
            np.savez_compressed(tmp, __meta__=json.dumps(table.meta, default=float), **cols)
            if not tmp.exists() and Path(str(tmp) + ".npz").exists():
                Path(str(tmp) + ".npz").rename(tmp)
        else:
            import h5py

            with h5py.File(tmp, "a") as h:
                if key in h:
                    del h[key]
                g = h.create_group(key)
                for k, v in cols.items():
                    ds = g.create_dataset(k, data=v.astype("S") if k == "shape" else v)
                    if COLUMN_UNITS.get(k):
                        ds.attrs["unit"] = COLUMN_UNITS[k]
                g.attrs["meta"] = json.dumps(table.meta, default=float)
    return file
