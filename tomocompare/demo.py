"""The end-to-end demo (``tomocompare demo -o DIR``, the README's ``make demo``).

Pipeline, each stage writing into ``DIR``:

1. **model** — the ``small`` preset simulated with LAMMPS (``DIR/run/``); ``quick=True`` shrinks it
   (fewer, smaller platelets in a smaller box) for tests;
2. **voxelize** — the final frame (every particle: the wall between the fronts and those the ice
   engulfed on its way), partial-volume fractions over the box (``DIR/model_fraction.tif``);
3. **imaging** — a synthetic holo-tomography stack from those fractions: PSF blur, phase halo,
   Gaussian noise, 16 bit (``DIR/experiment.tif``, ImageJ calibration in µm);
4. **segment + profile + report** — the stack is segmented back into particles and both sides are
   measured the same way; the report puts them side by side (``DIR/report/report.html``).

The "experiment" is thus the model seen through the imaging model: the report measures how much
of the structure survives imaging and segmentation (density, orientation FWHM, networks).

Stages that are not installed are skipped with a note (the demo then ends with a cross-section
PNG and a short summary of what it made): the model falls back to a random packing
(:func:`analysis.random_packing`) when ``sim`` cannot run, the report to ``DIR/summary.txt``.
Everything is written atomically; a rerun resumes the LAMMPS run and redoes the rest.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from analysis import InputError, ParticleTable, atomic_path, write_particles

from ._run_dir import run_wall_table
from .io import read_run_json

__all__ = ["run_demo", "DemoResult", "DEMO_IMAGING", "quick_scene"]

#: Front speed of the demo's run, µm/s. The ``small`` preset's 25 µm/s is in the engulfed regime in its 24 µm box
#: (a body pushing m others is captured once (m + 1)·v > v_c = 35 µm/s, docs/model.md); at 10 µm/s the fronts
#: compact and align a wall (measured, seeds 1 and 3 of 3: compact, max density 0.64–0.67, 15–28 % engulfed at the
#: jam; seed 2: engulfed). The demo runs seed 1.
DEMO_FRONT_SPEED_UM_S = 10.0

#: Imaging model of the demo's synthetic stack (see :func:`tomocompare.imaging.synthetic_tomogram`).
DEMO_IMAGING = {"psf_sigma_um": 0.1, "halo": 0.15, "noise_sigma": 0.03, "bit_depth": 16}


@dataclass
class DemoResult:
    """What the demo made.

    Attributes
    ----------
    out_dir : Path
    report : Path or None
        ``report.html`` when the report stage ran.
    files : dict of str → Path
        Every file written, by role.
    stages : dict of str → str
        Stage → ``"done"`` or the reason it was skipped.
    timings_s : dict of str → float
        Wall time per stage, s.
    summary : dict
        Headline numbers (particles, λ, densities, segmentation recall).
    """

    out_dir: Path
    report: Path | None = None
    files: dict = field(default_factory=dict)
    stages: dict = field(default_factory=dict)
    timings_s: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)


def _has(module: str, *names: str) -> bool:
    try:
        if importlib.util.find_spec(module) is None:
            return False
        mod = importlib.import_module(module)
    except ImportError:
        return False
    return all(hasattr(mod, n) for n in names)


def quick_scene(scene):
    """A reduced copy of a scene for tests: a 16 µm cube box, 12 % platelets of radius 2.5 ± 0.5 µm.

    About 25 platelets; the front speed is kept; λ becomes 16 µm.
    """
    return scene.replace(name=f"{scene.name}-quick", box={"size_um": [16.0, 16.0, 16.0]},
                         particles={"radius_mean_um": 2.5, "radius_sd_um": 0.5, "n": None,
                                    "volume_fraction": 0.12},
                         output={"frame_interval_s": max(0.02, scene.params["output"]["frame_interval_s"])})


# --------------------------------------------------------------------------- stages
def _model_from_sim(out_dir: Path, quick: bool, n_procs: int, log):
    sim = importlib.import_module("sim")
    scene = sim.preset("small")
    if quick:
        scene = quick_scene(scene)
    else:  # the study's phenomenon: a wall the fronts compact and align below v_c (see DEMO_FRONT_SPEED_UM_S)
        scene = scene.replace(fronts={"speed_um_s": DEMO_FRONT_SPEED_UM_S})
    run_dir = out_dir / "run"
    resume = run_dir.exists() and (run_dir / "run.json").exists()
    log(f"[1/4] simulating {scene!r} with LAMMPS → {run_dir}")
    sim.run(scene, run_dir, n_procs=n_procs, resume=resume)
    meta = read_run_json(run_dir)
    table = run_wall_table(run_dir)  # the wall as the fronts left it when the suspension jammed
    fronts = (table.meta.get("front_lo_um"), table.meta.get("front_hi_um"))
    lam = float(meta.get("wavelength_um") or scene.wavelength_um)
    box = tuple(meta.get("box_um") or scene.box_um)
    table = ParticleTable(table.to_dict(), source=table.source,
                          meta={**table.meta, "wavelength_um": lam, "box_um": box})
    return run_dir, table, lam, box, fronts


def _model_from_packing(out_dir: Path, quick: bool, seed, log):
    from analysis import random_packing

    box = (0.0, 16.0, 0.0, 16.0, 0.0, 16.0) if quick else (0.0, 24.0, 0.0, 24.0, 0.0, 24.0)
    wall = (box[0] + 0.3 * (box[1] - box[0]), box[0] + 0.7 * (box[1] - box[0]))
    log("[1/4] no LAMMPS stage available: random packing of aligned platelets as the model")
    table = random_packing("platelet", box_um=(wall[0], wall[1]) + box[2:], volume_fraction=0.12,
                           radius_mean_um=2.5 if quick else 4.0, radius_sd_um=0.5 if quick else 1.0,
                           orientation="aligned", spread_deg=15.0, seed=seed)
    lam = box[1] - box[0]
    table = ParticleTable(table.to_dict(), meta={**table.meta, "wavelength_um": lam, "box_um": box,
                                                 "front_lo_um": wall[0], "front_hi_um": wall[1]})
    path = out_dir / "model.npz"
    write_particles(table, path)  # npz keeps the meta (λ, box, fronts)
    return path, table, lam, box, wall


def run_demo(out_dir, *, quick: bool = False, n_procs: int = 1, voxel_size_um: float | None = None,
             seed: int = 7, render: bool = True, log=print) -> DemoResult:
    """Run the demo pipeline into ``out_dir``.

    Parameters
    ----------
    out_dir : str or Path
        Demo folder (created).
    quick : bool
        Reduced size for tests (smaller scene, coarser voxels).
    n_procs : int
        MPI ranks of the LAMMPS run.
    voxel_size_um : float, optional
        Voxel size of the synthetic stack, µm (default 0.25, quick 0.25: four voxels per platelet
        thickness, enough for the segmentation to split touching platelets).
    seed : int
        Seed of the imaging noise (and of the fallback packing).
    render : bool
        3D renderings in the report.
    log : callable
        Progress messages (``print`` by default).

    Returns
    -------
    DemoResult
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("exists and is not a directory", file=out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    res = DemoResult(out_dir=out_dir)
    vs = float(voxel_size_um) if voxel_size_um else 0.25
    t0 = time.perf_counter()

    # 1. model
    if _has("sim", "preset", "run", "open_trajectory"):
        model_src, table, lam, box, fronts = _model_from_sim(out_dir, quick, n_procs, log)
        res.stages["simulate"] = "done"
        res.files["run"] = model_src
    else:
        model_src, table, lam, box, fronts = _model_from_packing(out_dir, quick, seed, log)
        res.stages["simulate"] = "skipped: sim.preset/sim.run not available; random packing used"
        res.files["model"] = model_src
    res.timings_s["model"] = time.perf_counter() - t0
    res.summary.update(n_particles_model=len(table), wavelength_um=lam)

    # 2. voxelize the final frame over the wall
    t = time.perf_counter()
    from .io import write_volume
    from .voxelize import voxelize

    # the whole final frame: the wall between the fronts and the particles the ice engulfed on the way
    log(f"[2/4] voxelizing the final frame ({len(table)} particles) at {vs:g} µm over the box {tuple(box)} µm")
    fraction = voxelize(table, voxel_size=vs, box_um=tuple(box), mode="fraction")
    res.files["model_fraction"] = write_volume(fraction, out_dir / "model_fraction.tif")
    res.stages["voxelize"] = "done"
    res.timings_s["voxelize"] = time.perf_counter() - t
    res.summary["stack_shape_zyx"] = list(fraction.shape)

    # 3. synthetic holo-tomography
    t = time.perf_counter()
    from .imaging import synthetic_tomogram

    log(f"[3/4] synthetic holo-tomography {fraction.shape} (z, y, x): {DEMO_IMAGING}")
    stack = synthetic_tomogram(fraction, seed=seed, **DEMO_IMAGING)
    stack.meta["wavelength_um"] = lam
    res.files["experiment"] = write_volume(stack, out_dir / "experiment.tif")
    res.stages["imaging"] = "done"
    res.timings_s["imaging"] = time.perf_counter() - t
    res.summary["snr"] = stack.meta.get("imaging", {}).get("snr")

    # 4. segment + profile + report
    t = time.perf_counter()
    missing = [m for m, names in (("tomocompare.segment", ("segment",)), ("tomocompare.profile", ("measure",)))
               if not _has(m, *names)]
    if not missing:
        from .report import build_report

        log("[4/4] segmenting the stack, profiling both sides, writing the report")
        rdir = build_report(model_src, res.files["experiment"], out_dir / "report",
                            model_wavelength=lam, experiment_wavelength=lam, render=render,
                            model_label="model (LAMMPS)" if res.stages["simulate"] == "done" else "model (packing)",
                            experiment_label="synthetic tomography",
                            title="tomocompare demo: simulation vs its synthetic holo-tomography")
        res.report = rdir / "report.html"
        res.files["report"] = res.report
        rep = json.loads((rdir / "report.json").read_text())
        met = rep["metrics"]
        res.summary.update(
            n_particles_segmented=rep["summary"]["experiment"].get("n_particles"),
            max_density_segmented_particles=(rep["metrics"].get("segmented_particles") or {}).get(
                "max_density", {}).get("particles"),
            max_density_model=met["max_density"]["model"], max_density_experiment=met["max_density"]["experiment"],
            density_rms_difference=met["density_rms_difference"],
            section_angle_ks=met["section_angle"]["ks_statistic"],
            structure_model=met["structure"]["model"], structure_experiment=met["structure"]["experiment"])
        res.stages["report"] = "done"
    else:
        res.stages["report"] = f"skipped: {', '.join(missing)} not available"
        log(f"[4/4] {res.stages['report']}; writing a cross-section and a summary instead")
        res.files["cross_section"] = _fallback_section(fraction, stack, out_dir / "cross_section.png")
    res.timings_s["report"] = time.perf_counter() - t
    res.timings_s["total"] = time.perf_counter() - t0
    res.files["summary"] = _write_summary(res, out_dir / "summary.txt")
    return res


def _fallback_section(fraction, stack, path: Path) -> Path:
    from . import _figures

    k = fraction.shape[0] // 2
    x0, x1, y0, y1, _, _ = fraction.box_um()
    panels = [{"label": "model: voxelized fractions", "image": np.asarray(fraction.data[k]),
               "extent_um": (x0, x1, y0, y1)},
              {"label": "synthetic holo-tomography", "image": np.asarray(stack.data[k], dtype=np.float32),
               "extent_um": (x0, x1, y0, y1)}]
    return _figures.cross_section_figure(panels, path)


def _write_summary(res: DemoResult, path: Path) -> Path:
    lines = ["tomocompare demo", ""]
    lines += [f"stage {k}: {v}" for k, v in res.stages.items()]
    lines += [""] + [f"{k}: {v}" for k, v in res.summary.items()]
    lines += [""] + [f"time {k}: {v:.1f} s" for k, v in res.timings_s.items()]
    lines += [""] + [f"{k}: {v}" for k, v in res.files.items()]
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return path
