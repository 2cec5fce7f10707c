"""The 2-D plate (its own FEM) against the modal Riemann model (issue 4: agreement with the modal model).

Two independent discretizations of the same plate: the plate projected on the
Fourier modes in y must follow the 1-D modal simulations from the same initial
state, open loop.
"""
from __future__ import annotations

import numpy as np
import pytest

from fmu_controller.controller import plate_energy
from verification.modal_sim import RiemannPlant, paper_initial_state
from fmu_controller.riemann import RiemannModel
from fmu_common import PlateParameters
from fmu_plate.plate2d import PlateGrid, PlateModel

P = PlateParameters()
MODES = [0, 1, 2, 3]


def _modal_fields_at(t_end: float, nx: int = 200, every: float | None = None):
    """ModalFields of every mode at ``t_end`` (or at each multiple of ``every``), open loop."""
    out = {}
    for n in MODES:
        plant = RiemannPlant(RiemannModel(P, n), nx=nx, input="physical")
        dt = every if every is not None else t_end
        res = plant.simulate(paper_initial_state(plant.model, nx), t_end, dt)
        out[n] = (res.t, [res.fields(k) for k in range(len(res.t))])
    return out


def _edge_amplitudes_modal(fields: dict) -> np.ndarray:
    """[w_1..3, alpha_1..3, beta_0..3] at x = 0, last time, as the plate reports them."""
    last = {n: fields[n][1][-1] for n in MODES}
    return np.array([last[n].w[0] for n in (1, 2, 3)] + [last[n].alpha[0] for n in (1, 2, 3)]
                    + [last[n].beta[0] for n in MODES])


def _edge_amplitudes_plate(grid: PlateGrid, t_end: float) -> np.ndarray:
    model = PlateModel(P, grid, dt_max=1e-3, blocks=[0, 1, 2, 3])
    # the raw sampled paper state, as the modal reference starts from it (the default filter changes
    # the edge observables by about 1 %, docs/plate_initial_state.md section 5)
    return model.free_edge_amplitudes(model.step(model.initial_state(ic_filter=None), t_end))


@pytest.fixture(scope="module")
def modal_reference():
    return _edge_amplitudes_modal(_modal_fields_at(10.0))


@pytest.mark.slow
def test_projected_plate_matches_the_modal_model_at_t10(modal_reference):
    a = _edge_amplitudes_plate(PlateGrid(), 10.0)
    rel = np.linalg.norm(a - modal_reference) / np.linalg.norm(modal_reference)
    assert rel <= 1e-2, rel


@pytest.mark.slow
def test_difference_falls_under_refinement(modal_reference):
    """Refining the plate in x (elements 2, 4, 8) the difference falls; the fitted order is stated.

    The paper's initial state breaks the edge conditions and launches fronts, so the
    order is low (about 1, the modal reference itself is first order with fronts);
    the check is that it falls at a positive rate down to the reference's accuracy.
    """
    errs = []
    nxs = [2, 4, 8]
    for nx in nxs:
        a = _edge_amplitudes_plate(PlateGrid(nx=nx), 10.0)
        errs.append(np.linalg.norm(a - modal_reference) / np.linalg.norm(modal_reference))
    order = -np.polyfit(np.log(nxs), np.log(errs), 1)[0]
    assert errs[0] > errs[1] > errs[2], errs
    assert order > 0.8, (order, errs)


def _modal_energy(fields_n: dict) -> np.ndarray:
    """Omega_a of the modal states at each sample (Parseval, the controller's formula)."""
    steps = len(fields_n[0][1])
    return np.array([plate_energy([fields_n[n][1][k] for n in MODES], P.L) for k in range(steps)])


@pytest.mark.slow
def test_energy_over_60_s_matches_the_modal_energy():
    fields = _modal_fields_at(60.0, nx=100, every=1.0)
    t = fields[0][0]
    Em = _modal_energy(fields)
    model = PlateModel(P, PlateGrid(), dt_max=1e-3, blocks=[0, 1, 2, 3])
    s = model.initial_state(ic_filter=None)  # the modal reference's state (see _edge_amplitudes_plate)
    Ep = [model.energy(s)]
    for _ in range(len(t) - 1):
        s = model.step(s, 1.0)
        Ep.append(model.energy(s))
    Ep = np.array(Ep)
    assert Ep[0] == pytest.approx(Em[0], rel=5e-2)
    np.testing.assert_allclose(Ep, Em, rtol=5e-2)
    # it grows, but no faster than twice the largest modal growth rate (0.0095 /s, docs/model.md, section 2.4)
    rate = np.polyfit(t, np.log(Ep), 1)[0]
    top = max(RiemannPlant(RiemannModel(P, n), nx=100, input="physical").spectrum()[0].real for n in (1, 2, 3))
    assert Ep[-1] > Ep[0]
    assert rate <= 2 * top, (rate, top)
