"""``tomocompare simulate SCENE.toml|--preset NAME -o RUN/ [--np N] [--resume] [--max-steps N]``."""

from __future__ import annotations

import argparse

from . import _options as opt

__all__ = ["register", "run"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "simulate", help="run the LAMMPS DEM of particles compacted by two moving ice fronts",
        description="Run the DEM model (study section 2.4) of a scene into a run directory: run.json, "
                    "trajectory.h5 (frames /frames/NNNNNN readable by read_particles), final.csv, log.lammps, "
                    "restart files.", formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("scene", nargs="?", help="scene TOML file (see sim.scene)")
    p.add_argument("--preset", help="a shipped scene instead of a file (see --list-presets)")
    p.add_argument("--list-presets", action="store_true", help="print the shipped presets and exit")
    p.add_argument("-o", "--output", help="run directory")
    p.add_argument("--np", type=opt.int_range(1, 1024), default=1, dest="n_procs",
                   help="MPI ranks (the mpich wheel's mpiexec); on an idle 2-core machine 2 ranks run the study scale "
                        "~1.5x faster than 1 (no gain when the cores are busy: benchmarks/results_simulate.md)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run from its last frame")
    p.add_argument("--max-steps", type=opt.int_range(1), default=None,
                   help="stop after this many time steps (the run stays resumable)")
    p.set_defaults(func=run)


def run(args) -> int:
    import sim
    from analysis import InputError

    from ..cli import RunError

    if args.list_presets:
        for name in sim.list_presets():
            print(f"{name}\t{sim.preset(name)!r}")
        return 0
    if args.output is None:
        raise InputError("-o RUN/ is required")
    if args.scene and args.preset:
        raise InputError("give a scene file or --preset, not both")
    from analysis import check_output

    check_output(args.output, kind="container", option="-o", inputs=[args.scene] if args.scene else ())
    if args.scene:
        scene = sim.load_scene(args.scene)
    elif args.preset:
        scene = sim.preset(args.preset)
    elif args.resume:
        scene = None
    else:
        raise InputError("give a scene file or --preset NAME (or --resume an existing run)")
    try:
        result = sim.run(scene, args.output, n_procs=args.n_procs, resume=args.resume, max_steps=args.max_steps)
    except sim.SimulationError as exc:
        raise RunError(str(exc)) from None
    print(f"{result.run_dir}: {result.status} ({result.stop_reason}) after {result.steps} steps, "
          f"{result.time_s:.4g} s simulated, {result.n_frames} frames, engulfed {result.engulfed_fraction:.1%}, "
          f"{result.wall_time_s:.1f} s wall")
    return 0
