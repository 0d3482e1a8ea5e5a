"""Study Fig. 3: the model next to the experiment — density and orientation across the wall, 3D views.

Command (reduced size, a few minutes on 2 cores)::

    python examples/fig3_model_vs_experiment.py -o out/fig3 [--experiment STACK.tif]

simulates ``platelets-18-15`` in a 24 × 30 × 24 µm³ box and compares it, with ``tomocompare report``,
with an experiment: the stack given with ``--experiment`` (segmented on the fly; give ``--wavelength``
for its λ), or, without one, a stand-in — a second, independent run (another seed) seen through the
synthetic holo-tomography model (PSF 0.1 µm, halo, noise) at 0.25 µm voxels. The report
(``out/fig3/report/report.html``) holds Fig. 3c/g (density vs reduced thickness), 3d/h (orientation
mean and FWHM) and the 3D views of 3a/b/e/f, plus the agreement metrics.

Paper size: ``--paper`` runs the preset's 50 × 100 × 50 µm³ box (800 platelets, tens of minutes); the
study compares it with holo-tomography at 50 nm voxels (ESRF ID22NI), max density 0.45 (model) vs
0.41 (experiment) for the compact structure.
"""

from __future__ import annotations

import sim
from _common import parser, reduced
from tomocompare.imaging import synthetic_tomogram
from tomocompare.io import write_volume
from tomocompare.report import build_report
from tomocompare.voxelize import voxelize


def main():
    p = parser(__doc__, "out/fig3")
    p.add_argument("--experiment", default=None, help="experimental stack (tif, folder, h5:/dataset, zarr)")
    p.add_argument("--wavelength", type=float, default=None, help="λ of the experiment, µm")
    args = p.parse_args()
    out = args.output
    scene = sim.preset("platelets-18-15")
    if not args.paper:
        scene = reduced(scene)
    sim.run(scene, out / "model_run", n_procs=args.n_procs)
    experiment, lam = args.experiment, args.wavelength
    if experiment is None:
        twin = scene.replace(name=f"{scene.name}-seed2", seed=scene.seed + 1)
        res = sim.run(twin, out / "twin_run", n_procs=args.n_procs)
        final = res.trajectory().frame(-1)
        fraction = voxelize(final, voxel_size=0.25, box_um=tuple(final.meta["box_um"]), mode="fraction")
        stack = synthetic_tomogram(fraction, psf_sigma_um=0.1, halo=0.15, noise_sigma=0.03, seed=3)
        experiment = write_volume(stack, out / "experiment.tif")
        lam = scene.wavelength_um
    rdir = build_report(out / "model_run", experiment, out / "report", experiment_wavelength=lam,
                        model_label="DEM model", experiment_label="holo-tomography")
    print(f"report: {(rdir / 'report.html').resolve()}")


if __name__ == "__main__":
    main()
