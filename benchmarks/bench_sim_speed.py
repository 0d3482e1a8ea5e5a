"""Simulation speed against a baseline commit, with the physics checked on the same seeds (issue 12).

    .venv/bin/python benchmarks/bench_sim_speed.py --baseline-commit 4889b0e --seeds 8 --study \
        --json benchmarks/results_sim_speed.json

Every run is a fresh subprocess of the same interpreter, wrapped in ``/usr/bin/time -v`` (peak resident
memory of the run and its MPI ranks), with the source tree on ``PYTHONPATH``: the baseline commit checked
out in a temporary ``git worktree``, or this checkout. Runs of the two trees alternate, so load drifts hit
both alike. Every run directory is measured by *this* checkout's ``tomocompare.profile.measure`` (the jam
frame), so the numbers differ only by the simulation.

Sections
--------
physics
    The reduced compacting run of benchmarks/results_simulate.md §7: the ``small`` preset (39 platelets,
    2,087 spheres) with the fronts at 15 µm/s, seeds 1..N. Baseline defaults (dt 20 µs, 20-step chunks,
    Langevin noise per sphere) against this checkout with ``thermal_noise = "on"`` (the same physics: the
    noise applied per rigid body, the in-LAMMPS capture checks, the compression at twice the step) and this
    checkout's defaults (noise off, the model choice of issue
    11). Max density, order parameter S, FWHM and engulfed fraction at the jam frame: mean over seeds,
    paired difference to the baseline with its standard error.
study
    ``platelets-18-15`` (842 platelets, 43,326 spheres) to its end: baseline serial, this checkout serial
    and on 2 MPI ranks, with noise (the same physics) and with its default (noise off).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import machine, write_rows  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

_RUN = """
import json, os, sys, time
os.environ["TOMOCOMPARE_PROGRESS"] = "0"
import sim
scene = sim.preset(sys.argv[1]).replace(**json.loads(sys.argv[2]))
t = time.perf_counter()
r = sim.run(scene, sys.argv[3], n_procs=int(sys.argv[4]))
print("RESULT " + json.dumps({"wall_s": time.perf_counter() - t, "steps": r.steps, "stop_reason": r.stop_reason,
                             "jam_frame": r.jam_frame, "n_frames": r.n_frames}))
"""


def _one(src: Path, preset: str, changes: dict, run_dir: Path, n_procs: int) -> dict:
    cmd = ["/usr/bin/time", "-v", sys.executable, "-c", _RUN, preset, json.dumps(changes), str(run_dir),
           str(n_procs)]
    env = {**os.environ, "PYTHONPATH": str(src), "TOMOCOMPARE_PROGRESS": "0"}
    t = time.perf_counter()
    proc = subprocess.run(cmd, cwd=src, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t
    if proc.returncode != 0:
        raise RuntimeError(f"run failed in {src}: {proc.stderr[-2000:]}")
    res = json.loads(next(line for line in proc.stdout.splitlines() if line.startswith("RESULT "))[7:])
    peak = re.search(r"Maximum resident set size \(kbytes\): (\d+)", proc.stderr)
    res.update(process_wall_s=wall, peak_rss_mib=int(peak.group(1)) / 1024 if peak else None)
    return res


def _measured(run_dir: Path) -> dict:
    from tomocompare.profile import measure

    s = measure(run_dir).summary
    info = json.loads((run_dir / "run.json").read_text())
    eng = info.get("engulfed_fraction_at_jam")
    return {"max_density": s.get("max_density"), "order_parameter_S": s.get("order_parameter_S"),
            "orientation_fwhm_deg": s.get("orientation_fwhm_deg"),
            "engulfed_at_jam": eng if eng is not None else info.get("engulfed_fraction"),
            "jammed": info.get("jam_frame") is not None}


def _stats(values):
    v = [x for x in values if x is not None]
    if not v:
        return None, None, 0
    m = statistics.fmean(v)
    se = statistics.stdev(v) / len(v) ** 0.5 if len(v) > 1 else None
    return m, se, len(v)


#: The runner as it was before ``[output] checkpoint_every_frames`` (default 10): a reload at every frame
#: (results_simulate.md §1).
EVERY_FRAME = {"output": {"checkpoint_every_frames": 1}}


def _selected(labels, only) -> list:
    """The baseline and, when ``only`` is given, the labels listed there."""
    return [x for x in labels if not only or x.startswith("baseline") or x in only]


def physics(old: Path, tmp: Path, seeds, *, isolate: bool = False, only=None) -> list[dict]:
    settings = {"baseline": (old, {}), "noise on": (ROOT, {"model": {"thermal_noise": "on"}}),
                "default (noise off)": (ROOT, {}), "default, checkpoint every frame": (ROOT, EVERY_FRAME)}
    settings = {k: settings[k] for k in _selected(settings, only)}
    if isolate:  # which change moves the physics: the compression step or the per-body noise
        settings = {"baseline": (old, {}), "noise on, compression at 1 × dt": (
            ROOT, {"model": {"thermal_noise": "on"}, "initial": {"compress_timestep_factor": 1.0}})}
    rows = {k: [] for k in settings}
    for seed in seeds:
        for label, (src, model) in settings.items():
            changes = {"seed": seed, "fronts": {"speed_um_s": 15.0}, **model}
            run_dir = tmp / f"phys-{label.split()[0]}-{seed}"
            r = _one(src, "small", changes, run_dir, 1)
            r.update(_measured(run_dir), seed=seed)
            rows[label].append(r)
            print(f"physics seed {seed} {label:20s}: {r['wall_s']:6.1f} s, max density {r['max_density']:.3f}, "
                  f"S {r['order_parameter_S']:.3f}, FWHM {r['orientation_fwhm_deg']}, engulfed at jam "
                  f"{r['engulfed_at_jam']:.2f}, peak {r['peak_rss_mib']:.0f} MiB", flush=True)
    out = []
    base = rows["baseline"]
    base_time = statistics.fmean(r["wall_s"] for r in base)
    for label, rs in rows.items():
        row = {"stage": "simulate", "case": "small @ 15 µm/s (reduced compacting run)", "setting": label,
               "seeds": len(rs), "time_s": statistics.fmean(r["wall_s"] for r in rs), "baseline_time_s": base_time,
               "peak_rss_mib": max(r["peak_rss_mib"] or 0 for r in rs),
               "error_metric": "relative max-density difference at the jam frame vs the baseline (paired)",
               "jammed": sum(r["jammed"] for r in rs)}
        row["ratio"] = base_time / row["time_s"]
        for key in ("max_density", "order_parameter_S", "orientation_fwhm_deg", "engulfed_at_jam"):
            m, se, n = _stats([r[key] for r in rs])
            d, dse, _ = _stats([None if (a[key] is None or b[key] is None) else a[key] - b[key]
                                for a, b in zip(rs, base)])
            row[key] = m
            row[f"{key}_se"] = se
            row[f"{key}_diff"] = d
            row[f"{key}_diff_se"] = dse
        bm = row["max_density_diff"] or 0.0
        row["error"] = abs(bm) / statistics.fmean(r["max_density"] for r in base)
        out.append(row)
    for row in out:
        print(f"physics {row['setting']:20s}: {row['time_s']:6.1f} s (x{row['ratio']:.2f}); max density "
              f"{row['max_density']:.3f} (diff {row['max_density_diff']:+.3f} ± {row['max_density_diff_se'] or 0:.3f}), "
              f"S {row['order_parameter_S']:.3f} (diff {row['order_parameter_S_diff']:+.3f} ± "
              f"{row['order_parameter_S_diff_se'] or 0:.3f}), engulfed at jam {row['engulfed_at_jam']:.2f} "
              f"(diff {row['engulfed_at_jam_diff']:+.2f} ± {row['engulfed_at_jam_diff_se'] or 0:.2f}), "
              f"jammed {row['jammed']}/{row['seeds']}", flush=True)
    return out


def study(old: Path, tmp: Path, only=None, previous: tuple[str, Path] | None = None) -> list[dict]:
    before = [] if previous is None else [(f"previous {previous[0]}, default, {n} rank{'s' * (n > 1)}", previous[1], {}, n)
                                          for n in (1, 2)]
    default = [("default (noise off), 1 rank", ROOT, {}, 1), ("default (noise off), 2 ranks", ROOT, {}, 2)]
    if before:  # the previous commit's run right before this checkout's, rank count by rank count
        default = [before[0], default[0], before[1], default[1]]
    cases = [("baseline, 1 rank", old, {}, 1), ("noise on, 1 rank", ROOT, {"model": {"thermal_noise": "on"}}, 1),
             ("noise on, 2 ranks", ROOT, {"model": {"thermal_noise": "on"}}, 2), *default,
             ("default, checkpoint every frame, 1 rank", ROOT, EVERY_FRAME, 1),
             ("default, checkpoint every frame, 2 ranks", ROOT, EVERY_FRAME, 2)]
    keep = _selected([c[0] for c in cases], only)
    ranks = {c[3] for c in cases if c[0] in keep and c[2] == {} and c[1] == ROOT}  # the defaults selected
    cases = [c for c in cases if c[0] in keep or (c[0].startswith("previous") and c[3] in ranks)]
    out = []
    base_time = None
    for label, src, changes, n in cases:
        load = os.getloadavg()[0]
        run_dir = tmp / f"study-{len(out)}"
        try:
            r = _one(src, "platelets-18-15", changes, run_dir, n)
        except RuntimeError as exc:
            if not label.startswith("previous"):
                raise
            # before 70c77ac a rank could leave before rank 0 had written run.json: that run fails, retry once
            print(f"study {label}: failed ({str(exc).splitlines()[-1]}), once more", flush=True)
            shutil.rmtree(run_dir, ignore_errors=True)
            r = _one(src, "platelets-18-15", changes, run_dir, n)
        r.update(_measured(run_dir))
        base_time = base_time or r["wall_s"]
        row = {"stage": "simulate", "case": "platelets-18-15 (43,326 spheres), whole run", "setting": label,
               "time_s": r["wall_s"], "baseline_time_s": base_time, "ratio": base_time / r["wall_s"],
               "load_before": load, "load_after": os.getloadavg()[0], "error": None,
               "error_metric": "none (one seed: the physics is compared in the physics section)", **r}
        out.append(row)
        print(f"study {label:30s}: {r['wall_s']:7.1f} s (x{row['ratio']:.2f} vs baseline), {r['steps']} steps, "
              f"{r['stop_reason']}, max density {r['max_density']:.3f}, engulfed at jam {r['engulfed_at_jam']:.2f}, "
              f"peak {r['peak_rss_mib']:.0f} MiB, load {load:.2f} -> {row['load_after']:.2f}", flush=True)
    by_label = {r["setting"]: r for r in out}
    for what, stem in (("same physics", "noise on"), ("default", "default (noise off)"),
                       *((("previous", f"previous {previous[0]}, default"),) if previous else ()),
                       ("checkpoint every frame", "default, checkpoint every frame")):
        one, two = by_label.get(f"{stem}, 1 rank"), by_label.get(f"{stem}, 2 ranks")
        if one and two:
            print(f"study: 2 ranks vs 1 rank ({what}): x{one['time_s'] / two['time_s']:.2f}", flush=True)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline-commit", default="4889b0e")
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--study", action="store_true", help="also the full platelets-18-15 runs (~20 min)")
    ap.add_argument("--no-physics", action="store_true")
    ap.add_argument("--json", type=Path, help="rows here, and the results page beside it (results_sim_speed.md)")
    ap.add_argument("--quick", action="store_true", help="2 seeds, no study-scale runs")
    ap.add_argument("--page-from", type=Path, metavar="JSON", help="only write the page from earlier rows")
    ap.add_argument("--first-seed", type=int, default=1, help="physics seeds first..first+seeds-1")
    ap.add_argument("--isolate", action="store_true",
                    help="physics only: this checkout with noise and the compression at the production step")
    ap.add_argument("--previous-commit", metavar="COMMIT",
                    help="also time this commit's default (1 and 2 ranks) at study scale, in its own worktree, for "
                         "'faster than before' measured in the same run")
    ap.add_argument("--only", action="append", metavar="LABEL",
                    help="run only these settings (repeatable; the baseline always runs), e.g. "
                         "'default (noise off), 2 ranks'")
    a = ap.parse_args(argv)
    if a.page_from:
        rows = json.loads(a.page_from.read_text())["rows"]
        (a.page_from.parent / "results_sim_speed.md").write_text(page(rows, a.baseline_commit))
        return 0
    if a.quick:
        a.seeds, a.study = 2, False
    print(json.dumps({**machine(), "baseline": a.baseline_commit}), flush=True)
    rows = []
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        old = tmp / "baseline"
        subprocess.run(["git", "worktree", "add", "--detach", str(old), a.baseline_commit], cwd=ROOT, check=True,
                       capture_output=True)
        prev = None
        if a.previous_commit and a.study:
            prev = (a.previous_commit, tmp / "previous")
            subprocess.run(["git", "worktree", "add", "--detach", str(prev[1]), a.previous_commit], cwd=ROOT,
                           check=True, capture_output=True)
        try:
            if not a.no_physics:
                rows += physics(old, tmp, range(a.first_seed, a.first_seed + a.seeds), isolate=a.isolate, only=a.only)
            if a.study:
                rows += study(old, tmp, only=a.only, previous=prev)
        finally:
            for tree in (old, *((prev[1],) if prev else ())):
                subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT, capture_output=True)
    if a.json:
        write_rows(rows, a.json)
        (a.json.parent / "results_sim_speed.md").write_text(page(rows, a.baseline_commit))
    return 0


def _f(v, digits=3):
    return "—" if v is None else f"{v:.{digits}f}"


def page(rows: list[dict], baseline: str) -> str:
    """The results page: the physics rows (paired differences ± standard error), then the study-scale rows."""
    lines = ["# Simulation speed against a baseline commit (issue 12)", "",
             f"Command: `python benchmarks/bench_sim_speed.py --baseline-commit {baseline} --seeds 8 --study "
             "--json benchmarks/results_sim_speed.json` (each run a fresh process under `/usr/bin/time -v`; the "
             "baseline checked out in a temporary worktree; runs of the two trees alternate).", ""]
    phys = [r for r in rows if r["case"].startswith("small")]
    if phys:
        lines += ["## Same physics: the reduced compacting run (`small` at 15 µm/s), paired by seed", "",
                  "| setting | seeds | wall (mean) | ratio | max density at jam | Δ vs baseline | S | ΔS | FWHM (°) "
                  "| ΔFWHM | engulfed at jam | Δ | jammed | peak RSS |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for r in phys:
            def d(k):
                return f"{r[k + '_diff']:+.3f} ± {r[k + '_diff_se']:.3f}" if r.get(k + "_diff_se") else "0"
            lines.append(f"| {r['setting']} | {r['seeds']} | {r['time_s']:.1f} s | {r['ratio']:.2f} | "
                         f"{_f(r['max_density'])} | {d('max_density')} | {_f(r['order_parameter_S'])} | "
                         f"{d('order_parameter_S')} | {_f(r['orientation_fwhm_deg'], 1)} | {d('orientation_fwhm_deg')} | "
                         f"{_f(r['engulfed_at_jam'], 2)} | {d('engulfed_at_jam')} | {r['jammed']}/{r['seeds']} | "
                         f"{r['peak_rss_mib']:.0f} MiB |")
    study_rows = [r for r in rows if r["case"].startswith("platelets-18-15")]
    if study_rows:
        lines += ["", "## Study scale: `platelets-18-15` (842 platelets, 43,326 spheres), whole run", "",
                  "| setting | wall | ratio to baseline | steps | ms/step | ratio per step | stop | max density at jam "
                  "| engulfed at jam | peak RSS | load before → after |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        base_ms = 1e3 * study_rows[0]["time_s"] / study_rows[0]["steps"]
        for r in study_rows:
            ms = 1e3 * r["time_s"] / r["steps"]
            lines.append(f"| {r['setting']} | {r['time_s']:.0f} s | {r['ratio']:.2f} | {r['steps']} | {ms:.2f} | "
                         f"{base_ms / ms:.2f} | {r['stop_reason']} | {_f(r['max_density'])} | {_f(r['engulfed_at_jam'], 2)} | "
                         f"{r['peak_rss_mib']:.0f} MiB | {r['load_before']:.2f} → {r['load_after']:.2f} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
