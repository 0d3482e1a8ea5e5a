"""Measurement edge cases: empty, all-solid, single-voxel and single-particle inputs, λ at the box
size, orientation histograms of one sample and of a flat distribution, connectivity on a single
voxel and on a checkerboard.

Every case must give a documented result or an InputError, never a crash, never NaN in the summary
(``json.dumps(summary, allow_nan=False)`` must work). The expected numbers are analytic: fractions
of voxel counts, πR²t over the box volume, the 6/18/26-neighbourhood definitions.
"""

import json
import math

import numpy as np
import pytest

import analysis as an
from analysis import InputError, ParticleTable, Volume
from tomocompare.profile import measure

N = 8  # cube edge of the test volumes, voxels


def json_clean(summary):
    text = json.dumps(summary, allow_nan=False)  # raises on NaN / inf
    assert "NaN" not in text and "Infinity" not in text
    return json.loads(text)


def vol(data, kind):
    return Volume(data, 1.0, kind=kind)


def dtype_of(kind):
    return np.float32 if kind == "fraction" else (np.uint16 if kind == "labels" else np.uint8)


KINDS = ["binary", "fraction", "labels", "grayscale"]


@pytest.mark.parametrize("kind", KINDS)
def test_empty_volume(kind):
    r = measure(vol(np.zeros((N, N, N), dtype_of(kind)), kind), bins=4)
    s = json_clean(r.summary)
    assert s["volume_fraction"] == 0.0 and s["max_density"] == 0.0
    assert s["n_clusters"] == 0 and s["largest_cluster_fraction"] is None
    assert s["spans"] == {"x": False, "y": False, "z": False}
    assert s["wall_thickness_um"] is None and s["structure"] is None
    assert s["orientation_fwhm_deg"] is None and s["order_parameter_S"] is None
    assert s["wavelength_um"] == N  # documented fallback: the box extent, with a warning
    assert any("no period" in w for w in s["warnings"]) and any("empty" in w for w in s["warnings"])
    np.testing.assert_array_equal(r.profile["density"], 0.0)


@pytest.mark.parametrize("kind", ["binary", "fraction", "labels"])
def test_all_solid_volume(kind):
    r = measure(vol(np.ones((N, N, N), dtype_of(kind)), kind), bins=4, orientation=False)
    s = json_clean(r.summary)
    assert s["volume_fraction"] == 1.0 and s["max_density"] == 1.0
    np.testing.assert_array_equal(r.profile["density"], 1.0)
    assert s["n_clusters"] == 1 and s["largest_cluster_fraction"] == 1.0
    assert s["spans"] == {"x": True, "y": True, "z": True}
    assert s["wall_thickness_um"] == pytest.approx(N)  # the wall fills the box
    assert any("all-solid" in w for w in s["warnings"])


def test_all_solid_volume_has_no_orientation():
    r = measure(vol(np.ones((N, N, N), np.uint8), "binary"), bins=4, percolation=False)
    s = json_clean(r.summary)
    assert s["orientation_fwhm_deg"] is None and s["order_parameter_S"] is None and s["tilt_mean_deg"] is None


def test_constant_grayscale_stack():
    """A constant grey stack: Otsu has nothing to separate; documented: nothing above the threshold
    (empty). With an explicit threshold below the grey value it is all solid."""
    data = np.full((N, N, N), 200, np.uint8)
    s = json_clean(measure(vol(data, "grayscale"), bins=4, orientation=False).summary)
    assert s["volume_fraction"] == 0.0 and any("empty" in w for w in s["warnings"])
    s = json_clean(measure(vol(data, "grayscale"), bins=4, threshold=100, orientation=False).summary)
    assert s["volume_fraction"] == 1.0 and s["n_clusters"] == 1


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("connectivity", [6, 18, 26])
def test_single_voxel_solid(kind, connectivity):
    data = np.zeros((N, N, N), dtype_of(kind))
    data[3, 4, 5] = 200 if kind == "grayscale" else 1
    r = measure(vol(data, kind), bins=4, connectivity=connectivity)
    s = json_clean(r.summary)
    assert s["volume_fraction"] == pytest.approx(1 / N**3, rel=1e-12)
    # bins of 2 voxel layers along x: the voxel's bin holds 1 of 2·N² voxels
    expected = np.zeros(4)
    expected[5 // 2] = 1 / (2 * N * N)
    np.testing.assert_allclose(r.profile["density"], expected, rtol=1e-12, atol=1e-15)
    assert s["max_density"] == pytest.approx(1 / (2 * N * N))
    assert s["n_clusters"] == 1 and s["largest_cluster_fraction"] == 1.0
    assert s["spans"] == {"x": False, "y": False, "z": False}
    assert s["orientation_fwhm_deg"] is None  # one voxel: no orientation distribution
    if kind == "labels":
        assert s["n_particles"] == 1
        assert np.nansum(r.profile["n_particles"]) == 1 and r.profile["n_particles"][2] == 1


def test_one_voxel_volume():
    s = json_clean(measure(vol(np.ones((1, 1, 1), np.uint8), "binary"), bins=1).summary)
    assert s["volume_fraction"] == 1.0 and s["n_clusters"] == 1
    assert s["spans"] == {"x": True, "y": True, "z": True}


def single_platelet(normal=(1.0, 0.0, 0.0), center=(5.0, 5.0, 5.0), R=2.0, t=1.0):
    return ParticleTable({"id": [1], "shape": ["platelet"], "x": [center[0]], "y": [center[1]], "z": [center[2]],
                          "radius": [R], "thickness": [t], "nx": [normal[0]], "ny": [normal[1]], "nz": [normal[2]]})


def test_single_particle_table_in_a_box():
    n = np.array([0.6, 0.48, 0.64])  # unit
    tab = single_platelet(normal=n)
    r = measure(tab, bins=10, box_um=(0, 10, 0, 10, 0, 10))
    s = json_clean(r.summary)
    assert s["n_particles"] == 1
    assert s["volume_fraction"] == pytest.approx(np.pi * 4.0 * 1.0 / 1000.0, rel=1e-6)  # πR²t / box, exact slabs
    assert np.nansum(r.profile["n_particles"]) == 1
    assert s["n_clusters"] == 1 and s["largest_cluster_fraction"] == 1.0
    assert s["spans"] == {"x": False, "y": False, "z": False}
    # one normal: tilt, section angle and S are those of the normal; no FWHM with one sample
    assert s["tilt_mean_deg"] == pytest.approx(math.degrees(math.acos(0.6)))
    assert s["orientation_mean_deg"] == pytest.approx(math.degrees(math.atan(0.48 / 0.6)))
    assert s["order_parameter_S"] == pytest.approx((3 * 0.36 - 1) / 2)
    assert s["orientation_fwhm_deg"] is None and any("too few" in w for w in s["warnings"])


@pytest.mark.parametrize("normal", [(0.0, 0.0, 1.0), (0.6, 0.48, 0.64)])
def test_one_wall_centred_in_the_box_has_no_period(normal):
    s = json_clean(measure(single_platelet(normal=normal), bins=10, box_um=(0, 10, 0, 10, 0, 10),
                           percolation=False).summary)
    assert s["wavelength_um"] == 10.0  # documented: one wall, no period → the box extent
    assert any("no period" in w for w in s["warnings"])


def test_single_sphere_table_has_no_orientation():
    tab = ParticleTable({"id": [7], "shape": ["sphere"], "x": [5.0], "y": [5.0], "z": [5.0], "radius": [2.0],
                         "nx": [0.0], "ny": [0.0], "nz": [1.0]})
    s = json_clean(measure(tab, bins=10, box_um=(0, 10, 0, 10, 0, 10)).summary)
    assert s["volume_fraction"] == pytest.approx(4 / 3 * np.pi * 8 / 1000, rel=1e-9)
    assert s["orientation_mean_deg"] is None and s["order_parameter_S"] is None
    assert any("no platelets" in w for w in s["warnings"])


def test_single_particle_table_without_box_falls_back_to_the_extent():
    r = measure(single_platelet(), bins=10)
    s = json_clean(r.summary)
    assert s["wavelength_um"] == pytest.approx(1.0)  # the bounds along x: the thickness
    assert any("no period" in w for w in s["warnings"])


def test_empty_table_needs_a_box_and_then_is_empty():
    cols = {k: np.zeros(0) for k in ("id", "x", "y", "z", "radius", "thickness", "nx", "ny", "nz")}
    empty = ParticleTable(cols | {"shape": np.array([], dtype=str)})
    with pytest.raises(InputError, match="box"):
        measure(empty)
    r = measure(empty, bins=5, box_um=(0, 10, 0, 10, 0, 10))
    s = json_clean(r.summary)
    assert s["n_particles"] == 0 and s["volume_fraction"] == 0.0 and s["max_density"] == 0.0
    assert s["n_clusters"] == 0 and s["largest_cluster_fraction"] is None
    np.testing.assert_array_equal(r.profile["density"], 0.0)


@pytest.mark.parametrize("factor,warns", [(1 - 1e-12, False), (1.0, False), (1 + 1e-12, False), (1 + 1e-6, True),
                                          (1.5, True)])
def test_wavelength_near_the_box_size(factor, warns):
    """λ given near the box extent L = 10 µm: reduced positions are (centre − wall centre)/λ, so
    their span is (L − bin width)/λ exactly; a warning only when λ exceeds L (beyond rounding)."""
    tab = single_platelet(normal=(1.0, 0.0, 0.0))
    lam = 10.0 * factor
    r = measure(tab, bins=10, box_um=(0, 10, 0, 10, 0, 10), wavelength=lam)
    s = json_clean(r.summary)
    xi = r.profile["reduced_position"]
    assert np.isfinite(xi).all()
    assert np.ptp(xi) == pytest.approx(9.0 / lam, rel=1e-12)
    assert s["wavelength_um"] == lam
    assert any("larger than the box" in w for w in s["warnings"]) == warns


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), "short"])
def test_bad_wavelength_is_an_input_error(bad):
    with pytest.raises(InputError, match="wavelength"):
        measure(single_platelet(), bins=10, box_um=(0, 10, 0, 10, 0, 10), wavelength=bad)


def test_orientation_histogram_with_one_sample():
    assert an.fwhm_deg([12.5]) == (None, "too few angles (1 < 5) for a FWHM")
    assert an.fwhm_deg([])[0] is None
    # a single count smoothed by the kernel is the kernel itself: after the quadrature correction the
    # width is 0 up to the linear interpolation of the half-maximum crossings on 0.1° bins, which the
    # square root amplifies to √(2·FWHM_kernel·δ) with δ ≲ 0.01° → ≤ 0.31°; allow 0.5°
    counts = np.zeros(1800)
    counts[1000] = 1.0
    fwhm, reason, peak = an.fwhm_from_histogram(counts, step_deg=0.1, bandwidth_deg=2.0)
    assert reason is None and 0.0 <= fwhm < 0.5
    assert peak == pytest.approx(-90 + 100.05, abs=0.1)
    mean, fw, count = an.binned_orientation([0.5], [10.0], [0.0, 1.0, 2.0])
    assert mean[0] == 10.0 and np.isnan(mean[1]) and np.isnan(fw).all() and list(count) == [1, 0]
    assert an.order_parameter([0.0]) == 1.0 and an.order_parameter([90.0]) == pytest.approx(-0.5)
    assert an.order_parameter([]) is None


def test_flat_orientation_distribution_has_no_fwhm():
    angles = np.linspace(-89.95, 89.95, 1800)  # uniform on the axial circle
    fwhm, reason = an.fwhm_deg(angles)
    assert fwhm is None and "flat" in reason
    fwhm, reason, peak = an.fwhm_from_histogram(np.ones(1800))
    assert fwhm is None and "flat" in reason and peak is None
    # a table of platelets with uniformly spread section angles: the summary says None and why
    phi = np.radians(angles[::9])
    n = len(phi)
    tab = ParticleTable({"id": np.arange(n), "shape": "platelet", "x": np.linspace(1, 99, n), "y": np.full(n, 50.0),
                         "z": np.full(n, 50.0), "radius": np.full(n, 0.4), "thickness": np.full(n, 0.2),
                         "nx": np.cos(phi), "ny": np.sin(phi), "nz": np.zeros(n)})
    s = json_clean(measure(tab, bins=5, box_um=(0, 100, 0, 100, 0, 100), percolation=False).summary)
    assert s["orientation_fwhm_deg"] is None and any("flat" in w for w in s["warnings"])


def test_tip_slab_volume_matches_adaptive_quadrature():
    from scipy.integrate import quad

    from analysis._density import _cylinder_area

    n = np.array([1.0, -0.0245, -0.1])
    n /= np.linalg.norm(n)
    R, t, cy = 1.0, 0.33, 1.55
    tab = single_platelet(normal=n, center=(0.0, cy, 0.0), R=R, t=t)
    edges = np.linspace(-3.0, 3.0, 13)
    _, bins, vol = an.slab_volumes(tab, edges, axis="y")
    ct = abs(n[1])
    area = lambda s: float(_cylinder_area(np.array([s - cy]), R, t / 2, np.array([ct]),  # noqa: E731
                                          np.array([np.sqrt(1 - ct * ct)]))[0])
    ref = np.array([quad(area, edges[b], edges[b + 1], limit=200, epsabs=1e-15, epsrel=1e-12)[0] for b in bins])
    assert abs(vol.sum() / (np.pi * R**2 * t) - 1) < 1e-5  # the total is fine
    np.testing.assert_allclose(vol, ref, rtol=1e-5)


def checkerboard(n):
    return (np.indices((n, n, n)).sum(axis=0) % 2 == 0).astype(np.uint8)


@pytest.mark.parametrize("connectivity", [6, 18, 26])
def test_connectivity_on_a_single_voxel_and_small_motifs(connectivity):
    one = np.zeros((3, 3, 3), np.uint8)
    one[1, 1, 1] = 1
    r = an.volume_networks(one, connectivity=connectivity)
    assert r["n_clusters"] == 1 and r["largest_cluster_fraction"] == 1.0
    assert r["spans"] == {"x": False, "y": False, "z": False}
    # two voxels sharing a corner only / an edge only / a face: connected under 26 / 18+ / 6+
    for offset, joined_from in (((1, 1, 1), 26), ((0, 1, 1), 18), ((0, 0, 1), 6)):
        m = np.zeros((3, 3, 3), np.uint8)
        m[0, 0, 0] = m[offset] = 1
        expected = 1 if connectivity >= joined_from else 2
        assert an.volume_networks(m, connectivity=connectivity)["n_clusters"] == expected


@pytest.mark.parametrize("connectivity", [6, 18, 26])
def test_connectivity_on_a_checkerboard(connectivity):
    """Solid voxels of a 3-D checkerboard share no face, but every one shares edges with others:
    6-connectivity gives one cluster per solid voxel, 18 and 26 one cluster spanning every axis."""
    n = 6
    cb = checkerboard(n)
    n_solid = int(cb.sum())
    assert n_solid == n**3 // 2
    r = an.volume_networks(cb, connectivity=connectivity)
    if connectivity == 6:
        assert r["n_clusters"] == n_solid and r["largest_cluster_fraction"] == pytest.approx(1 / n_solid)
        assert r["spans"] == {"x": False, "y": False, "z": False}
    else:
        assert r["n_clusters"] == 1 and r["largest_cluster_fraction"] == 1.0
        assert r["spans"] == {"x": True, "y": True, "z": True}
    s = json_clean(measure(vol(cb, "binary"), bins=3, connectivity=connectivity, orientation=False).summary)
    assert s["n_clusters"] == r["n_clusters"] and s["volume_fraction"] == 0.5


@pytest.mark.parametrize("bad", [4, 8, 0, "26"])
def test_bad_connectivity_is_an_input_error(bad):
    with pytest.raises(InputError, match="connectivity"):
        measure(vol(checkerboard(4), "binary"), bins=2, connectivity=bad)
