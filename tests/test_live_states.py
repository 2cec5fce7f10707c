"""The observer states a mode's inputs reach (fmu_controller/live_states.py, docs/speed.md section 8).

The Schur realization steps only those. The claim they rest on: a state that no live input
reaches stays exactly zero. Checked here against the dense realization, which steps every
state: over a run with random station values (every measurement row non-zero), the states
found dead are exactly zero in it, and each live state moves.
"""
from __future__ import annotations

import numpy as np
import pytest

from fmu_controller.controller import ControllerSettings, PlateControllerCore
from fmu_controller.live_states import ModeCouplings, live_states
from fmu_controller.realization import _split

FAST = dict(N=2, stations=9, observer_nx=16, kernel_dx=0.04, delta=(2.0, 2.0, 2.0), l=(20.0, 20.0, 20.0))


def _live(core: PlateControllerCore) -> list[np.ndarray]:
    return [live_states(_split(of), c, core.settings.control_enabled) for of, c in zip(core.modes, core._couplings)]


@pytest.mark.parametrize("collocated, order", [(True, 2), (True, 3), (False, 2)],
                         ids=["collocated", "collocated-order3", "paper"])
def test_dead_states_stay_zero_in_the_dense_realization(collocated, order):
    core = PlateControllerCore(ControllerSettings(**FAST, collocated=collocated, x1_extrapolation_order=order,
                                                  step_realization="dense"), dt=1e-3)
    live = _live(core)
    assert 0 < live[0].sum() < live[0].size                # mode 0: its sine fields are dead
    assert all(m.all() for m in live[1:])                  # the others: every state
    rng = np.random.default_rng(3)
    moved = np.zeros((len(live), live[0].size), bool)
    core.start(rng.normal(size=(15, 9)))
    for _ in range(30):
        core.step(rng.normal(size=(15, 9)))
        s = core.realization.observer_states()
        moved |= s != 0
        for k, m in enumerate(live):
            assert not s[k][~m].any()
    assert all(moved[k][m].all() for k, m in enumerate(live))


def test_without_control_every_load_is_an_input():
    """Without a law the loads are inputs that may be anything: the reach can only grow."""
    core = PlateControllerCore(ControllerSettings(**FAST, control_enabled=False), dt=1e-3)
    couplings = core._couplings[0]
    open_loop = live_states(_split(core.modes[0]), couplings, control=False)
    closed = live_states(_split(core.modes[0]), couplings, control=True)
    assert open_loop.sum() >= closed.sum() and (open_loop | ~closed).all()


def test_couplings_refuse_wrong_shapes():
    with pytest.raises(ValueError, match="y_from_U"):
        ModeCouplings(np.ones(10, bool), np.ones((6, 3), bool), np.zeros((3, 10), bool))
    with pytest.raises(ValueError, match="live_y"):
        ModeCouplings(np.ones(10), np.ones((10, 3), bool), np.zeros((3, 10), bool))
