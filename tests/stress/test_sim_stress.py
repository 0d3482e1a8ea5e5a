"""Numerical stability of the LAMMPS simulation under stress (issue 7): time step, overlap, jamming, extreme
front speeds, engulfment at exactly δ.

Every scene is tiny (one to a few hundred spheres, a few hundred to a few thousand steps) and at T = 0 where
the result is compared with a force balance, so it is deterministic. References (docs/contracts.md, study eq. 3):

* δ = √(|A|/(36πη v_c)): 20.5 nm at v_c = 35 µm/s, 12 nm at 100, 38 nm at 10 µm/s;
* a sphere pushed by a front at v < v_c travels with it at the gap h* = δ √(v_c/v) (front force
  |A|R/(6h²) = Stokes drag 6πηR v);
* velocity Verlet with a viscous drag γ is stable only for dt < 2 m/γ (the velocity is multiplied by
  1 − γ dt/m every step), m the scaled mass: ``run.json`` ``derived.timestep_over_relaxation`` = dt/(m/γ).
"""

import json
import math
import re

import numpy as np
import pytest
from scipy.spatial import cKDTree

import sim
from analysis import InputError
from sim._bodies import body_offsets_um, min_interbody_distance_um, sphere_positions_um
from sim import _units as U
from sim._prepare import OVERLAP_TOLERANCE_SIGMA, derived, prepare_run
from sim._run import Model

V_C = 35.0      # µm/s, the scenes' critical velocity
SIGMA = 1.0     # µm, sphere diameter
R = SIGMA / 2


def _sphere(x, y=5.0, z=5.0):
    return {"shape": "sphere", "center_um": [x, y, z], "radius_um": R}


def _scene(bodies, *, v, box=(10.0, 10.0, 10.0), mass_scale=1000.0, dt=2e-5, max_time_s=0.02, frame_s=0.002,
           chunk=20, engulfment="body", v_c=V_C, shape="sphere", check=True):
    """Explicit bodies at T = 0 (deterministic); ``check=False`` lifts the stability refusal (to test the guards)."""
    return sim.load_scene({
        "name": "stress", "particles": {"shape": shape}, "bodies": bodies, "box": {"size_um": list(box)},
        "fronts": {"speed_um_s": v},
        "model": {"temperature_K": 0.0, "engulfment": engulfment, "critical_velocity_um_s": v_c},
        "integration": {"mass_scale": mass_scale, "timestep_s": dt, "chunk_steps": chunk,
                        "stability_check": check},
        "output": {"frame_interval_s": frame_s}, "stop": {"max_time_s": max_time_s}})


def _gap_um(table):
    """Sphere surface to the lower front, µm (single-sphere scenes)."""
    return table["x"][0] - table.meta["front_lo_um"] - R


def _all_finite(tr):
    return all(np.isfinite(tr.frame(i).centers_um).all() and np.isfinite(tr.frame(i).normals).all()
               for i in range(tr.n_frames))


def _min_sphere_distance_um(table):
    """Closest approach of spheres of different bodies in a frame, from its poses (µm)."""
    offsets = [body_offsets_um(s, r, SIGMA) for s, r in zip(table["shape"], table["radius"])]
    x = sphere_positions_um(table, offsets)
    body = np.repeat(np.arange(len(table)), [len(o) for o in offsets])
    d, _ = min_interbody_distance_um(x, body, 2 * SIGMA)
    return d


# ----------------------------------------------------------------------------- δ
@pytest.mark.parametrize("v_c, delta_nm, rel", [(35.0, 20.5, 0.005), (100.0, 12.0, 0.02), (10.0, 38.0, 0.02)])
def test_critical_distance_matches_design_references(v_c, delta_nm, rel):
    """docs/contracts.md: δ = 20.5 nm at 35 µm/s, 12 nm at 100, 38 nm at 10 (rounded there, hence the tolerances),
    and δ ∝ v_c^(-1/2) exactly, from the closed form evaluated here independently."""
    d = sim.critical_distance_um(v_c)
    assert d * 1e3 == pytest.approx(delta_nm, rel=rel)
    assert d == pytest.approx(math.sqrt(3e-21 / (36 * math.pi * 1.8e-3 * v_c * 1e-6)) * 1e6, rel=1e-12)
    assert d * math.sqrt(v_c) == pytest.approx(sim.critical_distance_um(35.0) * math.sqrt(35.0), rel=1e-12)


@pytest.mark.parametrize("v_c", [10.0, 35.0, 100.0])
@pytest.mark.parametrize("engulfment", ["sphere", "body"])
def test_engulfment_check_at_exactly_delta(tmp_path, engulfment, v_c):
    """The engulfment check itself (Model.engulf on given positions, fronts at the box faces): a sphere at
    gap δ(1 − 1e-6) is captured, one at δ(1 + 1e-6) is not, at either front, for both rules (for one sphere
    the body rule's force balance |A|R/(6h²) > γ v_c is h < δ exactly); and a flat platelet facing the
    front (every sphere at the same gap) crosses at the same δ."""
    delta = sim.critical_distance_um(v_c)
    eps = 1e-6
    lx = 10.0
    bodies = [_sphere(3.0, 2.0), _sphere(3.0, 4.0), _sphere(7.0, 2.0), _sphere(7.0, 4.0),
              {"shape": "platelet", "center_um": [3.0, 7.0, 5.0], "normal": [1.0, 0.0, 0.0], "radius_um": 1.0},
              {"shape": "platelet", "center_um": [7.0, 7.0, 5.0], "normal": [1.0, 0.0, 0.0], "radius_um": 1.0}]
    scene = _scene(bodies, v=10.0, engulfment=engulfment, v_c=v_c, shape="platelet")
    prepare_run(scene, tmp_path / "r")
    model = Model(tmp_path / "r", log=False)
    try:
        model.create()
        model.start_production()
        assert model.fronts_um() == (0.0, lx) and model.d["delta_um"] == pytest.approx(delta, rel=1e-12)
        x = model.positions_um()
        body = model.body_of_atom
        # body: 0, 1 near the lower front; 2, 3 near the upper; 4 (platelet) lower; 5 (platelet) upper
        gaps = {0: delta * (1 - eps), 1: delta * (1 + eps), 2: delta * (1 - eps), 3: delta * (1 + eps),
                4: delta * (1 - eps), 5: delta * (1 + eps)}
        for b, h in gaps.items():
            sel = body == b
            x[sel, 0] = R + h if b in (0, 1, 4) else lx - R - h
        assert np.count_nonzero(body == 4) == 5  # radius 1 platelet: centre + 4 neighbours, all at the same gap
        captured = set(model.engulf(x).tolist())
        assert captured == {0, 2, 4}
        assert model.frozen.tolist() == [True, False, True, False, True, False]
        # the platelet just outside δ is captured when it comes inside
        x[body == 5, 0] = lx - R - delta * (1 - eps)
        assert model.engulf(x).tolist() == [5]
    finally:
        model.close()


def test_tilted_platelet_at_delta_sphere_vs_body_rule(tmp_path):
    """A platelet whose rim sphere alone is at δ(1 − 1e-6) (the rest farther than the front cutoff): the
    per-sphere rule captures it, the body rule does not (one sphere's force γ v_c ≪ N γ v_c)."""
    delta = sim.critical_distance_um(V_C)
    out = {}
    for rule in ("sphere", "body"):
        bodies = [{"shape": "platelet", "center_um": [5.0, 5.0, 5.0], "normal": [0.0, 0.0, 1.0], "radius_um": 3.0}]
        prepare_run(_scene(bodies, v=10.0, engulfment=rule, shape="platelet"), tmp_path / rule)
        model = Model(tmp_path / rule, log=False)
        try:
            model.create()
            model.start_production()
            x = model.positions_um()
            rim = np.argmin(x[:, 0])
            x[:, 0] += (R + delta * (1 - 1e-6)) - x[rim, 0]  # rim sphere at δ(1-ε) from the lower front
            assert np.sort(x[:, 0] - R)[1] > 0.5  # the next spheres beyond the front cutoff: no force
            out[rule] = model.engulf(x).tolist()
        finally:
            model.close()
    assert out == {"sphere": [0], "body": []}


# ----------------------------------------------------------------------------- time step
def _pushed_sphere(v, dt, *, mass_scale=1000.0, max_time_s=0.1, frame_s=0.01, check=True):
    """A sphere started at its steady pushing gap h* = δ√(v_c/v) in front of the lower front."""
    h = sim.critical_distance_um(V_C) * math.sqrt(V_C / v)
    return _scene([_sphere(R + h)], v=v, mass_scale=mass_scale, dt=dt, max_time_s=max_time_s, frame_s=frame_s,
                  check=check), h


@pytest.mark.parametrize("dt", [2e-5, 1e-4])  # dt/(m/γ) = 0.29 (the scenes' default) and 1.43
def test_timestep_sweep_stable_below_relaxation_limit(tmp_path, dt):
    """Pushed at 20 µm/s with the scenes' mass scaling (×1000, m/γ = 70 µs), the sphere keeps the analytic
    gap h* within 1 % and travels with the front (5 frames later it has moved v·t), up to dt = 1.43 m/γ."""
    v = 20.0
    scene, h = _pushed_sphere(v, dt, check=False)  # 1.43 is beyond the refusal limit (1.0), still accurate at ×1000
    assert derived(scene)["timestep_over_relaxation"] < 1.5
    res = sim.run(scene, tmp_path / "r", show_progress=False)
    tr = res.trajectory()
    assert res.stop_reason == "max_time" and res.engulfed_fraction == 0.0 and _all_finite(tr)
    for i in range(1, tr.n_frames):
        assert _gap_um(tr.frame(i)) == pytest.approx(h, rel=0.01)
    moved = tr.frame(-1)["x"][0] - tr.frame(0)["x"][0]
    assert moved == pytest.approx(v * tr.times_s[-1], rel=0.01)


@pytest.mark.parametrize("mass_scale, dt_over_tau", [(1000.0, 1.86), (1000.0, 2.08), (10000.0, 1.43)])
def test_timestep_at_stability_edge_is_refused_or_accurate(tmp_path, mass_scale, dt_over_tau):
    v = 20.0
    tau_s = mass_scale * U.sphere_mass_kg(SIGMA, 2.26) / U.stokes_drag_kg_s(R, 1.8e-3)  # scaled m/γ
    try:
        scene, h = _pushed_sphere(v, dt_over_tau * tau_s, mass_scale=mass_scale)
        res = sim.run(scene, tmp_path / "r", show_progress=False)
    except (sim.SimulationError, InputError):
        return  # refused with a clear error: acceptable
    assert res.engulfed_fraction == 0.0
    tr = res.trajectory()
    for i in range(1, tr.n_frames):
        assert _gap_um(tr.frame(i)) == pytest.approx(h, rel=0.02)


@pytest.mark.parametrize("case", ["front", "pair"])
def test_blow_up_is_stopped_naming_the_step_and_keeps_last_good_frame(tmp_path, case):
    """Beyond dt = 2 m/γ the explicit drag amplifies the velocity every step: the run must stop with a
    SimulationError naming the step, mark run.json failed, write no final.csv, and keep the frames before the
    blow-up (trajectory.h5 up to the last good frame, which names the same step, and the checkpoint and restart
    file of the last checkpoint frame at or before it: every ``[output] checkpoint_every_frames``-th).

    ``front``: a sphere 1.5 µm from the lower front at 100 µm/s, dt = 2.9 m/γ; the first frames (before the
    front reaches it) are good. ``pair``: two spheres in contact, fronts at rest, dt = 2.3 m/γ."""
    if case == "front":
        scene = _scene([_sphere(2.0)], v=100.0, dt=2e-4, max_time_s=0.1, frame_s=0.004, check=False)
    else:
        scene = _scene([_sphere(4.5), _sphere(5.5)], v=0.0, dt=1.6e-4, max_time_s=0.05, frame_s=0.004, check=False)
    assert derived(scene)["timestep_over_relaxation"] > 2.0
    run_dir = tmp_path / "r"
    with pytest.raises(sim.SimulationError) as err:
        sim.run(scene, run_dir, show_progress=False)
    msg = str(err.value)
    m = re.search(r"step (\d+)", msg)
    assert m, msg
    step = int(m.group(1))
    info = json.loads((run_dir / "run.json").read_text())
    assert info["status"] == "failed" and info["error"] == msg
    assert not (run_dir / "final.csv").exists()
    tr = sim.open_trajectory(run_dir)
    assert tr.n_frames >= (2 if case == "front" else 1)
    last = tr.frame(-1)
    assert last.meta["step"] == step  # the message's step is the last good frame's (the failed chunk starts there)
    assert _all_finite(tr) and last["engulfed"].sum() == 0
    ck = json.loads((run_dir / "checkpoint.json").read_text())  # the last checkpoint frame at or before it
    every = scene.params["output"]["checkpoint_every_frames"]
    assert ck["frame"] == (tr.n_frames - 1) // every * every and (run_dir / ck["restart"]).exists()
    assert ck["step"] == tr.frame(ck["frame"]).meta["step"] <= step
    if case == "front":  # the good frames: the sphere has barely moved (the front is just reaching it)
        assert abs(last["x"][0] - 2.0) < 0.01


def test_blow_up_message_is_one_line(tmp_path):
    scene = _scene([_sphere(4.5), _sphere(5.5)], v=0.0, dt=2e-4, max_time_s=0.05, frame_s=0.004, check=False)
    with pytest.raises(sim.SimulationError) as err:
        sim.run(scene, tmp_path / "r", show_progress=False)
    assert "Lost atoms" in str(err.value)
    assert "\n" not in str(err.value)


# ----------------------------------------------------------------------------- overlap
@pytest.mark.parametrize("bodies, closest_um", [
    ([_sphere(4.0), _sphere(4.8)], 0.8),
    ([{"shape": "platelet", "center_um": [5.0, 5.0, 5.0], "normal": [1.0, 0.0, 0.0], "radius_um": 2.0},
      {"shape": "platelet", "center_um": [5.0, 5.0, 5.0], "normal": [0.0, 1.0, 0.0], "radius_um": 2.0}], 0.0),
])
def test_overlapping_initial_bodies_are_rejected(tmp_path, bodies, closest_um):
    """Explicit bodies whose spheres overlap (two spheres 0.8σ apart; two crossed platelets sharing their
    centre sphere) are refused before LAMMPS starts, naming the closest distance; no input files written."""
    scene = _scene(bodies, v=10.0, shape="platelet")
    with pytest.raises(InputError, match="overlap") as err:
        sim.run(scene, tmp_path / "r", show_progress=False)
    assert f"{closest_um:.4g} µm" in str(err.value)
    assert not (tmp_path / "r" / "initial.data").exists() and not (tmp_path / "r" / "trajectory.h5").exists()


def test_overlapping_bodies_error_is_input_error_naming_them(tmp_path):
    with pytest.raises(InputError, match="#1.*#2"):
        prepare_run(_scene([_sphere(4.0), _sphere(4.8)], v=10.0), tmp_path / "r")


# ----------------------------------------------------------------------------- near-jammed
def test_near_jammed_random_spheres_compressed_to_055(tmp_path):
    """φ = 0.55 of spheres (RSA jams near 0.38; random close packing 0.64): placed dilute, compressed to the
    box, then pushed by both fronts at 10 µm/s: no NaN, and no two spheres closer than the overlap tolerance
    0.7σ in any frame (the pair force there is 100× its contact value); φ is the requested one."""
    scene = sim.load_scene({
        "name": "jammed", "seed": 2, "particles": {"shape": "sphere", "volume_fraction": 0.55},
        "box": {"size_um": [6.0, 6.0, 6.0]}, "fronts": {"speed_um_s": 10.0}, "model": {"temperature_K": 273.0},
        "output": {"frame_interval_s": 0.005}, "stop": {"max_time_s": 0.02}})
    res = sim.run(scene, tmp_path / "r", show_progress=False)
    assert res.status == "complete" and res.meta["volume_fraction"] == pytest.approx(0.55, abs=0.005)
    assert res.meta["compression"]["travel_um"] > 1.0  # it really was compressed from a dilute start
    tr = res.trajectory()
    assert tr.n_frames >= 5 and _all_finite(tr)
    for i in range(tr.n_frames):
        c = tr.frame(i).centers_um
        d, _ = cKDTree(c).query(c, k=2)
        assert d[:, 1].min() >= OVERLAP_TOLERANCE_SIGMA * SIGMA
        b = tr.frame(i).meta["box_um"]
        assert (c >= np.array(b[0::2]) - R).all() and (c <= np.array(b[1::2]) + R).all()


def test_near_jammed_platelet_stack_against_a_front(tmp_path):
    """Five parallel platelets stacked face to face 1.02σ apart (inside each other's 1.5σ pair range: a
    compressed, locally jammed stack) with the lower front advancing at 20 µm/s < v_c: no NaN, no overlap
    beyond 0.7σ in any frame, the stack keeps its order and (T = 0, symmetric) stays exactly flat; the
    repulsion relaxes it (spacings grow) while the front holds it from below."""
    bodies = [{"shape": "platelet", "center_um": [1.6 + 1.02 * i, 4.0, 4.0], "normal": [1.0, 0.0, 0.0],
               "radius_um": 2.0} for i in range(5)]
    scene = _scene(bodies, v=20.0, box=(10.0, 8.0, 8.0), max_time_s=0.05, frame_s=0.01, shape="platelet")
    res = sim.run(scene, tmp_path / "r", show_progress=False)
    tr = res.trajectory()
    assert res.stop_reason == "max_time" and tr.n_frames == 6 and _all_finite(tr)
    for i in range(tr.n_frames):
        f = tr.frame(i)
        assert _min_sphere_distance_um(f) >= OVERLAP_TOLERANCE_SIGMA * SIGMA
        assert (np.diff(f["x"]) >= OVERLAP_TOLERANCE_SIGMA * SIGMA).all()
        np.testing.assert_allclose(np.abs(f["nx"]), 1.0, atol=1e-9)
        assert (f["x"] - R > f.meta["front_lo_um"] - 1e-9)[f["engulfed"] == 0].all()  # free bodies ahead of it
    assert (np.diff(tr.frame(-1)["x"]) > 1.05).all()


# ----------------------------------------------------------------------------- extreme front speeds
def test_front_at_1_um_s_pushes_a_sphere(tmp_path):
    """v = 1 µm/s ≪ v_c: the sphere (started at h* = δ√(v_c/v) = 121 nm) is pushed, not engulfed: gap within
    1 % of h*, moved v·t = 0.05 µm in 0.05 s, no NaN."""
    v = 1.0
    scene, h = _pushed_sphere(v, 2e-5, max_time_s=0.05, frame_s=0.01)
    assert h == pytest.approx(0.1213, rel=1e-3)
    res = sim.run(scene, tmp_path / "r", show_progress=False)
    tr = res.trajectory()
    assert res.engulfed_fraction == 0.0 and res.stop_reason == "max_time" and _all_finite(tr)
    assert _gap_um(tr.frame(-1)) == pytest.approx(h, rel=0.01)
    assert tr.frame(-1)["x"][0] - tr.frame(0)["x"][0] == pytest.approx(v * 0.05, rel=0.02)


def _fast_front(tmp_path, *, mass_scale, dt, name):
    """v = 1000 µm/s ≫ v_c at a sphere 0.7 µm from the lower front (beyond the 0.5 µm front cutoff)."""
    x0 = 1.2
    scene = _scene([_sphere(x0)], v=1000.0, mass_scale=mass_scale, dt=dt, max_time_s=0.003, frame_s=0.0002)
    res = sim.run(scene, tmp_path / name, show_progress=False)
    tr = res.trajectory()
    assert _all_finite(tr)
    last = tr.frame(-1)
    t_touch_s = (x0 - R - sim.critical_distance_um(V_C)) / 1000.0  # front within δ of the unmoved sphere
    chunk_s = 20 * dt
    return res, last, x0, t_touch_s, chunk_s


def test_front_at_1000_um_s_engulfs_at_first_contact(tmp_path):
    """v = 1000 µm/s ≫ v_c, resolved (mass ×1000, dt = 2 µs, chunk 40 µs = 40 nm = 2δ of front travel): engulfed
    where the front met it (pushed less than δ: while h > δ the front can push it only by about (v_c/v)·δ ≈
    1 nm), at the first or second check after the front came within δ."""
    res, last, x0, t_touch_s, chunk_s = _fast_front(tmp_path, mass_scale=1000.0, dt=2e-6, name="resolved")
    assert res.stop_reason == "all_engulfed" and last["engulfed"][0] == 1
    assert abs(last["x"][0] - x0) < sim.critical_distance_um(V_C)
    assert t_touch_s <= last["engulfed_time_s"][0] <= t_touch_s + 2 * chunk_s


def test_front_at_1000_um_s_engulfs_with_default_integration(tmp_path):
    try:
        res, last, x0, t_touch_s, chunk_s = _fast_front(tmp_path, mass_scale=1000.0, dt=2e-5, name="default")
    except InputError:
        return  # refused with a clear error: acceptable
    assert res.stop_reason == "all_engulfed" and last["engulfed"][0] == 1
    assert abs(last["x"][0] - x0) < 0.1 * SIGMA
