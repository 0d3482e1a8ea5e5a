"""segment(): platelets touching at angles (T, X, rim on face, edge-on against face-on), a dense
deposited wall, the physical fit (no cylinder larger than its region), cubes with their quaternion.

Ground truth: particle tables built here (or by ``analysis.deposited_packing``) voxelized in
fraction mode (tomocompare.voxelize) and rendered by the synthetic imaging model
(tomocompare.imaging); every reference is the table itself. Matching (tomocompare._roundtrip):
centres within half the true radius and normals within 10°.
"""

import numpy as np
import pytest

from analysis import ParticleTable, deposited_packing, table_density_profile
from tomocompare._roundtrip import density_profile_rms, match_tables
from tomocompare.imaging import synthetic_tomogram
from tomocompare.segment import FIT_TOLERANCE, segment
from tomocompare.voxelize import voxelize

T = 0.5  # platelet thickness, µm: 5 voxels of 0.1 µm


def _platelets(rows, thickness=T):
    a = np.asarray(rows, float)
    n = a[:, 4:7] / np.linalg.norm(a[:, 4:7], axis=1, keepdims=True)
    return ParticleTable({"id": np.arange(len(a)), "shape": "platelet", "x": a[:, 0], "y": a[:, 1], "z": a[:, 2],
                          "radius": a[:, 3], "thickness": np.full(len(a), thickness), "nx": n[:, 0], "ny": n[:, 1],
                          "nz": n[:, 2]})


def _image(table, box, *, voxel=0.1, psf=0.1, snr=5.0, halo=0.0, seed=3):
    frac = voxelize(table, voxel_size=voxel, box_um=box, mode="fraction")
    return synthetic_tomogram(frac, psf_sigma_um=psf, halo=halo, noise_sigma=0.6 / snr, bit_depth=16, seed=seed)


BOX = (0.0, 6.0, 0.0, 6.0, 0.0, 6.0)
S = np.sqrt(0.5)
R_SMALL = 1.3 * T
C60, S60 = np.cos(np.radians(60.0)), np.sin(np.radians(60.0))
SCENES = {
    # B edge-on (normal z) standing on A's face (normal x): its rim touches the face along a line
    "T-junction": [(1.5, 3.0, 3.0, 2.0, 1, 0, 0), (1.75 + 1.6, 3.0, 3.0, 1.6, 0, 0, 1)],
    # A and B cross through each other's centres at 90° (bodies interpenetrate, as soft ones do)
    "X-junction": [(3.0, 3.0, 3.0, 2.2, 1, 0, 0), (3.0, 3.0, 3.0, 2.0, 0, 0, 1)],
    # B tilted 45° with its rim on A's face
    "rim-on-face": [(1.5, 3.0, 3.0, 2.2, 1, 0, 0),
                    (1.75 + 1.6 * S + 0.5 * T * S + 0.02, 3.0, 3.0 + 1.6 * S - 0.5 * T * S, 1.6, S, 0, -S)],
    # edge-on (normal y) against face-on (normal x): rim of B on the rim of A, at 90°
    "edge-on-face-on": [(1.5, 2.4, 3.0, 2.0, 1, 0, 0), (1.5 + 0.25 + 1.7, 2.4 + 2.0 - 0.25, 3.0, 1.7, 0, 1, 0)],
    # B barely wider than thick (R 1.3 t: the model's smallest platelets), edge-on on A's face, and tilted 60°
    # with its rim on A's face. Its rim's radial gradients hold most of its voxels below the growth's coherence:
    # before the second growth (tomocompare._junctions.SMALL_COHERENCE) it had no piece and its voxels went to A
    "small T-junction": [(1.5, 3.0, 3.0, 2.2, 1, 0, 0), (1.75 + R_SMALL + 0.02, 3.0, 3.0, R_SMALL, 0, 0, 1)],
    "small rim-on-face": [(1.5, 3.0, 3.0, 2.2, 1, 0, 0),
                          (1.75 + R_SMALL * S60 + 0.5 * T * C60 + 0.02, 3.0, 3.0 + R_SMALL * C60 - 0.5 * T * S60,
                           R_SMALL, C60, 0, -S60)],
}


@pytest.mark.parametrize("name", sorted(SCENES))
def test_platelets_touching_at_an_angle_are_split(name):
    table = _platelets(SCENES[name])
    res = segment(_image(table, BOX), threshold="midpoint", thickness_um=T, progress=False)
    m = match_tables(table, res.table)
    assert m["recall"] == 1.0 and m["precision"] == 1.0, (name, len(res.table))
    assert m["normal_err_p90_deg"] < 3.0
    assert m["centre_err_median_um"] < 0.2
    assert res.table["merged"].sum() == 0
    assert res.meta["warnings"] == []


def test_without_the_junction_split_a_T_is_one_region_flagged_merged_and_no_larger_than_its_voxels():
    table = _platelets(SCENES["T-junction"])
    res = segment(_image(table, BOX), threshold="midpoint", thickness_um=T, junctions=False, progress=False)
    t = res.table
    assert len(t) == 1 and t["merged"][0] == 1 and t["fit_ratio"][0] > 1 + FIT_TOLERANCE
    cylinder = np.pi * t["radius"] ** 2 * t["thickness"]
    assert cylinder[0] <= t["volume_um3"][0] * (1 + 1e-9)
    # the flag is a warning; the volume-preserving cylinder still sits where the T is not, so the table's
    # density profile exceeds the voxels' somewhere, and the density check says so
    assert any("not one whole disk" in w for w in res.meta["warnings"])
    assert res.meta["density_excess_max"] > 0.01
    assert any("density exceeds" in w for w in res.meta["warnings"])


def _wall():
    # a dense deposited wall: 30 platelets R ~ N(1.5, 0.2) µm, t 0.5 µm, normals x ± 15°, touching
    return deposited_packing("platelet", box_yz_um=(0.0, 9.0, 0.0, 9.0), n=30, radius_mean_um=1.5,
                             radius_sd_um=0.2, thickness_um=T, spread_deg=15.0, trials=64, seed=4)


def test_dense_deposited_wall_round_trip():
    table = _wall()
    x_top = table.meta["box_um"][1]
    box = (0.0, min(x_top, 9.0), 0.0, 9.0, 0.0, 9.0)
    edges = np.arange(0.0, box[1] + 1e-9, 1.0)
    core = table_density_profile(table, edges, axis="x", cross_section_um2=81.0)
    assert core[1:-1].mean() >= 0.3  # jammed-like: ≥ 0.3 solid inside the wall
    img = _image(table, box, halo=0.3)
    res = segment(img, progress=False)
    m = match_tables(table, res.table, box_um=box)
    plain = match_tables(table, segment(img, junctions=False, progress=False).table, box_um=box)
    assert m["n_true"] >= 20
    # measured 0.80 / 0.89 (0.67 / 0.69 before the face-plane split of stacks, 0.10 without the junction
    # split); what is left: platelets side by side in one layer, rim on rim, stay merged in pairs
    assert m["recall"] >= 0.75 and m["precision"] >= 0.8, m
    assert m["recall"] >= plain["recall"] + 0.4
    assert m["normal_err_median_deg"] <= 2.0
    assert density_profile_rms(table, res.table, box_um=box)["rms"] <= 0.05
    # the density check: the table's profile exceeds the voxels' by no more than the fit error
    assert res.meta["density_excess_max"] <= FIT_TOLERANCE * res.meta["voxel_density_max"] + 0.01
    assert not any("density exceeds" in w for w in res.meta["warnings"])


@pytest.mark.parametrize("angle_deg", [0.0, 90.0])
def test_cubes_with_edges_at_0_and_90_degrees_get_their_full_quaternion(angle_deg):
    a = np.radians(angle_deg) / 2  # rotation about z by angle_deg, and a second cube turned about x
    q = np.array([[np.cos(a), 0, 0, np.sin(a)], [np.cos(a), np.sin(a), 0, 0]])
    table = ParticleTable({"shape": "cube", "x": [1.6, 4.4], "y": [2.5, 2.5], "z": [2.5, 2.5], "radius": [0.9, 0.9],
                           "nx": [0, 0], "ny": [0, 0], "nz": [1, 1], "qw": q[:, 0], "qx": q[:, 1], "qy": q[:, 2],
                           "qz": q[:, 3]})
    img = _image(table, (0, 6, 0, 5, 0, 5), psf=0.05, snr=10)
    t = segment(img, shape="cube", threshold="midpoint", progress=False).table
    assert len(t) == 2 and {"qw", "qx", "qy", "qz"} <= set(t.columns)
    order = np.argsort(t["x"])
    for row, k in zip(order, range(2)):
        true_axes, found = table.rotation_matrices[k], t.rotation_matrices[row]
        for c in range(3):  # cube symmetry: each true face normal matches one found axis
            assert np.degrees(np.arccos(min(1.0, np.abs(found.T @ true_axes[:, c]).max()))) < 2.0
        assert t["radius"][row] == pytest.approx(0.9, rel=0.03)


def test_a_deposited_wall_of_touching_cubes_at_every_angle_comes_back_with_the_true_quaternions():
    # 16 cubes (half-edge 1 µm) dropped at isotropic orientations onto x = 0 (analysis.deposited_packing: touching,
    # never overlapping), 0.1 µm voxels, PSF 0.1 µm, SNR 5; the reference is the packing's own table
    table = deposited_packing("cube", box_yz_um=(0, 8, 0, 8), n=16, radius_mean_um=1.0, radius_sd_um=0.1,
                              orientation="isotropic", trials=8, seed=5)
    box = (0.0, table.meta["box_um"][1] + 0.3, 0.0, 8.0, 0.0, 8.0)
    img = _image(table, box, halo=0.3)
    res = segment(img, shape="cube", progress=False)
    assert res.meta["separation"] == "watershed"  # the cubes' default
    assert {"qw", "qx", "qy", "qz"} <= set(res.table.columns)
    m = match_tables(table, res.table, box_um=box)  # cubes: misorientation up to the cube's symmetry
    assert m["n_true"] >= 10
    # measured 1.00 / 1.00, misorientation median 0.21°, p90 0.48°, half-edge error 0.5 %
    assert m["recall"] >= 0.9 and m["precision"] >= 0.9, m
    assert m["normal_err_median_deg"] <= 2.0 and m["normal_err_p90_deg"] <= 5.0
    assert m["radius_err_median"] <= 0.03
    # the platelet separation (dips, thickness cuts) leaves touching cubes merged: measured recall 0
    assert match_tables(table, segment(img, shape="cube", separation="oriented", progress=False).table,
                        box_um=box)["recall"] <= 0.3


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_density_check_finds_a_table_that_sticks_out_of_its_voxels_along_any_axis(axis):
    # one platelet (R 2 µm, t 0.5 µm) lying across ``axis``, labelled from its exact voxelization; the table of
    # the same disk twice as thick holds twice the solid in the slabs across ``axis``: the check names that
    # axis, and the true table passes (its slabs hold what the voxels do, to the voxelization's error)
    from tomocompare._chunked import BlockGrid
    from tomocompare._physical_fit import DENSITY_SLACK, FIT_TOLERANCE, density_check

    n = {"x": (1, 0, 0), "y": (0, 1, 0), "z": (0, 0, 1)}[axis]
    true = _platelets([(3.0, 3.0, 3.0, 2.0, *n)])
    labels = voxelize(true, voxel_size=0.1, box_um=BOX, mode="labels")
    lab = np.asarray(labels.data)
    grid, zero = BlockGrid(lab.shape, None), np.zeros(1, bool)
    ok = density_check(true, lab, grid, zero, labels.voxel_size_um, labels.origin_um)
    assert ok["warning"] is None
    assert ok["density_excess_max"] <= FIT_TOLERANCE * ok["voxel_density_max"] + DENSITY_SLACK
    thick = _platelets([(3.0, 3.0, 3.0, 2.0, *n)], thickness=2 * T)
    bad = density_check(thick, lab, grid, zero, labels.voxel_size_um, labels.origin_um)
    assert bad["axis"] == axis and f"across {axis}" in bad["warning"]
    # the worst slabs are those across the disk: the thick table holds twice the disk's solid there
    assert bad["table_density_max"] == pytest.approx(2 * ok["table_density_max"], rel=0.02)


def test_the_demos_compact_wall_at_four_voxels_per_thickness_comes_back_platelet_by_platelet():
    # the demo's wall: the jam frame of `tomocompare demo` (the `small` preset at 10 µm/s, seed 1: 39 platelets,
    # R ~ N(4, 1) µm, t 1 µm, a compact wall of max density 0.64 with platelets touching at every angle), imaged
    # as the demo images it (0.25 µm voxels: 4 per thickness). Before the plane test of the orientation growth
    # 37 of 39 came back in 48 pieces (precision 0.77): platelets cut into two to four pieces where their normals
    # turn by more than 9° near rims and contacts
    from pathlib import Path

    from analysis import read_particles
    from tomocompare.demo import DEMO_IMAGING
    from tomocompare.segment import DENSITY_SLACK

    table = read_particles(Path(__file__).parent / "data" / "demo_jam_frame.csv")
    box = (0.0, 24.0, 0.0, 24.0, 0.0, 24.0)
    img = synthetic_tomogram(voxelize(table, voxel_size=0.25, box_um=box, mode="fraction"), seed=7, **DEMO_IMAGING)
    res = segment(img, progress=False)
    m = match_tables(table, res.table)
    assert m["n_true"] == 39
    assert m["recall"] >= 0.9 and m["precision"] >= 0.9, m  # measured 0.97 / 0.95
    d = density_profile_rms(table, res.table, box_um=box)
    assert d["max_found"] <= 1.0 and d["rms"] <= 0.03, d
    assert res.meta["density_excess_max"] <= FIT_TOLERANCE * res.meta["voxel_density_max"] + DENSITY_SLACK


def _voxel_disks(shape, h=0.1):
    """(disk(centre_zyx, normal_zyx, R, t) -> bool mask) on a grid of ``shape`` voxels of ``h`` µm."""
    grid = np.stack(np.meshgrid(*[(np.arange(n) + 0.5) * h for n in shape], indexing="ij"), axis=-1)

    def disk(c, n, radius, t=T):
        n = np.asarray(n, float) / np.linalg.norm(n)
        d = grid - np.asarray(c, float)
        a = d @ n
        return (np.abs(a) <= t / 2) & (np.linalg.norm(d - a[..., None] * n, axis=-1) <= radius)

    return disk, grid


def test_a_whole_disk_is_not_merged_with_a_part_of_a_tilted_neighbour_but_two_halves_are():
    from tomocompare._junctions import _merge_pieces

    vs = np.full(3, 0.1)
    disk, grid = _voxel_disks((60, 140, 120))
    a = disk((3.0, 6.0, 6.0), (1, 0, 0), 4.0)
    tilt = np.radians(6.0)
    # the far half of a small platelet tilted 6° beyond A's rim (its centroid on A's plane): parallel and
    # coplanar within the merge's tolerances, and the union is a fair disk (fit ratio 1.06)
    b = disk((3.0 + 0.96 * np.tan(tilt), 10.6, 6.0), (np.cos(tilt), np.sin(tilt), 0.0), 1.5) & ~a
    pieces = np.zeros(a.shape, np.uint32)
    pieces[a] = 1
    pieces[b & (grid[..., 1] > 10.6)] = 2
    assert _merge_pieces(pieces, 2, vs, T)[1] == 2
    halves = np.where(a, np.where(grid[..., 2] < 6.0, 1, 2), 0).astype(np.uint32)
    assert _merge_pieces(halves, 2, vs, T)[1] == 1


def test_a_fragment_takes_back_its_voxels_from_the_piece_that_grew_into_it():
    from tomocompare._pieces import reclaim_fragments

    vs = np.full(3, 0.1)
    disk, grid = _voxel_disks((60, 140, 120))
    a = disk((3.0, 6.0, 6.0), (1, 0, 0), 4.0)
    tilt = np.radians(12.0)
    # B rests on A's face near its rim, tilted 12°; A's piece ran on into B's half near A
    b = disk((3.0 + T, 9.0, 6.0), (np.cos(tilt), np.sin(tilt), 0.0), 1.5) & ~a
    pieces = np.zeros(a.shape, np.uint32)
    pieces[a | (b & (grid[..., 1] < 9.2))] = 1
    pieces[b & (grid[..., 1] >= 9.2)] = 2
    before = np.count_nonzero(pieces == 2)
    out, _ = reclaim_fragments(pieces.copy(), a | b, 2, vs, min_piece=600, slab_um=T, max_angle_deg=10.0)
    assert before < 0.5 * b.sum()
    # what stays with A is B's contact layer, as near A's plane as B's; the rest comes back, so that the
    # fragment is B again: its centroid near B's centre, and nothing of A
    assert np.count_nonzero((out == 2) & b) >= 0.75 * b.sum()
    assert not ((out == 2) & a).any()
    centre = grid[out == 2].mean(axis=0)
    assert np.linalg.norm(centre - (3.0 + T, 9.0, 6.0)) < 0.25 * 1.5


def test_the_middle_platelet_of_a_stack_takes_back_from_both_neighbours_what_their_growths_took():
    """B lies between A and C, offset 0.8 t from each and overlapping both in-plane (as the walls' soft bodies
    do). A's growth ran into B's lower half over A, C's into its upper half over C; what is left of B is two
    fragments, neither of which is a disk even with what lies on its own plane. Together they are."""
    from tomocompare._pieces import reclaim_fragments

    vs = np.full(3, 0.1)
    disk, grid = _voxel_disks((50, 130, 120))
    a = disk((2.0, 3.5, 6.0), (1, 0, 0), 2.5)
    b = disk((2.0 + 0.8 * T, 6.0, 6.0), (1, 0.02, 0), 2.0) & ~a
    c = disk((2.0 + 1.6 * T, 8.5, 6.0), (1, -0.05, 0), 2.5) & ~a & ~b
    height = grid[..., 0] - 2.0

    def over(y0, radius):
        return np.hypot(grid[..., 1] - y0, grid[..., 2] - 6.0) <= radius

    pieces = np.zeros(a.shape, np.uint32)
    pieces[a | (b & over(3.5, 2.6) & (height <= 0.8 * T))] = 1
    pieces[c | (b & over(8.5, 2.6) & (height >= 0.8 * T))] = 2
    rest = b & (pieces == 0)
    pieces[rest & (grid[..., 2] < 6.0)] = 3
    pieces[rest & (grid[..., 2] >= 6.0)] = 4
    assert np.count_nonzero(rest) < 0.75 * b.sum()
    out, k = reclaim_fragments(pieces.copy(), a | b | c, 4, vs, min_piece=600, slab_um=T, max_angle_deg=10.0)
    assert k == 3
    labels, counts = np.unique(out[b], return_counts=True)
    mine = labels[np.argmax(counts)]
    assert counts.max() >= 0.75 * b.sum()
    assert not ((out == mine) & ~b).any()


def test_touching_pairs_are_every_pair_of_6_neighbours_across_block_faces(rng):
    """The pairs of different labels that share a face, found block by block (cores + 1 voxel), are those of
    the whole volume: every (a < b) once, none across the background."""
    from tomocompare._chunked import BlockGrid
    from tomocompare._pieces import touching_pairs

    lab = rng.integers(0, 9, (17, 13, 21)).astype(np.uint32) * (rng.random((17, 13, 21)) < 0.6)
    want = set()
    for ax in range(3):
        lo = np.moveaxis(lab, ax, 0)[:-1].ravel()
        hi = np.moveaxis(lab, ax, 0)[1:].ravel()
        keep = (lo > 0) & (hi > 0) & (lo != hi)
        want |= set(zip(np.minimum(lo, hi)[keep].tolist(), np.maximum(lo, hi)[keep].tolist()))
    grid = BlockGrid(lab.shape, 5)
    got = touching_pairs(lab, grid, np.zeros(grid.n_blocks, bool))
    assert got.dtype == np.int64 and got.tolist() == sorted(map(list, want))
