"""``tomocompare bench [--quick] [--benchmarks DIR]``: every stage's benchmark → BENCHMARKS.md and Pareto plots.

Runs the ``bench_<stage>.py`` scripts of a benchmarks folder (``--benchmarks DIR``, default
``./benchmarks`` in the current folder: the one of a source checkout, run from its root) one after
the other (never in parallel: timings on 2 cores would disturb each other), each with ``--json``
so that its rows (time, error, baseline ratio) come back, then writes ``BENCHMARKS.md`` beside the
folder (machine, command, every stage's own results page) and one time-against-error plot per
stage under ``benchmarks/plots/``. Where the package is installed does not matter.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

from analysis import InputError, atomic_path, progress

STAGES = ("voxelize", "segment", "profile", "simulate", "sim_speed", "sim_stability", "render", "pipeline", "skip",
          "walls", "roundtrip", "memory", "gaussian")


#: The benchmarks folder when none is given, relative to the current folder.
DEFAULT_BENCHMARKS = Path("benchmarks")


def benchmarks_dir(path=None) -> Path:
    """The benchmarks folder: ``path``, else ``./benchmarks``; an InputError when it has no ``bench_*.py``."""
    bench = Path(path) if path is not None else Path.cwd() / DEFAULT_BENCHMARKS
    if not bench.is_dir() or not any(bench.glob("bench_*.py")):
        raise InputError("no benchmark scripts (bench_*.py) here: run `tomocompare bench` from the root of a source "
                         "checkout, or give its folder with --benchmarks DIR", file=bench)
    return bench


def machine(where=None) -> dict:
    """Cores, CPU model, Python and the git commit of ``where`` (default the current folder), for results headers."""
    model = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                cwd=where).stdout.strip()
    except OSError:
        commit = ""
    return {"cores": os.cpu_count(), "cpu": model, "python": platform.python_version(), "commit": commit}


def pareto_front(points):
    """Indices of the points (time, error) that no other point beats in both, fastest first."""
    front, best = [], float("inf")
    for i in sorted(range(len(points)), key=lambda k: (points[k][0], points[k][1])):
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


def pareto_plot(rows: list[dict], path: Path, title: str) -> None:
    """Time against error: one panel per error metric, one series per case, the Pareto front as a line.

    Errors of exactly 0 (a result identical to the reference) are drawn on a dashed floor line a
    factor 3 below the smallest non-zero error of their panel, so that a log axis can show them.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in rows if r.get("time_s") is not None and r.get("error") is not None]
    if not rows:
        return
    metrics = list(dict.fromkeys(str(r.get("error_metric", "error")) for r in rows))
    fig, axes = plt.subplots(len(metrics), 1, figsize=(8, 3.6 * len(metrics)), squeeze=False)
    for ax, metric in zip(axes[:, 0], metrics):
        sel = [r for r in rows if str(r.get("error_metric", "error")) == metric]
        pts = [(float(r["time_s"]), abs(float(r["error"]))) for r in sel]
        nonzero = [e for _, e in pts if e > 0]
        floor = min(nonzero) / 3 if nonzero else 1e-3
        shown = [(t, e if e > 0 else floor) for t, e in pts]
        for case in dict.fromkeys(str(r.get("case", r.get("setting", ""))) for r in sel):
            idx = [i for i, r in enumerate(sel) if str(r.get("case", r.get("setting", ""))) == case]
            ax.plot([shown[i][0] for i in idx], [shown[i][1] for i in idx], "o", ms=4, label=case)
        front = pareto_front(pts)
        ax.plot([shown[i][0] for i in front], [shown[i][1] for i in front], "r-", lw=1, label="Pareto front")
        if len(nonzero) < len(pts):
            ax.axhline(floor, color="grey", ls="--", lw=0.8, label="error 0 (drawn here)")
        es, ts = [e for _, e in shown], [t for t, _ in shown]
        ax.set_ylim(min(es) / 2, max(es) * 2)
        ax.set_xlim(min(ts) / 1.3, max(ts) * 1.3)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(metric if len(metric) < 40 else metric[:37] + "…", fontsize=8)
        ax.set_title(f"{title} — {metric}" if len(metrics) > 1 else title, fontsize=9)
        ax.legend(fontsize=6, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)


def _rows(path: Path) -> list[dict]:
    """Result rows of a benchmark's JSON that carry a time and an error (others are not plotted)."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return []
    rows = data.get("rows", []) if isinstance(data, dict) else data
    return [r for r in rows if isinstance(r, dict) and "time_s" in r and "error" in r] if isinstance(rows, list) else []


def run_benchmarks(stages=STAGES, *, quick: bool = True, out: Path | None = None, execute: bool = True,
                   benchmarks=None) -> Path:
    """Run the stage benchmarks in turn and write BENCHMARKS.md; returns its path.

    ``benchmarks`` is the folder of the ``bench_<stage>.py`` scripts (default ``./benchmarks``,
    :func:`benchmarks_dir`); BENCHMARKS.md goes beside it unless ``out`` is given. With
    ``execute=False`` nothing is run: BENCHMARKS.md is assembled from the results pages the
    scripts wrote last (each page names the command that produced it).
    """
    bench = benchmarks_dir(benchmarks)
    out = out or bench.parent / "BENCHMARKS.md"
    plots = out.parent / "benchmarks" / "plots"  # where BENCHMARKS.md's relative links point
    plots.mkdir(parents=True, exist_ok=True)
    sections, summary = [], []
    for stage in progress(list(stages), desc="benchmarks", unit="stage"):
        script = bench / f"bench_{stage}.py"
        if not script.exists():
            sections.append(f"## {stage}\n\nNo benchmark script ({script.name} missing).\n")
            continue
        rows_path = bench / f"results_{stage}.json"
        shown = f"python benchmarks/{script.name} --json benchmarks/{rows_path.name}" + (" --quick" if quick else "")
        page = bench / f"results_{stage}.md"
        err = ""
        if execute:
            cmd = [sys.executable, str(script), "--json", str(rows_path)] + (["--quick"] if quick else [])
            t0 = time.perf_counter()
            proc = subprocess.run(cmd, cwd=bench.parent, capture_output=True, text=True)
            wall, status = f"{time.perf_counter() - t0:.0f} s", "ok" if proc.returncode == 0 else \
                f"FAILED (exit {proc.returncode})"
            err = proc.stderr[-2000:] if proc.returncode else ""
        else:
            shown, wall, status = "see its page", "—", "assembled from the last run" if page.exists() else "never run"
        summary.append((stage, shown, wall, status))
        text = page.read_text() if page.exists() else "(the script wrote no results page)\n"
        if err:
            text += f"\n```\n{err}\n```\n"
        rows = _rows(rows_path) if rows_path.exists() else []
        if rows:
            pareto_plot(rows, plots / f"pareto_{stage}.png", f"{stage}: time against error")
            text += f"\n![{stage} Pareto plot](benchmarks/plots/pareto_{stage}.png)\n"
        sections.append("#" + text if text.startswith("# ") else text)  # each page one level below the title
    m = machine(bench)
    head = [
        "# Benchmarks",
        "",
        f"Machine: {m['cores']} cores, {m['cpu']}, Python {m['python']}, commit {m['commit']}.",
        f"Produced by `tomocompare bench{' --quick' if quick else ''}{'' if execute else ' --no-run'}` "
        "(`make bench` runs `tomocompare bench --quick`), which runs each stage's script in turn, one at a time; "
        "each stage's page below states the commands behind its numbers. Times are medians of repeats; ratios "
        "compare against a baseline measured in the same run.",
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
    p.add_argument("--benchmarks", type=Path, default=None, metavar="DIR",
                   help="the folder of the bench_<stage>.py scripts (default: ./benchmarks)")
    p.add_argument("-o", "--output", type=Path, default=None,
                   help="BENCHMARKS.md path (default: beside the benchmarks folder)")
    p.add_argument("--no-run", action="store_true",
                   help="run nothing: assemble BENCHMARKS.md from the results pages the scripts wrote last")
    p.set_defaults(func=run)


def run(args) -> int:
    if args.output is not None:
        from analysis import check_output

        check_output(args.output, option="-o")
    path = run_benchmarks(args.stage or STAGES, quick=args.quick, out=args.output, execute=not args.no_run,
                          benchmarks=args.benchmarks)
    print(f"wrote {path}")
    return 0
