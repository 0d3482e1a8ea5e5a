"""Benchmark: peak resident memory and time of voxelize, segment and profile against the stack size (issue 13).

    python benchmarks/bench_memory.py [--quick] [--sizes 256,512,1024] [--json benchmarks/results_memory.json]
                                      [--md PATH] [--workdir DIR] [--memory-limit SIZE]

Each stage runs as a user runs it, one ``tomocompare`` command per size under ``/usr/bin/time -v`` (peak
resident memory = its "Maximum resident set size", the VmHWM of the process), on one machine, one
command at a time:

* **voxelize + imaging**: ``voxelize t.csv -o s.tif --voxel-size 0.25 --box 0 E 0 E 0 E --psf-sigma 0.25
  --halo 0.15 --noise-sigma 0.05 --bit-depth 16 --seed 1`` (a 16-bit synthetic holo-tomography stack, E =
  N/4 µm); **voxelize binary / labels / fraction**: the same table, ``--mode binary`` / ``--mode labels`` /
  ``--mode fraction`` (``--stages voxelize-fraction``: not in the default stages);
* **segment**: ``segment s.tif -o seg.csv --labels lab.tif`` (defaults: Otsu, oriented separation);
  the error is 1 − recall of the table's platelets (a true platelet is found when a segmented centroid
  lies within half its radius, one-to-one, nearest first);
* **profile**: ``profile s.tif -o p.csv --json p.json`` (density, orientation, 26-connected networks).

Scene: platelets R ~ N(4, 1) µm, thickness 1 µm (4 voxels), isotropic, 5 % solid, ≥ 1 µm apart
(``analysis.random_packing`` in a 64 µm box), tiled over the N/256 × N/256 × N/256 boxes of a larger stack
(so every size has the same density). Every stage keeps its default memory budget (``--memory-limit``:
1/8 of RAM, 3 GiB here) unless ``--memory-limit`` is given.

JSON rows: stage ``memory``, case = the command (``voxelize+imaging``, ``segment``, ...), setting = ``N³``,
``time_s``, ``peak_rss_gib``, ``scratch_bytes_per_voxel`` (the peak of the bytes allocated under the command's
``TMPDIR``, sampled every 0.5 s, over N³), ``code`` (``--label``: which code ran, for before/after rows),
``error`` (segment: 1 − recall; others 0: their outputs are tested equal to the whole-volume path),
``error_metric``. Writes ``benchmarks/results_memory.md`` and
``benchmarks/plots/memory_scaling.png``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
os.environ.setdefault("TOMOCOMPARE_PROGRESS", "0")

from _common import machine, write_rows  # noqa: E402

VOXEL_UM = 0.25
TILE_UM = 64.0
IMAGING = ["--psf-sigma", "0.25", "--halo", "0.15", "--noise-sigma", "0.05", "--bit-depth", "16", "--seed", "1"]


def tiled_table(n_vox: int, path: Path) -> int:
    """The 64 µm scene tiled over a stack of n_vox³ voxels of 0.25 µm; returns the number of platelets."""
    from analysis import ParticleTable, random_packing, write_particles

    box = (0.0, TILE_UM, 0.0, TILE_UM, 0.0, TILE_UM)
    tile = random_packing("platelet", box_um=box, volume_fraction=0.05, radius_mean_um=4.0, radius_sd_um=1.0,
                          thickness_um=1.0, orientation="isotropic", min_gap_um=1.0, seed=1)
    reps = max(1, int(round(n_vox * VOXEL_UM / TILE_UM)))
    cols = {c: [] for c in ("x", "y", "z", "radius", "thickness", "nx", "ny", "nz")}
    for i in range(reps):
        for j in range(reps):
            for k in range(reps):
                for c in cols:
                    v = np.asarray(tile[c], float)
                    off = {"x": i, "y": j, "z": k}.get(c)
                    cols[c].append(v + off * TILE_UM if off is not None else v)
    data = {c: np.concatenate(v) for c, v in cols.items()}
    n = len(data["x"])
    table = ParticleTable({"id": np.arange(1, n + 1), "shape": "platelet", **data})
    write_particles(table, path)
    return n


def _disk_bytes(folder: Path) -> int:
    """Bytes allocated on disk (st_blocks) by the files under ``folder`` now."""
    total = 0
    for root, _, files in os.walk(folder):
        for f in files:
            try:
                total += os.stat(os.path.join(root, f)).st_blocks * 512
            except FileNotFoundError:  # removed while walking
                pass
    return total


def timed(cmd, log: Path, tmp: Path):
    """(wall s, peak RSS GiB, exit code, peak scratch bytes) of one command under /usr/bin/time -v.

    The command's temporary folder (``TMPDIR``) is ``tmp``, emptied first; the bytes allocated under it
    are sampled every 0.5 s (the peak of the on-disk intermediates, to within the sampling).
    """
    import shutil

    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    t0 = time.perf_counter()
    proc = subprocess.Popen(["/usr/bin/time", "-v"] + cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "TMPDIR": str(tmp)})
    peak_scratch = 0
    while proc.poll() is None:
        peak_scratch = max(peak_scratch, _disk_bytes(tmp))
        time.sleep(0.5)
    out, err = proc.communicate()
    wall = time.perf_counter() - t0
    shutil.rmtree(tmp, ignore_errors=True)
    log.write_text(out[-4000:] + "\n----\n" + err[-8000:])
    m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", err)
    peak = int(m.group(1)) / 2**20 if m else float("nan")
    return wall, peak, proc.returncode, peak_scratch


def recall(truth_csv: Path, found_csv: Path) -> float:
    """Share of the true platelets with a segmented centroid within half their radius (one-to-one)."""
    from scipy.spatial import cKDTree

    from analysis import read_particles

    t, f = read_particles(truth_csv), read_particles(found_csv)
    if len(f) == 0:
        return 0.0
    tc, fc = t.centers_um, f.centers_um
    tree = cKDTree(fc)
    d, j = tree.query(tc, k=4, distance_upper_bound=float(np.max(t["radius"])))
    used = np.zeros(len(f), bool)
    hits = 0
    order = np.argsort(d[:, 0])
    radius = np.asarray(t["radius"], float)
    for i in order:
        for dd, jj in zip(d[i], j[i]):
            if not np.isfinite(dd) or dd > 0.5 * radius[i]:
                break
            if not used[jj]:
                used[jj] = True
                hits += 1
                break
    return hits / len(t)


def plot(rows, path: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    # one colour per stage; the first round's rows (no code) as lines, later codes' rows as open markers
    stages = list(dict.fromkeys(r["case"] for r in rows))
    colour = {c: plt.cm.tab10(i % 10) for i, c in enumerate(stages)}
    for case in stages:
        for coded in (False, True):
            rs = sorted((r for r in rows if r["case"] == case and r["ok"] and bool(r.get("code")) == coded),
                        key=lambda r: r["n_vox"])
            if not rs:
                continue
            n = [r["n_vox"] for r in rs]
            style = dict(ls="none", marker="o", mfc="none", ms=8) if coded else dict(ls="-", marker="o")
            label = case + (" (later commits: see the tables)" if coded else "")
            axes[0].plot(n, [r["peak_rss_gib"] for r in rs], color=colour[case], label=label, **style)
            axes[1].plot(n, [r["time_s"] for r in rs], color=colour[case], **style)
    for ax, lab in zip(axes, ("peak resident memory (GiB)", "wall time (s)")):
        ax.set_xscale("log", base=2)
        ax.set_xlabel("stack edge N (N³ voxels)")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[0].axhline(4.0, color="k", ls="--", lw=0.8, label="4 GiB")
    axes[1].set_yscale("log")
    axes[0].legend(fontsize=7)
    fig.suptitle("tomocompare: peak RSS and time against stack size (default memory budget)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="sizes 256 and 512 only")
    ap.add_argument("--sizes", default=None, help="comma-separated stack edges (default 256,512,1024)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--md", default=str(HERE / "results_memory.md"))
    ap.add_argument("--plot", default=str(HERE / "plots" / "memory_scaling.png"),
                    help="the scaling plot's path ('' for none: a scratch run leaves the committed plot alone)")
    ap.add_argument("--workdir", default="/tmp/tomocompare-bench-memory")
    ap.add_argument("--memory-limit", default=None)
    ap.add_argument("--stages", default="voxelize+imaging,voxelize-binary,voxelize-labels,segment,profile")
    ap.add_argument("--merge", nargs="+", default=None, metavar="JSON",
                    help="run nothing: merge the rows of earlier runs (their --json files) into one page and plot")
    ap.add_argument("--note", default="", help="a sentence for the page (e.g. which commit ran which rows)")
    ap.add_argument("--footer", default="", help="a paragraph after the table (conclusions, what was not run)")
    ap.add_argument("--label", default=None,
                    help="the code the rows ran (e.g. 'main 1faa8e6'): a column of the table, for before/after rows")
    args = ap.parse_args(argv)
    if args.merge:
        rows = [r for f in args.merge for r in json.loads(Path(f).read_text())["rows"]]
        return _finish(rows, args, sorted({r["n_vox"] for r in rows}))
    sizes = [int(s) for s in (args.sizes or ("256,512" if args.quick else "256,512,1024")).split(",")]
    stages = args.stages.split(",")
    work = Path(args.workdir)
    work.mkdir(parents=True, exist_ok=True)
    tc = [sys.executable, "-c", "import sys; from tomocompare.cli import main; sys.argv[0] = 'tomocompare'; "
                                "sys.exit(main())"]
    lim = ["--memory-limit", args.memory_limit] if args.memory_limit else []
    rows = []
    for n in sizes:
        d = work / f"n{n}"
        d.mkdir(exist_ok=True)
        n_part = tiled_table(n, d / "t.csv")
        e = f"{n * VOXEL_UM:g}"
        box = ["--box", "0", e, "0", e, "0", e]
        cmds = {
            "voxelize+imaging": ["voxelize", str(d / "t.csv"), "-o", str(d / "s.tif"), "--voxel-size", "0.25"] + box
            + IMAGING,
            "voxelize-binary": ["voxelize", str(d / "t.csv"), "-o", str(d / "b.tif"), "--voxel-size", "0.25"] + box
            + ["--mode", "binary"],
            "voxelize-labels": ["voxelize", str(d / "t.csv"), "-o", str(d / "l.tif"), "--voxel-size", "0.25"] + box
            + ["--mode", "labels"],
            "voxelize-fraction": ["voxelize", str(d / "t.csv"), "-o", str(d / "f.tif"), "--voxel-size", "0.25"] + box
            + ["--mode", "fraction"],
            "segment": ["segment", str(d / "s.tif"), "-o", str(d / "seg.csv"), "--labels", str(d / "lab.tif")],
            "profile": ["profile", str(d / "s.tif"), "-o", str(d / "p.csv"), "--json", str(d / "p.json")],
        }
        for stage in stages:
            outs = {"voxelize+imaging": ["s.tif"], "voxelize-binary": ["b.tif"], "voxelize-labels": ["l.tif"],
                    "voxelize-fraction": ["f.tif"],
                    "segment": ["seg.csv", "lab.tif"], "profile": ["p.csv", "p.json"]}[stage]
            for f in outs:
                (d / f).unlink(missing_ok=True)
            wall, peak, rc, scratch = timed(tc + cmds[stage] + lim, d / f"{stage}.log", work / "tmp")
            err, metric = 0.0, "outputs tested equal to the whole-volume path"
            if stage == "segment" and rc == 0:
                err, metric = 1.0 - recall(d / "t.csv", d / "seg.csv"), "1 - recall"
            row = {"stage": "memory", "case": stage, "setting": f"{n}³", "n_vox": n, "n_particles": n_part,
                   "time_s": wall, "peak_rss_gib": peak,
                   "scratch_bytes_per_voxel": scratch / float(n) ** 3, "code": args.label, "error": err, "error_metric": metric, "ok": rc == 0,
                   "command": "tomocompare " + " ".join(cmds[stage][:1] + [c.replace(str(d) + "/", "") for c in
                                                                        cmds[stage][1:]] + lim)}
            rows.append(row)
            print(f"{stage:18s} {n:5d}³  {wall:8.1f} s  peak {peak:6.2f} GiB  scratch {scratch / n**3:5.2f} B/voxel  "
                  f"{metric}: {err:.3f}  {'ok' if rc == 0 else f'FAILED (exit {rc})'}", flush=True)
            write_rows(rows, args.json)
        for f in ("b.tif", "l.tif", "f.tif"):
            (d / f).unlink(missing_ok=True)
    _finish(rows, args, sizes)


def _finish(rows, args, sizes):
    write_rows(rows, args.json)
    if args.plot:
        plot(rows, Path(args.plot))
    if args.md:
        m = machine()
        lines = ["# memory: peak RSS and time against stack size (issue 13)", "",
                 f"Machine: {m['cores']} cores, {m['cpu']}, "
                 f"{'page assembled at' if args.merge else ''} commit {m['commit']}; one command at a time. "
                 f"Produced by `python benchmarks/bench_memory.py --sizes {','.join(map(str, sizes))}"
                 f"{' --memory-limit ' + args.memory_limit if args.memory_limit else ''} --json "
                 "benchmarks/results_memory.json`" + (" (runs merged with `--merge`)" if args.merge else "") + ". Peak RSS is `/usr/bin/time -v`'s maximum resident set size "
                 "of the whole command (interpreter and libraries included, ≈ 0.25 GiB). Memory budget: "
                 f"{args.memory_limit or 'the default (1/8 of RAM)'}. Scene: platelets R ~ N(4, 1) µm, 1 µm "
                 "thick (4 voxels), isotropic, 5 % solid, voxel 0.25 µm; imaging PSF σ 0.25 µm, halo 0.15, "
                 "noise σ 0.05 (16-bit)." + (f" {args.note}" if args.note else ""), "",
                 "| command | code | stack | platelets | time (s) | peak RSS (GiB) | scratch (B/voxel) | error | metric "
                 "| status |",
                 "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for r in rows:
            scr = r.get("scratch_bytes_per_voxel")
            lines.append(f"| `{r['command']}` | {r.get('code') or '–'} | {r['setting']} | {r['n_particles']} | {r['time_s']:.1f} | "
                         f"{r['peak_rss_gib']:.2f} | {'–' if scr is None else f'{scr:.2f}'} | {r['error']:.3f} | "
                         f"{r['error_metric']} | "
                         f"{'ok' if r['ok'] else 'FAILED'} |")
        lines += ["", "![peak RSS and time against stack size](benchmarks/plots/memory_scaling.png)", ""]
        if args.footer:
            lines += [args.footer, ""]
        Path(args.md).write_text("\n".join(lines))
    print(json.dumps({"rows": len(rows)}))


if __name__ == "__main__":
    main()
