"""Random site percolation on L³ simple-cubic lattices against the published thresholds.

References (docs/contracts.md): p_c = 0.3116 (6-connectivity, site, simple cubic), 0.1372 (18), 0.0976 (26).

Method: common random numbers. Each sample is one uniform field U; the lattice at occupation p is
U < p, so spanning along x is monotone in p and each sample has one spanning threshold p_s, found by
bisection with :func:`analysis.volume_networks`. The median of p_s is where the spanning fraction
crosses 0.5.

Tolerance (finite-size scaling): on a finite lattice the spanning transition is rounded over a
width σ_L ∝ L^(−1/ν) (ν = 0.876 in 3D) and its 0.5 point is shifted from p_c by an amount of the
same order (free boundaries). σ_L is measured in the same run as the spread of p_s, so the test
asks |median(p_s) − p_c| ≤ 2 σ_L, that the transition is sharp (σ_L < 5 % of p_c at L = 64), and
that σ_L shrinks between L = 32 and L = 64 by 2^(1/ν) ≈ 2.2 (accepted 1.5–3.2).
"""

import numpy as np
import pytest
from scipy import ndimage

from analysis import volume_networks

pytestmark = pytest.mark.slow

PC = {6: 0.3116, 18: 0.1372, 26: 0.0976}  # published site thresholds, simple cubic
NU = 0.876


def _spanning_thresholds(L, conn, n_samples, seed):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_samples):
        u = rng.random((L, L, L), dtype=np.float32)
        lo, hi = 0.5 * PC[conn], 1.6 * PC[conn]
        assert not volume_networks(u < lo, connectivity=conn)["spans"]["x"]
        assert volume_networks(u < hi, connectivity=conn)["spans"]["x"]
        for _ in range(10):
            mid = 0.5 * (lo + hi)
            if volume_networks(u < mid, connectivity=conn)["spans"]["x"]:
                hi = mid
            else:
                lo = mid
        out.append(0.5 * (lo + hi))
    return np.array(out)


@pytest.mark.parametrize("conn", [6, 18, 26])
def test_spanning_fraction_crosses_half_near_pc(conn):
    p64 = _spanning_thresholds(64, conn, 28, seed=conn)
    p32 = _spanning_thresholds(32, conn, 28, seed=100 + conn)
    sigma64, sigma32 = p64.std(ddof=1), p32.std(ddof=1)
    p50 = float(np.median(p64))
    assert abs(p50 - PC[conn]) <= 2 * sigma64, (p50, PC[conn], sigma64)
    assert sigma64 < 0.05 * PC[conn]
    assert 1.5 < sigma32 / sigma64 < 3.2, (sigma32, sigma64, 2 ** (1 / NU))


@pytest.mark.parametrize("conn,rank", [(6, 1), (18, 2), (26, 3)])
def test_cluster_counts_equal_scipy_label(conn, rank):
    rng = np.random.default_rng(5)
    for L, p in ((64, PC[conn]), (96, 0.8 * PC[conn]), (64, 1.3 * PC[conn])):
        mask = rng.random((L, L, L)) < p
        ref_labels, ref_n = ndimage.label(mask, structure=ndimage.generate_binary_structure(3, rank))
        net = volume_networks(mask, connectivity=conn)
        assert net["n_clusters"] == ref_n
        sizes = np.bincount(ref_labels.ravel())[1:]
        assert net["largest_cluster_fraction"] == pytest.approx(sizes.max() / mask.sum(), rel=1e-12)
        np.testing.assert_array_equal(net["labels"], ref_labels)
