"""Benchmark of tomocompare.voxelize: run time against volume error, against a numpy baseline and the floor.

In one run:

1. **Accuracy × time sweep** on a small platelet scene (radius 4 ± 1 µm, thickness 1 µm, random
   orientations): every voxel size × mode/supersampling level → seconds and relative total-volume
   error against the analytic volume, next to the plain numpy baseline (binary, and fraction by
   point supersampling) measured on the same grid.
2. **The study's scene**: 800 platelets in 100 × 50 × 50 µm³ (``analysis.random_packing``, seed 1,
   ~17 vol.%) at 0.05 µm voxels = 2×10⁹ voxels:
   * binary in memory (uint8, 2 GB) against (a) the numpy baseline and (b) the floor, the time to
     allocate and fill the same uint8 array once (``np.ones``; ``arr[...] = 1`` also shown);
   * fraction out-of-core into HDF5, slab by slab, in a child process whose peak RSS (VmHWM) is
     reported, against the floor of writing the same dataset (same chunks) filled with ones.
   ``--quick`` uses the sub-box 0–25 µm on every axis of the same scene (1.25×10⁸ voxels) and
   (only the particles wholly inside it) and fewer repeats, and runs in about a minute.

Usage::

    nice -n 10 .venv/bin/python benchmarks/bench_voxelize.py [--quick] [--repeats N] [--out results.md]

Prints a table and writes ``benchmarks/results_voxelize.md`` (command, machine, medians, ratios).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
STUDY_BOX = (0.0, 100.0, 0.0, 50.0, 0.0, 50.0)
QUICK_BOX = (0.0, 25.0, 0.0, 25.0, 0.0, 25.0)


# ------------------------------------------------------------------ numpy baseline
def numpy_voxelize(table, *, voxel_size, box_um, supersample=1):
    """Plain vectorised-numpy voxelizer: per particle, inside-test of its bounding-box voxel grid.

    ``supersample`` = 1: binary (voxel centre inside, uint8); > 1: fraction by N³ point samples per
    voxel (float32, summed over particles and clipped at 1). Same grid as tomocompare.voxelize.
    """
    from tomocompare.voxelize import _bbox, _grid, _particle_arrays

    origin, shape, _ = _grid(table, (voxel_size,) * 3, box_um, None)
    kinds, rots, centers, radii, halves, ext = _particle_arrays(table, "binary")
    bbox, inside = _bbox(centers, ext, origin, shape, (voxel_size,) * 3)
    out = np.zeros(shape, np.uint8 if supersample == 1 else np.float32)
    oz, oy, ox = origin
    v = voxel_size
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    for p in np.nonzero(inside)[0]:
        k0, k1, j0, j1, i0, i1 = bbox[p]
        z = oz + (np.arange(k0, k1 + 1) + 0.5) * v - centers[p, 2]
        y = oy + (np.arange(j0, j1 + 1) + 0.5) * v - centers[p, 1]
        x = ox + (np.arange(i0, i1 + 1) + 0.5) * v - centers[p, 0]
        acc = None
        for dz in offsets:
            for dy in offsets:
                for dx in offsets:
                    Z, Y, X = np.meshgrid(z + dz * v, y + dy * v, x + dx * v, indexing="ij", sparse=True)
                    rot = rots[p]
                    if kinds[p] == 0:
                        n = rot[:, 2]
                        zb = X * n[0] + Y * n[1] + Z * n[2]
                        rho2 = X * X + Y * Y + Z * Z - zb * zb
                        ins = (np.abs(zb) <= halves[p]) & (rho2 <= radii[p] ** 2)
                    elif kinds[p] == 1:
                        ins = np.ones(np.broadcast_shapes(Z.shape, Y.shape, X.shape), bool)
                        for c in range(3):
                            ins &= np.abs(X * rot[0, c] + Y * rot[1, c] + Z * rot[2, c]) <= radii[p]
                    else:
                        ins = X * X + Y * Y + Z * Z <= radii[p] ** 2
                    acc = ins.astype(np.float32) if acc is None else acc + ins
        view = out[k0:k1 + 1, j0:j1 + 1, i0:i1 + 1]
        if supersample == 1:
            view |= acc.astype(np.uint8)
        else:
            np.minimum(view + acc / supersample**3, 1.0, out=view)
    return out


# ------------------------------------------------------------------ helpers
def machine() -> str:
    model = "unknown CPU"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numba

    mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    return (f"{model}, {os.cpu_count()} cores, {mem:.0f} GiB RAM, numba {numba.__version__} threads "
            f"{numba.get_num_threads()}, numpy {np.__version__}, Python {platform.python_version()}")


def timed(fn, repeats):
    times, result = [], None
    for _ in range(repeats):
        result = None
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), result


def volume_of(data, voxel_volume):
    return float(np.asarray(data).sum(dtype=np.float64)) * voxel_volume


def study_scene(box):
    from analysis import random_packing

    table = random_packing("platelet", box_um=STUDY_BOX, n=800, seed=1)
    if box != STUDY_BOX:  # the particles wholly inside the sub-box, so that the reference stays analytic
        c, br = table.centers_um, table.bounding_radius_um
        lo, hi = np.asarray(box[0::2]), np.asarray(box[1::2])
        table = table.select(np.all((c - br[:, None] >= lo) & (c + br[:, None] <= hi), axis=1))
    return table


# ------------------------------------------------------------------ parts
def sweep(repeats, quick):
    from analysis import random_packing
    from tomocompare.voxelize import voxelize

    box = (0.0, 20.0, 0.0, 20.0, 0.0, 20.0) if quick else (0.0, 30.0, 0.0, 30.0, 0.0, 30.0)
    table = random_packing("platelet", box_um=box, n=12 if quick else 30, seed=2)
    ref = float(table.volumes_um3.sum())  # all inside the box (bounding spheres are kept inside)
    rows = []
    sizes = (0.2, 0.1) if quick else (0.2, 0.1, 0.05)
    for v in sizes:
        dv = v**3
        nvox = int(np.prod(voxelize(table, voxel_size=v, box_um=box, mode="binary").shape))
        t, vol = timed(lambda: voxelize(table, voxel_size=v, box_um=box, mode="binary"), repeats)
        rows.append(dict(voxel_um=v, method="voxelize binary", seconds=t, rel_error=volume_of(vol.data, dv) / ref - 1,
                         nvox=nvox))
        for n in (1, 2, 4, 8):
            t, vol = timed(lambda: voxelize(table, voxel_size=v, box_um=box, mode="fraction", supersample=n), repeats)
            rows.append(dict(voxel_um=v, method=f"voxelize fraction ss={n}", seconds=t,
                             rel_error=volume_of(vol.data, dv) / ref - 1, nvox=nvox))
        t, arr = timed(lambda: numpy_voxelize(table, voxel_size=v, box_um=box), 1)
        rows.append(dict(voxel_um=v, method="numpy binary", seconds=t, rel_error=volume_of(arr, dv) / ref - 1,
                         nvox=nvox))
        for n in ((2,) if quick or v < 0.1 else (2, 4)):
            t, arr = timed(lambda: numpy_voxelize(table, voxel_size=v, box_um=box, supersample=n), 1)
            rows.append(dict(voxel_um=v, method=f"numpy fraction {n}³ points", seconds=t,
                             rel_error=volume_of(arr, dv) / ref - 1, nvox=nvox))
    return {"table_n": len(table), "box_um": box, "reference_um3": ref, "rows": rows}


_CHILD = r"""
import json, sys, time
from analysis import read_particles
from tomocompare.voxelize import voxelize
import numpy as np
table = read_particles(sys.argv[1])
box = tuple(json.loads(sys.argv[3]))
import os, pathlib
warm = pathlib.Path(sys.argv[2]).with_name("warm.h5")
voxelize(table.select([0]), voxel_size=0.5, box_um=box, mode="fraction", out=warm)  # compile, import dask
os.unlink(warm)
t0 = time.perf_counter()
vol = voxelize(table, voxel_size=float(sys.argv[4]), box_um=box, mode=sys.argv[5], out=sys.argv[2])
t = time.perf_counter() - t0
hwm = [l for l in open("/proc/self/status") if l.startswith("VmHWM")][0].split()[1]
total = float(vol.data.sum(dtype=np.float64).compute()) * vol.voxel_volume_um3
print(json.dumps({"seconds": t, "peak_rss_mib": int(hwm) / 1024, "shape": vol.shape, "volume_um3": total}))
"""


def write_floor(path, shape, dtype):
    """Floor of the out-of-core write: the same HDF5 dataset (chunks, slabs) filled with ones."""
    import h5py

    from tomocompare.voxelize import _slab_planes

    nz, ny, nx = shape
    slab = _slab_planes(shape, dtype)
    buf = np.ones((slab, ny, nx), dtype)
    t0 = time.perf_counter()
    with h5py.File(path, "w") as h:
        ds = h.create_dataset("volume", shape=shape, dtype=dtype, chunks=(slab, min(ny, 256), min(nx, 256)))
        for z0 in range(0, nz, slab):
            z1 = min(nz, z0 + slab)
            ds[z0:z1] = buf[: z1 - z0]
    return time.perf_counter() - t0


def study(repeats, quick, tmpdir):
    from analysis import write_particles
    from tomocompare.voxelize import voxelize

    box = QUICK_BOX if quick else STUDY_BOX
    v = 0.05
    table = study_scene(box)
    ref = float(table.volumes_um3.sum())  # random_packing keeps every bounding sphere inside the box
    res = {"box_um": box, "voxel_um": v, "n_particles": len(table), "reference_um3": ref,
           "solid_fraction": ref / float(np.prod(np.diff(np.asarray(box).reshape(3, 2), axis=1)))}
    shape = voxelize(table.select([0]), voxel_size=v, box_um=box, mode="binary").shape
    res["shape"] = shape
    res["nvox"] = int(np.prod(shape))
    t, vol = timed(lambda: voxelize(table, voxel_size=v, box_um=box, mode="binary"), repeats)
    res["binary_s"] = t
    res["binary_rel_error"] = volume_of(vol.data, v**3) / ref - 1
    del vol
    t, ones = timed(lambda: np.ones(shape, np.uint8), repeats)
    res["floor_ones_s"] = t
    t, _ = timed(lambda: ones.__setitem__(Ellipsis, 1), repeats)
    res["floor_fill_s"] = t
    ones = _ = None
    t, arr = timed(lambda: numpy_voxelize(table, voxel_size=v, box_um=box), 1)
    res["numpy_binary_s"] = t
    res["numpy_binary_rel_error"] = volume_of(arr, v**3) / ref - 1
    del arr
    scene_file = Path(tmpdir) / "scene.npz"
    write_particles(table, scene_file)
    out = Path(tmpdir) / "fraction.h5"
    proc = subprocess.run([sys.executable, "-c", _CHILD, str(scene_file), str(out), json.dumps(box), str(v),
                           "fraction"], capture_output=True, text=True, env={**os.environ, "TOMOCOMPARE_PROGRESS": "0"})
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr)
    child = json.loads(proc.stdout.strip().splitlines()[-1])
    res["ooc_fraction_s"] = child["seconds"]
    res["ooc_peak_rss_mib"] = child["peak_rss_mib"]
    res["ooc_fraction_rel_error"] = child["volume_um3"] / ref - 1
    res["ooc_file_gib"] = out.stat().st_size / 2**30
    out.unlink()
    floor_file = Path(tmpdir) / "floor.h5"
    res["floor_ooc_write_s"] = write_floor(floor_file, shape, np.float32)
    floor_file.unlink()
    return res


# ------------------------------------------------------------------ report
def report(sw, st, args, cmd, elapsed):
    lines = []
    p = lines.append
    p("# voxelize benchmark")
    p("")
    p(f"Command: `{cmd}`  ")
    p(f"Machine: {machine()}  ")
    p(f"Date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; total run time {elapsed:.0f} s; "
      f"medians of {args.repeats} repeats (numpy baselines: 1 run). The machine was shared with other jobs: "
      f"1-minute load average {args.load_start:.1f} at the start, {os.getloadavg()[0]:.1f} at the end "
      f"(on {os.cpu_count()} cores), so absolute times are inflated; ratios are measured in the same run.")
    p("")
    p(f"## Run time against volume error ({sw['table_n']} platelets, R = 4 ± 1 µm, t = 1 µm, random "
      f"orientations, box {sw['box_um']} µm, analytic volume {sw['reference_um3']:.2f} µm³)")
    p("")
    p("| voxel µm | voxel / t | method | seconds | rel. volume error | × numpy binary |")
    p("| ---: | ---: | :--- | ---: | ---: | ---: |")
    base = {r["voxel_um"]: r["seconds"] for r in sw["rows"] if r["method"] == "numpy binary"}
    for r in sw["rows"]:
        p(f"| {r['voxel_um']:g} | {r['voxel_um'] / 1.0:g} | {r['method']} | {r['seconds']:.3f} | "
          f"{r['rel_error']:+.2e} | {base[r['voxel_um']] / r['seconds']:.1f} |")
    p("")
    which = "sub-box 0–25 µm on each axis (--quick)" if args.quick else "full 100 × 50 × 50 µm³ box"
    p(f"## The study's scene: {st['n_particles']} platelets ({which}), 0.05 µm voxels, grid {tuple(st['shape'])} "
      f"= {st['nvox']:.3g} voxels, solid fraction {st['solid_fraction']:.3f}")
    p("")
    p("| what | seconds | ratio | rel. volume error |")
    p("| :--- | ---: | ---: | ---: |")
    p(f"| voxelize binary, in memory (uint8) | {st['binary_s']:.2f} | 1 | {st['binary_rel_error']:+.2e} |")
    p(f"| floor: `np.ones(shape, uint8)` (allocate + fill) | {st['floor_ones_s']:.2f} | "
      f"voxelize / floor = {st['binary_s'] / st['floor_ones_s']:.2f} | |")
    p(f"| floor: `arr[...] = 1` (fill only) | {st['floor_fill_s']:.2f} | "
      f"voxelize / fill = {st['binary_s'] / st['floor_fill_s']:.2f} | |")
    p(f"| numpy baseline binary | {st['numpy_binary_s']:.2f} | numpy / voxelize = "
      f"{st['numpy_binary_s'] / st['binary_s']:.1f} | {st['numpy_binary_rel_error']:+.2e} |")
    p(f"| voxelize fraction, out-of-core HDF5 (float32, {st['ooc_file_gib']:.2f} GiB file) | "
      f"{st['ooc_fraction_s']:.2f} | 1 | {st['ooc_fraction_rel_error']:+.2e} |")
    p(f"| floor: write the same HDF5 dataset of ones, slab by slab | {st['floor_ooc_write_s']:.2f} | "
      f"voxelize / floor = {st['ooc_fraction_s'] / st['floor_ooc_write_s']:.2f} | |")
    p("")
    p(f"Peak RSS of the out-of-core fraction run (child process, VmHWM, includes Python + numba + the table): "
      f"**{st['ooc_peak_rss_mib']:.0f} MiB**.")
    p("")
    g1 = st["binary_s"] / st["floor_ones_s"]
    g2 = st["numpy_binary_s"] / st["binary_s"]
    g3 = st["ooc_fraction_s"] / st["floor_ooc_write_s"]
    where = "sub-box of the study's scene, --quick" if args.quick else "the study's scene"
    p(f"Goals ({where}): within 3× of the floor — binary in memory "
      f"{g1:.2f}× `np.ones` ({'met' if g1 <= 3 else 'NOT met'}), fraction out-of-core {g3:.2f}× the write floor "
      f"({'met' if g3 <= 3 else 'NOT met'}); ≥ 10× faster than the numpy baseline — {g2:.1f}× "
      f"({'met' if g2 >= 10 else 'NOT met'}).")
    if args.quick:
        p("")
        p("--quick: only the particles of the study's scene lying wholly inside the sub-box (so the reference "
          "volume stays analytic); the solid fraction is therefore lower than the full scene's.")
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="sub-box of the study scene, fewer sizes (< 60 s)")
    ap.add_argument("--repeats", type=int, default=None, help="repeats per timing (default 3, quick 1)")
    ap.add_argument("--out", default=str(HERE / "results_voxelize.md"), help="markdown report path")
    ap.add_argument("--tmpdir", default=None, help="folder for the out-of-core files (default system temp)")
    ap.add_argument("--json", default=None, help="also write the sweep rows as JSON (for tomocompare bench)")
    args = ap.parse_args(argv)
    args.repeats = args.repeats or (1 if args.quick else 3)
    args.load_start = os.getloadavg()[0]
    os.environ.setdefault("TOMOCOMPARE_PROGRESS", "0")
    cmd = "python benchmarks/bench_voxelize.py " + " ".join(argv if argv is not None else sys.argv[1:])
    t0 = time.perf_counter()
    from analysis import ParticleTable
    from tomocompare.voxelize import voxelize

    voxelize(ParticleTable({"shape": ["platelet"], "x": [0], "y": [0], "z": [0], "radius": [1], "thickness": [0.5],
                            "nx": [0], "ny": [0], "nz": [1]}), voxel_size=0.2, mode="fraction")  # compile
    sw = sweep(args.repeats, args.quick)
    with tempfile.TemporaryDirectory(dir=args.tmpdir) as tmp:
        st = study(args.repeats, args.quick, tmp)
    text = report(sw, st, args, cmd.strip(), time.perf_counter() - t0)
    print(text)
    Path(args.out).write_text(text)
    print(f"wrote {args.out}", file=sys.stderr)
    if args.json:
        sys.path.insert(0, str(HERE))
        from _common import write_rows

        base = {r["voxel_um"]: r["seconds"] for r in sw["rows"] if r["method"] == "numpy binary"}
        write_rows([{"stage": "voxelize", "case": r["method"], "setting": f"{r['method']} @ {r['voxel_um']} µm",
                     "time_s": r["seconds"], "error": r["rel_error"], "error_metric": "relative volume error",
                     "baseline_time_s": base.get(r["voxel_um"]),
                     "ratio": base[r["voxel_um"]] / r["seconds"] if r["voxel_um"] in base else None}
                    for r in sw["rows"]], args.json)


if __name__ == "__main__":
    main()
