"""The state-feedback law eq_Uin, verified by the decay rate it assigns (fast case; the full table
is ``benchmarks/state_feedback.py``).

Oracle (docs/oracles.md, section 1): once the target state sigma has vanished
(t >= sqrt(eps)), ``X' = -diag(delta) X``, so each ``x_i`` decays exactly like
``exp(-delta_i t)``; unequal deltas catch coupling errors.
"""
import math

import numpy as np
import pytest

from fmu_controller.kernels import StateFeedbackDesign, solve_kernels
from verification.modal_sim import RiemannPlant, paper_initial_state
from fmu_controller.riemann import RiemannModel
from verification.decay import fit_decay_rate
from fmu_controller.state_feedback import BacksteppingTransform, StateFeedbackLaw, functional_weights
from fmu_common import ParameterError, PlateParameters

PAPER = PlateParameters()


@pytest.fixture(scope="module")
def loop():
    """Mode 1, delta = (1, 2, 3), kernels at dx = 0.04, simulator with 60 cells."""
    n, d = 1, StateFeedbackDesign((1.0, 2.0, 3.0))
    sol = solve_kernels(PAPER, n, d, dx=0.04, residuals=False)
    model = RiemannModel(PAPER, n)
    plant = RiemannPlant(model, nx=60, input="riemann")
    law = StateFeedbackLaw(sol, plant.x)
    res = plant.simulate(paper_initial_state(model, 60), 5.0, 0.01, feedback=law.riemann_weights())
    return sol, model, plant, law, res


def test_decay_assignment(loop):
    sol, model, plant, law, res = loop
    t0 = 1.2 * math.sqrt(PAPER.eps)
    for i, delta in enumerate(sol.design.delta):
        fit = fit_decay_rate(res.t, res.X[:, i], t0, efolds=2.5)
        assert fit.efolds >= 2.0
        assert fit.local_spread < 0.05, fit
        assert fit.rate == pytest.approx(delta, rel=0.05), (i, fit)
    # the designed rates are closed-loop eigenvalues of the discretized loop
    ev = plant.spectrum(feedback=law.riemann_weights())
    for delta in sol.design.delta:
        assert np.min(np.abs(ev + delta)) < 0.02 * delta


def test_target_state_vanishes(loop):
    sol, model, plant, law, res = loop
    T = BacksteppingTransform(sol, plant.x)
    nrm = T.norm(T(res.Z, res.Y, res.X))
    late = res.t >= 1.2 * math.sqrt(PAPER.eps)
    ratio = nrm[late].max() / nrm[0]
    assert ratio <= 1e-3, ratio
    # and sigma(1) = 0 at every time: the law is eq_Uin
    assert np.abs(T(res.Z, res.Y, res.X)[:, -1]).max() <= 1e-12 * np.abs(res.Z).max()


def test_physical_inputs_close_the_same_loop(loop):
    sol, model, plant, law, res = loop
    pphys = RiemannPlant(model, nx=60, input="physical")
    s0 = paper_initial_state(model, 60)
    rp = pphys.simulate(s0, 3.0, 0.01, feedback=law.physical_weights())
    rr = plant.simulate(s0, 3.0, 0.01, feedback=law.riemann_weights())
    # the two loops differ only in the quadrature of alpha(1) (degree-5 interpolant here, 6-point rule in the plant)
    np.testing.assert_allclose(rp.states, rr.states, atol=1e-4 * np.abs(rr.states).max())
    k = 120
    Z, Y, X = rr.Z[k], rr.Y[k], rr.X[k]
    U = law.physical_input(Z, Y, X)
    Wz, Wy, Wx = law.physical_weights()
    np.testing.assert_allclose(np.einsum("icj,cj->i", Wz, Z) + np.einsum("icj,cj->i", Wy, Y) + Wx @ X, U,
                               rtol=1e-12, atol=1e-15)
    # and the physical inputs reproduce U_in through the plate's boundary conditions
    np.testing.assert_allclose(model.riemann_input(*U, Y[:, -1], law.alpha1(Z, Y, X)), law.riemann_input(Z, Y, X),
                               rtol=1e-12, atol=1e-15)


def test_quadrature_respects_the_jumps():
    """int_0^1 K(1,y) f(y) dy for a smooth f: the weights on a coarse state grid match a fine rule."""
    sol = solve_kernels(PAPER, 1, StateFeedbackDesign((1.0, 2.0, 3.0)), dx=0.05, residuals=False)
    g = sol.gains()
    f = lambda y: np.stack([np.cos(2 * y), 1 + y**2, np.exp(-y)])  # noqa: E731
    # reference: Gauss on pieces split at the jumps, K from the same (linear) interpolant
    cuts = np.unique(np.concatenate([g.y, [jp.slope for jp in g.jumps]]))
    gx, gw = np.polynomial.legendre.leggauss(6)
    ref = np.zeros(3)
    for a, b in zip(cuts[:-1], cuts[1:]):
        y = 0.5 * (a + b) + 0.5 * (b - a) * gx
        ref += np.einsum("q,qic,cq->i", 0.5 * (b - a) * gw, g.K_at(y), f(y))
    errs = []
    for nx in (40, 80):
        x = np.linspace(0.0, 1.0, nx + 1)
        law = StateFeedbackLaw(g, x)
        errs.append(np.abs(np.einsum("icj,cj->i", law.Kz, f(x)) - ref).max())
    assert errs[1] < 1e-7 * np.abs(ref).max()
    assert errs[0] / errs[1] > 10.0          # 4th order in the state grid (not 1st: jumps split)
    # a nodal rule that ignores the jumps is only first order
    x = np.linspace(0.0, 1.0, 81)
    w = np.full(x.size, x[1])
    w[[0, -1]] *= 0.5
    naive = np.einsum("j,jic,cj->i", w, g.K_at(x), f(x))
    assert np.abs(naive - ref).max() > 100 * errs[1]


def test_functional_weights_integrate_polynomials_exactly():
    x = np.linspace(0.0, 1.0, 11) ** 1.3        # a non-uniform state grid
    ky = np.linspace(0.0, 1.0, 7)
    Kc = np.zeros((7, 3, 3))
    Kc[:, 0, 0] = 2.0 - ky                     # linear: the interpolant is exact
    J = np.zeros((3, 3))
    J[0, 0] = 0.5
    W = functional_weights(ky, Kc, ((0.4, J),), x, upper=1.0)
    V = np.stack([x**3, x, x])                 # cubic: the state interpolant is exact
    exact = (2.0 / 4 - 1.0 / 5) + 0.5 * (1 - 0.4**4) / 4
    assert np.einsum("cj,cj->", W[0], V) == pytest.approx(exact, rel=1e-13)


def test_bad_state_grids_are_refused():
    sol = solve_kernels(PAPER, 1, StateFeedbackDesign(), dx=0.1, residuals=False)
    for x, rule in [(np.array([0.0, 0.5, 0.4, 1.0]), "strictly increasing"),
                    (np.linspace(0.0, 0.9, 10), "from 0 to 1"),
                    (np.zeros((2, 2)), "1-D grid")]:
        with pytest.raises(ParameterError, match=rule):
            StateFeedbackLaw(sol, x)
    with pytest.raises(ParameterError, match="must be FeedbackGains or KernelSolution"):
        StateFeedbackLaw("gains", np.linspace(0, 1, 5))


def test_fit_decay_rate_recovers_an_exponential():
    t = np.linspace(0.0, 5.0, 501)
    a = 3e-3 * np.exp(-2.0 * t) + 1e-12 * np.sin(40 * t)      # floor far below the window
    fit = fit_decay_rate(t, a, 1.0, efolds=2.5)
    assert fit.rate == pytest.approx(2.0, rel=1e-6)
    assert fit.t_end == pytest.approx(2.25, abs=0.011)
    # a window that runs into the floor is flagged by the local rate
    bad = fit_decay_rate(t, 3e-3 * np.exp(-2.0 * t) + 1e-7, 1.0, efolds=6.0)
    assert bad.local_spread > 0.05       # the tolerance test_decay_assignment uses
