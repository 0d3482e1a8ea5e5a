"""Rotations and orientations: quaternions (w, x, y, z), body axes and unit normals.

Convention everywhere in tomocompare: a quaternion ``q = (qw, qx, qy, qz)``
rotates body coordinates into lab coordinates, ``r_lab = R(q) @ r_body``; a
particle's normal is the body z axis, ``n = R(q) @ e_z``.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "quaternion_to_matrix",
    "matrix_to_quaternion",
    "normal_to_quaternion",
    "quaternion_to_normal",
    "random_quaternions",
    "random_unit_vectors",
]


def quaternion_to_matrix(q) -> np.ndarray:
    """Rotation matrices of unit quaternions.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Quaternions (w, x, y, z); normalised here.

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - z * w)
    m[..., 0, 2] = 2 * (x * z + y * w)
    m[..., 1, 0] = 2 * (x * y + z * w)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - x * w)
    m[..., 2, 0] = 2 * (x * z - y * w)
    m[..., 2, 1] = 2 * (y * z + x * w)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


def matrix_to_quaternion(m) -> np.ndarray:
    """Unit quaternions (w, x, y, z) with w ≥ 0 of rotation matrices, shape (..., 3, 3) → (..., 4)."""
    m = np.asarray(m, dtype=np.float64)
    flat = m.reshape(-1, 3, 3)
    out = np.empty((flat.shape[0], 4))
    for i, r in enumerate(flat):  # Shepperd's method, branch on the largest diagonal term
        tr = np.trace(r)
        k = int(np.argmax([tr, r[0, 0], r[1, 1], r[2, 2]]))
        if k == 0:
            s = 2.0 * np.sqrt(1.0 + tr)
            q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
        elif k == 1:
            s = 2.0 * np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
            q = [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
        elif k == 2:
            s = 2.0 * np.sqrt(1.0 - r[0, 0] + r[1, 1] - r[2, 2])
            q = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s]
        else:
            s = 2.0 * np.sqrt(1.0 - r[0, 0] - r[1, 1] + r[2, 2])
            q = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s]
        q = np.asarray(q)
        out[i] = q / np.linalg.norm(q) * (1.0 if q[0] >= 0 else -1.0)
    return out.reshape(m.shape[:-2] + (4,))


def normal_to_quaternion(n) -> np.ndarray:
    """The shortest rotation taking the body z axis onto each unit normal.

    Parameters
    ----------
    n : array_like, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 4)
        Quaternions (w, x, y, z). For ``n = -e_z`` the rotation is π about x.
    """
    n = np.asarray(n, dtype=np.float64)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    # q = (1 + ez·n, ez × n) normalised, ez × n = (-n_y, n_x, 0). Near n = -e_z, 1 + n_z cancels:
    # use the identity 1 + n_z = (n_x² + n_y²) / (1 - n_z) there (exact for unit n).
    nz = n[..., 2]
    transverse = n[..., 0] ** 2 + n[..., 1] ** 2
    w = np.where(nz >= 0, 1.0 + nz, transverse / np.maximum(1.0 - nz, 1e-300))
    q = np.stack([w, -n[..., 1], n[..., 0], np.zeros(n.shape[:-1])], axis=-1)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    antiparallel = norm[..., 0] == 0.0  # exactly -e_z
    q = np.where(antiparallel[..., None], np.array([0.0, 1.0, 0.0, 0.0]), q / np.where(norm > 0, norm, 1.0))
    return q


def quaternion_to_normal(q) -> np.ndarray:
    """Body z axis in the lab frame, shape (..., 4) → (..., 3)."""
    return quaternion_to_matrix(q)[..., :, 2]


def random_quaternions(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` rotations uniform on SO(3) (Shoemake 1992), shape (n, 4), w ≥ 0."""
    u1, u2, u3 = rng.random((3, n))
    a, b = np.sqrt(1 - u1), np.sqrt(u1)
    q = np.stack([a * np.sin(2 * np.pi * u2), a * np.cos(2 * np.pi * u2),
                  b * np.sin(2 * np.pi * u3), b * np.cos(2 * np.pi * u3)], axis=-1)
    q = q[:, [1, 0, 2, 3]]  # any fixed permutation of a uniform quaternion is uniform
    return q * np.where(q[:, :1] < 0, -1.0, 1.0)


def random_unit_vectors(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` unit vectors uniform on the sphere, shape (n, 3)."""
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)
