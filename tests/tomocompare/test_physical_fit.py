"""The physical fit's thickness correction: the threshold's common shift of the platelets' faces, fixed
by the grey values' solid volume (tomocompare._physical_fit).

References: the volume balance of cylinders (analytic), and particle tables voxelized in fraction mode
(tomocompare.voxelize) and rendered by the synthetic imaging model (tomocompare.imaging) at the
round-trip benchmark's settings (phase halo 0.3, SNR 5): every reference is the table itself.
"""

import numpy as np
import pytest

from analysis import ParticleTable
from tomocompare._physical_fit import thickness_offset_um
from tomocompare.imaging import synthetic_tomogram
from tomocompare.segment import segment
from tomocompare.voxelize import voxelize


def test_thickness_offset_is_the_common_excess_of_cylinders_over_their_solid():
    r = np.array([1.5, 3.0, 4.2])
    t_true = np.array([1.0, 0.8, 1.2])
    solid = float(np.sum(np.pi * r**2 * t_true))
    for excess in (0.25, 0.0, -0.1):
        assert thickness_offset_um(r, t_true + excess, solid) == pytest.approx(excess, abs=1e-12)
    assert thickness_offset_um([], [], 0.0) == 0.0


# isolated disks of thickness 1 µm, tilted various ways, far apart (R, centre, normal)
DISKS = [(6.0, 6.0, 5.0, 3.5, 1, 0, 0), (15.0, 6.5, 6.0, 4.0, 0.3, 0.5, 0.8), (6.5, 15.5, 15.0, 3.0, 0, 1, 0.2),
         (15.5, 15.0, 15.5, 4.0, 0.6, -0.2, 0.7)]


def _disks():
    a = np.asarray(DISKS, float)
    n = a[:, 4:7] / np.linalg.norm(a[:, 4:7], axis=1, keepdims=True)
    return ParticleTable({"shape": "platelet", "x": a[:, 0], "y": a[:, 1], "z": a[:, 2], "radius": a[:, 3],
                          "thickness": np.ones(len(a)), "nx": n[:, 0], "ny": n[:, 1], "nz": n[:, 2]})


@pytest.mark.parametrize("voxel_um, psf_um, rtol_thickness", [(0.25, 0.2, 0.08), (0.1, 0.1, 0.05)])
def test_isolated_disks_fit_back_to_their_thickness_and_radius(voxel_um, psf_um, rtol_thickness):
    # 0.25 µm: 4 voxels per thickness; the Otsu threshold of thin disks lies well below mid-grey, so that
    # the segmented regions are ~40 % too thick before the correction
    table = _disks()
    frac = voxelize(table, voxel_size=voxel_um, box_um=(0, 21, 0, 21, 0, 21), mode="fraction")
    img = synthetic_tomogram(frac, psf_sigma_um=psf_um, halo=0.3, noise_sigma=0.6 / 5.0, bit_depth=16, seed=3)
    res = segment(img, progress=False)
    found = res.table
    assert len(found) == len(table)
    d = np.linalg.norm(table.centers_um[:, None, :] - found.centers_um[None], axis=2)
    j = d.argmin(axis=1)
    assert sorted(j) == list(range(len(table))) and d.min(axis=1).max() < 0.1
    np.testing.assert_allclose(np.asarray(found["thickness"])[j], table["thickness"], rtol=rtol_thickness)
    np.testing.assert_allclose(np.asarray(found["radius"])[j], table["radius"], rtol=0.02)
    # the offset was applied, and the cylinders now hold the grey values' solid volume (the volume balance)
    assert res.meta["thickness_offset_um"] > 0
    cyl = np.pi * np.asarray(found["radius"]) ** 2 * np.asarray(found["thickness"])
    assert cyl.sum() == pytest.approx(res.meta["volume_fraction_grey"] * 21.0**3, rel=1e-6)
