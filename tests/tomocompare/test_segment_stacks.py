"""segment(): platelets lying on one another at 0–25° with no gap (tomocompare._stacks), and slivers.

Ground truth: particle tables built here, voxelized in fraction mode and rendered by the
synthetic imaging model; every reference is the table itself (analytic geometry: the tilted
platelet's lowest rim point rests on the other's face, so there is no gap and no overlap).
"""

import numpy as np
import pytest

from tomocompare._pieces import absorb_slivers
from tomocompare._regions import MomentAccumulator
from tomocompare._roundtrip import match_tables
from tomocompare._stacks import face_planes
from tomocompare.segment import segment

from test_segment_junctions import BOX, T, _image, _platelets


def _resting(tilt_deg, shift_um):
    """A (R 2, normal x) and B (R 1.8) tilted by ``tilt_deg`` about y, its lowest point on A's upper face."""
    a = np.radians(tilt_deg)
    rise = 1.8 * np.sin(a) + 0.5 * T * np.cos(a)
    return _platelets([(3.0, 3.0, 3.0, 2.0, 1, 0, 0),
                       (3.0 + 0.5 * T + rise, 3.0, 3.0 + shift_um, 1.8, np.cos(a), 0.0, np.sin(a))])


@pytest.mark.parametrize("tilt_deg, shift_um", [(0.0, 0.8), (8.0, 0.3), (15.0, 0.3), (25.0, 0.3)])
def test_platelets_resting_on_each_other_with_no_gap_are_split(tilt_deg, shift_um):
    table = _resting(tilt_deg, shift_um)
    res = segment(_image(table, BOX), threshold="midpoint", thickness_um=T, progress=False)
    m = match_tables(table, res.table)
    assert m["recall"] == 1.0 and m["precision"] == 1.0, (tilt_deg, len(res.table))
    assert m["normal_err_p90_deg"] < 3.0
    assert res.table["merged"].sum() == 0


@pytest.mark.parametrize("gap_um", [0.0, -0.4])
def test_platelets_side_by_side_in_one_layer_are_split_in_their_plane(gap_um):
    # two coplanar disks (normal x, R 2), rims touching (gap 0) or overlapping by 0.4 µm
    table = _platelets([(3.0, 2.5, 3.0, 2.0, 1, 0, 0), (3.0, 2.5 + 4.0 + gap_um, 3.0, 2.0, 1, 0, 0)])
    res = segment(_image(table, (0.0, 6.0, 0.0, 9.0, 0.0, 6.0)), threshold="midpoint", thickness_um=T,
                  progress=False)
    m = match_tables(table, res.table)
    assert m["recall"] == 1.0 and m["precision"] == 1.0, len(res.table)
    assert m["radius_err_median"] < 0.06
    assert res.table["merged"].sum() == 0


def test_face_planes_finds_the_two_faces_of_a_tilted_pair_and_not_the_rim():
    # surface points of two planes (normals 10° apart, 1 µm apart) and of a curved strip (a rim)
    rng = np.random.default_rng(0)
    u = rng.uniform(-2, 2, (4000, 2))
    n1 = np.array([1.0, 0.0, 0.0])
    n2 = np.array([np.cos(np.radians(10)), 0.0, np.sin(np.radians(10))])
    e = np.array([0.0, 1.0, 0.0])
    p1 = u[:2000, :1] * e + u[:2000, 1:] * np.cross(n1, e)
    p2 = 1.0 * n2 + u[2000:, :1] * e + u[2000:, 1:] * np.cross(n2, e)
    phi = rng.uniform(0, np.pi, 600)
    rim = np.stack([rng.uniform(0, 0.5, 600), 3 * np.cos(phi), 3 * np.sin(phi)], axis=1)
    rim_n = np.stack([np.zeros(600), np.cos(phi), np.sin(phi)], axis=1)
    pts = np.concatenate([p1, p2, rim])
    nrm = np.concatenate([np.tile(n1, (2000, 1)), np.tile(n2, (2000, 1)), rim_n])
    planes = face_planes(pts, nrm, np.ones(len(pts)), thickness_um=0.5, h_um=0.1)
    assert len(planes) == 2
    found = sorted(planes, key=lambda pl: abs(pl[0][2]))
    for (n, _, mem), true_n, lo in zip(found, (n1, n2), (0, 2000)):
        assert np.degrees(np.arccos(min(1.0, abs(n @ true_n)))) < 0.5
        assert np.all((mem >= lo) & (mem < lo + 2000))


def test_slivers_touching_a_region_are_absorbed_and_others_kept():
    lab = np.zeros((20, 20, 20), np.uint32)
    lab[2:15, 5:15, 5:10] = 1      # a slab (650 voxels)
    lab[5:7, 5:7, 10:12] = 2       # a sliver on it (8 voxels)
    lab[16:18, 16:18, 16:18] = 3   # an isolated small region
    lab[0:2, 8:10, 6:8] = 4        # a small region on the slab, cut by the volume's face (z = 0)
    acc = MomentAccumulator(4).add(lab)
    n = absorb_slivers(lab, acc, max_voxels=50, voxel_size_um=(0.1, 0.1, 0.1), min_extent_um=0.0)
    assert n == 1
    assert not (lab == 2).any() and (lab == 1).sum() == 650 + 8
    assert (lab == 3).sum() == 8 and (lab == 4).sum() == 8
    assert acc.count[1] == 658 and acc.count[2] == 0
    assert np.allclose(acc.centroid_index()[1], np.argwhere(lab == 1).mean(axis=0))


@pytest.mark.parametrize("chunks", [None, 24])
def test_touching_halves_of_one_disk_are_joined_and_two_whole_disks_are_not(chunks):
    # one disk (R 2 µm, t 0.5 µm, normal x) cut in two labels along y = 2.6 (off its centre, as a dip cut leaves
    # it), and beside it two whole coplanar disks touching rim to rim: only the halves become one region, with
    # the disk's voxels; the whole disks are each a disk already, and their union is no better one
    from tomocompare._chunked import BlockGrid
    from tomocompare._pieces import merge_fragments
    from tomocompare.voxelize import voxelize

    box = (0.0, 6.0, 0.0, 15.0, 0.0, 6.0)
    one = _platelets([(3.0, 3.0, 3.0, 2.0, 1, 0, 0)])
    two = _platelets([(3.0, 7.5, 3.0, 1.8, 1, 0, 0), (3.0, 7.5 + 3.5, 3.0, 1.8, 1, 0, 0)])  # rims overlap 0.1 µm
    lab = np.asarray(voxelize(one, voxel_size=0.1, box_um=box, mode="labels").data).astype(np.uint32)
    y = (np.arange(lab.shape[1]) + 0.5) * 0.1
    lab[:, y > 2.6, :] *= 2  # the disk's two parts: labels 1 and 2
    lab2 = np.asarray(voxelize(two, voxel_size=0.1, box_um=box, mode="labels").data).astype(np.uint32)
    lab[lab2 > 0] = lab2[lab2 > 0] + 2  # labels 3 and 4
    disk_voxels = int(np.count_nonzero((lab == 1) | (lab == 2)))
    acc = MomentAccumulator(4).add(lab)
    grid = BlockGrid(lab.shape, chunks)
    n = merge_fragments(lab, acc, grid, np.zeros(grid.n_blocks, bool), voxel_size_um=(0.1, 0.1, 0.1),
                        thickness_um=T, max_angle_deg=10.0)
    assert n == 1
    assert set(np.unique(lab)) == {0, 1, 3, 4} or set(np.unique(lab)) == {0, 2, 3, 4}
    kept = 1 if (lab == 1).any() else 2
    assert np.count_nonzero(lab == kept) == disk_voxels and acc.count[kept] == disk_voxels



def test_three_parts_of_one_disk_are_joined_when_no_two_of_them_are_one_and_two_disks_stay_apart():
    """Two coplanar disks (R 2.5 µm, t 0.5 µm) rim to rim, each cut into three strips (|y| ≤ 0.5 µm between
    two caps, as crossing neighbours cut a platelet) with a bite of 0.8 µm taken out of each cap's rim (what a
    neighbour kept). No two strips of a disk make one (fit ratio 1.39 > 1.3), its three do (1.09); the six
    strips of both disks make none (1.97), and a cap of one disk with the touching cap of the other is worse
    than either (2.6). Each disk comes back whole, the two disks apart."""
    from tomocompare._chunked import BlockGrid
    from tomocompare._pieces import merge_fragments
    from tomocompare.voxelize import voxelize

    box = (0.0, 6.0, 0.0, 16.0, 0.0, 7.0)
    table = _platelets([(3.0, 3.5, 3.5, 2.5, 1, 0, 0), (3.0, 3.5 + 5.2, 3.5, 2.5, 1, 0, 0)])
    disks = np.asarray(voxelize(table, voxel_size=0.1, box_um=box, mode="labels").data)
    grid_um = np.stack(np.meshgrid(*[(np.arange(n) + 0.5) * 0.1 for n in disks.shape], indexing="ij"), -1)
    lab = np.zeros(disks.shape, np.uint32)
    for disk, y_c in ((1, 3.5), (2, 8.7)):
        y, z = grid_um[..., 1] - y_c, grid_um[..., 2] - 3.5
        angle = np.degrees(np.arctan2(y, z)) % 360
        bites = (np.hypot(y, z) > 1.7) & (((angle > 200) & (angle < 280)) | ((angle > 80) & (angle < 160)))
        on = (disks == disk) & ~bites
        for k, part in enumerate((y < -0.5, np.abs(y) <= 0.5, y > 0.5)):
            lab[on & part] = 3 * (disk - 1) + k + 1
    acc = MomentAccumulator(6).add(lab)
    grid = BlockGrid(lab.shape, None)
    n = merge_fragments(lab, acc, grid, np.zeros(grid.n_blocks, bool), voxel_size_um=(0.1, 0.1, 0.1),
                        thickness_um=T, max_angle_deg=10.0)
    assert n == 4
    for disk in (1, 2):
        kept = np.unique(lab[(disks == disk) & (lab > 0)])
        assert kept.size == 1 and not np.isin(lab[disks != disk], kept).any()


def test_two_layers_of_one_slab_may_be_one_disk_and_two_slabs_face_to_face_may_not():
    # segmented slabs are thinner or thicker than the platelet (the threshold, the blur): here a slab of 0.6 µm
    # for T = 0.5 µm, cut through its middle into two layers of 0.3 µm, as a split through a platelet's thickness
    # leaves it. Their centres lie 0.3 µm apart, more than half of T and of either layer, but their union is one
    # slab (0.6 µm ≤ 1.5 T): as layers (the test of merge_fragments, across regions) they are one disk (fit
    # ratio 1); inside a split region, whose stack split cuts platelets lying on one another, they stay apart.
    # Two such slabs face to face (centres 0.6 µm apart, union 1.2 µm) are no layers, though their cylinder
    # fits them as well
    from tomocompare._pieces import coplanar_union_ratio, piece_moments
    from tomocompare.voxelize import voxelize

    box = (0.0, 6.0, 0.0, 6.0, 0.0, 6.0)
    vs = np.full(3, 0.1)
    x = (np.arange(60) + 0.5) * 0.1

    def pieces(rows, top_from_x):
        lab = np.asarray(voxelize(_platelets(rows, thickness=0.6), voxel_size=0.1, box_um=box, mode="labels").data)
        lab = (lab > 0).astype(np.uint32)
        lab[(lab == 1) & (x[None, None, :] > top_from_x)] = 2
        return piece_moments(lab, 2, vs)

    layers = pieces([(3.0, 3.0, 3.0, 2.0, 1, 0, 0)], 3.0)
    assert coplanar_union_ratio(*layers, 1, 2, vs, T, max_angle_deg=10.0) is None  # inside a split region
    assert coplanar_union_ratio(*layers, 1, 2, vs, T, max_angle_deg=10.0, layers=True) == pytest.approx(1.0, abs=0.05)
    stacked = pieces([(2.7, 3.0, 3.0, 2.0, 1, 0, 0), (3.3, 3.0, 3.0, 2.0, 1, 0, 0)], 3.0)
    assert coplanar_union_ratio(*stacked, 1, 2, vs, T, max_angle_deg=10.0, layers=True) is None
