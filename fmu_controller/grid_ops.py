"""Grid operators of the modal observers: upwind-biased differences, cumulative integrals,
local couplings and Volterra terms as block matrices.

The observers (:mod:`fmu_controller.observer`) and the modal plant simulator of the
verification package (``verification.modal_sim``) build their transport terms and
Volterra integrals from these, so that an observer on the plant's grid sees the
plant's own discretization (``docs/observer.md``).
"""
from __future__ import annotations

from typing import Literal

import numpy as np

__all__ = ["upwind_derivative", "cumulative_weights", "local_block", "volterra_block"]


def _fd_weights(offsets: np.ndarray) -> np.ndarray:
    """First-derivative weights at 0 from the integer ``offsets`` (unit spacing)."""
    o = np.asarray(offsets, dtype=float)
    V = np.vander(o, len(o), increasing=True).T  # V[k, j] = o_j**k
    rhs = np.zeros(len(o))
    rhs[1] = 1.0
    return np.linalg.solve(V, rhs)


def upwind_derivative(nx: int, order: int, upwind: Literal["left", "right"]) -> np.ndarray:
    """Upwind-biased d/dx on the nodes ``j/nx``, ``j = 0..nx``, as a dense matrix.

    Parameters
    ----------
    nx : int
        Number of cells.
    order : {1, 3, 5}
        ``5``: fifth-order upwind-biased interior stencil (3 points upwind, 2 downwind)
        with 5-point fourth-order closures at the two nodes next to each end (global
        order 5, measured). These closures were chosen because they add no spurious
        anti-damping: with 3rd-order upwind closures next to the inflow end the
        low-frequency eigenvalues of a reflecting test problem gained up to +1.4e-4 in
        real part at 200 cells, which would bias the small open-loop growth rates
        (about 0.0095); with these the real parts are exact to rounding there. A 6-point
        fifth-order closure is unstable. ``3``: third-order upwind-biased everywhere
        (stencils shifted inside the grid at the ends). ``1``: first-order upwind.
    upwind : {"left", "right"}
        Side the information comes from: "left" for right-moving fields (Y), "right" for
        left-moving fields (Z). The "right" operator is the mirror image of the "left" one.
    """
    if order not in (1, 3, 5):
        raise ValueError(f"order = {order!r} must be 1, 3 or 5")
    if upwind not in ("left", "right"):
        raise ValueError(f"upwind = {upwind!r} must be 'left' or 'right'")
    N = nx + 1
    if N < 8:
        raise ValueError(f"nx = {nx} is too small (need nx >= 7)")
    D = np.zeros((N, N))
    for j in range(N):
        if order == 5:
            closures = {0: range(0, 5), 1: range(-1, 4), 2: range(-2, 3),
                        N - 2: range(-3, 2), N - 1: range(-4, 1)}
            offs = np.array(closures.get(j, range(-3, 3)))
        else:
            lo = min(max(j - (order + 1) // 2, 0), N - (order + 1))
            offs = np.arange(lo, lo + order + 1) - j
        D[j, j + offs] = _fd_weights(offs) * nx
    if upwind == "right":
        D = -D[::-1, ::-1]
    return D


def cumulative_weights(nx: int, npts: int = 6) -> np.ndarray:
    """Matrix ``W`` with ``(W f)_i ~ int_0^{x_i} f dx`` on ``x_j = j/nx``.

    Each cell integral integrates the polynomial through ``npts`` neighbouring nodes
    (centred on the cell, shifted inside the grid at the ends), so the rule has order
    ``npts`` (6: order 6, 4: order 4). Row ``nx`` is a quadrature rule on [0, 1].
    """
    if npts not in (2, 4, 6):
        raise ValueError(f"npts = {npts!r} must be 2, 4 or 6")
    if nx < npts:
        raise ValueError(f"nx = {nx} must be >= npts = {npts}")
    N = nx + 1
    cells = np.zeros((nx, N))
    for j in range(nx):
        lo = min(max(j - npts // 2 + 1, 0), N - npts)
        o = np.arange(lo, lo + npts) - j  # offsets; the cell is [0, 1] in these units
        V = np.vander(o.astype(float), npts, increasing=True).T  # V[k, m] = o_m**k
        moments = 1.0 / np.arange(1, npts + 1)  # int_0^1 t^k dt
        cells[j, lo:lo + npts] = np.linalg.solve(V, moments) / nx
    W = np.zeros((N, N))
    W[1:] = np.cumsum(cells, axis=0)
    return W


def local_block(G: np.ndarray, N: int) -> np.ndarray:
    """The local coupling ``G(x) v`` as a ``(3 N, 3 N)`` matrix on component-major node vectors."""
    Mb = np.zeros((3 * N, 3 * N))
    idx = np.arange(N)
    for c in range(3):
        for d in range(3):
            Mb[c * N + idx, d * N + idx] = G[:, c, d]
    return Mb


def volterra_block(Fv: np.ndarray, W: np.ndarray, N: int) -> np.ndarray:
    """``int_0^x F(x, y) v(y) dy`` as a ``(3 N, 3 N)`` matrix: cell-rule weights ``W`` times ``F`` on the grid."""
    Mb = np.empty((3 * N, 3 * N))
    for c in range(3):
        for d in range(3):
            Mb[c * N:(c + 1) * N, d * N:(d + 1) * N] = W * Fv[:, :, c, d]
    return Mb
