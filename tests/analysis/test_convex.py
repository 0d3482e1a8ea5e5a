"""Exact overlap tests against geometry with known answers (distances from analytic geometry)."""

import numpy as np
import pytest

from analysis import ParticleTable, overlaps, pair_overlaps, random_quaternions


def _table(rows):
    cols = {k: [r[k] for r in rows] for k in rows[0]}
    return ParticleTable(cols)


def _platelet(x, y, z, n=(0, 0, 1), r=4.0, t=1.0):
    return dict(shape="platelet", x=x, y=y, z=z, radius=r, thickness=t, nx=n[0], ny=n[1], nz=n[2])


def _overlap(a, b, gap=0.0):
    return bool(pair_overlaps(_table([a, b]), [[0, 1]], gap_um=gap)[0])


@pytest.mark.parametrize("eps", [1e-3, 1e-6])
def test_spheres_touch_at_sum_of_radii(eps):
    a = dict(shape="sphere", x=0, y=0, z=0, radius=1.0, thickness=2.0, nx=0, ny=0, nz=1)
    b_far = dict(a, x=2.5 + eps, radius=1.5, thickness=3.0)
    b_near = dict(a, x=2.5 - eps, radius=1.5, thickness=3.0)
    assert not _overlap(a, b_far)
    assert _overlap(a, b_near)


@pytest.mark.parametrize("eps", [1e-2, 1e-5])
def test_stacked_coaxial_disks_overlap_below_one_thickness(eps):
    # two disks of thickness 1 stacked along their common axis: faces meet at separation 1
    a = _platelet(0, 0, 0)
    assert _overlap(a, _platelet(0, 0, 1 - eps))
    assert not _overlap(a, _platelet(0, 0, 1 + eps))
    # with a gap g they count as touching up to separation 1 + g
    assert _overlap(a, _platelet(0, 0, 1 + eps), gap=2 * eps)


def test_coplanar_disks_touch_at_sum_of_radii():
    a, r2 = _platelet(0, 0, 0, r=4.0), 3.0
    assert _overlap(a, _platelet(7 - 1e-4, 0, 0, r=r2))
    assert not _overlap(a, _platelet(7 + 1e-4, 0, 0, r=r2))


def test_edge_on_disk_against_face():
    # B stands on edge (normal along x), its rim reaches z = centre − 4; A's top face is at z = 0.5
    a = _platelet(0, 0, 0)
    assert not _overlap(a, _platelet(0, 0, 4.5 + 1e-4, n=(1, 0, 0)))
    assert _overlap(a, _platelet(0, 0, 4.5 - 1e-4, n=(1, 0, 0)))


def test_rotated_cube_extent():
    # a cube of half-edge 1 rotated 45° about z reaches x = √2; an axis-aligned one at x = 1
    q45 = [np.cos(np.pi / 8), 0, 0, np.sin(np.pi / 8)]
    cube = dict(shape="cube", x=0, y=0, z=0, radius=1.0, thickness=2.0, nx=0, ny=0, nz=1,
                qw=1, qx=0, qy=0, qz=0)
    rot = dict(cube, qw=q45[0], qz=q45[3])
    other = dict(cube, x=0.0)
    for d, expect in [(1 + np.sqrt(2) - 1e-4, True), (1 + np.sqrt(2) + 1e-4, False)]:
        assert _overlap(rot, dict(other, x=d)) is expect
    for d, expect in [(2 - 1e-4, True), (2 + 1e-4, False)]:
        assert _overlap(cube, dict(other, x=d)) is expect


def _inside(points, row):
    """Point-in-body test for a table row (independent of GJK)."""
    c = np.array([row["x"], row["y"], row["z"]])
    R = row["R"]
    local = (points - c) @ R  # body coordinates
    if row["shape"] == "platelet":
        return (np.abs(local[:, 2]) <= row["thickness"] / 2) & (np.hypot(local[:, 0], local[:, 1]) <= row["radius"])
    return np.all(np.abs(local) <= row["radius"], axis=1)


@pytest.mark.parametrize("shape", ["platelet", "cube"])
def test_random_pairs_agree_with_point_sampling(shape):
    """No pair that GJK calls separate may share a sampled point; pairs with shared points must overlap."""
    rng = np.random.default_rng(7)
    n_pairs, disagree_sep = 150, 0
    q = random_quaternions(rng, 2 * n_pairs)
    rows = []
    for i in range(2 * n_pairs):
        c = rng.uniform(-3, 3, 3) if i % 2 else np.zeros(3)
        r = 2.0 if shape == "platelet" else 1.0
        rows.append(dict(shape=shape, x=c[0], y=c[1], z=c[2], radius=r, thickness=0.5 if shape == "platelet" else 2 * r,
                         nx=0, ny=0, nz=1, qw=q[i, 0], qx=q[i, 1], qy=q[i, 2], qz=q[i, 3]))
    table = _table(rows)
    pairs = np.arange(2 * n_pairs).reshape(-1, 2)
    hit = pair_overlaps(table, pairs)
    R = table.rotation_matrices
    for k, (i, j) in enumerate(pairs):
        a = dict(rows[i], R=R[i], thickness=table["thickness"][i])
        b = dict(rows[j], R=R[j], thickness=table["thickness"][j])
        pts = rng.uniform(-4, 4, (40000, 3))
        shared = np.any(_inside(pts, a) & _inside(pts, b))
        if shared:
            assert hit[k], f"pair {k}: sampled common point but GJK says separate"
        elif hit[k]:
            disagree_sep += 1  # overlap too thin for the sampling to see: allowed, but rare
    assert disagree_sep <= 0.1 * n_pairs
    assert 0.2 * n_pairs < hit.sum() < 0.9 * n_pairs  # the scene exercises both outcomes


def test_overlaps_finds_exactly_the_planted_pair():
    rows = [_platelet(0, 0, 0), _platelet(0, 0, 0.9), _platelet(20, 0, 0), _platelet(0, 20, 0)]
    assert overlaps(_table(rows)).tolist() == [[0, 1]]
