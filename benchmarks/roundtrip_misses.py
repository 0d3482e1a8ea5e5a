"""Diagnosis of one round-trip wall: where the voxels of each missed platelet went, and what each false region holds.

    python benchmarks/roundtrip_misses.py --run-dir LABEL=PATH [--voxel UM]

The wall is imaged and segmented exactly as ``bench_roundtrip.py`` does (its ``--run-dir`` walls: the jam frame
of a run directory, voxelized in fraction mode, the imaging model at SNR 5, ``segment``'s defaults) and scored
by the same matching (``tomocompare._roundtrip.match_tables``). The true platelets are also voxelized as labels,
and every voxel's true and segmented labels are counted together. Printed:

* every true platelet inside the box that no segmented one matches: its radius, normal and centre, and the
  segmented regions that hold its voxels (voxel counts, each region's fit ratio and ``merged`` flag, and which
  true platelets each of those regions holds);
* every false region (matched to no true platelet, not touching the box's faces): its fit and the true
  platelets whose voxels it holds.

A tool for the separation's failure cases (issue 18); it times nothing and asserts nothing.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_roundtrip import image_wall, run_dir_frame  # noqa: E402


def _holders(pairs_true, pairs_seg, pairs_n, seg_label, top=5):
    """The true labels (and their voxel counts) inside segmented region ``seg_label``, largest first."""
    sel = (pairs_seg == seg_label) & (pairs_true > 0)
    order = np.argsort(-pairs_n[sel], kind="stable")[:top]
    return [(int(t), int(n)) for t, n in zip(pairs_true[sel][order], pairs_n[sel][order])]


def main(argv=None):
    from tomocompare._roundtrip import inside_box, match_tables
    from tomocompare.segment import segment
    from tomocompare.voxelize import voxelize

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run-dir", metavar="LABEL=PATH", required=True)
    p.add_argument("--voxel", metavar="UM", type=float, default=0.1, help="voxel edge and PSF σ, µm (default 0.1)")
    args = p.parse_args(argv)
    label, table, seed, box, shape = run_dir_frame(args.run_dir)
    vs = args.voxel
    img = image_wall(table, box, vs, vs, seed)
    truth = voxelize(table, voxel_size=vs, box_um=box, mode="labels")
    offset = int(truth.meta.get("label_offset", 0))
    res = segment(img, shape=shape, progress=False)
    found = res.table
    m = match_tables(table, found, box_um=box)
    print(f"{label} at {vs:g} µm: recall {m['recall']:.3f} ({m['n_matched']}/{m['n_true']}), precision "
          f"{m['precision']:.3f} of {m['n_found']}")

    t_lab = np.asarray(truth.data).astype(np.int64).ravel()
    s_lab = np.asarray(res.labels.data).astype(np.int64).ravel()
    solid = (t_lab > 0) | (s_lab > 0)
    key, n = np.unique(t_lab[solid] * (int(s_lab.max()) + 1) + s_lab[solid], return_counts=True)
    pt, ps = key // (int(s_lab.max()) + 1), key % (int(s_lab.max()) + 1)
    ids = np.asarray(table["id"], np.int64)
    row_of_label = {int(i) + offset: r for r, i in enumerate(ids)}
    f_ids = np.asarray(found["id"], np.int64)
    f_row = {int(i): r for r, i in enumerate(f_ids)}

    def name(true_label):
        r = row_of_label.get(true_label)
        return f"id {ids[r]} (R {float(table['radius'][r]):.2f})" if r is not None else f"label {true_label}"

    seg_voxels = np.bincount(ps, weights=n, minlength=int(s_lab.max()) + 1).astype(np.int64)

    def region(seg_label):
        r = f_row.get(seg_label)
        if r is None:
            return f"region {seg_label}"
        return (f"region {seg_label} ({seg_voxels[seg_label]} vox, fit {float(found['fit_ratio'][r]):.2f}, "
                f"merged {int(found['merged'][r])})")

    matched_t = set(m["pairs"][:, 0].tolist())
    matched_f = set(m["pairs"][:, 1].tolist())
    inside = inside_box(table, box)
    for r in range(len(table)):
        if not inside[r] or r in matched_t:
            continue
        tl = int(ids[r]) + offset
        nrm = [round(float(table[k][r]), 2) for k in ("nx", "ny", "nz")]
        print(f"\nMISSED {name(tl)} normal {nrm} centre {np.round(table.centers_um[r], 1).tolist()}")
        sel = pt == tl
        for s, c in sorted(zip(ps[sel], n[sel]), key=lambda x: -x[1]):
            if s == 0:
                print(f"    background: {int(c)} voxels")
                continue
            held = ", ".join(f"{name(t)} {k}" for t, k in _holders(pt, ps, n, s))
            print(f"    {int(c)} voxels in {region(int(s))}, which holds {held}")
    edge = np.asarray(found["touches_edge"]) if "touches_edge" in found.columns else np.zeros(len(found))
    for r in range(len(found)):
        if r in matched_f or edge[r]:
            continue
        held = ", ".join(f"{name(t)} {k}" for t, k in _holders(pt, ps, n, int(f_ids[r])))
        print(f"\nFALSE {region(int(f_ids[r]))} centre {np.round(found.centers_um[r], 1).tolist()} holds {held}")


if __name__ == "__main__":
    main()
