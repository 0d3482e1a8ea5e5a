"""``tomocompare profile`` end to end: real files in, CSV/JSON/PNG out, bad input → one line + exit 2."""

import csv
import json

import h5py
import numpy as np
import pytest

from analysis import ParticleTable, Volume, random_packing, write_particles
from tomocompare.cli import main
from tomocompare.io import write_volume
from tomocompare.profile import PROFILE_COLUMNS, SUMMARY_KEYS, measure, measure_trajectory

BOX = (0.0, 60.0, 0.0, 30.0, 0.0, 30.0)


def _no_nan(text):
    def bad(c):
        raise AssertionError(f"{c} in JSON")
    return json.loads(text, parse_constant=bad)


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def wall_table():
    # platelets aligned with the wall (normals along x, 8° spread) packed in x ∈ [15, 45]
    t = random_packing("platelet", box_um=(15.0, 45.0, 0.0, 30.0, 0.0, 30.0), n=70, orientation="aligned",
                       spread_deg=8.0, seed=4)
    t.meta.update(box_um=list(BOX), wavelength_um=60.0)
    return t


def test_table_profile_json_and_plots(tmp_path, wall_table):
    src = write_particles(wall_table, tmp_path / "wall.npz")
    out, js, plots = tmp_path / "p.csv", tmp_path / "s.json", tmp_path / "plots"
    assert main(["profile", str(src), "-o", str(out), "--json", str(js), "--plot", str(plots), "--bins", "30"]) == 0
    rows = _rows(out)
    assert list(rows[0]) == list(PROFILE_COLUMNS) and len(rows) == 30
    s = _no_nan(js.read_text())
    assert set(SUMMARY_KEYS) <= set(s) and set(s["spans"]) == {"x", "y", "z"}
    assert s["n_particles"] == 70 and s["wavelength_um"] == 60.0
    # exact slab volumes: mean of the profile = total particle volume / box volume
    dens = np.array([float(r["density"]) for r in rows])
    assert dens.mean() == pytest.approx(wall_table.volumes_um3.sum() / (60 * 30 * 30), rel=1e-6)
    assert s["volume_fraction"] == pytest.approx(dens.mean(), rel=1e-9)
    # wall between 15 and 45 µm: ξ = (x − 30)/60, thickness below 30 µm (bodies stay inside the box)
    assert 20 < s["wall_thickness_um"] <= 30.5
    assert s["tilt_mean_deg"] < 12 and s["order_parameter_S"] > 0.9
    xi = np.array([float(r["reduced_position"]) for r in rows])
    assert xi[0] == pytest.approx((1.0 - s["wall_centre_um"]) / 60.0)
    assert sorted(p.name for p in plots.iterdir()) == ["wall_angles.png", "wall_density.png",
                                                         "wall_orientation.png"]


def test_batch_table_and_stack_give_one_results_table(tmp_path, wall_table):
    from tomocompare.voxelize import voxelize

    tab = write_particles(wall_table, tmp_path / "a.h5")
    vol = voxelize(wall_table, voxel_size=0.5, box_um=BOX, mode="binary")
    stack = write_volume(vol, tmp_path / "b.tif")
    out = tmp_path / "prof.csv"
    assert main(["profile", str(tab), str(stack), "-o", str(out), "--wavelength", "60", "--connectivity", "6"]) == 0
    res = _rows(tmp_path / "prof_results.csv")
    assert [r["input"] for r in res] == [str(tab), str(stack)]
    assert (tmp_path / "prof_a.csv").exists() and (tmp_path / "prof_b.csv").exists()
    # the binary stack of the table has about the table's solid fraction (voxel staircase ~ a few %)
    vf = [float(r["volume_fraction"]) for r in res]
    assert vf[1] == pytest.approx(vf[0], rel=0.05)


def test_bad_inputs_one_line_exit_2(tmp_path, wall_table, capsys):
    src = write_particles(wall_table, tmp_path / "t.npz")
    out = tmp_path / "p.csv"
    assert main(["profile", str(src), "-o", str(out), "--axis", "w"]) == 2
    err = capsys.readouterr().err.strip()
    assert "axis" in err and len(err.splitlines()) == 1 and not out.exists()
    assert main(["profile", str(src), "-o", str(out), "--wavelength", "-3"]) == 2
    assert main(["profile", str(tmp_path / "missing.csv"), "-o", str(out)]) == 2
    assert main(["profile", str(src), "-o", str(out), "--bins", "0"]) == 2
    assert not out.exists()


def test_empty_and_all_solid_volumes_are_documented_results(tmp_path):
    for name, value in (("empty", 0), ("full", 1)):
        stack = write_volume(Volume(np.full((8, 10, 24), value, np.uint8), 1.0, kind="binary"),
                             tmp_path / f"{name}.h5")
        js = tmp_path / f"{name}.json"
        assert main(["profile", str(stack), "-o", str(tmp_path / f"{name}.csv"), "--json", str(js)]) == 0
        s = _no_nan(js.read_text())
        if value == 0:
            assert s["max_density"] == 0 and s["wall_thickness_um"] is None and s["structure"] is None
            assert s["n_clusters"] == 0 and s["largest_cluster_fraction"] is None
            assert any("no solid" in w for w in s["warnings"])
        else:
            assert s["max_density"] == 1 and s["wall_thickness_um"] == pytest.approx(24.0)
            assert s["n_clusters"] == 1 and s["spans"] == {"x": True, "y": True, "z": True}
            assert s["structure"] == "compact"


def test_one_particle_and_wavelength_larger_than_box(tmp_path):
    t = ParticleTable(dict(shape="platelet", x=[30.0], y=[15.0], z=[15.0], radius=[4.0], thickness=[1.0],
                           nx=[1.0], ny=[0.0], nz=[0.0]), meta={"box_um": list(BOX)})
    r = measure(t, wavelength=500.0)
    s = r.summary
    assert s["n_clusters"] == 1 and s["largest_cluster_fraction"] == 1.0
    assert s["orientation_fwhm_deg"] is None and s["tilt_mean_deg"] == 0.0
    assert any("larger than the box" in w for w in s["warnings"])
    assert np.all(np.abs(r.profile["reduced_position"]) < 60 / 500)
    # the disk [29.5, 30.5] is cut in half by the bin edge at 30 µm (bins of 1.5 µm)
    assert s["max_density"] == pytest.approx(0.5 * np.pi * 16 / (1.5 * 900), rel=1e-6)
    json.dumps(s, allow_nan=False)


def _trajectory(path, n_frames=3):
    rng = np.random.default_rng(0)
    times, fronts = [], []
    for k in range(n_frames):
        lo, hi = 5.0 + 7.0 * k, 55.0 - 7.0 * k
        t = random_packing("platelet", box_um=(lo, hi, 0.0, 30.0, 0.0, 30.0), n=40, orientation="isotropic",
                           seed=k)
        eng = (rng.random(len(t)) < 0.1 * k).astype(int)
        t = t.with_columns(engulfed=eng)
        t.meta.update(time_s=2.0 * k, front_lo_um=lo, front_hi_um=hi, wavelength_um=50.0, wall_axis="x",
                      box_um=list(BOX), n_initial=40)
        write_particles(t, f"{path}:/frames/{k:06d}")
        times.append(2.0 * k)
        fronts.append((lo, hi))
    with h5py.File(path, "a") as h:
        h["times_s"] = np.array(times)
        h["fronts_um"] = np.array(fronts)
    return path


def test_timelapse_rows_per_frame(tmp_path):
    traj = _trajectory(tmp_path / "trajectory.h5")
    tl = measure_trajectory(traj, bins=20)
    np.testing.assert_allclose(tl["interface_position_um"], [0, 7, 14])
    np.testing.assert_allclose(tl["time_s"], [0, 2, 4])
    assert len(tl["profiles"]) == 3
    out, plots = tmp_path / "tl.csv", tmp_path / "plots"
    assert main(["profile", str(traj), "-o", str(out), "--results", str(tmp_path / "res.csv"), "--plot",
                 str(plots), "--bins", "20"]) == 0
    res = _rows(tmp_path / "res.csv")
    assert [int(r["frame"]) for r in res] == [0, 1, 2]
    assert float(res[2]["engulfed_fraction"]) == pytest.approx(tl["engulfed_fraction"][2])
    assert len(_rows(out)) == 60
    names = {p.name for p in plots.iterdir()}
    assert {"trajectory_engulfed.png", "trajectory_network.png", "trajectory_density_timelapse.png"} <= names


def test_grayscale_stack_with_threshold_and_structure_tensor(tmp_path, wall_table):
    from tomocompare.voxelize import voxelize

    frac = voxelize(wall_table, voxel_size=0.5, box_um=BOX, mode="fraction")
    rng = np.random.default_rng(1)
    gray = (1000 + 2000 * frac.data + rng.normal(0, 50, frac.shape)).astype(np.float32)
    r = measure(Volume(gray, 0.5, kind="grayscale"), wavelength=60.0, bins=20, threshold="otsu",
                percolation=False)
    ref = measure(wall_table, wavelength=60.0, bins=20, percolation=False)
    np.testing.assert_allclose(r.profile["density"], ref.profile["density"], atol=0.03)
    assert r.summary["tilt_mean_deg"] < 25 and r.summary["order_parameter_S"] > 0.6
    assert r.summary["largest_cluster_fraction"] is None  # percolation not asked → not computed


def test_slab_of_cubes_gives_its_profile_thickness_and_structure():
    # cubes of edge 2 touching along x fill x ∈ [30, 70); spacing 4 in y, z → fraction (2/4)² = 0.25
    xs, ys = np.arange(31, 70, 2.0), np.arange(2, 40, 4.0)
    X, Y, Z = np.meshgrid(xs, ys, ys, indexing="ij")
    n = X.size
    t = ParticleTable(dict(shape="cube", x=X.ravel(), y=Y.ravel(), z=Z.ravel(), radius=np.ones(n),
                           nx=np.ones(n), ny=np.zeros(n), nz=np.zeros(n)), meta={"box_um": [0, 100, 0, 40, 0, 40]})
    r = measure(t, bins=50, wavelength=100.0)
    c = r.profile["position_um"]
    np.testing.assert_allclose(r.profile["density"], np.where((c > 30) & (c < 70), 0.25, 0.0), atol=1e-12)
    s = r.summary
    assert s["wall_thickness_um"] == pytest.approx(40.0, abs=0.25)
    assert s["max_density"] == pytest.approx(0.25) and s["mean_density"] == pytest.approx(0.25, abs=0.005)
    assert s["volume_fraction"] == pytest.approx(0.1)
    assert s["structure"] == "compact"
    assert s["wall_centre_um"] == pytest.approx(50.0, abs=0.1)
    np.testing.assert_allclose(r.profile["reduced_position"], (c - s["wall_centre_um"]) / 100.0)
    # cubes in a face-to-face stack along x touch: 100 columns spanning the wall, not the box
    assert s["n_clusters"] == 100 and not s["spans"]["x"]
    assert s["orientation_mean_deg"] is None  # cubes have no platelet orientation


def test_gaussian_section_angles_of_a_table_give_fwhm(rng):
    # normals in the x–y plane at a Gaussian angle of sd 9° to the wall normal: FWHM 2.355 × 9 = 21.2°
    n = 3000
    a = np.radians(rng.normal(0.0, 9.0, n))
    t = ParticleTable(dict(shape="platelet", x=rng.uniform(0, 100, n), y=rng.uniform(0, 50, n),
                           z=rng.uniform(0, 50, n), radius=np.full(n, 3.0), thickness=np.ones(n),
                           nx=np.cos(a), ny=np.sin(a), nz=np.zeros(n)), meta={"box_um": [0, 100, 0, 50, 0, 50]})
    s = measure(t, bins=4, wavelength=100.0, percolation=False).summary
    assert s["orientation_fwhm_deg"] == pytest.approx(2.3548 * 9.0, abs=1.0)
    assert s["orientation_mean_deg"] == pytest.approx(0.0, abs=0.6)
    # φ_p = 2/(3S+1)·(W/L)·0.718 with W = 1, L = 6
    S = s["order_parameter_S"]
    assert s["percolation_threshold_estimate"] == pytest.approx(2 / (3 * S + 1) / 6 * 0.718)


def test_run_directory_uses_final_table_with_run_and_frame_metadata(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    _trajectory(run / "trajectory.h5")
    (run / "run.json").write_text(json.dumps({"wavelength_um": 50.0, "box_um": list(BOX), "n_initial": 40}))
    r = measure(run, bins=20)
    s = r.summary
    assert s["wavelength_um"] == 50.0 and s["n_particles"] == 40
    assert s["wall_centre_um"] == pytest.approx(30.0)  # midpoint of the last frame's fronts 19 and 41 µm
    from sim import open_trajectory

    last = open_trajectory(run).frame(-1)
    write_particles(last, run / "final.csv")
    assert measure(run, bins=20).profile["density"] == pytest.approx(r.profile["density"])


def test_run_directory_is_its_jam_frame_unless_a_time_lapse_is_asked(tmp_path):
    """README: ``profile RUN/`` measures the jam frame (issue 16, bug 4: the CLI made a time-lapse);
    ``--time-lapse`` gives one row per frame."""
    run = tmp_path / "run"
    run.mkdir()
    _trajectory(run / "trajectory.h5")
    (run / "run.json").write_text(json.dumps({"jam_frame": 1, "wavelength_um": 50.0, "box_um": list(BOX),
                                              "wall_axis": "x", "n_initial": 40}))
    out, js = tmp_path / "jam.csv", tmp_path / "jam.json"
    assert main(["profile", str(run), "-o", str(out), "--json", str(js), "--bins", "20"]) == 0
    assert len(_rows(out)) == 20  # one profile, not three frames of it
    s = _no_nan(js.read_text())
    ref = measure_trajectory(run / "trajectory.h5", bins=20, frames=[1])["summaries"][0]
    assert isinstance(s, dict) and s["wall_centre_um"] == pytest.approx(ref["wall_centre_um"])  # fronts of frame 1
    assert s["engulfed_fraction"] == pytest.approx(ref["engulfed_fraction"])
    res = tmp_path / "tl_results.csv"
    assert main(["profile", str(run), "-o", str(tmp_path / "tl.csv"), "--time-lapse", "--results", str(res),
                 "--bins", "20"]) == 0
    assert [int(r["frame"]) for r in _rows(res)] == [0, 1, 2] and len(_rows(tmp_path / "tl.csv")) == 60
    table = write_particles(random_packing("platelet", box_um=BOX, n=5, seed=1), tmp_path / "t.csv")
    assert main(["profile", str(table), "-o", str(tmp_path / "x.csv"), "--time-lapse"]) == 2


def test_timelapse_is_a_result_object(tmp_path):
    """Issue 16: measure_trajectory returned a 14-key dict that the report read in three shapes."""
    from tomocompare.profile import TimeLapse

    tl = measure_trajectory(_trajectory(tmp_path / "trajectory.h5"), bins=20, percolation=False, orientation=False)
    assert isinstance(tl, TimeLapse) and repr(tl) == "TimeLapse(frames=3, jam_frame=None)"
    assert all(tl[k] is getattr(tl, k) for k in tl.keys()) and "frame" in tl and "density" not in tl
    with pytest.raises(KeyError):
        tl["density"]
    dens = tl.profile_matrix("density")
    assert dens.shape == (3, 20)
    np.testing.assert_array_equal(dens[1], tl.results[1].profile["density"])
