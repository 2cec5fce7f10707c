"""The plate's edge traces over the state's support (fmu_plate/edge_traces.py, docs/speed.md section 7).

The traces skip the columns of modes that are zero and that the loads cannot reach. These
tests hold them to the full product over every column: to 1e-14 of the largest trace
(rounding of a 198-term sum against a shorter one), for the supports a run meets.
"""
from __future__ import annotations

import numpy as np
import pytest

from fmu_common.parameters import PlateParameters
from fmu_plate.edge_traces import REACH_RTOL, driven_blocks, plan_traces
from fmu_plate.plate2d import PlateGrid, PlateModel, PlateState

STATIONS = 37


@pytest.fixture(scope="module")
def plant() -> PlateModel:
    return PlateModel(PlateParameters(), PlateGrid(stations=STATIONS), dt_max=1e-3)


def _full_traces(model: PlateModel, z: np.ndarray) -> np.ndarray:
    zr = np.ascontiguousarray(z).view(float)
    return np.matmul(model._W_edge, zr[..., None])[..., 0]


def _loads(seed: int) -> list[np.ndarray]:
    return list(np.random.default_rng(seed).normal(scale=1e-3, size=(3, STATIONS)))


def _assert_traces(model: PlateModel, state: PlateState) -> None:
    full = _full_traces(model, state.z)
    np.testing.assert_allclose(model._edge_traces(state), full, rtol=0, atol=1e-14 * np.abs(full).max())


def test_trigonometric_loads_reach_the_stations_span_only(plant):
    assert plant._reached == slice(0, STATIONS)            # driven_blocks of the load transforms
    u = plant.loads(*_loads(0))
    assert u[:STATIONS].any(axis=1).all()
    assert not u[STATIONS:].any()                          # exactly zero, not rounding
    assert plant._reach[:STATIONS].any(axis=1).all() and not plant._reach[STATIONS:].any()


def test_piecewise_linear_loads_reach_every_block():
    model = PlateModel(PlateParameters(), PlateGrid(stations=STATIONS), dt_max=1e-3, trigonometric_loads=False)
    assert model._reached == slice(0, len(model.blocks))   # every block: the full load transforms
    T = np.abs(model._T_reached).max(axis=(0, 2))
    assert driven_blocks(model._T_reached).all()
    assert T.min() > 1e3 * REACH_RTOL * T.max()             # far from the threshold


@pytest.mark.parametrize("filtered", [True, False])
def test_traces_equal_the_full_product_along_a_loaded_run(plant, filtered):
    state = plant.initial_state(1.0) if filtered else plant.initial_state(1.0, ic_filter=None)
    _assert_traces(plant, state)
    for k in range(5):
        state = plant.step(state, 1e-3, *_loads(k))
        _assert_traces(plant, state)


def test_the_filtered_state_uses_fewer_columns(plant):
    plan = plan_traces(plant._W_edge, plant._reach, plant.initial_state(1.0).z)
    columns = sum(g.W.shape[0] * g.W.shape[2] for g in plan.groups)
    assert columns < 0.6 * plant._W_edge.shape[0] * plant._W_edge.shape[2]


def test_traces_do_not_depend_on_how_the_state_was_reached(plant):
    state = plant.step(plant.initial_state(1.0), 1e-3, *_loads(1))
    again = PlateState(state.t, np.array(state.z))          # a restored copy: support computed anew
    np.testing.assert_array_equal(plant.edge_measurements(state), plant.edge_measurements(again))


def test_a_stepped_state_is_read_only_and_a_changed_copy_gets_its_own_support(plant):
    state = plant.step(plant.initial_state(1.0), 1e-3, *_loads(2))
    with pytest.raises(ValueError):
        state.z[60, 0] = 1e-3
    z = np.array(state.z)
    j = np.flatnonzero(z[60] == 0)[-1]                     # a mode outside the support
    z[60, j] = 1e-3
    _assert_traces(plant, PlateState(state.t, z))
