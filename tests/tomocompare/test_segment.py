"""segment(): thresholds against hand computations, moments against the analytic cylinder/cube,
separation of face-to-face platelets, chunked == whole volume, bad input.

Ground truth: particle tables voxelized in fraction mode (tomocompare.voxelize) and rendered by
the synthetic imaging model (tomocompare.imaging), so every reference is the table itself.
"""

import numpy as np
import pytest

from analysis import InputError, ParticleTable, Volume, stack_histogram, threshold_value
from tomocompare._intensity import histogram_stats
from tomocompare.imaging import synthetic_tomogram
from tomocompare.segment import segment
from tomocompare.voxelize import voxelize


def _platelets(rows, thickness=1.0):
    a = np.asarray(rows, float)
    n = a[:, 4:7] / np.linalg.norm(a[:, 4:7], axis=1, keepdims=True)
    return ParticleTable({"shape": "platelet", "x": a[:, 0], "y": a[:, 1], "z": a[:, 2], "radius": a[:, 3],
                          "thickness": np.full(len(a), thickness), "nx": n[:, 0], "ny": n[:, 1], "nz": n[:, 2]})


def _image(table, box, *, voxel=0.1, psf=0.1, snr=5.0, seed=3):
    frac = voxelize(table, voxel_size=voxel, box_um=box, mode="fraction")
    img = synthetic_tomogram(frac, psf_sigma_um=psf, noise_sigma=0.6 / snr if snr else 0.0, bit_depth=16, seed=seed)
    return frac, img


def _angle_deg(a, b):
    return np.degrees(np.arccos(np.clip(np.abs(np.sum(a * b, axis=-1)), 0, 1)))


def _nearest(table, centers):
    d = np.linalg.norm(table.centers_um[:, None, :] - np.asarray(centers)[None], axis=2)
    return np.argmin(d, axis=0), d.min(axis=0)


# ---------------------------------------------------------------- thresholds
def test_threshold_is_imagejs_otsu_on_the_raw_stack_when_nothing_is_filtered(rng):
    # 8-bit data: the 256 bins are the grey values, as in ImageJ. Hand-computed Otsu level k (the
    # between-class variance maximum, lower class 0..k); ImageJ's solid is value >= k + 1.
    data = np.concatenate([rng.normal(70, 18, 30000), rng.normal(170, 25, 12000)]).clip(0, 255)
    vol = data.astype(np.uint8).reshape(42, 40, 25)
    h = np.bincount(vol.ravel(), minlength=256).astype(float)
    assert np.array_equal(histogram_stats(vol)["hist"].counts, h)
    p = h / h.sum()
    g = np.arange(256)
    best, k_hand = -1, None
    for k in range(1, 255):  # ImageJ skips the end levels
        w0, w1 = p[: k + 1].sum(), p[k + 1:].sum()
        m0, m1 = (p[: k + 1] * g[: k + 1]).sum() / w0, (p[k + 1:] * g[k + 1:]).sum() / w1
        var = w0 * w1 * (m0 - m1) ** 2
        if var > best:
            best, k_hand = var, k
    res = segment(Volume(vol, 1.0), denoise="none", separation="none", min_size_voxels=1, fill_holes=False,
                  progress=False)
    assert res.meta["threshold_histogram"] == "raw" and res.meta["threshold_method"] == "otsu"
    assert res.threshold == k_hand + 1 == threshold_value("otsu", stack_histogram(vol))
    assert res.meta["volume_fraction_binary"] == np.mean(vol >= k_hand + 1)


def test_threshold_of_a_filtered_stack_is_imagejs_on_the_denoised_float_stack():
    table = _platelets([(2.0, 2.0, 2.0, 1.3, 1, 0.2, 0)])
    _, img = _image(table, (0, 4, 0, 4, 0, 4), voxel=0.1, snr=5)
    res = segment(img, threshold="default", progress=False)
    assert res.meta["denoise"] == "gaussian" and res.meta["threshold_histogram"] == "denoised"
    from tomocompare._intensity import denoise_block

    den = denoise_block(np.asarray(img.data), "gaussian", res.meta["denoise_strength"], res.meta["noise_sigma"])
    assert res.threshold == threshold_value("default", stack_histogram(den))
    assert np.float32(res.threshold) == res.threshold  # a float32 threshold, as ImageJ casts it


def test_numeric_threshold_outside_range_and_constant_stack_are_errors():
    vol = Volume(np.full((5, 6, 7), 3, np.uint16), 0.5, meta={"source": "const.tif"})
    with pytest.raises(InputError, match=r"const\.tif.*constant image"):
        segment(vol, progress=False)
    vol = Volume(np.arange(5 * 6 * 7, dtype=np.float32).reshape(5, 6, 7), 0.5)
    with pytest.raises(InputError, match="outside the data range"):
        segment(vol, threshold=1e6, progress=False)


def test_nan_in_a_float_stack_names_the_slice():
    data = np.zeros((6, 8, 8), np.float32)
    data[2:4, 2:6, 2:6] = 1
    data[4, 1, 1] = np.nan
    with pytest.raises(InputError, match=r"f\.h5.*slice 4.*not finite"):
        segment(Volume(data, 1.0, meta={"source": "f.h5"}), progress=False)


# ---------------------------------------------------------------- measurements
def test_isolated_platelets_normals_sizes_and_volume():
    table = _platelets([(3.0, 3.0, 3.0, 2.0, 1, 0, 0), (7.5, 3.2, 6.5, 1.8, 0.3, 0.5, 0.8),
                        (3.5, 7.0, 7.2, 2.2, 0, 1, 0.2)])
    frac, img = _image(table, (0, 10.5, 0, 10.5, 0, 10.5))
    res = segment(img, threshold="midpoint", progress=False)
    t = res.table
    assert len(t) == 3
    idx, dist = _nearest(table, t.centers_um)
    assert sorted(idx) == [0, 1, 2] and dist.max() < 0.05
    assert _angle_deg(t.normals, table.normals[idx]).max() < 2.0
    np.testing.assert_allclose(t["radius"], table["radius"][idx], rtol=0.03)
    np.testing.assert_allclose(t["thickness"], 1.0, rtol=0.08)
    np.testing.assert_allclose(t["volume_um3"], table.volumes_um3[idx], rtol=0.05)
    assert (t["touches_edge"] == 0).all()
    assert res.labels.kind == "labels" and res.labels.data.dtype == np.uint16
    assert res.labels.voxel_size_um == img.voxel_size_um
    # blurred 90° rims lose volume at a 50 % threshold: ~4 % for these small (R ≈ 2 µm) platelets,
    # < 1 % at R = 4 µm (benchmarks/results_segment.md)
    solid = (np.asarray(res.labels.data) > 0).mean()
    assert abs(solid / float(frac.data.mean()) - 1) < 0.05


@pytest.mark.parametrize("scene", ["background", "short runs"])
def test_label_moments_and_boxes_are_the_voxel_by_voxel_sums(rng, scene):
    """The kernels add whole runs along x in closed form: the sums must be those of every voxel (numpy here),
    for one label filling most of a block (long runs) and for labels changing at every voxel."""
    from scipy import ndimage as ndi

    from tomocompare._regions import MomentAccumulator, label_boxes

    solid = rng.random((23, 19, 41)) < (0.05 if scene == "background" else 0.5)
    lab, n = ndi.label(~solid if scene == "background" else solid)
    offset = (3, 1000, 70_000)
    acc = MomentAccumulator(n).add(lab, offset)
    boxes = label_boxes(lab, n, offset)
    z, y, x = (np.nonzero(lab)[a] + offset[a] for a in range(3))
    li = lab[lab > 0]
    count = np.bincount(li, minlength=n + 1)
    s1 = np.stack([np.bincount(li, c, n + 1) for c in (z, y, x)], 1)
    s2 = np.stack([np.bincount(li, a * b, n + 1) for a, b in ((z, z), (y, y), (x, x), (z, y), (z, x), (y, x))], 1)
    np.testing.assert_array_equal(acc.count, count)
    np.testing.assert_array_equal(acc.s1, s1.astype(np.int64))
    np.testing.assert_array_equal(acc.s2, s2.astype(np.int64))
    for a, c in enumerate((z, y, x)):
        lo, hi = np.full(n + 1, np.iinfo(np.int64).max), np.full(n + 1, -1)
        np.minimum.at(lo, li, c)
        np.maximum.at(hi, li, c)
        np.testing.assert_array_equal(acc.bbmin[1:, a], lo[1:])
        np.testing.assert_array_equal(acc.bbmax[1:, a], hi[1:])
        np.testing.assert_array_equal(boxes.bbmin[:, a], lo[1:])
        np.testing.assert_array_equal(boxes.bbmax[:, a], hi[1:])
    np.testing.assert_array_equal(boxes.count, count[1:])


def test_cylinder_moments_invert_to_radius_and_thickness():
    # noise-free binary cylinder, 0.05 µm voxels: I_axis = m R²/2, I_perp = m (3R² + t²)/12
    table = _platelets([(2.0, 2.0, 2.0, 1.5, 0.2, 0.3, 1.0)], thickness=0.6)
    frac = voxelize(table, voxel_size=0.05, box_um=(0, 4, 0, 4, 0, 4), mode="binary")
    res = segment(frac.with_data(frac.data * np.uint8(200), kind="grayscale"), denoise="none", progress=False)
    t = res.table
    assert len(t) == 1
    assert t["radius"][0] == pytest.approx(1.5, rel=0.01)
    assert t["thickness"][0] == pytest.approx(0.6, rel=0.02)
    assert _angle_deg(t.normals[0], table.normals[0]) < 0.5


def test_cube_orientation_from_fourth_moments():
    q = np.array([[0.9, 0.2, -0.3, 0.25]])
    q /= np.linalg.norm(q)
    table = ParticleTable({"shape": "cube", "x": [2.5], "y": [2.5], "z": [2.5], "radius": [1.0],
                           "nx": [0], "ny": [0], "nz": [1], "qw": q[:, 0], "qx": q[:, 1], "qy": q[:, 2],
                           "qz": q[:, 3]})
    frac, img = _image(table, (0, 5, 0, 5, 0, 5), voxel=0.1, psf=0.05, snr=10)
    t = segment(img, shape="cube", threshold="midpoint", progress=False).table
    assert len(t) == 1
    true_axes, found = table.rotation_matrices[0], t.rotation_matrices[0]
    for k in range(3):  # cube symmetry: each true face normal matches one found axis
        assert np.degrees(np.arccos(np.abs(found.T @ true_axes[:, k]).max())) < 2.0
    assert t["radius"][0] == pytest.approx(1.0, rel=0.03)


def test_touches_edge_flags_particles_cut_by_the_stack_face():
    table = _platelets([(0.5, 3.0, 3.0, 2.0, 1, 0, 0), (5.0, 3.0, 3.0, 2.0, 1, 0, 0)])
    frac, img = _image(table, (0, 8, 0.4, 5.6, 0.4, 5.6), snr=10)
    t = segment(img, threshold="midpoint", progress=False).table
    assert len(t) == 2
    order = np.argsort(t["x"])
    assert t["touches_edge"][order].tolist() == [1, 0]


# ---------------------------------------------------------------- separation
def _stack_scene():
    # three platelets face to face along x (gaps 0.0 and 0.06 µm, radii 2.8–3.4 µm, offsets ≤ 0.5 µm)
    # + one lone tilted platelet.
    # Disk-like stack (k t < R): its inertia axis is the stacking axis (see _separation: stacks with
    # R ≲ k t ≲ 2.7 R have an ambiguous axis and are left uncut — a known limitation).
    # In-plane offsets tilt the merged stack's inertia axis; the face tensor does not tilt.
    rows = [(1.0, 4.2, 4.2, 3.2, 1, 0, 0), (2.0, 4.6, 3.9, 2.8, 1, 0, 0), (3.06, 3.9, 4.5, 3.4, 1, 0, 0),
            (7.0, 4.2, 4.2, 2.4, 0, 0.3, 1)]
    return _platelets(rows), (0, 9.5, 0, 8.5, 0, 8.5)


def test_oriented_separation_splits_a_face_to_face_stack_that_the_watershed_cannot():
    table, box = _stack_scene()
    frac, img = _image(table, box, snr=5)
    res = segment(img, threshold="midpoint", thickness_um=1.0, progress=False)
    t = res.table
    idx, dist = _nearest(table, t.centers_um)
    assert len(t) == len(table) and sorted(idx) == list(range(len(table)))
    assert dist.max() < 0.25
    assert _angle_deg(t.normals, table.normals[idx]).max() < 3.0
    np.testing.assert_allclose(t["volume_um3"], table.volumes_um3[idx], rtol=0.15)
    plain = segment(img, threshold="midpoint", separation="watershed", thickness_um=1.0, progress=False).table
    pidx, pdist = _nearest(table, plain.centers_um)
    good = (pdist < 0.25) & (np.abs(plain["volume_um3"] / table.volumes_um3[pidx] - 1) < 0.3)
    assert good.sum() < len(table)  # the plain watershed misses or breaks at least one platelet


def test_thickness_estimated_from_isolated_platelets():
    rows = [(2.0 + 3.2 * i, 3.0, 3.0, 1.5, 1, 0.1 * i, 0) for i in range(4)]
    table = _platelets(rows, thickness=0.8)
    frac, img = _image(table, (0, 14, 0, 6, 0, 6), snr=10)
    res = segment(img, threshold="midpoint", progress=False)
    assert len(res.table) == 4
    assert res.meta["thickness_um_used"] == pytest.approx(0.8, rel=0.08)


def test_thickness_estimated_from_strips_that_the_field_of_view_cuts_out_of_platelets():
    # a field of view smaller than the platelets (a 6 µm cube of R 4 µm platelets, t 0.8 µm): in view, each is a
    # strip 2.4 µm wide (3 t) running out of the volume, no whole disk (moment ratio 0.13-0.17 > 0.1). Its smallest
    # extent is still its thickness (before: none, with no whole disk in view and no stack to give a period)
    rows = [(1.2 + 1.8 * i, 6.0 + 4.0 - 2.4, 3.0, 4.0, 1, 0, 0.05 * i) for i in range(3)]
    table = _platelets(rows, thickness=0.8)
    frac, img = _image(table, (0, 6, 0, 6, 0, 6), snr=10)
    res = segment(img, threshold="midpoint", progress=False)
    assert res.meta["thickness_um_used"] == pytest.approx(0.8, rel=0.08)


# ---------------------------------------------------------------- chunks
@pytest.mark.parametrize("chunks", [(24, 40, 33)])
def test_chunked_equals_whole_volume(chunks):
    table, box = _stack_scene()
    frac, img = _image(table, box, voxel=0.125, snr=5, seed=11)
    whole = segment(img, threshold="midpoint", thickness_um=1.0, progress=False)
    parts = segment(img, threshold="midpoint", thickness_um=1.0, chunks=chunks, progress=False)
    assert parts.meta["chunks"] == chunks
    assert len(whole.table) == 4
    assert np.array_equal(np.asarray(whole.labels.data), np.asarray(parts.labels.data))
    for c in whole.table.columns:
        if c != "shape":
            np.testing.assert_array_equal(whole.table[c], parts.table[c], err_msg=c)


def test_chunked_lazy_source_uses_disk_scratch():
    da = pytest.importorskip("dask.array")
    table = _platelets([(2.0, 2.5, 2.5, 1.6, 1, 0.2, 0), (4.6, 2.5, 2.5, 1.6, 0, 1, 0.1)])
    frac, img = _image(table, (0, 6.5, 0, 5, 0, 5), voxel=0.125, snr=8)
    lazy = img.with_data(da.from_array(img.data, chunks=20))
    res = segment(lazy, threshold="midpoint", chunks=20, progress=False)
    from tomocompare._diskarray import FileArray

    assert isinstance(res.labels.data, FileArray)  # on disk, mapped one access at a time
    ref = segment(img, threshold="midpoint", progress=False)
    assert np.array_equal(np.asarray(res.labels.data), np.asarray(ref.labels.data))
    assert len(ref.table) == 2


def test_separation_none_labels_connected_components():
    table, box = _stack_scene()
    frac, img = _image(table, box, voxel=0.125, snr=8)
    t = segment(img, threshold="midpoint", separation="none", progress=False).table
    assert len(t) == 2  # the stack is one component, the lone platelet another


def test_thickness_from_gap_dips_when_no_platelet_stands_alone():
    # a coaxial stack only (no single platelet to measure t on): t from the spacing of the
    # profile dips along the stack axis = thickness + mean gap (0.8 µm + 0.06 µm here)
    gaps = [0.05, 0.07, 0.06, 0.06]
    x = np.concatenate([[1.0], 1.0 + np.cumsum(0.8 + np.asarray(gaps))])
    rows = [(xi, 3.0, 3.0, 2.2, 1, 0, 0) for xi in x]
    table = _platelets(rows, thickness=0.8)
    frac, img = _image(table, (0, 6.0, 0, 6, 0, 6), snr=5)
    res = segment(img, threshold="midpoint", progress=False)
    assert res.meta["thickness_um_used"] == pytest.approx(0.86, abs=0.06)
    t = res.table
    assert len(t) == len(table)
    idx, dist = _nearest(table, t.centers_um)
    assert sorted(idx) == list(range(len(table))) and dist.max() < 0.15


def test_stacking_period_survives_the_extra_dips_of_a_phase_halo(rng):
    # mean grey profile of a stack along its axis (bins of half a voxel): gaps every P = 1.05 µm, and, as
    # holo-tomography fringes make them, a shallower dip in each platelet's middle, about half of them
    # deeper than the dip criterion: dip spacings mix P/2 and P, the autocorrelation keeps P
    from tomocompare._separation import DIP_SPACING_SPREAD, ThicknessPlan

    period, hb = 1.05, 0.05
    s = np.arange(0, 21.0, hb)
    prof = np.ones_like(s)
    for k in range(20):
        prof -= 0.3 * np.exp(-0.5 * ((s - k * period) / 0.08) ** 2)
        prof -= rng.uniform(0.0, 0.1) * np.exp(-0.5 * ((s - (k + 0.5) * period) / 0.12) ** 2)
    prof += rng.normal(0, 0.005, s.size)
    plan = ThicknessPlan.__new__(ThicknessPlan)  # only the profile store of a plan
    plan.h, plan.hb = 2 * hb, hb
    plan.psum, plan.pcnt = prof * 100, np.full(s.size, 100)
    plan.poff, plan.nb = np.array([0]), np.array([s.size])
    t_dips, spread = plan._period_from_dips(0.05)
    assert spread > DIP_SPACING_SPREAD  # the dips alone would not give the period...
    assert plan._period_from_autocorrelation() == pytest.approx(period, abs=0.03)  # ...the period is kept


def test_a_block_is_read_for_the_thickness_columns_only_where_a_candidates_box_reaches_it():
    # bounding boxes are inclusive voxel indices (MomentAccumulator.bbmax), blocks half-open slices
    from tomocompare._separation import ThicknessPlan

    plan = ThicknessPlan.__new__(ThicknessPlan)
    plan.bbmin, plan.bbmax = np.array([[10, 10, 10], [40, 0, 0]]), np.array([[19, 19, 19], [45, 5, 5]])
    assert plan.reaches((slice(0, 11), slice(0, 11), slice(0, 11)))
    assert plan.reaches((slice(19, 30), slice(19, 30), slice(19, 30)))
    assert not plan.reaches((slice(0, 10), slice(0, 30), slice(0, 30)))  # ends where the box starts
    assert not plan.reaches((slice(20, 30), slice(0, 30), slice(0, 30)))  # starts past the box's last voxel
    assert not plan.reaches((slice(10, 20), slice(20, 30), slice(10, 20)))  # the first box in z and x, not in y
    assert plan.reaches((slice(40, 41), slice(5, 9), slice(0, 1)))


@pytest.mark.parametrize("denoise,threshold", [("median", "isodata"), ("nl-means", "li"), ("gaussian", "triangle"),
                                               ("none", "midpoint")])
def test_every_denoising_and_threshold_finds_two_platelets(denoise, threshold):
    table = _platelets([(1.6, 2.0, 2.0, 1.3, 1, 0.2, 0), (4.0, 2.0, 2.0, 1.3, 0, 1, 0.3)])
    frac, img = _image(table, (0, 5.6, 0, 4, 0, 4), voxel=0.1, snr=8 if denoise != "none" else 30)
    res = segment(img, denoise=denoise, threshold=threshold, progress=False)
    assert res.meta["denoise"] == denoise
    t = res.table
    assert len(t) == 2
    idx, dist = _nearest(table, t.centers_um)
    assert sorted(idx) == [0, 1] and dist.max() < 0.1
    assert _angle_deg(t.normals, table.normals[idx]).max() < 3.0
    if threshold in ("isodata", "midpoint"):
        # Li and triangle are meant for skewed histograms and put the threshold low here (+14 %, +44 %
        # volume): only detection and orientation are checked for them
        np.testing.assert_allclose(t["volume_um3"], table.volumes_um3[idx], rtol=0.1)


def _assert_same_result(a, b):
    assert np.array_equal(np.asarray(a.labels.data), np.asarray(b.labels.data))
    assert a.table.columns == b.table.columns
    for c in a.table.columns:
        if c != "shape":
            np.testing.assert_array_equal(a.table[c], b.table[c], err_msg=c)


@pytest.mark.parametrize("on_disk", [False, True])
def test_chunked_skips_empty_blocks_of_a_mostly_empty_stack(on_disk, monkeypatch):
    # platelets in the bottom 2.5 µm of a 9 µm tall stack: chunks of 16 voxels leave most blocks without
    # a voxel above the threshold; they are skipped and the labels and table stay the whole-volume ones
    from importlib import import_module

    table = _platelets([(1.6, 1.6, 1.2, 1.3, 0.1, 0.2, 1), (4.4, 3.4, 1.3, 1.3, 0, 0.1, 1)])
    frac, img = _image(table, (0, 6.0, 0, 5.0, 0, 9.0), voxel=0.125, snr=8, seed=5)
    whole = segment(img, threshold="midpoint", thickness_um=1.0, progress=False)
    parts = segment(img, threshold="midpoint", thickness_um=1.0, chunks=16, on_disk=on_disk, progress=False)
    assert len(whole.table) == 2
    assert whole.meta["n_blocks"] == 1 and whole.meta["n_blocks_skipped"] == 0
    assert parts.meta["n_blocks"] == 5 * 3 * 3
    assert parts.meta["n_blocks_skipped"] >= 3 * 3 * 3  # the top three block layers hold no particle
    _assert_same_result(whole, parts)
    # the benchmark hook: without the skip, the same result from every block processed
    monkeypatch.setattr(import_module("tomocompare.segment"), "_SKIP_EMPTY_BLOCKS", False)
    full = segment(img, threshold="midpoint", thickness_um=1.0, chunks=16, on_disk=on_disk, progress=False)
    assert full.meta["n_blocks_skipped"] == 0
    _assert_same_result(whole, full)


@pytest.mark.parametrize("separation", ["oriented", "none"])
@pytest.mark.parametrize("min_size", [64, 8])
def test_hole_filling_a_whole_empty_block_is_filled_in_chunks_too(separation, min_size):
    # a hollow cube whose 8³ cavity is exactly one block of chunks=8: the block is empty after
    # denoising (no voxel above the threshold). min_size 64: the cavity (512 voxels ≤ 10 × 64) is a
    # hole, filled, and its block no longer skipped; min_size 8: too large to be a hole (> 80 voxels),
    # the block stays skipped
    data = np.zeros((28, 28, 28), np.uint8)
    data[4:20, 4:20, 4:20] = 200
    data[8:16, 8:16, 8:16] = 0
    vol = Volume(data, 0.5)
    kw = dict(denoise="none", threshold=100.0, separation=separation, min_size_voxels=min_size, progress=False)
    whole = segment(vol, **kw)
    parts = segment(vol, chunks=8, **kw)
    filled = min_size == 64
    assert whole.meta["holes_filled"] == parts.meta["holes_filled"] == int(filled)
    assert len(whole.table) == 1
    assert whole.table["volume_um3"][0] == pytest.approx((16 ** 3 - (0 if filled else 8 ** 3)) * 0.125)
    # 4³ blocks; the cube spans 3³ of them, 26 hold its shell; the cavity's block is skipped unless filled
    assert parts.meta["n_blocks"] == 64
    assert parts.meta["n_blocks_skipped"] == 64 - 26 - int(filled)
    _assert_same_result(whole, parts)
