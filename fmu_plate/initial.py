"""The paper's initial state, per Fourier mode, as 1-D profiles in x.

The paper (simulation section) gives, for every mode n, the ODE states
``X_n = (x1, x2, x3) = (w_n(0), alpha_n(0), beta_n(0)) = (0.01, 0.02, 0.01)`` and
the Riemann variables ``p = q = r = s = u = v = 0.01 sin(pi x)``. This module
inverts the Riemann transform (``eq_riemann``..``eq_rie``)::

    p = k1 (w_x + sqrt(eps) w_t),   q = k2 (w_x - sqrt(eps) w_t),
    r = alpha_x + sqrt(mu1) alpha_t, s = alpha_x - sqrt(mu1) alpha_t,
    u = beta_x + sqrt(mu2) beta_t,   v = beta_x - sqrt(mu2) beta_t,

with ``k1(x) = exp(sqrt(eps) c1bar x)``, ``k2(x) = exp(sqrt(eps) c2bar x)``, so::

    w_x = (p/k1 + q/k2)/2,        w_t = (p/k1 - q/k2)/(2 sqrt(eps)),
    alpha_x = (r + s)/2,          alpha_t = (r - s)/(2 sqrt(mu1)),
    beta_x = (u + v)/2,           beta_t = (u - v)/(2 sqrt(mu2)),
    w = x1 + int_0^x w_x,  alpha = x2 + int_0^x alpha_x,  beta = x3 + int_0^x beta_x.

The paper's Appendix E (``convert``) lacks the 1/2 in the w line; ``eq:w1`` and
the above have it (docs/model.md, section 3, item 9). The integrals are evaluated in
closed form, so the profiles are exact at any x.

The module also defines the smooth, compatible initial state
(:func:`smooth_initial_fields`) and :class:`InitialStateSpec`, which says which
initial state a plant starts from; ``docs/plate_initial_state.md`` explains why
the paper's state is hard for a finite grid and measures the remedy.

Nothing here imports pythonfmu; the controller side can reuse the functions.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fmu_common.parameters import ParameterError, PlateParameters, check_finite, check_mode
from fmu_plate.resolved_modes import SPEED_TOLERANCE, check_speed_tolerance

__all__ = [
    "ModalInitialValues",
    "ModalProfiles",
    "paper_modal_initial_state",
    "paper_initial_fields",
    "smooth_initial_fields",
    "InitialStateSpec",
    "PAPER_W_MODES",
    "PAPER_BETA_MODES",
    "SMOOTH_AMPLITUDE",
    "IC_FILTER_CUTOFF",
]

#: Fourier modes of w and alpha in the paper's initial state (sin(0) = 0 removes n = 0).
PAPER_W_MODES: tuple[int, ...] = (1, 2, 3)
#: Fourier modes of beta in the paper's initial state (cos(0 y) = 1 keeps n = 0).
PAPER_BETA_MODES: tuple[int, ...] = (0, 1, 2, 3)


@dataclass(frozen=True)
class ModalInitialValues:
    """Initial values of one mode in the paper's Riemann form (all dimensionless).

    Parameters
    ----------
    x1, x2, x3 : float
        ``w_n(0)``, ``alpha_n(0)``, ``beta_n(0)`` at t = 0 (the ODE state X_n).
    riemann_amplitude : float
        ``A`` in ``p = q = r = s = u = v = A sin(pi x)``.
    """

    x1: float = 0.01
    x2: float = 0.02
    x3: float = 0.01
    riemann_amplitude: float = 0.01

    def __post_init__(self) -> None:
        for name in ("x1", "x2", "x3", "riemann_amplitude"):
            object.__setattr__(self, name, check_finite(name, getattr(self, name)))


@dataclass(frozen=True)
class ModalProfiles:
    """The nine 1-D profiles of one Fourier mode at t = 0, sampled at ``x``.

    Attributes are arrays of the shape of ``x``: ``w, w_x, w_t, alpha, alpha_x,
    alpha_t, beta, beta_x, beta_t`` (the mode-n coefficients ``w_n(0, x)`` etc.).
    """

    n: int
    x: np.ndarray
    w: np.ndarray
    w_x: np.ndarray
    w_t: np.ndarray
    alpha: np.ndarray
    alpha_x: np.ndarray
    alpha_t: np.ndarray
    beta: np.ndarray
    beta_x: np.ndarray
    beta_t: np.ndarray


def _int_sin_exp(c: float, x: np.ndarray) -> np.ndarray:
    """``int_0^x sin(pi t) exp(-c t) dt`` in closed form (valid for every real c)."""
    pi = math.pi
    return (pi - np.exp(-c * x) * (c * np.sin(pi * x) + pi * np.cos(pi * x))) / (c * c + pi * pi)


def paper_modal_initial_state(
    params: PlateParameters,
    n: int,
    x: np.ndarray,
    values: ModalInitialValues | None = None,
    scale: float = 1.0,
) -> ModalProfiles:
    """Profiles ``w_n(0, x)``, ``w_n,x``, ``w_n,t``, ... of the paper's initial state.

    Parameters
    ----------
    params : PlateParameters
        Uses ``eps``, ``mu1``, ``mu2`` and ``c1bar``, ``c2bar`` (Riemann weights).
    n : int
        Fourier mode (>= 0). The paper uses the same values for every mode, so
        the profiles do not depend on n; it is validated and recorded so that
        callers cannot mix modes up. In the 2-D plate w and alpha have no n = 0
        part (``sin 0 = 0``): callers building 2-D fields use these profiles
        for w and alpha only with n >= 1 (``PAPER_W_MODES``).
    x : array_like
        Points in [0, 1].
    values : ModalInitialValues, optional
        ``x1, x2, x3`` and the Riemann amplitude; the paper's by default.
    scale : float
        Multiplies every profile (0 gives rest).

    Returns
    -------
    ModalProfiles
    """
    n = check_mode(n)
    values = ModalInitialValues() if values is None else values
    scale = float(scale)
    if not math.isfinite(scale):
        raise ParameterError(f"ic_scale = {scale!r} must be finite")
    x = np.asarray(x, dtype=float)
    if x.size and (np.nanmin(x) < 0.0 or np.nanmax(x) > 1.0 or not np.isfinite(x).all()):
        raise ParameterError("x must lie in [0, 1]")
    A = values.riemann_amplitude
    se = math.sqrt(params.eps)
    c1 = se * params.c1bar  # k1 = exp(c1 x)
    c2 = se * params.c2bar  # k2 = exp(c2 x)
    sin = np.sin(math.pi * x)
    e1 = np.exp(-c1 * x)
    e2 = np.exp(-c2 * x)
    # p/k1 = A sin e1, q/k2 = A sin e2; r = s = u = v = A sin.
    w_x = 0.5 * A * sin * (e1 + e2)
    w_t = A * sin * (e1 - e2) / (2.0 * se)
    w = values.x1 + 0.5 * A * (_int_sin_exp(c1, x) + _int_sin_exp(c2, x))
    alpha_x = A * sin
    alpha = values.x2 + A * (1.0 - np.cos(math.pi * x)) / math.pi
    beta_x = A * sin
    beta = values.x3 + A * (1.0 - np.cos(math.pi * x)) / math.pi
    zero = np.zeros_like(x)  # r = s and u = v: no rotation rates
    return ModalProfiles(
        n=n,
        x=x,
        w=scale * w,
        w_x=scale * w_x,
        w_t=scale * w_t,
        alpha=scale * alpha,
        alpha_x=scale * alpha_x,
        alpha_t=zero.copy(),
        beta=scale * beta,
        beta_x=scale * beta_x,
        beta_t=zero.copy(),
    )


# =========================================================================== the smooth, compatible state
#: Peak rotation alpha of the smooth, compatible initial state (rad, before ic_scale).
SMOOTH_AMPLITUDE = 0.02

#: Default cutoff of the initial-state filter, as a fraction of the grid's
#: x-resolution ``pi nx x_order``: eigenmodes whose x-wavenumber exceeds it are
#: dropped from the initial state. Chosen by measurement in
#: ``docs/plate_initial_state.md``: above it lie the grid's spurious (outlier)
#: branches, whose frequencies are off by 30 % or more.
IC_FILTER_CUTOFF = 0.9


def paper_initial_fields(
    params: PlateParameters, x: np.ndarray, y: np.ndarray, scale: float = 1.0,
    values: ModalInitialValues | None = None,
) -> dict[str, np.ndarray]:
    """The paper's initial state on a tensor grid: ``sum_n w_n(x) sin(n pi y/L)`` and so on.

    w and alpha (and their rates) on the modes :data:`PAPER_W_MODES` times sines, beta on
    :data:`PAPER_BETA_MODES` times cosines, each mode's profiles from
    :func:`paper_modal_initial_state`; the sines are exactly zero on y = 0, L. Returns arrays
    of shape ``(len(x), len(y))`` for ``w, alpha, beta, w_t, alpha_t, beta_t``.
    """
    x, y, L = np.asarray(x, dtype=float), np.asarray(y, dtype=float), params.L
    out = {k: np.zeros((x.size, y.size)) for k in ("w", "alpha", "beta", "w_t", "alpha_t", "beta_t")}
    for n in sorted(set(PAPER_W_MODES) | set(PAPER_BETA_MODES)):
        pr = paper_modal_initial_state(params, n, x, values, scale)
        if n in PAPER_W_MODES:
            s = np.sin(n * np.pi * y / L)
            s[[0, -1]] = 0.0  # exact zeros on the Dirichlet edges
            out["w"] += np.outer(pr.w, s)
            out["w_t"] += np.outer(pr.w_t, s)
            out["alpha"] += np.outer(pr.alpha, s)
            out["alpha_t"] += np.outer(pr.alpha_t, s)
        if n in PAPER_BETA_MODES:
            c = np.cos(n * np.pi * y / L)
            out["beta"] += np.outer(pr.beta, c)
            out["beta_t"] += np.outer(pr.beta_t, c)
    return out


def smooth_initial_fields(
    x: np.ndarray, y: np.ndarray, L: float, scale: float = 1.0, amplitude: float = SMOOTH_AMPLITUDE
) -> dict[str, np.ndarray]:
    """The smooth initial state that satisfies every boundary condition, on a grid.

    With ``A = scale * amplitude``::

        alpha = A cos(pi x) sin(pi y/L)
        w     = (A/pi) sin(pi x) sin(pi y/L) + A sin(pi y/L)
        beta  = -(A/L) sin(pi x) cos(pi y/L)

    and zero velocities. Then ``w_x = alpha`` and ``beta_x = -alpha_y``
    everywhere, ``alpha_x = 0`` on x = 0 and x = 1 (the free edge and the actuated
    edge with U = 0), ``w = alpha = 0`` and ``beta_y = 0`` on y = 0, L. Unlike the
    paper's state it launches no derivative jumps from the edges, so a finite
    grid resolves it (``docs/plate_initial_state.md``).

    Parameters
    ----------
    x, y : array_like, 1-D
        Points in x (in [0, 1]) and in y (in [0, L]).
    L : float
        Span (> 0).
    scale : float
        Multiplies every field (``ic_scale``; 0 gives rest).
    amplitude : float
        ``A`` before scaling.

    Returns
    -------
    dict of str to ndarray
        ``w, alpha, beta, w_t, alpha_t, beta_t``, each of shape ``(len(x), len(y))``;
        w and alpha are exactly zero where ``y`` is 0 or L.
    """
    A = check_finite("ic_scale", scale) * check_finite("amplitude", amplitude)
    L = check_finite("L", L)
    if L <= 0.0:
        raise ParameterError(f"L = {L!r} must be > 0")
    x = np.atleast_1d(np.asarray(x, dtype=float))
    y = np.atleast_1d(np.asarray(y, dtype=float))
    if x.ndim != 1 or y.ndim != 1 or not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ParameterError("x and y must be finite 1-D arrays")
    sx, cx = np.sin(math.pi * x), np.cos(math.pi * x)
    sy, cy = np.sin(math.pi * y / L), np.cos(math.pi * y / L)
    sy[(y == 0.0) | (y == L)] = 0.0  # exact zeros on the Dirichlet edges
    zero = np.zeros((x.size, y.size))
    return {
        "w": A * np.outer(sx / math.pi + 1.0, sy),
        "alpha": A * np.outer(cx, sy),
        "beta": -(A / L) * np.outer(sx, cy),
        "w_t": zero,
        "alpha_t": zero.copy(),
        "beta_t": zero.copy(),
    }


@dataclass(frozen=True)
class InitialStateSpec:
    """Which initial state a plate starts from (the plant's ``ic_*`` parameters).

    Parameters
    ----------
    scale : float
        ``ic_scale``: multiplies the state (finite; 0 starts from rest).
    smooth : bool
        ``ic_smooth``: the smooth, compatible state of :func:`smooth_initial_fields`
        instead of the paper's (:func:`paper_modal_initial_state`).
    filter_cutoff : float or None
        ``ic_filter``: if given, the eigenmodes whose x-wavenumber exceeds
        ``filter_cutoff * pi * nx * x_order`` are removed from the initial state
        (:meth:`fmu_plate.plate2d.PlateModel.filter_state`); None keeps the state
        as sampled (the paper's raw state, reproducible). In (0, 2]. The default,
        :data:`IC_FILTER_CUTOFF`, is the state the grid resolves
        (``docs/plate_initial_state.md``, section 5).
    filter_speed_tolerance : float
        ``ic_filter_speed_tolerance``: with the filter on, also remove the eigenmodes that the
        grid carries at a group velocity off the continuum Timoshenko plate's by more than
        this fraction of the wave speed (:mod:`fmu_plate.resolved_modes`,
        ``docs/plate_initial_state.md`` section 9); > 0, ``inf`` keeps every speed (the
        wavenumber cutoff alone, the earlier filter).
    values : ModalInitialValues, optional
        The paper state's per-mode values; ignored when ``smooth``.
    """

    scale: float = 1.0
    smooth: bool = False
    filter_cutoff: float | None = IC_FILTER_CUTOFF
    values: ModalInitialValues | None = None
    filter_speed_tolerance: float = SPEED_TOLERANCE

    def __post_init__(self) -> None:
        object.__setattr__(self, "scale", check_finite("ic_scale", self.scale))
        if not isinstance(self.smooth, (bool, np.bool_)):
            raise ParameterError(f"ic_smooth = {self.smooth!r} must be a Boolean")
        object.__setattr__(self, "smooth", bool(self.smooth))
        if self.filter_cutoff is not None:
            c = check_finite("ic_filter cutoff", self.filter_cutoff)
            if not 0.0 < c <= 2.0:
                raise ParameterError(f"ic_filter cutoff = {c!r} must be in (0, 2] (fraction of pi nx x_order)")
            object.__setattr__(self, "filter_cutoff", c)
        object.__setattr__(self, "filter_speed_tolerance", check_speed_tolerance(self.filter_speed_tolerance))
        if self.values is not None and not isinstance(self.values, ModalInitialValues):
            raise ParameterError(f"values must be ModalInitialValues, got {type(self.values).__name__}")
