"""The Riemann-form modal simulator: operators, layout, boundary conditions, feedback, stepping.

The semi-discrete right-hand side is checked against the exact time derivative of the
Riemann variables of a manufactured state (the physical PDE differentiated exactly, as
in ``tests/test_riemann.py``); orders are fitted as log-log slopes.
"""
import numpy as np
import pytest
import scipy.linalg as sla
from numpy.polynomial import Polynomial as P

from verification.modal_sim import (
    RiemannPlant, cumulative_weights, paper_initial_riemann, paper_initial_state, upwind_derivative,
)
from fmu_controller.riemann import ModalFields, RiemannModel
from fmu_common import PlateParameters

PARAMS = PlateParameters()


def slope(h, err):
    return np.polyfit(np.log(h), np.log(err), 1)[0]


# ----------------------------------------------------------------------------- operators
@pytest.mark.parametrize("upwind", ["left", "right"])
def test_upwind_derivative_order_and_stability(upwind):
    nxs = np.array([20, 40, 80, 160])
    errs = []
    for nx in nxs:
        x = np.linspace(0, 1, nx + 1)
        D = upwind_derivative(nx, 5, upwind)
        errs.append(np.abs(D @ np.sin(3 * x + 0.3) - 3 * np.cos(3 * x + 0.3)).max())
    # max-norm truncation error is set by the 4th-order closures (interior is 5th order)
    assert slope(1.0 / nxs, errs) > 3.8
    # transport with the inflow node removed must be strictly damped (no growing mode)
    for nx in (20, 80, 160):
        D = upwind_derivative(nx, 5, upwind)
        op = -D[1:, 1:] if upwind == "left" else D[:-1, :-1]
        assert np.linalg.eigvals(op).real.max() < -1.0


def test_cumulative_weights_order():
    nxs = np.array([10, 20, 40, 80])
    errs = []
    for nx in nxs:
        x = np.linspace(0, 1, nx + 1)
        errs.append(np.abs(cumulative_weights(nx, 6) @ np.exp(2 * x) - (np.exp(2 * x) - 1) / 2).max())
    assert slope(1.0 / nxs, errs) > 5.7


# ----------------------------------------------------------------------------- manufactured state
def _manufactured(k):
    alpha = P([0.3, 0.0, -0.4, 0.5, 0.2])          # alpha_x(0) = 0
    w = P([0.1, alpha(0), 0.7, -0.2, 0.1])          # w_x(0) = alpha(0)
    beta = P([-0.2, -k * alpha(0), 0.3, 0.6])       # beta_x(0) = -k alpha(0)
    wt, at, bt = P([0.2, -0.5, 0.3, 0.1]), P([-0.1, 0.4, 0.2]), P([0.3, 0.1, -0.6, 0.2])
    return w, alpha, beta, wt, at, bt


def _fields_and_rates(m: RiemannModel, x):
    """Fields of the manufactured state on ``x`` and exact time derivatives of Z, Y, X."""
    pr, k, b = m.params, m.k, m.b
    w, alpha, beta, wt, at, bt = _manufactured(k)
    d = lambda f: f.deriv()  # noqa: E731
    f = ModalFields(x=x, w=w(x), w_t=wt(x), w_x=d(w)(x), alpha=alpha(x), alpha_t=at(x),
                    alpha_x=d(alpha)(x), beta=beta(x), beta_t=bt(x), beta_x=d(beta)(x))
    wtt = (d(d(w))(x) - d(alpha)(x) - k**2 * w(x) + k * beta(x) + pr.theta * wt(x) + pr.xi * d(w)(x)) / pr.eps
    att = (d(d(alpha))(x) + b * (d(w)(x) - alpha(x)) - k**2 * alpha(x) - k * d(beta)(x)) / pr.mu1
    btt = (d(d(beta))(x) - k**2 * beta(x) + b * (k * w(x) - beta(x)) + k * d(alpha)(x)) / pr.mu2
    K1, K2 = m.k1(x), m.k2(x)
    Zt = np.stack([K1 * (d(wt)(x) + m.se * wtt), d(at)(x) + m.s1 * att, d(bt)(x) + m.s2 * btt])
    Yt = np.stack([K2 * (d(wt)(x) - m.se * wtt), d(at)(x) - m.s1 * att, d(bt)(x) - m.s2 * btt])
    Xt = np.array([wt(0.0), at(0.0), bt(0.0)])
    U = np.array([b * (d(w)(1.0) - alpha(1.0)), d(alpha)(1.0), d(beta)(1.0) + k * alpha(1.0)])
    return f, Zt, Yt, Xt, U


@pytest.mark.parametrize("kind", ["riemann", "physical"])
@pytest.mark.parametrize("n", [0, 1, 3])
def test_semidiscrete_rhs_converges_to_the_pde(kind, n):
    m = RiemannModel(PARAMS.replace(theta=0.4, xi=1.3), n)
    nxs = np.array([20, 40, 80])
    errs = []
    for nx in nxs:
        pl = RiemannPlant(m, nx, kind)
        f, Zt, Yt, Xt, U = _fields_and_rates(m, pl.x)
        s = pl.from_fields(f)
        Zm, Ym, Xm = m.to_riemann(f)
        u = Zm[:, -1] if kind == "riemann" else U
        # the boundary values the plant reconstructs are those of the manufactured state
        # (alpha(1) by quadrature: exact for these polynomials)
        Z, Y, X = pl.unpack(s, u)
        np.testing.assert_allclose(Y[:, 0], Ym[:, 0], rtol=0, atol=1e-13)
        np.testing.assert_allclose(Z[:, -1], Zm[:, -1], rtol=0, atol=1e-12)
        rate = pl.A @ s + pl.B @ u
        exact = pl.pack(Zt, Yt, Xt)
        errs.append(np.abs(rate - exact).max() / np.abs(exact).max())
    assert errs[-1] < 1e-7  # measured 5e-9 at 80 cells
    assert slope(1.0 / nxs, errs) > 3.7  # measured 4.0 (the closures' truncation error)


# ----------------------------------------------------------------------------- layout and maps
@pytest.mark.parametrize("kind", ["riemann", "physical"])
def test_layout_boundary_conditions_and_round_trips(kind):
    m = RiemannModel(PARAMS, 2)
    pl = RiemannPlant(m, 30, kind)
    rng = np.random.default_rng(1)
    s, u = rng.standard_normal(pl.n_state), rng.standard_normal(3)
    Z, Y, X = pl.unpack(s, u)
    assert Z.shape == Y.shape == (3, 31) and X.shape == (3,)
    np.testing.assert_array_equal(s[pl.sl_Z].reshape(3, 30), Z[:, :30])
    np.testing.assert_array_equal(s[pl.sl_Y].reshape(3, 30), Y[:, 1:])
    np.testing.assert_array_equal(s[pl.sl_X], X)
    np.testing.assert_allclose(Y[:, 0], m.C @ Z[:, 0] + m.D @ X, rtol=0, atol=1e-14)
    a1 = pl.alpha1(s, u)
    np.testing.assert_allclose(a1, X[1] + pl.weights @ (Z[1] + Y[1]) / 2, rtol=1e-13)
    expected_Z1 = u if kind == "riemann" else m.riemann_input(*u, Y[:, -1], a1)
    np.testing.assert_allclose(Z[:, -1], expected_Z1, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(pl.pack(Z, Y, X), s)
    Z0, Xm = pl.measurement(s)
    np.testing.assert_array_equal(Z0, Z[:, 0])
    np.testing.assert_array_equal(Xm, X)
    np.testing.assert_array_equal(pl.Y1(s), Y[:, -1])
    np.testing.assert_allclose(pl.from_fields(pl.to_fields(s, u)), s, rtol=1e-12, atol=1e-12)
    # batch axes
    S, Ub = rng.standard_normal((4, pl.n_state)), rng.standard_normal((4, 3))
    np.testing.assert_allclose(pl.energy(S, Ub)[2], pl.energy(S[2], Ub[2]), rtol=1e-14)
    np.testing.assert_allclose(pl.unpack(S, Ub)[0][3], pl.unpack(S[3], Ub[3])[0], rtol=1e-14)


def test_energy_is_the_modal_norm():
    m = RiemannModel(PARAMS, 1)
    pl = RiemannPlant(m, 100)
    f, *_ = _fields_and_rates(m, pl.x)
    s = pl.from_fields(f)
    u = m.to_riemann(f)[0][:, -1]  # Z(1) is the input, not part of the state
    gx, gw = np.polynomial.legendre.leggauss(30)
    fg, *_ = _fields_and_rates(m, (gx + 1) / 2)
    exact = fg.energy_density() @ gw / 2
    np.testing.assert_allclose(pl.energy(s, u), exact, rtol=1e-10)
    g = pl.to_fields(s, u)
    np.testing.assert_allclose(g.norm(), exact, rtol=3e-4)  # ModalFields.norm: trapezoid, O(h^2)
    # w, alpha, beta are rebuilt from X and the slopes with the cumulative rule
    for name, val in f.values().items():
        np.testing.assert_allclose(getattr(g, name), val, rtol=0, atol=1e-11, err_msg=name)


def test_feedback_solves_the_algebraic_loop():
    m = RiemannModel(PARAMS, 1)
    rng = np.random.default_rng(2)
    for kind in ("riemann", "physical"):
        pl = RiemannPlant(m, 24, kind)
        Kz = 0.3 * rng.standard_normal((3, 3, pl.N))
        Ky = 0.3 * rng.standard_normal((3, 3, pl.N))
        Kx = rng.standard_normal((3, 3))
        s = rng.standard_normal(pl.n_state)
        u = pl.feedback_gain(Kz, Ky, Kx) @ s
        Z, Y, X = pl.unpack(s, u)
        law = np.einsum("icj,cj->i", Kz, Z) + np.einsum("icj,cj->i", Ky, Y) + Kx @ X
        np.testing.assert_allclose(u, law, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(pl.close_loop(Kz, Ky, Kx.copy()),
                                   pl.close_loop(Kz.reshape(3, -1), Ky.reshape(3, -1), Kx),
                                   rtol=0, atol=0)


def test_riemann_input_with_physical_reflection_law_is_the_physical_plant():
    """Z(1) = riemann_input(0, 0, 0, Y(1), alpha(1)) as a feedback reproduces U = 0."""
    m = RiemannModel(PARAMS, 3)
    pr, pp = RiemannPlant(m, 30, "riemann"), RiemannPlant(m, 30, "physical")
    RY = np.column_stack([m.riemann_input(0.0, 0.0, 0.0, e, 0.0) for e in np.eye(3)])
    Ra = m.riemann_input(0.0, 0.0, 0.0, np.zeros(3), 1.0)
    N = pr.N
    Kz, Ky, Kx = np.zeros((3, 3, N)), np.zeros((3, 3, N)), np.zeros((3, 3))
    Kz[:, 1, :] = np.outer(Ra, pr.weights / 2)  # alpha(1) = X2 + int (r + s)/2
    Ky[:, 1, :] = np.outer(Ra, pr.weights / 2)
    Ky[:, :, -1] += RY
    Kx[:, 1] = Ra
    np.testing.assert_allclose(pr.close_loop(Kz, Ky, Kx), pp.A, rtol=1e-12, atol=1e-9)


# ----------------------------------------------------------------------------- time stepping
def test_exact_stepping_and_simulate():
    m = RiemannModel(PARAMS, 1)
    pl = RiemannPlant(m, 20, "physical")
    s0 = paper_initial_state(m, 20)
    u = np.array([1e-3, -2e-3, 5e-4])
    # semigroup property of the exact zero-order-hold step
    np.testing.assert_allclose(pl.step(pl.step(s0, u, 0.05), u, 0.05), pl.step(s0, u, 0.1),
                               rtol=1e-10, atol=1e-14)
    # against the variation-of-constants formula
    Ainv_term = np.linalg.solve(pl.A, (sla.expm(pl.A * 0.1) - np.eye(pl.n_state)) @ (pl.B @ u))
    np.testing.assert_allclose(pl.step(s0, u, 0.1), sla.expm(pl.A * 0.1) @ s0 + Ainv_term,
                               rtol=1e-8, atol=1e-12)
    r = pl.simulate(s0, 0.5, 0.05, u=lambda t, s: u, store_every=2)
    np.testing.assert_allclose(r.t, [0, 0.1, 0.2, 0.3, 0.4, 0.5], atol=1e-12)
    s = s0
    for _ in range(10):
        s = pl.step(s, u, 0.05)
    np.testing.assert_allclose(r.states[-1], s, rtol=1e-12, atol=1e-15)
    assert r.X.shape == (6, 3) and r.Z0.shape == (6, 3) and r.energy.shape == (6,)
    assert r.Z.shape == (6, 3, 21) and r.alpha1.shape == (6,)


class _Transport(RiemannModel):
    """Pure transport: every coupling removed (the backstepping target's structure)."""

    def _zero(self, x, y=None):
        return np.zeros(np.broadcast(np.asarray(x), np.asarray(0.0 if y is None else y)).shape + (3, 3))

    Gzz = Gzy = Gyz = Gyy = F13 = F23 = _zero
    F14 = F15 = F24 = F25 = _zero


def test_transport_is_finite_time_and_fronts_stay_sharp():
    """With Z(1) = 0, Z must vanish after 1/lambda1, as in the backstepping target."""
    m = _Transport(PARAMS, 1)
    lam1 = m.lam[0]
    res = {}
    for order in (1, 5):
        pl = RiemannPlant(m, 100, "riemann", order=order)
        r = pl.simulate(paper_initial_state(m, 100), 1.2 / lam1, 0.6 / lam1)
        Z = r.Z
        res[order] = np.abs(Z[-1]).max() / np.abs(Z[0]).max()
    assert res[5] < 1e-4
    assert res[1] > 10 * res[5]


# ----------------------------------------------------------------------------- paper state, bad input
def test_paper_initial_state():
    m = RiemannModel(PARAMS, 1)
    s = paper_initial_state(m, 50)
    pl = RiemannPlant(m, 50)
    Z, Y, X = pl.unpack(s)
    Zp, Yp, Xp = paper_initial_riemann(pl.x)
    np.testing.assert_array_equal(Z[:, :-1], Zp[:, :-1])
    np.testing.assert_array_equal(Y[:, 1:], Yp[:, 1:])
    np.testing.assert_array_equal(X, [0.01, 0.02, 0.01])


def test_bad_input_is_refused():
    m = RiemannModel(PARAMS, 1)
    with pytest.raises(ValueError, match="nx"):
        RiemannPlant(m, 5)
    with pytest.raises(ValueError, match="input"):
        RiemannPlant(m, 20, "force")
    with pytest.raises(ValueError, match="order"):
        RiemannPlant(m, 20, order=4)
    with pytest.raises(TypeError):
        RiemannPlant(PARAMS, 20)
    pl = RiemannPlant(m, 20)
    with pytest.raises(ValueError, match="n_state"):
        pl.measurement(np.zeros(10))
    with pytest.raises(ValueError, match="NaN"):
        pl.feedback_gain(np.full((3, 3, 21), np.nan), np.zeros((3, 3, 21)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="shape"):
        pl.feedback_gain(np.zeros((3, 21)), np.zeros((3, 3, 21)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="multiple"):
        pl.simulate(np.zeros(pl.n_state), 1.0, 0.3)
    with pytest.raises(ValueError, match="dt"):
        pl.step(np.zeros(pl.n_state), np.zeros(3), -0.1)
    with pytest.raises(ValueError, match="finite"):
        pl.simulate(np.zeros(pl.n_state), 0.2, 0.1, u=lambda t, s: np.array([np.nan, 0, 0]))
