"""The LAMMPS side of a run: one instance holding the system, built from validated values only.

Every LAMMPS command is assembled here from numbers (formatted by :func:`sim._input_text._num`, which accepts finite reals
only) and from file names inside the run directory reached through :func:`lammps_safe_dir` (a path made of
``[A-Za-z0-9_./+-]`` only, a private symbolic link when the run directory's own path has other characters).
No text read from a file (scene, checkpoint, run.json) is ever pasted into LAMMPS input: a value that is not
a number cannot reach it, so ``shell``, ``$`` substitution, ``#`` comments and quotes cannot be injected.

Engulfment is detected inside LAMMPS (:meth:`Model.run_to`): every ``chunk_steps`` steps ``fix halt``
evaluates a necessary condition for a capture on the spheres near a front — for the body rule, any free body
whose front force Σ|A|R/(6h²) exceeds N·γ·v_c or a sphere inside the force cap; for the sphere rule, a
sphere within δ — and a sphere speed guard. The run stops only at such a step (or at a frame / stop
boundary); Python then applies the exact rule (:meth:`Model.engulf`) on the gathered positions. The checks
fall on the same steps as the former fixed 20-step chunks, so the captures are the same, but one long
``run`` replaces thousands of short ones: no per-chunk setup (which made several MPI ranks slower than one).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from analysis import ParticleTable, atomic_path, matrix_to_quaternion

from . import _units as U
from ._bodies import body_poses, ghost_extent_um
from ._drag import drag_ratios, lammps_limit_expression, rigid_infile_text
from ._jam import free_fraction_between_fronts
from ._input_text import _int, _num, lammps_safe_dir
from ._lammps import SimulationError, new_lammps
from ._noise import capture_barrier_kT, thermal_noise_on
from .scene import load_scene

#: The bodies' Stokes mass and inertia for ``fix rigid ... infile`` (rewritten at every definition).
RIGID_INFILE = "rigid_bodies.txt"

__all__ = ["Model", "lammps_safe_dir", "capture_barrier_kT", "MAX_DISPLACEMENT_PER_CHUNK_SIGMA"]

#: Blow-up guard: no sphere may move more than this (in σ) per chunk of ``chunk_steps`` steps.
MAX_DISPLACEMENT_PER_CHUNK_SIGMA = 0.5

#: The rigid integrator's share of the virial is a diagnostic (the pressure) the model never reads; tallying it
#: cost a third of every step (perf, half-size box: ``FixRigidSmall::set_xv``/``set_v`` with ``v_tally``), and it
#: does not enter the forces or the integration (the frames are the same bit for bit: test_run).
_NO_RIGID_VIRIAL = "\nfix_modify rig virial no"

#: The default pressure compute that every LAMMPS instance creates (``thermo_press``) is never read here either,
#: but a wall at a variable position (the fronts' ``v_flo``/``v_fhi``) schedules it for every step, so the pair
#: style tallied its virial at every step (``Pair::virial_fdotr_compute``, 4 % of a step, perf, half-size box).
#: Without the compute nothing asks for a virial; the forces and the frames are unchanged (test_run).
_NO_PRESSURE = "\nuncompute thermo_press"


class Model:
    """One LAMMPS instance holding a run's system; the commands are issued in the same order on every rank.

    Parameters
    ----------
    run_dir : Path
        A directory written by :func:`sim._prepare.prepare_run`.
    log : bool
        Write LAMMPS's log to ``run_dir/log.lammps``.
    append_log : bool
        Append to an existing log (resume).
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
        #: the ghost distance rigid/small needs (µm): fixed by the bodies' shapes
        self.ghost_extent_um = ghost_extent_um(self.offsets, self.starts, self.counts)
        self.frozen = np.zeros(self.n_bodies, dtype=bool)
        from analysis import read_particles

        self.volumes_um3 = read_particles(self.run_dir / "initial_bodies.csv").volumes_um3
        _, _, y0, y1, z0, z1 = self.info["box_um"]
        self.cross_section_um2 = (y1 - y0) * (z1 - z0)
        self.noise, _ = thermal_noise_on(self.scene, self.counts)
        self.drag = self.scene.params["model"]["drag"]
        #: the lateral periods (inf, Ly, Lz) in production with periodic y/z, else None (side walls)
        self.period_um = (np.array([np.inf, y1 - y0, z1 - z0])
                          if self.scene.params["model"]["lateral_boundaries"] == "periodic" else None)
        #: each body's drag (and body-rule capture limit / γ·v_c) in units of one sphere's γ (sim._drag)
        self.drag_ratio = drag_ratios(self.drag, self.shape, self.counts, self.d["sigma_um"])
        self.files = lammps_safe_dir(self.run_dir)
        self._log = self.files("log.lammps") if log else None
        self.lmp = new_lammps(self._log, append=append_log)
        self.rank = int(self.lmp.extract_setting("world_rank"))
        #: how LAMMPS packs an atom's three image flags into one integer (bits per flag, mask, offset)
        self._image_packing = tuple(int(self.lmp.extract_setting(k)) for k in ("IMGBITS", "IMGMASK", "IMGMAX"))
        self.nprocs = int(self.lmp.extract_setting("world_size"))
        self.step = 0
        self.s0 = 0
        self.halted = False
        self._noise_now = False  # whether the drag fixes now in LAMMPS carry noise
        self._body_drag_now = False  # whether the bodies' drag is now the rigid fix's (noise or Stokes)
        self._rig_defined = False  # whether LAMMPS has the rigid integrator 'rig' now
        self._setup_due = True  # fixes or the system changed since the last run: the next needs LAMMPS's setup
        self._braked_in_rig = False  # bodies held by the brake are still in the rigid integrator

    # ------------------------------------------------------------------ commands
    def cmd(self, text: str) -> None:
        try:
            self.lmp.commands_string(text)
        except Exception as exc:  # the lammps module raises a bare Exception carrying LAMMPS's message
            message = " ".join(str(exc).split())  # one line: LAMMPS appends a "For more information" line
            raise SimulationError(f"LAMMPS error near step {self.step}: {message}") from None

    def _settings(self) -> str:
        d, m = self.d, self.scene.params["model"]
        rc = m["pair_cutoff_um"]
        skin = self.scene.params["integration"]["neighbor_skin_um"]
        return f"""
pair_style table linear 4000
pair_coeff * * {self.files('pair.table')} SPHERE {_num(rc)}
pair_modify shift no
neighbor {_num(skin)} bin
neigh_modify delay 0 every 1 check yes
neigh_modify exclude molecule/intra all
neigh_modify exclude group frozen frozen
comm_modify cutoff {_num(max(self.ghost_extent_um, rc) + skin)}
timestep {_num(d['dt_micro'])}
thermo_style custom step time atoms
thermo_modify lost error
""" + _NO_PRESSURE

    def _langevin(self) -> tuple[str, str]:
        """Temperature, damp and a seed for the Langevin fixes issued now (the seed follows the step, so an
        uninterrupted run and a resumed one draw the same numbers)."""
        seed = 1 + (self.scene.seed * 7919 + self.step) % 900000000
        t, damp = _num(self.scene.params["model"]["temperature_K"]), _num(self.d["damp_micro"])
        return f"{t} {t} {damp}", _int(seed)

    def _rigid_fix(self) -> str:
        """The rigid-body integrator on the free bodies, with the bodies' Langevin drag (and noise when on).

        Noise per body, not per sphere: for a rigid body of point spheres the free-draining sum of per-sphere
        drags is -M·v/damp on the centre of mass and -I·ω/damp on the rotation, and the per-sphere random
        forces sum to a force and a torque of the same covariances (2kT·M/damp and 2kT·I/damp per unit time):
        what ``fix rigid``'s own Langevin applies with the same damp, at 6 random numbers per body instead of
        3 per sphere (docs/model.md, "Drag and noise"). ``fix rigid`` rather than ``rigid/small`` here: the
        latter's Langevin gives NaN positions at random on this LAMMPS build (measured: 2 of 3 identical
        runs). Without noise the drag is ``fix viscous`` per sphere and the integrator ``rigid/small``.

        Stokes drag (``[model] drag = "stokes"``): the same ``fix rigid`` Langevin, at T = 0 without noise,
        with each body's mass and inertia read from ``rigid_bodies.txt`` (:func:`sim._drag.rigid_infile_text`:
        mass γ_t·τ, inertia γ_r·τ), written now from the present positions and velocities."""
        if not self._body_drag_now:
            return "fix rig rigidfree rigid/small molecule" + _NO_RIGID_VIRIAL
        free = np.nonzero(~self.frozen & (self.counts > 1))[0]
        if free.size == 0:
            return ""  # fix rigid refuses a group without bodies; nothing left to integrate
        tdamp, seed = self._langevin()
        if not self._noise_now:
            tdamp = f"0 0 {_num(self.d['damp_micro'])}"
        if self.drag == "free_draining":
            return f"fix rig rigidfree rigid molecule langevin {tdamp} {seed}" + _NO_RIGID_VIRIAL
        x = U.to_lammps(self.positions_um(), "length_um")
        text = rigid_infile_text(free, self.shape, self.counts, x, self.velocities_um_us(), self.starts,
                                 self.d["sigma_um"], self.d["scaled_mass_micro"], period_um=self.period_now_um(),
                                 box_lo_um=np.array(self.info["box_um"][0::2]))
        if self.rank == 0:
            with atomic_path(self.run_dir / RIGID_INFILE) as tmp:
                tmp.write_text(text)
        return (f"fix rig rigidfree rigid molecule langevin {tdamp} {seed} infile {self.files(RIGID_INFILE)}"
                + _NO_RIGID_VIRIAL)

    def _drag_fixes(self, *, noise: bool | None = None, drag: str | None = None) -> str:
        """Drag (with or without Langevin noise) on the free spheres; integrators on the free bodies only.

        Bodies frozen before the rigid integrator was last defined have no integrator at all (they cannot move
        and cost no rigid-body work); bodies captured since are in group ``braked``, held by :meth:`_hold_fixes`
        until then (with noise, the rigid integrator is redefined without them at once: :meth:`_freeze`).
        """
        self._noise_now = self.noise if noise is None else noise
        self._body_drag_now = self._noise_now or (drag or self.drag) == "stokes"
        if self._noise_now:
            tdamp, seed = self._langevin()
            drag_fix = f"fix drag singles langevin {tdamp} {seed}"  # single spheres; bodies: _rigid_fix
        else:  # every free sphere, or (Stokes) the single spheres only: the bodies' drag is _rigid_fix's
            group = "singles" if self._body_drag_now else "mobile"
            drag_fix = f"fix drag {group} viscous {_num(self.d['gamma_micro'])}"
        rigid = self._rigid_fix()
        self._rig_defined = bool(rigid)
        self._setup_due = True
        self._braked_in_rig = False
        return f"""
{drag_fix}
{self._hold_fixes()}
group rigidfree subtract rigidatoms frozen
group singlesfree subtract singles frozen
{rigid}
fix nves singlesfree nve
"""

    def _hold_fixes(self) -> str:
        """``setforce`` and, for the default physics, ``fix brake`` on the captured atoms still integrated
        (group ``braked``: captured since the rigid integrator was last defined, and frozen single spheres)."""
        brake = "" if self._body_drag_now else f"\nfix brake braked viscous {_num(self._brake_gamma())}"
        return "fix setf braked setforce 0.0 0.0 0.0" + brake

    def _hold_fixes_last(self) -> str:
        """The hold fixes moved to the end of LAMMPS's fix list. Post-force fixes act in the order they were
        defined, and the fronts and side walls act on dynamic groups updated every chunk (:meth:`_production_fixes`),
        which still hold a body captured since the last update: the hold must come after those forces."""
        return "unfix setf\n" + ("" if self._body_drag_now else "unfix brake\n") + self._hold_fixes()

    def _brake_gamma(self) -> float:
        """The drag per sphere (micro units) that stops a captured body in one step of ``rigid/small``.

        Velocity Verlet with a force −γ_b·v(t + dt/2) on every sphere multiplies a body's half-step velocity
        and angular momentum by 1 − γ_b·dt/m per step (equal sphere masses m, so the torque is −(γ_b/m)·L):
        at γ_b = m/dt the body moves on for the one step already begun and is at rest from the next (to
        round-off, which the same factor removes at the following steps). A captured body is then held
        without touching ``rigid/small``'s body velocities, which only LAMMPS's setup could zero: the run goes
        on without it (:meth:`run_to`)."""
        mass = float(f"{self.d['scaled_mass_micro']:.10g}")  # as initial.data states it
        return mass / float(_num(self.d["dt_micro"]))

    def create(self) -> None:
        """Fresh system from initial.data, set up for the compression (drag without noise: the compression
        only prepares a random packing; production, from frame 0's reload on, has the scene's noise)."""
        self.cmd(f"""
units {U.UNIT_STYLE}
atom_style molecular
atom_modify map array
boundary f f f
read_data {self.files('initial.data')}
group rigidatoms type 1
group singles type 2
group frozen empty
group braked empty
group mobile type 1 2
""" + self._settings() + self._drag_fixes(noise=False, drag="free_draining"))  # the compression prepares the
        # start: free-draining drag without noise, whatever the production's drag

    def restore(self, restart_name: str, frozen_bodies, step: int) -> None:
        """The system of a frame's restart file (``restart_name`` inside the run directory), with the
        frozen bodies of its checkpoint, ready for production. A fresh instance or one just cleared."""
        self.step, self.s0 = int(step), 0
        self.cmd(f"""
units {U.UNIT_STYLE}
atom_style molecular
atom_modify map array
read_restart {self.files(restart_name)}
""")
        if self.period_um is not None:  # production: y and z periodic over the final box (the start's walls go)
            _, _, y0, y1, z0, z1 = self.info["box_um"]
            self.cmd(f"change_box all y final {_num(y0)} {_num(y1)} z final {_num(z0)} {_num(z1)} "
                     "boundary f p p units box")
        self.cmd(self._settings())
        self.cmd("group frozen clear\ngroup braked empty\ngroup braked clear\ngroup mobile clear\ngroup mobile type 1 2")
        # (``empty`` first: a restart file written before the group existed)
        self.frozen[:] = False
        self._freeze(np.asarray(frozen_bodies, dtype=np.int64), zero_velocity=False)
        self.cmd(self._drag_fixes())
        self.cmd(self._production_fixes() + self._hold_fixes_last())
        self._setup_due = True

    def reload(self, restart_name: str) -> None:
        """Continue from the frame just written exactly as ``--resume`` would (``clear`` + :meth:`restore`):
        the uninterrupted run and a resumed one then integrate the same state with the same commands, so a
        run killed at any point and resumed gives the same frames."""
        frozen, step = np.nonzero(self.frozen)[0], self.step
        self.cmd("clear")
        self.restore(restart_name, frozen, step)

    # ------------------------------------------------------------------ compression
    def compress(self) -> dict:
        """Move six harmonic walls from the dilute box to the final box; returns its cost. The time step
        is reset to 0 afterwards: production steps count from 0."""
        d = self.d
        lo_d = np.array(self.info["dilute_box_um"][0::2])
        hi_d = np.array(self.info["dilute_box_um"][1::2])
        lo_f = np.array(self.info["box_um"][0::2])
        hi_f = np.array(self.info["box_um"][1::2])
        travel = float(np.max(np.maximum(lo_f - lo_d, hi_d - hi_f)))
        info = {"travel_um": travel, "steps": 0, "wall_s": 0.0}
        if travel > 1e-12:
            u = U.to_lammps(self.scene.params["initial"]["compress_speed_um_s"], "velocity_um_s")
            reach = d["sphere_radius_um"] + 0.5 * d["sigma_um"]  # centres held σ from the final faces
            eps = d["side_eps_micro"]
            faces = []
            for k, axis in enumerate("xyz"):
                tc = (lo_f[k] - lo_d[k]) / u  # µs until this axis reaches its final size
                ts = "(step*dt)"
                self.cmd(f"variable c{axis}lo equal ternary({ts}<{_num(tc)},{_num(lo_d[k])}+{_num(u)}*{ts},"
                         f"{_num(lo_f[k])})\n"
                         f"variable c{axis}hi equal ternary({ts}<{_num(tc)},{_num(hi_d[k])}-{_num(u)}*{ts},"
                         f"{_num(hi_f[k])})")
                faces.append(f"{axis}lo v_c{axis}lo {_num(eps)} 1.0 {_num(reach)} "
                             f"{axis}hi v_c{axis}hi {_num(eps)} 1.0 {_num(reach)}")
            self.cmd(f"fix cwall mobile wall/harmonic {' '.join(faces)} units box")
            dt = d.get("compress_dt_micro", d["dt_micro"])  # run.json files before the key: the production step
            n = int(np.ceil(travel / (u * dt) * 1.1))
            t = time.perf_counter()
            self.cmd(f"timestep {_num(dt)}\nrun {_int(n)}\ntimestep {_num(d['dt_micro'])}")
            info.update(steps=n, wall_s=time.perf_counter() - t)
            self.cmd("unfix cwall")
        self.cmd("reset_timestep 0")
        self.step = 0
        return info

    # ------------------------------------------------------------------ production
    def _production_fixes(self) -> str:
        d, m = self.d, self.scene.params["model"]
        it = self.scene.params["integration"]
        x0, x1, y0, y1, z0, z1 = self.info["box_um"]
        v = d["speed_micro"]
        R = d["sphere_radius_um"]
        cut = R + m["front_cutoff_um"]
        eps = d["side_eps_micro"]
        chunk = it["chunk_steps"]
        cap = d["front_force_cap_gap_um"]
        k = d["wall_prefactor_micro"]
        gvc = d["gamma_micro"] * d["critical_velocity_micro"]
        # spheres that can feel a front before the next check: within the cutoff plus the front's travel and
        # the guard's largest displacement per chunk
        reach = cut + v * d["dt_micro"] * chunk + MAX_DISPLACEMENT_PER_CHUNK_SIGMA * d["sigma_um"]
        vmax = MAX_DISPLACEMENT_PER_CHUNK_SIGMA * d["sigma_um"] / (chunk * d["dt_micro"])
        gap_lo = f"(x-v_flo-{_num(R)})"
        gap_hi = f"(v_fhi-x-{_num(R)})"

        def force(g):
            return f"ternary({g}<{_num(m['front_cutoff_um'])},{_num(k)}/ternary({g}>{_num(cap)},{g},{_num(cap)})^2,0)"

        if m["engulfment"] == "sphere":
            trip = f"(c_gapmin<{_num(d['delta_um'])})"
        else:
            trip = f"(max(v_excess)>0)+(c_gapmin<{_num(cap)})"
        limit = lammps_limit_expression(self.drag, self.shape, d["sigma_um"], "c_nspheres")
        speed = " + ".join(f"(c_vmax[{i}]>{_num(vmax)})+(c_vmin[{i}]<{_num(-vmax)})" for i in (1, 2, 3))
        table = self.files("front.table")
        # the side walls act on the spheres within their cutoff plus the guard's largest displacement per chunk
        side_reach = R + MAX_DISPLACEMENT_PER_CHUNK_SIGMA * d["sigma_um"]
        side = ("" if self._periodic_now() else
                f"region nearside block INF INF {_num(y0 + side_reach)} {_num(y1 - side_reach)} "
                f"{_num(z0 + side_reach)} {_num(z1 - side_reach)} side out units box\n"
                f"group nears dynamic mobile region nearside every {_int(chunk)}\n"
                f"fix side nears wall/harmonic ylo {_num(y0)} {_num(eps)} 1.0 {_num(R)} yhi {_num(y1)} {_num(eps)} "
                f"1.0 {_num(R)} zlo {_num(z0)} {_num(eps)} 1.0 {_num(R)} zhi {_num(z1)} {_num(eps)} 1.0 {_num(R)} "
                "units box")
        return f"""
variable flo equal {_num(x0)}+{_num(v)}*step*dt
variable fhi equal {_num(x1)}-{_num(v)}*step*dt
variable dflo equal {_num(v)}*step*dt
variable dfhi equal -{_num(v)}*step*dt
region nearlo block INF {_num(x0 + reach)} INF INF INF INF move v_dflo NULL NULL units box
region nearhi block {_num(x1 - reach)} INF INF INF INF INF move v_dfhi NULL NULL units box
region nearfronts union 2 nearlo nearhi
group nearf dynamic mobile region nearfronts every {_int(chunk)}
fix front_lo nearf wall/table linear 40000 xlo v_flo {table} FRONT {_num(cut)} units box
fix front_hi nearf wall/table linear 40000 xhi v_fhi {table} FRONT {_num(cut)} units box
{side}
variable frontforce atom ({force(gap_lo)}+{force(gap_hi)})/{_num(gvc)}
variable gap atom ternary({gap_lo}<{gap_hi},{gap_lo},{gap_hi})
compute bodyofnear nearf chunk/atom molecule nchunk once limit {_int(self.n_bodies)} exact compress no
compute bodyofall all chunk/atom molecule nchunk once limit {_int(self.n_bodies)} exact compress no
compute frontsum nearf reduce/chunk bodyofnear sum v_frontforce
compute nspheres all property/chunk bodyofall count
variable excess vector c_frontsum-({limit})
compute gapmin nearf reduce min v_gap
compute vmax mobile reduce max vx vy vz
compute vmin mobile reduce min vx vy vz
variable capture equal {trip}
variable fast equal {speed}
variable trip equal v_capture+v_fast
fix halt all halt {_int(chunk)} v_trip > 0.5 error continue
thermo_style custom step time atoms v_flo v_fhi
thermo_modify lost error
"""

    def start_production(self) -> None:
        self.s0 = self.step = 0
        self.cmd(self._production_fixes() + self._hold_fixes_last())
        self._setup_due = True

    def fronts_um(self, step: int | None = None) -> tuple[float, float]:
        """Front positions at ``step`` (default: now), µm."""
        step = self.step if step is None else step
        x0, x1 = self.info["box_um"][:2]
        travel = self.d["speed_micro"] * (step - self.s0) * self.d["dt_micro"]
        return x0 + travel, x1 - travel

    def time_s(self, step: int | None = None) -> float:
        step = self.step if step is None else step
        return U.from_lammps((step - self.s0) * self.d["dt_micro"], "time_s")

    def run_to(self, target_step: int) -> bool:
        """Integrate up to ``target_step``, stopping early at the first check step (every ``chunk_steps``)
        where a capture or a blow-up is possible. Returns True when it stopped early."""
        self.cmd(f"run {_int(target_step)} upto pre {'yes' if self._setup_due else 'no'} post no")
        self._setup_due = False
        self.step = int(self.lmp.extract_global("ntimestep"))
        self.halted = self.step < target_step
        return self.halted

    def too_fast(self) -> bool:
        """Whether a free sphere moves now faster than the guard's 0.5 σ per check (evaluated by LAMMPS)."""
        return float(self.lmp.extract_variable("fast")) > 0.5

    def advance(self, n: int, *, pre: bool) -> None:
        """Run exactly ``n`` steps (tests and benchmarks; the run loop uses :meth:`run_to`)."""
        self.cmd(f"run {_int(n)} pre {'yes' if pre or self.nprocs > 1 else 'no'} post no")
        self.step = int(self.lmp.extract_global("ntimestep"))

    def velocities_um_us(self) -> np.ndarray:
        """Sphere velocities ordered by atom ID, shape (N, 3), micro units (collective: every rank calls it)."""
        v = self.lmp.gather_atoms("v", 1, 3)
        return np.ctypeslib.as_array(v).reshape(-1, 3).copy()

    def _periodic_now(self) -> bool:
        """Whether LAMMPS's box is periodic in y and z now (production with periodic lateral boundaries)."""
        return bool(self.lmp.extract_box()[5][1])  # (boxlo, boxhi, xy, yz, xz, periodicity, box_change)

    def period_now_um(self):
        """The periods (inf, Ly, Lz) while the box is periodic, else None (for distances between spheres)."""
        return self.period_um if self.period_um is not None and self._periodic_now() else None

    def positions_um(self) -> np.ndarray:
        """Sphere positions ordered by atom ID, shape (N, 3), µm (gathered on every rank), unwrapped by the
        atoms' image flags across periodic boundaries: every body's spheres stay together and a sphere's
        path is continuous (the frames wrap the body centres back into the box: :meth:`frame_table`)."""
        x = np.ctypeslib.as_array(self.lmp.gather_atoms("x", 1, 3)).reshape(-1, 3).copy()
        if self._periodic_now():
            img = np.ctypeslib.as_array(self.lmp.gather_atoms("image", 0, 1)).astype(np.int64)
            bits, mask, imax = self._image_packing
            flags = np.stack([(img & mask) - imax, ((img >> bits) & mask) - imax, (img >> (2 * bits)) - imax], axis=1)
            lo, hi = self.lmp.extract_box()[:2]
            x += flags * (np.array(hi) - np.array(lo))
        return U.from_lammps(x, "length_um")

    def _freeze(self, bodies: np.ndarray, *, zero_velocity: bool = True) -> None:
        bodies = bodies[~self.frozen[bodies]]
        if bodies.size == 0:
            return
        self.frozen[bodies] = True
        ids = " ".join(_int(int(b) + 1) for b in bodies)
        self.cmd(f"group frozen molecule {ids}\ngroup mobile clear\ngroup mobile subtract all frozen"
                 + (f"\ngroup braked molecule {ids}" if zero_velocity else ""))
        if zero_velocity and self._body_drag_now:
            # the rigid Langevin acts on the body, past setforce: integrate without them, from rest
            self.cmd("velocity frozen set 0.0 0.0 0.0 units box")
            self._redefine_rigid()
        elif zero_velocity:  # ``fix brake`` stops them (:meth:`_brake_gamma`) and the run needs no setup
            self._braked_in_rig = True

    def release_braked(self) -> None:
        """Take the bodies held by the brake out of the rigid integrator (its per-atom work is 40 % of a step, and
        at the jam half the bodies are captured): ``rigid/small`` redefined on the free bodies, ≈ 20 ms with
        its setup at study scale on 2 ranks. Called at the frames between reloads (a reload does it too)."""
        if self._braked_in_rig:
            self._redefine_rigid()

    def _redefine_rigid(self) -> None:
        """The rigid integrator ``rig`` on the free bodies only (none when no free body is left)."""
        free = bool(np.any(~self.frozen & (self.counts > 1)))
        rigid = self._rigid_fix() if free else ""
        self.cmd(("unfix rig\n" if self._rig_defined else "")
                 + "group rigidfree clear\ngroup rigidfree subtract rigidatoms frozen\n" + rigid
                 + "\ngroup braked clear\ngroup braked intersect frozen singlesfree")
        self._rig_defined = bool(rigid)
        self._braked_in_rig = False
        self._setup_due = True

    def front_force_um(self, x_um: np.ndarray):
        """Per-sphere gaps to the lower and upper front and the fronts' force on each sphere (micro units)."""
        f_lo, f_hi = self.fronts_um()
        R = self.d["sphere_radius_um"]
        gap_lo = x_um[:, 0] - f_lo - R
        gap_hi = f_hi - x_um[:, 0] - R
        cap, cut = self.d["front_force_cap_gap_um"], self.scene.params["model"]["front_cutoff_um"]
        k = self.d["wall_prefactor_micro"]
        force = sum(np.where(g < cut, k / np.maximum(g, cap) ** 2, 0.0) for g in (gap_lo, gap_hi))
        return gap_lo, gap_hi, force

    def engulf(self, x_um: np.ndarray) -> np.ndarray:
        """Capture the free bodies the fronts engulf (:meth:`captured`, then frozen); returns their indices."""
        bodies = self.captured(x_um)
        self._freeze(bodies)
        return bodies

    def captured(self, x_um: np.ndarray) -> np.ndarray:
        """The free bodies the fronts engulf at positions ``x_um`` (``[model] engulfment``), not yet frozen.

        ``"sphere"``: a body with any sphere closer than δ to a front. ``"body"``: a body on which the fronts'
        total force Σ|A|R/(6h²) exceeds N·γ·v_c, or with a sphere inside the force cap (h < δ/20).
        """
        gap_lo, gap_hi, force = self.front_force_um(x_um)
        delta = self.d["delta_um"]
        free_atom = ~self.frozen[self.body_of_atom]
        gap = np.minimum(gap_lo, gap_hi)
        if self.scene.params["model"]["engulfment"] == "sphere":
            hit = free_atom & (gap < delta)
        else:
            cap = self.d["front_force_cap_gap_um"]
            body_force = np.bincount(self.body_of_atom, weights=np.where(free_atom, force, 0.0),
                                     minlength=self.n_bodies)
            limit = self.drag_ratio * self.d["gamma_micro"] * self.d["critical_velocity_micro"]
            hit = free_atom & ((body_force > limit)[self.body_of_atom] | (gap < cap))
        return np.unique(self.body_of_atom[hit])

    def freeze(self, bodies: np.ndarray) -> None:
        """Hold ``bodies`` where they are (group ``frozen``: off the fronts, drag and walls; stopped by ``fix brake``
        or, when the rigid fix carries the drag, by a zeroed velocity and that fix redefined without them)."""
        self._freeze(np.asarray(bodies, dtype=np.int64))

    def free_fraction(self, x_um: np.ndarray) -> float:
        """φ_free now (:func:`sim.free_fraction_between_fronts`) from sphere positions ``x_um`` (N, 3)."""
        centres, _ = body_poses(x_um, self.starts, self.counts, self.offsets)
        f_lo, f_hi = self.fronts_um()
        return free_fraction_between_fronts(centres[:, 0], self.volumes_um3, self.frozen, front_lo_um=f_lo,
                                            front_hi_um=f_hi, cross_section_um2=self.cross_section_um2)

    def frame_table(self, x_um: np.ndarray, *, engulfed_time_s: np.ndarray) -> ParticleTable:
        centres, rot = body_poses(x_um, self.starts, self.counts, self.offsets)
        if self.period_um is not None:  # body centres back into the box across the periodic axes
            lo = np.array(self.info["box_um"][0::2])
            fin = np.isfinite(self.period_um)
            centres[:, fin] = lo[fin] + np.mod(centres[:, fin] - lo[fin], self.period_um[fin])
        q = matrix_to_quaternion(rot)
        f_lo, f_hi = self.fronts_um()
        t = self.time_s()
        meta = {"time_s": t, "front_lo_um": f_lo, "front_hi_um": f_hi, "wavelength_um": self.info["wavelength_um"],
                "wall_axis": "x", "box_um": self.info["box_um"], "n_initial": self.n_bodies, "step": self.step,
                "engulfed_fraction": float(self.frozen.mean()),
                "periodic_axes": ["y", "z"] if self.period_um is not None else []}
        return ParticleTable({
            "id": np.arange(self.n_bodies), "shape": self.shape, "x": centres[:, 0], "y": centres[:, 1],
            "z": centres[:, 2], "radius": self.radius, "thickness": self.thickness,
            "nx": rot[:, 0, 2], "ny": rot[:, 1, 2], "nz": rot[:, 2, 2],
            "qw": q[:, 0], "qx": q[:, 1], "qy": q[:, 2], "qz": q[:, 3],
            "engulfed": self.frozen.astype(np.int8), "time": np.full(self.n_bodies, t),
            "engulfed_time_s": engulfed_time_s}, meta=meta)

    def write_restart(self, name: str) -> None:
        """Write a restart file ``name`` (relative to the run directory)."""
        self.cmd(f"write_restart {self.files(name)}")
        aux = self.run_dir / (name + ".rigid")  # fix rigid's infile copy: the next restore writes its own
        if self.rank == 0 and aux.exists():
            aux.unlink()

    def sync(self) -> None:
        """Wait until every rank has reached this call (a collective gather of one integer per atom)."""
        self.lmp.gather_atoms("mask", 0, 1)

    def close(self) -> None:
        try:
            self.lmp.close()
        except Exception:  # noqa: BLE001 - closing a failed instance must not hide the first error
            pass
        self.files.close()
