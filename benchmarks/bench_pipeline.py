"""End-to-end profile of the demo pipeline (the slowest user-facing job that runs here).

    python benchmarks/bench_pipeline.py [--quick] [--json PATH] [--baseline-commit REV]

Runs ``tomocompare.run_demo`` under cProfile and prints, for each stage of the pipeline,
its cumulative wall time and share of the total, next to the floor of the dominant stage: the raw
LAMMPS time inside the simulation (``lammps.commands_string``). With ``--baseline-commit`` the
same demo is first run from that commit (a temporary ``git worktree``, same interpreter, in a
subprocess, without cProfile) and then from this checkout (without cProfile), alternating
``--repeats`` times after one uncounted round that fills numba's caches: before/after wall times, their ratio, and whether the report's agreement
metrics are identical. Writes benchmarks/results_pipeline.md.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import machine, write_rows  # noqa: E402

#: (label, module path suffix, function name) of the stages, as cProfile names them.
STAGES = [
    ("simulate (sim.run)", "sim/_run.py", "run"),
    ("  of which LAMMPS itself", "lammps/core.py", "commands_string"),
    ("voxelize", "tomocompare/voxelize.py", "voxelize"),
    ("synthetic tomogram", "tomocompare/imaging.py", "synthetic_tomogram"),
    ("segment", "tomocompare/segment.py", "segment"),
    ("profile.measure (all calls)", "tomocompare/_profile_measure.py", "measure"),
    ("report (build_report)", "tomocompare/report.py", "build_report"),
    ("  of which waiting for the 3D renderings (they run in a forked child)", "tomocompare/report.py", "wait"),
]


_TIMED = """
import json, sys, tempfile, time
from pathlib import Path
from tomocompare.demo import run_demo
with tempfile.TemporaryDirectory() as tmp:
    t0 = time.perf_counter()
    run_demo(Path(tmp) / "demo", quick={quick}, log=lambda *a, **k: None)
    wall = time.perf_counter() - t0
    metrics = json.loads((Path(tmp) / "demo" / "report" / "report.json").read_text())["metrics"]
print(json.dumps({{"wall_s": wall, "metrics": metrics}}))
"""


def _flat(d, prefix=""):
    out = {}
    for k, v in (d or {}).items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out[prefix + k] = float(v)
    return out


def before_after(rev: str, *, quick: bool, repeats: int) -> dict:
    """Demo wall time at ``rev`` and in this checkout, alternating; metrics compared."""
    import json
    import os
    import subprocess

    root = Path(__file__).resolve().parents[1]
    code = _TIMED.format(quick=quick)
    env = {**os.environ, "TOMOCOMPARE_PROGRESS": "0"}
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "baseline"
        subprocess.run(["git", "worktree", "add", "--detach", str(old), rev], cwd=root, check=True,
                       capture_output=True)
        try:
            runs = {"before": [], "after": []}
            for i in range(repeats + 1):  # the first round warms numba's caches of the worktree: not counted
                for key, src in (("before", old), ("after", root)):
                    proc = subprocess.run([sys.executable, "-c", code], cwd=src, capture_output=True, text=True,
                                          env={**env, "PYTHONPATH": str(src)}, check=True)
                    if i:
                        runs[key].append(json.loads(proc.stdout.strip().splitlines()[-1]))
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(old)], cwd=root, capture_output=True)
    import statistics

    wall = {k: statistics.median(r["wall_s"] for r in v) for k, v in runs.items()}
    a, b = _flat(runs["before"][0]["metrics"]), _flat(runs["after"][0]["metrics"])
    common = sorted(set(a) & set(b))
    diff = max((abs(a[k] - b[k]) for k in common), default=0.0)
    return {"rev": rev, "before_s": wall["before"], "after_s": wall["after"], "ratio": wall["before"] / wall["after"],
            "all_before_s": [r["wall_s"] for r in runs["before"]], "all_after_s": [r["wall_s"] for r in runs["after"]],
            "metrics_compared": len(common), "max_metric_difference": diff}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="the demo's reduced scene (the CI test's)")
    ap.add_argument("--json", default=None, help="also write the rows as JSON (for tomocompare bench)")
    ap.add_argument("--baseline-commit", default=None, metavar="REV",
                    help="also time the demo at this git revision against this checkout (before/after)")
    ap.add_argument("--repeats", type=int, default=2, help="before/after runs each (median; default 2)")
    args = ap.parse_args(argv)
    from tomocompare.demo import run_demo

    with tempfile.TemporaryDirectory() as tmp:
        prof = cProfile.Profile()
        t0 = time.perf_counter()
        prof.runcall(run_demo, Path(tmp) / "demo", quick=args.quick, log=lambda *a, **k: None)
        total = time.perf_counter() - t0
    stats = pstats.Stats(prof).stats
    rows = []
    for label, path, name in STAGES:
        cum = sum(v[3] for (file, _line, func), v in stats.items() if func == name and file.endswith(path))
        rows.append({"stage": "pipeline", "case": label.strip(), "time_s": cum, "share": cum / total})
    m = machine()
    cmd = "python benchmarks/bench_pipeline.py" + (" --quick" if args.quick else "")
    lines = ["# pipeline — end-to-end profile of `tomocompare demo`", "",
             f"Command: `{cmd}`. Machine: {m['cores']} cores, {m['cpu']}, commit {m['commit']}. "
             f"One run under cProfile (adds a few % overhead); total {total:.1f} s.", "",
             "| stage | cumulative s | share of total |", "| --- | ---: | ---: |"]
    lines += [f"| {r['case']} | {r['time_s']:.2f} | {100 * r['share']:.0f} % |" for r in rows]
    lines += ["", f"Total wall time of the demo: {total:.1f} s (goal < 5 minutes on 2 cores)."]
    if args.baseline_commit:
        ba = before_after(args.baseline_commit, quick=args.quick, repeats=args.repeats)
        lines += ["", f"## Before / after (demo wall time without cProfile, median of {args.repeats}, alternating)", "",
                  "| code | wall s (median) | runs | ratio before/after | report metrics |", "| --- | ---: | --- | ---: | --- |",
                  f"| before: commit {ba['rev']} | {ba['before_s']:.1f} | "
                  f"{', '.join(f'{t:.1f}' for t in ba['all_before_s'])} | 1.00 | — |",
                  f"| after: this checkout | {ba['after_s']:.1f} | {', '.join(f'{t:.1f}' for t in ba['all_after_s'])} | "
                  f"{ba['ratio']:.2f} | {ba['metrics_compared']} numbers, largest difference "
                  f"{ba['max_metric_difference']:.2g} |"]
        rows.append({"stage": "pipeline", "case": "demo", "setting": f"before ({ba['rev']})", "time_s": ba["before_s"],
                     "error": 0.0, "error_metric": "largest difference of the report's agreement metrics"})
        rows.append({"stage": "pipeline", "case": "demo", "setting": "after", "time_s": ba["after_s"],
                     "error": ba["max_metric_difference"], "error_metric": rows[-1]["error_metric"],
                     "baseline_time_s": ba["before_s"], "ratio": ba["ratio"]})
    print("\n".join(lines))
    page = Path(__file__).parent / "results_pipeline.md"
    tmp_page = page.with_suffix(".tmp")
    tmp_page.write_text("\n".join(lines) + "\n")
    tmp_page.replace(page)
    write_rows(rows, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
