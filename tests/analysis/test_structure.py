"""Compact / sandwich / engulfed on constructed profiles (criteria in analysis._structure)."""

import numpy as np
import pytest

from analysis import ParticleTable, classify_structure, engulfed_fraction, inner_border_ratio, wall_limits


def _profile(border, inner, n=300):
    """Wall x ∈ [30, 90) µm of a 120 µm range: outer thirds at ``border``, inner third at ``inner``."""
    e = np.linspace(0, 120, n + 1)
    c = 0.5 * (e[1:] + e[:-1])
    v = np.where((c > 30) & (c < 90), border, 0.0)
    v = np.where((c > 50) & (c < 70), inner, v)
    return v, e


def test_sandwich_profile_of_the_study():
    v, e = _profile(0.45, 0.25)  # study Fig. 3g: 0.45 at the borders, 0.25 inside → ratio 0.56
    w = wall_limits(v, e, smooth_um=2.0, merge_um=30.0)
    assert w["lo_um"] == pytest.approx(30, abs=0.5) and w["hi_um"] == pytest.approx(90, abs=0.5)
    assert inner_border_ratio(v, e, w["lo_um"], w["hi_um"]) == pytest.approx(0.25 / 0.45, abs=0.02)
    s, d = classify_structure(values=v, edges_um=e, lo_um=w["lo_um"], hi_um=w["hi_um"])
    assert s == "sandwich"


@pytest.mark.parametrize("inner,expected", [(0.45, "compact"), (0.40, "compact"), (0.34, "sandwich")])
def test_threshold_ratio_is_08(inner, expected):
    v, e = _profile(0.45, inner)
    s, d = classify_structure(values=v, edges_um=e, lo_um=30.0, hi_um=90.0)
    assert s == expected, d


def test_engulfed_needs_more_than_30_percent_of_initial():
    n = 20
    cols = dict(shape="sphere", x=np.arange(n) * 3.0, y=np.zeros(n), z=np.zeros(n), radius=np.ones(n),
                nx=np.ones(n), ny=np.zeros(n), nz=np.zeros(n), engulfed=(np.arange(n) < 7).astype(int))
    t = ParticleTable(cols, meta={"n_initial": 20})
    assert engulfed_fraction(t) == pytest.approx(0.35)
    assert classify_structure(engulfed_frac=engulfed_fraction(t))[0] == "engulfed"
    t = ParticleTable(cols, meta={"n_initial": 25})  # 7 / 25 = 0.28
    v, e = _profile(0.45, 0.45)
    assert classify_structure(engulfed_frac=engulfed_fraction(t), values=v, edges_um=e, lo_um=30.0,
                              hi_um=90.0)[0] == "compact"


def test_undeterminable():
    assert classify_structure()[0] is None
    v, e = _profile(0.45, 0.45)
    assert classify_structure(values=v, edges_um=e, lo_um=None, hi_um=None)[0] is None


def test_wall_structure_is_classify_structure_without_engulfment():
    from analysis import SANDWICH_RATIO, wall_structure

    assert wall_structure(None) is None
    assert wall_structure(SANDWICH_RATIO - 1e-9) == "sandwich"
    assert wall_structure(SANDWICH_RATIO) == "compact"
