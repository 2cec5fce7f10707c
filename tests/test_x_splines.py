"""Tests of the spline x-basis (fmu_plate.x_splines) and of the plate built on it (PlateGrid(x_basis="spline"))."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fmu_common.parameters import ParameterError, PlateParameters
from fmu_plate.plate2d import PlateGrid, PlateModel, assemble_reference, newmark_reference
from fmu_plate.x_splines import bspline_basis, open_uniform_knots, x_spline_matrices

REPO = Path(__file__).resolve().parents[1]

PAPER = PlateParameters()


@pytest.mark.parametrize("p", [1, 2, 3, 4, 6])
@pytest.mark.parametrize("n_el", [1, 3, 10])
def test_spline_matrices_integrate_exactly(p, n_el):
    s = x_spline_matrices(n_el, p)
    n = n_el + p
    assert s.nodes.size == n and s.nodes[0] == 0.0 and s.nodes[-1] == 1.0
    assert np.all(np.diff(s.nodes) > 0)
    assert abs(s.M.sum() - 1.0) < 1e-14                      # int 1 = 1
    assert np.abs(s.K.sum(axis=1)).max() < 1e-12              # constants have no derivative
    E = np.zeros((n, n))
    E[0, 0], E[-1, -1] = -1.0, 1.0
    assert np.abs(s.H + s.H.T - E).max() < 1e-13              # integration by parts
    d = min(p, 3)
    c = s.coefficients(s.nodes**d)                            # splines of degree p reproduce x^d
    x = np.linspace(0.0, 1.0, 13)
    assert np.abs(s.interpolation(x) @ c - x**d).max() < 1e-13
    assert abs(c @ s.M @ c - 1.0 / (2 * d + 1)) < 1e-14
    assert abs(c @ s.K @ c - (d * d / (2 * d - 1) if d else 0.0)) < 1e-12
    # open knot vector: the end values are the first and last coefficients
    P = s.interpolation(np.array([0.0, 1.0]))
    assert np.array_equal(P[0], np.eye(n)[0]) and np.array_equal(P[1], np.eye(n)[-1])


def test_spline_basis_derivative_is_the_difference_quotient():
    t = open_uniform_knots(5, 3)
    x = np.linspace(0.013, 0.987, 41)
    h = 1e-6
    B, dB = bspline_basis(t, 3, x)
    fd = (bspline_basis(t, 3, x + h)[0] - bspline_basis(t, 3, x - h)[0]) / (2 * h)
    assert np.abs(dB - fd).max() < 1e-6


def test_grid_validates_the_basis():
    with pytest.raises(ParameterError, match="x_basis"):
        PlateGrid(x_basis="bspline")
    g = PlateGrid(nx=30, x_order=3, x_basis="spline")
    assert g.nx_nodes == 33
    assert g.refined(2) == PlateGrid(nx=60, x_order=3, ny_per_station=6, x_basis="spline")
    assert PlateGrid().nx_nodes == 33 and PlateGrid().x_basis == "lagrange"


def test_fields_round_trip_through_the_coefficients():
    m = PlateModel(PAPER, PlateGrid(nx=9, x_order=3, ny_per_station=1, stations=5, x_basis="spline"))
    rng = np.random.default_rng(2)
    shape = (m.grid.nx_nodes, m.grid.ny + 1)
    f = {k: rng.standard_normal(shape) for k in ("w", "alpha", "beta", "w_t", "alpha_t", "beta_t")}
    for k in ("w", "alpha", "w_t", "alpha_t"):
        f[k][:, [0, -1]] = 0.0    # Dirichlet edges in y
    nf = m.nodal_fields(m.state_from_fields(**f))
    for k, v in f.items():
        np.testing.assert_allclose(getattr(nf, k), v, rtol=0, atol=1e-11)
    np.testing.assert_array_equal(nf.x, m.x_nodes)


@pytest.mark.parametrize("p", [2, 3])
def test_spline_modal_stepper_equals_newmark_with_sparse_lu(p):
    """The block stepper on the spline basis is the Newmark step of the 2-D Galerkin system in coefficients."""
    params = PAPER.replace(theta=0.2, xi=0.5)
    grid = PlateGrid(nx=4, x_order=p, ny_per_station=2, stations=5, x_basis="spline")
    model = PlateModel(params, grid, damping=0.01, trigonometric_loads=False)
    ref = assemble_reference(params, grid, damping=0.01)
    ny = grid.ny
    coef = {k: model.xel.coefficients(v) for k, v in model.paper_initial_fields().items()}
    q0 = np.concatenate([coef["w"][:, 1:ny].ravel(), coef["alpha"][:, 1:ny].ravel(), coef["beta"].ravel()])
    v0 = np.concatenate([coef["w_t"][:, 1:ny].ravel(), coef["alpha_t"][:, 1:ny].ravel(), coef["beta_t"].ravel()])
    U1, U2, U3 = np.array([0.0, 0.3, -0.2, 0.1, 0.0]), np.linspace(0.1, -0.1, 5), np.full(5, 0.05)
    u = np.concatenate([np.interp(model.y_nodes, model.stations, U) for U in (U1, U2, U3)])
    q, v, _ = newmark_reference(ref, q0, v0, 1e-3, 200, u=u)
    state = model.advance(model.initial_state(ic_filter=None), 1e-3, 200, U1, U2, U3)
    nf = model.nodal_fields(state)
    c = {k: model.xel.coefficients(getattr(nf, k)) for k in ("w", "alpha", "beta", "w_t", "alpha_t", "beta_t")}
    qm = np.concatenate([c["w"][:, 1:ny].ravel(), c["alpha"][:, 1:ny].ravel(), c["beta"].ravel()])
    vm = np.concatenate([c["w_t"][:, 1:ny].ravel(), c["alpha_t"][:, 1:ny].ravel(), c["beta_t"].ravel()])
    np.testing.assert_allclose(qm, q, rtol=0, atol=1e-10 * np.abs(q).max())
    np.testing.assert_allclose(vm, v, rtol=0, atol=1e-9 * np.abs(v).max())
    # the edge traces read the end coefficients: the field values at x = 0 and x = 1
    w0 = model.field_outputs(state, np.array([0.0, 1.0]))[0]
    np.testing.assert_allclose(model.edge_output_array(state)[0], w0[0], rtol=0, atol=1e-13)
    np.testing.assert_allclose(model.actuated_edge_output_array(state)[0], w0[1], rtol=0, atol=1e-13)


def test_spline_plate_conserves_energy():
    m = PlateModel(PAPER.replace(theta=0.0, xi=0.0), PlateGrid(nx=12, x_order=3, ny_per_station=1, stations=9,
                                                                x_basis="spline"), damping=0.0)
    s = m.initial_state(ic_filter=None)
    e0 = m.physical_energy(s)
    s = m.advance(s, 1e-3, 2000)
    assert abs(m.physical_energy(s) / e0 - 1.0) < 1e-12


@pytest.mark.slow
def test_spline_floor_benchmark_conserve_section():
    """benchmarks/spline_floor.py --section conserve for the degree-3 plate: docs/model.md section 8."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("spline_floor", REPO / "benchmarks" / "spline_floor.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    drift = bench.section_conserve(["s3"])["s3"]
    assert set(drift) == {"paper raw", "paper filtered", "random fields"}
    assert max(drift.values()) < 1e-12
