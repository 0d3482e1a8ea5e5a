"""Option value types shared by the subcommands: checked while parsing, one line naming the option.

Each function is an ``argparse`` ``type=``: it turns the text into a value or raises
``argparse.ArgumentTypeError``, which the parser prints as
``tomocompare SUBCOMMAND: error: argument --bins: must be an integer in 1..100000, got '0'``.
"""

from __future__ import annotations

import argparse
import math

__all__ = ["positive_float", "nonnegative_float", "finite_float", "unit_float", "int_range", "seed",
           "wavelength", "threshold_value", "bins", "wall_axis", "add_axis_option", "AXIS_HELP", "memory_size",
           "add_scale_options", "add_stack_options", "THRESHOLD_HELP", "MAX_SEED"]
#: Seeds are non-negative 63-bit integers (numpy's SeedSequence accepts them all).
MAX_SEED = 2**63 - 1


def _number(text) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


def finite_float(text) -> float:
    """Any finite number."""
    v = _number(text)
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return v


def positive_float(text) -> float:
    """A finite number > 0 (sizes, lengths, σ)."""
    v = finite_float(text)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return v


def nonnegative_float(text) -> float:
    """A finite number >= 0 (tolerances, margins, noise)."""
    v = finite_float(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text!r}")
    return v


def unit_float(text) -> float:
    """A number in [0, 1] (intensities on the normalised scale)."""
    v = finite_float(text)
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"must be a number in [0, 1], got {text!r}")
    return v


def int_range(lo: int, hi: int | None = None):
    """An ``argparse`` type accepting integers in ``lo..hi`` (``hi`` None: no upper bound)."""

    def parse(text) -> int:
        try:
            v = int(str(text).strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if v < lo or (hi is not None and v > hi):
            span = f"{lo}..{hi}" if hi is not None else f">= {lo}"
            raise argparse.ArgumentTypeError(f"must be an integer {'in ' if hi is not None else ''}{span}, "
                                             f"got {text!r}")
        return v

    parse.__name__ = f"int_range_{lo}_{hi}"
    return parse


seed = int_range(0, MAX_SEED)
seed.__doc__ = "A noise seed: an integer in 0..2**63-1."


def bins(text) -> int:
    """A profile bin count in 1..analysis.MAX_BINS."""
    from analysis import MAX_BINS

    return int_range(1, MAX_BINS)(text)


def wavelength(text):
    """``auto`` or a structural wavelength > 0 in µm."""
    if str(text).strip().lower() == "auto":
        return "auto"
    try:
        return positive_float(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"must be 'auto' or a length > 0 in µm, got {text!r}") from None


def threshold_value(text):
    """A method name of :data:`analysis.THRESHOLD_METHODS` (lower case) or a finite grey value
    (checked by :func:`analysis.parse_threshold`)."""
    from analysis import InputError, parse_threshold

    try:
        v = float(text)
    except ValueError:
        try:
            return parse_threshold(str(text))
        except InputError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"a grey value must be finite, got {text!r}")
    return v


#: What ``--axis`` accepts, in words (``profile`` and ``report`` share the option: :func:`add_axis_option`).
AXIS_HELP = ("wall normal: axis x, y or z, 'auto' (detected from the data: spectral peak of the solid fraction, "
             "refined, with an uncertainty) or a vector NX,NY,NZ (x, y, z order)")


def wall_axis(text) -> str:
    """``x``, ``y``, ``z``, ``auto`` or a normal ``NX,NY,NZ`` (checked by :func:`analysis.parse_wall_normal`)."""
    from analysis import InputError, parse_wall_normal

    try:
        parse_wall_normal(str(text))
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return str(text).strip().lower()


def add_axis_option(parser, *flags, default=None, default_text: str = "x", more: str = ""):
    """The one ``--axis`` option (:data:`AXIS_HELP`, type :func:`wall_axis`) on ``parser``.

    ``flags``: the option strings (default ``--axis``); ``default_text`` says what the default means;
    ``more`` is appended to the help.
    """
    return parser.add_argument(*(flags or ("--axis",)), type=wall_axis, default=default, metavar="x|y|z|auto|NX,NY,NZ",
                               help=f"{AXIS_HELP} (default {default_text}){'. ' + more if more else ''}")


def memory_size(text) -> int:
    """A memory budget: ``512M``, ``4G``, ``2.5GiB``, bytes, or ``25%`` of RAM (at least 1 MiB)."""
    from analysis import InputError
    from tomocompare._budget import parse_memory_limit

    try:
        return parse_memory_limit(text)
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_scale_options(parser, *, scheduler: bool = True) -> None:
    """``--memory-limit`` (and ``--scheduler``): the options of the stages that run large stacks."""
    from tomocompare._budget import DEFAULT_FRACTION

    parser.add_argument("--memory-limit", type=memory_size, default=None, metavar="SIZE",
                        help=f"memory budget, e.g. 4G, 512M or 25%% (default {100 * DEFAULT_FRACTION:g}%% of RAM): "
                             "larger stacks are processed block by block from disk, with the same result")
    if not scheduler:
        return
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run the blocks on an existing Dask scheduler (e.g. tcp://host:8786); the same block "
                             "plan and result as on this machine")


#: What ``--threshold`` of a stack's voxels accepts, in words (``profile`` and ``report``: :func:`add_stack_options`).
THRESHOLD_HELP = ("stacks: voxels at or above it are solid; an ImageJ Auto Threshold method on the stack histogram, "
                  "as Fiji computes it (default, otsu, isodata, li, triangle, huang, mean, maxentropy, ...), "
                  "midpoint (half-way between the matrix and solid peaks) or a grey value. Within --mask, --fov or "
                  "--roi the histogram is the sample's, after --flatten. Default: otsu along x, y or z over the "
                  "whole stack (Fiji's value), midpoint along any other normal or within a sample boundary")


def add_stack_options(parser, *, tables: bool = False, sample_more: str = "") -> None:
    """The options of how a stack is measured, one definition for ``profile`` and ``report``: ``--threshold``,
    ``--density``, ``--grey-levels``, the sample's boundary (``--mask``, ``--fov``, ``--roi``) and ``--flatten``.

    ``tables``: ``--roi`` applies to particle tables too (``profile``); ``sample_more`` is appended to the
    help of the three sample options. Values are checked here as far as text allows, the rest by
    :func:`tomocompare._sample_mask.check_sample_options`.
    """
    from tomocompare._sample_mask import FLATTEN_MODES, FOV_MODES

    more = f"; {sample_more}" if sample_more else ""
    parser.add_argument("--threshold", type=threshold_value, default=None, metavar="METHOD|VALUE",
                        help=THRESHOLD_HELP)
    parser.add_argument("--density", default="voxels", choices=("voxels", "grey"),
                        help="stacks: density from the voxels above the threshold (default) or from the grey values "
                             "(partial volume: unbiased by the threshold and by sub-voxel gaps; segments the stack "
                             "to find the background and solid levels)")
    parser.add_argument("--grey-levels", type=float, nargs=2, default=None, metavar=("B", "F"),
                        help="--density grey: grey values of pure matrix and pure solid (default: measured on the "
                             "segmentation)")
    parser.add_argument("--mask", default=None, metavar="MASK",
                        help="stacks: the sample, a stack of the same shape (any format read): non-zero voxels are "
                             f"sample{more}")
    parser.add_argument("--fov", default=None, choices=FOV_MODES,
                        help=f"stacks: 'auto' keeps the cylindrical field of view about z (constant outside){more}")
    parser.add_argument("--roi", type=finite_float, nargs=6, default=None, metavar=("X0", "X1", "Y0", "Y1", "Z0", "Z1"),
                        help="the sample's box in µm" + (" (tables: particles centred inside)" if tables else " (stacks)")
                             + f"; densities are fractions of the sample{more}")
    parser.add_argument("--flatten", default=None, choices=FLATTEN_MODES,
                        help="stacks: remove ring artefacts and cupping about the rotation axis before the threshold "
                             "(default: radial when --fov auto finds a cylindrical field of view, else none)")
