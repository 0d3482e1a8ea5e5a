"""Structure of a wall: compact, sandwich or engulfed (study Fig. 3 and Fig. 4).

Criteria, applied in this order:

1. **engulfed** — more than 30 % of the particles initially present were engulfed by the ice
   (study Fig. 4 caption): ``sum(engulfed) / n_initial > 0.3``; ``n_initial`` from the table's
   meta, else the table length. Needs the ``engulfed`` column; without it this step is skipped.
   For a simulation the table is the frame at which the suspension jammed (run.json ``jam_frame``;
   :func:`tomocompare.profile.measure` of a run directory picks it), so this is the fraction engulfed
   by jamming — the kinematic fronts of the model engulf everything afterwards.
2. **sandwich** — the density drops in the inner region of the wall (study Fig. 3g): the wall
   (half-maximum limits) is cut in thirds; ``mean density of the inner third / mean density of
   the two outer thirds < 0.8``.
3. **compact** otherwise.

None when nothing can be decided (no wall found and no engulfed column), or when the wall is
narrower than 3 profile bins (its thirds cannot be told apart).
"""

from __future__ import annotations

import numpy as np

__all__ = ["classify_structure", "engulfed_fraction", "inner_border_ratio", "wall_structure",
           "ENGULFED_THRESHOLD", "SANDWICH_RATIO"]

ENGULFED_THRESHOLD = 0.30
SANDWICH_RATIO = 0.8


def engulfed_fraction(table) -> float | None:
    """Engulfed particles / particles initially present (``meta['n_initial']`` or the table length)."""
    if "engulfed" not in table:
        return None
    n0 = table.meta.get("n_initial") or len(table)
    if not n0:
        return None
    return float(np.sum(table["engulfed"]) / n0)


def inner_border_ratio(values, edges_um, lo_um, hi_um) -> float | None:
    """Mean density of the inner third of [lo, hi] over that of the outer thirds (overlap-weighted)."""
    from ._density import rebin_profile

    if lo_um is None or hi_um is None or not hi_um > lo_um:
        return None
    e = np.asarray(edges_um, dtype=float)
    if (hi_um - lo_um) < 3 * float(np.mean(np.diff(e))):
        return None
    third = (hi_um - lo_um) / 3
    parts = rebin_profile(values, e, [lo_um, lo_um + third, hi_um - third, hi_um])
    border = 0.5 * (parts[0] + parts[2])
    return float(parts[1] / border) if border > 0 else None


def classify_structure(*, engulfed_frac=None, values=None, edges_um=None, lo_um=None, hi_um=None):
    """Classify a wall; returns ``(structure or None, details dict)``.

    Parameters
    ----------
    engulfed_frac : float, optional
        From :func:`engulfed_fraction`.
    values, edges_um : array_like, optional
        Solid-fraction profile and its bin edges (µm).
    lo_um, hi_um : float, optional
        Wall limits (µm).
    """
    ratio = None if values is None else inner_border_ratio(values, edges_um, lo_um, hi_um)
    details = dict(engulfed_fraction=engulfed_frac, inner_border_ratio=ratio)
    if engulfed_frac is not None and engulfed_frac > ENGULFED_THRESHOLD:
        return "engulfed", details
    return wall_structure(ratio), details


def wall_structure(ratio) -> str | None:
    """The wall's own shape, without the engulfment criterion: ``"sandwich"`` when the inner/border
    density ratio is below :data:`SANDWICH_RATIO`, else ``"compact"``; ``None`` when the ratio is unknown
    (a stack has no engulfed flags, so this is what compares a model with a tomogram)."""
    if ratio is None:
        return None
    return "sandwich" if float(ratio) < SANDWICH_RATIO else "compact"
