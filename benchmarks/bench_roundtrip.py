"""Round trip on the model's own output: jam frame → voxelize → synthetic tomogram → segment → table.

Walls: the jam frames of ``sim.run`` s of ``sim.preset("small")`` (39 platelets, R ~ N(4, 1) µm,
t = 1 µm, a 24 µm box, fronts at 25 µm/s; seeds 1 and 2) and of the study's cases at half scale
(``platelets-10-15``, ``platelets-18-15``, ``cubes-18-15``: 10 % / 18 % solid, fronts at 15 µm/s,
the 25 × 50 × 25 µm³ box, seed 1, as ``tomocompare validate-model --scale 0.5``), voxelized in
fraction mode (``tomocompare.voxelize``) at 0.25 µm (4 voxels per thickness; PSF σ 0.2 µm) and
0.1 µm (PSF σ 0.1 µm) over the whole box, and at 0.05 µm (PSF σ 0.05 µm) over a 16 µm cube of
the wall (x 4–20 µm, the box's middle in y and z), all with a phase halo of 0.3 and Gaussian noise
at SNR 5 (``tomocompare.imaging.synthetic_tomogram``), then segmented with the defaults of
``tomocompare.segment`` (Otsu, ``separation="oriented"``; cubes ``shape="cube"``). Settings, in
the same run: ``full`` (the defaults), ``no stacks`` (the junction split without the face-plane
and in-plane splits of ``tomocompare._stacks``; 0.25 µm only), ``baseline`` (``junctions=False``,
the pipeline before issue 18; 0.25 µm, and 0.1 µm on the small frames) and, with
``--baseline-commit REV``, ``before (REV)``: the same stacks segmented with that commit's defaults
(checked out in a temporary worktree, run in a process of its own, benchmarks/_segment_worker.py).

Scored by ``tomocompare._roundtrip``: recall over the true particles wholly inside the imaged box,
precision over the segmented ones not touching its faces (match: centres within R/2 and normals
within 10°, cubes: misorientation up to the cube's symmetry, one-to-one), median normal and radius
errors of the matches, the RMS difference of the two tables' density profiles across x (1 µm
slabs, exact slab volumes; whole boxes only: the tables are not clipped to a cube) and the maximum
of the segmented table's profile; run time of ``segment`` (numba compiled beforehand).

Existing runs (``--run-dir LABEL=PATH``, repeatable) are walls of their own: their wall is read by
``tomocompare._run_dir.run_wall_table`` (the jam frame), their box from run.json, the particle shape from
the table and the noise seed from run.json's ``seed``; the imaging and scoring are those above.

Usage::

    nice -n 19 python benchmarks/bench_roundtrip.py --json benchmarks/results_roundtrip.json \\
        --page benchmarks/results_roundtrip.md [--frames DIR] [--quick] [--run-dir LABEL=PATH ...] \\
        [--setting full]
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


os.environ.setdefault("TOMOCOMPARE_PROGRESS", "0")
sys.path.insert(0, str(Path(__file__).parent))
ROOT = Path(__file__).resolve().parents[1]

from _common import machine, write_rows  # noqa: E402

from analysis import read_particles, write_particles  # noqa: E402
from tomocompare import _junctions  # noqa: E402
from tomocompare._run_dir import read_run_json, run_wall_table  # noqa: E402
from tomocompare._roundtrip import density_profile_rms, match_tables  # noqa: E402
from tomocompare.imaging import synthetic_tomogram  # noqa: E402
from tomocompare.segment import segment  # noqa: E402
from tomocompare.voxelize import voxelize  # noqa: E402

HALO, SNR = 0.3, 5.0
SMALL_BOX = (0.0, 24.0, 0.0, 24.0, 0.0, 24.0)
HALF_BOX = (0.0, 25.0, 0.0, 50.0, 0.0, 25.0)
#: (label, preset, scale, seed, box µm, shape)
FRAMES = [("small s1", "small", 1.0, 1, SMALL_BOX, "platelet"),
          ("small s2", "small", 1.0, 2, SMALL_BOX, "platelet"),
          ("platelets 10 % 15 µm/s", "platelets-10-15", 0.5, 1, HALF_BOX, "platelet"),
          ("platelets 18 % 15 µm/s", "platelets-18-15", 0.5, 1, HALF_BOX, "platelet"),
          ("cubes 18 % 15 µm/s", "cubes-18-15", 0.5, 1, HALF_BOX, "cube")]
#: (voxel µm, PSF σ µm, crop: a 16 µm cube of the wall, or the whole box)
SETTINGS = [(0.25, 0.2, False), (0.1, 0.1, False), (0.05, 0.05, True)]
#: frames imaged at 0.05 µm (the 16 µm cube: 33 M voxels each)
FINE = ("small s1", "platelets 18 % 15 µm/s")


def jam_frame(preset: str, scale: float, seed: int, frames: Path):
    """The jam frame's table of one run, simulated into ``frames`` unless it is there already."""
    import sim

    out = frames / f"{preset}-x{scale:g}-s{seed}"
    if not (out / "run.json").exists():
        scene = sim.preset(preset)
        box = [v * scale for v in scene.params["box"]["size_um"]]
        scene = scene.replace(seed=int(seed), box={"size_um": box}, name=out.name)
        sim.run(scene, out, show_progress=False)
    return run_wall_table(out)


def run_dir_frame(spec: str):
    """A wall of ``--run-dir LABEL=PATH``: (label, the run's wall table, noise seed, box µm, particle shape).

    The wall is :func:`tomocompare._run_dir.run_wall_table`'s (the jam frame); the box is run.json's
    ``box_um`` (else the table's meta), the seed run.json's ``seed`` (else 1), the shape the table's.
    """
    label, sep, path = spec.partition("=")
    if not sep or not label or not path:
        raise SystemExit(f"--run-dir takes LABEL=PATH, got {spec!r}")
    table = run_wall_table(path)
    meta = read_run_json(path)
    box = meta.get("box_um") or table.meta.get("box_um")
    if box is None:
        raise SystemExit(f"--run-dir {spec!r}: run.json records no box_um")
    shapes = set(np.asarray(table["shape"]).tolist())
    if len(shapes) != 1 or shapes.pop() not in ("platelet", "cube"):
        raise SystemExit(f"--run-dir {spec!r}: expected one particle shape (platelet or cube)")
    return label, table, int(meta.get("seed", 1)), tuple(float(v) for v in box), str(table["shape"][0])


def image_wall(table, box_um, voxel_um, psf_um, seed):
    """The synthetic tomogram of a wall: ``table`` voxelized in fraction mode over ``box_um``, then the imaging
    model (PSF σ ``psf_um``, phase halo ``HALO``, Gaussian noise at ``SNR``, 16-bit, noise seed ``seed``)."""
    frac = voxelize(table, voxel_size=voxel_um, box_um=box_um, mode="fraction")
    return synthetic_tomogram(frac, psf_sigma_um=psf_um, halo=HALO, noise_sigma=0.6 / SNR, bit_depth=16, seed=seed)


def crop_box(box):
    """The 16 µm cube of the wall: x 4–20 µm, centred in y and z."""
    cy, cz = 0.5 * (box[2] + box[3]), 0.5 * (box[4] + box[5])
    return (4.0, 20.0, cy - 8.0, cy + 8.0, cz - 8.0, cz + 8.0)


def _warm_up():
    """Compile the numba kernels, so that no timed row pays for it (the baseline's worker does the same)."""
    from _segment_worker import warm_up

    warm_up()


def _settings(label, vs):
    yield "full", {}
    if vs == 0.25:
        yield "no stacks", {"_stacks": False}
    if vs == 0.25 or (vs == 0.1 and label.startswith("small")):
        yield "baseline", {"junctions": False}


#: the commit whose code runs (read once, at the start: commits made while a run goes on do not change it)
_COMMIT = [None]


def _row(label, setting, vs, psf, imaged, img, table, found, dt, junctions_s, n_merged, warnings, crop):
    """One result row: the found table scored against the true one (and printed)."""
    m = match_tables(table, found, box_um=imaged)
    d = density_profile_rms(table, found, box_um=imaged) if not crop else None
    row = dict(stage="roundtrip", case=label, setting=setting, voxel_um=vs, psf_um=psf, box_um=list(imaged), halo=HALO,
               snr=SNR, shape=list(img.shape), time_s=dt, junctions_s=junctions_s, error=1.0 - m["recall"],
               error_metric="1 - recall", **{k: v for k, v in m.items() if k != "pairs"},
               density_rms=d["rms"] if d else None, density_max_true=d["max_true"] if d else None,
               density_max_found=d["max_found"] if d else None, n_merged=n_merged, warnings=warnings,
               commit=_COMMIT[0])
    dens = f"rms {d['rms']:.3f} max {d['max_found']:.2f}" if d else "(cube of the wall)"
    print(f"{label} {vs:g} µm {setting:9s} R {m['recall']:.3f} P {m['precision']:.3f} "
          f"n {m['n_true']}/{m['n_found']} normal {m['normal_err_median_deg']:.2f}° "
          f"radius {m['radius_err_median']:.3f} {dens} {dt:.1f} s", flush=True)
    return row


class _Baseline:
    """A baseline commit checked out in a temporary worktree, segmenting in a worker process of its own
    (benchmarks/_segment_worker.py with that tree on ``PYTHONPATH``): the same stacks, the same run."""

    def __init__(self, commit, tmp):
        self.commit, self.tmp = commit, Path(tmp)
        self.tree = self.tmp / "baseline"
        subprocess.run(["git", "worktree", "add", "--detach", str(self.tree), commit], cwd=ROOT, check=True,
                       capture_output=True)
        env = dict(os.environ, PYTHONPATH=str(self.tree), TOMOCOMPARE_PROGRESS="0")
        self.proc = subprocess.Popen([sys.executable, str(Path(__file__).parent / "_segment_worker.py")], env=env,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, cwd=self.tmp)
        json.loads(self.proc.stdout.readline())  # compiled and ready
        self.n = 0

    def segment(self, img, shape):
        self.n += 1
        npz, out = self.tmp / f"stack{self.n}.npz", self.tmp / f"found{self.n}.csv"
        np.savez(npz, data=np.asarray(img.data), voxel_size_um=np.asarray(img.voxel_size_um),
                 origin_um=np.asarray(img.origin_um))
        self.proc.stdin.write(json.dumps({"npz": str(npz), "shape": shape, "out": str(out)}) + "\n")
        self.proc.stdin.flush()
        reply = json.loads(self.proc.stdout.readline())
        found = read_particles(out)
        npz.unlink()
        out.unlink()
        return found, reply

    def close(self):
        self.proc.stdin.close()
        self.proc.wait()
        subprocess.run(["git", "worktree", "remove", "--force", str(self.tree)], cwd=ROOT, capture_output=True)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", metavar="PATH")
    p.add_argument("--page", metavar="PATH")
    p.add_argument("--frames", metavar="DIR", help="keep the simulated runs here and reuse them (default: temporary)")
    p.add_argument("--quick", action="store_true", help="the small frame of seed 1 at 0.25 and 0.1 µm only")
    p.add_argument("--only", metavar="TEXT", action="append",
                   help="only the walls whose label contains TEXT (repeatable); their rows replace those of the "
                        "same walls and voxel sizes in an existing --json, the others are kept")
    p.add_argument("--voxel", metavar="UM", type=float, action="append",
                   help="only these voxel sizes (repeatable; of 0.25, 0.1, 0.05; 0.05 named here images every "
                        "wall's 16 µm cube, not only those of FINE)")
    p.add_argument("--run-dir", metavar="LABEL=PATH", action="append", default=[],
                   help="also score this existing simulation run directory as a wall labelled LABEL (repeatable; "
                        "with --run-dir and no --only, only these walls)")
    p.add_argument("--tables", metavar="DIR", help="write each wall's true table and each row's segmented table here")
    p.add_argument("--setting", metavar="NAME", action="append",
                   help="only these settings (repeatable; of full, no stacks, baseline)")
    p.add_argument("--baseline-commit", metavar="REV",
                   help="also segment every stack with this commit's defaults (a temporary worktree, its own "
                        "process), in the same run: the setting 'before (REV)'")
    args = p.parse_args(argv)
    frames = FRAMES[:1] if args.quick else FRAMES
    if args.only:
        frames = [f for f in frames if any(o in f[0] for o in args.only)]
    elif args.run_dir:
        frames = []
    settings = SETTINGS[:2] if args.quick else SETTINGS
    if args.voxel:
        settings = [s for s in settings if s[0] in args.voxel]
    rows = []
    _COMMIT[0] = machine()["commit"]
    t_all = time.perf_counter()
    _warm_up()
    with tempfile.TemporaryDirectory() as tmp:
        where = Path(args.frames) if args.frames else Path(tmp)
        where.mkdir(parents=True, exist_ok=True)
        base = _Baseline(args.baseline_commit, tmp) if args.baseline_commit else None
        walls = [(label, lambda f=(preset, scale, seed): jam_frame(*f, where), seed, box, shape)
                 for label, preset, scale, seed, box, shape in frames]
        for spec in args.run_dir:
            label, table, seed, box, shape = run_dir_frame(spec)
            walls.append((label, lambda t=table: t, seed, box, shape))
        try:
            for label, load, seed, box, shape in walls:
                table = load()
                if args.tables:
                    Path(args.tables).mkdir(parents=True, exist_ok=True)
                    write_particles(table, Path(args.tables) / f"{_slug(label)}-true.csv")
                for vs, psf, crop in settings:
                    if crop and label not in FINE and not (args.voxel and vs in args.voxel):
                        continue  # the 16 µm cube at 0.05 µm: the FINE walls, or any wall when --voxel asks for it
                    imaged = crop_box(box) if crop else box
                    img = image_wall(table, imaged, vs, psf, seed)
                    if base is not None:
                        found, rep = base.segment(img, shape)
                        rows.append(_row(label, f"before ({args.baseline_commit})", vs, psf, imaged, img, table, found,
                                         rep["time_s"], None, rep["n_merged"], rep["warnings"], crop))
                    for setting, kw in _settings(label, vs):
                        if args.setting and setting not in args.setting:
                            continue
                        _junctions._SPLIT_STACKS = kw.pop("_stacks", True)
                        t0 = time.perf_counter()
                        res = segment(img, shape=shape, progress=False, **kw)
                        dt = time.perf_counter() - t0
                        _junctions._SPLIT_STACKS = True
                        if args.tables:
                            write_particles(res.table, Path(args.tables) / f"{_slug(label)}-{vs:g}-{_slug(setting)}.csv")
                        rows.append(_row(label, setting, vs, psf, imaged, img, table, res.table, dt,
                                         res.meta["timings_s"].get("junctions_s", 0.0), res.meta["n_merged"],
                                         res.meta["warnings"], crop))
                    del img
        finally:
            if base is not None:
                base.close()
    total = time.perf_counter() - t_all
    rerun = None
    if (args.only or args.run_dir) and args.json and Path(args.json).exists():
        # with --setting, only the rows of those settings are replaced
        key = (lambda r: (r["case"], r["voxel_um"], r["setting"])) if args.setting else (
            lambda r: (r["case"], r["voxel_um"]))
        done = {key(r) for r in rows}
        before = json.loads(Path(args.json).read_text())
        old = [r for r in before["rows"] if key(r) not in done]
        rerun = (f"the rows of {', '.join(sorted({k[0] for k in done}))} at "
                 f"{', '.join(f'{v:g}' for v in sorted({k[1] for k in done}, reverse=True))} µm"
                 f"{' (settings ' + ', '.join(args.setting) + ')' if args.setting else ''} rerun with "
                 f"{'`--only`/`--run-dir`' if args.run_dir else '`--only`'} at commit {_COMMIT[0]}, the others from commit "
                 f"{', '.join(sorted({r.get('commit') or before.get('machine', {}).get('commit', '?') for r in old}))}")
        rows = old + rows
        order = [f[0] for f in FRAMES] + [spec.partition("=")[0] for spec in args.run_dir]
        rows.sort(key=lambda r: order.index(r["case"]) if r["case"] in order else len(order))
    write_rows(rows, args.json)
    if args.page:
        Path(args.page).write_text(_page(rows, total, args.quick, rerun, argv if argv is not None else sys.argv[1:]))


def _slug(text):
    return "".join(c if c.isalnum() or c in ".-" else "_" for c in text)


def _f(v, fmt):
    return "—" if v is None or v != v else format(v, fmt)


def _page(rows, total, quick, rerun=None, argv=None):
    mach = machine()
    cmd = shlex.join(["python", "benchmarks/bench_roundtrip.py", *(argv if argv is not None else
                    ["--json", "benchmarks/results_roundtrip.json", "--page", "benchmarks/results_roundtrip.md"]
                    + (["--quick"] if quick else []))])
    lines = ["# Round trip on the model's own walls: jam frame → voxelize → image → segment", "",
             f"Command: `nice -n 19 {cmd}` (total {total:.0f} s, "
             f"simulations included). Machine: {mach['cores']} cores, {mach['cpu']}, Python {mach['python']}, "
             f"commit {_COMMIT[0] or mach['commit']}; shared with other jobs, so times are inflated; all settings of a wall ran "
             f"in the same run{'; ' + rerun if rerun else ''}.", "",
             __doc__.split("\n\n")[1].replace("\n", " "), "",
             __doc__.split("\n\n")[2].replace("\n", " "), "",
             __doc__.split("\n\n")[3].replace("\n", " "), "",
             "| wall | voxel µm | setting | true/found | recall | precision | normal med / p90 ° | "
             "radius err | density RMS | max density true / found | merged | segment s (junctions s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['case']}{' (16 µm cube)' if r['density_rms'] is None else ''} | {r['voxel_um']:g} | "
                     f"{r['setting']} | {r['n_true']}/{r['n_found']} | {_f(r['recall'], '.3f')} | "
                     f"{_f(r['precision'], '.3f')} | {_f(r['normal_err_median_deg'], '.2f')} / "
                     f"{_f(r['normal_err_p90_deg'], '.2f')} | {_f(r['radius_err_median'], '.3f')} | "
                     f"{_f(r['density_rms'], '.3f')} | {_f(r['density_max_true'], '.2f')} / "
                     f"{_f(r['density_max_found'], '.2f')} | {r['n_merged']} | {r['time_s']:.1f} "
                     f"({_f(r['junctions_s'], '.1f')}) |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
