"""voxelize stress: binary mode against an independent centre test, supersampling levels, continuity,
bodies at the limits of the grid, the imaging model on extreme volumes.

References are analytic: the binary mask is the set of voxel centres inside the body (computed here
with numpy from the definition of a cylinder), fraction totals are bounded by the discretisation
bound of test_geometry_stress (rim tangent-plane bias (a/R)²/12 plus 3σ of the unbiased
point-sampling noise of edge sub-voxels), and small input perturbations must give small changes.
"""

import numpy as np
import pytest

from analysis import ParticleTable, random_unit_vectors
from tomocompare.imaging import synthetic_tomogram
from tomocompare.voxelize import voxelize


def platelet(center, radius, thickness, normal, dtype=np.float64):
    d = lambda v: np.asarray([v], dtype=dtype)  # noqa: E731
    return ParticleTable({"id": [1], "shape": ["platelet"], "x": d(center[0]), "y": d(center[1]),
                          "z": d(center[2]), "radius": d(radius), "thickness": d(thickness),
                          "nx": d(normal[0]), "ny": d(normal[1]), "nz": d(normal[2])})


def tight_box(table, pad_um):
    c, n = table.centers_um[0], table.normals[0]
    r, h = table["radius"][0], table["thickness"][0] / 2
    ext = r * np.sqrt(np.clip(1 - n**2, 0, None)) + h * np.abs(n) + pad_um
    return tuple(np.ravel(np.column_stack([c - ext, c + ext])).tolist())


def bounds(radius, thickness, a, nsub=4):
    """(lower, upper) bound of V/(πR²t) − 1 for sub-voxels a/nsub (test_geometry_stress notes)."""
    n_sub = 12 * nsub * np.pi * radius / a  # last-level sub-voxels along the two rim edges
    s3 = 1.5 * np.sqrt(n_sub) * (a / nsub) ** 3 / (np.pi * radius**2 * thickness)
    return -s3, (a / radius) ** 2 / 12 * (1 + 3 * 0.9 / np.sqrt(8 * radius / a)) + s3


def centres_inside(vol, table):
    """(inside, ambiguous) boolean grids from the definition of the cylinder, float64 numpy."""
    zc, yc, xc = (vol.axis_centers_um(k) for k in range(3))
    Z, Y, X = np.meshgrid(zc, yc, xc, indexing="ij")
    c, n = table.centers_um[0], table.normals[0]
    r, h = table["radius"][0], table["thickness"][0] / 2
    px, py, pz = X - c[0], Y - c[1], Z - c[2]
    zb = n[0] * px + n[1] * py + n[2] * pz
    rho = np.sqrt(np.clip(px**2 + py**2 + pz**2 - zb**2, 0, None))
    inside = (np.abs(zb) <= h) & (rho <= r)
    # centres within 1e-6 µm of the surface may go either way under rounding
    ambiguous = (np.abs(np.abs(zb) - h) < 1e-6) | (np.abs(rho - r) < 1e-6)
    return inside, ambiguous


@pytest.mark.parametrize("aspect,div", [(1, 2), (1, 20), (5, 2), (5, 10), (20, 5), (50, 2)])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_binary_is_the_centre_test(aspect, div, dtype):
    rng = np.random.default_rng(aspect * 100 + div)
    R, t = aspect / 2, 1.0
    a = t / div
    for n, off in ((np.array([0.0, 0.0, 1.0]), 0.0), (np.array([1e-9, 1.0, 0.0]), 1e4),
                   (random_unit_vectors(rng, 1)[0], -1e4)):
        c = off + rng.uniform(-0.5, 0.5, 3) * a
        tab = platelet(c, R, t, n, dtype=dtype)
        vol = voxelize(tab, voxel_size=dtype(a), box_um=tight_box(tab, 2 * a), mode="binary")
        assert vol.data.dtype == np.uint8 and set(np.unique(vol.data)) <= {0, 255}  # ImageJ's binary
        inside, ambiguous = centres_inside(vol, tab)
        wrong = (vol.data.astype(bool) != inside) & ~ambiguous
        assert not wrong.any(), (aspect, div, n, off, int(wrong.sum()))
        assert inside.any()


@pytest.mark.parametrize("nsub", [1, 2, 4, 8, 16, 32])
def test_supersample_levels_stay_within_their_bound(nsub):
    rng = np.random.default_rng(nsub)
    R, t, a = 1.5, 0.6, 0.1
    lo, hi = bounds(R, t, a, nsub)
    for _ in range(2):
        n = random_unit_vectors(rng, 1)[0]
        tab = platelet(rng.uniform(-0.5, 0.5, 3) * a, R, t, n)
        vol = voxelize(tab, voxel_size=a, box_um=tight_box(tab, 2 * a), mode="fraction", supersample=nsub)
        assert np.isfinite(vol.data).all() and vol.data.min() >= 0 and vol.data.max() <= 1
        rel = vol.data.sum(dtype=np.float64) * a**3 / (np.pi * R**2 * t) - 1
        assert lo <= rel <= hi, (nsub, rel, (lo, hi))


def test_fraction_and_binary_agree_on_an_extreme_platelet():
    """Aspect ratio 50 at voxel = t/2: the binary count of a thin layer still estimates the volume
    within the centre-sampling error, ≤ (number of voxels the surface crosses) / 2 (caps two voxel
    layers of πR²/a² voxels with a cut fraction uniform on average: a relative error ≲ a/t)."""
    R, t, a = 25.0, 1.0, 0.5
    n = np.array([0.02, -0.01, 1.0])
    n /= np.linalg.norm(n)
    tab = platelet((0.11, -0.07, 0.13), R, t, n)
    box = tight_box(tab, 2 * a)
    f = voxelize(tab, voxel_size=a, box_um=box, mode="fraction")
    b = voxelize(tab, voxel_size=a, box_um=box, mode="binary")
    vf, vb = f.data.sum(dtype=np.float64), np.count_nonzero(b.data)
    assert abs(vb - vf) / vf < a / t
    assert np.all(b.data[f.data == 1.0] == 255) and np.all(b.data[f.data == 0.0] == 0)


def test_voxel_values_continuous_in_position_and_normal():
    R, t, a = 2.5, 1.0, 0.1
    box = (-3.0, 3.0, -3.0, 3.0, -1.0, 1.0)  # caps at z = ±0.5: on grid planes
    ref = voxelize(platelet((0.013, -0.021, 0.0), R, t, (0, 0, 1)), voxel_size=a, box_um=box, mode="fraction")
    moved = voxelize(platelet((0.013, -0.021, 1e-12), R, t, (0, 0, 1)), voxel_size=a, box_um=box, mode="fraction")
    tilted = voxelize(platelet((0.013, -0.021, 0.0), R, t, (1e-9, 0, 1)), voxel_size=a, box_um=box, mode="fraction")
    # a 1e-12 µm move changes a voxel's true coverage by ≤ 1e-12 / a = 1e-11, a 1e-9 tilt by
    # ≤ R·1e-9 / a = 2.5e-8; float32 storage rounds at 6e-8: 1e-6 is a generous bound
    assert np.abs(moved.data - ref.data).max() < 1e-6
    assert np.abs(tilted.data - ref.data).max() < 1e-6


def test_sub_voxel_platelet_keeps_its_volume():
    R, t, a = 0.1, 0.05, 1.0
    ref = np.pi * R**2 * t
    for c in ((0.0, 0.0, 0.0), (0.5, 0.5, 0.5), (0.3, 0.7, 0.1)):
        vol = voxelize(platelet(c, R, t, (0.3, 0.4, 0.866)), voxel_size=a, box_um=(-2, 2, -2, 2, -2, 2),
                       mode="fraction")
        # any sensible partial-volume estimate of a body inside one voxel is within ±50 %
        assert abs(vol.data.sum(dtype=np.float64) * a**3 / ref - 1) < 0.5, c


def test_platelet_cut_by_the_box_and_grid_rounding_at_the_upper_face():
    """Box faces through the body: the fraction total is the analytic part inside (a half platelet
    cut through its centre by a plane containing the normal), and a box extent that is a whole
    number of voxels up to rounding (1e4 + 3·0.1) gets that number of voxels, not one more."""
    R, t, a = 2.0, 1.0, 0.1
    tab = platelet((0.0, 0.0, 0.0), R, t, (0, 0, 1))
    vol = voxelize(tab, voxel_size=a, box_um=(0.0, 2.5, -2.5, 2.5, -1.0, 1.0), mode="fraction")
    lo, hi = bounds(R, t, a)
    half = 0.5 * np.pi * R**2 * t
    assert lo <= vol.data.sum(dtype=np.float64) * a**3 / half - 1 <= hi
    g = voxelize(platelet((1e4, 0, 0), 0.5, 0.2, (0, 0, 1)), voxel_size=a, box_um=(1e4 - 1.5, 1e4 + 1.5, -1, 1, -1, 1),
                 mode="binary")
    assert g.shape == (20, 20, 30)


GRIDS = [((1, 16, 16), (1.0, 0.1, 0.1)), ((16, 16, 16), (1e-3, 1.0, 1.0)), ((4, 4, 4), 1e4)]


@pytest.mark.parametrize("shape_zyx,vs", GRIDS)
def test_imaging_of_extreme_grids_is_finite(shape_zyx, vs):
    """One-voxel-thick stacks, 1000:1 anisotropic voxels, 1e4 µm voxels: finite grey values, and
    without halo and noise the blur of a uniform stack is the contrast law background + Δ·f exactly
    (a normalised Gaussian with edge replication conserves a constant)."""
    from analysis import Volume

    rng = np.random.default_rng(0)
    frac = Volume(rng.random(shape_zyx).astype(np.float32), vs, kind="fraction")
    img = synthetic_tomogram(frac, psf_sigma_um=0.2, halo=0.5, noise_sigma=0.01, poisson_photons=1e4,
                             bit_depth=32, seed=1)
    assert np.isfinite(img.data).all()
    flat = Volume(np.full(shape_zyx, 0.5, np.float32), vs, kind="fraction")
    out = synthetic_tomogram(flat, psf_sigma_um=0.2, bit_depth=32)
    np.testing.assert_allclose(out.data, 0.2 + 0.6 * 0.5, atol=1e-6)


@pytest.mark.parametrize("shape_zyx,vs", GRIDS)
def test_halo_leaves_a_uniform_stack_unchanged(shape_zyx, vs):
    from analysis import Volume

    flat = Volume(np.full(shape_zyx, 0.5, np.float32), vs, kind="fraction")
    out = synthetic_tomogram(flat, psf_sigma_um=0.2, halo=0.5, bit_depth=32)
    # ∇² of a constant is 0; float32 rounding of the filtered values is ~1e-7
    np.testing.assert_allclose(out.data, 0.2 + 0.6 * 0.5, atol=1e-6)
