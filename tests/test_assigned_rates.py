"""The cap map's numbers in the controller and the warning it logs (fmu_controller/assigned_rates.py)."""
from __future__ import annotations

import pytest

from fmu_controller.assigned_rates import ASSIGNED_DELTA_CAP, assigned_cap, rate_warning
from fmu_controller.controller import ControllerSettings


def test_caps_are_the_measured_ones_and_grow_with_the_grid():
    # docs/robustness_remedies.md sections 6 and 7: worst of n = 0..3 on plants 2x and 4x, sampled at 1 ms
    assert ASSIGNED_DELTA_CAP == {(50, 2): 1.5, (100, 2): 1.5, (50, 3): 1.5, (100, 3): 2.0}
    for order in (2, 3):
        caps = [ASSIGNED_DELTA_CAP[k] for k in sorted(ASSIGNED_DELTA_CAP) if k[1] == order]
        assert caps == sorted(caps)


@pytest.mark.parametrize("nx, order, cap", [(50, 2, 1.5), (75, 2, 1.5), (200, 2, 1.5), (49, 2, None),
                                            (75, 3, 1.5), (200, 3, 2.0), (100, 1, None)])
def test_cap_of_an_unmeasured_grid_is_the_coarser_measured_one(nx, order, cap):
    assert assigned_cap(nx, order) == cap


def test_the_default_delta_is_warned_about_with_what_the_user_gets():
    s = ControllerSettings()
    msg = rate_warning(s.delta, s.observer_nx, s.collocated)
    assert msg is not None and "delta = 5 exceeds" in msg and "about 1.5 /s" in msg and "energy rate of 3.1" in msg


@pytest.mark.parametrize("delta, nx, collocated", [((1.0,) * 3, 50, True), ((1.5, 1.5, 1.5), 50, True),
                                                   ((5.0,) * 3, 50, False)])
def test_no_warning_within_the_cap_or_for_the_papers_design(delta, nx, collocated):
    assert rate_warning(delta, nx, collocated) is None


def test_an_unmeasured_grid_or_order_says_so():
    assert "was not measured" in rate_warning((5.0,) * 3, 20, True)
    assert "x1_extrapolation_order = 1" in rate_warning((5.0,) * 3, 50, True, order=1)


def test_the_third_order_on_100_cells_is_warned_about_its_own_cap():
    assert rate_warning((2.0,) * 3, 100, True, order=3) is None
    assert "about 2 /s" in rate_warning((5.0,) * 3, 100, True, order=3)
