"""Round trip on the model's own output: jam frame → voxelize → synthetic tomogram → segment → table.

Walls: the jam frames of short ``sim.run`` s of ``sim.preset("small")`` (39 platelets, R ~ N(4, 1) µm,
t = 1 µm, a 24 µm box, fronts at 25 µm/s; seeds 1 and 2, ~10 s each), voxelized in fraction mode over
the whole box (``tomocompare.voxelize``) at 0.25 µm (4 voxels per thickness; PSF σ 0.2 µm) and
0.1 µm (PSF σ 0.1 µm), both with a phase halo of 0.3 and Gaussian noise at SNR 5
(``tomocompare.imaging.synthetic_tomogram``), then segmented with the defaults of
``tomocompare.segment`` (Otsu, ``separation="oriented"``) — with the junction split and, as the
baseline in the same run, without it (``junctions=False``, the pipeline before issue 18).

Scored by ``tomocompare._roundtrip``: recall over the true platelets wholly inside the box,
precision over the segmented ones not touching its faces (match: centres within R/2 and normals
within 10°, one-to-one), median normal and radius errors of the matches, the RMS difference of
the two tables' density profiles across x (1 µm slabs, exact slab volumes) and the maximum of the
segmented table's profile; run time of ``segment``.

Usage::

    nice -n 19 python benchmarks/bench_roundtrip.py --json benchmarks/results_roundtrip.json \\
        --page benchmarks/results_roundtrip.md
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path


os.environ.setdefault("TOMOCOMPARE_PROGRESS", "0")
sys.path.insert(0, str(Path(__file__).parent))

from _common import machine, write_rows  # noqa: E402

from analysis import read_particles  # noqa: E402
from tomocompare._roundtrip import density_profile_rms, match_tables  # noqa: E402
from tomocompare.imaging import synthetic_tomogram  # noqa: E402
from tomocompare.segment import segment  # noqa: E402
from tomocompare.voxelize import voxelize  # noqa: E402

SETTINGS = [(0.25, 0.2), (0.1, 0.1)]  # voxel µm, PSF σ µm
HALO, SNR = 0.3, 5.0


def jam_frame(seed: int, workdir: Path):
    import sim

    import copy

    params = copy.deepcopy(sim.preset("small").params)
    params["seed"] = int(seed)
    scene = sim.load_scene(params, label=f"small, seed {seed}")
    out = workdir / f"run{seed}"
    sim.run(scene, out, show_progress=False)
    table = read_particles(out / "jammed.csv") if (out / "jammed.csv").exists() else read_particles(out / "final.csv")
    return table


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    p.add_argument("--json", metavar="PATH")
    p.add_argument("--page", metavar="PATH")
    p.add_argument("--quick", action="store_true", help="seed 1 only")
    args = p.parse_args(argv)
    if args.quick:
        args.seeds = args.seeds[:1]
    rows = []
    t_all = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for seed in args.seeds:
            table = jam_frame(seed, Path(tmp))
            box = (0.0, 24.0, 0.0, 24.0, 0.0, 24.0)
            for vs, psf in SETTINGS:
                frac = voxelize(table, voxel_size=vs, box_um=box, mode="fraction")
                img = synthetic_tomogram(frac, psf_sigma_um=psf, halo=HALO, noise_sigma=0.6 / SNR, bit_depth=16,
                                         seed=seed)
                del frac
                for setting, kw in (("junctions", {}), ("baseline", {"junctions": False})):
                    t0 = time.perf_counter()
                    res = segment(img, progress=False, **kw)
                    dt = time.perf_counter() - t0
                    m = match_tables(table, res.table, box_um=box)
                    d = density_profile_rms(table, res.table, box_um=box)
                    row = dict(stage="roundtrip", case=f"jam seed {seed}", setting=setting, voxel_um=vs, psf_um=psf,
                               halo=HALO, snr=SNR, shape=list(img.shape), time_s=dt,
                               junctions_s=res.meta["timings_s"].get("junctions_s", 0.0),
                               error=1.0 - m["recall"], error_metric="1 - recall",
                               **{k: v for k, v in m.items() if k != "pairs"}, density_rms=d["rms"],
                               density_max_true=d["max_true"], density_max_found=d["max_found"],
                               n_merged=res.meta["n_merged"], warnings=res.meta["warnings"])
                    rows.append(row)
                    print(f"seed {seed} {vs:g} µm {setting:9s} R {m['recall']:.3f} P {m['precision']:.3f} "
                          f"n {m['n_true']}/{m['n_found']} normal {m['normal_err_median_deg']:.2f}° "
                          f"radius {m['radius_err_median']:.3f} rms {d['rms']:.3f} max {d['max_found']:.2f} "
                          f"{dt:.1f} s", flush=True)
                del img
    total = time.perf_counter() - t_all
    write_rows(rows, args.json)
    if args.page:
        mach = machine()
        lines = ["# Round trip on the model's own walls: jam frame → voxelize → image → segment", "",
                 "Command: `nice -n 19 python benchmarks/bench_roundtrip.py --json benchmarks/results_roundtrip.json "
                 f"--page benchmarks/results_roundtrip.md` (total {total:.0f} s, simulations included). Machine: "
                 f"{mach['cores']} cores, {mach['cpu']}, Python {mach['python']}, commit {mach['commit']}; shared "
                 "with other jobs, so times are inflated; both settings ran in the same run.", "",
                 __doc__.split("\n\n")[1].replace("\n", " "), "",
                 "| wall | voxel µm | PSF µm | setting | true/found | recall | precision | normal med / p90 ° | "
                 "radius err | density RMS | max density true / found | merged | segment s (junctions s) |",
                 "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            lines.append(f"| {r['case']} | {r['voxel_um']:g} | {r['psf_um']:g} | {r['setting']} | {r['n_true']}/"
                         f"{r['n_found']} | {r['recall']:.3f} | {r['precision']:.3f} | "
                         f"{r['normal_err_median_deg']:.2f} / {r['normal_err_p90_deg']:.2f} | "
                         f"{r['radius_err_median']:.3f} | {r['density_rms']:.3f} | {r['density_max_true']:.2f} / "
                         f"{r['density_max_found']:.2f} | {r['n_merged']} | {r['time_s']:.1f} ({r['junctions_s']:.1f}) |")
        Path(args.page).write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
