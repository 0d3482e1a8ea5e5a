"""synthetic_tomogram: measured noise, PSF width, halo amplitude, quantisation, seeds, dask path.

References: a Gaussian of sd σ blurs a step so that its 10–90 % rise is 2·1.2816·σ = 2.563 σ
(normal quantiles); Poisson counts have variance = mean; the scale-normalised Laplacian of
Gaussian of a step of height Δ peaks at ±Δ/√(2πe) ≈ 0.2420 Δ at one σ from the edge.
"""

import math

import numpy as np
import pytest

from analysis import InputError, Volume
from tomocompare.imaging import synthetic_tomogram


def flat(shape=(24, 64, 64), vs=0.1, value=0.0):
    return Volume(np.full(shape, value, np.float32), vs, kind="fraction")


def step(axis, n=160, vs=(0.05, 0.05, 0.05), at=80):
    shape = [8, 8, 8]
    shape[axis] = n
    f = np.zeros(shape, np.float32)
    idx = [slice(None)] * 3
    idx[axis] = slice(0, at)
    f[tuple(idx)] = 1.0
    return Volume(f, vs, kind="fraction")


def rise_10_90_um(profile, vs):
    """10–90 % distance (µm) of a falling edge profile, by linear interpolation."""
    p = (profile - profile.min()) / (profile.max() - profile.min())
    x = np.arange(p.size) * vs

    def cross(level):
        i = int(np.nonzero(p < level)[0][0])
        return x[i - 1] + (p[i - 1] - level) / (p[i - 1] - p[i]) * vs

    return cross(0.1) - cross(0.9)


@pytest.mark.parametrize("bit_depth", [32, 16])
def test_gaussian_noise_sigma_on_flat_region(bit_depth):
    vol = synthetic_tomogram(flat(), noise_sigma=0.05, bit_depth=bit_depth, seed=3)
    scale = vol.meta["imaging"]["intensity_scale"]
    img = np.asarray(vol.data, np.float64) / scale
    assert abs(img.std() - 0.05) / 0.05 < 0.01  # 98k samples: sd of the sd estimate ~0.23 %
    assert abs(img.mean() - 0.2) < 3 * 0.05 / math.sqrt(img.size) + 1 / scale
    assert vol.meta["imaging"]["snr"] == pytest.approx(0.6 / 0.05)


def test_poisson_noise_variance_and_snr():
    vol = synthetic_tomogram(flat(value=1.0), poisson_photons=2000, bit_depth=32, seed=5)
    img = np.asarray(vol.data, np.float64)
    assert abs(img.mean() - 0.8) < 1e-3
    assert abs(img.var() - 0.8 / 2000) / (0.8 / 2000) < 0.03
    assert vol.meta["imaging"]["snr"] == pytest.approx(0.6 / math.sqrt(0.5 / 2000))


@pytest.mark.parametrize("axis", [0, 2])
def test_psf_blur_of_step_edge_has_requested_width(axis):
    vs = (0.1, 0.05, 0.025)  # anisotropic: the PSF is in µm, converted per axis
    sigma = 0.3
    vol = synthetic_tomogram(step(axis, n=int(round(8.0 / vs[axis])), vs=vs, at=int(round(4.0 / vs[axis]))),
                             psf_sigma_um=sigma, bit_depth=32)
    prof = np.moveaxis(np.asarray(vol.data), axis, 0)[:, 4, 4]
    assert rise_10_90_um(prof, vs[axis]) == pytest.approx(2.563 * sigma, rel=0.02)
    assert prof.max() == pytest.approx(0.8, abs=1e-4) and prof.min() == pytest.approx(0.2, abs=1e-4)


def test_halo_fringe_amplitude_and_side():
    sigma = 0.3
    base = synthetic_tomogram(step(2), psf_sigma_um=sigma, bit_depth=32)
    halo = synthetic_tomogram(step(2), psf_sigma_um=sigma, halo=1.5, bit_depth=32)
    diff = (np.asarray(halo.data) - np.asarray(base.data))[4, 4]
    x = (np.arange(diff.size) + 0.5) * 0.05 - 4.0  # edge at 4.0 µm; dense side x < 0
    peak = 1.5 * 0.6 / math.sqrt(2 * math.pi * math.e)
    assert diff.max() == pytest.approx(peak, rel=0.03) and diff.min() == pytest.approx(-peak, rel=0.03)
    assert x[np.argmax(diff)] == pytest.approx(-sigma, abs=0.05)  # bright fringe on the dense side
    assert x[np.argmin(diff)] == pytest.approx(sigma, abs=0.05)
    assert halo.meta["imaging"]["halo"] == 1.5 and halo.meta["imaging"]["halo_scale_um"] == sigma


def test_quantisation_and_meta():
    vol = synthetic_tomogram(step(2), bit_depth=8)
    assert vol.data.dtype == np.uint8 and vol.kind == "grayscale"
    assert set(np.unique(vol.data)) == {round(0.2 * 255), round(0.8 * 255)}
    im = vol.meta["imaging"]
    for k in ("psf_sigma_um", "halo", "noise_sigma", "poisson_photons", "bit_depth", "background", "foreground",
              "seed", "snr"):
        assert k in im
    assert im["snr"] == math.inf
    assert synthetic_tomogram(step(2)).data.dtype == np.uint16


def test_seed_reproducibility():
    a = synthetic_tomogram(flat(), noise_sigma=0.1, poisson_photons=500, seed=11).data
    b = synthetic_tomogram(flat(), noise_sigma=0.1, poisson_photons=500, seed=11).data
    c = synthetic_tomogram(flat(), noise_sigma=0.1, poisson_photons=500, seed=12).data
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_dask_input_matches_numpy_and_is_reproducible():
    import dask.array as da

    rng = np.random.default_rng(0)
    f = np.clip(rng.random((40, 48, 56)).astype(np.float32) * 1.5 - 0.25, 0, 1)
    mem = Volume(f, (0.1, 0.05, 0.05), kind="fraction")
    lazy = Volume(da.from_array(f, chunks=(16, 24, 20)), (0.1, 0.05, 0.05), kind="fraction")
    kw = dict(psf_sigma_um=0.15, halo=0.8, bit_depth=32)
    ref = synthetic_tomogram(mem, **kw).data
    got = synthetic_tomogram(lazy, **kw)
    assert got.meta["imaging"]["lazy"] and hasattr(got.data, "compute")
    np.testing.assert_allclose(got.data.compute(), ref, atol=2e-5)
    n1 = synthetic_tomogram(lazy, noise_sigma=0.05, seed=4).data.compute()
    n2 = synthetic_tomogram(lazy, noise_sigma=0.05, seed=4).data.compute()
    np.testing.assert_array_equal(n1, n2)


def test_bad_inputs():
    with pytest.raises(InputError, match="bit_depth"):
        synthetic_tomogram(flat(), bit_depth=12)
    with pytest.raises(InputError, match="noise_sigma"):
        synthetic_tomogram(flat(), noise_sigma=-1)
    with pytest.raises(InputError, match="psf_sigma_um"):
        synthetic_tomogram(flat(), psf_sigma_um=float("nan"))
    with pytest.raises(InputError, match="poisson_photons"):
        synthetic_tomogram(flat(), poisson_photons=0)
    with pytest.raises(InputError, match="foreground"):
        synthetic_tomogram(flat(), background=0.8, foreground=0.2)
    with pytest.raises(InputError, match="Volume"):
        synthetic_tomogram(np.zeros((4, 4, 4)))
