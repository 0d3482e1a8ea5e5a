"""Catalogue of bad inputs (issue 15): every one ends with exit code 2 and ONE line on stderr.

Each case runs ``tomocompare.cli.main`` in-process and checks:
* exit code 2;
* stderr is exactly one line ``tomocompare SUBCOMMAND: error: ...`` naming the file or option and
  what is wrong (the case's words);
* the output folder holds exactly what it held before (no output, no temporary file);
* every input file is byte-identical afterwards.

Inputs are tiny (a 5-particle table, 20³ stacks) and nothing here starts LAMMPS: the ``simulate``
and ``phase-diagram`` cases fail while their options are checked. The SIGTERM and read-only-install
cases run the command line in a subprocess.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from analysis import ParticleTable, Volume, write_particles
from tomocompare.cli import main
from tomocompare.io import write_volume

ROOT = Path(__file__).resolve().parents[2]
HEADER = "id,shape,x,y,z,radius,thickness,nx,ny,nz\n"
ROW = "{i},platelet,{x},5,5,1.5,0.5,1,0,0\n"


def _csv(rows: str) -> bytes:
    return (HEADER + rows).encode()


def _good_rows(n=5) -> str:
    return "".join(ROW.format(i=i, x=2 + 1.5 * i) for i in range(n))


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """The inputs every case reads (never written to by any case)."""
    import h5py

    d = tmp_path_factory.mktemp("inputs")
    t = ParticleTable({"id": np.arange(5), "shape": ["platelet"] * 5, "x": np.linspace(2, 8, 5), "y": [5.0] * 5,
                       "z": [5.0] * 5, "radius": [1.5] * 5, "thickness": [0.5] * 5, "nx": [1.0] * 5,
                       "ny": [0.0] * 5, "nz": [0.0] * 5})
    write_particles(t, d / "p.csv")
    write_particles(t, d / "t.h5")
    with h5py.File(d / "t.h5", "a") as h:
        h.create_dataset("stack", data=np.zeros((20, 20, 20), np.uint8))
        h["stack"].attrs["voxel_size_um"] = [0.5, 0.5, 0.5]
        h.create_dataset("huge", shape=(10**5, 10**5, 10**5), dtype=np.uint8, chunks=(32, 32, 32))
        h["huge"].attrs["voxel_size_um"] = [0.5, 0.5, 0.5]
        h.create_dataset("flat", data=np.zeros((20, 20), np.uint8))
        h.create_dataset("words", data=np.array([b"a", b"b"]))
    rng = np.random.default_rng(0)
    grey = (rng.random((20, 20, 20)) * 80).astype(np.uint8)
    grey[:, :, 8:12] += 120
    write_volume(Volume(grey, 0.5), d / "stack.tif")
    f = rng.random((20, 20, 20)).astype(np.float32)
    f[3, 4, 5] = np.nan
    write_volume(Volume(f, 0.5), d / "nan.tif")
    import tifffile

    tifffile.imwrite(d / "nocal.tif", grey)
    tifffile.imwrite(d / "flat.tif", grey[0])
    tifffile.imwrite(d / "rgb.tif", np.zeros((4, 20, 20, 3), np.uint8), photometric="rgb")
    (d / "garbage.tif").write_bytes(b"II*\x00garbage that is no TIFF")
    (d / "empty_folder").mkdir()
    (d / "empty_folder" / "readme.txt").write_text("no slices here")
    import zarr

    z = zarr.create_array(store=str(d / "s.zarr"), shape=(20, 20, 20), dtype=np.uint8, chunks=(20, 20, 20))
    z.attrs.update({"voxel_size_um": [0.5, 0.5, 0.5]})
    tables = {
        "latin1.csv": HEADER.encode() + "0,platelet,2,5,5,1.5,0.5,1,0,0 # caf\xe9\n".encode("latin-1"),
        "utf16.csv": _csv(_good_rows()).decode().encode("utf-16"),
        "nul.csv": _csv("0,platelet,2,5,5,1.5,0.5,1,0,0\x00\n"),
        "empty.csv": b"",
        "missing_col.csv": b"id,shape,x,y,z,radius\n0,platelet,1,1,1,1\n",
        "tiny.csv": _csv("0,platelet,2,5,5,1e-300,0.5,1,0,0\n"),
        "subvoxel.csv": _csv("0,sphere,2,5,5,0.01,0.02,1,0,0\n"),
        "bigid.csv": _csv("100000000000000000000,platelet,2,5,5,1.5,0.5,1,0,0\n"),
        "nan.csv": _csv("0,platelet,nan,5,5,1.5,0.5,1,0,0\n"),
        "negr.csv": _csv("0,platelet,2,5,5,-1,0.5,1,0,0\n"),
        "zeron.csv": _csv("0,platelet,2,5,5,1.5,0.5,0,0,0\n"),
        "shape.csv": _csv("0,banana,2,5,5,1.5,0.5,1,0,0\n"),
        "ragged.csv": _csv("0,platelet,2,5,5,1.5\n"),
        "dupid.csv": _csv("0,platelet,2,5,5,1.5,0.5,1,0,0\n0,platelet,4,5,5,1.5,0.5,1,0,0\n"),
        "duphead.csv": b"id,shape,x,x,y,z,radius,thickness,nx,ny,nz\n0,platelet,1,1,1,1,1,0.5,1,0,0\n",
        "word.csv": _csv("0,platelet,two,5,5,1.5,0.5,1,0,0\n"),
        "fracid.csv": _csv("0.5,platelet,2,5,5,1.5,0.5,1,0,0\n"),
    }
    for name, content in tables.items():
        (d / name).write_bytes(content)
    (d / "garbage.npz").write_bytes(b"PK\x03\x04 not a zip")
    (d / "p.xyz").write_text("1 2 3\n")
    runs = {
        "run_ok": {"wavelength_um": 12.0, "box_um": [0, 12, 0, 10, 0, 10]},
        "run_garbage": b"{not json",
        "run_latin1": '{"name": "caf\xe9"}'.encode("latin-1"),
        "run_list": b"[1, 2, 3]",
        "run_lambda": {"wavelength_um": "abc"},
        "run_lambda0": {"wavelength_um": 0},
        "run_jam": {"jam_frame": -3},
        "run_box": {"box_um": [0, 1, 2]},
        "run_axis": {"wall_axis": "w"},
        "run_empty": b"",
    }
    for name, meta in runs.items():
        (d / name).mkdir()
        (d / name / "run.json").write_bytes(meta if isinstance(meta, bytes) else json.dumps(meta).encode())
        (d / name / "final.csv").write_bytes((d / "p.csv").read_bytes())
    scenes = {
        "latin1.toml": 'name = "caf\xe9"\n'.encode("latin-1"),
        "invalid.toml": b"name = = 3\n",
        "unknown.toml": b'colour = "red"\n',
        "negative.toml": b"[particles]\nradius_mean_um = -4.0\n",
        "nan.toml": b"[particles]\nradius_mean_um = nan\n",
        "type.toml": b'[particles]\nradius_mean_um = "big"\n',
    }
    for name, text in scenes.items():
        (d / name).write_bytes(text)
    return d


def _snapshot(folder: Path) -> dict:
    out = {}
    for p in sorted(folder.rglob("*")):
        rel = str(p.relative_to(folder))
        out[rel] = "dir" if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def _setup_dir(name, *, files=()):
    def setup(out: Path, data: Path):
        (out / name).mkdir()
        for f in files:
            (out / name / Path(f).name).write_bytes((data / f).read_bytes())
    return setup


def _setup_file(name, content=b"keep me\n"):
    def setup(out: Path, data: Path):
        (out / name).write_bytes(content)
    return setup


V = ["voxelize", "{d}/p.csv", "-o", "{o}/v.tif", "--voxel-size", "0.5"]
S = ["segment", "{d}/stack.tif", "-o", "{o}/s.csv"]
P = ["profile", "{d}/p.csv", "-o", "{o}/prof.csv"]
R = ["report", "--model", "{d}/p.csv", "--experiment", "{d}/p.csv", "-o", "{o}/rep", "--no-render"]
SIM = ["simulate", "--preset", "small", "-o", "{o}/run"]
PD = ["phase-diagram", "-o", "{o}/pd"]
DEMO = ["demo", "-o", "{o}/demo", "--quick"]

# (id, argv, words the line must hold, setup of the output folder or None)
CASES = [
    # ---- voxelize: option values (finding 5, 7, 8)
    ("vox-seed-negative", V + ["--seed", "-1", "--noise-sigma", "0.1"], ["--seed", "-1"], None),
    ("vox-seed-word", V + ["--seed", "abc"], ["--seed", "integer"], None),
    ("vox-voxel-zero", V[:-1] + ["0"], ["--voxel-size", "> 0"], None),
    ("vox-voxel-negative", V[:-1] + ["-1"], ["--voxel-size", "> 0"], None),
    ("vox-voxel-nan", V[:-1] + ["nan"], ["--voxel-size", "finite"], None),
    ("vox-voxel-inf", V[:-1] + ["inf"], ["--voxel-size", "finite"], None),
    ("vox-voxel-two", V + ["0.5"], ["voxel size", "1 or 3"], None),
    ("vox-margin-negative", V + ["--margin", "-1"], ["--margin", ">= 0"], None),
    ("vox-margin-nan", V + ["--margin", "nan"], ["--margin", "finite"], None),
    ("vox-psf-negative", V + ["--psf-sigma", "-1"], ["--psf-sigma", ">= 0"], None),
    ("vox-psf-nan", V + ["--psf-sigma", "nan"], ["--psf-sigma", "finite"], None),
    ("vox-psf-huge", V + ["--psf-sigma", "1e6"], ["psf_sigma_um", "extent"], None),
    ("vox-noise-negative", V + ["--noise-sigma", "-0.1"], ["--noise-sigma", ">= 0"], None),
    ("vox-photons-zero", V + ["--poisson-photons", "0"], ["--poisson-photons", "> 0"], None),
    ("vox-background-5", V + ["--background", "5", "--foreground", "10"], ["--background", "[0, 1]"], None),
    ("vox-foreground-below", V + ["--background", "0.5", "--foreground", "0.4"], ["--foreground", "exceed"], None),
    ("vox-halo-inf", V + ["--halo", "inf"], ["--halo", "finite"], None),
    ("vox-supersample-zero", V + ["--supersample", "0"], ["--supersample", "1..32"], None),
    ("vox-supersample-three", V + ["--supersample", "3", "--mode", "fraction"], ["supersample", "one of"], None),
    ("vox-box-reversed", V + ["--box", "5", "1", "0", "10", "0", "10"], ["box", "x1"], None),
    ("vox-box-nan", V + ["--box", "nan", "1", "0", "10", "0", "10"], ["--box", "finite"], None),
    ("vox-box-and-margin", V + ["--box", "0", "12", "0", "10", "0", "10", "--margin", "1"], ["--margin"], None),
    ("vox-bit-depth", V + ["--bit-depth", "12"], ["--bit-depth", "invalid choice"], None),
    ("vox-mode", V + ["--mode", "grey"], ["--mode", "invalid choice"], None),
    ("vox-mode-with-imaging", V + ["--mode", "labels", "--noise-sigma", "0.1"], ["--mode labels", "imaging"], None),
    ("vox-no-voxel-size", ["voxelize", "{d}/p.csv", "-o", "{o}/v.tif"], ["--voxel-size", "required"], None),
    # ---- voxelize: outputs (finding 1, 6)
    ("vox-labels-png", V + ["--labels-out", "{o}/x.png"], ["--labels-out", "x.png", "format"], None),
    ("vox-out-png", ["voxelize", "{d}/p.csv", "-o", "{o}/v.png", "--voxel-size", "0.5"], ["-o", "v.png", "format"],
     None),
    ("vox-out-existing-dir", ["voxelize", "{d}/p.csv", "-o", "{o}/old.tif", "--voxel-size", "0.5"],
     ["old.tif", "is a directory, not replaced"], _setup_dir("old.tif", files=["stack.tif"])),
    ("vox-out-foreign-zarr", ["voxelize", "{d}/p.csv", "-o", "{o}/mine.zarr", "--voxel-size", "0.5"],
     ["mine.zarr", "not an earlier zarr output"], _setup_dir("mine.zarr", files=["p.csv"])),
    ("vox-out-input-zarr", ["voxelize", "{d}/p.csv", "-o", "{d}/s.zarr", "--voxel-size", "0.5"],
     ["s.zarr", "not an earlier zarr output"], None),
    ("vox-out-holds-input", ["voxelize", "{d}/p.csv", "-o", "{d}", "--voxel-size", "0.5"], ["-o", "unknown volume"],
     None),
    ("vox-out-unwritable", ["voxelize", "{d}/p.csv", "-o", "/proc/v.tif", "--voxel-size", "0.5"],
     ["-o /proc/v.tif", "cannot create a file"], None),
    ("vox-out-missing-parent", ["voxelize", "{d}/p.csv", "-o", "{o}/no/such/v.tif", "--voxel-size", "0.5"],
     ["does not exist"], None),
    ("vox-out-under-file", ["voxelize", "{d}/p.csv", "-o", "{o}/afile/v.tif", "--voxel-size", "0.5"],
     ["afile", "not a directory"], _setup_file("afile")),
    ("vox-labels-same-as-out", V + ["--labels-out", "{o}/v.tif"], ["--labels-out", "same output"], None),
    # ---- particle tables (finding 5, 7)
    ("vox-missing-input", ["voxelize", "{d}/nope.csv", "-o", "{o}/v.tif", "--voxel-size", "0.5"],
     ["nope.csv", "no such file"], None),
    ("vox-latin1-csv", ["voxelize", "{d}/latin1.csv", "-o", "{o}/v.tif", "--voxel-size", "0.5"],
     ["latin1.csv", "line 2", "not UTF-8"], None),
    ("vox-utf16-csv", ["voxelize", "{d}/utf16.csv", "-o", "{o}/v.tif", "--voxel-size", "0.5"],
     ["utf16.csv", "not UTF-8"], None),
    ("vox-nul-csv", ["voxelize", "{d}/nul.csv", "-o", "{o}/v.tif", "--voxel-size", "0.5"], ["nul.csv", "NUL"], None),
    ("vox-empty-csv", ["voxelize", "{d}/empty.csv", "-o", "{o}/v.tif", "--voxel-size", "0.5"], ["empty.csv", "empty"],
     None),
    ("vox-missing-column", ["voxelize", "{d}/missing_col.csv", "-o", "{o}/v.tif", "--voxel-size", "0.5"],
     ["missing_col.csv", "missing required column"], None),
    ("vox-radius-1e-300", ["voxelize", "{d}/tiny.csv", "-o", "{o}/v.tif", "--voxel-size", "0.5"],
     ["tiny.csv", "row 1", "radius", "1e-300"], None),
    ("vox-subvoxel-empty", ["voxelize", "{d}/subvoxel.csv", "-o", "{o}/v.tif", "--voxel-size", "0.5"],
     ["subvoxel.csv", "half a voxel", "empty"], None),
    ("vox-id-1e20", ["voxelize", "{d}/bigid.csv", "-o", "{o}/v.tif", "--voxel-size", "0.5"],
     ["bigid.csv", "column 'id'", "2**53"], None),
    ("vox-id-fraction", ["voxelize", "{d}/fracid.csv", "-o", "{o}/v.tif", "--voxel-size", "0.5"],
     ["fracid.csv", "'id'", "integer"], None),
    ("vox-nan-value", ["voxelize", "{d}/nan.csv", "-o", "{o}/v.tif", "--voxel-size", "0.5"],
     ["nan.csv", "row 1", "column 'x'", "not finite"], None),
    ("vox-negative-radius", ["voxelize", "{d}/negr.csv", "-o", "{o}/v.tif", "--voxel-size", "0.5"],
     ["negr.csv", "radius", "positive"], None),
    ("vox-zero-normal", ["voxelize", "{d}/zeron.csv", "-o", "{o}/v.tif", "--voxel-size", "0.5"],
     ["zeron.csv", "zero length"], None),
    ("vox-unknown-shape", ["voxelize", "{d}/shape.csv", "-o", "{o}/v.tif", "--voxel-size", "0.5"],
     ["shape.csv", "banana"], None),
    ("vox-ragged-row", ["voxelize", "{d}/ragged.csv", "-o", "{o}/v.tif", "--voxel-size", "0.5"],
     ["ragged.csv", "row 1", "fields"], None),
    ("vox-duplicate-id", ["voxelize", "{d}/dupid.csv", "-o", "{o}/v.tif", "--voxel-size", "0.5"],
     ["dupid.csv", "duplicate id"], None),
    ("vox-duplicate-header", ["voxelize", "{d}/duphead.csv", "-o", "{o}/v.tif", "--voxel-size", "0.5"],
     ["duphead.csv", "duplicate column"], None),
    ("vox-word-in-number", ["voxelize", "{d}/word.csv", "-o", "{o}/v.tif", "--voxel-size", "0.5"],
     ["word.csv", "column 'x'", "not a number"], None),
    ("vox-garbage-npz", ["voxelize", "{d}/garbage.npz", "-o", "{o}/v.tif", "--voxel-size", "0.5"],
     ["garbage.npz", "cannot read npz"], None),
    ("vox-h5-dataset-not-group", ["voxelize", "{d}/t.h5:/particles/x", "-o", "{o}/v.tif", "--voxel-size", "0.5"],
     ["t.h5", "is a dataset, not a particle-table group"], None),
    ("vox-h5-no-group", ["voxelize", "{d}/t.h5:/nothing", "-o", "{o}/v.tif", "--voxel-size", "0.5"],
     ["t.h5", "no group"], None),
    ("vox-unknown-table-format", ["voxelize", "{d}/p.xyz", "-o", "{o}/v.tif", "--voxel-size", "0.5"],
     ["p.xyz", "unknown particle-table format"], None),
    # ---- segment
    ("seg-thickness-zero", S + ["--thickness-um", "0"], ["--thickness-um", "> 0"], None),
    ("seg-thickness-negative", S + ["--thickness-um", "-1"], ["--thickness-um", "> 0"], None),
    ("seg-thickness-nan", S + ["--thickness-um", "nan"], ["--thickness-um", "finite"], None),
    ("seg-min-size-zero", S + ["--min-size", "0"], ["--min-size", ">= 1"], None),
    ("seg-chunks-small", S + ["--chunks", "2"], ["--chunks", ">= 8"], None),
    ("seg-denoise-strength", S + ["--denoise-strength", "-1"], ["--denoise-strength", ">= 0"], None),
    ("seg-threshold-nan", S + ["--threshold", "nan"], ["--threshold", "finite"], None),
    ("seg-threshold-out-of-range", S + ["--threshold", "1e9"], ["stack.tif", "threshold", "outside"], None),
    ("seg-threshold-word", S + ["--threshold", "magic"], ["magic"], None),
    ("seg-voxel-two", S + ["--voxel-size", "1", "2"], ["voxel size", "1 or 3"], None),
    ("seg-separation", S + ["--separation", "magic"], ["--separation", "invalid choice"], None),
    ("seg-labels-is-input", S + ["--labels", "{d}/stack.tif"], ["--labels", "stack.tif", "is an input"], None),
    ("seg-out-is-input-folder", ["segment", "{o}/d.csv/stack.tif", "-o", "{o}/d.csv"],
     ["-o", "d.csv", "holds the input"], _setup_dir("d.csv", files=["stack.tif"])),
    ("seg-out-xlsx", ["segment", "{d}/stack.tif", "-o", "{o}/s.xlsx"], ["-o", "s.xlsx", "format"], None),
    ("seg-labels-png", S + ["--labels", "{o}/l.png"], ["--labels", "l.png", "format"], None),
    ("seg-out-existing-dir", ["segment", "{d}/stack.tif", "-o", "{o}/old.csv"], ["old.csv", "is a directory"],
     _setup_dir("old.csv")),
    ("seg-out-unwritable", ["segment", "{d}/stack.tif", "-o", "/proc/s.csv"], ["/proc", "cannot create a file"], None),
    ("seg-nan-stack", ["segment", "{d}/nan.tif", "-o", "{o}/s.csv"], ["nan.tif", "slice 3", "not finite"], None),
    ("seg-h5-huge", ["segment", "{d}/t.h5:/huge", "-o", "{o}/s.csv"], ["t.h5:/huge", "GiB", "more than"], None),
    ("seg-h5-group", ["segment", "{d}/t.h5:/particles", "-o", "{o}/s.csv"], ["t.h5", "is a group, not a dataset"],
     None),
    ("seg-h5-missing", ["segment", "{d}/t.h5:/nothing", "-o", "{o}/s.csv"], ["t.h5", "no dataset"], None),
    ("seg-h5-2d", ["segment", "{d}/t.h5:/flat", "-o", "{o}/s.csv"], ["t.h5:/flat", "2D"], None),
    ("seg-h5-strings", ["segment", "{d}/t.h5:/words", "-o", "{o}/s.csv"], ["t.h5", "not numbers"], None),
    ("seg-zarr-missing-key", ["segment", "{d}/s.zarr:/nothing", "-o", "{o}/s.csv"], ["s.zarr", "nothing"], None),
    ("seg-2d-tif", ["segment", "{d}/flat.tif", "-o", "{o}/s.csv"], ["flat.tif", "2D"], None),
    ("seg-rgb-tif", ["segment", "{d}/rgb.tif", "-o", "{o}/s.csv"], ["rgb.tif", "RGB"], None),
    ("seg-uncalibrated", ["segment", "{d}/nocal.tif", "-o", "{o}/s.csv"], ["nocal.tif", "voxel"], None),
    ("seg-garbage-tif", ["segment", "{d}/garbage.tif", "-o", "{o}/s.csv"], ["garbage.tif", "cannot read TIFF"], None),
    ("seg-empty-folder", ["segment", "{d}/empty_folder", "-o", "{o}/s.csv"], ["empty_folder", "no .tif"], None),
    ("seg-missing-stack", ["segment", "{d}/nope.tif", "-o", "{o}/s.csv"], ["nope.tif", "no such file"], None),
    # ---- profile (finding 1, 5, 6, 7, 8)
    ("prof-bins-zero", P + ["--bins", "0"], ["--bins", "1..100000"], None),
    ("prof-bins-1e8", P + ["--bins", "100000000"], ["--bins", "1..100000"], None),
    ("prof-bins-word", P + ["--bins", "many"], ["--bins", "integer"], None),
    ("prof-tolerance-nan", P + ["--contact-tolerance", "nan"], ["--contact-tolerance", "finite"], None),
    ("prof-tolerance-negative", P + ["--contact-tolerance", "-1"], ["--contact-tolerance", ">= 0"], None),
    ("prof-wavelength-zero", P + ["--wavelength", "0"], ["--wavelength", "> 0"], None),
    ("prof-wavelength-nan", P + ["--wavelength", "nan"], ["--wavelength", "auto"], None),
    ("prof-wavelength-word", P + ["--wavelength", "long"], ["--wavelength", "long"], None),
    ("prof-connectivity", P + ["--connectivity", "7"], ["--connectivity", "invalid choice"], None),
    ("prof-axis", P + ["--axis", "w"], ["axis", "w"], None),
    ("prof-threshold-inf", ["profile", "{d}/stack.tif", "-o", "{o}/prof.csv", "--threshold", "inf"],
     ["--threshold", "finite"], None),
    ("prof-out-is-input", ["profile", "{d}/p.csv", "-o", "{d}/p.csv"], ["-o", "p.csv", "is an input"], None),
    ("prof-out-is-run-dir", ["profile", "{d}/run_ok", "-o", "{d}/run_ok"], ["-o", "run_ok", "is an input"], None),
    ("prof-out-existing-dir", P[:-1] + ["{o}/old"], ["old", "is a directory, not replaced"],
     _setup_dir("old", files=["p.csv"])),
    ("prof-json-missing-dir", P + ["--json", "/missing/s.json"], ["--json", "/missing", "does not exist"], None),
    ("prof-json-same-as-out", P + ["--json", "{o}/prof.csv"], ["--json", "same output"], None),
    ("prof-json-is-input", P + ["--json", "{d}/p.csv"], ["--json", "is an input"], None),
    ("prof-plot-is-file", P + ["--plot", "{o}/afile"], ["--plot", "is a file"], _setup_file("afile")),
    ("prof-results-unwritable", P + ["--results", "/proc/r.csv"], ["--results", "cannot create a file"], None),
    ("prof-run-json-garbage", ["profile", "{d}/run_garbage", "-o", "{o}/prof.csv"], ["run.json", "not valid JSON"],
     None),
    ("prof-run-json-latin1", ["profile", "{d}/run_latin1", "-o", "{o}/prof.csv"], ["run.json", "not UTF-8"], None),
    ("prof-run-json-list", ["profile", "{d}/run_list", "-o", "{o}/prof.csv"], ["run.json", "JSON object"], None),
    ("prof-run-json-lambda", ["profile", "{d}/run_lambda", "-o", "{o}/prof.csv"], ["run.json", "wavelength_um"], None),
    ("prof-run-json-lambda0", ["profile", "{d}/run_lambda0", "-o", "{o}/prof.csv"], ["run.json", "wavelength_um"],
     None),
    ("prof-run-json-jam", ["profile", "{d}/run_jam", "-o", "{o}/prof.csv"], ["run.json", "jam_frame"], None),
    ("prof-run-json-box", ["profile", "{d}/run_box", "-o", "{o}/prof.csv"], ["run.json", "box_um"], None),
    ("prof-run-json-axis", ["profile", "{d}/run_axis", "-o", "{o}/prof.csv"], ["run.json", "wall_axis"], None),
    ("prof-run-json-empty", ["profile", "{d}/run_empty", "-o", "{o}/prof.csv"], ["run.json", "not valid JSON"], None),
    ("prof-nan-stack", ["profile", "{d}/nan.tif", "-o", "{o}/prof.csv"], ["nan.tif", "slice 3", "not finite"], None),
    ("prof-latin1-csv", ["profile", "{d}/latin1.csv", "-o", "{o}/prof.csv"], ["latin1.csv", "not UTF-8"], None),
    ("prof-h5-huge", ["profile", "{d}/t.h5:/huge", "-o", "{o}/prof.csv"], ["t.h5:/huge", "GiB"], None),
    ("prof-missing-input", ["profile", "{d}/nope.csv", "-o", "{o}/prof.csv"], ["nope.csv", "no such file"], None),
    ("prof-batch-second-bad", ["profile", "{d}/p.csv", "{d}/nope.csv", "-o", "{o}/prof.csv"], ["nope.csv"], None),
    # ---- report
    ("rep-bins-zero", R + ["--bins", "0"], ["--bins", "1..100000"], None),
    ("rep-orientation-bins", R + ["--orientation-bins", "0"], ["--orientation-bins", "1..1000"], None),
    ("rep-tolerance-nan", R + ["--contact-tolerance", "nan"], ["--contact-tolerance", "finite"], None),
    ("rep-wavelength-negative", R + ["--wavelength", "-1"], ["--wavelength", "> 0"], None),
    ("rep-voxel-zero", R + ["--voxel-size", "0"], ["--voxel-size", "> 0"], None),
    ("rep-seg-threshold-nan", R + ["--seg-threshold", "nan"], ["--seg-threshold"], None),
    ("rep-threshold-word", R + ["--threshold", "magic"], ["--threshold", "otsu"], None),
    ("rep-out-is-file", R[:-2] + ["{o}/afile", "--no-render"], ["-o", "afile", "is a file"], _setup_file("afile")),
    ("rep-out-foreign-dir", R[:-2] + ["{o}/mine", "--no-render"], ["mine", "not an earlier report"],
     _setup_dir("mine", files=["p.csv"])),
    ("rep-out-holds-input", R[:-2] + ["{d}", "--no-render"], ["-o", "holds the input"], None),
    ("rep-run-json-garbage", ["report", "--model", "{d}/run_garbage", "--experiment", "{d}/p.csv", "-o", "{o}/rep",
                              "--no-render"], ["run.json", "not valid JSON"], None),
    ("rep-run-json-box", ["report", "--model", "{d}/run_box", "--experiment", "{d}/p.csv", "-o", "{o}/rep",
                          "--no-render"], ["run.json", "box_um"], None),
    ("rep-missing-model", ["report", "--model", "{d}/nope", "--experiment", "{d}/p.csv", "-o", "{o}/rep"],
     ["nope", "no such file"], None),
    # ---- simulate (all before LAMMPS starts)
    ("sim-np-zero", SIM + ["--np", "0"], ["--np", "1..1024"], None),
    ("sim-max-steps-zero", SIM + ["--max-steps", "0"], ["--max-steps", ">= 1"], None),
    ("sim-out-is-file", ["simulate", "--preset", "small", "-o", "{o}/afile"], ["-o", "afile", "is a file"],
     _setup_file("afile")),
    ("sim-out-unwritable", ["simulate", "--preset", "small", "-o", "/proc/run"], ["-o /proc/run", "cannot create a file"],
     None),
    ("sim-unknown-preset", ["simulate", "--preset", "nope", "-o", "{o}/run"], ["nope"], None),
    ("sim-no-scene", ["simulate", "-o", "{o}/run"], ["scene file or --preset"], None),
    ("sim-scene-and-preset", ["simulate", "{d}/unknown.toml", "--preset", "small", "-o", "{o}/run"], ["not both"],
     None),
    ("sim-scene-missing", ["simulate", "{d}/nope.toml", "-o", "{o}/run"], ["nope.toml", "no such scene"], None),
    ("sim-scene-latin1", ["simulate", "{d}/latin1.toml", "-o", "{o}/run"], ["latin1.toml", "TOML"], None),
    ("sim-scene-invalid", ["simulate", "{d}/invalid.toml", "-o", "{o}/run"], ["invalid.toml", "not valid TOML"], None),
    ("sim-scene-unknown-key", ["simulate", "{d}/unknown.toml", "-o", "{o}/run"], ["unknown.toml", "colour"], None),
    ("sim-scene-negative", ["simulate", "{d}/negative.toml", "-o", "{o}/run"], ["negative.toml", "radius_mean_um"],
     None),
    ("sim-scene-nan", ["simulate", "{d}/nan.toml", "-o", "{o}/run"], ["nan.toml", "radius_mean_um"], None),
    ("sim-scene-type", ["simulate", "{d}/type.toml", "-o", "{o}/run"], ["type.toml", "radius_mean_um"], None),
    ("sim-out-is-scene", ["simulate", "{d}/unknown.toml", "-o", "{d}/unknown.toml"], ["-o", "unknown.toml"], None),
    # ---- phase-diagram (finding 8: checked before any point is simulated)
    ("pd-workers-zero", PD + ["--workers", "0"], ["--workers", "1..1024"], None),
    ("pd-bins-zero", PD + ["--bins", "0"], ["--bins", "1..100000"], None),
    ("pd-np-zero", PD + ["--np", "0"], ["--np", "1..1024"], None),
    ("pd-radii-negative", PD + ["--radii=-1,2"], ["--radii", "> 0"], None),
    ("pd-velocities-nan", PD + ["--velocities", "nan"], ["--velocities", "> 0"], None),
    ("pd-fractions-above-one", PD + ["--volume-fractions", "1.5"], ["--volume-fractions", "(0, 1)"], None),
    ("pd-out-is-file", ["phase-diagram", "-o", "{o}/afile"], ["-o", "afile", "is a file"], _setup_file("afile")),
    ("pd-scene-missing", PD + ["--scene", "{d}/nope.toml"], ["nope.toml"], None),
    # ---- demo
    ("demo-np-zero", DEMO + ["--np", "0"], ["--np", "1..1024"], None),
    ("demo-seed-negative", DEMO + ["--seed", "-1"], ["--seed", "0.."], None),
    ("demo-voxel-zero", DEMO + ["--voxel-size", "0"], ["--voxel-size", "> 0"], None),
    ("demo-out-is-file", ["demo", "-o", "{o}/afile", "--quick"], ["-o", "afile", "is a file"], _setup_file("afile")),
    # ---- bench
    ("bench-stage", ["bench", "--stage", "nope", "--no-run"], ["--stage", "invalid choice"], None),
    ("bench-out-is-dir", ["bench", "--no-run", "-o", "{o}/old"], ["old", "is a directory"], _setup_dir("old")),
]


def _fill(argv, d, o):
    return [a.replace("{d}", str(d)).replace("{o}", str(o)) for a in argv]


def test_catalogue_is_large_and_unique():
    ids = [c[0] for c in CASES]
    assert len(ids) == len(set(ids))
    assert len(CASES) >= 80


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_input(case, data, tmp_path, capsys):
    name, argv, words, setup = case
    out = tmp_path / "out"
    out.mkdir()
    if setup is not None:
        setup(out, data)
    inputs_before, out_before = _snapshot(data), _snapshot(out)
    code = main(_fill(argv, data, out))
    captured = capsys.readouterr()
    lines = captured.err.rstrip("\n").split("\n")
    assert code == 2, captured.err
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"tomocompare {argv[0]}: error: "), lines[0]
    for w in words:
        assert _fill([w], data, out)[0] in lines[0], lines[0]
    assert _snapshot(out) == out_before, "the output folder changed (output or temporary left behind)"
    assert _snapshot(data) == inputs_before, "an input changed"


# ------------------------------------------------------------------ subprocess cases
def _env(**extra):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.update(extra)
    return env


def test_sigterm_during_voxelize_removes_the_temporary(data, tmp_path):
    """Finding 6: SIGTERM while an out-of-core volume is being written leaves no temporary file."""
    many = "".join(f"{i},sphere,{x},{y},{z},1.2,2.4,1,0,0\n" for i, (x, y, z) in
                   enumerate((x, y, z) for x in range(2, 40, 3) for y in range(2, 40, 3) for z in range(2, 40, 3)))
    (tmp_path / "many.csv").write_bytes(_csv(many))
    out = tmp_path / "out"
    out.mkdir()
    cmd = [sys.executable, "-m", "tomocompare.cli", "voxelize", str(tmp_path / "many.csv"), "-o",
           str(out / "v.h5"), "--voxel-size", "0.1", "--mode", "fraction", "--supersample", "32"]  # ≤ 256 MB if never killed
    proc = subprocess.Popen(cmd, env=_env(TOMOCOMPARE_PROGRESS="0"), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    t0 = time.monotonic()
    while not any(out.iterdir()) and proc.poll() is None and time.monotonic() - t0 < 60:
        time.sleep(0.05)
    assert proc.poll() is None, "voxelize ended before its temporary file appeared: make the case bigger"
    time.sleep(0.3)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert err.strip().splitlines() == ["tomocompare voxelize: terminated"], err
    assert list(out.iterdir()) == []


def test_read_only_install_without_home_imports_and_runs(data, tmp_path):
    """Finding 9: no writable numba cache folder (only NUMBA_CACHE_DIR allowed, and unset; HOME missing)."""
    env = _env(HOME=str(tmp_path / "no-home"), NUMBA_CACHE_LOCATOR_CLASSES="UserProvidedCacheLocator")
    env.pop("NUMBA_CACHE_DIR", None)
    code = ("import analysis, tomocompare.voxelize, tomocompare.segment, tomocompare.profile, tomocompare.report; "
            "print('ok')")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr[-2000:]
    r = subprocess.run([sys.executable, "-m", "tomocompare.cli", "voxelize", str(data / "subvoxel.csv"), "-o",
                        str(tmp_path / "v.tif"), "--voxel-size", "0.5"], env=env, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "half a voxel" in r.stderr, r.stderr[-2000:]


def test_piped_stderr_has_no_cursor_codes(data, tmp_path):
    """Issue 17: progress is plain lines (or nothing) when stderr is not a terminal."""
    env = _env(TOMOCOMPARE_PROGRESS="1")
    r = subprocess.run([sys.executable, "-m", "tomocompare.cli", "voxelize", str(data / "p.csv"), "-o",
                        str(tmp_path / "v.h5"), "--voxel-size", "0.05"], env=env, capture_output=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert b"\r" not in r.stderr and b"\x1b" not in r.stderr, r.stderr


SUBPROCESS_CASES = ["seg-garbage-tif", "vox-latin1-csv", "seg-h5-huge", "vox-seed-negative", "prof-run-json-garbage",
                    "prof-json-missing-dir"]


@pytest.mark.parametrize("name", SUBPROCESS_CASES)
def test_bad_input_in_a_subprocess(name, data, tmp_path):
    """A few cases through a real process: no logging, warning or traceback reaches stderr beside the line."""
    _, argv, words, setup = next(c for c in CASES if c[0] == name)
    out = tmp_path / "out"
    out.mkdir()
    if setup is not None:
        setup(out, data)
    before = _snapshot(out), _snapshot(data)
    r = subprocess.run([sys.executable, "-m", "tomocompare.cli", *_fill(argv, data, out)], env=_env(),
                       capture_output=True, text=True, timeout=120)
    lines = r.stderr.rstrip("\n").split("\n")
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert lines[0].startswith(f"tomocompare {argv[0]}: error: ")
    assert all(_fill([w], data, out)[0] in lines[0] for w in words), lines[0]
    assert (_snapshot(out), _snapshot(data)) == before
