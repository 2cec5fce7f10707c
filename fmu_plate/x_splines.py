"""Maximally smooth B-splines in x: a smooth alternative to the C0 Lagrange elements of the plate.

Degree ``p`` (``order``), ``C^(p-1)`` on a uniform open knot vector on [0, 1] with ``n_el`` knot
spans: ``n_el + p`` basis functions. :class:`XSplines` has the interface of
:class:`fmu_plate.plate2d.XElement` (``order``, ``n_el``, ``nodes``, ``M``, ``K``, ``H``,
:meth:`~XSplines.interpolation`), so the plate's block matrices are built from it unchanged.

The unknowns are the spline coefficients, not values at the nodes. With an open knot vector the
value at x = 0 is the first coefficient and at x = 1 the last one, so the plate's edge traces
(coefficients 0 and n - 1 of each field) and its boundary loads (on the last coefficient) read
and act on the edge values as with the Lagrange nodes. ``nodes`` are the Greville abscissae
(first 0, last 1); :meth:`~XSplines.coefficients` turns values at the nodes into coefficients (the
spline interpolant at the Greville points) and :meth:`~XSplines.values` back.

The matrices are integrated exactly: ``p + 1`` Gauss points per knot span integrate the
products of degree at most ``2 p`` there. The basis is evaluated with the Cox-de Boor
recursion.

Why, and what it measured against the C0 elements' optical branches: ``docs/model.md`` section 8;
the Lagrange elements stay the plate's default.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fmu_common.parameters import ParameterError, check_int

from .x_basis import XBasis

__all__ = ["XSplines", "x_spline_matrices", "open_uniform_knots", "greville", "bspline_basis"]


def open_uniform_knots(n_el: int, p: int) -> np.ndarray:
    """The open uniform knot vector on [0, 1]: ``p + 1`` zeros, ``j / n_el`` (j = 1..n_el-1), ``p + 1`` ones."""
    inner = np.arange(1, n_el) / n_el
    return np.concatenate([np.zeros(p + 1), inner, np.ones(p + 1)])


def greville(t: np.ndarray, p: int) -> np.ndarray:
    """Greville abscissae ``(t[i+1] + ... + t[i+p]) / p`` of the ``len(t) - p - 1`` basis functions (``p >= 1``)."""
    n = t.size - p - 1
    g = np.array([t[i + 1 : i + p + 1].mean() for i in range(n)])
    g[0], g[-1] = t[0], t[-1]  # exactly the ends (open knot vector)
    return g


def _spans(t: np.ndarray, p: int, x: np.ndarray) -> np.ndarray:
    """Index ``i`` of the knot span ``t[i] <= x < t[i+1]`` of each point; x = t[-1] goes to the last non-empty span."""
    n = t.size - p - 1
    i = np.searchsorted(t, x, side="right") - 1
    return np.clip(i, p, n - 1)


def bspline_basis(t: np.ndarray, p: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Values and first derivatives of all ``len(t) - p - 1`` B-splines of degree ``p`` at ``x``.

    Cox-de Boor recursion on the full index range (0/0 = 0), the derivative from the degree
    ``p - 1`` functions: ``B'_{i,p} = p B_{i,p-1} / (t[i+p] - t[i]) - p B_{i+1,p-1} / (t[i+p+1] - t[i+1])``.

    Returns
    -------
    B, dB : ndarray, (len(x), len(t) - p - 1)
    """
    x = np.atleast_1d(np.asarray(x, dtype=float))
    m = t.size - 1  # degree-0 functions: one per knot interval
    span = _spans(t, p, x)
    B = np.zeros((x.size, m))
    B[np.arange(x.size), span] = 1.0
    lower = B
    for d in range(1, p + 1):
        lower = B
        nfun = m - d
        new = np.zeros((x.size, nfun))
        for i in range(nfun):
            left = t[i + d] - t[i]
            right = t[i + d + 1] - t[i + 1]
            if left > 0.0:
                new[:, i] += (x - t[i]) / left * B[:, i]
            if right > 0.0:
                new[:, i] += (t[i + d + 1] - x) / right * B[:, i + 1]
        B = new
    n = m - p
    dB = np.zeros((x.size, n))
    if p >= 1:
        for i in range(n):
            left = t[i + p] - t[i]
            right = t[i + p + 1] - t[i + 1]
            if left > 0.0:
                dB[:, i] += p / left * lower[:, i]
            if right > 0.0:
                dB[:, i] -= p / right * lower[:, i + 1]
    return B, dB


@dataclass(frozen=True)
class XSplines(XBasis):
    """Maximally smooth B-splines of degree ``order`` on ``n_el`` uniform knot spans of [0, 1].

    Attributes as :class:`fmu_plate.x_basis.XBasis` (``n_el + order`` functions, the nodes the
    Greville abscissae, the matrices integrated exactly), and:

    knots : ndarray
        The open uniform knot vector.
    collocation : ndarray, (n, n)
        ``B_j(nodes_i)``: values at the nodes from coefficients.
    """

    knots: np.ndarray = field(repr=False)
    collocation: np.ndarray = field(repr=False)

    @property
    def resolution(self) -> float:
        """``pi (n - 1)``: the largest x-wavenumber ``n`` coefficients per field can carry."""
        return math.pi * (self.nodes.size - 1)

    def interpolation(self, x: np.ndarray) -> np.ndarray:
        """Matrix ``P`` with ``f(x_i) = sum_j P_ij c_j`` for the spline of coefficients ``c``."""
        x = np.atleast_1d(np.asarray(x, dtype=float))
        if x.size and (x.min() < -1e-14 or x.max() > 1 + 1e-14):
            raise ParameterError("interpolation points must lie in [0, 1]")
        return bspline_basis(self.knots, self.order, np.clip(x, 0.0, 1.0))[0]

    def coefficients(self, values: np.ndarray) -> np.ndarray:
        """Coefficients of the spline that interpolates ``values`` at the nodes (along axis 0)."""
        return np.linalg.solve(self.collocation, np.asarray(values, dtype=float))

    def values(self, coefficients: np.ndarray) -> np.ndarray:
        """Values at the nodes of the spline with ``coefficients`` (along axis 0)."""
        return self.collocation @ np.asarray(coefficients)


def x_spline_matrices(n_el: int, order: int) -> XSplines:
    """Assemble :class:`XSplines` of degree ``order`` (1..6) on ``n_el`` knot spans (exact Gauss quadrature)."""
    n_el = check_int("nx", n_el, 1)
    p = check_int("x_order", order, 1, 6)
    t = open_uniform_knots(n_el, p)
    gs, gw = np.polynomial.legendre.leggauss(p + 1)
    h = 1.0 / n_el
    xq = (np.arange(n_el)[:, None] * h + (gs[None, :] + 1.0) * h / 2.0).ravel()
    wq = np.tile(gw * h / 2.0, n_el)
    B, dB = bspline_basis(t, p, xq)
    M = (B * wq[:, None]).T @ B
    K = (dB * wq[:, None]).T @ dB
    H = (B * wq[:, None]).T @ dB
    M = 0.5 * (M + M.T)  # symmetric to rounding already; exactly so for the Cholesky factor
    K = 0.5 * (K + K.T)
    nodes = greville(t, p)
    colloc = bspline_basis(t, p, nodes)[0]
    return XSplines(p, n_el, nodes, M, K, H, t, colloc)
