"""sim — the LAMMPS side: scenes, rigid bodies, runs and trajectories. Depends on :mod:`analysis` only."""
