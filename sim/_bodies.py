"""Rigid bodies made of spheres: platelets (one-layer disks), cubes (cubic lattices), single spheres.

Every body is a set of spheres of diameter σ on a square/cubic lattice of
spacing σ, held rigid in LAMMPS. Body frame: the centre of mass at the origin,
the platelet normal (or one cube face normal) along body z, so a body's
orientation is one quaternion (w, x, y, z), body → lab, as in :mod:`analysis`.

Sizes, following the study (LAMMPS regions filled with spheres): a platelet of
radius r holds the lattice sites with in-plane distance ≤ r from its axis, so
its sphere count ≈ π r²/σ² and its table volume π r² t (t = σ) matches the
solid it stands for; a cube of ``k`` spheres per edge has half-edge kσ/2.
The spheres of a platelet lie inside a disk of radius r + σ/2 and thickness σ
(the *envelope*), those of a cube inside its cube; initial placement keeps the
envelopes apart, so no two spheres of different bodies overlap at step 0.
"""

from __future__ import annotations

import numpy as np

from analysis import InputError, ParticleTable, normal_to_quaternion, random_packing

__all__ = ["platelet_offsets_um", "cube_offsets_um", "body_offsets_um", "place_bodies", "sphere_positions_um",
           "min_interbody_distance_um", "body_poses", "periodic_tree", "minimum_image", "ghost_extent_um"]


def platelet_offsets_um(radius_um: float, sigma_um: float = 1.0) -> np.ndarray:
    """Sphere centres of a platelet in its body frame, shape (k, 3), µm (z = 0 plane, square lattice)."""
    m = int(np.floor(radius_um / sigma_um))
    i, j = np.meshgrid(np.arange(-m, m + 1), np.arange(-m, m + 1), indexing="ij")
    keep = (i**2 + j**2) * sigma_um**2 <= radius_um**2 * (1 + 1e-12)
    pts = np.stack([i[keep], j[keep], np.zeros(keep.sum())], axis=1) * sigma_um
    return pts.astype(np.float64)


def cube_offsets_um(n_per_edge: int, sigma_um: float = 1.0) -> np.ndarray:
    """Sphere centres of a cube of ``n_per_edge``³ spheres, centred, shape (n³, 3), µm."""
    a = (np.arange(n_per_edge) - (n_per_edge - 1) / 2) * sigma_um
    x, y, z = np.meshgrid(a, a, a, indexing="ij")
    return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)


def body_offsets_um(shape: str, radius_um: float, sigma_um: float = 1.0) -> np.ndarray:
    """Body-frame sphere centres of one body of the particle table's ``shape`` and ``radius``."""
    if shape == "platelet":
        return platelet_offsets_um(radius_um, sigma_um)
    if shape == "cube":
        return cube_offsets_um(int(round(2 * radius_um / sigma_um)), sigma_um)
    return np.zeros((1, 3))


def _explicit_bodies(scene) -> ParticleTable:
    p = scene.params
    sigma = p["model"]["sphere_diameter_um"]
    rows = {k: [] for k in ("shape", "x", "y", "z", "radius", "thickness", "nx", "ny", "nz")}
    for i, b in enumerate(p["bodies"]):
        shape, r = b["shape"], b["radius_um"]
        if shape == "sphere" and abs(r - sigma / 2) > 1e-9:
            raise InputError(f"[[bodies]] #{i + 1} radius_um: a sphere body is one sphere of radius σ/2 = {sigma / 2}")
        if shape == "cube" and abs(round(2 * r / sigma) - 2 * r / sigma) > 1e-9:
            raise InputError(f"[[bodies]] #{i + 1} radius_um: a cube's half-edge must be a multiple of σ/2")
        rows["shape"].append(shape)
        for k, v in zip("xyz", b["center_um"]):
            rows[k].append(v)
        rows["radius"].append(r)
        rows["thickness"].append(sigma if shape == "platelet" else 2 * r)
        for k, v in zip(("nx", "ny", "nz"), b["normal"]):
            rows[k].append(v)
    t = ParticleTable(rows)
    q = normal_to_quaternion(t.normals)
    return t.with_columns(qw=q[:, 0], qx=q[:, 1], qy=q[:, 2], qz=q[:, 3])


def place_bodies(scene) -> tuple[ParticleTable, tuple]:
    """Initial bodies: explicit ones, or a random, non-overlapping, isotropic packing.

    The packing is random sequential addition (:func:`analysis.random_packing`)
    of the bodies' envelopes in a *dilute* box, the final box scaled about its
    centre by ``c = max(1, (φ_envelope / dilute_fraction)^(1/3))``; the runner
    then compresses it to the final box (as the study did). RSA of thin disks
    jams near 14 % (envelope fraction) in the study's box, which is why the
    18 vol.% cases cannot be placed directly.

    Returns
    -------
    table : ParticleTable
        Bodies with quaternions (``radius`` the platelet radius r, cube half-edge, sphere radius).
    dilute_box_um : (x0, x1, y0, y1, z0, z1)
        The box they were placed in (equal to the final box when ``c = 1``).
    """
    p = scene.params
    if p["bodies"] is not None:
        return _explicit_bodies(scene), scene.box_um
    pa, sigma = p["particles"], p["model"]["sphere_diameter_um"]
    lx, ly, lz = scene.box_size_um
    volume = lx * ly * lz
    shape = pa["shape"]
    if shape == "platelet":
        mean_vol = np.pi * pa["thickness_um"] * (pa["radius_mean_um"] ** 2 + pa["radius_sd_um"] ** 2)
        env_ratio = ((pa["radius_mean_um"] + sigma / 2) ** 2 + pa["radius_sd_um"] ** 2) / (
            pa["radius_mean_um"] ** 2 + pa["radius_sd_um"] ** 2)
    elif shape == "cube":
        mean_vol, env_ratio = (pa["cube_spheres"] * sigma) ** 3, 1.0
    else:
        mean_vol, env_ratio = np.pi / 6 * sigma**3, 1.0
    n = pa["n"] if pa["n"] is not None else int(round(pa["volume_fraction"] * volume / mean_vol))
    phi_env = n * mean_vol * env_ratio / volume
    c = max(1.0, (phi_env / p["initial"]["dilute_fraction"]) ** (1.0 / 3.0))
    centre = np.array([lx, ly, lz]) / 2
    half = np.array([lx, ly, lz]) * c / 2
    dilute = tuple(float(v) for v in np.ravel(np.column_stack([centre - half, centre + half])))
    rng = np.random.default_rng(scene.seed)
    if shape == "platelet":
        # the envelope (r + σ/2, thickness σ) is placed; drawn r below radius_min_um are dropped
        env = random_packing("platelet", box_um=dilute, n=n, radius_mean_um=pa["radius_mean_um"] + sigma / 2,
                             radius_sd_um=pa["radius_sd_um"], thickness_um=sigma, seed=rng)
        r = env["radius"] - sigma / 2
        keep = r >= pa["radius_min_um"]
        t = env.select(keep)
        t = t.with_columns(radius=r[keep], thickness=np.full(int(keep.sum()), pa["thickness_um"]),
                           qw=t["qw"], qx=t["qx"], qy=t["qy"], qz=t["qz"])
    elif shape == "cube":
        t = random_packing("cube", box_um=dilute, n=n, radius_mean_um=pa["cube_spheres"] * sigma / 2,
                           radius_sd_um=0.0, seed=rng)
    else:
        t = random_packing("sphere", box_um=dilute, n=n, radius_mean_um=sigma / 2, radius_sd_um=0.0, seed=rng)
    t = ParticleTable({**t.to_dict(), "id": np.arange(len(t))}, meta={"dilute_box_um": list(dilute),
                                                                       "dilute_factor": c})
    return t, dilute


def sphere_positions_um(table: ParticleTable, offsets: list[np.ndarray]) -> np.ndarray:
    """Lab positions of every body's spheres, concatenated in body order, shape (Σk, 3), µm."""
    rot = table.rotation_matrices
    c = table.centers_um
    return np.concatenate([c[i] + offsets[i] @ rot[i].T for i in range(len(table))]) if len(table) else np.zeros((0, 3))


def periodic_tree(x_um: np.ndarray, period_um=None):
    """A cKDTree of ``x_um`` with the minimum-image distance along the axes of finite ``period_um`` (a
    3-vector, ``inf`` for an open axis; None: no periodic axis), and the coordinates it holds."""
    from scipy.spatial import cKDTree

    if period_um is None:
        return cKDTree(x_um), x_um
    period = np.asarray(period_um, dtype=float)
    lo = x_um.min(axis=0) if len(x_um) else np.zeros(3)
    span = (x_um.max(axis=0) - lo) if len(x_um) else np.ones(3)
    box = np.where(np.isfinite(period), period, 4.0 * span + 10.0)  # open axis: a period no pair can wrap
    y = np.where(np.isfinite(period), np.mod(x_um, box), x_um - lo + span + 1.0)
    y = np.where(y >= box, 0.0, y)  # mod can round up to the period itself
    return cKDTree(y, boxsize=box), y


def minimum_image(d_um: np.ndarray, period_um=None) -> np.ndarray:
    """Separation vectors ``d_um`` (…, 3) reduced to their nearest periodic image along finite periods."""
    if period_um is None:
        return d_um
    period = np.asarray(period_um, dtype=float)
    fin = np.isfinite(period)
    out = np.array(d_um, dtype=float, copy=True)
    out[..., fin] -= period[fin] * np.round(out[..., fin] / period[fin])
    return out


def min_interbody_distance_um(x_um: np.ndarray, body_of_atom: np.ndarray, r_max_um: float, period_um=None):
    """Closest approach of spheres of different bodies (up to ``r_max_um``), across periodic axes when
    ``period_um`` gives them (:func:`periodic_tree`).

    Returns
    -------
    d_min : float
        Smallest centre distance, µm (``inf`` when none is within ``r_max_um``).
    pairs : ndarray, shape (m, 2)
        Atom index pairs of different bodies closer than ``r_max_um``.
    """
    if len(x_um) < 2:
        return float("inf"), np.zeros((0, 2), dtype=np.int64)
    pairs = periodic_tree(x_um, period_um)[0].query_pairs(r_max_um, output_type="ndarray")
    if pairs.size == 0:
        return float("inf"), pairs
    pairs = pairs[body_of_atom[pairs[:, 0]] != body_of_atom[pairs[:, 1]]]
    if pairs.size == 0:
        return float("inf"), pairs
    d = np.linalg.norm(minimum_image(x_um[pairs[:, 0]] - x_um[pairs[:, 1]], period_um), axis=1)
    return float(d.min()), pairs


def body_poses(x_um: np.ndarray, starts: np.ndarray, counts: np.ndarray, offsets_flat: np.ndarray):
    """Centres and rotations of rigid bodies from their sphere positions (Kabsch fit, vectorised).

    Parameters
    ----------
    x_um : ndarray, shape (N, 3)
        Sphere positions, bodies contiguous.
    starts, counts : ndarray, shape (B,)
        First sphere index and sphere count of each body.
    offsets_flat : ndarray, shape (N, 3)
        Body-frame offsets of each sphere (centred per body).

    Returns
    -------
    centres : ndarray, shape (B, 3)
    rotations : ndarray, shape (B, 3, 3)
        Body → lab rotation matrices (proper, det +1).
    """
    centres = np.add.reduceat(x_um, starts, axis=0) / counts[:, None]
    rel = x_um - np.repeat(centres, counts, axis=0)
    h = np.add.reduceat(offsets_flat[:, :, None] * rel[:, None, :], starts, axis=0)  # Σ b ⊗ a
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.einsum("bij,bjk->bik", vt.transpose(0, 2, 1), u.transpose(0, 2, 1))))
    d[d == 0] = 1.0
    dm = np.zeros_like(h)
    dm[:, 0, 0] = 1.0
    dm[:, 1, 1] = 1.0
    dm[:, 2, 2] = d
    rot = np.einsum("bji,bjk,blk->bil", vt, dm, u)  # V diag(1,1,d) Uᵀ
    single = counts == 1
    if single.any():
        rot[single] = np.eye(3)
    return centres, rot


def ghost_extent_um(offsets_um: np.ndarray, starts: np.ndarray, counts: np.ndarray) -> float:
    """The ghost distance ``rigid/small`` needs: a bound on the distance from a body's owning atom to any of
    its atoms (µm).

    ``rigid/small`` keeps a body's data with the atom nearest the body's centre and reaches the others
    through ghost atoms, so the ghost cutoff must span that distance (LAMMPS prints it as "max distance from
    body owner to body atom"). For each body it is at most the nearest sphere's distance from the centre
    plus the farthest one's (triangle inequality); the maximum over the bodies. Each MPI rank then keeps
    ghosts of a slab this thick, not of a body's whole diameter plus the pair cutoff: 2 ranks move about
    half as many ghost atoms.

    Parameters
    ----------
    offsets_um : ndarray, shape (n_atoms, 3)
        Each sphere's offset from its body's centre of mass.
    starts, counts : ndarray of int
        Each body's first sphere and number of spheres.
    """
    if len(counts) == 0:
        return 0.0
    r = np.linalg.norm(offsets_um, axis=1)
    return float(np.max(np.maximum.reduceat(r, starts) + np.minimum.reduceat(r, starts)))
