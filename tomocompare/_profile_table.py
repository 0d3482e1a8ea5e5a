"""``profile`` of a particle table along a named axis over the whole box (the other table route is
:mod:`tomocompare._profile_walls`)."""

from __future__ import annotations

import numpy as np

import analysis as an
from analysis import ParticleTable

from ._profile_common import (ProfileResult, box_of, empty_summary, fine_factor, mean_in, platelet_orientation_summary,
                              profile_columns, resolve_wavelength, table_networks_into, wall_and_centre)

__all__ = ["measure_table"]


def measure_table(table: ParticleTable, *, axis, wavelength, bins, contact_tolerance_um, box_um, percolation,
                   orientation) -> ProfileResult:
    """A particle table along the named ``axis`` over its whole box (exact slab volumes, platelet normals,
    networks of touching bodies); the summary holds the route's ``warnings``."""
    ax = an.axis_index(axis)
    warnings = []
    box, from_bounds = box_of(table, box_um)
    if from_bounds:
        warnings.append("no box in the input: the particles' bounds are used as the box")
    a0, a1 = box[2 * ax], box[2 * ax + 1]
    others = [a for a in range(3) if a != ax]
    area = float(np.prod([box[2 * a + 1] - box[2 * a] for a in others]))
    extent = a1 - a0
    k = fine_factor(extent, bins)
    fine_e = np.linspace(a0, a1, bins * k + 1)
    fine_v = an.table_density_profile(table, fine_e, axis=axis, cross_section_um2=area)
    edges = fine_e[::k]
    density = fine_v.reshape(bins, k).mean(axis=1)
    lam = resolve_wavelength(wavelength, table.meta, fine_v, fine_e, warnings)
    wall, centre = wall_and_centre(fine_v, fine_e, extent / bins, lam, table.meta, warnings)
    centres = 0.5 * (edges[:-1] + edges[1:])
    n = len(table)
    pos = table.centers_um[:, ax] if n else np.zeros(0)
    idx = np.searchsorted(edges, pos, side="right") - 1
    inside = (idx >= 0) & (idx < bins)
    counts = np.bincount(idx[inside], minlength=bins).astype(float)
    omean = np.full(bins, np.nan)
    ofwhm = np.full(bins, np.nan)
    s = empty_summary()
    tilt = sec = np.zeros(0)
    plate = table["shape"] == "platelet" if n else np.zeros(0, bool)
    if orientation and plate.any():
        normals = table.normals[plate]
        tilt = an.tilt_deg(normals, axis=axis)
        sec = an.section_angle_deg(normals, axis=axis)
        omean, ofwhm, _ = an.binned_orientation(pos[plate], sec, edges)
        platelet_orientation_summary(s, table, plate, tilt, sec, warnings)
    elif orientation and n:
        warnings.append("no platelets: orientation statistics need platelet normals")
    labels = None
    if percolation:
        if n == 1:
            warnings.append("one particle: one network of one particle")
        labels = table_networks_into(s, table, box_um=None if from_bounds else box,
                                     contact_tolerance_um=contact_tolerance_um)
    eng = an.engulfed_fraction(table)
    structure, details = an.classify_structure(engulfed_frac=eng, values=fine_v, edges_um=fine_e,
                                               lo_um=wall["lo_um"], hi_um=wall["hi_um"])
    s.update(n_particles=n, volume_fraction=float(np.mean(fine_v)), max_density=float(density.max()),
             mean_density=mean_in(fine_v, fine_e, wall["lo_um"], wall["hi_um"]),
             wall_thickness_um=wall["thickness_um"], wall_lo_um=wall["lo_um"], wall_hi_um=wall["hi_um"],
             wall_centre_um=centre, wavelength_um=lam, structure=structure, **details)
    s["warnings"] = warnings
    return ProfileResult(profile=profile_columns(centres, centre, lam, density, counts, omean, ofwhm), summary=s,
                         tilt_deg=tilt, section_angle_deg=sec, network_labels=labels, edges_um=edges,
                         fine=dict(edges_um=fine_e, density=fine_v))
