"""What the collocated law holds for the measured edge terms over a communication step.

The collocated law cancels the plate's reflection at x = 1 with the measured ``Y(1)`` and
``alpha(1)`` (``docs/collocated.md``). A load computed at a sample is held for the whole
step while ``Y(1, t)`` keeps changing, so the value the law uses for these terms is the
average over the hold of an extrapolation of the last samples:

    v_held = sum_j w_j y_{k-j},   w_j = mean over s in [c - 1/2, c + 1/2] of l_j(s)

with ``l_j`` the Lagrange basis of the polynomial through the last ``order`` samples (at
``s = 0, -1, -2`` sample times) and ``c`` the window's centre in samples after the last one.
For a wave ``e^{i omega t}`` the held load's component at ``omega`` then cancels the
reflection up to ``O((omega dt)^order)`` (``docs/collocated.md``, section 5, and
``docs/robustness_remedies.md``, section 7, measure it):

* ``order = 1``: the sample held, ``w = (1,)``;
* ``order = 2``: ``w = (1 + c, -c)``, the linear extrapolation by ``c`` samples (for
  ``c = 1/2`` the second-order Adams-Bashforth weights);
* ``order = 3``: the quadratic one; for ``c = 1/2`` the third-order Adams-Bashforth weights
  ``(23, -16, 5) / 12``.
"""
from __future__ import annotations

import math
import numbers

from fmu_common.parameters import ParameterError

__all__ = ["EXTRAPOLATION_ORDERS", "check_order", "hold_weights"]

#: The orders of the polynomial through the last samples that the law may use.
EXTRAPOLATION_ORDERS = (1, 2, 3)


def check_order(order) -> int:
    """``order`` as an int of :data:`EXTRAPOLATION_ORDERS`, or a :class:`ParameterError`."""
    if isinstance(order, bool) or not isinstance(order, numbers.Integral) or order not in EXTRAPOLATION_ORDERS:
        raise ParameterError(f"x1_extrapolation_order = {order!r} must be one of {EXTRAPOLATION_ORDERS} "
                             "(samples in the polynomial the law extrapolates Y(1), alpha(1) with)")
    return int(order)


def hold_weights(order: int, c: float) -> tuple[float, ...]:
    """Weights on ``y_k, y_{k-1}, ...`` of the held edge terms (module docstring).

    Parameters
    ----------
    order : int
        Samples in the polynomial, 1 to 3.
    c : float
        Centre of the averaging window, in samples after the last one, in [0, 1].

    Returns
    -------
    tuple of float
        ``order`` weights, summing to 1.
    """
    order = check_order(order)
    c = float(c)
    if not (math.isfinite(c) and 0.0 <= c <= 1.0):
        raise ParameterError(f"x1_extrapolation = {c!r} must be in [0, 1]")
    if order == 1:
        return (1.0,)
    if order == 2:
        return (1.0 + c, -c)
    # means over the window of s and s^2
    m1, m2 = c, c * c + 1.0 / 12.0
    return ((m2 + 3.0 * m1 + 2.0) / 2.0, -(m2 + 2.0 * m1), (m2 + m1) / 2.0)
