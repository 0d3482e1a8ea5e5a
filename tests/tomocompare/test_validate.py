"""validate-model: the study's cases through the toolkit, every study number in VALIDATION.md."""

import json

import pytest

from tomocompare.cli import main
from tomocompare.validate import STUDY, parse_change, parse_changes, validate_model


def test_fronts_above_the_critical_velocity_engulf_and_the_report_holds_every_study_number(tmp_path):
    """φ 0.18 at 40 µm/s > v_c = 35 µm/s in a 0.3-scale box: an isolated body cannot be pushed faster than v_c,
    so the suspension is engulfed where the fronts meet it — the study's class at 40 µm/s (Fig. 4)."""
    v = validate_model(tmp_path / "val", scale=0.3, seeds=(1,), cubes=False, grid_velocities_um_s=(40.0,),
                       grid_volume_fractions=(0.18,), compare=[("model.drag", "stokes")], n_workers=1,
                       log=lambda *a: None)
    text = v.report.read_text()
    assert "| 0.18 | 40 | engulfed | engulfed |" in text and "1 of 1 grid points agree" in text
    for name, (ref, tol, _) in STUDY.items():  # every number of the study, with its value and tolerance
        assert f"| {name} | {ref:g} | ±{tol:g} |" in text
        assert f"| {name} | {ref:g} ± {tol:g} | " in text  # and in the table of every interpretation
    # the interpretation's own column and grid: an isolated body is engulfed above v_c whatever the drag
    assert "| quantity | study | defaults | `model.drag=stokes` |" in text
    assert "| Fig. 4 points agreeing on every seed | all | 1 of 1 | 1 of 1 |" in text
    # counted one window before or after the jam: a run that never jammed keeps its class
    assert "## When the 30 % is counted" in text
    assert "| defaults | 1 of 1 (median engulfed —) | 1 of 1 (median engulfed —) | 1 of 1 (median engulfed —) |" in text
    res = json.loads((tmp_path / "val" / "validation.json").read_text())
    point = res["grid"]["phi=0.18,v=40"][0]
    assert point["structure"] == "engulfed" and point["engulfed_fraction"] > 0.3
    assert (tmp_path / "val" / "validation_profiles.png").stat().st_size > 0


def test_compare_values_are_parsed_as_toml():
    assert parse_change("model.thermal_noise=on") == ("model.thermal_noise", "on")
    assert parse_change("fronts.speed_um_s = 12.5") == ("fronts.speed_um_s", 12.5)
    assert parse_change('model.engulfment="sphere"') == ("model.engulfment", "sphere")
    assert parse_changes("model.drag=stokes+model.lateral_boundaries=periodic") == {
        "model.drag": "stokes", "model.lateral_boundaries": "periodic"}
    assert parse_changes("integration.timestep_s=1e+5") == {"integration.timestep_s": 1e5}  # '+' in a value


@pytest.mark.parametrize("argv, words", [(["--scale", "0"], "--scale"), (["--seeds", "0"], "--seeds"),
                                         (["--compare", "nodot=1"], "SECTION.KEY=VALUE")])
def test_bad_options_are_one_line_exit_2(tmp_path, capsys, argv, words):
    assert main(["validate-model", "-o", str(tmp_path / "v"), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0]
    assert not (tmp_path / "v").exists()
