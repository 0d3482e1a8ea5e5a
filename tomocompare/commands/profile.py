"""``tomocompare profile INPUT...``: density, orientation and percolation across the wall."""

from __future__ import annotations

import re
from pathlib import Path

from analysis import DEFAULT_CONTACT_TOLERANCE_UM, Output, output_set

from . import _options as opt


def register(subparsers):
    p = subparsers.add_parser(
        "profile", help="density / orientation / percolation profile across the wall",
        description="Density profile across the wall in reduced coordinates, orientation mean and FWHM, "
                    "percolating networks and structure, for particle tables, stacks, run directories "
                    "(the jam frame, else the final one; --time-lapse: every frame) or trajectories "
                    "(time-lapse: one Results row per frame). Several inputs give one Results table and "
                    "one profile per input.")
    p.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="stack (tif/folder/h5/zarr), particle table (csv/h5/npz), run dir or trajectory.h5")
    p.add_argument("-o", "--output", required=True, metavar="PROFILE.csv", help="profile CSV (batch: stem_NAME.csv)")
    opt.add_axis_option(p, default_text="x; for a trajectory the run's wall_axis",
                        more="Every wall along it is measured (one Results row per wall)")
    p.add_argument("--wavelength", type=opt.wavelength, default=None, metavar="L|auto",
                   help="structural wavelength λ in µm, or 'auto' (period of the profile); "
                        "default: the input's metadata, else auto")
    p.add_argument("--bins", type=opt.bins, default=40, help="profile bins over the box (default 40)")
    p.add_argument("--connectivity", type=int, default=26, choices=(6, 18, 26),
                   help="voxel connectivity of connected regions (default 26)")
    p.add_argument("--voxel-size", type=opt.positive_float, nargs="+", default=None, metavar="V",
                   help="voxel size in µm (one value, or z y x) for stacks without calibration")
    opt.add_stack_options(p, tables=True)
    p.add_argument("--contact-tolerance", type=opt.nonnegative_float, default=DEFAULT_CONTACT_TOLERANCE_UM,
                   metavar="UM",
                   help=f"particles closer than this touch, µm (default {DEFAULT_CONTACT_TOLERANCE_UM})")
    p.add_argument("--json", default=None, metavar="SUMMARY.json", help="summary JSON (batch: a list)")
    p.add_argument("--plot", default=None, metavar="DIR", help="write PNG plots into DIR")
    p.add_argument("--time-lapse", action="store_true",
                   help="run directories: measure every frame of trajectory.h5 (one Results row per frame) "
                        "instead of the jam frame")
    p.add_argument("--results", default=None, metavar="RESULTS.csv",
                   help="Results table, one row per input or frame (batch default: PROFILE stem_results.csv)")
    opt.add_scale_options(p)
    p.set_defaults(func=run)


def _name(path, i, names):
    stem = Path(str(path).split(".h5:")[0]).name
    stem = re.sub(r"\.(csv|npz|h5|hdf5|tif|tiff|zarr)$", "", stem, flags=re.I)
    stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", stem) or f"input{i}"
    return f"{i}_{stem}" if stem in names else stem


def run(args) -> int:
    from .. import profile as pr

    vs = None if args.voxel_size is None else (args.voxel_size[0] if len(args.voxel_size) == 1
                                                 else tuple(args.voxel_size))
    out = Path(args.output)
    batch = len(args.inputs) > 1
    names: list[str] = []
    for i, path in enumerate(args.inputs):
        names.append(_name(path, i, names))
    targets = [out] if not batch else [out.with_name(f"{out.stem}_{n}{out.suffix or '.csv'}") for n in names]
    results = args.results or (str(out.with_name(f"{out.stem}_results.csv")) if batch else None)
    outputs = [Output("-o" if not batch else f"-o (input {n})", t) for n, t in zip(names, targets)]
    outputs += [Output("--json", args.json), Output("--results", results), Output("--plot", args.plot, "container")]
    with output_set(outputs, inputs=args.inputs):  # checked before any work; written together at the end
        return _run(args, pr, vs, batch, names, targets, results)


def _run(args, pr, vs, batch, names, targets, results) -> int:
    want_summary = bool(args.json or args.results or args.plot or batch)
    kinds = [pr.input_kind(p) for p in args.inputs]  # fail before measuring anything
    for path, kind in zip(args.inputs, kinds):
        pr.check_time_lapse(path, kind, args.time_lapse)
    common = dict(axis=args.axis or "x", wavelength=args.wavelength, bins=args.bins)
    rows, summaries = [], []
    jobs = []
    for path, kind, name, target in zip(args.inputs, kinds, names, targets):
        timelapse = kind == "trajectory" or (kind == "run" and args.time_lapse)
        if timelapse:
            tl = pr.measure_trajectory(path, axis=args.axis,
                                       wavelength=args.wavelength, bins=args.bins,
                                       contact_tolerance_um=args.contact_tolerance, percolation=want_summary)
            jobs.append(("timelapse", name, target, tl))
            for j, s in enumerate(tl.summaries):
                rows.append(pr.results_row(s, input=str(path), frame=int(tl.frame[j]), time_s=tl.time_s[j],
                                           interface_position_um=tl.interface_position_um[j]))
                summaries.append({"input": str(path), "frame": int(tl.frame[j]), **s})
        else:
            r = pr.measure(path, **common, connectivity=args.connectivity, voxel_size=vs, threshold=args.threshold,
                           contact_tolerance_um=args.contact_tolerance, percolation=want_summary,
                           density=args.density, mask=args.mask, fov=args.fov, roi_um=args.roi, flatten=args.flatten,
                           grey_levels=args.grey_levels, memory_limit=args.memory_limit, scheduler=args.scheduler)
            jobs.append(("single", name, target, r))
            wall_rows = pr.wall_results_rows(r.summary, input=str(path))
            rows.extend(wall_rows if len(wall_rows) > 1 else [pr.results_row(r.summary, input=str(path))])
            summaries.append(r.summary if not batch else {"input": str(path), **r.summary})
    # all measured: now write
    for kind, name, target, res in jobs:
        if kind == "single":
            pr.write_profile_csv(res.profile, target)
            if len(res.walls.get("complete") or []) > 1:
                pr.write_walls_csv(res.walls, target.with_name(f"{target.stem}_walls{target.suffix or '.csv'}"))
            if args.plot:
                pr.plot_profile(res, args.plot, name=name)
        else:
            import numpy as np

            cols = {k: np.concatenate([p[k] for p in res.profiles]) for k in pr.PROFILE_COLUMNS}
            nb = len(res.profiles[0]["density"])
            extra = dict(frame=np.repeat(res.frame, nb), time_s=np.repeat(res.time_s, nb))
            pr.write_profile_csv(cols, target, extra=extra)
            if args.plot:
                pr.plot_timelapse(res, args.plot, name=name)
                pr.plot_profile(res.results[-1], args.plot, name=f"{name}_last")
    if args.json:
        single = not batch and len(summaries) == 1 and jobs[0][0] == "single"
        pr.write_summary_json(summaries[0] if single else summaries, args.json)
    if results:
        pr.write_results_csv(rows, results)
    for s in summaries:
        for w in s.get("warnings") or []:
            import sys

            print(f"tomocompare profile: warning: {s.get('input', args.inputs[0])}: {w}", file=sys.stderr)
    return 0
