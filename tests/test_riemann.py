"""The Riemann form of a mode is checked against the Timoshenko system it came from.

A manufactured state (polynomial profiles that meet the free-edge conditions)
is differentiated exactly; the Riemann right-hand side, evaluated with the
model's coefficients and Gauss quadrature for the Volterra terms, must equal
the time derivative of the Riemann variables that the physical PDE gives.
"""
import numpy as np
import pytest
from numpy.polynomial import Polynomial as P

from fmu_controller.riemann import ModalFields, RiemannModel
from fmu_common import PlateParameters

PARAMS = [
    PlateParameters(),
    PlateParameters(eps=2.5, mu1=1.1, mu2=0.3, a=0.7, theta=0.4, xi=1.3, L=4.0),
]


def _manufactured(model: RiemannModel):
    """Polynomial profiles with w_x(0) = alpha(0), alpha_x(0) = 0, beta_x(0) = -k alpha(0)."""
    k = model.k
    alpha = P([0.3, 0.0, -0.4, 0.5, 0.2])          # alpha_x(0) = 0
    w = P([0.1, alpha(0), 0.7, -0.2, 0.1])          # w_x(0) = alpha(0)
    beta = P([-0.2, -k * alpha(0), 0.3, 0.6])       # beta_x(0) = -k alpha(0)
    wt, at, bt = P([0.2, -0.5, 0.3, 0.1]), P([-0.1, 0.4, 0.2]), P([0.3, 0.1, -0.6, 0.2])
    return w, alpha, beta, wt, at, bt


def _fields(model, x, w, alpha, beta, wt, at, bt):
    return ModalFields(x=x, w=w(x), w_t=wt(x), w_x=w.deriv()(x), alpha=alpha(x), alpha_t=at(x),
                       alpha_x=alpha.deriv()(x), beta=beta(x), beta_t=bt(x), beta_x=beta.deriv()(x))


@pytest.mark.parametrize("params", PARAMS)
@pytest.mark.parametrize("n", [0, 1, 3])
def test_riemann_form_matches_timoshenko(params, n):
    m = RiemannModel(params, n)
    pr = params
    k, b = m.k, m.b
    w, alpha, beta, wt, at, bt = _manufactured(m)
    D = lambda f: f.deriv()  # noqa: E731
    # accelerations from eq_1dwave
    wtt = lambda x: (D(D(w))(x) - D(alpha)(x) - k**2 * w(x) + k * beta(x)  # noqa: E731
                     + pr.theta * wt(x) + pr.xi * D(w)(x)) / pr.eps
    att = lambda x: (D(D(alpha))(x) + b * (D(w)(x) - alpha(x)) - k**2 * alpha(x)  # noqa: E731
                     - k * D(beta)(x)) / pr.mu1
    btt = lambda x: (D(D(beta))(x) - k**2 * beta(x) + b * (k * w(x) - beta(x))  # noqa: E731
                     + k * D(alpha)(x)) / pr.mu2
    x = np.linspace(0.0, 1.0, 7)
    K1, K2 = m.k1(x), m.k2(x)
    se, s1, s2 = m.se, m.s1, m.s2
    # exact time derivatives of the Riemann variables
    Zt = np.stack([K1 * (D(wt)(x) + se * wtt(x)), D(at)(x) + s1 * att(x), D(bt)(x) + s2 * btt(x)])
    Yt = np.stack([K2 * (D(wt)(x) - se * wtt(x)), D(at)(x) - s1 * att(x), D(bt)(x) - s2 * btt(x)])
    # exact x derivatives
    Zx = np.stack([m.g1 * K1 * (D(w)(x) + se * wt(x)) + K1 * (D(D(w))(x) + se * D(wt)(x)),
                   D(D(alpha))(x) + s1 * D(at)(x), D(D(beta))(x) + s2 * D(bt)(x)])
    Yx = np.stack([m.g2 * K2 * (D(w)(x) - se * wt(x)) + K2 * (D(D(w))(x) - se * D(wt)(x)),
                   D(D(alpha))(x) - s1 * D(at)(x), D(D(beta))(x) - s2 * D(bt)(x)])
    Z, Y, X = m.to_riemann(_fields(m, x, w, alpha, beta, wt, at, bt))

    gx, gw = np.polynomial.legendre.leggauss(40)

    def volterra(F, Fz, xi):
        # int_0^xi F(xi, y) V(y) dy by Gauss-Legendre on [0, xi]
        y = 0.5 * xi * (gx + 1.0)
        Zy, Yy, _ = m.to_riemann(_fields(m, y, w, alpha, beta, wt, at, bt))
        return 0.5 * xi * (np.einsum("gij,jg,g->i", F(xi, y), Zy, gw)
                           + np.einsum("gij,jg,g->i", Fz(xi, y), Yy, gw))

    lam = m.lam[:, None]
    rhs_z = lam * Zx + np.einsum("xij,jx->ix", m.Gzz(x), Z) + np.einsum("xij,jx->ix", m.Gzy(x), Y) \
        + np.einsum("xij,j->ix", m.F13(x), X) + np.stack([volterra(m.F14, m.F15, xi) for xi in x], 1)
    rhs_y = -lam * Yx + np.einsum("xij,jx->ix", m.Gyz(x), Z) + np.einsum("xij,jx->ix", m.Gyy(x), Y) \
        + np.einsum("xij,j->ix", m.F23(x), X) + np.stack([volterra(m.F24, m.F25, xi) for xi in x], 1)
    np.testing.assert_allclose(rhs_z, Zt, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(rhs_y, Yt, rtol=1e-11, atol=1e-11)
    # ODE and boundary condition at x = 0
    Xdot = np.array([wt(0.0), at(0.0), bt(0.0)])
    np.testing.assert_allclose(m.A @ X + m.Sigma @ Z[:, 0], Xdot, rtol=0, atol=1e-13)
    np.testing.assert_allclose(m.C @ Z[:, 0] + m.D @ X, Y[:, 0], rtol=0, atol=1e-13)
    # the paper's split F11 (Z+Y) + F12 (Z-Y) is the same thing
    np.testing.assert_allclose(m.F11(x) + m.F12(x), m.Gzz(x), atol=1e-15)
    np.testing.assert_allclose(m.F21(x) - m.F22(x), m.Gyy(x), atol=1e-15)


def test_paper_appendix_a_entries():
    """Spot-check coefficients against the paper's Appendix A formulas (c1..c6)."""
    pr = PlateParameters()
    m = RiemannModel(pr, 2)
    x, y = 0.37, 0.21
    se, c1b, c2b = m.se, pr.c1bar, pr.c2bar
    c1 = c2b * np.exp(se * (c1b - c2b) * x)
    c2 = -np.exp(se * c1b * x) / (2 * se)
    c3 = -c1b * np.exp(-se * (c1b - c2b) * x)
    c5, c6 = np.exp(-se * c1b * x), np.exp(-se * c2b * x)
    np.testing.assert_allclose(m.F11(x)[0, 0], c1 / 2, rtol=1e-14)
    np.testing.assert_allclose(m.F11(x)[0, 1], c2, rtol=1e-14)
    np.testing.assert_allclose(m.F11(x)[1, 0], pr.a * (c5 + c6) / (4 * pr.eps * m.s1), rtol=1e-14)
    np.testing.assert_allclose(m.F12(x)[1, 0], pr.a * (c5 - c6) / (4 * pr.eps * m.s1), rtol=1e-14)
    np.testing.assert_allclose(m.F21(x)[0, 0], c3 / 2, rtol=1e-14)
    np.testing.assert_allclose(m.F13(x)[0, 2], -2 * m.k * c2, rtol=1e-14)
    f12 = np.exp(se * (c1b * x - c2b * y))
    np.testing.assert_allclose(m.F15(x, y)[0, 0], -m.k**2 / (2 * se) * f12, rtol=1e-14)
    np.testing.assert_allclose(m.F14(x, y)[2, 0], pr.a * m.k / (2 * pr.eps * m.s2) * np.exp(-se * c1b * y),
                               rtol=1e-14)


def test_round_trips():
    m = RiemannModel(PlateParameters(), 1)
    x = np.linspace(0, 1, 2001)
    w, alpha, beta, wt, at, bt = _manufactured(m)
    f = _fields(m, x, w, alpha, beta, wt, at, bt)
    g = m.to_physical(x, *m.to_riemann(f))
    for name, val in f.values().items():
        np.testing.assert_allclose(getattr(g, name), val, rtol=0, atol=1e-6, err_msg=name)
    Y1 = np.array([0.3, -0.2, 0.5])
    Z1 = m.riemann_input(0.1, -0.2, 0.05, Y1, alpha1=0.4)
    np.testing.assert_allclose(m.physical_input(Z1, Y1, 0.4), [0.1, -0.2, 0.05], rtol=1e-13)
