"""``tomocompare phase-diagram``: sweep particle size × front velocity (× volume fraction) on Dask."""

from __future__ import annotations

import argparse
import math
import sys

from . import _options as opt


def _floats(text):
    """Positive finite numbers separated by commas."""
    try:
        vals = [float(v) for v in text.replace(",", " ").split()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}") from None
    if not vals:
        raise argparse.ArgumentTypeError("expected at least one number")
    if not all(math.isfinite(v) and v > 0 for v in vals):
        raise argparse.ArgumentTypeError(f"every value must be a finite number > 0, got {text!r}")
    return vals


def _fractions(text):
    """Volume fractions in (0, 1) separated by commas."""
    vals = _floats(text)
    if not all(v < 1 for v in vals):
        raise argparse.ArgumentTypeError(f"every volume fraction must be in (0, 1), got {text!r}")
    return vals


def register(subparsers):
    p = subparsers.add_parser(
        "phase-diagram", help="sweep size × velocity (× volume fraction), classify, draw Fig. 4",
        description="Run one simulation per point of the grid radius × velocity (× volume fraction) as Dask "
                    "tasks, classify each final wall as compact / sandwich / engulfed and draw the classes over "
                    "an iso-density map of the wall density (OUT/phase_diagram.png, .csv, .json). Each point "
                    "writes OUT/points/<key>/; a rerun skips finished points and continues unfinished ones; a "
                    "failed point is reported and the others go on.")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="sweep folder")
    p.add_argument("--radii", type=_floats, default=[3.0, 4.0, 5.0], metavar="R1,R2,...",
                   help="mean platelet radii, µm (default 3,4,5)")
    p.add_argument("--velocities", type=_floats, default=[15.0, 25.0, 40.0], metavar="V1,V2,...",
                   help="front velocities, µm/s (default 15,25,40)")
    p.add_argument("--volume-fractions", type=_fractions, default=None, metavar="F1,F2,...",
                   help="initial volume fractions (default: the base scene's)")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--preset", default="small", help="base scene preset (default small)")
    src.add_argument("--scene", default=None, metavar="SCENE.toml", help="base scene file")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="existing Dask scheduler (e.g. tcp://host:8786); default: a LocalCluster")
    p.add_argument("--workers", type=opt.int_range(1, 1024), default=None, help="LocalCluster worker processes (default cores // np)")
    p.add_argument("--np", dest="n_procs", type=opt.int_range(1, 1024), default=1, help="MPI ranks per LAMMPS run (default 1)")
    p.add_argument("--bins", type=opt.bins, default=40, help="profile bins (default 40)")
    p.set_defaults(func=run)


def run(args) -> int:
    from analysis import check_output
    from tomocompare.phase_diagram import sweep

    check_output(args.output, kind="container", option="-o", inputs=[args.scene] if args.scene else ())

    result = sweep(args.output, radii_um=args.radii, velocities_um_s=args.velocities,
                   volume_fractions=args.volume_fractions or [None], base=args.scene or args.preset,
                   scheduler=args.scheduler, n_workers=args.workers, n_procs=args.n_procs,
                   measure_options={"bins": args.bins})
    counts = {}
    for p in result.points:
        k = p.get("structure") if p["status"] != "failed" else "failed"
        counts[k] = counts.get(k, 0) + 1
    print(f"phase diagram: {result.figure.resolve()}  ({', '.join(f'{v} {k}' for k, v in counts.items())})")
    for p in result.failed:
        print(f"  point {p['key']} failed: {p.get('error')}", file=sys.stderr)
    return 0
