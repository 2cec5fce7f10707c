"""Roll-off of the collocated law's measured outgoing wave above a corner frequency (experiment).

The collocated law (``docs/collocated.md``, section 4) cancels the reflection at x = 1
with the measured ``Y(1)``. Fed back one communication step late (Jacobi ordering, or any
delay), it makes a twist mode of the plate's last element grow at tens to hundreds per
second (``docs/collocated.md``, section 9). This realization, tried as a remedy there, uses
in the law, instead of the measured ``Y(1)``, the observer's estimate plus the low-passed
innovation::

    Y1_law = Yh(1) + F (Y1_meas - Yh(1)),       F = (wc / (s + wc))^order  (sampled exactly)

Where the observer follows the plate (``Y1_meas - Yh(1)`` small) this is the collocated law
itself, so the filter's lag does not enter the nominal design; above ``wc`` the law sees the
observer's estimate only. ``alpha(1)`` stays measured (a position, small at high frequency);
the observer keeps the plain samples. Measured in section 9.4: no corner and order meets
the bound there, so this is experiment code, not a controller option.
"""
from __future__ import annotations

import math

import numpy as np

from fmu_common.parameters import ParameterError

from fmu_controller.output_feedback import OutputFeedback

__all__ = ["rolloff_step", "check_corner"]


def check_corner(wc: float, order: int = 1) -> tuple[float, int]:
    """Validate the corner frequency ``wc`` [rad/s] (``inf``: no roll-off) and the order."""
    if isinstance(wc, bool) or not isinstance(wc, (int, float, np.floating, np.integer)) or not wc >= 0.0:
        raise ParameterError(f"corner frequency = {wc!r} must be a number >= 0 rad/s (inf: no roll-off)")
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not 1 <= order <= 4:
        raise ParameterError(f"roll-off order = {order!r} must be an integer in 1..4")
    return float(wc), int(order)


def rolloff_step(of: OutputFeedback, wc: float, order: int = 1) -> tuple[np.ndarray, np.ndarray, slice]:
    """The sampled controller with the roll-off: ``xc+ = Ac xc + Bc y+``, ``U = xc[iu]``.

    ``xc = [s_observer; y_prev; U; f_1 .. f_order]`` (``f_i``: three filter states each).
    The observer must be discretized (``of.step_matrix`` built).

    Parameters
    ----------
    of : OutputFeedback
        A collocated output feedback (its ``x1_extrapolation`` applies to the measured
        values before the filter).
    wc : float
        Corner frequency [rad/s]; ``inf`` gives the collocated law, ``0`` the estimate alone.
    order : int
        Number of first-order sections.
    """
    wc, order = check_corner(wc, order)
    ob = of.observer
    if not ob.collocated or of.step_matrix is None:
        raise ParameterError("the roll-off needs a discretized collocated output feedback")
    if of.x1_extrapolation_order != 2:
        raise ParameterError("the roll-off is defined on the linear extrapolation (x1_extrapolation_order = 2), "
                             f"not on order {of.x1_extrapolation_order}")
    no, nm, N, nx = ob.n_state, ob.n_meas, ob.N, ob.nx
    S = of.step_matrix                                   # [s_o+; U+] = S [s_o; y_prev; y+; U]
    So = S[:no]
    Ey = ob.P_s[[3 * N + c * N + nx for c in range(3)]]  # Yh(1) from the state (its last Y nodes)
    nf = 3 * order if 0.0 < wc < math.inf else 0
    n = no + nm + 3 + nf
    io, iy, iu = slice(0, no), slice(no, no + nm), slice(no + nm, no + nm + 3)
    # rows acting on [xc; y+]: the observer step, the extrapolated measurement, Yh(1)+
    obs = np.zeros((no, n + nm))
    obs[:, io], obs[:, iy], obs[:, n:] = So[:, :no], So[:, no:no + nm], So[:, no + nm:no + 2 * nm]
    obs[:, iu] = So[:, no + 2 * nm:]
    c = of.x1_extrapolation
    ye = np.zeros((nm, n + nm))
    ye[:, n:] = np.eye(nm)
    ye[6:10, n + 6:n + 10] += c * np.eye(4)
    ye[6:10, no + 6:no + 10] -= c * np.eye(4)
    yh = Ey @ obs
    if wc == math.inf:
        y1 = ye[6:9]
    elif wc == 0.0:
        y1 = yh
    else:
        a = math.exp(-wc * of.observer.dt)
        sec, f_rows = ye[6:9] - yh, []
        for i in range(order):      # f_i+ = a f_i + (1 - a) f_{i-1}+, f_0 = innovation
            r = np.zeros((3, n + nm))
            fi = slice(no + nm + 3 + 3 * i, no + nm + 6 + 3 * i)
            r[:, fi] = a * np.eye(3)
            r += (1.0 - a) * sec
            f_rows.append((fi, r))
            sec = r
        y1 = yh + sec
    law_y = ye.copy()
    law_y[6:9] = y1
    Ucol = of.Gs @ obs + of.Gy @ law_y
    M = np.zeros((n, n + nm))
    M[io], M[iu] = obs, Ucol
    M[iy, n:] = np.eye(nm)
    if nf:
        for fi, r in f_rows:
            M[fi] = r
    return np.ascontiguousarray(M[:, :n]), np.ascontiguousarray(M[:, n:]), iu
