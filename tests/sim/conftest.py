import pytest

import sim


def one_body_scene(shape, *, v_um_s, x_um=1.2, radius_um=None, normal=(1.0, 0.0, 0.0), box=10.0,
                   mass_scale=100.0, timestep_s=2e-6, max_time_s=0.06, temperature_K=0.0, frame_s=0.002,
                   engulfment="sphere"):
    """A single body in front of the lower front (T = 0: deterministic, no thermal noise)."""
    radius_um = radius_um if radius_um is not None else (0.5 if shape == "sphere" else 3.0)
    return sim.load_scene({
        "name": f"one-{shape}", "particles": {"shape": shape},
        "bodies": [{"shape": shape, "center_um": [x_um, box / 2, box / 2], "normal": list(normal),
                    "radius_um": radius_um}],
        "box": {"size_um": [box, box, box]}, "fronts": {"speed_um_s": v_um_s},
        "model": {"temperature_K": temperature_K, "engulfment": engulfment},
        "integration": {"mass_scale": mass_scale, "timestep_s": timestep_s, "chunk_steps": 20},
        "output": {"frame_interval_s": frame_s}, "stop": {"max_time_s": max_time_s}})


@pytest.fixture(name="one_body_scene")
def _one_body_scene_fixture():
    return one_body_scene


@pytest.fixture(scope="session")
def small_run(tmp_path_factory):
    """The `small` preset (default: body engulfment rule), run once for the session (≈ 20–70 s on one
    shared core)."""
    out = tmp_path_factory.mktemp("small") / "run"
    return sim.run(sim.preset("small"), out)


@pytest.fixture(scope="session")
def small_jam_run(tmp_path_factory):
    """The `small` preset with the fronts at 15 µm/s, where the fronts compact the suspension until it jams
    (the run stops there; ≈ 15–50 s on one shared core). At the preset's 25 µm/s the fronts engulf the
    suspension without compacting it: no jam (tests/sim/test_run.py::test_small_preset)."""
    out = tmp_path_factory.mktemp("small-jam") / "run"
    return sim.run(sim.preset("small").replace(fronts={"speed_um_s": 15.0}), out)


@pytest.fixture(scope="session")
def small_fast_run(tmp_path_factory):
    """The `small` preset with the fronts at 45 µm/s, above v_c = 35 µm/s: every platelet is engulfed where the
    fronts meet it, the suspension is never compacted, no jam (a few seconds)."""
    out = tmp_path_factory.mktemp("small-fast") / "run"
    return sim.run(sim.preset("small").replace(fronts={"speed_um_s": 45.0}), out)
