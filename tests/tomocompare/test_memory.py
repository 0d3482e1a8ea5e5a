"""Issue 13: every stage in a memory budget, block by block, with the whole-volume result bit for bit.

* :class:`tomocompare._diskarray.FileArray` slices like numpy and keeps no page mapped; so does the compressed
  :class:`tomocompare._diskarray.TileArray` (stores no all-zero tile), and the recomputed denoised stack
  (:class:`tomocompare._intensity.DenoisedArray`) equals the stored one;
* segment, voxelize (+ imaging) and profile under a small ``memory_limit`` equal their whole-volume
  results (labels, tables, stacks, profiles), also from a lazy TIFF and on a Dask cluster of two
  worker processes started here;
* boundedness: a 256³ stack under a 32 MB budget stays under budget + a fixed overhead (VmHWM
  measured in a child process after a warm-up, its high-water mark reset through
  ``/proc/self/clear_refs``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from analysis import InputError, Volume, random_packing
from tomocompare._diskarray import FileArray, TileArray
from tomocompare.imaging import synthetic_tomogram
from tomocompare.io import read_volume, write_volume
from tomocompare.segment import segment
from tomocompare.voxelize import voxelize

ROOT = Path(__file__).resolve().parents[2]


def _scene(edge_um=12.0, seed=1):
    box = (0.0, edge_um, 0.0, edge_um, 0.0, edge_um)
    return random_packing("platelet", box_um=box, volume_fraction=0.06, radius_mean_um=2.0, radius_sd_um=0.3,
                          thickness_um=0.6, orientation="isotropic", min_gap_um=0.4, seed=seed), box


IMAGING = dict(psf_sigma_um=0.15, halo=0.15, noise_sigma=0.05, bit_depth=16, seed=7)


@pytest.fixture(scope="module")
def stack():
    table, box = _scene()
    return table, box, voxelize(table, voxel_size=0.15, box_um=box, mode="fraction", imaging=IMAGING)


# ---------------------------------------------------------------- FileArray
def test_file_array_slices_like_numpy(tmp_path, rng):
    ref = rng.integers(0, 1000, (13, 11, 17)).astype(np.uint16)
    fa = FileArray(tmp_path / "a.raw", ref.shape, ref.dtype, create=True)
    fa[...] = 0  # zeros onto a fresh file: skipped, still reads 0
    assert not fa[...].any() and os.stat(tmp_path / "a.raw").st_blocks == 0
    fa[2:9, 1:, 3:12] = ref[2:9, 1:, 3:12]
    fa[0] = ref[0]
    fa[:, 4, :] = ref[:, 4, :]
    want = np.zeros_like(ref)
    want[2:9, 1:, 3:12] = ref[2:9, 1:, 3:12]
    want[0] = ref[0]
    want[:, 4, :] = ref[:, 4, :]
    np.testing.assert_array_equal(fa[...], want)
    for key in [(5, 3, 2), (slice(1, 4), 2), (slice(None), slice(None), 7), (-1,), (slice(3, 3),)]:
        np.testing.assert_array_equal(fa[key], want[key])
    assert np.asarray(fa).dtype == np.uint16
    with pytest.raises(IndexError):
        fa[::2]


@pytest.mark.parametrize("dtype", [np.uint8, np.uint32, np.float32])
def test_tile_array_slices_and_writes_like_numpy(tmp_path, rng, dtype):
    shape = (37, 21, 50)
    ta = TileArray(tmp_path / "t", shape, dtype, tile_edge=8)
    want = np.zeros(shape, dtype)
    ta[...] = 0  # zeros: no tile stored, still reads 0
    assert not ta[...].any() and ta.stored_bytes == 0
    for _ in range(60):  # windows across partial tiles (read, update, rewrite) and whole ones
        key = tuple(slice(*sorted(rng.integers(0, n + 1, 2))) for n in shape)
        vals = (rng.integers(0, 4, [k.stop - k.start for k in key]) * rng.integers(0, 2)).astype(dtype)
        ta[key] = vals
        want[key] = vals
        probe = tuple(slice(*sorted(rng.integers(0, n + 1, 2))) for n in shape)
        np.testing.assert_array_equal(ta[probe], want[probe])
    ta[:, 4, :] = 7
    want[:, 4, :] = 7
    np.testing.assert_array_equal(ta[...], want)
    for key in [(5, 3, 2), (slice(1, 4), 2), (slice(None), slice(None), 7), (-1,), (slice(3, 3),)]:
        np.testing.assert_array_equal(ta[key], want[key])
    ta[...] = 0  # all-zero tiles are removed
    assert ta.stored_bytes == 0 and not os.listdir(tmp_path / "t")
    with pytest.raises(IndexError):
        ta[::2]

@pytest.mark.parametrize("n_labels", [300, 70_000])
def test_tiled_labels_go_to_tiff_one_tile_deep_with_their_stated_range(tmp_path, rng, monkeypatch, n_labels):
    """A tiled label volume is read in slabs a whole number of tiles deep (each tile decompressed once), and a
    stated largest label replaces the pass that finds it: the same file as without it; a wrong one is an
    error with nothing written."""
    from tomocompare import _stream_io

    shape = (40, 24, 16)
    labels = np.where(rng.random(shape) < 0.1, rng.integers(1, n_labels + 1, shape), 0).astype(np.uint32)
    labels.flat[0] = n_labels
    ta = TileArray(tmp_path / "t", shape, np.uint32, tile_edge=8)
    ta[...] = labels
    monkeypatch.setattr(_stream_io, "slab_planes_for", lambda shape, dtype: 3)  # 3 planes: not a whole tile
    assert [len(s) for _, s in _stream_io.iter_slabs(ta)] == [8] * 5
    vol = Volume(ta, 0.5, kind="labels")
    write_volume(vol, tmp_path / "scan.tif")
    write_volume(vol, tmp_path / "stated.tif", max_value=n_labels)
    assert (tmp_path / "stated.tif").read_bytes() == (tmp_path / "scan.tif").read_bytes()
    back = read_volume(tmp_path / "stated.tif")
    assert back.kind == "labels" and back.data.dtype == (np.uint16 if n_labels <= 65535 else np.float32)
    np.testing.assert_array_equal(np.asarray(back.data).astype(np.uint32), labels)
    with pytest.raises(InputError, match=r"slices 0–7: values outside the stated range 0\.\.%d" % (n_labels - 1)):
        write_volume(vol, tmp_path / "wrong.tif", max_value=n_labels - 1)
    assert not (tmp_path / "wrong.tif").exists() and sorted(os.listdir(tmp_path)) == ["scan.tif", "stated.tif", "t"]



def test_denoised_array_equals_the_denoised_volume(stack):
    from tomocompare import _intensity as _int

    img = stack[2].data
    for method, strength in [("gaussian", 0.8), ("median", 1.0), ("none", 0.0)]:
        whole = _int.denoise_block(img, method, strength, 0.05)
        lazy = _int.DenoisedArray(img, method, strength, 0.05)
        for key in [(slice(None),) * 3, (slice(0, 9), slice(30, 41), slice(75, 80)), (slice(40, 41), slice(2, 3))]:
            np.testing.assert_array_equal(lazy[key], whole[key], err_msg=f"{method} {key}")


def test_block_moments_on_two_threads_equal_one_pass(rng):
    from scipy import ndimage as ndi

    from tomocompare._chunked import BlockGrid, moments_blocks
    from tomocompare._regions import MomentAccumulator

    lab, n = ndi.label(rng.random((41, 37, 45)) < 0.3)
    grid = BlockGrid(lab.shape, 10)
    got = moments_blocks(lab, list(grid.cores()), n)
    want = MomentAccumulator(n).add(lab)
    for name in ("count", "s1", "s2", "bbmin", "bbmax"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)


def test_block_edges_cover_whole_tiles():
    from tomocompare._budget import tiled_edge

    assert tiled_edge((512,) * 3, 353, 64) == 256  # 2 blocks per axis
    assert tiled_edge((1024,) * 3, 353, 64) == 256  # 3 × 384 exceeds the budget: 4 × 256
    assert tiled_edge((2048,) * 3, 353, 64) == 320  # 7 blocks: 6 × 320 + 128
    assert tiled_edge((80,) * 3, 40, 64) == 40  # below one tile: unchanged


def test_lazy_tiff_reads_pages_not_the_whole_file(tmp_path, stack):
    _, _, img = stack
    write_volume(img, tmp_path / "s.tif")
    lazy = read_volume(tmp_path / "s.tif", lazy=True)
    assert isinstance(lazy.data, FileArray)
    np.testing.assert_array_equal(lazy.data[3:7, 5], img.data[3:7, 5])
    assert lazy.voxel_size_um == pytest.approx(img.voxel_size_um)


# ---------------------------------------------------------------- voxelize + imaging
@pytest.mark.parametrize("limit", ["2M", "8M"])
def test_streamed_synthetic_stack_equals_the_in_memory_one(tmp_path, stack, limit):
    table, box, img = stack
    for name in ("s.tif", "s.h5", "s.zarr"):
        out = voxelize(table, voxel_size=0.15, box_um=box, mode="fraction", imaging=IMAGING, out=tmp_path / name,
                       memory_limit=limit)
        np.testing.assert_array_equal(np.asarray(out.data[...]), img.data, err_msg=name)
        assert out.meta["imaging"]["seed"] == 7


def test_same_seed_same_stack_whatever_the_slabs_numpy_or_dask(stack):
    da = pytest.importorskip("dask.array")
    table, box, img = stack
    frac = voxelize(table, voxel_size=0.15, box_um=box, mode="fraction")
    small = synthetic_tomogram(frac, memory_limit="1M", **IMAGING)
    lazy = synthetic_tomogram(frac.with_data(da.from_array(frac.data, chunks=(7, 40, 33))), memory_limit="3M", **IMAGING)
    np.testing.assert_array_equal(small.data, img.data)
    np.testing.assert_array_equal(lazy.data.compute(), img.data)
    other = synthetic_tomogram(frac, **{**IMAGING, "seed": 8})
    assert not np.array_equal(other.data, img.data)


@pytest.mark.parametrize("mode", ["binary", "fraction", "labels"])
def test_voxelize_streamed_to_tiff_equals_in_memory(tmp_path, mode):
    table, box = _scene(10.0, seed=3)
    mem = voxelize(table, voxel_size=0.15, box_um=box, mode=mode)
    out = voxelize(table, voxel_size=0.15, box_um=box, mode=mode, out=tmp_path / "v.tif", memory_limit="1M")
    np.testing.assert_array_equal(np.asarray(out.data[...]), mem.data)


# ---------------------------------------------------------------- segment
def _same_segmentation(a, b):
    np.testing.assert_array_equal(np.asarray(a.labels.data[...]), np.asarray(b.labels.data[...]))
    assert a.table.columns == b.table.columns
    for c in a.table.columns:
        if c != "shape":
            np.testing.assert_array_equal(a.table[c], b.table[c], err_msg=c)


def test_segment_in_a_small_budget_equals_the_whole_volume(tmp_path, stack):
    _, _, img = stack
    whole = segment(img, progress=False)
    assert whole.meta["n_blocks"] == 1 and len(whole.table) > 5
    write_volume(img, tmp_path / "s.tif")
    lazy = read_volume(tmp_path / "s.tif", lazy=True)
    small = segment(lazy, memory_limit="4M", progress=False)
    assert small.meta["n_blocks"] > 8 and isinstance(small.labels.data, FileArray)
    _same_segmentation(small, whole)
    write_volume(small.labels, tmp_path / "lab.tif")
    write_volume(whole.labels, tmp_path / "lab_whole.tif")
    assert (tmp_path / "lab.tif").read_bytes() == (tmp_path / "lab_whole.tif").read_bytes()


def test_watershed_beyond_the_budget_is_refused(stack):
    with pytest.raises(InputError, match="whole volume"):
        segment(stack[2], separation="watershed", memory_limit="2M", progress=False)


def test_bad_memory_limits_are_one_line_errors(tmp_path, capsys):
    from tomocompare.cli import main

    for bad in ("lots", "-3G", "10"):
        assert main(["segment", str(tmp_path / "x.tif"), "-o", str(tmp_path / "p.csv"), "--memory-limit", bad]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and "--memory-limit" in err


# ---------------------------------------------------------------- profile
@pytest.mark.parametrize("connectivity", [6, 18, 26])
def test_network_labels_block_by_block_equal_scipy(rng, connectivity):
    from analysis import volume_networks
    from tomocompare._profile_blocks import volume_networks_blocks

    mask = rng.random((70, 72, 69)) < 0.22
    vol = Volume(mask.astype(np.uint8) * 255, 0.5, kind="binary")
    ref = volume_networks(mask, connectivity=connectivity)
    got = volume_networks_blocks(vol, connectivity=connectivity, memory_limit=2**20 + 1)
    assert got["chunks"] is not None
    np.testing.assert_array_equal(np.asarray(got["labels"][...]), ref["labels"])
    for k in ("n_clusters", "largest_cluster_fraction", "largest_cluster_volume_fraction", "spans"):
        assert got[k] == ref[k], k


def test_profile_in_a_small_budget_equals_the_whole_volume(tmp_path, stack):
    from tomocompare.profile import measure

    _, _, img = stack
    write_volume(img, tmp_path / "s.tif")
    whole = measure(tmp_path / "s.tif", bins=12, memory_limit="4G")
    small = measure(tmp_path / "s.tif", bins=12, memory_limit="1M")
    for k in whole.profile:
        np.testing.assert_allclose(small.profile[k], whole.profile[k], rtol=1e-12, equal_nan=True, err_msg=k)
    for k in ("n_clusters", "largest_cluster_fraction", "spans", "volume_fraction", "wall_thickness_um"):
        assert small.summary[k] == whole.summary[k], k


# ---------------------------------------------------------------- bounded memory
_CHILD = textwrap.dedent("""
    import json, os, sys
    os.environ["TOMOCOMPARE_PROGRESS"] = "0"
    from tomocompare.io import read_volume
    from tomocompare.segment import segment
    from tomocompare.voxelize import voxelize
    from analysis import read_particles

    def status(key):
        for line in open("/proc/self/status"):
            if line.startswith(key):
                return int(line.split()[1]) * 1024
    stage, src, out, limit = sys.argv[1:5]
    warm = {"segment": lambda: segment(read_volume(sys.argv[5], lazy=True), memory_limit="2M", progress=False),
            "voxelize": lambda: voxelize(read_particles(sys.argv[5]), voxel_size=0.25, box_um=(0, 8, 0, 8, 0, 8),
                                         mode="fraction", imaging=dict(psf_sigma_um=0.25, halo=0.15, noise_sigma=0.05,
                                         seed=1), out=out + ".warm.tif", memory_limit=limit)}
    warm[stage]()  # imports, numba kernels: the fixed overhead
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")  # reset VmHWM to the current resident size
    base = status("VmRSS:")
    if stage == "segment":
        r = segment(read_volume(src, lazy=True), memory_limit=limit, progress=False)
        n = len(r.table)
    else:
        e = 64.0
        v = voxelize(read_particles(src), voxel_size=0.25, box_um=(0, e, 0, e, 0, e), mode="fraction",
                     imaging=dict(psf_sigma_um=0.25, halo=0.15, noise_sigma=0.05, seed=1), out=out, memory_limit=limit)
        n = v.shape[0]
    print(json.dumps({"base": base, "peak": status("VmHWM:"), "n": n}))
""")


def _child(*args):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "TOMOCOMPARE_PROGRESS": "0"}
    proc = subprocess.run([sys.executable, "-c", _CHILD, *map(str, args)], env=env, capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def stack256(tmp_path_factory):
    d = tmp_path_factory.mktemp("mem256")
    from analysis import write_particles

    table, _ = _scene(64.0, seed=2)
    write_particles(table, d / "t.csv")
    small = table.select(np.arange(3)).with_columns(x=np.full(3, 4.0), y=np.full(3, 4.0), z=np.array([2.0, 4.0, 6.0]))
    write_particles(small, d / "small.csv")
    return d


@pytest.mark.skipif(not Path("/proc/self/clear_refs").exists(), reason="needs Linux /proc")
def test_voxelize_and_segment_of_256_cubed_stay_in_a_32mb_budget(stack256):
    d = stack256
    limit = 32 * 2**20
    overhead = 48 * 2**20  # page-granular maps, the particle table, the accumulators, allocator slack
    vox = _child("voxelize", d / "t.csv", d / "s.tif", limit, d / "small.csv")
    assert vox["n"] == 256
    assert vox["peak"] - vox["base"] < limit + overhead, vox
    write_volume(read_volume(d / "s.tif").with_data(read_volume(d / "s.tif").data[:40, :40, :40]), d / "small.tif")
    seg = _child("segment", d / "s.tif", d / "unused", limit, d / "small.tif")
    assert seg["n"] > 50
    assert seg["peak"] - seg["base"] < limit + overhead, seg


# ---------------------------------------------------------------- the same plan on a Dask cluster
@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A `dask scheduler` and two `dask worker` processes on loopback, started here (as a user starts them)."""
    pytest.importorskip("distributed")
    from dask_cluster import dask_cluster

    env = {**os.environ, "PYTHONPATH": str(ROOT), "TOMOCOMPARE_PROGRESS": "0"}
    with dask_cluster(tmp_path_factory.mktemp("cluster"), env) as address:
        yield address


def test_segment_voxelize_profile_on_two_dask_workers_equal_the_local_run(tmp_path, stack, cluster):
    from distributed import Client

    table, box, img = stack
    voxelize(table, voxel_size=0.15, box_um=box, mode="fraction", imaging=IMAGING, out=tmp_path / "a.tif",
             memory_limit="2M")
    remote = voxelize(table, voxel_size=0.15, box_um=box, mode="fraction", imaging=IMAGING, out=tmp_path / "b.tif",
                      memory_limit="2M", scheduler=cluster)
    assert (tmp_path / "a.tif").read_bytes() == (tmp_path / "b.tif").read_bytes()
    np.testing.assert_array_equal(np.asarray(remote.data[...]), img.data)
    lab = voxelize(table, voxel_size=0.15, box_um=box, mode="labels", out=tmp_path / "l.h5", memory_limit="1M",
                   scheduler=cluster)
    np.testing.assert_array_equal(np.asarray(lab.data), voxelize(table, voxel_size=0.15, box_um=box, mode="labels").data)
    lab.meta["_h5file"].close()
    whole = segment(img, progress=False)
    lazy = read_volume(tmp_path / "a.tif", lazy=True)
    on_dask = segment(lazy, memory_limit="4M", scheduler=cluster, progress=False)
    assert on_dask.meta["n_blocks"] > 8
    _same_segmentation(on_dask, whole)
    _same_segmentation(segment(img, memory_limit="4M", scheduler=cluster, progress=False), whole)  # numpy: scattered
    from tomocompare.profile import measure

    prof = measure(tmp_path / "a.tif", bins=10, memory_limit="1M", scheduler=cluster)
    here = measure(tmp_path / "a.tif", bins=10, memory_limit="1M")
    for k in ("n_clusters", "largest_cluster_fraction", "spans"):
        assert prof.summary[k] == here.summary[k], k
    np.testing.assert_array_equal(np.asarray(prof.network_labels.data[...]), np.asarray(here.network_labels.data[...]))
    with Client(cluster) as c:  # the blocks ran on the cluster's workers
        prefixes = c.run_on_scheduler(lambda dask_scheduler: sorted(dask_scheduler.task_prefixes))
        assert {"render_task", "slab_task", "denoise_window", "label_task"} <= set(prefixes), prefixes  # dask drops the "_"
        assert len(c.scheduler_info()["workers"]) == 2


def test_cli_outputs_are_the_same_bytes_whatever_the_budget(tmp_path):
    from analysis import write_particles
    from tomocompare.cli import main

    table, box = _scene(9.0, seed=5)
    write_particles(table, tmp_path / "t.csv")
    b = [str(v) for v in box]
    for lim in ("1M", "2G"):
        assert main(["voxelize", str(tmp_path / "t.csv"), "-o", str(tmp_path / f"s{lim}.tif"), "--voxel-size", "0.15",
                     "--box", *b, "--psf-sigma", "0.15", "--halo", "0.2", "--noise-sigma", "0.05", "--seed", "3",
                     "--memory-limit", lim, "--quiet"]) == 0
        assert main(["segment", str(tmp_path / f"s{lim}.tif"), "-o", str(tmp_path / f"p{lim}.csv"), "--labels",
                     str(tmp_path / f"l{lim}.tif"), "--memory-limit", lim, "--quiet"]) == 0
        assert main(["profile", str(tmp_path / f"s{lim}.tif"), "-o", str(tmp_path / f"r{lim}.csv"), "--memory-limit",
                     lim, "--quiet"]) == 0
    for name in ("s{}.tif", "p{}.csv", "l{}.tif", "r{}.csv"):
        assert (tmp_path / name.format("1M")).read_bytes() == (tmp_path / name.format("2G")).read_bytes(), name


@pytest.mark.parametrize("command", ["voxelize", "segment", "profile"])
def test_help_names_the_budget_and_the_scheduler(command, capsys):
    from tomocompare.cli import main

    assert main([command, "--help"]) == 0  # main returns argparse's exit code
    out = " ".join(capsys.readouterr().out.split())  # wrapped at the terminal's width
    assert "--memory-limit SIZE" in out and "--scheduler ADDRESS" in out and "of RAM" in out


def test_streamed_zarr_array_by_name_keeps_the_other_arrays(tmp_path):
    table, box = _scene(8.0, seed=4)
    store = tmp_path / "s.zarr"
    a = voxelize(table, voxel_size=0.2, box_um=box, mode="binary", out=f"{store}:/binary", memory_limit="1M")
    b = voxelize(table, voxel_size=0.2, box_um=box, mode="labels", out=f"{store}:/labels", memory_limit="1M")
    mem = voxelize(table, voxel_size=0.2, box_um=box, mode="binary")
    np.testing.assert_array_equal(np.asarray(read_volume(f"{store}:/binary").data), mem.data)
    assert read_volume(f"{store}:/labels").kind == "labels" and a.shape == b.shape


def test_scheduler_with_an_hdf5_stack_is_a_one_line_error(tmp_path, stack):
    _, _, img = stack
    write_volume(img, tmp_path / "s.h5")
    lazy = read_volume(tmp_path / "s.h5", lazy=True)
    with pytest.raises(InputError, match="TIFF or zarr"):
        segment(lazy, memory_limit="4M", scheduler="tcp://127.0.0.1:1", progress=False)
    lazy.meta["_h5file"].close()
