"""The model next to the experiment: one report folder with a verdict, figures, metrics and provenance.

``build_report(model, experiment, out_dir)`` loads each side — a simulation run directory, a
particle table or an image stack (segmented on the fly with :func:`tomocompare.segment.segment`)
— measures both with :func:`tomocompare.profile.measure` on the same reduced coordinate
ξ = (x − wall centre)/λ and the same number of bins — each along its own wall normal (``axis``:
x, y, z, a vector or ``auto``); a tilted or multi-wall side puts both sides on their walls' mean
reduced profile, ξ about each wall's own centre (:func:`align_on_walls`) — and writes

* ``report.html``: self-contained (images embedded as base64), opens offline; its first screen is
  the verdict — density profile, orientation, structure and percolation, each agree / disagree
  against a stated tolerance (:mod:`tomocompare.report._verdict`), one overall sentence and the
  regime of each side in words;
* the PNGs: density vs ξ (study Fig. 3c/g), orientation mean ± FWHM vs ξ (3d/h), angle
  histograms, 3D renderings of both sides coloured by network and by tilt, matching x–y
  cross-sections (Fig. 1b–d) and, when the model is a run with a trajectory, the largest-network
  fraction vs interface position (5g), the density time-lapse (5h) and the engulfed fraction vs
  time (5f);
* ``report.json``: the verdict, the agreement metrics (:mod:`tomocompare.report._metrics`), both
  summaries and profiles, the trajectory series and the provenance (inputs, parameters, versions).

Layout: ``_sides`` (loading, one ξ origin per side), ``_metrics``, ``_verdict``, ``_figures``,
``_renders`` (3D, in a forked child), ``_provenance``, ``_page`` (report.json, HTML from the
``report.html.j2`` template), ``_build`` (:func:`build_report`, the orchestration).

The report folder is written into a temporary folder beside ``out_dir`` and renamed when complete;
an existing ``out_dir`` is replaced only when it is an earlier report (has ``report.json``) or empty.
"""

from ._build import align_on_walls, build_report
from ._figures import REPORT_FIGURES
from ._metrics import agreement_metrics, common_grid_rms, orientation_profile, structure_comparison, wall_record
from ._sides import Side, load_side
from ._verdict import (DENSITY_RMS_TOLERANCE, ORIENTATION_W1_TOLERANCE_DEG, PERCOLATION_FRACTION_TOLERANCE, regime,
                       verdict)

__all__ = ["build_report", "align_on_walls", "load_side", "agreement_metrics", "orientation_profile", "Side", "common_grid_rms",
           "REPORT_FIGURES", "structure_comparison", "verdict", "regime", "DENSITY_RMS_TOLERANCE",
           "ORIENTATION_W1_TOLERANCE_DEG", "PERCOLATION_FRACTION_TOLERANCE", "wall_record"]
