"""Fitting exponential decay rates to simulated signals (energies, modal amplitudes)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["DecayFit", "fit_decay_rate"]


@dataclass(frozen=True)
class DecayFit:
    """Least-squares fit ``log|y(t)| ~ c - rate t`` on ``[t_start, t_end]``.

    Attributes
    ----------
    rate : float
        Fitted decay rate (positive for decay, negative for growth) [1/s].
    t_start, t_end : float
        The window actually used.
    efolds : float
        ``log(|y(t_start)| / |y(t_end)|)``, how many e-folds the window spans.
    points : int
        Samples in the window.
    local_spread : float
        Largest relative deviation of the local rate ``-d log|y|/dt`` from
        ``rate`` inside the window: a window that reaches the numerical floor,
        or a signal that is not (yet) a single exponential, shows up there.
    """

    rate: float
    t_start: float
    t_end: float
    efolds: float
    points: int
    local_spread: float


def fit_decay_rate(
    t: np.ndarray,
    y: np.ndarray,
    t_start: float,
    t_end: float | None = None,
    floor: float | None = None,
    efolds: float | None = None,
    min_points: int = 4,
) -> DecayFit:
    """Fit an exponential rate to ``|y|`` on a window that starts at ``t_start``.

    Parameters
    ----------
    t, y : array_like
        Times and values (1-D, same length).
    t_start : float
        Start of the window (after the transient).
    t_end : float, optional
        Latest end of the window (default: the end of the data).
    floor : float, optional
        The window ends before the first sample at or below ``floor`` (the
        numerical floor must not bias the fit).
    efolds : float, optional
        The window ends where ``|y|`` has fallen ``efolds`` e-folds below its
        value at ``t_start`` (chosen from the data; no designed rate is used).
    min_points : int
        Fewer samples in the window raise ``ValueError``.
    """
    t = np.asarray(t, dtype=float)
    y = np.abs(np.asarray(y, dtype=float))
    if t.shape != y.shape or t.ndim != 1:
        raise ValueError(f"t and y must be 1-D of equal length, got {t.shape} and {y.shape}")
    t_end = float(t[-1]) if t_end is None else float(t_end)
    sel = (t >= t_start) & (t <= t_end) & (y > 0)
    idx = np.nonzero(sel)[0]
    if floor is not None and idx.size:
        below = idx[y[idx] <= floor]
        idx = idx[idx < below[0]] if below.size else idx
    if efolds is not None and idx.size:
        below = idx[np.log(y[idx]) <= np.log(y[idx[0]]) - efolds]
        idx = idx[idx <= below[0]] if below.size else idx
    if idx.size < min_points:
        raise ValueError(f"only {idx.size} samples in the fit window from t = {t_start} (need {min_points})")
    ts, ls = t[idx], np.log(y[idx])
    slope = np.polyfit(ts, ls, 1)[0]
    local = -np.gradient(ls, ts)
    spread = float(np.max(np.abs(local[1:-1] / -slope - 1.0))) if ts.size > 2 and slope else float("nan")
    return DecayFit(rate=float(-slope), t_start=float(ts[0]), t_end=float(ts[-1]),
                    efolds=float(ls[0] - ls[-1]), points=int(ts.size), local_spread=spread)
