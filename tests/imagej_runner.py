"""ImageJ itself as a reference: run a macro in ImageJ 1.x (``ij.jar``) and read what it prints.

ImageJ needs a display even in ``-batch`` mode as soon as a macro opens an image, so it runs under
``xvfb-run``. The jar is ``$TOMOCOMPARE_IJ_JAR`` or Debian's ``/usr/share/java/ij.jar`` (package
``imagej``; ``apt-get install imagej xvfb``). Tests that need it call :func:`require_imagej`, which
skips them with the reason when ImageJ is not installed.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
from pathlib import Path

import pytest

_JARS = ("/usr/share/java/ij.jar", "/usr/share/imagej/ij.jar")


def imagej_command():
    """The command line that starts ImageJ (``[xvfb-run, -a, java, -jar, ij.jar]``), or a reason why not."""
    jar = os.environ.get("TOMOCOMPARE_IJ_JAR") or next((j for j in _JARS if Path(j).is_file()), None)
    if jar is None or not Path(jar).is_file():
        return None, "ImageJ not installed (no ij.jar; apt-get install imagej, or set TOMOCOMPARE_IJ_JAR)"
    java = shutil.which("java")
    if java is None:
        return None, "ImageJ needs java, which is not on PATH"
    xvfb = shutil.which("xvfb-run")
    if xvfb is None:
        return None, "ImageJ opens images only with a display: xvfb-run is not installed (apt-get install xvfb)"
    return [xvfb, "-a", java, "-Xmx2g", "-jar", jar], None


def require_imagej() -> list[str]:
    cmd, reason = imagej_command()
    if cmd is None:
        pytest.skip(reason)
    return cmd


def run_macro(macro: str, argument: str, workdir, *, timeout: float = 120) -> list[str]:
    """Run ``macro`` (text) with ``getArgument() == argument``; the lines it printed."""
    cmd = require_imagej()
    path = Path(workdir) / "reference.ijm"
    path.write_text(macro)
    # a macro error opens a dialog and waits for ever, even in batch mode: the timeout ends it, with
    # Xvfb and java (their own process group)
    proc = subprocess.Popen(cmd + ["-batch", str(path), argument], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        raise RuntimeError(f"ImageJ did not finish in {timeout:g} s (a macro error waits in a dialog)") from None
    lines = out.splitlines()
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"ImageJ failed ({proc.returncode}): {out[-2000:]} {err[-2000:]}")
    return lines


# For a stack: every method's lower threshold (setAutoThreshold("<Method> dark stack"), as Fiji's
# Threshold dialog with "Dark background" and "Stack histogram"), then, for one method, the mask of
# Process > Binary > Convert to Mask (current threshold, black background) counted per slice.
_THRESHOLDS_MACRO = r"""
args = split(getArgument(), "|");
open(args[0]);
methods = split(args[1], ",");
for (i = 0; i < methods.length; i++) {
  setAutoThreshold(methods[i] + " dark stack");
  getThreshold(lo, hi);
  print("T " + methods[i] + " " + d2s(lo, 9));
}
if (args[2] != "none") {
  setAutoThreshold(args[2] + " dark stack");
  run("Convert to Mask", "method=" + args[2] + " background=Dark black");
  for (i = 1; i <= nSlices; i++) {
    setSlice(i);
    getStatistics(area, mean);
    print("F " + i + " " + d2s(mean * area / 255, 0) + " " + d2s(area, 0));
  }
}
"""

#: ImageJ's spelling of our method names.
IMAGEJ_NAMES = {"default": "Default", "huang": "Huang", "intermodes": "Intermodes", "isodata": "IsoData",
                "ij_isodata": "IJ_IsoData", "li": "Li", "maxentropy": "MaxEntropy", "mean": "Mean",
                "minerror": "MinError", "minimum": "Minimum", "moments": "Moments", "otsu": "Otsu",
                "percentile": "Percentile", "renyientropy": "RenyiEntropy", "shanbhag": "Shanbhag",
                "triangle": "Triangle", "yen": "Yen"}


def imagej_thresholds(tiff, methods, mask_method=None, workdir=None):
    """ImageJ's thresholds of a TIFF stack by each method, and the per-slice mask fractions of one.

    Returns
    -------
    thresholds : dict method → float
        The lower threshold ImageJ sets (grey value; solid is value >= it).
    fractions : list of float
        Per slice, the fraction of voxels Convert to Mask sets (``mask_method``), else empty.
    """
    tiff = Path(tiff)
    names = ",".join(IMAGEJ_NAMES[m] for m in methods)
    arg = f"{tiff}|{names or 'Default'}|{IMAGEJ_NAMES[mask_method] if mask_method else 'none'}"
    lines = run_macro(_THRESHOLDS_MACRO, arg, workdir or tiff.parent)
    back = {v: k for k, v in IMAGEJ_NAMES.items()}
    thresholds, fractions = {}, []
    for line in lines:
        parts = line.split()
        if parts[:1] == ["T"]:
            thresholds[back[parts[1]]] = float(parts[2])
        elif parts[:1] == ["F"]:
            fractions.append(float(parts[2]) / float(parts[3]))
    return thresholds, fractions


def reference_stacks() -> dict:
    """Stacks to compare with ImageJ: two real images (8-bit photographs, 16-bit and float32 faces,
    all shipped with scikit-image, no download) and a synthetic wall (16-bit, blurred and noisy).

    Returns
    -------
    dict name → (ndarray (z, y, x), voxel size µm)
    """
    import numpy as np
    from skimage import data

    from analysis import random_packing
    from tomocompare.imaging import synthetic_tomogram
    from tomocompare.voxelize import voxelize

    photos = np.stack([data.camera(), data.moon(), data.brick(), data.grass(), data.gravel()])
    faces = data.lfw_subset()  # (200, 25, 25) float64 in [0, 1]
    wall = random_packing("platelet", box_um=(10.0, 30.0, 0.0, 20.0, 0.0, 20.0), n=12, orientation="aligned",
                          spread_deg=8.0, seed=4)
    frac = voxelize(wall, voxel_size=0.5, box_um=(0.0, 40.0, 0.0, 20.0, 0.0, 20.0), mode="fraction")
    grey = synthetic_tomogram(frac, psf_sigma_um=0.5, noise_sigma=0.08, bit_depth=16, seed=7)
    return {"photos8": (photos.astype(np.uint8), 1.0),
            "faces16": (np.round(faces * 60000 + 1000).astype(np.uint16), 1.0),
            "faces32": (faces.astype(np.float32), 1.0),
            "wall16": (np.asarray(grey.data), 0.5)}
