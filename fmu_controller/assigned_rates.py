"""What decay rate the controller's realization assigns: the cap map's numbers, and the warning.

The collocated output feedback on its uniform observer grid assigns delta to 10 % only up to a
cap set by the observer grid's own waves (5 to 6 cells per wavelength); above it the loop's
slowest content decays at about the cap, whatever delta asks. The numbers are measured by
``python benchmarks/robustness.py --cap [--observer-nx 100]`` (``verification/cap_map.py``) and
stated in ``docs/robustness_remedies.md`` section 6. The plate is finer than any observer, so
the cap used is the worst over n = 0..3 on modal plants 2x and 4x finer than the observer,
with the loop sampled at 1 ms, for each extrapolation order of the edge terms (section 7).
"""
from __future__ import annotations

__all__ = ["ASSIGNED_DELTA_CAP", "assigned_cap", "rate_warning"]

#: Largest delta assigned to 10 % by the collocated design, by (observer cells, extrapolation
#: order of the edge terms), measured as above; orders 2 and 3 only (the held edge terms, order
#: 1, were not put on the cap map: they assign less, ``docs/robustness_remedies.md`` section 7).
ASSIGNED_DELTA_CAP: dict[tuple[int, int], float] = {(50, 2): 1.5, (100, 2): 1.5, (50, 3): 1.5, (100, 3): 2.0}


def assigned_cap(observer_nx: int, order: int = 2) -> float | None:
    """The cap for ``observer_nx`` cells and extrapolation ``order``: that of the largest measured
    grid not finer (None below 50 cells or for an order not on the map).

    A finer observer assigns at least as much (measured: 1.5 at 50 and at 100 cells in the loop
    sampled at 1 ms with order 2, 1.5 and 2 with order 3, ``docs/robustness_remedies.md``
    sections 6 and 7), so the measured coarser grid's cap is a safe statement.
    """
    measured = [nx for nx, o in ASSIGNED_DELTA_CAP if o == order and nx <= observer_nx]
    return ASSIGNED_DELTA_CAP[(max(measured), order)] if measured else None


def rate_warning(delta: tuple[float, ...], observer_nx: int, collocated: bool, order: int = 2) -> str | None:
    """The warning to log at initialization when ``delta`` exceeds what the design assigns, else None.

    ``order`` is the controller's ``x1_extrapolation_order``.
    """
    if not collocated:
        return None  # the paper's design: docs/collocated.md section 1 (it does not converge on this plate)
    cap, top = assigned_cap(observer_nx, order), max(delta)
    if cap is None:
        return (f"observer_nx = {observer_nx}, x1_extrapolation_order = {order}: the decay rate this "
                f"realization assigns was not measured (docs/robustness_remedies.md, sections 6 and 7); "
                f"delta = {top:g} may not be reached")
    if top <= cap:
        return None
    return (f"delta = {top:g} exceeds what the collocated design assigns on {observer_nx} observer cells: "
            f"delta is assigned to 10 % only up to about {cap:g} (the observer grid's cap, "
            f"docs/robustness_remedies.md sections 6 and 7). Expect the slowest content to decay no faster "
            f"than about {cap:g} /s in amplitude, not {min(delta):g}, and a larger delta can be slower (1.1 /s "
            f"at delta = 5 on a modal plant twice finer than 50 observer cells); through both FMUs from the "
            f"smooth state delta = 5 gave an energy rate of 3.1 against the designed 10 "
            f"(docs/studies/README.md). At 1 ms the cap is 1.5 at 50 and 100 cells with "
            f"x1_extrapolation_order = 2, and 1.5 at 50 and 2 at 100 cells with order 3")
