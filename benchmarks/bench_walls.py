"""Walls at any orientation: time against error of `profile --axis auto` on synthetic lamellar reconstructions.

For each wall normal (0°, 30°, 45° in the x–y plane, and 20° / 35° out of it) a lamellar table
(analysis.lamellar_packing: λ = 11 µm, walls 5 µm, platelets R = 3 µm, t = 1.5 µm, tilt sd 8°) is
voxelized at 0.5 µm (112³) and rendered as an 8-bit reconstruction with PSF 0.25 µm, noise 0.04, rings
(sd 0.02), cupping 0.05 and a cylindrical field of view. The stack is measured with the normal
detected, the field of view detected, rings and cupping flattened, density from the grey values
(levels 51, 204), orientation with the default structure-tensor window (4 voxels = 2 µm); the reference is the exact table
route along the true normal over the box. Errors: normal angle (deg), λ relative error, max density
and FWHM differences. Baseline in the same run: the same stack thresholded at mid-grey (voxel counts).
The default route (``profile STACK --axis auto --fov auto`` and nothing else: rings and cupping
flattened because a cylindrical field of view is found, voxel counts at the default threshold, the
midpoint of the sample's histogram) is measured too (``default_*`` keys). ``fov_voxel_max_density``:
the exact voxel field (``voxelize(mode="fraction")``) along the true normal within the stack's own
field of view — what a perfect reconstruction of the imaged disk would give; ``default_method_error``
is the default route's max density minus it, ``fov_sampling_error`` it minus the table's (the part of
the error that is the disk's own sample, not the route's). ``--sizes 56,40`` runs the 112³ and 80³
boxes, ``--seeds 1,2,3,4`` several draws.

    python benchmarks/bench_walls.py [--json benchmarks/results_walls.json] [--seeds 1,2,3,4] [--sizes 56,40]

``--windows 1,2,3,4,6`` instead sweeps the structure-tensor window σ (µm) on the same scenes (``--size``
sets the box edge, µm, default 56; ``--cases`` picks scenes by index): the stack's FWHM against the
table's, and the orientation time, per window.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import analysis as an  # noqa: E402
from _common import machine, write_rows  # noqa: E402
from tomocompare.imaging import synthetic_tomogram  # noqa: E402
from tomocompare.profile import measure  # noqa: E402
from tomocompare.voxelize import voxelize  # noqa: E402

L = 56.0
BOX = (0, L, 0, L, 0, L)
CASES = [(0, 0), (30, 0), (45, 0), (20, 35)]


def _normal(a_deg, b_deg):
    a, b = np.radians(a_deg), np.radians(b_deg)
    return np.array([np.cos(a) * np.cos(b), np.sin(a) * np.cos(b), np.sin(b)])


def run(seed: int = 1, size_um: float = L) -> list[dict]:
    from tomocompare._sample_mask import sample_mask

    rows = []
    box = (0, size_um, 0, size_um, 0, size_um)
    for a, b in CASES:
        n = _normal(a, b)
        t0 = time.perf_counter()
        table = an.lamellar_packing(box_um=box, normal=n, wavelength_um=11.0, wall_thickness_um=5.0, seed=seed,
                                    margin_um=4.0, thickness_um=1.5, radius_mean_um=3.0, radius_sd_um=0.3, spread_deg=8)
        t1 = time.perf_counter()
        frac = voxelize(table, voxel_size=0.5, box_um=box, mode="fraction")
        t2 = time.perf_counter()
        stack = synthetic_tomogram(frac, psf_sigma_um=0.25, noise_sigma=0.04, bit_depth=8, rings=0.02, cupping=0.05,
                                   fov_radius_um=size_um / 2 - 0.5, seed=seed + 10)
        t3 = time.perf_counter()
        ref = measure(table, axis=n, bins=20, percolation=False, roi_um=box).summary
        t4 = time.perf_counter()
        got = measure(stack, axis="auto", bins=20, percolation=False, fov="auto", threshold=127.5, flatten="radial",
                      density="grey", grey_levels=(51, 204)).summary  # default structure-tensor window
        t5 = time.perf_counter()
        base = measure(stack, axis="auto", bins=20, percolation=False, orientation=False, fov="auto",
                       threshold=127.5).summary
        t6 = time.perf_counter()
        dflt = measure(stack, axis="auto", bins=20, percolation=False, fov="auto").summary  # the CLI's defaults
        t7 = time.perf_counter()
        disk, _ = sample_mask(stack, fov="auto")  # the exact voxel field within the stack's own field of view
        fov_ref = measure(frac, axis=n, bins=20, percolation=False, orientation=False, mask=disk).summary
        case = f"normal {a}° in-plane, {b}° out, box {size_um:g} µm, seed {seed}"
        err = dict(normal_error_deg=an.axial_angle_deg(got["wall_normal"], n),
                   normal_uncertainty_deg=got["wall_normal_uncertainty_deg"],
                   wavelength_rel_error=got["wavelength_um"] / 11.0 - 1, wavelength_sd_um=got["wavelength_sd_um"],
                   max_density=got["max_density"], max_density_table=ref["max_density"],
                   max_density_error=got["max_density"] - ref["max_density"],
                   fwhm_deg=got["orientation_fwhm_deg"], fwhm_table_deg=ref["orientation_fwhm_deg"],
                   fwhm_error_deg=got["orientation_fwhm_deg"] - ref["orientation_fwhm_deg"], n_walls=got["n_walls"],
                   n_particles=len(table), default_time_s=t7 - t6,
                   default_threshold=f"{dflt['threshold_method']} = {dflt['threshold_value']:g}",
                   default_normal_error_deg=an.axial_angle_deg(dflt["wall_normal"], n),
                   default_wavelength_rel_error=dflt["wavelength_um"] / 11.0 - 1, default_n_walls=dflt["n_walls"],
                   default_max_density=dflt["max_density"],
                   default_max_density_error=dflt["max_density"] - ref["max_density"],
                   default_fwhm_deg=dflt["orientation_fwhm_deg"],
                   default_fwhm_error_deg=dflt["orientation_fwhm_deg"] - ref["orientation_fwhm_deg"],
                   default_flatten=dflt["flatten"], fov_voxel_max_density=fov_ref["max_density"],
                   fov_sampling_error=fov_ref["max_density"] - ref["max_density"],
                   default_method_error=dflt["max_density"] - fov_ref["max_density"],
                   seed=seed, box_um=size_um, shape=list(stack.shape))
        rows.append(dict(stage="walls", case=case, setting="auto normal + fov + flatten + grey density",
                         time_s=t5 - t4, error=err["max_density_error"], error_metric="max density − table",
                         baseline_time_s=t6 - t5, ratio=(t6 - t5) / (t5 - t4),
                         baseline_error=base["max_density"] - ref["max_density"],
                         baseline="threshold at mid-grey (voxel counts), no orientation",
                         times_s=dict(generate=t1 - t0, voxelize=t2 - t1, render=t3 - t2, table_profile=t4 - t3,
                                      stack_profile=t5 - t4, default_profile=t7 - t6), **err))
        print(json.dumps(rows[-1]), flush=True)
    return rows


def _scene(a, b, seed, size_um):
    box = (0, size_um, 0, size_um, 0, size_um)
    n = _normal(a, b)
    table = an.lamellar_packing(box_um=box, normal=n, wavelength_um=11.0, wall_thickness_um=5.0, seed=seed,
                                margin_um=4.0, thickness_um=1.5, radius_mean_um=3.0, radius_sd_um=0.3, spread_deg=8)
    frac = voxelize(table, voxel_size=0.5, box_um=box, mode="fraction")
    stack = synthetic_tomogram(frac, psf_sigma_um=0.25, noise_sigma=0.04, bit_depth=8, rings=0.02, cupping=0.05,
                               fov_radius_um=size_um / 2 - 0.5, seed=seed + 10)
    return n, box, table, stack


def window_sweep(windows, *, seed: int = 1, size_um: float = L, cases=CASES) -> list[dict]:
    """FWHM of the stack (structure tensor, window σ each of ``windows`` µm) against the exact table's."""
    rows = []
    for a, b in cases:
        n, box, table, stack = _scene(a, b, seed, size_um)
        ref = measure(table, axis=n, bins=20, percolation=False, roi_um=box).summary
        for w in windows:
            t0 = time.perf_counter()
            got = measure(stack, axis=n, bins=20, percolation=False, fov="auto", threshold=127.5, flatten="radial",
                          density="grey", grey_levels=(51, 204), sigma_window_um=w).summary
            t1 = time.perf_counter()
            err = got["orientation_fwhm_deg"] - ref["orientation_fwhm_deg"]
            rows.append(dict(stage="walls-window", case=f"normal {a}° in-plane, {b}° out, box {size_um:g} µm",
                             setting=f"window {w:g} µm ({w / 0.5:g} voxels, {w / 3.0:.2f} R, {w / 1.5:.2f} t)",
                             sigma_window_um=w, time_s=t1 - t0, error=err, error_metric="FWHM − table (deg)",
                             fwhm_deg=got["orientation_fwhm_deg"], fwhm_table_deg=ref["orientation_fwhm_deg"],
                             orientation_mean_deg=got["orientation_mean_deg"], tilt_mean_deg=got["tilt_mean_deg"],
                             tilt_mean_table_deg=ref["tilt_mean_deg"]))
            print(json.dumps(rows[-1]), flush=True)
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", default=None, help="write the rows here")
    p.add_argument("--seed", type=int, default=1, help="one seed (the window sweep's; see --seeds)")
    p.add_argument("--seeds", default=None, metavar="S1,S2,...", help="main table: these seeds (default --seed)")
    p.add_argument("--sizes", default=None, metavar="L1,L2,...",
                   help="main table: these box edges, µm (default 56: 112³ voxels; 40: 80³)")
    p.add_argument("--quick", action="store_true", help="accepted for `tomocompare bench --quick` (already quick)")
    p.add_argument("--windows", default=None, metavar="W1,W2,...",
                   help="sweep the structure-tensor window σ (µm) instead of the main table")
    p.add_argument("--size", type=float, default=L, help="box edge, µm, of the window sweep (default 56)")
    p.add_argument("--cases", default=None, metavar="I,J", help="window sweep: scene indices into 0°, 30°, 45°, oblique")
    args = p.parse_args(argv)
    print(json.dumps({"machine": machine()}))
    if args.windows:
        cases = CASES if args.cases is None else [CASES[int(i)] for i in args.cases.split(",")]
        rows = window_sweep([float(w) for w in args.windows.split(",")], seed=args.seed, size_um=args.size,
                            cases=cases)
    else:
        seeds = [args.seed] if args.seeds is None else [int(v) for v in args.seeds.split(",")]
        sizes = [L] if args.sizes is None else [float(v) for v in args.sizes.split(",")]
        rows = [r for size in sizes for seed in seeds for r in run(seed, size)]
    if args.json:
        write_rows(rows, args.json)


if __name__ == "__main__":
    main()
