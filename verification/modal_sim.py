"""Linear simulator of one Fourier mode in Riemann form (method of lines, exact in time).

The plant is the Riemann form of :mod:`fmu_controller.riemann` (see its docstring)::

    Z_t =  Sigma Z_x + Gzz Z + Gzy Y + F13 X + int_0^x F14 Z + F15 Y dy     (Z = (p, r, u), moves left)
    Y_t = -Sigma Y_x + Gyz Z + Gyy Y + F23 X + int_0^x F24 Z + F25 Y dy     (Y = (q, s, v), moves right)
    X'  = A X + Sigma Z(0),     Y(0) = C Z(0) + D X,     Z(1) = boundary input

discretized on the uniform grid ``x_j = j/nx``, ``j = 0..nx``.

API summary (for the kernel and observer engineers)
---------------------------------------------------
``plant = RiemannPlant(model, nx=200, input="riemann" | "physical", order=5)``

* ``input="riemann"``: the 3 inputs are ``u = Z(1) = U_in`` (the paper's ``eq_Uin``).
  ``input="physical"``: ``u = (U1, U2, U3)`` (shear force, bending and twisting moment);
  then ``Z(1) = model.riemann_input(U1, U2, U3, Y(1), alpha(1))`` with
  ``alpha(1) = X2 + int_0^1 (r + s)/2 dx`` -- a linear boundary condition, as the plate
  sees its loads. **The physical open loop (U = 0) is ``input="physical"`` with u = 0**;
  ``input="riemann"`` with u = 0 is an absorbing end ``Z(1) = 0``, a different system.
* State vector ``s`` (length ``plant.n_state = 6 nx + 3``), boundary nodes eliminated:

  ============================  ==========================================
  ``s[plant.sl_Z]``              ``Z[:, 0:nx]`` row-major, i.e. reshape ``(3, nx)``
  ``s[plant.sl_Y]``              ``Y[:, 1:nx+1]`` row-major, reshape ``(3, nx)``
  ``s[plant.sl_X]``              ``X = (w(0), alpha(0), beta(0))``
  ============================  ==========================================

  ``Z[:, nx] = Z(1)`` follows from the input (and the state), ``Y[:, 0] = C Z(0) + D X``
  from the state. ``plant.unpack(s, u=None) -> (Z (3, nx+1), Y (3, nx+1), X (3,))`` gives
  the full grids (``u=None`` means ``u = 0``); ``plant.pack(Z, Y, X)`` drops the two
  boundary columns (they are not free). Both accept leading batch axes.
* Linear maps: ``ds/dt = plant.A @ s + plant.B @ u`` (dense ndarrays). Full grids:
  ``v = plant.P_s @ s + plant.P_u @ u`` with ``v = [Z.ravel(), Y.ravel(), X]``
  (length ``6 (nx+1) + 3``); ``plant.full_operator`` is the right-hand side on ``v`` (all
  nodes), useful to build an observer on the same grid. Building blocks:
  ``plant.x``, ``plant.weights`` (int_0^1 quadrature, 6th order), ``plant.W`` (cumulative
  integration, ``(W f)_i ~ int_0^{x_i} f``), ``plant.Dz``, ``plant.Dy`` (upwind-biased
  d/dx for left- and right-moving fields), ``plant.volterra_blocks(F)`` and
  ``plant.local_blocks(G)`` (``3(nx+1)`` square block matrices).
* Observables: ``plant.measurement(s) -> (Z(0), X)`` (what the observer sees),
  ``plant.Y1(s)``, ``plant.alpha1(s, u=None)``, ``plant.Z1(s, u=None)``,
  ``plant.energy(s, u=None)`` (the modal norm Omega_n, 6th-order quadrature),
  ``plant.to_fields(s, u=None) -> ModalFields``, ``plant.from_fields(fields) -> s``.
  Those taking ``u`` need it because ``Z(1)`` is not in the state: with
  ``input="riemann"``, ``u=None`` means ``Z(1) = 0``. ``SimResult`` passes the applied input.
* Feedback: ``u = sum_{c,j} Kz[i, c, j] Z[c, j] + sum_{c,j} Ky[i, c, j] Y[c, j] + Kx @ X``
  on the FULL grids, ``Kz, Ky`` of shape ``(3, 3, nx+1)`` (or ``(3, 3(nx+1))`` matching
  ``Z.ravel()``), quadrature weights included: for ``int_0^1 K(1, y) Z(y) dy`` pass
  ``Kz[i, c, j] = K_ic(1, x_j) w_j``, e.g. ``np.einsum("jic,j->icj", K1, plant.weights)``
  for ``K1 = K(1, plant.x)`` of shape ``(nx+1, 3, 3)`` (kernels with jumps may want their
  own weights split at the jump).
  ``Z[:, nx]`` contains ``u`` itself; the algebraic loop is solved exactly.
  ``plant.feedback_gain(Kz, Ky, Kx) -> G`` (``u = G s``), ``plant.close_loop(Kz, Ky, Kx)
  -> A + B G``. With ``input="physical"`` the functional gives ``(U1, U2, U3)``.
* Time stepping (exact for LTI, zero-order hold on u): ``plant.step(s, u, dt)``;
  ``plant.simulate(s0, t_end, dt, u=None | (3,) | callable(t, s) -> (3,), feedback=None |
  (Kz, Ky, Kx), store_every=1) -> SimResult`` with ``.t``, ``.states``, ``.inputs``,
  ``.X``, ``.Z0``, ``.Y1``, ``.alpha1``, ``.energy``, ``.Z``, ``.Y`` (full grids) and
  ``.fields(k)``. With ``feedback`` the loop is closed in continuous time (no hold on the
  feedback part); a given ``u`` is then an exogenous input added to the feedback.
* ``plant.spectrum(feedback=None)``: eigenvalues of ``A`` (or of ``A + B G``), largest real
  part first.
* ``paper_initial_state(model, nx) -> s``: docs/model.md, section 2.1 (X = (0.01, 0.02, 0.01), all six
  Riemann variables ``0.01 sin(pi x)``). It violates ``Y(0) = C Z(0) + D X`` (and the
  closed-loop ``Z(1)``), so fronts leave the boundaries; the state stores the interior
  values only.

Scheme
------
``order=5`` (default): fifth-order upwind-biased differences in the interior (stencil
``j-2..j+3`` for Z, mirrored for Y) with 5-point fourth-order closures at the two nodes
next to each end (see :func:`upwind_derivative` for why these); global order 5 for
smooth solutions (measured, see tests). Volterra terms, ``alpha(1)``, the primitive of
``to_fields`` and ``weights`` use a 6-point (order 6) cell rule. ``order=3``: third-order
upwind-biased stencils everywhere and a 4-point cell rule; ``order=1``: first-order
upwind (for comparison only, docs/oracles.md, section 6). Time integration is exact
(``scipy.linalg.expm`` of the augmented matrix, cached per ``dt``). Jumps (the paper's
initial state) are carried without instability but, the scheme being linear, with a
Gibbs-like over/undershoot of about 10 % of the jump next to the front.

Measured (paper parameters, tests/test_modal_sim.py and tests/test_timoshenko.py)
---------------------------------------------------------------------------------
* Semi-discrete right-hand side vs. the exact PDE on a manufactured state: order 4.0 in
  max norm (the closures' truncation error), 6e-9 relative at 80 cells.
* Open loop (``input="physical"``, u = 0) vs. the independent Timoshenko FEM: the ~38
  eigenvalues with ``|lambda| < 15`` agree to 7e-8 relative at nx = 300; the largest growth
  rate among them to 1e-4. Real-part errors are negative (the scheme only damps) and fall
  like h^5 (e.g. -2.4e-5 at |Im| = 18, nx = 200). Eigenvalues with |Im| above about
  ``0.3 nx`` are under-resolved and damped.
* Trajectories from a smooth, boundary-compatible state: X(t) and Omega_n(t) within 1e-4
  of the FEM at nx = 160 (order ~4.5). From the paper's state (fronts): first order,
  2.6e-3 at nx = 200.
* Finite time: pure transport with Z(1) = 0 from the paper's state leaves 1.3e-7 of Z
  after 1.2/lambda1 at nx = 200. Closed loop with the kernels of docs/kernels.md (dx = 0.01, n = 1,
  delta = (5, 5, 5)): sigma falls to 7e-5 of its initial size after 1.2 sqrt(eps) at
  nx = 100 and 8e-6 at nx = 200, fitted X rates within 0.3 %; first-order upwind at 400
  cells leaves 2.5e-3 and fits 1.4 instead of 5 for x3 (docs/oracles.md, section 6).
* Cost: the build is O(nx^2) and the expm of a step O(nx^3) (``benchmarks/observer.py``
  times them); prefer nx <= 200 for simulation.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Literal

import numpy as np
import scipy.linalg as sla

from fmu_controller.grid_ops import cumulative_weights, local_block, upwind_derivative, volterra_block
from fmu_controller.riemann import ModalFields, RiemannModel
from fmu_plate.initial import ModalInitialValues

__all__ = [
    "RiemannPlant",
    "SimResult",
    "paper_initial_state",
    "paper_initial_riemann",
]

InputKind = Literal["riemann", "physical"]


# --------------------------------------------------------------------------------------
# initial state of the paper
# --------------------------------------------------------------------------------------
def paper_initial_riemann(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's initial values (docs/model.md, section 2.1) on ``x``: ``Z, Y = A sin(pi x)``, X.

    The values are :class:`fmu_plate.initial.ModalInitialValues`' (the plate's own
    initial state is built from the same record).
    """
    v = ModalInitialValues()
    x = np.asarray(x, dtype=float)
    prof = v.riemann_amplitude * np.sin(np.pi * x)
    Z = np.tile(prof, (3, 1))
    Y = np.tile(prof, (3, 1))
    X = np.array([v.x1, v.x2, v.x3])
    return Z, Y, X


def paper_initial_state(model: RiemannModel, nx: int) -> np.ndarray:
    """State vector (layout of :class:`RiemannPlant` with this ``nx``) of the paper's initial values."""
    x = np.linspace(0.0, 1.0, nx + 1)
    Z, Y, X = paper_initial_riemann(x)
    return np.concatenate([Z[:, :nx].ravel(), Y[:, 1:].ravel(), X])


# --------------------------------------------------------------------------------------
# result object
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SimResult:
    """Sampled trajectory of a :class:`RiemannPlant`.

    ``t`` (nt,), ``states`` (nt, n_state) and ``inputs`` (nt, 3): the plant input applied
    at ``t[k]`` (held on ``[t[k], t[k+1])`` for an exogenous input; the instantaneous
    feedback value in closed loop).
    """

    plant: "RiemannPlant"
    t: np.ndarray
    states: np.ndarray
    inputs: np.ndarray

    @property
    def X(self) -> np.ndarray:
        return self.states[:, self.plant.sl_X]

    @property
    def Z0(self) -> np.ndarray:
        return self.plant.measurement(self.states)[0]

    @property
    def Y1(self) -> np.ndarray:
        return self.plant.Y1(self.states)

    @property
    def alpha1(self) -> np.ndarray:
        return self.plant.alpha1(self.states, self.inputs)

    @property
    def energy(self) -> np.ndarray:
        return self.plant.energy(self.states, self.inputs)

    @property
    def Z(self) -> np.ndarray:
        return self.plant.unpack(self.states, self.inputs)[0]

    @property
    def Y(self) -> np.ndarray:
        return self.plant.unpack(self.states, self.inputs)[1]

    def fields(self, k: int) -> ModalFields:
        return self.plant.to_fields(self.states[k], self.inputs[k])


# --------------------------------------------------------------------------------------
# the plant
# --------------------------------------------------------------------------------------
class RiemannPlant:
    """Semi-discrete Riemann form of one mode as an LTI system ``s' = A s + B u``.

    Parameters
    ----------
    model : RiemannModel
        Coefficients of the mode.
    nx : int
        Number of cells of the uniform grid ``x_j = j/nx`` (>= 8).
    input : {"riemann", "physical"}
        Meaning of the three inputs: ``Z(1)`` itself, or the physical loads
        ``(U1, U2, U3)`` at x = 1.
    order : {5, 3, 1}
        Order of the upwind-biased differences (see the module docstring).

    Notes
    -----
    See the module docstring for the state layout and the whole API.
    """

    def __init__(self, model: RiemannModel, nx: int = 200, input: InputKind = "riemann",
                 order: int = 5) -> None:
        if not isinstance(model, RiemannModel):
            raise TypeError(f"model must be a RiemannModel, got {type(model).__name__}")
        if isinstance(nx, bool) or not isinstance(nx, (int, np.integer)) or nx < 8:
            raise ValueError(f"nx = {nx!r} must be an integer >= 8")
        if input not in ("riemann", "physical"):
            raise ValueError(f"input = {input!r} must be 'riemann' or 'physical'")
        self.model = model
        self.nx = int(nx)
        self.input = input
        self.order = int(order)
        N = self.N = self.nx + 1
        self.x = np.linspace(0.0, 1.0, N)
        self.h = 1.0 / self.nx
        self.Dz = upwind_derivative(self.nx, self.order, "right")
        self.Dy = upwind_derivative(self.nx, self.order, "left")
        self.W = cumulative_weights(self.nx, 6 if self.order == 5 else 4)
        self.weights = self.W[-1].copy()

        nx_ = self.nx
        self.n_state = 6 * nx_ + 3
        self.n_input = 3
        self.n_full = 6 * N + 3
        self.sl_Z = slice(0, 3 * nx_)
        self.sl_Y = slice(3 * nx_, 6 * nx_)
        self.sl_X = slice(6 * nx_, 6 * nx_ + 3)

        self.full_operator = self._build_full_operator()
        self.P_s, self.P_u = self._build_maps()
        rows = self._state_rows()
        L_rows = self.full_operator[rows]
        # P_s is the identity on the state entries plus the 6 boundary rows: A = L P_s cheaply
        bnd = np.array([c * N + self.nx for c in range(3)] + [3 * N + c * N for c in range(3)])
        self.A = L_rows[:, rows] + L_rows[:, bnd] @ self.P_s[bnd]
        self.B = L_rows[:, bnd] @ self.P_u[bnd]
        self._prop_cache: dict[tuple, np.ndarray] = {}
        self._fb_cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def __repr__(self) -> str:
        return (f"RiemannPlant(n={self.model.n}, nx={self.nx}, input={self.input!r}, "
                f"order={self.order})")

    # ---------------------------------------------------------------- building blocks
    def local_blocks(self, G: np.ndarray) -> np.ndarray:
        """Block matrix of ``V -> G(x) V`` on the full grid; ``G`` has shape ``(nx+1, 3, 3)``."""
        return local_block(G, self.N)

    def volterra_blocks(self, F: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> np.ndarray:
        """Block matrix of ``V -> int_0^x F(x, y) V(y) dy`` on the full grid.

        ``F(x, y)`` must broadcast and return ``(..., 3, 3)``; it is evaluated at
        ``(x_i, x_j)`` including ``j > i`` (the cell rule of the last cells looks
        up to two nodes ahead near the diagonal), where it is the smooth continuation of the kernel.
        """
        return volterra_block(F(self.x[:, None], self.x[None, :]), self.W, self.N)

    def _build_full_operator(self) -> np.ndarray:
        m, N = self.model, self.N
        x = self.x
        L = np.zeros((self.n_full, self.n_full))
        zs, ys, xs = slice(0, 3 * N), slice(3 * N, 6 * N), slice(6 * N, 6 * N + 3)
        for c in range(3):
            L[c * N:(c + 1) * N, c * N:(c + 1) * N] += m.lam[c] * self.Dz
            L[3 * N + c * N:3 * N + (c + 1) * N, 3 * N + c * N:3 * N + (c + 1) * N] -= m.lam[c] * self.Dy
        L[zs, zs] += self.local_blocks(m.Gzz(x)) + self.volterra_blocks(m.F14)
        L[zs, ys] += self.local_blocks(m.Gzy(x)) + self.volterra_blocks(m.F15)
        L[ys, zs] += self.local_blocks(m.Gyz(x)) + self.volterra_blocks(m.F24)
        L[ys, ys] += self.local_blocks(m.Gyy(x)) + self.volterra_blocks(m.F25)
        F13, F23 = m.F13(x), m.F23(x)
        for c in range(3):
            L[c * N:(c + 1) * N, xs] += F13[:, c, :]
            L[3 * N + c * N:3 * N + (c + 1) * N, xs] += F23[:, c, :]
        L[xs, xs] = m.A
        for c in range(3):
            L[6 * N:6 * N + 3, c * N] = m.Sigma[:, c]  # X' = A X + Sigma Z(0)
        return L

    def _state_rows(self) -> np.ndarray:
        """Indices in v of the state entries, in state order."""
        N, nx_ = self.N, self.nx
        z = [c * N + j for c in range(3) for j in range(nx_)]
        y = [3 * N + c * N + j for c in range(3) for j in range(1, N)]
        return np.array(z + y + [6 * N, 6 * N + 1, 6 * N + 2])

    def _build_maps(self) -> tuple[np.ndarray, np.ndarray]:
        m, N, nx_ = self.model, self.N, self.nx
        rows = self._state_rows()
        P0 = np.zeros((self.n_full, self.n_state))  # v from s with Z(1) = 0
        P0[rows, np.arange(self.n_state)] = 1.0
        # Y(0) = C Z(0) + D X
        z0 = P0[[c * N for c in range(3)]]
        xx = P0[[6 * N + c for c in range(3)]]
        for c in range(3):
            P0[3 * N + c * N] = m.C[c] @ z0 + m.D[c] @ xx
        z1_idx = [c * N + nx_ for c in range(3)]
        if self.input == "riemann":
            Es, Eu = np.zeros((3, self.n_state)), np.eye(3)
        else:
            # Z(1) = Ru U + RY Y(1) + Ra alpha(1), extracted from the verified riemann_input
            Ru = np.column_stack([m.riemann_input(*np.eye(3)[i], np.zeros(3), 0.0) for i in range(3)])
            RY = np.column_stack([m.riemann_input(0.0, 0.0, 0.0, np.eye(3)[i], 0.0) for i in range(3)])
            Ra = m.riemann_input(0.0, 0.0, 0.0, np.zeros(3), 1.0)
            a_v = self._alpha1_row()
            a_s = a_v @ P0
            a_z1 = a_v[z1_idx]  # alpha(1) also contains r(1) = Z1[1] through the quadrature
            Y1 = P0[[3 * N + c * N + nx_ for c in range(3)]]
            Mloop = np.eye(3) - np.outer(Ra, a_z1)
            Es = np.linalg.solve(Mloop, RY @ Y1 + np.outer(Ra, a_s))
            Eu = np.linalg.solve(Mloop, Ru)
        P_s = P0
        P_s[z1_idx] = Es
        P_u = np.zeros((self.n_full, 3))
        P_u[z1_idx] = Eu
        return P_s, P_u

    def _alpha1_row(self) -> np.ndarray:
        """Row vector on v: ``alpha(1) = X2 + int_0^1 (r + s)/2 dx``."""
        N = self.N
        a = np.zeros(self.n_full)
        a[N:2 * N] += 0.5 * self.weights      # r = Z[1]
        a[4 * N:5 * N] += 0.5 * self.weights  # s = Y[1]
        a[6 * N + 1] += 1.0
        return a

    # ---------------------------------------------------------------- state handling
    def _u(self, s: np.ndarray, u) -> np.ndarray:
        if u is None:
            return np.zeros(s.shape[:-1] + (3,))
        u = np.asarray(u, dtype=float)
        return np.broadcast_to(u, s.shape[:-1] + (3,))

    def _check_state(self, s) -> np.ndarray:
        s = np.asarray(s, dtype=float)
        if s.shape[-1] != self.n_state:
            raise ValueError(f"state has length {s.shape[-1]}, expected n_state = {self.n_state} (6 nx + 3)")
        return s

    def full(self, s: np.ndarray, u=None) -> np.ndarray:
        """Full vector ``v = [Z.ravel(), Y.ravel(), X]`` (boundary nodes filled in)."""
        s = self._check_state(s)
        return s @ self.P_s.T + self._u(s, u) @ self.P_u.T

    def unpack(self, s: np.ndarray, u=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(Z, Y, X)`` on the full grid, shapes ``(..., 3, nx+1)``, ``(..., 3, nx+1)``, ``(..., 3)``."""
        v = self.full(s, u)
        N = self.N
        lead = v.shape[:-1]
        return (v[..., :3 * N].reshape(lead + (3, N)), v[..., 3 * N:6 * N].reshape(lead + (3, N)),
                v[..., 6 * N:])

    def pack(self, Z: np.ndarray, Y: np.ndarray, X: np.ndarray) -> np.ndarray:
        """State vector from full-grid ``Z``, ``Y`` (``(..., 3, nx+1)``) and ``X``.

        ``Z[..., nx]`` and ``Y[..., 0]`` are discarded: the boundary conditions fix them.
        """
        Z, Y, X = (np.asarray(a, dtype=float) for a in (Z, Y, X))
        if Z.shape[-2:] != (3, self.N) or Y.shape[-2:] != (3, self.N) or X.shape[-1] != 3:
            raise ValueError(f"expected Z, Y of shape (..., 3, {self.N}) and X of shape (..., 3)")
        lead = Z.shape[:-2]
        return np.concatenate([Z[..., :self.nx].reshape(lead + (-1,)),
                               Y[..., 1:].reshape(lead + (-1,)), X], axis=-1)

    def from_fields(self, f: ModalFields) -> np.ndarray:
        """State from physical profiles (interpolated by cubic splines if not on the grid)."""
        Z, Y, X = self.model.to_riemann(f)
        xf = np.asarray(f.x, dtype=float)
        if xf.shape != self.x.shape or not np.allclose(xf, self.x, rtol=0, atol=1e-12):
            from scipy.interpolate import CubicSpline
            Z = CubicSpline(xf, Z, axis=-1)(self.x)
            Y = CubicSpline(xf, Y, axis=-1)(self.x)
        return self.pack(Z, Y, X)

    def to_fields(self, s: np.ndarray, u=None) -> ModalFields:
        """Physical profiles on the grid (``eq:w1``; primitive from x = 0 with ``W``)."""
        Z, Y, X = self.unpack(s, u)
        m = self.model
        K1, K2 = m.k1(self.x), m.k2(self.x)
        p, r, uu = Z[..., 0, :], Z[..., 1, :], Z[..., 2, :]
        q, ss, v = Y[..., 0, :], Y[..., 1, :], Y[..., 2, :]
        w_x = 0.5 * (p / K1 + q / K2)
        a_x = 0.5 * (r + ss)
        b_x = 0.5 * (uu + v)

        def prim(g, g0):
            return g0[..., None] + g @ self.W.T

        return ModalFields(
            x=self.x,
            w=prim(w_x, X[..., 0]), w_t=(p / K1 - q / K2) / (2 * m.se), w_x=w_x,
            alpha=prim(a_x, X[..., 1]), alpha_t=(r - ss) / (2 * m.s1), alpha_x=a_x,
            beta=prim(b_x, X[..., 2]), beta_t=(uu - v) / (2 * m.s2), beta_x=b_x,
        )

    # ---------------------------------------------------------------- observables
    def measurement(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """What the observer sees at x = 0: ``(Z(0), X)``, shapes ``(..., 3)`` each."""
        s = self._check_state(s)
        Z0 = s[..., [c * self.nx for c in range(3)]]
        return Z0, s[..., self.sl_X]

    def Y1(self, s: np.ndarray) -> np.ndarray:
        """Outgoing ``Y(1)``, shape ``(..., 3)``."""
        s = self._check_state(s)
        return s[..., [3 * self.nx + c * self.nx + self.nx - 1 for c in range(3)]]

    def Z1(self, s: np.ndarray, u=None) -> np.ndarray:
        """Incoming ``Z(1)`` (equals ``u`` when ``input="riemann"``)."""
        v = self.full(s, u)
        return v[..., [c * self.N + self.nx for c in range(3)]]

    def alpha1(self, s: np.ndarray, u=None) -> np.ndarray:
        """``alpha(1) = X2 + int_0^1 (r + s)/2 dx`` (quadrature ``weights``)."""
        return self.full(s, u) @ self._alpha1_row()

    def energy(self, s: np.ndarray, u=None) -> np.ndarray:
        """Modal norm Omega_n (``ModalFields.energy_density`` integrated with ``weights``)."""
        return self.to_fields(s, u).energy_density() @ self.weights

    # ---------------------------------------------------------------- feedback
    def _gain_rows(self, Kz, Ky, Kx) -> np.ndarray:
        N = self.N

        def flat(K, name):
            K = np.asarray(K, dtype=float)
            if K.shape == (3, 3, N):
                return K.reshape(3, 3 * N)
            if K.shape == (3, 3 * N):
                return K
            raise ValueError(f"{name} has shape {K.shape}; expected (3, 3, {N}) or (3, {3 * N})")

        Kx = np.asarray(Kx, dtype=float)
        if Kx.shape != (3, 3):
            raise ValueError(f"Kx has shape {Kx.shape}; expected (3, 3)")
        Gk = np.hstack([flat(Kz, "Kz"), flat(Ky, "Ky"), Kx])
        if not np.all(np.isfinite(Gk)):
            raise ValueError("feedback weights contain NaN or Inf")
        return Gk

    def _feedback(self, Kz, Ky, Kx) -> tuple[np.ndarray, np.ndarray]:
        Gk = self._gain_rows(Kz, Ky, Kx)
        key = Gk.tobytes()
        if key not in self._fb_cache:
            H = np.linalg.inv(np.eye(3) - Gk @ self.P_u)  # Z(1) inside the functional
            G = H @ (Gk @ self.P_s)
            if len(self._fb_cache) > 8:
                self._fb_cache.clear()
            self._fb_cache[key] = (G, H)
        return self._fb_cache[key]

    def feedback_gain(self, Kz, Ky, Kx) -> np.ndarray:
        """``G`` (3, n_state) with ``u = G s`` for the functional (see module docstring)."""
        return self._feedback(Kz, Ky, Kx)[0]

    def close_loop(self, Kz, Ky, Kx) -> np.ndarray:
        """Closed-loop matrix ``A + B G``."""
        return self.A + self.B @ self.feedback_gain(Kz, Ky, Kx)

    # ---------------------------------------------------------------- time stepping
    def _propagator(self, dt: float, feedback=None) -> tuple[np.ndarray, np.ndarray]:
        """``(Phi, Gam)`` with ``s(t+dt) = Phi s + Gam u`` for ``u`` held on the step."""
        dt = float(dt)
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt = {dt!r} must be a positive finite number")
        if feedback is None:
            key: tuple = (dt, None)
            Acl, Bcl = self.A, self.B
        else:
            G, H = self._feedback(*feedback)
            key = (dt, G.tobytes())
            Acl, Bcl = self.A + self.B @ G, self.B @ H
        if key not in self._prop_cache:
            n = self.n_state
            M = np.zeros((n + 3, n + 3))
            M[:n, :n] = Acl * dt
            M[:n, n:] = Bcl * dt
            E = sla.expm(M)
            if len(self._prop_cache) > 4:
                self._prop_cache.clear()
            self._prop_cache[key] = (np.ascontiguousarray(E[:n, :n]), np.ascontiguousarray(E[:n, n:]))
        return self._prop_cache[key]

    def step(self, s: np.ndarray, u, dt: float) -> np.ndarray:
        """One exact step with the input ``u`` held constant (zero-order hold)."""
        s = self._check_state(s)
        Phi, Gam = self._propagator(dt)
        return Phi @ s + Gam @ np.asarray(u, dtype=float)

    def simulate(self, s0: np.ndarray, t_end: float, dt: float, u=None, feedback=None,
                 store_every: int = 1) -> SimResult:
        """Simulate from ``s0`` to ``t_end`` with steps ``dt`` (exact between samples).

        Parameters
        ----------
        u : None, array (3,), or callable ``u(t, s) -> (3,)``
            Exogenous input, held constant on each step. ``None`` is zero.
        feedback : None or (Kz, Ky, Kx)
            Linear state feedback closed in continuous time; ``u`` is added to it.
        store_every : int
            Keep every ``store_every``-th sample (the last one is always kept).
        """
        s = self._check_state(s0).astype(float).copy()
        nsteps = int(round(t_end / dt))
        if nsteps < 1 or abs(nsteps * dt - t_end) > 1e-9 * max(1.0, t_end):
            raise ValueError(f"t_end = {t_end!r} must be a positive multiple of dt = {dt!r}")
        Phi, Gam = self._propagator(dt, feedback)
        G, H = self._feedback(*feedback) if feedback is not None else (None, None)

        def u_at(t, s):
            if u is None:
                return np.zeros(3)
            val = np.asarray(u(t, s) if callable(u) else u, dtype=float)
            if val.shape != (3,) or not np.all(np.isfinite(val)):
                raise ValueError(f"input at t = {t:.6g} is {val!r}; expected 3 finite numbers")
            return val

        ts, ss, us = [], [], []
        for k in range(nsteps + 1):
            t = k * dt
            uk = u_at(t, s)
            if k % store_every == 0 or k == nsteps:
                ts.append(t)
                ss.append(s.copy())
                us.append(uk if G is None else G @ s + H @ uk)
            if k < nsteps:
                s = Phi @ s + Gam @ uk
        return SimResult(self, np.array(ts), np.array(ss), np.array(us))

    # ---------------------------------------------------------------- spectrum
    def spectrum(self, feedback=None) -> np.ndarray:
        """Eigenvalues of ``A`` (or of the closed loop), largest real part first."""
        M = self.A if feedback is None else self.close_loop(*feedback)
        ev = np.linalg.eigvals(M)
        return ev[np.argsort(-ev.real)]
