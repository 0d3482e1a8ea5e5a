"""tomocompare demo: the whole pipeline at reduced size, its outputs checked against their inputs,
and the README's promises (``make demo``/``make test`` first, every subcommand documented)."""

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from report_fixtures import quick_demo

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def demo(tmp_path_factory):
    return quick_demo(tmp_path_factory)


def test_quick_demo_runs_every_stage_end_to_end(demo):
    assert demo.stages == {"simulate": "done", "voxelize": "done", "imaging": "done", "report": "done"}
    for role in ("run", "model_fraction", "experiment", "report", "summary"):
        assert Path(demo.files[role]).exists(), role
    assert demo.report.name == "report.html" and demo.report.stat().st_size > 0
    summary = demo.files["summary"].read_text()
    assert str(demo.report) in summary


def test_demo_stack_is_calibrated_and_spans_the_simulation_box(demo):
    from tomocompare.io import read_volume

    run = json.loads((demo.files["run"] / "run.json").read_text())
    stack = read_volume(demo.files["experiment"])  # no voxel size given: the TIFF's ImageJ calibration
    assert stack.voxel_size_um == pytest.approx((0.25, 0.25, 0.25))
    x0, x1, y0, y1, z0, z1 = run["box_um"]
    # the grid covers the final box in whole voxels: ceil(extent / voxel) per axis (z, y, x)
    expected = tuple(int(np.ceil((hi - lo) / 0.25 - 1e-9)) for lo, hi in ((z0, z1), (y0, y1), (x0, x1)))
    assert stack.shape == expected
    assert stack.data.dtype == np.uint16


def test_demo_report_compares_the_run_with_its_own_tomography(demo):
    rep = json.loads((demo.report.parent / "report.json").read_text())
    inputs = rep["provenance"]["inputs"]
    assert inputs["model"]["kind"] == "run" and inputs["experiment"]["kind"] == "stack"
    run = json.loads((demo.files["run"] / "run.json").read_text())
    final = run["n_bodies"] if "n_bodies" in run else None
    # both sides on the same λ: the run's initial front separation
    assert rep["summary"]["model"]["wavelength_um"] == pytest.approx(run["wavelength_um"])
    assert rep["summary"]["experiment"]["wavelength_um"] == pytest.approx(run["wavelength_um"])
    # the stack is the model seen through the imaging model: its thresholded voxels reproduce the
    # exact density profile of the particles closely (reference: exact slab volumes of the run)
    assert rep["summary"]["experiment"]["density_source"] == "stack voxels"
    assert rep["metrics"]["density_rms_difference"] < 0.03 * rep["summary"]["model"]["max_density"]
    assert rep["metrics"]["segmented_particles"]["side"] == "experiment"
    # segmentation recovers most platelets (touching ones may merge, none are invented twice over)
    n_model, n_seg = rep["summary"]["model"]["n_particles"], rep["summary"]["experiment"]["n_particles"]
    if final is not None:
        assert n_model == final
    assert 0.6 * n_model <= n_seg <= 1.2 * n_model


def test_demo_cli_rejects_a_file_as_output_in_one_line(tmp_path):
    f = tmp_path / "taken"
    f.write_text("x")
    proc = subprocess.run([sys.executable, "-m", "tomocompare.cli", "demo", "-o", str(f), "--quick"],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "is a file, not replaced" in proc.stderr


def test_readme_shows_make_demo_and_make_test_first_then_every_subcommand():
    from tomocompare.cli import build_parser

    text = (ROOT / "README.md").read_text()
    first_block = re.search(r"```[a-z]*\n(.*?)```", text, re.S).group(1).split()
    assert first_block == ["make", "demo", "make", "test"]
    makefile = (ROOT / "Makefile").read_text()
    assert re.search(r"^demo:", makefile, re.M) and re.search(r"^test:", makefile, re.M)
    parser = build_parser()
    names = [n for a in parser._subparsers._group_actions for n in a.choices]
    for name in names:
        assert f"tomocompare {name}" in text, f"README has no CLI reference for {name}"
