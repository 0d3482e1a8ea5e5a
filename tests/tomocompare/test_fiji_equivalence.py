"""What Fiji shows for the same stack: thresholds, per-slice solid fractions, files and Results tables.

Reference: ImageJ 1.53t itself (tests/imagej_runner.py; skipped with the reason when it is not
installed): ``setAutoThreshold("<Method> dark stack")`` then *Convert to Mask*, counted per slice.
"""

import numpy as np
import pytest
import tifffile
from imagej_runner import imagej_thresholds, reference_stacks, run_macro

from analysis import Volume
from tomocompare.profile import DEFAULT_THRESHOLD, measure

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def stacks():
    return reference_stacks()


@pytest.mark.parametrize("name", ["photos8", "faces16", "faces32", "wall16"])
def test_profile_per_slice_fractions_equal_imagej(tmp_path, stacks, name):
    data, vs = stacks[name]
    path = tmp_path / f"{name}.tif"
    tifffile.imwrite(path, data, imagej=True)
    ij_t, ij_f = imagej_thresholds(path, [DEFAULT_THRESHOLD], mask_method=DEFAULT_THRESHOLD)
    r = measure(Volume(data, vs, kind="grayscale"), axis="z", bins=data.shape[0], wavelength=1.0,
                percolation=False, orientation=False)
    assert r.summary["threshold_method"] == DEFAULT_THRESHOLD
    assert r.summary["threshold_value"] == pytest.approx(ij_t[DEFAULT_THRESHOLD], rel=1e-7)
    np.testing.assert_allclose(r.fine["density"], ij_f, rtol=0, atol=1e-6)


@pytest.mark.parametrize("name,kw", [("wall16", {}), ("photos8", {"separation": "none"})])
def test_segment_threshold_equals_imagej_on_the_stack_it_thresholds(tmp_path, stacks, name, kw):
    from tomocompare._intensity import denoise_block
    from tomocompare.segment import DEFAULT_THRESHOLD as SEG_DEFAULT, segment

    data, vs = stacks[name]
    if name == "photos8":
        data = data[:, :96, :96]
    res = segment(Volume(data, vs), progress=False, **kw)
    m = res.meta
    den = denoise_block(data, m["denoise"], m["denoise_strength"], m["noise_sigma"])
    thresholded = den if m["threshold_histogram"] == "denoised" else data
    path = tmp_path / f"{name}_thresholded.tif"
    tifffile.imwrite(path, thresholded, imagej=True)
    ij_t, ij_f = imagej_thresholds(path, [SEG_DEFAULT], mask_method=SEG_DEFAULT)
    assert m["threshold_method"] == SEG_DEFAULT
    assert res.threshold == pytest.approx(ij_t[SEG_DEFAULT], rel=1e-7)
    np.testing.assert_allclose((den >= np.float32(res.threshold)).mean(axis=(1, 2)), ij_f, rtol=0, atol=1e-6)


_RESULTS_MACRO = r"""
open(getArgument());
print("T " + Table.size);
for (i = 0; i < Table.size; i++)
  print("R " + getResultLabel(i) + " " + getResultString("threshold_method", i) + " "
        + d2s(getResult("threshold_value", i), 3) + " " + d2s(getResult("span_x", i), 0));
"""


def test_results_table_opens_in_imagej_with_labels_and_settings(tmp_path, stacks):
    import csv

    from analysis import write_particles
    from tomocompare.cli import main
    from tomocompare.io import write_volume

    data, vs = stacks["wall16"]
    write_volume(Volume(data, vs), tmp_path / "wall.tif")
    from analysis import ParticleTable

    table = ParticleTable({"shape": "sphere", "x": [5.0, 10.0, 15.0], "y": [5.0, 10.0, 15.0], "z": [5.0, 5.0, 5.0],
                           "radius": [2.0] * 3, "thickness": [4.0] * 3, "nx": [1.0] * 3, "ny": [0.0] * 3,
                           "nz": [0.0] * 3}, meta={"box_um": [0, 20, 0, 20, 0, 10]})
    write_particles(table, tmp_path / "spheres.csv")
    res = tmp_path / "res.csv"
    assert main(["profile", str(tmp_path / "wall.tif"), str(tmp_path / "spheres.csv"), "-o", str(tmp_path / "p.csv"),
                 "--results", str(res), "--bins", "10", "--threshold", "Default"]) == 0
    rows = list(csv.DictReader(res.open()))
    # one row per wall; an input with several walls labels them NAME:wallK (three spheres 5 µm apart: three walls)
    assert list(rows[0])[0] == "Label" and rows[0]["Label"] == "wall.tif"
    assert all(r["Label"] == "spheres.csv" or r["Label"].startswith("spheres.csv:wall") for r in rows[1:])
    assert len({r["Label"] for r in rows}) == len(rows)
    assert rows[0]["threshold_method"] == "default" and rows[0]["connectivity"] == "26"
    assert rows[0]["voxel_size_x_um"] == "0.5" and rows[0]["bins"] == "10" and rows[0]["axis"] == "x"
    assert rows[1]["threshold_method"] == "" and rows[1]["contact_tolerance_um"] != ""
    assert {r["span_x"] for r in rows} <= {"0", "1"}  # booleans as ImageJ numbers, not True/False
    lines = run_macro(_RESULTS_MACRO, str(res), tmp_path)
    assert lines[0] == f"T {len(rows)}"
    t_ij, _ = imagej_thresholds(tmp_path / "wall.tif", ["default"])
    assert lines[1].split() == ["R", "wall.tif", "default", f"{t_ij['default']:.3f}", rows[0]["span_x"]]
    assert lines[2].split()[1] == rows[1]["Label"]


_FILES_MACRO = r"""
args = split(getArgument(), "|");
open(args[0]);
print("B " + is("binary"));
open(args[1]);
x = 0; y = 0; toScaled(x, y); getVoxelSize(pw, ph, pd, unit);
print("O " + d2s(x, 6) + " " + d2s(y, 6) + " " + unit);
open(args[2]);
getLut(r, g, b);
print("L " + r[0] + " " + g[0] + " " + b[0] + " " + r[1] + " " + g[1] + " " + b[1]);
"""


def test_files_open_in_imagej_as_binary_calibrated_and_coloured(tmp_path):
    from tomocompare.io import label_lut, write_volume

    mask = np.zeros((3, 8, 9), np.uint8)
    mask[:, 2:5, 3:6] = 1
    write_volume(Volume(mask, 0.5, kind="binary"), tmp_path / "mask.tif")
    write_volume(Volume(np.ones((3, 8, 9), np.uint16), (1.0, 0.25, 0.5), (7.0, 2.0, 3.0)), tmp_path / "grey.tif")
    write_volume(Volume(np.arange(3 * 8 * 9, dtype=np.uint16).reshape(3, 8, 9) % 200, 1.0, kind="labels"),
                 tmp_path / "labels.tif")
    lines = run_macro(_FILES_MACRO, "|".join(str(tmp_path / f) for f in ("mask.tif", "grey.tif", "labels.tif")),
                      tmp_path)
    assert lines[0] == "B 1"  # Fiji's binary commands accept it
    # pixel (0, 0)'s corner is the volume's origin in µm: x0 = 3, y0 = 2
    assert lines[1].split()[1:3] == ["3.000000", "2.000000"] and lines[1].split()[3] in ("micron", "microns", "µm")
    lut = label_lut()
    assert lines[2].split()[1:] == [str(v) for v in (*lut[:, 0], *lut[:, 1])]
