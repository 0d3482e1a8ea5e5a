"""Fuzzing the readers of user files (issue 15): arbitrary bytes give a valid result or an InputError.

Never another exception (UnicodeDecodeError, csv.Error, KeyError, OverflowError, ...), and an
InputError's message is one line that names the file. Covered: the CSV particle table
(:func:`analysis.read_particles`), the TOML scene (:func:`sim.load_scene`) and ``run.json``
(:func:`tomocompare.io.read_run_json`, the command line's reader). Inputs are drawn both as raw
bytes and as near-valid text (a valid file with a few characters changed), where the bugs live.
"""

import json

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from analysis import InputError, ParticleTable, read_particles
from sim import load_scene
from tomocompare.io import read_run_json

SETTINGS = dict(max_examples=200, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

GOOD_CSV = ("id,shape,x,y,z,radius,thickness,nx,ny,nz\n"
            "0,platelet,2,5,5,1.5,0.5,1,0,0\n"
            "1,cube,4,5,5,0.5,1,0,1,0\n"
            "2,sphere,6,5,5,1,2,0,0,1\n")
GOOD_TOML = ('name = "fuzz"\nseed = 3\n[particles]\nshape = "platelet"\nradius_mean_um = 4.0\nn = 10\n'
             '[fronts]\nspeed_um_s = 15.0\n')
GOOD_RUN = json.dumps({"wavelength_um": 12.0, "box_um": [0, 12, 0, 10, 0, 10], "jam_frame": 3, "n_initial": 10,
                       "wall_axis": "x", "seed": 1})
ALPHABET = st.sampled_from(list(",\n\r\"'#.-+eE0123456789 \t=[]{}:nanifxyz\x00\xe9\u2028") + ["nan", "inf", "1e400"])


def _mutations(good: str):
    """A valid text with up to 6 characters replaced, inserted or deleted."""
    edit = st.tuples(st.integers(0, len(good)), st.sampled_from(("replace", "insert", "delete")), ALPHABET)

    def apply(edits):
        text = good
        for pos, op, ch in edits:
            pos = min(pos, len(text))
            if op == "replace":
                text = text[:pos] + ch + text[pos + 1:]
            elif op == "insert":
                text = text[:pos] + ch + text[pos:]
            else:
                text = text[:pos] + text[pos + 1:]
        return text.encode("utf-8")

    return st.lists(edit, min_size=1, max_size=6).map(apply)


def _inputs(good: str):
    return st.one_of(st.binary(max_size=400), _mutations(good), st.text(max_size=200).map(str.encode))


def _check_error(exc: InputError, name: str):
    text = str(exc)
    assert "\n" not in text, text
    assert name in text, text


@settings(**SETTINGS)
@given(content=_inputs(GOOD_CSV))
def test_csv_particle_table(tmp_path_factory, content):
    path = tmp_path_factory.mktemp("csv") / "fuzz.csv"
    path.write_bytes(content)
    try:
        table = read_particles(path)
    except InputError as exc:
        _check_error(exc, "fuzz.csv")
        return
    assert isinstance(table, ParticleTable)


@settings(**SETTINGS)
@given(content=_inputs(GOOD_TOML))
def test_toml_scene(tmp_path_factory, content):
    path = tmp_path_factory.mktemp("toml") / "fuzz.toml"
    path.write_bytes(content)
    try:
        scene = load_scene(path)
    except InputError as exc:
        _check_error(exc, "fuzz.toml")
        return
    assert scene.params["particles"]


@settings(**SETTINGS)
@given(content=_inputs(GOOD_RUN))
def test_run_json(tmp_path_factory, content):
    run = tmp_path_factory.mktemp("run")
    (run / "run.json").write_bytes(content)
    try:
        meta = read_run_json(run)
    except InputError as exc:
        _check_error(exc, "run.json")
        return
    assert isinstance(meta, dict)


GOOD_CHECKPOINT = json.dumps({"version": 2, "frame": 1, "step": 100, "restart": "restart/frame_000001.restart",
                              "engulfed_time_s": [None, 0.002], "phi_free": [0.1, 0.12], "compression": {},
                              "status": "running", "stop_reason": None})


def _checkpoint_dir(root):
    """A run directory whose restart file and two-frame trajectory back GOOD_CHECKPOINT."""
    import h5py

    (root / "restart").mkdir()
    (root / "restart" / "frame_000001.restart").write_bytes(b"restart")
    with h5py.File(root / "trajectory.h5", "w") as h:
        h.create_group("frames/000000")
        h.create_group("frames/000001")
    return root


@settings(**SETTINGS)
@given(content=_inputs(GOOD_CHECKPOINT))
def test_checkpoint(tmp_path_factory, content):
    """``checkpoint.json`` (what ``--resume`` continues from): a validated Checkpoint or one InputError line."""
    from sim._checkpoint import Checkpoint, read_checkpoint

    run = _checkpoint_dir(tmp_path_factory.mktemp("ck"))
    (run / "checkpoint.json").write_bytes(content)
    try:
        ck = read_checkpoint(run, n_bodies=2, frame_steps=100)
    except InputError as exc:
        _check_error(exc, "checkpoint")
        return
    assert isinstance(ck, Checkpoint) and ck.restart == "restart/frame_000001.restart" and ck.step == 100 * ck.frame
