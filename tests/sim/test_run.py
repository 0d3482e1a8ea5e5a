"""Runs: resume, failure, the small preset, frames readable by analysis."""

import json

import numpy as np
import pytest

import sim
from sim import _units as U
from sim._run import Model, frame_steps, prepare_run
from analysis import InputError, read_particles


def _tiny_scene(**over):
    raw = {"name": "tiny", "seed": 3, "particles": {"shape": "platelet", "n": 6, "radius_mean_um": 3.0},
           "box": {"size_um": [16.0, 16.0, 16.0]}, "fronts": {"speed_um_s": 25.0},
           "model": {"temperature_K": 0.0}, "output": {"frame_interval_s": 0.004}, "stop": {"max_time_s": 0.03}}
    raw.update(over)
    return sim.load_scene(raw)


@pytest.mark.parametrize("noise, drag, lateral, every", [("off", "free_draining", "walls", 1),
                                                         ("on", "free_draining", "walls", 1),
                                                         ("off", "stokes", "walls", 1),
                                                         ("off", "free_draining", "periodic", 1),
                                                         ("off", "stokes", "periodic", 1),
                                                         ("off", "free_draining", "walls", 2),
                                                         ("on", "stokes", "periodic", 2)])
def test_resume_continues_without_losing_or_repeating_a_frame(tmp_path, noise, drag, lateral, every):
    """Interrupted mid-frame and resumed, a run gives the uninterrupted run's frames exactly, with and
    without thermal noise, with either drag and lateral boundary (every ``checkpoint_every_frames``-th frame
    is a restart point: sim._run; the Stokes bodies' mass, inertia, momenta and image flags are rewritten
    from the restart's state at every reload). With a checkpoint every 2 frames the run interrupted after
    frame 3 resumes from frame 2 and redoes frame 3."""
    scene = _tiny_scene(model={"temperature_K": 273.0, "thermal_noise": noise, "drag": drag,
                               "lateral_boundaries": lateral}, output={"frame_interval_s": 0.004,
                                                                      "checkpoint_every_frames": every})
    steps = frame_steps(scene)
    whole = sim.run(scene, tmp_path / "whole")
    part = sim.run(scene, tmp_path / "part", max_steps=3 * steps + steps // 2)  # 3.5 frames' worth of steps
    assert part.status == "interrupted" and part.stop_reason == "max_steps"
    assert sim.open_trajectory(tmp_path / "part").n_frames == 4  # frames 0..3; steps after frame 3 are redone
    ck = json.loads((tmp_path / "part" / "checkpoint.json").read_text())
    assert ck["frame"] == 3 // every * every  # the last checkpoint frame: 3, or 2 with one every 2 frames
    done = sim.run(scene, tmp_path / "part", resume=True)
    assert done.status == "complete" and (done.steps, done.n_frames) == (whole.steps, whole.n_frames)
    a, b = sim.open_trajectory(tmp_path / "whole"), sim.open_trajectory(tmp_path / "part")
    assert a.n_frames == b.n_frames == whole.n_frames
    np.testing.assert_array_equal(a.times_s, b.times_s)
    np.testing.assert_array_equal(a.fronts_um, b.fronts_um)
    for i in range(a.n_frames):
        np.testing.assert_array_equal(a.frame(i).centers_um, b.frame(i).centers_um)
        np.testing.assert_array_equal(a.frame(i)["engulfed"], b.frame(i)["engulfed"])
    assert (tmp_path / "part" / "final.csv").read_text() == (tmp_path / "whole" / "final.csv").read_text()
    assert (tmp_path / "part" / "log.lammps").exists()


def test_a_captured_body_is_held_by_the_brake_without_lammps_setup(one_body_scene, tmp_path):
    """The default physics (free-draining drag, no noise) holds a captured body with ``fix brake``: a drag of
    m/dt per sphere, which velocity Verlet turns into rest after the one step already begun
    (sim._model.Model._brake_gamma). The run goes on with ``run ... pre no``: ``rigid/small``'s body velocities
    are never reset, so the body must stop by the force alone. A moving, turning platelet is frozen mid-run: it
    moves less than one step's travel afterwards, a millionth of that at the next step, then not at all."""
    scene = one_body_scene("platelet", v_um_s=0.0, x_um=5.0, box=10.0, normal=(0.3, 0.5, 0.8), radius_um=2.0,
                           mass_scale=1000.0, timestep_s=2e-5)
    prepare_run(scene, tmp_path / "brake")
    model = Model(tmp_path / "brake", log=True)
    try:
        model.create()
        model.start_production()
        f = U.to_lammps(2e-13, "force_N")
        model.cmd(f"fix push mobile addforce {f:.12g} {f / 2:.12g} 0.0\nfix turn mobile addtorque 0.0 0.0 {f:.12g}")
        model.run_to(400)  # steady drift and turning (relaxation time m/γ ≈ 3.5 steps)
        v = model.velocities_um_us()
        step_um = U.from_lammps(float(np.linalg.norm(v, axis=1).max()) * model.d["dt_micro"], "length_um")
        assert step_um > 1e-4  # it moves: 0.1 nm per step at least
        x0 = model.positions_um()
        model.freeze(np.array([0]))
        model.run_to(401)
        x1 = model.positions_um()
        model.run_to(403)
        x3 = model.positions_um()
        model.run_to(1000)
        x_end = model.positions_um()
    finally:
        model.close()
    assert np.abs(x1 - x0).max() <= 1.01 * step_um  # the step already begun
    assert np.abs(x3 - x1).max() <= 1e-6 * step_um  # the round-off of the brake, removed at the next step
    np.testing.assert_array_equal(x_end, x3)  # then at rest, bit for bit
    log = (tmp_path / "brake" / "log.lammps").read_text()
    assert "run 401 upto pre no" in log and "run 1000 upto pre no" in log  # no setup after the capture


def test_checkpoint_interval_changes_the_default_frames_at_round_off_only(tmp_path):
    """Free-draining drag without noise (the default): a reload at every frame or only at frame 0 gives the
    same frames to round-off. A reload rebuilds the neighbour lists and re-sorts the atoms, so the pair sums are
    added in another order than in the run that goes on; ``rigid/small`` restores its bodies exactly from the
    restart file. So ``[output] checkpoint_every_frames`` trades resume granularity for speed."""
    runs = [sim.run(_tiny_scene(output={"frame_interval_s": 0.004, "checkpoint_every_frames": k}), tmp_path / f"k{k}")
            for k in (1, 100)]
    a, b = (r.trajectory() for r in runs)
    assert a.n_frames == b.n_frames >= 5
    for i in range(a.n_frames):
        np.testing.assert_allclose(a.frame(i).centers_um, b.frame(i).centers_um, rtol=0, atol=1e-6)
        np.testing.assert_array_equal(a.frame(i)["engulfed"], b.frame(i)["engulfed"])


@pytest.mark.parametrize("noise", ["off", "on"])
def test_fronts_and_side_walls_on_the_spheres_near_them_keep_the_frames(tmp_path, monkeypatch, noise):
    """The fronts and the side walls act on dynamic groups of the spheres within their reach (updated every
    chunk), not on every free sphere: the same frames bit for bit, captures included (a body captured since
    the last update is still in those groups; the hold fixes come after the walls: Model._hold_fixes_last)."""
    import sim._model

    scene = _tiny_scene(model={"temperature_K": 273.0, "thermal_noise": noise}, fronts={"speed_um_s": 45.0},
                        output={"frame_interval_s": 0.01}, stop={"max_time_s": 0.12})  # above v_c: captures
    near = sim.run(scene, tmp_path / "near")
    production = sim._model.Model._production_fixes

    def on_every_free_sphere(self):
        text = production(self)
        for fix in ("front_lo", "front_hi", "side"):
            text = text.replace(f"fix {fix} near{'s' if fix == 'side' else 'f'} ", f"fix {fix} mobile ")
        return text

    monkeypatch.setattr(sim._model.Model, "_production_fixes", on_every_free_sphere)
    every = sim.run(scene, tmp_path / "every")
    assert "fix side mobile wall/harmonic" in (tmp_path / "every" / "log.lammps").read_text()
    assert "fix side nears wall/harmonic" in (tmp_path / "near" / "log.lammps").read_text()
    a, b = near.trajectory(), every.trajectory()
    assert a.n_frames == b.n_frames >= 5 and a.frame(a.n_frames - 1)["engulfed"].sum() >= 1
    for i in range(a.n_frames):
        np.testing.assert_array_equal(a.frame(i).centers_um, b.frame(i).centers_um)
        np.testing.assert_array_equal(a.frame(i)["engulfed"], b.frame(i)["engulfed"])


def test_the_ghost_cutoff_spans_rigid_small_s_body_extent(tmp_path):
    """The ghost cutoff is the bound of sim._bodies.ghost_extent_um (the nearest sphere's distance from the body
    centre plus the farthest one's) plus the skin: not below the distance LAMMPS's ``rigid/small`` reports from
    a body's owning atom to its atoms, for platelets and cubes."""
    import re

    from sim._bodies import ghost_extent_um

    for shape, radius in (("platelet", 3.0), ("cube", 1.5)):
        scene = _tiny_scene(particles={"shape": shape, "n": 6, "radius_mean_um": radius}, stop={"max_time_s": 0.004})
        sim.run(scene, tmp_path / shape)
        log = (tmp_path / shape / "log.lammps").read_text()
        reported = max(float(v) for v in re.findall(r"([0-9.eE+-]+) = max distance from body owner to body atom", log))
        b = np.load(tmp_path / shape / "bodies.npz")
        extent = ghost_extent_um(b["offsets"], b["starts"], b["counts"])
        assert reported <= extent + 1e-9
        assert extent < 2 * float(np.linalg.norm(b["offsets"], axis=1).max())  # about a radius, not a diameter
        cutoff = float(re.search(r"comm_modify cutoff ([0-9.eE+-]+)", log).group(1))
        skin = scene.params["integration"]["neighbor_skin_um"]
        assert cutoff == pytest.approx(max(extent, scene.params["model"]["pair_cutoff_um"]) + skin, abs=1e-9)


@pytest.mark.parametrize("model", [{}, {"drag": "stokes"}])
def test_leaving_out_the_virial_keeps_the_frames(tmp_path, monkeypatch, model):
    """``fix_modify rig virial no`` and ``uncompute thermo_press`` (sim._model: a third and 4 % of every step)
    drop a diagnostic only, the pressure: with and without them, the same frames bit for bit."""
    import sim._model

    scene = _tiny_scene(model={"temperature_K": 0.0, **model})
    fast = sim.run(scene, tmp_path / "without").trajectory()
    monkeypatch.setattr(sim._model, "_NO_RIGID_VIRIAL", "")
    monkeypatch.setattr(sim._model, "_NO_PRESSURE", "")
    full = sim.run(scene, tmp_path / "with").trajectory()
    assert fast.n_frames == full.n_frames >= 5
    for i in range(fast.n_frames):
        np.testing.assert_array_equal(fast.frame(i).centers_um, full.frame(i).centers_um)
    for directive in ("fix_modify rig virial no", "uncompute thermo_press"):
        assert directive in (tmp_path / "without" / "log.lammps").read_text()
        assert directive not in (tmp_path / "with" / "log.lammps").read_text()


def test_resume_removes_the_temporaries_a_killed_run_left(tmp_path):
    """A SIGKILL in the middle of a write leaves the writer's temporary beside its file; ``--resume`` deletes
    those of the run's own files and nothing else."""
    sim.run(_tiny_scene(), tmp_path / "r", max_steps=100)
    stale = [tmp_path / "r" / name for name in (".final.k9x2.tmp.csv", ".trajectory.h5.tmp", ".run.a1b2.tmp.json")]
    other = tmp_path / "r" / ".notes.tmp.txt"
    for p in (*stale, other):
        p.write_text("half")
    sim.run(_tiny_scene(), tmp_path / "r", resume=True, max_steps=100)
    assert not any(p.exists() for p in stale) and other.exists()


def test_resume_with_other_scene_is_refused(tmp_path):
    sim.run(_tiny_scene(), tmp_path / "r", max_steps=100)
    with pytest.raises(InputError, match="differs"):
        sim.run(_tiny_scene(fronts={"speed_um_s": 40.0}), tmp_path / "r", resume=True)


def test_blow_up_stops_with_the_step_and_keeps_frames(tmp_path):
    # a time step far beyond m/γ makes the explicit integrator explode: the guard names the step
    bad = _tiny_scene(integration={"mass_scale": 1.0, "timestep_s": 5e-5, "chunk_steps": 20,
                                         "stability_check": False})  # past the refusal, to test the guard
    with pytest.raises(sim.SimulationError, match=r"step \d+"):
        sim.run(bad, tmp_path / "bad")
    info = json.loads((tmp_path / "bad" / "run.json").read_text())
    assert info["status"] == "failed" and "step" in info["error"]
    assert not (tmp_path / "bad" / "final.csv").exists()


def _between_fronts_density(table):
    """Solid fraction of all bodies (free or engulfed) whose centre lies between the fronts."""
    m = table.meta
    lo, hi = m["front_lo_um"], m["front_hi_um"]
    b = m["box_um"]
    inside = (table["x"] > lo) & (table["x"] < hi)
    return table.volumes_um3[inside].sum() / ((hi - lo) * (b[3] - b[2]) * (b[5] - b[4]))


def _order_s(table):
    return 1.5 * np.mean(table["nx"] ** 2) - 0.5


def test_small_preset(small_run):
    """The `small` preset with the default (body) rule: frames readable, fronts where x0 ± v t puts them, no
    overlaps, isotropic start; the fronts push the platelets, so the solid fraction between the fronts rises
    and the platelets turn parallel to the fronts (S about x rises from ≈ 0), as the front torque on a tilted
    platelet does in isolation (test_physics)."""
    tr = small_run.trajectory()
    assert small_run.meta["engulfment"] == "body" and small_run.meta["scene"]["model"]["engulfment"] == "body"
    assert small_run.status == "complete" and tr.n_frames >= 5
    first = read_particles(tr.frame_path(0))
    assert set("id shape x y z radius thickness nx ny nz qw qx qy qz engulfed time".split()) <= set(first.columns)
    for k in ("time_s", "front_lo_um", "front_hi_um", "wavelength_um", "wall_axis", "box_um", "n_initial"):
        assert k in first.meta
    assert first.meta["wall_axis"] == "x" and first.meta["wavelength_um"] == 24.0
    v = 25.0
    np.testing.assert_allclose(tr.fronts_um[:, 0], v * tr.times_s, atol=1e-9)
    np.testing.assert_allclose(tr.fronts_um[:, 1], 24.0 - v * tr.times_s, atol=1e-9)
    # isotropic start: S = (3<cos²θ> - 1)/2 about x within 3 standard errors of 0 (sd of P2 for uniform
    # normals is 2/√20 = 0.447; n ≈ 40 platelets)
    se = 0.447 / np.sqrt(len(first))
    last = tr.frame(-1)
    assert abs(_order_s(first)) < 3 * se
    # the same platelets in both frames (a paired difference); their thermal rotational diffusion
    # (D_r ~ kT / (32/3 η r³) ≈ 3e-3 rad²/s at r = 4 µm) is negligible over 0.1 s: a rise is the fronts' torque
    assert _order_s(last) > _order_s(first) + 0.1
    assert _between_fronts_density(last) > 1.15 * _between_fronts_density(first)
    eng = tr.engulfed_fraction
    assert eng[0] == 0.0 and np.all(np.diff(eng) >= 0) and eng[1] < 0.2  # few engulfed in the first frames
    for i in range(tr.n_frames):
        d = tr.frame(i).meta["min_sphere_distance_um"]
        assert d is None or d >= 0.7  # overlap tolerance: spheres of different bodies ≥ 0.7 σ apart
    profile = pytest.importorskip("tomocompare.profile")
    summary = profile.measure(tr.frame(-1)).summary  # frames are readable by `profile`
    assert summary["wavelength_um"] == 24.0 and 0 < summary["max_density"] < 1
    final = read_particles(small_run.run_dir / "final.csv")
    assert len(final) == first.meta["n_initial"]


def test_neighbour_skin_reaches_lammps(tmp_path):
    sim.run(_tiny_scene(integration={"neighbor_skin_um": 0.2}), tmp_path / "r", max_steps=20)
    assert "neighbor 0.2 bin" in (tmp_path / "r" / "log.lammps").read_text()


def test_two_mpi_ranks_at_temperature_integrate_a_compacting_scene(tmp_path):
    """Two ranks, T = 273 K, fronts compacting the `small` preset: with LAMMPS's setup skipped between chunks
    this run crashed at step 10,240 (spheres of two bodies 0.29 σ apart, "Pair distance < table inner cutoff")."""
    scene = sim.preset("small").replace(fronts={"speed_um_s": 15.0})
    res = sim.run(scene, tmp_path / "np2", n_procs=2, max_steps=12000, show_progress=False)
    assert res.meta["np"] == 2 and res.stop_reason in ("max_steps", "jammed")
    assert res.trajectory().n_frames >= 10


def test_two_mpi_ranks_give_the_serial_run(tmp_path):
    """--np 2 relaunches the run under the mpich wheel's mpiexec; at T = 0 it follows the serial path."""
    serial = sim.run(_tiny_scene(), tmp_path / "np1")
    mpi = sim.run(_tiny_scene(), tmp_path / "np2", n_procs=2)
    assert mpi.status == "complete" and mpi.meta["np"] == 2 and serial.meta["np"] == 1
    a, b = serial.trajectory(), mpi.trajectory()
    assert a.n_frames == b.n_frames
    np.testing.assert_allclose(a.frame(-1).centers_um, b.frame(-1).centers_um, atol=1e-6)
