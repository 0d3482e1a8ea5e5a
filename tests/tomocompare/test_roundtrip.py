"""tomocompare._roundtrip: matching a segmented table to the true one (cubes up to their symmetry)."""

import numpy as np
import pytest

from analysis import ParticleTable
from tomocompare._roundtrip import _cube_angle_deg, match_tables


def _rot_z(deg):
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize("deg, expected", [(0.0, 0.0), (30.0, 30.0), (90.0, 0.0), (120.0, 30.0), (-10.0, 10.0)])
def test_cube_misorientation_is_the_rotation_up_to_the_cubes_symmetry(deg, expected):
    # a rotation by deg about a body axis: the other two axes turn by deg, modulo the 90° symmetry
    assert _cube_angle_deg(np.eye(3), _rot_z(deg)) == pytest.approx(expected, abs=1e-6)


def _cubes(deg):
    a = np.radians(deg) / 2
    return ParticleTable({"shape": "cube", "x": [2.0, 6.0], "y": [2.0, 2.0], "z": [2.0, 2.0], "radius": [1.0, 1.0],
                          "nx": [0.0, 0.0], "ny": [0.0, 0.0], "nz": [1.0, 1.0], "qw": [1.0, np.cos(a)],
                          "qx": [0.0, 0.0], "qy": [0.0, 0.0], "qz": [0.0, np.sin(a)]})


def test_cubes_turned_by_90_degrees_match_and_by_45_do_not():
    true = _cubes(0.0)
    m = match_tables(true, _cubes(90.0))
    assert m["recall"] == 1.0 and m["normal_err_median_deg"] == pytest.approx(0.0, abs=1e-6)
    m = match_tables(true, _cubes(45.0))
    assert m["n_matched"] == 1  # the first cube is the same; the second is 45° off (> 10°)
