"""captures.csv: the contact load on a captured body is the model's ε(σ/r)¹² sum over the other bodies."""

from types import SimpleNamespace

import numpy as np
import pytest

from sim._captures import _pair_forces_on


@pytest.mark.parametrize("period", [None, np.array([np.inf, 6.0, 5.0])])
def test_contact_load_is_the_pair_sum_over_other_bodies_within_the_cutoff(period):
    """Against the definition, pair by pair: every sphere of another body within the cutoff (through the
    periodic faces when there are any) pushes with 12ε σ¹²/r¹³ along the line of centres; the body's own
    spheres and spheres beyond the cutoff do not."""
    rng = np.random.default_rng(4)
    sigma, rc, eps = 1.0, 1.5, 0.7
    body_of_atom = np.repeat(np.arange(12), 9)
    x = rng.uniform([0.0, 0.0, 0.0], [4.0, 6.0, 5.0], size=(len(body_of_atom), 3))
    model = SimpleNamespace(scene=SimpleNamespace(params={"model": {"pair_cutoff_um": rc}}),
                            d={"sigma_um": sigma, "epsilon_micro": eps}, body_of_atom=body_of_atom)
    for body in (0, 5):
        atoms = np.nonzero(body_of_atom == body)[0]
        got = _pair_forces_on(model, x, atoms, period)
        want = np.zeros((len(atoms), 3))
        n_pairs = 0
        for k, i in enumerate(atoms):
            for j in range(len(x)):
                if body_of_atom[j] == body:
                    continue
                d = x[i] - x[j]
                if period is not None:
                    d[1:] -= period[1:] * np.round(d[1:] / period[1:])
                r = np.linalg.norm(d)
                if r <= rc:
                    want[k] += 12 * eps * sigma**12 / r**13 * d / r
                    n_pairs += 1
        assert n_pairs > 5  # the scene has contacts to count
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
