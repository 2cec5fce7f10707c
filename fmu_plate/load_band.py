"""Which of the plate's eigenmodes the boundary loads drive: the load band.

The plate steps each eigenmode of each x-block exactly decoupled
(:class:`fmu_plate.plate2d.PlateModel`), so the loads at x = 1 can be restricted to a set of
modes by zeroing the others' input gains, with nothing else changed: a mode outside the set
evolves as on the unloaded (open) plate, a mode inside it receives exactly the forcing it
receives without the restriction.

The set is the modes with frequency ``|Im lambda| <= load_bandwidth``. Why
(``docs/model.md`` section 7, measured in ``docs/collocated.md`` section 9.7): a sampled loop
holds each load for a communication step and, in hosts that step both FMUs from the values
exchanged at the step's start (Jacobi, libcosim), computes it from a sample one step older.
The collocated law feeds the measured actuated edge back as an impedance-matched damper; on
the finite-element plate the content it then drives above a few hundred rad/s is edge-local
(the last element's twist) and grows at tens to hundreds per second with one or two steps of
delay. Modes above the band keep the open plate's dynamics, so nothing grows faster than the
open plate's 0.0095 /s there. At the default grid (``nx = 8``, highest mode 361 rad/s) 4.4 %
of the eigenmodes lie above the band, at ``nx = 16`` 12.9 % and at ``nx = 32`` 35.5 %.
"""
from __future__ import annotations

import numpy as np

from fmu_common.parameters import check_positive_or_inf

__all__ = ["LOAD_BANDWIDTH", "check_load_bandwidth", "driven_modes"]

#: Default band [rad/s]. Chosen by measurement (``docs/collocated.md`` section 9.7): the
#: sampled loop at 1 ms with up to two steps of delay is stable on every plant of the sweep
#: with 300 rad/s; 400 rad/s lets a mode of the 2x plant grow at +27.8 /s with two steps.
LOAD_BANDWIDTH = 300.0


def check_load_bandwidth(value: float) -> float:
    """``value`` as a float, if positive (``inf``: every mode is driven); else ParameterError."""
    return check_positive_or_inf("load_bandwidth", value, "rad/s", "drives every mode")


def driven_modes(lam: np.ndarray, bandwidth: float) -> np.ndarray:
    """Mask of the eigenvalues ``lam`` [1/s] whose frequency is within ``bandwidth`` [rad/s]."""
    return np.abs(np.asarray(lam).imag) <= check_load_bandwidth(bandwidth)
