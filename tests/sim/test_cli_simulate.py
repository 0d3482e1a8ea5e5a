import json

from tomocompare.cli import main

TINY = """name = "tiny-cli"
seed = 2
[particles]
shape = "sphere"
n = 20
[box]
size_um = [8.0, 8.0, 8.0]
[fronts]
speed_um_s = 20.0
[model]
temperature_K = 0.0
[output]
frame_interval_s = 0.004
[stop]
max_time_s = 0.012
"""


def test_simulate_cli_runs_and_resumes(tmp_path, capsys):
    scene = tmp_path / "tiny.toml"
    scene.write_text(TINY)
    out = tmp_path / "run"
    assert main(["simulate", str(scene), "-o", str(out), "--max-steps", "200"]) == 0
    assert "interrupted" in capsys.readouterr().out
    assert main(["simulate", str(scene), "-o", str(out), "--resume"]) == 0
    assert "complete" in capsys.readouterr().out
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "complete" and (out / "final.csv").exists()


def test_simulate_cli_bad_input_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[fronts]\nspeed_um_s = -5\n")
    assert main(["simulate", str(bad), "-o", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "speed_um_s" in err and len(err.strip().splitlines()) == 1
    assert main(["simulate", "--preset", "nope", "-o", str(tmp_path / "r")]) == 2


def test_simulate_cli_list_presets(capsys):
    assert main(["simulate", "--list-presets"]) == 0
    assert "platelets-18-15" in capsys.readouterr().out


def test_simulate_cli_failed_run_exit_1(tmp_path, capsys):
    scene = tmp_path / "blow.toml"
    scene.write_text(TINY.replace("[model]", "[integration]\nmass_scale = 1.0\ntimestep_s = 5e-5\nstability_check = false\n[model]")
                     .replace("n = 20", "n = 60"))
    code = main(["simulate", str(scene), "-o", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code == 1 and "step" in err, err


def test_simulate_cli_refuses_unstable_timestep_exit_2(tmp_path, capsys):
    """dt above the momentum relaxation time m·f/γ is refused before LAMMPS starts (one line, exit 2)."""
    scene = tmp_path / "unstable.toml"
    scene.write_text(TINY.replace("[model]", "[integration]\nmass_scale = 1.0\ntimestep_s = 5e-5\n[model]"))
    code = main(["simulate", str(scene), "-o", str(tmp_path / "r")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "timestep_s" in err and "\n" not in err, err
