"""``tomocompare voxelize PARTICLES -o OUT``: particle table → calibrated volume or synthetic stack."""

from __future__ import annotations

import argparse

from . import _options as opt

_IMAGING = ("psf_sigma", "halo", "noise_sigma", "poisson_photons", "bit_depth", "seed", "background", "foreground",
            "rings", "cupping", "fov_radius")


def register(subparsers):
    p = subparsers.add_parser(
        "voxelize", help="particle table → binary / fraction / labels volume, or a synthetic tomogram",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Voxelize a particle table (platelets = cylinders, cubes with their full quaternion "
                    "orientation, spheres) on a regular grid.\n\nModes:\n"
                    "  binary    uint8, 255 where the voxel centre is inside a particle (ImageJ's 0/255)\n"
                    "  fraction  float32 partial-volume occupancy in [0, 1] (exact for voxels cut by one flat\n"
                    "            face, adaptive subdivision near edges; overlaps summed and clipped at 1)\n"
                    "  labels    uint16/uint32 label = particle id (+1 when the table has id 0, so that\n"
                    "            0 is background) of the particle covering most of the voxel (>= 0.5)\n\n"
                    "Any of --psf-sigma, --halo, --noise-sigma, --poisson-photons, --bit-depth, --seed,\n"
                    "--background, --foreground, --rings, --cupping, --fov-radius makes OUT a synthetic\n"
                    "holo-tomography stack rendered from the fraction volume (contrast, Gaussian PSF,\n"
                    "Laplacian-of-Gaussian edge halo, cupping and ring artefacts about the rotation axis z,\n"
                    "Poisson and Gaussian noise, quantisation, cylindrical field of view; see tomocompare.imaging).\n\n"
                    "OUT's extension picks the format: .tif (ImageJ hyperstack, µm calibration; BigTIFF beyond\n"
                    "4 GB), .h5[:/dataset] and .zarr (OME-Zarr), all written slab by slab (the imaging too) within\n"
                    "--memory-limit; .vti (ParaView) in memory.")
    p.add_argument("particles", metavar="PARTICLES", help="particle table: .csv, .h5[:/group] or .npz")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="output volume (.tif, .h5, .zarr, .vti)")
    p.add_argument("--voxel-size", required=True, type=opt.positive_float, nargs="+", metavar="V",
                   help="voxel size in µm: one value, or three in z y x order (required)")
    p.add_argument("--box", type=opt.finite_float, nargs=6, metavar=("X0", "X1", "Y0", "Y1", "Z0", "Z1"), default=None,
                   help="grid bounds in µm (default: the particles' bounding spheres plus --margin)")
    p.add_argument("--margin", type=opt.nonnegative_float, default=None, metavar="M",
                   help="margin around the particles in µm when no --box is given (default two voxels)")
    p.add_argument("--mode", choices=("binary", "fraction", "labels"), default=None,
                   help="binary | fraction | labels (default binary; a synthetic stack always renders fraction)")
    p.add_argument("--supersample", type=opt.int_range(1, 32), default=None, metavar="N",
                   help="finest subdivision per axis (1, 2, 4, 8, 16, 32) of voxels cut by several faces "
                        "in fraction/labels mode (default 4)")
    p.add_argument("--labels-out", default=None, metavar="PATH",
                   help="also write the ground-truth labels volume (same grid) to PATH")
    g = p.add_argument_group("synthetic tomography (any of these makes OUT a grayscale stack)")
    g.add_argument("--psf-sigma", type=opt.nonnegative_float, default=None, metavar="UM", help="Gaussian PSF sd in µm (default 0)")
    g.add_argument("--halo", type=opt.finite_float, default=None, metavar="H",
                   help="phase-contrast edge-fringe amplitude (scale-normalised LoG), dimensionless (default 0)")
    g.add_argument("--noise-sigma", type=opt.nonnegative_float, default=None, metavar="S",
                   help="Gaussian noise sd on the normalised intensity scale (default 0)")
    g.add_argument("--poisson-photons", type=opt.positive_float, default=None, metavar="N",
                   help="photons per unit intensity for Poisson noise (default none)")
    g.add_argument("--bit-depth", type=int, choices=(8, 16, 32), default=None,
                   help="8 / 16 (uint, full range) or 32 (float32) (default 16)")
    g.add_argument("--background", type=opt.unit_float, default=None,
                   help="intensity of the matrix on the normalised scale [0, 1] (default 0.2)")
    g.add_argument("--foreground", type=opt.unit_float, default=None,
                   help="intensity of the particles on the normalised scale [0, 1], above --background "
                        "(default 0.8)")
    g.add_argument("--seed", type=opt.seed, default=None, help="noise seed, 0..2**63-1 (default: fresh entropy)")
    g.add_argument("--rings", type=opt.nonnegative_float, default=None, metavar="SD",
                   help="ring artefacts about the rotation axis (z through the box centre): sd of one offset per "
                        "one-voxel ring, normalised intensity (default 0)")
    g.add_argument("--cupping", type=opt.nonnegative_float, default=None, metavar="DEPTH",
                   help="cupping: intensity lost at the rotation axis, 0 at the field-of-view edge (default 0)")
    g.add_argument("--fov-radius", type=opt.positive_float, default=None, metavar="UM",
                   help="cylindrical field of view of this radius (µm) about the rotation axis; outside it the "
                        "stack is 0 (default: the whole box)")
    opt.add_scale_options(p)
    p.set_defaults(func=run)


def _streams(path) -> bool:
    """TIFF, HDF5 and zarr outputs are written slab by slab (out of core); .vti in memory."""
    from tomocompare.io import split_dataset_path

    file, _ = split_dataset_path(path)
    return file.name.lower().endswith((".h5", ".hdf5", ".zarr", ".tif", ".tiff"))


def _voxelize_to(table, path, mode, args, imaging=None):
    """Voxelize (and image) to ``path``: slab by slab for TIFF/HDF5/zarr, in memory then write_volume for .vti."""
    from tomocompare.io import write_volume
    from tomocompare.voxelize import voxelize

    kw = dict(voxel_size=args.voxel_size, box_um=args.box, margin_um=args.margin, mode=mode,
              supersample=args.supersample, memory_limit=args.memory_limit, imaging=imaging)
    if _streams(path):
        return voxelize(table, out=path, scheduler=args.scheduler, **kw)
    vol = voxelize(table, **kw)
    write_volume(vol, path)
    return vol


def _output(option, path):
    """The declared output of ``path``, its format checked now (before any work)."""
    from analysis import InputError, Output
    from tomocompare.io import split_dataset_path, volume_format

    if path is None:
        return Output(option, None)
    file, _ = split_dataset_path(path)
    if not file.name.lower().endswith(".vti"):
        try:
            fmt = volume_format(path)
        except InputError:
            fmt = None
        if fmt not in ("tiff", "hdf5", "zarr"):
            raise InputError(f"{option} {file}: unknown volume format {file.suffix!r}; "
                             "known: .tif/.tiff, .h5/.hdf5[:/dataset], .zarr, .vti")
    return Output(option, path, "zarr" if file.name.lower().endswith(".zarr") else "file")


def _imaging_options(imaging) -> dict:
    from analysis import InputError

    kw = {"psf_sigma_um": imaging.get("psf_sigma", 0.0), "halo": imaging.get("halo", 0.0),
          "noise_sigma": imaging.get("noise_sigma", 0.0), "poisson_photons": imaging.get("poisson_photons"),
          "bit_depth": imaging.get("bit_depth", 16), "background": imaging.get("background", 0.2),
          "foreground": imaging.get("foreground", 0.8), "seed": imaging.get("seed"),
          "rings": imaging.get("rings", 0.0), "cupping": imaging.get("cupping", 0.0),
          "fov_radius_um": imaging.get("fov_radius")}
    if not kw["foreground"] > kw["background"]:
        raise InputError(f"--foreground {kw['foreground']:g} must exceed --background {kw['background']:g} "
                         "(else the stack shows no particle)")
    return kw


def run(args) -> int:
    from analysis import InputError, output_set

    imaging = {k: getattr(args, k) for k in _IMAGING if getattr(args, k) is not None}
    if imaging and args.mode not in (None, "fraction"):
        raise InputError(f"a synthetic stack renders the fraction volume; --mode {args.mode} cannot be "
                         "combined with the imaging options (use --labels-out for labels)")
    kw = _imaging_options(imaging) if imaging else None
    outputs = [_output("-o", args.output), _output("--labels-out", args.labels_out)]
    with output_set(outputs, inputs=[args.particles]):  # checked now, written together at the end
        return _run(args, kw)


def _run(args, kw) -> int:
    from analysis import read_particles

    table = read_particles(args.particles)
    out = args.output
    if kw is None:
        vol = _voxelize_to(table, out, args.mode or "binary", args)
        what = vol.kind
    else:
        vol = _voxelize_to(table, out, "fraction", args, imaging=kw)
        what = f"grayscale ({vol.meta['imaging']['bit_depth']}-bit, SNR {vol.meta['imaging']['snr']:.3g})"
    lab = _voxelize_to(table, args.labels_out, "labels", args) if args.labels_out else None
    print(f"voxelize: {len(table)} particles → {what} volume {vol.shape} (z, y, x) at "
          f"{'×'.join(f'{v:g}' for v in vol.voxel_size_um)} µm: {out}")
    if lab is not None:
        print(f"voxelize: labels {lab.shape} (label = id + {lab.meta.get('label_offset', 0)}): {args.labels_out}")
    return 0
