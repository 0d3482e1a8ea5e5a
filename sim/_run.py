"""The runner: scene → LAMMPS input → chunked run with engulfment → run directory.

Model (study section 2.4, docs/contracts.md), in LAMMPS ``units micro`` (converted in :mod:`sim._units` only):

* spheres of diameter σ held in rigid bodies (``fix rigid/small molecule``; one-sphere bodies by ``fix nve``);
* sphere–sphere ε(σ/r)¹² for r < ``pair_cutoff_um`` (``pair_style table``; truncated, energy shifted to 0
  at the cutoff; the force there is (σ/r_c)¹³ = 0.5 % of its contact value);
* sphere–front W(h) = −A R/(6h), A < 0, R = σ/2, h the gap between sphere surface and front, on both fronts
  (``fix wall/table`` at an equal-style variable position x₀ ± v t), dropped beyond h = ``front_cutoff_um``.
  Below h = δ/2 (δ/20 with the body criterion) the force is held at its value there (energy continued
  linearly): such a sphere is engulfed at the next check anyway, and the cap keeps the integrator stable;
* the four side walls fixed at the box faces, harmonic, touching a sphere's surface (centre within σ/2);
* solvent: per-sphere Stokes drag γ = 6πη(σ/2) and thermal noise at T (``fix langevin``; ``fix viscous``
  when T = 0 or ``[model] thermal_noise = "off"``, the default: :func:`sim._model.thermal_noise_on`). A body of N spheres therefore has
  drag Nγ: free draining, the model's drag;
* inertia: masses scaled by ``mass_scale`` (drag unchanged), legitimate at Stokes number ~1e-5
  (benchmarks/results_simulate.md shows the results do not move with the scaling).

Engulfment: every ``chunk_steps`` steps LAMMPS tests whether a capture is possible (``fix halt``,
:mod:`sim._model`); the run stops only there, and the free bodies the fronts engulf are captured: put in group ``frozen`` (``fix setforce 0 0 0``), velocity zeroed, taken out of group ``mobile``
(the fronts, drag and side walls act on ``mobile`` only), frozen–frozen pairs excluded from the neighbour
lists: a body stays where the ice caught it and costs no integration work beyond its rigid-body bookkeeping;
free bodies still collide with it. The rule is ``[model] engulfment`` (recorded in run.json ``engulfment``):

* ``"body"`` (the default, every preset): a body is engulfed when the fronts' total force on it,
  Σ|A|R/(6h²) over its spheres, exceeds N·γ·v_c (N spheres, γ = 6πη(σ/2)) — the study's force balance
  (eq. 3, |A|R/(6δ²) = 6πηR v_c) applied to the rigid body, which is what moves; or when a sphere is inside
  the force cap (h < δ/20). For one sphere, and for a flat platelet facing the front (N spheres at the same
  gap), it is the sphere rule exactly (test_physics: crossover at v_c for both rules).
* ``"sphere"``: a body is engulfed when any of its spheres is within δ = √(|A|/(36πη v_c)) of a front, the
  study's literal per-sphere rule. With free-draining drag (N spheres → drag Nγ) a tilted platelet touching
  a front at its rim sphere must have that one sphere carry ≈ Nγv/(1 + 4cos²θ) ≥ Nγv/5, more than the γv_c
  one sphere can take whenever v > 5v_c/N ≈ 3.6 µm/s: measured, a platelet tilted by only 2° is engulfed at
  first touch at 15 µm/s, so every tilted platelet is frozen where the fronts meet it — no compaction, no
  alignment (benchmarks/results_simulate.md §5a; test_tilted_platelet_sphere_vs_body_criterion).

Jamming (:mod:`sim._jam`): per frame, φ_free = volume of the free bodies whose centre lies between the fronts /
(front gap × cross-section). A jam needs compaction first: max φ_free > (1 + ``[stop] jam_tolerance``)·φ_free
at frame 0, reached no earlier than one confirmation window after frame 0 (otherwise the fronts engulf the suspension as they sweep it, the engulfed regime: no jam, the run
goes on). The jam frame is the first frame of φ_free's maximum; it is confirmed once φ_free has stayed below (1 − ``[stop] jam_tolerance``)·max for the frames each front needs to advance
``[stop] jam_window_um``, or when the fronts met / no free body is left. run.json and trajectory.h5's top-level
attributes record ``jam_frame``, ``jam_time_s``, ``engulfed_fraction_at_jam`` (null / absent when the run did
not jam: max_time, or fronts at rest); ``jammed.csv`` is the particle table of the jam frame. The fronts
are kinematic: after jamming they only engulf the packing (the engulfed fraction always ends at 1), so the
structure is measured at the jam frame (:func:`tomocompare.profile.measure` of a run directory).

Stop: (a) jamming confirmed, with ``[stop] at_jam = true`` (default; stop_reason ``jammed``: the work after
jamming is skipped), (b) the fronts' gap below ``min_front_gap_um`` (``fronts_met``), (c) no free body left
(``all_engulfed``), or (d) ``max_time_s``. ``max_steps`` interrupts (resumable; the φ_free series is in the
checkpoint).

Frames: every ``frame_steps`` production steps (a whole number of checks; production counts from step 0)
the frame's restart file, trajectory entry and checkpoint are written and LAMMPS reloads the system from that
restart file, as ``--resume`` does: interrupted and resumed anywhere, a run gives the uninterrupted frames.

Initial state: random sequential addition in a dilute box (:func:`sim._bodies.place_bodies`), compressed
isotropically to the final box by six harmonic walls moving at ``compress_speed_um_s``; frame 0 is the
compressed state.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from analysis import InputError, atomic_path, progress, write_particles

from . import _units as U
from ._bodies import body_offsets_um, body_poses, min_interbody_distance_um, place_bodies, sphere_positions_um
from ._captures import append_captures, capture_rows, truncate_captures
from ._checkpoint import (Checkpoint, h5_append_frame, h5_set_jam, h5_truncate, read_checkpoint, read_frame,
                          write_checkpoint)
from ._jam import jam_state
from ._lammps import SimulationError, lammps_version, mpiexec_path
from ._model import MAX_DISPLACEMENT_PER_CHUNK_SIGMA, Model, thermal_noise_on
from .scene import Scene, load_scene, scene_to_toml

__all__ = ["run", "RunResult", "SimulationError", "prepare_run", "Model", "execute", "finalize"]

#: Blow-up guards: overlap (centre distance of spheres of different bodies, in σ); the displacement guard is
#: :data:`sim._model.MAX_DISPLACEMENT_PER_CHUNK_SIGMA`.
OVERLAP_FAIL_SIGMA = 0.5
OVERLAP_TOLERANCE_SIGMA = 0.7


@dataclass
class RunResult:
    """What a finished (or interrupted) run left in its directory."""

    run_dir: Path
    status: str                 # "complete" | "interrupted"
    stop_reason: str            # jammed | fronts_met | all_engulfed | max_time | max_steps
    n_frames: int
    steps: int
    time_s: float
    engulfed_fraction: float
    wall_time_s: float
    meta: dict = field(default_factory=dict, repr=False)
    jam_frame: int | None = None

    @property
    def trajectory_path(self) -> Path:
        return self.run_dir / "trajectory.h5"

    def trajectory(self):
        """Open the run's trajectory (:class:`sim.Trajectory`)."""
        from .trajectory import open_trajectory

        return open_trajectory(self.run_dir)


# ----------------------------------------------------------------------------- derived parameters
#: the compression's time step never exceeds this fraction of the momentum relaxation time m·mass_scale/γ:
#: 0.58 is the production step measured stable over the study's cases (40 µs at mass_scale 1000)
COMPRESS_TIMESTEP_OVER_RELAXATION = 0.58


def compression_timestep(dt: float, relaxation: float, factor: float) -> float:
    """The compression's time step: ``factor`` × the production step ``dt``, capped at
    :data:`COMPRESS_TIMESTEP_OVER_RELAXATION` × the momentum relaxation time and never below ``dt`` (same
    units as ``dt``). The compression only prepares a random packing at the scene's fraction; the production
    step alone sets the physics of the fronts."""
    return max(dt, min(factor * dt, COMPRESS_TIMESTEP_OVER_RELAXATION * relaxation))


def derived(scene: Scene) -> dict:
    """Model constants in LAMMPS micro units, plus the public-unit values recorded in run.json."""
    m = scene.params["model"]
    it = scene.params["integration"]
    sigma = m["sphere_diameter_um"]
    radius = sigma / 2
    mass = U.to_lammps(U.sphere_mass_kg(sigma, m["density_g_cm3"]), "mass_kg")
    gamma = U.to_lammps(U.stokes_drag_kg_s(radius, m["viscosity_Pa_s"]), "drag_kg_s")
    delta = U.critical_distance_um(m["critical_velocity_um_s"], hamaker_J=m["hamaker_front_J"],
                                   viscosity_Pa_s=m["viscosity_Pa_s"])
    dt = U.to_lammps(it["timestep_s"], "time_s")
    scaled_mass = mass * it["mass_scale"]
    return {
        "sigma_um": sigma, "sphere_radius_um": radius, "delta_um": delta,
        "mass_micro": mass, "scaled_mass_micro": scaled_mass, "gamma_micro": gamma,
        "damp_micro": scaled_mass / gamma, "dt_micro": dt,
        "compress_dt_micro": compression_timestep(dt, scaled_mass / gamma,
                                                  scene.params["initial"]["compress_timestep_factor"]),
        "epsilon_micro": U.to_lammps(m["epsilon_J"], "energy_J"),
        "wall_prefactor_micro": U.to_lammps(abs(m["hamaker_front_J"]), "energy_J") * radius / 6.0,
        "side_eps_micro": U.to_lammps(m["side_wall_stiffness_N_m"], "stiffness_N_m") / 2.0,
        "speed_micro": U.to_lammps(scene.front_speed_um_s, "velocity_um_s"),
        "kT_J": U.KB_SI * m["temperature_K"],
        "front_force_cap_gap_um": delta / 2 if m["engulfment"] == "sphere" else delta / 20,
        "critical_velocity_micro": U.to_lammps(m["critical_velocity_um_s"], "velocity_um_s"),
        "sphere_mass_kg": U.sphere_mass_kg(sigma, m["density_g_cm3"]),
        "sphere_drag_kg_s": U.stokes_drag_kg_s(radius, m["viscosity_Pa_s"]),
        "momentum_relaxation_time_s": U.from_lammps(scaled_mass / gamma, "time_s"),
        "timestep_over_relaxation": dt / (scaled_mass / gamma),
    }


def _write_tables(run_dir: Path, scene: Scene, d: dict) -> None:
    m = scene.params["model"]
    sigma, rc = d["sigma_um"], m["pair_cutoff_um"]
    eps = d["epsilon_micro"]
    r = np.linspace(0.3 * sigma, rc, 4000)
    e = eps * ((sigma / r) ** 12 - (sigma / rc) ** 12)
    f = 12 * eps * sigma**12 / r**13
    lines = ["# sphere-sphere eps (sigma/r)^12, LAMMPS micro units (tomocompare sim)", "", "SPHERE",
             f"N {r.size} R {r[0]:.10g} {r[-1]:.10g}", ""]
    lines += [f"{i + 1} {ri:.10g} {ei:.10g} {fi:.10g}" for i, (ri, ei, fi) in enumerate(zip(r, e, f))]
    (run_dir / "pair.table").write_text("\n".join(lines) + "\n")
    # sphere-front W(h) = |A| R/(6 h), h = distance - R; force capped below h = delta/2
    R, k = d["sphere_radius_um"], d["wall_prefactor_micro"]
    hcut, hcap = m["front_cutoff_um"], d["front_force_cap_gap_um"]
    dist = np.linspace(0.1 * R, R + hcut, 40000)
    h = dist - R
    w_cut = k / hcut
    e = np.where(h >= hcap, k / np.maximum(h, hcap) - w_cut, k / hcap - w_cut + k / hcap**2 * (hcap - h))
    f = np.where(h >= hcap, k / np.maximum(h, hcap) ** 2, k / hcap**2)
    lines = ["# sphere-front W(h) = -A R/(6h), capped below delta/2, LAMMPS micro units (tomocompare sim)", "",
             "FRONT", f"N {dist.size}", ""]
    lines += [f"{i + 1} {ri:.12g} {ei:.12g} {fi:.12g}" for i, (ri, ei, fi) in enumerate(zip(dist, e, f))]
    (run_dir / "front.table").write_text("\n".join(lines) + "\n")


#: Stability limits (benchmarks/results_sim_stability.md): the explicit drag is accurate for dt ≤ m/γ and
#: silently wrong from ~1.4 m/γ (blows up from ~2.3); engulfment checks between chunks miss a body when the
#: front travels more than ~2δ per chunk (it is kicked ahead by the capped front force instead).
MAX_TIMESTEP_OVER_RELAXATION = 1.0
MAX_FRONT_TRAVEL_PER_CHUNK_DELTA = 2.0


def _check_stability(scene: Scene, d: dict) -> None:
    """Refuse integration settings outside the measured stability limits (``[integration] stability_check``)."""
    it = scene.params["integration"]
    if not it.get("stability_check", True):
        return
    ratio = d["timestep_over_relaxation"]
    if ratio > MAX_TIMESTEP_OVER_RELAXATION:
        limit_s = it["timestep_s"] * MAX_TIMESTEP_OVER_RELAXATION / ratio
        raise InputError(f"[integration] timestep_s = {it['timestep_s']:.3g} s is {ratio:.2f} × the momentum "
                         f"relaxation time m·mass_scale/γ; above 1 the drag integration is inaccurate: use "
                         f"timestep_s ≤ {limit_s:.3g} s (or stability_check = false)", file=scene.source)
    travel_um = scene.front_speed_um_s * it["timestep_s"] * it["chunk_steps"]
    if travel_um > MAX_FRONT_TRAVEL_PER_CHUNK_DELTA * d["delta_um"]:
        steps = max(1, int(MAX_FRONT_TRAVEL_PER_CHUNK_DELTA * d["delta_um"] / (scene.front_speed_um_s * it["timestep_s"])))
        raise InputError(f"[integration] chunk_steps = {it['chunk_steps']}: the fronts travel {travel_um * 1e3:.3g} nm "
                         f"between engulfment checks, more than {MAX_FRONT_TRAVEL_PER_CHUNK_DELTA:g} δ = "
                         f"{MAX_FRONT_TRAVEL_PER_CHUNK_DELTA * d['delta_um'] * 1e3:.3g} nm, so engulfment would be "
                         f"missed: use chunk_steps ≤ {steps} or a smaller timestep_s", file=scene.source)


# ----------------------------------------------------------------------------- preparation (one process)
def prepare_run(scene: Scene, run_dir) -> dict:
    """Place the bodies and write the run's inputs (scene.toml, bodies.npz, initial.data, tables, run.json).

    Returns the run.json dict.
    """
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    d = derived(scene)
    _check_stability(scene, d)
    sigma = d["sigma_um"]
    table, dilute = place_bodies(scene)
    if len(table) == 0:
        raise InputError("the scene has no bodies (volume_fraction or n is 0)", file=scene.source)
    offsets = [body_offsets_um(s, r, sigma) for s, r in zip(table["shape"], table["radius"])]
    counts = np.array([len(o) for o in offsets], dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    x = sphere_positions_um(table, offsets)
    body_of_atom = np.repeat(np.arange(len(table)), counts)
    lo = np.array(dilute[0::2]) - 2 * sigma
    hi = np.array(dilute[1::2]) + 2 * sigma
    dmin, close = min_interbody_distance_um(x, body_of_atom, sigma * (1 - 1e-9))
    if dmin < sigma * (1 - 1e-9):
        i, j = sorted(body_of_atom[close[0]].tolist())
        which = f"[[bodies]] #{i + 1} and #{j + 1}" if scene.params.get("bodies") else f"bodies {i} and {j}"
        raise InputError(f"initial placement has overlapping spheres: {which} overlap (closest {dmin:.4g} µm < σ)",
                         file=scene.source)
    outside = (x < np.array(dilute[0::2])[None] - 1e-9) | (x > np.array(dilute[1::2])[None] + 1e-9)
    if outside.any():
        raise InputError("an explicit body lies outside the box", file=scene.source)
    rigid = np.repeat(counts > 1, counts)
    noise, barrier_kT = thermal_noise_on(scene, counts)
    with atomic_path(run_dir / "initial.data") as tmp:
        with open(tmp, "w") as fh:
            fh.write("tomocompare sim initial state (LAMMPS micro units)\n\n")
            fh.write(f"{len(x)} atoms\n2 atom types\n\n")
            for a, b, name in zip(lo, hi, "xyz"):
                fh.write(f"{a:.10g} {b:.10g} {name}lo {name}hi\n")
            fh.write(f"\nMasses\n\n1 {d['scaled_mass_micro']:.10g}\n2 {d['scaled_mass_micro']:.10g}\n")
            fh.write("\nAtoms # molecular\n\n")
            types = np.where(rigid, 1, 2)
            np.savetxt(fh, np.column_stack([np.arange(1, len(x) + 1), body_of_atom + 1, types, x]),
                       fmt=["%d", "%d", "%d", "%.12g", "%.12g", "%.12g"])
    with atomic_path(run_dir / "bodies.npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, shape=table["shape"].astype("U8"), radius=table["radius"], thickness=table["thickness"],
                     counts=counts, starts=starts, offsets=np.concatenate(offsets), x0=x,
                     dilute_box_um=np.array(dilute))
    write_particles(table, run_dir / "initial_bodies.csv")
    _write_tables(run_dir, scene, d)
    (run_dir / "scene.toml").write_text(scene_to_toml(scene))
    volumes = table.volumes_um3
    lx, ly, lz = scene.box_size_um
    info = {
        "tomocompare_sim": 1,
        "scene": scene.params,
        "seed": scene.seed,
        "wavelength_um": scene.wavelength_um,
        "wavelength_definition": "initial front separation",
        "wall_axis": "x",
        "box_um": list(scene.box_um),
        "dilute_box_um": list(dilute),
        "dilute_factor": float(table.meta.get("dilute_factor", 1.0)),
        "n_bodies": int(len(table)),
        "n_spheres": int(len(x)),
        "volume_fraction": float(volumes.sum() / (lx * ly * lz)),
        "units": {"public": "µm, s, J, Pa·s, K", "lammps": U.UNIT_STYLE,
                  "lammps_micro": "µm, pg, µs, 1e-15 J, nN, mPa·s"},
        "derived": d,
        "lammps": lammps_version(),
        "model": ("rigid bodies of spheres; eps (sigma/r)^12 pair table; W(h) = -A R/(6h) fronts (wall/table, "
                  "force capped below delta/2); harmonic side walls; per-sphere Stokes drag (free draining) + "
                  "Langevin noise at T (run.json thermal_noise); mass scaling; engulfment between chunks (rule: run.json engulfment); stop at "
                  "jamming (jam_definition)"),
        "engulfment": scene.params["model"]["engulfment"],
        "thermal_noise": noise,
        "capture_barrier_kT_min": barrier_kT,
        "jam_definition": ("phi_free = volume of free bodies with centre between the fronts / (front gap x "
                           "cross-section); needs max phi_free > (1 + jam_tolerance) x phi_free[0], reached >= one window after frame 0; jam frame = first frame of its maximum, confirmed once it stayed below "
                           "(1 - [stop] jam_tolerance) x max for the frames each front needs to advance "
                           "[stop] jam_window_um, or when the fronts met / no free body was left"),
        "status": "prepared",
    }
    _write_json(run_dir / "run.json", info)
    return info


def _write_json(path: Path, obj) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=1, default=_json_default))


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o))


# ----------------------------------------------------------------------------- the run loop (every rank)
def frame_steps(scene: Scene) -> int:
    """Production steps between frames: a whole number of engulfment checks (``chunk_steps``)."""
    it = scene.params["integration"]
    chunk_time_s = it["chunk_steps"] * it["timestep_s"]
    return max(1, int(round(scene.params["output"]["frame_interval_s"] / chunk_time_s))) * it["chunk_steps"]


def _jam_window(scene: Scene) -> int | None:
    """Frames each front needs to advance ``[stop] jam_window_um`` (None with fronts at rest: no jamming)."""
    v_um_s = scene.front_speed_um_s
    if not v_um_s > 0:
        return None
    frame_dt_s = frame_steps(scene) * scene.params["integration"]["timestep_s"]
    return max(1, int(math.ceil(scene.params["stop"]["jam_window_um"] / (v_um_s * frame_dt_s) - 1e-9)))


def _end_step(model: Model, scene: Scene) -> tuple[int, str]:
    """The first check step at which the fronts have met or ``max_time_s`` is reached, and which of the two."""
    chunk = scene.params["integration"]["chunk_steps"]
    stop = scene.params["stop"]
    dt_s = scene.params["integration"]["timestep_s"]
    n_time = max(1, math.ceil((stop["max_time_s"] - 1e-12) / (chunk * dt_s)))
    while n_time > 1 and model.time_s((n_time - 1) * chunk) >= stop["max_time_s"] - 1e-12:
        n_time -= 1
    v = scene.front_speed_um_s
    if v <= 0:
        return n_time * chunk, "max_time"
    lo, hi = model.fronts_um(0)
    n_meet = max(1, math.ceil((hi - lo - stop["min_front_gap_um"]) / (2 * v * chunk * dt_s) - 1e-9))
    while n_meet > 1 and np.subtract(*model.fronts_um((n_meet - 1) * chunk)[::-1]) <= stop["min_front_gap_um"]:
        n_meet -= 1
    while np.subtract(*model.fronts_um(n_meet * chunk)[::-1]) > stop["min_front_gap_um"]:
        n_meet += 1
    return (n_meet * chunk, "fronts_met") if n_meet <= n_time else (n_time * chunk, "max_time")


def _read_run_json(run_dir: Path) -> dict:
    path = Path(run_dir) / "run.json"
    try:
        info = json.loads(path.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        raise InputError("missing: not a run directory made by tomocompare simulate", file=path) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"unreadable run file ({type(exc).__name__}: {exc})", file=path) from None
    if not isinstance(info, dict) or not isinstance(info.get("scene"), dict):
        raise InputError("not a tomocompare run file (no scene)", file=path)
    return info


def execute(run_dir, *, resume: bool = False, max_steps: int | None = None, show_progress=None) -> RunResult:
    """Run (or continue) the simulation prepared in ``run_dir`` in this process (one MPI rank of many, or serial).

    Every frame is a restart point: the frame's restart file, trajectory entry and checkpoint are written,
    then the LAMMPS system is reloaded from that restart file (:meth:`Model.reload`) exactly as ``--resume``
    loads it, so a run interrupted anywhere and resumed gives the frames of the uninterrupted run.
    """
    run_dir = Path(run_dir)
    ckpt_path = run_dir / "checkpoint.json"
    traj = run_dir / "trajectory.h5"
    restart_dir = run_dir / "restart"
    wall0 = time.perf_counter()
    info = _read_run_json(run_dir)
    scene = load_scene(info["scene"], label=str(run_dir / "run.json"))
    steps_per_frame = frame_steps(scene)
    resuming = resume and ckpt_path.exists()
    ck = None
    if resuming:
        ck = read_checkpoint(run_dir, n_bodies=int(info["n_bodies"]), frame_steps=steps_per_frame)
        if ck.status == "complete":  # killed after its last frame: only the summary files were missing
            return finalize(run_dir, wall0=wall0, write=_is_root())  # (every rank reads; rank 0 writes)
    model = Model(run_dir, append_log=resuming)
    root = model.rank == 0
    it = scene.params["integration"]
    chunk = it["chunk_steps"]
    sigma = model.d["sigma_um"]
    stop = scene.params["stop"]
    try:
        if ck is not None:
            model.restore(ck.restart, np.nonzero(np.isfinite(ck.engulfed_time_s))[0], ck.step)
            if root:
                h5_truncate(traj, ck.frame + 1)
                truncate_captures(run_dir / "captures.csv", ck.step)
            engulfed_time, frame, phi_free = ck.engulfed_time_s, ck.frame, list(ck.phi_free)
            compress_info = ck.compression
            x_prev = model.positions_um()
        else:
            if root:
                for p in (traj, ckpt_path, run_dir / "final.csv", run_dir / "jammed.csv", run_dir / "captures.csv"):
                    if p.exists():
                        p.unlink()
                shutil.rmtree(restart_dir, ignore_errors=True)
                restart_dir.mkdir()
            model.create()
            compress_info = model.compress()
            model.start_production()
            x_prev = model.positions_um()
            dmin, _ = min_interbody_distance_um(x_prev, model.body_of_atom, sigma)
            if dmin < OVERLAP_TOLERANCE_SIGMA * sigma:
                raise SimulationError(f"compression left overlapping spheres at step {model.step} "
                                      f"(closest {dmin:.3g} µm < {OVERLAP_TOLERANCE_SIGMA} σ): "
                                      "lower [initial] compress_speed_um_s")
            engulfed_time = np.full(model.n_bodies, np.nan)
            frame = 0
            phi_free = [model.free_fraction(x_prev)]
            _emit_frame(model, x_prev, engulfed_time, frame, run_dir, compress_info, root, phi_free=phi_free)
            model.reload(_restart_name(frame))
        info["compression"] = compress_info
        if root:
            info.update(status="running", frame_every_chunks=steps_per_frame // chunk, frame_steps=steps_per_frame)
            _write_json(run_dir / "run.json", info)
        jam_window = _jam_window(scene)
        end_step, end_reason = _end_step(model, scene)
        interrupt_step = (model.step + int(math.ceil(max_steps / chunk)) * chunk) if max_steps is not None else None
        bar = progress(total=max(1, (end_step - model.step) // chunk), desc=f"simulate {scene.name}", unit="chunk",
                       disable=True if not root else (None if show_progress is None else not show_progress))
        first_step = model.step
        stop_reason = None
        loop_t0 = time.perf_counter()
        last_stop = model.step
        verify_step = None
        try:
            while stop_reason is None:
                next_frame = (model.step // steps_per_frame + 1) * steps_per_frame
                target = min(next_frame, end_step, interrupt_step if interrupt_step is not None else end_step)
                if verify_step is not None:  # a sphere was too fast: measure it over one check interval
                    target = min(target, verify_step)
                model.run_to(target)
                x = model.positions_um()
                _check_motion(model, x, x_prev, model.step - last_stop)
                verify_step = model.step + chunk if model.halted and model.too_fast() else None
                bar.update((model.step - last_stop) // chunk)
                x_prev, last_stop = x, model.step
                new = model.captured(x)
                if new.size:
                    engulfed_time[new] = model.time_s()
                    vel = model.velocities_um_us()
                    if root:
                        _, rot = body_poses(x, model.starts, model.counts, model.offsets)
                        append_captures(run_dir / "captures.csv", capture_rows(model, x, vel, new, rot[:, :, 2]))
                    model.freeze(new)
                if model.frozen.all():
                    stop_reason = "all_engulfed"
                elif model.step >= end_step:
                    stop_reason = end_reason
                if model.step == next_frame or stop_reason is not None:
                    frame += 1
                    phi_free.append(model.free_fraction(x))
                    if stop_reason is None and stop["at_jam"] and jam_window is not None and jam_state(
                            phi_free, tolerance=stop["jam_tolerance"], window_frames=jam_window)[1]:
                        stop_reason = "jammed"
                    _emit_frame(model, x, engulfed_time, frame, run_dir, compress_info, root, phi_free=phi_free,
                                stop_reason=stop_reason)
                    if stop_reason is None:
                        model.reload(_restart_name(frame))
                if stop_reason is None and interrupt_step is not None and model.step >= interrupt_step:
                    stop_reason = "max_steps"
        finally:
            bar.close()
        production = {"wall_time_s_last_call": time.perf_counter() - wall0,
                      "production_wall_s_last_call": time.perf_counter() - loop_t0,
                      "production_steps_last_call": model.step - first_step, "np": model.nprocs}
    except SimulationError as exc:
        if root:
            info.update(status="failed", error=str(exc))
            _write_json(run_dir / "run.json", info)
        raise
    finally:
        model.close()
    if not root:  # rank 0 alone writes (and reads back) the run's files
        return RunResult(run_dir=run_dir, status="interrupted" if stop_reason == "max_steps" else "complete",
                         stop_reason=stop_reason, n_frames=frame + 1, steps=model.step, time_s=model.time_s(),
                         engulfed_fraction=float(model.frozen.mean()), wall_time_s=time.perf_counter() - wall0)
    if stop_reason != "max_steps":
        return finalize(run_dir, wall0=wall0, extra=production)
    last = read_frame(traj, frame)
    summary = {"status": "interrupted", "stop_reason": "max_steps", "n_frames": frame + 1,
               "steps": int(last.meta["step"]), "time_s": float(last.meta["time_s"]),
               "engulfed_fraction": float(np.mean(last["engulfed"]))}
    info.update(summary, **production)
    _write_json(run_dir / "run.json", info)
    return RunResult(run_dir=run_dir, status="interrupted", stop_reason="max_steps", n_frames=frame + 1,
                     steps=summary["steps"], time_s=summary["time_s"], engulfed_fraction=summary["engulfed_fraction"],
                     wall_time_s=time.perf_counter() - wall0, meta=info, jam_frame=None)


def _check_motion(model: Model, x, x_prev, n_steps: int) -> None:
    """Blow-up guard: finite positions, no sphere faster than 0.5 σ per check interval on average."""
    if not np.isfinite(x).all():
        raise SimulationError(f"blow-up at step {model.step}: non-finite positions")
    chunk = model.scene.params["integration"]["chunk_steps"]
    sigma = model.d["sigma_um"]
    disp = float(np.abs(x - x_prev).max())
    if disp > MAX_DISPLACEMENT_PER_CHUNK_SIGMA * sigma * max(1.0, n_steps / chunk):
        dt_s = model.scene.params["integration"]["timestep_s"]
        raise SimulationError(
            f"blow-up at step {model.step}: a sphere moved {disp:.3g} µm in {n_steps} steps (limit "
            f"{MAX_DISPLACEMENT_PER_CHUNK_SIGMA} σ per {chunk}-step check, i.e. speed "
            f"{disp / (max(n_steps, 1) * dt_s):.3g} µm/s): lower [integration] timestep_s")


def _is_root() -> bool:
    """Rank 0 of an MPI launch (or a serial process), read from the launcher's environment."""
    for var in ("PMI_RANK", "OMPI_COMM_WORLD_RANK", "PMIX_RANK"):
        if var in os.environ:
            return os.environ[var] == "0"
    return True


def finalize(run_dir, *, wall0: float | None = None, write: bool = True, extra: dict | None = None) -> RunResult:
    """Write the summary of a run whose last frame is checkpointed as complete: ``final.csv``, the jam frame
    (``jammed.csv`` and trajectory attributes) and ``run.json``. It reads only the run directory's files, so a
    run killed after its last frame is finished by ``--resume`` with the same files as an uninterrupted one."""
    run_dir = Path(run_dir)
    info = _read_run_json(run_dir)
    scene = load_scene(info["scene"], label=str(run_dir / "run.json"))
    ck = read_checkpoint(run_dir, n_bodies=int(info["n_bodies"]), frame_steps=frame_steps(scene))
    traj = run_dir / "trajectory.h5"
    stop = scene.params["stop"]
    jam_window = _jam_window(scene)
    jam = {"jam_frame": None, "jam_time_s": None, "engulfed_fraction_at_jam": None}
    if jam_window is not None:
        jf, confirmed = jam_state(ck.phi_free, tolerance=stop["jam_tolerance"], window_frames=jam_window,
                                  final=ck.stop_reason in ("fronts_met", "all_engulfed"))
        if confirmed:
            jam["jam_frame"] = jf
    last = read_frame(traj, ck.frame)
    if jam["jam_frame"] is not None:
        jammed = read_frame(traj, jam["jam_frame"])
        jam.update(jam_time_s=float(jammed.meta["time_s"]), engulfed_fraction_at_jam=float(np.mean(jammed["engulfed"])))
    summary = dict(jam, free_fraction_between_fronts=[float(v) for v in ck.phi_free], jam_window_frames=jam_window,
                   status="complete", stop_reason=ck.stop_reason, n_frames=ck.frame + 1, steps=int(last.meta["step"]),
                   time_s=float(last.meta["time_s"]), engulfed_fraction=float(np.mean(last["engulfed"])),
                   compression=ck.compression)
    info.update(summary)
    info.update(extra or {})
    info.pop("error", None)
    if write:
        write_particles(last, run_dir / "final.csv")
        if jam["jam_frame"] is not None:
            write_particles(jammed, run_dir / "jammed.csv")
        elif (run_dir / "jammed.csv").exists():
            (run_dir / "jammed.csv").unlink()
        h5_set_jam(traj, jam)
        _write_json(run_dir / "run.json", info)
    wall = time.perf_counter() - wall0 if wall0 is not None else 0.0
    return RunResult(run_dir=run_dir, status="complete", stop_reason=ck.stop_reason, n_frames=ck.frame + 1,
                     steps=summary["steps"], time_s=summary["time_s"], engulfed_fraction=summary["engulfed_fraction"],
                     wall_time_s=wall, meta=info, jam_frame=jam["jam_frame"])


def _restart_name(frame: int) -> str:
    return f"restart/frame_{frame:06d}.restart"


def _emit_frame(model: Model, x, engulfed_time, frame, run_dir: Path, compress_info, root, *, phi_free,
                stop_reason: str | None = None) -> None:
    """Frame ``frame``: overlap guard, restart file, trajectory append, then the checkpoint that makes it count."""
    sigma = model.d["sigma_um"]
    dmin, pairs = min_interbody_distance_um(x, model.body_of_atom, OVERLAP_TOLERANCE_SIGMA * sigma)
    if dmin < OVERLAP_FAIL_SIGMA * sigma:
        raise SimulationError(f"blow-up at step {model.step}: spheres of different bodies {dmin:.3g} µm apart "
                              f"(limit {OVERLAP_FAIL_SIGMA} σ); last good frame is {frame - 1}")
    restart = _restart_name(frame)
    model.write_restart(restart)
    if not root:
        return
    table = model.frame_table(x, engulfed_time_s=np.where(np.isfinite(engulfed_time), engulfed_time, -1.0))
    table.meta["min_sphere_distance_um"] = dmin if math.isfinite(dmin) else None
    table.meta["n_close_pairs"] = int(len(pairs))
    table.meta["free_fraction_between_fronts"] = float(phi_free[frame])
    h5_append_frame(run_dir / "trajectory.h5", frame, table, model.fronts_um())
    write_checkpoint(run_dir / "checkpoint.json", Checkpoint(
        frame=frame, step=model.step, restart=restart, engulfed_time_s=np.asarray(engulfed_time, dtype=float),
        phi_free=phi_free[:frame + 1], compression=compress_info,
        status="complete" if stop_reason else "running", stop_reason=stop_reason))
    for old in (run_dir / "restart").glob("frame_*.restart"):
        if old.name != Path(restart).name:
            old.unlink()


# ----------------------------------------------------------------------------- public entry
def run(scene, out_dir, *, n_procs: int = 1, resume: bool = False, max_steps: int | None = None,
        show_progress=None) -> RunResult:
    """Simulate ``scene`` into the run directory ``out_dir``.

    Parameters
    ----------
    scene : Scene, dict or path
        What to simulate (:func:`sim.load_scene`); with ``resume`` it must match the run's scene.
    out_dir : path
        Run directory: ``run.json``, ``trajectory.h5``, ``final.csv``, ``log.lammps``, ``restart/``.
    n_procs : int
        MPI ranks (the mpich wheel's ``mpiexec``); 1 runs in this process.
    resume : bool
        Continue an interrupted run from its last frame (no frame lost or repeated; the frames are those of
        the uninterrupted run).
    max_steps : int, optional
        Stop after this many production steps in this call (status "interrupted", resumable).

    Returns
    -------
    RunResult

    Raises
    ------
    InputError
        Bad scene, or ``resume`` with a different scene or a checkpoint the directory does not back.
    SimulationError
        LAMMPS error or blow-up (the message names the step); frames written so far are kept.
    """
    out_dir = Path(out_dir)
    if isinstance(n_procs, bool) or not isinstance(n_procs, int) or n_procs < 1:
        raise InputError(f"--np must be an integer >= 1, got {n_procs!r}")
    if max_steps is not None and (isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1):
        raise InputError(f"--max-steps must be an integer >= 1, got {max_steps!r}")
    can_resume = resume and (out_dir / "checkpoint.json").exists()
    if scene is None:
        if not can_resume:
            raise InputError("no scene given and nothing to resume", file=out_dir)
    else:
        scene = load_scene(scene)
        if can_resume:
            old = load_scene(_read_run_json(out_dir)["scene"], label=str(out_dir / "run.json"))
            if old.params != json.loads(json.dumps(scene.params)):
                raise InputError("--resume with a scene that differs from the run's scene.toml", file=out_dir)
    if not can_resume:
        prepare_run(scene, out_dir)
    if n_procs == 1:
        return execute(out_dir, resume=can_resume, max_steps=max_steps, show_progress=show_progress)
    return _run_mpi(out_dir, n_procs, resume=can_resume, max_steps=max_steps)


def _run_mpi(run_dir: Path, n_procs: int, *, resume: bool, max_steps) -> RunResult:
    err = run_dir / "error.json"
    if err.exists():
        err.unlink()
    cmd = [mpiexec_path(), "-n", str(n_procs), sys.executable, "-m", "sim._worker", str(run_dir)]
    if resume:
        cmd.append("--resume")
    if max_steps is not None:
        cmd += ["--max-steps", str(max_steps)]
    proc = subprocess.run(cmd, env=dict(os.environ))
    if err.exists():
        raise SimulationError(json.loads(err.read_text())["error"])
    if proc.returncode != 0:
        raise SimulationError(f"the MPI run ({n_procs} ranks) exited with code {proc.returncode}; "
                              f"see {run_dir / 'log.lammps'}")
    info = _read_run_json(run_dir)
    return RunResult(run_dir=run_dir, status=info["status"], stop_reason=info["stop_reason"],
                     n_frames=info["n_frames"], steps=info["steps"], time_s=info["time_s"],
                     engulfed_fraction=info["engulfed_fraction"], wall_time_s=info["wall_time_s_last_call"],
                     meta=info, jam_frame=info.get("jam_frame"))
