"""The study's Fig. 4: structure classes over particle size × front velocity (× volume fraction).

Each sweep point is one simulation (:func:`sim.run`) of a base scene with the particle radius, the
front velocity and, optionally, the volume fraction replaced; its run directory is measured with
:func:`tomocompare.profile.measure` and classified by the summary's ``structure``
(compact / sandwich / engulfed, criteria in :mod:`analysis._structure`: engulfed when more than
30 % of the particles initially present were captured, sandwich when the inner third of the wall
is less than 0.8 times as dense as the outer thirds, compact otherwise). The wall density drawn as
iso-density contours is the summary's ``max_density`` (the maximum solid fraction between the
fronts, as in the study).

Execution
---------
The points are tasks on a Dask distributed cluster: a :class:`distributed.LocalCluster` of
``n_workers`` single-threaded worker processes by default, or an existing scheduler
(``scheduler="tcp://host:8786"``; the workers must see ``out_dir`` on a shared file system).
Each task writes only its own folder ``out_dir/points/<key>/``: the run directory ``run/`` and,
when it has finished and been measured, ``point.json`` (written atomically). A rerun skips points
whose ``point.json`` exists with the same parameters and whose run is of the same scene (resume), and
continues unfinished runs from their restart files (``sim.run(..., resume=True)``); a point folder made
from another base scene is reported, never reused or overwritten. A point that raises is reported (status
``failed`` with the error) and does not stop the others; it is retried on the next run.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import re
import traceback
from pathlib import Path

import numpy as np

from analysis import InputError, atomic_path, progress

from . import _figures
from ._html import json_text
from .io import read_run_json

__all__ = ["sweep", "sweep_points", "run_point", "plot_phase_diagram", "point_key", "scene_with",
           "SWEEP_PARAMETERS", "PhaseDiagram"]

#: Sweep axis → (scene section, key) it replaces (see :func:`scene_with`).
SWEEP_PARAMETERS = {"radius_mean_um": ("particles", "radius_mean_um"),
                    "front_velocity_um_s": ("fronts", "speed_um_s"),
                    "volume_fraction": ("particles", "volume_fraction")}

_POINT_FILE = "point.json"


@dataclasses.dataclass
class PhaseDiagram:
    """Result of a sweep.

    Attributes
    ----------
    points : list of dict
        One per sweep point: the parameters, ``status`` (``ok``, ``cached``, ``failed``),
        ``structure`` (the profile summary's, drawn in the figure), ``max_density``,
        ``wall_thickness_um``, ``engulfed_fraction`` (of the jam frame (the last frame when the run did not jam)), ``wall_structure``
        (compact / sandwich from the density shape alone, ignoring engulfment), ``stop_reason``
        of the run, ``run_dir``, ``error`` (failed points).
    out_dir : Path
    figure, table, json : Path
        ``phase_diagram.png``, ``phase_diagram.csv``, ``phase_diagram.json``.
    """

    points: list
    out_dir: Path
    figure: Path
    table: Path
    json: Path

    @property
    def failed(self) -> list:
        return [p for p in self.points if p["status"] == "failed"]


# --------------------------------------------------------------------------- scenes
def _scene_dict(scene) -> dict:
    """The nested parameter dict of a scene (plain JSON types, travels between processes)."""
    if isinstance(scene, dict):
        return json.loads(json.dumps(scene))
    params = getattr(scene, "params", None)
    if isinstance(params, dict):
        return json.loads(json.dumps(params))
    raise InputError(f"cannot turn a {type(scene).__name__} into a scene dictionary")


def scene_with(base, **values):
    """A scene like ``base`` with the sweep parameters replaced.

    Parameters
    ----------
    base : sim.Scene, dict or str
        A scene, its parameter dict, a preset name or a scene file (``.toml``).
    **values
        Keys of :data:`SWEEP_PARAMETERS` (``radius_mean_um``, ``front_velocity_um_s``,
        ``volume_fraction``); ``None`` keeps the base value. Setting the volume fraction drops a
        body count ``n`` of the base scene (the count then follows from the fraction).

    Returns
    -------
    sim.Scene
    """
    sim = importlib.import_module("sim")
    if isinstance(base, (str, Path)):
        base = sim.load_scene(base) if Path(str(base)).suffix in (".toml", ".json") else sim.preset(str(base))
    d = _scene_dict(base)
    for axis, value in values.items():
        if value is None:
            continue
        if axis not in SWEEP_PARAMETERS:
            raise InputError(f"cannot sweep {axis!r}; sweep axes: {sorted(SWEEP_PARAMETERS)}")
        section, key = SWEEP_PARAMETERS[axis]
        d.setdefault(section, {})[key] = float(value)
        if axis == "volume_fraction":
            d[section]["n"] = None
    if any(v is not None for v in values.values()):
        d["name"] = f"{d.get('name', 'scene')}-" + point_key(
        values.get("radius_mean_um") or d["particles"].get("radius_mean_um", 0),
            values.get("front_velocity_um_s") or d["fronts"].get("speed_um_s", 0), values.get("volume_fraction"))
    return sim.load_scene(d)


def point_key(radius_mean_um, front_velocity_um_s, volume_fraction=None) -> str:
    """Folder name of a sweep point, e.g. ``r4_v15_phi0.18``."""
    parts = [f"r{radius_mean_um:g}", f"v{front_velocity_um_s:g}"]
    if volume_fraction is not None:
        parts.append(f"phi{volume_fraction:g}")
    return re.sub(r"[^A-Za-z0-9_.+-]", "_", "_".join(parts))


def sweep_points(radii_um, velocities_um_s, volume_fractions=(None,)) -> list[dict]:
    """The grid of sweep points (dicts of the three parameters), volume fraction slowest."""
    pts = []
    for phi in volume_fractions:
        for r in radii_um:
            for v in velocities_um_s:
                pts.append({"radius_mean_um": float(r), "front_velocity_um_s": float(v),
                            "volume_fraction": None if phi is None else float(phi)})
    return pts


# --------------------------------------------------------------------------- one point
def run_point(point: dict, base, out_dir, *, n_procs: int = 1, measure_options: dict | None = None) -> dict:
    """Run, measure and classify one sweep point (the Dask task).

    Never raises: an exception becomes ``status="failed"`` with the error text. A finished point
    (``point.json`` with the same parameters, its run of the same scene) is returned as ``status="cached"``
    without running; a point folder whose run is of another scene (a base-scene key changed) fails with a
    one-line error and is left as it is.

    Parameters
    ----------
    point : dict
        ``radius_mean_um``, ``front_velocity_um_s``, ``volume_fraction`` (None = base value).
    base : sim.Scene, dict or str
        Base scene (the dict form travels best between processes).
    out_dir : str or Path
        Sweep folder; this point writes ``out_dir/points/<key>/``.
    n_procs : int
        MPI ranks of this point's LAMMPS run.
    measure_options : dict, optional
        Keyword arguments of :func:`tomocompare.profile.measure`.

    Returns
    -------
    dict
    """
    key = point_key(point["radius_mean_um"], point["front_velocity_um_s"], point.get("volume_fraction"))
    folder = Path(out_dir) / "points" / key
    done, run_dir = folder / _POINT_FILE, folder / "run"
    record = dict(point, key=key, run_dir=str(run_dir))
    try:
        sim = importlib.import_module("sim")
        profile = importlib.import_module("tomocompare.profile")
        scene = scene_with(base, **point)
        if (run_dir / "run.json").exists() and not sim.holds_scene(run_dir, scene):
            raise InputError("holds a run of another scene (a key of the base scene changed since it ran); give "
                             "another output folder, or move this point's folder away to rerun it",
                             file=run_dir / "run.json")
        if done.exists():
            try:
                old = json.loads(done.read_text())
            except (OSError, ValueError):
                old = {}
            if all(old.get(k) == point.get(k) for k in point) and old.get("status") == "ok":
                return dict(old, status="cached")
        folder.mkdir(parents=True, exist_ok=True)
        sim.run(scene, run_dir, n_procs=n_procs, resume=run_dir.exists() and any(run_dir.iterdir()))
        result = profile.measure(run_dir, **(measure_options or {}))
        s = result.summary
        record.update(status="ok", structure=s.get("structure"), max_density=s.get("max_density"),
                      wall_thickness_um=s.get("wall_thickness_um"), wavelength_um=s.get("wavelength_um"),
                      volume_fraction_measured=s.get("volume_fraction"),
                      engulfed_fraction=_engulfed_fraction(run_dir, s),
                      inner_border_ratio=s.get("inner_border_ratio"), wall_structure=_wall_structure(s),
                      stop_reason=_run_meta(run_dir).get("stop_reason"))
        with atomic_path(done) as tmp:
            tmp.write_text(json_text(record))
        return record
    except Exception as exc:  # a failed point is reported, not fatal to the sweep
        tb = traceback.extract_tb(exc.__traceback__)
        where = f" ({tb[-1].filename.rsplit('/', 1)[-1]}:{tb[-1].lineno})" if tb else ""
        record.update(status="failed", error=f"{type(exc).__name__}: {exc}".splitlines()[0] + where)
        return record


def _check_measure_options(measure_options) -> None:
    """The options every point's measurement gets, checked before any point is simulated."""
    import inspect

    from ._profile_common import check_bins, check_tolerance, wavelength_arg

    profile = importlib.import_module("tomocompare.profile")
    opts = dict(measure_options or {})
    known = set(inspect.signature(profile.measure).parameters) - {"source"}
    unknown = sorted(set(opts) - known)
    if unknown:
        raise InputError(f"unknown measure option(s) {unknown}; known: {sorted(known)}")
    if "bins" in opts:
        check_bins(opts["bins"])
    if "wavelength" in opts:
        wavelength_arg(opts["wavelength"])
    if "contact_tolerance_um" in opts:
        check_tolerance(opts["contact_tolerance_um"])


def _run_meta(run_dir: Path) -> dict:
    try:
        return read_run_json(run_dir)
    except InputError:
        return {}


def _wall_structure(summary):
    from analysis import wall_structure

    return wall_structure(summary.get("inner_border_ratio"))


def _engulfed_fraction(run_dir: Path, summary: dict):
    """The summary's (profile measures the jam frame), else :func:`analysis.engulfed_fraction` of the run's wall."""
    if summary.get("engulfed_fraction") is not None:
        return float(summary["engulfed_fraction"])
    from analysis import engulfed_fraction

    from ._run_dir import run_wall_table

    try:
        return engulfed_fraction(run_wall_table(run_dir))
    except InputError:
        return None


# --------------------------------------------------------------------------- the sweep
def _client(scheduler, n_workers):
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout="20s"), None
        except (OSError, TimeoutError) as exc:
            raise InputError(f"cannot connect to the Dask scheduler {scheduler!r}: {exc}") from None
    cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None)
    return Client(cluster), cluster


def sweep(out_dir, *, radii_um=(3.0, 4.0, 5.0), velocities_um_s=(15.0, 25.0, 40.0), volume_fractions=(None,),
          base="small", scheduler: str | None = None, n_workers: int | None = None, n_procs: int = 1,
          measure_options: dict | None = None, title: str | None = None) -> PhaseDiagram:
    """Run the sweep on Dask and draw the phase diagram.

    Parameters
    ----------
    out_dir : str or Path
        Sweep folder: ``points/<key>/`` per point, ``phase_diagram.{png,csv,json}``.
    radii_um : sequence of float
        Mean platelet radius, µm.
    velocities_um_s : sequence of float
        Ice-front velocity, µm/s.
    volume_fractions : sequence of float or None
        Initial solid volume fraction; ``(None,)`` keeps the base scene's.
    base : sim.Scene, dict or str
        Base scene (preset name, scene file or object).
    scheduler : str, optional
        Address of an existing Dask scheduler; default a LocalCluster.
    n_workers : int, optional
        LocalCluster worker processes (default: CPU count // n_procs, at least 1).
    n_procs : int
        MPI ranks per LAMMPS run.
    measure_options : dict, optional
        Passed to :func:`tomocompare.profile.measure`.

    Returns
    -------
    PhaseDiagram
    """
    import os

    radii_um, velocities_um_s = list(radii_um), list(velocities_um_s)
    volume_fractions = list(volume_fractions) or [None]
    for name, vals in (("radius", radii_um), ("velocity", velocities_um_s)):
        if not vals or any(not np.isfinite(v) or v <= 0 for v in vals):
            raise InputError(f"{name} values must be positive numbers, got {vals}")
    if any(v is not None and not 0 < v < 1 for v in volume_fractions):
        raise InputError(f"volume fractions must be in (0, 1), got {volume_fractions}")
    if n_procs < 1:
        raise InputError(f"n_procs must be ≥ 1, got {n_procs}")
    if n_workers is not None and (isinstance(n_workers, bool) or not isinstance(n_workers, (int, np.integer))
                                  or n_workers < 1):
        raise InputError(f"n_workers must be an integer ≥ 1, got {n_workers!r}")
    _check_measure_options(measure_options)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("exists and is not a directory", file=out_dir)
    base_dict = _scene_dict(scene_with(base))  # validates the base scene here, travels as a dict
    points = sweep_points(radii_um, velocities_um_s, volume_fractions)
    if n_workers is None:
        n_workers = max(1, min(len(points), (os.cpu_count() or 1) // n_procs))
    client, cluster = _client(scheduler, n_workers)
    results = []
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        from distributed import as_completed

        import hashlib

        tag = hashlib.sha1(str(out_dir.resolve()).encode()).hexdigest()[:8]  # keys unique per sweep folder
        futures = [client.submit(run_point, p, base_dict, str(out_dir.resolve()), n_procs=n_procs,
                                 measure_options=measure_options, key=f"phase-point-{tag}-{point_key(**p)}",
                                 pure=False)
                   for p in points]
        bar = progress(total=len(futures), desc="phase diagram", unit="point")
        for fut in as_completed(futures):
            try:
                rec = fut.result()
            except Exception as exc:  # worker died (killed, out of memory): report, go on
                rec = {"status": "failed", "error": f"{type(exc).__name__}: {exc}".splitlines()[0]}
                idx = futures.index(fut)
                rec.update(points[idx], key=point_key(**points[idx]))
            results.append(rec)
            bar.set_postfix_str(f"{rec['key']}: {rec.get('structure') or rec['status']}")
            bar.update()
        bar.close()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    order = {point_key(**p): i for i, p in enumerate(points)}
    results.sort(key=lambda r: order.get(r.get("key"), 0))
    return _write_outputs(results, out_dir, base_dict, title)


_CSV_COLUMNS = ("key", "radius_mean_um", "front_velocity_um_s", "volume_fraction", "status", "structure",
                "max_density", "wall_thickness_um", "engulfed_fraction", "wall_structure", "inner_border_ratio",
                "stop_reason", "run_dir", "error")


def _write_outputs(results, out_dir: Path, base_dict, title) -> PhaseDiagram:
    import csv

    png, table, js = out_dir / "phase_diagram.png", out_dir / "phase_diagram.csv", out_dir / "phase_diagram.json"
    plot_phase_diagram(results, png, title=title)
    with atomic_path(table) as tmp:
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(_CSV_COLUMNS)
            for r in results:
                w.writerow(["" if r.get(c) is None else r.get(c) for c in _CSV_COLUMNS])
    with atomic_path(js) as tmp:
        tmp.write_text(json_text({"points": results, "base_scene": base_dict,
                                  "criteria": {"engulfed": "engulfed fraction of initial particles > 0.30",
                                               "sandwich": "inner-third / outer-thirds density < 0.8",
                                               "compact": "otherwise"}}))
    return PhaseDiagram(results, out_dir, png, table, js)


def plot_phase_diagram(points, path, *, title=None, return_figure: bool = False):
    """Draw Fig. 4 from sweep records (see :func:`tomocompare._figures.phase_diagram_figure`).

    One panel per volume fraction when the sweep has several.
    """
    multi = len({p.get("volume_fraction") for p in points}) > 1
    return _figures.phase_diagram_figure(points, path, panel_key="volume_fraction" if multi else "_none_",
                                         title=title or "Phase diagram (study Fig. 4)", return_figure=return_figure)
