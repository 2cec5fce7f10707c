"""Small analysis helpers shared by the scenario, the studies and the tests."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["DecayFit", "fit_decay_rate"]


@dataclass(frozen=True)
class DecayFit:
    """Least-squares fit ``log y(t) ~ c - rate t`` on a window.

    Attributes
    ----------
    rate : float
        Fitted decay rate (positive for decay, negative for growth) [1/s].
    t_start, t_end : float
        The window actually used.
    efolds : float
        ``log(y(t_start)/y(t_end))``, how many e-folds the window spans.
    points : int
        Samples in the window.
    """

    rate: float
    t_start: float
    t_end: float
    efolds: float
    points: int


def fit_decay_rate(
    t: np.ndarray,
    y: np.ndarray,
    t_start: float,
    t_end: float | None = None,
    floor: float | None = None,
    min_points: int = 5,
) -> DecayFit:
    """Fit an exponential rate to a positive signal (energy, ``|x_i(t)|``).

    Parameters
    ----------
    t, y : array_like
        Times and values; ``|y|`` is used.
    t_start : float
        Start of the window (after the transient).
    t_end : float, optional
        End of the window; by default the end of the data.
    floor : float, optional
        Samples at or below ``floor`` are dropped, and the window ends at the
        first one (the numerical floor must not bias the fit).
    min_points : int
        Fewer samples in the window raise ``ValueError``.

    Returns
    -------
    DecayFit
    """
    t = np.asarray(t, dtype=float)
    y = np.abs(np.asarray(y, dtype=float))
    if t.shape != y.shape or t.ndim != 1:
        raise ValueError(f"t and y must be 1-D of equal length, got {t.shape} and {y.shape}")
    t_end = float(t[-1]) if t_end is None else float(t_end)
    sel = (t >= t_start) & (t <= t_end)
    if floor is not None:
        below = np.nonzero(sel & (y <= floor))[0]
        if below.size:
            sel &= np.arange(t.size) < below[0]
    sel &= y > 0
    if np.count_nonzero(sel) < min_points:
        raise ValueError(
            f"only {np.count_nonzero(sel)} samples in the fit window [{t_start}, {t_end}] "
            f"above the floor {floor}; need {min_points}"
        )
    ts, ls = t[sel], np.log(y[sel])
    slope, _ = np.polyfit(ts, ls, 1)
    return DecayFit(rate=float(-slope), t_start=float(ts[0]), t_end=float(ts[-1]),
                    efolds=float(ls[0] - ls[-1]), points=int(ts.size))
