"""Study Fig. 1d: the initial state of the model — random orientations, Gaussian sizes, before compaction.

Command (reduced size, about a minute on 2 cores)::

    python examples/fig1d_initial_state.py -o out/fig1d

builds the ``platelets-18-15`` scene in a 24 × 30 × 24 µm³ box (random sequential addition in a dilute
box, then isotropic compression), stops after one step (``max_steps=1``; frame 0 is the compressed state before the fronts move) and writes a 3D view
coloured by tilt, an x–y cross-section and the histograms of radius and tilt. For isotropic normals
the mean tilt is 57.3° and S = 0 (docs/contracts.md references); the printout compares.

Paper size: ``--paper`` uses the preset's 50 × 100 × 50 µm³ box (about 700 platelets, the study's
"700 platelets" of Fig. 1).
"""

from __future__ import annotations

import analysis
import sim
from _common import parser, reduced
from tomocompare import _figures, _render
from tomocompare.voxelize import voxelize


def main():
    args = parser(__doc__, "out/fig1d").parse_args()
    scene = sim.preset("platelets-18-15")
    if not args.paper:
        scene = reduced(scene)
    out = args.output
    run = sim.run(scene, out / "run", n_procs=args.n_procs, max_steps=1)
    frame0 = run.trajectory().frame(0)
    tilt = analysis.tilt_deg(frame0.normals, axis="x")
    _render.render_particles(frame0, out / "fig1d_3d_tilt.png", color_by="tilt", scalars=tilt,
                             title=f"initial state: {len(frame0)} platelets")
    box = frame0.meta["box_um"]
    zc = 0.5 * (box[4] + box[5])
    sl = voxelize(frame0, voxel_size=0.2, box_um=(box[0], box[1], box[2], box[3], zc - 0.1, zc + 0.1), mode="fraction")
    _figures.cross_section_figure([{"label": f"x–y section at z = {zc:.0f} µm", "image": sl.data[0],
                                    "extent_um": (box[0], box[0] + sl.shape[2] * 0.2, box[2], box[2] + sl.shape[1] * 0.2)}],
                                  out / "fig1d_section.png")
    _figures.orientation_histogram_figure([{"name": "model", "label": "radius (µm)", "r": frame0["radius"]}],
                                          out / "fig1d_radius.png", key="r", range_deg=(0, 8), bins=16,
                                          xlabel="platelet radius (µm)", title="Gaussian sizes, mean 4, sd 1 µm")
    _figures.orientation_histogram_figure([{"name": "model", "label": "tilt", "t": tilt}], out / "fig1d_tilt.png",
                                          key="t", range_deg=(0, 90), bins=18, xlabel="tilt θ (deg)",
                                          title="random orientation")
    S = analysis.order_parameter(tilt)
    print(f"{len(frame0)} platelets; radius {frame0['radius'].mean():.2f} ± {frame0['radius'].std():.2f} µm "
          f"(scene 4 ± 1); mean tilt {tilt.mean():.1f}° (isotropic 57.3°); S = {S:.3f} (isotropic 0)")
    print(f"figures in {out.resolve()}")


if __name__ == "__main__":
    main()
