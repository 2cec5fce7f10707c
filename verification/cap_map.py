"""The cap map: the largest decay rate delta a realization assigns to 10 % (``docs/robustness_remedies.md``).

For one realization of the output feedback (today: the collocated design on the observer's
uniform grid of ``observer_nx`` cells), one Fourier mode ``n`` and a modal plant ``factor``
times finer than the observer (:class:`verification.modal_sim.RiemannPlant`), the rates
:data:`CAP_DELTAS` are tried in increasing order; delta is *assigned* when the loop's slowest
eigenvalue decays at ``0.9 delta`` or faster. The cap is the largest delta assigned before the
first miss; the miss's eigenvalue gives the mechanism.

Two loops: ``"continuous"`` (:func:`verification.spectra.closed_loop_abscissa`) and
``"sampled"`` at ``dt`` with Gauss-Seidel ordering and the controller's ``x1_extrapolation``
(:func:`verification.spectra.sampled_abscissa`), with the edge terms extrapolated by a
polynomial through ``x1_extrapolation_order`` samples (:mod:`fmu_controller.edge_extrapolation`;
the continuous loop has no hold, and the order does not enter it).

The mechanism is named from the capping eigenvalue's frequency ``omega``: with the slowest
characteristic speed ``1/sqrt(eps)``, its wavelength spans ``2 pi / (omega sqrt(eps))``
observer cells per unit length times ``observer_nx``. At 10 cells or fewer it is the observer
grid's own wave (the cap of ``docs/collocated.md`` section 6); otherwise, in the sampled loop
when the continuous one assigns the same delta, the hold.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from fmu_common.parameters import PlateParameters
from verification.spectra import SpectrumCase, closed_loop_abscissa, sampled_abscissa

__all__ = ["CAP_DELTAS", "CapCase", "cap_row", "cells_per_wavelength"]

#: Rates tried, in increasing order.
CAP_DELTAS = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0)
#: A wave at or below this many observer cells per wavelength is the grid's own.
GRID_SCALE_CELLS = 10.0
LOOPS = ("continuous", "sampled")


@dataclass(frozen=True)
class CapCase:
    """One row of the cap map.

    Parameters
    ----------
    n : int
        Fourier mode.
    observer_nx : int
        Observer cells.
    factor : int
        Plant cells over observer cells.
    loop : {"continuous", "sampled"}
        The loop (module docstring).
    realization : str
        The output feedback's realization (only ``"collocated-uniform"`` exists).
    x1_extrapolation_order : int or None
        Sampled loop: the law's extrapolation of its edge terms (None: the controller's default).
    dt : float
        Sample time of the sampled loop [s].
    l : float
        Observer gain.
    """

    n: int
    observer_nx: int = 50
    factor: int = 2
    loop: str = "continuous"
    realization: str = "collocated-uniform"
    dt: float = 1e-3
    l: float = 20.0
    x1_extrapolation_order: int | None = None

    def __post_init__(self) -> None:
        if self.loop not in LOOPS:
            raise ValueError(f"loop = {self.loop!r} must be one of {LOOPS}")
        if self.realization != "collocated-uniform":
            raise ValueError(f"realization = {self.realization!r}: only 'collocated-uniform' exists")
        if self.factor < 1 or self.observer_nx < 8:
            raise ValueError(f"factor = {self.factor!r} must be >= 1 and observer_nx = {self.observer_nx!r} >= 8")


def cells_per_wavelength(omega: float, observer_nx: int, params: PlateParameters | None = None) -> float:
    """Observer cells per wavelength of a wave of frequency ``omega`` at the slowest speed ``1/sqrt(eps)``."""
    params = PlateParameters() if params is None else params
    if omega <= 0.0:
        return math.inf
    return 2.0 * math.pi / (omega * math.sqrt(params.eps)) * observer_nx


def _rate(case: CapCase, delta: float) -> tuple[float, float]:
    sc = SpectrumCase("collocated", case.n, delta, case.observer_nx, case.factor * case.observer_nx, case.l)
    if case.loop == "continuous":
        return closed_loop_abscissa(sc)
    return sampled_abscissa(sc, case.dt, x1_extrapolation_order=case.x1_extrapolation_order)


def cap_row(case: CapCase) -> dict:
    """The cap of ``case`` and its first miss (rate, frequency, cells per wavelength, mechanism)."""
    row = asdict(case) | {"cap": 0.0, "rates": {}}
    for delta in CAP_DELTAS:
        rate, omega = _rate(case, delta)
        row["rates"][str(delta)] = rate
        if rate <= -0.9 * delta:
            row["cap"] = delta
            continue
        cells = cells_per_wavelength(omega, case.observer_nx)
        row |= {"miss_delta": delta, "miss_rate": rate, "miss_frequency": omega, "cells_per_wavelength": cells,
                "mechanism": "observer grid-scale wave" if cells <= GRID_SCALE_CELLS else
                ("the hold (sampled loop)" if case.loop == "sampled" else "resolved wave")}
        break
    return row
