"""Preparing a run directory in one process: the model's derived constants in LAMMPS units, the measured
stability limits, the placement of the bodies and the files LAMMPS reads (``initial.data``, the pair and
front tables), ``scene.toml``, ``bodies.npz`` and ``run.json`` (the model itself: :mod:`sim._run`)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from analysis import InputError, atomic_path, write_particles

from . import _units as U
from ._bodies import body_offsets_um, min_interbody_distance_um, place_bodies, sphere_positions_um
from ._drag import drag_summary
from ._lammps import lammps_version
from ._noise import thermal_noise_on
from .scene import Scene, scene_to_toml

__all__ = ["prepare_run", "derived", "compression_timestep", "OVERLAP_FAIL_SIGMA", "OVERLAP_TOLERANCE_SIGMA"]

#: Blow-up guards: overlap (centre distance of spheres of different bodies, in σ); the displacement guard is
#: :data:`sim._model.MAX_DISPLACEMENT_PER_CHUNK_SIGMA`.
OVERLAP_FAIL_SIGMA = 0.5
OVERLAP_TOLERANCE_SIGMA = 0.7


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
                  "force capped below delta/2); harmonic side walls or periodic y/z (run.json lateral_boundaries); solvent drag (run.json drag: per-sphere Stokes, "
                  "free draining, or each body's Stokes resistance) + Langevin noise at T (run.json thermal_noise); mass scaling; engulfment between chunks (rule: run.json engulfment); stop at "
                  "jamming (jam_definition)"),
        "engulfment": scene.params["model"]["engulfment"],
        "thermal_noise": noise,
        "drag": drag_summary(scene.params["model"]["drag"], sigma, table["shape"], counts),
        "lateral_boundaries": scene.params["model"]["lateral_boundaries"],
        "jam_rule": scene.params["stop"]["jam_rule"],
        "capture_barrier_kT_min": barrier_kT,
        "jam_definition": ("phi_free = volume of free bodies with centre between the fronts / (front gap x "
                           "cross-section); needs max phi_free > (1 + jam_tolerance) x phi_free[0], reached >= one "
                           "window after frame 0 (jam_rule 'sustained': and above (1 + jam_tolerance) x phi_free[0] "
                           "over the window ending there); jam frame = first frame of its maximum, confirmed once it "
                           "stayed below "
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
