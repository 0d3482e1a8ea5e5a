"""Report figures with matplotlib (Agg canvas, no pyplot state): the study's Fig. 1b–d, 3c/d/g/h, 4, 5f–h.

Every function takes plain arrays (or lists of per-side dicts), draws one
figure and writes it as a PNG atomically; it returns the path. ``Figure``
objects are created directly, so nothing here touches the global pyplot
state or needs a display.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from analysis import atomic_path

__all__ = ["density_figure", "orientation_figure", "orientation_histogram_figure", "cross_section_figure",
           "percolation_figure", "density_timelapse_figure", "engulfed_figure", "phase_diagram_figure",
           "SIDE_STYLES", "CLASS_STYLES"]

#: Line colours of the two sides of a report.
SIDE_STYLES = {"model": {"color": "tab:blue", "marker": "o"}, "experiment": {"color": "tab:red", "marker": "s"}}

#: Marker style per structure class (Fig. 4).
CLASS_STYLES = {"compact": {"marker": "P", "color": "tab:green", "label": "compact"},
                "sandwich": {"marker": "P", "color": "tab:orange", "label": "sandwich"},
                "engulfed": {"marker": "P", "color": "tab:purple", "label": "engulfed (> 30 % captured)"},
                "failed": {"marker": "x", "color": "black", "label": "failed run"},
                "unknown": {"marker": "o", "color": "grey", "label": "unclassified"}}


def _figure(w=6.4, h=4.2, dpi=110):
    from matplotlib.figure import Figure

    return Figure(figsize=(w, h), dpi=dpi, layout="constrained")


def _save(fig, path) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    return path


def _style(name, i):
    return SIDE_STYLES.get(name, {"color": f"C{i}", "marker": "o"})


def density_figure(sides, path, *, title="Packing density across the wall") -> Path:
    """Density vs reduced thickness ξ, one line per side (Fig. 3c/g).

    Parameters
    ----------
    sides : list of dict
        ``{"name", "label", "xi", "density"}``; ``xi`` and ``density`` shape (B,); optional
        ``density_sd`` (B,): a ± sd band (e.g. across the walls of a multi-wall stack).
    """
    fig = _figure()
    ax = fig.add_subplot()
    for i, s in enumerate(sides):
        st = _style(s["name"], i)
        ax.plot(s["xi"], s["density"], "-", marker=st["marker"], ms=3, color=st["color"], label=s["label"])
        if s.get("density_sd") is not None and np.isfinite(np.asarray(s["density_sd"], float)).any():
            y, sd = np.asarray(s["density"], float), np.asarray(s["density_sd"], float)
            ax.fill_between(s["xi"], y - sd, y + sd, color=st["color"], alpha=0.2, lw=0)
    ax.set_xlabel("reduced position ξ = (x − wall centre) / λ")
    ax.set_ylabel("solid volume fraction")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(title)
    return _save(fig, path)


def orientation_figure(sides, path, *, title="Orientation across the wall") -> Path:
    """Mean section angle with a ±FWHM/2 band, and the FWHM, vs ξ (Fig. 3d/h).

    Where the two bands overlap the colour is darker, as in the study.

    Parameters
    ----------
    sides : list of dict
        ``{"name", "label", "xi", "mean_deg", "fwhm_deg"}``, arrays shape (B,), NaN where a bin
        has too few particles or no FWHM.
    """
    fig = _figure(6.4, 6.0)
    ax, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=(2, 1))
    for i, s in enumerate(sides):
        st = _style(s["name"], i)
        xi, mean, fwhm = (np.asarray(s[k], dtype=float) for k in ("xi", "mean_deg", "fwhm_deg"))
        ax.plot(xi, mean, "-", marker=st["marker"], ms=3, color=st["color"], label=f"{s['label']} mean")
        ok = np.isfinite(mean) & np.isfinite(fwhm)
        ax.fill_between(xi, np.where(ok, mean - fwhm / 2, np.nan), np.where(ok, mean + fwhm / 2, np.nan),
                        color=st["color"], alpha=0.25, lw=0, label=f"{s['label']} ± FWHM/2")
        ax2.plot(xi, fwhm, "-", marker=st["marker"], ms=3, color=st["color"], label=s["label"])
    ax.axhline(0, color="black", lw=0.6)
    ax.set_ylabel("section angle (deg)\n0° = parallel to the wall")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title)
    ax2.set_xlabel("reduced position ξ")
    ax2.set_ylabel("FWHM (deg)")
    ax2.set_ylim(bottom=0)
    ax2.grid(alpha=0.3)
    return _save(fig, path)


def orientation_histogram_figure(sides, path, *, key="section_angle_deg", range_deg=(-90, 90), bins=36,
                                 title=None, xlabel="section angle (deg)") -> Path:
    """Histograms (probability density) of per-particle angles, one per side.

    Parameters
    ----------
    sides : list of dict
        ``{"name", "label", key: array}``.
    """
    fig = _figure()
    ax = fig.add_subplot()
    edges = np.linspace(range_deg[0], range_deg[1], bins + 1)
    for i, s in enumerate(sides):
        st = _style(s["name"], i)
        v = np.asarray(s.get(key) if s.get(key) is not None else [], dtype=float)
        v = v[np.isfinite(v)]
        if v.size:
            ax.hist(v, bins=edges, density=True, histtype="stepfilled", alpha=0.35, color=st["color"],
                    label=f"{s['label']} (n={v.size})")
            ax.hist(v, bins=edges, density=True, histtype="step", color=st["color"])
    ax.set_xlabel(xlabel)
    ax.set_ylabel("probability density (1/deg)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    return _save(fig, path)


def cross_section_figure(panels, path, *, scale_bar_um=10.0, title=None) -> Path:
    """x–y cross-sections side by side (Fig. 1b–d), wall normal horizontal.

    Parameters
    ----------
    panels : list of dict
        ``{"label", "image" (ny, nx), "extent_um" (x0, x1, y0, y1), "cmap"}``; ``xi_extent``
        (ξ0, ξ1), when given, labels the horizontal axis in reduced coordinates.
    scale_bar_um : float
        Length of the scale bar drawn on each panel, µm.
    """
    n = max(1, len(panels))
    fig = _figure(5.0 * n, 4.6, dpi=120)
    axes = np.atleast_1d(fig.subplots(1, n))
    for ax, p in zip(axes, panels):
        x0, x1, y0, y1 = p["extent_um"]
        ax.imshow(np.asarray(p["image"]), origin="lower", extent=(x0, x1, y0, y1), cmap=p.get("cmap", "gray"),
                  interpolation="nearest", aspect="equal")
        ax.set_title(p["label"], fontsize=10)
        ax.set_xlabel("x (µm), wall normal →")
        ax.set_ylabel("y (µm)")
        nice = [v for v in (1, 2, 5, 10, 20, 50, 100, 200, 500) if v <= 0.4 * (x1 - x0)]
        bar = min(scale_bar_um, nice[-1]) if nice else 0.4 * (x1 - x0)
        bx, by = x0 + 0.05 * (x1 - x0), y0 + 0.06 * (y1 - y0)
        ax.plot([bx, bx + bar], [by, by], color="yellow", lw=3, solid_capstyle="butt")
        ax.text(bx + bar / 2, by + 0.03 * (y1 - y0), f"{bar:g} µm", color="yellow", ha="center", fontsize=8)
        if p.get("xi_extent") is not None:
            sec = ax.secondary_xaxis("top", functions=_linear_map((x0, x1), p["xi_extent"]))
            sec.set_xlabel("ξ", fontsize=8)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def _linear_map(a, b):
    (a0, a1), (b0, b1) = a, b
    k = (b1 - b0) / (a1 - a0) if a1 != a0 else 1.0
    return (lambda x: b0 + (np.asarray(x) - a0) * k), (lambda y: a0 + (np.asarray(y) - b0) / k)


def percolation_figure(curves, path, *, title="Largest network vs interface position (Fig. 5g)") -> Path:
    """Fraction of particles in the largest network vs interface displacement Δ.

    Parameters
    ----------
    curves : list of dict
        ``{"label", "interface_position_um" (T,), "largest_network_fraction" (T,)}``.
    """
    fig = _figure()
    ax = fig.add_subplot()
    for i, c in enumerate(curves):
        ax.plot(c["interface_position_um"], c["largest_network_fraction"], "-o", ms=3, color=f"C{i}",
                label=c["label"])
    ax.set_xlabel("interface position Δ (µm)")
    ax.set_ylabel("fraction in the largest network")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title)
    return _save(fig, path)


def density_timelapse_figure(xi, densities, times_s, path, *, title="Density profile time-lapse (Fig. 5h)") -> Path:
    """Density profiles at successive times, coloured by time.

    Parameters
    ----------
    xi : array_like, shape (B,) or (T, B)
        Reduced positions of the bins (per frame when 2-D).
    densities : array_like, shape (T, B)
    times_s : array_like, shape (T,)
    """
    import matplotlib
    from matplotlib import cm
    from matplotlib.colors import Normalize

    densities = np.asarray(densities, dtype=float)
    times_s = np.asarray(times_s, dtype=float)
    xi = np.asarray(xi, dtype=float)
    fig = _figure()
    ax = fig.add_subplot()
    norm = Normalize(float(times_s.min()), float(times_s.max()) if times_s.max() > times_s.min() else
                     float(times_s.min()) + 1)
    cmap = matplotlib.colormaps["viridis"]
    for k in range(densities.shape[0]):
        x = xi[k] if xi.ndim == 2 else xi
        ax.plot(x, densities[k], color=cmap(norm(times_s[k])), lw=1.2)
    sm = cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, ax=ax, label="time (s)")
    ax.set_xlabel("reduced position ξ")
    ax.set_ylabel("solid volume fraction")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.set_title(title)
    return _save(fig, path)


def engulfed_figure(curves, path, *, threshold=0.30, title="Engulfed fraction vs time (Fig. 5f)") -> Path:
    """Fraction of the initially present particles captured by the fronts vs time.

    Parameters
    ----------
    curves : list of dict
        ``{"label", "time_s" (T,), "engulfed_fraction" (T,)}``.
    threshold : float
        The encapsulated-structure criterion (> 30 % engulfed), drawn as a dashed line.
    """
    fig = _figure()
    ax = fig.add_subplot()
    for i, c in enumerate(curves):
        ax.plot(c["time_s"], c["engulfed_fraction"], "-o", ms=3, color=f"C{i}", label=c["label"])
    ax.axhline(threshold, color="black", ls="--", lw=0.8, label=f"engulfed structure > {threshold:.0%}")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("engulfed fraction of initial particles")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title)
    return _save(fig, path)


def phase_diagram_figure(points, path, *, x_key="radius_mean_um", y_key="front_velocity_um_s",
                         x_label="particle radius (µm)", y_label="front velocity (µm/s)",
                         panel_key="volume_fraction", levels=8, title="Phase diagram (Fig. 4)",
                         return_figure: bool = False):
    """Structure classes as markers over iso-density contours of the predicted wall density.

    Parameters
    ----------
    points : list of dict
        One per sweep point: ``x_key``, ``y_key``, ``panel_key``, ``"structure"`` (compact /
        sandwich / engulfed / failed / None) and ``"max_density"`` (None for failed points).
        One panel per distinct ``panel_key`` value.
    levels : int
        Number of iso-density levels.
    return_figure : bool
        Also return the matplotlib Figure (markers carry ``gid="class:<structure>"``).

    Returns
    -------
    Path, or (Path, Figure) with ``return_figure``

    Notes
    -----
    The density map is a linear interpolation (Delaunay triangulation, ``tricontourf``) of the
    points that finished; it needs three non-collinear points, otherwise only the markers are drawn.
    """
    from matplotlib.tri import Triangulation

    panels = sorted({p.get(panel_key) for p in points}, key=lambda v: (v is None, v))
    fig = _figure(5.6 * len(panels), 4.6)
    axes = np.atleast_1d(fig.subplots(1, len(panels), squeeze=False)[0])
    done = [p for p in points if p.get("max_density") is not None]
    dens = np.array([p["max_density"] for p in done], dtype=float)
    vmin, vmax = (float(dens.min()), float(dens.max())) if dens.size else (0.0, 1.0)
    if vmax <= vmin:
        vmax = vmin + 1e-3
    contour = None
    for ax, pv in zip(axes, panels):
        sel = [p for p in done if p.get(panel_key) == pv]
        if len(sel) >= 3:
            x = np.array([p[x_key] for p in sel], float)
            y = np.array([p[y_key] for p in sel], float)
            z = np.array([p["max_density"] for p in sel], float)
            try:
                tri = Triangulation(x, y)
                contour = ax.tricontourf(tri, z, levels=np.linspace(vmin, vmax, levels + 1), cmap="Greys",
                                         alpha=0.8)
                ax.tricontour(tri, z, levels=np.linspace(vmin, vmax, levels + 1), colors="k", linewidths=0.4)
            except (ValueError, RuntimeError):  # collinear points: no triangulation
                pass
        seen = set()
        for p in (q for q in points if q.get(panel_key) == pv):
            cls = "failed" if p.get("status") == "failed" else p.get("structure")
            st = CLASS_STYLES.get(cls or "unknown", CLASS_STYLES["unknown"])
            edge = {} if st["marker"] == "x" else {"edgecolors": "k", "linewidths": 0.5}
            ax.scatter([p[x_key]], [p[y_key]], s=90, marker=st["marker"], c=st["color"], zorder=3,
                       label=None if cls in seen else st["label"], gid=f"class:{cls or 'unknown'}", **edge)
            seen.add(cls)
        xs = [q[x_key] for q in points if q.get(panel_key) == pv]
        ys = [q[y_key] for q in points if q.get(panel_key) == pv]
        for setter, vals in ((ax.set_xlim, xs), (ax.set_ylim, ys)):
            if vals:
                lo, hi = min(vals), max(vals)
                pad = 0.08 * (hi - lo) if hi > lo else 0.1 * abs(hi) or 1.0
                setter(lo - pad, hi + pad)
        ax.set_xlabel(x_label)
        ax.set_ylabel(y_label)
        if pv is not None:
            ax.set_title(f"{panel_key.replace('_', ' ')} = {pv:g}", fontsize=10)
        ax.legend(fontsize=8, loc="best")
        ax.grid(alpha=0.2)
    if contour is not None:
        fig.colorbar(contour, ax=list(axes), label="wall density (max solid fraction)", format="%.3f")
    fig.suptitle(title)
    out = _save(fig, path)
    return (out, fig) if return_figure else out
