"""Synthetic particle sets: random sequential addition (RSA) of non-overlapping bodies in a box, and
ballistic deposition of bodies onto a plane (dense, touching, jammed-like walls)."""

from __future__ import annotations


from ._numba import njit
import numpy as np

from ._convex import SHAPE_CODES, _gjk
from ._errors import InputError
from ._geometry import normal_to_quaternion, quaternion_to_matrix, random_quaternions
from ._progress import progress
from ._table import SHAPES, ParticleTable

__all__ = ["random_packing", "deposited_packing"]

_AXES = {"x": 0, "y": 1, "z": 2}


def _check_box(box_um):
    box = np.asarray(box_um, dtype=float).reshape(-1)
    if box.size != 6 or not np.all(np.isfinite(box)):
        raise InputError(f"box must be 6 finite numbers (x0 x1 y0 y1 z0 z1) in µm, got {box_um!r}")
    lo, hi = box[0::2], box[1::2]
    if np.any(hi <= lo):
        raise InputError(f"box upper bounds must exceed lower bounds, got {tuple(box)}")
    return lo, hi


def _orientations(rng, n, shape, orientation, axis, spread_deg):
    if orientation == "isotropic":
        return random_quaternions(rng, n)
    if orientation != "aligned":
        raise InputError(f"orientation must be 'isotropic' or 'aligned', got {orientation!r}")
    # normal along the wall-normal axis, tilted by a Gaussian angle of sd spread_deg, random azimuth,
    # random spin about the normal (matters for cubes only)
    tilt = np.deg2rad(np.abs(rng.normal(0.0, spread_deg, n))) if spread_deg > 0 else np.zeros(n)
    phi = rng.uniform(0, 2 * np.pi, n)
    e = np.eye(3)[_AXES[axis]]
    u = np.eye(3)[(_AXES[axis] + 1) % 3]
    w = np.cross(e, u)
    normals = (np.cos(tilt)[:, None] * e + np.sin(tilt)[:, None] * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * w))
    q = normal_to_quaternion(normals)
    if shape == "cube" and spread_deg > 0:
        spin = rng.uniform(0, 2 * np.pi, n)
        qs = np.stack([np.cos(spin / 2), np.zeros(n), np.zeros(n), np.sin(spin / 2)], axis=1)  # about body z
        w1, x1, y1, z1 = q.T
        w2, x2, y2, z2 = qs.T
        q = np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                      w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=1)
    return q


def random_packing(shape: str, *, box_um, n: int | None = None, volume_fraction: float | None = None,
                   radius_mean_um: float = 4.0, radius_sd_um: float = 1.0, thickness_um: float = 1.0,
                   orientation: str = "isotropic", axis: str = "x", spread_deg: float = 0.0,
                   min_gap_um: float = 0.0, max_attempts: int = 2000, seed=None) -> ParticleTable:
    """Random sequential addition of non-overlapping particles inside a box.

    Sizes are drawn first (Gaussian radius, truncated below at
    ``max(radius_mean_um / 4, thickness_um / 2)`` by redrawing), sorted largest
    first, then each body is tried at up to ``max_attempts`` uniform positions
    with its bounding sphere inside the box; a position is accepted when the
    body is farther than ``min_gap_um`` from every placed body (exact convex
    test, GJK). The particle count comes from ``n``, or from
    ``volume_fraction`` (bodies are drawn until their summed volume reaches
    ``volume_fraction × box volume``).

    Parameters
    ----------
    shape : {"platelet", "cube", "sphere"}
        Platelet: disk of ``radius`` and ``thickness_um``. Cube: half-edge ``radius``. Sphere: ``radius``.
    box_um : (x0, x1, y0, y1, z0, z1)
        Box in µm.
    n, volume_fraction : int or float
        Exactly one of them.
    radius_mean_um, radius_sd_um : float
        Gaussian size distribution, µm (sd 0 for monodisperse).
    thickness_um : float
        Platelet thickness, µm (ignored for cubes and spheres).
    orientation : {"isotropic", "aligned"}
        Uniform random rotations, or normals along ``axis`` with a Gaussian tilt of sd ``spread_deg``.
    seed : int or numpy Generator, optional

    Returns
    -------
    ParticleTable
        With quaternions; ``meta`` holds ``box_um``, the requested and achieved volume fraction and the seed.

    Raises
    ------
    InputError
        Bad arguments, or a body that finds no free position in ``max_attempts`` tries
        (the target fraction is beyond what RSA reaches: build dilute and compress instead).
    """
    if shape not in SHAPES:
        raise InputError(f"shape must be one of {list(SHAPES)}, got {shape!r}")
    if axis not in _AXES:
        raise InputError(f"axis must be one of {list(_AXES)}, got {axis!r}")
    if (n is None) == (volume_fraction is None):
        raise InputError("give exactly one of n and volume_fraction")
    if radius_mean_um <= 0 or radius_sd_um < 0 or thickness_um <= 0 or min_gap_um < 0:
        raise InputError("sizes must be positive (radius_mean_um, thickness_um) and non-negative (sd, gap)")
    lo, hi = _check_box(box_um)
    box_volume = float(np.prod(hi - lo))
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    r_min = max(radius_mean_um / 4, thickness_um / 2 if shape == "platelet" else 0.0)

    def draw(k):
        r = rng.normal(radius_mean_um, radius_sd_um, k)
        bad = r < r_min
        while bad.any():
            r[bad] = rng.normal(radius_mean_um, radius_sd_um, int(bad.sum()))
            bad = r < r_min
        return r

    def vol(r):
        return {"platelet": np.pi * r**2 * thickness_um, "cube": (2 * r) ** 3, "sphere": 4 / 3 * np.pi * r**3}[shape]

    if n is not None:
        if n < 0:
            raise InputError(f"n must be >= 0, got {n}")
        radii = draw(int(n))
    else:
        if not 0 <= volume_fraction < 1:
            raise InputError(f"volume_fraction must be in [0, 1), got {volume_fraction}")
        target, radii = volume_fraction * box_volume, np.zeros(0)
        while vol(radii).sum() < target:
            radii = np.append(radii, draw(max(1, int((target - vol(radii).sum()) / vol(np.array([radius_mean_um]))[0]))))
        radii = radii[: int(np.searchsorted(np.cumsum(vol(radii)), target)) + 1]
    radii = np.sort(radii)[::-1]
    n_total = radii.size
    thickness = np.full(n_total, thickness_um) if shape == "platelet" else 2 * radii
    quats = _orientations(rng, n_total, shape, orientation, axis, spread_deg)
    rots = quaternion_to_matrix(quats) if n_total else np.zeros((0, 3, 3))
    bound = {"platelet": np.hypot(radii, thickness / 2), "cube": np.sqrt(3) * radii, "sphere": radii}[shape]
    if n_total and np.any(2 * bound.max() >= hi - lo):
        raise InputError(f"the largest particle (bounding radius {bound.max():.3g} µm) does not fit in the box")
    kind = SHAPE_CODES[shape]
    half_t = thickness / 2
    centers = np.zeros((n_total, 3))
    cell = 2 * bound.max() + min_gap_um if n_total else 1.0
    grid: dict[tuple, list[int]] = {}
    for i in progress(range(n_total), desc=f"placing {shape}s", unit="body"):
        for _attempt in range(max_attempts):
            c = rng.uniform(lo + bound[i], hi - bound[i])
            key = tuple((c // cell).astype(int))
            clash = False
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    for dz in (-1, 0, 1):
                        for j in grid.get((key[0] + dx, key[1] + dy, key[2] + dz), ()):
                            if np.linalg.norm(c - centers[j]) > bound[i] + bound[j] + min_gap_um:
                                continue
                            if _gjk(kind, c, rots[i], radii[i], half_t[i], kind, centers[j], rots[j], radii[j],
                                    half_t[j], min_gap_um):
                                clash = True
                                break
                        if clash:
                            break
                    if clash:
                        break
                if clash:
                    break
            if not clash:
                centers[i] = c
                grid.setdefault(key, []).append(i)
                break
        else:
            phi = vol(radii[:i]).sum() / box_volume
            raise InputError(f"random sequential addition jammed: body {i + 1} of {n_total} found no free place in "
                             f"{max_attempts} tries at volume fraction {phi:.3f}; build dilute and compress instead")
    normals = rots[:, :, 2] if n_total else np.zeros((0, 3))
    achieved = float(vol(radii).sum() / box_volume)
    return ParticleTable(
        {"id": np.arange(n_total), "shape": np.full(n_total, shape), "x": centers[:, 0], "y": centers[:, 1],
         "z": centers[:, 2], "radius": radii, "thickness": thickness, "nx": normals[:, 0], "ny": normals[:, 1],
         "nz": normals[:, 2], "qw": quats[:, 0], "qx": quats[:, 1], "qy": quats[:, 2], "qz": quats[:, 3]},
        meta={"box_um": [float(v) for v in np.ravel(np.column_stack([lo, hi]))], "volume_fraction": achieved,
              "volume_fraction_requested": volume_fraction, "seed": seed if isinstance(seed, int) else None,
              "generator": "random_packing"})


@njit(cache=True)
def _clashes(kind, i, ci, centers, rots, radii, half_t, bound):
    for j in range(i):
        dx = ci[0] - centers[j, 0]
        dy = ci[1] - centers[j, 1]
        dz = ci[2] - centers[j, 2]
        if dx * dx + dy * dy + dz * dz > (bound[i] + bound[j]) ** 2:
            continue
        if _gjk(kind, ci, rots[i], radii[i], half_t[i], kind, centers[j], rots[j], radii[j], half_t[j], 0.0):
            return True
    return False


@njit(cache=True)
def _drop_kernel(kind, lateral, centers, rots, radii, half_t, bound, extent_x, x_floor, step, n_bisect):
    """Drop bodies one by one along −x from above the pile onto the plane ``x = x_floor``.

    Body ``i`` is tried at the lateral positions ``lateral[i, :, :]`` (y, z) and kept where it
    comes to rest lowest; at each, it stops at the first contact (exact GJK test, refined by
    bisection to ``step / 2**n_bisect``) with the floor or with a body placed before it.
    ``centers`` (n, 3) is filled in.
    """
    n = centers.shape[0]
    top = x_floor
    for i in range(n):
        best = np.inf
        for t in range(lateral.shape[1]):
            ci = np.empty(3)
            ci[1] = lateral[i, t, 0]
            ci[2] = lateral[i, t, 1]
            x_free = top + bound[i] + step
            lo_x = x_floor + extent_x[i]
            x_try = x_free
            hit = False
            while x_free > lo_x:
                x_try = max(x_free - step, lo_x)
                ci[0] = x_try
                if _clashes(kind, i, ci, centers, rots, radii, half_t, bound):
                    hit = True
                    break
                x_free = x_try
            if hit:
                a, b = x_try, x_free  # a overlaps, b is free
                for _ in range(n_bisect):
                    m = 0.5 * (a + b)
                    ci[0] = m
                    if _clashes(kind, i, ci, centers, rots, radii, half_t, bound):
                        a = m
                    else:
                        b = m
                x_free = b
            if x_free < best:
                best = x_free
                centers[i, 0] = x_free
                centers[i, 1] = ci[1]
                centers[i, 2] = ci[2]
        if centers[i, 0] + bound[i] > top:
            top = centers[i, 0] + bound[i]


def deposited_packing(shape: str, *, box_yz_um, n: int, x_floor_um: float = 0.0, radius_mean_um: float = 4.0,
                      radius_sd_um: float = 1.0, thickness_um: float = 1.0, orientation: str = "aligned",
                      spread_deg: float = 30.0, trials: int = 8, seed=None) -> ParticleTable:
    """Ballistic deposition: bodies dropped one by one along −x onto the plane ``x = x_floor_um``.

    A jammed-like wall of touching bodies (contacts at every angle: face on face, rim on face,
    edge-on against face-on), as a front pushing particles together leaves them: each body,
    with its orientation drawn like :func:`random_packing`'s, is lowered along −x from above
    the pile until it touches the floor or a body placed before it (exact GJK test; contact
    located to ``thickness_um / 2048``), at ``trials`` uniform lateral positions (bounding
    sphere inside ``box_yz_um``); it stays where it came to rest lowest (more trials, denser
    piles). Bodies touch but never overlap.

    Parameters
    ----------
    shape : {"platelet", "cube", "sphere"}
    box_yz_um : (y0, y1, z0, z1)
        Lateral box, µm.
    n : int
        Number of bodies.
    x_floor_um : float
        The plane the pile rests on, µm.
    radius_mean_um, radius_sd_um, thickness_um : float
        Sizes as in :func:`random_packing` (µm).
    orientation : {"aligned", "isotropic"}
        ``"aligned"``: normals along x tilted by a Gaussian of sd ``spread_deg``.
    spread_deg : float
        Tilt spread of aligned bodies, degrees.
    trials : int
        Lateral positions tried per body (≥ 1).
    seed : int or numpy Generator, optional

    Returns
    -------
    ParticleTable
        With quaternions; ``meta["box_um"]`` spans the floor to the top of the pile.
    """
    if shape not in SHAPES:
        raise InputError(f"shape must be one of {list(SHAPES)}, got {shape!r}")
    if int(n) != n or n < 1:
        raise InputError(f"n must be a positive integer, got {n!r}")
    if radius_mean_um <= 0 or radius_sd_um < 0 or thickness_um <= 0:
        raise InputError("sizes must be positive (radius_mean_um, thickness_um) and non-negative (sd)")
    yz = np.asarray(box_yz_um, float).reshape(-1)
    if yz.size != 4 or not np.all(np.isfinite(yz)) or yz[1] <= yz[0] or yz[3] <= yz[2]:
        raise InputError(f"box_yz_um must be (y0, y1, z0, z1) with y1 > y0 and z1 > z0, got {box_yz_um!r}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    n = int(n)
    r_min = max(radius_mean_um / 4, thickness_um / 2 if shape == "platelet" else 0.0)
    radii = rng.normal(radius_mean_um, radius_sd_um, n)
    while (radii < r_min).any():
        bad = radii < r_min
        radii[bad] = rng.normal(radius_mean_um, radius_sd_um, int(bad.sum()))
    thickness = np.full(n, float(thickness_um)) if shape == "platelet" else 2 * radii
    quats = _orientations(rng, n, shape, orientation, "x", spread_deg)
    rots = np.ascontiguousarray(quaternion_to_matrix(quats))
    bound = {"platelet": np.hypot(radii, thickness / 2), "cube": np.sqrt(3) * radii, "sphere": radii}[shape]
    lo, hi = yz[0::2], yz[1::2]
    if np.any(2 * bound.max() >= hi - lo):
        raise InputError(f"the largest particle (bounding radius {bound.max():.3g} µm) does not fit in the box")
    if int(trials) != trials or trials < 1:
        raise InputError(f"trials must be a positive integer, got {trials!r}")
    lateral = rng.uniform(lo + bound[:, None, None], hi - bound[:, None, None], (n, int(trials), 2))
    centers = np.zeros((n, 3))
    # half extent along x: support of each body in −x
    if shape == "platelet":
        a = rots[:, 0, 2]
        extent_x = np.abs(a) * thickness / 2 + radii * np.sqrt(np.maximum(0.0, 1 - a * a))
    elif shape == "cube":
        extent_x = radii * np.abs(rots[:, 0, :]).sum(axis=1)
    else:
        extent_x = radii.copy()
    _drop_kernel(SHAPE_CODES[shape], lateral, centers, rots, np.ascontiguousarray(radii), np.ascontiguousarray(thickness / 2),
                 np.ascontiguousarray(bound), np.ascontiguousarray(extent_x), float(x_floor_um),
                 0.25 * float(thickness_um if shape == "platelet" else radii.min()), 9)
    normals = rots[:, :, 2]
    x_top = float((centers[:, 0] + extent_x).max())
    return ParticleTable(
        {"id": np.arange(n), "shape": np.full(n, shape), "x": centers[:, 0], "y": centers[:, 1], "z": centers[:, 2],
         "radius": radii, "thickness": thickness, "nx": normals[:, 0], "ny": normals[:, 1], "nz": normals[:, 2],
         "qw": quats[:, 0], "qx": quats[:, 1], "qy": quats[:, 2], "qz": quats[:, 3]},
        meta={"box_um": [float(x_floor_um), x_top, float(yz[0]), float(yz[1]), float(yz[2]), float(yz[3])],
              "seed": seed if isinstance(seed, int) else None, "generator": "deposited_packing"})
