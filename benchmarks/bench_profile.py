"""Benchmark of ``tomocompare profile``: each kernel against a baseline in the same run.

    python benchmarks/bench_profile.py --quick            # < 60 s on 2 cores
    python benchmarks/bench_profile.py                    # full sizes (1024³ volume, 512³ structure tensor)
    python benchmarks/bench_profile.py --quick --json rows.json   # rows for tomocompare bench

Sections (time = median of repeats; error printed next to the time):
1. table route: 800 platelets, profile + percolation; percolation (k-d tree + GJK) vs all pairs (GJK on
   every pair), same networks required.
2. volume route vs table route: the table voxelized (fraction, binary), profile time and the largest
   per-bin density difference to the exact table profile.
3. bins: table-route profile time for 20 / 40 / 160 bins.
4. volume profile of an N³ uint8 volume vs one pass over its bytes (``np.count_nonzero``).
5. connected regions 6 / 18 / 26 vs ``scipy.ndimage.label`` (and connected-components-3d when installed).
6. structure tensor (chunked, float32, numba eigenvectors) vs ``skimage.feature.structure_tensor`` +
   ``numpy.linalg.eigh``: time, peak traced memory, 99th percentile of the angle difference.
7. time against density error (the rows ``tomocompare bench`` plots): the table route and the volume routes
   (fraction and binary, voxels 1, 0.5, 0.25 µm, and 0.1 µm without ``--quick``) at 20 / 40 / 80 bins; error =
   RMS per-bin density difference to the table route at the same bins (largest difference also given),
   baseline = the table route's time; voxelization timed apart.

JSON rows: section 7's carry ``error`` (plotted); sections 1 and 4–6 carry ``check`` / ``check_metric``
instead (a network count, an angle: not a density error), so they are kept but not plotted; sections 2–3 write
no rows (section 7 measures the same over more voxel sizes and bins).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import tracemalloc

from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import machine, write_rows  # noqa: E402

os.environ.setdefault("TOMOCOMPARE_PROGRESS", "0")


def _median_time(f, repeats):
    f()  # warm (numba compilation, caches)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def _peak_mb(f):
    tracemalloc.start()
    tracemalloc.reset_peak()
    out = f()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return out, peak / 2**20


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="small sizes, < 60 s")
    ap.add_argument("--md", default=str(Path(__file__).with_name("results_profile.md")),
                    help="results page (default benchmarks/results_profile.md; '' for none)")
    ap.add_argument("--only", default="1,2,3,4,5,6,7", help="comma-separated sections to run (default all)")
    ap.add_argument("--json", default=None, help="also write the result rows as JSON (for tomocompare bench)")
    args = ap.parse_args(argv)

    import analysis as an
    from tomocompare.profile import measure
    from tomocompare.voxelize import voxelize

    quick = args.quick
    only = {int(x) for x in args.only.split(",") if x.strip()}
    rep = 3
    lines = []
    rows = []

    def row(case, setting, time_s, error, error_metric, baseline_time_s=None, **extra):
        """A time-against-error row (section 7: plotted by ``tomocompare bench``)."""
        r = dict(stage="profile", case=case, setting=setting, time_s=time_s, error=error, error_metric=error_metric)
        if baseline_time_s is not None:
            r.update(baseline_time_s=baseline_time_s, ratio=baseline_time_s / time_s)
        rows.append({**r, **extra})

    def check_row(case, setting, time_s, check, check_metric, baseline_time_s=None):
        """A kernel-against-baseline row whose check is no density error (sections 1, 4–6): it carries
        ``check`` instead of ``error``, so the profile Pareto plot shows only section 7's rows."""
        r = dict(stage="profile", case=case, setting=setting, time_s=time_s, check=check, check_metric=check_metric)
        if baseline_time_s is not None:
            r.update(baseline_time_s=baseline_time_s, ratio=baseline_time_s / time_s)
        rows.append(r)

    def out(text=""):
        print(text, flush=True)
        lines.append(text)

    out(f"command: python benchmarks/bench_profile.py{' --quick' if quick else ''}")
    m = machine()
    out(f"machine: {m['cpu']}, {m['cores']} logical cores (shared with other jobs while measured), "
        f"Python {m['python']}, numpy {np.__version__}, commit {m['commit']}")
    out("")

    box = (0.0, 100.0, 0.0, 50.0, 0.0, 50.0)
    table = an.random_packing("platelet", box_um=box, n=800, orientation="aligned", axis="x", spread_deg=15.0,
                              seed=1) if only & {1, 2, 3, 7} else None
    rng = np.random.default_rng(0)

    def random_mask(side):
        big = np.empty((side, side, side), np.uint8)
        for z0 in range(0, side, 64):
            big[z0:z0 + 64] = rng.random((min(64, side - z0), side, side), dtype=np.float32) < 0.3
        return big

    # 1. table route ------------------------------------------------------------------------------
    if 1 in only:
        tol = an.DEFAULT_CONTACT_TOLERANCE_UM
        t_full = _median_time(lambda: measure(table, bins=40, wavelength=100.0), rep)
        t_prof = _median_time(lambda: measure(table, bins=40, wavelength=100.0, percolation=False), rep)
        t_tree = _median_time(lambda: an.table_networks(table, box_um=box, contact_tolerance_um=tol), rep)
        n = len(table)
        ii, jj = np.triu_indices(n, 1)
        allpairs = np.stack([ii, jj], axis=1)

        def brute():
            from scipy.sparse import coo_matrix
            from scipy.sparse.csgraph import connected_components

            hit = an.pair_overlaps(table, allpairs, gap_um=tol)
            p = allpairs[hit]
            return connected_components(coo_matrix((np.ones(len(p)), (p[:, 0], p[:, 1])), shape=(n, n)),
                                        directed=False)

        t_brute = _median_time(brute, 1 if quick else 3)
        k_brute, _ = brute()
        k_tree = an.table_networks(table, box_um=box, contact_tolerance_um=tol)["n_clusters"]
        out("## 1. Table route (800 platelets, 100×50×50 µm³, φ = %.3f)" % table.meta["volume_fraction"])
        out("| step | median time | baseline | ratio | check |")
        out("| --- | --- | --- | --- | --- |")
        out(f"| profile + orientation + percolation + structure | {t_full * 1e3:.1f} ms | | | target < 1 s |")
        out(f"| profile + orientation only | {t_prof * 1e3:.1f} ms | | | |")
        out(f"| percolation: k-d tree + GJK | {t_tree * 1e3:.1f} ms | all {len(allpairs)} pairs GJK "
            f"{t_brute * 1e3:.0f} ms | {t_brute / t_tree:.0f}× | networks {k_tree} vs {k_brute} "
            f"{'(equal)' if k_tree == k_brute else '(DIFFER)'} |")
        check_row("table 800 platelets", "profile+percolation", t_full, 0.0, "none (exact)")
        check_row("table percolation", "kd-tree+GJK vs all pairs", t_tree, float(abs(k_tree - k_brute)),
                  "network count difference", t_brute)
        out("")

    # 2. volume route vs table route ------------------------------------------------------------
    if 2 in only:
        vs = 0.5 if quick else 0.25
        ref = measure(table, bins=40, wavelength=100.0, percolation=False, orientation=False)
        out(f"## 2. Volume route vs table route (voxel {vs} µm, 40 bins)")
        out("| route | voxelize | profile time | max abs density difference per bin | volume fraction rel. diff |")
        out("| --- | --- | --- | --- | --- |")
        t_tab = _median_time(lambda: measure(table, bins=40, wavelength=100.0, percolation=False, orientation=False),
                             rep)
        out(f"| table (exact slab volumes) | | {t_tab * 1e3:.1f} ms | 0 (reference) | 0 |")
        for mode in ("fraction", "binary"):
            t0 = time.perf_counter()
            vol = voxelize(table, voxel_size=vs, box_um=box, mode=mode)
            t_vox = time.perf_counter() - t0
            t_v = _median_time(lambda: measure(vol, bins=40, wavelength=100.0, percolation=False, orientation=False),
                               rep)
            r = measure(vol, bins=40, wavelength=100.0, percolation=False, orientation=False)
            d = np.abs(r.profile["density"] - ref.profile["density"]).max()
            rv = r.summary["volume_fraction"] / ref.summary["volume_fraction"] - 1
            out(f"| volume {mode} {vol.shape} | {t_vox:.2f} s | {t_v * 1e3:.1f} ms | {d:.4f} | {rv:+.4%} |")
        out("")

    # 3. bins -------------------------------------------------------------------------------------
    if 3 in only:
        out("## 3. Bins (table route, profile only)")
        out("| bins | median time |")
        out("| --- | --- |")
        for b in (20, 40, 160):
            t = _median_time(lambda: measure(table, bins=b, wavelength=100.0, percolation=False, orientation=False),
                             rep)
            out(f"| {b} | {t * 1e3:.1f} ms |")
        out("")

    # 4. volume profile vs one pass --------------------------------------------------------------
    if 4 in only:
        side = 256 if quick else 1024
        big = random_mask(side)
        bvol = an.Volume(big, 1.0, kind="binary")
        t_pass = _median_time(lambda: np.count_nonzero(big), rep)
        out(f"## 4. Volume profile of a {side}³ uint8 volume ({big.nbytes / 2**20:.0f} MiB) vs one pass")
        out("| axis | profile (layer sums) | one pass np.count_nonzero | ratio | error |")
        out("| --- | --- | --- | --- | --- |")
        total = np.count_nonzero(big) / big.size
        for axis in ("x", "y", "z"):
            t = _median_time(lambda: an.volume_layer_profile(bvol, axis=axis), rep)
            err = abs(an.volume_layer_profile(bvol, axis=axis).mean() - total)
            out(f"| {axis} | {t * 1e3:.1f} ms | {t_pass * 1e3:.1f} ms | {t / t_pass:.2f}× | mean vs count {err:.1e} |")
            check_row(f"volume profile {side}^3", f"axis {axis}", t, float(err), "mean fraction vs count", t_pass)
        del big, bvol
        out("")

    # 5. connected regions ------------------------------------------------------------------------
    if 5 in only:
        from scipy import ndimage

        side5 = 128 if quick else 512
        mask = random_mask(side5) != 0
        try:
            import cc3d  # connected-components-3d
        except ImportError:
            cc3d = None
        out(f"## 5. Connected regions of a {side5}³ random mask (p = 0.3)")
        out("| connectivity | volume_networks | scipy.ndimage.label | ratio | connected-components-3d "
            "| clusters equal |")
        out("| --- | --- | --- | --- | --- | --- |")
        for conn, rank in ((6, 1), (18, 2), (26, 3)):
            st = ndimage.generate_binary_structure(3, rank)
            t_ours = _median_time(lambda: an.volume_networks(mask, connectivity=conn), rep)
            t_sp = _median_time(lambda: ndimage.label(mask, structure=st), rep)
            k_ours = an.volume_networks(mask, connectivity=conn)["n_clusters"]
            k_sp = ndimage.label(mask, structure=st)[1]
            if cc3d is not None:
                t_cc = _median_time(lambda: cc3d.connected_components(mask, connectivity=conn), rep)
                cc_txt = f"{t_cc * 1e3:.0f} ms"
            else:
                cc_txt = "not installed"
            out(f"| {conn} | {t_ours * 1e3:.0f} ms | {t_sp * 1e3:.0f} ms | {t_ours / t_sp:.2f}× | {cc_txt} | "
                f"{k_ours == k_sp} ({k_ours}) |")
            check_row(f"connected regions {side5}^3", f"{conn}-connectivity", t_ours, float(abs(k_ours - k_sp)),
                      "cluster count difference vs scipy", t_sp)
        out("")

    # 6. structure tensor ------------------------------------------------------------------------
    if 6 in only:
        from skimage.feature import structure_tensor

        side6 = 64 if quick else 512
        side6_sk = 64 if quick else 192
        sigma = 2.0
        z, y, x = np.indices((side6,) * 3, dtype=np.float32)
        th = np.radians(20.0)
        img = (np.sin(2 * np.pi * (x * np.cos(th) + y * np.sin(th)) / 8.0) + 1.0
               + 0.1 * rng.standard_normal((side6,) * 3).astype(np.float32)).astype(np.float32)
        del z, y, x
        vol6 = an.Volume(img, 1.0, kind="grayscale")
        edges = np.linspace(0, side6, 9)

        def ours():
            return an.structure_tensor_orientation(vol6, edges_um=edges, sigma_window_um=sigma,
                                                   threshold_value=1.0)

        if quick:
            t_ours = _median_time(ours, rep)
            st_res, mem_ours = _peak_mb(ours)
        else:  # one run at full size (after compiling the kernels on a small stack), timed with its memory
            an.structure_tensor_orientation(an.Volume(img[:32, :32, :32], 1.0, kind="grayscale"),
                                            edges_um=[0, 32], sigma_window_um=sigma, threshold_value=1.0)
            t0 = time.perf_counter()
            st_res, mem_ours = _peak_mb(ours)
            t_ours = time.perf_counter() - t0
        small = an.Volume(img[:128, :128, :128], 1.0, kind="grayscale")
        st_g1 = an.structure_tensor_orientation(small, edges_um=edges[edges <= 128], sigma_window_um=sigma,
                                                sigma_gradient_um=1.0, threshold_value=1.0)
        sk_img = img[:side6_sk, :side6_sk, :side6_sk]

        def skimage_route():
            comps = structure_tensor(sk_img, sigma=sigma, order="rc")
            T = np.empty(sk_img.shape + (3, 3), np.float32)
            for c, (i, j) in zip(comps, ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))):
                T[..., i, j] = c
                T[..., j, i] = c
            del comps
            w, v = np.linalg.eigh(T)
            return v[..., ::-1, -1]

        t0 = time.perf_counter()
        ref_vec, mem_sk = _peak_mb(skimage_route)
        t_sk = time.perf_counter() - t0
        m = 8
        inner = np.zeros(sk_img.shape, bool)
        inner[m:-m, m:-m, m:-m] = True
        ours_vec = an.structure_tensor_normals(sk_img, voxel_size=1.0, sigma_window_um=sigma, mask=inner)
        ang = np.degrees(np.arccos(np.clip(np.abs(np.sum(ours_vec * ref_vec[inner], axis=1)), 0, 1)))
        scale = (side6 / side6_sk) ** 3
        out(f"## 6. Structure tensor, σ = {sigma} voxels (ours on {side6}³, scikit-image on {side6_sk}³)")
        out("| route | time | peak traced memory | section mean / S | angle difference p99 (interior) |")
        out("| --- | --- | --- | --- | --- |")
        out(f"| ours (chunked float32, numba) | {t_ours:.2f} s | {mem_ours:.0f} MiB | "
            f"{st_res['section_mean_deg']:.2f}° / {st_res['order_parameter_S']:.3f} (true 20°, "
            f"{(3 * np.cos(th) ** 2 - 1) / 2:.3f}; Sobel like skimage) | {np.percentile(ang, 99):.3f}° |")
        out("| ours, Gaussian derivatives σ = 1 (profile default; ≤ 128³ sub-stack) | | | "
            f"{st_g1['section_mean_deg']:.2f}° / "
            f"{st_g1['order_parameter_S']:.3f} | |")
        out(f"| skimage structure_tensor + eigh | {t_sk:.2f} s | {mem_sk:.0f} MiB | | reference |")
        out(f"| ratio at equal size (skimage × {scale:g} for {side6}³) | {t_sk * scale / t_ours:.1f}× faster | "
            f"{mem_ours / (mem_sk * scale):.2f} of the memory | | |")
        check_row(f"structure tensor {side6}^3", f"sigma {sigma}", t_ours, float(np.percentile(ang, 99)),
                  "angle difference p99 vs skimage (deg)", t_sk * scale)
        out("")
    # 7. time against density error: table route vs volume routes, per bins -------------------------
    if 7 in only:
        voxels_um = (1.0, 0.5, 0.25) if quick else (1.0, 0.5, 0.25, 0.1)
        bins7 = (20, 40, 80)
        metric = "RMS density difference per bin vs table route"

        def density_only(src, b):
            return measure(src, bins=b, wavelength=100.0, percolation=False, orientation=False)

        ref7, t_ref7 = {}, {}
        for b in bins7:
            t_ref7[b] = _median_time(lambda: density_only(table, b), rep)
            ref7[b] = density_only(table, b).profile["density"]
        out("## 7. Time against density error: table route vs volume routes (800 platelets, 100×50×50 µm³)")
        out("Density profile only (`percolation=False, orientation=False`), λ = 100 µm. Error: RMS and largest "
            "per-bin difference of the density profile to the table route's exact slab-volume profile at the same "
            "bins. Profile time = median of 3 `measure` calls; the voxelization (one run) is listed apart and "
            "not included. Ratio = table-route time / this route's time, both measured here.")
        out("")
        out("| route | bins | voxelize | profile time | table-route time | ratio | RMS Δ density | max abs Δ |")
        out("| --- | --- | --- | --- | --- | --- | --- | --- |")
        for b in bins7:
            out(f"| table (exact slab volumes) | {b} | | {t_ref7[b] * 1e3:.1f} ms | {t_ref7[b] * 1e3:.1f} ms | 1 "
                f"| 0 (reference) | 0 |")
            row("table", f"{b} bins", t_ref7[b], 0.0, metric, t_ref7[b], max_abs_error=0.0, bins=b, voxelize_s=None)
        for mode in ("fraction", "binary"):
            for v in voxels_um:
                t0 = time.perf_counter()
                vol = voxelize(table, voxel_size=v, box_um=box, mode=mode)
                t_vox = time.perf_counter() - t0
                for b in bins7:
                    t_v = _median_time(lambda: density_only(vol, b), rep)
                    diff = density_only(vol, b).profile["density"] - ref7[b]
                    rms, dmax = float(np.sqrt(np.mean(diff ** 2))), float(np.abs(diff).max())
                    out(f"| volume {mode} at voxel {v} µm {vol.shape} | {b} | {t_vox:.2f} s | {t_v * 1e3:.1f} ms | "
                        f"{t_ref7[b] * 1e3:.1f} ms | {t_ref7[b] / t_v:.1f}× | {rms:.2e} | {dmax:.2e} |")
                    row(f"volume {mode} at voxel {v} µm", f"{b} bins", t_v, rms, metric, t_ref7[b],
                        max_abs_error=dmax, bins=b, voxel_um=v, voxelize_s=t_vox)
                del vol
        out("")
    if args.md:
        Path(args.md).write_text("# Benchmark: tomocompare profile\n\n" + "\n".join(lines) + "\n")
    write_rows(rows, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
