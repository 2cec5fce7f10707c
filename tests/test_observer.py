"""Boundary observer and output feedback of one mode, on the modal plant simulator.

The plant is :class:`verification.modal_sim.RiemannPlant` (physical inputs)
on the observer's grid and with the same differences, so the observer error
obeys the discretized error system and the tests measure the design, not the
difference of two discretizations (that one is reported by
``benchmarks/observer.py``, cases with ``plant_nx != nx``).
"""
import math

import numpy as np
import pytest

from fmu_controller.kernels import StateFeedbackDesign, feedback_gains
from verification.modal_sim import RiemannPlant, paper_initial_state
from fmu_controller.observer import MeasurementError, ModalObserver
from verification.estimation import run_on_plant
from fmu_controller.observer_kernels import ObserverDesign
from fmu_controller.output_feedback import OutputFeedback
from fmu_controller.riemann import RiemannModel
from fmu_controller.state_feedback import StateFeedbackLaw
from fmu_common import PlateParameters
from fmu_common.contract import EDGE_MEASUREMENTS
from fmu_common.parameters import ParameterError
from verification.closed_loop import closed_loop_X

P = PlateParameters()
SE = math.sqrt(P.eps)
NX = 50


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("observer-kernels")


def _observer(n, cache, **design):
    return ModalObserver(P, n, ObserverDesign(**design), nx=NX, cache_dir=cache)


def _plant(n, params=P, nx=NX):
    return RiemannPlant(RiemannModel(params, n), nx=nx, input="physical")


# --------------------------------------------------------------------------- estimation
@pytest.mark.parametrize("n", [0, 1, 2, 3])
def test_finite_time_estimation(n, cache):
    """Open loop, the paper's initial values, observer from zero, l = (5, 5, 5)."""
    obs, plant = _observer(n, cache), _plant(n)
    run = run_on_plant(obs, plant, paper_initial_state(plant.model, NX), 4.0 * SE, 0.002, store_every=5)
    assert run.error_at(1.0 * SE) > 0.1                       # not trivially small before
    assert run.max_error_after(2.5 * SE) <= 1e-3               # measured 2e-4 .. 5e-4
    assert run.t_settle(1e-3) <= 2.5 * SE
    rates = run.fitted_X_rates(floor=1e-4)
    np.testing.assert_allclose(rates, ObserverDesign().rates(P), rtol=0.05)   # measured < 0.5 %


@pytest.mark.parametrize("design, floor", [
    (dict(x1_condition="no_alpha"), 1e-3),      # kernels ignore alpha~(1): ~5e-3 at 2.5 sqrt(eps)
    (dict(x1_condition="paper"), 0.1),          # the paper's h1, h2: no convergence
    (dict(include_F13_F23=False), 0.1),         # eq_hat without F13 X, F23 X: no convergence
])
def test_paper_variants_do_not_converge(design, floor, cache):
    obs, plant = _observer(1, cache, **design), _plant(1)
    run = run_on_plant(obs, plant, paper_initial_state(plant.model, NX), 2.5 * SE, 0.004, store_every=5)
    assert run.error_at(2.5 * SE) > floor


def test_reconstruction_of_physical_fields(cache):
    """eq:w1: w, alpha, beta and their derivatives from the estimates match the plant's."""
    n = 2
    obs, plant = _observer(n, cache), _plant(n)
    s = paper_initial_state(plant.model, NX)
    obs.discretize(0.002)
    Z0, X = plant.measurement(s)
    obs.initialize(Z0, X)
    for _ in range(int(round(3.0 * SE / 0.002))):
        s = plant.step(s, np.zeros(3), 0.002)
        Z0, X = plant.measurement(s)
        obs.step(Z0, X, np.zeros(3))
    w = plant.weights
    Zp, Yp, Xp = plant.unpack(s)
    for fp, fh in ((plant.to_fields(s), obs.fields()),
                   (plant.model.to_physical(plant.x, Zp, Yp, Xp), obs.fields(primitive="trapezoid"))):
        for name in EDGE_MEASUREMENTS:
            a, b = getattr(fp, name), getattr(fh, name)
            scale = math.sqrt((a**2) @ w)
            assert math.sqrt(((a - b)**2) @ w) <= 1e-3 * scale, name      # measured <= 4e-4
    np.testing.assert_allclose(obs.alpha1(), plant.alpha1(s), rtol=1e-4)
    assert obs.fields(use_measured_X=True).alpha[-1] == pytest.approx(obs.alpha1(), rel=1e-12)


def test_error_system_is_stable(cache):
    obs = _observer(3, cache)
    ev = obs.spectrum()
    assert ev.real.max() < 0.0
    for r in ObserverDesign().rates(P):                 # Xh' = ... - Lx Xh: exactly -L_i lambda_i
        assert np.min(np.abs(ev + r)) < 1e-9


def test_first_order_hold_is_exact(cache):
    """With measurements linear in time the FOH step equals ten substeps of the same hold."""
    obs = _observer(1, cache)
    rng = np.random.default_rng(0)
    s0 = rng.normal(size=obs.n_state) * 1e-2
    y0, y1, U = rng.normal(size=6), rng.normal(size=6), rng.normal(size=3)
    obs.discretize(0.01)
    obs.reset(s0)
    obs.initialize(y0[:3], y0[3:])
    big = obs.step(y1[:3], y1[3:], U).copy()
    obs.discretize(0.001)
    obs.reset(s0)
    obs.initialize(y0[:3], y0[3:])
    for k in range(1, 11):
        y = y0 + (y1 - y0) * k / 10
        small = obs.step(y[:3], y[3:], U)
    np.testing.assert_allclose(small, big, rtol=1e-10, atol=1e-12)


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("which", ["Z0", "X", "U"])
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_refuses_non_finite_measurements(which, bad, cache):
    obs = _observer(1, cache)
    obs.discretize(0.001)
    obs.initialize(np.ones(3), np.ones(3))
    obs.step(np.ones(3), np.ones(3), np.zeros(3))
    before = obs.state.copy()
    args = {"Z0": np.ones(3), "X": np.ones(3), "U": np.zeros(3)}
    args[which] = np.array([0.0, bad, 0.0])
    with pytest.raises(MeasurementError, match="NaN or Inf"):
        obs.step(args["Z0"], args["X"], args["U"])
    np.testing.assert_array_equal(obs.state, before)
    with pytest.raises(MeasurementError, match="3 entries"):
        obs.step(np.ones(4), np.ones(3), np.zeros(3))
    obs.step(np.ones(3), np.ones(3), np.zeros(3))           # still usable
    assert np.all(np.isfinite(obs.state))


def test_refuses_bad_setup(cache):
    with pytest.raises(ParameterError, match="L1"):
        ModalObserver(P, 1, ObserverDesign(l=(0.0, 1.0, 1.0)))
    with pytest.raises(ParameterError, match="nx"):
        ModalObserver(P, 1, nx=4, cache_dir=cache)
    obs = _observer(1, cache)
    with pytest.raises(ParameterError, match="dt"):
        obs.discretize(0.0)
    with pytest.raises(ParameterError, match="dt"):
        obs.discretize(float("nan"))
    with pytest.raises(RuntimeError, match="discretize"):
        obs.step(np.ones(3), np.ones(3), np.zeros(3))
    with pytest.raises(ParameterError, match="kernels were computed"):
        ModalObserver(P, 2, nx=NX, kernels=obs.kernels)


# --------------------------------------------------------------------------- output feedback
@pytest.fixture(scope="module")
def gains_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("feedback-gains")


def _output_feedback(n, delta, l, cache, gains_cache, design_params=P):
    obs = ModalObserver(design_params, n, ObserverDesign(l=(l, l, l)), nx=NX, cache_dir=cache)
    g = feedback_gains(design_params, n, StateFeedbackDesign(delta), dx=0.01, cache_dir=gains_cache)
    return OutputFeedback.from_law(obs, StateFeedbackLaw(g, obs.x))


@pytest.mark.parametrize("n", [0, 1, 2, 3])
def test_output_feedback_decay(n, cache, gains_cache):
    """delta = (2, 2, 2), l = (20, 20, 20): after 3.5 sqrt(eps) every x_i decays at 2 within 10 %."""
    of = _output_feedback(n, (2.0, 2.0, 2.0), 20.0, cache, gains_cache)
    t, X = closed_loop_X(of, _plant(n), 14.0)
    sel = t >= 3.5 * SE
    rates = [-np.polyfit(t[sel], np.log(np.abs(X[sel, i])), 1)[0] for i in range(3)]
    np.testing.assert_allclose(rates, 2.0, rtol=0.10)      # measured within 0.2 %


def test_sampled_loop_matches_continuous(cache, gains_cache):
    """OutputFeedback.step with a held input tracks the continuous-time closed loop."""
    n, dt = 1, 0.002
    of = _output_feedback(n, (2.0, 2.0, 2.0), 20.0, cache, gains_cache)
    plant = _plant(n)
    t_ref, X_ref = closed_loop_X(of, plant, 6.0, dt=0.2)
    of.observer.discretize(dt)
    of.observer.reset()
    s = paper_initial_state(plant.model, NX)
    U = of.initialize(*plant.measurement(s))
    Xs = [s[plant.sl_X]]
    for k in range(int(round(6.0 / dt))):
        s = plant.step(s, U, dt)
        U = of.step(*plant.measurement(s))
        assert np.all(np.isfinite(U))
        if (k + 1) % 100 == 0:
            Xs.append(s[plant.sl_X])
    Xs = np.array(Xs)
    scale = np.abs(X_ref).max(axis=0)
    np.testing.assert_allclose(Xs / scale, X_ref / scale, atol=2e-2)   # an O(dt) hold effect


def test_control_is_physical_input_of_estimates(cache, gains_cache):
    """U = physical_input(U_in, Yh(1), alpha_h(1)) with U_in the law on the estimates, and Zh(1) = U_in."""
    n = 3
    of = _output_feedback(n, (2.0, 2.0, 2.0), 20.0, cache, gains_cache)
    obs = of.observer
    rng = np.random.default_rng(3)
    obs.reset(rng.normal(size=obs.n_state))
    Z0, X = rng.normal(size=3), rng.normal(size=3)
    U = of.control(Z0, X)
    u = np.concatenate([Z0, X, U])
    Zh, Yh, _ = obs.estimate(u=u)
    law_in = (np.einsum("icj,cj->i", of.Kz, Zh) + np.einsum("icj,cj->i", of.Ky, Yh) + of.Kx @ X)
    np.testing.assert_allclose(Zh[:, -1], law_in, rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(obs.model.physical_input(law_in, Yh[:, -1], obs.alpha1(u=u)), U,
                               rtol=1e-11, atol=1e-12)


def test_output_feedback_refuses_nan(cache, gains_cache):
    of = _output_feedback(1, (2.0, 2.0, 2.0), 20.0, cache, gains_cache)
    of.observer.discretize(0.001)
    of.initialize(np.ones(3), np.ones(3))
    of.step(np.ones(3), np.ones(3))
    held, state = of.applied, of.observer.state.copy()
    assert np.all(held != 0.0)
    for bad in (np.array([np.nan, 0.0, 0.0]), np.array([0.0, np.inf, 0.0]), np.ones(2)):
        with pytest.raises(MeasurementError):
            of.step(bad, np.zeros(3))
        with pytest.raises(MeasurementError):
            of.step(np.zeros(3), bad)
    np.testing.assert_array_equal(of.applied, held)
    np.testing.assert_array_equal(of.observer.state, state)
    with pytest.raises(ParameterError, match="shape"):
        OutputFeedback(of.observer, of.Kz[:, :, :-1], of.Ky, of.Kx)


# --------------------------------------------------------------------------- the collocated design
COLLOCATED = dict(x1_condition="collocated")


@pytest.mark.parametrize("n", [0, 1, 3])
def test_collocated_finite_time_estimation(n, cache):
    """With Y(1), alpha(1) measured the error has no reflection at x = 1: Z~(1) = 0 (docs/collocated.md)."""
    obs, plant = _observer(n, cache, **COLLOCATED), _plant(n)
    run = run_on_plant(obs, plant, paper_initial_state(plant.model, NX), 4.0 * SE, 0.002, store_every=5)
    assert run.error_at(0.5 * SE) > 0.1
    assert run.max_error_after(2.5 * SE) <= 1e-3               # measured 5e-5 .. 5e-4
    assert run.t_settle(1e-3) <= 2.0 * SE                      # measured 1.60 .. 1.64 sqrt(eps)
    np.testing.assert_allclose(run.fitted_X_rates(floor=1e-4), ObserverDesign().rates(P), rtol=0.05)


def test_collocated_condition_at_x1_is_the_measured_wave(cache):
    """Zh(1) = riemann_input(U, Y(1), alpha(1)) with the measured values, whatever the state."""
    obs = _observer(2, cache, **COLLOCATED)
    rng = np.random.default_rng(11)
    y = obs.measurement(*rng.normal(size=(3, 3)), rng.normal())
    U = rng.normal(size=3)
    Zh, _, _ = obs.estimate(state=rng.normal(size=obs.n_state), u=np.concatenate([y, U]))
    np.testing.assert_allclose(Zh[:, -1], obs.model.riemann_input(*U, y[6:9], y[9]), rtol=1e-13, atol=1e-14)
    assert obs.alpha1(u=np.concatenate([y, U])) == y[9]


def test_collocated_observer_needs_the_x1_measurements(cache):
    obs = _observer(1, cache, **COLLOCATED)
    with pytest.raises(MeasurementError, match="needs the measured Y"):
        obs.initialize(np.ones(3), np.ones(3))
    with pytest.raises(MeasurementError, match=r"alpha\(1\).*NaN or Inf"):
        obs.measurement(np.ones(3), np.ones(3), np.ones(3), np.nan)
    with pytest.raises(MeasurementError, match="takes no measurement at x = 1"):
        _observer(1, cache).measurement(np.ones(3), np.ones(3), np.ones(3), 0.0)


@pytest.mark.slow
@pytest.mark.parametrize("n", [1, 3])
@pytest.mark.parametrize("delta", [0.5, 1.0])
def test_collocated_assigns_the_rate_on_finer_plants(n, delta, cache):
    """Continuous closed loop, plants 2x and 4x finer than the 50-cell observer: abscissa <= -0.95 delta.

    The paper's design is unstable on the 4x plant (+0.013, docs/observer.md section 7).
    """
    from verification.spectra import SpectrumCase, closed_loop_abscissa

    for plant_nx in (2 * NX, 4 * NX):
        absc, _ = closed_loop_abscissa(SpectrumCase("collocated", n, delta, NX, plant_nx), P, cache)
        assert absc <= -0.95 * delta          # measured -delta to 4 digits


def test_collocated_control_uses_measured_pointwise_terms(cache, gains_cache):
    """U = physical_input(U_in, Y(1), alpha(1)) with the measured Y(1), alpha(1); integrals on the estimates."""
    obs = ModalObserver(P, 3, ObserverDesign(l=(20.0,) * 3, **COLLOCATED), nx=NX, cache_dir=cache)
    g = feedback_gains(P, 3, StateFeedbackDesign((2.0,) * 3), dx=0.01, cache_dir=gains_cache)
    of = OutputFeedback.from_law(obs, StateFeedbackLaw(g, obs.x))
    rng = np.random.default_rng(12)
    obs.reset(rng.normal(size=obs.n_state))
    Z0, X, Y1, a1 = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3), rng.normal()
    U = of.control(Z0, X, None, Y1, a1)
    Zh, Yh, _ = obs.estimate(u=np.concatenate([obs.measurement(Z0, X, Y1, a1), U]))
    law_in = np.einsum("icj,cj->i", of.Kz, Zh) + np.einsum("icj,cj->i", of.Ky, Yh) + of.Kx @ X
    np.testing.assert_allclose(Zh[:, -1], law_in, rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(obs.model.physical_input(law_in, Y1, a1), U, rtol=1e-11, atol=1e-12)


@pytest.mark.slow
def test_sampled_loop_needs_the_midpoint_of_the_hold(cache, gains_cache):
    """At 1 ms the held load leaves a reflection ~ |R1| omega dt/2 at x = 1 (docs/collocated.md, section 5).

    Matched grids, delta = 2: holding the sampled Y(1), alpha(1) caps the sampled loop at
    -1.305 /s (a 24 rad/s wave); extrapolating them to the middle of the hold restores -2.
    """
    from verification.spectra import SpectrumCase, output_feedback, sampled_closed_loop

    case = SpectrumCase("collocated", 1, 2.0, NX, NX)
    rates = {}
    for c in (0.0, 0.5):
        of = output_feedback(P, case, cache)
        of = OutputFeedback.from_law(of.observer, of, x1_extrapolation=c)
        mu = np.linalg.eigvals(sampled_closed_loop(of, _plant(1), 1e-3))
        rates[c] = float(np.log(np.abs(mu).max()) / 1e-3)
    assert rates[0.0] > -1.4                  # measured -1.305
    assert rates[0.5] < -1.9                  # measured -1.978


def test_extrapolation_is_for_the_collocated_design_only(cache, gains_cache):
    of = _output_feedback(1, (1.0, 1.0, 1.0), 20.0, cache, gains_cache)
    with pytest.raises(ParameterError, match="collocated design only"):
        OutputFeedback.from_law(of.observer, of, x1_extrapolation=0.5)
    with pytest.raises(ParameterError, match=r"in \[0, 1\]"):
        OutputFeedback.from_law(of.observer, of, x1_extrapolation=-0.1)
