"""tomocompare phase-diagram: scenes per point, Dask sweep with failures and resume, the Fig. 4 drawing."""

import json
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from analysis import ENGULFED_THRESHOLD, InputError
from tomocompare.phase_diagram import plot_phase_diagram, point_key, scene_with, sweep, sweep_points


def test_scene_with_replaces_the_swept_parameters_only():
    import sim

    base = sim.preset("small")
    s = scene_with(base, radius_mean_um=3.0, front_velocity_um_s=40.0, volume_fraction=0.1)
    p = s.params
    assert p["particles"]["radius_mean_um"] == 3.0
    assert p["fronts"]["speed_um_s"] == 40.0
    assert p["particles"]["volume_fraction"] == 0.1 and p["particles"]["n"] is None
    assert p["box"] == base.params["box"] and p["model"] == base.params["model"]
    assert scene_with(base, radius_mean_um=None).params["particles"] == base.params["particles"]
    with pytest.raises(InputError, match="cannot sweep 'viscosity'"):
        scene_with(base, viscosity=1.0)
    with pytest.raises(InputError, match="volume_fraction"):  # the scene's own validation
        scene_with(base, volume_fraction=0.9)


def test_sweep_points_and_keys():
    pts = sweep_points([3, 4], [15, 25, 40], [0.1, 0.18])
    assert len(pts) == 12
    keys = [point_key(**p) for p in pts]
    assert len(set(keys)) == 12 and keys[0] == "r3_v15_phi0.1"
    assert point_key(4.0, 25.0) == "r4_v25"


def test_figure_draws_one_marker_per_point_and_an_isodensity_map(tmp_path):
    rng = np.random.default_rng(0)
    pts = []
    for r in (2.0, 3.0, 4.0):
        for v in (10.0, 25.0, 40.0):
            cls = "engulfed" if v == 40 else ("compact" if r == 2 else "sandwich")
            pts.append({"radius_mean_um": r, "front_velocity_um_s": v, "volume_fraction": None, "status": "ok",
                        "structure": cls, "max_density": 0.3 + 0.01 * r + rng.uniform(0, 0.01)})
    pts.append({"radius_mean_um": 5.0, "front_velocity_um_s": 10.0, "volume_fraction": None, "status": "failed",
                "structure": None, "max_density": None})
    path, fig = plot_phase_diagram(pts, tmp_path / "pd.png", return_figure=True)
    assert path.stat().st_size > 0
    ax = fig.axes[0]
    gids = [c.get_gid() for c in ax.collections if c.get_gid()]
    assert sorted(gids) == sorted(["class:engulfed"] * 3 + ["class:compact"] * 2 + ["class:sandwich"] * 4
                                  + ["class:failed"])
    from matplotlib.contour import ContourSet

    assert any(isinstance(c, ContourSet) for c in ax.collections)  # the iso-density map under the markers


def test_sweep_on_a_local_cluster_reports_failures_and_resumes(tmp_path):
    """Two real (tiny) LAMMPS points and two that the scene rejects, on a LocalCluster; then the same
    sweep again on an existing cluster given by its address."""
    import sim

    from tomocompare.demo import quick_scene

    base = quick_scene(sim.preset("small"))
    kw = dict(radii_um=(2.0, 3.0), velocities_um_s=(25.0,), volume_fractions=(0.12, 0.9), base=base, n_workers=2)
    res = sweep(tmp_path / "pd", **kw)
    by = {p["key"]: p for p in res.points}
    assert sorted(by) == sorted(["r2_v25_phi0.12", "r3_v25_phi0.12", "r2_v25_phi0.9", "r3_v25_phi0.9"])
    for key in ("r2_v25_phi0.9", "r3_v25_phi0.9"):
        assert by[key]["status"] == "failed" and "volume_fraction" in by[key]["error"]
    for key, r in (("r2_v25_phi0.12", 2.0), ("r3_v25_phi0.12", 3.0)):
        p = by[key]
        assert p["status"] == "ok", p.get("error")
        run = json.loads((tmp_path / "pd" / "points" / key / "run" / "run.json").read_text())
        # the run used the point's parameters
        assert run["scene"]["particles"]["radius_mean_um"] == r and run["scene"]["fronts"]["speed_um_s"] == 25.0
        # the study's criterion: engulfed structure when > 30 % of the initial particles were engulfed
        assert (p["structure"] == "engulfed") == (p["engulfed_fraction"] > ENGULFED_THRESHOLD)
        assert 0.0 < p["max_density"] < 1.0
    rows = (tmp_path / "pd" / "phase_diagram.csv").read_text().strip().splitlines()
    assert len(rows) == 5 and rows[0].startswith("key,radius_mean_um,front_velocity_um_s")
    assert res.figure.stat().st_size > 0
    done = {k: (tmp_path / "pd" / "points" / k / "point.json").stat().st_mtime_ns
            for k in ("r2_v25_phi0.12", "r3_v25_phi0.12")}
    # the rerun goes to an existing cluster (--scheduler ADDRESS); finished points are not run again
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        again = {p["key"]: p for p in sweep(tmp_path / "pd", scheduler=cluster.scheduler_address, **kw).points}
    for k, mtime in done.items():
        assert again[k]["status"] == "cached"
        assert again[k]["structure"] == by[k]["structure"]
        assert (tmp_path / "pd" / "points" / k / "point.json").stat().st_mtime_ns == mtime
    assert again["r2_v25_phi0.9"]["status"] == "failed"  # failures are retried, not remembered


def test_a_point_run_with_another_base_scene_is_neither_reused_nor_overwritten(tmp_path):
    """A finished point is reused only if its run is of the scene asked for now: after a key of the base scene
    changed, the point reports the stale folder (one line) and leaves the earlier run as it was."""
    import sim

    from tomocompare.demo import quick_scene
    from tomocompare.phase_diagram import run_point

    base = quick_scene(sim.preset("small"))
    point = {"radius_mean_um": 2.0, "front_velocity_um_s": 25.0, "volume_fraction": 0.12}
    first = run_point(point, base, tmp_path)
    assert first["status"] == "ok", first.get("error")
    assert run_point(point, base, tmp_path)["status"] == "cached"
    folder = tmp_path / "points" / first["key"]
    before = {f: f.stat().st_mtime_ns for f in folder.rglob("*") if f.is_file()}
    changed = scene_with(base).replace(model={"thermal_noise": "on"})
    stale = run_point(point, changed, tmp_path)
    assert stale["status"] == "failed" and "holds a run of another scene" in stale["error"]
    assert "\n" not in stale["error"] and "run.json" in stale["error"]
    assert {f: f.stat().st_mtime_ns for f in folder.rglob("*") if f.is_file()} == before


def test_cli_rejects_bad_values_in_one_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "tomocompare.cli", "phase-diagram", "-o", str(tmp_path / "x"),
                           "--radii", "3,-1"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "--radii" in proc.stderr and "> 0" in proc.stderr  # at parse time
    assert not (tmp_path / "x").exists()


def test_sweep_on_a_cluster_of_separate_worker_processes(tmp_path):
    """Several machines, as a user runs it: a `dask scheduler` and two `dask worker` processes (started here,
    on loopback), `phase-diagram --scheduler ADDRESS`; each worker runs LAMMPS itself and writes its point into
    the shared sweep folder."""
    import os

    from dask_cluster import dask_cluster

    env = {**os.environ, "TOMOCOMPARE_PROGRESS": "0"}
    with dask_cluster(tmp_path, env) as address:
        scene = tmp_path / "tiny.toml"
        scene.write_text('name = "tiny"\nseed = 2\n[particles]\nshape = "platelet"\nvolume_fraction = 0.08\nradius_mean_um = 2.5\n'
                         '[box]\nsize_um = [16.0, 16.0, 16.0]\n[output]\nframe_interval_s = 0.01\n')
        proc = subprocess.run([sys.executable, "-m", "tomocompare.cli", "phase-diagram", "-o", str(tmp_path / "pd"),
                               "--scene", str(scene), "--radii", "2,2.5", "--velocities", "45", "--scheduler",
                               address], env=env, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr
        points = json.loads((tmp_path / "pd" / "phase_diagram.json").read_text())["points"]
        assert [p["status"] for p in points] == ["ok", "ok"], [p.get("error") for p in points]
        for p in points:  # each run finished on a worker, in the sweep folder the workers share
            info = json.loads((Path(p["run_dir"]) / "run.json").read_text())
            assert info["status"] == "complete" and p["max_density"] is not None

