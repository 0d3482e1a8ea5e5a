"""profile at any wall normal, several walls, the sample's boundary (issue 14 acceptance, small sizes).

Synthetic lamellar samples (analysis.lamellar_packing: λ = 11 µm, walls 5 µm, platelets R = 3 µm,
t = 1.5 µm, normals tilted by |N(0, 8°)|) voxelized at 0.5 µm (112³) and rendered as reconstructions:
8-bit, PSF 0.25 µm, noise 0.04, rings (sd 0.02), cupping 0.05, cylindrical field of view. The
reference is the exact table route (slab volumes of the particles over the box, the true normal).
Stacks: ring artefacts and cupping flattened (flatten="radial"), density from the grey values with
the imaging levels (0.2, 0.8 → 51, 204 of 255: the partial-volume estimate; a threshold loses about
8 % of platelets 3 voxels thick, their blurred rims), networks and orientation thresholded at
mid-grey (127.5), the default structure-tensor window (4 voxels = 2 µm, between the platelets'
thickness and radius: smaller windows see the rims and broaden the FWHM, larger ones narrow it).
"""

import csv
import json

import numpy as np
import pytest

import analysis as an
from tomocompare.cli import main
from tomocompare.imaging import synthetic_tomogram
from tomocompare.io import write_volume
from tomocompare.profile import measure
from tomocompare.voxelize import voxelize

L = 56.0
BOX = (0, L, 0, L, 0, L)
LAM, T, R, THICK = 11.0, 5.0, 3.0, 1.5


def _normal(in_plane_deg, out_deg=0.0):
    a, b = np.radians(in_plane_deg), np.radians(out_deg)
    return np.array([np.cos(a) * np.cos(b), np.sin(a) * np.cos(b), np.sin(b)])


def _sample(normal, seed=1):
    table = an.lamellar_packing(box_um=BOX, normal=normal, wavelength_um=LAM, wall_thickness_um=T, seed=seed,
                                margin_um=R + 1, thickness_um=THICK, radius_mean_um=R, radius_sd_um=0.3, spread_deg=8)
    frac = voxelize(table, voxel_size=0.5, box_um=BOX, mode="fraction")
    stack = synthetic_tomogram(frac, psf_sigma_um=0.25, noise_sigma=0.04, bit_depth=8, rings=0.02, cupping=0.05,
                               fov_radius_um=L / 2 - 0.5, seed=seed + 10)
    return table, stack


@pytest.mark.parametrize("in_plane, out", [(0, 0), (30, 0), (45, 0), (20, 35)])
def test_multiwall_stack_matches_exact_table(in_plane, out):
    n = _normal(in_plane, out)
    table, stack = _sample(n)
    assert stack.data.dtype == np.uint8
    ref = measure(table, axis=n, bins=20, percolation=False, roi_um=BOX).summary
    got = measure(stack, axis="auto", bins=20, percolation=False, fov="auto", threshold=127.5, flatten="radial",
                  density="grey", grey_levels=(51, 204)).summary  # the default structure-tensor window
    assert got["n_walls"] >= 4
    assert an.axial_angle_deg(got["wall_normal"], n) < 2.0
    assert got["wall_normal_uncertainty_deg"] is not None and got["wall_normal_uncertainty_deg"] < 2.0
    assert got["wavelength_um"] == pytest.approx(LAM, rel=0.03)
    assert got["max_density"] == pytest.approx(ref["max_density"], abs=0.03)
    assert got["orientation_fwhm_deg"] == pytest.approx(ref["orientation_fwhm_deg"], abs=3.0)
    assert len(got["walls"]) == got["n_walls"] and got["wavelength_sd_um"] is not None


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("in_plane, out", [(0, 0), (30, 0), (45, 0), (20, 35)])
def test_default_route_max_density_on_an_artefacted_stack(in_plane, out, seed):
    """``profile STACK --axis auto --fov auto`` and nothing else (80³: the box 40 µm, 3–5 walls, three draws):
    normal, λ and the walls' peak density against the exact table value (issue 14's targets). The default
    flattens rings and cupping (a cylindrical field of view was found) and thresholds at the midpoint of the
    sample's histogram; the peak is that of the walls' pooled profile (solid over sample volume across walls).
    Measured here: −0.027…+0.023 (seed 2 at 0°: −0.027, of which −0.025 is the field of view's own sample,
    the exact voxel field within the same disk against the table over the box). Unweighted means of the walls
    were −0.026…+0.024 on these scenes and −0.048 on a fourth draw."""
    n = _normal(in_plane, out)
    box, table, frac, stack = _small_sample(n, seed=seed)
    ref = measure(table, axis=n, bins=20, percolation=False, orientation=False, roi_um=box).summary
    got = measure(stack, axis="auto", bins=20, percolation=False, orientation=False, fov="auto").summary
    assert got["threshold_method"] == "midpoint" and got["flatten"] == "radial"
    assert 51 < got["threshold_value"] < 204  # between the imaging levels of matrix and solid
    assert an.axial_angle_deg(got["wall_normal"], n) < 2.0
    assert got["wavelength_um"] == pytest.approx(LAM, rel=0.03)
    assert got["max_density"] == pytest.approx(ref["max_density"], abs=0.03)


@pytest.mark.parametrize("in_plane, out", [(0, 0), (30, 0), (45, 0), (20, 35)])
def test_default_route_meets_every_target_at_112(in_plane, out):
    """The default route at 112³ (box 56 µm, 5–7 walls) on a draw the explicit-route test above does not use
    (seed 2): normal within 2°, λ within 3 %, the walls' peak density within 0.03 and the FWHM within 3° of
    the exact table's (measured: Δ max density −0.011…+0.014, Δ FWHM −1.7…+2.0° over seeds 1–3)."""
    n = _normal(in_plane, out)
    table, stack = _sample(n, seed=2)
    ref = measure(table, axis=n, bins=20, percolation=False, roi_um=BOX).summary
    got = measure(stack, axis="auto", bins=20, percolation=False, fov="auto").summary
    assert got["n_walls"] >= 4
    assert an.axial_angle_deg(got["wall_normal"], n) < 2.0
    assert got["wavelength_um"] == pytest.approx(LAM, rel=0.03)
    assert got["max_density"] == pytest.approx(ref["max_density"], abs=0.03)
    assert got["orientation_fwhm_deg"] == pytest.approx(ref["orientation_fwhm_deg"], abs=3.0)


def test_default_flatten_follows_the_field_of_view():
    """Flattened by default when a cylindrical field of view is found (``fov="auto"``), never with
    ``flatten="none"``, and not without a field of view; the summary says which."""
    from tomocompare._sample_mask import default_flatten, prepare_stack

    box, table, frac, stack = _small_sample(_normal(30))
    flat, _, info = prepare_stack(stack, fov="auto")
    assert info["flatten"] == "radial" and flat.data.dtype == np.float32 and "radial_flatten" in flat.meta
    kept, _, info = prepare_stack(stack, fov="auto", flatten="none")
    assert info["flatten"] is None and kept.data is stack.data
    cut = an.Volume(np.ascontiguousarray(stack.data[:, 14:66, 14:66]), 0.5, kind="grayscale")  # no constant outside
    assert prepare_stack(cut, fov="auto")[2]["flatten"] is None
    assert prepare_stack(stack, roi_um=(7, 33, 7, 33, 0, 40))[2]["flatten"] is None  # no fov asked
    assert default_flatten(None, frac, {"fov": {"radius_um": 19.5, "reason": None}}) is None  # not grayscale
    kw = dict(axis="auto", bins=20, percolation=False, orientation=False, fov="auto")
    assert measure(stack, **kw).summary["flatten"] == "radial"
    assert measure(stack, **kw, flatten="none").summary["flatten"] is None


def test_table_auto_normal_and_walls():
    n = _normal(30)
    table = an.lamellar_packing(box_um=BOX, normal=n, wavelength_um=LAM, wall_thickness_um=T, seed=3,
                                thickness_um=THICK, radius_mean_um=R, radius_sd_um=0.3)
    r = measure(table, axis="auto", wavelength="auto", bins=20, percolation=False)
    s = r.summary
    assert an.axial_angle_deg(s["wall_normal"], n) < 1.0
    assert s["wavelength_um"] == pytest.approx(LAM, rel=0.02)
    complete = [w for w in s["walls"] if w["complete"]]
    assert len(complete) >= 4 and abs(np.median([w["thickness_um"] for w in complete]) - T) < 1.0
    assert r.walls["density"].shape == (len(complete), 20) and np.isfinite(r.walls["mean"]).all()


def test_fov_mask_makes_densities_fractions_of_the_sample():
    n = _normal(0)
    table, stack = _sample(n, seed=2)
    whole = measure(stack, axis=n, bins=20, percolation=False, orientation=False, threshold=127.5).summary
    fov = measure(stack, axis=n, bins=20, percolation=False, orientation=False, threshold=127.5, fov="auto").summary
    # outside the field of view the stack is 0 (never solid): over the box the fraction is diluted by
    # the corners, over the sample it is not
    area = np.pi * (L / 2 - 0.5) ** 2 / L**2
    assert whole["volume_fraction"] == pytest.approx(fov["volume_fraction"] * area, rel=0.05)
    assert fov["field_of_view"]["radius_um"] == pytest.approx(L / 2 - 0.5, abs=0.5)
    # the same disk as an explicit mask, and an ROI inside it
    ny = stack.shape[1]
    yy, xx = np.mgrid[:ny, :ny]
    disk = ((yy + 0.5 - ny / 2) ** 2 + (xx + 0.5 - ny / 2) ** 2) * 0.25 <= (L / 2 - 2) ** 2
    mask = np.broadcast_to(disk, stack.shape)
    m = measure(stack, axis=n, bins=20, percolation=False, orientation=False, threshold=127.5, mask=mask).summary
    assert m["volume_fraction"] == pytest.approx(fov["volume_fraction"], rel=0.03)
    # a band in the middle (roi ∧ field of view), where cupping darkens the stack: the flattened
    # partial-volume walls agree with the whole field of view's and with the table's (exact, over the box)
    kw = dict(axis=n, bins=20, percolation=False, orientation=False, flatten="radial", density="grey",
              grey_levels=(51, 204), fov="auto")
    band = measure(stack, **kw, roi_um=(0, L, 16, 40, 0, L)).summary
    flat = measure(stack, **kw).summary
    ref = measure(table, axis=n, bins=20, percolation=False, orientation=False, roi_um=BOX).summary
    assert band["max_density"] == pytest.approx(flat["max_density"], abs=0.03)
    assert flat["volume_fraction"] == pytest.approx(ref["volume_fraction"], rel=0.06)


def test_radial_flatten_removes_rings_and_cupping():
    from tomocompare._sample_mask import radial_flatten

    frac = an.Volume(np.zeros((8, 64, 64), np.float32), 0.5, kind="fraction")
    img = synthetic_tomogram(frac, bit_depth=32, rings=0.03, cupping=0.1, seed=0)
    assert float(np.ptp(img.data)) > 0.1
    flat = radial_flatten(img)
    assert float(np.ptp(flat.data)) < 0.01  # the mode of a histogram of ~256 bins: residual under 1e-2


def test_fov_auto_refuses_uniform_regions():
    from tomocompare._sample_mask import fov_cylinder

    data = np.zeros((4, 32, 32), np.float32)
    data[:, :, 10:14] = 1  # a wall along z: its ice columns are constant, but bound no disk
    f = fov_cylinder(an.Volume(data, 1.0, kind="fraction"))
    assert f["mask_yx"] is None and "circular" in f["reason"]


def test_cli_profile_auto_fov(tmp_path):
    n = _normal(45)
    table, stack = _sample(n, seed=5)
    write_volume(stack, tmp_path / "s.tif")
    out = tmp_path / "p.csv"
    rc = main(["profile", str(tmp_path / "s.tif"), "-o", str(out), "--axis", "auto", "--fov", "auto",
               "--threshold", "127.5", "--bins", "20", "--json", str(tmp_path / "s.json"),
               "--results", str(tmp_path / "r.csv")])
    assert rc == 0
    s = json.loads((tmp_path / "s.json").read_text())
    for k in ("wall_normal", "wall_normal_uncertainty_deg", "n_walls", "wavelength_um", "wavelength_sd_um", "walls"):
        assert k in s
    assert an.axial_angle_deg(s["wall_normal"], n) < 2.0
    rows = list(csv.DictReader(open(tmp_path / "r.csv")))
    assert len(rows) == s["n_walls"] and {"wall", "wall_normal_x", "wall_complete"} <= set(rows[0])
    walls = list(csv.DictReader(open(tmp_path / "p_walls.csv")))
    assert len(walls) == 20 and "density_mean" in walls[0] and "density_sd" in walls[0]
    # a vector normal, and errors with one line
    assert main(["profile", str(tmp_path / "s.tif"), "-o", str(out), "--axis", "1,1,0", "--threshold", "127.5"]) == 0
    assert main(["profile", str(tmp_path / "s.tif"), "-o", str(out), "--axis", "1,1"]) != 0


def test_imaging_fov_rings_cupping():
    frac = an.Volume(np.full((4, 40, 40), 0.5, np.float32), 0.5, kind="fraction")
    plain = synthetic_tomogram(frac, bit_depth=8, noise_sigma=0.02, seed=4)
    img = synthetic_tomogram(frac, bit_depth=8, noise_sigma=0.02, rings=0.02, cupping=0.05, fov_radius_um=8.0, seed=4)
    assert img.data.dtype == np.uint8
    yy, xx = np.mgrid[:40, :40]
    r = np.hypot((yy + 0.5) * 0.5 - 10, (xx + 0.5) * 0.5 - 10)
    assert np.all(img.data[:, r > 8.0] == 0)  # constant outside the field of view
    centre = img.data[:, r < 1].astype(float).mean() - plain.data[:, r < 1].astype(float).mean()
    assert centre == pytest.approx(-0.05 * 255, abs=0.03 * 255)  # cupping darkens the axis (± the rings there)
    again = synthetic_tomogram(frac, bit_depth=8, noise_sigma=0.02, rings=0.02, cupping=0.05, fov_radius_um=8.0, seed=4)
    assert np.array_equal(img.data, again.data)
    assert img.meta["imaging"]["fov_radius_um"] == 8.0


def _small_sample(normal, size=40.0, seed=1):
    """The default-route test's scene (80³: box 40 µm, 3–5 walls), rendered with every artefact."""
    box = (0, size, 0, size, 0, size)
    table = an.lamellar_packing(box_um=box, normal=normal, wavelength_um=LAM, wall_thickness_um=T, seed=seed,
                                margin_um=R + 1, thickness_um=THICK, radius_mean_um=R, radius_sd_um=0.3, spread_deg=8)
    frac = voxelize(table, voxel_size=0.5, box_um=box, mode="fraction")
    stack = synthetic_tomogram(frac, psf_sigma_um=0.25, noise_sigma=0.04, bit_depth=8, rings=0.02, cupping=0.05,
                               fov_radius_um=size / 2 - 0.5, seed=seed + 10)
    return box, table, frac, stack


@pytest.mark.parametrize("in_plane, out", [(30, 0), (20, 35)])
def test_grey_density_levels_measured_in_the_field_of_view(in_plane, out):
    """``profile STACK --axis auto --fov auto --density grey`` without ``--grey-levels``: the levels come from the
    sample's voxels (the zeros outside the field of view are not the matrix: measured over the whole stack the
    matrix level was ≈ 1–5 of 255 and the solid level the blurred surface shell, max density +0.18 and +0.27 here).
    References: the exact table (max density within 0.03, the issue's target) and the grey values of the voxels
    the voxelization says are matrix (fraction 0, ≥ 3 voxels from any solid) inside the field of view: the
    measured matrix level is within 5 % of the contrast of their mean (the level is measured beyond the walls'
    gaps, where cupping darkens less: a few grey levels high)."""
    from scipy import ndimage as ndi

    from tomocompare._sample_mask import sample_mask

    n = _normal(in_plane, out)
    box, table, frac, stack = _small_sample(n)
    ref = measure(table, axis=n, bins=20, percolation=False, orientation=False, roi_um=box).summary
    got = measure(stack, axis="auto", bins=20, percolation=False, orientation=False, fov="auto",
                  density="grey").summary
    assert got["density_source"] == "grey"
    assert got["max_density"] == pytest.approx(ref["max_density"], abs=0.03)
    smask, _ = sample_mask(stack, fov="auto")
    matrix = smask & (ndi.distance_transform_cdt(np.asarray(frac.data) == 0, metric="chessboard") >= 3)
    b_true = float(np.asarray(stack.data, float)[matrix].mean())
    contrast = got["grey_foreground"] - got["grey_background"]
    assert abs(got["grey_background"] - b_true) < 0.05 * contrast
    assert not any("cylindrical reconstruction" in w for w in got["warnings"])


def test_grey_levels_within_the_sample_match_the_stack_cut_to_it():
    """Levels measured within a sample (field of view ∧ ROI) of the whole stack against those of the stack cut to
    that ROI (no mask): the same voxels, so the same levels up to the particles beyond the cut, which the
    whole stack still sees (within 2 % of the contrast; the whole-stack levels before this were off by ≈ 25 %).
    The field of view would flatten the stack by default; the cut has none, so both are measured unflattened."""
    n = _normal(30)
    box, table, frac, stack = _small_sample(n)
    kw = dict(axis="auto", bins=20, percolation=False, orientation=False, density="grey")
    roi = (7.0, 33.0, 7.0, 33.0, 0.0, 40.0)  # inside the field of view (r = 19.5 µm about 20, 20)
    inside = measure(stack, fov="auto", roi_um=roi, flatten="none", **kw).summary  # the same voxels: not flattened
    cut = an.Volume(np.ascontiguousarray(stack.data[:, 14:66, 14:66]), 0.5, origin_um=(0.0, 7.0, 7.0),
                    kind="grayscale")
    alone = measure(cut, **kw).summary
    assert inside["sample_fraction"] == pytest.approx(52 * 52 / 80**2)
    contrast = alone["grey_foreground"] - alone["grey_background"]
    assert inside["grey_background"] == pytest.approx(alone["grey_background"], abs=0.02 * contrast)
    assert inside["grey_foreground"] == pytest.approx(alone["grey_foreground"], abs=0.02 * contrast)
    assert inside["max_density"] == pytest.approx(alone["max_density"], abs=0.01)


def test_cylindrical_stack_without_fov_warns_and_keeps_the_result(tmp_path, capsys):
    """A field of view that was not asked for is said once (summary and stderr), the numbers unchanged."""
    from tomocompare._sample_mask import fov_not_given_note

    box, table, frac, stack = _small_sample(_normal(0))
    kw = dict(axis="x", bins=20, percolation=False, orientation=False, threshold=127.5)
    s = measure(stack, **kw).summary
    notes = [w for w in s["warnings"] if "cylindrical reconstruction" in w]
    assert len(notes) == 1 and "--fov auto" in notes[0]
    # the same numbers as the note's own absence would give: densities over the whole box (the zeros dilute them)
    inside = measure(stack, **kw, fov="auto").summary
    assert not any("cylindrical reconstruction" in w for w in inside["warnings"])
    area = np.pi * 19.5**2 / 40.0**2
    assert s["volume_fraction"] == pytest.approx(inside["volume_fraction"] * area, rel=0.05)
    assert fov_not_given_note(stack, fov="none") is None
    assert fov_not_given_note(stack, roi_um=(10, 30, 10, 30, 0, 40)) is None  # an ROI inside the disk
    plain = an.Volume(np.asarray(frac.data), 0.5, kind="fraction")  # no constant outside a disk
    assert fov_not_given_note(plain) is None
    write_volume(stack, tmp_path / "s.tif")
    assert main(["profile", str(tmp_path / "s.tif"), "-o", str(tmp_path / "p.csv"), "--axis", "x",
                 "--threshold", "127.5", "--bins", "20"]) == 0
    err = [ln for ln in capsys.readouterr().err.splitlines() if "cylindrical reconstruction" in ln]
    assert len(err) == 1 and err[0].startswith("tomocompare profile: warning:")


def test_walls_route_beyond_the_budget_is_refused_in_one_line_and_the_named_axis_still_runs(tmp_path, capsys):
    """The walls route reads a stack whole: beyond a quarter of ``--memory-limit`` it says so (exit 2, nothing
    written) instead of exhausting the memory; the named-axis route goes block by block under the same budget."""
    _, stack = _sample(_normal(30), seed=2)
    write_volume(stack, tmp_path / "s.tif")
    limit = f"{4 * stack.data.nbytes // 2 - 1}"  # the stack is twice a quarter of this budget
    out = tmp_path / "p.csv"
    for extra in (["--axis", "auto"], ["--axis", "x", "--fov", "auto"], ["--axis", "1,1,0"]):
        capsys.readouterr()
        rc = main(["profile", str(tmp_path / "s.tif"), "-o", str(out), "--memory-limit", limit, *extra])
        err = capsys.readouterr().err.strip()
        assert rc == 2 and not out.exists()
        assert len(err.splitlines()) == 1 and "s.tif" in err and "reads the stack whole" in err
    assert main(["profile", str(tmp_path / "s.tif"), "-o", str(out), "--memory-limit", limit, "--axis", "x",
                 "--threshold", "127.5"]) == 0
    assert out.exists()
