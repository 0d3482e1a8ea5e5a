"""``profile``'s files: the profile and per-wall CSVs, the summary JSON, ImageJ-style Results rows, PNG plots."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from analysis import atomic_path

from ._profile_common import PROFILE_COLUMNS, SUMMARY_KEYS, ProfileResult, clean

__all__ = ["write_profile_csv", "write_walls_csv", "write_summary_json", "results_row", "wall_results_rows",
           "write_results_csv", "plot_profile", "plot_timelapse", "SETTINGS_COLUMNS"]


def fmt(v):
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return "1" if v else "0"
    if isinstance(v, (float, np.floating)):
        return "" if not math.isfinite(v) else f"{float(v):.9g}"
    return str(v)


def write_profile_csv(profile: dict, path, *, extra: dict | None = None) -> Path:
    """Write the profile columns (plus leading ``extra`` columns) atomically; NaN → empty cell."""
    cols = dict(extra or {})
    cols.update({k: profile[k] for k in PROFILE_COLUMNS})
    n = len(profile["density"])
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(list(cols))
            for i in range(n):
                row = []
                for k, v in cols.items():
                    x = v[i] if np.ndim(v) else v
                    if k == "n_particles" and isinstance(x, (float, np.floating)) and math.isfinite(x):
                        x = int(x)
                    row.append(fmt(x))
                w.writerow(row)
    return Path(path)


def write_walls_csv(walls: dict, path) -> Path:
    """Write the per-wall reduced profiles: ``reduced_position``, ``density_mean``, ``density_sd`` and one
    ``density_wall_I`` column per complete wall (I its index in the summary's ``walls``)."""
    xi = np.asarray(walls["xi_edges"], float)
    cols = {"reduced_position": 0.5 * (xi[:-1] + xi[1:]), "density_mean": walls["mean"], "density_sd": walls["sd"]}
    for j, i in enumerate(walls["complete"]):
        cols[f"density_wall_{i}"] = walls["density"][j]
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(list(cols))
            for k in range(xi.size - 1):
                w.writerow([fmt(v[k]) for v in cols.values()])
    return Path(path)


def write_summary_json(summary, path) -> Path:
    """Write a summary dict (or a list of them) as JSON; NaN never appears (null)."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(clean(summary), indent=2, allow_nan=False) + "\n")
    return Path(path)


#: Results columns that record how the numbers were made (the settings that change them).
SETTINGS_COLUMNS = ("axis", "bins", "threshold_method", "threshold_value", "connectivity", "contact_tolerance_um",
                    "voxel_size_z_um", "voxel_size_y_um", "voxel_size_x_um")


def results_row(summary: dict, **front) -> dict:
    """One Results-table row, as ImageJ's Results tables are laid out.

    Columns: ``Label`` (the input's file name, ``:frame`` for a time-lapse row: what a macro's
    ``getResultLabel`` returns), the ``front`` columns, the settings (:data:`SETTINGS_COLUMNS`), then
    the scalar summary keys, spans as ``span_x/y/z``.
    """
    label = Path(str(front.get("input", ""))).name or str(front.get("input", ""))
    if front.get("frame") is not None:
        label = f"{label}:{front['frame']}"
    row = {"Label": label, **front}
    vs = summary.get("voxel_size_um") or [None, None, None]
    settings = {k: summary.get(k) for k in SETTINGS_COLUMNS[:6]}
    settings.update(voxel_size_z_um=vs[0], voxel_size_y_um=vs[1], voxel_size_x_um=vs[2])
    row.update(settings)
    for k in SUMMARY_KEYS + ("mean_density", "largest_cluster_volume_fraction", "engulfed_fraction",
                             "inner_border_ratio", "wall_lo_um", "wall_hi_um"):
        if k == "spans":
            for a in ("x", "y", "z"):
                row[f"span_{a}"] = (summary.get("spans") or {}).get(a)
        elif k == "wall_normal":
            for a, c in zip(("x", "y", "z"), summary.get("wall_normal") or (None, None, None)):
                row[f"wall_normal_{a}"] = c
        else:
            row[k] = summary.get(k)
    return row


def wall_results_rows(summary: dict, **front) -> list[dict]:
    """One Results row per wall of ``summary["walls"]``: :func:`results_row` with the wall's own
    centre, limits, thickness, densities and orientation in place of the input's."""
    rows = []
    walls = summary.get("walls") or []
    for w in walls:
        row = results_row(summary, **front, wall=w["wall"], wall_complete=w["complete"])
        if len(walls) > 1:  # one Label per row, as ImageJ's Results table has it
            row["Label"] = f"{row['Label']}:wall{w['wall']}"
        row.update(wall_centre_um=w["centre_um"], wall_lo_um=w["lo_um"], wall_hi_um=w["hi_um"],
                   wall_thickness_um=w["thickness_um"], max_density=w["max_density"], mean_density=w["mean_density"],
                   orientation_mean_deg=w["orientation_mean_deg"], orientation_fwhm_deg=w["orientation_fwhm_deg"])
        rows.append(row)
    return rows


def write_results_csv(rows, path) -> Path:
    """Write Results rows (dicts with the same keys) atomically; booleans as 1/0, missing values empty."""
    rows = list(rows)
    keys = list(rows[0]) if rows else []
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(keys)
            for r in rows:
                w.writerow([fmt(r.get(k)) for k in keys])
    return Path(path)


def _savefig(fig, path):
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")


def plot_profile(result: ProfileResult, directory, *, name: str = "profile") -> list[Path]:
    """PNGs: density vs ξ, orientation mean ± FWHM/2 vs ξ, histogram of section angles."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    d = Path(directory)  # created when the first plot is committed
    p = result.profile
    xi = p["reduced_position"]
    out = []
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot(xi, p["density"], "o-", ms=3)
    ax.set_xlabel("reduced position ξ = (x − centre)/λ")
    ax.set_ylabel("solid volume fraction")
    ax.set_title(f"density — {name}", fontsize=9)
    fig.tight_layout()
    out.append(d / f"{name}_density.png")
    _savefig(fig, out[-1])
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(5, 3.5))
    m, f = p["orientation_mean_deg"], p["orientation_fwhm_deg"]
    ax.errorbar(xi, m, yerr=np.where(np.isfinite(f), f / 2, 0), fmt="o", ms=3, capsize=2)
    ax.axhline(0, color="0.7", lw=0.8)
    ax.set_xlabel("reduced position ξ")
    ax.set_ylabel("section angle mean ± FWHM/2 (deg)")
    ax.set_ylim(-90, 90)
    fig.tight_layout()
    out.append(d / f"{name}_orientation.png")
    _savefig(fig, out[-1])
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(5, 3.5))
    if result.section_angle_deg.size:
        ax.hist(result.section_angle_deg, bins=90, range=(-90, 90), color="C1")
    ax.set_xlabel("signed section angle (deg)")
    ax.set_ylabel("count")
    fig.tight_layout()
    out.append(d / f"{name}_angles.png")
    _savefig(fig, out[-1])
    plt.close(fig)
    return out


def plot_timelapse(tl, directory, *, name: str = "timelapse") -> list[Path]:
    """PNGs of a :class:`tomocompare.profile.TimeLapse`: engulfed fraction vs time, largest-network fraction
    vs Δ, density profiles over time."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    d = Path(directory)  # created when the first plot is committed
    out = []
    for y, x, xl, yl, tag in (("engulfed_fraction", "time_s", "time (s)", "engulfed fraction", "engulfed"),
                              ("largest_network_fraction", "interface_position_um", "interface position Δ (µm)",
                               "fraction in the largest network", "network")):
        fig, ax = plt.subplots(figsize=(5, 3.5))
        ax.plot(getattr(tl, x), getattr(tl, y), "o-", ms=3)
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        fig.tight_layout()
        out.append(d / f"{name}_{tag}.png")
        _savefig(fig, out[-1])
        plt.close(fig)
    fig, ax = plt.subplots(figsize=(5, 3.5))
    cmap = plt.get_cmap("viridis")
    nf = max(1, len(tl.profiles) - 1)
    for i, prof in enumerate(tl.profiles):
        ax.plot(prof["position_um"], prof["density"], color=cmap(i / nf), lw=1)
    ax.set_xlabel("position (µm)")
    ax.set_ylabel("solid volume fraction")
    ax.set_title("density profile over time (dark → light)", fontsize=9)
    fig.tight_layout()
    out.append(d / f"{name}_density_timelapse.png")
    _savefig(fig, out[-1])
    plt.close(fig)
    return out
