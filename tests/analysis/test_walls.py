"""Walls at any orientation: normal parsing and frame, exact tilted slabs, detection, several walls."""

import numpy as np
import pytest

import analysis as an
from analysis import InputError, Volume


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def test_parse_wall_normal():
    assert an.parse_wall_normal("y")[0] == "axis"
    assert an.parse_wall_normal(" AUTO ")[0] == "auto"
    mode, n, _ = an.parse_wall_normal("-1,-1,0")  # sign canonical: largest component positive
    assert mode == "vector" and np.allclose(n, _unit([1, 1, 0]))
    for bad in ("w", "1,2", "0,0,0", "a,b,c", [1, 2]):
        with pytest.raises(InputError, match="axis|normal"):
            an.parse_wall_normal(bad)


def test_frame_named_axes_and_vectors():
    # named axes keep the legacy cross-sections; a vector uses u = z × w (x–y section for w in the plane)
    assert np.allclose(an.wall_frame(None, "y")[1], [0, 0, 1])
    w, u = an.wall_frame([1, 0, 0])
    assert np.allclose(u, [0, 1, 0])
    w, u = an.wall_frame([0, 0, 1])
    assert np.allclose(u, [1, 0, 0])
    w, u = an.wall_frame(_unit([1, 1, 0]))
    assert abs(u @ w) < 1e-12 and abs(u[2]) < 1e-12
    # tilt and section angle of a normal rotated by 20° in the x–y plane from w
    a = np.radians(30 + 20)
    tilt, sec = an.frame_angles([[np.cos(a), np.sin(a), 0]], *an.wall_frame([np.cos(np.radians(30)),
                                                                            np.sin(np.radians(30)), 0]))
    assert tilt[0] == pytest.approx(20) and sec[0] == pytest.approx(20)


def test_projected_profile_is_exact():
    rng = np.random.default_rng(0)
    data = rng.random((12, 14, 16)).astype(np.float32)
    vol = Volume(data, (0.5, 0.6, 0.7), (1.0, 2.0, 3.0), "fraction")
    # along x: the layer-overlap rebinning (reference: analysis.rebin_profile of the voxel layers)
    layers = an.volume_layer_profile(vol, axis="x")
    edges = np.linspace(3, 3 + 16 * 0.7, 37)
    solid, sample = an.projected_profile(vol, [1, 0, 0], edges)
    ref = an.rebin_profile(layers, 3 + np.arange(17) * 0.7, edges)
    assert np.allclose(solid / sample, ref, atol=1e-12)
    # oblique: every slab's sample volume is the exact box ∩ slab volume; the totals are the voxel sums
    w = _unit([0.3, 0.5, 0.8])
    box = vol.box_um()
    corners = np.array([[x, y, z] for x in box[0:2] for y in box[2:4] for z in box[4:6]]) @ w
    edges = np.linspace(corners.min() - 0.5, corners.max() + 0.5, 123)
    solid, sample = an.projected_profile(vol, w, edges)
    assert np.allclose(sample, an.box_slab_volumes(box, w, edges), atol=1e-9)
    assert solid.sum() == pytest.approx(float(data.astype(float).sum()) * vol.voxel_volume_um3, rel=1e-9)
    # a mask removes its voxels from both
    mask = np.zeros(data.shape, bool)
    mask[:, :7] = True
    s2, v2 = an.projected_profile(vol, w, edges, mask=mask)
    assert v2.sum() == pytest.approx(mask.sum() * vol.voxel_volume_um3)


def test_tilted_table_slab_volumes_sum_to_particle_volumes():
    t = an.random_packing("platelet", box_um=(0, 30, 0, 30, 0, 30), n=15, seed=2, radius_mean_um=3)
    w = _unit([1, 2, 2])
    _, _, v = an.slab_volumes(t, np.linspace(-30, 90, 301), axis=w)
    assert v.sum() == pytest.approx(t.volumes_um3.sum(), rel=1e-6)
    # a vector along x gives exactly the named-axis result
    e = np.linspace(-5, 35, 81)
    assert np.array_equal(an.slab_volumes(t, e, axis=[1, 0, 0])[2], an.slab_volumes(t, e, axis="x")[2])


@pytest.mark.parametrize("normal", [[1, 0, 0], [np.cos(0.5), np.sin(0.5), 0], _unit([0.7, 0.2, 0.6])])
def test_detect_wall_normal_of_sinusoidal_lamellae(normal):
    n = _unit(normal)
    vs = 0.5
    z, y, x = np.meshgrid(*(np.arange(64) * vs + vs / 2,) * 3, indexing="ij")
    s = x * n[0] + y * n[1] + z * n[2]
    amount = (np.cos(2 * np.pi * s / 7.0) > 0.3).astype(np.float32)  # period 7 µm
    det = an.detect_wall_normal(amount, voxel_size=vs)
    assert an.axial_angle_deg(det["normal"], n) < 0.5
    assert det["wavelength_um"] == pytest.approx(7.0, rel=0.01)
    assert det["uncertainty_deg"] is not None and det["uncertainty_deg"] < 1.0


def test_find_walls_and_spacing():
    e = np.linspace(0, 50, 501)
    c = 0.5 * (e[:-1] + e[1:])
    v = ((c % 10) < 4).astype(float) * 0.4  # walls [0, 4), [10, 14), ... period 10
    walls = an.find_walls(v, e)
    assert len(walls) == 5
    assert not walls[0]["complete"] and all(w["complete"] for w in walls[1:])  # the first one starts at the end
    assert [w["thickness_um"] for w in walls[1:]] == pytest.approx([4.0] * 4, abs=0.11)
    mean, sd = an.wall_spacing([w["centre_um"] for w in walls[1:]], 10.0)
    assert mean == pytest.approx(10.0, abs=1e-6) and sd == pytest.approx(0.0, abs=1e-6)
    # a missed wall does not double the period
    assert an.wall_spacing([2, 12, 32], 10.0)[0] == pytest.approx(10.0)


def test_pooled_wall_profile_is_the_sample_weighted_mean_of_the_walls():
    """Two walls of period 10 µm: a whole one (sample 1 µm³ per µm, solid 0.3 in its middle half) and a sliver
    cut by the sample's outline (sample 0.05 per µm, solid 0.9 there). Analytic: per reduced bin of the middle
    half the pooled density is (0.3·1 + 0.9·0.05)/(1 + 0.05) = 0.32857…; the unweighted mean of the two walls
    is 0.6, the sliver's weight being that of a whole wall."""
    e = np.linspace(0.0, 20.0, 2001)
    c = 0.5 * (e[:-1] + e[1:])
    width = np.diff(e)
    core = (np.abs((c % 10.0) - 5.0) < 2.5)
    sample = np.where(c < 10.0, 1.0, 0.05) * width
    solid = np.where(core, np.where(c < 10.0, 0.3, 0.9), 0.0) * sample
    xi, per_wall = an.reduced_wall_profiles(solid, sample, e, [5.0, 15.0], 10.0, 20)
    xi2, pooled = an.pooled_wall_profile(solid, sample, e, [5.0, 15.0], 10.0, 20)
    assert np.array_equal(xi, xi2)
    mid = np.abs(0.5 * (xi[:-1] + xi[1:])) < 0.2
    assert per_wall[:, mid] == pytest.approx(np.array([[0.3], [0.9]]) * np.ones((2, int(mid.sum()))))
    assert pooled[mid] == pytest.approx((0.3 * 1 + 0.9 * 0.05) / 1.05)
    assert np.nanmean(per_wall, axis=0)[mid] == pytest.approx(0.6)  # what an unweighted mean gives
    # the ratio of sums is the sample-weighted mean of the per-wall densities, in every bin
    v = np.stack([np.diff(np.interp(cen + xi * 10.0, e, np.concatenate([[0], np.cumsum(sample)]))) for cen in (5, 15)])
    assert pooled == pytest.approx((per_wall * v).sum(axis=0) / v.sum(axis=0))
    # one wall: the pooled profile is that wall's; no sample in a bin: NaN
    assert an.pooled_wall_profile(solid, sample, e, [5.0], 10.0, 20)[1] == pytest.approx(per_wall[0])
    assert np.isnan(an.pooled_wall_profile(solid, sample, e, [25.0], 10.0, 20)[1]).all()


def test_lamellar_packing():
    n = _unit([1, 1, 0.3])
    t = an.lamellar_packing(box_um=(0, 30, 0, 30, 0, 20), normal=n, wavelength_um=8, wall_thickness_um=3, seed=4)
    assert len(t) > 50 and not an.overlaps(t).any()
    s = t.centers_um @ an.wall_frame(n)[0]
    dist = np.min(np.abs(s[:, None] - np.asarray(t.meta["wall_centres_um"])[None]), axis=1)
    assert dist.max() <= 1.0 + 1e-9  # centres within (T − t)/2 of a wall centre
    tilt, _ = an.frame_angles(t.normals, n, an.wall_frame(n)[1])
    assert np.median(tilt) < 12
