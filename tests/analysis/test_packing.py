"""Random sequential addition: no overlaps (checked by sampling, independent of GJK), target fraction, seeds."""

import numpy as np
import pytest

from analysis import InputError, random_packing


@pytest.mark.parametrize("shape", ["platelet", "cube", "sphere"])
def test_target_fraction_inside_box_no_overlap(shape):
    box = (0, 40, 0, 30, 0, 30)
    t = random_packing(shape, box_um=box, volume_fraction=0.08, radius_mean_um=3 if shape == "platelet" else 1.5,
                       radius_sd_um=0.5, seed=3)
    phi = t.volumes_um3.sum() / (40 * 30 * 30)
    assert abs(phi - 0.08) < t.volumes_um3.max() / (40 * 30 * 30) + 1e-12
    br = t.bounding_radius_um
    c = t.centers_um
    assert np.all(c - br[:, None] >= [0, 0, 0]) and np.all(c + br[:, None] <= [40, 30, 30])
    # independent check: a fine point grid, each point inside at most one body
    h = 0.25
    axes = [np.arange(h / 2, e, h) for e in (40, 30, 30)]
    count = np.zeros([a.size for a in axes], dtype=np.int8)
    R = t.rotation_matrices
    for i in range(len(t)):
        lo = np.maximum(((c[i] - br[i]) / h).astype(int), 0)
        hi = np.minimum(((c[i] + br[i]) / h).astype(int) + 2, count.shape)
        sub = np.stack(np.meshgrid(*[a[l:u] for a, l, u in zip(axes, lo, hi)], indexing="ij"), -1)
        local = (sub - c[i]) @ R[i]
        if shape == "platelet":
            inside = (np.abs(local[..., 2]) <= t["thickness"][i] / 2) & (np.hypot(local[..., 0], local[..., 1]) <= t["radius"][i])
        elif shape == "cube":
            inside = np.all(np.abs(local) <= t["radius"][i], axis=-1)
        else:
            inside = np.linalg.norm(local, axis=-1) <= t["radius"][i]
        count[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]] += inside
    assert count.max() <= 1


def test_isotropic_orientation_statistics():
    t = random_packing("sphere", box_um=(0, 200, 0, 200, 0, 200), n=3000, radius_mean_um=1, radius_sd_um=0, seed=1)
    cos2 = t.normals[:, 0] ** 2
    # isotropic unit vectors: <cos²θ> = 1/3 (docs/contracts.md reference), sd of the mean = sqrt(4/45/N)
    assert abs(cos2.mean() - 1 / 3) < 3 * np.sqrt(4 / 45 / len(t))


def test_aligned_spread():
    t = random_packing("platelet", box_um=(0, 200, 0, 200, 0, 200), n=2000, orientation="aligned", spread_deg=5.0,
                       radius_mean_um=2, radius_sd_um=0, seed=2)
    tilt = np.degrees(np.arccos(np.abs(t.normals[:, 0])))
    # |N(0, 5°)| has rms 5°
    assert abs(np.sqrt(np.mean(tilt**2)) - 5.0) < 0.3


def test_seed_reproducible_and_errors():
    a = random_packing("platelet", box_um=(0, 30, 0, 30, 0, 30), n=10, seed=5)
    b = random_packing("platelet", box_um=(0, 30, 0, 30, 0, 30), n=10, seed=5)
    np.testing.assert_array_equal(a.centers_um, b.centers_um)
    with pytest.raises(InputError, match="exactly one"):
        random_packing("platelet", box_um=(0, 30, 0, 30, 0, 30))
    with pytest.raises(InputError, match="upper bounds"):
        random_packing("platelet", box_um=(0, -30, 0, 30, 0, 30), n=1)
    with pytest.raises(InputError, match="jammed"):
        random_packing("sphere", box_um=(0, 10, 0, 10, 0, 10), volume_fraction=0.6, radius_mean_um=1,
                       radius_sd_um=0, max_attempts=200, seed=1)
