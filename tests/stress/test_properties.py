"""Property-based invariants (hypothesis) of voxelize and the density profiles.

* translating a scene by whole voxels translates its fraction volume exactly (float32 rounding);
  by a sub-voxel amount it keeps the total within the discretisation bound;
* rotating a scene by quarter turns about x, y or z permutes (and flips) the volume axes on a grid
  symmetric about the origin, and the density profiles follow: the profile along the image axis of
  the rotated scene is the profile along the original axis (reversed when the image is −axis), in
  both the volume route and the exact table route;
* scaling lengths and voxel together by a power of two leaves the fraction volume unchanged, and
  changing the voxel size alone moves the total only within the discretisation bound;
* a table and its voxelization agree: density profile per bin within 1 % absolute, volume fraction
  within 0.5 % relative.

Discretisation bound of a platelet's fraction total (derived in test_geometry_stress):
−σ₃ ≤ V/(πR²t) − 1 ≤ (a/R)²/12 · (1 + 2.7/√(8R/a)) + σ₃,
σ₃ = 1.5 √(48πR/a) (a/4)³ / (πR²t).
Examples are few and volumes small (CI budget); ``derandomize`` keeps CI reproducible.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import analysis as an
from analysis import ParticleTable, Volume, random_quaternions
from tomocompare.profile import measure
from tomocompare.voxelize import voxelize

SETTINGS = dict(deadline=None, derandomize=True, database=None)


def bound(radius, thickness, a):
    s3 = 1.5 * np.sqrt(48 * np.pi * radius / a) * (a / 4) ** 3 / (np.pi * radius**2 * thickness)
    return -s3, (a / radius) ** 2 / 12 * (1 + 3 * 0.9 / np.sqrt(8 * radius / a)) + s3


def scene(seed, n, spacing=3.6):
    """Up to 4 platelets (R 0.8–1.4, t 0.3–0.6 µm) on a lattice of ``spacing`` µm, randomly oriented
    and jittered: bounding spheres (< 1.5 µm) never overlap."""
    rng = np.random.default_rng(seed)
    idx = np.array([(i % 2 - 0.5, (i // 2) % 2 - 0.5, 0.0) for i in range(n)])  # a 2×2 layer at z = 0
    centers = idx * spacing + rng.uniform(-0.2, 0.2, (n, 3))
    q = random_quaternions(rng, n)
    return ParticleTable({"id": np.arange(1, n + 1), "shape": "platelet", "x": centers[:, 0], "y": centers[:, 1],
                          "z": centers[:, 2], "radius": rng.uniform(0.8, 1.4, n), "thickness": rng.uniform(0.3, 0.6, n),
                          "nx": np.zeros(n), "ny": np.zeros(n), "nz": np.ones(n),
                          "qw": q[:, 0], "qx": q[:, 1], "qy": q[:, 2], "qz": q[:, 3]})


def total_bounds(table, a):
    """(lower, upper) of the fraction total in µm³: per-particle bounds summed (no overlaps)."""
    v = table.volumes_um3
    lo, hi = zip(*(bound(r, t, a) for r, t in zip(table["radius"], table["thickness"])))
    return float(np.sum(v * (1 + np.array(lo)))), float(np.sum(v * (1 + np.array(hi))))


def moved(table, shift_um):
    return table.with_columns(x=table["x"] + shift_um[0], y=table["y"] + shift_um[1], z=table["z"] + shift_um[2])


A_UM = 0.125  # a binary fraction: whole-voxel shifts are exact in floating point
BOX = (-4.0, 4.0, -4.0, 4.0, -2.5, 2.5)


@settings(max_examples=15, **SETTINGS)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 4),
       shift=st.tuples(st.integers(-3, 3), st.integers(-3, 3), st.integers(-3, 3)))
def test_whole_voxel_translation_translates_the_volume(seed, n, shift):
    tab = scene(seed, n)
    base = voxelize(tab, voxel_size=A_UM, box_um=BOX, mode="fraction")
    out = voxelize(moved(tab, np.array(shift) * A_UM), voxel_size=A_UM, box_um=BOX, mode="fraction")
    # particles stay inside the box (|x|, |y| ≤ 2, |z| ≤ 0.2, bounding radius ≤ 1.43, shift ≤ 0.375 µm
    # against faces at ±4, ±4, ±2.5), so rolling moves no solid across the border
    expected = np.roll(base.data, shift=(shift[2], shift[1], shift[0]), axis=(0, 1, 2))
    # the kernel sees coordinates relative to each centre: the same numbers up to one rounding
    # (1e-16 µm), far below float32 storage (6e-8)
    np.testing.assert_allclose(out.data, expected, atol=1e-5)


@settings(max_examples=20, **SETTINGS)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 4),
       frac=st.tuples(*(st.floats(-1.0, 1.0, allow_nan=False),) * 3))
def test_sub_voxel_translation_keeps_the_total_within_the_bound(seed, n, frac):
    tab = scene(seed, n)
    lo, hi = total_bounds(tab, A_UM)
    totals = []
    for t in (tab, moved(tab, np.array(frac) * A_UM)):
        v = voxelize(t, voxel_size=A_UM, box_um=BOX, mode="fraction")
        assert np.isfinite(v.data).all()
        totals.append(v.data.sum(dtype=np.float64) * A_UM**3)
        assert lo <= totals[-1] <= hi
    assert abs(totals[1] - totals[0]) <= hi - lo


def quarter_turn(axis, turns):
    """Quaternion (w, x, y, z) and exact signed-permutation matrix of ``turns`` × 90° about ``axis``."""
    ang = 0.5 * np.pi / 2 * turns
    q = np.zeros(4)
    q[0] = np.cos(ang)
    q[1 + "xyz".index(axis)] = np.sin(ang)
    return q, np.rint(an.quaternion_to_matrix(q))


def qmul(a, b):
    w1, x1, y1, z1 = a.T
    w2, x2, y2, z2 = b.T
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=-1)


def rotated(table, q, P):
    c = table.centers_um @ P.T
    qn = qmul(np.broadcast_to(q, (len(table), 4)), table.quaternions)
    return table.with_columns(x=c[:, 0], y=c[:, 1], z=c[:, 2], qw=qn[:, 0], qx=qn[:, 1], qy=qn[:, 2], qz=qn[:, 3])


def rotate_volume(data, P):
    """Voxel (x-index u) of the original goes to P(u − m) + m on a cubic grid symmetric about 0."""
    n = data.shape[0]
    m = (n - 1) / 2
    k, j, i = np.indices(data.shape)
    u = np.stack([i, j, k], axis=-1).reshape(-1, 3) - m
    v = np.rint(u @ P.T + m).astype(int)
    out = np.empty_like(data)
    out[v[:, 2], v[:, 1], v[:, 0]] = data.reshape(-1)
    return out


CUBE = (-3.0, 3.0) * 3  # symmetric about 0, 48 voxels of 0.125 µm a side


@settings(max_examples=15, **SETTINGS)
@given(seed=st.integers(0, 2**31 - 1), axis=st.sampled_from("xyz"), turns=st.integers(1, 3))
def test_quarter_turns_permute_volume_and_profiles(seed, axis, turns):
    tab = scene(seed, 4, spacing=3.0)
    tab = tab.with_columns(radius=np.minimum(tab["radius"], 1.1))  # stays inside the 6 µm cube
    q, P = quarter_turn(axis, turns)
    rot = rotated(tab, q, P)
    a = voxelize(tab, voxel_size=A_UM, box_um=CUBE, mode="fraction")
    b = voxelize(rot, voxel_size=A_UM, box_um=CUBE, mode="fraction")
    assert a.shape == b.shape == (48, 48, 48)
    # the same bodies seen in rotated coordinates: float rounding of the rotated centre/normal only
    np.testing.assert_allclose(b.data, rotate_volume(a.data, P), atol=2e-5)
    edges = np.linspace(-3.0, 3.0, 13)
    for src in range(3):
        img = int(np.flatnonzero(P[:, src])[0])  # P e_src = ±e_img
        flip = P[img, src] < 0
        pa = an.volume_layer_profile(a, axis="xyz"[src])
        pb = an.volume_layer_profile(b, axis="xyz"[img])
        np.testing.assert_allclose(pb, pa[::-1] if flip else pa, atol=1e-6)
        ta = an.table_density_profile(tab, edges, axis="xyz"[src], cross_section_um2=36.0)
        tb = an.table_density_profile(rot, edges, axis="xyz"[img], cross_section_um2=36.0)
        # exact slab volumes up to the quadrature error (the Gauss–Legendre nodes of a mirrored body
        # are not the mirrored nodes): 1e-5 of a particle's volume per slab and side (the per-slab
        # relative claim fails at tips, see test_measure_stress), over the 18 µm³ slab
        atol = 2 * 1e-5 * tab.volumes_um3.sum() / 18.0
        np.testing.assert_allclose(tb, ta[::-1] if flip else ta, rtol=0, atol=atol)


@settings(max_examples=12, **SETTINGS)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 4), k=st.integers(-1, 1))
def test_power_of_two_scaling_is_exact(seed, n, k):
    """Every length of the kernel is relative (its tolerances are scale-free), so lengths and voxel
    scaled by 2**k (exact in floating point) give the same voxel values."""
    s = 2.0**k
    tab = scene(seed, n)
    big = tab.with_columns(x=tab["x"] * s, y=tab["y"] * s, z=tab["z"] * s, radius=tab["radius"] * s,
                           thickness=tab["thickness"] * s)
    a = voxelize(tab, voxel_size=0.25, box_um=BOX, mode="fraction")
    b = voxelize(big, voxel_size=0.25 * s, box_um=tuple(np.array(BOX) * s), mode="fraction")
    np.testing.assert_allclose(b.data, a.data, atol=1e-6)


@settings(max_examples=15, **SETTINGS)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 4), voxel=st.floats(0.05, 0.25))
def test_voxel_size_changes_the_total_only_within_the_bound(seed, n, voxel):
    """Voxel 0.05–0.25 µm for t = 0.3–0.6 µm: t/12 … t/1.2 (beyond the t/2 of the sweep; the bound
    is not restricted to a < t/2)."""
    tab = scene(seed, n)
    for a in (voxel, A_UM):
        v = voxelize(tab, voxel_size=a, box_um=BOX, mode="fraction")
        lo, hi = total_bounds(tab, a)
        total = v.data.sum(dtype=np.float64) * v.voxel_volume_um3
        assert lo <= total <= hi, (a, total / tab.volumes_um3.sum() - 1)


@settings(max_examples=8, **SETTINGS)
@given(seed=st.integers(0, 2**16), axis=st.sampled_from("xyz"))
def test_table_and_its_voxelization_agree(seed, axis):
    """Density profiles of a random packing from the exact table route and from its fraction volume.

    Voxel a = t/4 = 0.125 µm, R ≈ 2 µm: the total is biased by ≤ (a/R)²/12 + σ₃ ≈ 2e-3 relative,
    and per bin by the same relative amount of the bin's solid (≤ 0.3 here) plus the point-sampling
    noise of the edge voxels in that bin: both far below 1 % absolute. Bins of 12/12 µm hold whole
    voxel layers, so no rebinning error enters.
    """
    box = (0.0, 12.0, 0.0, 10.0, 0.0, 10.0)
    tab = an.random_packing("platelet", box_um=box, n=6, radius_mean_um=2.0, radius_sd_um=0.3, thickness_um=0.5,
                            seed=seed)
    fr = voxelize(tab, voxel_size=0.125, box_um=box, mode="fraction")
    assert fr.shape == (80, 80, 96)
    bins = 8 if axis != "x" else 12  # bins of 1.25 µm (10 voxels) or 1 µm (8 voxels)
    rt = measure(tab, axis=axis, bins=bins, box_um=box, percolation=False, orientation=False)
    rv = measure(fr, axis=axis, bins=bins, percolation=False, orientation=False)
    np.testing.assert_allclose(rv.edges_um, rt.edges_um, atol=1e-9)
    np.testing.assert_allclose(rv.profile["density"], rt.profile["density"], atol=0.01)
    vt, vv = rt.summary["volume_fraction"], rv.summary["volume_fraction"]
    assert abs(vv - vt) <= 0.005 * vt
    # the exact slab volumes sum to the analytic volumes (the table route's own reference)
    assert vt * 1200.0 == pytest.approx(tab.volumes_um3.sum(), rel=1e-5)


def test_rotate_volume_helper_is_a_rotation():
    """The helper itself: a marked voxel at x-index 0 goes where P sends the x axis."""
    d = np.zeros((4, 4, 4), np.float32)
    d[1, 2, 0] = 1.0  # z=1, y=2, x=0
    _, P = quarter_turn("z", 1)  # (x, y, z) → (−y, x, z)
    out = rotate_volume(d, P)
    m = 1.5
    x, y, z = 0 - m, 2 - m, 1 - m
    assert out[int(z + m), int(x + m), int(-y + m)] == 1.0 and out.sum() == 1.0
    assert isinstance(Volume(out, 1.0, kind="fraction"), Volume)
