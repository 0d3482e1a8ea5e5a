"""Benchmarks of sim: orchestration overhead vs raw LAMMPS, settings vs error, study scale.

    .venv/bin/python benchmarks/bench_simulate.py --quick     # < 2 minutes: overhead ratio
    .venv/bin/python benchmarks/bench_simulate.py             # + time step / chunk / mass-scaling study (small preset)
    .venv/bin/python benchmarks/bench_simulate.py --study     # + 800-platelet (≈42k spheres) run, --study-steps N

Prints one line per measurement: time and error together, ratio to the baseline measured in the same run.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("TOMOCOMPARE_PROGRESS", "0")

import sim  # noqa: E402
from sim._run import Model, prepare_run  # noqa: E402


def overhead(tmp: Path, n_steps: int, *, n_platelets: int = 60) -> dict:
    """Sphere-steps/s of sim.run (chunks, gathers, engulfment check, guards, frames) vs one raw `run N`.

    Same spheres, pair table, fronts and walls; v_c = 1e4 µm/s so that nobody is engulfed in either run
    and both integrate the same system. Best of two runs each (the machine is shared).
    """
    scene = sim.load_scene({"name": "overhead", "particles": {"shape": "platelet", "n": n_platelets},
                            "box": {"size_um": [30.0, 40.0, 30.0]}, "fronts": {"speed_um_s": 25.0},
                            "model": {"critical_velocity_um_s": 1e4}, "initial": {"dilute_fraction": 0.15},
                            "output": {"frame_interval_s": 0.02}, "stop": {"max_time_s": 10.0}})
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
    runs = [sim.run(scene, tmp / f"ours{i}", max_steps=n_steps) for i in range(2)]
    res = min(runs, key=lambda r: r.meta["production_wall_s_last_call"])
    ours = res.meta["production_wall_s_last_call"]
    steps = res.meta["production_steps_last_call"]
    out = {"n_spheres": n_atoms, "steps": steps, "raw_s": raw, "ours_s": ours,
           "raw_sphere_steps_per_s": n_atoms * n_steps / raw, "ours_sphere_steps_per_s": n_atoms * steps / ours,
           "engulfed_fraction": res.engulfed_fraction}
    out["ratio"] = out["ours_sphere_steps_per_s"] / out["raw_sphere_steps_per_s"]
    print(f"overhead: {n_atoms} spheres, {steps} steps: sim.run {out['ours_sphere_steps_per_s']:.3g} sphere-steps/s, "
          f"raw LAMMPS {out['raw_sphere_steps_per_s']:.3g}; ratio {out['ratio']:.3f} (goal >= 0.9); "
          f"engulfed {res.engulfed_fraction:.2f} (expected 0)", flush=True)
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
        res = sim.run(scene, tmp / f"np{n_procs}", max_steps=n_steps, n_procs=n_procs)
        ms = res.meta["production_wall_s_last_call"] / res.meta["production_steps_last_call"] * 1e3
        out[f"np{n_procs}_ms_per_step"] = ms
        out["n_spheres"] = res.meta["n_spheres"]
    print(f"mpi: {out['n_spheres']} spheres: serial {out['np1_ms_per_step']:.2f} ms/step, 2 MPI ranks "
          f"{out['np2_ms_per_step']:.2f} ms/step (speed-up {out['np1_ms_per_step'] / out['np2_ms_per_step']:.2f}x)",
          flush=True)
    return out


def _final_metrics(run_dir: Path) -> dict:
    import tomocompare.profile as P

    tr = sim.open_trajectory(run_dir)
    last = tr.frame(-1)
    summary = P.measure(last).summary
    return {"max_density": summary["max_density"], "fwhm_deg": summary["orientation_fwhm_deg"],
            "S": summary["order_parameter_S"], "engulfed_fraction": float(last["engulfed"].mean()),
            "n_frames": tr.n_frames, "time_s": float(tr.times_s[-1])}


def settings(tmp: Path) -> list[dict]:
    """Time step, chunk length and mass scaling against the final state of the `small` preset."""
    base = sim.preset("small")
    cases = [("reference f=100 dt=2us chunk=20", {"mass_scale": 100.0, "timestep_s": 2e-6, "chunk_steps": 20}),
             ("f=1000 dt=10us chunk=20", {"mass_scale": 1000.0, "timestep_s": 1e-5, "chunk_steps": 20}),
             ("f=1000 dt=20us chunk=20 (default)", {"mass_scale": 1000.0, "timestep_s": 2e-5, "chunk_steps": 20}),
             ("f=1000 dt=20us chunk=50", {"mass_scale": 1000.0, "timestep_s": 2e-5, "chunk_steps": 50}),
             ("f=1000 dt=40us chunk=20", {"mass_scale": 1000.0, "timestep_s": 4e-5, "chunk_steps": 20}),
             ("f=10000 dt=100us chunk=20", {"mass_scale": 10000.0, "timestep_s": 1e-4, "chunk_steps": 20})]
    rows = []
    ref = None
    for label, integ in cases:
        t = time.perf_counter()
        try:
            res = sim.run(base.replace(integration=integ), tmp / label.split()[0].replace("=", "") / label.replace(" ", "_"))
            wall = time.perf_counter() - t
            met = _final_metrics(res.run_dir)
        except sim.SimulationError as exc:
            print(f"settings: {label}: FAILED {exc}", flush=True)
            rows.append({"label": label, "failed": str(exc)})
            continue
        met.update(label=label, wall_s=wall, steps=res.steps)
        if ref is None:
            ref = met
        dd = (met["max_density"] - ref["max_density"]) / ref["max_density"]
        df = (None if met["fwhm_deg"] is None or ref["fwhm_deg"] is None else met["fwhm_deg"] - ref["fwhm_deg"])
        met.update(d_density_rel=dd, d_fwhm_deg=df, d_engulfed=met["engulfed_fraction"] - ref["engulfed_fraction"],
                   speedup=ref["wall_s"] / wall)
        rows.append(met)
        print(f"settings: {label}: {wall:.1f} s ({met['speedup']:.1f}x ref), {res.steps} steps; max density "
              f"{met['max_density']:.3f} ({dd:+.1%}), FWHM {met['fwhm_deg']} (Δ {df}), engulfed "
              f"{met['engulfed_fraction']:.2f} (Δ {met['d_engulfed']:+.2f}), S {met['S']:+.2f}", flush=True)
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="overhead only (< 2 minutes)")
    ap.add_argument("--study", action="store_true", help="also the study-scale run")
    ap.add_argument("--cases", action="store_true", help="the study's cases at a reduced scale (--scale)")
    ap.add_argument("--only-cases", action="store_true", help="only the cases")
    ap.add_argument("--scale", type=float, default=0.5, help="box scale of --cases")
    ap.add_argument("--engulfment", default="body", choices=["sphere", "body"], help="rule for --cases")
    ap.add_argument("--run-on", action="store_true", help="--cases: do not stop at jamming ([stop] at_jam = false)")
    ap.add_argument("--case", action="append", help="only these presets (repeatable)")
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
        results["overhead"] = overhead(tmp, 3000 if a.quick else 5000)
        results["mpi"] = mpi_vs_serial(tmp, 500 if a.quick else 2000)
        if a.cases:
            results["cases"] = cases(tmp, a.scale, a.case, a.engulfment, not a.run_on)
        if not a.quick:
            results["settings"] = settings(tmp)
        if a.study:
            results["study"] = study(tmp, a.study_steps, a.np)
    if a.json:
        Path(a.json).write_text(json.dumps(results, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
