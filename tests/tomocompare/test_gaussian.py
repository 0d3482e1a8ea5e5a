"""The separable Gaussian of the denoising (:func:`tomocompare._intensity.gaussian3d`) against scipy's."""

import numpy as np
import pytest
from scipy import ndimage as ndi

from tomocompare._intensity import gaussian3d, gaussian_radius


@pytest.mark.parametrize("sigma", [0.5, 0.754, 1.0, 1.5, 3.0])
@pytest.mark.parametrize("shape", [(12, 23, 31), (40, 7, 16), (10, 10, 10)])
def test_gaussian3d_is_scipys_reflecting_gaussian_of_half_width_ceil_3_sigma(sigma, shape):
    # scipy.ndimage.gaussian_filter(mode="reflect") in float64 with the same half-width (ceil(3σ): scipy's own
    # truncate rounds 3σ to the nearest) is the reference; the float32 kernels agree to float32 round-off, at
    # the faces (reflected) as inside; a block thinner than the kernel goes to scipy with that half-width too
    rng = np.random.default_rng(7)
    a = rng.random(shape, dtype=np.float32) * 1000.0
    ref = ndi.gaussian_filter(a.astype(np.float64), sigma, radius=gaussian_radius(sigma), mode="reflect")
    out = gaussian3d(a, sigma)
    assert out.dtype == np.float32 and out.shape == a.shape
    np.testing.assert_allclose(out, ref, rtol=2e-6, atol=1e-3)


def test_gaussian3d_of_a_constant_is_the_constant_and_sigma_0_copies():
    a = np.full((9, 11, 13), 3.25, np.float32)
    np.testing.assert_allclose(gaussian3d(a, 1.2), 3.25, rtol=1e-6)
    b = np.arange(24, dtype=np.float32).reshape(2, 3, 4)
    c = gaussian3d(b, 0.0)
    assert np.array_equal(c, b) and c is not b
