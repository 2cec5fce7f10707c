"""An independent reference for the plate FMU: bilinear (Q1) elements in x and y, Newmark in time.

The plate FMU (``fmu_plate/plate2d.py``) uses Lagrange elements of order ``x_order`` in x,
decouples y exactly by sine and cosine transforms and steps each eigenmode in closed form.
This module shares none of that: it assembles the weak form of ``docs/model.md`` section 1.3
directly on a tensor grid of Q1 elements (2 x 2 Gauss points per element), imposes
``w = alpha = 0`` on y = 0, L by removing those nodes, and integrates
``M q'' + C q' + K q = 0`` with Newmark's average-acceleration scheme and one sparse LU.
Only the initial state's formula (:func:`fmu_plate.initial.paper_modal_initial_state`) and the
parameters are shared: they are the problem, not its discretization.

Weak form (``k = a/eps``; unknowns w, alpha, beta)::

    strain energy  1/2 int k[(w_x - alpha)^2 + (w_y - beta)^2] + alpha_x^2 + beta_y^2 + (alpha_y + beta_x)^2
    kinetic        1/2 int a w_t^2 + mu1 alpha_t^2 + mu2 beta_t^2
    flow           -k theta (w_t, dw) - k xi (w_x, dw)

The open loop only: the edges x = 0 and x = 1 are free (natural conditions, zero loads).
Used by ``tests/test_q1_reference.py`` (slow): the free-edge values at t = 10 against the plate's;
the measurements are in ``docs/oracles.md`` section 5.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from fmu_common.parameters import PlateParameters, check_int
from fmu_plate.initial import paper_initial_fields, smooth_initial_fields

__all__ = ["Q1Plate"]

_G = np.array([-1.0, 1.0]) / np.sqrt(3.0)  # 2-point Gauss on [-1, 1], weights 1


@dataclass
class _Fields:
    """The three fields' blocks of a matrix pair: values and x, y derivatives at the quadrature points."""

    N: sp.csr_matrix
    Dx: sp.csr_matrix
    Dy: sp.csr_matrix
    weights: np.ndarray


class Q1Plate:
    """The plate on ``nx`` x ``ny`` bilinear elements.

    Parameters
    ----------
    params : PlateParameters
        The plate and flow parameters.
    nx, ny : int
        Elements in x and in y.
    """

    def __init__(self, params: PlateParameters, nx: int = 40, ny: int = 72) -> None:
        self.params = params
        self.nx, self.ny = check_int("nx", nx, 2), check_int("ny", ny, 2)
        self.x = np.linspace(0.0, 1.0, self.nx + 1)
        self.y = np.linspace(0.0, params.L, self.ny + 1)
        q = self._quadrature()
        self.M, self.C, self.K = self._assemble(q)
        n = (self.nx + 1) * (self.ny + 1)
        inner = np.ones((self.nx + 1, self.ny + 1), bool)
        inner[:, [0, -1]] = False                     # w = alpha = 0 on y = 0, L
        keep = np.concatenate([inner.ravel(), inner.ravel(), np.ones(n, bool)])
        self._keep = np.flatnonzero(keep)
        self._n = n

    def _quadrature(self) -> _Fields:
        """Sparse maps from nodal values to values and derivatives at the Gauss points."""
        nx, ny = self.nx, self.ny
        hx, hy = 1.0 / nx, self.params.L / ny
        rows, cols, vN, vX, vY = [], [], [], [], []
        wts = []
        node = lambda i, j: i * (ny + 1) + j  # noqa: E731
        p = 0
        for ex in range(nx):
            for ey in range(ny):
                for gx in _G:
                    for gy in _G:
                        for a, (di, dj) in enumerate(((0, 0), (1, 0), (0, 1), (1, 1))):
                            sx, sy = (1 + gx) / 2 if di else (1 - gx) / 2, (1 + gy) / 2 if dj else (1 - gy) / 2
                            dsx, dsy = (1 if di else -1) / hx, (1 if dj else -1) / hy
                            rows.append(p)
                            cols.append(node(ex + di, ey + dj))
                            vN.append(sx * sy)
                            vX.append(dsx * sy)
                            vY.append(sx * dsy)
                        wts.append(hx * hy / 4.0)
                        p += 1
        shape = (p, (nx + 1) * (ny + 1))
        mk = lambda v: sp.csr_matrix((v, (rows, cols)), shape=shape)  # noqa: E731
        return _Fields(mk(vN), mk(vX), mk(vY), np.array(wts))

    def _assemble(self, q: _Fields) -> tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix]:
        """Mass, velocity and stiffness matrices on ``[w; alpha; beta]`` (all nodes)."""
        pr = self.params
        k = pr.a / pr.eps
        W = sp.diags(q.weights)
        gram = lambda A, B: (A.T @ W @ B).tocsr()  # noqa: E731
        N, Dx, Dy = q.N, q.Dx, q.Dy
        Z = sp.csr_matrix((N.shape[1], N.shape[1]))
        NN, XX, YY, XN, YN = gram(N, N), gram(Dx, Dx), gram(Dy, Dy), gram(Dx, N), gram(Dy, N)
        # strain energy: k(w_x - a)^2 + k(w_y - b)^2 + a_x^2 + b_y^2 + (a_y + b_x)^2
        Kww = k * (XX + YY)
        Kwa, Kwb = -k * XN, -k * YN
        Kaa = k * NN + XX + YY
        Kab = gram(Dy, Dx)                 # (a_y, b_x)
        Kbb = k * NN + YY + XX
        K = sp.bmat([[Kww, Kwa, Kwb], [Kwa.T, Kaa, Kab], [Kwb.T, Kab.T, Kbb]], format="csr")
        K = K - sp.bmat([[k * pr.xi * XN.T, Z, Z], [Z, Z, Z], [Z, Z, Z]], format="csr")   # -k xi (w_x, dw)
        M = sp.bmat([[pr.a * NN, Z, Z], [Z, pr.mu1 * NN, Z], [Z, Z, pr.mu2 * NN]], format="csr")
        C = sp.bmat([[-k * pr.theta * NN, Z, Z], [Z, Z, Z], [Z, Z, Z]], format="csr")       # -k theta (w_t, dw)
        return M, C, K

    def paper_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Nodal ``(q, v)`` of the paper's raw modal state (:func:`fmu_plate.initial.paper_initial_fields`)."""
        return self._nodal(paper_initial_fields(self.params, self.x, self.y))

    def smooth_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Nodal ``(q, v)`` of the smooth, compatible state (:func:`fmu_plate.initial.smooth_initial_fields`)."""
        return self._nodal(smooth_initial_fields(self.x, self.y, self.params.L))

    @staticmethod
    def _nodal(fields: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Fields on the grid to the nodal vectors ``q = [w; alpha; beta]``, ``v`` of their rates."""
        q = np.concatenate([fields[f].ravel() for f in ("w", "alpha", "beta")])
        v = np.concatenate([fields[f].ravel() for f in ("w_t", "alpha_t", "beta_t")])
        return q, v

    def run(self, q0: np.ndarray, v0: np.ndarray, dt: float, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """Newmark average acceleration, ``steps`` steps of ``dt``; returns the final nodal ``(q, v)``."""
        kp = self._keep
        M, C, K = (A[kp][:, kp].tocsc() for A in (self.M, self.C, self.K))
        q, v = q0[kp].copy(), v0[kp].copy()
        a = spla.spsolve(M, -(C @ v + K @ q))
        lu = spla.splu((M + 0.5 * dt * C + 0.25 * dt * dt * K).tocsc())
        for _ in range(check_int("steps", steps, 0)):
            qp = q + dt * v + 0.25 * dt * dt * a
            vp = v + 0.5 * dt * a
            a_new = lu.solve(-(C @ vp + K @ qp))
            q, v, a = qp + 0.25 * dt * dt * a_new, vp + 0.5 * dt * a_new, a_new
        out_q, out_v = np.zeros_like(q0), np.zeros_like(v0)
        out_q[kp], out_v[kp] = q, v
        return out_q, out_v

    def free_edge(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """``w, alpha, beta`` at x = 0 on the y nodes."""
        n = self._n
        return {f: q[i * n: i * n + self.ny + 1] for i, f in enumerate(("w", "alpha", "beta"))}
