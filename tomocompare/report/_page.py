"""report.json and report.html: the verdict first, then the numbers, the figures and the provenance.

Numbers are shown with three significant digits of the larger of the two sides' values, the
difference to the same decimal places (so 0.278 is never next to −0.0003638); angles in degrees
to 0.1°. A value no physical quantity can take (a density above 1, a FWHM above 180°) carries its
flag in the cell. Every side is called by its one label everywhere.
"""

from __future__ import annotations

import math
from pathlib import Path

from .. import _html
from ._figures import captions
from ._provenance import provenance_rows
from ._sides import Side
from ._verdict import impossible, regime, verdict

__all__ = ["assemble", "write_report", "fmt", "walls_sentence"]

_MINUS = "−"


def _finite(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _decimals(values, sig=3, most=4):
    big = max((abs(v) for v in values if _finite(v) and v != 0), default=None)
    if big is None:
        return 0
    return int(min(most, max(0, sig - 1 - math.floor(math.log10(big)))))


def fmt(v, decimals: int, unit: str = "") -> str | None:
    """``v`` with ``decimals`` places, a true minus sign and the unit; None for a missing value."""
    if not _finite(v):
        return None
    text = f"{v:.{decimals}f}"
    if float(text) == 0:
        text = text.lstrip("-")
    return text.replace("-", _MINUS) + unit


def _cell(v, decimals, unit="", flag_kind=None):
    text = fmt(v, decimals, unit)
    if text is None:
        return None
    flag = impossible(flag_kind, v) if flag_kind else None
    return {"text": text, "num": True, "flag": flag}


def _row(label, a, b, diff=None, *, kind="sig", unit="", flag_kind=None, extra=None):
    """One table row: label, the two sides, the difference (None → '—')."""
    d = 1 if kind == "deg" else 2 if kind == "ratio" else _decimals([a, b])
    u = "°" if kind == "deg" else unit
    cells = [_cell(a, d, u, flag_kind), _cell(b, d, u, flag_kind)]
    cells.append(extra if extra is not None else _cell(diff, d, u))
    return [label] + cells


def _fwhm_cell(summary, v):
    if _finite(v):
        return _cell(v, 1, "°", "fwhm_deg")
    reason = next((w.split(":", 1)[1].strip() for w in summary.get("warnings") or []
                   if w.startswith("orientation FWHM:")), None)
    return f"no FWHM ({reason})" if reason else None


def _normal_text(w: dict) -> str:
    n = ", ".join(fmt(v, 3) for v in w["wall_normal"])
    u = w.get("wall_normal_uncertainty_deg")
    unc = f" ± {u:.1f}°" if _finite(u) and w["normal_from"] == "detected" else ""
    return f"({n}){unc}, {w['normal_from']}"


def _wall_rows(met: dict) -> list:
    """Wall normal, walls found and λ ± sd of both sides (:func:`~tomocompare.report.wall_record`)."""
    wm, we = met["walls"]["model"], met["walls"]["experiment"]
    ang = met.get("normal_angle_deg")
    rows = [["wall normal (x, y, z)", _normal_text(wm), _normal_text(we),
             None if not _finite(ang) else f"{ang:.1f}° apart (orientation: each side relative to its own)"],
            ["walls found (complete)", *(f"{w['n_walls']} ({w['n_walls_complete']})" if w.get("n_walls") is not None
                                         else None for w in (wm, we)),
             "profiles: mean of the walls, ξ about each wall's centre" if met.get("aligned_on_walls") else None]]
    sds = [w.get("wavelength_sd_um") for w in (wm, we)]
    if any(_finite(v) for v in sds):
        d = _decimals([w.get("wavelength_um") for w in (wm, we)])
        rows.append(["λ ± sd of the wall spacings",
                     *(None if not _finite(w.get("wavelength_um")) else
                       fmt(w["wavelength_um"], d) + (f" ± {fmt(w['wavelength_sd_um'], d)}"
                                                     if _finite(w.get("wavelength_sd_um")) else "") + " µm"
                       for w in (wm, we)), None])
    return rows


def walls_sentence(met: dict, labels: dict) -> str | None:
    """How the walls were lined up, in words (None when the report compares one wall per side along an axis)."""
    if not met.get("aligned_on_walls"):
        return None
    parts = []
    for side in ("model", "experiment"):
        w = met["walls"][side]
        lam = w.get("wavelength_um")
        lam_text = "" if not _finite(lam) else f", λ = {lam:.3g}" + (
            f" ± {w['wavelength_sd_um']:.2g}" if _finite(w.get("wavelength_sd_um")) else "") + " µm"
        k = w["n_walls_complete"]
        what = (f"the mean ± sd of its {k} complete walls (of {w['n_walls']} found)" if w["per_wall"] and k > 1 else
                f"its one complete wall (of {w['n_walls']} found)" if w["per_wall"] else "its profile along the normal (no complete wall)")
        parts.append(f"{labels[side]}: {what} along the normal {_normal_text(w)}{lam_text}")
    return ("Walls lined up in ξ: each wall's reduced profile is taken about its own centre (midpoint of its "
            "half-maximum limits) and scaled by λ; " + "; ".join(parts) + ".")


def _rows(met: dict, m: Side, e: Side, labels: dict) -> list:
    pair = lambda k: (met[k]["model"], met[k]["experiment"], met[k]["difference"])  # noqa: E731
    rows = [["density RMS difference (common ξ grid)", None, None,
             _cell(met["density_rms_difference"], _decimals([met["density_rms_difference"]]))],
            _row("peak density", *pair("max_density"), flag_kind="density"),
            _row("volume fraction", *pair("volume_fraction"), flag_kind="density"),
            _row("wall thickness", *pair("wall_thickness_um"), unit=" µm"),
            _row("wall thickness / λ", *pair("reduced_wall_thickness"), kind="ratio"),
            _row("wavelength λ", m.wavelength_um, e.wavelength_um, unit=" µm")]
    rows += _wall_rows(met)
    fw = met["orientation_fwhm_deg"]
    rows += [_row("section angle, axial mean", *pair("orientation_mean_deg"), kind="deg"),
             ["section angle, FWHM", _fwhm_cell(m.summary, fw["model"]), _fwhm_cell(e.summary, fw["experiment"]),
              _cell(fw["difference"], 1, "°")],
             _row("mean tilt", *pair("tilt_mean_deg"), kind="deg"),
             _row("order parameter S", *pair("order_parameter_S"), kind="ratio")]
    for key, what in (("section_angle", "section angle"), ("tilt", "tilt")):
        d = met[key]
        dist = None if d["ks_statistic"] is None else (f"KS D {d['ks_statistic']:.2f} (p = {d['ks_pvalue']:.2g}), "
                                                      f"W₁ {d['wasserstein_deg']:.1f}°")
        rows.append([f"{what}: distance between the distributions", None, None, dist])
    st = met["structure"]
    rows.append([f"structure ({st['compared']})", st["model_compared"], st["experiment_compared"],
                 "same" if met["same_structure"] else "different"])
    rows.append(_row("largest network (fraction of particles)", *pair("largest_cluster_fraction"), kind="ratio",
                     flag_kind="fraction"))
    rows.append(["particles", m.summary.get("n_particles"), e.summary.get("n_particles"), None])
    sp = met.get("segmented_particles")
    if sp:
        md = sp["max_density"]
        who = labels[sp["side"]]
        d = _decimals([md["particles"], md["voxels"]])
        rows.append([f"{who}, segmented particles: peak density (stack voxels: {fmt(md['voxels'], d)})",
                     *([_cell(md["particles"], d, "", "density"), None] if sp["side"] == "model"
                       else [None, _cell(md["particles"], d, "", "density")]),
                     _cell(md["difference"], d)])
        rms = sp["density_rms_difference_to_voxels"]
        rows.append([f"{who}, segmented particles: density RMS difference to the stack voxels", None, None,
                     _cell(rms, _decimals([rms]))])
    return rows


def assemble(m: Side, e: Side, metrics: dict, made: list, curves: list, trajectory, *, provenance: dict,
             notes=(), title=None) -> dict:
    """The report as one JSON-ready dict (report.json): verdict, regimes, metrics, summaries, profiles."""
    labels = {"model": m.label, "experiment": e.label}
    profiles = {"model": m.profile, "experiment": e.profile,
                **{f"{s.name}_particles": s.particle_profile for s in (m, e) if s.voxel_result is not None}}
    return {
        "title": title or f"tomocompare report: {m.label} vs {e.label}",
        "labels": labels,
        "verdict": verdict(metrics, m.summary, e.summary, labels),
        "regimes": {s.name: regime(s.summary, label=s.label, kind=s.kind, run_meta=s.run_meta) for s in (m, e)},
        "xi_origin_um": {s.name: s.xi_origin_um for s in (m, e)},
        "metrics": metrics,
        "summary": {"model": m.summary, "experiment": e.summary},
        "profile": profiles,
        "profile_along_normal": {s.name: s.profile_along_normal for s in (m, e) if s.per_wall},
        "orientation_profile": {c["name"]: c["orientation"] for c in curves},
        "trajectory": trajectory,
        "notes": [n for n in notes if n],
        "figures": captions(made, labels),
        "provenance": provenance,
    }


def _sections(report: dict, m: Side, e: Side, tmp: Path) -> list:
    labels, figs = report["labels"], report["figures"]

    def imgs(*names, wide=False):
        return [(tmp / n, figs[n]) + (("wide",) if wide else ()) for n in names if n in figs]

    note = (f"Differences are {m.label} − {e.label}; profiles are compared on the ξ range both cover, each "
            "about its own wall centre (midpoint of its half-maximum wall limits). The density of a stack is "
            "that of its thresholded voxels; its orientations and networks are those of its segmented particles.")
    sections = [{"title": "Measurements side by side",
                 "table": {"header": ["quantity", m.label, e.label, "difference / distance"],
                           "rows": _rows(report["metrics"], m, e, labels)}, "note": note},
                {"title": "Packing density across the wall", "images": imgs("density.png"),
                 "note": walls_sentence(report["metrics"], labels)},
                {"title": "Orientation", "images": imgs("orientation.png", "section_angle_hist.png", "tilt_hist.png")},
                {"title": "3D views", "images": imgs("model_network.png", "experiment_network.png", "model_tilt.png",
                                                     "experiment_tilt.png", "model_volume.png", "experiment_volume.png"),
                 "note": " ".join(report.get("notes") or []) or None},
                {"title": "Cross-sections", "images": imgs("cross_sections.png", wide=True)}]
    dyn = imgs("percolation.png", "density_timelapse.png", "engulfed.png")
    if dyn:
        sections.append({"title": f"Dynamics of the run ({m.label if m.trajectory is not None else e.label})",
                         "images": dyn})
    sections.append({"title": "Provenance",
                     "table": {"header": ["item", "value"], "rows": provenance_rows(report["provenance"], labels)},
                     "note": "Every parameter, in full, is in report.json (provenance)."})
    return sections


def write_report(tmp: Path, report: dict, m: Side, e: Side) -> None:
    """Write report.json and report.html (from the jinja2 template ``report.html.j2``) into ``tmp``."""
    (tmp / "report.json").write_text(_html.json_text(report))
    verdict_block = dict(report["verdict"], regimes=[report["regimes"]["model"], report["regimes"]["experiment"]])
    subtitle = f"{m.label}: {m.source}  ·  {e.label}: {e.source}  ·  {report['provenance']['created_utc']}"
    _html.write_html(tmp / "report.html", report["title"], _sections(report, m, e, tmp), subtitle=subtitle,
                     template="report.html.j2", verdict=verdict_block)
