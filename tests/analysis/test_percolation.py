"""Networks of touching particles and connected regions (references: hand-built geometry, scipy)."""

import numpy as np
import pytest
from scipy import ndimage

from analysis import InputError, ParticleTable, contact_pairs, table_networks, volume_networks


def _spheres(xs, r=1.0, y=5.0, z=5.0):
    xs = np.asarray(xs, float)
    n = xs.size
    return ParticleTable(dict(shape="sphere", x=xs, y=np.full(n, y), z=np.full(n, z), radius=np.full(n, r),
                              nx=np.ones(n), ny=np.zeros(n), nz=np.zeros(n)))


def test_chain_of_spheres_spans_and_tolerance_decides_contact():
    # spheres of radius 1 at gaps of 0.05 µm: touching at tolerance 0.1, not at 0.01
    xs = 1.0 + np.arange(10) * 2.05
    t = _spheres(xs)
    box = (0.0, xs[-1] + 1.0, 0, 10, 0, 10)
    net = table_networks(t, box_um=box, contact_tolerance_um=0.1)
    assert net["n_clusters"] == 1 and net["largest_cluster_fraction"] == 1.0
    assert net["spans"] == {"x": True, "y": False, "z": False}
    assert net["n_contacts"] == 9
    net = table_networks(t, box_um=box, contact_tolerance_um=0.01)
    assert net["n_clusters"] == 10 and net["largest_cluster_fraction"] == pytest.approx(0.1)
    assert not net["spans"]["x"]


def test_networks_labels_by_size_and_volume_fraction():
    r = np.array([1, 1, 1, 3, 1, 1.0])  # groups {0,1,2}, {3}, {4,5}
    t = _spheres([1.0, 3.0, 5.0, 15.0, 30.0, 32.0]).with_columns(radius=r, thickness=2 * r)
    net = table_networks(t, contact_tolerance_um=0.05)
    np.testing.assert_array_equal(net["labels"], [1, 1, 1, 3, 2, 2])
    assert net["labels"].dtype == np.uint32
    vol = t.volumes_um3
    assert net["largest_cluster_fraction"] == pytest.approx(0.5)
    assert net["largest_cluster_volume_fraction"] == pytest.approx(vol[3] / vol.sum())


def test_platelets_touch_by_exact_shape_not_bounding_sphere():
    # two parallel coaxial disks (r = 4, t = 1) stacked along their normal with a 0.5 µm gap:
    # bounding spheres overlap heavily, the bodies do not
    t = ParticleTable(dict(shape="platelet", x=[0, 1.5], y=[0, 0], z=[0, 0], radius=[4, 4], thickness=[1, 1],
                           nx=[1, 1], ny=[0, 0], nz=[0, 0]))
    assert contact_pairs(t, contact_tolerance_um=0.1).shape == (0, 2)
    assert contact_pairs(t, contact_tolerance_um=0.6).shape == (1, 2)
    with pytest.raises(InputError, match="tolerance"):
        contact_pairs(t, contact_tolerance_um=-1)


def test_connectivity_of_diagonal_voxels():
    m = np.zeros((3, 3, 3), bool)
    m[0, 0, 0] = m[1, 1, 0] = True  # edge neighbours (share an edge)
    m[2, 2, 1] = True  # corner neighbour of (1,1,0)
    assert volume_networks(m, connectivity=6)["n_clusters"] == 3
    assert volume_networks(m, connectivity=18)["n_clusters"] == 2
    assert volume_networks(m, connectivity=26)["n_clusters"] == 1
    with pytest.raises(InputError, match="connectivity"):
        volume_networks(m, connectivity=8)


def test_spanning_per_axis_and_labels_equal_scipy(rng):
    m = np.zeros((10, 12, 14), bool)
    m[5, 6, :] = True  # a rod along x
    net = volume_networks(m, connectivity=6)
    assert net["spans"] == {"x": True, "y": False, "z": False}
    mask = rng.random((40, 40, 40)) < 0.25
    for conn, rank in ((6, 1), (18, 2), (26, 3)):
        ref, n = ndimage.label(mask, structure=ndimage.generate_binary_structure(3, rank))
        net = volume_networks(mask, connectivity=conn)
        assert net["n_clusters"] == n
        np.testing.assert_array_equal(net["labels"], ref)


def test_empty_and_one_particle():
    net = volume_networks(np.zeros((4, 4, 4), bool))
    assert net["n_clusters"] == 0 and net["largest_cluster_fraction"] is None
    net = table_networks(_spheres([5.0]), box_um=(0, 10, 0, 10, 0, 10))
    assert net["n_clusters"] == 1 and net["largest_cluster_fraction"] == 1.0
    assert net["spans"] == {"x": False, "y": False, "z": False}


def test_periodic_axes_link_particles_through_the_box_faces():
    """A ring of spheres (r = 1, gaps 0.05 µm) wrapped around a periodic y: 5 spheres in a 10.25 µm box, the
    last one 0.05 µm from the first through the y faces. Open box: a chain of 5 with 4 contacts; periodic
    y: 5 contacts (the ring closes), still one network; a sphere across the z faces only touches when z
    is periodic too."""
    ys = 1.0 + np.arange(5) * 2.05
    box = (0.0, 10.0, 0.0, 10.25, 0.0, 10.0)
    t = _spheres(np.full(5, 5.0), y=0.0).with_columns(y=ys)
    assert len(contact_pairs(t, contact_tolerance_um=0.1)) == 4
    ring = contact_pairs(t, contact_tolerance_um=0.1, box_um=box, periodic=("y",))
    assert len(ring) == 5 and [0, 4] in ring.tolist()
    pair = _spheres([5.0, 5.0], y=5.0).with_columns(z=np.array([0.98, 9.0]))  # 0.02 µm apart through z
    assert table_networks(pair, box_um=box, contact_tolerance_um=0.1, periodic=("y",))["n_clusters"] == 2
    net = table_networks(pair, box_um=box, contact_tolerance_um=0.1, periodic=("y", "z"))
    assert net["n_clusters"] == 1 and net["n_contacts"] == 1
