"""The solvent drag of a rigid body: free draining (the study's per-sphere Langevin drag) or Stokes.

``[model] drag`` chooses it (docs/model.md, "Drag"):

* ``"free_draining"`` (default): every sphere feels γ = 6πη(σ/2), so a body of N spheres has translational
  drag N·γ and rotational drag γ·Σr⊥². A platelet of R = 4 µm (49 spheres) drags 8.6 times more than the
  solid disk it stands for, because the spheres do not shield each other.
* ``"stokes"``: the body's drag is that of the solid it stands for in Stokes flow, applied to the body as a
  whole (``fix rigid ... langevin ... infile``: the body's mass is set to γ_t·τ and its moments of inertia
  to γ_r·τ, so that the Langevin drag −M·v/τ and −I·ω/τ is the Stokes resistance; τ is the free-draining
  momentum relaxation time m·mass_scale/γ, so the time step keeps its measured stability).

  - platelet of N spheres: a thin disk of radius R_s = σ(√(N/π) + ½) (the disk whose face holds the N
    lattice sites, plus the spheres' half-thickness rim). Translation: the orientation average of the
    broadside 16ηR and edgewise 32ηR/3 resistances, 12ηR (Lamb; Happel & Brenner); rotation: 32ηR³/3
    about every axis (exact for a thin disk, about a diameter and about its normal alike).
  - cube of k³ spheres (edge L = kσ): the sphere of the cube's hydrodynamic radius R_h ≈ 0.6607 L (the
    cube's electrostatic capacitance, which Hubbard & Douglas 1993 showed equals R_h within about 1 %):
    6πηR_h for translation, 8πηR_h³ for rotation (an approximation: the cube's rotational resistance is
    taken as that sphere's).
  - single spheres keep 6πη(σ/2).

  Not modelled: the disk's translational anisotropy (broadside resistance 1.5 × edgewise) — one scalar mass
  cannot carry it; ``drag_summary`` reports both extremes.

The capture limit of the body rule is the body's own drag at v_c (γ_t·v_c), so an isolated body is still
engulfed exactly at the measured critical velocity under either drag.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["DRAG_MODELS", "CUBE_HYDRODYNAMIC_RADIUS_PER_EDGE", "stokes_resistances", "drag_ratios",
           "lammps_limit_expression", "rigid_infile_text", "drag_summary"]

DRAG_MODELS = ("free_draining", "stokes")

#: Hydrodynamic radius of a cube per edge length: its electrostatic capacitance 0.66068 L (Hubbard & Douglas,
#: Phys. Rev. E 47, R2983, 1993: R_h ≈ C within about 1 %).
CUBE_HYDRODYNAMIC_RADIUS_PER_EDGE = 0.66068


def stokes_resistances(shape: str, n_spheres: int, sigma_um: float) -> tuple[float, float]:
    """Stokes translational and rotational resistances of a body, in units of the sphere's 6πη(σ/2).

    Parameters
    ----------
    shape : {"platelet", "cube", "sphere"}
    n_spheres : int
        Spheres in the body (a platelet's lattice sites; a cube's k³).
    sigma_um : float
        Sphere diameter σ, µm.

    Returns
    -------
    (translation, rotation_um2) : tuple of float
        γ_t / (6πησ/2) (dimensionless) and γ_r / (6πησ/2) (µm²); free draining they would be N and Σr⊥².
    """
    sphere = 3.0 * math.pi * sigma_um  # 6πη(σ/2) / η, µm
    n = int(n_spheres)
    if shape == "sphere" or n == 1:
        return 1.0, 0.0  # a point sphere: no rotational drag of its own (single spheres are not rigid bodies)
    if shape == "platelet":
        r = sigma_um * (math.sqrt(n / math.pi) + 0.5)
        return 12.0 * r / sphere, (32.0 / 3.0) * r**3 / sphere
    if shape == "cube":
        edge = round(n ** (1.0 / 3.0)) * sigma_um
        r = CUBE_HYDRODYNAMIC_RADIUS_PER_EDGE * edge
        return 6.0 * math.pi * r / sphere, 8.0 * math.pi * r**3 / sphere
    raise ValueError(f"unknown shape {shape!r}")


def drag_ratios(drag: str, shapes, counts, sigma_um: float) -> np.ndarray:
    """Each body's translational drag in units of one sphere's γ (N free draining; Stokes otherwise)."""
    counts = np.asarray(counts, dtype=np.int64)
    if drag == "free_draining":
        return counts.astype(float)
    return np.array([stokes_resistances(str(s), int(n), sigma_um)[0] for s, n in zip(shapes, counts)])


def lammps_limit_expression(drag: str, shapes, sigma_um: float, count_ref: str) -> str:
    """A LAMMPS vector-variable expression of every body's capture limit in units of γ·v_c, as a function
    of its sphere count (``count_ref``, e.g. ``c_nspheres``). Free draining that is N itself. Stokes: the
    platelet or cube formula of :func:`stokes_resistances`; with both shapes present, the smaller of the two
    (a necessary condition only: Python applies each body's exact limit)."""
    if drag == "free_draining":
        return count_ref
    sphere = 3.0 * math.pi * sigma_um
    terms = []
    present = {str(s) for s in shapes}
    if "platelet" in present:
        terms.append(f"12*{sigma_um!r}*(sqrt({count_ref}/PI)+0.5)/{sphere!r}")
    if "cube" in present:
        r_per_n = CUBE_HYDRODYNAMIC_RADIUS_PER_EDGE * sigma_um
        terms.append(f"6*PI*{r_per_n!r}*{count_ref}^(1/3)/{sphere!r}")
    if not terms:
        return count_ref
    def smaller(a, b):  # element by element (LAMMPS's min() reduces a vector to a scalar)
        return f"ternary({a}<{b},{a},{b})"

    expr = terms[0] if len(terms) == 1 else smaller(terms[0], terms[1])
    return smaller(count_ref, expr)  # never above N: a single sphere's limit is 1


def rigid_infile_text(body_ids, shapes, counts, x_um, v_um_us, starts, sigma_um: float, mass_per_drag: float,
                      *, period_um=None, box_lo_um=None) -> str:
    """The ``fix rigid ... infile`` text that gives every listed body its Stokes drag (module docstring).

    Parameters
    ----------
    body_ids : array of int
        Bodies (0-based; LAMMPS molecule ID = id + 1) to list: the free multi-sphere bodies.
    shapes, counts, starts : arrays
        Per body: shape, sphere count and first atom index (atoms of a body are contiguous).
    x_um, v_um_us : ndarray, shape (n_atoms, 3)
        Sphere positions and velocities now (micro units), ordered by atom ID.
    sigma_um : float
        Sphere diameter.
    mass_per_drag : float
        τ·γ_sphere = the scaled sphere mass (micro units): mass = γ_t/γ_s × this, inertia = γ_r/γ_s × this.
    period_um, box_lo_um : array of 3, optional
        Periods (``inf`` on an open axis) and the box's lower corner: ``x_um`` is unwrapped, and each centre of
        mass is written wrapped into the box with its image flags.
    """
    lines = ["# tomocompare sim: Stokes drag as rigid-body mass and inertia (sim._drag)", str(len(body_ids))]
    for b in np.asarray(body_ids, dtype=np.int64):
        a0, n = int(starts[b]), int(counts[b])
        xb, vb = x_um[a0:a0 + n], v_um_us[a0:a0 + n]
        t, r = stokes_resistances(str(shapes[b]), n, sigma_um)
        mass, inertia = t * mass_per_drag, r * mass_per_drag
        com, vcm = xb.mean(axis=0), vb.mean(axis=0)
        rel, dv = xb - com, vb - vcm
        geom = np.sum(rel**2) * np.eye(3) - rel.T @ rel  # Σ(|r|² I − r rᵀ): the rigid fit of ω
        omega = np.linalg.lstsq(geom, np.cross(rel, dv).sum(axis=0), rcond=None)[0]
        lmom = inertia * omega  # isotropic inertia tensor: L = I ω
        image = np.zeros(3, dtype=np.int64)
        if period_um is not None:
            fin = np.isfinite(period_um)
            image[fin] = np.floor((com[fin] - box_lo_um[fin]) / period_um[fin]).astype(np.int64)
            com = com - image * np.where(fin, period_um, 0.0)
        vals = [mass, *com, inertia, inertia, inertia, 0.0, 0.0, 0.0, *vcm, *lmom]
        lines.append(f"{int(b) + 1} " + " ".join(f"{float(v):.17g}" for v in vals) + " " + " ".join(map(str, image)))
    return "\n".join(lines) + "\n"


def drag_summary(drag: str, sigma_um: float, shapes, counts) -> dict:
    """For run.json: the drag model and, for the median body, its drag against the free-draining one."""
    counts = np.asarray(counts, dtype=np.int64)
    multi = counts > 1
    if not multi.any():
        return {"drag": drag}
    i = int(np.argsort(counts[multi])[multi.sum() // 2])
    b = np.nonzero(multi)[0][i]
    n, shape = int(counts[b]), str(np.asarray(shapes)[b])
    t, r = stokes_resistances(shape, n, sigma_um)
    out = {"drag": drag, "median_body": {"shape": shape, "n_spheres": n,
                                         "stokes_translation_over_free_draining": t / n}}
    if shape == "platelet":
        out["median_body"]["stokes_radius_um"] = sigma_um * (math.sqrt(n / math.pi) + 0.5)
        out["median_body"]["broadside_over_mean"] = 16.0 / 12.0
        out["median_body"]["edgewise_over_mean"] = (32.0 / 3.0) / 12.0
    return out
