"""Dimensionless plate parameters shared by the plant and the controller.

The model is the paper's ``eq_2dwave`` on (x, y) in (0, 1) x (0, L)::

    eps w_tt  = w_xx - alpha_x + w_yy - beta_y + theta w_t + xi w_x
    mu1 a_tt  = alpha_xx + alpha_yy + beta_xy + (a/eps)(w_x - alpha)
    mu2 b_tt  = beta_yy + beta_xx + alpha_xy + (a/eps)(w_y - beta)

Everything here is dimensionless (lengths scaled by the chord L1*, energies by
E*I*, see ``eq_dimensionless``); time is in seconds because the paper keeps
``t = t*``.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields
from typing import Callable

__all__ = ["PlateParameters", "PhysicalPlate", "ParameterError", "check_finite", "check_int", "check_mode",
           "check_nonnegative", "check_positive", "check_positive_or_inf"]


class ParameterError(ValueError):
    """A parameter set that the model or the design cannot use."""


def check_finite(name: str, value: object) -> float:
    """``float(value)`` if it is a finite number, else a ParameterError naming it."""
    if isinstance(value, bool):
        raise ParameterError(f"{name} = {value!r} is not a number")
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name} = {value!r} is not a number") from exc
    if not math.isfinite(v):
        raise ParameterError(f"{name} = {v!r} must be finite")
    return v


def check_nonnegative(name: str, value: object) -> float:
    """``float(value)`` if it is a finite number >= 0, else a ParameterError naming it."""
    v = check_finite(name, value)
    if v < 0.0:
        raise ParameterError(f"{name} = {v!r} must be >= 0")
    return v


def check_int(name: str, value: object, lo: int, hi: int | None = None) -> int:
    """``int(value)`` if it is an integer (or an integral float) in ``lo..hi``, else a ParameterError."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise ParameterError(f"{name} = {value!r} must be an integer")
    v = int(value)
    if v < lo or (hi is not None and v > hi):
        rng = f">= {lo}" if hi is None else f"in {lo}..{hi}"
        raise ParameterError(f"{name} = {v} must be {rng}")
    return v


def check_positive(name: str, value: object, why: str = "") -> float:
    """``float(value)`` if it is a finite number > 0, else a ParameterError naming it and the rule."""
    v = check_finite(name, value)
    if v <= 0.0:
        raise ParameterError(f"{name} = {v!r} must be > 0" + (f": {why}" if why else ""))
    return v


def check_positive_or_inf(name: str, value: object, unit: str, inf_means: str) -> float:
    """``float(value)`` if it is a number > 0, ``inf`` included; else a ParameterError naming it.

    ``unit`` follows the number in the messages, ``inf_means`` says what ``inf`` selects.
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r} must be a number ({unit})") from None
    if math.isnan(v) or not v > 0.0:
        raise ParameterError(f"{name} = {value!r} must be > 0 {unit} (inf {inf_means})")
    return v


@dataclass(frozen=True)
class PlateParameters:
    """Dimensionless parameters of the plate and of the flow.

    Parameters
    ----------
    eps : float
        Translational inertia over shear stiffness, ``rho h / (k' G h)``.
        The transverse wave speed is ``1/sqrt(eps)``.
    mu1, mu2 : float
        Rotary inertias ``rho I1`` and ``rho I2``; the bending wave speeds are
        ``1/sqrt(mu1)`` and ``1/sqrt(mu2)``.
    a : float
        Mass per area ``rho h``; ``a/eps = k' G h`` is the shear stiffness.
    theta : float
        Piston-theory anti-damping coefficient ``rho_f U / (M k' G h)``
        (>= 0; it destabilises the plate).
    xi : float
        Piston-theory stiffness coefficient ``rho_f U^2 / (M k' G h)`` (>= 0).
    L : float
        Span over chord, ``L2*/L1*``; the plate is (0, 1) x (0, L).

    Notes
    -----
    The backstepping design needs the wave speeds strictly ordered,
    ``1/sqrt(eps) < 1/sqrt(mu1) < 1/sqrt(mu2)`` (``eps > mu1 > mu2``): its
    kernel boundary conditions divide by the differences of the speeds. Other
    orderings are refused rather than silently permuted.
    """

    eps: float = 3.0
    mu1: float = 1.8
    mu2: float = 0.2
    a: float = 0.2
    theta: float = 0.057
    xi: float = 0.2
    L: float = 9.0

    def __post_init__(self) -> None:
        for name in ("eps", "mu1", "mu2", "a", "L"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        for name in ("theta", "xi"):
            v = check_finite(name, getattr(self, name))
            if v < 0.0:
                raise ParameterError(
                    f"{name} = {v!r} must be >= 0 (piston theory gives a non-negative coefficient)"
                )
            object.__setattr__(self, name, v)
        speeds = self.speeds
        rel = min(abs(speeds[1] - speeds[0]), abs(speeds[2] - speeds[1])) / max(speeds)
        if rel < 1e-9:
            raise ParameterError(
                "equal wave speeds: 1/sqrt(eps), 1/sqrt(mu1), 1/sqrt(mu2) = "
                f"{speeds[0]:.6g}, {speeds[1]:.6g}, {speeds[2]:.6g}; the backstepping kernels "
                "divide by lambda_i - lambda_j, so the speeds must differ"
            )
        if not (self.eps > self.mu1 > self.mu2):
            raise ParameterError(
                f"wave-speed ordering violated: need eps > mu1 > mu2 (1/sqrt(eps) < 1/sqrt(mu1) "
                f"< 1/sqrt(mu2)), got eps={self.eps!r}, mu1={self.mu1!r}, mu2={self.mu2!r}. The "
                "paper's design assumes this order; other orders would need the states p, r, u "
                "permuted, which this implementation does not do"
            )

    # --- derived quantities -------------------------------------------------
    @property
    def speeds(self) -> tuple[float, float, float]:
        """Characteristic speeds ``(lambda1, lambda2, lambda3)`` = diag(Sigma)."""
        return (1.0 / math.sqrt(self.eps), 1.0 / math.sqrt(self.mu1), 1.0 / math.sqrt(self.mu2))

    @property
    def kGh(self) -> float:
        """Shear stiffness ``k' G h = a / eps`` that scales U1 in the w boundary condition."""
        return self.a / self.eps

    @property
    def c1bar(self) -> float:
        """``xi/(2 sqrt(eps)) + theta/(2 eps)`` (paper, after ``eq_rie``)."""
        return self.xi / (2.0 * math.sqrt(self.eps)) + self.theta / (2.0 * self.eps)

    @property
    def c2bar(self) -> float:
        """``xi/(2 sqrt(eps)) - theta/(2 eps)``."""
        return self.xi / (2.0 * math.sqrt(self.eps)) - self.theta / (2.0 * self.eps)

    @property
    def riemann_weight_max(self) -> float:
        """Largest Riemann weight ``exp(sqrt(eps) c1bar)`` at x = 1.

        Large weights make the kernels inaccurate; docs/model.md, section 2.3,
        gives the measured limit (a weight of about 30).
        """
        return math.exp(math.sqrt(self.eps) * self.c1bar)

    def wavenumber(self, n: int) -> float:
        """Spanwise wavenumber ``n pi / L`` of Fourier mode ``n``."""
        return check_mode(n) * math.pi / self.L

    def replace(self, **changes: float) -> "PlateParameters":
        """A copy with some fields changed (validated again)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        unknown = set(changes) - set(values)
        if unknown:
            raise ParameterError(f"unknown plate parameter(s): {sorted(unknown)}")
        values.update(changes)
        return PlateParameters(**values)

    def as_dict(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_physical(
        cls, physical: "PhysicalPlate | None" = None, report: Callable[[str], None] | None = print
    ) -> "PlateParameters":
        """Dimensionless parameters from physical values (Table 2, ``eq_dimensionless``).

        Parameters
        ----------
        physical : PhysicalPlate, optional
            Physical values; Table 2 of the paper by default.
        report : callable, optional
            Receives a one-paragraph report of the computed set, including
            xi (Table 2 gives xi = 58.2, not the 0.2 the paper simulates) and
            the Riemann weight ``exp(sqrt(eps) c1bar)``. ``None`` silences it.
        """
        physical = PhysicalPlate() if physical is None else physical
        p = physical.to_dimensionless()
        if report is not None:
            report(
                f"from physical values: eps={p.eps:.4g}, mu1={p.mu1:.4g}, mu2={p.mu2:.4g}, "
                f"a={p.a:.4g}, theta={p.theta:.4g}, xi={p.xi:.4g}, L={p.L:.4g}; Riemann weight "
                f"exp(sqrt(eps) c1bar) = {p.riemann_weight_max:.3g} at x = 1"
                + (
                    " (too large for the kernels to be computed accurately)"
                    if p.riemann_weight_max > 1e8
                    else ""
                )
            )
        return p


def check_mode(n: object) -> int:
    """Validate a Fourier mode index: a non-negative integer."""
    if isinstance(n, bool) or not isinstance(n, numbers.Integral):
        raise ParameterError(f"mode n = {n!r} must be a non-negative integer")
    if n < 0:
        raise ParameterError(f"mode n = {n} must be a non-negative integer (n >= 0)")
    return int(n)


@dataclass(frozen=True)
class PhysicalPlate:
    """Physical plate and flow values (SI units), Table 2 of the paper by default.

    Attributes are the chord ``L1`` [m], span ``L2`` [m], thickness ``h`` [m],
    density ``rho`` [kg/m^3], Young's modulus ``E`` [Pa], shear modulus ``G``
    [Pa], shear factor ``k`` [-], ``I`` [m^3] (moment of inertia per unit width),
    ``I1``, ``I2`` [m^3] (equivalent moments of inertia), Mach number ``M``
    [-], free-stream density ``rho_f`` [kg/m^3] and velocity ``U`` [m/s].
    """

    L1: float = 1.0
    L2: float = 9.0
    h: float = 0.03
    rho: float = 2700.0
    E: float = 1.8e8
    G: float = 1080.0
    k: float = 0.833
    I: float = 2.25e-6
    I1: float = 0.27
    I2: float = 0.03
    M: float = 3.0
    rho_f: float = 0.00453
    U: float = 1020.0

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, check_positive(f.name, getattr(self, f.name)))

    def to_dimensionless(self) -> PlateParameters:
        """Apply ``eq_dimensionless`` and the definitions after ``eq_2dwave``."""
        EI = self.E * self.I
        L1 = self.L1
        rho = self.rho * L1**5 / EI
        h = self.h / L1
        G = self.G * L1**3 / EI
        I1 = self.I1 / L1**3
        I2 = self.I2 / L1**3
        rho_f = self.rho_f * L1**5 / EI
        U = self.U / L1
        kGh = self.k * G * h
        return PlateParameters(
            eps=rho * h / kGh,
            mu1=rho * I1,
            mu2=rho * I2,
            a=rho * h,
            theta=rho_f * U / (self.M * kGh),
            xi=rho_f * U**2 / (self.M * kGh),
            L=self.L2 / L1,
        )
