"""The physical Timoshenko FEM, and its agreement with the Riemann-form simulator (issue 2, item 2).

Two independent discretizations of one mode: Galerkin FEM of the physical equations
(``verification.timoshenko``) and upwind finite differences of the Riemann form
(``verification.modal_sim``, physical inputs). Their open-loop spectra and their
trajectories must agree.
"""
import numpy as np
import pytest
from scipy.sparse.linalg import eigs

from verification.modal_sim import RiemannPlant, paper_initial_riemann, paper_initial_state
from fmu_controller.riemann import ModalFields, RiemannModel
from verification.timoshenko import TimoshenkoFEM
from fmu_common import PlateParameters

PARAMS = PlateParameters()


def _bump(x, c, width, amp):
    return amp * np.exp(-((x - c) / width) ** 2)


def _dbump(x, c, width, amp):
    return -2 * (x - c) / width**2 * _bump(x, c, width, amp)


def smooth_fields(x, width=0.1):
    """A state supported inside (0, 1) (Gaussians, < 1e-10 at the ends): every boundary
    condition and its compatibility conditions hold, so no front is created."""
    return ModalFields(
        x=x, w=_bump(x, .5, width, .01), w_x=_dbump(x, .5, width, .01), w_t=_bump(x, .45, width, .01),
        alpha=_bump(x, .55, width, .02), alpha_x=_dbump(x, .55, width, .02), alpha_t=_bump(x, .5, width, -.01),
        beta=_bump(x, .5, width, .01), beta_x=_dbump(x, .5, width, .01), beta_t=_bump(x, .5, width, .01))


def _leading(A, k=60):
    # eigenvalues nearest to -0.5: the low-frequency ones (all near the imaginary axis);
    # the upwind scheme's spurious modes are damped at rates of order 30 and lie farther
    return eigs(A, k=k, sigma=-0.5, return_eigenvectors=False)


# ----------------------------------------------------------------------------- FEM alone
@pytest.mark.parametrize("n", [0, 1, 3])
def test_fem_conserves_energy_without_flow(n):
    fem = TimoshenkoFEM(PARAMS.replace(theta=0.0, xi=0.0), n, nel=8, degree=4)
    n3 = 3 * fem.ndof
    H = np.block([[fem.K, np.zeros((n3, n3))], [np.zeros((n3, n3)), fem.Mass]])
    # the semi-discrete system is skew-adjoint in the energy inner product
    np.testing.assert_allclose(H @ fem.A + fem.A.T @ H, 0.0, atol=1e-11 * np.abs(H @ fem.A).max())
    x = np.linspace(0, 1, 801)
    m = RiemannModel(PARAMS, n)
    f0 = m.to_physical(x, *paper_initial_riemann(x))  # not boundary-compatible: fronts travel
    r = fem.simulate(fem.from_fields(f0), 20.0, 0.1)
    E = r.stored_energy
    np.testing.assert_allclose(E, E[0], rtol=1e-11)
    assert np.ptp(r.energy) > 1e-3 * r.energy[0]  # the state does move


def test_fem_power_balance_with_loads():
    """Without flow terms the stored energy grows by the work of the loads at x = 1.

    For constant loads that work is ``U . (q(1, t) - q(1, 0))`` (w, alpha, beta at x = 1).
    """
    fem = TimoshenkoFEM(PARAMS.replace(theta=0.0, xi=0.0), 2, nel=8, degree=4)
    U = np.array([2e-3, -1e-3, 5e-4])
    r = fem.simulate(np.zeros(fem.n_state), 3.0, 0.05, U=U)
    nd = fem.ndof
    work = r.states[:, [nd - 1, 2 * nd - 1, 3 * nd - 1]] @ U
    assert work.max() > 0
    np.testing.assert_allclose(r.stored_energy, work, rtol=1e-9, atol=1e-12 * work.max())


def test_fem_eigenvalues_converge():
    errs, hs = [], []
    ref = np.sort_complex(_leading(TimoshenkoFEM(PARAMS, 1, 32, 6).A, 30))
    for nel in (8, 16):
        ev = _leading(TimoshenkoFEM(PARAMS, 1, nel, 3).A, 30)
        match = np.array([ev[np.argmin(np.abs(ev - e))] for e in ref[np.abs(ref) < 8]])
        errs.append(np.abs(match - ref[np.abs(ref) < 8]).max())
        hs.append(1.0 / nel)
    assert np.polyfit(np.log(hs), np.log(errs), 1)[0] > 5.0  # 2p = 6 for eigenvalues


def test_fem_bad_input():
    with pytest.raises(ValueError, match="nel"):
        TimoshenkoFEM(PARAMS, 1, nel=0)
    with pytest.raises(ValueError, match="degree"):
        TimoshenkoFEM(PARAMS, 1, degree=1)
    with pytest.raises(TypeError):
        TimoshenkoFEM(RiemannModel(PARAMS, 1), 1)
    with pytest.raises(ValueError, match="dt"):
        TimoshenkoFEM(PARAMS, 1, 4, 2).step(np.zeros(6 * 9), np.zeros(3), 0.0)


# ----------------------------------------------------------------------------- the two agree
@pytest.mark.parametrize("n", [0, 1, 3])
def test_open_loop_spectra_match(n):
    fem = TimoshenkoFEM(PARAMS, n, 24, 6)
    plant = RiemannPlant(RiemannModel(PARAMS, n), 300, "physical")
    ev_f, ev_r = _leading(fem.A), _leading(plant.A)
    # the leading eigenvalues (|lambda| < 15; the cluster at 0 of the n = 0 rigid motions,
    # a Jordan block, is excluded since rounding splits it by ~1e-4 in either model)
    lead = ev_f[(np.abs(ev_f) < 15) & (np.abs(ev_f) > 1e-2)]
    assert len(lead) >= 30
    match = np.array([ev_r[np.argmin(np.abs(ev_r - e))] for e in lead])
    np.testing.assert_allclose(match, lead, rtol=1e-6)
    # largest growth rate among the modes both resolve (|Im| <= 15)
    g_f = ev_f[np.abs(ev_f.imag) <= 15].real.max()
    g_r = ev_r[np.abs(ev_r.imag) <= 15].real.max()
    np.testing.assert_allclose(g_r, g_f, rtol=1e-3)
    if n == 0:
        # rigid translation w = const: eps w_tt = theta w_t, growth theta/eps exactly
        np.testing.assert_allclose([g_f, g_r], PARAMS.theta / PARAMS.eps, rtol=1e-8)
    else:
        assert 0 < g_f < PARAMS.theta / PARAMS.eps


@pytest.mark.slow
@pytest.mark.parametrize("n", [0, 1, 3])
def test_trajectories_match_from_a_smooth_state(n):
    m = RiemannModel(PARAMS, n)
    T, dt = 5.0, 0.1
    fem = TimoshenkoFEM(PARAMS, n, 16, 6)
    rf = fem.simulate(fem.from_fields(smooth_fields(np.linspace(0, 1, 4001))), T, dt)
    errs = []
    for nx in (80, 160):
        pl = RiemannPlant(m, nx, "physical")
        r = pl.simulate(pl.from_fields(smooth_fields(pl.x)), T, dt)
        errs.append((np.abs(r.X - rf.X).max() / np.abs(rf.X).max(),
                     np.abs(r.energy - rf.energy).max() / rf.energy.max()))
    errs = np.array(errs)
    assert errs[-1, 0] < 2e-4 and errs[-1, 1] < 4e-4  # X(t) and Omega_n(t), relative
    assert np.all(np.log2(errs[0] / errs[1]) > 3.5)  # observed order 4.3-4.5 here (scheme order 5)


@pytest.mark.slow
def test_trajectories_match_with_physical_loads():
    """Same loads U(t) on both: checks the load signs and the physical input conversion."""
    n = 1
    U0 = np.array([1e-3, 2e-3, -1e-3])

    def U(t, s):
        return U0 * np.sin(np.pi * min(t, 2.0) / 2) ** 2

    T, dt = 5.0, 0.05
    fem = TimoshenkoFEM(PARAMS, n, 16, 6)
    rf = fem.simulate(fem.from_fields(smooth_fields(np.linspace(0, 1, 4001))), T, dt, U=U)
    pl = RiemannPlant(RiemannModel(PARAMS, n), 160, "physical")
    r = pl.simulate(pl.from_fields(smooth_fields(pl.x)), T, dt, u=U)
    # the held input steps make small fronts, which limit the agreement to ~2e-4
    np.testing.assert_allclose(r.X, rf.X, rtol=0, atol=5e-4 * np.abs(rf.X).max())
    np.testing.assert_allclose(r.energy, rf.energy, rtol=5e-4)


@pytest.mark.slow
def test_trajectories_match_from_the_papers_state():
    """Fronts (the paper's state breaks Y(0) = C Z(0) + D X): first-order agreement."""
    n = 1
    m = RiemannModel(PARAMS, n)
    T, dt = 8.0, 0.05
    x = np.linspace(0, 1, 20001)
    fem = TimoshenkoFEM(PARAMS, n, 80, 4)
    rf = fem.simulate(fem.from_fields(m.to_physical(x, *paper_initial_riemann(x))), T, dt)
    errs = []
    for nx in (50, 100, 200):
        pl = RiemannPlant(m, nx, "physical")
        r = pl.simulate(paper_initial_state(m, nx), T, dt)
        errs.append(np.abs(r.X - rf.X).max() / np.abs(rf.X).max())
    assert errs[-1] < 5e-3
    assert np.polyfit(np.log([50, 100, 200]), np.log(errs), 1)[0] < -0.7
