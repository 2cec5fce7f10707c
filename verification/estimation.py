"""An observer run beside a modal plant: the estimation error along a simulation (tests, benchmarks)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fmu_controller.observer import ModalObserver
from fmu_common.parameters import ParameterError

__all__ = ["EstimationRun", "run_on_plant"]


@dataclass(frozen=True)
class EstimationRun:
    """Observer error along a simulation (see :func:`run_on_plant`).

    ``t`` (nt,), ``error`` (nt,): L2 norm over [0, 1] of ``(Z~, Y~)`` (all six
    Riemann variables, on the observer nodes) divided by its value at t = 0;
    ``X_tilde`` (nt, 3) = X - Xh; ``U`` (nt, 3) the applied inputs.
    """

    t: np.ndarray
    error: np.ndarray
    X_tilde: np.ndarray
    U: np.ndarray

    def t_settle(self, level: float = 1e-3) -> float:
        """First time after which the relative error stays <= ``level`` (NaN if it never does)."""
        above = np.nonzero(self.error > level)[0]
        if above.size == 0:
            return float(self.t[0])
        k = above[-1] + 1
        return float(self.t[k]) if k < self.t.size else float("nan")

    def error_at(self, t: float) -> float:
        """Relative error at the sample nearest to ``t``."""
        return float(self.error[np.argmin(np.abs(self.t - t))])

    def max_error_after(self, t: float) -> float:
        return float(self.error[self.t >= t - 1e-12].max())

    def fitted_X_rates(self, floor: float = 1e-4) -> np.ndarray:
        """Decay rates of ``|X~_i|``: least squares of ``log|X~_i|`` on the samples from t = 0 until
        ``|X~_i|`` first falls below ``floor * |X~_i(0)|`` (the part above the sampling floor)."""
        rates = np.full(3, np.nan)
        for i in range(3):
            a = np.abs(self.X_tilde[:, i])
            if a[0] == 0.0:
                continue
            below = np.nonzero(a < floor * a[0])[0]
            k = below[0] if below.size else a.size
            if k >= 3:
                rates[i] = -np.polyfit(self.t[:k], np.log(a[:k]), 1)[0]
        return rates


def run_on_plant(observer: ModalObserver, plant, s0: np.ndarray, t_end: float, dt: float,
                 u=None, store_every: int = 1) -> EstimationRun:
    """Run ``observer`` (from its current state) beside ``plant`` from plant state ``s0``.

    ``plant`` is a :class:`verification.modal_sim.RiemannPlant` with
    ``input="physical"``; the observer gets only ``plant.measurement`` and the
    applied input. The plant steps exactly with the input held; the observer
    uses its own discretization for ``dt``. ``u`` is None (open loop, U = 0),
    a constant (3,) or a callable ``u(t) -> (3,)``. The error is taken at the
    observer nodes (the plant grid must contain them or is interpolated linearly).
    """
    if getattr(plant, "input", None) != "physical":
        raise ParameterError("the plant must take physical inputs (RiemannPlant(..., input='physical'))")
    if observer.dt is None or abs(observer.dt - dt) > 1e-15:
        observer.discretize(dt, observer.hold)
    nsteps = int(round(t_end / dt))
    xo, xp = observer.x, plant.x
    ratio = plant.nx // observer.nx if plant.nx % observer.nx == 0 else 0
    w = observer.weights

    def plant_on_obs(Z):
        if ratio:
            return Z[..., ::ratio]
        return np.stack([np.interp(xo, xp, Z[c]) for c in range(3)])

    def u_at(t):
        if u is None:
            return np.zeros(3)
        return np.asarray(u(t) if callable(u) else u, dtype=float)

    def sample(s, U):
        # what the observer measures; the collocated one also sees Y(1), alpha(1) at x = 1
        Z0, X = plant.measurement(s)
        x1 = (plant.Y1(s), plant.alpha1(s, U)) if observer.collocated else ()
        return observer.measurement(Z0, X, *x1)

    s = np.asarray(s0, dtype=float).copy()
    ts, errs, Xt, Us = [], [], [], []
    U = u_at(0.0)
    y = sample(s, U)
    observer._start(y)
    e0 = None
    for k in range(nsteps + 1):
        if k % store_every == 0 or k == nsteps:
            Zp, Yp, Xp = plant.unpack(s, U)
            Zh, Yh, Xh = observer.estimate(u=np.concatenate([y, U]))
            dZ, dY = plant_on_obs(Zp) - Zh, plant_on_obs(Yp) - Yh
            e = math.sqrt(float(((dZ**2).sum(0) + (dY**2).sum(0)) @ w))
            e0 = e if e0 is None else e0
            ts.append(k * dt)
            errs.append(e / e0 if e0 > 0 else 0.0)
            Xt.append(Xp - Xh)
            Us.append(U.copy())
        if k == nsteps:
            break
        s = plant.step(s, U, dt)
        y = sample(s, U)
        observer._load(y, U)
        observer._advance(observer.step_matrix)
        U = u_at((k + 1) * dt)
    return EstimationRun(t=np.array(ts), error=np.array(errs), X_tilde=np.array(Xt), U=np.array(Us))
