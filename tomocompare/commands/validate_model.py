"""``tomocompare validate-model``: the study's cases through the toolkit, VALIDATION.md with every number."""

from __future__ import annotations

import argparse


def _scale(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1], got {text!r}") from None
    if not 0 < v <= 1:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1], got {text!r}")
    return v


def _positive_int(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def register(subparsers):
    p = subparsers.add_parser(
        "validate-model", help="run the study's cases and write VALIDATION.md (the model next to the study)",
        description="Simulate the study's phase-diagram grid (platelets φ 0.10/0.18 × 7, 15, 25, 40 µm/s), its "
                    "compact and slow cases and the cube cases on Dask, measure them as `profile` does and write "
                    "OUT/VALIDATION.md: every number of the study next to the model's, mean ± sd over the seeds. "
                    "Finished points are reused on a rerun.")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="output folder")
    p.add_argument("--scale", type=_scale, default=0.5, help="box edges × SCALE (1 = the study's box; default 0.5)")
    p.add_argument("--seeds", type=_positive_int, default=3, help="seeds 1..N (default 3)")
    p.add_argument("--compare", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="also the grid and cubes with this scene change (an interpretation), e.g. "
                        "model.thermal_noise=on; several changes at once joined by '+' "
                        "(model.drag=stokes+model.lateral_boundaries=periodic); repeatable")
    p.add_argument("--no-cubes", action="store_true", help="skip the cube cases (Fig. 6)")
    p.add_argument("--cases-only", action="store_true",
                   help="only the compact (φ 0.18, 15 µm/s) and slow (φ 0.18, 7 µm/s) platelet cases and the cube "
                        "case φ 0.18 at 15 µm/s: a full-scale check without the whole grid")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="existing Dask scheduler")
    p.add_argument("--workers", type=_positive_int, default=None, help="LocalCluster worker processes")
    p.set_defaults(func=run)


def run(args) -> int:
    from tomocompare.validate import parse_changes, validate_model

    changes = [parse_changes(c) for c in args.compare]
    v = validate_model(args.output, scale=args.scale, seeds=range(1, args.seeds + 1), compare=changes,
                       cubes=not args.no_cubes, cases_only=args.cases_only, scheduler=args.scheduler, n_workers=args.workers)
    print(f"validate-model: {v.report.resolve()}")
    return 0
