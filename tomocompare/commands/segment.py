"""``tomocompare segment STACK -o PARTICLES.csv``: grey-value stack → particle table (+ label volume)."""

from __future__ import annotations

import argparse
import sys

from analysis import InputError, Output, output_set, split_dataset_path

from . import _options as opt

__all__ = ["register", "run"]

_TABLE_SUFFIXES = (".csv", ".h5", ".hdf5", ".npz")
_LABEL_SUFFIXES = (".tif", ".tiff", ".h5", ".hdf5", ".zarr")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "segment", help="segment a tomogram into particles (labels + particle table)",
        description="Denoise, threshold and separate touching platelets in a grey-value stack; write the "
                    "particle table (docs/contracts.md columns + volume_um3, touches_edge) and optionally the labels.")
    p.add_argument("stack", metavar="STACK", help="stack.tif, folder of slices, file.h5[:/dataset] or store.zarr")
    p.add_argument("-o", "--output", required=True, metavar="PARTICLES",
                   help="particle table: .csv, .h5[:/group] or .npz")
    p.add_argument("--labels", metavar="OUT", help="also write the label volume (.tif, .h5[:/dataset], .zarr)")
    p.add_argument("--voxel-size", type=opt.positive_float, nargs="+", metavar="V",
                   help="voxel size in µm (one value or z y x); required when the stack has no calibration")
    p.add_argument("--threshold", type=opt.threshold_value, default="otsu", metavar="METHOD|VALUE",
                   help="voxels at or above it are solid: an ImageJ Auto Threshold method as Fiji computes it "
                        "on the denoised stack (default, otsu, isodata, li, triangle, huang, mean, maxentropy, "
                        "...; default otsu), midpoint (half-way between the class peaks, volume-preserving), "
                        "or a grey value")
    p.add_argument("--denoise", default="auto", choices=("auto", "none", "gaussian", "median", "nl-means"),
                   help="denoising filter (auto: Gaussian with σ from the measured SNR)")
    p.add_argument("--denoise-strength", type=opt.nonnegative_float, metavar="S",
                   help="Gaussian σ or median half-width (voxels), nl-means h (in noise σ)")
    p.add_argument("--separation", default=None, choices=("oriented", "watershed", "none"),
                   help="separation of touching particles (default by shape: oriented for platelets and spheres, "
                        "grey-value dips and thickness along the particle normal; watershed for cubes)")
    p.add_argument("--shape", default="platelet", choices=("platelet", "cube", "sphere"),
                   help="particle shape for sizes and orientation")
    p.add_argument("--min-size", type=opt.int_range(1), metavar="N", help="smallest particle in voxels (default 64)")
    p.add_argument("--thickness-um", type=opt.positive_float, metavar="T",
                   help="known platelet thickness in µm for the thickness cuts (default: estimated)")
    p.add_argument("--no-fill-holes", action="store_true", help="do not fill enclosed cavities")
    p.add_argument("--chunks", type=opt.int_range(8), metavar="N",
                   help="process in blocks of N³ voxels (out of core; same result as whole-volume; default: "
                        "from --memory-limit)")
    opt.add_scale_options(p)
    p.set_defaults(func=run)


def _check_format(option, path, suffixes, what):
    file, _ = split_dataset_path(path)
    if file.suffix.lower() not in suffixes:
        raise InputError(f"{option} {file}: unknown {what} format {file.suffix!r}; known: {list(suffixes)}")
    return file


def run(args: argparse.Namespace) -> int:
    table_file = _check_format("-o", args.output, _TABLE_SUFFIXES, "particle-table")
    labels_file = _check_format("--labels", args.labels, _LABEL_SUFFIXES, "label-volume") if args.labels else None
    labels_kind = "zarr" if labels_file is not None and labels_file.suffix.lower() == ".zarr" else "file"
    with output_set([Output("-o", args.output), Output("--labels", args.labels, labels_kind)], inputs=[args.stack]):
        return _run(args, table_file, labels_file)


def _run(args, table_file, labels_file) -> int:
    import numpy as np

    from analysis import write_particles
    from tomocompare.io import read_volume, write_volume
    from tomocompare.segment import segment

    voxel_size = None
    if args.voxel_size is not None:
        voxel_size = args.voxel_size[0] if len(args.voxel_size) == 1 else tuple(args.voxel_size)
    volume = read_volume(args.stack, voxel_size=voxel_size, lazy=True)  # read block by block
    if volume.kind not in ("grayscale", "fraction", "binary"):
        raise InputError(f"expected a grey-value stack, got a {volume.kind} volume", file=args.stack)
    result = segment(volume, threshold=args.threshold, denoise=args.denoise, denoise_strength=args.denoise_strength,
                     separation=args.separation, shape=args.shape, min_size_voxels=args.min_size,
                     fill_holes=not args.no_fill_holes, thickness_um=args.thickness_um, chunks=args.chunks,
                     memory_limit=args.memory_limit, scheduler=args.scheduler)
    if labels_file is not None:
        ids = np.asarray(result.table["id"])
        # label value = table id: the largest is known, no pass over the labels to find it
        write_volume(result.labels, args.labels, max_value=int(ids.max()) if ids.size else 0)
    write_particles(result.table, args.output)  # both are committed together when both are written
    print(f"{len(result.table)} particles (threshold {result.threshold:g}, separation {result.meta['separation']}) "
          f"→ {table_file}" + (f", labels → {labels_file}" if labels_file else ""))
    grey = result.meta["volume_fraction_grey"]
    print(f"solid volume fraction: {result.meta['volume_fraction_binary']:.4f} segmented voxels, "
          + (f"{grey:.4f} from the grey values (partial volume)" if grey is not None else "grey-value estimate n/a"))
    for warning in [*result.meta["warnings"], *result.meta["grey_levels"]["warnings"]]:  # fit and density check, grey levels
        print(f"warning: {warning}", file=sys.stderr)
    return 0
