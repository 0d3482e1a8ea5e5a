"""Where the force that captures a body comes from: one row per engulfed body, ``captures.csv``.

At the check step where a body is engulfed the run records, along the capturing front's push (towards the
bulk), the forces on the body as the model computes them (µm, s, N):

* ``front_force_N`` Σ|A|R/(6h²) over its spheres and ``limit_N`` = N·γ·v_c (the body rule's threshold; with
  ``[model] drag = "stokes"`` N·γ is the body's Stokes drag throughout, :mod:`sim._drag`);
* ``own_drag_N`` = N·γ·u, u the body's velocity towards the bulk (a body pushed alone at the front's speed
  has u = v and front force N·γ·v < limit below v_c);
* ``contact_load_N``: the ε(σ/r)¹² forces of the other bodies' spheres pushing it towards the front (a
  body pushing a column of others carries their drag: capture once Σ drag > N γ v_c);
* ``residual_N`` = front − own drag − contact: what else balances the front force at that instant (thermal
  kicks and inertia; the side walls act along y and z only);
* ``tilt_deg`` (body normal against the front normal), ``n_front_spheres`` (within the front cutoff),
  ``capped`` (a sphere inside the force cap).

``cause`` summarises the row: ``contact`` when the contact load is at least half of the force the body
could not bear alone (limit − N·γ·v), ``cap`` when a sphere was inside the force cap, else ``own_motion``
(the body itself moved into the front faster than the front pushes it: a collision or, with thermal noise
on, a kick).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from . import _units as U
from ._bodies import body_poses, minimum_image

__all__ = ["capture_rows", "append_captures", "truncate_captures", "COLUMNS"]

COLUMNS = ("body", "step", "time_s", "front", "n_spheres", "front_force_N", "limit_N", "drag_at_front_speed_N",
           "own_drag_N", "contact_load_N", "residual_N", "tilt_deg", "n_front_spheres", "capped", "cause")


def _pair_forces_on(model, x_um: np.ndarray, atoms: np.ndarray, period) -> np.ndarray:
    """ε(σ/r)¹² force (micro units) on each of one body's spheres ``atoms`` from the spheres of other bodies
    within the pair cutoff (minimum image across the periods ``period``), shape (len(atoms), 3)."""
    m = model.scene.params["model"]
    sigma, rc, eps = model.d["sigma_um"], m["pair_cutoff_um"], model.d["epsilon_micro"]
    own = x_um[atoms]
    centre = own.mean(axis=0)
    reach = float(np.sqrt(((own - centre) ** 2).sum(axis=1).max())) + rc
    others = np.nonzero(model.body_of_atom != model.body_of_atom[atoms[0]])[0]
    to_centre = minimum_image(x_um[others] - centre, period)
    near = others[(to_centre ** 2).sum(axis=1) <= reach ** 2]  # every sphere within rc of one of ``atoms``
    d = minimum_image(own[:, None, :] - x_um[near][None, :, :], period)
    r = np.sqrt((d ** 2).sum(axis=2))
    with np.errstate(divide="ignore"):
        f_over_r = np.where(r <= rc, 12 * eps * sigma**12 / r**14, 0.0)
    return (f_over_r[:, :, None] * d).sum(axis=1)


def capture_rows(model, x_um: np.ndarray, v_um_us: np.ndarray, bodies: np.ndarray) -> list:
    """One row (dict, public units) per newly engulfed body of ``bodies``."""
    d = model.d
    bodies = np.asarray(bodies, dtype=np.int64)
    gap_lo, gap_hi, force = model.front_force_um(x_um)
    cap, cut = d["front_force_cap_gap_um"], model.scene.params["model"]["front_cutoff_um"]
    k = d["wall_prefactor_micro"]
    f_lo = np.where(gap_lo < cut, k / np.maximum(gap_lo, cap) ** 2, 0.0)
    f_hi = np.where(gap_hi < cut, k / np.maximum(gap_hi, cap) ** 2, 0.0)
    gamma, v_c, v = d["gamma_micro"], d["critical_velocity_micro"], d["speed_micro"]
    to_n = 1.0 / U.to_lammps(1.0, "force_N")
    rows = []
    period = model.period_now_um()
    atoms_of = [np.arange(model.starts[b], model.starts[b] + model.counts[b]) for b in bodies]
    counts = model.counts[bodies]
    _, rot = body_poses(x_um[np.concatenate(atoms_of)], np.r_[0, np.cumsum(counts)[:-1]], counts,
                        model.offsets[np.concatenate(atoms_of)])
    for b, atoms, normal in zip(bodies, atoms_of, rot[:, :, 2]):
        lo_force, hi_force = f_lo[atoms].sum(), f_hi[atoms].sum()
        sign = 1.0 if lo_force >= hi_force else -1.0  # the capturing front pushes along sign·x
        n = len(atoms)
        drag = float(model.drag_ratio[b]) * gamma  # the body's drag (N·γ free draining; sim._drag)
        u = sign * float(v_um_us[atoms, 0].mean())
        contact = -sign * float(_pair_forces_on(model, x_um, atoms, period)[:, 0].sum())  # towards the front
        front = float(max(lo_force, hi_force))
        limit = drag * v_c
        gaps = gap_lo[atoms] if sign > 0 else gap_hi[atoms]
        capped = bool((np.minimum(gap_lo[atoms], gap_hi[atoms]) < cap).any())
        alone = drag * v
        cause = ("contact" if contact >= 0.5 * max(limit - alone, 0.0) and contact > 0 else
                 "cap" if capped else "own_motion")
        tilt = float(np.degrees(np.arccos(min(1.0, abs(normal[0])))))
        rows.append({"body": int(b), "step": int(model.step), "time_s": model.time_s(), "front": "lo" if sign > 0 else "hi",
                     "n_spheres": n, "front_force_N": front * to_n, "limit_N": limit * to_n,
                     "drag_at_front_speed_N": alone * to_n, "own_drag_N": drag * u * to_n,
                     "contact_load_N": contact * to_n, "residual_N": (front - drag * u - contact) * to_n,
                     "tilt_deg": tilt, "n_front_spheres": int((gaps < cut).sum()), "capped": int(capped),
                     "cause": cause})
    return rows


def append_captures(path: Path, rows: list) -> None:
    """Append rows to ``captures.csv`` (header written with the first rows)."""
    if not rows:
        return
    new = not Path(path).exists()
    with open(path, "a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        if new:
            w.writeheader()
        for r in rows:
            w.writerow({c: (f"{r[c]:.6g}" if isinstance(r[c], float) else r[c]) for c in COLUMNS})


def truncate_captures(path: Path, max_step: int) -> None:
    """Keep the rows up to ``max_step`` (a resumed run redoes the steps after its checkpoint)."""
    path = Path(path)
    if not path.exists():
        return
    with open(path, newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if int(r["step"]) <= max_step]
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
