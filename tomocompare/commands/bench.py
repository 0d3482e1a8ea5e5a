"""``tomocompare bench [--quick]``: every stage's benchmark → BENCHMARKS.md and Pareto plots.

Runs ``benchmarks/bench_<stage>.py`` of a source checkout one after the other
(never in parallel: timings on 2 cores would disturb each other), each with
``--json`` so that its rows (time, error, baseline ratio) come back, then
writes ``BENCHMARKS.md`` (machine, command, every stage's own results page)
and one time-against-error plot per stage under ``benchmarks/plots/``.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from analysis import InputError, atomic_path, progress

STAGES = ("voxelize", "segment", "profile", "simulate")


def _bench_dir() -> Path:
    root = Path(__file__).resolve().parents[2]
    bench = root / "benchmarks"
    if not bench.is_dir():
        raise InputError("benchmarks/ not found: `tomocompare bench` runs from a source checkout (pip install -e .)",
                         file=bench)
    return bench


def pareto_plot(rows: list[dict], path: Path, title: str) -> None:
    """Time against error, one point per setting, the Pareto front drawn as a line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = [(r["time_s"], abs(r["error"]), str(r.get("setting", ""))) for r in rows
           if r.get("time_s") is not None and r.get("error") is not None]
    if not pts:
        return
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.scatter([p[0] for p in pts], [max(p[1], 1e-12) for p in pts], s=18)
    for t, e, label in pts:
        ax.annotate(label, (t, max(e, 1e-12)), fontsize=6, alpha=0.7)
    front, best = [], float("inf")
    for t, e, _ in sorted(pts):
        if e < best:
            front.append((t, max(e, 1e-12)))
            best = e
    ax.plot(*zip(*front), "r-", lw=1, label="Pareto front")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("time (s)")
    metric = rows[0].get("error_metric", "error")
    ax.set_ylabel(metric)
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)


def run_benchmarks(stages=STAGES, *, quick: bool = True, out: Path | None = None) -> Path:
    """Run the stage benchmarks in turn and write BENCHMARKS.md; returns its path."""
    sys.path.insert(0, str(_bench_dir()))
    from _common import machine  # benchmarks/_common.py

    bench = _bench_dir()
    out = out or bench.parent / "BENCHMARKS.md"
    (bench / "plots").mkdir(exist_ok=True)
    sections, summary = [], []
    for stage in progress(list(stages), desc="benchmarks", unit="stage"):
        script = bench / f"bench_{stage}.py"
        if not script.exists():
            sections.append(f"## {stage}\n\nNo benchmark script ({script.name} missing).\n")
            continue
        rows_path = bench / f"results_{stage}.json"
        cmd = [sys.executable, str(script), "--json", str(rows_path)] + (["--quick"] if quick else [])
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=bench.parent, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        status = "ok" if proc.returncode == 0 else f"FAILED (exit {proc.returncode})"
        summary.append((stage, " ".join(["python", f"benchmarks/{script.name}"] + cmd[4:] if quick else
                                        ["python", f"benchmarks/{script.name}"]), f"{wall:.0f} s", status))
        page = bench / f"results_{stage}.md"
        text = page.read_text() if page.exists() else "(the script wrote no results page)\n"
        if proc.returncode != 0:
            text += f"\n```\n{proc.stderr[-2000:]}\n```\n"
        if rows_path.exists():
            rows = json.loads(rows_path.read_text())["rows"]
            pareto_plot(rows, bench / "plots" / f"pareto_{stage}.png", f"{stage}: time against error")
            text += f"\n![{stage} Pareto plot](benchmarks/plots/pareto_{stage}.png)\n"
        sections.append(text.replace("\n# ", "\n## ", 1) if text.startswith("#") else text)
    m = machine()
    head = [
        "# Benchmarks",
        "",
        f"Machine: {m['cores']} cores, {m['cpu']}, Python {m['python']}, commit {m['commit']}.",
        f"Produced by `tomocompare bench{' --quick' if quick else ''}` (= `make bench`), which runs each "
        "script below in turn; every row states its own command. Times are medians of repeats; ratios compare "
        "against a baseline measured in the same run.",
        "",
        "| stage | command | wall | status |",
        "| --- | --- | --- | --- |",
    ] + [f"| {s} | `{c}` | {w} | {st} |" for s, c, w, st in summary] + [""]
    with atomic_path(out) as tmp:
        tmp.write_text("\n".join(head) + "\n" + "\n\n".join(sections))
    return out


def register(subparsers) -> None:
    p = subparsers.add_parser("bench", help="run every stage's benchmark (time against error) → BENCHMARKS.md",
                              description=__doc__)
    p.add_argument("--quick", action="store_true", help="reduced sizes (minutes, not hours)")
    p.add_argument("--stage", action="append", choices=STAGES, help="only these stages (repeatable)")
    p.add_argument("-o", "--output", type=Path, default=None, help="BENCHMARKS.md path (default: repo root)")
    p.set_defaults(func=run)


def run(args) -> int:
    path = run_benchmarks(args.stage or STAGES, quick=args.quick, out=args.output)
    print(f"wrote {path}")
    return 0
