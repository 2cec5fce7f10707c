"""The modal model of one Fourier mode and its Riemann (characteristic) form.

For a spanwise mode ``n`` with wavenumber ``k = n pi / L`` and shear stiffness
``b = a/eps`` the plate reduces to the 1-D Timoshenko system (``eq_1dwave``)::

    eps w_tt = w_xx - alpha_x - k^2 w + k beta + theta w_t + xi w_x
    mu1 a_tt = alpha_xx + b (w_x - alpha) - k^2 alpha - k beta_x
    mu2 b_tt = beta_xx - k^2 beta + b (k w - beta) + k alpha_x

with ``w_x = alpha, alpha_x = 0, beta_x = -k alpha`` at x = 0 and
``w_x = alpha + U1/b, alpha_x = U2, beta_x = -k alpha + U3`` at x = 1.

The Riemann variables (``eq_riemann``..``eq_rie``)::

    p = k1(x) (w_x + sqrt(eps) w_t),   q = k2(x) (w_x - sqrt(eps) w_t)
    r = alpha_x + sqrt(mu1) alpha_t,   s = alpha_x - sqrt(mu1) alpha_t
    u = beta_x + sqrt(mu2) beta_t,     v = beta_x - sqrt(mu2) beta_t
    X = (w(0), alpha(0), beta(0)),     k1 = exp(sqrt(eps) c1bar x), k2 = exp(sqrt(eps) c2bar x)

turn it into (``eq_matrix``..``eq_matrix5``)::

    Z_t =  Sigma Z_x + Gzz(x) Z + Gzy(x) Y + F13(x) X + int_0^x F14(x,y) Z(y) + F15(x,y) Y(y) dy
    Y_t = -Sigma Y_x + Gyz(x) Z + Gyy(x) Y + F23(x) X + int_0^x F24(x,y) Z(y) + F25(x,y) Y(y) dy
    X'  = A X + Sigma Z(0),   Z(1) = U_in,   Y(0) = C Z(0) + D X

where the paper writes ``F11 (Z+Y) + F12 (Z-Y)``, i.e. ``Gzz = F11 + F12`` and
``Gzy = F11 - F12`` (likewise ``Gyz = F21 + F22``, ``Gyy = F21 - F22``). Every
coefficient below was re-derived from the Timoshenko system; they agree with
the paper's Appendix A (``tests/test_riemann.py`` checks the derivation
numerically on a manufactured state).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from scipy.integrate import cumulative_trapezoid

from fmu_common.parameters import PlateParameters, check_mode

__all__ = ["RiemannModel", "ModalFields"]


@dataclass(frozen=True)
class ModalFields:
    """One mode's physical state on an x-grid: the nine 1-D profiles.

    Every attribute is an array of the shape of ``x`` (or a leading batch
    shape followed by it).
    """

    x: np.ndarray
    w: np.ndarray
    w_t: np.ndarray
    w_x: np.ndarray
    alpha: np.ndarray
    alpha_t: np.ndarray
    alpha_x: np.ndarray
    beta: np.ndarray
    beta_t: np.ndarray
    beta_x: np.ndarray

    def energy_density(self) -> np.ndarray:
        """Integrand of the modal norm Omega_n (Theorem 2): H1 parts plus velocities."""
        return (
            self.w**2 + self.w_x**2 + self.alpha**2 + self.alpha_x**2 + self.beta**2
            + self.beta_x**2 + self.w_t**2 + self.alpha_t**2 + self.beta_t**2
        )

    def norm(self) -> np.ndarray:
        """Omega_n = |w|_H1^2 + |alpha|_H1^2 + |beta|_H1^2 + |w_t|^2 + |alpha_t|^2 + |beta_t|^2."""
        return np.trapezoid(self.energy_density(), self.x, axis=-1)

    def values(self) -> dict[str, np.ndarray]:
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "x"}


class RiemannModel:
    """Coefficients of the Riemann form of Fourier mode ``n``.

    Parameters
    ----------
    params : PlateParameters
        The (design) plate parameters.
    n : int
        Fourier mode index, ``n >= 0``.

    Notes
    -----
    Matrix-valued functions take arrays and return arrays with two trailing
    axes of length 3, e.g. ``Gzz(x)`` has shape ``x.shape + (3, 3)`` and
    ``F14(x, y)`` has shape ``broadcast(x, y).shape + (3, 3)``.
    """

    def __init__(self, params: PlateParameters, n: int) -> None:
        self.params = params
        self.n = check_mode(n)
        self.k = params.wavenumber(self.n)
        self.b = params.kGh
        self.se = math.sqrt(params.eps)
        self.s1 = math.sqrt(params.mu1)
        self.s2 = math.sqrt(params.mu2)
        self.lam = np.array(params.speeds)
        self.Sigma = np.diag(self.lam)
        k, se, s2 = self.k, self.se, self.s2
        self.A = np.array([[0.0, -1.0 / se, 0.0], [0.0, 0.0, 0.0], [0.0, k / s2, 0.0]])
        self.C = -np.eye(3)
        self.D = np.array([[0.0, 2.0, 0.0], [0.0, 0.0, 0.0], [0.0, -2.0 * k, 0.0]])
        # exponents of the Riemann weights k1 = exp(g1 x), k2 = exp(g2 x)
        self.g1 = se * params.c1bar
        self.g2 = se * params.c2bar

    def __repr__(self) -> str:
        return f"RiemannModel(n={self.n}, {self.params!r})"

    # --- weights ------------------------------------------------------------
    def k1(self, x: np.ndarray | float) -> np.ndarray:
        return np.exp(self.g1 * np.asarray(x, dtype=float))

    def k2(self, x: np.ndarray | float) -> np.ndarray:
        return np.exp(self.g2 * np.asarray(x, dtype=float))

    # --- local coupling -----------------------------------------------------
    def _mat(self, shape: tuple[int, ...], entries: dict[tuple[int, int], object]) -> np.ndarray:
        out = np.zeros(shape + (3, 3))
        for (i, j), val in entries.items():
            out[..., i, j] = val
        return out

    def Gzz(self, x: np.ndarray | float) -> np.ndarray:
        """Coefficient of Z in the Z equation (``F11 + F12``)."""
        x = np.asarray(x, dtype=float)
        K1 = self.k1(x)
        b, k, se, s1, s2 = self.b, self.k, self.se, self.s1, self.s2
        return self._mat(x.shape, {
            (0, 1): -K1 / (2 * se),
            (1, 0): b / (2 * s1 * K1), (1, 2): -k / (2 * s1),
            (2, 1): k / (2 * s2),
        })

    def Gzy(self, x: np.ndarray | float) -> np.ndarray:
        """Coefficient of Y in the Z equation (``F11 - F12``)."""
        x = np.asarray(x, dtype=float)
        K1, K2 = self.k1(x), self.k2(x)
        b, k, se, s1, s2 = self.b, self.k, self.se, self.s1, self.s2
        c2bar = self.params.c2bar
        return self._mat(x.shape, {
            (0, 0): c2bar * K1 / K2, (0, 1): -K1 / (2 * se),
            (1, 0): b / (2 * s1 * K2), (1, 2): -k / (2 * s1),
            (2, 1): k / (2 * s2),
        })

    def Gyz(self, x: np.ndarray | float) -> np.ndarray:
        """Coefficient of Z in the Y equation (``F21 + F22``)."""
        x = np.asarray(x, dtype=float)
        K1, K2 = self.k1(x), self.k2(x)
        b, k, se, s1, s2 = self.b, self.k, self.se, self.s1, self.s2
        c1bar = self.params.c1bar
        return self._mat(x.shape, {
            (0, 0): -c1bar * K2 / K1, (0, 1): K2 / (2 * se),
            (1, 0): -b / (2 * s1 * K1), (1, 2): k / (2 * s1),
            (2, 1): -k / (2 * s2),
        })

    def Gyy(self, x: np.ndarray | float) -> np.ndarray:
        """Coefficient of Y in the Y equation (``F21 - F22``)."""
        x = np.asarray(x, dtype=float)
        K2 = self.k2(x)
        b, k, se, s1, s2 = self.b, self.k, self.se, self.s1, self.s2
        return self._mat(x.shape, {
            (0, 1): K2 / (2 * se),
            (1, 0): -b / (2 * s1 * K2), (1, 2): k / (2 * s1),
            (2, 1): -k / (2 * s2),
        })

    # the paper's names
    def F11(self, x):
        return 0.5 * (self.Gzz(x) + self.Gzy(x))

    def F12(self, x):
        return 0.5 * (self.Gzz(x) - self.Gzy(x))

    def F21(self, x):
        return 0.5 * (self.Gyz(x) + self.Gyy(x))

    def F22(self, x):
        return 0.5 * (self.Gyz(x) - self.Gyy(x))

    # --- ODE states inside the domain -----------------------------------------
    def F13(self, x: np.ndarray | float) -> np.ndarray:
        """Coefficient of X in the Z equation."""
        x = np.asarray(x, dtype=float)
        K1 = self.k1(x)
        b, k, se, s1, s2 = self.b, self.k, self.se, self.s1, self.s2
        return self._mat(x.shape, {
            (0, 0): -k**2 * K1 / se, (0, 2): k * K1 / se,
            (1, 1): -(k**2 + b) / s1,
            (2, 0): b * k / s2, (2, 2): -(k**2 + b) / s2,
        })

    def F23(self, x: np.ndarray | float) -> np.ndarray:
        """Coefficient of X in the Y equation."""
        x = np.asarray(x, dtype=float)
        K2 = self.k2(x)
        b, k, se, s1, s2 = self.b, self.k, self.se, self.s1, self.s2
        return self._mat(x.shape, {
            (0, 0): k**2 * K2 / se, (0, 2): -k * K2 / se,
            (1, 1): (k**2 + b) / s1,
            (2, 0): -b * k / s2, (2, 2): (k**2 + b) / s2,
        })

    # --- Volterra integral couplings ------------------------------------------
    def _integral(self, x, y, Kx, Ky, sign: float) -> np.ndarray:
        # Kx: weight of the equation (k1(x) for Z rows, k2(x) for Y rows);
        # Ky: weight of the integrated variable (k1(y) for Z(y), k2(y) for Y(y)).
        b, k, se, s1, s2 = self.b, self.k, self.se, self.s1, self.s2
        shape = np.broadcast(x, y).shape
        return sign * self._mat(shape, {
            (0, 0): -k**2 * Kx / (2 * se * Ky), (0, 2): k * Kx / (2 * se) * np.ones(shape),
            (1, 1): -(k**2 + b) / (2 * s1),
            (2, 0): b * k / (2 * s2 * Ky) * np.ones(shape), (2, 2): -(k**2 + b) / (2 * s2),
        })

    def F14(self, x, y) -> np.ndarray:
        """Kernel of ``int_0^x F14(x,y) Z(y) dy`` in the Z equation."""
        x, y = np.asarray(x, float), np.asarray(y, float)
        return self._integral(x, y, self.k1(x), self.k1(y), 1.0)

    def F15(self, x, y) -> np.ndarray:
        """Kernel of ``int_0^x F15(x,y) Y(y) dy`` in the Z equation."""
        x, y = np.asarray(x, float), np.asarray(y, float)
        return self._integral(x, y, self.k1(x), self.k2(y), 1.0)

    def F24(self, x, y) -> np.ndarray:
        """Kernel of ``int_0^x F24(x,y) Z(y) dy`` in the Y equation."""
        x, y = np.asarray(x, float), np.asarray(y, float)
        return self._integral(x, y, self.k2(x), self.k1(y), -1.0)

    def F25(self, x, y) -> np.ndarray:
        """Kernel of ``int_0^x F25(x,y) Y(y) dy`` in the Y equation."""
        x, y = np.asarray(x, float), np.asarray(y, float)
        return self._integral(x, y, self.k2(x), self.k2(y), -1.0)

    # --- changes of variables ---------------------------------------------------
    def to_riemann(self, f: ModalFields) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Riemann variables ``Z = (p, r, u)``, ``Y = (q, s, v)`` (shape ``(..., 3, nx)``) and ``X``."""
        K1, K2 = self.k1(f.x), self.k2(f.x)
        Z = np.stack([K1 * (f.w_x + self.se * f.w_t), f.alpha_x + self.s1 * f.alpha_t,
                      f.beta_x + self.s2 * f.beta_t], axis=-2)
        Y = np.stack([K2 * (f.w_x - self.se * f.w_t), f.alpha_x - self.s1 * f.alpha_t,
                      f.beta_x - self.s2 * f.beta_t], axis=-2)
        X = np.stack([f.w[..., 0], f.alpha[..., 0], f.beta[..., 0]], axis=-1)
        return Z, Y, X

    def to_physical(self, x: np.ndarray, Z: np.ndarray, Y: np.ndarray, X: np.ndarray) -> ModalFields:
        """Invert :meth:`to_riemann` (``eq:w1``; trapezoidal integration from x = 0).

        The paper's Appendix E ``convert`` misses the 1/2 in the w line; the
        form here follows ``eq:w1``.
        """
        x = np.asarray(x, dtype=float)
        K1, K2 = self.k1(x), self.k2(x)
        p, r, u = Z[..., 0, :], Z[..., 1, :], Z[..., 2, :]
        q, s, v = Y[..., 0, :], Y[..., 1, :], Y[..., 2, :]
        w_x = 0.5 * (p / K1 + q / K2)
        alpha_x = 0.5 * (r + s)
        beta_x = 0.5 * (u + v)
        X = np.asarray(X)

        def prim(g, g0):
            return g0[..., None] + cumulative_trapezoid(g, x, axis=-1, initial=0.0)

        return ModalFields(
            x=x,
            w=prim(w_x, X[..., 0]), w_t=(p / K1 - q / K2) / (2 * self.se), w_x=w_x,
            alpha=prim(alpha_x, X[..., 1]), alpha_t=(r - s) / (2 * self.s1), alpha_x=alpha_x,
            beta=prim(beta_x, X[..., 2]), beta_t=(u - v) / (2 * self.s2), beta_x=beta_x,
        )

    # --- boundary inputs ----------------------------------------------------------
    def riemann_input(self, U1: float, U2: float, U3: float, Y1: np.ndarray, alpha1: float) -> np.ndarray:
        """``Z(1)`` produced by physical inputs, given the outgoing ``Y(1)`` and ``alpha(1)``.

        From ``w_x(1) = alpha(1) + U1/b = (p/k1 + q/k2)/2`` and likewise for
        ``alpha_x(1) = U2 = (r+s)/2`` and ``beta_x(1) = U3 - k alpha(1) = (u+v)/2``.
        """
        Y1 = np.asarray(Y1, dtype=float)
        U4 = alpha1 + U1 / self.b
        U5 = U3 - self.k * alpha1
        K1, K2 = float(self.k1(1.0)), float(self.k2(1.0))
        return np.array([K1 * (2.0 * U4 - Y1[0] / K2), 2.0 * U2 - Y1[1], 2.0 * U5 - Y1[2]])

    def physical_input(self, Z1: np.ndarray, Y1: np.ndarray, alpha1: float) -> np.ndarray:
        """Physical inputs ``(U1, U2, U3)`` that make ``Z(1) = Z1``, given ``Y(1)`` and ``alpha(1)``.

        The inverse of :meth:`riemann_input`: ``U4 = (p/k1 + q/k2)/2``,
        ``U2 = (r + s)/2``, ``U5 = (u + v)/2``, ``U1 = b (U4 - alpha(1))``,
        ``U3 = U5 + k alpha(1)``. Appendix B's expansion of this in the
        kernels is not used.
        """
        Z1 = np.asarray(Z1, dtype=float)
        Y1 = np.asarray(Y1, dtype=float)
        K1, K2 = float(self.k1(1.0)), float(self.k2(1.0))
        U4 = 0.5 * (Z1[..., 0] / K1 + Y1[..., 0] / K2)
        U2 = 0.5 * (Z1[..., 1] + Y1[..., 1])
        U5 = 0.5 * (Z1[..., 2] + Y1[..., 2])
        return np.stack([self.b * (U4 - alpha1), U2, U5 + self.k * alpha1], axis=-1)
