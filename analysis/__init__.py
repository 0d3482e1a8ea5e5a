"""analysis — the shared vocabulary and measurements of tomocompare.

The particle table, the calibrated volume, geometry helpers and (in later
modules) density profiles, orientation statistics and percolation. Imports
nothing from ``sim`` or ``tomocompare``.
"""

from ._errors import CalibrationError, InputError
from ._convex import overlaps, pair_overlaps
from ._files import atomic_path
from ._geometry import (matrix_to_quaternion, normal_to_quaternion, quaternion_to_matrix, quaternion_to_normal,
                        random_quaternions, random_unit_vectors)
from ._packing import random_packing
from ._progress import progress
from ._table import OPTIONAL_COLUMNS, REQUIRED_COLUMNS, SHAPES, ParticleTable, read_particles, write_particles
from ._volume import Volume, validate_voxel_size

__all__ = [
    "CalibrationError", "InputError", "atomic_path", "progress",
    "ParticleTable", "read_particles", "write_particles", "SHAPES", "REQUIRED_COLUMNS", "OPTIONAL_COLUMNS",
    "Volume", "validate_voxel_size",
    "quaternion_to_matrix", "matrix_to_quaternion", "normal_to_quaternion", "quaternion_to_normal",
    "random_quaternions", "random_unit_vectors",
    "random_packing", "overlaps", "pair_overlaps",
]
