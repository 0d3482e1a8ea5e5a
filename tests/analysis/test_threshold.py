"""analysis.threshold_value: ImageJ's Auto Threshold methods on its 256-bin stack histogram.

References: hand-computed histograms (each value derived in the test or its comment from the
definition ImageJ 1.53t implements), and ImageJ 1.53t itself (``setAutoThreshold("<Method> dark
stack")``) on stacks shipped with scikit-image and a synthetic wall, when ImageJ is installed
(skipped, with the reason, otherwise).
"""

import numpy as np
import pytest
import tifffile
from imagej_runner import imagej_thresholds, reference_stacks

import analysis as an
from analysis import IMAGEJ_METHODS, InputError, StackHistogram, Volume, stack_histogram, threshold_level, \
    threshold_value


def _hist8(**levels):
    h = np.zeros(256, np.int64)
    for k, v in levels.items():
        h[int(k[1:])] = v
    return h


# ------------------------------------------------------------------ hand-computed histograms
def test_two_equal_spikes():
    # 100 voxels at 50, 100 at 200. Otsu: the between-class variance is the same for every split
    # 50 <= k < 200 and ImageJ keeps the last maximum (>=): k = 199. Mean: floor(125) = 125.
    # IJ_IsoData (= Default, no mode to clip: the two counts are equal): (50 + 200)/2 = 125.
    # IsoData: the first g with g == round((mean below g + mean above g)/2) = 125.
    # Percentile: the first level where half the voxels lie at or below it, 50.
    # Minimum: already bimodal, the first bin after a peak that does not descend further: 51.
    h = _hist8(b50=100, b200=100)
    expected = {"otsu": 199, "mean": 125, "ij_isodata": 125, "default": 125, "isodata": 125, "percentile": 50,
                "minimum": 51}
    assert {m: threshold_level(m, h) for m in expected} == expected


def test_otsu_is_the_last_maximum_of_the_between_class_variance(rng):
    for _ in range(5):
        x = np.concatenate([rng.normal(rng.uniform(40, 100), 15, 20000), rng.normal(rng.uniform(140, 220), 20, 8000)])
        h = np.bincount(np.clip(x, 0, 255).astype(int), minlength=256)
        p, g = h / h.sum(), np.arange(256)
        var = []
        for k in range(1, 255):  # ImageJ does not try the end levels; an empty class has variance 0
            w0, w1 = p[: k + 1].sum(), p[k + 1:].sum()
            if w0 == 0 or w1 == 0:
                var.append(0.0)
                continue
            m0, m1 = (p[: k + 1] * g[: k + 1]).sum() / w0, (p[k + 1:] * g[k + 1:]).sum() / w1
            var.append(w0 * w1 * (m0 - m1) ** 2)
        # empty bins between the classes make a plateau: ImageJ keeps its last level (>=)
        var = np.array(var)
        assert threshold_level("otsu", h) == 1 + int(np.flatnonzero(var >= var.max() * (1 - 1e-12))[-1])


def test_mean_is_the_floor_of_the_mean_level(rng):
    h = rng.integers(0, 1000, 256)
    assert threshold_level("mean", h) == int(np.floor((np.arange(256) * h).sum() / h.sum()))


def test_default_clips_a_dominant_mode_before_isodata():
    # mode 10 (1000) > 2 × the second-highest bin (100): Default replaces it by 1.5 × 100 = 150, so
    # Default on h is IJ_IsoData on the clipped histogram. IJ_IsoData stops at the first split whose
    # level exceeds the mean of the class means: (mean of 10, 20 + 200)/2, i.e. (10·1000 + 20·100)/1100
    # = 10.9 → round(105.45) = 105 unclipped, (10·150 + 20·100)/250 = 14 → 107 clipped
    h = _hist8(b10=1000, b20=100, b200=100)
    clipped = _hist8(b10=150, b20=100, b200=100)
    assert threshold_level("ij_isodata", h) == 105
    assert threshold_level("default", h) == threshold_level("ij_isodata", clipped) == 107


def test_levels_map_to_grey_values_as_imagej_does():
    # solid is value >= min + (k + 1)/255 · (max − min): ImageJ divides by 255, not by the 256 bins
    counts = np.ones(256, np.int64)
    h8 = StackHistogram(counts, 3.0, 200.0, 8)
    assert [h8.value_of_level(k) for k in (0, 127, 254, 255)] == [1.0, 128.0, 255.0, 255.0]
    h16 = StackHistogram(counts, 0.0, 65535.0, 16)
    assert h16.value_of_level(127) == 128 * 257
    # 100 + 128 · 511 / 255 = 356.502 → rounded half up to 357
    assert StackHistogram(counts, 100.0, 611.0, 16).value_of_level(127) == 357.0
    hf = StackHistogram(counts, 0.0, 1.0, 32, float32=True)
    assert hf.value_of_level(127) == float(np.float32(128 / 255))
    assert StackHistogram(counts, 0.0, 1.0, 32, float32=False).value_of_level(127) == 128 / 255


def test_stack_histograms_bin_as_imagej():
    # 8-bit: the grey levels themselves, whatever the range
    a8 = np.arange(10, 20, dtype=np.uint8).reshape(1, 2, 5)
    h = stack_histogram(a8)
    assert h.bit_depth == 8 and h.counts[10:20].tolist() == [1] * 10 and h.counts.sum() == 10
    # 16-bit over min..max = 0..512: v in bin floor(v · 256/512), the top value in the last bin
    a16 = np.arange(513, dtype=np.uint16).reshape(1, 1, 513)
    h = stack_histogram(a16)
    assert h.bit_depth == 16 and (h.min, h.max) == (0.0, 512.0)
    assert h.counts[:255].tolist() == [2] * 255 and h.counts[255] == 3
    # float: bin floor((v − min) · 256/(max − min)), max in the last bin
    h = stack_histogram(np.array([0.0, 0.5, 0.999, 1.0], np.float32).reshape(1, 2, 2))
    assert h.bit_depth == 32 and np.flatnonzero(h.counts).tolist() == [0, 128, 255] and h.counts[255] == 2
    # bool masks are 8-bit
    assert stack_histogram(np.ones((1, 2, 2), bool)).counts[1] == 4


def test_histogram_is_the_same_block_by_block_and_for_lazy_stacks(rng):
    da = pytest.importorskip("dask.array")
    a = rng.normal(1000, 200, (37, 20, 21)).clip(0).astype(np.uint16)
    whole = stack_histogram(a, slab=1000)
    assert np.array_equal(stack_histogram(a, slab=5).counts, whole.counts)
    assert np.array_equal(stack_histogram(da.from_array(a, chunks=(8, 20, 21))).counts, whole.counts)
    f = a.astype(np.float32) / 7
    assert np.array_equal(stack_histogram(f, slab=3).counts, stack_histogram(f).counts)


def test_histogram_within_a_mask_counts_the_masked_voxels_only(rng):
    # ImageJ's stack histogram within a selection: the masked voxels' own min, max and bins
    a8 = rng.integers(0, 256, (5, 6, 7)).astype(np.uint8)
    m = rng.random(a8.shape) < 0.4
    h = stack_histogram(a8, mask=m, slab=2)
    assert h.counts.tolist() == np.bincount(a8[m], minlength=256).tolist()
    assert (h.min, h.max) == (float(a8[m].min()), float(a8[m].max()))
    # float: bin floor((v − min) · 256/(max − min)) over the masked voxels' min..max, the max in the last bin
    f = rng.normal(0, 1, a8.shape).astype(np.float32)
    f[~m] = 100.0  # far outside the masked range: would widen the bins if it were counted
    lo, hi = float(f[m].min()), float(f[m].max())
    idx = np.minimum(np.floor((f[m].astype(np.float64) - lo) * 256 / (hi - lo)).astype(int), 255)
    hf = stack_histogram(f, mask=m, slab=3)
    assert (hf.min, hf.max) == (lo, hi) and hf.counts.tolist() == np.bincount(idx, minlength=256).tolist()
    f[~m] = np.nan  # NaN outside the sample (a reconstruction's corners) is not counted either
    assert stack_histogram(f, mask=m).counts.tolist() == hf.counts.tolist()
    with pytest.raises(InputError, match="mask shape"):
        stack_histogram(a8, mask=m[:, :3])
    with pytest.raises(InputError, match="holds no voxel"):
        stack_histogram(a8, mask=np.zeros_like(m))


def test_default_threshold_of_each_route():
    # Fiji's Otsu for a whole stack along a named axis, the volume-preserving midpoint within a sample
    assert an.default_threshold(None) == "otsu" == an.DEFAULT_THRESHOLD_METHOD
    assert an.default_threshold(None, sample=True) == "midpoint" == an.SAMPLE_THRESHOLD_METHOD
    assert an.default_threshold("Li", sample=True) == "li" and an.default_threshold(12, sample=True) == 12.0


def test_solid_is_at_or_above_the_threshold(rng):
    a = rng.integers(0, 4000, (6, 7, 8)).astype(np.uint16)
    t = threshold_value("otsu", stack_histogram(a))
    a[0, 0, 0] = int(t)  # a voxel exactly at the threshold is solid, as in ImageJ
    layers = an.volume_layer_profile(Volume(a, 1.0, kind="grayscale"), axis="z", threshold_value=t)
    np.testing.assert_allclose(layers, (a >= t).mean(axis=(1, 2)), rtol=0, atol=1e-15)
    assert an.solid_mask(a, "grayscale", t)[0, 0, 0] == 1
    f = a.astype(np.float32)
    np.testing.assert_array_equal(an.solid_mask(f, "grayscale", t), (f >= t).astype(np.uint8))


def test_names_and_values():
    assert an.parse_threshold("Otsu") == "otsu" and an.parse_threshold(" MaxEntropy ") == "maxentropy"
    assert an.parse_threshold("12.5") == 12.5 and an.parse_threshold(3) == 3.0
    with pytest.raises(InputError, match="unknown threshold 'bogus'.*'default'.*'otsu'"):
        an.parse_threshold("bogus")
    with pytest.raises(InputError, match="not finite"):
        an.parse_threshold(float("nan"))
    h = stack_histogram(np.arange(100, dtype=np.uint8).reshape(1, 10, 10))
    assert threshold_value(42.0, h) == 42.0
    assert threshold_value("midpoint", h) == pytest.approx(np.ceil(threshold_value("midpoint", h)))


def test_every_method_gives_a_level_on_degenerate_histograms():
    for h in (_hist8(b0=5), _hist8(b255=5), _hist8(b7=1), _hist8(b3=2, b4=2), np.zeros(256, int)):
        for m in IMAGEJ_METHODS:
            assert 0 <= threshold_level(m, h) <= 255


# ------------------------------------------------------------------ ImageJ itself
_HAND = {"spikes8": np.repeat([50, 200], 100).astype(np.uint8).reshape(2, 10, 10),
         "clipped8": np.repeat([10, 20, 200], [1000, 100, 100]).astype(np.uint8).reshape(1, 12, 100)}


@pytest.fixture(scope="module")
def stacks():
    return {**{k: (v, 1.0) for k, v in _HAND.items()}, **reference_stacks()}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(_HAND) + ["photos8", "faces16", "faces32", "wall16"])
def test_every_method_equals_imagej(tmp_path, stacks, name):
    data, _ = stacks[name]
    path = tmp_path / f"{name}.tif"
    tifffile.imwrite(path, data, imagej=True)
    ij, _ = imagej_thresholds(path, IMAGEJ_METHODS)
    hist = stack_histogram(data)
    ours = {m: threshold_value(m, hist) for m in IMAGEJ_METHODS}
    if data.dtype == np.float32:  # ImageJ prints the double; the mask compares it cast to float32
        ij = {m: float(np.float32(v)) for m, v in ij.items()}
    assert ours == ij
