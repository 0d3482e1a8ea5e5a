"""Exact slab volumes and density profiles (references: analytic solid geometry)."""

import importlib.util

import numpy as np
import pytest

from analysis import (InputError, ParticleTable, Volume, random_quaternions, rebin_profile, slab_volumes,
                      table_density_profile, volume_layer_profile, wall_limits, estimate_wavelength)


def _one(shape, r, t=None, n=(1, 0, 0), q=None, c=(0.0, 0.0, 0.0)):
    cols = dict(shape=[shape], x=[c[0]], y=[c[1]], z=[c[2]], radius=[r], thickness=[t if t else 2 * r],
                nx=[n[0]], ny=[n[1]], nz=[n[2]])
    if q is not None:
        cols.update(qw=[q[0]], qx=[q[1]], qy=[q[2]], qz=[q[3]])
    return ParticleTable(cols)


def _slabs(table, edges):
    rows, bins, vol = slab_volumes(table, edges)
    return np.bincount(bins, weights=vol, minlength=len(edges) - 1)


def test_sphere_caps_are_exact():
    r = 2.0
    v = _slabs(_one("sphere", r), [-3, -1, 0, 0.5, 3])
    cap = lambda d: np.pi * d * d * (3 * r - d) / 3  # noqa: E731  (spherical cap of height d)
    np.testing.assert_allclose(v, [cap(1), cap(2) - cap(1), cap(2.5) - cap(2), 4 / 3 * np.pi * r**3 - cap(2.5)],
                               rtol=1e-12)


def test_platelet_flat_and_edge_on_are_analytic():
    r, t = 4.0, 1.0
    flat = _slabs(_one("platelet", r, t, n=(1, 0, 0)), [-1, -0.25, 0.5, 1])
    np.testing.assert_allclose(flat, np.pi * r * r * np.array([0.25, 0.75, 0.0]), atol=1e-9)
    # edge-on: normal ⟂ x, the slab cuts the disk between two chords: t × circle-segment area
    edge = _slabs(_one("platelet", r, t, n=(0, 0, 1)), [-4, 1, 2.5, 4])
    seg = lambda a: r * r * np.arccos(a / r) - a * np.sqrt(r * r - a * a)  # noqa: E731 area beyond chord at a
    ref = t * np.array([np.pi * r * r - seg(1.0), seg(1.0) - seg(2.5), seg(2.5)])
    np.testing.assert_allclose(edge, ref, rtol=1e-6)  # quadrature, documented < 1e-5


def test_tilted_platelets_and_rotated_cubes_conserve_volume_and_match_monte_carlo(rng):
    q = random_quaternions(rng, 40)
    for shape, r, t in (("platelet", 4.0, 1.0), ("cube", 1.5, 3.0)):
        edges = np.linspace(-6, 6, 17)
        for k in range(40):
            table = _one(shape, r, t, q=q[k])
            v = _slabs(table, edges)
            assert v.sum() == pytest.approx(table.volumes_um3[0], rel=1e-5)
        # one orientation against quasi-random Monte Carlo in the body frame
        table = _one(shape, r, t, q=q[0])
        R = table.rotation_matrices[0]
        m = 400_000
        u = rng.random((m, 3))
        if shape == "platelet":
            rho, phi = r * np.sqrt(u[:, 0]), 2 * np.pi * u[:, 1]
            body = np.stack([rho * np.cos(phi), rho * np.sin(phi), (u[:, 2] - 0.5) * t], axis=1)
        else:
            body = (u - 0.5) * 2 * r
        x = body @ R.T
        mc = np.histogram(x[:, 0], edges)[0] / m * table.volumes_um3[0]
        np.testing.assert_allclose(_slabs(table, edges), mc, atol=4 * np.sqrt(table.volumes_um3[0] ** 2 / m))


def test_axis_aligned_cube_lattice_slab_gives_its_fraction_and_thickness():
    # cubes of edge 2 touching along x fill x ∈ [30, 70]; spacing 4 in y and z → fraction (2/4)² = 0.25
    xs = np.arange(31, 70, 2.0)
    ys = np.arange(2, 100, 4.0)
    X, Y, Z = np.meshgrid(xs, ys, ys, indexing="ij")
    n = X.size
    t = ParticleTable(dict(shape="cube", x=X.ravel(), y=Y.ravel(), z=Z.ravel(), radius=np.ones(n),
                           nx=np.ones(n), ny=np.zeros(n), nz=np.zeros(n)))
    edges = np.linspace(0, 100, 41)
    d = table_density_profile(t, edges, cross_section_um2=100.0 * 100.0)
    centres = 0.5 * (edges[1:] + edges[:-1])
    np.testing.assert_allclose(d, np.where((centres > 30) & (centres < 70), 0.25, 0.0), atol=1e-12)
    fine = np.linspace(0, 100, 401)
    w = wall_limits(table_density_profile(t, fine, cross_section_um2=1e4), fine, smooth_um=2.5)
    assert w["lo_um"] == pytest.approx(30.0, abs=0.1) and w["hi_um"] == pytest.approx(70.0, abs=0.1)
    assert w["thickness_um"] == pytest.approx(40.0, abs=0.2)


def test_binary_slab_volume_profile_and_thickness(rng):
    data = np.zeros((20, 30, 100), np.uint8)
    block = rng.random((20, 30, 37)) < 0.4  # slab x ∈ [33, 70) voxels of 1 µm, fraction 0.4
    data[:, :, 33:70] = block
    vol = Volume(data, 1.0, kind="binary")
    layers = volume_layer_profile(vol, axis="x")
    le = np.arange(101.0)
    w = wall_limits(layers, le, smooth_um=2.5)
    assert w["thickness_um"] == pytest.approx(37.0, abs=1.0)
    d = rebin_profile(layers, le, np.linspace(0, 100, 11))
    assert d[4] == pytest.approx(block[:, :, 7:17].mean(), abs=1e-12)
    assert d[0] == 0 and d[9] == 0
    assert volume_layer_profile(vol, axis="y").mean() == pytest.approx(data.mean())
    assert volume_layer_profile(vol, axis="z", chunk_z=3).mean() == pytest.approx(data.mean())


def test_rebin_preserves_integral_and_values(rng):
    v = rng.random(50)
    le = np.linspace(0, 50, 51)
    e = np.array([0, 7.3, 20.1, 50])
    r = rebin_profile(v, le, e)
    assert np.sum(r * np.diff(e)) == pytest.approx(v.sum())


def test_wavelength_of_a_periodic_profile_and_fallback():
    e = np.linspace(0, 300, 1201)
    c = 0.5 * (e[1:] + e[:-1])
    lam, warn = estimate_wavelength(0.3 * (np.cos(2 * np.pi * c / 60.0) > 0.3), e)
    assert warn is None and lam == pytest.approx(60.0, abs=0.5)
    lam, warn = estimate_wavelength(np.where(np.abs(c - 150) < 30, 0.4, 0.0), e)
    assert lam == 300 and "box extent" in warn


def test_bad_axis_and_edges():
    t = _one("sphere", 1.0)
    with pytest.raises(InputError, match="axis"):
        slab_volumes(t, [0, 1], axis="w")
    with pytest.raises(InputError, match="increasing"):
        slab_volumes(t, [1, 0])


@pytest.mark.skipif(importlib.util.find_spec("tomocompare.voxelize") is None,
                    reason="tomocompare.voxelize (issue: voxelize) not built yet")
def test_table_and_its_voxelized_fraction_volume_agree():
    from analysis import random_packing
    from tomocompare.profile import measure
    from tomocompare.voxelize import voxelize

    box = (0.0, 60.0, 0.0, 40.0, 0.0, 40.0)
    t = random_packing("platelet", box_um=box, n=150, orientation="aligned", spread_deg=20, seed=3)
    vol = voxelize(t, voxel_size=0.25, box_um=box, mode="fraction")
    a = measure(t, bins=24, wavelength=60.0, percolation=False, orientation=False)
    b = measure(vol, bins=24, wavelength=60.0, percolation=False, orientation=False)
    np.testing.assert_allclose(a.profile["density"], b.profile["density"], atol=0.01)
    assert a.summary["volume_fraction"] == pytest.approx(b.summary["volume_fraction"], rel=0.005)
