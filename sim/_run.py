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
* solvent: per-sphere Stokes drag γ = 6πη(σ/2) (``fix viscous``), free draining: a body of N spheres has drag
  Nγ; with ``[model] thermal_noise = "on"`` (and T > 0, :func:`sim._noise.thermal_noise_on`) Langevin drag and
  noise at T of the same covariance, drawn per rigid body (``fix rigid ... langevin``, docs/model.md);
* inertia: masses scaled by ``mass_scale`` (drag unchanged), legitimate at Stokes number ~1e-5
  (benchmarks/results_simulate.md shows the results do not move with the scaling).

Engulfment: every ``chunk_steps`` steps LAMMPS tests whether a capture is possible (``fix halt``,
:mod:`sim._model`); the run stops only there, and the free bodies the fronts engulf are captured: put in group
``frozen`` and, while still integrated, ``braked`` (``fix setforce 0 0 0``, after every other force), taken out of
group ``mobile`` (the drag acts on ``mobile``, the fronts and side walls on the ``mobile`` spheres within their reach),
frozen–frozen pairs excluded from the neighbour lists, and stopped: by ``fix brake`` (a drag of
m/dt per sphere, which leaves the body at rest one step after its capture, :meth:`sim._model.Model._brake_gamma`)
when the bodies' drag is per sphere, so the run goes on without LAMMPS's setup; by a zeroed velocity and the
rigid integrator redefined without them when it is the rigid fix's (noise or Stokes). A body stays where the ice
caught it (0.3 nm on, the step already begun) and costs no integration work beyond its rigid-body bookkeeping
until the next frame, where it leaves the rigid integrator (:meth:`sim._model.Model.release_braked`); free
bodies still collide with it. The rule is ``[model] engulfment`` (recorded in run.json ``engulfment``):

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
at frame 0, reached no earlier than one confirmation window after frame 0 and (``[stop] jam_rule =
"sustained"``, the default) above that level over the window that ends at the maximum (otherwise the fronts engulf the suspension as they sweep it, the engulfed regime: no jam, the run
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

Frames: every ``frame_steps`` production steps (a whole number of checks; production counts from step 0) the
frame's trajectory entry is written. Every ``[output] checkpoint_every_frames`` frames (and at frame 0 and the
last frame) the frame is also a checkpoint: its restart file and checkpoint are written and LAMMPS reloads the
system from that restart file, as ``--resume`` does, so interrupted and resumed anywhere a run gives the
uninterrupted frames (the frames after the last checkpoint are redone, identically). Between checkpoints the
run integrates on in memory: a reload (``clear``, ``read_restart``, every fix and the neighbour lists set up
again) costs about as much as a few hundred steps (benchmarks/results_simulate.md §1). For the default physics
(``rigid/small``) a reload restores the bodies exactly, but it rebuilds the neighbour lists and re-sorts the
atoms, so the pair sums are added in another order than in the run that goes on: the interval changes the frames
at round-off (tested), which grows as any perturbation of a many-body run does; with Stokes drag the reload
rewrites ``rigid_bodies.txt`` from the atoms (round-off), and with noise the Langevin seed follows the step at
each reload (another realisation). So the interval is part of the scene.

Initial state: random sequential addition in a dilute box (:func:`sim._bodies.place_bodies`), compressed
isotropically to the final box by six harmonic walls moving at ``compress_speed_um_s``, at
``compress_timestep_factor`` × the time step (:func:`sim._prepare.compression_timestep`); frame 0 is the
compressed state. Preparing the run directory: :mod:`sim._prepare`.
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

from analysis import InputError, progress, write_particles

from ._bodies import min_interbody_distance_um
from ._captures import append_captures, capture_rows, truncate_captures
from ._checkpoint import (Checkpoint, h5_append_frame, h5_set_jam, h5_truncate, read_checkpoint, read_frame,
                          write_checkpoint)
from ._jam import jam_state
from ._lammps import SimulationError, mpiexec_path
from ._model import MAX_DISPLACEMENT_PER_CHUNK_SIGMA, Model
from ._prepare import OVERLAP_FAIL_SIGMA, OVERLAP_TOLERANCE_SIGMA, _write_json, prepare_run
from .scene import Scene, load_scene

__all__ = ["run", "RunResult", "SimulationError", "prepare_run", "Model", "execute", "finalize"]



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
    if _is_root():
        _remove_stale_temporaries(run_dir)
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
        every = scene.params["output"]["checkpoint_every_frames"]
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
                        append_captures(run_dir / "captures.csv", capture_rows(model, x, vel, new))
                    model.freeze(new)
                if model.frozen.all():
                    stop_reason = "all_engulfed"
                elif model.step >= end_step:
                    stop_reason = end_reason
                if model.step == next_frame or stop_reason is not None:
                    frame += 1
                    phi_free.append(model.free_fraction(x))
                    if stop_reason is None and stop["at_jam"] and jam_window is not None and jam_state(
                            phi_free, tolerance=stop["jam_tolerance"], window_frames=jam_window, rule=stop["jam_rule"])[1]:
                        stop_reason = "jammed"
                    checkpoint = stop_reason is not None or frame % every == 0
                    _emit_frame(model, x, engulfed_time, frame, run_dir, compress_info, root, phi_free=phi_free,
                                stop_reason=stop_reason, checkpoint=checkpoint)
                    if stop_reason is None and checkpoint:
                        model.reload(_restart_name(frame))
                    elif stop_reason is None:
                        model.release_braked()
                if stop_reason is None and interrupt_step is not None and model.step >= interrupt_step:
                    stop_reason = "max_steps"
        finally:
            bar.close()
        production = {"wall_time_s_last_call": time.perf_counter() - wall0,
                      "production_wall_s_last_call": time.perf_counter() - loop_t0,
                      "production_steps_last_call": model.step - first_step, "np": model.nprocs}
        result = _summarise(run_dir, info, production, stop_reason, frame, wall0) if root else RunResult(
            run_dir=run_dir, status="interrupted" if stop_reason == "max_steps" else "complete",
            stop_reason=stop_reason, n_frames=frame + 1, steps=model.step, time_s=model.time_s(),
            engulfed_fraction=float(model.frozen.mean()), wall_time_s=time.perf_counter() - wall0)
        model.sync()  # no rank leaves before rank 0 has written the run's files (an MPI rank that exits first
        # ends the launch, and rank 0 with it)
    except SimulationError as exc:
        if root:
            info.update(status="failed", error=str(exc))
            _write_json(run_dir / "run.json", info)
        raise
    finally:
        model.close()
    return result


def _summarise(run_dir: Path, info: dict, production: dict, stop_reason: str, frame: int, wall0: float) -> RunResult:
    """Rank 0's summary of the run that just stopped: :func:`finalize`, or the interrupted run's run.json."""
    if stop_reason != "max_steps":
        return finalize(run_dir, wall0=wall0, extra=production)
    last = read_frame(run_dir / "trajectory.h5", frame)
    summary = {"status": "interrupted", "stop_reason": "max_steps", "n_frames": frame + 1,
               "steps": int(last.meta["step"]), "time_s": float(last.meta["time_s"]),
               "engulfed_fraction": float(np.mean(last["engulfed"]))}
    info.update(summary, **production)
    _write_json(run_dir / "run.json", info)
    return RunResult(run_dir=run_dir, status="interrupted", stop_reason="max_steps", n_frames=frame + 1,
                     steps=summary["steps"], time_s=summary["time_s"], engulfed_fraction=summary["engulfed_fraction"],
                     wall_time_s=time.perf_counter() - wall0, meta=info, jam_frame=None)


#: The files a run writes through a temporary beside them (:func:`analysis.atomic_path`, ``_h5_edit``).
_RUN_FILES = ("trajectory", "final", "jammed", "run", "checkpoint", "captures", "rigid_bodies", "initial",
              "initial_bodies", "bodies", "scene")


def _remove_stale_temporaries(run_dir: Path) -> None:
    """Delete the temporaries of this run's own files that a killed process (SIGKILL mid-write) left behind."""
    for tmp in run_dir.glob(".*.tmp*"):
        if tmp.is_file() and tmp.name[1:].split(".", 1)[0] in _RUN_FILES:
            tmp.unlink()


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
                                  final=ck.stop_reason in ("fronts_met", "all_engulfed"), rule=stop["jam_rule"])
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
                stop_reason: str | None = None, checkpoint: bool = True) -> None:
    """Frame ``frame``: overlap guard, trajectory append and, at a checkpoint frame, the restart file before and
    the checkpoint after it (what makes the frames up to it count for ``--resume``)."""
    sigma = model.d["sigma_um"]
    dmin, pairs = min_interbody_distance_um(x, model.body_of_atom, OVERLAP_TOLERANCE_SIGMA * sigma,
                                            model.period_now_um())
    if dmin < OVERLAP_FAIL_SIGMA * sigma:
        raise SimulationError(f"blow-up at step {model.step}: spheres of different bodies {dmin:.3g} µm apart "
                              f"(limit {OVERLAP_FAIL_SIGMA} σ); last good frame is {frame - 1}")
    restart = _restart_name(frame)
    if checkpoint:
        model.write_restart(restart)
    if not root:
        return
    table = model.frame_table(x, engulfed_time_s=np.where(np.isfinite(engulfed_time), engulfed_time, -1.0))
    table.meta["min_sphere_distance_um"] = dmin if math.isfinite(dmin) else None
    table.meta["n_close_pairs"] = int(len(pairs))
    table.meta["free_fraction_between_fronts"] = float(phi_free[frame])
    h5_append_frame(run_dir / "trajectory.h5", frame, table, model.fronts_um())
    if not checkpoint:
        return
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
        if can_resume and not holds_scene(out_dir, scene):
            raise InputError("--resume with a scene that differs from the run's scene.toml", file=out_dir)
    if not can_resume:
        prepare_run(scene, out_dir)
    if n_procs == 1:
        return execute(out_dir, resume=can_resume, max_steps=max_steps, show_progress=show_progress)
    return _run_mpi(out_dir, n_procs, resume=can_resume, max_steps=max_steps)


def holds_scene(run_dir, scene) -> bool:
    """Whether the run directory ``run_dir`` was made from ``scene`` (its run.json records the same parameters).

    Parameters
    ----------
    run_dir : str or Path
        A run directory made by :func:`run`.
    scene : Scene
        The scene to compare with.

    Returns
    -------
    bool

    Raises
    ------
    InputError
        ``run_dir`` has no readable run.json with a scene.
    """
    run_dir = Path(run_dir)
    old = load_scene(_read_run_json(run_dir)["scene"], label=str(run_dir / "run.json"))
    return old.params == json.loads(json.dumps(load_scene(scene).params))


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
