"""Jamming: φ_free per frame, the jam frame, and the run that stops there (sim._jam, sim._run)."""

import json
import math

import h5py
import numpy as np
import pytest

import sim
from analysis import read_particles


def test_jam_state_on_constructed_series():
    rise = [0.10, 0.12, 0.14, 0.15]
    # still rising or within the tolerance band: not jammed
    assert sim.jam_state(rise, tolerance=0.02, window_frames=3) == (3, False)
    assert sim.jam_state(rise + [0.149, 0.148, 0.1475], tolerance=0.02, window_frames=3) == (3, False)
    # below (1 - 0.02) * 0.15 = 0.147 for 3 frames: confirmed; 2 frames are not enough
    assert sim.jam_state(rise + [0.146, 0.140], tolerance=0.02, window_frames=3) == (3, False)
    assert sim.jam_state(rise + [0.146, 0.140, 0.13], tolerance=0.02, window_frames=3) == (3, True)
    # a frame back inside the band restarts the window
    assert sim.jam_state(rise + [0.146, 0.148, 0.13, 0.13], tolerance=0.02, window_frames=3) == (3, False)
    # the first frame of the maximum; a later, higher maximum moves the jam frame
    assert sim.jam_state([0.1, 0.2, 0.2, 0.1, 0.1], tolerance=0.02, window_frames=1) == (1, True)
    assert sim.jam_state(rise + [0.14, 0.16], tolerance=0.02, window_frames=1) == (5, False)
    # the run ended (fronts met / no free body): the maximum so far is the jam
    assert sim.jam_state(rise, tolerance=0.02, window_frames=3, final=True) == (3, True)
    assert sim.jam_state([], tolerance=0.02, window_frames=3) == (None, False)
    # never compacted (maximum within 2 % of the start): no jam, not even when the run ends
    flat = [0.150, 0.152, 0.146, 0.14, 0.13, 0.12]
    assert sim.jam_state(flat, tolerance=0.02, window_frames=3) == (None, False)
    assert sim.jam_state(flat, tolerance=0.02, window_frames=3, final=True) == (None, False)
    # a peak before one window of frames is the start transient, not a jam
    early = [0.150, 0.160, 0.14, 0.13, 0.12]
    assert sim.jam_state(early, tolerance=0.02, window_frames=2) == (None, False)
    assert sim.jam_state(early, tolerance=0.02, window_frames=1) == (1, True)
    # rule "peak" asks only where the maximum lies
    one_frame_rise = [0.150, 0.152, 0.1531, 0.14, 0.13, 0.12]
    assert sim.jam_state(one_frame_rise, tolerance=0.02, window_frames=2, rule="peak") == (2, True)


def test_a_transient_above_v_c_is_not_a_jam_but_a_sustained_compaction_is():
    """``[stop] jam_rule = "sustained"``: the compaction must last the window that ends at the maximum.

    The transient is the φ_free series (relative to its start) of the half-size grid's Stokes run at
    40 µm/s, φ 0.10, seed 3: one frame above the start, then engulfment."""
    transient = [0.1008 * f for f in (1.000, 1.001, 1.089, 1.067, 0.759)]
    assert sim.jam_state(transient, tolerance=0.02, window_frames=2, rule="peak") == (2, True)
    assert sim.jam_state(transient, tolerance=0.02, window_frames=2) == (None, False)
    assert sim.jam_state(transient, tolerance=0.02, window_frames=2, final=True) == (None, False)
    # the same peak after a rise that lasted two frames above 1.02 x start is a jam under both rules
    pushed = [0.1008 * f for f in (1.000, 1.03, 1.06, 1.089, 1.067, 0.759)]
    for rule in sim.JAM_RULES:
        assert sim.jam_state(pushed, tolerance=0.02, window_frames=2, rule=rule) == (3, True)
    with pytest.raises(ValueError, match="jam rule"):
        sim.jam_state(pushed, tolerance=0.02, window_frames=2, rule="maximum")


def test_free_fraction_counts_free_bodies_between_the_fronts():
    x = np.array([1.0, 5.0, 6.0, 9.5])
    vol = np.array([10.0, 20.0, 30.0, 40.0])
    eng = np.array([0, 0, 1, 0], dtype=bool)
    # gap 2..9 (7 µm) × 4 µm²: only body 1 is free and inside
    phi = sim.free_fraction_between_fronts(x, vol, eng, front_lo_um=2.0, front_hi_um=9.0, cross_section_um2=4.0)
    assert phi == pytest.approx(20.0 / 28.0)
    assert sim.free_fraction_between_fronts(x, vol, eng, front_lo_um=5.0, front_hi_um=5.0,
                                            cross_section_um2=4.0) == 0.0


def _phi_free(table):
    """φ_free of one frame, from the frame's own columns and meta (independent of sim._jam)."""
    m = table.meta
    lo, hi = m["front_lo_um"], m["front_hi_um"]
    b = m["box_um"]
    free_inside = (table["engulfed"] == 0) & (table["x"] > lo) & (table["x"] < hi)
    return table.volumes_um3[free_inside].sum() / ((hi - lo) * (b[3] - b[2]) * (b[5] - b[4]))


def _phi_series(run):
    tr = run.trajectory()
    info = json.loads((run.run_dir / "run.json").read_text())
    phi = np.array([_phi_free(tr.frame(i)) for i in range(tr.n_frames)])
    np.testing.assert_allclose(phi, info["free_fraction_between_fronts"], rtol=1e-9, atol=1e-12)
    return tr, info, phi


def test_small_preset_stops_at_the_jam(small_jam_run):
    """Fronts at 15 µm/s: φ_free rises (compaction), peaks, then falls: the run stops "jammed"."""
    run = small_jam_run
    tr, info, phi = _phi_series(run)
    stop = info["scene"]["stop"]
    assert run.stop_reason == info["stop_reason"] == "jammed"
    # window: the frames each front needs to advance jam_window_um
    frame_dt_s = tr.times_s[1] - tr.times_s[0]
    window = math.ceil(stop["jam_window_um"] / (15.0 * frame_dt_s) - 1e-9)
    assert info["jam_window_frames"] == window
    jam = int(np.argmax(phi))
    assert phi[jam] > (1 + stop["jam_tolerance"]) * phi[0] and jam >= window  # it was compacted first
    limit = (1 - stop["jam_tolerance"]) * phi[jam]
    assert run.jam_frame == info["jam_frame"] == tr.jam_frame == jam
    # confirmed at the last frame (the last `window` frames below the limit) and at no earlier frame
    assert np.all(phi[-window:] < limit) and tr.n_frames - 1 - jam >= window
    for n in range(jam + window + 1, tr.n_frames):  # frames 0..n-1 did not yet confirm it
        assert not (np.all(phi[n - window:n] < limit) and n - 1 - jam >= window)
    t_jam = tr.frame(jam)
    small_run = run
    assert info["jam_time_s"] == pytest.approx(tr.times_s[jam])
    assert info["engulfed_fraction_at_jam"] == pytest.approx(np.sum(t_jam["engulfed"]) / t_jam.meta["n_initial"])
    with h5py.File(tr.path, "r") as h:
        assert int(h.attrs["jam_frame"]) == jam
        assert h.attrs["jam_time_s"] == pytest.approx(info["jam_time_s"])
        assert h.attrs["engulfed_fraction_at_jam"] == pytest.approx(info["engulfed_fraction_at_jam"])
    jammed = read_particles(small_run.run_dir / "jammed.csv")
    np.testing.assert_allclose(jammed.centers_um, t_jam.centers_um, atol=1e-6)
    assert (jammed["engulfed"] == t_jam["engulfed"]).all()
    assert (small_run.run_dir / "final.csv").exists()


def test_no_jam_without_compaction(small_fast_run):
    """Fronts at 45 µm/s > v_c: φ_free never rises 2 % above its start (the fronts engulf the platelets as they
    sweep them): no jam, the run goes on to its end, and `profile` measures its final state."""
    small_run = small_fast_run
    tr, info, phi = _phi_series(small_run)
    assert phi.max() <= (1 + info["scene"]["stop"]["jam_tolerance"]) * phi[0] or np.argmax(phi) < info["jam_window_frames"]
    assert small_run.stop_reason in ("fronts_met", "all_engulfed") and small_run.jam_frame is None
    assert info["jam_frame"] is None and tr.jam_frame is None and not (small_run.run_dir / "jammed.csv").exists()
    profile = pytest.importorskip("tomocompare.profile")
    s = profile.measure(small_run.run_dir).summary
    final = read_particles(small_run.run_dir / "final.csv")
    assert s["engulfed_fraction"] == pytest.approx(np.sum(final["engulfed"]) / info["n_bodies"])


def test_profile_measures_the_jam_frame(small_jam_run):
    small_run = small_jam_run
    profile = pytest.importorskip("tomocompare.profile")
    info = json.loads((small_run.run_dir / "run.json").read_text())
    jam = info["jam_frame"]
    tr = small_run.trajectory()
    assert 0 <= jam < tr.n_frames - 1  # the jam frame is not the last frame: the test can tell them apart
    s = profile.measure(small_run.run_dir).summary
    assert s["engulfed_fraction"] == pytest.approx(info["engulfed_fraction_at_jam"])
    ref = profile.measure(tr.frame(jam)).summary
    assert s["max_density"] == pytest.approx(ref["max_density"])
    if s["engulfed_fraction"] <= 0.3:
        assert s["structure"] != "engulfed"
    tl = profile.measure_trajectory(small_run.run_dir, frames=[0, jam], percolation=False, orientation=False)
    assert tl["jam_frame"] == jam and list(tl["frame"]) == [0, jam]


def test_validate_counts_the_engulfed_fraction_one_window_around_the_jam(small_jam_run):
    """validate-model's count-time table: the engulfed fraction at the jam frame and one confirmation window
    before and after it, each the mean of that frame's ``engulfed`` column."""
    from tomocompare.validate import _engulfed_around_jam

    tr, info, _ = _phi_series(small_jam_run)
    jam, window = info["jam_frame"], info["jam_window_frames"]
    got = _engulfed_around_jam(small_jam_run.run_dir)
    for k in (-1, 0, 1):
        frame = min(max(jam + k * window, 0), tr.n_frames - 1)
        assert got[k] == pytest.approx(np.mean(tr.frame(frame)["engulfed"]))
    assert got[0] == pytest.approx(info["engulfed_fraction_at_jam"])
    assert got[-1] <= got[0] <= got[1]  # engulfment only grows
