"""Per-label measurements from one pass of moment accumulation (no loop over regions).

For every label ℓ the kernel accumulates, in one raster pass, the voxel count, the sums of
the voxel indices and of their pairwise products, and the bounding box — int64
accumulators, so the sums are exact and independent of block order (chunked and
whole-volume measurements agree to the last bit). From them, per particle:

* centroid (µm) and the covariance of the solid, including each voxel's own extent
  (a box of edge ``a`` adds ``a²/12`` per axis);
* principal axes: the normal of a platelet is the axis of the *largest* moment of
  inertia, i.e. of the smallest covariance eigenvalue;
* equivalent cylinder: a solid cylinder of radius R and thickness t has
  ``I_axis = m R²/2`` and ``I_perp = m (3R² + t²)/12``, i.e. covariance eigenvalues
  ``t²/12`` along the axis and ``R²/4`` in the plane; inverted: ``t = sqrt(12 c_axis)``,
  ``R = 2 sqrt(mean in-plane c)``;
* cubes: second moments of a cube are isotropic, so the orientation comes from the
  fourth moments (``<(p·a)^4>`` is smallest along face normals): a second pass
  accumulates the 15 centred fourth moments and a small optimisation finds the face triad;
* ``touches_edge`` when the bounding box reaches a face of the stack.

Cost: ~1 s per 10⁸ voxels on one core; memory ``O(number of labels)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from analysis import ParticleTable, matrix_to_quaternion
from analysis import njit

__all__ = ["MomentAccumulator", "moments_table", "QuarticAccumulator", "LabelBoxes", "label_boxes"]


@njit(cache=True, nogil=True)
def _extend_box(bbmin, bbmax, lab, z, y, x):
    """Grow label ``lab``'s inclusive bounding box to hold voxel (z, y, x) (the kernels' common step)."""
    if z < bbmin[lab, 0]:
        bbmin[lab, 0] = z
    if y < bbmin[lab, 1]:
        bbmin[lab, 1] = y
    if x < bbmin[lab, 2]:
        bbmin[lab, 2] = x
    if z > bbmax[lab, 0]:
        bbmax[lab, 0] = z
    if y > bbmax[lab, 1]:
        bbmax[lab, 1] = y
    if x > bbmax[lab, 2]:
        bbmax[lab, 2] = x


@njit(cache=True, nogil=True, inline="always")
def _run_end(labels, k, j, i, lab):
    """One past the last voxel of the run of ``lab`` that starts at x = ``i`` in row (k, j)."""
    nx = labels.shape[2]
    i1 = i + 1
    while i1 < nx and labels[k, j, i1] == lab:
        i1 += 1
    return i1


@njit(cache=True, nogil=True)
def _moments_kernel(labels, z0, y0, x0, cnt, s1, s2, bbmin, bbmax):
    # run by run along x: a run xa..xb of one label adds its length, Σx and Σx² in closed form (integers,
    # exactly the voxel-by-voxel sums) and its two ends to the box
    nz, ny, nx = labels.shape
    for k in range(nz):
        z = np.int64(k + z0)
        for j in range(ny):
            y = np.int64(j + y0)
            i = 0
            while i < nx:
                lab = labels[k, j, i]
                if lab == 0:
                    i += 1
                    continue
                i1 = _run_end(labels, k, j, i, lab)
                xa, xb = np.int64(i + x0), np.int64(i1 - 1 + x0)
                n = xb - xa + 1
                sx = (xa + xb) * n // 2
                sxx = (xb * (xb + 1) * (2 * xb + 1) - (xa - 1) * xa * (2 * xa - 1)) // 6
                cnt[lab] += n
                s1[lab, 0] += z * n
                s1[lab, 1] += y * n
                s1[lab, 2] += sx
                s2[lab, 0] += z * z * n
                s2[lab, 1] += y * y * n
                s2[lab, 2] += sxx
                s2[lab, 3] += z * y * n
                s2[lab, 4] += z * sx
                s2[lab, 5] += y * sx
                _extend_box(bbmin, bbmax, lab, z, y, xa)
                _extend_box(bbmin, bbmax, lab, z, y, xb)
                i = i1


@njit(cache=True, nogil=True)
def _count_box_kernel(labels, z0, y0, x0, cnt, bbmin, bbmax):
    nz, ny, nx = labels.shape
    for k in range(nz):
        z = k + z0
        for j in range(ny):
            y = j + y0
            i = 0
            while i < nx:
                lab = labels[k, j, i]
                if lab == 0:
                    i += 1
                    continue
                i1 = _run_end(labels, k, j, i, lab)
                cnt[lab] += i1 - i
                _extend_box(bbmin, bbmax, lab, z, y, i + x0)
                _extend_box(bbmin, bbmax, lab, z, y, i1 - 1 + x0)
                i = i1


@dataclass
class LabelBoxes:
    """Voxel counts and bounding boxes (global voxel indices, inclusive) of labels 1..n of one block."""

    count: np.ndarray  # int64 (n,)
    bbmin: np.ndarray  # int64 (n, 3)
    bbmax: np.ndarray  # int64 (n, 3)


def label_boxes(lab_block, n: int, start) -> LabelBoxes:
    """Voxel counts and boxes of the labels of one block (the count and box part of
    :class:`MomentAccumulator`, without the moments).

    Parameters
    ----------
    lab_block : 3-D array of labels 0..n (0 ignored)
    n : int
    start : (z, y, x) int
        Global index of the block's first voxel.

    Returns
    -------
    LabelBoxes
    """
    cnt = np.zeros(n + 1, np.int64)
    bbmin = np.full((n + 1, 3), np.iinfo(np.int64).max, np.int64)
    bbmax = np.full((n + 1, 3), -1, np.int64)
    _count_box_kernel(np.asarray(lab_block), np.int64(start[0]), np.int64(start[1]), np.int64(start[2]), cnt, bbmin,
                      bbmax)
    return LabelBoxes(cnt[1:], bbmin[1:], bbmax[1:])


class MomentAccumulator:
    """Exact zeroth, first and second moments and bounding boxes of labels 1..n.

    ``add(block, offset)`` may be called for blocks in any order; index 0 (background)
    is ignored.
    """

    def __init__(self, n_labels: int):
        n = int(n_labels) + 1
        self.n = n - 1
        self.count = np.zeros(n, np.int64)
        self.s1 = np.zeros((n, 3), np.int64)
        self.s2 = np.zeros((n, 6), np.int64)
        self.bbmin = np.full((n, 3), np.iinfo(np.int64).max, np.int64)
        self.bbmax = np.full((n, 3), -1, np.int64)

    def add(self, labels_block, offset=(0, 0, 0)):
        lab = np.ascontiguousarray(labels_block)
        _moments_kernel(lab, int(offset[0]), int(offset[1]), int(offset[2]), self.count, self.s1, self.s2,
                        self.bbmin, self.bbmax)
        return self

    def absorb(self, into: int, src: int) -> None:
        """Add label ``src``'s moments and bounding box to ``into`` and empty ``src`` (a merge of two labels)."""
        self.count[into] += self.count[src]
        self.s1[into] += self.s1[src]
        self.s2[into] += self.s2[src]
        self.bbmin[into] = np.minimum(self.bbmin[into], self.bbmin[src])
        self.bbmax[into] = np.maximum(self.bbmax[into], self.bbmax[src])
        self.count[src] = 0
        self.s1[src] = 0
        self.s2[src] = 0

    def halo_box(self, label: int, shape) -> tuple[np.ndarray, tuple]:
        """Label ``label``'s bounding box grown by one voxel and clipped to ``shape``: (lower corner, slices)."""
        lo = np.maximum(self.bbmin[label] - 1, 0)
        hi = np.minimum(self.bbmax[label] + 2, np.asarray(shape))
        return lo, tuple(slice(a, b) for a, b in zip(lo, hi))

    def centroid_index(self) -> np.ndarray:
        """Centroids in voxel-index units (z, y, x), shape (n+1, 3); row 0 unused."""
        m = np.maximum(self.count, 1)[:, None].astype(np.float64)
        return self.s1 / m

    def covariance_um2(self, voxel_size_um) -> np.ndarray:
        """Covariance of each solid in µm², (z, y, x) axes, shape (n+1, 3, 3)."""
        m = np.maximum(self.count, 1).astype(np.float64)
        c = self.s1 / m[:, None]
        # sums are exact int64; float64 central moments lose ~log10(extent²/variance) digits of 16
        cov_idx = np.empty((self.n + 1, 3, 3))
        pairs = [(0, 0, 0), (1, 1, 1), (2, 2, 2), (3, 0, 1), (4, 0, 2), (5, 1, 2)]
        for col, a, b in pairs:
            v = self.s2[:, col] / m - c[:, a] * c[:, b]
            cov_idx[:, a, b] = v
            cov_idx[:, b, a] = v
        vs = np.asarray(voxel_size_um, np.float64)
        cov = cov_idx * vs[None, :, None] * vs[None, None, :]
        cov[:, [0, 1, 2], [0, 1, 2]] += vs ** 2 / 12.0
        return cov


@njit(cache=True, nogil=True)
def _quartic_kernel(labels, z0, y0, x0, cz, cy, cx, vz, vy, vx, exps, out):
    nz, ny, nx = labels.shape
    ne = exps.shape[0]
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                lab = labels[k, j, i]
                if lab == 0 or lab >= cz.size:
                    continue
                pz = (k + z0 - cz[lab]) * vz
                py = (j + y0 - cy[lab]) * vy
                px = (i + x0 - cx[lab]) * vx
                for e in range(ne):
                    out[lab, e] += px ** exps[e, 0] * py ** exps[e, 1] * pz ** exps[e, 2]


_EXPS = np.array([(a, b, 4 - a - b) for a in range(5) for b in range(5 - a)], np.int64)  # (x, y, z) powers


def _multinomial():
    from math import factorial

    return np.array([factorial(4) / (factorial(a) * factorial(b) * factorial(c)) for a, b, c in _EXPS])


class QuarticAccumulator:
    """Centred fourth moments ``Σ x^a y^b z^c`` (a+b+c = 4, µm⁴) per label, for cube orientation."""

    def __init__(self, centroid_index, voxel_size_um):
        c = np.asarray(centroid_index, np.float64)
        self.cz, self.cy, self.cx = (np.ascontiguousarray(c[:, a]) for a in range(3))
        self.vs = tuple(float(v) for v in voxel_size_um)
        self.m4 = np.zeros((c.shape[0], len(_EXPS)))

    def add(self, labels_block, offset=(0, 0, 0)):
        _quartic_kernel(np.ascontiguousarray(labels_block), int(offset[0]), int(offset[1]), int(offset[2]),
                        self.cz, self.cy, self.cx, self.vs[0], self.vs[1], self.vs[2], _EXPS, self.m4)
        return self


def _quartic_of_axes(m4, mult, axes):
    """Σ_k <(p·a_k)^4> for triads ``axes`` (..., 3, 3) whose columns are a_k in (x, y, z)."""
    total = 0.0
    for k in range(3):
        a = axes[..., :, k]
        mono = (a[..., None, 0] ** _EXPS[:, 0]) * (a[..., None, 1] ** _EXPS[:, 1]) * (a[..., None, 2] ** _EXPS[:, 2])
        total = total + (mono * mult * m4).sum(-1)
    return total


def cube_axes(m4_row) -> np.ndarray:
    """Rotation (3, 3), columns = face normals (x, y, z lab frame), minimising the quartic moment."""
    from scipy.optimize import minimize
    from scipy.spatial.transform import Rotation

    mult = _multinomial()
    starts = Rotation.random(256, random_state=0)
    vals = _quartic_of_axes(m4_row, mult, starts.as_matrix())
    best = starts[int(np.argmin(vals))]

    def f(rv):
        return float(_quartic_of_axes(m4_row, mult, (Rotation.from_rotvec(rv) * best).as_matrix()))

    res = minimize(f, np.zeros(3), method="Nelder-Mead", options={"xatol": 1e-5, "fatol": 1e-14, "maxiter": 400})
    return (Rotation.from_rotvec(res.x) * best).as_matrix()


def _canonical_sign(v):
    """Flip rows of (N, 3) so that their largest-magnitude component is positive."""
    idx = np.argmax(np.abs(v), axis=1)
    sign = np.sign(v[np.arange(len(v)), idx])
    sign[sign == 0] = 1
    return v * sign[:, None]


def moments_table(acc: MomentAccumulator, *, voxel_size_um, origin_um, shape_zyx, particle_shape="platelet",
                  quartic: QuarticAccumulator | None = None, keep=None) -> ParticleTable:
    """Particle table (docs/contracts.md columns + ``volume_um3``, ``touches_edge``) from accumulated moments.

    Parameters
    ----------
    acc : MomentAccumulator
    voxel_size_um, origin_um : tuple of 3 float, (z, y, x)
    shape_zyx : tuple of 3 int
        Stack shape, for ``touches_edge``.
    particle_shape : {"platelet", "cube", "sphere"}
    quartic : QuarticAccumulator, optional
        Required for cubes (orientation).
    keep : int array, optional
        Labels to report (default: every label with voxels); ``id`` is the label value.
    """
    ids = np.nonzero(acc.count)[0] if keep is None else np.asarray(keep, np.int64)
    ids = ids[ids > 0]
    vs = np.asarray(voxel_size_um, np.float64)
    org = np.asarray(origin_um, np.float64)
    m = acc.count[ids].astype(np.float64)
    centre_zyx = org + (acc.centroid_index()[ids] + 0.5) * vs
    cov = acc.covariance_um2(vs)[ids]
    # reorder (z, y, x) → (x, y, z) before the eigen-decomposition
    perm = [2, 1, 0]
    cov_xyz = cov[:, perm][:, :, perm]
    w, v = np.linalg.eigh(cov_xyz) if len(ids) else (np.zeros((0, 3)), np.zeros((0, 3, 3)))
    w = np.maximum(w, 0.0)
    volume = m * float(np.prod(vs))
    cols = {"id": ids, "shape": particle_shape, "x": centre_zyx[:, 2], "y": centre_zyx[:, 1], "z": centre_zyx[:, 0]}
    if particle_shape == "platelet":
        normal = _canonical_sign(v[:, :, 0])
        cols["radius"] = 2.0 * np.sqrt(0.5 * (w[:, 1] + w[:, 2]))
        cols["thickness"] = np.sqrt(12.0 * w[:, 0])
    elif particle_shape == "sphere":
        normal = _canonical_sign(v[:, :, 2])
        cols["radius"] = np.cbrt(3.0 * volume / (4.0 * np.pi))
        cols["thickness"] = 2.0 * cols["radius"]
    elif particle_shape == "cube":
        if quartic is None:
            raise ValueError("cubes need the fourth moments (quartic accumulator)")
        rots = np.array([cube_axes(quartic.m4[i] / max(acc.count[i], 1)) for i in ids]).reshape(-1, 3, 3)
        det = np.linalg.det(rots) if len(ids) else np.zeros(0)
        rots[det < 0, :, 0] *= -1
        q = matrix_to_quaternion(rots) if len(ids) else np.zeros((0, 4))
        q = q * np.where(q[:, :1] < 0, -1.0, 1.0)
        cols.update(qw=q[:, 0], qx=q[:, 1], qy=q[:, 2], qz=q[:, 3])
        normal = rots[:, :, 2]
        cols["radius"] = 0.5 * np.cbrt(volume)
        cols["thickness"] = 2.0 * cols["radius"]
    else:
        raise ValueError(f"unknown particle shape {particle_shape!r}")
    cols["radius"] = np.maximum(cols["radius"], 1e-9)
    cols["thickness"] = np.maximum(cols["thickness"], 1e-9)
    cols["nx"], cols["ny"], cols["nz"] = normal[:, 0], normal[:, 1], normal[:, 2]
    cols["volume_um3"] = volume
    top = np.asarray(shape_zyx, np.int64) - 1
    cols["touches_edge"] = ((acc.bbmin[ids] <= 0) | (acc.bbmax[ids] >= top)).any(axis=1).astype(np.int8)
    return ParticleTable(cols)
