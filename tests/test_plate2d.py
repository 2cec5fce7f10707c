"""Tests of the plate's numerical core (fmu_plate.plate2d) and initial state (fmu_plate.initial)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fmu_common.contract import ACTUATED_EDGE_MEASUREMENTS
from fmu_plate.initial import (
    IC_FILTER_CUTOFF,
    InitialStateSpec,
    ModalInitialValues,
    paper_modal_initial_state,
    smooth_initial_fields,
)
from fmu_common.parameters import ParameterError, PlateParameters
from fmu_plate.load_band import LOAD_BANDWIDTH
from fmu_plate.plate2d import (
    PlateBlowUpError,
    PlateGrid,
    PlateInputError,
    PlateModel,
    PlateState,
    assemble_reference,
    newmark_reference,
    reference_block_transform,
    y_matrices_q1,
    y_transforms,
)

PAPER = PlateParameters()
CONSERVATIVE = PAPER.replace(theta=0.0, xi=0.0)
FAMILIES = (slice(0, 3), slice(3, 6), slice(6, 10))  # w_1..3, alpha_1..3, beta_0..3


def family_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Largest difference within each family, relative to that family's largest amplitude in b."""
    return max(float(np.abs(a[f] - b[f]).max() / np.abs(b[f]).max()) for f in FAMILIES)


def edge_amplitudes_at_10(grid: PlateGrid, params: PlateParameters = PAPER) -> np.ndarray:
    """Free-edge modal amplitudes at t = 10 from the paper's state, U = 0, dt = 1 ms.

    The paper's state lives in transform indices 0..3 and the blocks are exactly
    decoupled (tested below), so only those blocks are built. ``step(state, 10)``
    with ``dt_max = 1e-3`` is 10 000 trapezoidal steps in closed form.
    """
    model = PlateModel(params, grid, dt_max=1e-3, blocks=[0, 1, 2, 3])
    # the raw sampled state: what the measurements quoted below were made on (the default filter
    # cuts each grid at its own resolution, docs/plate_initial_state.md section 5)
    return model.free_edge_amplitudes(model.step(model.initial_state(ic_filter=None), 10.0))


def nodal_vectors(model: PlateModel, fields) -> tuple[np.ndarray, np.ndarray]:
    """Reference-system ordering of nodal fields (w, alpha interior in y; beta all nodes)."""
    ny = model.grid.ny
    get = (lambda f: getattr(fields, f)) if not isinstance(fields, dict) else fields.__getitem__
    q = np.concatenate([get("w")[:, 1:ny].ravel(), get("alpha")[:, 1:ny].ravel(), get("beta").ravel()])
    v = np.concatenate([get("w_t")[:, 1:ny].ravel(), get("alpha_t")[:, 1:ny].ravel(), get("beta_t").ravel()])
    return q, v


# --------------------------------------------------------------------------- the exact y decoupling
def test_y_transforms_diagonalise_q1_matrices_exactly():
    ny, L = 12, 9.0
    ym = y_matrices_q1(ny, L)
    S, C, D = y_transforms(ny)
    I = slice(1, ny)
    for A in (ym.M, ym.K):
        Ts = S[I, I].T @ A[I, I] @ S[I, I]  # sine space (Dirichlet at y = 0, L)
        Tc = C.T @ A @ C  # cosine space (natural)
        for T in (Ts, Tc):
            off = T - np.diag(np.diag(T))
            assert np.abs(off).max() <= 1e-13 * np.abs(T).max()
    F = S[I, I].T @ ym.F[I, :] @ C  # the mixed matrix maps cosine k onto sine k
    assert np.abs(F - np.diag(np.diag(F, 1)) @ np.eye(ny - 1, ny + 1, 1)).max() <= 1e-13
    np.testing.assert_allclose(np.diag(F, 1), np.sin(np.pi * np.arange(1, ny) / ny), rtol=0, atol=1e-14)


@pytest.mark.parametrize("damping", [0.0, 0.02])
def test_kron_assembly_splits_into_x_blocks(damping):
    """T^T A T of the kron-assembled 2-D matrices is block diagonal, blocks = PlateModel's."""
    params = PAPER.replace(theta=0.3, xi=0.7)  # make the flow terms visible
    grid = PlateGrid(nx=3, x_order=3, ny_per_station=2, stations=5)
    ref = assemble_reference(params, grid, damping)
    model = PlateModel(params, grid, damping=damping)
    T, blocks = reference_block_transform(grid)
    assert sorted(np.concatenate(blocks).tolist()) == list(range(T.shape[1]))
    for name, A in (("M", ref.M), ("C", ref.C), ("K", ref.K)):
        At = (T.T @ A @ T).toarray()
        inside = np.zeros(At.shape, bool)
        for b in blocks:
            inside[np.ix_(b, b)] = True
        off = np.abs(At[~inside]).max()
        assert off <= 1e-13 * np.abs(At).max(), f"{name}: off-block entry {off:.2e}"
        for k, b in enumerate(blocks):
            mine = dict(zip("MCK", model.block_matrices(k)[:3]))[name]
            np.testing.assert_allclose(At[np.ix_(b, b)], mine, rtol=0, atol=1e-12 * np.abs(mine).max())


def test_block_statics_solve_the_mode_equations_with_their_edge_conditions():
    """Independent check of the weak form: static block solve vs a BVP solver on the strong form.

    For transform index k the y operators act as the discrete symbols
    K2 = kappa_k/mu_k (for n^2 pi^2/L^2) and K1 = sigma_k/mu_k (for n pi/L); the
    mode equations of ``eq_1dwave`` (time derivatives zero) with the free edge at
    x = 0 and the loads U1, U2, U3 at x = 1 must then be solved by the x elements.
    """
    from scipy.integrate import solve_bvp

    from fmu_plate.plate2d import _y_symbols

    grid = PlateGrid(nx=6, x_order=4, ny_per_station=1, stations=5)
    model = PlateModel(PAPER, grid)
    k = 1
    _, _, K, _, B = model.block_matrices(k)
    mu, kap, sig = (s[k] for s in _y_symbols(grid.ny, PAPER.L))
    K2, K1, kk, xi = kap / mu, sig / mu, PAPER.kGh, PAPER.xi
    u = np.array([0.3, -0.2, 0.1])
    q = np.linalg.solve(K, B @ (mu * u))  # mu: the y integral of the load against the mode

    def rhs(x, Y):
        w, wp, a, ap, b, bp = Y
        return np.vstack([wp, ap + K2 * w - K1 * b - xi * wp, ap, -kk * (wp - a) + K2 * a + K1 * bp,
                          bp, K2 * b - kk * (K1 * w - b) - K1 * ap])

    def bc(Y0, Y1):  # free edge at 0; w_x = alpha + U1/k, alpha_x = U2, beta_x = -K1 alpha + U3 at 1
        return np.array([Y0[1] - Y0[2], Y0[3], Y0[5] + K1 * Y0[2],
                         kk * (Y1[1] - Y1[2]) - u[0], Y1[3] - u[1], Y1[5] + K1 * Y1[2] - u[2]])

    x = np.linspace(0.0, 1.0, 201)
    sol = solve_bvp(rhs, bc, x, np.zeros((6, x.size)), tol=1e-10, max_nodes=100000)
    assert sol.status == 0
    Y = sol.sol(model.x_nodes)
    n1 = grid.nx_nodes
    for i, f in enumerate((0, 2, 4)):
        fe = q[i * n1 : (i + 1) * n1]
        np.testing.assert_allclose(fe, Y[f], rtol=0, atol=1e-8 * np.abs(Y[f]).max())


# --------------------------------------------------------------------------- time integration
def _trigonometric_nodal(y: np.ndarray, stations: np.ndarray, U: np.ndarray, cosine: bool) -> np.ndarray:
    """The trigonometric sum through the station values, solved for directly (not by DST/DCT)."""
    L, M = stations[-1], stations.size - 1
    if cosine:
        n, at = np.arange(M + 1), slice(None)
        basis = np.cos
    else:
        n, at = np.arange(1, M), slice(1, -1)
        basis = np.sin
    c = np.linalg.solve(basis(np.pi * np.outer(stations[at], n) / L), U[at])
    return basis(np.pi * np.outer(y, n) / L) @ c


@pytest.mark.parametrize("trigonometric", [True, False])
def test_modal_stepper_equals_newmark_with_sparse_lu(trigonometric):
    """The per-block modal trapezoidal step is the Newmark average-acceleration step."""
    params = PAPER.replace(theta=0.2, xi=0.5)
    grid = PlateGrid(nx=3, x_order=2, ny_per_station=2, stations=5)
    model = PlateModel(params, grid, damping=0.01, trigonometric_loads=trigonometric)
    ref = assemble_reference(params, grid, damping=0.01)
    fields = model.paper_initial_fields()
    q0, v0 = nodal_vectors(model, fields)
    y = model.y_nodes
    U1, U2, U3 = np.array([0.0, 0.3, -0.2, 0.1, 0.0]), np.linspace(0.1, -0.1, 5), np.full(5, 0.05)
    # independent interpolation of the station values: the trigonometric sum through them, or
    # piecewise linear (U2's end values are no sine's: the trigonometric sine sum ignores them)
    if trigonometric:
        u_nodal = np.concatenate([_trigonometric_nodal(y, model.stations, U, cos)
                                  for U, cos in ((U1, False), (U2, False), (U3, True))])
    else:
        u_nodal = np.concatenate([np.interp(y, model.stations, U) for U in (U1, U2, U3)])
    q, v, _ = newmark_reference(ref, q0, v0, 1e-3, 300, u=u_nodal)
    raw = model.initial_state(ic_filter=None)  # the sampled fields, as the reference's
    state = model.advance(raw, 1e-3, 300, U1, U2, U3)
    qm, vm = nodal_vectors(model, model.nodal_fields(state))
    np.testing.assert_allclose(qm, q, rtol=0, atol=1e-10 * np.abs(q).max())
    np.testing.assert_allclose(vm, v, rtol=0, atol=1e-9 * np.abs(v).max())
    # 300 sub-steps of one 0.3 s communication step, in closed form, are the same
    big = PlateModel(params, grid, damping=0.01, dt_max=1e-3, trigonometric_loads=trigonometric).step(
        raw, 0.3, U1, U2, U3)
    np.testing.assert_allclose(big.z, state.z, rtol=0, atol=1e-12 * np.abs(state.z).max())


@pytest.fixture(scope="module")
def random_fields():
    """A rough initial state that excites every block and every x mode."""
    grid = PlateGrid(nx=3, x_order=4, ny_per_station=1, stations=37)
    rng = np.random.default_rng(4)
    shape = (grid.nx_nodes, grid.ny + 1)
    return grid, {k: 1e-2 * rng.standard_normal(shape) for k in ("w", "alpha", "beta", "w_t", "alpha_t", "beta_t")}


def test_energy_conserved_over_10_s(random_fields):
    grid, fields = random_fields
    model = PlateModel(CONSERVATIVE, grid, damping=0.0)
    state = model.state_from_fields(**fields)
    e0 = model.physical_energy(state)
    drift = 0.0
    for _ in range(10):
        state = model.advance(state, 1e-3, 1000)  # 10 x 1000 steps of 1 ms, U = 0
        drift = max(drift, abs(model.physical_energy(state) / e0 - 1.0))
    assert state.t == pytest.approx(10.0, abs=1e-9)
    assert drift < 1e-6  # measured about 1e-13
    # Omega_a of Corollary 1 is a norm, not an invariant: it does vary
    assert abs(model.energy(state) / model.energy(model.state_from_fields(**fields)) - 1.0) > 1e-3


def test_stable_and_conservative_for_any_step(random_fields):
    grid, fields = random_fields
    model = PlateModel(CONSERVATIVE, grid, dt_max=10.0)  # no sub-steps: h up to 5 s
    state = model.state_from_fields(**fields)
    e0 = model.physical_energy(state)
    for h in (0.05, 0.5, 5.0):
        state = model.advance(state, h, 10)
        assert model.physical_energy(state) == pytest.approx(e0, rel=1e-10)
    unstable = PlateModel(PAPER, grid, dt_max=10.0)
    ha = 5.0 * unstable.spectral_abscissa  # trapezoid: |R| <= (1 + h a/2)/(1 - h a/2) for Re(lam) <= a
    assert np.abs(unstable._step_factors(5.0)[0]).max() <= (1 + ha / 2) / (1 - ha / 2) + 1e-12


def test_kelvin_voigt_damping_makes_energy_decay(random_fields):
    grid, fields = random_fields
    model = PlateModel(CONSERVATIVE, grid, damping=1e-3)
    state = model.state_from_fields(**fields)
    energies = [model.physical_energy(state)]
    for _ in range(20):
        state = model.advance(state, 1e-3, 100)
        energies.append(model.physical_energy(state))
    assert np.all(np.diff(energies) < 0.0)
    assert energies[-1] < 0.5 * energies[0]  # the rough state's high modes are damped fast
    assert max(lam.real.max() for lam in model.eigenvalues) < 0.0  # every mode damped
    assert model.spectral_abscissa < 0.0


# --------------------------------------------------------------------------- accuracy
def test_reduced_block_model_equals_full_model():
    grid = PlateGrid(nx=2, x_order=4, ny_per_station=1, stations=9)
    full = PlateModel(PAPER, grid)
    red = PlateModel(PAPER, grid, blocks=[0, 1, 2, 3])
    a = full.free_edge_amplitudes(full.advance(full.initial_state(), 1e-3, 500))
    b = red.free_edge_amplitudes(red.advance(red.initial_state(), 1e-3, 500))
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-14)
    with pytest.raises(PlateInputError, match="reduced model"):
        red.step(red.initial_state(), 1e-3, U1=np.ones(9))


def test_default_grid_within_one_percent_of_twice_finer():
    """Issue 4: free-edge modal amplitudes at t = 10, default grid vs twice finer in x and y."""
    grid = PlateGrid()
    a, b = edge_amplitudes_at_10(grid), edge_amplitudes_at_10(grid.refined(2))
    assert family_distance(a, b) < 0.01  # measured 0.43 % (alpha family)


def test_spanwise_refinement_is_second_order():
    """Q1 in y: successive differences of the amplitudes fall by 4 per halving (observed order 2.0)."""
    amps = [edge_amplitudes_at_10(PlateGrid(nx=2, x_order=4, ny_per_station=n)) for n in (1, 2, 4, 8)]
    d = np.array([family_distance(amps[i], amps[i + 1]) for i in range(3)])
    order = np.log2(d[:-1] / d[1:])
    assert np.all((order > 1.8) & (order < 2.2)), order  # measured 1.93, 1.98


# --------------------------------------------------------------------------- outputs
def test_edge_outputs_and_free_edge_conditions():
    grid = PlateGrid(nx=4, x_order=2, ny_per_station=1, stations=37)
    model = PlateModel(PAPER, grid)
    x, y, L, n = model.x_nodes, model.y_nodes, PAPER.L, 3
    f = 1.0 + 0.5 * x**2
    fields = {"w": np.outer(f, np.sin(np.pi * y / L)), "alpha": np.outer(f, np.sin(n * np.pi * y / L)),
              "beta": np.outer(f, np.cos(2 * np.pi * y / L)), "beta_t": np.outer(x, np.ones_like(y))}
    state = model.state_from_fields(**fields)
    out = model.edge_outputs(state)
    ys = model.stations
    np.testing.assert_allclose(out.w, np.sin(np.pi * ys / L), atol=1e-13)
    np.testing.assert_allclose(out.alpha, np.sin(n * np.pi * ys / L), atol=1e-13)
    np.testing.assert_array_equal(out.w_x, out.alpha)
    np.testing.assert_array_equal(out.alpha_x, np.zeros_like(ys))
    np.testing.assert_allclose(out.beta, np.cos(2 * np.pi * ys / L), atol=1e-13)
    np.testing.assert_allclose(out.beta_t, 0.0, atol=1e-13)
    # beta_x = -alpha_y, with alpha_y from the L2 projection: O(h^4) for a smooth trace
    np.testing.assert_allclose(out.beta_x, -(n * np.pi / L) * np.cos(n * np.pi * ys / L), rtol=0, atol=1e-4)
    nf = model.nodal_fields(state)
    w_f, a_f, b_f = model.field_outputs(state, np.array([0.0, 0.5, 1.0]))
    for i, xi in enumerate((0.0, 0.5, 1.0)):
        ix = int(np.argmin(np.abs(x - xi)))
        np.testing.assert_allclose(b_f[i], nf.beta[ix, model.station_nodes], atol=1e-13)
        np.testing.assert_allclose(w_f[i], nf.w[ix, model.station_nodes], atol=1e-13)


def test_projection_recovers_the_paper_modes():
    grid = PlateGrid(nx=4, x_order=4, ny_per_station=1, stations=37)
    model = PlateModel(PAPER, grid)
    amps = model.project_modes(model.initial_state(ic_scale=2.0, ic_filter=None), n_max=4)
    prof = paper_modal_initial_state(PAPER, 1, model.x_nodes, scale=2.0)
    for i, n in enumerate(amps.n_sine):
        expect = prof.w if n <= 3 else 0.0 * prof.w
        np.testing.assert_allclose(amps.w[i], expect, atol=1e-14)
        np.testing.assert_allclose(amps.w_t[i], prof.w_t if n <= 3 else 0.0, atol=1e-14)
        np.testing.assert_allclose(amps.alpha[i], prof.alpha if n <= 3 else 0.0, atol=1e-14)
    for i, n in enumerate(amps.n_cos):
        np.testing.assert_allclose(amps.beta[i], prof.beta if n <= 3 else 0.0, atol=1e-14)
    exact = model.project_modes(model.initial_state(ic_filter=None), n_max=3, quadrature="exact")
    theta = np.pi * np.arange(1, 4) / grid.ny  # sinc^2 factor of the piecewise-linear interpolant
    factor = (np.sin(theta / 2) / (theta / 2)) ** 2
    np.testing.assert_allclose(exact.w[:, 0], factor * prof.w[0] / 2.0, rtol=1e-10)


# --------------------------------------------------------------------------- initial state
def test_modal_initial_profiles_invert_the_riemann_transform():
    x = np.linspace(0.0, 1.0, 2001)
    p = PAPER.replace(theta=0.3, xi=0.5)  # c1bar != c2bar, visible weights
    values = ModalInitialValues()
    prof = paper_modal_initial_state(p, 2, x, values)
    se = math.sqrt(p.eps)
    k1, k2 = np.exp(se * p.c1bar * x), np.exp(se * p.c2bar * x)
    target = 0.01 * np.sin(np.pi * x)
    np.testing.assert_allclose(k1 * (prof.w_x + se * prof.w_t), target, atol=1e-15)
    np.testing.assert_allclose(k2 * (prof.w_x - se * prof.w_t), target, atol=1e-15)
    for f, mu in (("alpha", p.mu1), ("beta", p.mu2)):
        fx, ft = getattr(prof, f + "_x"), getattr(prof, f + "_t")
        np.testing.assert_allclose(fx + math.sqrt(mu) * ft, target, atol=1e-15)
        np.testing.assert_allclose(fx - math.sqrt(mu) * ft, target, atol=1e-15)
    assert (prof.w[0], prof.alpha[0], prof.beta[0]) == (values.x1, values.x2, values.x3)
    for f in ("w", "alpha", "beta"):  # closed-form integrals against the trapezoid rule
        g, gx = getattr(prof, f), getattr(prof, f + "_x")
        cum = np.concatenate([[0.0], np.cumsum(0.5 * (gx[1:] + gx[:-1]) * np.diff(x))])
        np.testing.assert_allclose(g - g[0], cum, atol=1e-9)
    rest = paper_modal_initial_state(p, 0, x, scale=0.0)
    assert not np.any(rest.w) and not np.any(rest.beta_x)


def test_initial_state_scaling_and_validation():
    model = PlateModel(PAPER, PlateGrid(nx=2, x_order=2, ny_per_station=1, stations=5))
    assert model.energy(model.initial_state(ic_scale=0.0)) == 0.0
    e1, e3 = model.energy(model.initial_state(1.0)), model.energy(model.initial_state(3.0))
    assert e3 == pytest.approx(9.0 * e1, rel=1e-12)
    with pytest.raises(ParameterError, match="ic_scale"):
        model.initial_state(float("nan"))
    with pytest.raises(ParameterError, match="mode"):
        paper_modal_initial_state(PAPER, -1, np.zeros(2))
    with pytest.raises(ParameterError, match="nx"):
        PlateGrid(nx=0)
    with pytest.raises(ParameterError, match="damping"):
        PlateModel(PAPER, PlateGrid(nx=2, stations=5), damping=-1.0)


# --------------------------------------------------------------------------- bad input, blow-up
def test_non_finite_input_is_refused_before_the_state_changes():
    model = PlateModel(PAPER, PlateGrid(nx=2, x_order=2, ny_per_station=1, stations=5))
    state = model.initial_state()
    z0 = state.z.copy()
    U = np.zeros(5)
    U[2] = np.nan
    with pytest.raises(PlateInputError, match=r"U2\[3\]"):
        model.step(state, 1e-3, U1=np.zeros(5), U2=U)
    with pytest.raises(PlateInputError, match="dt"):
        model.step(state, float("inf"))
    np.testing.assert_array_equal(state.z, z0)
    assert state.t == 0.0


def test_blow_up_is_reported_not_passed_on():
    model = PlateModel(PAPER, PlateGrid(nx=2, x_order=2, ny_per_station=1, stations=5))
    state = model.initial_state()
    with pytest.raises(PlateBlowUpError, match="blew up"):
        model.step(state, 1e-3, U1=np.full(5, 1e300))  # finite input, overflowing state
    tight = PlateModel(PAPER, model.grid, blowup_limit=1e-3)
    with pytest.raises(PlateBlowUpError, match="limit"):
        tight.step(tight.initial_state(), 1e-3)


# --------------------------------------------------------------------------- actuated edge (issue 11)
def test_actuated_edge_outputs_are_the_fields_at_x_1():
    """act_* rows are w, w_t, alpha, alpha_t, beta, beta_t at (1, y_j); the two-edge call is bit-identical."""
    grid = PlateGrid(nx=4, x_order=3, ny_per_station=2, stations=9)
    model = PlateModel(PAPER, grid)
    rng = np.random.default_rng(11)
    shape = (grid.nx_nodes, grid.ny + 1)
    state = model.state_from_fields(**{k: 1e-2 * rng.standard_normal(shape)
                                       for k in ("w", "alpha", "beta", "w_t", "alpha_t", "beta_t")})
    state = model.step(state, 0.01, U1=np.linspace(0.0, 0.1, 9), U2=np.full(9, -0.05), U3=np.cos(np.arange(9.0)))
    free, act = model.edge_output_arrays(state)
    assert act.shape == (len(ACTUATED_EDGE_MEASUREMENTS), grid.stations) == (6, 9)
    np.testing.assert_array_equal(free, model.edge_output_array(state))
    np.testing.assert_array_equal(act, model.actuated_edge_output_array(state))
    w1, a1, b1 = (f[0] for f in model.field_outputs(state, np.array([1.0])))
    scale = np.abs(act).max()
    for row, expect in ((0, w1), (2, a1), (4, b1)):
        np.testing.assert_allclose(act[row], expect, rtol=0, atol=1e-12 * scale)
    nf = model.nodal_fields(state)
    js = model.station_nodes
    for row, f in ((1, nf.w_t), (3, nf.alpha_t), (5, nf.beta_t)):
        np.testing.assert_allclose(act[row], f[-1, js], rtol=0, atol=1e-12 * np.abs(f).max())
    assert np.abs(act[[0, 2]][:, [0, -1]]).max() == 0.0  # w = alpha = 0 at the corners y = 0, L


def smooth_fd_derivatives(x: np.ndarray, y: np.ndarray, L: float, h: float = 1e-5) -> dict[str, np.ndarray]:
    """Central differences of the smooth state's fields (independent of its formulas)."""
    f = lambda xx, yy: smooth_initial_fields(xx, yy, L)  # noqa: E731
    d = {}
    for name in ("w", "alpha", "beta"):
        d[name] = f(x, y)[name]
        d[name + "_x"] = (f(x + h, y)[name] - f(x - h, y)[name]) / (2 * h)
        d[name + "_y"] = (f(x, y + h)[name] - f(x, y - h)[name]) / (2 * h)
    return d


def test_smooth_initial_state_meets_every_boundary_condition():
    L = PAPER.L
    y = np.linspace(0.0, L, 41)
    edges = smooth_fd_derivatives(np.array([0.0, 1.0]), y, L)  # free edge x = 0, actuated edge x = 1 (U = 0)
    tol = dict(rtol=0, atol=1e-9)  # central differences, h = 1e-5, fields of size 0.02
    np.testing.assert_allclose(edges["w_x"], edges["alpha"], **tol)
    np.testing.assert_allclose(edges["alpha_x"], 0.0, **tol)
    np.testing.assert_allclose(edges["beta_x"], -edges["alpha_y"], **tol)
    x = np.linspace(0.0, 1.0, 41)
    span = smooth_fd_derivatives(x, np.array([0.0, L]), L)
    assert not np.any(span["w"]) and not np.any(span["alpha"])  # exact zeros on y = 0, L
    np.testing.assert_allclose(span["beta_y"], 0.0, **tol)  # the natural condition of beta
    fields = smooth_initial_fields(x, y, L, scale=2.0)
    for name in ("w_t", "alpha_t", "beta_t"):
        assert not np.any(fields[name])
    np.testing.assert_allclose(fields["alpha"][0, 20], 2.0 * 0.02, rtol=1e-15)  # alpha(0, L/2) = 2 A


def test_smooth_initial_state_energy_and_blocks():
    """The FE state carries the exact energy of the smooth fields and lives in block k = 1 only."""
    model = PlateModel(PAPER, PlateGrid(nx=4, x_order=4, ny_per_station=3, stations=37))
    state = model.initial_state(smooth=True)
    assert np.abs(np.delete(state.z, 1, axis=0)).max() <= 1e-13 * np.abs(state.z).max()  # rounding
    # exact mechanical energy: w_x = alpha and alpha_y + beta_x = 0 everywhere, so
    # E = 1/2 int (a/eps)(w_y - beta)^2 + alpha_x^2 + beta_y^2, with
    # w_y - beta = (A/L) cos(pi y/L)(pi + 2 sin(pi x)), alpha_x = -A pi sin(pi x) sin(pi y/L),
    # beta_y = (A pi/L^2) sin(pi x) sin(pi y/L)
    A, L, k = 0.02, PAPER.L, PAPER.kGh
    exact = 0.5 * (k * (A / L) ** 2 * (L / 2) * (math.pi**2 + 8.0 + 2.0)
                   + (A * math.pi) ** 2 * (L / 4) + (A * math.pi / L**2) ** 2 * (L / 4))
    # Q1 in y: the nodal interpolant's energy is O((pi h/L)^2) off
    np.testing.assert_allclose(model.physical_energy(state), exact, rtol=5e-4, atol=0)  # measured 1.4e-4
    e_paper = model.physical_energy(model.initial_state())
    assert abs(model.physical_energy(state) / e_paper - 1.0) > 0.1  # a different state (measured 0.15)
    np.testing.assert_allclose(model.energy(model.initial_state(3.0, smooth=True)), 9.0 * model.energy(state),
                               rtol=1e-12, atol=0)


def test_initial_state_options_are_validated():
    model = PlateModel(PAPER, PlateGrid(nx=2, x_order=2, ny_per_station=1, stations=5))
    with pytest.raises(ParameterError, match="ic_scale"):
        model.initial_state(float("nan"), smooth=True)
    with pytest.raises(ParameterError, match="ic_smooth"):
        model.initial_state(smooth="yes")
    for bad in (0.0, -1.0, float("nan"), 3.0):
        with pytest.raises(ParameterError, match="ic_filter"):
            model.initial_state(ic_filter=bad)
    with pytest.raises(ParameterError, match="ic_scale"):
        InitialStateSpec(scale=float("inf"))
    with pytest.raises(ParameterError, match="spec"):
        model.initial_state_from_spec({"smooth": True})
    np.testing.assert_array_equal(model.initial_state_from_spec(InitialStateSpec()).z, model.initial_state().z)


# --------------------------------------------------------------------------- the initial-state filter (item 1b)
def test_mode_wavenumbers_count_half_waves():
    """A resolved mode with m half-waves in x has kx = m pi (here to 1e-3 for m <= 4)."""
    model = PlateModel(CONSERVATIVE, PlateGrid(nx=8, x_order=4, ny_per_station=1, stations=5), blocks=[0])
    kx = np.sort(model.mode_wavenumbers[0])
    np.testing.assert_allclose(kx[:5], np.pi * np.arange(5), rtol=1e-3, atol=1e-6)
    assert kx.max() > model.x_resolution  # the outlier branch lies above pi N


def test_filter_leaves_the_resolved_modes_exactly_unchanged():
    """Decoupled modes: with loads and flow, the kept coordinates evolve as without the filter."""
    grid = PlateGrid(nx=3, x_order=4, ny_per_station=1, stations=9)
    model = PlateModel(PAPER.replace(theta=0.3), grid)
    raw, filt = model.initial_state(ic_filter=None), model.initial_state(ic_filter=IC_FILTER_CUTOFF)
    keep = model.resolved_modes(IC_FILTER_CUTOFF) & model.speed_resolved_modes() & model.driven_modes
    assert 0 < (~keep & (np.abs(raw.z) > 0)).sum() and not np.any(filt.z[~keep])
    np.testing.assert_array_equal(filt.z[keep], raw.z[keep])
    U = (np.linspace(0, 0.1, 9), np.full(9, 0.02), np.sin(np.arange(9.0)))
    a, b = model.advance(raw, 1e-3, 200, *U), model.advance(filt, 1e-3, 200, *U)
    np.testing.assert_allclose(b.z[keep], a.z[keep], rtol=0, atol=1e-13 * np.abs(a.z).max())


def test_paper_state_unresolved_share_and_smooth_state_has_none():
    """docs/plate_initial_state.md: 2.3e-3 of Omega_a in the top 30 % of each block's frequencies at nx = 8,
    9.0e-3 above the filter's cutoff; the smooth, compatible state has none to speak of."""
    model = PlateModel(PAPER, PlateGrid(), blocks=[0, 1, 2, 3])
    freq = np.abs(model._lam.imag)
    top30 = freq > 0.7 * freq.max(axis=1, keepdims=True)
    above = ~model.resolved_modes(IC_FILTER_CUTOFF)
    share = {}
    for name, smooth in (("paper", False), ("smooth", True)):
        state = model.initial_state(smooth=smooth, ic_filter=None)
        share[name] = [model.energy(PlateState(0.0, np.where(m, state.z, 0.0))) / model.energy(state)
                       for m in (top30, above)]
    np.testing.assert_allclose(share["paper"], [2.28e-3, 9.02e-3], rtol=0.01, atol=0)
    assert max(share["smooth"]) < 1e-8  # measured 2.8e-9: interpolation of sin(pi x) by quartics


# --------------------------------------------------------------------------- the load band (docs/model.md, section 7)
def test_loads_drive_only_the_load_band():
    """Modes above load_bandwidth keep the open plate's step; the others are forced exactly as
    with every mode driven (decoupled modes: only the gains change)."""
    grid = PlateGrid(nx=8, x_order=4, ny_per_station=1, stations=5)
    banded, full = PlateModel(PAPER, grid), PlateModel(PAPER, grid, load_bandwidth=math.inf)
    driven = banded.driven_modes
    freq = np.abs(banded._lam.imag)
    np.testing.assert_array_equal(driven, freq <= LOAD_BANDWIDTH)
    assert (~driven).sum() > 0 and full.driven_modes.all()
    U = (np.linspace(0, 0.1, 5), np.full(5, 0.02), np.sin(np.arange(5.0)))
    start = banded.initial_state(ic_filter=None)
    a, b = banded.advance(start, 1e-3, 200, *U), full.advance(start, 1e-3, 200, *U)
    free = banded.advance(start, 1e-3, 200)
    np.testing.assert_array_equal(a.z[~driven], free.z[~driven])
    np.testing.assert_allclose(a.z[driven], b.z[driven], rtol=0, atol=1e-14 * np.abs(b.z).max())
    # the initial-state filter keeps only what is resolved and driven
    filt = banded.initial_state()
    assert not np.any(filt.z[~driven]) and np.any(start.z[~driven])


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, "fast"])
def test_load_bandwidth_is_validated(bad):
    with pytest.raises(ParameterError, match="load_bandwidth"):
        PlateModel(PAPER, PlateGrid(nx=2, x_order=2, ny_per_station=1, stations=5), load_bandwidth=bad)
