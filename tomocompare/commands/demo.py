"""``tomocompare demo -o DIR``: the end-to-end demo (simulate → voxelize → image → segment → report)."""

from __future__ import annotations

from . import _options as opt


def register(subparsers):
    p = subparsers.add_parser(
        "demo", help="end-to-end demo: small LAMMPS run → synthetic tomography → segment → report",
        description="Run the embedded demo: the 'small' preset simulated with LAMMPS, its final frame voxelized, "
                    "a synthetic holo-tomography stack made from it, segmented back into particles, both sides "
                    "profiled and compared in DIR/report/report.html. Prints where the report is.")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="demo folder")
    p.add_argument("--quick", action="store_true", help="reduced size (a smaller scene), for tests")
    p.add_argument("--np", dest="n_procs", type=opt.int_range(1, 1024), default=1, help="MPI ranks of the LAMMPS run (default 1)")
    p.add_argument("--voxel-size", type=opt.positive_float, default=None, metavar="UM",
                   help="voxel size of the synthetic stack, µm (default 0.25)")
    p.add_argument("--seed", type=opt.seed, default=7, help="seed of the imaging noise, 0..2**63-1 (default 7)")
    p.add_argument("--no-render", action="store_true", help="skip the 3D renderings")
    p.set_defaults(func=run)


def run(args) -> int:
    from analysis import check_output
    from tomocompare.cli import RunError
    from tomocompare.demo import run_demo

    check_output(args.output, kind="container", option="-o")

    try:
        res = run_demo(args.output, quick=args.quick, n_procs=args.n_procs, voxel_size_um=args.voxel_size,
                       seed=args.seed, render=not args.no_render)
    except RuntimeError as exc:  # sim.SimulationError and other failures after the input was accepted
        if isinstance(exc, RunError):
            raise
        raise RunError(f"{type(exc).__name__}: {exc}".splitlines()[0]) from exc
    for stage, state in res.stages.items():
        if state != "done":
            print(f"note: {stage} {state}")
    sm = res.summary
    if "max_density_model" in sm:
        print(f"model: {sm['n_particles_model']} particles, max density {sm['max_density_model']:.3f}; "
              f"synthetic stack: max density {sm['max_density_experiment']:.3f} (voxels), "
              f"{sm['n_particles_segmented']} particles segmented; density RMS difference "
              f"{sm['density_rms_difference']:.4f}")
    print(f"demo finished in {res.timings_s['total']:.0f} s; summary: {res.files['summary'].resolve()}")
    if res.report is not None:
        print(f"report: {res.report.resolve()}")
    else:
        print(f"cross-section: {res.files['cross_section'].resolve()}")
    return 0
