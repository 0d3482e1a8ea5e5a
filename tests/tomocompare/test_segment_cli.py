"""``tomocompare segment`` on real files: a good run, and bad input → one line, exit 2, no outputs."""

import numpy as np
import pytest
import tifffile

from analysis import ParticleTable, Volume, read_particles
from tomocompare.cli import main
from tomocompare.imaging import synthetic_tomogram
from tomocompare.io import read_volume, write_volume
from tomocompare.voxelize import voxelize


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    table = ParticleTable({"shape": "platelet", "x": [2.0, 5.0], "y": [2.5, 2.5], "z": [2.5, 2.5],
                           "radius": [1.6, 1.5], "thickness": [0.8, 0.8], "nx": [1, 0.2], "ny": [0, 1],
                           "nz": [0, 0.1]})
    frac = voxelize(table, voxel_size=0.1, box_um=(0, 7, 0, 5, 0, 5), mode="fraction")
    img = synthetic_tomogram(frac, psf_sigma_um=0.1, noise_sigma=0.06, bit_depth=16, seed=1)
    path = tmp_path_factory.mktemp("stack") / "stack.tif"
    write_volume(img, path)
    return path, table


def _run(capsys, argv):
    code = main(argv)
    err = capsys.readouterr().err.strip()
    return code, err


def test_segment_writes_table_and_labels(stack, tmp_path, capsys):
    path, truth = stack
    out, lab = tmp_path / "p.csv", tmp_path / "labels.tif"
    code, err = _run(capsys, ["segment", str(path), "-o", str(out), "--labels", str(lab), "--threshold", "midpoint"])
    assert code == 0, err
    t = read_particles(out)
    assert len(t) == 2
    assert {"volume_um3", "touches_edge"} <= set(t.columns)
    order = np.argsort(t["x"])
    np.testing.assert_allclose(t.centers_um[order], truth.centers_um, atol=0.05)
    np.testing.assert_allclose(t["volume_um3"][order], truth.volumes_um3, rtol=0.08)
    labels = read_volume(lab)
    assert labels.kind == "labels" and labels.voxel_size_um == pytest.approx((0.1, 0.1, 0.1))
    assert set(np.unique(labels.data)) == {0, 1, 2}


def _assert_failed(capsys, argv, tmp_path, *words):
    code, err = _run(capsys, argv)
    assert code == 2
    assert len(err.splitlines()) == 1, err
    for w in words:
        assert w in err, err
    assert not (tmp_path / "out.csv").exists() and not (tmp_path / "lab.tif").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary leftovers


def _argv(path, tmp_path, *extra):
    return ["segment", str(path), "-o", str(tmp_path / "out.csv"), "--labels", str(tmp_path / "lab.tif"), *extra]


def test_truncated_tiff(stack, tmp_path, capsys):
    bad = tmp_path / "truncated.tif"
    raw = stack[0].read_bytes()
    bad.write_bytes(raw[: len(raw) // 3])
    _assert_failed(capsys, _argv(bad, tmp_path), tmp_path, "truncated.tif")


def test_corrupt_tiff(tmp_path, capsys):
    bad = tmp_path / "corrupt.tif"
    bad.write_bytes(b"II*\x00" + bytes(range(256)) * 4)
    _assert_failed(capsys, _argv(bad, tmp_path, "--voxel-size", "1"), tmp_path, "corrupt.tif", "cannot read TIFF")


def test_2d_image(tmp_path, capsys):
    p = tmp_path / "flat.tif"
    tifffile.imwrite(p, np.zeros((20, 20), np.uint8))
    _assert_failed(capsys, _argv(p, tmp_path, "--voxel-size", "1"), tmp_path, "flat.tif", "2D")


def test_rgb_stack(tmp_path, capsys):
    p = tmp_path / "rgb.tif"
    tifffile.imwrite(p, np.zeros((4, 20, 20, 3), np.uint8), photometric="rgb")
    _assert_failed(capsys, _argv(p, tmp_path, "--voxel-size", "1"), tmp_path, "rgb.tif", "RGB")


def test_constant_image(tmp_path, capsys):
    p = tmp_path / "const.tif"
    write_volume(Volume(np.full((5, 10, 10), 7, np.uint16), 0.5), p)
    _assert_failed(capsys, _argv(p, tmp_path), tmp_path, "const.tif", "constant image")


def test_nan_in_float_stack(tmp_path, capsys):
    data = np.random.default_rng(0).random((6, 10, 10)).astype(np.float32)
    data[3, 4, 4] = np.inf
    p = tmp_path / "nan.tif"
    write_volume(Volume(data, 0.5), p)
    _assert_failed(capsys, _argv(p, tmp_path), tmp_path, "nan.tif", "slice 3", "not finite")


def test_voxel_size_zero(stack, tmp_path, capsys):
    # refused while parsing (issue 15: option values are checked before any file is read), naming the option
    _assert_failed(capsys, _argv(stack[0], tmp_path, "--voxel-size", "0"), tmp_path, "--voxel-size", "> 0")


def test_unknown_output_format_is_refused_before_any_work(stack, tmp_path, capsys):
    code, err = _run(capsys, ["segment", str(stack[0]), "-o", str(tmp_path / "out.xlsx")])
    assert code == 2 and "particle-table format" in err


def test_segment_prints_the_fit_and_density_warnings_one_line_each(tmp_path, capsys):
    # a T of two platelets left as one region (no separation): its moment cylinder exceeds its voxels, so the
    # region is flagged merged and shrunk, and its cylinder, centred in the T's hollow, sticks out of the
    # voxels across x: both checks warn on stderr, one line each, and the table is still written
    t = ParticleTable({"shape": "platelet", "x": [1.5, 3.35], "y": [3.0, 3.0], "z": [3.0, 3.0], "radius": [2.0, 1.6],
                       "thickness": [0.5, 0.5], "nx": [1, 0], "ny": [0, 0], "nz": [0, 1]})
    img = synthetic_tomogram(voxelize(t, voxel_size=0.1, box_um=(0, 6, 0, 6, 0, 6), mode="fraction"),
                             psf_sigma_um=0.1, noise_sigma=0.06, bit_depth=16, seed=3)
    path = tmp_path / "t.tif"
    write_volume(img, path)
    code, err = _run(capsys, ["segment", str(path), "-o", str(tmp_path / "p.csv"), "--separation", "none",
                              "--threshold", "midpoint"])
    assert code == 0, err
    lines = [w for w in err.splitlines() if w.startswith("warning: ")]
    assert any("1 of 1 regions are not one whole disk" in w for w in lines), err
    assert any("density exceeds the voxels'" in w and "across x" in w for w in lines), err
    assert len(read_particles(tmp_path / "p.csv")) == 1
