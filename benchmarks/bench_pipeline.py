"""End-to-end profile of the demo pipeline (the slowest user-facing job that runs here).

    python benchmarks/bench_pipeline.py [--quick] [--json PATH]

Runs ``tomocompare.run_demo`` under cProfile and prints, for each stage of the pipeline,
its cumulative wall time and share of the total, next to the floor of the dominant stage: the raw
LAMMPS time inside the simulation (``lammps.commands_string``). Writes benchmarks/results_pipeline.md.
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
    ("profile.measure (all calls)", "tomocompare/profile.py", "measure"),
    ("report (build_report)", "tomocompare/report.py", "build_report"),
    ("  of which 3D renderings", "tomocompare/report.py", "_render_side"),
]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="the demo's reduced scene (the CI test's)")
    ap.add_argument("--json", default=None, help="also write the rows as JSON (for tomocompare bench)")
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
    print("\n".join(lines))
    page = Path(__file__).parent / "results_pipeline.md"
    tmp_page = page.with_suffix(".tmp")
    tmp_page.write_text("\n".join(lines) + "\n")
    tmp_page.replace(page)
    write_rows(rows, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
