"""Validation of the model against analytic force balances (real LAMMPS, T = 0 so the result is deterministic)."""

import json
import math

import numpy as np
import pytest

import sim
from sim import _units as U
from sim._run import Model, prepare_run


V_C = 35.0  # µm/s, the scenes' critical velocity (docs/contracts.md); δ = 20.5 nm


def _push(one_body_scene, tmp_path, shape, v, *, drag="free_draining", **kw):
    scene = one_body_scene(shape, v_um_s=v, **kw).replace(model={"drag": drag})
    res = sim.run(scene, tmp_path / f"{shape}-{v:.2f}-{kw.get('engulfment')}-{drag}")
    last = res.trajectory().frame(-1)
    gap_um = last["x"][0] - last.meta["front_lo_um"] - 0.5  # sphere surface to front
    return res, gap_um


@pytest.mark.parametrize("engulfment", ["sphere", "body"])
@pytest.mark.parametrize("shape", ["sphere", "platelet"])
def test_pushed_below_and_engulfed_above_critical_velocity(one_body_scene, tmp_path, shape, engulfment):
    """Crossover within 10 % of the v_c implied by δ: pushed at 0.9 v_c, engulfed at 1.1 v_c.

    With inertia negligible the front pushes with −∂W/∂h = |A|R/(6h²); the steady gap h* where this equals
    the drag 6πηR v (per sphere; a flat platelet has as many contacts as spheres) is h* = δ √(v_c / v).
    """
    delta = sim.critical_distance_um(V_C)
    pushed, gap = _push(one_body_scene, tmp_path, shape, 0.9 * V_C, engulfment=engulfment)
    assert pushed.engulfed_fraction == 0.0 and pushed.stop_reason == "max_time"
    assert gap == pytest.approx(delta * math.sqrt(1 / 0.9), rel=0.02)  # analytic steady gap, h* > δ
    engulfed, _ = _push(one_body_scene, tmp_path, shape, 1.1 * V_C, engulfment=engulfment)
    assert engulfed.engulfed_fraction == 1.0 and engulfed.stop_reason == "all_engulfed"
    # once engulfed the body stays where the ice caught it while the front moves on
    tr = engulfed.trajectory()
    assert tr.frame(-1)["engulfed"][0] == 1


def test_tilted_platelet_sphere_vs_body_criterion(one_body_scene, tmp_path):
    """A platelet tilted 30° meets the front at its rim sphere, at v = 15 µm/s < v_c.

    Free draining, the rim sphere must carry the body's drag Nγv; rotation raises the contact point's
    mobility at most (1 + 4cos²θ) ≤ 5 times, so its force exceeds one sphere's critical force γ v_c when
    N v / 5 > v_c: 49 · 15 / 5 = 147 > 35 µm/s. Per-sphere criterion: engulfed. Body criterion (total front
    force vs N γ v_c): pushed, and the front torque turns it towards the front plane (tilt about x falls).
    """
    tilt = np.radians(30.0)
    kw = dict(v_um_s=15.0, x_um=5.0, box=20.0, normal=(np.cos(tilt), np.sin(tilt), 0.0), radius_um=4.0,
              mass_scale=1000.0, timestep_s=2e-5, max_time_s=0.25, frame_s=0.05)
    by_sphere = sim.run(one_body_scene("platelet", engulfment="sphere", **kw), tmp_path / "sphere")
    assert by_sphere.stop_reason == "all_engulfed"
    by_body = sim.run(one_body_scene("platelet", engulfment="body", **kw), tmp_path / "body")
    assert by_body.engulfed_fraction == 0.0
    last = by_body.trajectory().frame(-1)
    assert last["x"][0] > 5.0  # it was pushed
    tilt_end = np.degrees(np.arccos(min(1.0, abs(last["nx"][0]))))
    assert tilt_end < 25.0


@pytest.mark.parametrize("mass_scale, timestep_s", [(100.0, 2e-6), (1000.0, 2e-6), (1000.0, 1e-6)])
def test_steady_pushing_gap_independent_of_mass_scaling_and_timestep(one_body_scene, tmp_path, mass_scale, timestep_s):
    """Mass scaling f vs 10 f and dt vs dt/2 leave the force balance (h* = δ√(v_c/v)) within 1 %."""
    v = 20.0
    _, gap = _push(one_body_scene, tmp_path, "sphere", v, mass_scale=mass_scale, timestep_s=timestep_s, max_time_s=0.04)
    assert gap == pytest.approx(sim.critical_distance_um(V_C) * math.sqrt(V_C / v), rel=0.01)


def test_free_body_reaches_drag_terminal_velocity(one_body_scene, tmp_path):
    """A free platelet under a constant force F per sphere moves at F/γ, γ = 6πη(σ/2) per sphere.

    The model's drag is free-draining: a body of N spheres has drag Nγ and feels NF, so v = F/γ
    whatever N and orientation.
    """
    scene = one_body_scene("platelet", v_um_s=0.0, x_um=20.0, box=40.0, normal=(0.3, 0.5, 0.8), radius_um=4.0,
                           mass_scale=1000.0, timestep_s=2e-5)
    prepare_run(scene, tmp_path / "free")
    model = Model(tmp_path / "free", log=False)
    try:
        model.create()
        model.start_production()
        gamma_kg_s = U.stokes_drag_kg_s(0.5, 1.8e-3)
        v_target_um_s = 20.0
        f_n = U.to_lammps(gamma_kg_s * v_target_um_s * 1e-6, "force_N")
        model.cmd(f"fix push all addforce {f_n:.12g} 0.0 0.0")
        model.advance(500, pre=True)  # 10 ms = 140 momentum relaxation times (f m/γ = 70 µs)
        x0 = model.positions_um().mean(axis=0)
        model.advance(500, pre=False)
        x1 = model.positions_um().mean(axis=0)
    finally:
        model.close()
    v = (x1 - x0) / 0.01  # µm/s over 500 steps of 20 µs
    assert v[0] == pytest.approx(v_target_um_s, rel=0.02)
    assert abs(v[1]) < 0.02 * v_target_um_s and abs(v[2]) < 0.02 * v_target_um_s
    # against the Stokes value: a rigid disk of radius R moving broadside has drag 16 η R (edgewise 32/3 η R);
    # the model's measured drag, N·F/v, is the free-draining N·6πη(σ/2): 7.2 times the broadside value for
    # R = 4 µm (49 spheres) — the drag choice documented in docs/model.md
    n = len(model.counts) and int(model.counts[0])
    drag_measured = n * gamma_kg_s * v_target_um_s / v[0]
    stokes_broadside = 16 * 1.8e-3 * 4.0e-6
    assert n == 49 and drag_measured / stokes_broadside == pytest.approx(49 * 3 * math.pi * 1.0 / (16 * 4.0), rel=0.02)


def _free_platelet_motion(one_body_scene, tmp_path, drag, *, force_per_sphere_N, torque_y_Nm, normal):
    """Velocity (µm/s) and rotation rate of the normal about y (rad/s) of a free R = 4 µm platelet under a
    constant force per sphere along x and a constant torque about y, in steady state (production drag)."""
    scene = one_body_scene("platelet", v_um_s=0.0, x_um=20.0, box=40.0, normal=normal, radius_um=4.0,
                           mass_scale=1000.0, timestep_s=2e-5)
    scene = scene.replace(model={"drag": drag})
    prepare_run(scene, tmp_path / drag)
    model = Model(tmp_path / drag, log=False)
    try:
        model.create()
        model.cmd("unfix drag\nunfix setf\nunfix rig\nunfix nves\n" + model._drag_fixes())
        f = U.to_lammps(force_per_sphere_N, "force_N")
        torque = U.to_lammps(torque_y_Nm * 1e6, "force_N")  # N·m → N·µm: micro torque is force × µm
        model.cmd(f"fix push all addforce {f:.12g} 0.0 0.0\nfix turn all addtorque 0.0 {torque:.12g} 0.0")
        model.advance(1000, pre=True)  # 20 ms ≫ the relaxation times (≤ 0.6 ms)
        x0 = model.positions_um()
        model.advance(250, pre=False)
        x1 = model.positions_um()
        n = int(model.counts[0])
    finally:
        model.close()

    def normal_of(x):
        nv = np.linalg.svd(x - x.mean(axis=0), full_matrices=False)[2][-1]
        return nv * np.sign(nv[0])

    dt_s = 250 * 2e-5
    v = (x1.mean(axis=0) - x0.mean(axis=0)) / dt_s
    n0, n1 = normal_of(x0), normal_of(x1)
    omega_y = np.arcsin(np.cross(n0, n1)[1]) / dt_s
    return n, v, omega_y


def test_stokes_drag_gives_a_free_platelet_the_disk_resistances(one_body_scene, tmp_path):
    """``[model] drag = "stokes"``: a free platelet of N = 49 spheres translates and turns as the thin disk
    of radius R_s = σ(√(N/π) + ½) = 4.45 µm does in Stokes flow: force F → v = F/(12ηR_s) (the orientation
    average of broadside 16ηR and edgewise 32ηR/3), torque T → ω = T/(32ηR_s³/3) — Lamb's disk, analytic.
    Free draining (the default) the same platelet drags N·6πη(σ/2) = 8.6× more and turns against
    γ·Σr⊥² (the sphere lattice's own second moment)."""
    eta, n_expected = 1.8e-3, 49
    r_s_m = (math.sqrt(n_expected / math.pi) + 0.5) * 1e-6
    gamma_t, gamma_r = 12 * eta * r_s_m, (32 / 3) * eta * r_s_m**3
    f_total, torque = gamma_t * 20e-6, gamma_r * 2.0  # 20 µm/s and 2 rad/s under Stokes drag
    n, v, omega = _free_platelet_motion(one_body_scene, tmp_path, "stokes", force_per_sphere_N=f_total / 49,
                                        torque_y_Nm=torque, normal=(1.0, 0.0, 0.0))
    assert n == n_expected
    assert v[0] == pytest.approx(20.0, rel=0.02) and abs(v[1]) < 0.2 and abs(v[2]) < 0.2
    assert omega == pytest.approx(2.0, rel=0.03)
    # the same loads, free draining: v = F/(Nγ) and ω = T/(γ Σ y²) for a platelet facing x turning about y
    n, v_fd, omega_fd = _free_platelet_motion(one_body_scene, tmp_path, "free_draining",
                                              force_per_sphere_N=f_total / 49, torque_y_Nm=torque,
                                              normal=(1.0, 0.0, 0.0))
    gamma_s = U.stokes_drag_kg_s(0.5, eta)
    offsets = sim._bodies.platelet_offsets_um(4.0)
    assert v_fd[0] == pytest.approx(f_total / (49 * gamma_s) * 1e6, rel=0.02)
    assert omega_fd == pytest.approx(torque / (gamma_s * np.sum(offsets[:, 0] ** 2) * 1e-12), rel=0.03)
    assert v[0] / v_fd[0] == pytest.approx(49 * gamma_s / gamma_t, rel=0.03)


@pytest.mark.parametrize("shape, radius_um", [("platelet", 3.0), ("cube", 1.0)])
@pytest.mark.parametrize("drag", ["free_draining", "stokes"])
def test_an_isolated_body_is_engulfed_at_v_c_whatever_the_drag(one_body_scene, tmp_path, drag, shape, radius_um):
    """Body rule, a flat platelet or a cube (8 spheres) facing the front with a face: pushed at 0.9 v_c,
    engulfed at 1.1 v_c under either drag, because the limit is the body's own drag at v_c (free draining
    N·γ·v_c; Stokes 12ηR_s·v_c for the disk, 6πη·0.66068·L·v_c for the cube)."""
    kw = dict(radius_um=radius_um, engulfment="body", drag=drag)
    pushed, _ = _push(one_body_scene, tmp_path, shape, 0.9 * V_C, **kw)
    assert pushed.engulfed_fraction == 0.0 and pushed.stop_reason == "max_time"
    engulfed, _ = _push(one_body_scene, tmp_path, shape, 1.1 * V_C, **kw)
    assert engulfed.engulfed_fraction == 1.0


def test_thermal_noise_gives_a_free_body_its_stokes_einstein_diffusion(one_body_scene, tmp_path):
    """With Langevin noise (applied per rigid body: sim._model.Model._rigid_fix) a free platelet diffuses as a
    free-draining body must: translation D = kT/(Nγ) per axis, and its normal turns with ⟨|Δn|²⟩ = 4 D_r t,
    D_r = kT/(γ Σ r⊥²) about an in-plane axis (r⊥ the spheres' distances from that axis). Analytic, not
    fitted; 300 intervals of 1 ms (≫ the momentum time m/γ = 69 µs): tolerances are 3.5 standard errors."""
    scene = one_body_scene("platelet", v_um_s=0.0, x_um=20.0, box=40.0, normal=(0.3, 0.5, 0.8), radius_um=3.0,
                           mass_scale=1000.0, timestep_s=5e-6, temperature_K=273.0)
    scene = scene.replace(model={"thermal_noise": "on"})
    prepare_run(scene, tmp_path / "free")
    model = Model(tmp_path / "free", log=False)
    steps, n_intervals = 200, 300
    try:
        model.create()
        model.noise = True
        model.cmd("unfix drag\nunfix setf\nunfix rig\nunfix nves\n" + model._drag_fixes())
        model.advance(2000, pre=True)  # 10 ms: velocities thermalised
        x = [model.positions_um()]
        for _ in range(n_intervals):
            model.advance(steps, pre=False)
            x.append(model.positions_um())
    finally:
        model.close()
    x = np.array(x)  # (intervals + 1, N, 3) µm
    n = x.shape[1]
    t_s = steps * 5e-6
    gamma = U.stokes_drag_kg_s(0.5, 1.8e-3)
    kT = U.KB_SI * 273.0
    com = x.mean(axis=1)
    msd_um2 = np.mean(np.diff(com, axis=0) ** 2)  # per axis
    assert msd_um2 == pytest.approx(2 * kT / (n * gamma) * t_s * 1e12, rel=3.5 * np.sqrt(2 / (3 * n_intervals)))
    rel = x - com[:, None, :]
    normals = np.array([np.linalg.svd(r, full_matrices=False)[2][-1] for r in rel])
    normals *= np.sign(np.sum(normals * normals[0], axis=1))[:, None]
    dn2 = np.mean(np.sum(np.diff(normals, axis=0) ** 2, axis=1))
    in_plane = rel[0] - np.outer(rel[0] @ normals[0], normals[0])
    sum_r_perp2_m2 = 0.5 * np.sum(in_plane ** 2) * 1e-12  # about an in-plane axis: half the in-plane Σ r²
    d_rot = kT / (gamma * sum_r_perp2_m2)
    assert dn2 == pytest.approx(4 * d_rot * t_s, rel=3.5 * np.sqrt(1 / n_intervals) + 0.02)


def test_run_json_records_the_model(one_body_scene, tmp_path):
    res = sim.run(one_body_scene("sphere", v_um_s=10.0, max_time_s=0.002), tmp_path / "r")
    info = json.loads((tmp_path / "r" / "run.json").read_text())
    assert info["wavelength_um"] == 10.0 and info["seed"] == 1 and info["lammps"]["lammps"] >= 20240829
    assert info["units"]["lammps"] == "micro"
    assert info["engulfment"] == info["scene"]["model"]["engulfment"] == "sphere"  # the scene's rule, recorded
    assert sim.load_scene({"name": "d"}).params["model"]["engulfment"] == "body"  # the default rule
    assert info["derived"]["delta_um"] == pytest.approx(sim.critical_distance_um(35.0))
    assert info["status"] == "complete" and res.n_frames == info["n_frames"]


def _tiny(mass_scale, timestep_s):
    return sim.load_scene({
        "name": "scaling", "seed": 5, "particles": {"shape": "platelet", "n": 6, "radius_mean_um": 3.0},
        "box": {"size_um": [14.0, 16.0, 16.0]}, "fronts": {"speed_um_s": 25.0},
        "model": {"temperature_K": 0.0, "engulfment": "body"},
        "integration": {"mass_scale": mass_scale, "timestep_s": timestep_s, "chunk_steps": 20},
        "output": {"frame_interval_s": 0.01}, "stop": {"max_time_s": 0.1}})


@pytest.mark.parametrize("a, b", [((100.0, 2e-6), (1000.0, 2e-6)),   # mass scaling f vs 10 f
                                  ((1000.0, 2e-5), (1000.0, 1e-5))])  # time step dt vs dt/2
def test_final_state_independent_of_mass_scaling_and_timestep(tmp_path, a, b):
    """Stated tolerance: final centres within 0.05 σ, normals within 1°, same engulfed bodies, solid
    fraction between the fronts within 2 % (6 platelets pushed 2.5 µm by each front, T = 0)."""
    ra = sim.run(_tiny(*a), tmp_path / "a").trajectory().frame(-1)
    rb = sim.run(_tiny(*b), tmp_path / "b").trajectory().frame(-1)
    assert np.abs(ra.centers_um - rb.centers_um).max() < 0.05
    cos = np.clip(np.abs(np.sum(ra.normals * rb.normals, axis=1)), 0, 1)
    assert np.degrees(np.arccos(cos)).max() < 1.0
    assert (ra["engulfed"] == rb["engulfed"]).all()

    def phi(t):
        lo, hi = t.meta["front_lo_um"], t.meta["front_hi_um"]
        inside = (t["x"] > lo) & (t["x"] < hi)
        return t.volumes_um3[inside].sum() / ((hi - lo) * 16.0 * 16.0)

    assert phi(ra) == pytest.approx(phi(rb), rel=0.02)


def _stack_scene(n_platelets, v_um_s, *, radius_um=2.0, gap_um=0.12, max_time_s=0.25, noise="off", x0_um=1.6):
    """``n_platelets`` flat platelets face to face, parallel to the lower front, spaced by ``gap_um``."""
    box = 16.0  # across; 40 µm along x: the fronts stay > 8 µm apart within max_time_s at v ≤ 0.8 v_c
    bodies = [{"shape": "platelet", "center_um": [x0_um + i * (1.0 + gap_um), box / 2, box / 2],
               "normal": [1.0, 0.0, 0.0], "radius_um": radius_um} for i in range(n_platelets)]
    return sim.load_scene({
        "name": "stack", "particles": {"shape": "platelet"}, "bodies": bodies,
        "box": {"size_um": [40.0, box, box]}, "fronts": {"speed_um_s": v_um_s},
        "model": {"engulfment": "body", "thermal_noise": noise},
        "output": {"frame_interval_s": 0.01}, "stop": {"max_time_s": max_time_s, "at_jam": False}})


@pytest.mark.parametrize("m, v_over_vc, engulfed, drag", [(4, 0.2, False, "free_draining"), (4, 0.3, True, "free_draining"),
                                                           (2, 0.4, False, "free_draining"), (2, 0.6, True, "free_draining"),
                                                           (4, 0.2, False, "stokes"), (4, 0.3, True, "stokes")])
def test_a_body_pushing_others_is_engulfed_once_their_drag_exceeds_its_limit(tmp_path, m, v_over_vc, engulfed, drag):
    """Capture force balance for a body pushing others: a stack of m flat platelets (N spheres each) pushed at
    v carries drag m·N·γ·v, all of it through the platelet touching the front, whose limit is N·γ·v_c: it is
    engulfed exactly when m·v > v_c (body rule), whatever N and whatever the drag model (Stokes: each body's
    drag and limit are 12ηR_s instead of N·γ, the ratio is the same). This is how a growing layer of pushed
    particles is captured below v_c."""
    res = sim.run(_stack_scene(m, v_over_vc * V_C, max_time_s=0.4).replace(model={"drag": drag}), tmp_path / "r")
    tr = res.trajectory()
    first = tr.frame(-1)["engulfed"][0] == 1
    assert first == engulfed
    if not engulfed:
        assert res.engulfed_fraction == 0.0 and tr.frame(-1)["x"][-1] > tr.frame(0)["x"][-1] + 0.8  # all pushed


@pytest.mark.parametrize("noise, engulfed", [("off", False), ("on", True)])
def test_thermal_noise_lowers_the_models_critical_velocity(tmp_path, noise, engulfed):
    """An isolated flat platelet (R 4 µm, 49 spheres) pushed at 0.8 v_c sits in a capture barrier of
    N γ v_c δ (1 − √0.8)² ≈ 1.7 kT (sim._model.capture_barrier_kT): deterministic (noise off, the default) it is
    pushed for good; with Langevin noise at 273 K it is kicked over the barrier within 0.5 s (measured: 0.06–0.3 s at 0.7–0.8 v_c),
    so the noisy model's critical velocity lies below the measured v_c that eq. 3 was calibrated on."""
    scene = _stack_scene(1, 0.8 * V_C, radius_um=4.0, noise=noise, max_time_s=0.5)
    from sim._model import capture_barrier_kT

    assert capture_barrier_kT(scene, 49) == pytest.approx(
        49 * U.stokes_drag_kg_s(0.5, 1.8e-3) * V_C * 1e-6 * sim.critical_distance_um(V_C) * 1e-6
        * (1 - math.sqrt(0.8)) ** 2 / (U.KB_SI * 273.0), rel=1e-9)
    res = sim.run(scene, tmp_path / noise)
    assert (res.engulfed_fraction == 1.0) == engulfed


def _across_y_scene(lateral, *, gap_um=1.2, box=16.0):
    """Two flat R = 2 µm platelets facing each other across the y = 0 / y = L seam, spheres ``gap_um`` apart
    through it (inside the pair cutoff 1.5 σ, outside the side walls' reach σ/2); fronts at rest."""
    y_lo = gap_um / 2
    bodies = [{"shape": "platelet", "center_um": [20.0, y, box / 2], "normal": [0.0, 1.0, 0.0], "radius_um": 2.0}
              for y in (y_lo, box - y_lo)]
    return sim.load_scene({
        "name": "seam", "particles": {"shape": "platelet"}, "bodies": bodies,
        "box": {"size_um": [40.0, box, box]}, "fronts": {"speed_um_s": 0.0},
        "model": {"lateral_boundaries": lateral}, "output": {"frame_interval_s": 0.01},
        "stop": {"max_time_s": 0.05, "at_jam": False}})


def test_periodic_lateral_boundaries_conserve_momentum_across_y(tmp_path):
    """``lateral_boundaries = "periodic"``: two platelets whose spheres are 1.2 σ apart through the y seam repel
    each other across it with equal and opposite forces, so with equal drags the pair's centre of mass (unwrapped
    across the seam) stays where it was while the two move apart by the same amount — momentum conserved across
    the boundary. With the side walls (the default) the same bodies do not interact through the seam (each
    sits 0.6 σ from its wall, beyond the wall's reach σ/2): nothing moves."""
    res = sim.run(_across_y_scene("periodic"), tmp_path / "periodic")
    first, last = res.trajectory().frame(0), res.trajectory().frame(-1)
    d_lo = last["y"][0] - first["y"][0]   # the body at y ≈ 0.6 moves up
    d_hi = last["y"][1] - first["y"][1]   # the body at y ≈ L − 0.6 moves down
    assert d_lo > 0.01 and d_hi < -0.01
    assert d_lo + d_hi == pytest.approx(0.0, abs=1e-6 * d_lo)
    np.testing.assert_allclose(last.normals[:, 1], 1.0, atol=1e-9)  # pushed face-on: no torque
    walls = sim.run(_across_y_scene("walls"), tmp_path / "walls").trajectory()
    np.testing.assert_allclose(walls.frame(-1).centers_um, walls.frame(0).centers_um, atol=1e-9)


def test_a_body_crossing_a_periodic_boundary_stays_whole(one_body_scene, tmp_path):
    """A platelet dragged along y by a constant force crosses the periodic seam at the drag velocity F/(Nγ);
    its spheres, unwrapped by their image flags, keep their shape, and the frame's centre is wrapped into
    the box."""
    scene = one_body_scene("platelet", v_um_s=0.0, x_um=8.0, box=16.0, normal=(0.3, 0.5, 0.8), radius_um=3.0,
                           mass_scale=1000.0, timestep_s=2e-5).replace(model={"lateral_boundaries": "periodic"})
    prepare_run(scene, tmp_path / "cross")
    model = Model(tmp_path / "cross", log=False)
    try:
        model.create()
        model.compress()
        model.start_production()
        (tmp_path / "cross" / "restart").mkdir()
        model.write_restart("restart/start.restart")
        model.reload("restart/start.restart")  # production: y and z periodic
        gamma_kg_s = U.stokes_drag_kg_s(0.5, 1.8e-3)
        v_um_s = 200.0  # 10 µm in 0.05 s: across the seam at y = 16
        f = U.to_lammps(gamma_kg_s * v_um_s * 1e-6, "force_N")
        model.cmd(f"fix push all addforce 0.0 {f:.12g} 0.0")
        x0 = model.positions_um()
        model.advance(2500, pre=True)
        x1 = model.positions_um()
        table = model.frame_table(x1, engulfed_time_s=np.full(1, -1.0))
    finally:
        model.close()
    shift = x1.mean(axis=0) - x0.mean(axis=0)
    assert shift[1] == pytest.approx(v_um_s * 0.05, rel=0.02) and x0.mean(axis=0)[1] + shift[1] > 16.0
    rel0, rel1 = x0 - x0.mean(axis=0), x1 - x1.mean(axis=0)
    np.testing.assert_allclose(np.linalg.norm(rel1, axis=1), np.linalg.norm(rel0, axis=1), atol=1e-6)
    assert 0.0 <= table["y"][0] < 16.0
    assert table["y"][0] == pytest.approx((x1.mean(axis=0)[1]) % 16.0, abs=1e-9)
