"""Host step sizes, robust to the host's time arithmetic.

Hosts pass a communication step that is the nominal step only up to rounding: libcosim
and many masters pass the difference of two double time points, ``t_k+1 - t_k``, which
in a 10 s run at 1 ms differs from 1e-3 by up to 1.2e-12 relative, growing linearly
with the number of steps (``docs/hosts.md``, section 2). Every comparison of a host's step size with a nominal one in both FMUs goes
through this module, so such jitter changes neither the plate's sub-step count nor the
controller's discretization:

- :func:`substeps`: the plate's split of a step into equal sub-steps of at most
  ``dt_max``; a step within :data:`STEP_RTOL` of ``m dt_max`` is ``m`` sub-steps of
  exactly ``dt_max``, the same for every such step;
- :func:`same_step`: whether a step is the one in use (the controller keeps its
  discretization);
- :func:`within_limit`: an upper bound on the step, with the same tolerance.
"""
from __future__ import annotations

import math

#: Relative tolerance on a host's step (docs/hosts.md, section 3): 800 times the largest
#: jitter of a 10 s run at 1 ms, above the jitter of any run shorter than 2^13 s at 1 ms,
#: and far below any deliberate change of step.
STEP_RTOL = 1e-9


def substeps(dt: float, dt_max: float) -> tuple[int, float]:
    """The split of a step ``dt`` into ``m`` equal sub-steps ``h`` of at most ``dt_max``.

    Parameters
    ----------
    dt, dt_max : float
        The step and the longest sub-step (finite, > 0).

    Returns
    -------
    m : int
        Number of sub-steps, ``>= 1``.
    h : float
        The sub-step: exactly ``dt_max`` when ``|dt - m dt_max| <= STEP_RTOL dt``
        (so all such steps give the same ``(m, h)``, bit for bit), else ``dt / m``
        with ``m = ceil(dt / dt_max)``.
    """
    m = max(1, round(dt / dt_max))
    if abs(dt - m * dt_max) <= STEP_RTOL * dt:
        return m, dt_max
    # not within tolerance of a multiple, so dt/dt_max is not within rounding of an integer
    m = max(1, math.ceil(dt / dt_max))
    return m, dt / m


def same_step(dt: float, nominal: float) -> bool:
    """True when ``dt`` is within :data:`STEP_RTOL` (relative) of ``nominal``."""
    return abs(dt - nominal) <= STEP_RTOL * nominal


def within_limit(dt: float, limit: float) -> bool:
    """True when ``dt <= limit`` up to :data:`STEP_RTOL` (a step of ``limit`` is never refused)."""
    return dt <= limit * (1.0 + STEP_RTOL)
