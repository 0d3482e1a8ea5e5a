"""tomocompare._mixtures.split_mixtures: a region holding parts of two platelets at 15° gives them back; the
detached parts it leaves become regions of their own; the smallest platelet piece.

Ground truth: platelets built here, labelled from their exact voxelization (tomocompare.voxelize, labels
mode); the mixture is made by relabelling the voxels near their contact. Every reference is the true labelling.
"""

import numpy as np

from analysis import ParticleTable
from tomocompare._chunked import BlockGrid
from tomocompare._mixtures import MIX_FIT_RATIO, split_mixtures
from tomocompare._pieces import fit_ratio, smallest_piece_voxels
from tomocompare._regions import MomentAccumulator
from tomocompare.voxelize import voxelize

VS = 0.1
T = 0.5


def _labels(rows, box):
    a = np.asarray(rows, float)
    n = a[:, 4:7] / np.linalg.norm(a[:, 4:7], axis=1, keepdims=True)
    table = ParticleTable({"id": np.arange(len(a)), "shape": "platelet", "x": a[:, 0], "y": a[:, 1], "z": a[:, 2],
                           "radius": a[:, 3], "thickness": np.full(len(a), T), "nx": n[:, 0], "ny": n[:, 1],
                           "nz": n[:, 2]})
    lab = np.asarray(voxelize(table, voxel_size=VS, box_um=box, mode="labels").data).astype(np.uint32)
    return lab  # 0 background, 1.. the platelets in table order


def _run(lab, chunks=None):
    acc = MomentAccumulator(int(lab.max())).add(lab)
    grid = BlockGrid(lab.shape, chunks)
    _, info = split_mixtures(lab, acc, grid, np.zeros(grid.n_blocks, bool), voxel_size_um=(VS,) * 3, thickness_um=T,
                             min_size=64)
    return info


def _ratio(lab, k):
    acc = MomentAccumulator(int(lab.max())).add(lab)
    return float(fit_ratio(acc.count[[k]], acc.covariance_um2((VS,) * 3)[[k]], VS ** 3)[0])


def test_a_region_mixing_the_rims_of_two_platelets_at_15_degrees_goes_back_to_them():
    # A (normal z) and B (normal tilted 15° about y) side by side, rims touching at x ≈ 2.85 µm
    a15 = np.radians(15.0)
    box = (0.0, 6.0, 0.0, 4.0, 0.0, 3.0)
    true = _labels([(1.45, 2.0, 1.5, 1.4, 0, 0, 1), (4.3, 2.0, 1.5, 1.5, -np.sin(a15), 0, np.cos(a15))], box)
    lab = true.copy()
    z, y, x = np.nonzero(lab)
    near = np.abs(x * VS - 2.85) < 0.4  # a band across the contact: parts of both rims, under one label
    lab[z[near], y[near], x[near]] = 3
    mixed = lab.copy()
    assert _ratio(lab, 3) > MIX_FIT_RATIO  # the band is no disk
    solid = true > 0
    assert (lab[solid] == true[solid]).mean() < 0.93
    info = _run(lab)
    assert info["n_mixtures_split"] == 1
    assert (lab[solid] == true[solid]).mean() > 0.97  # the band's voxels went back to their own platelets
    assert not (lab == 3).sum() > 0.03 * solid.sum()
    # decided from the moments and each region's box: blocks of 16 voxels give the same labels
    blocks = mixed.copy()
    assert _run(blocks, chunks=16) == info
    np.testing.assert_array_equal(blocks, lab)


def test_the_rim_of_a_platelet_against_a_face_is_left_to_its_platelet():
    # platelet 1 (normal z) with only its right rim left (x > 2.9 µm: fit ratio 1.9, a candidate) touching the
    # face of platelet 2 (normal x) in a T: the neighbour's slab holds a sliver of it only, and it stays whole
    box = (0.0, 6.0, 0.0, 4.0, 0.0, 4.0)
    true = _labels([(2.0, 2.0, 1.0, 1.6, 0, 0, 1), (3.6 + 0.5 * T + 0.05, 2.0, 1.8, 1.2, 1, 0, 0)], box)
    lab = true.copy()
    z, y, x = np.nonzero(lab == 1)
    cut = x * VS < 2.9
    lab[z[cut], y[cut], x[cut]] = 0
    assert _ratio(lab, 1) > MIX_FIT_RATIO
    assert np.any((lab[:, :, 1:] == 2) & (lab[:, :, :-1] == 1))  # they touch
    before = lab.copy()
    info = _run(lab)
    assert info["n_mixture_candidates"] == 1 and info["n_mixtures_split"] == 0
    np.testing.assert_array_equal(lab, before)


def test_detached_parts_left_by_a_split_mixture_become_regions_of_their_own():
    # one label holds a band across platelet 1 (coplanar with its rest, within its reach) and two small platelets
    # lying 1.5 µm above it (not in its slab): the band goes back to platelet 1, and the two small platelets,
    # apart from each other, become one region each (a particle is one connected solid; each is larger than a
    # platelet piece, a disk of radius and thickness T: 393 voxels)
    box = (0.0, 6.0, 0.0, 4.5, 0.0, 4.0)
    true = _labels([(2.5, 2.0, 1.5, 2.0, 0, 0, 1), (4.0, 1.2, 3.0, 0.7, 0, 0, 1), (4.0, 3.2, 3.0, 0.55, 0, 0, 1)], box)
    lab = true.copy()
    z, y, x = np.nonzero(lab == 1)
    band = (x * VS > 3.0) & (x * VS < 4.0)
    lab[z[band], y[band], x[band]] = 3
    lab[true == 2] = 3
    lab[true == 3] = 3
    assert _ratio(lab, 3) > MIX_FIT_RATIO
    acc = MomentAccumulator(int(lab.max())).add(lab)
    grid = BlockGrid(lab.shape, None)
    n, info = split_mixtures(lab, acc, grid, np.zeros(grid.n_blocks, bool), voxel_size_um=(VS,) * 3,
                             thickness_um=T, min_size=64)
    assert info["n_mixtures_split"] == 1 and info["n_mixture_parts"] == 1 and n == 4
    np.testing.assert_array_equal(lab == 1, true == 1)  # the rim is back
    np.testing.assert_array_equal(lab == 3, true == 2)  # the larger detached platelet keeps the label
    np.testing.assert_array_equal(lab == 4, true == 3)  # the other is a region of its own


def test_the_smallest_platelet_piece_is_a_disk_of_radius_and_thickness_t():
    # π t³ / voxel volume: t = 0.5 µm at 0.1 µm voxels, 392.7 voxels; never below min_size
    assert smallest_piece_voxels(64, T, (VS,) * 3) == int(np.pi * T**3 / VS**3) == 392
    assert smallest_piece_voxels(1000, T, (VS,) * 3) == 1000
    assert smallest_piece_voxels(1, 1.0, (0.25, 0.25, 0.25)) == int(np.pi / 0.25**3)
