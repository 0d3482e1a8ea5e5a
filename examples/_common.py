"""Helpers shared by the example scripts (argument parsing, a reduced copy of a study preset)."""

from __future__ import annotations

import argparse
from pathlib import Path


def parser(doc: str, default_out: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=doc.strip().splitlines()[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=doc)
    p.add_argument("-o", "--output", type=Path, default=Path(default_out), help=f"output folder (default {default_out})")
    p.add_argument("--np", dest="n_procs", type=int, default=1, help="MPI ranks per LAMMPS run")
    p.add_argument("--paper", action="store_true", help="the study's size instead of the reduced one (hours)")
    return p


def reduced(scene, *, box_um=(24.0, 30.0, 24.0), **particles):
    """A smaller box (same volume fraction, speed and model) so that the example runs in minutes."""
    changes = {"box": {"size_um": list(box_um)}}
    if particles:
        changes["particles"] = particles
    return scene.replace(name=f"{scene.name}-reduced", **changes)
