"""Study Fig. 6: self-assembly of cubes — final architectures, density across the wall, face orientations.

Command (reduced box, a few minutes on 2 cores)::

    python examples/fig6_cubes.py -o out/fig6

simulates cubes of 4 × 4 × 4 spheres (``cubes-18-15`` and ``cubes-18-25``) in a 24 × 30 × 24 µm³ box,
renders the final walls (6a/b), overlays their density profiles vs reduced thickness (6c) and
histograms the angles of the three face normals seen in x–y sections (6d: the study finds the edges
at 0° and 90°, cubes stacked along the wall thickness).

Paper size: ``--paper`` uses the presets' 50 × 100 × 50 µm³ box and adds ``cubes-14-15``,
``cubes-14-25``: maximum density up to 0.80 at 18 vol.% and 15 µm/s (random packing of cubes
0.74–0.78).
"""

from __future__ import annotations

import numpy as np

import analysis
import sim
from _common import parser, reduced
from tomocompare import _figures, _render
from tomocompare.profile import measure


def main():
    args = parser(__doc__, "out/fig6").parse_args()
    out = args.output
    names = ["cubes-18-15", "cubes-18-25"] + (["cubes-14-15", "cubes-14-25"] if args.paper else [])
    density, faces = [], []
    for k, name in enumerate(names):
        scene = sim.preset(name)
        if not args.paper:
            scene = reduced(scene)
        res = sim.run(scene, out / name, n_procs=args.n_procs)
        final = res.trajectory().frame(-1)
        _render.render_particles(final, out / f"fig6{'ab'[k] if k < 2 else k}_{name}.png", color_by="none",
                                 title=f"{name}: final architecture")
        r = measure(out / name, orientation=False)
        density.append({"name": f"c{k}", "label": f"{name} (max {r.summary['max_density']:.2f})",
                        "xi": r.profile["reduced_position"], "density": r.profile["density"]})
        axes = final.rotation_matrices  # columns: the three face normals of each cube
        angles = np.concatenate([analysis.section_angle_deg(axes[:, :, j], axis="x") for j in range(3)])
        faces.append({"name": f"c{k}", "label": name, "a": np.abs(angles)})
        print(f"{name}: {len(final)} cubes, max density {r.summary['max_density']:.3f}, "
              f"structure {r.summary['structure']}")
    _figures.density_figure(density, out / "fig6c_density.png", title="cubes: density across the wall (Fig. 6c)")
    _figures.orientation_histogram_figure(faces, out / "fig6d_faces.png", key="a", range_deg=(0, 90), bins=18,
                                          xlabel="|section angle| of the face normals (deg)",
                                          title="cube faces (Fig. 6d): peaks at 0° and 90° = stacked")
    print(f"figures in {out.resolve()}")


if __name__ == "__main__":
    main()
