"""``tomocompare report --model M --experiment E -o REPORT/``: the model next to the experiment."""

from __future__ import annotations

import argparse

from . import _options as opt


def _voxel(values):
    """``--voxel-size`` values (one, or three in z y x order) → validated tuple, or None."""
    from analysis import validate_voxel_size

    if values is None:
        return None
    return validate_voxel_size(values if len(values) > 1 else values[0])


def _seg_threshold(text):
    if text in ("otsu", "midpoint", "isodata", "li", "triangle"):
        return text
    try:
        return opt.finite_float(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(
            f"threshold must be otsu, midpoint, isodata, li, triangle or a grey value, got {text!r}") from None


def add_segment_options(parser):
    """Options of the on-the-fly segmentation of stacks (shared with ``demo``)."""
    g = parser.add_argument_group("segmentation of stacks (passed to tomocompare.segment)")
    g.add_argument("--seg-threshold", type=_seg_threshold, default=None, metavar="METHOD|VALUE",
                   help="segmentation threshold: otsu, midpoint, isodata, li, triangle or a grey value "
                        "(default otsu)")
    g.add_argument("--denoise", choices=("auto", "none", "gaussian", "median", "nl-means"), default=None,
                   help="denoising before thresholding (default auto: from the SNR)")
    g.add_argument("--separation", choices=("oriented", "watershed", "none"), default=None,
                   help="how touching particles are split (default: segment's)")
    g.add_argument("--shape", choices=("platelet", "cube", "sphere"), default=None,
                   help="particle shape fitted to each segment (default: platelet)")
    g.add_argument("--min-size", type=opt.int_range(1), default=None, metavar="VOXELS",
                   help="smallest segment kept, voxels (default: segment's)")
    return g


def segment_options(args) -> dict:
    opts = {"threshold": args.seg_threshold, "denoise": args.denoise, "separation": args.separation,
            "shape": args.shape, "min_size_voxels": args.min_size}
    return {k: v for k, v in opts.items() if v is not None}


def register(subparsers):
    p = subparsers.add_parser(
        "report", help="compare a model with an experiment: HTML + PNG + JSON report",
        description="Measure a model and an experiment the same way (density, orientation, networks on the "
                    "reduced coordinate ξ = (x − wall centre)/λ) and write REPORT/report.html (self-contained), "
                    "the figures as PNG and REPORT/report.json (metrics, summaries, provenance). "
                    "M and E are each a simulation run directory, a particle table (.csv, .npz, .h5[:/group]) "
                    "or a stack (.tif, folder of slices, .h5:/dataset, .zarr), segmented on the fly.")
    p.add_argument("--model", required=True, metavar="M", help="run directory, particle table or stack")
    p.add_argument("--experiment", required=True, metavar="E", help="run directory, particle table or stack")
    p.add_argument("-o", "--output", required=True, metavar="REPORT", help="report folder (replaced if an earlier report)")
    opt.add_axis_option(p, default="x", default_text="x",
                        more="Each side is measured along its own normal (auto: a run's recorded wall_axis, else "
                             "detected); with 'auto', a vector or several walls on a side, both sides are compared "
                             "on the mean reduced profile of their walls, ξ about each wall's own centre")
    opt.add_axis_option(p, "--model-axis", default=None, default_text="--axis", more="The model only")
    opt.add_axis_option(p, "--experiment-axis", default=None, default_text="--axis", more="The experiment only")
    p.add_argument("--bins", type=opt.bins, default=40, help="profile bins over the box along the axis (default 40)")
    p.add_argument("--orientation-bins", type=opt.int_range(1, 1000), default=10,
                   help="coarse ξ bins of the orientation-vs-thickness figure (default 10)")
    p.add_argument("--wavelength", type=opt.wavelength, default=None, metavar="L|auto",
                   help="structural wavelength λ in µm for both sides; 'auto' estimates it from the period of "
                        "the density profile (default: the λ recorded in the input, else estimated)")
    p.add_argument("--model-wavelength", type=opt.wavelength, default=None, metavar="L|auto")
    p.add_argument("--experiment-wavelength", type=opt.wavelength, default=None, metavar="L|auto")
    p.add_argument("--voxel-size", type=opt.positive_float, nargs="+", default=None, metavar="V",
                   help="voxel size in µm (one value, or three in z y x order) for stacks without calibration")
    p.add_argument("--model-voxel-size", type=opt.positive_float, nargs="+", default=None, metavar="V",
                   help="voxel size of the model stack only")
    p.add_argument("--experiment-voxel-size", type=opt.positive_float, nargs="+", default=None, metavar="V",
                   help="voxel size of the experiment stack only")
    p.add_argument("--connectivity", type=int, choices=(6, 18, 26), default=26,
                   help="connected-region connectivity for volumes (default 26)")
    p.add_argument("--contact-tolerance", type=opt.nonnegative_float, default=None, metavar="UM",
                   help="gap (µm) below which two particles touch, for networks (default: profile's)")
    opt.add_stack_options(p, sample_more="either side's stack, as profile (runs and tables ignore it); the "
                                         "segmented particles are those centred in the sample")
    p.add_argument("--no-render", action="store_true", help="skip the 3D renderings")
    p.add_argument("--title", default=None, help="report title")
    add_segment_options(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from analysis import Output, output_set
    from tomocompare.report import build_report

    with output_set([Output("-o", args.output, "report")], inputs=[args.model, args.experiment, args.mask]):
        out = build_report(args.model, args.experiment, args.output, axis=args.axis, model_axis=args.model_axis,
                           experiment_axis=args.experiment_axis, bins=args.bins,
                           wavelength=args.wavelength, model_wavelength=args.model_wavelength,
                           experiment_wavelength=args.experiment_wavelength, voxel_size=_voxel(args.voxel_size),
                           model_voxel_size=_voxel(args.model_voxel_size),
                           experiment_voxel_size=_voxel(args.experiment_voxel_size),
                           threshold=args.threshold, connectivity=args.connectivity,
                           contact_tolerance_um=args.contact_tolerance, segment_options=segment_options(args),
                           orientation_bins=args.orientation_bins, render=not args.no_render, title=args.title,
                           mask=args.mask, fov=args.fov, roi_um=args.roi, flatten=args.flatten, density=args.density,
                           grey_levels=args.grey_levels)
    print(f"report: {(out / 'report.html').resolve()}")
    return 0
