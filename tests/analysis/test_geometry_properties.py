"""Property-based invariants of the geometry helpers and the overlap test (hypothesis)."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from analysis import (ParticleTable, matrix_to_quaternion, normal_to_quaternion, pair_overlaps,
                      quaternion_to_matrix, quaternion_to_normal)

unit = st.tuples(*[st.floats(-1, 1, allow_nan=False)] * 3).filter(lambda v: np.linalg.norm(v) > 1e-3)
quat = st.tuples(*[st.floats(-1, 1, allow_nan=False)] * 4).filter(lambda v: np.linalg.norm(v) > 1e-3)


@given(quat)
def test_rotation_matrix_is_orthonormal_and_round_trips(q):
    m = quaternion_to_matrix(np.array(q))
    np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(m) > 0
    np.testing.assert_allclose(quaternion_to_matrix(matrix_to_quaternion(m)), m, atol=1e-10)


@given(unit)
def test_normal_to_quaternion_maps_ez_onto_n(n):
    n = np.array(n) / np.linalg.norm(n)
    np.testing.assert_allclose(quaternion_to_normal(normal_to_quaternion(n)), n, atol=1e-12)


@given(st.floats(0, 1e-9), st.sampled_from([0, 1, 2]))
def test_normals_within_1e_9_of_an_axis(eps, axis):
    n = np.eye(3)[axis] + eps * np.array([1.0, -1.0, 0.5])
    n /= np.linalg.norm(n)
    assert np.all(np.isfinite(normal_to_quaternion(n)))
    np.testing.assert_allclose(quaternion_to_normal(normal_to_quaternion(n)), n, atol=1e-12)
    np.testing.assert_allclose(quaternion_to_normal(normal_to_quaternion(-n)), -n, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(quat, quat, st.tuples(*[st.floats(-6, 6)] * 3), st.tuples(*[st.floats(-1e4, 1e4)] * 3),
       st.sampled_from(["platelet", "cube"]))
def test_overlap_is_invariant_under_rigid_motion(qa, qb, d, offset, shape):
    """Translating (up to 10⁴ µm, the stress tests' range) or rotating a pair together keeps the answer."""
    def table(ca, cb, q1, q2):
        q = np.array([q1, q2], float)
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        r = np.array([2.0, 1.5]) if shape == "platelet" else np.array([1.0, 0.8])
        t = np.array([0.5, 0.5]) if shape == "platelet" else 2 * r
        return ParticleTable(dict(shape=shape, x=[ca[0], cb[0]], y=[ca[1], cb[1]], z=[ca[2], cb[2]], radius=r,
                                  thickness=t, nx=[0, 0], ny=[0, 0], nz=[1, 1], qw=q[:, 0], qx=q[:, 1],
                                  qy=q[:, 2], qz=q[:, 3]))

    base = pair_overlaps(table(np.zeros(3), np.array(d), qa, qb), [[0, 1]])[0]
    off = np.array(offset)
    moved = pair_overlaps(table(off, off + d, qa, qb), [[0, 1]])[0]
    # rotate the whole pair by 90° about z: positions (x, y) → (−y, x), orientations premultiplied
    rz = np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])

    def mul(p, q):
        w1, x1, y1, z1 = p
        w2, x2, y2, z2 = np.asarray(q, float) / np.linalg.norm(q)
        return (w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2)

    dr = np.array([-d[1], d[0], d[2]])
    rotated = pair_overlaps(table(np.zeros(3), dr, mul(rz, qa), mul(rz, qb)), [[0, 1]])[0]
    # the answers agree except within floating-point reach of exact contact; shrink the bodies slightly
    # and grow them slightly to bound that band
    assert base == moved or _near_contact(table, d, qa, qb)
    assert base == rotated or _near_contact(table, d, qa, qb)


def _near_contact(table, d, qa, qb):
    t = table(np.zeros(3), np.array(d), qa, qb)
    return bool(pair_overlaps(t, [[0, 1]], gap_um=1e-6)[0]) != bool(pair_overlaps(t, [[0, 1]])[0])
