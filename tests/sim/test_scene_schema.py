"""The scene schema declared once (sim.scene.SCHEMA): defaults, validation, reference text, version, migration."""

import json
import tomllib

import pytest

import sim
from analysis import InputError
from sim import scene as S
from tests.sim.test_faults import _scene_dict


def test_defaults_reference_and_validation_come_from_the_one_table():
    keys = {(k.section, k.name) for k in S.SCHEMA}
    flat = {(sec if isinstance(v, dict) else None, k if isinstance(v, dict) else sec)
            for sec, v in S.DEFAULTS.items() for k in (v if isinstance(v, dict) else [sec])}
    assert flat == keys  # DEFAULTS is the table's defaults, nothing else
    for key in S.SCHEMA:
        if key.kind != "bodies" and key.name != "schema_version":
            assert f" {key.name} = " in S.__doc__  # every key in the TOML reference
    reference = tomllib.loads("\n".join(line[4:] for line in S.schema_reference().splitlines()))
    assert sim.load_scene(reference).params == sim.load_scene({}).params  # the reference is the defaults


def test_every_scene_carries_the_schema_version_and_round_trips():
    scene = sim.preset("small")
    assert scene.params["schema_version"] == sim.SCHEMA_VERSION == S.SCHEMA_VERSION
    text = S.scene_to_toml(scene)
    assert text.startswith(f"schema_version = {sim.SCHEMA_VERSION}\n")
    assert sim.load_scene(tomllib.loads(text)).params == scene.params


@pytest.mark.parametrize("version, match", [(99, "versions 1 to .* got 99 \\(a newer toolkit"), ("2", "got '2'"),
                                            (0, "got 0"), (True, "got True")])
def test_an_unknown_schema_version_is_refused(version, match):
    with pytest.raises(InputError, match=f"schema_version: .*{match}"):
        sim.load_scene({"schema_version": version})


def test_version_1_is_migrated():
    """Issue 16: ``thermal_noise = "auto"`` (the default of older runs) was refused: those runs could not resume."""
    old = sim.load_scene({"model": {"thermal_noise": "auto"}})
    assert old.params["model"]["thermal_noise"] == "on" and old.params["schema_version"] == S.SCHEMA_VERSION
    with pytest.raises(InputError, match="thermal_noise: must be 'on' or 'off'"):
        sim.load_scene({"schema_version": S.SCHEMA_VERSION, "model": {"thermal_noise": "auto"}})


def test_a_run_made_before_schema_versions_resumes(tmp_path):
    """An old run.json: no schema_version, keys added since missing, a value since retired; --resume finishes it."""
    scene = sim.load_scene(_scene_dict())
    run_dir = tmp_path / "r"
    assert sim.run(scene, run_dir, max_steps=200).status == "interrupted"
    info = json.loads((run_dir / "run.json").read_text())
    old = info["scene"]
    del old["schema_version"], old["integration"]["neighbor_skin_um"], old["stop"]["jam_window_um"]
    old["model"]["thermal_noise"] = "auto"
    (run_dir / "run.json").write_text(json.dumps(info))
    done = sim.run(scene, run_dir, resume=True)  # the scene given again: equal once the old one is migrated
    assert done.status == "complete"
