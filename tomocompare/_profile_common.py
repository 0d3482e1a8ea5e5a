"""What every ``profile`` route shares: the result object, the argument checks, λ, wall limits, summaries.

The routes (:mod:`tomocompare._profile_table`, :mod:`tomocompare._profile_volume`,
:mod:`tomocompare._profile_walls`) build a :class:`ProfileResult` from these pieces;
:mod:`tomocompare.profile` documents the conventions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

import analysis as an
from analysis import InputError

__all__ = ["ProfileResult", "PROFILE_COLUMNS", "SUMMARY_KEYS", "DEFAULT_THRESHOLD", "DENSITY_SOURCES", "clean",
           "check_bins", "check_tolerance", "wavelength_arg", "resolve_wavelength", "fine_factor", "wall_and_centre",
           "mean_in", "empty_summary", "box_of", "profile_columns", "platelet_orientation_summary",
           "orientation_summary", "table_networks_into", "volume_networks_into", "check_volume_options"]

PROFILE_COLUMNS = ("reduced_position", "position_um", "density", "n_particles", "orientation_mean_deg",
                   "orientation_fwhm_deg")
SUMMARY_KEYS = ("n_particles", "volume_fraction", "max_density", "wall_thickness_um", "wavelength_um",
                "orientation_mean_deg", "orientation_fwhm_deg", "tilt_mean_deg", "order_parameter_S",
                "percolation_threshold_estimate", "largest_cluster_fraction", "n_clusters", "spans", "structure",
                "wall_normal", "wall_normal_uncertainty_deg", "n_walls", "wavelength_sd_um")
#: Threshold of grayscale stacks along a named axis over the whole stack when none is given (ImageJ's Otsu on
#: the raw stack histogram, as Fiji shows it); inside a sample boundary or along any other normal the default is
#: :data:`analysis.SAMPLE_THRESHOLD_METHOD` on the sample's histogram (:func:`analysis.default_threshold`).
DEFAULT_THRESHOLD = an.DEFAULT_THRESHOLD_METHOD
#: Where a grayscale stack's density profile comes from (``measure(density=...)``).
DENSITY_SOURCES = ("voxels", "grey")
_FINE_WIDTH_UM = 0.25
_MAX_FINE = 4000


@dataclass
class ProfileResult:
    """What :func:`measure` found.

    Attributes
    ----------
    profile : dict of str → ndarray, each shape (bins,)
        The profile CSV columns (float; NaN where a value does not apply).
    summary : dict
        docs/contracts.md summary keys (None where not applicable) plus ``mean_density``,
        ``largest_cluster_volume_fraction``, ``wall_lo_um``, ``wall_hi_um``, ``wall_centre_um``,
        ``cos2_mean``, ``engulfed_fraction``, ``inner_border_ratio``, ``axis``, ``warnings``.
    tilt_deg, section_angle_deg : ndarray
        Per platelet (tables) or per voxel sample (volumes), deg.
    network_labels : ndarray or Volume or None
        Network id per particle, or a label Volume (uint32), or None when percolation was not asked.
    edges_um : ndarray, shape (bins + 1,)
    fine : dict
        ``edges_um`` and ``density`` of the fine profile used for wall limits and λ.
    walls : dict
        Every wall along the normal (:mod:`tomocompare._profile_walls`): ``table`` (one dict per
        wall), ``xi_edges`` (bins + 1,), ``density`` (complete walls, bins) reduced profiles,
        ``mean`` and ``sd`` across complete walls, ``complete`` (indices into ``table``).

    Each route (:mod:`tomocompare._profile_table`, ``_profile_volume``, ``_profile_walls``) returns
    one, its summary holding the route's ``warnings`` list; :func:`tomocompare.profile.measure`
    completes the summary (axis, settings) and makes it JSON-safe.
    """

    profile: dict
    summary: dict
    tilt_deg: np.ndarray = field(default_factory=lambda: np.zeros(0))
    section_angle_deg: np.ndarray = field(default_factory=lambda: np.zeros(0))
    network_labels: object = None
    edges_um: np.ndarray = field(default_factory=lambda: np.zeros(0))
    fine: dict = field(default_factory=dict)
    source: str | None = None
    walls: dict = field(default_factory=dict)

    def __repr__(self):
        s = self.summary
        return (f"ProfileResult(source={self.source!r}, bins={len(self.profile['density'])}, "
                f"max_density={s.get('max_density')}, structure={s.get('structure')!r})")


def clean(x):
    """JSON-safe: NaN/inf → None, numpy scalars → Python."""
    if isinstance(x, dict):
        return {k: clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [clean(v) for v in x]
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


def check_bins(bins):
    if isinstance(bins, bool) or not isinstance(bins, (int, np.integer)) or not 1 <= bins <= an.MAX_BINS:
        raise InputError(f"bins must be an integer in 1..{an.MAX_BINS}, got {bins!r}")
    return int(bins)


def check_tolerance(contact_tolerance_um):
    try:
        tol = float(contact_tolerance_um)
    except (TypeError, ValueError):
        tol = math.nan
    if not math.isfinite(tol) or tol < 0:
        raise InputError(f"contact tolerance must be a finite number >= 0 µm, got {contact_tolerance_um!r}")
    return tol


def wavelength_arg(wavelength):
    if wavelength is None or (isinstance(wavelength, str) and wavelength.strip().lower() == "auto"):
        return None if wavelength is None else "auto"
    try:
        lam = float(wavelength)
    except (TypeError, ValueError):
        raise InputError(f"wavelength must be a length in µm or 'auto', got {wavelength!r}") from None
    if not math.isfinite(lam) or lam <= 0:
        raise InputError(f"wavelength must be positive and finite, got {wavelength!r} µm")
    return lam


def resolve_wavelength(wavelength, meta, fine_v, fine_e, warnings):
    extent = float(fine_e[-1] - fine_e[0])
    lam = wavelength_arg(wavelength)
    if lam is None and meta.get("wavelength_um") is not None:
        lam = float(meta["wavelength_um"])
    if lam is None or lam == "auto":
        lam, warn = an.estimate_wavelength(fine_v, fine_e)
        if warn:
            warnings.append(warn)
    elif lam > extent * (1 + 1e-9):
        warnings.append(f"wavelength {lam:g} µm is larger than the box ({extent:g} µm along the axis): "
                        "the profile spans less than one period")
    return float(lam)


def fine_factor(extent_um, bins):
    width = extent_um / bins
    k = max(1, int(math.ceil(width / _FINE_WIDTH_UM)))
    return max(1, min(k, _MAX_FINE // bins))


def wall_and_centre(fine_v, fine_e, coarse_width, lam, meta, warnings):
    wall = an.wall_limits(fine_v, fine_e, smooth_um=coarse_width, merge_um=0.25 * lam)
    if wall["reason"]:
        warnings.append(wall["reason"])
    if meta.get("front_lo_um") is not None and meta.get("front_hi_um") is not None:
        centre = 0.5 * (float(meta["front_lo_um"]) + float(meta["front_hi_um"]))
    elif wall["centre_um"] is not None:
        centre = wall["centre_um"]
    else:
        centre = 0.5 * (fine_e[0] + fine_e[-1])
    return wall, centre


def mean_in(values, edges, lo, hi):
    if lo is None or not hi > lo:
        return None
    return float(an.rebin_profile(values, edges, [lo, hi])[0])


def empty_summary():
    s = {k: None for k in SUMMARY_KEYS}
    s["spans"] = {"x": None, "y": None, "z": None}
    return s


def box_of(table, box_um):
    if box_um is None:
        box_um = table.meta.get("box_um")
    if box_um is not None:
        box = np.asarray(box_um, dtype=float).reshape(-1)
        if box.size != 6 or np.any(box[1::2] <= box[0::2]) or not np.all(np.isfinite(box)):
            raise InputError(f"box must be (x0, x1, y0, y1, z0, z1) with x0 < x1 ..., got {box_um!r}",
                             file=table.source)
        return box, False
    if len(table) == 0:
        raise InputError("an empty particle table needs a box (meta box_um or box_um=)", file=table.source)
    c = table.centers_um
    lo = np.array([(c[:, a] - an.axis_extent(table, a)).min() for a in range(3)])
    hi = np.array([(c[:, a] + an.axis_extent(table, a)).max() for a in range(3)])
    return np.column_stack([lo, hi]).reshape(-1), True


def profile_columns(centres, centre, lam, density, counts, omean, ofwhm) -> dict:
    """The profile CSV columns (:data:`PROFILE_COLUMNS`) of bins at ``centres`` (µm), ξ about ``centre`` in λ."""
    return dict(reduced_position=(centres - centre) / lam, position_um=centres, density=density,
                n_particles=counts, orientation_mean_deg=omean, orientation_fwhm_deg=ofwhm)


def check_volume_options(connectivity, density) -> None:
    """The stack-only options of ``measure``: ``connectivity`` of :data:`analysis.CONNECTIVITY`, ``density``."""
    if connectivity not in an.CONNECTIVITY:
        raise InputError(f"connectivity must be one of {sorted(an.CONNECTIVITY)}, got {connectivity!r}")
    if density not in DENSITY_SOURCES:
        raise InputError(f"density must be one of {list(DENSITY_SOURCES)}, got {density!r}")


def platelet_orientation_summary(summary: dict, table, plate, tilt, sec, warnings: list) -> None:
    """Whole-table orientation of the platelets ``plate`` (tilt and section angles, deg) into ``summary``:
    axial mean and FWHM of the section angle, mean tilt, S, ⟨cos²θ⟩ and the percolation estimate."""
    fw, reason = an.fwhm_deg(sec)
    if reason:
        warnings.append(f"orientation FWHM: {reason}")
    S = an.order_parameter(tilt)
    W = float(np.mean(table["thickness"][plate]))
    L = float(2 * np.mean(table["radius"][plate]))
    mean = an.axial_mean_deg(sec)
    summary.update(orientation_mean_deg=float(mean) if np.isfinite(mean) else None, orientation_fwhm_deg=fw,
                   tilt_mean_deg=float(np.mean(tilt)), order_parameter_S=S,
                   cos2_mean=float(np.mean(np.cos(np.radians(tilt)) ** 2)),
                   percolation_threshold_estimate=an.percolation_threshold_estimate(S, W, L))


def orientation_summary(st: dict, summary: dict, warnings: list):
    """Put a structure-tensor result's whole-stack orientation into ``summary``; returns (tilt, section) samples."""
    if st["fwhm_reason"]:
        warnings.append(f"orientation FWHM: {st['fwhm_reason']}")
    summary.update(orientation_mean_deg=st["section_mean_deg"], orientation_fwhm_deg=st["section_fwhm_deg"],
                   tilt_mean_deg=st["tilt_mean_deg"], order_parameter_S=st["order_parameter_S"],
                   cos2_mean=st["cos2_mean"])
    return st["tilt_deg"], st["section_angle_deg"]


def table_networks_into(summary: dict, table, *, box_um, contact_tolerance_um):
    """Networks of touching particles (:func:`analysis.table_networks`) into ``summary``; returns the labels.
    A table whose ``meta["periodic_axes"]`` names periodic axes (a run with periodic lateral boundaries)
    links particles through those faces of its box."""
    periodic = tuple(table.meta.get("periodic_axes") or ()) if box_um is not None else ()
    net = an.table_networks(table, box_um=box_um, contact_tolerance_um=contact_tolerance_um, periodic=periodic)
    summary.update(largest_cluster_fraction=net["largest_cluster_fraction"], n_clusters=net["n_clusters"],
                   largest_cluster_volume_fraction=net["largest_cluster_volume_fraction"], spans=net["spans"],
                   n_contacts=net.get("n_contacts"))
    return net["labels"]


def volume_networks_into(summary: dict, volume, *, threshold_value, connectivity, amount=None, mask=None):
    """Connected solid regions of a stack (:func:`analysis.volume_networks`; fractions solid where ≥ 0.5,
    within ``mask`` when given) into ``summary``; returns the label Volume (uint32)."""
    if amount is None:
        amount = an.solid_mask(np.asarray(volume.data), volume.kind, threshold_value)
    solid = (amount >= 0.5) if volume.kind == "fraction" else amount.astype(bool)
    if mask is not None:
        solid &= mask
    net = an.volume_networks(solid, connectivity=connectivity, weights=amount if volume.kind == "fraction" else None)
    summary.update(largest_cluster_fraction=net["largest_cluster_fraction"], n_clusters=net["n_clusters"],
                   largest_cluster_volume_fraction=net["largest_cluster_volume_fraction"], spans=net["spans"])
    return volume.with_data(net["labels"], kind="labels", connectivity=connectivity)
