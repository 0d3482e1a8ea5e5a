"""sim — the LAMMPS side: scenes, rigid bodies, runs and trajectories. Depends on :mod:`analysis` only.

>>> import sim
>>> scene = sim.preset("small")
>>> result = sim.run(scene, "run/")                     # doctest: +SKIP
>>> traj = sim.open_trajectory("run/")                  # doctest: +SKIP
>>> traj.frame(-1).meta["front_lo_um"]                  # doctest: +SKIP
"""

from ._jam import JAM_RULES, free_fraction_between_fronts, jam_state
from ._lammps import SimulationError
from ._presets import list_presets, preset
from ._run import RunResult, holds_scene, run
from ._units import critical_distance_um
from .scene import SCHEMA_VERSION, Scene, load_scene
from .trajectory import Trajectory, open_trajectory

__all__ = ["Scene", "load_scene", "SCHEMA_VERSION", "preset", "list_presets", "run", "holds_scene", "RunResult",
           "SimulationError", "open_trajectory", "Trajectory", "critical_distance_um", "jam_state", "JAM_RULES",
           "free_fraction_between_fronts"]
