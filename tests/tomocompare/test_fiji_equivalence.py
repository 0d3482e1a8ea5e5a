"""What Fiji shows for the same stack: thresholds, per-slice solid fractions, files and Results tables.

Reference: ImageJ 1.53t itself (tests/imagej_runner.py; skipped with the reason when it is not
installed): ``setAutoThreshold("<Method> dark stack")`` then *Convert to Mask*, counted per slice.
"""

import numpy as np
import pytest
import tifffile
from imagej_runner import imagej_thresholds, reference_stacks, run_macro

from analysis import Volume
from tomocompare.profile import DEFAULT_THRESHOLD, measure

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def stacks():
    return reference_stacks()


@pytest.mark.parametrize("name", ["photos8", "faces16", "faces32", "wall16"])
def test_profile_per_slice_fractions_equal_imagej(tmp_path, stacks, name):
    data, vs = stacks[name]
    path = tmp_path / f"{name}.tif"
    tifffile.imwrite(path, data, imagej=True)
    ij_t, ij_f = imagej_thresholds(path, [DEFAULT_THRESHOLD], mask_method=DEFAULT_THRESHOLD)
    r = measure(Volume(data, vs, kind="grayscale"), axis="z", bins=data.shape[0], wavelength=1.0,
                percolation=False, orientation=False)
    assert r.summary["threshold_method"] == DEFAULT_THRESHOLD
    assert r.summary["threshold_value"] == pytest.approx(ij_t[DEFAULT_THRESHOLD], rel=1e-7)
    np.testing.assert_allclose(r.fine["density"], ij_f, rtol=0, atol=1e-6)


@pytest.mark.parametrize("name,kw", [("wall16", {}), ("photos8", {"separation": "none"})])
def test_segment_threshold_equals_imagej_on_the_stack_it_thresholds(tmp_path, stacks, name, kw):
    from tomocompare._intensity import denoise_block
    from tomocompare.segment import DEFAULT_THRESHOLD as SEG_DEFAULT, segment

    data, vs = stacks[name]
    if name == "photos8":
        data = data[:, :96, :96]
    res = segment(Volume(data, vs), progress=False, **kw)
    m = res.meta
    den = denoise_block(data, m["denoise"], m["denoise_strength"], m["noise_sigma"])
    thresholded = den if m["threshold_histogram"] == "denoised" else data
    path = tmp_path / f"{name}_thresholded.tif"
    tifffile.imwrite(path, thresholded, imagej=True)
    ij_t, ij_f = imagej_thresholds(path, [SEG_DEFAULT], mask_method=SEG_DEFAULT)
    assert m["threshold_method"] == SEG_DEFAULT
    assert res.threshold == pytest.approx(ij_t[SEG_DEFAULT], rel=1e-7)
    np.testing.assert_allclose((den >= np.float32(res.threshold)).mean(axis=(1, 2)), ij_f, rtol=0, atol=1e-6)
