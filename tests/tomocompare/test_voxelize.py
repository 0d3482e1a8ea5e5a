"""voxelize: analytic volumes and moments, invariances, labels, out-of-core, TIFF calibration, bad input.

References are analytic: volumes πR²t, (2r)³, 4/3πr³; centroids at the particle centre; second
central moments of a cylinder diag(VR²/4, VR²/4, Vt²/12) in its body frame; fourth moment of a
cube along a body axis ⟨b⁴⟩ = r⁴/5 (uniform on [−r, r]) and ⟨(d·x)⁴⟩ = 2.6 r⁴/9 along a body diagonal.
"""

import json

import numpy as np
import pytest

from analysis import CalibrationError, InputError, ParticleTable, normal_to_quaternion, random_quaternions
from tomocompare.io import read_volume
from tomocompare.voxelize import voxelize


def one(shape, center, radius, thickness=None, q=None, normal=(0, 0, 1), pid=1):
    cols = {"id": [pid], "shape": [shape], "x": [center[0]], "y": [center[1]], "z": [center[2]],
            "radius": [radius], "thickness": [2 * radius if thickness is None else thickness],
            "nx": [normal[0]], "ny": [normal[1]], "nz": [normal[2]]}
    if q is not None:
        cols.update(qw=[q[0]], qx=[q[1]], qy=[q[2]], qz=[q[3]])
    return ParticleTable(cols)


def moments(vol):
    """Volume (µm³), centroid (x, y, z) and central second-moment tensor (µm⁵) of a fraction volume."""
    f = np.asarray(vol.data, dtype=np.float64)
    dv = vol.voxel_volume_um3
    zc, yc, xc = (vol.axis_centers_um(a) for a in range(3))
    Z, Y, X = np.meshgrid(zc, yc, xc, indexing="ij")
    w = f * dv
    v = w.sum()
    pts = np.stack([X[f > 0], Y[f > 0], Z[f > 0]], axis=1)
    ww = w[f > 0]
    c = (ww[:, None] * pts).sum(axis=0) / v
    d = pts - c
    m2 = (ww[:, None, None] * d[:, :, None] * d[:, None, :]).sum(axis=0)
    m2 += np.diag(np.asarray(vol.voxel_size_um[::-1]) ** 2 / 12.0) * v  # each voxel's own moment
    # (placing partial voxels' mass at their centre biases these moments by O(voxel / size): ~0.5 % here)
    return v, c, m2, pts, ww


def test_sphere_volume_and_centroid():
    c = (0.013, -0.021, 0.034)
    vol = voxelize(one("sphere", c, 1.5), voxel_size=0.1, mode="fraction")
    v, cen, m2, *_ = moments(vol)
    ref = 4 / 3 * np.pi * 1.5**3
    assert vol.data.dtype == np.float32 and vol.kind == "fraction"
    assert abs(v - ref) / ref < 1e-3
    np.testing.assert_allclose(cen, c, atol=1e-3)
    np.testing.assert_allclose(m2, np.eye(3) * ref * 1.5**2 / 5, rtol=1e-2, atol=1e-3)  # ∫x² dV = V r²/5


def test_tilted_cylinder_moments_and_principal_axis():
    n = np.array([0.3, -0.5, 0.81])
    n /= np.linalg.norm(n)
    R, t = 1.5, 0.5
    c = (0.21, 0.1, -0.07)
    vol = voxelize(one("platelet", c, R, t, normal=n), voxel_size=0.05, mode="fraction")
    v, cen, m2, *_ = moments(vol)
    ref = np.pi * R**2 * t
    assert abs(v - ref) / ref < 2e-3
    np.testing.assert_allclose(cen, c, atol=1e-3)
    evals, evecs = np.linalg.eigh(m2)  # smallest second moment along the normal of a flat disk
    axis = evecs[:, 0]
    assert np.degrees(np.arccos(min(1.0, abs(axis @ n)))) < 0.5
    np.testing.assert_allclose(evals[1:], [ref * R**2 / 4] * 2, rtol=1e-2)
    # the thin direction: t = 10 voxels, so the estimator's O(voxel / t) bias is ~2 %
    assert abs(evals[0] - ref * t**2 / 12) / (ref * t**2 / 12) < 3e-2


def test_rotated_cube_volume_centroid_and_orientation():
    q = random_quaternions(np.random.default_rng(7), 1)[0]
    r = 1.0
    c = (0.02, 0.03, -0.04)
    tab = one("cube", c, r, q=q)
    vol = voxelize(tab, voxel_size=0.05, mode="fraction")
    v, cen, m2, pts, ww = moments(vol)
    assert abs(v - 8 * r**3) / (8 * r**3) < 1e-3
    np.testing.assert_allclose(cen, c, atol=1e-3)
    np.testing.assert_allclose(m2, np.eye(3) * 8 * r**3 * (2 * r) ** 2 / 12, rtol=1e-2, atol=1e-3)
    rot = tab.rotation_matrices[0]
    b = (pts - cen) @ rot  # body coordinates
    fourth = (ww[:, None] * b**4).sum(axis=0) / v
    np.testing.assert_allclose(fourth, r**4 / 5, rtol=1e-2)
    diag = (pts - cen) @ (rot @ np.ones(3) / np.sqrt(3))
    assert abs((ww * diag**4).sum() / v - 2.6 * r**4 / 9) / (2.6 / 9) < 1e-2


@pytest.mark.parametrize("seed", range(6))
def test_platelet_volume_within_0p2_percent_at_thickness_over_10(seed):
    rng = np.random.default_rng(seed)
    R, t = (4.0, 1.0) if seed < 2 else (1.6, 0.5)
    q = random_quaternions(rng, 1)[0] if seed != 1 else normal_to_quaternion(np.array([0.0, 0.0, 1.0]))
    c = rng.uniform(-0.5, 0.5, 3) * t / 10
    tab = one("platelet", c, R, t, q=q)
    vol = voxelize(tab, voxel_size=t / 10, mode="fraction")
    v = vol.data.sum(dtype=np.float64) * vol.voxel_volume_um3
    ref = np.pi * R**2 * t
    assert abs(v - ref) / ref < 2e-3, (seed, v / ref - 1)


def test_translation_whole_voxels_and_subvoxel():
    vs = 0.1
    q = random_quaternions(np.random.default_rng(3), 1)[0]
    box = (-3, 3, -3, 3, -3, 3)
    base = voxelize(one("platelet", (0.01, 0.02, 0.03), 1.5, 0.6, q=q), voxel_size=vs, box_um=box, mode="fraction")
    shift = np.array([2, -3, 1])  # voxels along x, y, z
    moved = voxelize(one("platelet", np.array([0.01, 0.02, 0.03]) + shift * vs, 1.5, 0.6, q=q), voxel_size=vs,
                     box_um=box, mode="fraction")
    rolled = np.roll(base.data, shift=(1, -3, 2), axis=(0, 1, 2))
    np.testing.assert_allclose(moved.data, rolled, atol=2e-5)
    sub = voxelize(one("platelet", np.array([0.01, 0.02, 0.03]) + np.array([0.37, 0.11, 0.73]) * vs, 1.5, 0.6, q=q),
                   voxel_size=vs, box_um=box, mode="fraction")
    v0, v1 = base.data.sum(dtype=np.float64), sub.data.sum(dtype=np.float64)
    assert abs(v1 - v0) / v0 < 5e-4
    assert not np.allclose(sub.data, base.data)  # it did move


def test_rotation_by_90_degrees_about_z_permutes_the_volume():
    # on a grid symmetric about the origin, (x, y, z) → (−y, x, z) maps voxel centres onto voxel centres
    n = np.array([0.35, -0.6, 0.72])
    n /= np.linalg.norm(n)
    box = (-3, 3, -3, 3, -3, 3)
    a = voxelize(one("platelet", (0.0, 0.0, 0.0), 1.8, 0.6, normal=n), voxel_size=0.1, box_um=box, mode="fraction")
    b = voxelize(one("platelet", (0.0, 0.0, 0.0), 1.8, 0.6, normal=(-n[1], n[0], n[2])), voxel_size=0.1,
                 box_um=box, mode="fraction")
    expected = a.data[:, ::-1, :].transpose(0, 2, 1)  # b[k, j, i] = a[k, N−1−i, j]
    np.testing.assert_allclose(b.data, expected, atol=2e-5)
    assert not np.allclose(a.data, b.data, atol=1e-2)


def scene(ids, seed=0):
    rng = np.random.default_rng(seed)
    n = len(ids)
    q = random_quaternions(rng, n)
    # non-overlapping: centres on a 4 µm lattice, bounding radius < 2 µm
    centers = np.array([[4.0 * (i % 3), 4.0 * ((i // 3) % 3), 4.0 * (i // 9)] for i in range(n)])
    centers += rng.uniform(-0.2, 0.2, (n, 3))
    shapes = np.array(["platelet", "cube", "sphere"])[np.arange(n) % 3]
    radius = np.where(shapes == "platelet", 1.6, np.where(shapes == "cube", 0.9, 1.2))
    thickness = np.where(shapes == "platelet", 0.5, 2 * radius)
    return ParticleTable({"id": ids, "shape": shapes, "x": centers[:, 0], "y": centers[:, 1], "z": centers[:, 2],
                          "radius": radius, "thickness": thickness, "nx": np.zeros(n), "ny": np.zeros(n),
                          "nz": np.ones(n), "qw": q[:, 0], "qx": q[:, 1], "qy": q[:, 2], "qz": q[:, 3]})


def test_labels_match_table_ids_and_volumes():
    ids = np.arange(10, 22)
    tab = scene(ids)
    lab = voxelize(tab, voxel_size=0.1, mode="labels")
    assert lab.data.dtype == np.uint16 and lab.kind == "labels" and lab.meta["label_offset"] == 0
    found = np.unique(lab.data)
    assert set(found) - {0} == set(ids.tolist())
    counts = np.bincount(lab.data.ravel(), minlength=ids.max() + 1)[ids] * lab.voxel_volume_um3
    np.testing.assert_allclose(counts, tab.volumes_um3, rtol=0.03)
    zc, yc, xc = (lab.axis_centers_um(a) for a in range(3))
    for pid, c in zip(ids, tab.centers_um):
        k, j, i = np.nonzero(lab.data == pid)
        np.testing.assert_allclose([xc[i].mean(), yc[j].mean(), zc[k].mean()], c, atol=0.05)
    zero_based = voxelize(tab.with_columns(id=np.arange(12)), voxel_size=0.1, mode="labels")
    assert zero_based.meta["label_offset"] == 1
    np.testing.assert_array_equal(zero_based.data, np.where(lab.data > 0, lab.data.astype(np.int64) - 9, 0))
    wide = voxelize(tab.with_columns(id=ids + 70000), voxel_size=0.2, mode="labels")
    assert wide.data.dtype == np.uint32 and set(np.unique(wide.data)) - {0} == set((ids + 70000).tolist())


def test_overlap_labels_larger_coverage_wins_and_fraction_clipped():
    tab = ParticleTable({"id": [3, 8], "shape": ["sphere", "sphere"], "x": [0.0, 1.2], "y": [0.0, 0.0],
                         "z": [0.0, 0.0], "radius": [1.0, 1.0], "nx": [0, 0], "ny": [0, 0], "nz": [1, 1]})
    vs = 0.1
    lab = voxelize(tab, voxel_size=vs, mode="labels", box_um=(-1.5, 2.5, -1.5, 1.5, -1.5, 1.5))
    frac = voxelize(tab, voxel_size=vs, mode="fraction", box_um=(-1.5, 2.5, -1.5, 1.5, -1.5, 1.5))

    def at(vol, x, y=0.0, z=0.0):
        return vol.data[int((z + 1.5) / vs), int((y + 1.5) / vs), int((x + 1.5) / vs)]

    assert at(lab, -0.55) == 3 and at(lab, 1.75) == 8  # only one sphere covers these
    assert at(lab, 0.55) == 3  # inside both (coverage 1 each): the earlier row wins
    assert at(lab, 0.65, 0.75) == 8  # partial voxel nearer sphere 8: larger coverage wins
    assert frac.data.max() == np.float32(1.0)  # overlap clipped at 1
    lens = np.pi / 12 * (4 * 1.0 + 1.2) * (2 * 1.0 - 1.2) ** 2  # volume of the lens of two spheres
    ref = 2 * 4 / 3 * np.pi - lens
    assert abs(frac.data.sum(dtype=np.float64) * vs**3 - ref) / ref < 3e-3


def test_binary_consistent_with_fraction():
    tab = scene(np.arange(1, 10), seed=2)
    b = voxelize(tab, voxel_size=0.1, mode="binary")
    f = voxelize(tab, voxel_size=0.1, mode="fraction")
    assert b.data.dtype == np.uint8 and b.shape == f.shape and b.origin_um == f.origin_um
    assert set(np.unique(b.data)) == {0, 255}  # ImageJ's binary
    assert np.all(b.data[f.data == 1.0] == 255)
    assert np.all(f.data[b.data == 255] > 0)
    assert np.all(b.data[f.data == 0.0] == 0)
    vb, vf = np.count_nonzero(b.data), f.data.sum(dtype=np.float64)
    assert abs(vb - vf) / vf < 0.02
    assert abs(vf * f.voxel_volume_um3 - tab.volumes_um3.sum()) / tab.volumes_um3.sum() < 2e-3


@pytest.mark.parametrize("mode", ["fraction", "labels", "binary"])
def test_out_of_core_identical_to_in_memory(tmp_path, monkeypatch, mode):
    import importlib

    vz = importlib.import_module("tomocompare.voxelize")  # the module (tomocompare.voxelize is the function)
    tab = scene(np.arange(1, 13), seed=4)
    mem = voxelize(tab, voxel_size=0.1, mode=mode)  # one slab
    assert vz._slab_planes(mem.shape, mem.data.dtype) == min(64, mem.shape[0])
    monkeypatch.setattr(vz, "_SLAB_BYTES", 200_000)  # many slabs (3–14 planes) on the same grid
    for name in ("v.h5", "v.zarr") if mode == "fraction" else ("v.h5",):
        ooc = voxelize(tab, voxel_size=0.1, mode=mode, out=tmp_path / name)
        assert ooc.shape == mem.shape and ooc.kind == mode
        assert ooc.voxel_size_um == mem.voxel_size_um and np.allclose(ooc.origin_um, mem.origin_um)
        np.testing.assert_array_equal(np.asarray(ooc.data), mem.data)
        back = read_volume(tmp_path / name)
        assert back.kind == mode and np.allclose(back.origin_um, mem.origin_um)
        assert back.data.dtype == mem.data.dtype
        if "_h5file" in ooc.meta:
            ooc.meta["_h5file"].close()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left


def test_out_of_core_writes_only_slabs_that_hold_particles(tmp_path, monkeypatch):
    import importlib

    import h5py
    import zarr

    vz = importlib.import_module("tomocompare.voxelize")
    tab = scene(np.arange(1, 4), seed=2)  # one layer of particles, z within ±2 µm of 0
    box = (-3.0, 11.0, -3.0, 3.0, -3.0, 30.0)  # 27 µm of empty box above them
    mem = voxelize(tab, voxel_size=0.1, box_um=box, mode="fraction")
    monkeypatch.setattr(vz, "_SLAB_BYTES", 2_000_000)
    h5 = voxelize(tab, voxel_size=0.1, box_um=box, mode="fraction", out=tmp_path / "v.h5")
    np.testing.assert_array_equal(np.asarray(h5.data), mem.data)
    h5.meta["_h5file"].close()
    with h5py.File(tmp_path / "v.h5") as f:
        ds = f["/volume"]
        n_chunks = np.prod([-(-s // c) for s, c in zip(ds.shape, ds.chunks)])
        assert 0 < ds.id.get_num_chunks() < n_chunks / 4  # the empty slabs were never written
    zr = voxelize(tab, voxel_size=0.1, box_um=box, mode="fraction", out=tmp_path / "v.zarr")
    np.testing.assert_array_equal(np.asarray(zr.data), mem.data)
    assert zarr.open_array(str(tmp_path / "v.zarr" / "0")).nchunks_initialized < n_chunks / 4  # OME-Zarr level 0


def test_out_of_core_error_leaves_nothing(tmp_path):
    tab = scene(np.arange(1, 4))
    with pytest.raises(InputError):
        voxelize(tab, voxel_size=0.1, out=tmp_path / "v.vti")  # out-of-core: TIFF, HDF5 or zarr
    with pytest.raises(InputError):
        voxelize(tab, voxel_size=0.1, box_um=(100, 101, 0, 1, 0, 1), out=tmp_path / "v.h5")
    assert list(tmp_path.iterdir()) == []


def test_tiff_calibration_round_trip_via_cli(tmp_path, capsys):
    import tifffile

    from analysis import write_particles
    from tomocompare.cli import main

    tab = scene(np.arange(1, 5))
    csv = write_particles(tab, tmp_path / "p.csv")
    out = tmp_path / "f.tif"
    assert main(["voxelize", str(csv), "-o", str(out), "--voxel-size", "0.2", "0.1", "0.1",
                 "--mode", "fraction", "--labels-out", str(tmp_path / "l.tif")]) == 0
    with tifffile.TiffFile(out) as tf:
        ij = tf.imagej_metadata
        assert tf.is_imagej and ij["unit"] in ("micron", "µm") and ij["spacing"] == pytest.approx(0.2)
        xr = tf.pages[0].tags["XResolution"].value
        assert xr[1] / xr[0] == pytest.approx(0.1, rel=1e-6)
        assert tf.series[0].dtype == np.float32
        nz = tf.series[0].shape[0]
    back = read_volume(out)
    mem = voxelize(tab, voxel_size=(0.2, 0.1, 0.1), mode="fraction")
    assert back.voxel_size_um == pytest.approx((0.2, 0.1, 0.1)) and back.kind == "fraction"
    assert np.allclose(back.origin_um, mem.origin_um) and nz == mem.shape[0]
    np.testing.assert_allclose(back.data, mem.data, atol=1e-6)  # the CSV stores 9 significant digits
    lab = read_volume(tmp_path / "l.tif")
    assert lab.kind == "labels" and set(np.unique(lab.data)) - {0} == {1, 2, 3, 4}


def test_cli_synthetic_stack_and_bad_input(tmp_path, capsys):
    from analysis import write_particles
    from tomocompare.cli import main

    csv = write_particles(scene(np.arange(1, 4)), tmp_path / "p.csv")
    out = tmp_path / "s.h5"
    assert main(["voxelize", str(csv), "-o", str(out), "--voxel-size", "0.1", "--psf-sigma", "0.1",
                 "--noise-sigma", "0.02", "--bit-depth", "8", "--seed", "1"]) == 0
    vol = read_volume(out)
    assert vol.kind == "grayscale" and vol.data.dtype == np.uint8
    assert main(["voxelize", str(csv), "-o", str(tmp_path / "x.tif"), "--voxel-size", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--voxel-size" in err[0] and "> 0" in err[0]  # checked while parsing (issue 15)
    assert main(["voxelize", str(csv), "-o", str(tmp_path / "x.tif"), "--voxel-size", "0.1",
                 "--box", "5", "1", "0", "1", "0", "1"]) == 2
    assert "x1" in capsys.readouterr().err
    assert not (tmp_path / "x.tif").exists()


def test_bad_inputs():
    tab = scene(np.arange(1, 4))
    with pytest.raises(CalibrationError, match="no voxel size"):
        voxelize(tab, voxel_size=None)
    for bad in (0, -0.1, float("nan"), (0.1, 0.1)):
        with pytest.raises(CalibrationError):
            voxelize(tab, voxel_size=bad)
    with pytest.raises(InputError, match="x1"):
        voxelize(tab, voxel_size=0.1, box_um=(1, 1, 0, 5, 0, 5))
    with pytest.raises(InputError, match="6 finite"):
        voxelize(tab, voxel_size=0.1, box_um=(0, 1, 0, 1))
    with pytest.raises(InputError, match="contains no particle"):
        voxelize(tab, voxel_size=0.1, box_um=(100, 110, 0, 5, 0, 5))
    with pytest.raises(InputError, match="not both"):
        voxelize(tab, voxel_size=0.1, box_um=(0, 5, 0, 5, 0, 5), margin_um=1.0)
    with pytest.raises(InputError, match="mode"):
        voxelize(tab, voxel_size=0.1, mode="grey")
    with pytest.raises(InputError, match="supersample"):
        voxelize(tab, voxel_size=0.1, mode="fraction", supersample=3)
    empty = ParticleTable({k: np.zeros(0) for k in ("id", "x", "y", "z", "radius", "thickness", "nx", "ny", "nz")}
                          | {"shape": np.array([], dtype=str)})
    with pytest.raises(InputError, match="empty"):
        voxelize(empty, voxel_size=0.1)
    with pytest.raises(InputError):
        voxelize({"x": [1]}, voxel_size=0.1)


def test_particle_partly_outside_box_is_cut():
    tab = one("cube", (0.0, 0.0, 0.0), 1.0)  # axis-aligned cube [-1, 1]³
    vol = voxelize(tab, voxel_size=0.1, mode="fraction", box_um=(0.0, 2.0, -2.0, 2.0, -2.0, 2.0))
    assert vol.origin_um == (-2.0, -2.0, 0.0)
    assert abs(vol.data.sum(dtype=np.float64) * 1e-3 - 4.0) < 1e-6  # half of the 8 µm³ cube
    meta = json.loads(json.dumps(vol.meta))
    assert meta["n_particles_in_box"] == 1 and meta["mode"] == "fraction"
