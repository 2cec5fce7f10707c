"""A modal plant without numerical dissipation, seen through the plate FMU's edge outputs.

:class:`verification.modal_sim.RiemannPlant` uses upwind-biased differences, which damp
waves near its grid scale; a loop that destabilizes content there looks stable on it.
This plant is the Galerkin finite-element model of one spanwise mode,
:class:`verification.timoshenko.TimoshenkoFEM` (continuous Lagrange elements, consistent
mass, the weak form of the plate FMU's x-problems, ``docs/model.md`` section 6): with
theta = xi = 0 its discrete energy is conserved, so it damps nothing at any frequency.

Time discretization over one communication step ``dt``, loads held (zero-order hold):

* ``"exact"``: ``expm`` of the semi-discrete system;
* ``"trapezoid"``: one trapezoidal (Newmark average-acceleration) step, what the plate FMU
  does for ``dt <= dt_max`` (``fmu_plate/plate2d.py``); it maps every mode far above
  ``2/dt`` next to ``z = -1``.

What the controller measures is formed as the controller FMU forms it from the plate's
outputs (``fmu_controller/controller.py``, ``docs/collocated.md`` section 2): at x = 0 the
plate outputs ``w_x = alpha``, ``alpha_x = 0``, ``beta_x = -alpha_y`` (its natural
conditions), so ``Z(0) = (alpha + sqrt(eps) w_t, sqrt(mu1) alpha_t, -k alpha + sqrt(mu2)
beta_t)(0)``; at x = 1 ``Y(1)`` is formed from ``w_t, alpha, alpha_t, beta_t`` and the
loads the controller *believes* were held. The measurement is therefore
``y = Cm s + Dm U_held`` with ``U_held`` the controller's own last output; in a loop with
delay, that is not the load the plant held.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.linalg as sla

from fmu_common.parameters import PlateParameters
from fmu_controller.riemann import RiemannModel
from fmu_plate.load_band import LOAD_BANDWIDTH, check_load_bandwidth, driven_modes
from verification.timoshenko import TimoshenkoFEM

__all__ = ["EdgePlantSpec", "FEMEdgePlant", "PLANT_TIME_SCHEMES"]

#: Time discretizations of the plant over one communication step.
PLANT_TIME_SCHEMES = ("exact", "trapezoid")


@dataclass(frozen=True)
class EdgePlantSpec:
    """The finite-element plant of one mode.

    Parameters
    ----------
    nel : int
        Elements in x (node spacing ``1/(nel degree)``).
    degree : int
        Lagrange degree (4 is the plate FMU's default ``x_order``).
    time : {"exact", "trapezoid"}
        Discretization over a communication step (module docstring).
    load_bandwidth : float
        The loads drive only the eigenmodes with ``|Im lambda| <= load_bandwidth`` [rad/s],
        as the plate FMU's ``load_bandwidth`` (:mod:`fmu_plate.load_band`, its default);
        ``inf`` drives every mode (the plant of ``docs/collocated.md`` section 9.2).
    """

    nel: int
    degree: int = 4
    time: str = "exact"
    load_bandwidth: float = LOAD_BANDWIDTH

    def __post_init__(self) -> None:
        for name, low in (("nel", 1), ("degree", 2)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
                raise ValueError(f"{name} = {v!r} must be an integer >= {low}")
        if self.time not in PLANT_TIME_SCHEMES:
            raise ValueError(f"time = {self.time!r} must be one of {PLANT_TIME_SCHEMES}")
        object.__setattr__(self, "load_bandwidth", check_load_bandwidth(self.load_bandwidth))


class FEMEdgePlant:
    """:class:`TimoshenkoFEM` of mode ``n`` with the collocated controller's measurement.

    Parameters
    ----------
    params : PlateParameters
        The plant's parameters.
    n : int
        Spanwise mode.
    spec : EdgePlantSpec
        Grid and time scheme.
    """

    def __init__(self, params: PlateParameters, n: int, spec: EdgePlantSpec) -> None:
        self.spec = spec
        self.fem = TimoshenkoFEM(params, n, nel=spec.nel, degree=spec.degree)
        self.n_state = self.fem.n_state
        self.Cm, self.Dm = self._measurement(params, n)

    def _measurement(self, params: PlateParameters, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``y = Cm s + Dm U_held``: the 10 values ``[Z(0), X, Y(1), alpha(1)]``."""
        fem, nd = self.fem, self.fem.ndof
        m = RiemannModel(params, n)
        se, s1, s2, k, b = m.se, m.s1, m.s2, m.k, m.b
        K2 = float(m.k2(1.0))
        n3 = 3 * nd
        pos = lambda c, j: c * nd + j            # noqa: E731  (field c at node j)
        vel = lambda c, j: n3 + c * nd + j       # noqa: E731
        e = nd - 1
        Cm, Dm = np.zeros((10, fem.n_state)), np.zeros((10, 3))
        Cm[0, pos(1, 0)], Cm[0, vel(0, 0)] = 1.0, se                      # p(0) = alpha + sqrt(eps) w_t
        Cm[1, vel(1, 0)] = s1                                              # r(0) = sqrt(mu1) alpha_t
        Cm[2, pos(1, 0)], Cm[2, vel(2, 0)] = -k, s2                        # u(0) = -k alpha + sqrt(mu2) beta_t
        Cm[3, pos(0, 0)], Cm[4, pos(1, 0)], Cm[5, pos(2, 0)] = 1.0, 1.0, 1.0  # X
        Cm[6, pos(1, e)], Cm[6, vel(0, e)], Dm[6, 0] = K2, -K2 * se, K2 / b   # q(1)
        Cm[7, vel(1, e)], Dm[7, 1] = -s1, 1.0                               # s(1)
        Cm[8, pos(1, e)], Cm[8, vel(2, e)], Dm[8, 2] = -k, -s2, 1.0          # v(1)
        Cm[9, pos(1, e)] = 1.0                                              # alpha(1)
        return Cm, Dm

    def propagator(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """``s+ = Phi s + Gam U`` over one step ``dt`` with ``U`` held."""
        dt = float(dt)
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt = {dt!r} must be a positive finite number")
        if self.spec.time == "exact":
            Phi, Gam = self.fem._propagator(dt)
        else:
            A, B = self.fem.A, self.fem.B
            I = np.eye(self.n_state)
            lu = sla.lu_factor(I - 0.5 * dt * A)
            Phi, Gam = sla.lu_solve(lu, I + 0.5 * dt * A), sla.lu_solve(lu, dt * B)
        return Phi, self.driven_projector @ Gam

    @cached_property
    def driven_projector(self) -> np.ndarray:
        """The spectral projector onto the eigenmodes the loads drive (identity for ``inf``).

        It commutes with the plant's generator, so the modes outside it evolve as the
        unloaded plant's; the loads reach the others exactly as without the band.
        """
        if math.isinf(self.spec.load_bandwidth):
            return np.eye(self.n_state)
        lam, V = sla.eig(self.fem.A)
        keep = driven_modes(lam, self.spec.load_bandwidth)
        W = sla.solve(V, np.eye(self.n_state))
        return (V[:, keep] @ W[keep]).real

    def open_loop_abscissa(self, dt: float) -> float:
        """Largest ``ln|mu| / dt`` of the unloaded plant's step [1/s]."""
        Phi, _ = self.propagator(dt)
        return float(np.log(np.abs(np.linalg.eigvals(Phi)).max()) / dt)
