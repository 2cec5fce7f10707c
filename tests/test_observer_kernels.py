"""Observer kernels M, N: design validation, the condition at x = 1, convergence, residuals, cache."""
import math

import numpy as np
import pytest

from fmu_controller.observer_kernels import (
    X1_CONDITIONS,
    ObserverDesign,
    kernel_residuals,
    observer_kernels,
    solve_observer_kernels,
    x1_condition,
)
from fmu_controller.riemann import RiemannModel
from fmu_common import PlateParameters
from fmu_common.parameters import ParameterError

P = PlateParameters()


# --------------------------------------------------------------------------- design
@pytest.mark.parametrize("bad, rule", [
    ((0.0, 5.0, 5.0), "> 0"), ((5.0, -1.0, 5.0), "> 0"), ((5.0, 5.0, float("nan")), "finite"),
    ((5.0, float("inf"), 5.0), "finite"), ((5.0, 5.0), "3 entries"), (("a", 5.0, 5.0), "not a number"),
    (5.0, "sequence"),
])
def test_design_rejects_bad_gains(bad, rule):
    with pytest.raises(ParameterError, match=rule) as exc:
        ObserverDesign(l=bad)
    assert "L" in str(exc.value) or "l =" in str(exc.value)


def test_design_rejects_unknown_condition():
    with pytest.raises(ParameterError, match="x1_condition"):
        ObserverDesign(x1_condition="exact")


def test_Lx_is_eq_lx():
    d = ObserverDesign(l=(1.0, 2.0, 3.0))
    np.testing.assert_allclose(d.Lx(P), np.diag([1 / math.sqrt(3.0), 2 / math.sqrt(1.8), 3 / math.sqrt(0.2)]),
                               rtol=1e-15)


# --------------------------------------------------------------------------- condition at x = 1
def test_x1_condition_values():
    """R1(1,1) = -k1(1)/k2(1) (paper: h2), B = (2 k1(1), 0, -2 n pi/L) (paper's h1 is 1.604)."""
    m = RiemannModel(P, 2)
    R1, B, E = x1_condition(m, "corrected")
    assert R1[0, 0] == pytest.approx(-1.0335, abs=5e-5)
    assert B[0] == pytest.approx(2.247, abs=5e-4)
    np.testing.assert_allclose(B, [2 * float(m.k1(1.0)), 0.0, -2 * 2 * math.pi / P.L], rtol=1e-14)
    np.testing.assert_allclose(E, np.outer(B, [0, 1, 0]) / 2, rtol=0, atol=0)
    Rp, Bp, _ = x1_condition(m, "paper")
    assert Rp[0, 0] == pytest.approx(-0.802, abs=5e-4)
    assert not Bp.any()


@pytest.mark.parametrize("n", [0, 1, 3])
def test_error_condition_from_riemann_input(n):
    """Z~(1) = R1 Y~(1) + B alpha~(1) is exactly the difference of two riemann_input calls."""
    m = RiemannModel(P, n)
    R1, B, _ = x1_condition(m, "corrected")
    rng = np.random.default_rng(n)
    U, Y1, Yh1 = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    a1, ah1 = rng.normal(), rng.normal()
    dZ = m.riemann_input(*U, Y1, a1) - m.riemann_input(*U, Yh1, ah1)
    np.testing.assert_allclose(dZ, R1 @ (Y1 - Yh1) + B * (a1 - ah1), rtol=1e-13, atol=1e-14)


# --------------------------------------------------------------------------- the kernels
@pytest.mark.parametrize("condition", X1_CONDITIONS)
@pytest.mark.parametrize("n", [0, 1, 3])
def test_boundary_conditions_hold(n, condition):
    sol = solve_observer_kernels(P, n, condition, nx=32)
    res = kernel_residuals(sol)
    scale = res.scale
    assert res.bc_M_diagonal <= 1e-13 * scale
    assert res.bc_N_diagonal <= 1e-13 * scale
    assert res.omega_definition <= 1e-13 * scale
    assert res.bc_x1 <= 2e-4 * scale            # Simpson against the solver's trapezoid
    assert res.pde_max <= 5e-3 * scale
    # Omega is lower triangular (docs/model.md, section 3, item 8)
    assert np.all(sol.Omega[:, np.triu_indices(3)[0], np.triu_indices(3)[1]] == 0.0)


def test_jump_of_N01_is_constant_and_predicted():
    """N_01 jumps by the corner mismatch along y = 1 - (lambda2/lambda1)(1 - x), unchanged along it."""
    sol = solve_observer_kernels(P, 1, "corrected", nx=80)
    jp = next(j for j in sol.jumps if (j.i, j.j) == (0, 1))
    lam = np.array(P.speeds)
    corner = (sol.R1 @ (RiemannModel(P, 1).Gyz(1.0) / (lam[:, None] + lam[None, :])) + sol.E)[0, 1]
    diag = -RiemannModel(P, 1).Gzz(1.0)[0, 1] / (lam[0] - lam[1])
    assert jp.value == pytest.approx(corner - diag, rel=1e-14)
    # measured on y = 0 by quadratic extrapolation of N from both sides
    x, N0 = sol.x, sol.N[:, 0, 0, 1]
    h = x[1]
    k = int(math.floor(jp.x0 / h))
    left = np.polyval(np.polyfit(x[k - 2:k + 1], N0[k - 2:k + 1], 2), jp.x0)
    right = np.polyval(np.polyfit(x[k + 1:k + 4], N0[k + 1:k + 4], 2), jp.x0)
    assert right - left == pytest.approx(jp.value, abs=2e-3)


def _l1_error(n, condition, grids, ref):
    r = solve_observer_kernels(P, n, condition, nx=ref)
    errs = []
    for nx in grids:
        s = solve_observer_kernels(P, n, condition, nx=nx)
        st = ref // nx
        e = max(np.abs(s.M[:, 0] - r.M[::st, 0]).mean(axis=0).max(),
                np.abs(s.Nc[:, 0] - r.Nc[::st, 0]).mean(axis=0).max())
        errs.append(e)
    return np.array(errs)


def test_second_order_convergence_of_gains():
    """M(., 0) and the continuous part of N(., 0) converge at second order (L1 on the nodes)."""
    grids = np.array([16, 32, 64])
    errs = _l1_error(3, "corrected", grids, 128)
    slope = -np.polyfit(np.log(grids), np.log(errs), 1)[0]
    assert slope > 1.8, (errs, slope)
    assert errs[-1] < 1e-4


@pytest.mark.slow
@pytest.mark.parametrize("n", [0, 1, 2])
def test_second_order_convergence_other_modes(n):
    grids = np.array([20, 40, 80])
    errs = _l1_error(n, "corrected", grids, 160)
    slope = -np.polyfit(np.log(grids), np.log(errs), 1)[0]
    assert slope > 1.8, (errs, slope)


def test_pde_residual_falls_on_refinement():
    """Centred-difference residuals fall (about first order: the O(h^2) error is not smooth on the grid)."""
    grids = np.array([20, 40, 80])
    r = [kernel_residuals(solve_observer_kernels(P, 3, nx=nx)) for nx in grids]
    pde = np.array([x.pde_max for x in r])
    x1 = np.array([x.bc_x1 for x in r])
    assert -np.polyfit(np.log(grids), np.log(pde), 1)[0] > 0.6, pde      # measured 0.70
    assert -np.polyfit(np.log(grids), np.log(x1), 1)[0] > 1.5, x1        # measured ~1.8


def test_gains_interpolation_respects_jumps():
    ok = observer_kernels(P, 1, nx=40, use_cache=False)
    for jp in ok.jumps:
        e = 1e-9
        lo, mid, hi = (ok.N_at(np.array([jp.x0 + d]))[0, jp.i, jp.j] for d in (-e, 0.0, e))
        assert hi - lo == pytest.approx(jp.value, abs=1e-6)
        assert mid == pytest.approx(0.5 * (lo + hi), abs=1e-6)
    x = np.linspace(0, 1, 7)
    np.testing.assert_allclose(ok.P_plus(x), ok.M_at(x) @ np.diag(P.speeds), rtol=1e-15)
    np.testing.assert_allclose(ok.P_minus(x), ok.N_at(x) @ np.diag(P.speeds), rtol=1e-15)


# --------------------------------------------------------------------------- cache
def test_cache_roundtrip_and_key(tmp_path):
    a = observer_kernels(P, 2, nx=24, cache_dir=tmp_path)
    b = observer_kernels(P, 2, nx=24, cache_dir=tmp_path)
    assert not a.from_cache and b.from_cache
    np.testing.assert_array_equal(a.M0, b.M0)
    np.testing.assert_array_equal(a.Nc0, b.Nc0)
    assert a.jumps == b.jumps
    c = observer_kernels(P.replace(theta=0.06), 2, nx=24, cache_dir=tmp_path)
    d = observer_kernels(P, 2, "no_alpha", nx=24, cache_dir=tmp_path)
    assert not c.from_cache and not d.from_cache
    assert len(list(tmp_path.glob("observer-*.npz"))) == 3
    # a corrupt file is recomputed
    for f in tmp_path.glob("observer-*.npz"):
        f.write_bytes(b"junk")
    e = observer_kernels(P, 2, nx=24, cache_dir=tmp_path)
    assert not e.from_cache
    np.testing.assert_array_equal(e.M0, a.M0)


def test_bad_solver_arguments():
    with pytest.raises(ParameterError, match="nx"):
        solve_observer_kernels(P, 1, nx=3)
    with pytest.raises(ParameterError, match="mode"):
        solve_observer_kernels(P, -1)
    with pytest.raises(ParameterError, match="x1_condition"):
        observer_kernels(P, 1, "nope", use_cache=False)


# --------------------------------------------------------------------------- the collocated condition
def test_collocated_condition_is_N_zero_at_x1():
    """Z~(1) = 0 (measured Y(1), alpha(1)): R1 = B = E = 0 and N(1, y) = 0 (docs/collocated.md)."""
    m = RiemannModel(P, 1)
    R1, B, E = x1_condition(m, "collocated")
    assert not R1.any() and not B.any() and not E.any()
    sol = solve_observer_kernels(P, 1, "collocated", nx=40)
    assert np.all(sol.Nb == 0.0)
    np.testing.assert_allclose(sol.N[-1, :-1], 0.0, rtol=0, atol=1e-13)   # the corner (1,1) is on a jump line
    # the corner mismatch is then the diagonal datum alone
    lam = np.array(P.speeds)
    jp = next(j for j in sol.jumps if (j.i, j.j) == (0, 1))
    assert jp.value == pytest.approx(m.Gzz(1.0)[0, 1] / (lam[0] - lam[1]), rel=1e-14)


@pytest.mark.parametrize("n", [1, 3])
def test_collocated_kernels_converge_at_second_order(n):
    grids = np.array([16, 32, 64])
    errs = _l1_error(n, "collocated", grids, 128)
    slope = -np.polyfit(np.log(grids), np.log(errs), 1)[0]
    assert slope > 1.8, (errs, slope)
