"""The options of :func:`tomocompare.segment.segment`: their names and the one check of their values."""

from __future__ import annotations

import numpy as np

import analysis as an
from analysis import SHAPES, InputError, Volume

from . import _intensity as _int

__all__ = ["SEPARATIONS", "DEFAULT_SEPARATION", "THRESHOLD_METHODS", "DEFAULT_THRESHOLD", "DENOISE_METHODS", "check_options"]

SEPARATIONS = ("oriented", "watershed", "none")
#: Separation when none is given, by particle shape: platelets are thin sheets whose contacts the distance map does
#: not see (``"oriented"``: grey-value dips, thickness cuts, junction split); cubes are convex bodies whose centres
#: are the distance map's maxima (``"watershed"``; benchmarks/results_roundtrip.md: recall 1.00 against 0.02–0.09
#: with ``"oriented"`` on the cubes 18 % wall).
DEFAULT_SEPARATION = {"platelet": "oriented", "cube": "watershed", "sphere": "oriented"}
#: Threshold names: ImageJ's Auto Threshold methods and ``midpoint`` (:mod:`analysis`).
THRESHOLD_METHODS = an.THRESHOLD_METHODS
#: Threshold when none is given.
DEFAULT_THRESHOLD = "otsu"
DENOISE_METHODS = _int.DENOISE_METHODS


def check_options(volume, threshold, denoise, denoise_strength, separation, shape, min_size_voxels, chunks):
    """The stack and options checked (one-line errors naming the stack); returns (source, parsed threshold)."""
    if not isinstance(volume, Volume):
        raise TypeError(f"segment() takes an analysis.Volume (data + voxel size), got {type(volume).__name__}")
    source = volume.meta.get("source")
    data = volume.data
    dtype = np.dtype(getattr(data, "dtype", np.float64))
    if dtype.kind not in "buif":
        raise InputError(f"unsupported voxel type {dtype}", file=source)
    if min(volume.shape) < 3:
        raise InputError(f"stack of shape {volume.shape} is too thin: every axis needs at least 3 voxels",
                         file=source)
    if separation not in SEPARATIONS:
        raise InputError(f"unknown separation {separation!r}; valid: {list(SEPARATIONS)}", file=source)
    if shape not in SHAPES:
        raise InputError(f"unknown shape {shape!r}; valid: {list(SHAPES)}", file=source)
    if denoise not in DENOISE_METHODS:
        raise InputError(f"unknown denoising {denoise!r}; valid: {list(DENOISE_METHODS)}", file=source)
    if denoise_strength is not None and not (np.isfinite(denoise_strength) and denoise_strength >= 0):
        raise InputError(f"denoise strength must be a finite number ≥ 0, got {denoise_strength!r}", file=source)
    if min_size_voxels is not None and (int(min_size_voxels) != min_size_voxels or min_size_voxels < 1):
        raise InputError(f"minimum size must be a positive integer (voxels), got {min_size_voxels!r}", file=source)
    if chunks is not None and separation == "watershed":
        why = (" (the cubes' default; 'oriented' processes blocks but leaves touching cubes merged)"
               if shape == "cube" else "")
        raise InputError(f"the plain watershed needs the whole volume: use separation='oriented' with chunks{why}",
                         file=source)
    if chunks is not None and int(np.min(chunks)) < 8:
        raise InputError(f"chunks must be at least 8 voxels per axis, got {chunks!r}", file=source)
    try:
        thr_arg = an.parse_threshold(threshold)
    except InputError as exc:
        raise InputError(str(exc), file=source) from None
    return source, thr_arg
