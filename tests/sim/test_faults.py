"""Runs killed anywhere resume to the uninterrupted result; text from files never reaches LAMMPS."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import sim
from analysis import InputError

ROOT = Path(__file__).resolve().parents[2]


def _scene_dict():
    return {"name": "faults", "seed": 4, "particles": {"shape": "platelet", "n": 8, "radius_mean_um": 3.0},
            "box": {"size_um": [16.0, 16.0, 16.0]}, "fronts": {"speed_um_s": 25.0},
            "model": {"thermal_noise": "on"}, "output": {"frame_interval_s": 0.008}, "stop": {"max_time_s": 0.12}}


def _cli(args, **kw):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "TOMOCOMPARE_PROGRESS": "0"}
    return subprocess.Popen([sys.executable, "-m", "tomocompare.cli", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def _frames(run_dir):
    tr = sim.open_trajectory(run_dir)
    return [(tr.frame(i).centers_um, np.asarray(tr.frame(i)["engulfed"])) for i in range(tr.n_frames)], tr


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    d = tmp_path_factory.mktemp("faults")
    scene = d / "scene.toml"
    scene.write_text(sim.scene.scene_to_toml(sim.load_scene(_scene_dict())))
    t0 = time.perf_counter()
    p = _cli(["simulate", str(scene), "-o", str(d / "whole")])
    out, err = p.communicate(timeout=600)
    assert p.returncode == 0, err
    return scene, d / "whole", time.perf_counter() - t0


def test_killed_at_random_points_and_resumed_gives_the_uninterrupted_frames(reference, tmp_path):
    """SIGTERM, SIGKILL and SIGINT at 21 random instants of a run (seeded), each followed by ``--resume``
    until it completes: the same frames, bit for bit, the same final table and the same run summary as the
    uninterrupted run (thermal noise on, so the random streams must be resumed exactly too)."""
    scene, whole, wall = reference
    ref, ref_tr = _frames(whole)
    ref_info = json.loads((whole / "run.json").read_text())
    rng = np.random.default_rng(20261215)
    signals = [signal.SIGTERM, signal.SIGKILL, signal.SIGINT]
    for trial in range(21):
        run_dir = tmp_path / f"t{trial}"
        p = _cli(["simulate", str(scene), "-o", str(run_dir)])
        time.sleep(float(rng.uniform(0.2, 0.95)) * wall)
        p.send_signal(signals[trial % 3])
        p.communicate(timeout=600)
        for _ in range(3):  # resume (a run killed before its first frame starts over)
            args = ["simulate", "-o", str(run_dir), "--resume"] if (run_dir / "checkpoint.json").exists() \
                else ["simulate", str(scene), "-o", str(run_dir)]
            q = _cli(args)
            _, err = q.communicate(timeout=600)
            if q.returncode == 0:
                break
        assert q.returncode == 0, f"trial {trial}: {err}"
        got, tr = _frames(run_dir)
        assert len(got) == len(ref), f"trial {trial}"
        for (xa, ea), (xb, eb) in zip(ref, got):
            np.testing.assert_array_equal(xa, xb)
            np.testing.assert_array_equal(ea, eb)
        np.testing.assert_array_equal(tr.times_s, ref_tr.times_s)
        assert (run_dir / "final.csv").read_text() == (whole / "final.csv").read_text()
        info = json.loads((run_dir / "run.json").read_text())
        for key in ("status", "stop_reason", "n_frames", "steps", "jam_frame", "engulfed_fraction"):
            assert info[key] == ref_info[key], (trial, key)
        assert not list(run_dir.glob(".*.tmp*")), f"trial {trial}: temporary files left"


def test_text_in_the_checkpoint_never_reaches_lammps(tmp_path):
    """4889b0e pasted the checkpoint's "restart" value into LAMMPS input: a `shell` command ran."""
    scene = sim.load_scene(_scene_dict())
    sim.run(scene, tmp_path / "r", max_steps=500)
    ck_path = tmp_path / "r" / "checkpoint.json"
    ck = json.loads(ck_path.read_text())
    marker = tmp_path / "MARKER"
    for key, value in (("restart", ck["restart"] + f"\nshell touch {marker}"), ("step", f"0\nshell touch {marker}"),
                       ("frame", "1; shell touch x")):
        bad = dict(ck, **{key: value})
        ck_path.write_text(json.dumps(bad))
        with pytest.raises(InputError, match=key):
            sim.run(scene, tmp_path / "r", resume=True)
        assert not marker.exists()


@pytest.mark.parametrize("name", ["with space", "dollar $HOME x", "hash # x", "quote ' \" x"])
def test_run_directories_with_any_characters(tmp_path, name):
    """4889b0e: a space or `$` crashed with a raw LAMMPS exception, `#` truncated the path and wrote the
    LAMMPS log outside the run directory."""
    run_dir = tmp_path / name
    res = sim.run(sim.load_scene(_scene_dict()), run_dir, max_steps=200)
    assert res.status == "interrupted" and (run_dir / "log.lammps").stat().st_size > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]  # nothing written beside it


def test_a_run_killed_after_its_last_frame_is_finished_by_resume(tmp_path):
    """4889b0e: --resume printed "running (None) after 0 steps", rc 0, and never wrote final.csv."""
    scene = sim.load_scene(_scene_dict())
    done = sim.run(scene, tmp_path / "r")
    final = (tmp_path / "r" / "final.csv").read_text()
    info = json.loads((tmp_path / "r" / "run.json").read_text())
    (tmp_path / "r" / "final.csv").unlink()
    (tmp_path / "r" / "run.json").write_text(json.dumps(dict(info, status="running")))
    again = sim.run(scene, tmp_path / "r", resume=True)
    assert again.status == "complete" and (again.steps, again.n_frames) == (done.steps, done.n_frames)
    assert (tmp_path / "r" / "final.csv").read_text() == final
    assert json.loads((tmp_path / "r" / "run.json").read_text())["status"] == "complete"


def test_resume_without_the_frames_it_continues_from_is_refused(tmp_path):
    """4889b0e: with trajectory.h5 missing --resume silently dropped the earlier frames."""
    scene = sim.load_scene(_scene_dict())
    sim.run(scene, tmp_path / "r", max_steps=700)
    (tmp_path / "r" / "trajectory.h5").unlink()
    with pytest.raises(InputError, match="frames"):
        sim.run(scene, tmp_path / "r", resume=True)
    (tmp_path / "r" / "checkpoint.json").write_text("{not json")
    with pytest.raises(InputError, match="checkpoint"):
        sim.run(scene, tmp_path / "r", resume=True)
