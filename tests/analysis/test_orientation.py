"""Orientation statistics against analytic references."""

import numpy as np
import pytest

from analysis import (FWHM_GAUSSIAN, InputError, Volume, binned_orientation, fold_angle_deg, fwhm_deg,
                      order_parameter, percolation_threshold_estimate, random_unit_vectors, section_angle_deg,
                      structure_tensor_normals, structure_tensor_orientation, tilt_deg)


def test_tilt_and_section_angle_definitions():
    n = np.array([[1, 0, 0], [0, 1, 0], [1, 1, 0], [1, -1, 0], [0, 0, 1], [-1, 0.0, 0]])
    np.testing.assert_allclose(tilt_deg(n), [0, 90, 45, 45, 90, 0], atol=1e-12)
    np.testing.assert_allclose(section_angle_deg(n), [0, 90, 45, -45, 0, 0], atol=1e-12)
    np.testing.assert_allclose(tilt_deg(n, axis="z"), [90, 90, 90, 90, 0, 90], atol=1e-12)
    np.testing.assert_allclose(fold_angle_deg([-90, 90, 135, -135, 270]), [90, 90, -45, 45, 90])
    with pytest.raises(InputError, match="axis"):
        tilt_deg(n, axis="q")


def test_isotropic_normals(rng):
    # isotropic: <cos²θ> = 1/3 so S = 0 (sd of S is ≈ 0.9/√N, 3/√N is a safe bound), mean tilt = 1 rad
    # = 57.2958°, median arccos(1/2) = 60°
    n = random_unit_vectors(rng, 40_000)
    t = tilt_deg(n)
    assert abs(order_parameter(t)) < 3 / np.sqrt(n.shape[0])
    assert np.mean(t) == pytest.approx(np.degrees(1.0), abs=0.3)
    assert np.median(t) == pytest.approx(60.0, abs=0.4)


@pytest.mark.parametrize("sd", [4.0, 10.0, 20.0])
def test_gaussian_gives_fwhm_2355_sd(rng, sd):
    a = rng.normal(3.0, sd, 20_000)
    f, reason = fwhm_deg(a)
    assert reason is None
    assert f == pytest.approx(FWHM_GAUSSIAN * sd, abs=1.0)


def test_gaussian_across_the_fold_and_flat(rng):
    a = fold_angle_deg(rng.normal(88.0, 6.0, 20_000))  # wraps through ±90
    f, _ = fwhm_deg(a)
    assert f == pytest.approx(FWHM_GAUSSIAN * 6.0, abs=1.0)
    f, reason = fwhm_deg(rng.uniform(-90, 90, 5000))
    assert f is None and "flat" in reason
    f, reason = fwhm_deg([1.0, 2.0])
    assert f is None and "too few" in reason


def test_order_parameter_and_percolation_estimate():
    assert order_parameter(np.zeros(10)) == pytest.approx(1.0)
    assert order_parameter(np.full(10, 90.0)) == pytest.approx(-0.5)
    # section 2.3: φ_p = 2/(3S+1)·(W/L)·0.718 ; S = 0, W/L = 1/8 → 0.1795 ; S = 1 → 0.0449
    assert percolation_threshold_estimate(0.0, 1.0, 8.0) == pytest.approx(2 * 0.718 / 8)
    assert percolation_threshold_estimate(1.0, 1.0, 8.0) == pytest.approx(0.5 * 0.718 / 8)
    assert percolation_threshold_estimate(None, 1.0, 8.0) is None


def test_binned_orientation(rng):
    pos = rng.uniform(0, 10, 6000)
    ang = np.where(pos < 5, rng.normal(0, 5, pos.size), rng.normal(20, 10, pos.size))
    mean, fwhm, count = binned_orientation(pos, ang, [0, 5, 10, 11])
    assert mean[0] == pytest.approx(0, abs=0.5) and mean[1] == pytest.approx(20, abs=0.8)
    assert fwhm[0] == pytest.approx(FWHM_GAUSSIAN * 5, abs=1) and fwhm[1] == pytest.approx(FWHM_GAUSSIAN * 10, abs=1)
    assert count[2] == 0 and np.isnan(mean[2])


def _layers(shape, normal_xyz, period=6.0):
    z, y, x = np.indices(shape, dtype=float)
    n = np.asarray(normal_xyz, float) / np.linalg.norm(normal_xyz)
    return (np.sin(2 * np.pi * (x * n[0] + y * n[1] + z * n[2]) / period) + 1.0).astype(np.float32)


@pytest.mark.parametrize("normal", [(1, 0, 0), (1, 0.5, 0), (0.3, -0.8, 0.5)])
def test_structure_tensor_recovers_layer_normal(normal):
    img = _layers((28, 28, 28), normal)
    inner = np.zeros(img.shape, bool)
    inner[8:-8, 8:-8, 8:-8] = True
    v = structure_tensor_normals(img, voxel_size=1.0, sigma_window_um=2.0, sigma_gradient_um=1.0, mask=inner)
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    ang = np.degrees(np.arccos(np.clip(np.abs(v @ n), 0, 1)))
    assert ang.max() < 1.0


def test_structure_tensor_matches_skimage_eigh():
    from skimage.feature import structure_tensor

    rng = np.random.default_rng(2)
    img = (_layers((24, 24, 24), (0.4, 1, 0.2), 5.0) + 0.2 * rng.random((24, 24, 24))).astype(np.float32)
    inner = np.zeros(img.shape, bool)
    inner[6:-6, 6:-6, 6:-6] = True
    ours = structure_tensor_normals(img, voxel_size=1.0, sigma_window_um=1.5, mask=inner)
    a = structure_tensor(img.astype(np.float64), sigma=1.5, order="rc")  # (zz, zy, zx, yy, yx, xx)
    T = np.empty(img.shape + (3, 3))
    idx = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
    for c, (i, j) in zip(a, idx):
        T[..., i, j] = T[..., j, i] = c
    w, vec = np.linalg.eigh(T[inner])
    ref = vec[:, ::-1, -1]  # largest eigenvalue; (z, y, x) → (x, y, z)
    ang = np.degrees(np.arccos(np.clip(np.abs(np.sum(ours * ref, axis=1)), 0, 1)))
    assert np.percentile(ang, 99) < 1.0


def test_structure_tensor_statistics_of_a_tilted_stack():
    # platelets parallel to the wall tilted by 10° about z: section angle 10°, tilt 10°, S = (3cos²10° − 1)/2
    th = np.radians(10.0)
    img = _layers((24, 32, 48), (np.cos(th), np.sin(th), 0.0), 6.0)
    vol = Volume(img, 1.0, kind="grayscale")
    st = structure_tensor_orientation(vol, edges_um=np.linspace(0, 48, 5), sigma_window_um=2.0,
                                      sigma_gradient_um=1.0, threshold_value=1.0, chunk_z=8)
    assert st["section_mean_deg"] == pytest.approx(10.0, abs=0.5)
    assert st["tilt_mean_deg"] == pytest.approx(10.0, abs=0.5)
    assert st["order_parameter_S"] == pytest.approx((3 * np.cos(th) ** 2 - 1) / 2, abs=0.01)
    np.testing.assert_allclose(st["mean_deg"][1:3], 10.0, atol=1.0)  # includes the y borders (nearest mode)
    with pytest.raises(InputError, match="threshold"):
        structure_tensor_orientation(vol, edges_um=[0, 48])


def test_decimated_tensor_is_the_full_resolution_tensor_sampled():
    from scipy import ndimage

    from analysis._structure_tensor import _tensor_block

    img = np.random.default_rng(3).random((20, 22, 24)).astype(np.float32)
    g = [ndimage.sobel(img, axis=a, mode="nearest") for a in range(3)]
    ref = [ndimage.gaussian_filter(g[a].astype(np.float64) * g[b], 1.5, mode="nearest", truncate=4.0)
           for a, b in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))]
    full = _tensor_block(img, (0, 0, 0), (1.5, 1.5, 1.5))
    dec = _tensor_block(img, (0, 0, 0), (1.5, 1.5, 1.5), stride=2, core=slice(2, 18))
    for f, d, r in zip(full, dec, ref):
        tol = 1e-6 * np.abs(r).max()
        np.testing.assert_allclose(f, r, rtol=1e-5, atol=tol)
        np.testing.assert_allclose(d, r[2:18:2, ::2, ::2], rtol=1e-5, atol=tol)


def test_gradients_equal_scipy():
    from scipy import ndimage

    from analysis._structure_tensor import _gaussian_gradient, _sobel3

    img = np.random.default_rng(4).random((12, 14, 16)).astype(np.float32)
    for a, g in enumerate(_sobel3(img)):
        np.testing.assert_allclose(g, ndimage.sobel(img.astype(np.float64), axis=a, mode="nearest"), atol=1e-5)
    for a, g in enumerate(_gaussian_gradient(img, (1.0, 1.2, 0.8))):
        order = [0, 0, 0]
        order[a] = 1
        ref = ndimage.gaussian_filter(img.astype(np.float64), (1.0, 1.2, 0.8), order=order, mode="nearest")
        np.testing.assert_allclose(g, ref, atol=1e-5)


# ------------------------------------------------------------------ axial means (issue 16, bug 2)
@pytest.mark.parametrize("centre", [90.0, 80.0, -85.0, 0.0, 30.0])
def test_axial_mean_and_fwhm_of_populations_near_the_fold(rng, centre):
    """Normals' angles are axial: the mean is the doubled-angle circular mean. Reference: a Gaussian
    of sd s centred at c (folded into (−90, 90]) has axial mean c and FWHM 2.3548 s. An arithmetic
    mean gave 0.44° for c = 90° and 76° for c = 80°."""
    sd = 6.0
    a = fold_angle_deg(rng.normal(centre, sd, 4000))
    mean, fwhm, _ = binned_orientation(np.zeros(a.size), a, [-1.0, 1.0])
    assert abs(fold_angle_deg(mean[0] - centre)) < 0.5  # ±90° are the same orientation
    assert fwhm[0] == pytest.approx(FWHM_GAUSSIAN * sd, abs=1.0)
    f, reason = fwhm_deg(a[:60])  # few samples: the bandwidth must come from the wrapped spread
    assert reason is None and f == pytest.approx(FWHM_GAUSSIAN * sd, rel=0.35)
    from analysis import axial_mean_deg

    assert abs(fold_angle_deg(axial_mean_deg(a) - centre)) < 0.5


def test_axial_mean_edge_cases():
    from analysis import axial_mean_deg

    assert axial_mean_deg([90.0, -90.0, 89.0, -89.0]) == pytest.approx(90.0)
    assert axial_mean_deg([10.0, 190.0]) == pytest.approx(10.0)  # θ + 180° is θ
    assert np.isnan(axial_mean_deg([0.0, 90.0]))  # doubled angles cancel: no mean
    assert np.isnan(axial_mean_deg([]))
    np.testing.assert_allclose(axial_mean_deg([[80.0, 100.0], [0.0, 20.0]], [[1, 1], [1, 0]], axis=1), [90.0, 0.0])


def test_structure_tensor_mean_of_layers_near_90_degrees_is_axial():
    """Noisy layers whose section angle is 89° (normal nearly along y): per-voxel angles straddle ±90°;
    the axial mean is 89°, an arithmetic one lands near 0°."""
    th = np.radians(89.0)
    rng = np.random.default_rng(4)
    img = _layers((16, 40, 24), (np.cos(th), np.sin(th), 0.0), 6.0) + 0.3 * rng.random((16, 40, 24))
    vol = Volume(img.astype(np.float32), 1.0, kind="grayscale")
    st = structure_tensor_orientation(vol, edges_um=np.linspace(0, 24, 3), sigma_window_um=1.5,
                                      sigma_gradient_um=1.0, threshold_value=1.0)
    assert np.ptp(fold_angle_deg(st["section_angle_deg"] - 89.0)) > 2.0  # the samples do straddle the fold
    assert abs(fold_angle_deg(st["section_mean_deg"] - 89.0)) < 1.0
    assert np.all(np.abs(fold_angle_deg(st["mean_deg"] - 89.0)) < 1.5)


def test_fwhm_does_not_depend_on_where_the_fold_is(rng):
    """Turning every normal by δ about the section axis turns every axial angle by δ: the axial mean
    moves by δ and the FWHM stays (it is taken about the axial mean). Measured about the fold at ±90°
    instead, a small skewed sample's FWHM changed with δ."""
    from analysis import axial_mean_deg

    a = fold_angle_deg(np.concatenate([rng.normal(0, 4, 12), rng.normal(35, 12, 10), rng.normal(-70, 6, 4)]))
    f0, reason = fwhm_deg(a)
    assert reason is None and 40 < f0 < 90
    m0 = axial_mean_deg(a)
    for delta in (17.0, 45.0, 80.0, -60.0):  # measured about the fold: 62.6°, 62.6°, none, none, 75.5°
        turned = fold_angle_deg(a + delta)
        f, _ = fwhm_deg(turned)
        assert f == pytest.approx(f0, abs=0.3), delta  # histogram bins of 0.1°
        assert fold_angle_deg(axial_mean_deg(turned) - m0 - delta) == pytest.approx(0.0, abs=1e-9)


def test_structure_tensor_in_y_strips_gives_the_slab_result():
    # a block cap below one halo-padded slab: the slabs go in y-strips with the same halo; the weights and
    # histograms are those of whole slabs (the tensor at each sample is the same, sums differ at round-off)
    th = np.radians(10.0)
    img = _layers((24, 40, 48), (np.cos(th), np.sin(th), 0.0), 6.0)
    img += 0.2 * np.random.default_rng(1).random(img.shape)
    vol = Volume(img, 1.0, kind="grayscale")
    kw = dict(edges_um=np.linspace(0, 48, 5), sigma_window_um=2.0, sigma_gradient_um=1.0, threshold_value=1.0,
              chunk_z=8)
    whole = structure_tensor_orientation(vol, **kw)
    strips = structure_tensor_orientation(vol, max_block_voxels=30 * 16 * 48, **kw)
    np.testing.assert_allclose(strips["weight"], whole["weight"], rtol=1e-12)
    np.testing.assert_allclose(strips["hist"], whole["hist"], rtol=1e-12, atol=1e-12)
    for key in ("order_parameter_S", "tilt_mean_deg", "section_mean_deg", "section_fwhm_deg"):
        assert strips[key] == pytest.approx(whole[key], rel=1e-12), key
