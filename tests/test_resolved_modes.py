"""The speed rule of the initial-state filter and the trigonometric station loads (issue 21).

``fmu_plate.resolved_modes`` and ``fmu_plate.station_loads``; the measurements behind them are
``docs/plate_initial_state.md`` section 9.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from fmu_common.parameters import ParameterError, PlateParameters
from fmu_plate.initial import IC_FILTER_CUTOFF, InitialStateSpec
from fmu_plate.plate2d import PlateGrid, PlateModel, _y_symbols
from fmu_plate.resolved_modes import (
    FIRST_RANK,
    check_speed_tolerance,
    continuum_group_velocity,
    family_ranks,
    timoshenko_branches,
    wave_speeds,
)
from fmu_plate.station_loads import station_interpolation
from plate_studies.studies import flow_parameters

PAPER = PlateParameters()


@pytest.fixture(scope="module")
def low_blocks() -> dict[int, PlateModel]:
    """Blocks 0..3 (where the paper's state lives) of the plate at nx = 4, 8, 16; about 2 s."""
    return {nx: PlateModel(PAPER, PlateGrid(nx=nx), blocks=[0, 1, 2, 3]) for nx in (4, 8, 16)}


def _first_unresolved_rank(model: PlateModel, mask: np.ndarray) -> set[int]:
    out = set()
    for b, m in enumerate(model._n_modes):
        fam = model.mode_families[b]
        rank = family_ranks(model.mode_wavenumbers[b], fam)
        for f in np.unique(fam):
            out.add(int(rank[(fam == f) & ~mask[b, :m]].min()))
    return out


def test_continuum_speeds_and_the_y_grid_correction():
    # At kx = 1e4 the lower-order terms shift omega^2 by a part in 1e8 of c^2 kx^2 (rtol 1e-6).
    k = math.pi / PAPER.L
    omega, _ = timoshenko_branches(np.array(1e4), PAPER, k * k, k)
    assert_allclose(omega / 1e4, wave_speeds(PAPER), rtol=1e-6)
    _, vg = continuum_group_velocity(np.array(1e4), np.array(2), PAPER, k * k, k)
    assert_allclose(vg, wave_speeds(PAPER)[2], rtol=1e-6)


def test_the_block_symbols_isolate_the_x_error():
    # In block 72 of the default grid the Q1 y error alone shifts the frequencies by 8 to 16 %;
    # with the block's own y symbols the continuum in x matches the discrete ranks 2, 5 and 8
    # to 1.4e-4 (measured 3e-7 to 1.3e-4), so the rule judges the x grid only.
    model = PlateModel(PAPER, PlateGrid(), blocks=[72])
    mu, kap, sig = (s[72] for s in _y_symbols(model.grid.ny, PAPER.L))
    fam = model.mode_families[0]
    rank = family_ranks(model.mode_wavenumbers[0], fam)
    omega = np.abs(model.eigenvalues[0].imag)
    for f in (0, 2):
        for r in (2, 5, 8):
            j = np.flatnonzero((fam == f) & (rank == r))[0]
            om_c, _ = continuum_group_velocity(np.array(r * math.pi), np.array(f), PAPER, kap / mu, sig / mu)
            assert_allclose(omega[j], om_c, rtol=2e-4)


def test_speed_rule_cuts_at_the_same_wavenumber_on_every_grid(low_blocks):
    # Measured: the first rank off by more than 1 % of the wave speed is 6, 11, 22 at nx = 4, 8, 16
    # in every family of blocks 0..3, i.e. kx = 0.34..0.38 pi N: the rule follows kx h, the
    # discretization's own variable.
    for nx, first in ((4, 6), (8, 11), (16, 22)):
        model = low_blocks[nx]
        assert _first_unresolved_rank(model, model.speed_resolved_modes()) == {first}
        assert first >= FIRST_RANK


@pytest.mark.parametrize("U", [200.0, 300.0])
def test_flow_does_not_change_the_ranks_the_rule_keeps(low_blocks, U):
    # The rule is judged on the conservative plate of the same grid (docs/plate_initial_state.md
    # section 9.1). Judged against the no-flow continuum at U = 300 m/s (xi = 5.0) it kept 17 of
    # the 33 modes per block and removed 87 % of the smooth state's Omega_a, the flutter content.
    flow = PlateModel(flow_parameters(U), PlateGrid(nx=8), blocks=[0, 1, 2, 3])  # the flutter study's plate
    assert _first_unresolved_rank(flow, flow.speed_resolved_modes()) == {11}
    assert flow.speed_resolved_modes().sum(axis=1).tolist() == low_blocks[8].speed_resolved_modes().sum(axis=1).tolist()
    kept = flow.energy(flow.initial_state(smooth=True)) / flow.energy(flow.initial_state(smooth=True, filter_speed_tolerance=math.inf))
    assert_allclose(kept, 1.0, atol=0.02)  # the smooth state is resolved content: the rule removes < 2 %


def test_infinite_tolerance_is_the_wavenumber_filter(low_blocks):
    model = low_blocks[8]
    assert model.speed_resolved_modes(math.inf)[model._kx > 0].all()
    raw = model.initial_state(ic_filter=None)
    before = model.initial_state(filter_speed_tolerance=math.inf)
    keep = model.resolved_modes(IC_FILTER_CUTOFF) & model.driven_modes
    np.testing.assert_array_equal(before.z, np.where(keep, raw.z, 0.0))
    # the default drops more: ranks 11..23, 1.8 % of the mechanical energy (measured 5.2628e-3 ->
    # 5.1684e-3; 1.0e-2 relative tolerance on the removed part)
    after = model.initial_state()
    removed = 1.0 - model.physical_energy(after) / model.physical_energy(raw)
    assert_allclose(removed, 1.0 - 5.1684e-3 / 5.2628e-3, rtol=1e-2)


@pytest.mark.parametrize("bad", [0.0, -0.01, math.nan, "tight"])
def test_speed_tolerance_is_validated(bad):
    with pytest.raises(ParameterError, match="ic_filter_speed_tolerance"):
        check_speed_tolerance(bad)
    with pytest.raises(ParameterError, match="ic_filter_speed_tolerance"):
        InitialStateSpec(filter_speed_tolerance=bad)


@pytest.mark.parametrize("stations, per", [(5, 1), (9, 3), (37, 3)])
def test_trigonometric_interpolation_reproduces_sampled_modes(stations, per):
    # A sampled sin(n pi y/L), n = 1..Ns-2, or cos(n pi y/L), n = 0..Ns-1, is the unique
    # trigonometric sum with those samples: its nodal values are the mode's (to rounding, 1e-13).
    I_sin, I_cos = station_interpolation(per, stations, trigonometric=True)
    M = stations - 1
    y = np.arange(per * M + 1) / (per * M)
    j = np.arange(stations) / M
    for n in range(1, M):
        assert_allclose(I_sin @ np.sin(n * np.pi * j), np.sin(n * np.pi * y), rtol=0, atol=1e-13)
    for n in range(M + 1):
        assert_allclose(I_cos @ np.cos(n * np.pi * j), np.cos(n * np.pi * y), rtol=0, atol=1e-13)
    # and at the stations themselves they interpolate (the sine map ignores the end stations)
    u = np.random.default_rng(0).normal(size=stations)
    assert_allclose((I_cos @ u)[::per], u, rtol=0, atol=1e-12)
    u[[0, -1]] = 0.0
    assert_allclose((I_sin @ u)[::per], u, rtol=0, atol=1e-12)


def test_linear_interpolation_is_the_plate_before_issue_21():
    I_sin, I_cos = station_interpolation(3, 5, trigonometric=False)
    np.testing.assert_array_equal(I_sin, I_cos)
    assert_allclose(I_sin[:4, :2], [[1, 0], [2 / 3, 1 / 3], [1 / 3, 2 / 3], [0, 1]], rtol=0, atol=1e-15)


def test_trigonometric_loads_is_validated():
    with pytest.raises(ParameterError, match="trigonometric_loads"):
        PlateModel(PAPER, PlateGrid(nx=2, x_order=2, ny_per_station=1, stations=5), trigonometric_loads="yes")
