"""The grey-level (partial-volume) solid fraction of segment(): against the analytic volume of the
particles, independent of the threshold, of the grey scale and of chunking; the distance kernel
against scipy's exact chessboard transform."""

import numpy as np
import pytest
from scipy import ndimage as ndi

from analysis import ParticleTable, Volume
from tomocompare._partial_volume import _chessboard, grey_levels
from tomocompare.imaging import synthetic_tomogram
from tomocompare.segment import segment
from tomocompare.voxelize import voxelize

EDGE_UM = 16.0
BOX = (0.0, EDGE_UM, 0.0, EDGE_UM, 0.0, EDGE_UM)


def _stack(rows, *, psf=0.1, snr=5.0, halo=0.0, seed=3):
    a = np.asarray(rows, float)
    n = a[:, 4:7] / np.linalg.norm(a[:, 4:7], axis=1, keepdims=True)
    table = ParticleTable({"shape": "platelet", "x": a[:, 0], "y": a[:, 1], "z": a[:, 2], "radius": a[:, 3],
                           "thickness": np.ones(len(a)), "nx": n[:, 0], "ny": n[:, 1], "nz": n[:, 2]})
    frac = voxelize(table, voxel_size=0.1, box_um=BOX, mode="fraction")
    img = synthetic_tomogram(frac, psf_sigma_um=psf, halo=halo, noise_sigma=0.6 / snr if snr else 0.0,
                             bit_depth=16, seed=seed)
    img.meta["particles"] = table
    phi_exact = float(np.sum(np.pi * a[:, 3] ** 2 * 1.0) / EDGE_UM**3)  # analytic cylinder volumes / box
    return img, phi_exact


# two pairs of platelets face to face with 0.04 and 0.07 µm gaps (below one voxel: blurred shut), two apart
ROWS = [(4.0, 5.0, 5.0, 2.5, 1, 0, 0), (5.04, 5.2, 4.9, 2.4, 1, 0, 0),
        (4.0, 11.0, 11.0, 2.6, 1, 0, 0), (5.07, 11.1, 10.8, 2.5, 1, 0, 0),
        (11.5, 5.0, 10.5, 2.2, 0.3, 1, 0.2), (11.0, 11.0, 4.5, 2.8, 0.2, 0.3, 1)]


def test_chessboard_kernel_is_the_exact_clamped_transform(rng):
    mask = ndi.gaussian_filter(rng.random((20, 30, 40)), 2) > 0.53
    ref = np.minimum(ndi.distance_transform_cdt(~mask, metric="chessboard"), 7)
    assert np.array_equal(_chessboard(mask, 6), ref)


@pytest.mark.parametrize("psf, snr, halo", [(0.1, 5.0, 0.0), (0.1, 2.5, 0.0), (0.1, 5.0, 0.5), (0.1, None, 0.0)])
def test_grey_fraction_matches_the_analytic_volume_where_the_binary_one_cannot(psf, snr, halo):
    img, phi = _stack(ROWS, psf=psf, snr=snr, halo=halo)
    res = segment(img, progress=False)
    grey, binary = res.meta["volume_fraction_grey"], res.meta["volume_fraction_binary"]
    assert abs(grey / phi - 1) < 0.015, (grey, phi)  # the goal: 2 %
    assert abs(binary / phi - 1) > 2 * abs(grey / phi - 1)  # Otsu and the closed gap: the binary count is off
    assert res.meta["grey_levels"]["warnings"] == []
    assert res.table.meta["volume_fraction_grey"] == grey


def test_grey_fraction_does_not_depend_on_the_threshold():
    # the platelet thickness is given so that every threshold separates the same stacks (merged stacks,
    # whose unresolved gaps darken the solid level, are what moves the estimate: up to +1.1 % here)
    img, phi = _stack(ROWS)
    otsu = segment(img, thickness_um=1.0, progress=False)
    values = [segment(img, threshold=t, thickness_um=1.0, progress=False).meta["volume_fraction_grey"]
              for t in ("midpoint", "isodata", otsu.threshold + 0.1 * (otsu.meta["foreground_mean"] - otsu.threshold))]
    assert np.ptp(values + [otsu.meta["volume_fraction_grey"]]) < 0.005 * phi


def test_grey_fraction_is_invariant_to_a_linear_grey_scale():
    img, _ = _stack(ROWS, snr=None)
    a = segment(img, progress=False).meta["volume_fraction_grey"]
    scaled = Volume(np.asarray(img.data, np.float32) * -0.01 + 1000.0, img.voxel_size_um, img.origin_um)
    inverted = Volume(-np.asarray(scaled.data), img.voxel_size_um, img.origin_um)  # bright solid again
    b = segment(inverted, progress=False).meta["volume_fraction_grey"]
    assert b == pytest.approx(a, rel=1e-4)


def test_chunked_and_sampled_levels_agree_with_the_whole_volume():
    img, phi = _stack(ROWS)
    whole = segment(img, progress=False).meta["volume_fraction_grey"]
    chunked = segment(img, chunks=48, progress=False).meta["volume_fraction_grey"]
    assert chunked == pytest.approx(whole, rel=1e-9)
    res = segment(img, progress=False)
    sampled = grey_levels(img.data, res.labels.data, mean_grey=float(np.mean(img.data, dtype=np.float64)),
                          sample_voxels=3 * 16 * 160 * 160)
    assert sampled["sampled_fraction"] < 0.5
    assert abs(sampled["volume_fraction"] / phi - 1) < 0.015


def test_thin_platelets_stop_reading_once_their_levels_are_measured():
    # platelets 4 voxels thick, blurred by one voxel: shell 3 holds almost nothing (well under SHELL_SHARE of
    # the surface shell), so the level comes from the thin-particle shell 2, and reading the rest of the stack
    # would not change that: the sample stops at sample_voxels and gives the whole stack's fraction
    from analysis import random_packing

    box = (0.0, 32.0, 0.0, 32.0, 0.0, 32.0)
    table = random_packing("platelet", box_um=box, volume_fraction=0.05, radius_mean_um=4.0, radius_sd_um=1.0,
                           thickness_um=1.0, orientation="isotropic", min_gap_um=1.0, seed=1)
    img = synthetic_tomogram(voxelize(table, voxel_size=0.25, box_um=box, mode="fraction"), psf_sigma_um=0.25,
                             halo=0.15, noise_sigma=0.05, bit_depth=16, seed=1)
    labels = segment(img, progress=False).labels.data
    mean = float(np.mean(img.data, dtype=np.float64))
    whole = grey_levels(img.data, labels, mean_grey=mean, sample_voxels=img.data.size)
    sampled = grey_levels(img.data, labels, mean_grey=mean, sample_voxels=2 * 16 * 128 * 128)
    assert whole["counts_in"][2] < 0.05 * whole["counts_in"][0]  # shell 3: thin particles
    assert whole["foreground_depth_voxels"] == sampled["foreground_depth_voxels"] == 2
    assert sampled["sampled_fraction"] <= 0.25
    assert abs(sampled["volume_fraction"] / whole["volume_fraction"] - 1) < 0.01


def test_grey_density_profile_matches_the_exact_profile_where_voxel_counts_do_not(monkeypatch):
    import dask.array as da

    from tomocompare import _profile_volume
    from tomocompare.profile import measure

    img, phi = _stack(ROWS)
    frac = voxelize(img.meta["particles"], voxel_size=0.1, box_um=BOX, mode="fraction")
    kw = dict(bins=16, wavelength=EDGE_UM, percolation=False, orientation=False)
    exact = measure(frac, **kw).profile["density"]
    grey = measure(img, density="grey", **kw)
    voxels = measure(img, **kw)
    rms = lambda r: float(np.sqrt(np.mean((r.profile["density"] - exact) ** 2)))  # noqa: E731
    assert grey.summary["density_source"] == "grey" and voxels.summary["density_source"] == "voxels"
    assert rms(grey) < 0.003 < rms(voxels)
    assert grey.summary["volume_fraction"] == pytest.approx(phi, rel=0.015)
    monkeypatch.setattr(_profile_volume, "LAZY_CHUNK_VOXELS", 64)  # a lazy stack is segmented in blocks: same levels
    lazy = measure(img.with_data(da.from_array(np.asarray(img.data), chunks=64)), density="grey", **kw)
    np.testing.assert_allclose(lazy.profile["density"], grey.profile["density"], rtol=1e-9)


def test_levels_that_cannot_be_measured_give_none_and_a_reason():
    labels = np.ones((10, 10, 10), np.uint16)  # all solid: no background to measure
    out = grey_levels(np.full((10, 10, 10), 5.0), labels, mean_grey=5.0)
    assert out["volume_fraction"] is None and "background level not measured" in out["warnings"][0]
    labels = np.zeros((40, 40, 40), np.uint16)
    labels[20, 20, 20] = 1  # one particle voxel: no interior
    out = grey_levels(np.zeros((40, 40, 40)), labels, mean_grey=0.0)
    assert out["volume_fraction"] is None and "solid level not measured" in out["warnings"][0]


def test_levels_within_a_mask_see_only_its_voxels():
    """With ``mask`` only the sample's voxels enter the levels: values outside it changed (here to a constant
    far above the solid) give the same levels exactly; without the mask they would be the matrix."""
    img, _ = _stack(ROWS)
    labels = segment(img, progress=False).labels.data
    data = np.asarray(img.data)
    mask = np.zeros(data.shape, bool)
    mask[:, :, :120] = True  # every particle lies in x < 12 µm or is cut by the mask's edge
    mean = float(data[mask].mean())
    a = grey_levels(data, labels, mean_grey=mean, mask=mask)
    other = data.copy()
    other[~mask] = 60000
    b = grey_levels(other, labels, mean_grey=mean, mask=mask)
    assert a["background"] is not None and a["foreground"] is not None
    assert (a["background"], a["foreground"], a["volume_fraction"]) == (b["background"], b["foreground"],
                                                                         b["volume_fraction"])
    assert a["n_background"] < grey_levels(data, labels, mean_grey=mean)["n_background"]
