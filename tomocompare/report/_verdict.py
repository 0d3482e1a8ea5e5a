"""The report's verdict: does the model reproduce the experiment, comparison by comparison?

Four comparisons, each ``agree`` / ``disagree`` against a stated tolerance, or ``not compared``
with the reason (a side without angles, without networks, without a wall):

* **density profile** — RMS difference of the two profiles on their common ξ grid, relative to
  the larger peak density (:data:`DENSITY_RMS_TOLERANCE`);
* **orientation** — 1-Wasserstein distances of the section-angle and the tilt distributions
  (:data:`ORIENTATION_W1_TOLERANCE_DEG`);
* **structure** — the one structure comparison of :func:`~tomocompare.report.structure_comparison`
  (classes must match: they are categories);
* **percolation** — largest-network fractions (:data:`PERCOLATION_FRACTION_TOLERANCE`) and whether
  the largest network spans the wall plane on both sides.

Plus, per side, its regime in words (:func:`regime`) and flags for values no physical quantity can
take (:func:`impossible`).
"""

from __future__ import annotations

import math

__all__ = ["verdict", "regime", "impossible", "DENSITY_RMS_TOLERANCE", "ORIENTATION_W1_TOLERANCE_DEG",
           "PERCOLATION_FRACTION_TOLERANCE", "AGREE", "DISAGREE", "NOT_COMPARED"]

AGREE, DISAGREE, NOT_COMPARED = "agree", "disagree", "not compared"

#: Density profiles agree when their RMS difference on the common ξ grid is at most this fraction of
#: the larger peak density. Why 10 %: a binary voxel count of a tomogram is off by 2–14 % of the solid
#: fraction through the threshold's position and unresolved gaps between stacked platelets
#: (benchmarks/results_segment.md), so a smaller tolerance would reject the experiment against
#: itself; a profile that misses the wall's position, width or inner dip differs by much more.
DENSITY_RMS_TOLERANCE = 0.10

#: Orientations agree when the 1-Wasserstein distance (the mean shift that turns one distribution
#: into the other) of the section angles and of the tilts are both at most this, deg. Why 10°:
#: normals fitted to segmented platelets scatter by a few degrees (aligned platelets come back from
#: imaging and segmentation with a mean tilt below 5°, tests/tomocompare/test_report.py); 10° is
#: twice that, and a ninth of the 90° that separates aligned from crossed platelets.
ORIENTATION_W1_TOLERANCE_DEG = 10.0

#: Percolation agrees when the fractions of particles in the largest network differ by at most
#: this and the largest network spans the wall plane on both sides or on neither. Why 0.15: with
#: a few tens of particles one particle is 0.02–0.05 of the fraction, and segmentation merges or
#: splits a few touching platelets (about 10 % of the count in the tests), each adding or cutting
#: contacts.
PERCOLATION_FRACTION_TOLERANCE = 0.15

#: Values no physical quantity of the report can take: key → (lowest, highest, what it is).
_LIMITS = {"density": (0.0, 1.0, "a solid volume fraction"), "fwhm_deg": (0.0, 180.0, "the FWHM of an axial angle"),
           "fraction": (0.0, 1.0, "a fraction")}


def _finite(v):
    return v is not None and isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def impossible(kind: str, value) -> str | None:
    """Why ``value`` cannot be a ``kind`` (``density``, ``fwhm_deg``, ``fraction``), else None.

    A density above 1 appears where fitted particles overlap (segmented platelets that share voxels);
    the report shows such a value with this flag, never bare.
    """
    if not _finite(value) or kind not in _LIMITS:
        return None
    lo, hi, what = _LIMITS[kind]
    if value > hi * (1 + 1e-9):
        return f"above {hi:g}: impossible for {what}"
    if value < lo - 1e-12:
        return f"below {lo:g}: impossible for {what}"
    return None


def _pct(x):
    return f"{100 * x:.0f} %" if x >= 0.1 else f"{100 * x:.1f} %"


def _deg(x):
    return f"{x:.1f}°"


def _entry(key, title, status, detail, tolerance):
    return {"key": key, "title": title, "status": status, "detail": detail, "tolerance": tolerance}


def _density(met, labels):
    rms, md = met.get("density_rms_difference"), met.get("max_density") or {}
    peaks = [v for v in (md.get("model"), md.get("experiment")) if _finite(v)]
    tol = f"RMS ≤ {_pct(DENSITY_RMS_TOLERANCE)} of the peak density"
    if not _finite(rms) or not peaks or max(peaks) <= 0:
        return _entry("density", "density profile", NOT_COMPARED,
                      "the two profiles share no ξ range (or one has no solid)", tol)
    rel = rms / max(peaks)
    flags = [f"{labels[s]} peak {md[s]:.3g} ({f})" for s in ("model", "experiment")
             if (f := impossible("density", md.get(s)))]
    detail = (f"RMS difference {rms:.2g} on the common ξ grid, {_pct(rel)} of the peak density "
              f"{max(peaks):.3g}" + ("; " + "; ".join(flags) if flags else ""))
    if met.get("aligned_on_walls"):
        detail += "; walls lined up: each side's mean reduced wall profile, ξ about each wall's own centre"
    return _entry("density", "density profile", AGREE if rel <= DENSITY_RMS_TOLERANCE and not flags else DISAGREE,
                  detail, tol)


def _orientation(met, labels):
    sa, ti = met.get("section_angle") or {}, met.get("tilt") or {}
    tol = f"1-Wasserstein distance ≤ {ORIENTATION_W1_TOLERANCE_DEG:g}° for section angle and tilt"
    ws = [d.get("wasserstein_deg") for d in (sa, ti)]
    if not all(_finite(w) for w in ws):
        missing = [labels[s] for s in ("model", "experiment") if not (sa.get(f"n_{s}") or 0)]
        return _entry("orientation", "orientation", NOT_COMPARED,
                      f"no platelet angles on {' and '.join(missing) or 'one side'}", tol)
    fw = met.get("orientation_fwhm_deg") or {}
    fw_text = " vs ".join((_deg(fw[s]) + (" (broad: near isotropic)" if fw[s] > 90 else ""))
                          if _finite(fw.get(s)) else "none (flat or too few angles)" for s in ("model", "experiment"))
    detail = f"W₁ section angle {_deg(ws[0])}, tilt {_deg(ws[1])}; section-angle FWHM {fw_text}"
    return _entry("orientation", "orientation", AGREE if max(ws) <= ORIENTATION_W1_TOLERANCE_DEG else DISAGREE,
                  detail, tol)


def _structure(met, labels):
    st = met.get("structure") or {}
    a, b, what = st.get("model_compared"), st.get("experiment_compared"), st.get("compared", "structure")
    tol = "the same class (compact / sandwich / engulfed are categories)"
    if a is None or b is None:
        return _entry("structure", "structure", NOT_COMPARED,
                      f"no {what} on {labels['model'] if a is None else labels['experiment']} "
                      "(wall too narrow or not found)", tol)
    detail = f"{what}: {a} vs {b}"
    if what == "wall shape":
        known = [labels[s] for s in ("model", "experiment") if st.get(s) == "engulfed"]
        detail += (" (engulfment is recorded on one side only, so the shapes of the walls are compared"
                   + (f"; {' and '.join(known)} counts as engulfed" if known else "") + ")")
    return _entry("structure", "structure", AGREE if a == b else DISAGREE, detail, tol)


def _percolation(met, labels, spans):
    lc = met.get("largest_cluster_fraction") or {}
    a, b = lc.get("model"), lc.get("experiment")
    tol = (f"largest-network fractions within {PERCOLATION_FRACTION_TOLERANCE:g} and the same spanning "
           "of the wall plane")
    if not (_finite(a) and _finite(b)):
        return _entry("percolation", "percolation", NOT_COMPARED, "no particle networks on one side", tol)
    span_text = {s: "unknown" if spans[s] is None else "yes" if spans[s] else "no" for s in ("model", "experiment")}
    same_span = spans["model"] is None or spans["experiment"] is None or spans["model"] == spans["experiment"]
    detail = (f"largest network {a:.2f} vs {b:.2f} of the particles; spans the wall plane: "
              f"{span_text['model']} vs {span_text['experiment']}")
    ok = abs(a - b) <= PERCOLATION_FRACTION_TOLERANCE and same_span
    return _entry("percolation", "percolation", AGREE if ok else DISAGREE, detail, tol)


def _spans_wall_plane(summary: dict):
    """The largest network spans the box along the axes of the wall plane (a tilted normal: every axis
    but the one nearest to it); None when unknown."""
    sp, axis = summary.get("spans") or {}, summary.get("axis") or "x"
    if axis not in ("x", "y", "z"):
        n = summary.get("wall_normal") or [1.0, 0.0, 0.0]
        axis = "xyz"[max(range(3), key=lambda i: abs(float(n[i])))]
    vals = [sp.get(a) for a in "xyz" if a != axis]
    return None if any(v is None for v in vals) else bool(all(vals))


def verdict(metrics: dict, model_summary: dict, experiment_summary: dict, labels: dict) -> dict:
    """The four comparisons and one overall sentence.

    Parameters
    ----------
    metrics : dict
        :func:`~tomocompare.report.agreement_metrics`.
    model_summary, experiment_summary : dict
        :attr:`Side.summary` of both sides (spanning of the largest network).
    labels : dict
        ``{"model": label, "experiment": label}``: the one name of each side.

    Returns
    -------
    dict
        ``comparisons`` (list of {key, title, status, detail, tolerance}), ``sentence``, ``agree``
        (True when every comparison made agrees and at least one was made), ``n_agree``,
        ``n_disagree``, ``n_not_compared``.
    """
    spans = {"model": _spans_wall_plane(model_summary), "experiment": _spans_wall_plane(experiment_summary)}
    comps = [_density(metrics, labels), _orientation(metrics, labels), _structure(metrics, labels),
             _percolation(metrics, labels, spans)]
    good = [c["title"] for c in comps if c["status"] == AGREE]
    bad = [c["title"] for c in comps if c["status"] == DISAGREE]
    skipped = [c["title"] for c in comps if c["status"] == NOT_COMPARED]
    m, e = labels["model"], labels["experiment"]
    if not good and not bad:
        sentence = f"Nothing could be compared between {m} and {e}."
    elif not bad:
        sentence = f"{m} reproduces {e}: " + ("all four comparisons agree." if len(good) == 4 else
                                              f"{_join(good)} {_verb(good, 'agree')}.")
    elif not good:
        sentence = f"{m} does not reproduce {e}: {_join(bad)} {_verb(bad, 'disagree')}."
    else:
        sentence = (f"{m} reproduces {e} only in part: {_join(good)} {_verb(good, 'agree')}, "
                    f"{_join(bad)} {_verb(bad, 'disagree')}.")
    if skipped:
        sentence += f" Not compared: {_join(skipped)}."
    return {"comparisons": comps, "sentence": sentence, "agree": bool(good) and not bad, "n_agree": len(good),
            "n_disagree": len(bad), "n_not_compared": len(skipped)}


def _verb(words, verb):
    return verb + "s" if len(words) == 1 else verb


def _join(words):
    words = list(words)
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " and " + words[-1]


def regime(summary: dict, *, label: str, kind: str, run_meta: dict | None = None) -> str:
    """The regime of one side in words: structure, why, wall thickness, alignment, networks."""
    from analysis import ENGULFED_THRESHOLD, SANDWICH_RATIO

    parts = []
    st, eng, ratio = summary.get("structure"), summary.get("engulfed_fraction"), summary.get("inner_border_ratio")
    if _finite(ratio):
        shape = "a sandwich wall" if ratio < SANDWICH_RATIO else "a compact wall"
        shape += (f" (inner/border density ratio {ratio:.2f}, {'below' if ratio < SANDWICH_RATIO else 'at or above'} "
                  f"{SANDWICH_RATIO:g})")
    else:
        shape = "no wall shape (wall not found or narrower than three bins)"
    if st == "engulfed" and _finite(eng):
        parts.append(f"engulfed — the ice fronts engulfed {_pct(eng)} of the particles initially present "
                     f"(more than {_pct(ENGULFED_THRESHOLD)}: encapsulated rather than pushed into a wall); "
                     f"its density profile has the shape of {shape}")
    else:
        parts.append(shape)
        if _finite(eng):
            parts[-1] += f"; {_pct(eng)} of the particles engulfed (at most {_pct(ENGULFED_THRESHOLD)}: not encapsulated)"
        elif kind == "stack":
            parts[-1] += "; a stack records no engulfment, so encapsulation cannot be told from it"
    w, lam = summary.get("wall_thickness_um"), summary.get("wavelength_um")
    if _finite(w):
        parts.append(f"wall {w:.1f} µm thick" + (f" ({w / lam:.2f} λ)" if _finite(lam) and lam else ""))
    S = summary.get("order_parameter_S")
    if _finite(S):
        words = ("aligned with the wall" if S >= 0.6 else "partly aligned with the wall" if S >= 0.2 else
                 "close to isotropic" if S > -0.2 else "standing across the wall")
        parts.append(f"platelets {words} (order parameter S = {S:.2f})")
    lc = summary.get("largest_cluster_fraction")
    if _finite(lc):
        parts.append(f"largest network {_pct(lc)} of the particles")
    stop = (run_meta or {}).get("stop_reason")
    if stop:
        parts.append(f"run stopped: {str(stop).replace('_', ' ')}")
    return f"{label}: " + "; ".join(parts) + "."
