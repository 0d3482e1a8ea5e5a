"""Benchmarks of sim: orchestration overhead vs raw LAMMPS, settings vs error, study scale.

    .venv/bin/python benchmarks/bench_simulate.py --quick     # < 3 minutes: overhead, MPI, settings (reference ×300, dt 40 µs)
    .venv/bin/python benchmarks/bench_simulate.py             # + every setting (dt, mass scaling, skin, frames, ranks)
    .venv/bin/python benchmarks/bench_simulate.py --study     # + 800-platelet (≈42k spheres) run, --study-steps N
    .venv/bin/python benchmarks/bench_simulate.py --json benchmarks/results_simulate.json   # + the rows

Prints one line per measurement: time and error together, ratio to the baseline measured in the same run.
The settings section gives the Pareto rows (wall time of sim.run against the error at the jam frame of a
compacting run); ``--json`` writes them, then one row per other section (no error), with
``_common.write_rows``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("TOMOCOMPARE_PROGRESS", "0")

import sim  # noqa: E402
from analysis import InputError  # noqa: E402
from sim._run import Model, prepare_run  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from _common import write_rows  # noqa: E402


def overhead(tmp: Path, n_steps: int, *, n_platelets: int = 60, checkpoint_every=(1, 10)) -> dict:
    """Sphere-steps/s of sim.run (chunks, gathers, engulfment check, guards, frames) vs one raw `run N`.

    Same spheres, pair table, fronts and walls; v_c = 1e4 µm/s so that nobody is engulfed in either run
    and both integrate the same system. Best of two runs each (the machine is shared). sim.run is timed
    with each ``[output] checkpoint_every_frames`` of ``checkpoint_every`` (a frame every 1000 steps; the
    default is 10, 1 is the runner before it).
    """
    raw_scene = {"name": "overhead", "particles": {"shape": "platelet", "n": n_platelets},
                 "box": {"size_um": [30.0, 40.0, 30.0]}, "fronts": {"speed_um_s": 25.0},
                 "model": {"critical_velocity_um_s": 1e4}, "initial": {"dilute_fraction": 0.15},
                 "integration": {"stability_check": False},  # v_c = 1e4: δ is tiny, nobody engulfed
                 "output": {"frame_interval_s": 0.02}, "stop": {"max_time_s": 10.0}}
    scene = sim.load_scene(raw_scene)
    prepare_run(scene, tmp / "raw")
    m = Model(tmp / "raw", log=False)
    try:
        m.create()
        m.compress()
        m.start_production()
        m.cmd("run 0")
        raws = []
        for _ in range(2):  # best of two: the machine is shared
            t = time.perf_counter()
            m.cmd(f"run {n_steps}")
            raws.append(time.perf_counter() - t)
        raw = min(raws)
        n_atoms = m.n_atoms
    finally:
        m.close()
    out = {"n_spheres": n_atoms, "raw_s": raw, "raw_sphere_steps_per_s": n_atoms * n_steps / raw}
    for every in checkpoint_every:
        sc = sim.load_scene({**raw_scene, "output": {**raw_scene["output"], "checkpoint_every_frames": every}})
        runs = [sim.run(sc, tmp / f"ours{every}_{i}", max_steps=n_steps) for i in range(2)]
        res = min(runs, key=lambda r: r.meta["production_wall_s_last_call"])
        ours = res.meta["production_wall_s_last_call"]
        steps = res.meta["production_steps_last_call"]
        row = {"steps": steps, "ours_s": ours, "ours_sphere_steps_per_s": n_atoms * steps / ours,
               "engulfed_fraction": res.engulfed_fraction}
        row["ratio"] = row["ours_sphere_steps_per_s"] / out["raw_sphere_steps_per_s"]
        out[f"checkpoint_every_{every}"] = row
        print(f"overhead: {n_atoms} spheres, {steps} steps, checkpoint every {every} frame(s): sim.run "
              f"{row['ours_sphere_steps_per_s']:.3g} sphere-steps/s, raw LAMMPS {out['raw_sphere_steps_per_s']:.3g}; "
              f"ratio {row['ratio']:.3f} (goal >= 0.9); engulfed {res.engulfed_fraction:.2f} (expected 0)", flush=True)
    out["ratio"] = out[f"checkpoint_every_{checkpoint_every[0]}"]["ratio"]
    return out


def mpi_vs_serial(tmp: Path, n_steps: int, *, n_platelets: int = 150) -> dict:
    """ms/step of the same run serial and on 2 MPI ranks (the wheel's mpiexec), measured back to back.

    Placed directly in the final box (envelope fraction 0.10 < dilute_fraction): no compression to pay.
    """
    scene = sim.load_scene({"name": "mpi", "particles": {"shape": "platelet", "n": n_platelets},
                            "box": {"size_um": [40.0, 60.0, 40.0]}, "fronts": {"speed_um_s": 25.0},
                            "initial": {"dilute_fraction": 0.12},
                            "output": {"frame_interval_s": 0.02}, "stop": {"max_time_s": 10.0}})
    out = {}
    for n_procs in (1, 2):
        try:
            res = sim.run(scene, tmp / f"np{n_procs}", max_steps=n_steps, n_procs=n_procs)
        except sim.SimulationError as exc:
            print(f"mpi: {n_procs} rank(s): FAILED {exc}", flush=True)
            out[f"np{n_procs}_failed"] = str(exc)
            return out
        ms = res.meta["production_wall_s_last_call"] / res.meta["production_steps_last_call"] * 1e3
        out[f"np{n_procs}_ms_per_step"] = ms
        out["n_spheres"] = res.meta["n_spheres"]
    print(f"mpi: {out['n_spheres']} spheres: serial {out['np1_ms_per_step']:.2f} ms/step, 2 MPI ranks "
          f"{out['np2_ms_per_step']:.2f} ms/step (speed-up {out['np1_ms_per_step'] / out['np2_ms_per_step']:.2f}x)",
          flush=True)
    return out


#: The compacting scene of the settings study: the `small` preset (body rule, stop at jam) with the fronts at
#: 15 µm/s, where it compacts into a wall and jams (frame 15, t = 0.30 s, 33 % engulfed; ≈ 14 s serial).
SETTINGS_SPEED_UM_S = 15.0
#: Reference integration (conservative: mass scaling ×100, dt/τ = 0.29); --quick: ×300, dt/τ = 0.24.
REFERENCE = {"mass_scale": 100.0, "timestep_s": 2e-6}
QUICK_REFERENCE = {"mass_scale": 300.0, "timestep_s": 5e-6}
#: One parameter at a time from the default (mass_scale 1000, dt 20 µs, chunk 20, skin 0.3 σ, preset frames, 1 rank).
SWEEPS = {"timestep_us": [10.0, 40.0, 60.0], "mass_scale": [300.0, 3000.0], "neighbor_skin_sigma": [0.1, 0.5],
          "frame_interval_x": [0.5, 4.0], "ranks": [2]}
QUICK_SWEEPS = {"timestep_us": [40.0]}
ERROR_METRIC = "relative max-density error at the jam frame"
def _jam_metrics(res) -> dict:
    """The jam frame (else the final state) of a run measured by ``profile.measure``, plus the jam's time."""
    import tomocompare.profile as P

    summary = P.measure(res.run_dir).summary
    return {"max_density": summary["max_density"], "fwhm_deg": summary["orientation_fwhm_deg"],
            "S": summary["order_parameter_S"], "engulfed_fraction": summary["engulfed_fraction"],
            "jam_frame": res.jam_frame, "jam_time_s": res.meta.get("jam_time_s"), "stop_reason": res.stop_reason,
            "steps": res.steps, "n_spheres": res.meta["n_spheres"],
            "production_wall_s": res.meta.get("production_wall_s_last_call")}


def _state_at(run_dir: Path, time_s: float, tolerance_s: float) -> dict:
    """Max density, S and engulfed fraction of the frame nearest ``time_s`` (None when the run has no frame
    within ``tolerance_s`` of it)."""
    import numpy as np

    import tomocompare.profile as P

    tr = sim.open_trajectory(run_dir)
    i = int(np.argmin(np.abs(tr.times_s - time_s)))
    if abs(tr.times_s[i] - time_s) > tolerance_s:
        return {"max_density": None, "S": None, "engulfed_fraction": None}
    frame = tr.frame(i)
    summary = P.measure(frame).summary
    return {"max_density": summary["max_density"], "S": summary["order_parameter_S"],
            "engulfed_fraction": float(np.mean(frame["engulfed"]))}


def _diff(a, b):
    return None if a is None or b is None else a - b


def _mean(values):
    vals = [v for v in values if v is not None]
    return statistics.fmean(vals) if vals else None


def _sd(values):
    vals = [v for v in values if v is not None]
    return statistics.stdev(vals) if len(vals) > 1 else None


def settings(tmp: Path, *, quick: bool = False, seeds=(1,), sweeps: dict | None = None) -> list[dict]:
    """Pareto rows (wall time against error) of the integration and output settings on a compacting run.

    Scene: the ``small`` preset with the fronts at ``SETTINGS_SPEED_UM_S`` (compacts, then jams; the run stops
    at the jam). Each setting changes one parameter of the default; its error is measured at the jam frame
    against a conservative reference run (``REFERENCE``) of the same seed (placement and thermal noise), then
    averaged over ``seeds``. The default runs first and last for every seed (its spread shows the machine's
    noise); ``baseline_time_s`` is the mean of the default's runs, ``ratio`` = baseline / this setting's mean.
    ``error`` = |mean over seeds of the relative max-density difference at the jam frame| (None for the
    reference's own row, and for settings whose every run failed).
    ``sweeps`` maps a swept parameter (keys of ``SWEEPS``) to its values (default ``SWEEPS``, or
    ``QUICK_SWEEPS`` with ``quick``).
    """
    frame_s = sim.preset("small").params["output"]["frame_interval_s"]
    ref_integ = QUICK_REFERENCE if quick else REFERENCE
    plan = [("reference", f"f={ref_integ['mass_scale']:g} dt={ref_integ['timestep_s'] * 1e6:g}us",
             {"integration": ref_integ}, {}), ("default", "repeat 1", {}, {})]
    for case, values in (sweeps or (QUICK_SWEEPS if quick else SWEEPS)).items():
        for v in values:
            change, kw = {}, {}
            if case == "timestep_us":
                change = {"integration": {"timestep_s": v * 1e-6}}
            elif case == "mass_scale":
                change = {"integration": {"mass_scale": v}}
            elif case == "neighbor_skin_sigma":  # σ = 1 µm
                change = {"integration": {"neighbor_skin_um": v * sim.preset("small").params["model"][
                    "sphere_diameter_um"]}}
            elif case == "frame_interval_x":
                change = {"output": {"frame_interval_s": v * frame_s}}
            elif case == "ranks":
                kw = {"n_procs": int(v)}
            else:
                raise ValueError(f"unknown sweep {case!r}; known: {', '.join(SWEEPS)}")
            plan.append((case, f"{v:g}", change, kw))
    plan.append(("default", "repeat 2", {}, {}))

    def one(label: str, scene, *, n_procs: int = 1) -> dict:
        run_dir = tmp / "settings" / label.replace(" ", "_").replace("=", "")
        t = time.perf_counter()
        try:
            res = sim.run(scene, run_dir, n_procs=n_procs)
        except (sim.SimulationError, InputError) as exc:
            print(f"settings: {label}: FAILED {exc}", flush=True)
            return {"failed": str(exc), "wall_s": time.perf_counter() - t}
        wall = time.perf_counter() - t
        return {**_jam_metrics(res), "wall_s": wall, "run_dir": res.run_dir}

    per_seed = {}  # (case, setting) -> [metrics of each seed]
    for seed in seeds:
        base = sim.preset("small").replace(fronts={"speed_um_s": SETTINGS_SPEED_UM_S}, seed=seed)
        for case, setting, change, kw in plan:
            label = f"seed{seed} {case}={setting}"
            met = one(label, base.replace(**change) if change else base, **kw)
            met["seed"] = seed
            per_seed.setdefault((case, setting), []).append(met)
            if "failed" not in met:
                print(f"settings: {label}: {met['wall_s']:.1f} s, {met['steps']} steps, stop {met['stop_reason']}, "
                      f"jam frame {met['jam_frame']} t={_fmt(met['jam_time_s'])}; at jam: max density "
                      f"{met['max_density']:.3f}, S {met['S']:+.3f}, engulfed {met['engulfed_fraction']:.2f}",
                      flush=True)

    refs = {m["seed"]: m for m in per_seed[plan[0][:2]]}
    failed = [s for s, m in refs.items() if "failed" in m]
    if failed:
        raise sim.SimulationError(f"the reference run failed for seeds {failed}: {refs[failed[0]]['failed']}")
    ref_at = {s: _state_at(m["run_dir"], m["jam_time_s"], 0.5 * frame_s) if m["jam_time_s"] is not None else None
              for s, m in refs.items()}
    default_walls = [m["wall_s"] for (c, _), ms in per_seed.items() if c == "default" for m in ms if "failed" not in m]
    baseline_s = _mean(default_walls)
    rows = []
    for (case, setting), mets in per_seed.items():
        seed_rows = []
        for met in mets:
            met = dict(met)
            run_dir = met.pop("run_dir", None)
            if "failed" in met:
                seed_rows.append(met)
                continue
            ref = refs[met["seed"]]
            met.update(d_max_density_rel=(met["max_density"] - ref["max_density"]) / ref["max_density"],
                       d_S=_diff(met["S"], ref["S"]), d_fwhm_deg=_diff(met["fwhm_deg"], ref["fwhm_deg"]),
                       d_engulfed_fraction=_diff(met["engulfed_fraction"], ref["engulfed_fraction"]),
                       d_jam_time_s=_diff(met["jam_time_s"], ref["jam_time_s"]))
            ra = ref_at[met["seed"]]
            if ra is not None:  # the same instant in both runs: insensitive to where the jam is called
                at = _state_at(run_dir, ref["jam_time_s"], 0.5 * frame_s)
                d_density = _diff(at["max_density"], ra["max_density"])
                met.update(d_max_density_rel_at_ref_jam_time=None if d_density is None else d_density / ra["max_density"],
                           d_S_at_ref_jam_time=_diff(at["S"], ra["S"]),
                           d_engulfed_fraction_at_ref_jam_time=_diff(at["engulfed_fraction"], ra["engulfed_fraction"]))
            seed_rows.append(met)
        ok = [m for m in seed_rows if "failed" not in m]
        time_s = _mean([m["wall_s"] for m in seed_rows])
        row = {"stage": "simulate", "case": case, "setting": setting, "time_s": time_s, "error": None,
               "error_metric": ERROR_METRIC, "baseline_time_s": baseline_s,
               "ratio": None if baseline_s is None or not time_s else baseline_s / time_s,
               "n_seeds": len(seed_rows), "n_failed": len(seed_rows) - len(ok),
               "n_no_jam": sum(m["jam_frame"] is None for m in ok)}
        if ok:
            rel = [m["d_max_density_rel"] for m in ok]
            row["error"] = None if case == "reference" else abs(_mean(rel))  # the reference: not a Pareto point
            row["error_sd_over_seeds"] = _sd(rel)
            for key in ("d_max_density_rel", "d_S", "d_fwhm_deg", "d_engulfed_fraction", "d_jam_time_s",
                        "d_max_density_rel_at_ref_jam_time", "d_S_at_ref_jam_time",
                        "d_engulfed_fraction_at_ref_jam_time", "max_density", "S", "engulfed_fraction",
                        "jam_time_s", "steps"):
                row[key] = _mean([m.get(key) for m in ok])
        else:
            row["failed"] = seed_rows[0]["failed"]
        row["per_seed"] = seed_rows
        rows.append(row)
        print(f"settings: {case} {setting}: {_fmt(time_s)} s (ratio {_fmt(row['ratio'])}), {len(ok)}/{len(seed_rows)} "
              f"seeds ran, {row['n_no_jam']} without a jam; vs reference (mean over seeds): max density at jam "
              f"{_fmt(row.get('d_max_density_rel'))} (sd {_fmt(row.get('error_sd_over_seeds'))}), ΔS "
              f"{_fmt(row.get('d_S'))}, Δ engulfed {_fmt(row.get('d_engulfed_fraction'))}, Δ jam time "
              f"{_fmt(row.get('d_jam_time_s'))} s; at the reference's jam time: Δ max density "
              f"{_fmt(row.get('d_max_density_rel_at_ref_jam_time'))}, Δ engulfed "
              f"{_fmt(row.get('d_engulfed_fraction_at_ref_jam_time'))}", flush=True)
    return rows


def cases(tmp: Path, scale: float, names=None, engulfment: str = "body", at_jam: bool = True) -> list[dict]:
    """The study's cases (presets) in a box scaled by ``scale`` per axis, run until jammed (``at_jam``) or to the
    end; the final frame and the jam frame (``profile.measure`` of the run directory) measured by profile."""
    import tomocompare.profile as P

    rows = []
    for name in names or [n for n in sim.list_presets() if n != "small"]:
        base = sim.preset(name)
        size = [v * scale for v in base.box_size_um]
        t = time.perf_counter()
        try:
            res = sim.run(base.replace(box={"size_um": size}, model={"engulfment": engulfment},
                                       stop={"at_jam": at_jam}), tmp / f"case-{name}-{engulfment}")
        except sim.SimulationError as exc:
            print(f"case {name}: FAILED {exc}", flush=True)
            rows.append({"case": name, "failed": str(exc)})
            continue
        wall = time.perf_counter() - t
        tr = sim.open_trajectory(res.run_dir)
        first = P.measure(tr.frame(0)).summary
        summ = P.measure(tr.frame(-1)).summary
        at = P.measure(res.run_dir).summary  # the jam frame when there is one
        row = {"case": name, "engulfment": engulfment, "box_um": size, "n_bodies": res.meta["n_bodies"], "n_spheres": res.meta["n_spheres"],
               "volume_fraction": res.meta["volume_fraction"], "stop_reason": res.stop_reason, "wall_s": wall,
               "max_density": summ["max_density"], "mean_density": summ["mean_density"],
               "inner_border_ratio": summ["inner_border_ratio"], "fwhm_deg": summ["orientation_fwhm_deg"],
               "S_initial": first["order_parameter_S"], "S_final": summ["order_parameter_S"],
               "engulfed_fraction": res.engulfed_fraction, "structure": summ["structure"],
               "engulfed_half_time_s": _half_time(tr), "steps": res.steps, "jam_frame": res.jam_frame,
               "jam_time_s": res.meta.get("jam_time_s"), "engulfed_fraction_at_jam": res.meta.get("engulfed_fraction_at_jam"),
               "max_density_at_jam": at["max_density"], "S_at_jam": at["order_parameter_S"],
               "fwhm_deg_at_jam": at["orientation_fwhm_deg"], "structure_at_jam": at["structure"]}
        rows.append(row)
        print(f"case {name} (box {size}): " + ", ".join(f"{k}={_fmt(v)}" for k, v in row.items()
                                                        if k not in ("case", "box_um")), flush=True)
    return rows


def _fmt(v):
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def _half_time(tr):
    import numpy as np

    e = tr.engulfed_fraction
    i = int(np.argmax(e >= 0.5)) if (e >= 0.5).any() else None
    return None if i is None else float(tr.times_s[i])


def study(tmp: Path, n_steps: int, n_procs: int) -> dict:
    """The study's scale: platelets-18-15 (≈ 800 platelets, ≈ 42k spheres), ``n_steps`` production steps."""
    t = time.perf_counter()
    res = sim.run(sim.preset("platelets-18-15"), tmp / "study", max_steps=n_steps, n_procs=n_procs)
    wall = time.perf_counter() - t
    m = res.meta
    n = m["n_spheres"]
    per_step = m["production_wall_s_last_call"] / m["production_steps_last_call"]
    full_steps = 25.0 / 15.0 / 2e-5
    out = {"n_bodies": m["n_bodies"], "n_spheres": n, "np": n_procs, "wall_s": wall,
           "compression": m.get("compression"), "ms_per_step": per_step * 1e3,
           "sphere_steps_per_s": n / per_step, "engulfed_fraction": res.engulfed_fraction,
           "extrapolated_full_run_min": full_steps * per_step / 60}
    print(f"study scale: {m['n_bodies']} platelets, {n} spheres, np={n_procs}: {per_step * 1e3:.2f} ms/step "
          f"({n / per_step:.3g} sphere-steps/s); compression {m.get('compression')}; wall {wall:.0f} s for "
          f"{m['production_steps_last_call']} steps; full run (25 µm at 15 µm/s, dt 20 µs, {full_steps:.0f} steps) "
          f"≈ {out['extrapolated_full_run_min']:.0f} min", flush=True)
    return out


def _parse_sweeps(specs: list[str]) -> dict:
    """``["timestep_us=40,60", "ranks"]`` → ``{"timestep_us": [40.0, 60.0], "ranks": [2]}``."""
    out = {}
    for spec in specs:
        name, _, values = spec.partition("=")
        if name not in SWEEPS:
            raise SystemExit(f"--sweep {spec}: unknown parameter {name!r}; known: {', '.join(SWEEPS)}")
        out[name] = [float(v) for v in values.split(",")] if values else SWEEPS[name]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer settings, shorter overhead runs (< 3 minutes)")
    ap.add_argument("--study", action="store_true", help="also the study-scale run")
    ap.add_argument("--cases", action="store_true", help="the study's cases at a reduced scale (--scale)")
    ap.add_argument("--only-cases", action="store_true", help="only the cases")
    ap.add_argument("--scale", type=float, default=0.5, help="box scale of --cases")
    ap.add_argument("--engulfment", default="body", choices=["sphere", "body"], help="rule for --cases")
    ap.add_argument("--run-on", action="store_true", help="--cases: do not stop at jamming ([stop] at_jam = false)")
    ap.add_argument("--case", action="append", help="only these presets (repeatable)")
    ap.add_argument("--seeds", type=int, default=1, help="settings: seeds 1..N, errors paired by seed and averaged")
    ap.add_argument("--sweep", action="append", metavar="NAME[=V,V]",
                    help=f"settings: only this swept parameter (repeatable; {', '.join(SWEEPS)}), optionally its values")
    ap.add_argument("--only-settings", action="store_true", help="only the settings section")
    ap.add_argument("--study-steps", type=int, default=2000)
    ap.add_argument("--np", type=int, default=1)
    ap.add_argument("--json", help="write the numbers here")
    a = ap.parse_args(argv)
    results = {}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if a.only_cases:
            results["cases"] = cases(tmp, a.scale, a.case, a.engulfment, not a.run_on)
            if a.json:
                Path(a.json).write_text(json.dumps(results, indent=1, default=str))
            return 0
        results["settings"] = settings(tmp, quick=a.quick, seeds=range(1, a.seeds + 1),
                                       sweeps=_parse_sweeps(a.sweep) if a.sweep else None)
        if a.only_settings:
            write_rows(results["settings"], a.json)
            return 0
        results["overhead"] = overhead(tmp, 3000 if a.quick else 5000)
        results["mpi"] = mpi_vs_serial(tmp, 500 if a.quick else 2000)
        if a.cases:
            results["cases"] = cases(tmp, a.scale, a.case, a.engulfment, not a.run_on)
        if a.study:
            results["study"] = study(tmp, a.study_steps, a.np)
    if a.json:
        extra = [{"stage": "simulate", "case": k, "setting": "", **(v if isinstance(v, dict) else {"rows": v})}
                 for k, v in results.items() if k != "settings"]  # no time/error: not plotted
        write_rows(results["settings"] + extra, a.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
