"""Galerkin finite elements for the physical 1-D Timoshenko system of one mode.

An independent check of :mod:`verification.modal_sim`: it discretizes the physical
equations (``eq_1dwave``..``eq_1dw``, see the docstring of :mod:`fmu_controller.riemann`)::

    eps w_tt = w_xx - alpha_x - k^2 w + k beta + theta w_t + xi w_x
    mu1 a_tt = alpha_xx + b (w_x - alpha) - k^2 alpha - k beta_x
    mu2 b_tt = beta_xx - k^2 beta + b (k w - beta) + k alpha_x

(``b = a/eps``, ``k = n pi/L``) without any Riemann variable. With the w equation scaled
by ``b`` (mass ``b eps = a``) the conservative part is the variation of the stored energy
density ``b [(w_x - alpha)^2 + (k w - beta)^2] + alpha_x^2 + k^2 beta^2 + (k alpha + beta_x)^2``
(the plate's energy for ``w, alpha ~ sin(k y)``, ``beta ~ cos(k y)``). Its natural boundary
conditions are the free edge at x = 0 and, at x = 1, ``b (w_x - alpha) = U1``,
``alpha_x = U2``, ``beta_x + k alpha = U3``: the loads enter as point forces at x = 1.
``theta w_t`` and ``xi w_x`` are the non-conservative flow terms.

Discretization: continuous Lagrange elements of degree ``degree`` (nodes at Gauss-Lobatto
points, exact Gauss quadrature), consistent mass; the semi-discrete system
``Mass q'' = -K q + Gd q' + N q + Bl U`` is written in first order for ``y = (q, q')`` and
stepped exactly (``expm``). With ``theta = xi = 0`` and ``U = 0`` the discrete energy
``(q'^T Mass q' + q^T K q)/2`` is conserved to rounding.

State ``y``: ``q = [W (ndof), Alpha (ndof), Beta (ndof)]`` then ``q'`` in the same order;
``ndof = nel * degree + 1``, dof 0 sits at x = 0 and dof ``ndof - 1`` at x = 1.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.polynomial import legendre

from fmu_common.parameters import PlateParameters, check_mode

from fmu_controller.riemann import ModalFields

__all__ = ["TimoshenkoFEM", "FEMResult"]


def _gll_points(p: int) -> np.ndarray:
    """Gauss-Lobatto-Legendre points on [-1, 1] (p + 1 of them)."""
    if p == 1:
        return np.array([-1.0, 1.0])
    inner = legendre.Legendre.basis(p).deriv().roots()
    return np.concatenate([[-1.0], np.sort(inner.real), [1.0]])


def _lagrange(nodes: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Values and derivatives of the Lagrange basis on ``nodes`` at ``x``: (len(x), len(nodes))."""
    n = len(nodes)
    V = np.ones((len(x), n))
    dV = np.zeros((len(x), n))
    for i in range(n):
        others = [j for j in range(n) if j != i]
        denom = np.prod([nodes[i] - nodes[j] for j in others])
        for j in others:
            V[:, i] *= x - nodes[j]
        for m in others:
            term = np.ones_like(x)
            for j in others:
                if j != m:
                    term = term * (x - nodes[j])
            dV[:, i] += term
        V[:, i] /= denom
        dV[:, i] /= denom
    return V, dV


@dataclass(frozen=True)
class FEMResult:
    """Sampled trajectory of :class:`TimoshenkoFEM`: ``t`` (nt,), ``states`` (nt, 6 ndof)."""

    fem: "TimoshenkoFEM"
    t: np.ndarray
    states: np.ndarray

    @property
    def X(self) -> np.ndarray:
        """``(w(0), alpha(0), beta(0))``, shape (nt, 3)."""
        return self.fem.X(self.states)

    @property
    def energy(self) -> np.ndarray:
        """Modal norm Omega_n, shape (nt,)."""
        return self.fem.norm(self.states)

    @property
    def stored_energy(self) -> np.ndarray:
        """The conserved (for theta = xi = 0, U = 0) mechanical energy, shape (nt,)."""
        return self.fem.stored_energy(self.states)


class TimoshenkoFEM:
    """Finite-element model of the physical Timoshenko mode ``n``.

    Parameters
    ----------
    params : PlateParameters
    n : int
        Fourier mode index (``k = n pi / L``).
    nel : int
        Number of equal elements on [0, 1].
    degree : int
        Polynomial degree of the Lagrange elements (>= 2).
    """

    def __init__(self, params: PlateParameters, n: int, nel: int = 40, degree: int = 4) -> None:
        if not isinstance(params, PlateParameters):
            raise TypeError(f"params must be PlateParameters, got {type(params).__name__}")
        if isinstance(nel, bool) or not isinstance(nel, (int, np.integer)) or nel < 1:
            raise ValueError(f"nel = {nel!r} must be a positive integer")
        if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or degree < 2:
            raise ValueError(f"degree = {degree!r} must be an integer >= 2")
        self.params = params
        self.n = check_mode(n)
        self.k = params.wavenumber(self.n)
        self.b = params.kGh
        self.nel, self.degree = int(nel), int(degree)
        p = self.degree
        self.ndof = nd = self.nel * p + 1
        h = 1.0 / self.nel
        ref = _gll_points(p)
        self.nodes = np.concatenate([e * h + (ref[:-1] + 1) * h / 2 for e in range(self.nel)] + [[1.0]])
        gx, gw = legendre.leggauss(p + 2)
        Vq, dVq = _lagrange(ref, gx)
        self._ref, self._gx, self._gw = ref, gx, gw
        M0 = np.zeros((nd, nd))
        K1 = np.zeros((nd, nd))
        C01 = np.zeros((nd, nd))  # int phi_i phi_j'
        for e in range(self.nel):
            sl = slice(e * p, e * p + p + 1)
            J = h / 2
            w = gw * J
            phi, dphi = Vq, dVq / J
            M0[sl, sl] += phi.T @ (w[:, None] * phi)
            K1[sl, sl] += dphi.T @ (w[:, None] * dphi)
            C01[sl, sl] += phi.T @ (w[:, None] * dphi)
        self.M0, self.K1, self.C01 = M0, K1, C01
        b, k = self.b, self.k
        pr = params
        Z = np.zeros((nd, nd))
        C10 = C01.T
        self.K = np.block([
            [b * K1 + b * k**2 * M0, -b * C10, -b * k * M0],
            [-b * C01, b * M0 + K1 + k**2 * M0, k * C01],
            [-b * k * M0, k * C10, (b + k**2) * M0 + K1],
        ])
        self.Mass = np.block([[pr.a * M0, Z, Z], [Z, pr.mu1 * M0, Z], [Z, Z, pr.mu2 * M0]])
        self.Gd = np.block([[b * pr.theta * M0, Z, Z], [Z, Z, Z], [Z, Z, Z]])
        self.N = np.block([[b * pr.xi * C01, Z, Z], [Z, Z, Z], [Z, Z, Z]])
        self.Bl = np.zeros((3 * nd, 3))
        for c in range(3):
            self.Bl[c * nd + nd - 1, c] = 1.0  # point loads U1, U2, U3 at x = 1
        Mi = np.linalg.inv(self.Mass)
        n3 = 3 * nd
        self.n_state = 2 * n3
        self.A = np.zeros((2 * n3, 2 * n3))
        self.A[:n3, n3:] = np.eye(n3)
        self.A[n3:, :n3] = Mi @ (-self.K + self.N)
        self.A[n3:, n3:] = Mi @ self.Gd
        self.B = np.zeros((2 * n3, 3))
        self.B[n3:] = Mi @ self.Bl
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def __repr__(self) -> str:
        return f"TimoshenkoFEM(n={self.n}, nel={self.nel}, degree={self.degree})"

    # ------------------------------------------------------------------ evaluation
    def _eval_matrix(self, x: np.ndarray, deriv: bool = False) -> np.ndarray:
        """Matrix mapping nodal values to values (or x-derivatives) at points ``x``."""
        x = np.asarray(x, dtype=float)
        h = 1.0 / self.nel
        e = np.clip((x / h).astype(int), 0, self.nel - 1)
        xi = 2 * (x - e * h) / h - 1
        E = np.zeros((len(x), self.ndof))
        for i, (ei, xii) in enumerate(zip(e, xi)):
            V, dV = _lagrange(self._ref, np.array([xii]))
            E[i, ei * self.degree: ei * self.degree + self.degree + 1] = (dV[0] * 2 / h) if deriv else V[0]
        return E

    def fields(self, y: np.ndarray, x: np.ndarray) -> ModalFields:
        """Physical profiles of the state ``y`` at points ``x``."""
        y = np.asarray(y, dtype=float)
        E, dE = self._eval_matrix(x), self._eval_matrix(x, deriv=True)
        nd = self.ndof
        q, qd = y[..., :3 * nd], y[..., 3 * nd:]
        part = lambda v, c, M: v[..., c * nd:(c + 1) * nd] @ M.T  # noqa: E731
        return ModalFields(x=np.asarray(x, float),
                           w=part(q, 0, E), w_t=part(qd, 0, E), w_x=part(q, 0, dE),
                           alpha=part(q, 1, E), alpha_t=part(qd, 1, E), alpha_x=part(q, 1, dE),
                           beta=part(q, 2, E), beta_t=part(qd, 2, E), beta_x=part(q, 2, dE))

    def from_fields(self, f: ModalFields) -> np.ndarray:
        """State from physical profiles: L2 projection of w, alpha, beta and of their velocities.

        The profiles are interpolated by cubic splines onto the quadrature points.
        """
        from scipy.interpolate import CubicSpline

        h = 1.0 / self.nel
        xq = np.concatenate([e * h + (self._gx + 1) * h / 2 for e in range(self.nel)])
        wq = np.tile(self._gw * h / 2, self.nel)
        Eq = self._eval_matrix(xq)
        rhs = lambda g: Eq.T @ (wq * CubicSpline(f.x, g)(xq))  # noqa: E731
        solve = lambda g: np.linalg.solve(self.M0, rhs(g))  # noqa: E731
        return np.concatenate([solve(f.w), solve(f.alpha), solve(f.beta),
                               solve(f.w_t), solve(f.alpha_t), solve(f.beta_t)])

    def X(self, y: np.ndarray) -> np.ndarray:
        """``(w(0), alpha(0), beta(0))`` (dof 0 of each field)."""
        y = np.asarray(y, dtype=float)
        return y[..., [0, self.ndof, 2 * self.ndof]]

    def norm(self, y: np.ndarray) -> np.ndarray:
        """Modal norm Omega_n = sum of |.|_H1^2 of w, alpha, beta and |.|^2 of their velocities."""
        y = np.asarray(y, dtype=float)
        nd = self.ndof
        H = self.M0 + self.K1
        out = 0.0
        for c in range(3):
            q = y[..., c * nd:(c + 1) * nd]
            qd = y[..., (3 + c) * nd:(4 + c) * nd]
            out = out + np.einsum("...i,ij,...j->...", q, H, q) + np.einsum("...i,ij,...j->...", qd, self.M0, qd)
        return out

    def stored_energy(self, y: np.ndarray) -> np.ndarray:
        """``(q'^T Mass q' + q^T K q) / 2``: conserved when theta = xi = 0 and U = 0."""
        y = np.asarray(y, dtype=float)
        n3 = 3 * self.ndof
        q, qd = y[..., :n3], y[..., n3:]
        return 0.5 * (np.einsum("...i,ij,...j->...", qd, self.Mass, qd)
                      + np.einsum("...i,ij,...j->...", q, self.K, q))

    # ------------------------------------------------------------------ dynamics
    def spectrum(self) -> np.ndarray:
        """Eigenvalues of the first-order system matrix, largest real part first."""
        ev = np.linalg.eigvals(self.A)
        return ev[np.argsort(-ev.real)]

    def _propagator(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        dt = float(dt)
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt = {dt!r} must be a positive finite number")
        if dt not in self._cache:
            n = self.n_state
            M = np.zeros((n + 3, n + 3))
            M[:n, :n] = self.A * dt
            M[:n, n:] = self.B * dt
            E = sla.expm(M)
            self._cache = {dt: (E[:n, :n].copy(), E[:n, n:].copy())}
        return self._cache[dt]

    def step(self, y: np.ndarray, U, dt: float) -> np.ndarray:
        """One exact step with the loads ``U = (U1, U2, U3)`` held constant."""
        Phi, Gam = self._propagator(dt)
        return Phi @ np.asarray(y, dtype=float) + Gam @ np.asarray(U, dtype=float)

    def simulate(self, y0: np.ndarray, t_end: float, dt: float, U=None, store_every: int = 1) -> FEMResult:
        """Simulate with loads ``U`` (None, (3,), or callable ``U(t, y)``), held on each step."""
        nsteps = int(round(t_end / dt))
        if nsteps < 1 or abs(nsteps * dt - t_end) > 1e-9 * max(1.0, t_end):
            raise ValueError(f"t_end = {t_end!r} must be a positive multiple of dt = {dt!r}")
        Phi, Gam = self._propagator(dt)
        y = np.asarray(y0, dtype=float).copy()
        ts, ys = [], []
        for k in range(nsteps + 1):
            if k % store_every == 0 or k == nsteps:
                ts.append(k * dt)
                ys.append(y.copy())
            if k < nsteps:
                if U is None:
                    y = Phi @ y
                else:
                    Uk = np.asarray(U(k * dt, y) if callable(U) else U, dtype=float)
                    y = Phi @ y + Gam @ Uk
        return FEMResult(self, np.array(ts), np.array(ys))
