"""Time step × mass scaling stability sweep of the simulation (issue 7), time and error together.

    .venv/bin/python benchmarks/bench_sim_stability.py --quick    # one repeat, mass ×100 and ×1000 (≈ 1 min)
    .venv/bin/python benchmarks/bench_sim_stability.py            # three repeats, mass ×100, ×1000, ×10000

Case A (pushing): one sphere at T = 0 started at its steady gap h* = δ√(v_c/v) in front of the lower front at
v = 20 µm/s, 0.05 s simulated. Error: the largest |gap − h*|/h* over the frames (analytic reference, the
study's eq. 3 force balance); outcome pushed / engulfed (wrong: v < v_c) / refused (SimulationError or
InputError). The time step is given as dt/τ, τ = mass_scale·m/γ the scaled momentum relaxation time;
explicit drag is unstable above dt/τ = 2.

Case B (engulfment at 1000 µm/s ≫ v_c): a sphere 0.7 µm from the front; error: how far it was pushed before
capture (µm; physically ≈ (v_c/v)·δ ≈ 1 nm), or "not engulfed" in 3 ms.

Every row: median wall time, ratio to the reference run (mass ×100, dt/τ = 0.1, measured in the same
invocation: reference time / this time), error.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("TOMOCOMPARE_PROGRESS", "0")

sys.path.insert(0, str(Path(__file__).parent))

import sim  # noqa: E402
from analysis import InputError  # noqa: E402
from sim import _units as U  # noqa: E402
from _common import machine, write_rows  # noqa: E402

V_C = 35.0
R = 0.5


def _scene(x_um, *, v, mass_scale, dt, max_time_s, frame_s):
    return sim.load_scene({
        "name": "stability", "particles": {"shape": "sphere"},
        "bodies": [{"shape": "sphere", "center_um": [x_um, 5.0, 5.0], "radius_um": R}],
        "box": {"size_um": [10.0, 10.0, 10.0]}, "fronts": {"speed_um_s": v},
        "model": {"temperature_K": 0.0},
        "integration": {"mass_scale": mass_scale, "timestep_s": dt, "chunk_steps": 20},
        "output": {"frame_interval_s": frame_s}, "stop": {"max_time_s": max_time_s}})


def tau_s(mass_scale: float) -> float:
    return mass_scale * U.sphere_mass_kg(1.0, 2.26) / U.stokes_drag_kg_s(R, 1.8e-3)


def pushing(tmp: Path, mass_scale: float, ratio: float, repeats: int) -> dict:
    v = 20.0
    h = sim.critical_distance_um(V_C) * math.sqrt(V_C / v)
    dt = ratio * tau_s(mass_scale)
    row = {"stage": "simulate", "case": "push_20um_s", "mass_scale": mass_scale, "dt_over_tau": ratio,
           "timestep_s": dt, "error_metric": "max |gap - h*|/h*"}
    times = []
    for k in range(repeats):
        out = tmp / f"a-{mass_scale:g}-{ratio:g}-{k}"
        t0 = time.perf_counter()
        try:
            res = sim.run(_scene(R + h, v=v, mass_scale=mass_scale, dt=dt, max_time_s=0.05, frame_s=0.005), out,
                          show_progress=False)
        except (sim.SimulationError, InputError) as exc:
            times.append(time.perf_counter() - t0)
            row.update(outcome="refused", error=None, message=str(exc).splitlines()[0][:90], steps=None)
            continue
        times.append(time.perf_counter() - t0)
        tr = res.trajectory()
        gaps = [tr.frame(i)["x"][0] - tr.frame(i).meta["front_lo_um"] - R for i in range(1, tr.n_frames)]
        row.update(outcome="engulfed (wrong)" if res.engulfed_fraction else "pushed", steps=res.steps,
                   error=max(abs(g - h) / h for g in gaps) if res.engulfed_fraction == 0 else None, message="")
    row["time_s"] = statistics.median(times)
    return row


def fast_front(tmp: Path, mass_scale: float, dt: float, repeats: int) -> dict:
    x0 = 1.2
    row = {"stage": "simulate", "case": "engulf_1000um_s", "mass_scale": mass_scale, "timestep_s": dt,
           "dt_over_tau": dt / tau_s(mass_scale), "error_metric": "push before capture (um)"}
    times = []
    for k in range(repeats):
        t0 = time.perf_counter()
        res = sim.run(_scene(x0, v=1000.0, mass_scale=mass_scale, dt=dt, max_time_s=0.003, frame_s=0.0002),
                      tmp / f"b-{mass_scale:g}-{dt:g}-{k}", show_progress=False)
        times.append(time.perf_counter() - t0)
        last = res.trajectory().frame(-1)
        row.update(steps=res.steps, outcome="engulfed" if res.engulfed_fraction else "pushed (wrong)",
                   error=float(last["x"][0] - x0), message="")
    row["time_s"] = statistics.median(times)
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    repeats = 1 if a.quick else 3
    scales = (100.0, 1000.0) if a.quick else (100.0, 1000.0, 10000.0)
    ratios = (0.29, 1.0, 1.43, 1.7, 1.86, 2.08, 2.29)
    m = machine()
    print(f"# machine: {m['cores']} cores, {m['cpu']}, python {m['python']}, commit {m['commit']}; repeats {repeats}")
    rows = []
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        ref = pushing(tmp, 100.0, 0.1, repeats)
        print(f"{'case':16s} {'mass':>6s} {'dt/tau':>6s} {'dt_us':>7s} {'steps':>6s} {'time_s':>7s} {'ratio':>6s} "
              f"{'error':>9s}  outcome")

        def show(r):
            r["baseline_time_s"] = ref["time_s"]
            r["ratio"] = ref["time_s"] / r["time_s"]
            err = "-" if r["error"] is None else f"{r['error']:.3g}"
            print(f"{r['case']:16s} {r['mass_scale']:6g} {r['dt_over_tau']:6.2f} {r['timestep_s'] * 1e6:7.3g} "
                  f"{r['steps'] if r['steps'] is not None else '-':>6} {r['time_s']:7.3f} {r['ratio']:6.2f} "
                  f"{err:>9s}  {r['outcome']} {r['message']}", flush=True)
            rows.append(r)

        show(ref)
        for s in scales:
            for q in ratios:
                show(pushing(tmp, s, q, repeats))
        for s, dt in ((100.0, 2e-6), (100.0, 1e-5), (1000.0, 2e-6), (1000.0, 2e-5)):
            show(fast_front(tmp, s, dt, repeats))
    write_rows(rows, a.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
