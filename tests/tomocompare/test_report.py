"""tomocompare report: agreement metrics against exact references, the HTML as a browser shows it,
bad inputs, and the dynamics figures of a real (small) LAMMPS run."""

import json
import subprocess
import sys

import numpy as np
import pytest
from report_fixtures import browser_image_check, browser_layout, chromium_binary, quick_demo

import analysis
from analysis import InputError, ParticleTable
from tomocompare.report import build_report, common_grid_rms

BOX = (0.0, 40.0, 0.0, 40.0, 0.0, 40.0)
LAMBDA = 40.0


@pytest.fixture(scope="module")
def aligned():
    """40 platelets aligned with the wall (normals along x, Gaussian spread 2°) in the middle of the box."""
    t = analysis.random_packing("platelet", box_um=(12.0, 28.0, 0.0, 40.0, 0.0, 40.0), n=40, radius_mean_um=3.0,
                                radius_sd_um=0.5, orientation="aligned", spread_deg=2.0, seed=3)
    return ParticleTable(t.to_dict(), meta={"box_um": BOX, "wavelength_um": LAMBDA})


@pytest.fixture(scope="module")
def stack_report(aligned, tmp_path_factory):
    """A report of the table against its own synthetic tomography (segmented on the fly)."""
    from tomocompare.imaging import synthetic_tomogram
    from tomocompare.io import write_volume
    from tomocompare.voxelize import voxelize

    d = tmp_path_factory.mktemp("stack_report")
    fraction = voxelize(aligned, voxel_size=0.25, box_um=BOX, mode="fraction")
    stack = synthetic_tomogram(fraction, psf_sigma_um=0.1, halo=0.1, noise_sigma=0.03, seed=5)
    tif = write_volume(stack, d / "experiment.tif")
    model = d / "model.npz"
    analysis.write_particles(aligned, model)
    out = build_report(model, tif, d / "report", wavelength=LAMBDA)
    return out, json.loads((out / "report.json").read_text()), fraction


def _metrics(model, experiment, tmp_path, **kw):
    out = build_report(model, experiment, tmp_path / "r", render=False, **kw)
    return json.loads((out / "report.json").read_text())["metrics"]


# ------------------------------------------------------------------------------- metric references
def test_common_grid_rms_analytic_references():
    xi = np.linspace(-0.5, 0.5, 41)
    # a constant offset c between two profiles has RMS difference c exactly
    assert common_grid_rms(xi, 0.3 * xi + 0.1, xi, 0.3 * xi + 0.1 + 0.05) == pytest.approx(0.05, abs=1e-12)
    # sin(2πξ) against 0 on the 101-point grid of [-0.5, 0.5]: sqrt(Σ sin² / 101) = sqrt(50 / 101)
    fine = np.linspace(-0.5, 0.5, 2001)
    assert common_grid_rms(fine, np.sin(2 * np.pi * fine), fine, 0 * fine) == pytest.approx(np.sqrt(50 / 101),
                                                                                             rel=1e-4)
    # only the common range counts; disjoint ranges give None
    assert common_grid_rms(xi, xi, xi + 2.0, xi) is None
    half = xi[xi >= 0]
    assert common_grid_rms(xi, 0 * xi, half, 0 * half + 0.2) == pytest.approx(0.2, abs=1e-12)


def test_table_against_itself_agrees_exactly(aligned, tmp_path):
    m = _metrics(aligned, aligned, tmp_path)
    assert m["density_rms_difference"] == pytest.approx(0.0, abs=1e-12)
    for key in ("max_density", "wall_thickness_um", "orientation_fwhm_deg", "volume_fraction"):
        assert m[key]["difference"] == pytest.approx(0.0, abs=1e-12), key
    assert m["section_angle"]["ks_statistic"] == 0.0
    assert m["section_angle"]["wasserstein_deg"] == pytest.approx(0.0, abs=1e-12)
    assert m["same_structure"] is True


def test_translation_along_the_wall_normal_changes_nothing(aligned, tmp_path):
    """ξ is relative to the wall centre: moving sample and box by 7.5 µm leaves every profile metric."""
    shift = 7.5
    moved = ParticleTable({**aligned.to_dict(), "x": aligned["x"] + shift},
                          meta={"box_um": (BOX[0] + shift, BOX[1] + shift) + BOX[2:], "wavelength_um": LAMBDA})
    m = _metrics(aligned, moved, tmp_path)
    assert m["density_rms_difference"] == pytest.approx(0.0, abs=1e-9)
    assert m["max_density"]["difference"] == pytest.approx(0.0, abs=1e-9)
    assert m["wall_thickness_um"]["difference"] == pytest.approx(0.0, abs=1e-6)
    assert m["tilt"]["wasserstein_deg"] == pytest.approx(0.0, abs=1e-9)


def test_rotation_about_z_shifts_the_section_angle_distribution(aligned, tmp_path):
    """Rotating every normal by α about z adds α to every section angle atan(n_y/n_x): the
    1-Wasserstein distance of a translated distribution is |α|, and with spreads of a few degrees
    the two samples do not overlap, so the KS statistic is 1."""
    alpha = np.radians(20.0)
    n = aligned.normals
    nx = np.cos(alpha) * n[:, 0] - np.sin(alpha) * n[:, 1]
    ny = np.sin(alpha) * n[:, 0] + np.cos(alpha) * n[:, 1]
    turned = aligned.with_columns(nx=nx, ny=ny, nz=n[:, 2])
    m = _metrics(aligned, turned, tmp_path)
    assert m["section_angle"]["wasserstein_deg"] == pytest.approx(20.0, abs=1e-6)
    assert m["section_angle"]["ks_statistic"] == 1.0
    assert m["section_angle"]["n_model"] == m["section_angle"]["n_experiment"] == len(aligned)


# ------------------------------------------------------------------------------- stacks
def test_stack_is_segmented_and_its_voxel_density_matches_the_exact_one(stack_report, aligned):
    out, rep, fraction = stack_report
    assert rep["provenance"]["inputs"]["experiment"]["kind"] == "stack"
    assert rep["provenance"]["inputs"]["experiment"]["voxel_size_um_zyx"] == [0.25, 0.25, 0.25]
    # the segmentation finds about as many platelets as were imaged (touching ones may merge)
    n_seg = rep["summary"]["experiment"]["n_particles"]
    assert 0.9 * len(aligned) <= n_seg <= 1.1 * len(aligned)
    # voxel counts of the thresholded stack against the exact slab volumes of the table, same bins:
    # reference = analytic density of the imaged particles
    # (a stack's density is its voxels'; the same box and bins make the two profiles bin by bin comparable)
    exact = np.array(rep["profile"]["model"]["density"], float)
    voxels = np.array(rep["profile"]["experiment"]["density"], float)
    assert exact.shape == voxels.shape
    assert np.sqrt(np.mean((exact - voxels) ** 2)) < 0.03 * exact.max()
    assert rep["summary"]["experiment"]["density_source"] == "stack voxels"
    assert rep["metrics"]["density_rms_difference"] < 0.03 * exact.max()
    sp = rep["metrics"]["segmented_particles"]
    assert sp["side"] == "experiment" and sp["n_particles"] == n_seg
    # aligned platelets stay aligned through imaging and segmentation (mean tilt ≈ spread, not 57°)
    assert rep["summary"]["experiment"]["tilt_mean_deg"] < 5.0


def test_html_is_self_contained_and_every_figure_loads_in_chromium(stack_report, tmp_path):
    out, rep, _ = stack_report
    html = (out / "report.html").read_text()
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert sorted(rep["figures"]) == pngs
    for required in ("density.png", "orientation.png", "cross_sections.png", "model_network.png",
                     "experiment_tilt.png", "experiment_volume.png"):
        assert required in pngs
    # self-contained: every image is a data URI, nothing is fetched from elsewhere
    import re

    srcs = re.findall(r'<img[^>]*\ssrc="([^"]*)"', html)
    assert len(srcs) == len(pngs) and all(s.startswith("data:image/png;base64,") for s in srcs)
    assert not re.search(r'(src|href)="(https?:|//|file:)', html)
    if chromium_binary() is None:
        pytest.skip("headless Chromium not found (Debian: apt-get install chromium; `make test` installs it)")
    seen = browser_image_check(out / "report.html", tmp_path / "chromium-profile")
    assert seen["total"] == len(pngs), seen["stderr"][-2000:]
    assert seen["bad"] == 0
    assert seen["loaded"] == ["1"] * len(pngs)
    assert sorted(seen["files"]) == pngs


def test_verdict_is_on_the_first_screen_at_1280_by_800(stack_report, tmp_path):
    """Issue 17: the verdict (one sentence, four comparisons) is visible without scrolling in a
    1280 × 800 window (headless Chromium; the page's script writes the verdict's box onto <body>)."""
    out, rep, _ = stack_report
    v = rep["verdict"]
    assert [c["key"] for c in v["comparisons"]] == ["density", "orientation", "structure", "percolation"]
    assert all(c["status"] in ("agree", "disagree", "not compared") and c["tolerance"] for c in v["comparisons"])
    # a table against its own tomography: the density and orientation survive imaging and segmentation
    assert {c["key"]: c["status"] for c in v["comparisons"]}["density"] == "agree"
    assert {c["key"]: c["status"] for c in v["comparisons"]}["orientation"] == "agree"
    html = (out / "report.html").read_text()
    assert html.index('id="verdict"') < html.index("<h2>")  # before every section
    assert v["sentence"] in html
    if chromium_binary() is None:
        pytest.skip("headless Chromium not found (Debian: apt-get install chromium; `make test` installs it)")
    shot = tmp_path / "first_screen.png"
    seen = browser_layout(out / "report.html", tmp_path / "chromium-profile", window=(1280, 800), screenshot=shot)
    a = seen["attrs"]
    assert {"viewport-width", "viewport-height", "verdict-top", "verdict-bottom"} <= set(a), seen["stderr"][-2000:]
    assert a["viewport-width"] >= 1200
    assert 0 <= a["verdict-top"] < a["verdict-bottom"] <= min(800, a["viewport-height"])
    assert a["verdict-right"] <= a["viewport-width"]
    assert shot.stat().st_size > 0


def test_browser_check_detects_a_broken_image(tmp_path):
    """The check itself can fail: a page with one undecodable image reports it."""
    from tomocompare._html import write_html

    if chromium_binary() is None:
        pytest.skip("headless Chromium not found (Debian: apt-get install chromium; `make test` installs it)")
    good = tmp_path / "good.png"
    from matplotlib.figure import Figure

    fig = Figure(figsize=(1, 1))
    fig.savefig(good)
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not a png at all")
    page = write_html(tmp_path / "page.html", "t", [{"title": "s", "images": [(good, "ok"), (bad, "broken")]}])
    seen = browser_image_check(page, tmp_path / "profile")
    assert seen["total"] == 2 and seen["bad"] == 1 and seen["loaded"] == ["1", "0"]


# ------------------------------------------------------------------------------- bad input
def test_missing_or_unknown_inputs_are_one_line_errors_and_leave_nothing(aligned, tmp_path):
    out = tmp_path / "report"
    with pytest.raises(InputError, match="no such file"):
        build_report(tmp_path / "missing.csv", aligned, out)
    notes = tmp_path / "notes.txt"
    notes.write_text("hello")
    with pytest.raises(InputError, match="unknown input format '.txt'"):
        build_report(aligned, notes, out)
    assert not out.exists()
    assert not list(tmp_path.glob(".report*"))  # no temporary folder left behind
    proc = subprocess.run([sys.executable, "-m", "tomocompare.cli", "report", "--model", str(notes),
                           "--experiment", str(notes), "-o", str(out)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "notes.txt" in proc.stderr and "unknown input format" in proc.stderr
    assert not out.exists()


def test_refuses_to_replace_a_folder_that_is_not_a_report(aligned, tmp_path):
    precious = tmp_path / "data"
    precious.mkdir()
    (precious / "keep.txt").write_text("mine")
    with pytest.raises(InputError, match="not an earlier report"):
        build_report(aligned, aligned, precious, render=False)
    assert (precious / "keep.txt").read_text() == "mine"
    # an earlier report is replaced
    build_report(aligned, aligned, tmp_path / "r", render=False)
    build_report(aligned, aligned, tmp_path / "r", render=False)
    assert (tmp_path / "r" / "report.json").exists()


# ------------------------------------------------------------------------------- a real run
@pytest.fixture(scope="session")
def demo(tmp_path_factory):
    return quick_demo(tmp_path_factory)


def test_run_directory_gives_the_dynamics_figures(demo):
    if demo.stages["simulate"] != "done":
        pytest.fail(f"the LAMMPS stage did not run: {demo.stages['simulate']}")
    rdir = demo.report.parent
    rep = json.loads((rdir / "report.json").read_text())
    for name in ("percolation.png", "density_timelapse.png", "engulfed.png"):
        assert name in rep["figures"] and (rdir / name).stat().st_size > 0
    traj = rep["trajectory"]
    t = np.array(traj["time_s"], float)
    assert t.size >= 2 and np.all(np.diff(t) > 0)
    # Δ starts at 0 and the fronts only advance
    delta = np.array(traj["interface_position_um"], float)
    assert delta[0] == pytest.approx(0.0, abs=1e-9) and np.all(np.diff(delta) >= -1e-9)
    # the last engulfed fraction is that of the run's own final table (engulfed / initially present)
    run_meta = json.loads((demo.files["run"] / "run.json").read_text())
    final = analysis.read_particles(demo.files["run"] / "final.csv")
    n0 = final.meta.get("n_initial") or run_meta.get("n_initial") or len(final)
    assert traj["engulfed_fraction"][-1] == pytest.approx(final["engulfed"].sum() / n0, abs=1e-12)
    # λ of the model side is the run's initial front separation (the scene's box along x)
    assert rep["summary"]["model"]["wavelength_um"] == pytest.approx(run_meta["wavelength_um"])
    assert rep["provenance"]["versions"]["numpy"] == np.__version__


# ------------------------------------------------------------------------------- renderings
def test_particle_meshes_have_the_exact_polygonal_volume(aligned):
    """A platelet drawn with a 24-gon rim is a prism of volume π r² t · (24 / 2π) sin(2π / 24);
    a cube mesh is the cube. Any error in placing, scaling or rotating the templates shows here."""
    from tomocompare._render import particle_mesh

    mesh = particle_mesh(aligned, resolution=24)
    polygon = 24 / (2 * np.pi) * np.sin(2 * np.pi / 24)
    assert mesh.volume == pytest.approx(aligned.volumes_um3.sum() * polygon, rel=1e-6)
    cubes = analysis.random_packing("cube", box_um=(0, 20, 0, 20, 0, 20), n=12, radius_mean_um=1.5,
                                    radius_sd_um=0.3, seed=4)
    cm = particle_mesh(cubes)
    assert cm.volume == pytest.approx(float(np.sum((2 * cubes["radius"]) ** 3)), rel=1e-9)
    # every vertex of every cube lies within its bounding sphere
    rows = np.asarray(cm.cell_data["particle"])
    tri = np.asarray(cm.faces).reshape(-1, 4)[:, 1:]
    d = np.linalg.norm(np.asarray(cm.points)[tri] - cubes.centers_um[rows][:, None, :], axis=2)
    assert np.all(d <= cubes.bounding_radius_um[rows][:, None] * (1 + 1e-9))


def test_network_colours_rank_networks_by_size():
    from tomocompare._render import network_colour_index

    idx = network_colour_index([7, 7, 7, 2, 2, -1, 5])
    assert idx[:3].tolist() == [0, 0, 0] and idx[3:5].tolist() == [1, 1] and np.isnan(idx[5]) and idx[6] == 2


def test_offscreen_rendering_draws_the_particles(aligned, tmp_path):
    from matplotlib.image import imread

    from tomocompare._render import render_particles

    path = render_particles(aligned, tmp_path / "r.png", color_by="tilt",
                            scalars=analysis.tilt_deg(aligned.normals, axis="x"), window_size=(320, 240))
    img = imread(path)
    assert img.shape[:2] == (240, 320)
    white = np.all(img[..., :3] > 0.97, axis=2)
    assert 0.05 < 1 - white.mean() < 0.95  # particles on a white background, neither blank nor full


def test_the_segmentations_warnings_become_the_reports_notes():
    # a stack side carries the warnings of its segmentation (tomocompare.segment: regions flagged merged, the
    # table's density against the voxels'); the report lists each, named by side, and a run side adds none
    from types import SimpleNamespace

    from tomocompare.report._sides import segmentation_notes

    run = SimpleNamespace(label="model (LAMMPS)", options={})
    stack = SimpleNamespace(label="synthetic tomography", options={"segmentation_warnings": ["a", "b"]})
    assert segmentation_notes(run, stack) == ["synthetic tomography: segmentation: a",
                                              "synthetic tomography: segmentation: b"]
