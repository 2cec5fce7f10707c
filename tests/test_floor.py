"""Tests of the floor study's analysis tools (verification.floor, docs/plate_initial_state.md section 8)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from fmu_common.parameters import ParameterError, PlateParameters
from fmu_plate.plate2d import PlateGrid, PlateModel, PlateState
from verification.floor import (
    BRANCHES,
    FloorCase,
    branch_dispersion,
    branch_energies,
    continuum_group_velocity,
    energy_breakdown,
    experiment_plant,
    fmu_energy,
    load_transfer,
    mode_families,
    run_case,
    timoshenko_branches,
)

PAPER = PlateParameters()


@pytest.fixture(scope="module")
def full_plate() -> PlateModel:
    """The default plate with every block (the loads reach them all); about 3 s to set up."""
    return PlateModel(PAPER, PlateGrid(), dt_max=1e-3)


def test_continuum_speeds_at_high_wavenumber():
    # At kx = 1e4 the lower-order terms (a/eps, k^2) shift omega^2 by a part in 1e8 of c^2 kx^2,
    # so omega/kx equals the three speeds to well within rtol 1e-6.
    omega, family = timoshenko_branches(1e4, 1, PAPER)
    assert_allclose(omega / 1e4, [1 / math.sqrt(PAPER.eps), 1 / math.sqrt(PAPER.mu1), 1 / math.sqrt(PAPER.mu2)],
                    rtol=1e-6)
    assert family.tolist() == [0, 1, 2]
    _, vg = continuum_group_velocity(1e4, 1, 2, PAPER)
    assert_allclose(vg, 1 / math.sqrt(PAPER.mu2), rtol=1e-6)


def test_rank_wavenumbers_match_the_continuum_where_the_grid_resolves():
    # Quartic elements at kx <= 0.25 pi N are accurate to 6e-7 in frequency
    # (docs/plate_initial_state.md section 2). What remains is the rank's own error: the
    # free edges couple w and alpha (the shear term), so a finite plate's mode is not one
    # plane wave; measured, it shifts ranks 2..8 by up to 3.5e-3 (section 8). rtol 5e-3
    # still fails a rank off by one, which moves kx, and so omega, by 1/m >= 12 %.
    model = PlateModel(PAPER, PlateGrid(), dt_max=1e-3, blocks=[1])
    fam = mode_families(model, 0)
    assert np.bincount(fam).tolist() == [33, 33, 33]  # N + 1 nodes per field
    kx_rank, _ = branch_dispersion(model, 0)
    omega = np.abs(model.eigenvalues[0].imag)
    picked = np.flatnonzero((kx_rank >= 1.5 * math.pi) & (kx_rank <= 8.5 * math.pi))
    assert picked.size == 21  # ranks 2..8 of the three families
    for j in picked:
        om_c, _ = continuum_group_velocity(kx_rank[j], 1, int(fam[j]), PAPER)
        assert_allclose(omega[j], om_c, rtol=5e-3)


def test_block_shares_add_up_and_branches_cover_the_state(full_plate):
    state = full_plate.initial_state(ic_filter=None)  # the raw paper state: every branch is occupied
    where = energy_breakdown(full_plate, state, blocks=len(full_plate.blocks))
    # the blocks are orthogonal in Omega_a, so their shares add up to 1 to rounding
    assert_allclose(sum(b["share"] for b in where["blocks"]), 1.0, rtol=1e-12)
    outlier_only = (full_plate.filter_state(state, 2.0, math.inf).z
                    - full_plate.filter_state(state, 0.9, math.inf).z)  # the wavenumber cutoff alone
    e = branch_energies(full_plate, PlateState(0.0, outlier_only))
    assert_allclose(e["outlier"], full_plate.energy(PlateState(0.0, outlier_only)), rtol=1e-12)
    assert e["acoustic top"] == 0.0 and e["acoustic low"] == 0.0
    assert set(where["branches"]) == set(BRANCHES)


def test_linear_station_loads_alias_onto_72_plus_minus_n(full_plate):
    # On 36 station intervals, sin((72 -+ n) pi j/36) = -+ sin(n pi j/36): the piecewise-linear
    # interpolant's error lands on the blocks 72 -+ n of the 108-element grid.
    linear = experiment_plant(full_plate, trigonometric_loads=False)
    rows = {(r["n"], r["load"]): r for r in load_transfer(linear)}
    for n in (1, 2, 3):
        r = rows[(n, "U1")]
        assert set(r["largest_beyond_N"][:2]) == {72 - n, 72 + n}
        assert 0.0 < r["beyond_N"] < 1e-5
        assert_allclose(r["own"] + r["beyond_N"], 1.0, rtol=1e-12)


def test_trigonometric_station_loads_reach_only_the_controlled_mode(full_plate):
    # A sampled sine or cosine is one transform vector of the Q1 y grid, so the plate's default
    # loads put the controller's mode n on block n alone; measured 6e-29 elsewhere (rounding of
    # squared shares), bound 1e-24.
    for r in load_transfer(full_plate):
        assert r["beyond_N"] < 1e-24 and r["own"] > 1.0 - 1e-12


def test_experiment_plant_restricts_the_loads(full_plate):
    u = np.sin(3 * np.pi * np.arange(37) / 36)
    rest = full_plate.rest_state()
    built = full_plate.step(rest, 1e-3, u, None, None).z
    blocks = experiment_plant(full_plate, "controlled-blocks").step(rest, 1e-3, u, None, None).z
    resolved = experiment_plant(full_plate, "resolved-modes").step(rest, 1e-3, u, None, None).z
    far = full_plate.blocks > 3
    assert np.abs(built[far]).max() > 0.0 and not blocks[far].any()
    assert_allclose(blocks[~far], built[~far], rtol=0, atol=0)  # the same products on the kept blocks
    outlier = ~full_plate.resolved_modes(0.9)
    assert np.abs(built[outlier]).max() > 0.0 and not resolved[outlier].any()
    speed = experiment_plant(full_plate, "speed-resolved").step(rest, 1e-3, u, None, None).z
    slow = ~full_plate.speed_resolved_modes()
    assert np.abs(built[slow]).max() > 0.0 and not speed[slow].any()
    with pytest.raises(ParameterError, match="loads"):
        experiment_plant(full_plate, "everywhere")


def test_floor_case_validates():
    with pytest.raises(ParameterError, match="loads"):
        FloorCase(loads="nowhere")
    with pytest.raises(ParameterError, match="substeps"):
        FloorCase(substeps=0)
    with pytest.raises(ParameterError, match="delta"):
        FloorCase(delta=-1.0)
    with pytest.raises(ParameterError, match="speed_tolerance"):
        FloorCase(speed_tolerance=0.0)
    with pytest.raises(ParameterError, match="trigonometric_loads"):
        FloorCase(trigonometric_loads=1)


@pytest.mark.slow
def test_in_process_run_is_the_fmu_run(full_plate, project_fmus):
    # The same numerics in the same process: the study's in-process projection describes the
    # FMU run only if the energies agree; the documented run agrees to rounding (rtol 1e-9).
    case = FloorCase(stop=0.5)
    run = run_case(case, full_plate)
    assert_allclose(fmu_energy(case, str(project_fmus["ElasticPlate"].parent)), run["energy"], rtol=1e-9)
    # the free part is the initial state carried without loads; the loads changed the state
    assert np.abs(run["state"].z - run["free"].z).max() > 0.0
