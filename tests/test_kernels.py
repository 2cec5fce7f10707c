"""The backstepping kernels K, L, Phi: equations, boundary conditions, convergence, inputs.

The strongest check here is independent of the solver and of the simulator:
for a smooth state (Z, Y, X) that meets ``Y(0) = C Z(0) + D X``, the
transformation ``sigma = T[Z, Y, X]`` must satisfy
``T[Z_t, Y_t, X'] = Sigma sigma_x + Omega sigma`` when ``(Z_t, Y_t, X')`` is the
plant's right-hand side. That identity is exactly what the kernel PDEs and all
their boundary conditions encode (``docs/kernels.md``).
"""
import math

import numpy as np
import pytest

from fmu_controller.kernels import (
    StateFeedbackDesign,
    feedback_gains,
    solve_kernels,
)
from fmu_controller.riemann import RiemannModel
from fmu_controller.state_feedback import BacksteppingTransform
from fmu_common import ParameterError, PlateParameters

PAPER = PlateParameters()
OTHER = PlateParameters(eps=2.5, mu1=1.1, mu2=0.3, a=0.7, theta=0.4, xi=1.3, L=4.0)


def _rel_gain_diff(a, b):
    """Largest difference of K(1,.), L(1,.), Phi(1) between grids, relative to the largest gain."""
    f = b.N // a.N
    d = max(np.abs(a.gain_Kc - b.gain_Kc[::f]).max(), np.abs(a.gain_L - b.gain_L[::f]).max(),
            np.abs(a.gain_Phi - b.gain_Phi).max())
    scale = max(np.abs(b.gain_K).max(), np.abs(b.gain_L).max(), np.abs(b.gain_Phi).max())
    return d / scale


@pytest.mark.parametrize("n", [0, 1, 3])
def test_phi0_assigns_E1(n):
    """Phi(0) = Sigma^-1 (-diag(delta) - A): E1 = Sigma Phi(0) + A = -diag(delta); entry (3,2) is -n pi/L."""
    d = StateFeedbackDesign((1.0, 2.0, 3.0))
    sol = solve_kernels(PAPER, n, d, dx=0.1, residuals=False)
    m = RiemannModel(PAPER, n)
    np.testing.assert_allclose(m.Sigma @ sol.Phi[0] + m.A, -np.diag(d.delta), atol=1e-14)
    assert sol.Phi[0][2, 1] == pytest.approx(-n * math.pi / PAPER.L, abs=1e-14)
    # the paper's eq_ker has -n pi there; with it E1 is not diagonal for n > 0
    if n > 0:
        paper = sol.Phi[0].copy()
        paper[2, 1] = -n * math.pi
        E1 = m.Sigma @ paper + m.A
        assert abs(E1[2, 1]) > 0.5


def test_jumps_match_the_origin_data():
    """K_21 and K_32 jump by the mismatch of their two data at the origin, constant along the line."""
    sol = solve_kernels(PAPER, 1, StateFeedbackDesign((1.0, 2.0, 3.0)), dx=0.02)
    lam = PAPER.speeds
    got = {(jp.i, jp.j): jp for jp in sol.jumps}
    assert set(got) == {(1, 0), (2, 1)}
    assert got[(1, 0)].slope == pytest.approx(lam[0] / lam[1])
    assert got[(2, 1)].slope == pytest.approx(lam[1] / lam[2])
    # docs/kernels.md, section 1, item 3: -1/6 and -0.0436 for n = 1
    assert got[(1, 0)].value == pytest.approx(-1.0 / 6.0, rel=1e-12)
    assert got[(2, 1)].value == pytest.approx(-0.0436, abs=1e-4)
    # measured on the solution at x = 1, from both sides of the line
    np.testing.assert_allclose(sol.residuals.jumps_measured, sol.residuals.jumps_predicted, rtol=2e-3)
    # n = 0: k = 0 removes the K_32 mismatch
    sol0 = solve_kernels(PAPER, 0, StateFeedbackDesign(), dx=0.1, residuals=False)
    assert [(jp.i, jp.j) for jp in sol0.jumps] == [(1, 0)]


def test_boundary_conditions_hold():
    sol = solve_kernels(OTHER, 2, StateFeedbackDesign((2.0, 1.0, 4.0)), dx=0.05)
    r = sol.residuals
    for name in ("bc_L_diagonal", "bc_K_diagonal", "bc_y0", "bc_Phi0", "omega_definition"):
        assert getattr(r, name) < 1e-12, (name, getattr(r, name))
    # Omega strictly upper triangular, omega_13 = (lambda1 - lambda3) K_13(x,x) (Gzz_13 = 0)
    assert np.all(np.tril(sol.Omega) == 0.0)
    lam = np.array(OTHER.speeds)
    np.testing.assert_allclose(sol.Omega[:, 0, 2], (lam[0] - lam[2]) * np.diagonal(sol.K[:, :, 0, 2]),
                               atol=1e-14)


def test_convergence_three_grids():
    """dx = 0.04, 0.02, 0.01: second order in the gains and the L2 residual; gains agree to 1e-3."""
    d = StateFeedbackDesign((1.0, 2.0, 3.0))
    sols = [solve_kernels(PAPER, 1, d, dx) for dx in (0.04, 0.02, 0.01)]
    e1, e2 = _rel_gain_diff(sols[0], sols[1]), _rel_gain_diff(sols[1], sols[2])
    assert e2 < 1e-3
    assert math.log2(e1 / e2) > 1.7, (e1, e2)
    rms = [s.residuals.pde_rms for s in sols]
    orders = np.diff(-np.log2(rms))
    assert np.all(orders > 1.7), rms
    phi = [s.residuals.ode_Phi for s in sols]
    assert np.all(np.diff(-np.log2(phi)) > 1.6), phi
    # the max-norm residual (next to the origin, where the lines meet) still falls (first order)
    mx = [s.residuals.pde_max for s in sols]
    assert np.all(np.diff(-np.log2(mx)) > 0.8), mx


def _manufactured(model):
    """Smooth Z, Y (with Y(0) = C Z(0) + D X), their x-derivatives and X."""
    X = np.array([0.3, -0.2, 0.5])
    cz = np.array([[0.4, -0.3, 0.2, 0.1], [-0.2, 0.5, 0.1, -0.3], [0.1, 0.2, -0.4, 0.3]])
    cy = np.array([[0.2, 0.1, -0.3], [-0.1, 0.4, 0.2], [0.3, -0.2, 0.1]])

    def Z(x):
        x = np.asarray(x, float)
        return np.stack([np.polyval(c[::-1], x) for c in cz])

    Y0 = model.C @ Z(0.0) + model.D @ X

    def Y(x):
        x = np.asarray(x, float)
        return Y0[:, None] * np.ones_like(x) + np.stack([x * np.polyval(c[::-1], x) for c in cy])

    def dZ(x):
        return np.stack([np.polyval(np.polyder(c[::-1]), x) for c in cz])

    def dY(x):
        return np.stack([np.polyval(np.polyder(np.concatenate([c[::-1], [0.0]])), x) for c in cy])

    return Z, Y, dZ, dY, X


def _plant_rhs(model, xs, Z, Y, dZ, dY, X):
    gx, gw = np.polynomial.legendre.leggauss(24)
    lam = model.lam[:, None]
    Zt = lam * dZ(xs) + np.einsum("xij,jx->ix", model.Gzz(xs), Z(xs)) + np.einsum("xij,jx->ix", model.Gzy(xs), Y(xs)) \
        + np.einsum("xij,j->ix", model.F13(xs), X)
    Yt = -lam * dY(xs) + np.einsum("xij,jx->ix", model.Gyz(xs), Z(xs)) + np.einsum("xij,jx->ix", model.Gyy(xs), Y(xs)) \
        + np.einsum("xij,j->ix", model.F23(xs), X)
    for k, x in enumerate(xs):
        if x == 0.0:
            continue
        y = 0.5 * x * (gx + 1.0)
        w = 0.5 * x * gw
        Zy, Yy = Z(y), Y(y)
        Zt[:, k] += np.einsum("g,gij,jg->i", w, model.F14(x, y), Zy) + np.einsum("g,gij,jg->i", w, model.F15(x, y), Yy)
        Yt[:, k] += np.einsum("g,gij,jg->i", w, model.F24(x, y), Zy) + np.einsum("g,gij,jg->i", w, model.F25(x, y), Yy)
    Xt = model.A @ X + model.Sigma @ Z(0.0)
    return Zt, Yt, Xt


@pytest.mark.parametrize("params,n", [(PAPER, 1), (OTHER, 3)])
def test_target_identity_on_a_smooth_state(params, n):
    """T[plant rhs] = Sigma sigma_x + Omega sigma, to O(dx^2) (checks PDEs + all BCs at once)."""
    model = RiemannModel(params, n)
    Z, Y, dZ, dY, X = _manufactured(model)
    xs = np.linspace(0.0, 1.0, 241)
    Zt, Yt, Xt = _plant_rhs(model, xs, Z, Y, dZ, dY, X)
    errs = []
    for dx in (0.05, 0.025):
        sol = solve_kernels(params, n, StateFeedbackDesign((1.5, 2.5, 3.5)), dx, residuals=False)
        T = BacksteppingTransform(sol, xs)
        sig = T(Z(xs), Y(xs), X)                         # (N+1, 3)
        sig_t = T(Zt, Yt, Xt)
        h = sol.dx
        sig_x = (sig[2:] - sig[:-2]) / (2 * h)
        res = sig_t[1:-1] - sig_x * model.lam - np.einsum("mij,mj->mi", sol.Omega[1:-1], sig[1:-1])
        errs.append(np.abs(res).max() / np.abs(sig_t).max())
    print("target identity, relative error at dx = 0.05, 0.025:", errs)
    assert errs[1] < 2e-3, errs
    assert math.log2(errs[0] / errs[1]) > 1.6, errs


@pytest.mark.parametrize("params", [PAPER, OTHER])
@pytest.mark.parametrize("n", [0, 2])
def test_any_mode_and_parameters(params, n):
    sol = solve_kernels(params, n, StateFeedbackDesign((0.5, 7.0, 2.0)), dx=0.05)
    for a in (sol.gain_K, sol.gain_L, sol.gain_Phi, sol.Omega):
        assert np.all(np.isfinite(a))
    r = sol.residuals
    assert r.pde_rms < 5e-3 * r.scale
    assert r.bc_max < 1e-12


@pytest.mark.parametrize("delta, rule", [
    ((0.0, 1.0, 1.0), "delta1 = 0.0 must be > 0"),
    ((1.0, -2.0, 1.0), "delta2 = -2.0 must be > 0"),
    ((1.0, 1.0, float("nan")), "delta3 = nan must be finite"),
    ((1.0, 1.0, float("inf")), "delta3 = inf must be finite"),
    ((1.0, 2.0), "exactly 3 entries"),
    ((1.0, "a", 1.0), "delta2 = 'a' is not a number"),
    ((True, 1.0, 1.0), "delta1 = True"),
])
def test_bad_deltas_are_refused(delta, rule):
    with pytest.raises(ParameterError, match=rule.replace("(", r"\(").replace(")", r"\)")):
        StateFeedbackDesign(delta)


@pytest.mark.parametrize("n, rule", [(-1, "n >= 0"), (1.5, "non-negative integer"), ("2", "non-negative integer"),
                                     (True, "non-negative integer")])
def test_bad_modes_are_refused(n, rule):
    with pytest.raises(ParameterError, match=rule):
        solve_kernels(PAPER, n, StateFeedbackDesign(), dx=0.1)
    with pytest.raises(ParameterError, match=rule):
        feedback_gains(PAPER, n, StateFeedbackDesign(), dx=0.1, use_cache=False)


def test_bad_parameters_are_refused():
    with pytest.raises(ParameterError, match="ordering"):
        PlateParameters(eps=1.0, mu1=1.8)
    with pytest.raises(ParameterError, match="params = .* must be a PlateParameters"):
        solve_kernels({"eps": 3.0}, 1, StateFeedbackDesign(), dx=0.1)
    with pytest.raises(ParameterError, match=r"dx = 0.0 must be finite and in \(0, 0.25\]"):
        solve_kernels(PAPER, 1, StateFeedbackDesign(), dx=0.0)


def test_large_riemann_weight_warns():
    p = PAPER.replace(xi=58.2)      # Table 2's xi: exp(sqrt(eps) c1bar) ~ e^29 (docs/model.md, section 2.3)
    assert p.riemann_weight_max > 1e6
    with pytest.warns(RuntimeWarning, match="Riemann weight"):
        solve_kernels(p, 1, StateFeedbackDesign(), dx=0.25, residuals=False)


def test_gain_cache_roundtrip(tmp_path):
    d = StateFeedbackDesign((1.0, 2.0, 3.0))
    g = feedback_gains(PAPER, 1, d, dx=0.05, cache_dir=tmp_path)
    assert not g.from_cache
    files = list(tmp_path.glob("gains-*.npz"))
    assert len(files) == 1
    g2 = feedback_gains(PAPER, 1, d, dx=0.05, cache_dir=tmp_path)
    assert g2.from_cache
    np.testing.assert_array_equal(g2.Kc, g.Kc)
    np.testing.assert_array_equal(g2.L, g.L)
    np.testing.assert_array_equal(g2.Phi, g.Phi)
    assert g2.jumps == g.jumps
    # every input is part of the key: a changed parameter, mode, delta or grid is a new entry
    feedback_gains(PAPER.replace(theta=0.06), 1, d, dx=0.05, cache_dir=tmp_path)
    feedback_gains(PAPER, 2, d, dx=0.05, cache_dir=tmp_path)
    feedback_gains(PAPER, 1, StateFeedbackDesign((1.0, 2.0, 3.5)), dx=0.05, cache_dir=tmp_path)
    feedback_gains(PAPER, 1, d, dx=0.04, cache_dir=tmp_path)
    assert len(list(tmp_path.glob("gains-*.npz"))) == 5
    # a corrupt file is recomputed, not trusted
    files[0].write_bytes(b"not an npz")
    g3 = feedback_gains(PAPER, 1, d, dx=0.05, cache_dir=tmp_path)
    assert not g3.from_cache
    np.testing.assert_array_equal(g3.Kc, g.Kc)


def test_gains_match_the_solution():
    sol = solve_kernels(PAPER, 1, StateFeedbackDesign((1.0, 2.0, 3.0)), dx=0.05)
    g = sol.gains()
    y = np.linspace(0.0, 1.0, 21)
    np.testing.assert_allclose(g.K_at(y), sol.gain_K, atol=1e-14)
    np.testing.assert_allclose(g.L_at(y), sol.gain_L, atol=1e-14)
    # across the K_21 jump at y = lambda1/lambda2
    s = PAPER.speeds[0] / PAPER.speeds[1]
    kj = g.K_at(np.array([s - 1e-9, s + 1e-9]))[:, 1, 0]
    assert kj[1] - kj[0] == pytest.approx(-1.0 / 6.0, abs=1e-6)
