"""The report's verdict, numbers and names (issue 17), and one ξ origin per side (issue 16, bug 1).

Cheap inputs (particle tables, no renderings); the Chromium checks of the whole page are in
test_report.py."""

import json
import re
from importlib import resources

import numpy as np
import pytest
from report_fixtures import browser_layout, chromium_binary

import analysis
from analysis import ParticleTable
from tomocompare.report import (DENSITY_RMS_TOLERANCE, ORIENTATION_W1_TOLERANCE_DEG, PERCOLATION_FRACTION_TOLERANCE,
                                build_report, load_side, orientation_profile)

BOX = (0.0, 40.0, 0.0, 40.0, 0.0, 40.0)
LAMBDA = 40.0


def _table(seed=3, orientation="aligned", wall=(12.0, 28.0), n=40, **meta):
    t = analysis.random_packing("platelet", box_um=(wall[0], wall[1], 0.0, 40.0, 0.0, 40.0), n=n, radius_mean_um=3.0,
                                radius_sd_um=0.5, orientation=orientation, spread_deg=2.0, seed=seed)
    return ParticleTable(t.to_dict(), meta={"box_um": BOX, "wavelength_um": LAMBDA, **meta})


def _report(model, experiment, tmp_path, **kw):
    out = build_report(model, experiment, tmp_path / "r", render=False, **kw)
    return out, json.loads((out / "report.json").read_text())


def _text(html):
    """Visible text of a page: no tags, no scripts, no styles, no data URIs."""
    html = re.sub(r"<(script|style)\b.*?</\1>", " ", html, flags=re.S)
    return re.sub(r"<[^>]+>", " ", html)


# ------------------------------------------------------------------------------- one ξ origin per side
def test_every_view_of_a_side_uses_one_xi_origin(tmp_path):
    """Fronts at 10 and 34 µm around a wall of platelets in 12–28 µm: the fronts' midpoint (22 µm) is
    not the wall limits' (≈ 20 µm). Profile, orientation bins and cross-section must share one origin
    (before the fix the profile used the wall limits, the orientation figure and the sections the
    fronts: 22.08 vs 24.0 µm on the demo)."""
    t = _table(front_lo_um=10.0, front_hi_um=34.0)
    out, rep = _report(t, t, tmp_path)
    for side in ("model", "experiment"):
        prof = rep["profile"][side]
        pos, xi = np.array(prof["position_um"], float), np.array(prof["reduced_position"], float)
        origin = float(np.median(pos - xi * LAMBDA))
        assert origin == pytest.approx(rep["xi_origin_um"][side], abs=1e-9)
        lo, hi = rep["summary"][side]["wall_lo_um"], rep["summary"][side]["wall_hi_um"]
        assert origin == pytest.approx(0.5 * (lo + hi), abs=1e-9)
        assert abs(origin - 22.0) > 0.5  # the case separates the two definitions
        # the orientation bins span the profile's ξ range about the same origin
        o = np.array(rep["orientation_profile"][side]["xi"], float)
        half_o, half_p = 0.5 * (o[1] - o[0]), 0.5 * (xi[1] - xi[0])
        assert o[0] - half_o == pytest.approx(xi[0] - half_p, abs=1e-9)
        assert o[-1] + half_o == pytest.approx(xi[-1] + half_p, abs=1e-9)
    from tomocompare.report._figures import _section_window

    s = load_side(t, name="model")
    (a0, a1, *_), _, _, xi_ext = _section_window(s, "x")
    c = s.xi_origin_um  # a window one λ wide centred on the origin, clipped to the box
    assert (a0, a1) == pytest.approx((max(BOX[0], c - LAMBDA / 2), min(BOX[1], c + LAMBDA / 2)))
    assert xi_ext == pytest.approx(((a0 - s.xi_origin_um) / LAMBDA, (a1 - s.xi_origin_um) / LAMBDA))
    o = orientation_profile(s, bins=4)
    assert np.all(np.isfinite(o["xi"]))


# ------------------------------------------------------------------------------- verdict
def test_a_table_against_itself_agrees_on_every_comparison(tmp_path):
    t = _table()
    _, rep = _report(t, t, tmp_path, model_label="LAMMPS run", experiment_label="holo-tomography")
    v = rep["verdict"]
    assert [c["status"] for c in v["comparisons"]] == ["agree"] * 4
    assert v["agree"] is True
    assert v["sentence"] == "LAMMPS run reproduces holo-tomography: all four comparisons agree."


def test_different_walls_disagree_and_the_reasons_are_stated(tmp_path):
    """Aligned platelets in a 16 µm wall against isotropic ones in a 30 µm wall: the density profiles
    differ by far more than the tolerance, and so do the tilt distributions (57° against ~2°)."""
    a = _table()
    b = _table(seed=5, orientation="isotropic", wall=(5.0, 35.0), n=30)
    _, rep = _report(a, b, tmp_path)
    st = {c["key"]: c for c in rep["verdict"]["comparisons"]}
    assert st["density"]["status"] == "disagree"
    assert rep["metrics"]["density_rms_difference"] > DENSITY_RMS_TOLERANCE * rep["metrics"]["max_density"]["model"]
    assert st["orientation"]["status"] == "disagree"
    assert rep["metrics"]["tilt"]["wasserstein_deg"] > ORIENTATION_W1_TOLERANCE_DEG
    assert "disagree" in rep["verdict"]["sentence"] and rep["verdict"]["agree"] is False
    assert "10 %" in st["density"]["tolerance"] and "10°" in st["orientation"]["tolerance"]


def test_verdict_rules_on_their_own():
    from tomocompare.report import verdict

    labels = {"model": "sim", "experiment": "tomo"}
    base = {"density_rms_difference": 0.01, "max_density": {"model": 0.5, "experiment": 0.5},
            "section_angle": {"wasserstein_deg": 4.0, "n_model": 10, "n_experiment": 10},
            "tilt": {"wasserstein_deg": 3.0, "n_model": 10, "n_experiment": 10},
            "orientation_fwhm_deg": {"model": 20.0, "experiment": None},
            "structure": {"model": "engulfed", "experiment": "compact", "compared": "wall shape",
                          "model_compared": "compact", "experiment_compared": "compact"},
            "largest_cluster_fraction": {"model": 0.5, "experiment": 0.5 + PERCOLATION_FRACTION_TOLERANCE * 0.9}}
    spans = {"spans": {"x": False, "y": True, "z": True}, "axis": "x"}
    v = verdict(base, spans, spans, labels)
    assert [c["status"] for c in v["comparisons"]] == ["agree"] * 4
    assert "engulfment is recorded on one side only" in v["comparisons"][2]["detail"]
    # a peak density above 1 is impossible: flagged, and it does not pass
    v = verdict(dict(base, max_density={"model": 1.03, "experiment": 0.5}), spans, spans, labels)
    assert v["comparisons"][0]["status"] == "disagree" and "impossible" in v["comparisons"][0]["detail"]
    # one side spans the wall plane, the other does not
    v = verdict(base, spans, {"spans": {"x": False, "y": False, "z": True}, "axis": "x"}, labels)
    assert v["comparisons"][3]["status"] == "disagree"
    # no angles on one side: not compared, and the sentence says so
    no_angles = dict(base, section_angle={"wasserstein_deg": None, "n_model": 10, "n_experiment": 0},
                     tilt={"wasserstein_deg": None, "n_model": 10, "n_experiment": 0})
    v = verdict(no_angles, spans, spans, labels)
    assert v["comparisons"][1]["status"] == "not compared" and "tomo" in v["comparisons"][1]["detail"]
    assert v["sentence"] == ("sim reproduces tomo: density profile, structure and percolation agree. "
                             "Not compared: orientation.")


def test_impossible_values_are_flagged():
    from tomocompare.report._verdict import impossible

    assert "impossible" in impossible("density", 1.03)
    assert impossible("density", 1.0) is None and impossible("density", None) is None
    assert "impossible" in impossible("fwhm_deg", 181.0) and impossible("fwhm_deg", 124.9) is None
    assert "impossible" in impossible("fraction", -0.1)


def test_numbers_have_the_digits_of_their_row():
    from tomocompare.report._page import _decimals, _row, fmt

    d = _decimals([0.273, 0.2784])
    assert fmt(0.273, d) == "0.273" and fmt(-0.0007776, d) == "−0.001" and fmt(-0.0003638, d) == "0.000"
    assert fmt(11.414, _decimals([11.414, 11.354]), " µm") == "11.4 µm"
    row = _row("peak density", 1.03, 0.51, 0.52, flag_kind="density")
    assert row[1]["text"] == "1.03" and "impossible" in row[1]["flag"] and row[2]["flag"] is None


# ------------------------------------------------------------------------------- the page
def test_one_name_per_side_readable_provenance_and_flags_in_the_page(tmp_path):
    t = _table()
    out, rep = _report(t, t, tmp_path, model_label="LAMMPS run", experiment_label="holo-tomography")
    text = _text((out / "report.html").read_text())
    assert not re.search(r"\b[Ee]xperiment\b|\b[Mm]odel\b", text)  # only the labels name the sides
    assert "LAMMPS run" in text and "holo-tomography" in text
    prov = text[text.index("Provenance"):]
    assert "{'" not in prov and "{&#x27;" not in prov and not re.search(r"(?<![\w.])-1\b", prov)
    assert re.search(r"\bnumpy \d", prov)
    regimes = rep["regimes"]
    assert regimes["model"].startswith("LAMMPS run: a compact wall") and regimes["model"] in text
    # one structure row, not two that contradict each other
    assert len(re.findall(r"<td>structure \(", (out / "report.html").read_text())) == 1
    assert rep["figures"]["density.png"].startswith("Packing density vs reduced thickness ξ, LAMMPS run and holo")


def test_flagged_cells_show_their_flag(tmp_path):
    from tomocompare._html import html_page

    page = html_page("t", [{"title": "s", "table": {"header": ["q", "v"],
                                                     "rows": [["density", {"text": "1.03", "num": True,
                                                                           "flag": "above 1: impossible"}]]}}])
    assert re.search(r"1\.03 <span class=\"flag\"[^>]*>⚠ above 1: impossible</span>", page)


def test_layout_check_sees_a_verdict_below_the_fold(tmp_path):
    """The first-screen check itself can fail: a verdict pushed below 1200 px is reported there."""
    if chromium_binary() is None:
        pytest.skip("headless Chromium not found (Debian: apt-get install chromium; `make test` installs it)")
    script = resources.files("tomocompare").joinpath("templates/check.js").read_text()
    page = tmp_path / "low.html"
    page.write_text(f'<!DOCTYPE html><html><body><div style="height:1200px"></div>'
                    f'<section data-measure="verdict" style="height:50px">v</section><script>{script}</script>'
                    f"</body></html>")
    a = browser_layout(page, tmp_path / "profile", window=(1280, 800))["attrs"]
    assert a["verdict-top"] >= 1200 > a["viewport-height"]
