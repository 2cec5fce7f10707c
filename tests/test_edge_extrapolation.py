"""The law's extrapolation of its measured edge terms over the hold (fmu_controller/edge_extrapolation.py)."""
from __future__ import annotations

import numpy as np
import pytest

from fmu_common.parameters import ParameterError, PlateParameters
from fmu_controller.edge_extrapolation import hold_weights
from verification.spectra import SpectrumCase, controller_step, output_feedback


@pytest.mark.parametrize("order", [1, 2, 3])
@pytest.mark.parametrize("c", [0.0, 0.25, 0.5, 1.0])
def test_weights_give_the_mean_of_every_polynomial_they_can_represent(order, c):
    # samples at s = 0, -1, -2 (in steps); the held value is the mean over [c - 1/2, c + 1/2]
    w = np.array(hold_weights(order, c))
    s = -np.arange(order, dtype=float)
    for p in range(order):
        mean = ((c + 0.5) ** (p + 1) - (c - 0.5) ** (p + 1)) / (p + 1)
        np.testing.assert_allclose(w @ s ** p, mean, rtol=0, atol=1e-14)   # rounding of a few terms


def test_order_two_is_the_linear_extrapolation_and_three_the_adams_bashforth_weights():
    assert hold_weights(2, 0.3) == (1.3, -0.3)
    np.testing.assert_allclose(hold_weights(3, 0.5), np.array([23.0, -16.0, 5.0]) / 12.0, rtol=0, atol=1e-15)


@pytest.mark.parametrize("order, c, match", [(4, 0.5, "x1_extrapolation_order"), (True, 0.5, "x1_extrapolation_order"),
                                             (2.0, 0.5, "x1_extrapolation_order"), (3, 1.5, "x1_extrapolation"),
                                             (3, float("nan"), "x1_extrapolation")])
def test_bad_orders_and_centres_are_refused(order, c, match):
    with pytest.raises(ParameterError, match=match):
        hold_weights(order, c)


def test_the_analysis_map_runs_what_the_feedback_runs():
    """controller_step (the map of every sampled-loop analysis) equals OutputFeedback.step at order 3."""
    of = output_feedback(PlateParameters(), SpectrumCase("collocated", 1, 2.0, 16, 16)).with_extrapolation(0.5, 3)
    of.observer.discretize(1e-3, of.observer.hold)
    of._build_step()
    Ac, Bc, iu = controller_step(of)
    rng = np.random.default_rng(5)
    ys = rng.standard_normal((8, of.observer.n_meas)) * 1e-2
    split = lambda y: np.split(y, [3, 6, 9])                                   # Z0, X, Y1, alpha1
    U = of.initialize(*split(ys[0]))
    xc = np.concatenate([np.zeros(of.observer.n_state), ys[0], U, ys[0][6:10]])
    for y in ys[1:]:
        U = of.step(*split(y))
        xc = Ac @ xc + Bc @ y
        # the same products in another order: rounding of the largest load
        np.testing.assert_allclose(xc[iu], U, rtol=0, atol=1e-12 * np.abs(U).max())
    assert np.abs(U).max() > 0
