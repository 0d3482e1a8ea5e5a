"""Benchmark: what each stage skips when a scene does not need the work, with and without the skip.

    python benchmarks/bench_skip.py [--quick] [--json benchmarks/results_skip.json] [--md PATH]

One table (``benchmarks/results_skip.md``): stage | work skipped | how (code location) | time with the skip |
time without | ratio | result identical? Where the library has a switch, both sides are library calls;
where it has none, "without" (or "with") is the equivalent computation written out in this script from the
library's own kernels; where the work is not skipped at all, the row says so and gives its measured cost.

Cases:

* **voxelize, bounding boxes**: 800 platelets (the study scene, 100 × 50 × 50 µm³), binary, 0.5 µm voxels
  (1 µm with ``--quick``):
  ``voxelize`` (each particle visits only its bounding box, rows clipped to the body) against a full-grid
  evaluation (every voxel tested against every particle with the library's own inside test, numba, 2 threads).
* **voxelize, empty slabs out of core**: a sparse scene (platelets only in the bottom 10 µm of an 80 µm tall
  box), fraction, 0.1 µm voxels (0.2 µm with ``--quick``), written to HDF5 and to zarr by ``voxelize(out=...)``
  against the same slab loop written out here that does not write slabs without particles.
* **segment, empty blocks**: a 192³ stack (``--quick``: 144³) whose platelets lie in the bottom block layer,
  SNR 5, ``chunks=48``, fixed threshold and denoising: ``segment`` (blocks without a voxel above the threshold
  skip the classes, hole labelling, separation and measurement) against the same call with the skip switched
  off (``tomocompare.segment._SKIP_EMPTY_BLOCKS = False``, the module's benchmark hook); labels and tables
  compared voxel for voxel and column for column.
* **profile, measurements not asked**: ``percolation=False, orientation=False`` against everything, table route
  (800 platelets) and volume route (the same scene, fraction, 0.5 µm).
* **profile, frames not needed**: a run directory measured at its jam frame (``measure(run_dir)``) against every
  frame (``measure_trajectory``); the run is the ``small`` preset at 15 µm/s (simulated here, about 15 s).
* **simulate, stop at jamming**: that run with ``[stop] at_jam`` (default) against ``at_jam = false`` (measured
  here without ``--quick``; with ``--quick`` the steps are cited from results_simulate.md §6).
* **simulate, engulfed bodies**: frozen group and frozen–frozen neighbour exclusion; there is no switch, so the
  row cites results_simulate.md §4 and measures nothing.

JSON rows (``--json``): stage ``skip``, case = the row's name, setting ``skip`` / ``full``, ``time_s``,
``error`` (difference of the result with the skip to the result without, ``error_metric`` names it),
``baseline_time_s`` (the "without" time) and ``ratio``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from numba import njit, prange

sys.path.insert(0, str(Path(__file__).parent))
from _common import machine, median_time, write_rows  # noqa: E402

os.environ.setdefault("TOMOCOMPARE_PROGRESS", "0")

import analysis as an  # noqa: E402
from tomocompare.profile import measure, measure_trajectory  # noqa: E402
from tomocompare import _voxelize_kernels as _k  # noqa: E402
_vz = importlib.import_module("tomocompare.voxelize")  # the module (the package re-exports the function)

STUDY_BOX = (0.0, 100.0, 0.0, 50.0, 0.0, 50.0)


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def _dir_bytes(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


# ------------------------------------------------------------------ voxelize: full-grid baseline
@njit(cache=True, parallel=True)
def _full_grid_binary(shape, kinds, centers, rots, radii, halves, origin, vsize):
    """Binary voxelization without any culling: every voxel centre against every particle (first hit wins)."""
    nz, ny, nx = shape
    out = np.zeros((nz, ny, nx), np.uint8)
    n = kinds.shape[0]
    for k in prange(nz):
        pz = origin[2] + (k + 0.5) * vsize[2]
        for j in range(ny):
            py = origin[1] + (j + 0.5) * vsize[1]
            for i in range(nx):
                px = origin[0] + (i + 0.5) * vsize[0]
                for p in range(n):
                    if _k._inside(kinds[p], px - centers[p, 0], py - centers[p, 1], pz - centers[p, 2], rots[p],
                                  radii[p], halves[p]) > 0.0:
                        out[k, j, i] = 1
                        break
    return out


def full_grid_binary(table, *, voxel_um, box_um):
    """The grid of ``voxelize(table, voxel_size=voxel_um, box_um=box_um)`` filled without bounding boxes."""
    vs = (voxel_um,) * 3
    origin, shape, _ = _vz._grid(table, vs, box_um, None)
    kinds, rots, centers, radii, halves, _ = _vz._particle_arrays(table, "binary")
    return _full_grid_binary(np.array(shape, np.int64), kinds, centers, rots, radii, halves,
                             np.asarray(origin[::-1], np.float64), np.asarray(vs, np.float64))


# ------------------------------------------------------------------ voxelize: out-of-core without empty slabs
def voxelize_file_every_slab(table, out: Path, *, voxel_um, box_um, mode="fraction"):
    """``voxelize(..., out=out)``'s slab loop (same grid, chunks, kernel) as it was before it skipped empty
    slabs: every slab is zeroed and written, so HDF5 allocates and zarr assigns every chunk."""
    vs = (voxel_um,) * 3
    origin, shape, _ = _vz._grid(table, vs, box_um, None)
    kinds, rots, centers, radii, halves, ext = _vz._particle_arrays(table, mode)
    bbox, inside = _vz._bbox(centers, ext, origin, shape, vs)
    sel = np.nonzero(inside)[0]
    levels = _vz._levels(_vz.DEFAULT_SUPERSAMPLE, kinds[sel], radii[sel], halves[sel], voxel_um)
    parts = (kinds[sel], centers[sel], rots[sel], radii[sel], halves[sel], np.zeros(sel.size, np.int64), bbox[sel])
    dtype = np.uint8 if mode == "binary" else np.float32
    mode_code = _k.MODE_CODES[mode]
    nz, ny, nx = shape
    slab = _vz._slab_planes(shape, dtype)
    chunks = (slab, min(ny, 256), min(nx, 256))
    buf = np.zeros((slab, ny, nx), dtype)
    best = _k.empty_best((1, 1, 1), mode_code)
    origin_xyz, vs_xyz = np.asarray(origin[::-1], np.float64), np.asarray(vs[::-1], np.float64)
    if out.suffix == ".zarr":
        import zarr

        arr = zarr.create_array(store=str(out), shape=shape, dtype=dtype, chunks=chunks, overwrite=True)
        writer = None
    else:
        import h5py

        writer = h5py.File(out, "w")
        arr = writer.create_dataset("/volume", shape=shape, dtype=dtype, chunks=chunks)
    n_written = 0
    for z0 in range(0, nz, slab):
        z1 = min(nz, z0 + slab)
        hit = (parts[6][:, 1] >= z0) & (parts[6][:, 0] < z1)
        view = buf[: z1 - z0]
        view[...] = 0
        if hit.any():
            _k.voxelize_slab(view, best, z0, *(p[hit] for p in parts), origin_xyz, vs_xyz, mode_code, levels[hit])
            n_written += 1
        arr[z0:z1] = view
    if writer is not None:
        writer.close()
    return n_written, -(-nz // slab)


def _read_back(path: Path):
    if path.suffix == ".zarr":
        import zarr

        return np.asarray(zarr.open_array(str(path), mode="r")[...])
    import h5py

    with h5py.File(path, "r") as h:
        return h["/volume"][...]


def _stored_chunks(path: Path):
    """(chunks stored, chunks in the array) of an HDF5 dataset or a zarr array."""
    if path.suffix == ".zarr":
        import zarr

        arr = zarr.open_array(str(path), mode="r")
        return int(arr.nchunks_initialized), int(arr.nchunks)
    import h5py

    with h5py.File(path, "r") as h:
        ds = h["/volume"]
        return int(ds.id.get_num_chunks()), int(np.prod([-(-s // c) for s, c in zip(ds.shape, ds.chunks)]))


# ------------------------------------------------------------------ segment: a mostly empty stack
def sparse_stack(n_vox, block, *, voxel_um=0.2, seed=3):
    """n³ uint16 stack (SNR 5, PSF 0.2 µm) whose platelets lie in the bottom ``block`` planes (4 planes of margin)."""
    from tomocompare.imaging import synthetic_tomogram
    from tomocompare.voxelize import voxelize

    edge = n_vox * voxel_um
    top = (block - 4) * voxel_um
    table = an.random_packing("platelet", box_um=(0.0, edge, 0.0, edge, 0.0, top), n=int(round(0.012 * edge ** 2)),
                              radius_mean_um=3.0, radius_sd_um=0.4, thickness_um=1.0, orientation="aligned",
                              axis="z", spread_deg=10.0, min_gap_um=0.4, seed=seed)
    frac = voxelize(table, voxel_size=voxel_um, box_um=(0.0, edge, 0.0, edge, 0.0, edge), mode="fraction")
    img = synthetic_tomogram(frac, psf_sigma_um=0.2, noise_sigma=0.6 / 5.0, bit_depth=16, seed=seed)
    return table, img


def _same_result(a, b):
    """(label voxels that differ, table columns that differ) of two segmentation results."""
    n_diff = int(np.count_nonzero(np.asarray(a.labels.data) != np.asarray(b.labels.data)))
    if len(a.table) != len(b.table):
        return n_diff, ["rows"]
    return n_diff, [c for c in b.table.columns if c != "shape" and not np.array_equal(a.table[c], b.table[c])]


# ------------------------------------------------------------------ main
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="smaller sizes; the at_jam = false run is cited, not run")
    ap.add_argument("--json", default=None, help="write the result rows as JSON (for tomocompare bench)")
    ap.add_argument("--md", default=str(Path(__file__).with_name("results_skip.md")),
                    help="results page (default benchmarks/results_skip.md; '' for none)")
    ap.add_argument("--only", default="voxelize,segment,profile,simulate",
                    help="comma-separated stages to run (default all)")
    args = ap.parse_args(argv)
    only = {s.strip() for s in args.only.split(",") if s.strip()}
    quick = args.quick
    t_start = time.perf_counter()
    load0 = os.getloadavg()[0]
    table_rows, rows = [], []
    notes = []

    def record(stage, work, how, t_skip, t_full, identical, error, error_metric):
        """One table row and its JSON rows (skip, and full where measured)."""
        table_rows.append((stage, work, how, t_skip, t_full, identical))
        case = f"{stage}: {work}"
        if t_skip is not None:
            r = dict(stage="skip", case=case, setting="skip", time_s=t_skip, error=error, error_metric=error_metric)
            if t_full is not None:
                r.update(baseline_time_s=t_full, ratio=t_full / t_skip)
            rows.append(r)
        if t_full is not None:
            rows.append(dict(stage="skip", case=case, setting="full", time_s=t_full, error=0.0,
                             error_metric=error_metric, baseline_time_s=t_full, ratio=1.0))
        print(f"{stage:9s} {work[:60]:60s} skip {t_skip if t_skip is not None else float('nan'):8.3f} s  "
              f"full {t_full if t_full is not None else float('nan'):8.3f} s  {identical}", flush=True)

    study = None
    if only & {"voxelize", "profile"}:
        study = an.random_packing("platelet", box_um=STUDY_BOX, n=800, orientation="aligned", axis="x",
                                  spread_deg=15.0, seed=1)

    # voxelize ------------------------------------------------------------------------------------------
    if "voxelize" in only:
        from tomocompare.voxelize import voxelize

        v = 1.0 if quick else 0.5
        full_grid_binary(study.select(np.arange(5)), voxel_um=4.0, box_um=STUDY_BOX)  # compile
        t_skip, vol = median_time(lambda: voxelize(study, voxel_size=v, box_um=STUDY_BOX, mode="binary"))
        t_full, ref = _timed(lambda: full_grid_binary(study, voxel_um=v, box_um=STUDY_BOX))
        ndiff = int(np.count_nonzero(np.asarray(vol.data) != ref))
        record("voxelize", f"voxels outside each particle's bounding box, 800 platelets, binary, {v} µm "
               f"({ref.size / 1e6:.3g} M voxels)",
               "`_bbox` (tomocompare/voxelize.py) + per-row interval `_row_interval` (_voxelize_kernels.py "
               "`voxelize_slab`); without: full grid, every voxel × every particle (`_inside`, numba, here)",
               t_skip, t_full, f"{ndiff} of {ref.size} voxels differ", ndiff / ref.size, "fraction of voxels that differ")

        vv = 0.2 if quick else 0.1
        sparse = an.random_packing("platelet", box_um=(0.0, 40.0, 0.0, 40.0, 0.0, 10.0), n=60, radius_mean_um=3.0,
                                   radius_sd_um=0.4, orientation="aligned", axis="z", spread_deg=10.0, seed=2)
        sbox = (0.0, 40.0, 0.0, 40.0, 0.0, 80.0)
        with tempfile.TemporaryDirectory(prefix="bench-skip-", dir=os.environ.get("TMPDIR")) as tmp:
            tmp = Path(tmp)
            for ext in (".h5", ".zarr"):
                lib, own = tmp / f"lib{ext}", tmp / f"every{ext}"
                voxelize(sparse, voxel_size=vv, box_um=sbox, mode="fraction", out=lib)  # warm (compile, page cache)
                t_skip, _ = _timed(lambda: voxelize(sparse, voxel_size=vv, box_um=sbox, mode="fraction", out=lib))
                t_full, (n_written, n_slabs) = _timed(
                    lambda: voxelize_file_every_slab(sparse, own, voxel_um=vv, box_um=sbox))
                a, b = _read_back(lib), _read_back(own)
                same = float(np.abs(a.astype(np.float64) - b).max())
                (c_lib, c_all), (c_own, _) = _stored_chunks(lib), _stored_chunks(own)
                size_lib, size_own = _dir_bytes(lib), _dir_bytes(own)
                fmt = "HDF5" if ext == ".h5" else "zarr"
                how = (f"`_voxelize_to_file` (tomocompare/voxelize.py) neither computes nor writes a slab without "
                       f"particles; the store reads it back as 0 ({c_lib} of {c_all} chunks stored, "
                       f"{size_lib / 2**20:.1f} MiB); without: every slab zeroed and written, as before this skip "
                       f"(this script's loop: {c_own} chunks, {size_own / 2**20:.1f} MiB)")
                record("voxelize", f"slabs without particles left unwritten (out of core, {fmt}), fraction, {vv} µm, "
                       f"{n_slabs - n_written} of {n_slabs} slabs empty ({a.size / 1e6:.3g} M voxels)",
                       how, t_skip, t_full, f"identical (max |Δ| {same:g})" if same == 0 else f"max |Δ| {same:g}",
                       same, "max abs difference of the fraction volumes")
                for p in (lib, own):
                    import shutil

                    shutil.rmtree(p) if p.is_dir() else p.unlink()

    # segment -------------------------------------------------------------------------------------------
    if "segment" in only:
        seg_mod = importlib.import_module("tomocompare.segment")  # the module: its benchmark hook is flipped

        n_vox, block = (144, 48) if quick else (192, 48)
        truth, img = sparse_stack(n_vox, block)
        # fixed threshold (half-way between background 0.2 and foreground 0.8) and denoising
        kw = dict(threshold=0.5 * img.meta["imaging"]["intensity_scale"], denoise="gaussian", denoise_strength=0.7,
                  thickness_um=1.0, chunks=block, progress=False)

        def run_seg(skip):
            seg_mod._SKIP_EMPTY_BLOCKS = skip
            try:
                return seg_mod.segment(img, **kw)
            finally:
                seg_mod._SKIP_EMPTY_BLOCKS = True

        # after a warm-up (numba caches), 5 runs each, interleaved (with, without, with, ...) so that the load of
        # the shared machine weighs on both sides alike; medians of the totals and of each step
        run_seg(True)
        runs = {True: [], False: []}
        for _ in range(5):
            for skip in (True, False):
                t, res = _timed(lambda: run_seg(skip))
                runs[skip].append((t, res))
        t_skip, t_full = (float(np.median([t for t, _ in runs[k]])) for k in (True, False))
        res_skip, res_full = runs[True][-1][1], runs[False][-1][1]
        n_diff, cols_diff = _same_result(res_skip, res_full)
        blocks, skipped = res_skip.meta["n_blocks"], res_skip.meta["n_blocks_skipped"]
        skippable = ("classes_s", "holes_s", "separation_s", "measure_s")

        def steps(skip):
            med = {k: float(np.median([r.meta["timings_s"][k] for _, r in runs[skip]]))
                   for k in res_skip.meta["timings_s"] if k != "total_s"}
            return (", ".join(f"{k[:-2]} {v:.2f}" for k, v in med.items())
                    + f" (classes to measure: {sum(med[k] for k in skippable):.2f})")

        record("segment", f"blocks without particles, {n_vox}³ stack, chunks {block}: {skipped} of {blocks} blocks "
               f"skipped ({len(res_skip.table)} platelets of {len(truth)} placed)",
               "`segment` (tomocompare/segment.py): a block whose denoised maximum is ≤ the threshold is class 0 "
               "throughout; after the denoising pass (needed by every block for the threshold) it skips the "
               "classes, takes one background label without `ndi.label` in the hole filling "
               "(`label_blocks(uniform=...)`, tomocompare/_chunked.py), and is skipped by the separation "
               "(labelling, moments, face tensors, columns, cuts, `grow_labels_blocks(zero_blocks=...)`) and the "
               "measurement (`apply_lut_blocks(zero_blocks=...)`); still every block: denoising and the grey "
               "levels (step 7), and the hole moments where a block is no larger than the largest hole filled. "
               "Median seconds per step with the skip: "
               f"{steps(True)}; without: {steps(False)}. Without: the same call with "
               "`tomocompare.segment._SKIP_EMPTY_BLOCKS = False` (benchmark hook); medians of 5 interleaved runs "
               "each",
               t_skip, t_full,
               ("labels and table identical" if n_diff == 0 and not cols_diff else
                f"{n_diff} voxels differ, columns differ: {cols_diff}"),
               float(n_diff), "label voxels that differ, skip vs no skip")

    # profile -------------------------------------------------------------------------------------------
    if "profile" in only:
        from tomocompare.voxelize import voxelize

        def profile_pair(src, label, vol_txt):
            t_skip, r_skip = median_time(lambda: measure(src, bins=40, wavelength=100.0, percolation=False,
                                                         orientation=False))
            t_full, r_full = median_time(lambda: measure(src, bins=40, wavelength=100.0))
            d = float(np.abs(r_skip.profile["density"] - r_full.profile["density"]).max())
            record("profile", f"percolation and orientation not asked, {label}",
                   f"`measure(..., percolation=False, orientation=False)` (tomocompare/_profile_table.py "
                   f"`measure_table` / _profile_volume.py `measure_volume`): {vol_txt}", t_skip, t_full,
                   "density profile identical" if d == 0 else f"density max |Δ| {d:g}", d,
                   "max abs density difference per bin")

        profile_pair(study, "table route, 800 platelets",
                     "no k-d tree + GJK contact networks, no normals statistics")
        vol = voxelize(study, voxel_size=0.5, box_um=STUDY_BOX, mode="fraction")
        profile_pair(vol, f"volume route, fraction 0.5 µm {vol.shape}",
                     "no 26-connected regions, no structure tensor")

    # simulate (and the frames of its run) ----------------------------------------------------------------
    if only & {"profile", "simulate"}:
        import sim

        scene = sim.preset("small").replace(fronts={"speed_um_s": 15.0})
        with tempfile.TemporaryDirectory(prefix="bench-skip-run-", dir=os.environ.get("TMPDIR")) as tmp:
            run_jam = Path(tmp) / "jam"
            res_jam = sim.run(scene, run_jam, show_progress=False)
            if "profile" in only:
                t_skip, r_jam = median_time(lambda: measure(run_jam, bins=40))
                t_full, tl = _timed(lambda: measure_trajectory(run_jam, bins=40))
                jf = res_jam.jam_frame
                d = (float(np.abs(tl["profiles"][jf]["density"] - r_jam.profile["density"]).max())
                     if jf is not None else float("nan"))
                record("profile", f"frames not needed: run dir at its jam frame vs all {tl['frame'].size} frames "
                       f"(`small` at 15 µm/s)",
                       "`measure(run_dir)` reads and measures only the jam frame "
                       "(tomocompare/_profile_measure.py `load`); "
                       "without: `measure_trajectory` (every frame)", t_skip, t_full,
                       "jam-frame profile identical" if d == 0 else f"density max |Δ| {d:g}", d,
                       "max abs density difference per bin at the jam frame")
            if "simulate" in only:
                if quick:
                    record("simulate", f"steps after the jam: stop at jamming (jam frame {res_jam.jam_frame}, "
                           f"{res_jam.steps} steps) vs 38,240 steps to the end (cited, results_simulate.md §6)",
                           "`[stop] at_jam = true` (sim/_run.py `execute`, `sim._jam.jam_state`)",
                           res_jam.wall_time_s, None, "jam frame is the run's frame (not rerun with --quick)",
                           None, "")
                else:
                    run_all = Path(tmp) / "all"
                    res_all = sim.run(scene.replace(stop={"at_jam": False}), run_all, show_progress=False)
                    jf = res_jam.jam_frame
                    a = sim.open_trajectory(run_jam).frame(jf)
                    b = sim.open_trajectory(run_all).frame(jf)
                    dx = float(np.abs(a.centers_um - b.centers_um).max())
                    record("simulate", f"steps after the jam (`small` at 15 µm/s): {res_jam.steps} of "
                           f"{res_all.steps} steps, jam frame {jf}",
                           "`[stop] at_jam = true` (default; sim/_run.py `execute` stops once `sim._jam.jam_state` "
                           "confirms the jam); without: `at_jam = false` (runs until all bodies are engulfed)",
                           res_jam.wall_time_s, res_all.wall_time_s,
                           f"jam frame identical (max |Δ centre| {dx:g} µm)" if dx == 0 else
                           f"jam frame max |Δ centre| {dx:g} µm", dx, "max centre difference at the jam frame (µm)")
                    notes.append(f"Steps: {res_jam.steps} with the stop at jamming, {res_all.steps} without "
                                 f"({1 - res_jam.steps / res_all.steps:.0%} saved; results_simulate.md §6 measured "
                                 f"24,000 of 38,240 = 37 % on the same scene).")
    if "simulate" in only:
        table_rows.append(("simulate", "integration of engulfed bodies",
                           "frozen group: `fix setforce 0 0 0`, out of group `mobile` (fronts, drag, walls), "
                           "`neigh_modify exclude group frozen frozen` (sim/_run.py `Model`, `_freeze`). No switch: "
                           "not measured with/without. Cited (results_simulate.md §4, platelets-18-15 full scale, "
                           "43,326 spheres): 27.7 ms/step over the first 1,000 steps, 15.0 ms/step mean over the "
                           "77,620 steps to the end (engulfed 33 % at 0.15 s, 78 % at 1.0 s, 100 % at the end)",
                           None, None, "— (nothing computed twice)"))

    # page ----------------------------------------------------------------------------------------------
    m = machine()
    wall = time.perf_counter() - t_start
    cmd = "python benchmarks/bench_skip.py" + (" --quick" if quick else "")
    lines = ["# Skipping what a scene does not need", "",
             f"command: `{cmd}` (through `flock /tmp/bench.lock nice -n 10`)  ",
             f"machine: {m['cpu']}, {m['cores']} cores (shared; 1-min load average {load0:.1f} at the start, "
             f"{os.getloadavg()[0]:.1f} at the end), Python {m['python']}, commit {m['commit']}; "
             f"run {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {wall:.0f} s in all.", "",
             "Times: median of 3 after a warm-up where a library call is cheap (voxelize in memory, profile), one run "
             "otherwise (after a warm-up run that compiles the kernels). \"without\" and \"with\" are measured in the "
             "same run; a side written out in this script (not a library call) is named in the *how* column.", "",
             "| stage | work skipped | how (code location) | time with skip | time without | ratio | "
             "result identical? (error) |",
             "| --- | --- | --- | --- | --- | --- | --- |"]

    def fmt_t(t):
        return "—" if t is None else (f"{t * 1e3:.1f} ms" if t < 1 else f"{t:.2f} s")

    for stage, work, how, ts, tf, ident in table_rows:
        ratio = f"{tf / ts:.1f}×" if ts and tf else "—"
        lines.append(f"| {stage} | {work} | {how} | {fmt_t(ts)} | {fmt_t(tf)} | {ratio} | {ident} |")
    lines += [""] + notes + ([""] if notes else [])
    if args.md:
        Path(args.md).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    write_rows(rows, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
