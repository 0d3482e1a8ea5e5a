"""``tomocompare profile``: density, orientation, percolation and structure of any input.

Reads a particle table, a calibrated volume, a run directory or a trajectory, calls the shared
measurements of :mod:`analysis` and writes the profile CSV, the summary JSON, a Results table and
plots. The measurements themselves live in ``analysis``; this module is the public surface of the
modules that route and write, one job each:

* :mod:`tomocompare._profile_measure` — :func:`measure`: what an input is, reading it, choosing the route;
* :mod:`tomocompare._profile_table`, :mod:`tomocompare._profile_volume` — tables and stacks along a
  named axis over the whole box; :mod:`tomocompare._profile_walls` — any wall normal, several walls,
  the sample's own boundary;
* :mod:`tomocompare._profile_common` — :class:`ProfileResult` (what every route returns) and the
  pieces they share;
* :mod:`tomocompare._timelapse` — :func:`measure_trajectory`, every frame of a run;
* :mod:`tomocompare._profile_output` — the CSV, JSON, Results rows and plots.

Conventions
-----------
* Bins: ``bins`` equal slabs over the box (tables: ``box_um`` argument, else ``meta['box_um']``,
  else the particles' bounds; volumes: the stack) along the wall axis.
  ``reduced_position = (bin centre − wall centre) / λ``.
* Wall centre: the midpoint of the ice fronts when the input carries them (``front_lo_um``,
  ``front_hi_um`` in the meta), else the midpoint of the detected wall limits, else the box centre.
* λ (``wavelength``): a number (µm); ``None`` → the input's ``wavelength_um`` (table/volume meta or
  run.json), else estimated; ``"auto"`` → always estimated from the period of the profile
  (:func:`analysis.estimate_wavelength`; one wall in the box → the box extent, with a warning).
  A λ larger than the box is accepted with a warning (the profile then spans less than one period).
* ``volume_fraction`` is the solid fraction of the whole binned range, ``mean_density`` the mean
  density between the wall limits, ``max_density`` the largest bin of the profile.
* ``n_particles`` per bin counts particle centres (tables) or label centroids (label volumes).
* Orientation from tables uses the platelets only; from volumes the structure tensor
  (:func:`analysis.structure_tensor_orientation`, Gaussian derivatives of 1 voxel, window
  ``sigma_window_um``, default :data:`tomocompare._profile_walls.WINDOW_VOXELS` voxels), weighted by the solid fraction. Fraction volumes are
  solid for percolation where ≥ 0.5.
* Memory: the volume profile streams z-slabs; the structure tensor works on blocks (halos included)
  of at most ``--memory-limit`` / 40 B voxels, about as deep in z as wide in y; connected regions load the solid mask (1 B a voxel) and the labels
  (4 B a voxel) whole, as ``scipy.ndimage.label`` needs.
* Time-lapse: ``interface_position_um`` Δ is the distance each front has travelled,
  ``((hi₀ − lo₀) − (hi − lo)) / 2`` from the fronts of the first frame.
"""

from __future__ import annotations

from ._profile_common import DEFAULT_THRESHOLD, DENSITY_SOURCES, PROFILE_COLUMNS, SUMMARY_KEYS, ProfileResult
from ._profile_measure import check_time_lapse, input_kind, measure, open_frames
from ._profile_output import (SETTINGS_COLUMNS, plot_profile, plot_timelapse, results_row, wall_results_rows,
                              write_profile_csv, write_results_csv, write_summary_json, write_walls_csv)
from ._timelapse import TimeLapse, measure_trajectory

__all__ = ["ProfileResult", "TimeLapse", "measure", "measure_trajectory", "open_frames", "check_time_lapse", "input_kind",
           "PROFILE_COLUMNS", "SUMMARY_KEYS", "DENSITY_SOURCES", "write_profile_csv", "write_summary_json",
           "write_results_csv", "plot_profile", "plot_timelapse", "results_row", "wall_results_rows", "write_walls_csv",
           "SETTINGS_COLUMNS", "DEFAULT_THRESHOLD"]
