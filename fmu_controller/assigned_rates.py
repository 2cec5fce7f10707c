"""What decay rate the controller's realization assigns: the cap map's numbers, and the warning.

The collocated output feedback on its uniform observer grid assigns delta to 10 % only up to a
cap set by the observer grid's own waves (5 to 6 cells per wavelength); above it the loop's
slowest content decays at about the cap, whatever delta asks. The numbers are measured by
``python benchmarks/robustness.py --cap [--observer-nx 100]`` (``verification/cap_map.py``) and
stated in ``docs/robustness_remedies.md`` section 6. The plate is finer than any observer, so
the cap used is the worst over n = 0..3 on modal plants 2x and 4x finer than the observer,
with the loop sampled at 1 ms.
"""
from __future__ import annotations

__all__ = ["ASSIGNED_DELTA_CAP", "assigned_cap", "rate_warning"]

#: Largest delta assigned to 10 % by the collocated design, by observer cells (measured, above).
ASSIGNED_DELTA_CAP: dict[int, float] = {50: 1.5, 100: 1.5}


def assigned_cap(observer_nx: int) -> float | None:
    """The cap for ``observer_nx`` cells: that of the largest measured grid not finer (None below 50).

    A finer observer assigns at least as much (measured: 1.5 at 50 and at 100 cells in the loop
    sampled at 1 ms, 1.5 and 2 in the continuous one, ``docs/robustness_remedies.md`` section 6),
    so the measured coarser grid's cap is a safe statement.
    """
    measured = [nx for nx in ASSIGNED_DELTA_CAP if nx <= observer_nx]
    return ASSIGNED_DELTA_CAP[max(measured)] if measured else None


def rate_warning(delta: tuple[float, ...], observer_nx: int, collocated: bool) -> str | None:
    """The warning to log at initialization when ``delta`` exceeds what the design assigns, else None."""
    if not collocated:
        return None  # the paper's design: docs/collocated.md section 1 (it does not converge on this plate)
    cap, top = assigned_cap(observer_nx), max(delta)
    if cap is None:
        return (f"observer_nx = {observer_nx}: the decay rate this observer grid assigns was not measured "
                f"(docs/robustness_remedies.md, section 6); delta = {top:g} may not be reached")
    if top <= cap:
        return None
    return (f"delta = {top:g} exceeds what the collocated design assigns on {observer_nx} observer cells: "
            f"delta is assigned to 10 % only up to about {cap:g} (the observer grid's cap, "
            f"docs/robustness_remedies.md section 6). Expect the slowest content to decay no faster than "
            f"about {cap:g} /s in amplitude, not {min(delta):g}, and a larger delta can be slower (1.1 /s at "
            f"delta = 5 on a modal plant twice finer than 50 observer cells); through both FMUs from the "
            f"smooth state delta = 5 gave an energy rate of 3.1 against the designed 10 "
            f"(docs/studies/README.md). At 1 ms a finer observer_nx does not raise the cap (1.5 at 100 "
            f"cells too)")
