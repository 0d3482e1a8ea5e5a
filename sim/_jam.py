"""Jamming of the suspension between the fronts: φ_free per frame and the jam frame.

Definition (``[stop]`` of the scene, :mod:`sim.scene`):

* per frame, φ_free = Σ volume of the free (not engulfed) bodies whose centre lies between the fronts
  / (front gap × the box cross-section normal to the fronts);
* the suspension must first have been compacted: the maximum exceeds (1 + ``tolerance``)·φ_free of frame 0
  and is reached no earlier than ``window_frames`` frames after frame 0; with ``rule="sustained"`` (the
  default, ``[stop] jam_rule``) φ_free must moreover have stayed above (1 + ``tolerance``)·φ_free of frame 0
  over the ``window_frames`` frames that end at the maximum: the fronts pushed it denser over at least the
  travel that confirms the jam. ``rule="peak"`` (the definition before 2026-12-18) asks only where the
  maximum lies, and so took a short transient above v_c for a jam: φ_free 1.00, 1.00, 1.09, 1.07, 0.76 × its
  start at 40 µm/s (Stokes drag, φ 0.10, seed 3 of the half-size grid), "jammed" at frame 2 with 27 %
  engulfed, although the swept suspension was engulfed, not pushed. Of the 216 half-size grid runs of
  ``validate-model`` the two rules differ on 3, all of this kind (docs/model.md). Otherwise there is no
  jam: the fronts engulf the suspension as they sweep it, without pushing it denser (the engulfed regime). Measured: the per-sphere-rule runs checked
  (platelets-18-15, full and reduced scale: maximum at frame 0), the ``small`` preset at 25 µm/s (φ_free
  0.150 → 0.152 at frame 1, then falling) and the demo's quick scene (0.122 → 0.130 at frame 1, then
  falling): a one-frame peak is the start transient (the first bodies the fronts touch are pushed for a
  moment before any is engulfed), and the plain maximum would put a "jam" there with 0–3 % engulfed,
  labelling a never-compacted suspension compact;
* the jam frame is the first frame where φ_free reaches its maximum;
* it is confirmed once φ_free has stayed below (1 − ``tolerance``)·max for the last ``window_frames``
  frames (the suspension stopped getting denser: the fronts now engulf what they would have pushed),
  or — :func:`jam_state` with ``final=True`` — when the run ended with the fronts met or no free body left.
"""

from __future__ import annotations

import numpy as np

__all__ = ["free_fraction_between_fronts", "jam_state", "JAM_RULES"]

#: ``[stop] jam_rule``: how the compaction that must precede a jam is checked (module notes).
JAM_RULES = ("sustained", "peak")


def free_fraction_between_fronts(x_um, volumes_um3, engulfed, *, front_lo_um: float, front_hi_um: float,
                                 cross_section_um2: float) -> float:
    """φ_free of one frame.

    Parameters
    ----------
    x_um : array_like, shape (n,)
        Body centres along the wall normal, µm.
    volumes_um3 : array_like, shape (n,)
        Body volumes, µm³.
    engulfed : array_like of bool, shape (n,)
        Engulfed (frozen) bodies.
    front_lo_um, front_hi_um : float
        Front positions, µm.
    cross_section_um2 : float
        Box area normal to the fronts, µm².

    Returns
    -------
    float
        Solid fraction of the free bodies in the slab between the fronts (0 when the gap is closed).
    """
    gap = float(front_hi_um) - float(front_lo_um)
    if not gap > 0 or not cross_section_um2 > 0:
        return 0.0
    x = np.asarray(x_um, dtype=float)
    sel = (~np.asarray(engulfed, dtype=bool)) & (x > front_lo_um) & (x < front_hi_um)
    return float(np.asarray(volumes_um3, dtype=float)[sel].sum() / (gap * cross_section_um2))


def jam_state(phi_free, *, tolerance: float, window_frames: int, final: bool = False,
              rule: str = "sustained") -> tuple[int | None, bool]:
    """The jam frame of a φ_free series and whether it is confirmed.

    Parameters
    ----------
    phi_free : array_like, shape (F,)
        φ_free of frames 0..F−1.
    tolerance : float
        Relative drop below the maximum that counts as "no longer rising".
    window_frames : int
        Frames φ_free must stay below (1 − tolerance)·max to confirm (≥ 1).
    final : bool
        The run ended because the fronts met or no free body was left: the maximum so far is the jam.
    rule : {"sustained", "peak"}
        ``"sustained"``: the ``window_frames`` frames that end at the maximum all exceed
        (1 + tolerance)·φ_free[0] (the compaction lasted one confirmation window); ``"peak"``: only the
        maximum's height and position are checked.

    Returns
    -------
    (jam_frame or None, confirmed)
        ``jam_frame`` is the first frame of the maximum; None (and not confirmed) for an empty series or
        one whose maximum does not exceed (1 + tolerance)·φ_free[0] or comes before frame ``window_frames``
        or, with ``rule="sustained"``, was not preceded by a compaction over one window (never compacted:
        no jam).
    """
    phi = np.asarray(phi_free, dtype=float)
    if phi.size == 0:
        return None, False
    k = int(np.argmax(phi))
    w = max(1, int(window_frames))
    if rule not in JAM_RULES:
        raise ValueError(f"jam rule {rule!r} is not one of {JAM_RULES}")
    compacted = phi > (1.0 + tolerance) * phi[0]
    if not compacted[k] or k < w or (rule == "sustained" and not compacted[k - w + 1:k + 1].all()):
        return None, False
    if final:
        return k, True
    tail = phi[-w:]
    confirmed = phi.size - 1 - k >= w and bool(np.all(tail < (1.0 - tolerance) * phi[k]))
    return k, confirmed
