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
  when T = 0). A body of N spheres therefore has drag Nγ: free draining, the model's drag;
* inertia: masses scaled by ``mass_scale`` (drag unchanged), legitimate at Stokes number ~1e-5
  (benchmarks/results_simulate.md shows the results do not move with the scaling).

Engulfment: the run goes in chunks of ``chunk_steps``; after each, the free bodies the fronts engulf are
captured: put in group ``frozen`` (``fix setforce 0 0 0``), velocity zeroed, taken out of group ``mobile``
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

from analysis import InputError, ParticleTable, atomic_path, matrix_to_quaternion, progress, write_particles

from . import _units as U
from ._jam import free_fraction_between_fronts, jam_state
from ._bodies import body_offsets_um, body_poses, min_interbody_distance_um, place_bodies, sphere_positions_um
from ._lammps import SimulationError, lammps_version, mpiexec_path, new_lammps
from .scene import Scene, load_scene, scene_to_toml

__all__ = ["run", "RunResult", "SimulationError", "prepare_run", "Model"]

#: Blow-up guards: overlap (centre distance of spheres of different bodies, in σ) and displacement per chunk.
OVERLAP_FAIL_SIGMA = 0.5
OVERLAP_TOLERANCE_SIGMA = 0.7
MAX_DISPLACEMENT_PER_CHUNK_SIGMA = 0.5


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
                  "Langevin noise at T; mass scaling; engulfment between chunks (rule: run.json engulfment); stop at "
                  "jamming (jam_definition)"),
        "engulfment": scene.params["model"]["engulfment"],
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


# ----------------------------------------------------------------------------- the LAMMPS model
class Model:
    """One LAMMPS instance holding a run's system; the commands are issued in the same order on every rank.

    Parameters
    ----------
    run_dir : Path
        A directory written by :func:`prepare_run`.
    log : bool
        Write LAMMPS's log to ``run_dir/log.lammps`` (appending on resume).
    """

    def __init__(self, run_dir, *, log: bool = True, append_log: bool = False):
        self.run_dir = Path(run_dir)
        self.info = json.loads((self.run_dir / "run.json").read_text())
        self.scene = load_scene(self.info["scene"], label=str(self.run_dir / "run.json"))
        self.d = self.info["derived"]
        b = np.load(self.run_dir / "bodies.npz")
        self.shape, self.radius, self.thickness = b["shape"], b["radius"], b["thickness"]
        self.counts, self.starts, self.offsets = b["counts"], b["starts"], b["offsets"]
        self.n_bodies, self.n_atoms = len(self.counts), int(self.counts.sum())
        self.body_of_atom = np.repeat(np.arange(self.n_bodies), self.counts)
        self.frozen = np.zeros(self.n_bodies, dtype=bool)
        from analysis import read_particles

        self.volumes_um3 = read_particles(self.run_dir / "initial_bodies.csv").volumes_um3
        _, _, y0, y1, z0, z1 = self.info["box_um"]
        self.cross_section_um2 = (y1 - y0) * (z1 - z0)
        self.lmp = new_lammps(self.run_dir / "log.lammps" if log else None, append=append_log)
        self.rank = int(self.lmp.extract_setting("world_rank"))
        self.nprocs = int(self.lmp.extract_setting("world_size"))
        self.step = 0
        self.s0 = 0

    # ------------------------------------------------------------------ commands
    def cmd(self, text: str) -> None:
        try:
            self.lmp.commands_string(text)
        except Exception as exc:  # the lammps module raises a bare Exception carrying LAMMPS's message
            message = " ".join(str(exc).split())  # one line: LAMMPS appends a "For more information" line
            raise SimulationError(f"LAMMPS error near step {self.step}: {message}") from None

    def _settings(self) -> str:
        d, m = self.d, self.scene.params["model"]
        sigma, rc = d["sigma_um"], m["pair_cutoff_um"]
        extent = 2 * max(float(np.max(np.hypot(self.radius, self.thickness / 2))), sigma) + sigma
        skin = self.scene.params["integration"]["neighbor_skin_um"]
        return f"""
pair_style table linear 4000
pair_coeff * * {(self.run_dir / 'pair.table').as_posix()} SPHERE {rc}
pair_modify shift no
neighbor {skin} bin
neigh_modify delay 0 every 1 check yes
neigh_modify exclude molecule/intra all
neigh_modify exclude group frozen frozen
comm_modify cutoff {extent + rc + skin:.6g}
timestep {d['dt_micro']:.10g}
thermo_style custom step time atoms
thermo_modify lost error
"""

    def _drag_fixes(self) -> str:
        d, m = self.d, self.scene.params["model"]
        if m["temperature_K"] > 0:
            seed = 1 + (self.scene.seed * 7919 + self.step) % 900000000
            drag = f"fix drag mobile langevin {m['temperature_K']} {m['temperature_K']} {d['damp_micro']:.10g} {seed}"
        else:
            drag = f"fix drag mobile viscous {d['gamma_micro']:.10g}"
        return f"""
{drag}
fix setf frozen setforce 0.0 0.0 0.0
fix rig rigidatoms rigid/small molecule
fix nves singles nve
"""

    def create(self) -> None:
        """Fresh system from initial.data."""
        self.cmd(f"""
units {U.UNIT_STYLE}
atom_style molecular
atom_modify map array
boundary f f f
read_data {(self.run_dir / 'initial.data').as_posix()}
group rigidatoms type 1
group singles type 2
group frozen empty
group mobile type 1 2
""" + self._settings() + self._drag_fixes())

    def restore(self, restart_path: Path, frozen_bodies, step: int, s0: int) -> None:
        """System from a restart file, with the frozen bodies of the checkpoint."""
        self.step, self.s0 = step, s0
        self.cmd(f"""
units {U.UNIT_STYLE}
atom_style molecular
atom_modify map array
read_restart {restart_path.as_posix()}
""")
        self.cmd(self._settings())
        self.cmd("group frozen clear\ngroup mobile clear\ngroup mobile type 1 2")
        self.frozen[:] = False
        self._freeze(np.asarray(frozen_bodies, dtype=np.int64), zero_velocity=False)
        self.cmd(self._drag_fixes())
        self.cmd(self._production_fixes())

    # ------------------------------------------------------------------ compression
    def compress(self) -> dict:
        """Move six harmonic walls from the dilute box to the final box; returns its cost."""
        d = self.d
        lo_d = np.array(self.info["dilute_box_um"][0::2])
        hi_d = np.array(self.info["dilute_box_um"][1::2])
        lo_f = np.array(self.info["box_um"][0::2])
        hi_f = np.array(self.info["box_um"][1::2])
        travel = float(np.max(np.maximum(lo_f - lo_d, hi_d - hi_f)))
        info = {"travel_um": travel, "steps": 0, "wall_s": 0.0}
        if travel <= 1e-12:
            return info
        u = U.to_lammps(self.scene.params["initial"]["compress_speed_um_s"], "velocity_um_s")
        reach = d["sphere_radius_um"] + 0.5 * d["sigma_um"]  # centres held σ from the final faces
        eps = d["side_eps_micro"]
        faces = []
        for k, axis in enumerate("xyz"):
            tc = (lo_f[k] - lo_d[k]) / u  # µs until this axis reaches its final size
            ts = f"((step-{self.step})*dt)"
            self.cmd(f"variable c{axis}lo equal ternary({ts}<{tc:.10g},{lo_d[k]:.10g}+{u:.10g}*{ts},{lo_f[k]:.10g})\n"
                     f"variable c{axis}hi equal ternary({ts}<{tc:.10g},{hi_d[k]:.10g}-{u:.10g}*{ts},{hi_f[k]:.10g})")
            faces.append(f"{axis}lo v_c{axis}lo {eps:.10g} 1.0 {reach:.10g} {axis}hi v_c{axis}hi {eps:.10g} 1.0 {reach:.10g}")
        self.cmd(f"fix cwall mobile wall/harmonic {' '.join(faces)} units box")
        n = int(math.ceil(travel / (u * d["dt_micro"]) * 1.1))
        t = time.perf_counter()
        self.cmd(f"run {n}")
        info.update(steps=n, wall_s=time.perf_counter() - t)
        self.step += n
        self.cmd("unfix cwall")
        return info

    # ------------------------------------------------------------------ production
    def _production_fixes(self) -> str:
        d, m = self.d, self.scene.params["model"]
        x0, x1, y0, y1, z0, z1 = self.info["box_um"]
        v = d["speed_micro"]
        R = d["sphere_radius_um"]
        cut = R + m["front_cutoff_um"]
        eps = d["side_eps_micro"]
        table = (self.run_dir / "front.table").as_posix()
        return f"""
variable flo equal {x0:.10g}+{v:.10g}*(step-{self.s0})*dt
variable fhi equal {x1:.10g}-{v:.10g}*(step-{self.s0})*dt
fix front_lo mobile wall/table linear 40000 xlo v_flo {table} FRONT {cut:.10g} units box
fix front_hi mobile wall/table linear 40000 xhi v_fhi {table} FRONT {cut:.10g} units box
fix side mobile wall/harmonic ylo {y0} {eps:.10g} 1.0 {R} yhi {y1} {eps:.10g} 1.0 {R} zlo {z0} {eps:.10g} 1.0 {R} zhi {z1} {eps:.10g} 1.0 {R} units box
thermo_style custom step time atoms v_flo v_fhi
thermo_modify lost error
"""

    def start_production(self) -> None:
        self.s0 = self.step
        self.cmd(self._production_fixes())

    def fronts_um(self, step: int | None = None) -> tuple[float, float]:
        """Front positions at ``step`` (default: now), µm."""
        step = self.step if step is None else step
        x0, x1 = self.info["box_um"][:2]
        travel = self.d["speed_micro"] * (step - self.s0) * self.d["dt_micro"]
        return x0 + travel, x1 - travel

    def time_s(self, step: int | None = None) -> float:
        step = self.step if step is None else step
        return U.from_lammps((step - self.s0) * self.d["dt_micro"], "time_s")

    def advance(self, n: int, *, pre: bool) -> None:
        """Run ``n`` steps; ``pre=False`` skips LAMMPS's setup (nothing changed since the last chunk).

        On several ranks the setup runs every chunk: without it this LAMMPS build lets spheres of
        neighbouring bodies interpenetrate within ~10⁴ steps at T > 0 ("Pair distance < table inner
        cutoff"; the `small` preset at 15 µm/s, tests/sim/test_run.py). One rank keeps skipping it.
        """
        pre = pre or self.nprocs > 1
        self.cmd(f"run {n} pre {'yes' if pre else 'no'} post no")
        self.step += n

    def positions_um(self) -> np.ndarray:
        """Sphere positions ordered by atom ID, shape (N, 3), µm (gathered on every rank)."""
        x = self.lmp.gather_atoms("x", 1, 3)
        return U.from_lammps(np.ctypeslib.as_array(x).reshape(-1, 3).copy(), "length_um")

    def _freeze(self, bodies: np.ndarray, *, zero_velocity: bool = True) -> None:
        bodies = bodies[~self.frozen[bodies]]
        if bodies.size == 0:
            return
        self.frozen[bodies] = True
        ids = " ".join(str(int(b) + 1) for b in bodies)
        self.cmd(f"group frozen molecule {ids}\ngroup mobile clear\ngroup mobile subtract all frozen")
        if zero_velocity:
            self.cmd("velocity frozen set 0.0 0.0 0.0 units box")

    def engulf(self, x_um: np.ndarray) -> np.ndarray:
        """Capture the free bodies the fronts engulf (``[model] engulfment``); returns their indices.

        ``"sphere"``: a body with any sphere closer than δ to a front. ``"body"``: a body on which the fronts'
        total force Σ|A|R/(6h²) exceeds N·γ·v_c, or with a sphere inside the force cap (h < δ/20).
        """
        f_lo, f_hi = self.fronts_um()
        R, delta = self.d["sphere_radius_um"], self.d["delta_um"]
        free_atom = ~self.frozen[self.body_of_atom]
        gap_lo = x_um[:, 0] - f_lo - R
        gap_hi = f_hi - x_um[:, 0] - R
        gap = np.minimum(gap_lo, gap_hi)
        if self.scene.params["model"]["engulfment"] == "sphere":
            hit = free_atom & (gap < delta)
        else:
            cap, cut = self.d["front_force_cap_gap_um"], self.scene.params["model"]["front_cutoff_um"]
            k = self.d["wall_prefactor_micro"]
            force = sum(np.where(g < cut, k / np.maximum(g, cap) ** 2, 0.0) for g in (gap_lo, gap_hi))
            body_force = np.bincount(self.body_of_atom, weights=np.where(free_atom, force, 0.0),
                                     minlength=self.n_bodies)
            limit = self.counts * self.d["gamma_micro"] * self.d["critical_velocity_micro"]
            hit = free_atom & ((body_force > limit)[self.body_of_atom] | (gap < cap))
        bodies = np.unique(self.body_of_atom[hit])
        self._freeze(bodies)
        return bodies

    def free_fraction(self, x_um: np.ndarray) -> float:
        """φ_free now (:func:`sim.free_fraction_between_fronts`) from sphere positions ``x_um`` (N, 3)."""
        centres, _ = body_poses(x_um, self.starts, self.counts, self.offsets)
        f_lo, f_hi = self.fronts_um()
        return free_fraction_between_fronts(centres[:, 0], self.volumes_um3, self.frozen, front_lo_um=f_lo,
                                            front_hi_um=f_hi, cross_section_um2=self.cross_section_um2)

    def frame_table(self, x_um: np.ndarray, *, engulfed_time_s: np.ndarray) -> ParticleTable:
        centres, rot = body_poses(x_um, self.starts, self.counts, self.offsets)
        q = matrix_to_quaternion(rot)
        f_lo, f_hi = self.fronts_um()
        t = self.time_s()
        meta = {"time_s": t, "front_lo_um": f_lo, "front_hi_um": f_hi, "wavelength_um": self.info["wavelength_um"],
                "wall_axis": "x", "box_um": self.info["box_um"], "n_initial": self.n_bodies, "step": self.step,
                "engulfed_fraction": float(self.frozen.mean())}
        return ParticleTable({
            "id": np.arange(self.n_bodies), "shape": self.shape, "x": centres[:, 0], "y": centres[:, 1],
            "z": centres[:, 2], "radius": self.radius, "thickness": self.thickness,
            "nx": rot[:, 0, 2], "ny": rot[:, 1, 2], "nz": rot[:, 2, 2],
            "qw": q[:, 0], "qx": q[:, 1], "qy": q[:, 2], "qz": q[:, 3],
            "engulfed": self.frozen.astype(np.int8), "time": np.full(self.n_bodies, t),
            "engulfed_time_s": engulfed_time_s}, meta=meta)

    def write_restart(self, path: Path) -> None:
        self.cmd(f"write_restart {path.as_posix()}")

    def close(self) -> None:
        try:
            self.lmp.close()
        except Exception:  # noqa: BLE001 - closing a failed instance must not hide the first error
            pass


# ----------------------------------------------------------------------------- trajectory file
def _h5_append_frame(path: Path, index: int, table: ParticleTable, fronts: tuple[float, float]) -> None:
    """Append one frame, laid out exactly as :func:`analysis.write_particles` writes a group."""
    import h5py

    with h5py.File(path, "a") as h:
        key = f"/frames/{index:06d}"
        if key in h:
            del h[key]
        g = h.create_group(key)
        for k, v in table.to_dict().items():
            g.create_dataset(k, data=v.astype("S") if k == "shape" else v)
        g.attrs["meta"] = json.dumps(table.meta, default=float)
        for name, row in (("times_s", [table.meta["time_s"]]), ("fronts_um", list(fronts))):
            ds = h[name] if name in h else h.create_dataset(
                name, shape=(0,) if name == "times_s" else (0, 2), maxshape=(None,) if name == "times_s" else (None, 2),
                dtype="f8")
            ds.resize(index + 1, axis=0)
            ds[index] = row if name == "fronts_um" else row[0]
        h.attrs["n_frames"] = index + 1


def _h5_set_jam(path: Path, jam: dict) -> None:
    """The jam frame, its time and engulfed fraction as top-level attributes (absent when there is none)."""
    import h5py

    with h5py.File(path, "a") as h:
        for k, v in jam.items():
            if v is None:
                h.attrs.pop(k, None)
            else:
                h.attrs[k] = v


def _h5_truncate(path: Path, n_frames: int) -> None:
    import h5py

    if not path.exists():
        return
    with h5py.File(path, "a") as h:
        if "frames" in h:
            for key in list(h["frames"].keys()):
                if int(key) >= n_frames:
                    del h["frames"][key]
        for name in ("times_s", "fronts_um"):
            if name in h and h[name].shape[0] > n_frames:
                h[name].resize(n_frames, axis=0)
        h.attrs["n_frames"] = n_frames


# ----------------------------------------------------------------------------- the run loop (every rank)
def execute(run_dir, *, resume: bool = False, max_steps: int | None = None, show_progress=None) -> RunResult:
    """Run (or continue) the simulation prepared in ``run_dir`` in this process (one MPI rank of many, or serial)."""
    run_dir = Path(run_dir)
    ckpt_path = run_dir / "checkpoint.json"
    traj = run_dir / "trajectory.h5"
    restart_dir = run_dir / "restart"
    wall0 = time.perf_counter()
    resuming = resume and ckpt_path.exists()
    model = Model(run_dir, append_log=resuming)
    root = model.rank == 0
    info = model.info
    scene = model.scene
    d = model.d
    it = scene.params["integration"]
    chunk = it["chunk_steps"]
    chunk_time_s = chunk * it["timestep_s"]
    frame_every = max(1, int(round(scene.params["output"]["frame_interval_s"] / chunk_time_s)))
    sigma = d["sigma_um"]
    try:
        if resuming:
            ck = json.loads(ckpt_path.read_text())
            if ck.get("status") == "complete":
                model.close()
                return _result(run_dir, ck, time.perf_counter() - wall0)
            engulfed_time = np.asarray(ck["engulfed_time_s"], dtype=float)
            model.restore(run_dir / ck["restart"], np.nonzero(np.isfinite(engulfed_time))[0], ck["step"], ck["s0"])
            frame = ck["frame"]
            phi_free = [float(v) for v in ck.get("phi_free", [])][:frame + 1]
            if len(phi_free) != frame + 1:
                raise InputError("the checkpoint has no φ_free series (written before jam detection): "
                                 "rerun without --resume", file=ckpt_path)
            if root:
                _h5_truncate(traj, frame + 1)
            x_prev = model.positions_um()
            compress_info = ck.get("compression", {})
            pending_pre = True
        else:
            if root:
                for p in (traj, ckpt_path, run_dir / "final.csv", run_dir / "jammed.csv"):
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
            _emit_frame(model, x_prev, engulfed_time, frame, traj, restart_dir, ckpt_path, compress_info, root,
                        phi_free=phi_free)
            pending_pre = True
        info["compression"] = compress_info
        if root:
            info.update(status="running", frame_every_chunks=frame_every)
            _write_json(run_dir / "run.json", info)
        stop = scene.params["stop"]
        f_lo, f_hi = model.fronts_um()
        v_um_s = scene.front_speed_um_s
        frame_dt_s = frame_every * chunk_time_s
        jam_window = (max(1, int(math.ceil(stop["jam_window_um"] / (v_um_s * frame_dt_s) - 1e-9)))
                      if v_um_s > 0 else None)  # frames; fronts at rest: no jamming
        t_meet = (f_hi - f_lo - stop["min_front_gap_um"]) / (2 * v_um_s) if v_um_s > 0 else math.inf
        t_end = min(stop["max_time_s"], model.time_s() + max(t_meet, 0.0))
        total = max(1, int(math.ceil((t_end - model.time_s()) / chunk_time_s)))
        bar = progress(total=total, desc=f"simulate {scene.name}", unit="chunk",
                       disable=True if not root else (None if show_progress is None else not show_progress))
        steps_this_call = 0
        stop_reason = None
        loop_t0 = time.perf_counter()
        chunk_index = (model.step - model.s0) // chunk
        try:
            while stop_reason is None:
                model.advance(chunk, pre=pending_pre)
                pending_pre = False
                steps_this_call += chunk
                chunk_index += 1
                x = model.positions_um()
                if not np.isfinite(x).all():
                    raise SimulationError(f"blow-up at step {model.step}: non-finite positions")
                disp = float(np.abs(x - x_prev).max())
                if disp > MAX_DISPLACEMENT_PER_CHUNK_SIGMA * sigma:
                    raise SimulationError(
                        f"blow-up at step {model.step}: a sphere moved {disp:.3g} µm in one chunk of {chunk} steps "
                        f"(limit {MAX_DISPLACEMENT_PER_CHUNK_SIGMA} σ, i.e. speed "
                        f"{disp / chunk_time_s:.3g} µm/s): lower [integration] timestep_s")
                x_prev = x
                new = model.engulf(x)
                if new.size:
                    engulfed_time[new] = model.time_s()
                    pending_pre = True
                f_lo, f_hi = model.fronts_um()
                if f_hi - f_lo <= stop["min_front_gap_um"]:
                    stop_reason = "fronts_met"
                elif model.frozen.all():
                    stop_reason = "all_engulfed"
                elif model.time_s() >= stop["max_time_s"] - 1e-12:
                    stop_reason = "max_time"
                bar.update(1)
                if chunk_index % frame_every == 0 or stop_reason is not None:
                    frame += 1
                    phi_free.append(model.free_fraction(x))
                    if stop_reason is None and stop["at_jam"] and jam_window is not None and jam_state(
                            phi_free, tolerance=stop["jam_tolerance"], window_frames=jam_window)[1]:
                        stop_reason = "jammed"
                    _emit_frame(model, x, engulfed_time, frame, traj, restart_dir, ckpt_path, compress_info, root,
                                status="complete" if stop_reason else "running", phi_free=phi_free)
                if stop_reason is None and max_steps is not None and steps_this_call >= max_steps:
                    stop_reason = "max_steps"
        finally:
            bar.close()
        status = "interrupted" if stop_reason == "max_steps" else "complete"
        jam = {"jam_frame": None, "jam_time_s": None, "engulfed_fraction_at_jam": None}
        if status == "complete" and jam_window is not None:
            jf, confirmed = jam_state(phi_free, tolerance=stop["jam_tolerance"], window_frames=jam_window,
                                      final=stop_reason in ("fronts_met", "all_engulfed"))
            if confirmed:
                jam["jam_frame"] = jf
        ck = json.loads(ckpt_path.read_text()) if root else {}
        if root:
            last = _last_frame_table(traj, frame)
            if status == "complete":
                write_particles(last, run_dir / "final.csv")
                if jam["jam_frame"] is not None:
                    jammed = _last_frame_table(traj, jam["jam_frame"])
                    jam.update(jam_time_s=float(jammed.meta["time_s"]),
                               engulfed_fraction_at_jam=float(np.mean(jammed["engulfed"])))
                    write_particles(jammed, run_dir / "jammed.csv")
                _h5_set_jam(traj, jam)
            ck.update(status=status, stop_reason=stop_reason)
            _write_json(ckpt_path, ck)
            info.update(jam)
            info.update(free_fraction_between_fronts=[float(v) for v in phi_free], jam_window_frames=jam_window)
            info.update(status=status, stop_reason=stop_reason, n_frames=frame + 1, steps=model.step - model.s0,
                        time_s=model.time_s(), engulfed_fraction=float(model.frozen.mean()),
                        frame_every_chunks=frame_every,
                        wall_time_s_last_call=time.perf_counter() - wall0,
                        production_wall_s_last_call=time.perf_counter() - loop_t0,
                        production_steps_last_call=steps_this_call,
                        np=model.nprocs)
            _write_json(run_dir / "run.json", info)
        return RunResult(run_dir=run_dir, status=status, stop_reason=stop_reason, n_frames=frame + 1,
                         steps=model.step - model.s0, time_s=model.time_s(),
                         engulfed_fraction=float(model.frozen.mean()), wall_time_s=time.perf_counter() - wall0,
                         meta=info, jam_frame=jam["jam_frame"])
    except SimulationError as exc:
        if root:
            info.update(status="failed", error=str(exc))
            _write_json(run_dir / "run.json", info)
        raise
    finally:
        model.close()


def _last_frame_table(traj: Path, frame: int) -> ParticleTable:
    from analysis import read_particles

    return read_particles(f"{traj}:/frames/{frame:06d}")


def _emit_frame(model: Model, x, engulfed_time, frame, traj, restart_dir, ckpt_path, compress_info, root,
                status="running", *, phi_free) -> None:
    """Frame ``frame``: overlap guard, restart file, trajectory append, then the checkpoint that makes it count."""
    sigma = model.d["sigma_um"]
    dmin, pairs = min_interbody_distance_um(x, model.body_of_atom, OVERLAP_TOLERANCE_SIGMA * sigma)
    if dmin < OVERLAP_FAIL_SIGMA * sigma:
        raise SimulationError(f"blow-up at step {model.step}: spheres of different bodies {dmin:.3g} µm apart "
                              f"(limit {OVERLAP_FAIL_SIGMA} σ); last good frame is {frame - 1}")
    restart = restart_dir / f"frame_{frame:06d}.restart"
    model.write_restart(restart)
    if not root:
        return
    table = model.frame_table(x, engulfed_time_s=np.where(np.isfinite(engulfed_time), engulfed_time, -1.0))
    table.meta["min_sphere_distance_um"] = dmin if math.isfinite(dmin) else None
    table.meta["n_close_pairs"] = int(len(pairs))
    table.meta["free_fraction_between_fronts"] = float(phi_free[frame])
    _h5_append_frame(traj, frame, table, model.fronts_um())
    ck = {"frame": frame, "step": model.step, "s0": model.s0, "restart": str(restart.relative_to(model.run_dir)),
          "engulfed_time_s": [None if not math.isfinite(v) else float(v) for v in engulfed_time],
          "compression": compress_info, "status": status, "phi_free": [float(v) for v in phi_free[:frame + 1]]}
    _write_json(ckpt_path, {k: v for k, v in ck.items()})
    for old in restart_dir.glob("frame_*.restart"):
        if old != restart:
            old.unlink()


def _result(run_dir: Path, ck: dict, wall: float) -> RunResult:
    info = json.loads((run_dir / "run.json").read_text())
    return RunResult(run_dir=run_dir, status=info.get("status", "complete"), stop_reason=info.get("stop_reason"),
                     n_frames=info.get("n_frames", ck["frame"] + 1), steps=info.get("steps", 0),
                     time_s=info.get("time_s", 0.0), engulfed_fraction=info.get("engulfed_fraction", 0.0),
                     wall_time_s=wall, meta=info, jam_frame=info.get("jam_frame"))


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
        Continue an interrupted run from its last frame (no frame lost or repeated).
    max_steps : int, optional
        Stop after this many production steps in this call (status "interrupted", resumable).

    Returns
    -------
    RunResult

    Raises
    ------
    InputError
        Bad scene, or ``resume`` with a different scene.
    SimulationError
        LAMMPS error or blow-up (the message names the step); frames written so far are kept.
    """
    out_dir = Path(out_dir)
    if n_procs < 1:
        raise InputError(f"--np must be >= 1, got {n_procs}")
    if max_steps is not None and max_steps < 1:
        raise InputError(f"--max-steps must be >= 1, got {max_steps}")
    can_resume = resume and (out_dir / "checkpoint.json").exists()
    if scene is None:
        if not can_resume:
            raise InputError("no scene given and nothing to resume", file=out_dir)
    else:
        scene = load_scene(scene)
        if can_resume:
            old = json.loads((out_dir / "run.json").read_text())["scene"]
            if old != json.loads(json.dumps(scene.params)):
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
    env = dict(os.environ)
    proc = subprocess.run(cmd, env=env)
    if err.exists():
        raise SimulationError(json.loads(err.read_text())["error"])
    if proc.returncode != 0:
        raise SimulationError(f"the MPI run ({n_procs} ranks) exited with code {proc.returncode}; "
                              f"see {run_dir / 'log.lammps'}")
    info = json.loads((run_dir / "run.json").read_text())
    return RunResult(run_dir=run_dir, status=info["status"], stop_reason=info["stop_reason"],
                     n_frames=info["n_frames"], steps=info["steps"], time_s=info["time_s"],
                     engulfed_fraction=info["engulfed_fraction"], wall_time_s=info["wall_time_s_last_call"],
                     meta=info, jam_frame=info.get("jam_frame"))
