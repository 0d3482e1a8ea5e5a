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
from ._packing import deposited_packing, random_packing
from ._lamellar import lamellar_packing
from ._progress import progress, progress_enabled
from ._table import COLUMN_UNITS, OPTIONAL_COLUMNS, REQUIRED_COLUMNS, SHAPES, ParticleTable, read_particles, write_particles
from ._volume import Volume, validate_voxel_size
from ._numba import njit
from ._density import (AXES, MAX_BINS, axis_extent, axis_index, rebin_profile, slab_volumes, solid_mask,
                       table_density_profile, volume_layer_profile)
from ._orientation import (FWHM_GAUSSIAN, axial_mean_deg, binned_orientation, fold_angle_deg, fwhm_deg,
                           fwhm_from_histogram, order_parameter, percolation_threshold_estimate, section_angle_deg, tilt_deg)
from ._percolation import (CONNECTIVITY, DEFAULT_CONTACT_TOLERANCE_UM, contact_pairs, network_summary,
                           table_networks, volume_networks)
from ._structure import (ENGULFED_THRESHOLD, SANDWICH_RATIO, classify_structure, engulfed_fraction,
                         inner_border_ratio, wall_structure)
from ._structure_tensor import structure_tensor_normals, structure_tensor_orientation
from ._walls import (axial_angle_deg, box_slab_volumes, detect_wall_normal, frame_angles, parse_wall_normal,
                     pooled_wall_profile, projected_profile, reduced_wall_profiles, wall_frame, wall_spacing)
from ._threshold import (DEFAULT_METHOD as DEFAULT_THRESHOLD_METHOD, IMAGEJ_METHODS,
                         SAMPLE_METHOD as SAMPLE_THRESHOLD_METHOD, THRESHOLD_METHODS, StackHistogram, default_threshold,
                         parse_threshold, stack_histogram, threshold_level, threshold_value)
from ._wall import estimate_wavelength, find_walls, wall_limits

__all__ = [
    "CalibrationError", "InputError", "atomic_path", "output_set", "check_output", "current_path", "Output",
    "split_dataset_path", "MARKER",
    "progress", "progress_enabled",
    "ParticleTable", "read_particles", "write_particles", "SHAPES", "REQUIRED_COLUMNS", "OPTIONAL_COLUMNS", "COLUMN_UNITS",
    "Volume", "validate_voxel_size",
    "quaternion_to_matrix", "matrix_to_quaternion", "normal_to_quaternion", "quaternion_to_normal",
    "random_quaternions", "random_unit_vectors",
    "random_packing", "deposited_packing", "lamellar_packing", "overlaps", "pair_overlaps",
    "njit", "AXES", "MAX_BINS", "axis_extent", "axis_index", "slab_volumes", "table_density_profile",
    "volume_layer_profile", "rebin_profile",
    "solid_mask", "FWHM_GAUSSIAN", "tilt_deg", "section_angle_deg", "fold_angle_deg", "axial_mean_deg", "fwhm_deg",
    "fwhm_from_histogram", "order_parameter", "percolation_threshold_estimate", "binned_orientation",
    "CONNECTIVITY", "DEFAULT_CONTACT_TOLERANCE_UM", "contact_pairs", "table_networks", "volume_networks",
    "network_summary",
    "ENGULFED_THRESHOLD", "SANDWICH_RATIO", "classify_structure", "engulfed_fraction", "inner_border_ratio", "wall_structure",
    "structure_tensor_normals", "structure_tensor_orientation", "estimate_wavelength", "wall_limits",
    "find_walls", "parse_wall_normal", "wall_frame", "frame_angles", "detect_wall_normal", "projected_profile",
    "reduced_wall_profiles", "pooled_wall_profile", "wall_spacing", "axial_angle_deg", "box_slab_volumes",
    "IMAGEJ_METHODS", "THRESHOLD_METHODS", "StackHistogram", "stack_histogram", "threshold_level", "threshold_value",
    "parse_threshold", "default_threshold", "DEFAULT_THRESHOLD_METHOD", "SAMPLE_THRESHOLD_METHOD",
]
