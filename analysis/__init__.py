"""analysis — the shared vocabulary and measurements of tomocompare.

The particle table, the calibrated volume, geometry helpers and (in later
modules) density profiles, orientation statistics and percolation. Imports
nothing from ``sim`` or ``tomocompare``.
"""

from ._errors import CalibrationError, InputError
from ._convex import overlaps, pair_overlaps
from ._files import MARKER, Output, atomic_path, check_output, current_path, output_set, split_dataset_path
from ._geometry import (matrix_to_quaternion, normal_to_quaternion, quaternion_to_matrix, quaternion_to_normal,
                        random_quaternions, random_unit_vectors)
from ._packing import random_packing
from ._progress import progress, progress_enabled
from ._table import OPTIONAL_COLUMNS, REQUIRED_COLUMNS, SHAPES, ParticleTable, read_particles, write_particles
from ._volume import Volume, validate_voxel_size
from ._density import (AXES, MAX_BINS, axis_index, rebin_profile, slab_volumes, solid_mask, table_density_profile,
                       volume_layer_profile)
from ._orientation import (FWHM_GAUSSIAN, binned_orientation, fold_angle_deg, fwhm_deg, fwhm_from_histogram,
                           order_parameter, percolation_threshold_estimate, section_angle_deg, tilt_deg)
from ._percolation import (CONNECTIVITY, DEFAULT_CONTACT_TOLERANCE_UM, contact_pairs, table_networks,
                           volume_networks)
from ._structure import (ENGULFED_THRESHOLD, SANDWICH_RATIO, classify_structure, engulfed_fraction,
                         inner_border_ratio, wall_structure)
from ._structure_tensor import structure_tensor_normals, structure_tensor_orientation
from ._wall import estimate_wavelength, wall_limits

__all__ = [
    "CalibrationError", "InputError", "atomic_path", "output_set", "check_output", "current_path", "Output",
    "split_dataset_path", "MARKER",
    "progress", "progress_enabled",
    "ParticleTable", "read_particles", "write_particles", "SHAPES", "REQUIRED_COLUMNS", "OPTIONAL_COLUMNS",
    "Volume", "validate_voxel_size",
    "quaternion_to_matrix", "matrix_to_quaternion", "normal_to_quaternion", "quaternion_to_normal",
    "random_quaternions", "random_unit_vectors",
    "random_packing", "overlaps", "pair_overlaps",
    "AXES", "MAX_BINS", "axis_index", "slab_volumes", "table_density_profile", "volume_layer_profile", "rebin_profile",
    "solid_mask", "FWHM_GAUSSIAN", "tilt_deg", "section_angle_deg", "fold_angle_deg", "fwhm_deg",
    "fwhm_from_histogram", "order_parameter", "percolation_threshold_estimate", "binned_orientation",
    "CONNECTIVITY", "DEFAULT_CONTACT_TOLERANCE_UM", "contact_pairs", "table_networks", "volume_networks",
    "ENGULFED_THRESHOLD", "SANDWICH_RATIO", "classify_structure", "engulfed_fraction", "inner_border_ratio", "wall_structure",
    "structure_tensor_normals", "structure_tensor_orientation", "estimate_wavelength", "wall_limits",
]
