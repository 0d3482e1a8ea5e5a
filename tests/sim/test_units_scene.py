import math

import numpy as np
import pytest

import sim
from analysis import InputError
from sim import _units as U
from sim._bodies import body_poses, cube_offsets_um, platelet_offsets_um


@pytest.mark.parametrize("v, delta_nm", [(35.0, 20.5), (100.0, 12.0), (10.0, 38.0)])
def test_critical_distance_matches_design_references(v, delta_nm):
    # docs/contracts.md references: δ = 20.5 nm at 35 µm/s, 12 nm at 100, 38 nm at 10 (η = 1.8 mPa·s, A = -3e-21 J)
    assert sim.critical_distance_um(v) * 1e3 == pytest.approx(delta_nm, rel=0.02)


def test_micro_units_planning_figures():
    # docs/contracts.md (LAMMPS units micro): sphere mass 1.183 pg, Stokes drag 16.96 pg/µs, ε = 4e-5 (micro energy)
    assert U.to_lammps(U.sphere_mass_kg(1.0, 2.26), "mass_kg") == pytest.approx(1.183, rel=1e-3)
    assert U.to_lammps(U.stokes_drag_kg_s(0.5, 1.8e-3), "drag_kg_s") == pytest.approx(16.96, rel=1e-3)
    assert U.to_lammps(4e-20, "energy_J") == pytest.approx(4e-5)
    assert U.from_lammps(U.to_lammps(3.7, "time_s"), "time_s") == pytest.approx(3.7)
    assert U.KB_MICRO * 273 == pytest.approx(3.77e-6, rel=1e-2)  # kT = 3.8e-21 J


def test_presets_cover_the_study_cases():
    names = sim.list_presets()
    for case in ["platelets-10-15", "platelets-10-25", "platelets-10-40", "platelets-18-15", "platelets-18-25",
                 "platelets-18-40", "cubes-14-15", "cubes-14-25", "cubes-18-15", "cubes-18-25", "small"]:
        assert case in names
    s = sim.preset("platelets-18-25")
    assert s.front_speed_um_s == 25.0 and s.params["particles"]["volume_fraction"] == 0.18
    assert s.wavelength_um == 50.0 and s.box_size_um == (50.0, 100.0, 50.0)
    with pytest.raises(InputError, match="unknown preset 'nope'"):
        sim.preset("nope")


@pytest.mark.parametrize("raw, where", [
    ({"fronts": {"speed_um_s": -1}}, r"\[fronts\] speed_um_s: must be >= 0"),
    ({"particles": {"shape": "rod"}}, r"\[particles\] shape: must be one of"),
    ({"model": {"hamaker_front_J": 3e-21}}, r"\[model\] hamaker_front_J: must be negative"),
    ({"colour": 1}, r"colour: unknown key"),
    ({"box": {"size_um": [1, 2]}}, r"\[box\] size_um: must be a list of 3"),
    ({"integration": {"chunk_steps": 0.5}}, r"\[integration\] chunk_steps: must be an integer"),
    ({"integration": {"neighbor_skin_um": 0.0}}, r"\[integration\] neighbor_skin_um: must be > 0"),
    ({"integration": {"neighbor_skin_um": 1.5}}, r"\[integration\] neighbor_skin_um: must be <= 1"),
])
def test_bad_scene_names_the_key(raw, where):
    with pytest.raises(InputError, match=where):
        sim.load_scene(raw)


def test_scene_file_errors_name_the_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[fronts]\nspeed_um_s = 'fast'\n")
    with pytest.raises(InputError, match=r"bad.toml: \[fronts\] speed_um_s: must be a number"):
        sim.load_scene(p)
    p.write_text("[fronts\n")
    with pytest.raises(InputError, match="not valid TOML"):
        sim.load_scene(p)


def test_platelet_and_cube_bodies():
    for r in (1.0, 2.5, 4.0, 6.0):
        n = len(platelet_offsets_um(r))
        # lattice sites in a disk (Gauss circle problem): π r² to within the perimeter term
        assert abs(n - math.pi * r**2) <= 2 * math.pi * r + 1
        assert np.all(platelet_offsets_um(r)[:, 2] == 0)
    c = cube_offsets_um(4)
    assert len(c) == 64 and np.allclose(c.mean(axis=0), 0) and np.allclose(np.abs(c).max(axis=0), 1.5)


def test_body_poses_recover_rotations(rng):
    from analysis import quaternion_to_matrix, random_quaternions

    offs = [platelet_offsets_um(4.0), cube_offsets_um(4), platelet_offsets_um(1.0)]
    rot = quaternion_to_matrix(random_quaternions(rng, 3))
    c = rng.normal(size=(3, 3)) * 20
    x = np.concatenate([c[i] + offs[i] @ rot[i].T for i in range(3)])
    counts = np.array([len(o) for o in offs])
    cen, r = body_poses(x, np.r_[0, np.cumsum(counts)[:-1]], counts, np.concatenate(offs))
    assert np.allclose(cen, c) and np.allclose(r, rot)
