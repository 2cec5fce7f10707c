"""The sampled loop on the non-dissipative plant with ordering delay (docs/collocated.md, section 9).

Plant: the degree-4 finite-element mode of 12 elements (48 node intervals, the resolution of
the 50-cell observer), exact zero-order hold at 1 ms; n = 1, delta = 1, l = 20,
``x1_extrapolation = 0.5``. The fixture ``loop`` drives every mode of the plant (the mechanism
of sections 9.2 to 9.6); ``banded`` drives only the load band, as the plate FMU does by
default (section 9.7). The bounds sit between the measured values of section 9 and the
thresholds that matter, so a change of mechanism fails them.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from fmu_common.parameters import PlateParameters
from fmu_controller.controller import ControllerSettings
from fmu_plate.load_band import LOAD_BANDWIDTH
from verification.edge_plant import EdgePlantSpec, FEMEdgePlant
from verification.spectra import (SpectrumCase, controller_step, delayed_sampled_loop, output_feedback,
                                  worst_eigenvalue)
from verification.x1_rolloff import rolloff_step
from fmu_controller.output_feedback import OutputFeedback

DT = 1e-3


@pytest.fixture(scope="module")
def loop():
    """The collocated feedback (n = 1, delta = 1, observer 50, c = 0.5) and the 12-element plant."""
    of = output_feedback(PlateParameters(), SpectrumCase("collocated", 1, 1.0, 50, 50))
    of = OutputFeedback(of.observer, of.Kz, of.Ky, of.Kx, 0.5)
    of.observer.discretize(DT, of.observer.hold)
    of._build_step()
    return of, FEMEdgePlant(PlateParameters(), 1, EdgePlantSpec(12, load_bandwidth=math.inf))


@pytest.fixture(scope="module")
def banded(loop):
    """The same feedback on the same plant with the plate FMU's default load band."""
    return loop[0], FEMEdgePlant(PlateParameters(), 1, EdgePlantSpec(12))


def growth(loop, delay: int, wc: float = math.inf) -> tuple[float, float]:
    of, plant = loop
    T = delayed_sampled_loop(rolloff_step(of, wc), plant, DT, delay)
    return worst_eigenvalue(np.linalg.eigvals(T), DT)


def test_edge_plant_open_loop_grows_at_the_plates_rate(loop):
    # docs/model.md, section 2.4: theta/(2 eps) = 0.0095 (FEM 0.009500 at 10..40 elements);
    # the exact step keeps it to rounding, 1e-3 relative allows the coarse grid's 1e-6 shift
    g = loop[1].open_loop_abscissa(DT)
    np.testing.assert_allclose(g, 0.0095, rtol=1e-3)


def test_trapezoidal_plant_conserves_energy_without_flow():
    # theta = xi = 0: the Cayley map of a conservative system is unitary in the energy
    # norm, so every |mu| = 1 to rounding (1e-9 allows the dense solve's error)
    p = PlateParameters().replace(theta=0.0, xi=0.0)
    Phi, _ = FEMEdgePlant(p, 1, EdgePlantSpec(12, time="trapezoid")).propagator(DT)
    np.testing.assert_allclose(np.abs(np.linalg.eigvals(Phi)), 1.0, atol=1e-9)


def test_infinite_corner_is_the_collocated_step(loop):
    of = loop[0]
    a, b = controller_step(of), rolloff_step(of, math.inf)
    # the same products in another order: equal to rounding of the largest gain
    np.testing.assert_allclose(b[0], a[0], rtol=0, atol=1e-12 * np.abs(a[0]).max())
    np.testing.assert_allclose(b[1], a[1], rtol=0, atol=1e-12 * np.abs(a[1]).max())


def test_gauss_seidel_grows_no_faster_than_the_open_plate(loop):
    g, _ = growth(loop, 0)
    assert g < 0.0105          # measured -0.0021 (135 rad/s)


@pytest.mark.parametrize("delay, floor", [(1, 10.0), (2, 50.0)])
def test_one_or_two_steps_of_delay_blow_the_collocated_law_up(loop, delay, floor):
    # measured +22.3 /s at 881 rad/s (Jacobi) and +127.5 /s at 705 rad/s: a mode at the edge x = 1
    g, f = growth(loop, delay)
    assert g > floor and f > 500.0


@pytest.mark.parametrize("delay", [1, 2])
def test_the_estimate_in_the_law_leaves_a_slow_growth_only(loop, delay):
    # measured +0.088 / +0.100 /s at 141 rad/s: no fast blow-up, but above the 0.05 bound
    g, f = growth(loop, delay, wc=0.0)
    assert 0.05 < g < 0.2 and 100.0 < f < 200.0


def test_edge_plant_defaults_to_the_plate_fmus_load_band():
    assert EdgePlantSpec(12).load_bandwidth == LOAD_BANDWIDTH


@pytest.mark.parametrize("delay", [0, 1, 2])
def test_the_load_band_keeps_delayed_loops_at_the_open_plates_rate(banded, delay):
    # measured +0.0000 /s for delay 0, 1, 2 (section 9.7); the moonshot is 0.0105,
    # about the open plate's 0.0095: no mode may grow faster than the open plate
    g, _ = growth(banded, delay)
    assert g < 0.0105


def test_driven_modes_outside_the_band_keep_their_open_loop_step(banded):
    # the projector commutes with the plant: the loads reach no mode above the band, and the
    # modes inside it exactly as without the band (1e-9 of the largest gain: the eigenbasis solve)
    plant = banded[1]
    full = FEMEdgePlant(PlateParameters(), 1, EdgePlantSpec(12, load_bandwidth=math.inf))
    P = plant.driven_projector
    np.testing.assert_allclose(P @ P, P, rtol=0, atol=1e-9)
    _, gam = plant.propagator(DT)
    _, gam_full = full.propagator(DT)
    np.testing.assert_allclose(gam, P @ gam_full, rtol=0, atol=1e-9 * np.abs(gam_full).max())


def test_the_band_is_stable_with_two_steps_of_delay_on_the_twice_finer_plant():
    # docs/collocated.md section 9.7: delta = 5, 25 elements, two steps of delay, the linear
    # extrapolation: +0.0061 /s with the 300 rad/s band, +27.8 /s (604 rad/s) with 400 rad/s;
    # the bound separates the two
    from verification.delay_sweep import DelayCase, delay_growth

    g, _ = delay_growth(DelayCase(n=1, delta=5.0, nel=25, delay=2, x1_extrapolation_order=2))
    assert g < 0.0105
    g400, f400 = delay_growth(DelayCase(n=1, delta=5.0, nel=25, delay=2, load_bandwidth=400.0,
                                        x1_extrapolation_order=2))
    assert g400 > 10.0 and f400 > 500.0


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0, 1, 2])
def test_the_quadratic_extrapolation_keeps_the_band_at_the_open_plates_rate(delay):
    # docs/robustness_remedies.md section 7: order 3, delta = 5, on the 2x plant with the
    # 300 rad/s band (measured at most +0.0059 /s)
    from verification.delay_sweep import DelayCase, delay_growth

    g, _ = delay_growth(DelayCase(n=1, delta=5.0, nel=25, delay=delay, x1_extrapolation_order=3))
    assert g < 0.0105
