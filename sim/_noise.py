"""Whether a run has thermal noise, and the capture barrier in kT that the noise would have to cross.

``[model] thermal_noise`` (default ``"off"``) and T > 0 decide it (:func:`thermal_noise_on`); the smallest body's
barrier (:func:`capture_barrier_kT`) is recorded in run.json. Used by :mod:`sim._prepare` (run.json) and
:class:`sim._model.Model` (which drag fixes carry noise).
"""

from __future__ import annotations

import math

import numpy as np

from . import _units as U
from ._drag import drag_ratios

__all__ = ["capture_barrier_kT", "thermal_noise_on"]


def capture_barrier_kT(scene, n_spheres: int, drag_ratio: float | None = None) -> float:
    """Energy barrier, in kT, that thermal motion must cross to push a body pushed by a front at speed v
    into capture (``[model] engulfment = "body"``), for a body of ``n_spheres`` spheres facing the front.

    In the front's frame the body sits in U(h) = n_c k/h + F_d h (n_c spheres at gap h feel k/h² each,
    F_d = N γ v its drag), minimum at h* = √(n_c k/F_d); it is captured at h_c, where the front force
    reaches N γ v_c: h_c = δ √(n_c/N). ΔU = U(h_c) − U(h*) = N γ v_c h_c (1 − √(v/v_c))². n_c = N for a
    sphere or a flat platelet, one face (``cube_spheres``²) for a cube. Zero at and above v_c. With a drag
    other than free draining, N·γ is the body's drag ``drag_ratio``·γ (:func:`sim._drag.drag_ratios`).
    """
    m = scene.params["model"]
    if m["temperature_K"] == 0:
        return float("inf")
    v, v_c = scene.front_speed_um_s, m["critical_velocity_um_s"]
    if v >= v_c:
        return 0.0
    gamma = U.stokes_drag_kg_s(m["sphere_diameter_um"] / 2, m["viscosity_Pa_s"])
    delta_m = U.critical_distance_um(v_c, hamaker_J=m["hamaker_front_J"], viscosity_Pa_s=m["viscosity_Pa_s"]) * 1e-6
    n = float(n_spheres)
    n_c = float(scene.params["particles"]["cube_spheres"]) ** 2 if scene.shape == "cube" and n > 1 else n
    r = n if drag_ratio is None else float(drag_ratio)
    barrier_J = r * gamma * v_c * 1e-6 * delta_m * math.sqrt(n_c / r) * (1 - math.sqrt(v / v_c)) ** 2
    return barrier_J / (U.KB_SI * m["temperature_K"])


def thermal_noise_on(scene, counts) -> tuple[bool, float]:
    """Whether the run applies Langevin noise (``[model] thermal_noise``, and T > 0), and the smallest body's
    capture barrier in kT (:func:`capture_barrier_kT`, recorded in run.json).

    The default is ``"off"``: the capture rule is the study's deterministic force balance (eq. 3) with the
    measured critical velocity of the real particles, v_c, which already holds every effect of the real
    system. With noise, thermal kicks carry bodies over the model's own capture barrier (a few kT for the
    smallest platelets, because eq. 3 puts F_max·δ ≈ 3 kT on each 1 µm sphere) and lower the model's critical
    velocity below the measured v_c: measured, the ``small`` preset at 25 µm/s is engulfed with noise and
    compacts without it; an isolated flat platelet at 0.8 v_c is captured with noise and pushed without it
    (tests/sim/test_physics.py). ``"on"`` is the study's Langevin thermostat taken literally.
    """
    m = scene.params["model"]
    n_min = int(np.min(counts)) if len(counts) else 1
    ratio = drag_ratios(m["drag"], [scene.shape if n_min > 1 else "sphere"], [n_min], m["sphere_diameter_um"])[0]
    return (m["temperature_K"] > 0 and m.get("thermal_noise", "off") == "on",
            capture_barrier_kT(scene, n_min, ratio))
