"""The backstepping state-feedback law of one mode and the backstepping transformation.

In Riemann variables (``eq_Uin``)::

    U_in = Z(1) = int_0^1 K(1,y) Z(y) dy + int_0^1 L(1,y) Y(y) dy + Phi(1) X

and in physical inputs (no Appendix B: :meth:`RiemannModel.physical_input`
inverts ``Z(1) = riemann_input(U1, U2, U3, Y(1), alpha(1))``)::

    U4 = (p(1)/k1(1) + q(1)/k2(1))/2,  U1 = k'Gh (U4 - alpha(1))
    U2 = (r(1) + s(1))/2,              U3 = (u(1) + v(1))/2 + (n pi/L) alpha(1)

with ``alpha(1) = x2 + int_0^1 (r + s)/2 dx``. Every map here is linear in the
state ``(Z, Y, X)`` given on an arbitrary increasing grid on [0, 1] and is
returned as quadrature weights, so that a simulator can close the loop exactly
(``RiemannPlant.close_loop(Kz, Ky, Kx)``).

Quadrature: the state is interpolated by local cubic Lagrange polynomials on
its grid, ``K(1,.)`` by the linear interpolant of its continuous part plus the
exact jumps (``y = lambda1/lambda2`` for ``K_21``, ``y = lambda2/lambda3`` for
``K_32``), and the products are integrated exactly (Gauss) on the union of both
grids and the jump points. A plain nodal rule would integrate across the jumps
and be only first order.
"""
from __future__ import annotations


import numpy as np

from fmu_controller.kernels import FeedbackGains, Jump, KernelSolution
from fmu_controller.riemann import RiemannModel
from fmu_common.parameters import ParameterError

__all__ = ["StateFeedbackLaw", "BacksteppingTransform", "functional_weights", "interpolation_matrix"]

_G3X, _G3W = np.polynomial.legendre.leggauss(3)


def _check_grid(x: np.ndarray, name: str = "x") -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 2:
        raise ParameterError(f"{name} must be a 1-D grid with at least 2 nodes, got shape {x.shape}")
    if not np.all(np.isfinite(x)) or np.any(np.diff(x) <= 0.0):
        raise ParameterError(f"{name} must be finite and strictly increasing")
    if abs(x[0]) > 1e-12 or abs(x[-1] - 1.0) > 1e-12:
        raise ParameterError(f"{name} must run from 0 to 1, got [{x[0]!r}, {x[-1]!r}]")
    return x


def interpolation_matrix(x: np.ndarray, t: np.ndarray, order: int = 3) -> np.ndarray:
    """``B[q, j]``: value at ``t[q]`` of the local Lagrange interpolant (degree ``order``) of nodes ``x``.

    The stencil is the ``order + 1`` nodes around ``t``, shifted inwards at the
    ends (never extrapolating).
    """
    x = np.asarray(x, float)
    t = np.asarray(t, float)
    p = min(order, x.size - 1)
    cell = np.clip(np.searchsorted(x, t, side="right") - 1, 0, x.size - 2)
    base = np.clip(cell - (p - 1) // 2, 0, x.size - 1 - p)
    B = np.zeros((t.size, x.size))
    idx = base[:, None] + np.arange(p + 1)[None, :]
    X = x[idx]
    for q in range(p + 1):
        w = np.ones(t.size)
        for l in range(p + 1):
            if l != q:
                w *= (t - X[:, l]) / (X[:, q] - X[:, l])
        B[np.arange(t.size), idx[:, q]] += w
    return B


def functional_weights(ky: np.ndarray, Kc: np.ndarray, jumps: tuple[tuple[float, np.ndarray], ...],
                       x: np.ndarray, upper: float = 1.0, order: int = 3) -> np.ndarray:
    """Weights ``W (3, 3, nx)`` with ``int_0^upper K(y) V(y) dy = sum_{c,j} W[:, c, j] V[c, j]``.

    Parameters
    ----------
    ky, Kc : kernel nodes on ``[0, upper]`` and the continuous part ``Kc (len(ky), 3, 3)``
        (linearly interpolated).
    jumps : tuple of ``(y_jump, J (3, 3))``
        ``K(y) = Kc(y) + sum J H(y - y_jump)``.
    x : the state grid (``V`` is interpolated on it with degree ``order``).
    """
    ky = np.asarray(ky, float)
    brk = np.concatenate([ky, x[x < upper], [upper], [yj for yj, _ in jumps if 0.0 < yj < upper]])
    brk = np.unique(np.clip(brk, 0.0, upper))
    a, b = brk[:-1], brk[1:]
    keep = b - a > 1e-14
    a, b = a[keep], b[keep]
    half = 0.5 * (b - a)
    t = ((a + b) / 2)[:, None] + half[:, None] * _G3X[None, :]
    w = (half[:, None] * _G3W[None, :]).ravel()
    t = t.ravel()
    Kt = np.empty((t.size, 3, 3))
    for i in range(3):
        for j in range(3):
            Kt[:, i, j] = np.interp(t, ky, Kc[:, i, j])
    for yj, J in jumps:
        Kt += (t > yj)[:, None, None] * J
    B = interpolation_matrix(x, t, order)
    return np.einsum("q,qic,qj->icj", w, Kt, B)


def _gain_jumps(jumps: tuple[Jump, ...], x: float) -> tuple[tuple[float, np.ndarray], ...]:
    out = []
    for jp in jumps:
        J = np.zeros((3, 3))
        J[jp.i, jp.j] = jp.value
        out.append((jp.slope * x, J))
    return tuple(out)


class StateFeedbackLaw:
    """``eq_Uin`` of one mode as linear functionals on the state grid ``x``.

    Parameters
    ----------
    gains : FeedbackGains or KernelSolution
        From :func:`fmu_controller.kernels.feedback_gains` (cached) or a solve.
    x : ndarray
        State grid, strictly increasing from 0 to 1 (``Z``, ``Y`` are given at
        these nodes, all of them including both ends).
    order : int
        Degree of the state interpolation used by the quadrature (3 by default).

    Attributes
    ----------
    Kz, Ky : ndarray (3, 3, nx)
        ``U_in = einsum('icj,cj->i', Kz, Z) + einsum('icj,cj->i', Ky, Y) + Kx @ X``.
    Kx : ndarray (3, 3)
        ``Phi(1)``.
    alpha1_z, alpha1_y : ndarray (3, nx), alpha1_x : ndarray (3,)
        ``alpha(1) = x2 + int_0^1 (r + s)/2``, same quadrature.
    """

    def __init__(self, gains: FeedbackGains | KernelSolution, x: np.ndarray, order: int = 3) -> None:
        if isinstance(gains, KernelSolution):
            gains = gains.gains()
        if not isinstance(gains, FeedbackGains):
            raise ParameterError(f"gains = {gains!r} must be FeedbackGains or KernelSolution")
        self.gains = gains
        self.model = RiemannModel(gains.params, gains.n)
        self.x = _check_grid(x)
        self.Kz = functional_weights(gains.y, gains.Kc, _gain_jumps(gains.jumps, 1.0), self.x, 1.0, order)
        self.Ky = functional_weights(gains.y, gains.L, (), self.x, 1.0, order)
        self.Kx = np.array(gains.Phi, dtype=float)
        # alpha(1): int_0^1 (r + s)/2 dx + x2
        # (no jumps here: degree 5 matches the simulator's 6th-order rule more closely)
        one = functional_weights(np.array([0.0, 1.0]), np.broadcast_to(np.eye(3), (2, 3, 3)), (), self.x, 1.0,
                                 max(order, 5))
        q = one[0, 0]                     # int_0^1 V dx = q @ V
        self.alpha1_z = np.zeros((3, self.x.size))
        self.alpha1_z[1] = 0.5 * q
        self.alpha1_y = self.alpha1_z.copy()
        self.alpha1_x = np.array([0.0, 1.0, 0.0])

    # --- Riemann form -------------------------------------------------------------
    def riemann_weights(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(Kz, Ky, Kx)`` for ``RiemannPlant(input="riemann").close_loop``."""
        return self.Kz.copy(), self.Ky.copy(), self.Kx.copy()

    def riemann_input(self, Z: np.ndarray, Y: np.ndarray, X: np.ndarray) -> np.ndarray:
        """``U_in = Z(1)`` (shape ``(..., 3)``) for states ``Z, Y (..., 3, nx)``, ``X (..., 3)``."""
        return (np.einsum("icj,...cj->...i", self.Kz, Z) + np.einsum("icj,...cj->...i", self.Ky, Y)
                + np.einsum("ic,...c->...i", self.Kx, X))

    def alpha1(self, Z: np.ndarray, Y: np.ndarray, X: np.ndarray) -> np.ndarray:
        return (np.einsum("cj,...cj->...", self.alpha1_z, Z) + np.einsum("cj,...cj->...", self.alpha1_y, Y)
                + np.einsum("c,...c->...", self.alpha1_x, X))

    # --- physical inputs ------------------------------------------------------------
    def physical_input(self, Z: np.ndarray, Y: np.ndarray, X: np.ndarray) -> np.ndarray:
        """``(U1, U2, U3)`` of this mode: shear force, bending and twisting moment at x = 1."""
        Y = np.asarray(Y, float)
        return self.model.physical_input(self.riemann_input(Z, Y, X), Y[..., :, -1], self.alpha1(Z, Y, X))

    def physical_weights(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(Wz, Wy, Wx)``: ``(U1, U2, U3) = Wz . Z + Wy . Y + Wx @ X`` (same layout as :meth:`riemann_weights`).

        Built from :meth:`RiemannModel.physical_input`, which is linear in
        ``(Z(1), Y(1), alpha(1))``: its columns are obtained by unit inputs.
        """
        nx = self.x.size
        m = self.model
        # physical_input(Z1, Y1, a1) = P1 Z1 + P2 Y1 + p3 a1
        P1 = np.stack([m.physical_input(e, np.zeros(3), 0.0) for e in np.eye(3)], axis=1)
        P2 = np.stack([m.physical_input(np.zeros(3), e, 0.0) for e in np.eye(3)], axis=1)
        p3 = m.physical_input(np.zeros(3), np.zeros(3), 1.0)
        Wz = np.einsum("ik,kcj->icj", P1, self.Kz) + p3[:, None, None] * self.alpha1_z[None]
        Wy = np.einsum("ik,kcj->icj", P1, self.Ky) + p3[:, None, None] * self.alpha1_y[None]
        Wy[:, :, nx - 1] += P2
        Wx = P1 @ self.Kx + np.outer(p3, self.alpha1_x)
        return Wz, Wy, Wx


class BacksteppingTransform:
    """``sigma(x) = Z - int_0^x K Z - int_0^x L Y - Phi X`` at the kernel nodes, from a state on grid ``x``.

    Parameters
    ----------
    sol : KernelSolution
    x : ndarray
        State grid (0 to 1).

    Attributes
    ----------
    xs : ndarray (N+1,)
        The kernel nodes where ``sigma`` is evaluated.
    Tz, Ty : ndarray (N+1, 3, 3, nx), Tx : ndarray (N+1, 3, 3)
        ``sigma[m] = Tz[m] . Z + Ty[m] . Y + Tx[m] @ X``.
    """

    def __init__(self, sol: KernelSolution, x: np.ndarray, order: int = 3) -> None:
        if not isinstance(sol, KernelSolution):
            raise ParameterError(f"sol = {sol!r} must be a KernelSolution (the full kernels)")
        self.sol = sol
        self.x = _check_grid(x)
        xs = sol.x
        N = xs.size - 1
        nx = self.x.size
        self.xs = xs
        Tz = np.zeros((N + 1, 3, 3, nx))
        Ty = np.zeros_like(Tz)
        B = interpolation_matrix(self.x, xs, order)        # Z(x_m) from the state
        for m in range(N + 1):
            Tz[m] = np.eye(3)[:, :, None] * B[m][None, None, :]
            if m > 0:
                ky = xs[:m + 1]
                Tz[m] -= functional_weights(ky, sol.Kc[m, :m + 1], _gain_jumps(sol.jumps, xs[m]), self.x,
                                            xs[m], order)
                Ty[m] -= functional_weights(ky, sol.L[m, :m + 1], (), self.x, xs[m], order)
        self.Tz, self.Ty, self.Tx = Tz, Ty, -sol.Phi.copy()

    def __call__(self, Z: np.ndarray, Y: np.ndarray, X: np.ndarray) -> np.ndarray:
        """``sigma`` of shape ``(..., N+1, 3)`` for ``Z, Y (..., 3, nx)`` and ``X (..., 3)``."""
        return (np.einsum("micj,...cj->...mi", self.Tz, Z) + np.einsum("micj,...cj->...mi", self.Ty, Y)
                + np.einsum("mic,...c->...mi", self.Tx, X))

    def norm(self, sigma: np.ndarray) -> np.ndarray:
        """``||sigma||_{L2(0,1)}`` (trapezoid on the kernel nodes), over the last two axes."""
        return np.sqrt(np.trapezoid(np.sum(sigma**2, axis=-1), self.xs, axis=-1))


