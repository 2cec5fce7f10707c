"""Which observer states of a mode can ever be non-zero: the states its inputs reach.

A mode's step (:mod:`fmu_controller.realization`) maps the observer state ``s``, the last
and the new sample ``y``, ``y+`` and the held loads ``U`` to the next ``s`` and ``U``. Some
entries of ``y`` are zero for every plate state: mode ``n = 0`` has no sine component, so
its w and alpha measurements (and its loads U1, U2, ``sin(0) = 0``) vanish at every station
(``docs/speed.md`` section 8). The observers start at zero (``PlateControllerCore.reset``),
so a state that no non-zero input reaches, through the step matrix's non-zero entries and
the couplings the core adds around the step, stays exactly zero for ever, and so do the
loads computed from such states only. :func:`live_states` finds the others; the
realization then steps those alone, which changes the outputs by rounding only (the same
sums without terms that are exactly zero).

The reach is structural (exact zeros of the matrices, not a threshold): mode 0's
propagator has exact zero blocks between its sine and cosine fields (the matrix exponential
of a matrix with those zero blocks keeps them; measured: 101 of 303 states live at 50 cells,
``tests/test_live_states.py`` holds the dense realization to it).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ModeCouplings", "live_states"]


@dataclass(frozen=True)
class ModeCouplings:
    """What the controller core adds around one mode's step matrix.

    Attributes
    ----------
    live_y : ndarray of bool, (m,)
        The measurement entries that the stations can make non-zero by themselves (a
        non-zero row of the core's measurement map).
    y_from_U : ndarray of bool, (m, 3)
        Entry ``(j, r)``: the held load ``U_r`` is added to ``y_j`` (the collocated
        ``Y(1)``, formed with the loads that shaped the sample).
    U_from_y : ndarray of bool, (3, m)
        Entry ``(r, j)``: the core adds a term in an older sample's ``y_j`` to ``U_r``
        (the order-3 extrapolation); all False when it adds none.
    """

    live_y: np.ndarray
    y_from_U: np.ndarray
    U_from_y: np.ndarray

    def __post_init__(self) -> None:
        m = np.shape(self.live_y)[0] if np.ndim(self.live_y) == 1 else -1
        for name, shape in (("live_y", (m,)), ("y_from_U", (m, 3)), ("U_from_y", (3, m))):
            value = np.asarray(getattr(self, name))
            if value.dtype != bool or value.shape != shape:
                raise ValueError(f"ModeCouplings.{name} must be a Boolean array of shape {shape}, "
                                 f"got {value.dtype} {value.shape}")


def live_states(step: dict, couplings: ModeCouplings, control: bool) -> np.ndarray:
    """Mask ``(n,)`` of the observer states that the live inputs reach.

    Parameters
    ----------
    step : dict
        The blocks of the mode's step matrix: ``Phi``, ``B0``, ``B1``, ``BU`` (observer),
        ``Gs``, ``Dp``, ``Dn`` (law), as :func:`fmu_controller.realization._split` gives them.
    couplings : ModeCouplings
    control : bool
        False: no law is evaluated, the loads are inputs (every one may be non-zero).
    """
    Phi, By, BU = step["Phi"] != 0, (step["B0"] != 0) | (step["B1"] != 0), step["BU"] != 0
    Us, Uy = step["Gs"] != 0, (step["Dp"] != 0) | (step["Dn"] != 0) | couplings.U_from_y
    y = couplings.live_y.copy()
    U = np.ones(3, bool) if not control else np.zeros(3, bool)
    s = np.zeros(Phi.shape[0], bool)
    while True:
        s_new = s | By[:, y].any(axis=1) | BU[:, U].any(axis=1) | Phi[:, s].any(axis=1)
        U_new = U | (Us[:, s_new].any(axis=1) | Uy[:, y].any(axis=1) if control else U)
        y_new = y | couplings.y_from_U[:, U_new].any(axis=1)
        if (s_new == s).all() and (U_new == U).all() and (y_new == y).all():
            return s
        s, U, y = s_new, U_new, y_new
