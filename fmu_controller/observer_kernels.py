"""Observer kernels ``M_n``, ``N_n`` and the output-injection gains of one mode.

The observer error ``(Z~, Y~)`` of mode ``n`` (``docs/observer.md`` derives it)
obeys::

    Z~_t =  Sigma Z~_x + Gzz Z~ + Gzy Y~ + int_0^x F14 Z~ + F15 Y~ dy - P-(x) Z~(t,0)
    Y~_t = -Sigma Y~_x + Gyz Z~ + Gyy Y~ + int_0^x F24 Z~ + F25 Y~ dy - P+(x) Z~(t,0)
    Y~(t,0) = 0,   Z~(t,1) = R1 Y~(t,1) + B alpha~(t,1),
    alpha~(t,1) = e2^T int_0^1 (Z~ + Y~) dx / 2,   B = (2 k1(1), 0, -2 n pi / L)

(``Gzz = F11 + F12`` and so on, see :mod:`fmu_controller.riemann`; labels such
as ``eq_tibacz`` are the paper's equation labels, ``docs/model.md``). The Volterra
transformation (``eq_tibacz``, ``eq_tibacy``)::

    Z~ = sigma~ + int_0^x N(x,y) sigma~(y) dy,   Y~ = psi~ + int_0^x M(x,y) sigma~(y) dy

maps it to the target system when, on the triangle ``0 <= y <= x <= 1``::

    Sigma N_x + N_y Sigma = -Gzz(x) N - Gzy(x) M + N Omega(y) - F14
                            - int_y^x F14(x,s) N(s,y) + F15(x,s) M(s,y) ds
    Sigma M_x - M_y Sigma =  Gyy(x) M + Gyz(x) N - M Omega(y) + F24
                            + int_y^x F24(x,s) N(s,y) + F25(x,s) M(s,y) ds
    Sigma M(x,x) + M(x,x) Sigma = Gyz(x)
    N_ij(x,x) = -Gzz_ij(x) / (lambda_i - lambda_j)                    (i < j)
    omega_ij(x) = (lambda_i - lambda_j) N_ij(x,x) + Gzz_ij(x)          (i > j; Omega lower triangular)
    N(1,y) = R1 M(1,y) + E [I + int_y^1 N(x,y) + M(x,y) dx],  E = B e2^T / 2

and ``P+(x) = M(x,0) Sigma``, ``P-(x) = N(x,0) Sigma`` (``eq_P``). The last
line absorbs the part of ``alpha~(1)`` that depends on ``sigma~``; the part in
``psi~`` stays in the target, ``sigma~(1) = R1 psi~(1) + E int_0^1 psi~ dx``,
and dies with ``psi~``.

Numerics
--------
Every entry is transported along its characteristic: ``N_ij`` along
``(lambda_i, lambda_j)`` from its data on ``x = 1`` (all entries) or on the
diagonal (``i < j``), ``M_ij`` along ``(-lambda_i, lambda_j)`` from the
diagonal. Each node's value is its foot value plus the integral of the source
along the *whole* characteristic (trapezoidal rule at the grid-line crossings,
linear interpolation along the grid lines). ``N_ij`` (``i < j``) jumps by a
constant across its characteristic through the corner ``(1, 1)``, where its two
data disagree: ``N = Nc + sum J H`` with a continuous ``Nc``, and the Heaviside
parts are integrated exactly wherever they enter (sources along
characteristics, Volterra terms, the integral at x = 1), so the scheme is
second order. The Volterra integrals use the trapezoidal rule on a rank-one
factorisation of each entry of ``F14..F25``. The linear problem is solved by
successive approximation (``docs/observer.md``, section 4), which converges like a
Volterra series. Only ``M(., 0)`` and ``N(., 0)`` are needed at run time;
:func:`observer_kernels` caches them on disk.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import scipy.sparse as sp

from fmu_common.parameters import ParameterError, PlateParameters, check_mode, check_positive

from .cache import cached_arrays, default_cache_dir
from .kernel_common import (Jump, KernelResidualsBase, KernelSolutionBase, centred_differences,
                            interior_nodes_away, jumps_from_array, jumps_to_array, kernel_cache_key,
                            max_abs, target_coupling)
from .riemann import RiemannModel

__all__ = [
    "ObserverDesign",
    "ObserverKernels",
    "KernelSolution",
    "ObserverKernelResiduals",
    "X1_CONDITIONS",
    "x1_condition",
    "solve_observer_kernels",
    "observer_kernels",
    "kernel_residuals",
    "jump_locations",
    "Jump",
    "CornerJump",
    "default_cache_dir",
    "SOLVER_VERSION",
]

#: Bumped whenever the solver's numbers change, so stale cache files are not reused.
SOLVER_VERSION = "observer-kernels-1"

#: The conditions at x = 1 that can be imposed on the kernels (see :func:`x1_condition`).
X1_CONDITIONS = ("corrected", "no_alpha", "paper", "collocated")


@dataclass(frozen=True)
class ObserverDesign:
    """Design choices of the boundary observer of one mode.

    Parameters
    ----------
    l : tuple of 3 floats
        Output-injection gains ``L1, L2, L3 > 0`` (``eq_lx``): the estimate of
        ``X`` converges like ``exp(-L1 t/sqrt(eps))``, ``exp(-L2 t/sqrt(mu1))``,
        ``exp(-L3 t/sqrt(mu2))``.
    x1_condition : {"corrected", "no_alpha", "paper", "collocated"}
        Which condition at ``x = 1`` the observer and its kernels use.
        ``"collocated"`` is the robust variant of ``docs/collocated.md``: the
        observer's condition at x = 1 takes the measured ``Y(1)`` and
        ``alpha(1)``, so ``Z~(1) = 0`` and the kernel condition is ``N(1,y) = 0``.
        ``"corrected"`` (default) is the one derived in ``docs/observer.md``:
        true ``R1 = diag(-k1(1)/k2(1), -1, -1)`` and the ``alpha~(1)`` term
        absorbed into the kernel condition. ``"no_alpha"`` keeps the true R1
        and the estimate ``alpha_hat(1)`` in the observer but drops the
        ``alpha~(1)`` term from the kernels. ``"paper"`` is the paper's
        ``h1``, ``h2`` (``eq_hatbc``) with ``N(1,y) = R1 M(1,y)``
        (``docs/observer.md``, section 5). The last two are kept to measure
        what the correction buys; they do not give finite-time estimation.
    include_F13_F23 : bool
        Include ``F13 X`` and ``F23 X`` (with the measured X) in the observer.
        The paper leaves them out (``eq_hat``); without them the error system
        is not the one the kernels are designed for.
    """

    l: tuple[float, float, float] = (5.0, 5.0, 5.0)
    x1_condition: str = "corrected"
    include_F13_F23: bool = True

    def __post_init__(self) -> None:
        try:
            values = tuple(self.l)
        except TypeError as exc:
            raise ParameterError(f"observer gains l = {self.l!r} must be a sequence of 3 numbers") from exc
        if len(values) != 3:
            raise ParameterError(f"observer gains l = {self.l!r} must have 3 entries (L1, L2, L3), got {len(values)}")
        object.__setattr__(self, "l", tuple(check_positive(f"observer gain L{i + 1}", v, "an observer gain sets a decay rate")
                                           for i, v in enumerate(values)))
        if self.x1_condition not in X1_CONDITIONS:
            raise ParameterError(
                f"x1_condition = {self.x1_condition!r} must be one of {X1_CONDITIONS}"
            )
        if not isinstance(self.include_F13_F23, bool):
            raise ParameterError(f"include_F13_F23 = {self.include_F13_F23!r} must be a bool")

    def Lx(self, params: PlateParameters) -> np.ndarray:
        """``L_x = diag(L1/sqrt(eps), L2/sqrt(mu1), L3/sqrt(mu2))`` (``eq_lx``)."""
        return np.diag(np.array(self.l) * np.array(params.speeds))

    def rates(self, params: PlateParameters) -> np.ndarray:
        """Designed decay rates of ``X~``: the diagonal of :meth:`Lx`."""
        return np.array(self.l) * np.array(params.speeds)


def x1_condition(model: RiemannModel, condition: str = "corrected") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(R1, B, E)`` of the error condition ``Z~(1) = R1 Y~(1) + B alpha~(1)``.

    ``E = B e2^T / 2`` is what the kernel condition at x = 1 uses. For
    ``"no_alpha"`` and ``"paper"``, B (and E) are returned as zero: those
    variants ignore alpha~(1) in the kernels; ``"paper"`` also uses the
    paper's ``h2`` instead of ``-k1(1)/k2(1)``. For ``"collocated"`` the
    observer uses the measured ``Y(1)``, ``alpha(1)``, so ``Y~(1)`` and
    ``alpha~(1)`` do not enter: ``R1 = B = E = 0`` (``docs/collocated.md``).
    """
    if condition not in X1_CONDITIONS:
        raise ParameterError(f"x1_condition = {condition!r} must be one of {X1_CONDITIONS}")
    K1, K2 = float(model.k1(1.0)), float(model.k2(1.0))
    if condition == "collocated":
        return np.zeros((3, 3)), np.zeros(3), np.zeros((3, 3))
    if condition == "paper":
        e = math.exp(-model.g1)
        h2 = -e / (2.0 - e)
        R1 = np.diag([h2, -1.0, -1.0])
    else:
        R1 = np.diag([-K1 / K2, -1.0, -1.0])
    B = np.array([2.0 * K1, 0.0, -2.0 * model.k]) if condition == "corrected" else np.zeros(3)
    E = np.outer(B, [0.0, 1.0, 0.0]) / 2.0
    return R1, B, E


def jump_locations(lam: np.ndarray) -> dict[tuple[int, int], float]:
    """Where ``N_ij(x, 0)`` (``i < j``) may jump: ``x = 1 - lambda_i/lambda_j``.

    The diagonal data and the x = 1 data of ``N_ij`` (``i < j``) disagree at
    the corner (1, 1); the disagreement travels along the characteristic
    through the corner, of slope ``lambda_j/lambda_i``, and meets y = 0 there.
    """
    return {(i, j): 1.0 - lam[i] / lam[j] for i in range(3) for j in range(3) if i < j}


# --------------------------------------------------------------------------------------------
# grid helpers
# --------------------------------------------------------------------------------------------
class _Grid:
    """Uniform triangle grid ``x_m = m h``, ``y_k = k h``, ``0 <= k <= m <= n``.

    Arrays are stored on the full square ``[m, k]`` (entries with k > m unused),
    flattened as ``m (n+1) + k``.
    """

    def __init__(self, n: int) -> None:
        self.n = n
        self.h = 1.0 / n
        self.x = np.linspace(0.0, 1.0, n + 1)
        m, k = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        self.valid = k <= m
        self.mv = m[self.valid]
        self.kv = k[self.valid]
        self.size = (n + 1) ** 2

    def flat(self, m, k):
        return m * (self.n + 1) + k


def _interp_vertical(g: _Grid, mcol: np.ndarray, y: np.ndarray):
    """Linear interpolation on the vertical grid line ``x = x_mcol`` at height y (<= x)."""
    h = g.h
    k0 = np.floor(y / h + 1e-9).astype(int)
    k0 = np.clip(k0, 0, np.maximum(mcol - 1, 0))
    w1 = np.clip((y - k0 * h) / h, 0.0, 1.0)
    k1 = np.minimum(k0 + 1, mcol)
    return g.flat(mcol, k0), g.flat(mcol, k1), 1.0 - w1, w1


def _interp_horizontal(g: _Grid, krow: np.ndarray, x: np.ndarray):
    """Linear interpolation on the horizontal grid line ``y = y_krow`` at abscissa x (>= y)."""
    n, h = g.n, g.h
    m0 = np.floor(x / h + 1e-9).astype(int)
    m0 = np.clip(m0, krow, n - 1)
    m0 = np.maximum(m0, 0)
    w1 = np.clip((x - m0 * h) / h, 0.0, 1.0)
    m1 = np.minimum(m0 + 1, n)
    return g.flat(m0, krow), g.flat(m1, krow), 1.0 - w1, w1


def _interp_diagonal(g: _Grid, s: np.ndarray):
    n, h = g.n, g.h
    d0 = np.clip(np.floor(s / h + 1e-9).astype(int), 0, n - 1)
    w1 = np.clip((s - d0 * h) / h, 0.0, 1.0)
    return g.flat(d0, d0), g.flat(d0 + 1, d0 + 1), 1.0 - w1, w1


def _lagrange_rows(nodes: np.ndarray, t: np.ndarray, order: int = 4) -> sp.csr_matrix:
    """Sparse matrix evaluating the local Lagrange interpolant (``order`` points) at t."""
    n = len(nodes) - 1
    h = nodes[1] - nodes[0]
    order = min(order, n + 1)
    i0 = np.floor(t / h + 1e-9).astype(int) - (order // 2 - 1)
    i0 = np.clip(i0, 0, n + 1 - order)
    rows, cols, vals = [], [], []
    for a in range(order):
        wa = np.ones_like(t)
        for b in range(order):
            if b != a:
                wa = wa * (t - nodes[i0 + b]) / (nodes[i0 + a] - nodes[i0 + b])
        rows.append(np.arange(len(t)))
        cols.append(i0 + a)
        vals.append(wa)
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(len(t), n + 1))


@dataclass
class _Characteristics:
    W: sp.csr_matrix          # source values at nodes -> integral along the characteristic (signed)
    foot_diag: np.ndarray     # bool per valid node: foot on the diagonal
    foot_s: np.ndarray        # foot coordinate: x_f on the diagonal, y_f on x = 1


def _characteristics(g: _Grid, a: float, b: float, kind: str) -> _Characteristics:
    """Trapezoidal quadrature of the source along each node's characteristic.

    ``kind = "N"``: direction ``(+a, +b)`` to x = 1 or to the diagonal (if
    ``b > a``); value = foot - integral. ``kind = "M"``: direction ``(-a, +b)``
    to the diagonal; value = foot + integral.
    """
    n, h = g.n, g.h
    xm = g.mv * h
    yk = g.kv * h
    if kind == "N":
        sx, sign = +a, -1.0
        t1 = (1.0 - xm) / a
        td = (xm - yk) / (b - a) if b > a else np.full_like(xm, np.inf)
        # ties (characteristic through the corner) go to the diagonal data
        foot_diag = td <= t1 * (1 + 1e-12) + 1e-15
        tstar = np.where(foot_diag, td, t1)
    else:
        sx, sign = -a, +1.0
        tstar = (xm - yk) / (a + b)
        foot_diag = np.ones_like(xm, dtype=bool)
    vertical = a >= b
    dt = h / a if vertical else h / b
    qint = np.maximum(np.ceil(tstar / dt - 1e-9).astype(int) - 1, 0)  # strictly interior crossings
    qint = np.where(tstar <= 1e-14, 0, qint)
    node = g.flat(g.mv, g.kv)
    rows, cols, vals = [], [], []

    def add(r, c0, c1, w0, w1, wq):
        rows.extend([r, r])
        cols.extend([c0, c1])
        vals.extend([sign * wq * w0, sign * wq * w1])

    # trapezoid weights on t = 0, dt, ..., qint*dt, tstar
    has = tstar > 1e-14
    # q = 0: the node itself
    w_first = np.where(qint >= 1, dt / 2, tstar / 2)
    rows.append(node[has]); cols.append(node[has]); vals.append(sign * w_first[has])
    for q in range(1, int(qint.max(initial=0)) + 1):
        sel = qint >= q
        if not np.any(sel):
            break
        t = q * dt
        wq = np.where(qint[sel] > q, dt, dt / 2 + (tstar[sel] - q * dt) / 2)
        if vertical:
            mcol = g.mv[sel] + (q if sx > 0 else -q)
            y = yk[sel] + b * t
            c0, c1, w0, w1 = _interp_vertical(g, mcol, y)
        else:
            krow = g.kv[sel] + q
            x = xm[sel] + sx * t
            c0, c1, w0, w1 = _interp_horizontal(g, krow, x)
        add(node[sel], c0, c1, w0, w1, wq)
    # the foot
    sel = has
    wlast = np.where(qint >= 1, (tstar - qint * dt) / 2, tstar / 2)
    xf = xm + sx * tstar
    yf = yk + b * tstar
    fd = sel & foot_diag
    if np.any(fd):
        c0, c1, w0, w1 = _interp_diagonal(g, xf[fd])
        add(node[fd], c0, c1, w0, w1, wlast[fd])
    fx = sel & ~foot_diag
    if np.any(fx):
        c0, c1, w0, w1 = _interp_vertical(g, np.full(fx.sum(), n), np.minimum(yf[fx], 1.0))
        add(node[fx], c0, c1, w0, w1, wlast[fx])
    W = sp.csr_matrix((np.concatenate([np.ravel(v) for v in vals]),
                       (np.concatenate([np.ravel(r) for r in rows]), np.concatenate([np.ravel(c) for c in cols]))),
                      shape=(g.size, g.size))
    foot_s = np.where(foot_diag, xf, np.minimum(yf, 1.0))
    return _Characteristics(W=W, foot_diag=foot_diag, foot_s=foot_s)


def _rank_factors(Fgrid: np.ndarray, tol: float = 1e-13,
                  max_rank: int = 6) -> list[tuple[int, int, np.ndarray, np.ndarray]]:
    """Low-rank factors ``F_ab(x_m, s_l) = sum_r u_r(x_m) v_r(s_l)`` of each entry.

    ``Fgrid`` has shape ``(n+1, n+1, 3, 3)`` (x, s). The Riemann couplings are
    products of exponentials in x and in s (rank one). Adaptive cross
    approximation with full pivoting finds the factors without relying on
    that, and checks the remainder; an entry that is not of low rank falls
    back to its SVD.
    """
    out = []
    scale = max(np.abs(Fgrid).max(), 1e-300)
    for a in range(3):
        for b in range(3):
            R = Fgrid[:, :, a, b].copy()
            if np.abs(R).max() <= tol * scale:
                continue
            terms = []
            while np.abs(R).max() > tol * scale and len(terms) < max_rank:
                m, l = np.unravel_index(np.argmax(np.abs(R)), R.shape)
                u = R[:, l].copy()
                v = R[m, :] / R[m, l]
                terms.append((u, v))
                R -= np.outer(u, v)
            if np.abs(R).max() > tol * scale:   # not low rank: exact SVD instead
                U, s, Vt = np.linalg.svd(Fgrid[:, :, a, b])
                terms = [(U[:, q] * s[q], Vt[q, :]) for q in range(int(np.sum(s > tol * s[0])))]
            out.extend((a, b, u, v) for u, v in terms)
    return out


def _volterra(g: _Grid, factors, K: np.ndarray) -> np.ndarray:
    """``V(x_m, y_k) = int_{y_k}^{x_m} F(x_m, s) K(s, y_k) ds`` (trapezoidal rule).

    ``K`` has shape ``(n+1, n+1, 3, 3)`` on ``[s, y]``; entries with s < y must be 0.
    """
    h = g.h
    out = np.zeros_like(K)
    kk = np.arange(g.n + 1)
    for a, b, u, v in factors:
        f = v[:, None, None] * K[:, :, b, :]            # [l, k, c]
        C = np.cumsum(f, axis=0)
        diag = f[kk, kk, :]                              # f(k, k)
        T = h * (C - 0.5 * diag[None, :, :] - 0.5 * f)   # valid for m >= k
        out[:, :, a, :] += u[:, None, None] * T
    out[~g.valid] = 0.0
    return out


# --------------------------------------------------------------------------------------------
# jumps of N_ij (i < j) along the characteristic through the corner (1, 1)
# --------------------------------------------------------------------------------------------
_GX, _GW = np.polynomial.legendre.leggauss(6)


@dataclass(frozen=True)
class CornerJump(Jump):
    """A jump of ``N_ij`` (0-based ``i < j``) across ``y = 1 - slope (1 - x)``.

    ``value`` is ``N_ij`` on the x = 1 side (below the line) minus ``N_ij`` on
    the diagonal side, constant along the line because ``Gzz`` and ``Omega``
    have zero diagonals (the jump does not feed itself). ``x0 = 1 - 1/slope``
    is where the line meets y = 0, i.e. where ``N_ij(x, 0)`` jumps. The record
    (``i, j, slope, value``) is :class:`fmu_controller.kernel_common.Jump`; this
    class adds the geometry of lines through the corner (1, 1).
    """

    @property
    def x0(self) -> float:
        """Where the line meets ``y = 0``: ``1 - 1/slope``."""
        return 1.0 - 1.0 / self.slope

    def side(self, x, y) -> np.ndarray:
        """1 on the x = 1 side (strictly below the line), 0 elsewhere (a point on the line is 0)."""
        phi = 1.0 - self.slope * (1.0 - np.asarray(x, float)) - np.asarray(y, float)
        return (phi > 1e-12).astype(float)

    def s_star(self, y) -> np.ndarray:
        """Abscissa where the horizontal line at height y crosses the jump line."""
        return 1.0 - (1.0 - np.asarray(y, float)) / self.slope


def _jumps(model: RiemannModel, R1: np.ndarray, E: np.ndarray) -> tuple[CornerJump, ...]:
    """Jumps from the two data of ``N_ij`` (``i < j``) at the corner (1, 1).

    x = 1 side: ``R1 M(1,1) + E``, with ``M(1,1) = Gyz(1)/(lambda_i + lambda_j)``;
    diagonal side: ``-Gzz_ij(1)/(lambda_i - lambda_j)``.
    """
    lam = model.lam
    G1, Q1 = model.Gzz(1.0), model.Gyz(1.0)
    M11 = Q1 / (lam[:, None] + lam[None, :])
    Nb11 = R1 @ M11 + E
    out = []
    for i in range(3):
        for j in range(i + 1, 3):
            J = Nb11[i, j] + G1[i, j] / (lam[i] - lam[j])
            if abs(J) > 1e-14:
                out.append(CornerJump(i, j, float(lam[j] / lam[i]), float(J)))
    return tuple(out)


def _chi(g: "_Grid", jumps: tuple[CornerJump, ...]) -> np.ndarray:
    """Heaviside part ``sum_jumps value * side`` on the grid, shape (n+1, n+1, 3, 3)."""
    X, Y = np.meshgrid(g.x, g.x, indexing="ij")
    out = np.zeros((g.n + 1, g.n + 1, 3, 3))
    for jp in jumps:
        out[:, :, jp.i, jp.j] = jp.value * jp.side(X, Y)
    out[~g.valid] = 0.0
    return out


def _chi_segments(g: "_Grid", a: float, b: float, kind: str, jp: CornerJump):
    """Gauss points on the part of each node's characteristic on the x = 1 side of ``jp``.

    Returns ``(node, xg, yg, wg)`` (``xg`` etc. of shape (nodes, 6)) for the
    nodes whose characteristic has such a part; ``wg`` are quadrature weights in t.
    """
    xm, yk = g.mv * g.h, g.kv * g.h
    if kind == "N":
        dx = a
        t1 = (1.0 - xm) / a
        td = (xm - yk) / (b - a) if b > a else np.full_like(xm, np.inf)
        tstar = np.where(td <= t1 * (1 + 1e-12) + 1e-15, td, t1)
    else:
        dx = -a
        tstar = (xm - yk) / (a + b)
    phi0 = 1.0 - jp.slope * (1.0 - xm) - yk
    phi1 = jp.slope * dx - b
    lo, hi = np.zeros_like(xm), tstar.copy()
    if abs(phi1) < 1e-14:
        hi = np.where(phi0 > 1e-12, hi, 0.0)
    else:
        tc = -phi0 / phi1
        if phi1 > 0:
            lo = np.maximum(lo, tc)
        else:
            hi = np.minimum(hi, tc)
    sel = hi - lo > 1e-14
    lo, hi = lo[sel], hi[sel]
    half = 0.5 * (hi - lo)
    tg = 0.5 * (hi + lo)[:, None] + half[:, None] * _GX[None, :]
    xg = xm[sel][:, None] + dx * tg
    yg = yk[sel][:, None] + b * tg
    wg = half[:, None] * _GW[None, :]
    return g.flat(g.mv[sel], g.kv[sel]), xg, yg, wg


def _volterra_chi(g: "_Grid", F: Callable, jumps: tuple[CornerJump, ...]) -> np.ndarray:
    """``int_y^x F(x,s) [Heaviside part of N](s,y) ds`` at the nodes (Gauss, exact to rounding)."""
    out = np.zeros((g.n + 1, g.n + 1, 3, 3))
    m, k = g.mv, g.kv
    xm, yk = m * g.h, k * g.h
    for jp in jumps:
        lo = np.maximum(yk, jp.s_star(yk))
        sel = xm - lo > 1e-14
        lo, hi = lo[sel], xm[sel]
        half = 0.5 * (hi - lo)
        sg = 0.5 * (hi + lo)[:, None] + half[:, None] * _GX[None, :]
        Fv = F(hi[:, None], sg)                        # (nodes, 6, 3, 3)
        col = np.einsum("pg,pga->pa", half[:, None] * _GW[None, :], Fv[..., :, jp.i])
        out[m[sel], k[sel], :, jp.j] += jp.value * col
    return out


# --------------------------------------------------------------------------------------------
# solution containers
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class KernelSolution(KernelSolutionBase):
    """Kernels of one mode on the triangle grid (the solver's full output).

    Attributes
    ----------
    params, n, x1_condition :
        What the kernels were computed for.
    x : ndarray (n+1,)
        Grid ``x_m = m/n``; ``N[m, k]`` is ``N(x_m, x_k)`` for ``k <= m``.
    N, M : ndarray (n+1, n+1, 3, 3)
        The kernels (entries above the diagonal are zero). A node exactly on a
        jump line takes the value on the diagonal side.
    Nc : ndarray (n+1, n+1, 3, 3)
        Continuous part of N: ``N = Nc + sum_jumps value * side``.
    jumps : tuple of CornerJump
    Nb : ndarray (n+1, 3, 3)
        The x = 1 data ``N(1, y_k)`` (for ``i < j`` it differs from ``N[n, n]`` at the corner).
    Omega : ndarray (n+1, 3, 3)
        The (lower triangular) ``Omega(y_k)`` of the target system.
    R1, B, E : ndarray
        The condition at x = 1 (see :func:`x1_condition`).
    iterations : int
    increment : float
        Last successive-approximation increment (max abs).
    solve_s : float
        Wall time of the solve.
    """

    x1_condition: str
    N: np.ndarray
    M: np.ndarray
    Nc: np.ndarray
    Nb: np.ndarray
    R1: np.ndarray
    B: np.ndarray
    E: np.ndarray
    iterations: int
    increment: float


def _check_nx(nx) -> int:
    """The kernel grid ``nx`` as an int, or :class:`ParameterError` if it is not an integer >= 4."""
    if isinstance(nx, bool) or not isinstance(nx, (int, np.integer)) or nx < 4:
        raise ParameterError(f"kernel grid nx = {nx!r} must be an integer >= 4")
    return int(nx)


class _ObserverSolver:
    """Successive approximation of the observer kernel equations of one mode (module docstring).

    Set-up computes everything the iteration does not change: the
    coefficients on the grid and the rank factors of ``F14..F25``
    (:meth:`_coefficients`), the fixed Heaviside parts (:meth:`_heaviside`)
    and, per entry, the characteristics with their foot data (:meth:`_transport`).
    Each sweep (:meth:`solve`) updates ``M`` (:meth:`_sweep_M`), then the
    x = 1 data (:meth:`_x1_data`), then ``N`` (:meth:`_sweep_N`).

    Parameters
    ----------
    model : RiemannModel
    nx : int
        Grid cells.
    condition : str
        Condition at x = 1 (:func:`x1_condition`).
    """

    def __init__(self, model: RiemannModel, nx: int, condition: str) -> None:
        self.model, self.nx = model, nx
        self.lam = model.lam
        self.R1, self.B, self.E = x1_condition(model, condition)
        self.jumps = _jumps(model, self.R1, self.E)
        self.g = _Grid(nx)
        self.x = self.g.x
        self.kk = np.arange(nx + 1)
        self._coefficients()
        self._heaviside()
        self._transport()

    def _coefficients(self) -> None:
        """``Gzz..Gyy`` on the grid, ``F14``, ``F24`` on the triangle and the rank factors of ``F14..F25``."""
        model, g, x = self.model, self.g, self.x
        X, S = np.meshgrid(x, x, indexing="ij")
        self.Gzz, self.Gzy, self.Gyz, self.Gyy = model.Gzz(x), model.Gzy(x), model.Gyz(x), model.Gyy(x)
        F14, F24 = model.F14(X, S), model.F24(X, S)
        self.fac14, self.fac15 = _rank_factors(F14), _rank_factors(model.F15(X, S))
        self.fac24, self.fac25 = _rank_factors(F24), _rank_factors(model.F25(X, S))
        F14[~g.valid] = 0.0
        F24[~g.valid] = 0.0
        self.F14, self.F24 = F14, F24

    def _heaviside(self) -> None:
        """Heaviside parts: their Volterra integrals and their share of ``int_y^1 N dx`` are fixed."""
        model, g, x = self.model, self.g, self.x
        self.chi = _chi(g, self.jumps)
        self.V14chi = _volterra_chi(g, model.F14, self.jumps)
        self.V24chi = _volterra_chi(g, model.F24, self.jumps)
        self.Echi = np.zeros((self.nx + 1, 3, 3))
        for jp in self.jumps:
            self.Echi[:, jp.i, jp.j] = jp.value * (1.0 - np.maximum(x, jp.s_star(x)))

    def _transport(self) -> None:
        """Characteristics of every entry, the data at their feet and the fixed Heaviside sources.

        ``footM``, ``footN_diag``: diagonal data at the feet; ``footN_x1[i, j]``:
        the nodes whose foot is on x = 1, the interpolation of the x = 1 data
        there and the jump to subtract (the continuous part's datum is
        ``Nb - J``); ``XiN``, ``XiM``: the fixed parts of the Heaviside source
        integrals; ``XiN_om``: the ``Omega(y)`` part, evaluated per sweep.
        """
        model, g, lam, x, jumps = self.model, self.g, self.lam, self.x, self.jumps
        Gzz, Gyz = self.Gzz, self.Gyz
        self.node = node = g.flat(g.mv, g.kv)
        self.chN, self.chM = chN, chM = {}, {}
        self.footM = footM = np.zeros((g.size, 3, 3))
        self.footN_diag = footN_diag = np.zeros((g.size, 3, 3))
        self.footN_x1 = footN_x1 = {}
        self.XiN = XiN = np.zeros((g.size, 3, 3))       # fixed parts of the Heaviside source integrals
        self.XiM = XiM = np.zeros((g.size, 3, 3))
        self.XiN_om = XiN_om = []                       # (i, j, jump, node, yg, wg): the Omega(y) part
        for i in range(3):
            for j in range(3):
                cN = chN[i, j] = _characteristics(g, lam[i], lam[j], "N")
                cM = chM[i, j] = _characteristics(g, lam[i], lam[j], "M")
                footM[node, i, j] = model.Gyz(cM.foot_s)[:, i, j] / (lam[i] + lam[j])
                sel = cN.foot_diag
                if i < j:
                    footN_diag[node[sel], i, j] = -model.Gzz(cN.foot_s[sel])[:, i, j] / (lam[i] - lam[j])
                # x = 1 data of the continuous part: Nb - J (cubic interpolation in y)
                shift = sum(jp.value for jp in jumps if (jp.i, jp.j) == (i, j))
                footN_x1[i, j] = (node[~sel], _lagrange_rows(x, cN.foot_s[~sel], 4), shift)
                for jp in jumps:
                    if j == jp.j and np.any(Gzz[:, i, jp.i] != 0.0):     # -Gzz(x) N
                        nd, xg, yg, wg = _chi_segments(g, lam[i], lam[j], "N", jp)
                        np.add.at(XiN[:, i, j], nd, jp.value * np.sum(wg * model.Gzz(xg)[..., i, jp.i], axis=1))
                    if i == jp.i and jp.j > j:                            # + N Omega(y)
                        nd, xg, yg, wg = _chi_segments(g, lam[i], lam[j], "N", jp)
                        XiN_om.append((i, j, jp, nd, yg, wg))
                    if j == jp.j and np.any(Gyz[:, i, jp.i] != 0.0):     # + Gyz(x) N in the M equation
                        nd, xg, yg, wg = _chi_segments(g, lam[i], lam[j], "M", jp)
                        np.add.at(XiM[:, i, j], nd, jp.value * np.sum(wg * model.Gyz(xg)[..., i, jp.i], axis=1))

    def omega(self, Nc: np.ndarray) -> np.ndarray:
        """``Omega(y_k)`` from the diagonal of ``Nc`` (the entries below the diagonal do not jump)."""
        kk = self.kk
        return target_coupling(self.lam[:, None] - self.lam[None, :], Nc[kk, kk], self.Gzz, "lower")

    def _sweep_M(self, Nc: np.ndarray, M: np.ndarray, Om: np.ndarray) -> np.ndarray:
        """New ``M``: foot values plus the source integrated along the characteristics."""
        g = self.g
        SM = (np.einsum("mia,mkaj->mkij", self.Gyy, M) + np.einsum("mia,mkaj->mkij", self.Gyz, Nc)
              - np.einsum("mkia,kaj->mkij", M, Om) + self.F24
              + _volterra(g, self.fac24, Nc) + self.V24chi + _volterra(g, self.fac25, M))
        SM[~g.valid] = 0.0
        Mn = self.footM + self.XiM
        for i in range(3):
            for j in range(3):
                Mn[:, i, j] += self.chM[i, j].W @ SM[:, :, i, j].ravel()
        Mn = Mn.reshape(Nc.shape)
        Mn[~g.valid] = 0.0
        return Mn

    def _x1_data(self, Nc: np.ndarray, Mn: np.ndarray) -> np.ndarray:
        """New x = 1 data ``N(1,y) = R1 M(1,y) + E [I + int_y^1 (N + M) dx]``."""
        nx, kk = self.nx, self.kk
        f = Nc + Mn
        Cm = np.cumsum(f[::-1], axis=0)[::-1]
        integ = self.g.h * (Cm[kk, kk] - 0.5 * f[kk, kk] - 0.5 * f[nx, kk]) + self.Echi
        return (np.einsum("ia,kaj->kij", self.R1, Mn[nx])
                + np.einsum("ia,kaj->kij", self.E, np.eye(3)[None] + integ))

    def _sweep_N(self, Nc: np.ndarray, Mn: np.ndarray, Nbn: np.ndarray, Om: np.ndarray) -> np.ndarray:
        """New continuous part ``Nc``: foot values plus the source integrated along the characteristics."""
        g, x = self.g, self.x
        SN = (-np.einsum("mia,mkaj->mkij", self.Gzz, Nc) - np.einsum("mia,mkaj->mkij", self.Gzy, Mn)
              + np.einsum("mkia,kaj->mkij", Nc, Om) - self.F14
              - _volterra(g, self.fac14, Nc) - self.V14chi - _volterra(g, self.fac15, Mn))
        SN[~g.valid] = 0.0
        Nn = self.footN_diag + self.XiN
        for (i, j, jp, nd, yg, wg) in self.XiN_om:
            om = np.interp(yg, x, Om[:, jp.j, j])
            np.add.at(Nn[:, i, j], nd, -jp.value * np.sum(wg * om, axis=1))
        for i in range(3):
            for j in range(3):
                rows, Bm, shift = self.footN_x1[i, j]
                Nn[rows, i, j] += Bm @ Nbn[:, i, j] - shift
                Nn[:, i, j] += self.chN[i, j].W @ SN[:, :, i, j].ravel()
        Nn = Nn.reshape(Nc.shape)
        Nn[~g.valid] = 0.0
        return Nn

    def solve(self, tol: float, max_iter: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, float]:
        """Sweep (Gauss-Seidel: M, then the x = 1 data, then N) until the increment is below tolerance.

        Returns
        -------
        Nc, M, Nb, iterations, increment

        Raises
        ------
        RuntimeError
            If the iteration diverges or does not converge in ``max_iter`` sweeps.
        """
        nx, n = self.nx, self.model.n
        Nc = np.zeros((nx + 1, nx + 1, 3, 3))
        M = np.zeros_like(Nc)
        Nb = np.zeros((nx + 1, 3, 3))
        inc = np.inf
        it = 0
        for it in range(1, max_iter + 1):
            Om = self.omega(Nc)
            Mn = self._sweep_M(Nc, M, Om)
            Nbn = self._x1_data(Nc, Mn)
            Nn = self._sweep_N(Nc, Mn, Nbn, Om)
            inc = max(np.abs(Nn - Nc).max(), np.abs(Mn - M).max(), np.abs(Nbn - Nb).max())
            Nc, M, Nb = Nn, Mn, Nbn
            scale = 1.0 + max(np.abs(Nc).max(), np.abs(M).max())
            if not np.isfinite(inc):
                raise RuntimeError(f"observer kernel iteration diverged (mode {n}, nx={nx})")
            if inc <= tol * scale:
                break
        else:
            raise RuntimeError(
                f"observer kernel iteration did not converge in {max_iter} steps (mode {n}, nx={nx}, "
                f"last increment {inc:.3g})"
            )
        return Nc, M, Nb, it, float(inc)


def solve_observer_kernels(
    params: PlateParameters,
    n: int,
    condition: str = "corrected",
    nx: int = 100,
    tol: float = 1e-12,
    max_iter: int = 200,
) -> KernelSolution:
    """Solve the observer kernel equations of mode ``n`` on a triangle grid.

    Parameters
    ----------
    params : PlateParameters
    n : int
        Mode index (>= 0).
    condition : str
        Condition at x = 1, one of :data:`X1_CONDITIONS`.
    nx : int
        Cells per unit length (grid step ``1/nx``), >= 4.
    tol : float
        Stop when the successive-approximation increment falls below
        ``tol * (1 + max|kernel|)``.
    max_iter : int

    Returns
    -------
    KernelSolution

    Raises
    ------
    ParameterError
        For a bad grid size; RuntimeError if the iteration does not converge.

    Notes
    -----
    ``N = Nc + sum_jumps J_ij H_ij`` with a continuous ``Nc``: the Heaviside
    parts enter the other equations as known discontinuous sources, integrated
    exactly (Gauss) over the part of each characteristic that lies on the
    x = 1 side of the jump line, and exactly in the Volterra terms and in the
    integral of the condition at x = 1. What remains non-smooth is kinks, so
    the scheme is second order (``tests/test_observer_kernels.py``,
    ``docs/observer.md``, section 4).
    """
    n = check_mode(n)
    if not isinstance(params, PlateParameters):
        raise ParameterError(f"params = {params!r} must be a PlateParameters instance")
    nx = _check_nx(nx)
    t0 = time.perf_counter()
    solver = _ObserverSolver(RiemannModel(params, n), nx, condition)
    Nc, M, Nb, it, inc = solver.solve(tol, max_iter)
    Om = solver.omega(Nc)
    return KernelSolution(
        params=params, n=n, x1_condition=condition, x=solver.x, N=Nc + solver.chi, M=M, Nc=Nc,
        jumps=solver.jumps, Nb=Nb, Omega=Om, R1=solver.R1, B=solver.B, E=solver.E, iterations=it,
        increment=inc, solve_s=time.perf_counter() - t0,
    )


# --------------------------------------------------------------------------------------------
# residuals, independent of the solver
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ObserverKernelResiduals(KernelResidualsBase):
    """Residuals of the observer kernel equations, computed from the solution alone.

    Every value is a maximum of absolute values; ``scale`` is the largest
    kernel entry, for relative statements. ``pde_max`` is the larger of
    ``pde_N``, ``pde_M``; ``bc_max`` the largest of the other residuals.

    Attributes
    ----------
    pde_N, pde_M : float
        The N and M equations at interior nodes away from the jump lines.
    bc_M_diagonal : float
        ``Sigma M(x,x) + M(x,x) Sigma = Gyz(x)``.
    bc_N_diagonal : float
        ``N_ij(x,x)`` for ``i < j``.
    omega_definition : float
        ``Omega`` against its definition (lower triangular).
    bc_x1 : float
        ``N(1,y) = R1 M(1,y) + E[...]`` (Simpson's rule for the integral).
    scale : float
    """

    _PDE_FIELDS = ("pde_N", "pde_M")
    _BC_FIELDS = ("bc_M_diagonal", "bc_N_diagonal", "omega_definition", "bc_x1")

    pde_N: float
    pde_M: float
    bc_M_diagonal: float
    bc_N_diagonal: float
    omega_definition: float
    bc_x1: float
    scale: float


def _volterra_sums(model: RiemannModel, sol: KernelSolution, F: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``V[name](m, k) = int_{y_k}^{x_m} F(x_m, s) K(s, y_k) ds`` for ``F14, F15`` (K = N, M) and ``F24, F25``.

    Trapezoidal sums on the continuous part, the Heaviside parts by scipy's
    ``fixed_quad``; independent of the solver's rank factorisation.
    """
    from scipy.integrate import fixed_quad

    x, M, Nc = sol.x, sol.M, sol.Nc
    n = x.size - 1
    h = 1.0 / n
    V = {}
    for name, K in (("F14", Nc), ("F15", M), ("F24", Nc), ("F25", M)):
        out = np.zeros_like(sol.N)
        for m in range(1, n + 1):
            w = np.full(m + 1, h)
            for k in range(m):
                wk = w[k:m + 1].copy()
                wk[[0, -1]] *= 0.5
                out[m, k] = np.einsum("l,lab,lbc->ac", wk, F[name][m, k:m + 1], K[k:m + 1, k])
                if K is Nc:
                    for jp in sol.jumps:
                        lo = max(x[k], float(jp.s_star(x[k])))
                        if x[m] - lo > 1e-14:
                            fn = getattr(model, name)
                            val = fixed_quad(lambda s_: fn(x[m], s_)[..., :, jp.i].T, lo, x[m], n=10)[0]
                            out[m, k, :, jp.j] += jp.value * val
        V[name] = out
    return V


def _observer_pde_residuals(model: RiemannModel, sol: KernelSolution) -> tuple[np.ndarray, np.ndarray]:
    """Residuals of the N and M equations at interior nodes 2.5 cells away from the jump lines.

    Derivatives of the continuous part ``Nc`` (its jumps are excluded by the
    choice of nodes); the local terms with the Heaviside parts, which are
    constant across each jump line.
    """
    lam, x, M = model.lam, sol.x, sol.M
    n = x.size - 1
    h = 1.0 / n
    Xg, Sg = np.meshgrid(x, x, indexing="ij")
    F = {name: getattr(model, name)(Xg, Sg) for name in ("F14", "F15", "F24", "F25")}
    V = _volterra_sums(model, sol, F)
    Gzz, Gzy, Gyz, Gyy = model.Gzz(x), model.Gzy(x), model.Gyz(x), model.Gyy(x)
    Om = sol.Omega
    Nf = sol.N    # local terms with the Heaviside parts (constant across each jump line)
    SN = (-np.einsum("mia,mkaj->mkij", Gzz, Nf) - np.einsum("mia,mkaj->mkij", Gzy, M)
          + np.einsum("mkia,kaj->mkij", Nf, Om) - F["F14"] - V["F14"] - V["F15"])
    SM = (np.einsum("mia,mkaj->mkij", Gyy, M) + np.einsum("mia,mkaj->mkij", Gyz, Nf)
          - np.einsum("mkia,kaj->mkij", M, Om) + F["F24"] + V["F24"] + V["F25"])
    mi, ki = interior_nodes_away(n, h, [lam[j] / lam[i] for i in range(3) for j in range(3) if i < j], anchor=1.0)
    li, lj = lam[:, None], lam[None, :]
    Nx, Ny = centred_differences(sol.Nc, mi, ki, h)
    Mx, My = centred_differences(M, mi, ki, h)
    resN = li * Nx + lj * Ny - SN[mi, ki]
    resM = li * Mx - lj * My - SM[mi, ki]
    return resN, resM


def _observer_diagonal_residuals(model: RiemannModel, sol: KernelSolution) -> dict[str, np.ndarray]:
    """Residuals of the diagonal conditions and of the definition of ``Omega`` (arrays).

    Keys ``bc_M_diagonal``, ``bc_N_diagonal``, ``omega_definition``; the
    diagonal values are those of the continuous part (no jump line ends on
    the diagonal except at the corner).
    """
    lam, x, M, Om = model.lam, sol.x, sol.M, sol.Omega
    Gzz, Gyz = model.Gzz(x), model.Gyz(x)
    kk = np.arange(x.size)
    Sig = np.diag(lam)
    Md, Nd = M[kk, kk], sol.Nc[kk, kk]
    bcM = Sig @ Md + Md @ Sig - Gyz
    upper = np.triu(np.ones((3, 3), bool), 1)
    bcN = (Sig @ Nd - Nd @ Sig + Gzz - Om)[:, upper]
    om_low = np.tril(np.ones((3, 3), bool), -1)
    om_def = np.concatenate([(Om - (Sig @ Nd - Nd @ Sig + Gzz))[:, om_low | np.eye(3, dtype=bool)].ravel(),
                             Om[:, upper].ravel()])
    return {"bc_M_diagonal": bcM, "bc_N_diagonal": bcN, "omega_definition": om_def}


def _observer_x1_residual(sol: KernelSolution) -> float:
    """The condition at x = 1 with Simpson's rule over x in ``[y_k, 1]``, and the stored x = 1 values."""
    from scipy.integrate import simpson

    x, N, M, Nc = sol.x, sol.N, sol.M, sol.Nc
    n = x.size - 1
    bc1 = []
    for k in range(n - 1):
        f = Nc[k:, k] + M[k:, k]
        integ = simpson(f, x=x[k:], axis=0)
        for jp in sol.jumps:
            integ[jp.i, jp.j] += jp.value * (1.0 - max(x[k], float(jp.s_star(x[k]))))
        rhs = sol.R1 @ M[n, k] + sol.E @ (np.eye(3) + integ)
        bc1.append(np.abs(sol.Nb[k] - rhs).max())
        # the stored node values on x = 1 must be the x = 1 data
        bc1.append(np.abs(N[n, k] - sol.Nb[k]).max())
    return max(bc1) if bc1 else 0.0


def kernel_residuals(sol: KernelSolution) -> ObserverKernelResiduals:
    """Residuals of the observer kernel equations and of every boundary condition.

    Computed from the solution alone, not from the solver's operators:
    centred differences for the derivatives, the Volterra terms as plain
    trapezoidal sums with ``F14..F25`` evaluated directly, and Simpson's
    rule for the integral in the condition at x = 1. PDE residuals are taken
    at interior nodes whose stencil stays 2.5 cells away from the lines
    through the corner (1, 1) where ``N_ij`` (``i < j``) jumps. The equations
    are the module docstring's (``docs/observer.md``, section 3).
    """
    model = RiemannModel(sol.params, sol.n)
    resN, resM = _observer_pde_residuals(model, sol)
    diag = _observer_diagonal_residuals(model, sol)
    return ObserverKernelResiduals(
        pde_N=max_abs(resN), pde_M=max_abs(resM), **{k: max_abs(v) for k, v in diag.items()},
        bc_x1=_observer_x1_residual(sol), scale=max(max_abs(sol.N), max_abs(sol.M)),
    )


# --------------------------------------------------------------------------------------------
# what the observer needs at run time, cached on disk
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ObserverKernels:
    """``M(., 0)``, ``N(., 0)`` of one mode and the output-injection gains.

    Attributes
    ----------
    params, n, x1_condition :
        What the kernels were computed for (the gains L1..L3 do not enter M, N).
    x : ndarray (nx+1,)
        Kernel grid.
    M0 : ndarray (nx+1, 3, 3)
        ``M(x, 0)`` (continuous).
    Nc0 : ndarray (nx+1, 3, 3)
        Continuous part of ``N(x, 0)``; ``N(x, 0) = Nc0(x) + sum_jumps value H(x - x0)``.
    jumps : tuple of CornerJump
    residuals : ObserverKernelResiduals or None
        :func:`kernel_residuals` of the solve (None if not evaluated).
    solve_s : float
        Wall time of the solve (when it was computed).
    iterations : int
        Successive-approximation sweeps of the solve.
    from_cache : bool
    """

    params: PlateParameters
    n: int
    x1_condition: str
    x: np.ndarray
    M0: np.ndarray
    Nc0: np.ndarray
    jumps: tuple = ()
    residuals: ObserverKernelResiduals | None = None
    solve_s: float = float("nan")
    iterations: int = 0
    from_cache: bool = False

    @property
    def Sigma(self) -> np.ndarray:
        return np.diag(self.params.speeds)

    @property
    def N0(self) -> np.ndarray:
        """``N(x_m, 0)`` at the kernel nodes (a node on a jump takes the left value)."""
        return self.N_at(self.x, at_jump="left")

    def M_at(self, x: np.ndarray) -> np.ndarray:
        """``M(x, 0)`` at arbitrary points (linear interpolation)."""
        x = np.asarray(x, dtype=float)
        out = np.empty(x.shape + (3, 3))
        for i in range(3):
            for j in range(3):
                out[..., i, j] = np.interp(x, self.x, self.M0[:, i, j])
        return out

    def N_at(self, x: np.ndarray, at_jump: str = "mean") -> np.ndarray:
        """``N(x, 0)``: linear interpolation of the continuous part plus the jumps.

        ``at_jump`` sets the value exactly at a jump: ``"mean"`` of the two
        sides (the value a point evaluation inside a quadrature should use),
        ``"left"`` or ``"right"``.
        """
        x = np.asarray(x, dtype=float)
        out = np.empty(x.shape + (3, 3))
        for i in range(3):
            for j in range(3):
                out[..., i, j] = np.interp(x, self.x, self.Nc0[:, i, j])
        at = {"mean": 0.5, "left": 0.0, "right": 1.0}
        if at_jump not in at:
            raise ValueError(f"at_jump = {at_jump!r} must be 'mean', 'left' or 'right'")
        for jp in self.jumps:
            d = x - jp.x0
            H = np.where(np.abs(d) <= 1e-12, at[at_jump], (d > 0).astype(float))
            out[..., jp.i, jp.j] += jp.value * H
        return out

    def P_plus(self, x: np.ndarray) -> np.ndarray:
        """``P+(x) = M(x, 0) Sigma`` (``eq_P``), shape ``x.shape + (3, 3)``."""
        return self.M_at(x) @ self.Sigma

    def P_minus(self, x: np.ndarray) -> np.ndarray:
        """``P-(x) = N(x, 0) Sigma`` (``eq_P``); the mean of both sides at a jump."""
        return self.N_at(x) @ self.Sigma


def _cache_key(params: PlateParameters, n: int, condition: str, nx: int, tol: float) -> str:
    """Key of the kernel file: plate parameters, mode, x = 1 condition, grid, tolerance, solver version."""
    return kernel_cache_key(params, n, SOLVER_VERSION, x1_condition=condition, nx=nx, tol=tol)


def observer_kernels(
    params: PlateParameters,
    n: int,
    x1_condition: str = "corrected",
    nx: int = 100,
    cache_dir: str | Path | None = None,
    use_cache: bool = True,
    residuals: bool = False,
    tol: float = 1e-12,
) -> ObserverKernels:
    """``M(., 0)``, ``N(., 0)`` of mode ``n``, from the disk cache when possible.

    The file is ``<cache_dir>/observer-<key>.npz``; the key hashes every input
    M and N depend on (all plate parameters, ``n``, the condition at x = 1,
    the grid, the tolerance and :data:`SOLVER_VERSION`). A missing or
    unreadable file is recomputed and written atomically.

    Parameters
    ----------
    residuals : bool
        Also evaluate :func:`kernel_residuals` (O(nx^3); stored in the cache).
    """
    n = check_mode(n)
    if x1_condition not in X1_CONDITIONS:
        raise ParameterError(f"x1_condition = {x1_condition!r} must be one of {X1_CONDITIONS}")
    nx = _check_nx(nx)

    # The file's arrays keep their names ("solve_time" holds solve_s, "residuals" the JSON of
    # ObserverKernelResiduals.as_dict() or {}), so files written before stay valid.
    def compute() -> dict[str, np.ndarray]:
        sol = solve_observer_kernels(params, n, x1_condition, nx=nx, tol=tol)
        res = kernel_residuals(sol).as_dict() if residuals else {}
        return {"x": sol.x, "M0": sol.M[:, 0].copy(), "Nc0": sol.Nc[:, 0].copy(),
                "jumps": jumps_to_array(sol.jumps),
                "residuals": np.array(json.dumps(res)), "solve_time": np.array(sol.solve_s),
                "iterations": np.array(sol.iterations)}

    # with residuals it is a different file (they cost O(nx^3) to evaluate)
    prefix = "observer-residuals" if residuals else "observer"
    z, hit = cached_arrays(prefix, _cache_key(params, n, x1_condition, nx, tol), compute, cache_dir, use_cache)
    res = json.loads(str(z["residuals"]))
    return ObserverKernels(params=params, n=n, x1_condition=x1_condition, x=z["x"], M0=z["M0"], Nc0=z["Nc0"],
                           jumps=jumps_from_array(z["jumps"], CornerJump),
                           residuals=ObserverKernelResiduals.from_dict(res) if res else None,
                           solve_s=float(z["solve_time"]), iterations=int(z["iterations"]), from_cache=hit)
