"""Benchmark: the denoising Gaussian (tomocompare._intensity.gaussian3d) against scipy and an earlier commit.

    python benchmarks/bench_gaussian.py [--quick] [--baseline-commit REV] [--json PATH] [--md PATH]

segment denoises every block again at each access (tomocompare._intensity.DenoisedArray), so this one
kernel runs over the stack five to six times per segment. Timed on blocks of a few million voxels (a
float32 core plus the filter's halo), the median of 15 after a warm-up (numba compiled; ``_common.median_time``),
on this machine, one after the other in one run:

* ``gaussian3d`` of the checkout;
* ``scipy.ndimage.gaussian_filter(mode="reflect")`` with the same half-width (the library baseline);
* with ``--baseline-commit REV``: that commit's ``gaussian3d`` (a temporary worktree, its own process).

``--quick``: the first two blocks only. Writes ``benchmarks/results_gaussian.md`` unless ``--md`` is given.

Error: the largest |difference| / value range against scipy in float64 (the reference), and whether the
output equals the baseline commit's bit for bit. Memory: the peak of numpy's allocations during one call
(``tracemalloc``) over the block's bytes (the output itself is 1).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import machine, median_time, write_rows  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
#: (block shape, σ voxels): cubic and slab-like blocks of 2.5–6.5 M voxels, at the σ segment chose on the
#: round-trip walls of results_roundtrip.md (SNR ≈ 4.6: 0.754) and at twice it
CASES = [((136, 136, 136), 0.754), ((72, 264, 264), 0.754), ((24, 520, 520), 0.754), ((136, 136, 136), 1.5)]
REPEATS = 15

_TIMER = """
import json, statistics, sys, time, tracemalloc
import numpy as np
from tomocompare._intensity import gaussian3d
out = []
for shape, sigma in json.loads(sys.argv[1]):
    a = np.random.default_rng(1).random(shape, dtype=np.float32) * 1000.0
    g = gaussian3d(a, sigma)
    ts = []
    for _ in range({repeats}):
        t = time.perf_counter(); g = gaussian3d(a, sigma); ts.append(time.perf_counter() - t)
    np.save(sys.argv[2] + f"/{{len(out)}}.npy", g)
    del g
    tracemalloc.start(); gaussian3d(a, sigma); peak = tracemalloc.get_traced_memory()[1]; tracemalloc.stop()
    out.append([statistics.median(ts), peak])
print(json.dumps(out))
"""


def _baseline(rev, cases, tmp):
    """Times of ``rev``'s gaussian3d on ``cases`` (a worktree, its own process) and the directory of its outputs."""
    wt = Path(tmp) / "wt"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(wt), rev], check=True,
                   capture_output=True)
    try:
        outs = Path(tmp) / "outs"
        outs.mkdir()
        res = subprocess.run([sys.executable, "-c", _TIMER.format(repeats=REPEATS),
                              json.dumps([[list(s), sg] for s, sg in cases]), str(outs)],
                             cwd=wt, env={"PYTHONPATH": str(wt), "PATH": "/usr/bin:/bin"}, check=True,
                             capture_output=True, text=True)
        return json.loads(res.stdout.strip().splitlines()[-1]), outs
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(wt)], capture_output=True)


def main(argv=None):
    from scipy import ndimage as ndi

    from tomocompare._intensity import gaussian3d, gaussian_radius

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="the first two blocks only")
    p.add_argument("--baseline-commit", metavar="REV")
    p.add_argument("--json", metavar="PATH")
    p.add_argument("--md", metavar="PATH")
    args = p.parse_args(argv)
    cases = CASES[:2] if args.quick else CASES
    with tempfile.TemporaryDirectory() as tmp:
        base, outs = _baseline(args.baseline_commit, cases, tmp) if args.baseline_commit else (None, None)
        rows = []
        for i, (shape, sigma) in enumerate(cases):
            a = np.random.default_rng(1).random(shape, dtype=np.float32) * 1000.0
            r = gaussian_radius(sigma)
            ours, _ = median_time(lambda: gaussian3d(a, sigma), repeats=REPEATS)
            lib, _ = median_time(lambda: ndi.gaussian_filter(a, sigma, radius=r, mode="reflect"), repeats=REPEATS)
            tracemalloc.start()
            g = gaussian3d(a, sigma)
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
            ref = ndi.gaussian_filter(a.astype(np.float64), sigma, radius=r, mode="reflect")
            err = float(np.abs(g - ref).max() / (ref.max() - ref.min()))
            same = None if outs is None else bool(np.array_equal(g, np.load(outs / f"{i}.npy")))
            row = {"stage": "gaussian", "case": "x".join(map(str, shape)), "setting": f"σ {sigma:g}",
                   "time_s": ours, "scipy_s": lib, "speedup_vs_scipy": lib / ours, "error": err,
                   "error_metric": "max |Δ| / range against scipy float64", "mvox_per_s": a.size / ours / 1e6,
                   "peak_alloc_per_block": peak / a.nbytes}
            if base is not None:
                row.update(baseline_commit=args.baseline_commit, baseline_s=base[i][0],
                           speedup_vs_baseline=base[i][0] / ours, bit_identical_to_baseline=same,
                           baseline_peak_alloc_per_block=base[i][1] / a.nbytes)
            rows.append(row)
            print(f"{row['case']:>12} {row['setting']:>7}  ours {ours * 1e3:7.1f} ms ({row['mvox_per_s']:.0f} Mvox/s)"
                  f"  scipy {lib * 1e3:7.1f} ms ({lib / ours:.2f}×)"
                  + (f"  {args.baseline_commit} {base[i][0] * 1e3:7.1f} ms ({base[i][0] / ours:.2f}×, identical: {same})"
                     if base is not None else "") + f"  error {err:.1e}  peak {row['peak_alloc_per_block']:.2f} × block")
    write_rows(rows, args.json)
    md = Path(args.md) if args.md else ROOT / "benchmarks" / "results_gaussian.md"
    m = machine()
    lines = ["# Gaussian of the denoising: `gaussian3d` against scipy"
             + (f" and {args.baseline_commit}" if base is not None else ""), "",
             f"Command: `python benchmarks/bench_gaussian.py {' '.join(argv if argv is not None else sys.argv[1:])}`."
             f" Machine: {m.get('cores', '?')} cores, commit {m.get('commit', '?')}; median of {REPEATS} after a warm-up.",
             "Peak: the most bytes numpy held during one call (tracemalloc), over the block's float32 bytes.",
             "", "| block | σ (voxels) | gaussian3d (ms) | Mvox/s | peak (× block) | scipy (ms) | × scipy |"
             + (" before (ms) | × before | before peak (× block) | identical |" if base is not None else "") + " error |",
             "|---|---|---|---|---|---|---|" + ("---|---|---|---|" if base is not None else "") + "---|"]
    for r in rows:
        lines.append(f"| {r['case']} | {r['setting'][2:]} | {r['time_s'] * 1e3:.1f} | {r['mvox_per_s']:.0f} | "
                     f"{r['peak_alloc_per_block']:.2f} | {r['scipy_s'] * 1e3:.1f} | {r['speedup_vs_scipy']:.2f} |"
                     + (f" {r['baseline_s'] * 1e3:.1f} | {r['speedup_vs_baseline']:.2f} | "
                        f"{r['baseline_peak_alloc_per_block']:.2f} | "
                        f"{'yes' if r['bit_identical_to_baseline'] else 'no'} |" if base is not None else "")
                     + f" {r['error']:.1e} |")
    md.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
