"""Networks of touching particles and connected regions of a solid volume.

Tables: two particles touch when their bodies are closer than ``contact_tolerance_um``. Candidate
pairs come from a k-d tree on the centres (bounding spheres, :func:`analysis.overlaps`), then the
exact convex distance test (GJK on the true cylinder/cube/sphere shapes) decides; networks are the
connected components of the contact graph (scipy.sparse.csgraph, a union–find). The default
tolerance, 0.1 µm = σ/10 of the model's 1 µm spheres, counts as touching two bodies held apart by
the steep ε(σ/r)¹² repulsion (its range at thermal energies is a few % of σ) and nothing farther.

Volumes: connected regions of the solid with 6 (faces), 18 (faces + edges) or 26 (faces + edges +
corners) connectivity, as Fiji's *Find Connected Regions*: ``scipy.ndimage.label`` with
``generate_binary_structure(3, 1 | 2 | 3)``.

Spanning along an axis: one network touches both faces of the box (tables: a particle's extent
along the axis reaches within the tolerance of the face; volumes: a label present in the first and
the last voxel layer).
"""

from __future__ import annotations

import numpy as np

from ._convex import overlaps
from ._density import AXES, axis_extent
from ._errors import InputError
from ._table import ParticleTable

__all__ = ["CONNECTIVITY", "contact_pairs", "table_networks", "volume_networks", "network_summary",
           "DEFAULT_CONTACT_TOLERANCE_UM"]

#: Connectivity → rank of ``scipy.ndimage.generate_binary_structure(3, rank)``.
CONNECTIVITY = {6: 1, 18: 2, 26: 3}
DEFAULT_CONTACT_TOLERANCE_UM = 0.1


def contact_pairs(table, *, contact_tolerance_um: float = DEFAULT_CONTACT_TOLERANCE_UM, box_um=None,
                  periodic=()) -> np.ndarray:
    """Row pairs (M, 2), ``i < j``, of particles closer than ``contact_tolerance_um`` (µm).

    ``periodic`` names the axes (``"y"``, ``"z"``) along which ``box_um`` is periodic: particles then also
    touch through its faces (the nearest image of each pair; centres inside the box)."""
    if not np.isfinite(contact_tolerance_um) or contact_tolerance_um < 0:
        raise InputError(f"contact tolerance must be ≥ 0 µm, got {contact_tolerance_um!r}")
    gap = float(contact_tolerance_um)
    if not periodic or len(table) < 2:
        return overlaps(table, gap_um=gap)
    if box_um is None:
        raise InputError("periodic contacts need the box")
    box = np.asarray(box_um, dtype=float).reshape(3, 2)
    axes = [AXES.index(a) for a in periodic]
    c = table.centers_um
    reach = 2 * float(table.bounding_radius_um.max()) + gap  # farther from a face, nothing touches through it
    rows, shifted = [np.arange(len(table))], [c]
    for combo in np.ndindex(*(3,) * len(axes)):  # every image: -1, 0, +1 period along each periodic axis
        step = np.array(combo) - 1
        if not step.any():
            continue
        shift = np.zeros(3)
        near = np.ones(len(table), bool)
        for a, k in zip(axes, step):
            length = box[a, 1] - box[a, 0]
            shift[a] = k * length
            near &= (c[:, a] > box[a, 1] - reach) if k < 0 else (c[:, a] < box[a, 0] + reach) if k > 0 else True
        idx = np.nonzero(near)[0]
        rows.append(idx)
        shifted.append(c[idx] + shift)
    rows = np.concatenate(rows)
    if len(rows) == len(table):
        return overlaps(table, gap_um=gap)
    cols = {k: v[rows] for k, v in table.to_dict().items()}
    cols.update(zip(AXES, np.concatenate(shifted).T), id=np.arange(len(rows)))  # images: ids of their own
    images = ParticleTable(cols)
    pairs = overlaps(images, gap_um=gap)
    pairs = pairs[(pairs[:, 0] < len(table)) | (pairs[:, 1] < len(table))]  # at least one original
    pairs = np.sort(rows[pairs], axis=1)
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]  # a particle touching its own image: not a contact
    return np.unique(pairs, axis=0) if len(pairs) else pairs.reshape(0, 2)


def network_summary(sizes, volumes, spans, labels, n_pairs=None):
    """The summary of connected networks (the dict :func:`volume_networks` returns) from per-network sizes
    (counts), volumes, the spans per axis and the labels; for callers that label in blocks."""
    total_n = sizes.sum()
    total_v = volumes.sum()
    big = int(np.argmax(volumes if sizes.size else [0])) if sizes.size else None
    by_count = int(np.argmax(sizes)) if sizes.size else None
    out = dict(
        n_clusters=int(sizes.size),
        largest_cluster_fraction=float(sizes[by_count] / total_n) if sizes.size else None,
        largest_cluster_volume_fraction=float(volumes[big] / total_v) if sizes.size and total_v > 0 else None,
        spans=spans,
        labels=labels,
    )
    if n_pairs is not None:
        out["n_contacts"] = int(n_pairs)
    return out


def table_networks(table, *, box_um=None, contact_tolerance_um: float = DEFAULT_CONTACT_TOLERANCE_UM,
                   periodic=()) -> dict:
    """Networks of touching particles.

    Parameters
    ----------
    table : ParticleTable
    box_um : (x0, x1, y0, y1, z0, z1), optional
        Box whose faces define spanning; default the particles' bounds (then the networks holding
        the extreme particles span by construction).
    contact_tolerance_um : float
        Bodies closer than this (µm) touch.
    periodic : sequence of str
        Axes along which ``box_um`` is periodic (a run's ``periodic_axes``): contacts through those faces
        count (:func:`contact_pairs`).

    Returns
    -------
    dict
        ``labels`` (uint32 (N,), network id 1..K per particle, ids by decreasing size),
        ``n_clusters``, ``largest_cluster_fraction`` (by count), ``largest_cluster_volume_fraction``,
        ``spans`` {x, y, z: bool}, ``n_contacts``. Empty table: counts 0, fractions None.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(table)
    if n == 0:
        return network_summary(np.zeros(0), np.zeros(0), {a: False for a in AXES}, np.zeros(0, np.uint32))
    pairs = contact_pairs(table, contact_tolerance_um=contact_tolerance_um, box_um=box_um, periodic=periodic)
    graph = coo_matrix((np.ones(len(pairs), np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    k, comp = connected_components(graph, directed=False)
    sizes = np.bincount(comp, minlength=k)
    vols = np.bincount(comp, weights=table.volumes_um3, minlength=k)
    order = np.argsort(-sizes, kind="stable")
    rank = np.empty(k, np.int64)
    rank[order] = np.arange(k)
    labels = (rank[comp] + 1).astype(np.uint32)
    sizes, vols = sizes[order], vols[order]
    c = table.centers_um
    if box_um is None:
        lo_all = np.stack([c[:, a] - axis_extent(table, a) for a in range(3)], axis=1)
        hi_all = np.stack([c[:, a] + axis_extent(table, a) for a in range(3)], axis=1)
        box = np.column_stack([lo_all.min(axis=0), hi_all.max(axis=0)]).reshape(-1)
    else:
        box = np.asarray(box_um, dtype=float).reshape(-1)
        if box.size != 6:
            raise InputError(f"box must be (x0, x1, y0, y1, z0, z1), got {box_um!r}")
    spans = {}
    tol = max(float(contact_tolerance_um), 1e-9)
    for a, name in enumerate(AXES):
        ext = axis_extent(table, a)
        low = c[:, a] - ext <= box[2 * a] + tol
        high = c[:, a] + ext >= box[2 * a + 1] - tol
        spans[name] = bool(np.intersect1d(labels[low], labels[high]).size)
    return network_summary(sizes, vols, spans, labels, len(pairs))


def volume_networks(mask, *, connectivity: int = 26, weights=None) -> dict:
    """Connected regions of a solid mask.

    Parameters
    ----------
    mask : ndarray, shape (nz, ny, nx)
        Solid where non-zero.
    connectivity : {6, 18, 26}
    weights : ndarray, shape (nz, ny, nx), optional
        Solid amount per voxel for the volume fraction (default: 1 per solid voxel).

    Notes
    -----
    Peak memory ≈ the mask + 4 bytes a voxel (int32 labels, viewed as uint32) + the bincount.

    Returns
    -------
    dict
        ``labels`` (uint32 array, shape of ``mask``, 0 background, ids in scan order as
        ``scipy.ndimage.label``), ``n_clusters``, ``largest_cluster_fraction`` (largest region's
        share of the solid voxels), ``largest_cluster_volume_fraction`` (of the weights),
        ``spans`` {x, y, z}.
    """
    from scipy import ndimage

    if connectivity not in CONNECTIVITY:
        raise InputError(f"connectivity must be one of {sorted(CONNECTIVITY)}, got {connectivity!r}")
    mask = np.asarray(mask)
    if mask.ndim != 3:
        raise InputError(f"mask must be 3D (z, y, x), got shape {mask.shape}")
    structure = ndimage.generate_binary_structure(3, CONNECTIVITY[connectivity])
    labels = np.empty(mask.shape, dtype=np.int32)
    k = ndimage.label(mask, structure=structure, output=labels)
    labels = labels.view(np.uint32)
    flat = labels.reshape(-1)
    sizes = np.bincount(flat, minlength=k + 1)[1:]
    vols = sizes.astype(float) if weights is None else np.bincount(
        flat, weights=np.asarray(weights, dtype=float).reshape(-1), minlength=k + 1)[1:]
    spans = {}
    for name, arr_axis in zip(AXES, (2, 1, 0)):
        first = np.unique(np.take(labels, 0, axis=arr_axis))
        last = np.unique(np.take(labels, -1, axis=arr_axis))
        common = np.intersect1d(first, last)
        spans[name] = bool((common > 0).any())
    return network_summary(sizes, vols, spans, labels)
