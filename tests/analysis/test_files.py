"""The one output mechanism (analysis._files) and the progress display (analysis._progress), issue 15/17."""

import io
import os
import shutil

import pytest

import analysis._files as files
from analysis import MARKER, InputError, Output, atomic_path, output_set, progress
from analysis import _progress


def _leftovers(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


# ------------------------------------------------------------------ atomic_path
def test_an_existing_directory_is_not_replaced_by_a_file(tmp_path):
    """Finding 1: atomic_path used to rmtree a directory standing where a file output goes."""
    (tmp_path / "out.csv").mkdir()
    (tmp_path / "out.csv" / "data.tif").write_bytes(b"precious")
    with pytest.raises(InputError, match="is a directory, not replaced"):
        with atomic_path(tmp_path / "out.csv") as tmp:
            tmp.write_text("x")
    assert (tmp_path / "out.csv" / "data.tif").read_bytes() == b"precious"
    assert _leftovers(tmp_path) == []


def test_a_folder_output_replaces_only_an_earlier_output_of_its_kind(tmp_path):
    target = tmp_path / "s.zarr"
    target.mkdir()  # an empty folder holds nothing to lose
    with atomic_path(target, directory=True, kind="zarr") as tmp:
        (tmp / "a").write_text("1")
    assert (target / MARKER).read_text().strip() == "zarr"
    with atomic_path(target, directory=True, kind="zarr") as tmp:  # an earlier zarr output: replaced
        (tmp / "b").write_text("2")
    assert sorted(p.name for p in target.iterdir()) == sorted([MARKER, "b"])
    with pytest.raises(InputError, match="not an earlier report output"):  # another kind: refused
        with atomic_path(target, directory=True, kind="report"):
            pass
    foreign = tmp_path / "mine.zarr"
    foreign.mkdir()
    (foreign / "data").write_text("mine")
    with pytest.raises(InputError, match="not an earlier zarr output"):
        with atomic_path(foreign, directory=True, kind="zarr"):
            pass
    assert (foreign / "data").read_text() == "mine"
    assert _leftovers(tmp_path) == []


def test_replacing_a_folder_keeps_the_old_one_until_the_new_one_is_in_place(tmp_path, monkeypatch):
    """Finding 1: rmtree-then-rename left a moment with no output; now rename aside, rename, delete."""
    target = tmp_path / "rep"
    with atomic_path(target, directory=True, kind="report") as tmp:
        (tmp / "v").write_text("old")
    seen = []
    real_rmtree = shutil.rmtree

    def spy(path, *a, **k):
        seen.append((target / "v").read_text() if target.exists() else None)
        return real_rmtree(path, *a, **k)

    monkeypatch.setattr(files.shutil, "rmtree", spy)
    with atomic_path(target, directory=True, kind="report") as tmp:
        (tmp / "v").write_text("new")
    assert seen == ["new"]  # the old folder was deleted only once the new one stood at the target
    assert (target / "v").read_text() == "new" and _leftovers(tmp_path) == []


def test_a_failed_write_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError):
        with atomic_path(tmp_path / "a.csv") as tmp:
            tmp.write_text("half")
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ output_set
def test_outputs_are_written_together_or_not_at_all(tmp_path):
    """Finding 6: `voxelize --labels-out x.png` left out.tif; `--json /missing/s.json` left p.csv."""
    a, b = tmp_path / "a.csv", tmp_path / "b.json"
    with pytest.raises(RuntimeError):
        with output_set([("-o", a), ("--json", b)]):
            with atomic_path(a) as tmp:
                tmp.write_text("a")
            assert not a.exists()  # staged, not yet committed
            raise RuntimeError("the second output failed")
    assert list(tmp_path.iterdir()) == []
    with output_set([("-o", a), ("--json", b)]):
        with atomic_path(a) as tmp:
            tmp.write_text("a")
        with atomic_path(b) as tmp:
            tmp.write_text("b")
        assert files.current_path(a).read_text() == "a"  # code can read back what it staged
    assert a.read_text() == "a" and b.read_text() == "b" and _leftovers(tmp_path) == []


@pytest.mark.parametrize("case", ["same-as-input", "holds-input", "missing-parent", "parent-is-file", "twice",
                                  "existing-dir"])
def test_outputs_are_checked_before_any_work(tmp_path, case):
    inp = tmp_path / "in" / "stack.tif"
    inp.parent.mkdir()
    inp.write_bytes(b"input")
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    outputs = {"same-as-input": [("-o", inp)], "holds-input": [("-o", inp.parent)],
               "missing-parent": [("-o", tmp_path / "no" / "x.csv")],
               "parent-is-file": [("-o", tmp_path / "afile" / "x.csv")],
               "twice": [("-o", tmp_path / "x.csv"), ("--json", tmp_path / "x.csv")],
               "existing-dir": [("-o", tmp_path / "adir")]}[case]
    ran = []
    with pytest.raises(InputError) as err:
        with output_set(outputs, inputs=[inp]):
            ran.append(True)
    assert not ran and "\n" not in str(err.value) and str(err.value).startswith(outputs[-1][0])
    assert inp.read_bytes() == b"input"


def test_two_datasets_of_one_hdf5_file_are_staged_together(tmp_path):
    import h5py
    import numpy as np

    from analysis import Volume
    from tomocompare.io import write_volume

    f = tmp_path / "v.h5"
    with output_set([Output("-o", f"{f}:/a"), Output("--labels", f"{f}:/b")]):
        write_volume(Volume(np.zeros((3, 3, 3), np.uint8), 1.0), f"{f}:/a")
        write_volume(Volume(np.ones((3, 3, 3), np.uint8), 1.0), f"{f}:/b")
        assert not f.exists()
    with h5py.File(f) as h:
        assert sorted(h) == ["a", "b"]
    assert _leftovers(tmp_path) == []


# ------------------------------------------------------------------ progress (issue 17)
class _Stream(io.StringIO):
    def __init__(self, tty):
        super().__init__()
        self.tty = tty

    def isatty(self):
        return self.tty


@pytest.mark.parametrize("env,tty,shown", [({}, True, "bar"), ({}, False, "lines"),
                                           ({"TQDM_DISABLE": "1"}, True, "nothing"),
                                           ({"TOMOCOMPARE_PROGRESS": "0"}, True, "nothing")])
def test_progress_only_on_a_terminal(monkeypatch, env, tty, shown):
    monkeypatch.delenv("TQDM_DISABLE", raising=False)
    monkeypatch.setenv("TOMOCOMPARE_PROGRESS", "1")
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    stream = _Stream(tty)
    monkeypatch.setattr("sys.stderr", stream)
    monkeypatch.setattr(_progress, "LOG_INTERVAL_S", 0.0)
    assert list(progress(range(3), desc="work", unit="slab")) == [0, 1, 2]
    text = stream.getvalue()
    if shown == "nothing":
        assert text == ""
    elif shown == "lines":
        lines = text.splitlines()
        assert lines[0] == "work: 1/3 slab (33%), 0 s, ETA 0 s" and lines[-1].endswith("done")
        assert "\r" not in text and "\x1b" not in text
    else:
        assert "work" in text and "\r" in text  # tqdm's bar


def test_log_lines_are_rate_limited(monkeypatch):
    stream = _Stream(False)
    monkeypatch.setattr("sys.stderr", stream)
    monkeypatch.setenv("TOMOCOMPARE_PROGRESS", "1")
    bar = progress(total=1000, desc="fast")  # LOG_INTERVAL_S (10 s) never passes here
    for _ in range(1000):
        bar.update()
    bar.close()
    assert stream.getvalue() == ""


def test_quiet_on_every_subcommand(monkeypatch, tmp_path):
    from tomocompare.cli import build_parser, main

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert sub.choices and all("--quiet" in p._option_string_actions for p in sub.choices.values())
    monkeypatch.setenv("TOMOCOMPARE_PROGRESS", "1")
    assert main(["profile", str(tmp_path / "nope.csv"), "-o", str(tmp_path / "p.csv"), "--quiet"]) == 2
    assert os.environ["TOMOCOMPARE_PROGRESS"] == "1"  # restored after the command
