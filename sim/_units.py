"""The ONE place that converts between SI/µm-s interfaces and LAMMPS ``units micro``.

LAMMPS ``micro``: length µm, mass pg, time µs, energy pg·µm²/µs² = 1e-15 J,
force pg·µm/µs² = 1 nN, velocity µm/µs, dynamic viscosity pg/(µm·µs) = 1 mPa·s,
temperature K, mass density pg/µm³ = 1 g/cm³, Boltzmann constant 1.380649e-8.
Public interfaces of :mod:`sim` use µm, s, J, Pa·s, kg/m³; nothing outside this
module knows LAMMPS units.
"""

from __future__ import annotations

import math

__all__ = ["UNIT_STYLE", "to_lammps", "from_lammps", "KB_MICRO", "critical_distance_um",
           "stokes_drag_kg_s", "sphere_mass_kg"]

UNIT_STYLE = "micro"

#: How many LAMMPS micro units one public unit is.
_FACTORS = {
    "length_um": 1.0,            # µm → µm
    "time_s": 1e6,               # s → µs
    "velocity_um_s": 1e-6,       # µm/s → µm/µs
    "mass_kg": 1e15,             # kg → pg
    "energy_J": 1e15,            # J → 1e-15 J
    "force_N": 1e9,              # N → nN
    "viscosity_Pa_s": 1e3,       # Pa·s → mPa·s
    "drag_kg_s": 1e15 / 1e6,     # kg/s → pg/µs
    "stiffness_N_m": 1e9 / 1e6,  # N/m → nN/µm
    "density_g_cm3": 1.0,        # g/cm³ → pg/µm³
    "temperature_K": 1.0,
}

KB_SI = 1.380649e-23  # J/K
KB_MICRO = KB_SI * _FACTORS["energy_J"]


def to_lammps(value, quantity: str):
    """``value`` in the public unit named by ``quantity`` (e.g. ``"time_s"``) → LAMMPS micro units."""
    try:
        return value * _FACTORS[quantity]
    except KeyError:
        raise ValueError(f"unknown quantity {quantity!r}; known: {sorted(_FACTORS)}") from None


def from_lammps(value, quantity: str):
    """LAMMPS micro units → the public unit named by ``quantity``."""
    try:
        return value / _FACTORS[quantity]
    except KeyError:
        raise ValueError(f"unknown quantity {quantity!r}; known: {sorted(_FACTORS)}") from None


def critical_distance_um(v_c_um_s: float, *, hamaker_J: float = -3e-21, viscosity_Pa_s: float = 1.8e-3) -> float:
    """Critical front–particle gap δ (µm) below which a sphere is engulfed.

    From the force balance of the study's eq. 3: the front's repulsion
    −∂W/∂h = |A|R/(6h²) equals Stokes drag 6πηR v_c at h = δ, so
    δ = √(|A| / (36 π η v_c)), independent of R.

    Parameters
    ----------
    v_c_um_s : float
        Critical front velocity, µm/s (35 µm/s for BN in the study → δ ≈ 20.5 nm).
    hamaker_J : float
        Particle/water/ice Hamaker constant A, J (negative = repulsive).
    viscosity_Pa_s : float
        Solvent viscosity η, Pa·s.
    """
    if not v_c_um_s > 0:
        raise ValueError(f"critical velocity must be > 0 µm/s, got {v_c_um_s!r}")
    if not viscosity_Pa_s > 0:
        raise ValueError(f"viscosity must be > 0 Pa·s, got {viscosity_Pa_s!r}")
    delta_m = math.sqrt(abs(hamaker_J) / (36.0 * math.pi * viscosity_Pa_s * v_c_um_s * 1e-6))
    return delta_m * 1e6


def stokes_drag_kg_s(radius_um: float, viscosity_Pa_s: float) -> float:
    """Stokes drag coefficient 6πηR of a sphere, kg/s."""
    return 6.0 * math.pi * viscosity_Pa_s * radius_um * 1e-6


def sphere_mass_kg(diameter_um: float, density_g_cm3: float) -> float:
    """Mass of a sphere of ``diameter_um`` and density ``density_g_cm3``, kg."""
    return density_g_cm3 * 1e3 * math.pi / 6.0 * (diameter_um * 1e-6) ** 3
