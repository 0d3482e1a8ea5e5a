"""``validate-model``: the toolkit's own model next to every number of the study it implements.

One call runs the study's cases through the toolkit itself — :func:`tomocompare.phase_diagram.sweep`
(simulate on Dask → :func:`tomocompare.profile.measure` of the jam frame → classify) for every seed — and
writes ``VALIDATION.md`` with figures:

* Fig. 4: the class of every point of the grid platelets (R = 4 µm) × φ ∈ {0.10, 0.18} × v ∈ {7, 15, 25, 40}
  µm/s, per seed; the study forms walls (compact or sandwich) below its critical velocity (~40 µm/s) and is
  engulfed from there;
* Fig. 3c/d/g/h: the compact case (φ 0.18, 15 µm/s) and the slow case (φ 0.18, 7 µm/s): max density, FWHM,
  border and inner densities and FWHMs (thirds of the wall);
* Fig. 5g: the front travel at which the fraction of particles in the largest network first reaches 90 % of
  its maximum (up to the jam) in the compact case (the study: complete percolation at ≈ 17 µm, full scale);
* Fig. 6c/d: cubes (φ 0.14, 0.18 × 15, 25 µm/s): max density (study: up to 0.80) and the fraction of cubes
  with a face normal within 10° of the wall normal (edges at 0°/90°);
* the capture mechanism: per captured body before the jam, the cause recorded in ``captures.csv``;
* ``compare``: the same grid with scene keys changed (``model.thermal_noise=on``, ...): the
  interpretations the study's text leaves open, measured on the same seeds.

``scale`` multiplies every box edge (0.5: the 25 × 50 × 25 µm³ half-size box; λ and the front travel scale
with it, so Fig. 5g's travel is compared at scale 1 only). The study's numbers are constants below, each with
its figure; the tolerances are the issue's "done when" values, stated next to them.
"""

from __future__ import annotations

import dataclasses
import json
import statistics
from pathlib import Path

import numpy as np

from analysis import InputError, atomic_path

__all__ = ["validate_model", "Validation", "STUDY", "GRID_VELOCITIES_UM_S", "GRID_VOLUME_FRACTIONS"]

GRID_VELOCITIES_UM_S = (7.0, 15.0, 25.0, 40.0)
GRID_VOLUME_FRACTIONS = (0.10, 0.18)
CUBE_VELOCITIES_UM_S = (15.0, 25.0)
CUBE_VOLUME_FRACTIONS = (0.14, 0.18)
#: The study's critical velocity for walls (Fig. 4 and its text: lamellar walls up to ~40 µm/s).
STUDY_CRITICAL_VELOCITY_UM_S = 40.0
COMPACT_CASE = (0.18, 15.0)
SLOW_CASE = (0.18, 7.0)

#: quantity → (study value, tolerance, source). Tolerances: the validation issue's acceptance values.
STUDY = {
    "compact max density": (0.45, 0.05, "Fig. 3c (model; experiment 0.41)"),
    "compact FWHM (deg)": (10.0, 5.0, "Fig. 3d (model 10°, experiment 15°): ≤ 15° accepted"),
    "sandwich border density": (0.45, 0.07, "Fig. 3g"),
    "sandwich inner density": (0.25, 0.07, "Fig. 3g"),
    "sandwich border FWHM (deg)": (10.0, 5.0, "Fig. 3h (10° outer)"),
    "sandwich inner FWHM (deg)": (20.0, 5.0, "Fig. 3h (20° inner)"),
    "travel to full percolation (um)": (17.0, 4.0, "Fig. 5g (full scale)"),
    "cube max density": (0.80, 0.10, "Fig. 6c (up to 0.80): ≥ 0.70 accepted"),
}


@dataclasses.dataclass
class Validation:
    """What :func:`validate_model` wrote: ``report`` (VALIDATION.md), the figures and the raw ``results`` dict."""

    out_dir: Path
    report: Path
    figures: list
    results: dict


def _base(scale: float, seed: int, shape: str = "platelet", changes: dict | None = None) -> dict:
    import sim

    name = "platelets-18-15" if shape == "platelet" else "cubes-18-15"
    scene = sim.preset(name)
    box = [v * scale for v in scene.params["box"]["size_um"]]
    scene = scene.replace(seed=seed, box={"size_um": box}, name=f"{name}-x{scale:g}-s{seed}")
    raw = json.loads(json.dumps(scene.params))
    for dotted, value in (changes or {}).items():
        section, key = dotted.split(".", 1)
        raw.setdefault(section, {})[key] = value
    return json.loads(json.dumps(sim.load_scene(raw, label=f"validate-model {changes}").params))


def parse_change(text: str) -> tuple[str, object]:
    """``SECTION.KEY=VALUE`` (VALUE a TOML value, bare strings allowed) → (``"section.key"``, value)."""
    import tomllib

    if "=" not in text or "." not in text.split("=", 1)[0]:
        raise InputError(f"--compare {text!r}: expected SECTION.KEY=VALUE, e.g. model.thermal_noise=on")
    key, raw = (s.strip() for s in text.split("=", 1))
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def parse_changes(text: str) -> dict:
    """One interpretation: ``SECTION.KEY=VALUE`` changes joined by ``+`` (``model.drag=stokes+model.
    lateral_boundaries=periodic``) → {``"section.key"``: value} (:func:`parse_change` for each)."""
    import re

    parts = re.split(r"\+(?=\s*[A-Za-z_]\w*\.[A-Za-z_]\w*\s*=)", text)
    return dict(parse_change(p) for p in parts)


def _label(changes: dict) -> str:
    return "+".join(f"{k}={v}" for k, v in changes.items())


def _thirds(profile: dict, lo: float, hi: float, column: str):
    """Mean of ``column`` over the outer thirds and the inner third of the wall [lo, hi] (bin centres)."""
    x = np.asarray(profile["position_um"], dtype=float)
    v = np.asarray(profile[column], dtype=float)
    t = (hi - lo) / 3
    inner = (x >= lo + t) & (x <= hi - t)
    outer = ((x >= lo) & (x < lo + t)) | ((x > hi - t) & (x <= hi))

    def mean(mask):
        vals = v[mask & np.isfinite(v)]
        return float(vals.mean()) if vals.size else None

    return mean(outer), mean(inner)


def _case_details(run_dir: Path) -> dict:
    from tomocompare.profile import measure

    r = measure(run_dir)
    s, p = r.summary, r.profile
    out = {"max_density": s.get("max_density"), "fwhm_deg": s.get("orientation_fwhm_deg"),
           "structure": s.get("structure"), "inner_border_ratio": s.get("inner_border_ratio")}
    lo, hi = s.get("wall_lo_um"), s.get("wall_hi_um")
    if lo is not None and hi is not None and hi > lo:
        out["border_density"], out["inner_density"] = _thirds(p, lo, hi, "density")
        out["border_fwhm_deg"], out["inner_fwhm_deg"] = _thirds(p, lo, hi, "orientation_fwhm_deg")
    out["profile_xi"] = [float(v) for v in p["reduced_position"]]
    out["profile_density"] = [float(v) for v in p["density"]]
    return out


def _percolation_travel(run_dir: Path) -> float | None:
    """Front travel (µm) at which the fraction of particles in the largest network first reaches 90 % of its
    maximum up to the jam (Fig. 5g: "complete percolation"; the compressed start may already span the box, so
    spanning alone does not mark it)."""
    from tomocompare.profile import measure_trajectory

    m = measure_trajectory(run_dir, orientation=False)
    jam = m.jam_frame if m.jam_frame is not None else len(m.frame) - 1
    frac = np.asarray(m.largest_network_fraction[: jam + 1], dtype=float)
    if not np.isfinite(frac).any():
        return None
    first = int(np.nonzero(frac >= 0.9 * np.nanmax(frac))[0][0])
    return float(m.interface_position_um[first])


#: Count times compared for the 30 % rule, in confirmation windows (``[stop] jam_window_um`` of each front's
#: travel) from the jam frame: one window before, the jam frame itself (the classification's), one after.
COUNT_OFFSETS_WINDOWS = (-1, 0, 1)


def _engulfed_around_jam(run_dir: Path) -> dict | None:
    """Engulfed fraction of the particles initially present at the jam frame shifted by each of
    :data:`COUNT_OFFSETS_WINDOWS` windows (clamped to the frames the run has); None when the run did not jam."""
    import sim

    traj = sim.open_trajectory(run_dir)
    jam, window = traj.jam_frame, traj.run_meta.get("jam_window_frames")
    if jam is None or not window:
        return None
    engulfed = traj.engulfed_fraction
    last = len(engulfed) - 1
    return {k: float(engulfed[min(max(jam + k * int(window), 0), last)]) for k in COUNT_OFFSETS_WINDOWS}


def _count_time_agreement(grid: dict) -> dict:
    """Per count offset: Fig. 4 points agreeing on every seed, and the median engulfed fraction of the runs
    that jammed, when the 30 % rule is counted that many windows from the jam frame."""
    from analysis import ENGULFED_THRESHOLD

    out = {k: {"n_agree": 0, "engulfed": []} for k in COUNT_OFFSETS_WINDOWS}
    for (_, v), ps in grid.items():
        shifted = [_engulfed_around_jam(Path(p["run_dir"])) if p["status"] in ("ok", "cached") else None for p in ps]
        for k in COUNT_OFFSETS_WINDOWS:
            classes = []
            for p, eng in zip(ps, shifted):
                if eng is None:  # no jam (engulfed as swept) or a failed point: its class as measured
                    classes.append(p.get("structure"))
                    continue
                out[k]["engulfed"].append(eng[k])
                classes.append("engulfed" if eng[k] > ENGULFED_THRESHOLD else "wall")
            out[k]["n_agree"] += all(_agrees(c, v) for c in classes)
    return {k: {"n_agree": d["n_agree"], "median_engulfed": float(np.median(d["engulfed"])) if d["engulfed"] else None}
            for k, d in out.items()}


def _cube_alignment(run_dir: Path) -> float | None:
    """Fraction of free cubes at the jam frame with a face normal within 10° of the wall normal (x)."""
    from ._run_dir import run_wall_table

    try:
        t = run_wall_table(run_dir)
    except InputError:
        return None
    if not all(c in t for c in ("qw", "qx", "qy", "qz")):
        return None
    from analysis import quaternion_to_matrix

    rot = quaternion_to_matrix(np.column_stack([t["qw"], t["qx"], t["qy"], t["qz"]]))
    cos_best = np.abs(rot[:, 0, :]).max(axis=1)  # the face normal (a body axis) closest to x
    free = np.asarray(t["engulfed"]) == 0 if "engulfed" in t else np.ones(len(t), bool)
    return float(np.mean(cos_best[free] >= np.cos(np.radians(10.0)))) if free.any() else None


def _captures_summary(run_dirs) -> dict:
    import csv

    causes, contact = {}, []
    for rd in run_dirs:
        path = Path(rd) / "captures.csv"
        info_path = Path(rd) / "run.json"
        if not path.exists() or not info_path.exists():
            continue
        jam_t = json.loads(info_path.read_text()).get("jam_time_s")
        with open(path, newline="") as fh:
            for row in csv.DictReader(fh):
                if jam_t is not None and float(row["time_s"]) > jam_t:
                    continue
                causes[row["cause"]] = causes.get(row["cause"], 0) + 1
                contact.append(float(row["contact_load_N"]) / float(row["limit_N"]))
    n = sum(causes.values())
    return {"n": n, "causes": {k: v / n for k, v in causes.items()} if n else {},
            "median_contact_over_limit": float(np.median(contact)) if contact else None}


def _grid(out_dir: Path, scale, seeds, changes, *, scheduler, n_workers, shape="platelet", only=None,
          velocities=None, fractions=None):
    """Sweep the grid (or the (φ, v) points ``only``) for every seed; {(φ, v): [point record per seed]}."""
    from tomocompare.phase_diagram import sweep

    vs = velocities or (GRID_VELOCITIES_UM_S if shape == "platelet" else CUBE_VELOCITIES_UM_S)
    fs = fractions or (GRID_VOLUME_FRACTIONS if shape == "platelet" else CUBE_VOLUME_FRACTIONS)
    groups = [(tuple(sorted({v for f, v in only if f == phi})), (phi,)) for phi in sorted({f for f, _ in only})] \
        if only else [(vs, fs)]
    radius = 4.0 if shape == "platelet" else None
    points = {}
    for seed in seeds:
        base = _base(scale, seed, shape, changes)
        radii = (radius if radius is not None else base["particles"]["radius_mean_um"],)
        for g_vs, g_fs in groups:
            pd = sweep(out_dir / f"seed{seed}", radii_um=radii, velocities_um_s=g_vs, volume_fractions=g_fs,
                       base=base, scheduler=scheduler, n_workers=n_workers,
                       title=f"{shape}s, scale {scale:g}, seed {seed} {changes or ''}")
            for p in pd.points:
                points.setdefault((p["volume_fraction"], p["front_velocity_um_s"]), []).append(dict(p, seed=seed))
    return points


def _mean_sd(values):
    v = [float(x) for x in values if x is not None]
    if not v:
        return None, None, 0
    return statistics.fmean(v), (statistics.stdev(v) if len(v) > 1 else 0.0), len(v)


def validate_model(out_dir, *, scale: float = 0.5, seeds=(1, 2, 3), compare=(), cubes: bool = True,
                   cases_only: bool = False, grid_velocities_um_s=GRID_VELOCITIES_UM_S,
                   grid_volume_fractions=GRID_VOLUME_FRACTIONS, scheduler: str | None = None,
                   n_workers: int | None = None, log=print) -> Validation:
    """Run the study's cases through the toolkit and write ``out_dir/VALIDATION.md``.

    Parameters
    ----------
    out_dir : path
        Output folder (sweeps under ``grid/``, ``cubes/``, ``compare-*/``; finished points are reused).
    scale : float
        Box edges × ``scale`` (1: the study's 50 × 100 × 50 µm³; 0.5: the half-size box).
    seeds : sequence of int
        Seeds (placement and any noise); every number is reported as mean ± sd over them.
    compare : sequence of (str, value) or of dict
        Interpretations, each the platelet grid (and the cubes) on the same seeds with scene changes: one
        (``("model.thermal_noise", "on")``) or several at once (``{"model.drag": "stokes",
        "model.lateral_boundaries": "periodic"}``).
    cubes : bool
        Also the cube cases (Fig. 6).
    grid_velocities_um_s, grid_volume_fractions : sequence of float
        The platelet grid (default the study's Fig. 4 grid used here).
    cases_only : bool
        Only the compact and slow platelet cases and the cube case φ 0.18 at 15 µm/s (a full-scale check in
        a fraction of the grid's time); no phase-diagram verdict.
    scheduler, n_workers
        Dask scheduler address or LocalCluster size (:func:`tomocompare.phase_diagram.sweep`).

    Returns
    -------
    Validation
    """
    seeds = [int(s) for s in seeds]
    if not seeds or not 0 < float(scale) <= 1:
        raise InputError(f"need at least one seed and 0 < scale <= 1, got seeds={seeds}, scale={scale}")
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("exists and is not a directory", file=out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    log(f"validate-model: platelet grid, scale {scale:g}, seeds {seeds}")
    only = (COMPACT_CASE, SLOW_CASE) if cases_only else None
    grid_axes = dict(velocities=tuple(grid_velocities_um_s), fractions=tuple(grid_volume_fractions))
    grid = _grid(out_dir / "grid", scale, seeds, {}, scheduler=scheduler, n_workers=n_workers, only=only, **grid_axes)
    cube_only = ((0.18, 15.0),) if cases_only else None

    def cube_rows_for(folder: str, changes: dict) -> dict:
        if not cubes:
            return {}
        pts = _grid(out_dir / folder, scale, seeds, changes, scheduler=scheduler, n_workers=n_workers, shape="cube",
                    only=cube_only)
        return {pt: [dict(p, aligned=_cube_alignment(Path(p["run_dir"]))) for p in ps] for pt, ps in pts.items()}

    cube_rows = cube_rows_for("cubes", {})
    compared = {}
    for change in compare:
        changes = dict(change) if isinstance(change, dict) else dict([change])
        label = _label(changes)
        log(f"validate-model: platelet grid{' and cubes' if cubes else ''} with {label}")
        pts = _grid(out_dir / f"compare-{label}", scale, seeds, changes, scheduler=scheduler,
                    n_workers=n_workers, only=only, **grid_axes)
        compared[label] = _Interpretation(pts, cube_rows_for(f"compare-{label}/cubes", changes), scale)
    log("validate-model: measuring the study's cases")
    default = _Interpretation(grid, cube_rows, scale)
    cases, travel, mechanism = default.cases, default.travel, default.mechanism
    results = {"scale": scale, "seeds": seeds, "grid": _jsonable(grid),
               "compare": {k: _jsonable(v.grid) for k, v in compared.items()},
               "compare_cubes": {k: _jsonable(v.cube_rows) for k, v in compared.items()},
               "compare_numbers": {k: v.numbers_json() for k, v in compared.items()},
               "count_times": {"defaults": default.count_times, **{k: v.count_times for k, v in compared.items()}},
               "cubes": _jsonable(cube_rows), "cases": cases, "percolation_travel_um": travel, "mechanism": mechanism}
    figures = _figures(out_dir, cases, grid)
    report = out_dir / "VALIDATION.md"
    with atomic_path(report) as tmp:
        tmp.write_text(_markdown(results, default, compared, figures, scale))
    with atomic_path(out_dir / "validation.json") as tmp:
        tmp.write_text(json.dumps(results, indent=1, default=float))
    return Validation(out_dir=out_dir, report=report, figures=figures, results=results)


class _Interpretation:
    """One interpretation's measurements: its platelet grid, cube rows, the study's cases and every number."""

    def __init__(self, grid: dict, cube_rows: dict, scale: float):
        self.grid, self.cube_rows = grid, cube_rows
        done = [(pt, p) for pt, ps in grid.items() for p in ps if p["status"] in ("ok", "cached")]
        self.cases = {name: [_case_details(Path(p["run_dir"])) for pt, p in done if pt == case]
                      for name, case in (("compact", COMPACT_CASE), ("slow", SLOW_CASE))}
        self.travel = [_percolation_travel(Path(p["run_dir"])) for pt, p in done if pt == COMPACT_CASE]
        self.mechanism = _captures_summary([p["run_dir"] for ps in grid.values() for p in ps])
        self.rows = _number_rows(self.cases, self.travel, cube_rows, scale)
        self.n_agree = sum(all(_agrees(p.get("structure"), v) for p in ps) for (_, v), ps in grid.items())
        self.count_times = _count_time_agreement(grid)

    def numbers_json(self) -> dict:
        return {name: {"mean": m, "sd": sd, "n": n, "within": ok} for name, _, _, _, m, sd, n, ok, _ in self.rows}


def _jsonable(points: dict) -> dict:
    return {f"phi={k[0]:g},v={k[1]:g}": v for k, v in points.items()}


def _expected(v: float) -> str:
    return "engulfed" if v >= STUDY_CRITICAL_VELOCITY_UM_S else "wall"


def _agrees(structure, v: float) -> bool:
    if structure is None:
        return False
    return (structure == "engulfed") == (_expected(v) == "engulfed")


def _fmt(m, sd=None, digits=2):
    if m is None:
        return "—"
    return f"{m:.{digits}f}" + (f" ± {sd:.{digits}f}" if sd is not None else "")


def _grid_table(points: dict) -> list[str]:
    lines = ["| φ | v (µm/s) | study | classes (per seed) | engulfed at jam | max density | agrees on every seed |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for (phi, v), ps in sorted(points.items()):
        classes = " / ".join(str(p.get("structure") or p["status"]) for p in ps)
        eng = _mean_sd(p.get("engulfed_fraction") for p in ps)
        md = _mean_sd(p.get("max_density") for p in ps)
        ok = all(_agrees(p.get("structure"), v) for p in ps)
        lines.append(f"| {phi:g} | {v:g} | {_expected(v)} | {classes} | {_fmt(*eng[:2])} | {_fmt(*md[:2])} | "
                     f"{'yes' if ok else '**no**'} |")
    return lines


def _number_rows(cases, travel, cube_rows, scale) -> list[tuple]:
    rows = []

    def add(name, values, note=""):
        m, sd, n = _mean_sd(values)
        ref, tol, src = STUDY[name]
        ok = None if m is None else abs(m - ref) <= tol
        if name == "cube max density" and m is not None:
            ok = m >= ref - tol
        if name == "compact FWHM (deg)" and m is not None:
            ok = m <= ref + tol
        rows.append((name, ref, tol, src, m, sd, n, ok, note))

    add("compact max density", [c.get("max_density") for c in cases["compact"]])
    add("compact FWHM (deg)", [c.get("fwhm_deg") for c in cases["compact"]])
    add("sandwich border density", [c.get("border_density") for c in cases["slow"]], "slow case")
    add("sandwich inner density", [c.get("inner_density") for c in cases["slow"]], "slow case")
    add("sandwich border FWHM (deg)", [c.get("border_fwhm_deg") for c in cases["slow"]], "slow case")
    add("sandwich inner FWHM (deg)", [c.get("inner_fwhm_deg") for c in cases["slow"]], "slow case")
    add("travel to full percolation (um)", travel if scale == 1 else [],  # 90 % of the largest network's maximum
        "" if scale == 1 else f"not compared at scale {scale:g} (the travel scales with the box)")
    add("cube max density", [max((p.get("max_density") or 0) for ps in cube_rows.values() for p in ps if p["seed"] == s)
                             for s in sorted({p["seed"] for ps in cube_rows.values() for p in ps})],
        "the densest cube case per seed")
    return rows


def _figures(out_dir: Path, cases: dict, grid: dict) -> list:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    for ax, (name, title, ref) in zip(axes, (("compact", "compact case (φ 0.18, 15 µm/s)", [(0.45, "study max 0.45")]),
                                             ("slow", "slow case (φ 0.18, 7 µm/s)",
                                              [(0.45, "study border 0.45"), (0.25, "study inner 0.25")]))):
        for i, c in enumerate(cases[name]):
            ax.plot(c["profile_xi"], c["profile_density"], lw=1.2, label=f"seed {i + 1}")
        for y, label in ref:
            ax.axhline(y, ls="--", c="k", lw=0.8)
            ax.text(ax.get_xlim()[0], y, " " + label, va="bottom", fontsize=8)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("reduced position ξ")
    axes[0].set_ylabel("solid fraction")
    if cases["compact"]:
        axes[0].legend(fontsize=8)
    fig.tight_layout()
    path = out_dir / "validation_profiles.png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    paths.append(path)
    return paths


def _cube_table(cube_rows: dict) -> list[str]:
    lines = ["| φ | v (µm/s) | classes | max density | face normal within 10° of x |", "| --- | --- | --- | --- | --- |"]
    for (phi, v), ps in sorted(cube_rows.items()):
        lines.append(f"| {phi:g} | {v:g} | {' / '.join(str(p.get('structure') or p['status']) for p in ps)} | "
                     f"{_fmt(*_mean_sd(p.get('max_density') for p in ps)[:2])} | "
                     f"{_fmt(*_mean_sd(p.get('aligned') for p in ps)[:2])} |")
    return lines


def _mechanism_line(mechanism: dict) -> list[str]:
    if not mechanism["n"]:
        return []
    return [f"{mechanism['n']} captures: " + ", ".join(f"{k} {v:.0%}" for k, v in sorted(mechanism["causes"].items()))
            + f"; median contact load of the other bodies / the body's limit (its drag at v_c): "
              f"{_fmt(mechanism['median_contact_over_limit'])}."]


def _interpretations_table(default, compared: dict) -> list[str]:
    """Every number of the study under every interpretation, side by side."""
    names = ["defaults"] + [f"`{k}`" for k in compared]
    interps = [default] + list(compared.values())
    lines = ["| quantity | study | " + " | ".join(names) + " |", "| --- | --- | " + " | ".join("---" for _ in names) + " |"]
    lines.append("| Fig. 4 points agreeing on every seed | all | "
                 + " | ".join(f"{i.n_agree} of {len(i.grid)}" for i in interps) + " |")
    for k, row in enumerate(default.rows):
        name, ref, tol = row[:3]
        cells = []
        for i in interps:
            _, _, _, _, m, sd, n, ok, _ = i.rows[k]
            cells.append("—" if m is None else _fmt(m, sd) + ("" if ok else " ✗"))
        lines.append(f"| {name} | {ref:g} ± {tol:g} | " + " | ".join(cells) + " |")
    lines.append("| median contact load / limit (captures before the jam) | — | "
                 + " | ".join(_fmt(i.mechanism["median_contact_over_limit"]) for i in interps) + " |")
    return lines


def _count_time_table(default, compared: dict) -> list[str]:
    """Fig. 4 agreement and the median engulfed fraction when the 30 % rule is counted around the jam."""
    names = {-1: "one window before the jam", 0: "at the jam frame (the classification's)", 1: "one window after"}
    interps = {"defaults": default, **{f"`{k}`": v for k, v in compared.items()}}
    lines = ["| interpretation | " + " | ".join(names[k] for k in COUNT_OFFSETS_WINDOWS) + " |",
             "| --- | " + " | ".join("---" for _ in COUNT_OFFSETS_WINDOWS) + " |"]
    for label, i in interps.items():
        cells = [f"{i.count_times[k]['n_agree']} of {len(i.grid)} (median engulfed "
                 f"{_fmt(i.count_times[k]['median_engulfed'])})" for k in COUNT_OFFSETS_WINDOWS]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def _markdown(results, default, compared, figures, scale) -> str:
    import sim

    grid, cube_rows = default.grid, default.cube_rows
    defaults = sim.load_scene({"name": "d"}).params["model"]
    seeds = results["seeds"]
    n_walls = default.n_agree
    cases_only = set(grid) <= {COMPACT_CASE, SLOW_CASE}
    lines = [f"# The model next to the study (scale {scale:g}, seeds {', '.join(map(str, seeds))})", "",
             f"Made by `tomocompare validate-model --scale {scale:g} --seeds {len(seeds)}"
             + "".join(f" --compare {k}" for k in compared) + (" --cases-only" if set(grid) <= {COMPACT_CASE, SLOW_CASE}
                                                              else "") + "`. Model defaults: engulfment "
             f"`{defaults['engulfment']}`, thermal noise `{defaults['thermal_noise']}`, drag `{defaults['drag']}`, lateral "
             f"boundaries `{defaults['lateral_boundaries']}`, structure measured at the jam frame (30 % of the "
             "particles initially present, counted there).",
             "", (f"**Phase diagram (Fig. 4): {n_walls} of {len(grid)} grid points agree with the study on every seed.**"
                  if not cases_only else "**The study's cases only (no phase-diagram verdict).**"),
             "", "## Fig. 4 — class at every grid point (platelets, R = 4 µm)", ""]
    lines += _grid_table(grid)
    lines += ["", "Study: lamellar walls (compact or sandwich) below the critical velocity (~40 µm/s), engulfed from "
                  "there. Classes: engulfed when more than 30 % of the particles initially present were engulfed at "
                  "the jam frame; sandwich when the inner third of the wall is < 0.8 × as dense as the outer thirds.",
              "", "## The study's numbers", "",
              "| quantity | study | tolerance | model (mean ± sd) | seeds | within | source / note |",
              "| --- | --- | --- | --- | --- | --- | --- |"]
    for name, ref, tol, src, m, sd, n, ok, note in default.rows:
        verdict = "—" if ok is None else ("yes" if ok else "**no**")
        lines.append(f"| {name} | {ref:g} | ±{tol:g} | {_fmt(m, sd)} | {n} | {verdict} | {src}"
                     f"{'; ' + note if note else ''} |")
    if cube_rows:
        lines += ["", "## Fig. 6 — cubes", ""] + _cube_table(cube_rows)
    lines += ["", "## Where the capturing force comes from (captures.csv, before the jam, all grid runs)", ""]
    lines += _mechanism_line(default.mechanism)
    if compared:
        lines += ["", "## Every interpretation, number by number", "",
                  "Each column is the same grid and seeds with its scene keys changed (mean ± sd over seeds; ✗: "
                  "outside the study's tolerance).", ""]
        lines += _interpretations_table(default, compared)
    lines += ["", "## When the 30 % is counted", "",
              "The study does not say at which moment \"30 % of the particles initially present\" is counted. The "
              "classification counts at the jam frame (the first frame of φ_free's maximum). Counted one "
              "confirmation window (`[stop] jam_window_um` of each front's travel) earlier or later, from the same "
              "runs: Fig. 4 points agreeing on every seed, and the median engulfed fraction of the runs that jammed.",
              ""]
    lines += _count_time_table(default, compared)
    for label, interp in compared.items():
        lines += ["", f"## Interpretation: `{label}` ({interp.n_agree} of {len(interp.grid)} grid points agree on "
                      "every seed)", ""]
        lines += _grid_table(interp.grid)
        if interp.cube_rows:
            lines += ["", "Cubes:", ""] + _cube_table(interp.cube_rows)
        lines += [""] + _mechanism_line(interp.mechanism)
    lines += ["", "## Why the numbers that miss, miss", "",
              "The reasons, measured on these runs, are in the repository's `docs/model.md`: \"Why the model engulfs "
              "below v_c\" (collective capture: a body carrying m others is engulfed once (m + 1)·v > v_c, "
              "captures.csv), \"The 30 % rule is ill-conditioned in this model\" (the table above), \"Drag: free "
              "draining against Stokes\" (turning against capture) and \"What the interpretations tried rule out\"."]
    lines += ["", "## Figures", ""] + [f"![{p.stem}]({p.name})" for p in figures]
    lines += ["", "Per-seed phase diagrams: `grid/seed*/phase_diagram.png`; every run directory under "
                  "`grid/seed*/points/`."]
    return "\n".join(lines) + "\n"
