"""The particle-table contract: validation messages, normalisation, round trips."""

import numpy as np
import pytest

from analysis import InputError, ParticleTable, normal_to_quaternion, quaternion_to_normal, read_particles, \
    write_particles

HEADER = "id,shape,x,y,z,radius,thickness,nx,ny,nz\n"


def _cols(**over):
    cols = dict(id=[1, 2], shape=["platelet", "platelet"], x=[0.0, 10.0], y=[0.0, 0.0], z=[0.0, 0.0],
                radius=[4.0, 3.0], thickness=[1.0, 1.0], nx=[0.0, 3.0], ny=[0.0, 0.0], nz=[2.0, 4.0])
    cols.update(over)
    return cols


def test_normals_are_normalised():
    t = ParticleTable(_cols())
    np.testing.assert_allclose(t.normals, [[0, 0, 1], [0.6, 0, 0.8]])


def test_quaternion_is_authoritative():
    q = normal_to_quaternion(np.array([[1.0, 0, 0], [0, 1.0, 0]]))
    t = ParticleTable(_cols(qw=q[:, 0], qx=q[:, 1], qy=q[:, 2], qz=q[:, 3]))
    np.testing.assert_allclose(t.normals, [[1, 0, 0], [0, 1, 0]], atol=1e-12)


def test_normal_to_quaternion_round_trip(rng):
    n = rng.normal(size=(200, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    n[0] = [0, 0, -1]
    n[1] = [0, 0, 1]
    np.testing.assert_allclose(quaternion_to_normal(normal_to_quaternion(n)), n, atol=1e-12)


def test_analytic_volumes():
    t = ParticleTable(dict(shape=["platelet", "cube", "sphere"], x=[0, 0, 0], y=[0, 0, 0], z=[0, 0, 0],
                           radius=[2.0, 1.5, 1.0], thickness=[0.5, np.nan, np.nan], nx=[0, 0, 0], ny=[0, 0, 0],
                           nz=[1, 1, 1]))
    np.testing.assert_allclose(t.volumes_um3, [np.pi * 4 * 0.5, 27.0, 4 / 3 * np.pi])
    np.testing.assert_allclose(t["thickness"], [0.5, 3.0, 2.0])  # cubes and spheres: 2·radius


@pytest.mark.parametrize("over, column, row", [
    (dict(radius=[4.0, -1.0]), "radius", "2"),
    (dict(thickness=[0.0, 1.0]), "thickness", "1"),
    (dict(x=[0.0, np.nan]), "x", "2"),
    (dict(nx=[0.0, 0.0], nz=[1.0, 0.0]), "nx", "2"),
    (dict(shape=["platelet", "rod"]), "shape", "2"),
    (dict(id=[3, 3]), "id", "2"),
])
def test_bad_values_name_row_and_column(over, column, row):
    with pytest.raises(InputError) as exc:
        ParticleTable(_cols(**over), source="scene.csv")
    msg = str(exc.value)
    assert msg.startswith("scene.csv, ") and f"row {row}" in msg and repr(column) in msg and "\n" not in msg


def test_missing_column_is_named():
    cols = _cols()
    del cols["radius"]
    with pytest.raises(InputError, match="missing required column.*radius"):
        ParticleTable(cols)


@pytest.mark.parametrize("suffix", [".csv", ".h5", ".npz"])
def test_round_trip(tmp_path, suffix):
    t = ParticleTable(_cols(engulfed=[0, 1], time=[0.5, 0.5]), meta={"wavelength_um": 50.0})
    path = write_particles(t, tmp_path / f"p{suffix}")
    back = read_particles(path)
    assert back.columns == t.columns
    for c in t.columns:
        if c == "shape":
            assert list(back[c]) == list(t[c])
        else:
            np.testing.assert_allclose(back[c], t[c], rtol=1e-8)
    if suffix != ".csv":
        assert back.meta == {"wavelength_um": 50.0}


def test_hdf5_groups_coexist(tmp_path):
    t = ParticleTable(_cols())
    write_particles(t, f"{tmp_path}/traj.h5:/frames/000000")
    write_particles(t.select([0]), f"{tmp_path}/traj.h5:/frames/000001")
    assert len(read_particles(f"{tmp_path}/traj.h5:/frames/000000")) == 2
    assert len(read_particles(f"{tmp_path}/traj.h5:/frames/000001")) == 1


def test_csv_errors_name_file_row_column(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text(HEADER + "1,platelet,0,0,0,4,1,0,0,1\n2,platelet,0,abc,0,4,1,0,0,1\n")
    with pytest.raises(InputError, match=r"bad.csv, row 2, column 'y': not a number: 'abc'"):
        read_particles(p)
    p.write_text(HEADER + "1,platelet,0,0,0,4,1,0,0\n")
    with pytest.raises(InputError, match="row 1.*9 fields"):
        read_particles(p)
    with pytest.raises(InputError, match="no such file"):
        read_particles(tmp_path / "missing.csv")
    with pytest.raises(InputError, match="unknown particle-table format"):
        read_particles(tmp_path / "p.xlsx")


def test_failed_write_leaves_nothing(tmp_path):
    class Boom(ParticleTable):
        def to_dict(self):
            raise RuntimeError("disk full")

    t = Boom(_cols())
    with pytest.raises(RuntimeError):
        write_particles(t, tmp_path / "out.csv")
    assert list(tmp_path.iterdir()) == []


def test_hdf5_columns_carry_their_units(tmp_path):
    import h5py

    from analysis import COLUMN_UNITS, ParticleTable, write_particles

    t = ParticleTable({"shape": "sphere", "x": [1.0], "y": [2.0], "z": [3.0], "radius": [0.5], "thickness": [1.0],
                       "nx": [0.0], "ny": [0.0], "nz": [1.0], "time": [0.1]})
    write_particles(t, tmp_path / "t.h5")
    with h5py.File(tmp_path / "t.h5", "r") as h:
        g = h[next(iter(h))]
        assert g["x"].attrs["unit"] == "µm" and g["time"].attrs["unit"] == "s" and g["nx"].attrs["unit"] == "1"
        assert set(COLUMN_UNITS) >= set(g)
