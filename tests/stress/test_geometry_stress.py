"""Geometry stress: platelets voxelized in fraction mode against analytic volume, centroid and axis.

Sweeps aspect ratio (diameter / thickness) 1…50, voxel size thickness/2…thickness/50, normals
exactly on and within 1e-9 of the axes (both signs), centres offset by 10⁴ µm, float32 and float64
tables. Every volume must be NaN-free and in [0, 1].

Discretisation bound (fraction mode, default supersample 4), derived rather than fitted:

* Rim (curved face): a voxel cut only by the rim gets the volume under the tangent plane at the
  point of the rim nearest its centre. The circle lies inside that plane by s²/(2R) at a tangential
  distance s, so the excess area of a cross-section is ∫ ds ⟨s²⟩/(2R) over the rim, with ⟨s²⟩ the
  variance of the projection of a point uniform in a voxel on a unit direction, a²/12 for any
  direction. Excess = 2πR · a²/(24R) = πa²/12 per unit height, i.e. a *positive* relative bias
  (a/R)²/12 of πR²t (checked: 1.33e-4 predicted and 1.29e-4 found at a/R = 0.04).
* Cap faces are planes: exact closed form (Scardovelli & Zaleski), error < 1e-7 of a voxel.
* Edges (cap ∩ rim): voxels are split adaptively to a/4 sub-voxels, whose centres are point
  sampled. Point sampling is unbiased; the sub-voxels still cut by both faces lie in a tube of
  cross-section ≈ 3(a/4)²·4 around the two rim circles: N ≈ 48πR/a sub-voxels of volume (a/4)³,
  each in error by at most its volume, so the sum has a standard deviation ≲ √N (a/4)³ / 2; we
  allow 3σ: σ₃ = 1.5 √(48πR/a) (a/4)³ / (πR²t) relative.

* The rim term (a/R)²/12 is the mean over grid alignments; one grid sees ≈ 8R/a rim voxels per
  layer, each contributing s² with a relative sd of 0.9 (s uniform: sd(s²)/mean(s²) = 0.89), and an
  axis-aligned platelet repeats the same layer, so we allow 3σ of that: × (1 + 2.7/√(8R/a)).

So −σ₃ ≤ V/(πR²t) − 1 ≤ (a/R)²/12 · (1 + 2.7/√(8R/a)) + σ₃. At a = t/10 and R ≥ 2.5 t this is
≤ 2.3e-4 (the "~1e-4 at t/10" claim: measured 1.1–1.3e-4); at a = t/2 it is 9e-3 for R = 2.5 t
(measured ≤ 2.4e-3) and 21 % for R = t/2, where a = R and the small-curvature expansion is only an
upper bound (measured 1.5–4.8 %).
"""

import numpy as np
import pytest

from analysis import ParticleTable, normal_to_quaternion, random_unit_vectors
from tomocompare.voxelize import voxelize

T_UM = 1.0  # platelet thickness of the sweep


def platelet(center, radius, thickness, normal, dtype=np.float64, q=None):
    d = lambda v: np.asarray([v], dtype=dtype)  # noqa: E731
    cols = {"id": [1], "shape": ["platelet"], "x": d(center[0]), "y": d(center[1]), "z": d(center[2]),
            "radius": d(radius), "thickness": d(thickness), "nx": d(normal[0]), "ny": d(normal[1]),
            "nz": d(normal[2])}
    if q is not None:
        cols.update(qw=d(q[0]), qx=d(q[1]), qy=d(q[2]), qz=d(q[3]))
    return ParticleTable(cols)


def tight_box(table, pad_um):
    """Axis-aligned box of the (single) platelet's exact extent plus ``pad_um`` on every side."""
    c, n = table.centers_um[0], table.normals[0]
    r, h = table["radius"][0], table["thickness"][0] / 2
    ext = r * np.sqrt(np.clip(1 - n**2, 0, None)) + h * np.abs(n) + pad_um
    return tuple(np.ravel(np.column_stack([c - ext, c + ext])).tolist())


def bounds(radius, thickness, a):
    """(lower, upper) bound of V / (πR²t) − 1, see the module notes."""
    s3 = 1.5 * np.sqrt(48 * np.pi * radius / a) * (a / 4) ** 3 / (np.pi * radius**2 * thickness)
    rim = (a / radius) ** 2 / 12 * (1 + 3 * 0.9 / np.sqrt(8 * radius / a))
    return -s3, rim + s3


def moments(vol):
    """Volume (µm³), centroid (x, y, z) and central second-moment tensor of a fraction volume."""
    f = np.asarray(vol.data, dtype=np.float64)
    zc, yc, xc = (vol.axis_centers_um(k) for k in range(3))
    k, j, i = np.nonzero(f)
    w = f[k, j, i] * vol.voxel_volume_um3
    v = w.sum()
    p = np.stack([xc[i], yc[j], zc[k]], axis=1)
    c = (w[:, None] * p).sum(axis=0) / v
    d = p - c
    return v, c, (w[:, None, None] * d[:, :, None] * d[:, None, :]).sum(axis=0)


def check_clean(vol):
    data = np.asarray(vol.data)
    assert data.dtype == np.float32
    assert np.isfinite(data).all(), "NaN or inf in a fraction volume"
    assert data.min() >= 0.0 and data.max() <= 1.0


# aspect ratio D/t → voxel divisions t/a; the finest grids only where the platelet stays small
SWEEP = [(1, 2), (1, 5), (1, 10), (1, 50), (2, 2), (2, 10), (5, 2), (5, 10), (5, 20), (20, 2), (20, 5),
         (50, 2), (50, 5)]


@pytest.mark.parametrize("aspect,div", SWEEP)
def test_platelet_volume_centroid_axis_sweep(aspect, div):
    rng = np.random.default_rng(1000 * aspect + div)
    R, t = aspect * T_UM / 2, T_UM
    a = t / div
    lo, hi = bounds(R, t, a)
    normals = [np.array([0.0, 0.0, 1.0]), random_unit_vectors(rng, 1)[0]]
    for n in normals:
        c = rng.uniform(-0.5, 0.5, 3) * a  # sub-voxel offset: no face on a grid plane by construction
        tab = platelet(c, R, t, n)
        vol = voxelize(tab, voxel_size=a, box_um=tight_box(tab, 2 * a), mode="fraction")
        check_clean(vol)
        v, cen, m2 = moments(vol)
        rel = v / (np.pi * R**2 * t) - 1
        assert lo <= rel <= hi, (aspect, div, n, rel, (lo, hi))
        # centroid: a centrally symmetric body; the rim bias is symmetric, what remains is the
        # unbiased edge sampling noise (σ₃ of the volume at lever arm ≤ R) and partial-voxel mass
        # placed at voxel centres, which cancels between opposite sides. 0.1 voxel is conservative
        # (measured ≤ 0.03 voxel at the coarsest grid, ≤ 3e-4 voxel at t/10).
        np.testing.assert_allclose(cen, c, atol=0.1 * a)
        # principal axis: in-plane moment V R²/4, along the normal V t²/12 (cubic voxels add the
        # isotropic a²/12, which moves no eigenvector). An edge error of σ₃·V at lever arm R·t tilts
        # the axis by ≈ σ₃ R t / |R²/4 − t²/12| rad.
        gap = abs(R**2 / 4 - t**2 / 12)
        evals, evecs = np.linalg.eigh(m2)
        axis = evecs[:, 0] if R**2 / 4 > t**2 / 12 else evecs[:, 2]  # the normal's eigenvalue is extreme
        tol_deg = np.degrees(max(abs(lo), hi) * R * t / gap) + 0.01
        angle = np.degrees(np.arccos(min(1.0, abs(axis @ n))))
        assert angle <= tol_deg, (aspect, div, n, angle, tol_deg)


EXACT_AND_NEAR = [((0, 0, 1), (1e-9, 0, 1)), ((1, 0, 0), (1, 1e-9, 0)), ((0, 1, 0), (1e-9, 1, -1e-9)),
                  ((0, 0, -1), (1e-9, -1e-9, -1)), ((-1, 0, 0), (-1, 0, 1e-9)), ((0, -1, 0), (0, -1, 1e-9))]


@pytest.mark.parametrize("exact,near", EXACT_AND_NEAR)
def test_normals_on_and_within_1e9_of_an_axis(exact, near):
    R, t, a = 2.5, 1.0, 0.1
    c = (0.013, -0.021, 0.034)
    lo, hi = bounds(R, t, a)
    box = tight_box(platelet(c, R, t, exact), 2 * a)  # same grid for both
    vols = []
    for n in (exact, near):
        for q in (None, normal_to_quaternion(np.asarray(n, float) / np.linalg.norm(n))):
            vol = voxelize(platelet(c, R, t, n, q=q), voxel_size=a, box_um=box, mode="fraction")
            check_clean(vol)
            v = vol.data.sum(dtype=np.float64) * a**3
            assert lo <= v / (np.pi * R**2 * t) - 1 <= hi, (n, q)
            vols.append(vol)
    # Physically the 1e-9 tilt moves the caps by ≤ R·1e-9 = 2.5e-9 µm (total change 5e-9 relative),
    # but with a cap exactly on a grid plane the face classification of the kernel flips between
    # "rim only" (tangent plane) and "rim + cap" (point-sampled sub-voxels), so the totals differ by
    # the edge sampling noise (measured 1.3e-6): bounded here by σ₃; the continuity this should
    # have is the xfail test_voxelize_stress.test_voxel_values_continuous_in_position_and_normal.
    totals = np.array([v.data.sum(dtype=np.float64) for v in vols])
    assert np.ptp(totals) / totals.mean() <= -lo
    # a normal given by a quaternion or by (nx, ny, nz) is the same body: identical volumes
    np.testing.assert_array_equal(vols[0].data, vols[1].data)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("offset_um", [0.0, 1e4, -1e4])
def test_offset_coordinates_and_float32_tables(dtype, offset_um):
    R, t, a = 2.5, 1.0, 0.1
    n = np.array([0.3, -0.5, 0.81])
    n /= np.linalg.norm(n)
    c = np.array([offset_um + 0.013, offset_um - 0.021, 0.034 - offset_um])
    tab = platelet(c, R, t, n, dtype=dtype)
    assert tab.centers_um.dtype == np.float64  # the table stores float64 whatever it was given
    cc = tab.centers_um[0]  # the (float32-rounded) centre the table holds: 1e4 has a float32 ulp of 1e-3 µm
    box = np.asarray(tight_box(tab, 2 * a), dtype=dtype)
    vol = voxelize(tab, voxel_size=dtype(a), box_um=box, mode="fraction")
    check_clean(vol)
    v, cen, m2 = moments(vol)
    R_, t_ = tab["radius"][0], tab["thickness"][0]
    lo, hi = bounds(R_, t_, vol.voxel_size_um[0])
    assert lo <= v / (np.pi * R_**2 * t_) - 1 <= hi
    # at 1e4 µm a float64 coordinate carries 2e-12 µm of rounding: nothing at the 1e-3 voxel level
    np.testing.assert_allclose(cen, cc, atol=0.01 * a)
    evals, evecs = np.linalg.eigh(m2)
    angle = np.degrees(np.arccos(min(1.0, abs(evecs[:, 0] @ tab.normals[0]))))
    assert angle < 0.05  # the bound of the sweep for R = 2.5, a = t/10 is 0.02°, 0.05° for margin


def test_offset_is_a_pure_translation():
    """The same platelet at 0 and at +10⁴ µm on grids shifted by exactly 10⁴ µm (a whole number of
    voxels of 0.125 µm, a binary fraction, so the grid planes are exactly representable): the voxel
    values agree to float32 rounding (the arithmetic sees coordinates relative to the centre, whose
    rounding at 10⁴ µm is 2e-12 µm)."""
    R, t, a = 2.0, 1.0, 0.125
    n = np.array([0.2, 0.6, -0.77])
    n /= np.linalg.norm(n)
    c = np.array([0.0131, -0.0217, 0.0343])
    base_tab = platelet(c, R, t, n)
    box = np.asarray(tight_box(base_tab, 2 * a))
    base = voxelize(base_tab, voxel_size=a, box_um=box, mode="fraction")
    far = voxelize(platelet(c + 1e4, R, t, n), voxel_size=a, box_um=box + 1e4, mode="fraction")
    assert far.shape == base.shape
    np.testing.assert_allclose(far.data, base.data, atol=1e-5)
