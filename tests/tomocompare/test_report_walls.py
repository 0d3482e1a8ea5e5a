"""report with tilted multi-wall stacks: the walls lined up in ξ against a run (issue 14, small sizes).

The experiment is a lamellar sample (analysis.lamellar_packing: λ = 11 µm, walls T = 5 µm, platelets
R = 3 µm, t = 1.5 µm, normals tilted from the wall normal by |N(0, 8°)|) with its wall normal at 30°
in the x–y plane, voxelized at 0.5 µm (72³) and imaged (PSF 0.25 µm, noise 0.04); the model is a
run directory (run.json + final.csv, wall_axis x) holding one wall of the same construction in a
box one λ long. Every assertion is against the tables' construction: the true normal, λ, the wall
centres c_k and per-wall solid fractions of their slabs (table meta).
"""

import json
import re

import numpy as np
import pytest

import analysis as an
from tomocompare.cli import main
from tomocompare.imaging import synthetic_tomogram
from tomocompare.io import write_volume
from tomocompare.profile import measure
from tomocompare.report import build_report
from tomocompare.voxelize import voxelize

L = 36.0
BOX = (0.0, L, 0.0, L, 0.0, L)
LAM, T, R, THICK = 11.0, 5.0, 3.0, 1.5
NORMAL = np.array([np.cos(np.radians(30)), np.sin(np.radians(30)), 0.0])
_KW = dict(wavelength_um=LAM, thickness_um=THICK, radius_mean_um=R, radius_sd_um=0.3, spread_deg=8)


def _run_dir(path, wall_thickness_um=T, seed=2):
    """A run directory with one wall along x in the middle of a box one λ long."""
    box = (0.0, LAM, 0.0, L, 0.0, L)
    table = an.lamellar_packing(box_um=box, normal=[1, 0, 0], wall_thickness_um=wall_thickness_um, seed=seed, **_KW)
    path.mkdir()
    an.write_particles(table, path / "final.csv")
    (path / "run.json").write_text(json.dumps({"wavelength_um": LAM, "box_um": list(box), "wall_axis": "x"}))
    return path, table


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    d = tmp_path_factory.mktemp("walls_report")
    table = an.lamellar_packing(box_um=BOX, normal=NORMAL, wall_thickness_um=T, seed=1, margin_um=R + 1, **_KW)
    frac = voxelize(table, voxel_size=0.5, box_um=BOX, mode="fraction")
    tif = write_volume(synthetic_tomogram(frac, psf_sigma_um=0.25, noise_sigma=0.04, seed=11), d / "stack.tif")
    run, run_table = _run_dir(d / "run")
    out = build_report(run, tif, d / "report", axis="auto", bins=20, render=False)
    return dict(dir=d, table=table, tif=tif, run=run, run_table=run_table, out=out,
                report=json.loads((out / "report.json").read_text()))


def _complete_truth(table, margin_um=LAM / 4):
    """Centres and slab fractions of the true walls inside the box along the normal, ``margin_um`` clear
    of its ends (a wall in a corner, where the box's cross-section vanishes, may be cut)."""
    corners = np.array([[x, y, z] for x in BOX[:2] for y in BOX[2:4] for z in BOX[4:]]) @ NORMAL
    c = np.asarray(table.meta["wall_centres_um"])
    vf = np.asarray(table.meta["wall_volume_fractions"])
    inside = (c - T / 2 - margin_um > corners.min()) & (c + T / 2 + margin_um < corners.max())
    return c[inside], vf[inside]


def test_experiment_walls_are_found_along_the_detected_normal(scene):
    w = scene["report"]["metrics"]["walls"]["experiment"]
    centres, _ = _complete_truth(scene["table"])
    assert w["normal_from"] == "detected" and w["per_wall"]
    assert an.axial_angle_deg(w["wall_normal"], NORMAL) < 2.0
    assert w["wavelength_um"] == pytest.approx(LAM, rel=0.03)
    assert len(centres) <= w["n_walls_complete"] <= len(_complete_truth(scene["table"], 0.0)[0])
    assert len(centres) >= 3
    found = np.array([x["centre_um"] for x in scene["report"]["summary"]["experiment"]["walls"] if x["complete"]])
    # each wall about its own centre: every true wall clear of the ends found, every complete wall a true one
    true_all = np.asarray(scene["table"].meta["wall_centres_um"])
    assert np.abs(found[:, None] - true_all[None, :]).min(axis=1).max() < 0.5
    assert np.abs(centres[:, None] - found[None, :]).min(axis=1).max() < 0.5


def test_both_reduced_profiles_share_xi_and_hold_the_walls_solid(scene):
    rep = scene["report"]
    pe, pm = rep["profile"]["experiment"], rep["profile"]["model"]
    xi = np.asarray(pe["reduced_position"], float)
    np.testing.assert_allclose(xi, np.asarray(pm["reduced_position"], float))  # the same ξ bins on both sides
    assert xi.min() > -0.5 and xi.max() < 0.5 and len(xi) == 20
    _, vf = _complete_truth(scene["table"])
    for prof, frac in ((pe, float(np.mean(vf))), (pm, scene["run_table"].meta["wall_volume_fractions"][0])):
        rho = np.nan_to_num(np.asarray(prof["density"], float))
        # solid per unit wall area over one period = the slab's fraction × T; the stack's voxel count (its
        # default threshold, the sample's midpoint) loses the blurred rims of platelets 3 voxels thick, 8–15 %
        # (benchmarks/results_walls.md): within 15 %
        assert rho.sum() * LAM / len(rho) == pytest.approx(frac * T, rel=0.15 if prof is pe else 0.10)
        assert abs(float((xi * rho).sum() / rho.sum())) < 0.03  # centred on ξ = 0
    sd = np.asarray(pe["density_sd"], float)
    assert np.isfinite(sd[np.abs(xi) < 0.2]).all()  # mean ± sd across the walls
    assert rep["metrics"]["aligned_on_walls"] and rep["metrics"]["normal_angle_deg"] == pytest.approx(30, abs=2)


def test_orientation_is_relative_to_each_sides_own_normal(scene):
    s = scene["report"]["summary"]
    for side in ("model", "experiment"):
        # platelets tilted |N(0, 8°)| from their wall's normal: a mean tilt of 8·√(2/π) = 6.4° (fits add a
        # few degrees); measured against x the experiment's would be about 30°
        assert s[side]["tilt_mean_deg"] < 12.0
        assert abs(s[side]["orientation_mean_deg"]) < 5.0
    o = scene["report"]["orientation_profile"]["experiment"]
    # every platelet folded onto its nearest complete wall: most fall within half a period of one
    assert np.sum(o["count"]) > 0.5 * s["experiment"]["n_particles"]
    v = scene["report"]["verdict"]
    assert {c["key"]: c["status"] for c in v["comparisons"]}["orientation"] == "agree"


def test_same_walls_agree_and_thicker_run_walls_disagree(scene, tmp_path):
    status = {c["key"]: c["status"] for c in scene["report"]["verdict"]["comparisons"]}
    assert status["density"] == "agree"
    run, _ = _run_dir(tmp_path / "thick", wall_thickness_um=9.0, seed=4)
    out = build_report(run, scene["tif"], tmp_path / "r", axis="auto", bins=20, render=False)
    rep = json.loads((out / "report.json").read_text())
    assert {c["key"]: c["status"] for c in rep["verdict"]["comparisons"]}["density"] == "disagree"
    rw = rep["metrics"]["reduced_wall_thickness"]
    assert rw["model"] > rw["experiment"] + 0.15  # 9/11 against 5/11 of a period


def test_html_states_the_normal_the_walls_and_lambda(scene):
    html = (scene["out"] / "report.html").read_text()
    text = re.sub(r"<[^>]+>", " ", html)
    centres, _ = _complete_truth(scene["table"])
    m = re.search(r"experiment: the mean ± sd of its (\d+) complete walls \(of (\d+) found\) along the normal \(([^)]*)\)", text)
    assert m, "the walls sentence is missing"
    assert len(centres) <= int(m.group(1)) <= len(_complete_truth(scene["table"], 0.0)[0])
    normal = [float(v.replace("−", "-")) for v in m.group(3).split(",")]
    assert an.axial_angle_deg(normal, NORMAL) < 2.0
    lam = re.search(r"experiment: the mean[^;]*?along the normal \([^)]*\)[^;]*?λ = ([0-9.]+) ± ([0-9.]+) µm", text)
    assert lam and float(lam.group(1)) == pytest.approx(LAM, rel=0.03) and float(lam.group(2)) < 0.5


def test_cli_report_and_profile_share_the_axis_option(scene, tmp_path, capsys):
    out = tmp_path / "cli"
    given = ",".join(f"{v:.6f}" for v in NORMAL)
    assert main(["report", "--model", str(scene["run"]), "--experiment", str(scene["tif"]), "-o", str(out),
                 "--experiment-axis", given, "--bins", "20", "--no-render"]) == 0
    w = json.loads((out / "report.json").read_text())["metrics"]["walls"]
    assert w["experiment"]["normal_from"] == "given" and w["experiment"]["wall_normal_uncertainty_deg"] == 0
    assert an.axial_angle_deg(w["experiment"]["wall_normal"], NORMAL) < 1e-3
    assert w["model"]["normal_from"] == "named axis" and w["experiment"]["per_wall"]
    for cmd in (["report", "--model", "a", "--experiment", "b", "-o", str(tmp_path / "x")],
                ["profile", "a", "-o", str(tmp_path / "x.csv")]):
        assert main(cmd + ["--axis", "1,2"]) == 2
        err = capsys.readouterr().err
        assert "argument --axis" in err and "NX,NY,NZ" in err


def test_reconstruction_artefacts_8bit_rings_cupping_cylindrical_fov(tmp_path):
    """A 45° sample imaged as a reconstruction: 8-bit, rings, cupping, a cylindrical field of view; the
    report keeps the field of view, flattens, and takes the density from the grey values (imaging
    levels 0.2, 0.8 → 51, 204 of 255)."""
    n = np.array([np.sqrt(0.5), np.sqrt(0.5), 0.0])
    table = an.lamellar_packing(box_um=BOX, normal=n, wall_thickness_um=T, seed=1, margin_um=R + 1, **_KW)
    frac = voxelize(table, voxel_size=0.5, box_um=BOX, mode="fraction")
    stack = synthetic_tomogram(frac, psf_sigma_um=0.25, noise_sigma=0.04, bit_depth=8, rings=0.02, cupping=0.05,
                               fov_radius_um=L / 2 - 0.5, seed=11)
    tif = write_volume(stack, tmp_path / "stack.tif")
    run, run_table = _run_dir(tmp_path / "run")
    out = build_report(run, tif, tmp_path / "r", axis="auto", bins=20, render=False, fov="auto", flatten="radial",
                       threshold=127.5, density="grey", grey_levels=(51, 204))
    rep = json.loads((out / "report.json").read_text())
    w = rep["metrics"]["walls"]["experiment"]
    assert an.axial_angle_deg(w["wall_normal"], n) < 2.0 and w["wavelength_um"] == pytest.approx(LAM, rel=0.03)
    # the exact reference: the table's slab volumes along the true normal (tests/tomocompare/test_profile_walls.py)
    ref = measure(table, axis=n, bins=20, percolation=False, orientation=False, roi_um=BOX).summary
    assert rep["metrics"]["max_density"]["experiment"] == pytest.approx(ref["max_density"], abs=0.03)
    status = {c["key"]: c["status"] for c in rep["verdict"]["comparisons"]}
    assert status["density"] == "agree" and status["orientation"] == "agree"
    assert rep["summary"]["experiment"]["field_of_view"]["radius_um"] == pytest.approx(L / 2 - 0.5, abs=0.5)
    assert rep["provenance"]["parameters"]["experiment"]["fov"] == "auto"


def test_report_bounds_the_stack_as_profile_does(tmp_path, capsys):
    """report --mask --fov auto --roi on a tilted multi-wall reconstruction (30°, 8-bit, rings, cupping, a
    cylindrical field of view): the stack side is the stack profile measures with the same options (the same
    function cuts it), number for number; a bad mask is a one-line error, exit 2."""
    import csv

    table = an.lamellar_packing(box_um=BOX, normal=NORMAL, wall_thickness_um=T, seed=1, margin_um=R + 1, **_KW)
    frac = voxelize(table, voxel_size=0.5, box_um=BOX, mode="fraction")
    stack = synthetic_tomogram(frac, psf_sigma_um=0.25, noise_sigma=0.04, bit_depth=8, rings=0.02, cupping=0.05,
                               fov_radius_um=L / 2 - 0.5, seed=11)
    tif = write_volume(stack, tmp_path / "stack.tif")
    keep = np.zeros(stack.shape, np.uint8)
    keep[:, :, : int(30 / 0.5)] = 1  # x < 30 µm: the sample's own boundary on one side
    mask = write_volume(an.Volume(keep, 0.5, kind="binary"), tmp_path / "mask.tif")
    run, _ = _run_dir(tmp_path / "run")
    sample = ["--axis", "auto", "--bins", "20", "--fov", "auto", "--mask", str(mask), "--roi", "0", "36", "0", "36", "2", "34"]
    assert main(["profile", str(tif), "-o", str(tmp_path / "p.csv"), "--json", str(tmp_path / "p.json")] + sample) == 0
    assert main(["report", "--model", str(run), "--experiment", str(tif), "-o", str(tmp_path / "r"), "--no-render"]
                + sample) == 0
    p = json.loads((tmp_path / "p.json").read_text())
    rep = json.loads((tmp_path / "r" / "report.json").read_text())
    e = rep["summary"]["experiment"]
    # the sample: mask ∧ field of view ∧ roi, smaller than the field of view alone (π (17.5 − 0.75)² / 36² = 0.68)
    assert p["sample_fraction"] < 0.6 and e["sample_fraction"] == p["sample_fraction"]
    assert e["field_of_view"]["radius_um"] == pytest.approx(L / 2 - 0.5, abs=0.5)
    for k in ("volume_fraction", "wavelength_um", "wavelength_sd_um", "n_walls", "threshold_value", "wall_centre_um"):
        assert e[k] == pytest.approx(p[k], rel=1e-12), k
    np.testing.assert_allclose(e["wall_normal"], p["wall_normal"], rtol=0, atol=1e-12)
    assert [w["centre_um"] for w in e["walls"]] == pytest.approx([w["centre_um"] for w in p["walls"]], rel=1e-12)
    with open(tmp_path / "p.csv") as fh:
        prof = [float(r["density"]) for r in csv.DictReader(fh)]
    # the CSVs hold 9 significant digits
    np.testing.assert_allclose(rep["profile_along_normal"]["experiment"]["density"], prof, rtol=1e-8, atol=1e-12)
    with open(tmp_path / "p_walls.csv") as fh:
        mean = [float(r["density_mean"]) for r in csv.DictReader(fh)]
    np.testing.assert_allclose(rep["profile"]["experiment"]["density"], mean, rtol=1e-8, atol=1e-12)
    assert rep["provenance"]["parameters"]["experiment"]["mask"] == str(mask)
    # bad masks: missing, or of another shape than the stack
    capsys.readouterr()
    small = write_volume(an.Volume(keep[:, :10], 0.5, kind="binary"), tmp_path / "small.tif")
    for bad, words in ((tmp_path / "nosuch.tif", "no such file"), (small, "mask shape")):
        args = ["report", "--model", str(run), "--experiment", str(tif), "-o", str(tmp_path / "bad"), "--no-render",
                "--fov", "auto", "--mask", str(bad)]
        assert main(args) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and words in err and "Traceback" not in err


def test_time_lapse_with_auto_normal(tmp_path):
    """profile --axis auto on every frame of a trajectory of tilted walls (frames: walls shifted along the normal)."""
    import h5py

    from tomocompare.profile import measure_trajectory

    n = np.array([np.cos(np.radians(30)), np.sin(np.radians(30)), 0.0])
    box = (0.0, 30.0, 0.0, 30.0, 0.0, 15.0)
    traj = tmp_path / "trajectory.h5"
    for k in range(2):
        t = an.lamellar_packing(box_um=box, normal=n, wall_thickness_um=4.0, seed=k, offset_um=1.5 * k,
                                wavelength_um=9.0, thickness_um=1.0, radius_mean_um=2.0, radius_sd_um=0.2)
        t.meta.update(time_s=2.0 * k, box_um=list(box))
        t.meta.pop("wavelength_um")  # λ from the walls, not from the construction
        an.write_particles(t, f"{traj}:/frames/{k:06d}")
    with h5py.File(traj, "a") as h:
        h["times_s"] = np.array([0.0, 2.0])
        h["fronts_um"] = np.array([[0.0, 30.0]] * 2)
    tl = measure_trajectory(traj, axis="auto", bins=20, percolation=False)
    assert len(tl["summaries"]) == 2
    for k, s in enumerate(tl["summaries"]):
        assert an.axial_angle_deg(s["wall_normal"], n) < 2.0
        assert s["wavelength_um"] == pytest.approx(9.0, rel=0.03)
        c = [w["centre_um"] for w in s["walls"] if w["complete"]]
        # the walls moved by the offset: every complete wall at s0 + 1.5 k + j λ
        s0 = 0.5 * np.array([box[1], box[3], box[5]]) @ n + 1.5 * k
        assert np.abs((np.asarray(c) - s0 + 4.5) % 9.0 - 4.5).max() < 0.5
    out = tmp_path / "tl.csv"
    assert main(["profile", str(traj), "-o", str(out), "--axis", "auto", "--results", str(tmp_path / "res.csv"),
                 "--bins", "20"]) == 0
    assert len(out.read_text().splitlines()) == 1 + 2 * 20


def test_oblique_normal_out_of_the_xy_plane(tmp_path):
    """Walls whose normal leaves the x–y plane (20° in it, 35° out): the report detects it and lines the
    walls up the same way; the run's wall agrees with them."""
    a, b = np.radians(20), np.radians(35)
    n = np.array([np.cos(a) * np.cos(b), np.sin(a) * np.cos(b), np.sin(b)])
    table = an.lamellar_packing(box_um=BOX, normal=n, wall_thickness_um=T, seed=1, margin_um=R + 1, **_KW)
    frac = voxelize(table, voxel_size=0.5, box_um=BOX, mode="fraction")
    tif = write_volume(synthetic_tomogram(frac, psf_sigma_um=0.25, noise_sigma=0.04, seed=11), tmp_path / "s.tif")
    run, _ = _run_dir(tmp_path / "run")
    rep = json.loads((build_report(run, tif, tmp_path / "r", axis="auto", bins=20, render=False)
                      / "report.json").read_text())
    w = rep["metrics"]["walls"]["experiment"]
    assert an.axial_angle_deg(w["wall_normal"], n) < 2.0 and w["wavelength_um"] == pytest.approx(LAM, rel=0.03)
    assert w["n_walls_complete"] >= 3 and rep["metrics"]["aligned_on_walls"]
    status = {c["key"]: c["status"] for c in rep["verdict"]["comparisons"]}
    assert status["density"] == "agree" and status["orientation"] == "agree"
    assert rep["summary"]["experiment"]["tilt_mean_deg"] < 12.0  # relative to its own, oblique, normal


def test_run_with_a_trajectory_keeps_its_dynamics_and_its_own_axis(scene, tmp_path):
    """A run directory with trajectory.h5 (two frames, fronts closing in): with --axis auto the run is
    measured along its recorded wall_axis, frames included, while the stack's walls are detected."""
    import h5py

    run = tmp_path / "run"
    run.mkdir()
    box = (0.0, LAM, 0.0, L, 0.0, L)
    traj = run / "trajectory.h5"
    for k, (lo, hi) in enumerate([(1.0, 10.0), (2.5, 8.5)]):
        t = an.lamellar_packing(box_um=box, normal=[1, 0, 0], wall_thickness_um=T, seed=5 + k, **_KW)
        t = t.with_columns(engulfed=np.zeros(len(t), int))
        t.meta.update(time_s=2.0 * k, front_lo_um=lo, front_hi_um=hi, wall_axis="x", box_um=list(box))
        an.write_particles(t, f"{traj}:/frames/{k:06d}")
    with h5py.File(traj, "a") as h:
        h["times_s"] = np.array([0.0, 2.0])
        h["fronts_um"] = np.array([[1.0, 10.0], [2.5, 8.5]])
    (run / "run.json").write_text(json.dumps({"wavelength_um": LAM, "box_um": list(box), "wall_axis": "x",
                                              "n_initial": len(t)}))
    rep = json.loads((build_report(run, scene["tif"], tmp_path / "r", axis="auto", bins=20, render=False)
                      / "report.json").read_text())
    w = rep["metrics"]["walls"]
    assert w["model"]["normal_from"] == "recorded wall axis" and w["model"]["wall_normal"] == [1.0, 0.0, 0.0]
    assert an.axial_angle_deg(w["experiment"]["wall_normal"], NORMAL) < 2.0
    assert {"percolation.png", "density_timelapse.png", "engulfed.png"} <= set(rep["figures"])
    np.testing.assert_allclose(rep["trajectory"]["interface_position_um"], [0.0, 1.5])  # (9 − 6) / 2
