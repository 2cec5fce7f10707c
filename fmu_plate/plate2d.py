"""Galerkin FEM for the 2-D plate of docs/model.md, section 1, with a fast modal trapezoidal stepper.

The model (paper ``eq_2dwave``) on (x, y) in (0, 1) x (0, L)::

    eps w_tt  = w_xx - alpha_x + w_yy - beta_y + theta w_t + xi w_x
    mu1 a_tt  = alpha_xx + alpha_yy + beta_xy + (a/eps)(w_x - alpha)
    mu2 b_tt  = beta_yy + beta_xx + alpha_xy + (a/eps)(w_y - beta)

Weak form
---------
The w equation is multiplied by ``k = a/eps`` so that the conservative part is the
variation of the strain energy::

    V = 1/2 int k[(w_x - alpha)^2 + (w_y - beta)^2] + alpha_x^2 + beta_y^2 + (alpha_y + beta_x)^2

with kinetic energy ``1/2 int a w_t^2 + mu1 alpha_t^2 + mu2 beta_t^2``. The free edge
x = 0 and the actuated edge x = 1 are natural boundary conditions; at x = 1 the
controls enter as boundary loads ``int U1 dw + U2 dalpha + U3 dbeta dy`` (they give
``k(w_x - alpha) = U1``, ``alpha_x = U2``, ``beta_x + alpha_y = U3``). On y = 0, L
``w = alpha = 0`` are imposed and ``beta_y = 0`` is natural. The flow terms add
``-k theta (w_t, dw) - k xi (w_x, dw)``; Kelvin-Voigt damping adds
``damping * K`` (K the strain-energy stiffness) to the velocity matrix.

Discretization
--------------
Tensor-product elements: Lagrange elements of order ``x_order`` on Gauss-Lobatto
nodes in x (``nx`` elements), linear (Q1) elements in y on a uniform grid of
``ny = ny_per_station (Ns - 1)`` elements, so that the stations
``y_j = (j-1) L/(Ns-1)`` are nodes. :func:`assemble_reference` builds the 2-D
matrices with ``scipy.sparse.kron`` from the 1-D ones. ``PlateGrid(x_basis="spline")`` replaces
the x elements by maximally smooth B-splines of degree ``x_order`` on ``nx`` knot spans
(:mod:`fmu_plate.x_splines`): the x unknowns are then spline coefficients (the first and last
are the edge values), and the nodal fields are their values at the Greville points.

Exact decoupling in y (docs/model.md, section 6)
------------------------------------------------
On a uniform grid the 1-D Q1 matrices in y are diagonalised *exactly* by the
discrete sine transform (interior nodes: w and alpha, Dirichlet) and the discrete
cosine transform of type I (all nodes: beta, natural); the mixed derivative
matrix maps cosine vector k onto sine vector k. With orthonormal transforms the
2-D system splits into ``ny + 1`` independent x-problems, one per index k
(``k = 1..ny-1``: w, alpha, beta coupled; ``k = 0, ny``: beta alone). This is a
property of the discrete FEM matrices, so the plant does not rely on the
controller's continuous modal model.

Time integration
----------------
The trapezoidal rule on the first-order form, which for ``M q'' + C q' + K q = f``
is Newmark's average-acceleration scheme (beta = 1/4, gamma = 1/2): implicit,
unconditionally stable and exactly energy conserving when theta = xi =
damping = 0. It is applied *per eigenmode* of each x-block: the block generator
``A_k`` is diagonalised once (a factorization reused for every step), and one
trapezoidal step multiplies each modal coordinate by the Cayley factor
``(1 + h lam/2)/(1 - h lam/2)``. This is algebraically the same step as solving the
Newmark system, at O(unknowns) cost. Inputs are held constant over a step
(zero-order hold); a step longer than ``dt_max`` is split into equal sub-steps,
which the modal form evaluates in closed form (a host's step within rounding of a
multiple of ``dt_max`` is split as that multiple, ``docs/hosts.md``).
"""
from __future__ import annotations

import math
import threading
from collections import OrderedDict
from dataclasses import dataclass, make_dataclass
from typing import Literal, Sequence

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from .edge_traces import TracePlan, block_index, driven_blocks, plan_traces
from .load_band import LOAD_BANDWIDTH, check_load_bandwidth, driven_modes
from .station_loads import TRIGONOMETRIC_LOADS, station_interpolation
from .resolved_modes import SPEED_TOLERANCE, check_speed_tolerance, first_unresolved_ranks, speed_resolved
from .initial import InitialStateSpec, ModalInitialValues, paper_initial_fields, smooth_initial_fields
from .x_basis import XBasis
from .x_splines import XSplines, x_spline_matrices
from fmu_common.blas import blas_single, single_threaded_blas
from fmu_common.host_steps import same_step, substeps
from fmu_common.parameters import ParameterError, PlateParameters, check_int, check_nonnegative
from fmu_common.contract import EDGE_MEASUREMENTS

__all__ = [
    "PlateGrid",
    "PlateModel",
    "PlateState",
    "EdgeOutputs",
    "NodalFields",
    "ModalAmplitudes",
    "PlateError",
    "PlateInputError",
    "PlateBlowUpError",
    "XElement",
    "YMatrices",
    "ReferenceSystem",
    "x_element_matrices",
    "x_basis_matrices",
    "X_BASES",
    "y_matrices_q1",
    "y_transforms",
    "assemble_reference",
    "reference_block_transform",
    "newmark_reference",
    "DEFAULT_BLOWUP_LIMIT",
]

#: Default bound on the Euclidean norm of the modal state (about the nodal state's
#: norm). The model is dimensionless, so 1e10 plate chords is far beyond any
#: meaningful state and is reported as a blow-up.
DEFAULT_BLOWUP_LIMIT = 1e10
#: Largest accepted eigenvector condition number (Frobenius estimate) of a block;
#: the modal stepper's relative error is about this times machine epsilon.
MAX_EIGVEC_CONDITION = 1e8
#: The x bases of :class:`PlateGrid`: C0 Lagrange elements on Gauss-Lobatto nodes (the default)
#: or maximally smooth B-splines (:mod:`fmu_plate.x_splines`).
X_BASES = ("lagrange", "spline")


# Decompositions are immutable and expensive, so instances with the same
# (params, grid, damping, blocks) in one process share them (e.g. two FMU
# instances, or a rebuilt instance after a rollback test).
_DECOMP_CACHE: "OrderedDict[tuple, dict]" = OrderedDict()
_DECOMP_CACHE_SIZE = 2  # about 70 MB each at the default grid
_DECOMP_LOCK = threading.Lock()


class PlateError(RuntimeError):
    """The plate simulation cannot continue from the given state or input."""


class PlateInputError(PlateError, ValueError):
    """An input (boundary load or step size) is not usable; the state was not changed."""


class PlateBlowUpError(PlateError, ArithmeticError):
    """A step produced a non-finite or absurdly large state; it was not accepted."""


# =========================================================================== grid
@dataclass(frozen=True)
class PlateGrid:
    """Discretization sizes.

    Parameters
    ----------
    nx : int
        Elements in x (chordwise).
    x_order : int
        Polynomial order of the x elements (1 = linear, 2 = quadratic, ...), 1..6.
    ny_per_station : int
        Q1 elements in y per station interval; ``ny = ny_per_station (Ns - 1)``.
    stations : int
        ``Ns``, stations ``y_j = (j-1) L/(Ns-1)`` (they are grid nodes).
    x_basis : {"lagrange", "spline"}
        ``"lagrange"`` (default): C0 Lagrange elements of order ``x_order`` on ``nx``
        elements, ``nx x_order + 1`` nodes. ``"spline"``: maximally smooth B-splines of
        degree ``x_order`` (``C^(x_order - 1)``) on ``nx`` uniform knot spans,
        ``nx + x_order`` coefficients (:mod:`fmu_plate.x_splines`); the x unknowns are then
        spline coefficients, the "nodes" their Greville abscissae.

    Notes
    -----
    The default, quartic elements in x (8 elements, 33 nodes) and 108 Q1
    elements in y for Ns = 37, keeps the free-edge modal amplitudes at t = 10
    within 1 % of the twice-finer grid (``benchmarks/plant.py`` prints the
    table). The y error is second order (Q1 dispersion); the x error does not
    fall monotonically, because the paper's initial state violates the edge
    conditions and so launches derivative jumps that the grid disperses
    (``docs/plate_initial_state.md`` measures the unresolved part and the
    ``ic_filter`` option that removes it).
    """

    nx: int = 8
    x_order: int = 4
    ny_per_station: int = 3
    stations: int = 37
    x_basis: str = "lagrange"

    def __post_init__(self) -> None:
        object.__setattr__(self, "nx", check_int("nx", self.nx, 1, 4096))
        object.__setattr__(self, "x_order", check_int("x_order", self.x_order, 1, 6))
        object.__setattr__(self, "ny_per_station", check_int("ny_per_station", self.ny_per_station, 1, 64))
        object.__setattr__(self, "stations", check_int("stations", self.stations, 3, 4097))
        if not isinstance(self.x_basis, str) or self.x_basis not in X_BASES:
            raise ParameterError(f"x_basis = {self.x_basis!r} must be one of {', '.join(map(repr, X_BASES))}")

    @property
    def ny(self) -> int:
        """Q1 elements in y."""
        return self.ny_per_station * (self.stations - 1)

    @property
    def nx_nodes(self) -> int:
        """Unknowns per field in x: nodes ``nx * x_order + 1`` (Lagrange) or spline coefficients
        ``nx + x_order`` (spline)."""
        if self.x_basis == "spline":
            return self.nx + self.x_order
        return self.nx * self.x_order + 1

    def refined(self, factor: int = 2) -> "PlateGrid":
        """The grid with ``factor`` times as many elements (knot spans) in each direction."""
        return PlateGrid(self.nx * factor, self.x_order, self.ny_per_station * factor, self.stations, self.x_basis)


# =========================================================================== 1-D matrices
@dataclass(frozen=True)
class XElement(XBasis):
    """1-D Lagrange elements of order ``order`` on ``n_el`` elements in x on [0, 1]
    (attributes as :class:`fmu_plate.x_basis.XBasis`; the nodes are the global Gauss-Lobatto
    nodes and the unknowns are the field values there)."""

    @property
    def resolution(self) -> float:
        """``pi n_el order``: the largest x-wavenumber the nodes can carry."""
        return math.pi * self.n_el * self.order

    def coefficients(self, values: np.ndarray) -> np.ndarray:
        """The unknowns of the fields with ``values`` at the nodes: the values themselves."""
        return values

    def values(self, coefficients: np.ndarray) -> np.ndarray:
        """The values at the nodes of the unknowns ``coefficients``: the unknowns themselves."""
        return coefficients

    def interpolation(self, x: np.ndarray) -> np.ndarray:
        """Matrix ``P`` with ``f(x_i) = sum_j P_ij f_j`` for the element interpolant."""
        x = np.atleast_1d(np.asarray(x, dtype=float))
        if x.size and (x.min() < -1e-14 or x.max() > 1 + 1e-14):
            raise ParameterError("interpolation points must lie in [0, 1]")
        ref = _gll_nodes(self.order)
        P = np.zeros((x.size, self.nodes.size))
        for i, xi in enumerate(x):
            e = min(int(xi * self.n_el), self.n_el - 1)
            a, b = e / self.n_el, (e + 1) / self.n_el
            s = 2.0 * (xi - a) / (b - a) - 1.0
            P[i, e * self.order : e * self.order + self.order + 1] = _lagrange(ref, np.array([s]))[0][0]
        return P


def _gll_nodes(order: int) -> np.ndarray:
    """Gauss-Lobatto-Legendre nodes on [-1, 1] (well-conditioned Lagrange bases)."""
    if order == 1:
        return np.array([-1.0, 1.0])
    inner = np.polynomial.legendre.Legendre.basis(order).deriv().roots()
    return np.concatenate(([-1.0], np.sort(inner.real), [1.0]))


def _lagrange(nodes: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Values and derivatives of the Lagrange basis on ``nodes`` at points ``s``."""
    n = nodes.size
    V = np.vander(nodes, n, increasing=True)
    coef = np.linalg.inv(V)  # column j: monomial coefficients of basis j
    S = np.vander(s, n, increasing=True)
    dS = np.zeros_like(S)
    dS[:, 1:] = S[:, :-1] * np.arange(1, n)
    return S @ coef, dS @ coef


def x_element_matrices(n_el: int, order: int) -> XElement:
    """Assemble the 1-D x matrices of :class:`XElement` (exact Gauss quadrature)."""
    n_el = check_int("nx", n_el, 1)
    order = check_int("x_order", order, 1, 6)
    ref = _gll_nodes(order)
    gs, gw = np.polynomial.legendre.leggauss(order + 2)
    phi, dphi = _lagrange(ref, gs)
    h = 1.0 / n_el
    jac = h / 2.0
    Me = (phi * gw[:, None]).T @ phi * jac
    Ke = (dphi * gw[:, None]).T @ dphi / jac
    He = (phi * gw[:, None]).T @ dphi  # jac cancels against d/dx = d/ds / jac
    N = n_el * order + 1
    M = np.zeros((N, N))
    K = np.zeros((N, N))
    H = np.zeros((N, N))
    for e in range(n_el):
        sl = slice(e * order, e * order + order + 1)
        M[sl, sl] += Me
        K[sl, sl] += Ke
        H[sl, sl] += He
    nodes = np.concatenate([e * h + (ref[:-1] + 1.0) * jac for e in range(n_el)] + [np.array([1.0])])
    return XElement(order, n_el, nodes, M, K, H)


def x_basis_matrices(grid: PlateGrid) -> XElement | XSplines:
    """The 1-D x matrices of ``grid``'s basis: :func:`x_element_matrices` or
    :func:`fmu_plate.x_splines.x_spline_matrices`."""
    build = {"lagrange": x_element_matrices, "spline": x_spline_matrices}[grid.x_basis]
    return build(grid.nx, grid.x_order)


@dataclass(frozen=True)
class YMatrices:
    """1-D Q1 matrices in y on a uniform grid of ``ny`` elements over (0, L), all nodes.

    ``M_ij = int psi_i psi_j``, ``K_ij = int psi_i' psi_j'``, ``F_ij = int psi_i' psi_j``.
    The sine space (w, alpha) uses interior rows/columns ``1..ny-1``; the cosine
    space (beta) all of them.
    """

    ny: int
    L: float
    nodes: np.ndarray
    M: np.ndarray
    K: np.ndarray
    F: np.ndarray

    @property
    def h(self) -> float:
        return self.L / self.ny


def y_matrices_q1(ny: int, L: float) -> YMatrices:
    """Q1 matrices in y (dense; ``ny`` is at most a few hundred)."""
    ny = check_int("ny", ny, 2)
    h = L / ny
    n = ny + 1
    M = np.zeros((n, n))
    K = np.zeros((n, n))
    F = np.zeros((n, n))
    Me = h / 6.0 * np.array([[2.0, 1.0], [1.0, 2.0]])
    Ke = np.array([[1.0, -1.0], [-1.0, 1.0]]) / h
    Fe = 0.5 * np.array([[-1.0, -1.0], [1.0, 1.0]])  # int psi_i' psi_j over one element
    for e in range(ny):
        sl = slice(e, e + 2)
        M[sl, sl] += Me
        K[sl, sl] += Ke
        F[sl, sl] += Fe
    return YMatrices(ny, float(L), np.linspace(0.0, L, n), M, K, F)


def y_transforms(ny: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Orthonormal sine and cosine transforms that diagonalise the Q1 y matrices.

    Returns
    -------
    S : ndarray, (ny+1, ny+1)
        Column k is ``sqrt(2/ny) sin(k pi j/ny)`` over all nodes j = 0..ny (zero in
        rows 0, ny and in columns 0, ny). Restricted to the interior it is an
        orthogonal matrix (the DST-I).
    C : ndarray, (ny+1, ny+1)
        Column k is ``c_k cos(k pi j/ny)``, ``c_k = sqrt(2/ny)`` (``sqrt(1/ny)`` for
        k = 0, ny): orthonormal in the trapezoid weight ``D = diag(1/2, 1, .., 1, 1/2)``
        (the DCT-I), so ``C.T @ D @ C = I``.
    D : ndarray, (ny+1,)
        The trapezoid weights.
    """
    j = np.arange(ny + 1)
    theta = np.pi * np.outer(j, j) / ny
    S = np.sqrt(2.0 / ny) * np.sin(theta)
    S[[0, ny], :] = 0.0
    S[:, [0, ny]] = 0.0
    ck = np.full(ny + 1, np.sqrt(2.0 / ny))
    ck[[0, ny]] = np.sqrt(1.0 / ny)
    C = np.cos(theta) * ck[None, :]
    D = np.ones(ny + 1)
    D[[0, ny]] = 0.5
    return S, C, D


def _y_symbols(ny: int, L: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eigenvalues of the Q1 y matrices per transform index k = 0..ny.

    ``mu_k`` (mass), ``kappa_k`` (stiffness) and ``sigma_k`` (the mixed matrix F
    maps cosine vector k onto sigma_k times sine vector k).
    """
    h = L / ny
    th = np.pi * np.arange(ny + 1) / ny
    mu = h * (4.0 + 2.0 * np.cos(th)) / 6.0
    kappa = (2.0 - 2.0 * np.cos(th)) / h
    sigma = np.sin(th)
    sigma[[0, ny]] = 0.0
    return mu, kappa, sigma


# =========================================================================== reference assembly
@dataclass(frozen=True)
class ReferenceSystem:
    """The 2-D FEM system ``M q'' + C q' + K q = B u`` in nodal unknowns.

    Unknowns are ordered ``[w, alpha, beta]``; within a field the index is
    ``ix * n_y_field + iy`` (x-node major), where w and alpha use the interior
    y-nodes 1..ny-1 and beta all y-nodes 0..ny. ``u`` stacks the nodal values of
    U1, U2, U3 on the y-grid (3 (ny+1) entries). ``K_cons`` is the symmetric
    strain-energy stiffness; ``K`` includes the non-symmetric ``xi`` term.
    """

    M: sp.csr_matrix
    C: sp.csr_matrix
    K: sp.csr_matrix
    K_cons: sp.csr_matrix
    B: sp.csr_matrix
    nxn: int
    ny: int

    @property
    def sizes(self) -> tuple[int, int, int]:
        s = self.nxn * (self.ny - 1)
        return s, s, self.nxn * (self.ny + 1)


def assemble_reference(params: PlateParameters, grid: PlateGrid, damping: float = 0.0) -> ReferenceSystem:
    """Assemble the 2-D Galerkin matrices with ``scipy.sparse.kron`` (reference path).

    Used by the tests to check the fast block stepper; its cost is that of a
    general sparse solver (docs/model.md, section 6).
    """
    damping = check_nonnegative("damping", damping)
    xe = x_basis_matrices(grid)
    ym = y_matrices_q1(grid.ny, params.L)
    k = params.kGh
    kr = lambda A, B: sp.kron(sp.csr_matrix(A), sp.csr_matrix(B), format="csr")  # noqa: E731
    I_ = slice(1, grid.ny)
    Mys, Kys = ym.M[I_, I_], ym.K[I_, I_]
    Myc, Kyc = ym.M, ym.K
    Fy = ym.F[I_, :]  # rows: sine test derivative; columns: cosine trial value
    Mx, Kx, Hx = xe.M, xe.K, xe.H
    Ex = Hx.T
    ww = k * (kr(Kx, Mys) + kr(Mx, Kys))
    wa = -k * kr(Ex, Mys)
    wb = -k * kr(Mx, Fy)
    aa = k * kr(Mx, Mys) + kr(Kx, Mys) + kr(Mx, Kys)
    ab = kr(Hx, Fy)
    bb = k * kr(Mx, Myc) + kr(Mx, Kyc) + kr(Kx, Myc)
    Kc = sp.bmat([[ww, wa, wb], [wa.T, aa, ab], [wb.T, ab.T, bb]], format="csr")
    Kxi = sp.block_diag([-k * params.xi * kr(Hx, Mys), sp.csr_matrix(aa.shape), sp.csr_matrix(bb.shape)])
    M = sp.block_diag([params.a * kr(Mx, Mys), params.mu1 * kr(Mx, Mys), params.mu2 * kr(Mx, Myc)], format="csr")
    Cth = sp.block_diag([-k * params.theta * kr(Mx, Mys), sp.csr_matrix(aa.shape), sp.csr_matrix(bb.shape)])
    C = (Cth + damping * Kc).tocsr()
    ex1 = np.zeros((xe.nodes.size, 1))
    ex1[-1, 0] = 1.0
    Bw = kr(ex1, ym.M[I_, :])
    Bb = kr(ex1, ym.M)
    B = sp.block_diag([Bw, Bw, Bb], format="csr")
    return ReferenceSystem(M, C, (Kc + Kxi).tocsr(), Kc, B, xe.nodes.size, grid.ny)


def reference_block_transform(grid: PlateGrid) -> tuple[sp.csr_matrix, list[np.ndarray]]:
    """The orthogonal-in-y change of basis that block-diagonalises the reference system.

    Returns
    -------
    T : sparse matrix
        Columns are the transformed basis vectors: nodal = T @ transformed, with the
        transformed unknowns of each field ordered ``ix * n_k + k``. It is orthogonal
        for w and alpha and D-orthonormal for beta, so ``T.T @ A @ T`` is the
        Galerkin matrix in the new basis.
    blocks : list of ndarray
        For each index k = 0..ny, the positions of that block's unknowns in the
        transformed vector (w, alpha, beta for 0 < k < ny; beta only for k = 0, ny).
    """
    ny, nxn = grid.ny, grid.nx_nodes
    S, C, _ = y_transforms(ny)
    Ss = S[1:ny, 1:ny]
    Ix = sp.identity(nxn, format="csr")
    T = sp.block_diag([sp.kron(Ix, Ss), sp.kron(Ix, Ss), sp.kron(Ix, C)], format="csr")
    nw = nxn * (ny - 1)
    ix = np.arange(nxn)
    blocks = []
    for k in range(ny + 1):
        beta = 2 * nw + ix * (ny + 1) + k
        if 0 < k < ny:
            w = ix * (ny - 1) + (k - 1)
            blocks.append(np.concatenate([w, nw + w, beta]))
        else:
            blocks.append(beta)
    return T, blocks


def newmark_reference(
    system: ReferenceSystem,
    q0: np.ndarray,
    v0: np.ndarray,
    dt: float,
    n_steps: int,
    u: np.ndarray | None = None,
    record: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Newmark average acceleration (beta = 1/4, gamma = 1/2) with one sparse LU.

    Parameters
    ----------
    system : ReferenceSystem
    q0, v0 : ndarray
        Initial nodal displacements and velocities.
    dt : float
    n_steps : int
    u : ndarray, optional
        Constant nodal boundary loads (3 (ny+1)); zero by default.
    record : ndarray of int, optional
        Indices of q recorded after every step.

    Returns
    -------
    q, v : ndarray
        State after ``n_steps``.
    history : ndarray, (n_steps, len(record))
    """
    import scipy.sparse.linalg as spla  # only the reference path needs it

    M, C, K = system.M, system.C, system.K
    f = np.zeros(M.shape[0]) if u is None else system.B @ u
    q, v = np.array(q0, float), np.array(v0, float)
    a = spla.spsolve(M.tocsc(), f - C @ v - K @ q)
    lu = spla.splu((M * (4.0 / dt**2) + C * (2.0 / dt) + K).tocsc())
    record = np.zeros(0, int) if record is None else np.asarray(record)
    hist = np.zeros((n_steps, record.size))
    for i in range(n_steps):
        rhs = f + M @ (4.0 / dt**2 * q + 4.0 / dt * v + a) + C @ (2.0 / dt * q + v)
        qn = lu.solve(rhs)
        vn = 2.0 / dt * (qn - q) - v
        a = 4.0 / dt**2 * (qn - q) - 4.0 / dt * v - a
        q, v = qn, vn
        hist[i] = q[record]
    return q, v, hist


# =========================================================================== state and results
@dataclass(frozen=True)
class PlateState:
    """State of the plate: time and modal coordinates (see :class:`PlateModel`).

    ``z[b, m]`` is the coordinate of the m-th kept eigenmode of x-block b. Treat it
    as immutable: :meth:`PlateModel.step` returns a new state, whose ``z`` is read-only
    (the model keeps the plan of its edge traces for it, ``docs/speed.md`` section 7).
    """

    t: float
    z: np.ndarray

    def copy(self) -> "PlateState":
        return PlateState(self.t, self.z.copy())


def _edge_as_array(self) -> np.ndarray:
    """Stack in :attr:`NAMES` order, shape (9, Ns)."""
    return np.stack([getattr(self, n) for n in self.NAMES])


#: The nine measurements on the free edge x = 0 at the stations (arrays of Ns), one field
#: per name of :data:`fmu_common.contract.EDGE_MEASUREMENTS`. ``w_x = alpha``,
#: ``alpha_x = 0`` and ``beta_x = -alpha_y`` are the free-edge conditions; ``alpha_y`` is
#: the L2 projection of the derivative of the Q1 trace onto the Q1 space (fourth-order
#: accurate in the symbol, exact transform).
EdgeOutputs = make_dataclass("EdgeOutputs", [(n, np.ndarray) for n in EDGE_MEASUREMENTS], frozen=True,
                             namespace={"NAMES": EDGE_MEASUREMENTS, "as_array": _edge_as_array})
EdgeOutputs.__module__ = __name__


@dataclass(frozen=True)
class NodalFields:
    """Nodal values on the full grid, shape (Nx nodes, ny + 1) each."""

    x: np.ndarray
    y: np.ndarray
    w: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    w_t: np.ndarray
    alpha_t: np.ndarray
    beta_t: np.ndarray


@dataclass(frozen=True)
class ModalAmplitudes:
    """Fourier coefficients in y of the plate state on the x nodes.

    ``w[i, :]`` is ``w_n(x)`` for ``n = n_sine[i]`` (``w = sum w_n sin(n pi y/L)``),
    likewise ``alpha``; ``beta[i, :]`` is ``beta_n(x)`` for ``n = n_cos[i]``
    (``beta = sum beta_n cos(n pi y/L)``), and the ``_t`` arrays the rates.
    Column 0 is the free edge x = 0.
    """

    x: np.ndarray
    n_sine: np.ndarray
    n_cos: np.ndarray
    w: np.ndarray
    w_t: np.ndarray
    alpha: np.ndarray
    alpha_t: np.ndarray
    beta: np.ndarray
    beta_t: np.ndarray

    def free_edge(self) -> dict[str, np.ndarray]:
        """Amplitudes at x = 0: ``{"w": w_n(0) for n_sine, "alpha": ..., "beta": ...}``."""
        return {"w": self.w[:, 0].copy(), "alpha": self.alpha[:, 0].copy(), "beta": self.beta[:, 0].copy()}


# =========================================================================== the model
def _re_rows(C: np.ndarray) -> np.ndarray:
    """Real matrix ``Cr`` with ``Re(C @ z) == Cr @ z.view(float)`` (interleaved re/im).

    Real BLAS products on the interleaved view are several times faster than
    complex einsum for the small batched products of a step.
    """
    out = np.empty(C.shape[:-1] + (2 * C.shape[-1],))
    out[..., 0::2] = C.real
    out[..., 1::2] = -C.imag
    return out


def _edge_selection(stations: int) -> tuple[np.ndarray, np.ndarray]:
    """Gather indices and signs of :meth:`PlateModel._edges`, both (15, Ns).

    The traces (:meth:`PlateModel._edge_traces`) are, by column, q_w, q_a, q_b at
    x = 0 (0..2) and x = 1 (3..5), then the rates in the same order (6..11); the
    station map stacks the sine synthesis (rows 0..Ns-1), the cosine synthesis
    and the cosine synthesis of d/dy. The free edge's outputs are w, w_t,
    w_x = alpha, alpha, alpha_t, alpha_x = 0, beta, beta_t, beta_x = -alpha_y
    (free-edge conditions); the actuated edge's w, w_t, alpha, alpha_t, beta, beta_t.
    """
    SIN, COS, DY = range(3)
    # output row -> (station block, trace column, sign); sign 0 is a zero row
    free = [(SIN, 0, 1), (SIN, 6, 1), (SIN, 1, 1), (SIN, 1, 1), (SIN, 7, 1), (SIN, 1, 0),
            (COS, 2, 1), (COS, 8, 1), (DY, 1, -1)]
    act = [(SIN, 3, 1), (SIN, 9, 1), (SIN, 4, 1), (SIN, 10, 1), (COS, 5, 1), (COS, 11, 1)]
    j = np.arange(stations)
    gather = np.array([(blk * stations + j) * 12 + col for blk, col, _ in free + act])
    sign = np.array([[float(sg)] * stations for _, _, sg in free + act])
    return gather, sign


class PlateModel:
    """The discretized plate with an exact per-block modal trapezoidal stepper.

    Parameters
    ----------
    params : PlateParameters
        Dimensionless plate and flow parameters.
    grid : PlateGrid, optional
        Element counts and order; ``PlateGrid()`` by default.
    damping : float
        Kelvin-Voigt coefficient (seconds, >= 0): adds ``damping * K`` to the
        velocity matrix, so a mode of frequency omega decays at about
        ``damping omega^2 / 2``. Default 0 (the paper's undamped plate).
    dt_max : float
        Longest internal step (seconds); a step ``h`` is taken as
        ``ceil(h/dt_max)`` equal trapezoidal sub-steps, evaluated in closed form,
        and a step within rounding of ``m dt_max`` as ``m`` sub-steps of ``dt_max``
        (:func:`fmu_common.host_steps.substeps`, ``docs/hosts.md``).
    blowup_limit : float
        A step whose modal state norm is not finite or exceeds this is refused
        with :class:`PlateBlowUpError`.
    load_bandwidth : float
        The loads drive only the eigenmodes with frequency ``|Im lambda|`` up to this
        [rad/s]; the others evolve as on the open plate (:mod:`fmu_plate.load_band`,
        ``docs/model.md`` section 7). ``inf`` drives every mode.
    trigonometric_loads : bool
        Spread the station loads over y as the trigonometric sum the stations represent
        (True: a controlled mode n loads block n only) or piecewise linearly (False, the
        earlier interpolant); :mod:`fmu_plate.station_loads`.
    blocks : sequence of int, optional
        Transform indices k (0..ny) to build; all by default. The blocks are
        exactly decoupled, so a model restricted to the indices an initial state
        excites (k = 0..3 for the paper's state) gives the same trajectory as the
        full model as long as the inputs are zero; :meth:`step` and
        :meth:`state_from_fields` refuse data that reach a block left out.

    Notes
    -----
    The state is the vector of modal coordinates of the kept eigenmodes of every
    block (one of each complex-conjugate pair: trajectories are real). Set-up
    diagonalises ``len(blocks)`` dense generators of size ``2 (3 nx_nodes)``
    (109 blocks of 198 at the default grid), shared by later instances with the
    same parameters in the process. A step costs O(unknowns). Set-up and step
    times are measured by ``benchmarks/plant.py`` (``docs/speed.md``, section 3).
    """

    def __init__(
        self,
        params: PlateParameters,
        grid: PlateGrid | None = None,
        damping: float = 0.0,
        dt_max: float = 1e-3,
        blowup_limit: float = DEFAULT_BLOWUP_LIMIT,
        blocks: Sequence[int] | np.ndarray | None = None,
        load_bandwidth: float = LOAD_BANDWIDTH,
        trigonometric_loads: bool = TRIGONOMETRIC_LOADS,
    ) -> None:
        if not isinstance(params, PlateParameters):
            raise ParameterError(f"params must be PlateParameters, got {type(params).__name__}")
        self.params = params
        self.grid = PlateGrid() if grid is None else grid
        if not isinstance(self.grid, PlateGrid):
            raise ParameterError(f"grid must be PlateGrid, got {type(self.grid).__name__}")
        self.damping = check_nonnegative("damping", damping)
        self.dt_max = check_nonnegative("dt_max", dt_max)
        if self.dt_max == 0.0:
            raise ParameterError("dt_max = 0.0 must be > 0")
        self.blowup_limit = check_nonnegative("blowup_limit", blowup_limit)
        if self.blowup_limit == 0.0:
            raise ParameterError("blowup_limit = 0.0 must be > 0")
        ny = self.grid.ny
        if blocks is None:
            kidx = np.arange(ny + 1)
        else:
            kidx = np.unique([check_int("block index", int(k) if isinstance(k, np.integer) else k, 0, ny) for k in blocks])
            if kidx.size == 0:
                raise ParameterError("blocks must name at least one transform index")
        self.blocks = kidx
        self._all_blocks = kidx.size == ny + 1
        self.load_bandwidth = check_load_bandwidth(load_bandwidth)
        if not isinstance(trigonometric_loads, (bool, np.bool_)):
            raise ParameterError(f"trigonometric_loads = {trigonometric_loads!r} must be a Boolean")
        self.trigonometric_loads = bool(trigonometric_loads)
        g = self.grid
        self.xel = x_basis_matrices(g)   # its coefficients() / values() convert nodal values
        self.ymat = y_matrices_q1(g.ny, params.L)
        self.x_nodes = self.xel.nodes
        self.y_nodes = self.ymat.nodes
        self.station_nodes = np.arange(g.stations) * g.ny_per_station
        self.stations = self.y_nodes[self.station_nodes]
        key = (tuple(sorted(params.as_dict().items())), self.grid, self.damping, tuple(kidx.tolist()),
               self.load_bandwidth, self.trigonometric_loads)
        with _DECOMP_LOCK:
            shared = _DECOMP_CACHE.get(key)
            if shared is not None:
                _DECOMP_CACHE.move_to_end(key)
        if shared is None:
            before = set(vars(self))
            with single_threaded_blas():
                self._build()
            shared = {name: getattr(self, name) for name in set(vars(self)) - before}
            for value in shared.values():
                if isinstance(value, np.ndarray):
                    value.setflags(write=False)  # shared between instances
            with _DECOMP_LOCK:
                _DECOMP_CACHE[key] = shared
                while len(_DECOMP_CACHE) > _DECOMP_CACHE_SIZE:
                    _DECOMP_CACHE.popitem(last=False)
        else:
            vars(self).update(shared)
        self._step_cache: dict[tuple[int, float], tuple[np.ndarray, np.ndarray]] = {}
        self._field_cache: dict[bytes, np.ndarray] = {}
        self._trace_plans: OrderedDict[bytes, TracePlan] = OrderedDict()
        self._last_traced: tuple[np.ndarray, TracePlan] | None = None   # the state step returned, its plan

    # ------------------------------------------------------------------ set-up
    def block_matrices(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Dense matrices ``(M, C, K, K_cons, B)`` of x-block k (transform index in y).

        Unknowns ``[w, alpha, beta]`` on the x nodes for ``0 < k < ny``, ``[beta]``
        for k = 0 and k = ny. ``K`` includes the ``xi`` term, ``K_cons`` is the
        symmetric strain-energy part; ``B`` (n x 3) puts the transformed loads of
        U1, U2, U3 on the x = 1 node.
        """
        p, g = self.params, self.grid
        ny = g.ny
        k = check_int("block index k", k, 0, ny)
        mu, kap, sig = (s[k] for s in _y_symbols(ny, p.L))
        Mx, Kx, Hx = self.xel.M, self.xel.K, self.xel.H
        Ex = Hx.T
        n1 = Mx.shape[0]
        kk = p.kGh
        bb = kk * mu * Mx + kap * Mx + mu * Kx
        if k in (0, ny):
            B = np.zeros((n1, 3))
            B[-1, 2] = 1.0
            return p.mu2 * mu * Mx, self.damping * bb, bb.copy(), bb, B
        ww = kk * (mu * Kx + kap * Mx)
        wa = -kk * mu * Ex
        wb = -kk * sig * Mx
        aa = kk * mu * Mx + mu * Kx + kap * Mx
        ab = sig * Hx
        Kc = np.block([[ww, wa, wb], [wa.T, aa, ab], [wb.T, ab.T, bb]])
        Z = np.zeros_like(Mx)
        M = np.block([[p.a * mu * Mx, Z, Z], [Z, p.mu1 * mu * Mx, Z], [Z, Z, p.mu2 * mu * Mx]])
        C = self.damping * Kc
        C[:n1, :n1] -= kk * p.theta * mu * Mx  # piston anti-damping, a/eps-scaled
        K = Kc.copy()
        K[:n1, :n1] -= kk * p.xi * mu * Hx  # piston stiffness xi w_x, a/eps-scaled
        B = np.zeros((3 * n1, 3))
        B[n1 - 1, 0] = B[2 * n1 - 1, 1] = B[3 * n1 - 1, 2] = 1.0
        return M, C, K, Kc, B

    def _build(self) -> None:
        """Set up the shared decomposition: modes of every built block, y transforms, edge maps.

        Every attribute this method (and the steps it calls) sets is shared by
        later instances with the same key through ``_DECOMP_CACHE`` (see
        ``__init__``), so the steps store only those attributes and pass
        intermediate values on as return values. The steps: :meth:`_decompose_block` per block (eigen-
        decomposition of its generator), :meth:`_store_modes` (padded modal
        arrays and Gram matrices), :meth:`_build_transforms` (y transforms,
        station and load maps) and :meth:`_build_edge_maps`. The decoupling in y
        is ``docs/model.md``, section 6.
        """
        g, p = self.grid, self.params
        n1 = g.nx_nodes
        self._n1, self._N = n1, 3 * n1  # padded block layout: [w, alpha, beta] on the x nodes
        decomp = [self._decompose_block(int(k)) for k in self.blocks]
        self._conservative = [self._conservative_modes(int(k)) for k in self.blocks]
        mu, kap, sig = (s[self.blocks] for s in _y_symbols(g.ny, p.L))
        self._store_modes(decomp, mu, kap)
        self._build_transforms(mu, sig)
        self._build_edge_maps()

    def _decompose_block(self, k: int) -> tuple:
        """Eigendecomposition of the first-order generator of x-block ``k``.

        ``[q; v]' = A [q; v]`` with ``A = [[0, I], [-M^-1 K, -M^-1 C]]``
        (:meth:`block_matrices`). Of each complex-conjugate pair only the mode
        with ``Im lambda > 0`` is kept (trajectories are real), its eigenvector
        weighted by 2.

        Returns
        -------
        tuple
            ``(n, rows, lam, V, Vinv, gain, M, Kc, kx, family)``: block size, its rows
            in the padded ``[q; v]`` layout, kept eigenvalues, weighted
            eigenvectors, rows of ``V^-1``, modal gains of the loads, the mass
            and strain-energy matrices, the modes' x wavenumbers and the field
            (0, 1, 2: w, alpha, beta) with most of each mode's kinetic norm.

        Raises
        ------
        PlateError
            If the eigenvectors are too ill-conditioned for the modal stepper.
        """
        n1, N = self._n1, self._N
        M, C, K, Kc, B = self.block_matrices(k)
        n = M.shape[0]
        cf = sla.cho_factor(M)
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        A[n:, :n] = -sla.cho_solve(cf, K)
        A[n:, n:] = -sla.cho_solve(cf, C)
        lam, V = sla.eig(A, overwrite_a=False, check_finite=False)
        Vinv = sla.solve(V, np.eye(2 * n), check_finite=False)
        # A near-defective generator (ill-conditioned eigenvectors) would make
        # the modal stepper lose accuracy: refuse it rather than step garbage.
        cond = np.linalg.norm(V) * np.linalg.norm(Vinv) / (2 * n)
        if not np.isfinite(cond) or cond > MAX_EIGVEC_CONDITION:
            raise PlateError(
                f"block k = {k}: the generator is too close to defective for the modal stepper "
                f"(eigenvector condition {cond:.2e}); change damping or the grid"
            )
        keep = lam.imag >= 0.0  # conjugate partners are implied (real trajectories)
        wgt = np.where(lam.imag > 0.0, 2.0, 1.0)[keep]
        gain = Vinv[keep][:, n:] @ sla.cho_solve(cf, B)
        rows = np.arange(2 * N) if n == N else np.concatenate([np.arange(2 * n1, N), N + np.arange(2 * n1, N)])
        kx, family = self._mode_labels(V[:n, keep], n // n1)
        return n, rows, lam[keep], V[:, keep] * wgt, Vinv[keep], gain, M, Kc, kx, family

    def _conservative_modes(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(omega, kx, family)`` of x-block ``k`` without flow and damping (theta = xi = damping = 0).

        The strain-energy matrix ``Kc`` against the mass ``M`` (symmetric, so ``eigh``): the
        modes the speed rule judges against the no-flow continuum (:meth:`speed_resolved_modes`).
        """
        M, _, _, Kc, _ = self.block_matrices(k)
        n = M.shape[0]
        w2, Q = sla.eigh(Kc, M)
        return (np.sqrt(np.maximum(w2, 0.0)), *self._mode_labels(Q, n // self._n1))

    def _block_grams(self, n: int, rows: np.ndarray, M: np.ndarray, Kc: np.ndarray,
                     mu: float, kap: float) -> tuple[sp.csr_matrix, sp.csr_matrix]:
        """Gram matrices of one block in the padded ``[q; v]`` layout.

        ``Omega_a`` (H1 norms of the positions, L2 of the rates) and the
        conserved energy ``(q^T Kc q + v^T M v) / 2`` (``docs/model.md``, section 1.3).
        """
        n1, N = self._n1, self._N
        Mx, Kx = self.xel.M, self.xel.K
        h1 = mu * (Mx + Kx) + kap * Mx
        Go = np.zeros((2 * N, 2 * N))
        for f in range(3) if n == N else (2,):
            s = slice(f * n1, (f + 1) * n1)
            t = slice(N + f * n1, N + (f + 1) * n1)
            Go[s, s] = h1
            Go[t, t] = mu * Mx
        Gh = np.zeros((2 * N, 2 * N))
        q = rows[:n]
        Gh[np.ix_(q, q)] = 0.5 * Kc
        Gh[np.ix_(q + N, q + N)] = 0.5 * M
        return sp.csr_matrix(Go), sp.csr_matrix(Gh)

    def _store_modes(self, decomp: list, mu: np.ndarray, kap: np.ndarray) -> None:
        """Pad the blocks' modes to a common count and store the modal arrays and Gram matrices.

        Padding modes have ``lam = 0``, zero gain and a zero state.
        """
        N, nb = self._N, len(decomp)
        mmax = max(d[2].size for d in decomp)
        lam_all = np.zeros((nb, mmax), complex)  # padding: lam = 0, zero gain, zero state
        gain_all = np.zeros((nb, mmax, 3), complex)
        kx_all = np.zeros((nb, mmax))
        family_all = np.full((nb, mmax), 2)  # padding modes: any family, they are never kept
        V_all = np.zeros((nb, 2 * N, mmax), complex)
        Vinv_all = np.zeros((nb, mmax, 2 * N), complex)
        gram_o, gram_h = [], []
        for b, (n, rows, lam, V, Vinv, gain, M, Kc, kx, family) in enumerate(decomp):
            m = lam.size
            lam_all[b, :m] = lam
            kx_all[b, :m] = kx
            family_all[b, :m] = family
            gain_all[b, :m] = gain
            V_all[b][np.ix_(rows, np.arange(m))] = V
            Vinv_all[b][np.ix_(np.arange(m), rows)] = Vinv
            Go, Gh = self._block_grams(n, rows, M, Kc, mu[b], kap[b])
            gram_o.append(Go)
            gram_h.append(Gh)
        self._lam = lam_all
        self._kx = kx_all
        self._family = family_all
        self._driven = driven_modes(lam_all, self.load_bandwidth)  # the load band (load_band.py)
        self._gain = np.where(self._driven[..., None], gain_all, 0.0)
        self._Vinv = Vinv_all
        self._V_re = _re_rows(V_all)  # reconstruction q, v = Re(V z), as a real product
        self._gram_omega = sp.block_diag(gram_o, format="csr")
        self._gram_ham = sp.block_diag(gram_h, format="csr")
        self._n_modes = np.array([d[2].size for d in decomp])
        self._lam_max = float(max(d[2].real.max() for d in decomp))

    def _build_transforms(self, mu: np.ndarray, sig: np.ndarray) -> None:
        """y transforms restricted to the built blocks, the station maps and the load transforms.

        Inputs: station values -> nodal values (:func:`fmu_plate.station_loads.station_interpolation`)
        -> consistent loads -> transform (U1, U2 on the sine space, U3 on the cosine space).
        """
        g, ny, kidx = self.grid, self.grid.ny, self.blocks
        S, Cc, D = y_transforms(ny)
        self._S_full, self._C_full, self._D = S, Cc, D
        self._S, self._C = S[:, kidx], Cc[:, kidx]
        js = self.station_nodes
        self._S_st, self._C_st = self._S[js], self._C[js]
        # alpha_y on the edge: the L2 projection of d/dy of the sine-space trace onto
        # the cosine space is diagonal in k: d_k = (sigma_k / mu_k) alpha_k.
        self._dy = np.where(sig != 0.0, sig / mu, 0.0)
        I_sin, I_cos = station_interpolation(g.ny_per_station, g.stations, self.trigonometric_loads)
        My = self.ymat.M
        T_sin = S.T @ My @ I_sin
        T_cos = Cc.T @ My @ I_cos
        T_load = np.stack([T_sin[kidx], T_sin[kidx], T_cos[kidx]])   # U1, U2 sine; U3 cosine
        # rows of blocks beyond the loads' reach are rounding: those blocks get no load at all
        # (docs/speed.md section 7)
        reached = driven_blocks(T_load)
        self._reached = block_index(np.flatnonzero(reached))
        self._T_reached = np.ascontiguousarray(T_load[:, self._reached])
        # the modes the loads can change; the edge traces skip the others where they are zero
        self._reach = (self._gain != 0).any(axis=-1) & reached[:, None]

    def _build_edge_maps(self) -> None:
        """Reconstruction rows of the edge traces (part of the shared decomposition).

        The position rows q_w, q_a, q_b at x = 0 and x = 1 of ``V``, and the rate rows
        as ``lam`` times the position rows: the columns of ``V`` are eigenvectors of
        ``[q; v]' = A [q; v]`` with ``q' = v``, so their rate rows are ``lam`` times
        their position rows (to 4e-12 relative at the default grid), and
        ``Re(c (lam z)) = Re((lam c) z)`` folds ``lam`` into the rows once, here.
        Stored per block as a (12, 2 m) matrix, so that a step's traces are one
        matrix-vector product per block on ``z.view(float)``: numpy's stacked product
        of two rows ([z; lam z]) packs the matrix on every block and cost twice as
        much (``docs/speed.md`` section 3).
        """
        n1 = self._n1
        at_node = np.array([0, n1, 2 * n1, n1 - 1, 2 * n1 - 1, 3 * n1 - 1])
        Cq = self._V_re[:, at_node, :]                      # (blocks, 6, 2 m): Re(c z) = Cq z.view(float)
        c_lam = (Cq[..., 0::2] - 1j * Cq[..., 1::2]) * self._lam[:, None, :]   # the rows c lam, complex
        rates = np.empty_like(Cq)
        rates[..., 0::2] = c_lam.real
        rates[..., 1::2] = -c_lam.imag
        self._W_edge = np.ascontiguousarray(np.concatenate([Cq, rates], axis=1))   # (blocks, 12, 2 m)
        # alpha_y on the edge: the L2 projection of d/dy of the sine-space trace onto the
        # cosine space is diagonal in k (self._dy)
        self._edge_station_map = np.vstack([self._S_st, self._C_st, self._C_st * self._dy])
        self._edge_gather, self._edge_sign = _edge_selection(self.grid.stations)

    def _mode_labels(self, Q: np.ndarray, n_fields: int) -> tuple[np.ndarray, np.ndarray]:
        """x-wavenumber and kinetic family of each eigenmode (columns of the position part ``Q``).

        ``kx^2 = sum_f m_f q_f^H K_x q_f / sum_f m_f q_f^H M_x q_f`` over the fields
        f (w, alpha, beta, or beta alone) with the inertias ``m_f = a, mu1, mu2``:
        the Rayleigh quotient of d/dx weighted as the kinetic energy. A resolved
        mode with m half-waves in x has ``kx ~ m pi``; the grid represents up to
        about ``pi nx x_order`` (``docs/plate_initial_state.md``). The family is the
        field (0, 1, 2: w, alpha, beta) whose term ``m_f q_f^H M_x q_f`` is the largest,
        the field with most of the mode's kinetic norm (the speed rule's family,
        :mod:`fmu_plate.resolved_modes`).
        """
        p, n1 = self.params, self._n1
        Mx, Kx = self.xel.M, self.xel.K
        inertia = (p.a, p.mu1, p.mu2)[3 - n_fields :]
        num = np.zeros(Q.shape[1])
        kinetic = np.zeros((len(inertia), Q.shape[1]))
        for f, m_f in enumerate(inertia):
            q = Q[f * n1 : (f + 1) * n1]
            num += m_f * np.einsum("im,ij,jm->m", q.conj(), Kx, q).real
            kinetic[f] = m_f * np.einsum("im,ij,jm->m", q.conj(), Mx, q).real
        return np.sqrt(np.maximum(num, 0.0) / kinetic.sum(axis=0)), np.argmax(kinetic, axis=0) + (3 - n_fields)

    # ------------------------------------------------------------------ properties
    @property
    def spectral_abscissa(self) -> float:
        """Largest real part of the eigenvalues of the built blocks (1/s)."""
        return self._lam_max

    @property
    def eigenvalues(self) -> list[np.ndarray]:
        """Eigenvalues of each built block's generator, one of each conjugate pair (1/s)."""
        return [self._lam[b, :m].copy() for b, m in enumerate(self._n_modes)]

    @property
    def mode_wavenumbers(self) -> list[np.ndarray]:
        """x-wavenumber of each block's eigenmodes, aligned with :attr:`eigenvalues`.

        The kinetic-energy weighted Rayleigh quotient of d/dx (see
        ``docs/plate_initial_state.md``); about ``m pi`` for a resolved mode with m
        half-waves in x.
        """
        return [self._kx[b, :m].copy() for b, m in enumerate(self._n_modes)]

    @property
    def x_resolution(self) -> float:
        """The largest x-wavenumber the x unknowns can carry: ``pi nx x_order`` (Lagrange),
        ``pi (nx + x_order - 1)`` (spline, one less than its coefficients per field)."""
        return self.xel.resolution

    def resolved_modes(self, cutoff: float) -> np.ndarray:
        """Mask ``(n_blocks, n_modes)`` of the modes with ``kx <= cutoff * x_resolution``."""
        cutoff = InitialStateSpec(filter_cutoff=cutoff).filter_cutoff
        return self._kx <= cutoff * self.x_resolution

    @property
    def mode_families(self) -> list[np.ndarray]:
        """Per block, the field (0, 1, 2: w, alpha, beta) with most of each mode's kinetic norm."""
        return [self._family[b, :m].copy() for b, m in enumerate(self._n_modes)]

    def speed_resolved_modes(self, tolerance: float = SPEED_TOLERANCE) -> np.ndarray:
        """Mask ``(n_blocks, n_modes)`` of the modes the grid carries at the continuum's speed.

        The first unresolved rank of each block and family is judged on the block's modes
        without flow and damping (:meth:`_conservative_modes`, with the block's Q1 y symbols,
        :func:`fmu_plate.resolved_modes.first_unresolved_ranks`) and applied to this plate's
        modes by rank (:func:`fmu_plate.resolved_modes.speed_resolved`): flow and damping do
        not change which ranks are kept (``docs/plate_initial_state.md`` section 9.1). ``inf``
        keeps every mode.
        """
        tolerance = check_speed_tolerance(tolerance)
        mask = np.arange(self._lam.shape[1]) < np.asarray(self._n_modes)[:, None]   # the real modes
        if math.isinf(tolerance):
            return mask
        mu, kap, sig = (s[self.blocks] for s in _y_symbols(self.grid.ny, self.params.L))
        for b, m in enumerate(self._n_modes):
            omega, kx, family = self._conservative[b]
            first = first_unresolved_ranks(omega, kx, family, self.params, kap[b] / mu[b], sig[b] / mu[b], tolerance)
            mask[b, :m] = speed_resolved(self._kx[b, :m], self._family[b, :m], first)
        return mask

    @property
    def driven_modes(self) -> np.ndarray:
        """Mask ``(n_blocks, n_modes)`` of the modes the loads drive (the load band)."""
        return self._driven.copy()

    def filter_state(self, state: PlateState, cutoff: float, speed_tolerance: float = SPEED_TOLERANCE) -> PlateState:
        """The state on the modes the grid resolves and the loads reach; the others are zeroed.

        Kept: ``kx <= cutoff`` times the x-resolution (:meth:`resolved_modes`), a group velocity
        within ``speed_tolerance`` of the continuum's (:meth:`speed_resolved_modes`; ``inf``
        drops this test) and a frequency within the load band. So a closed loop can remove all
        of it, and what is dropped would stay at the open plate's rate
        (``docs/plate_initial_state.md`` sections 5 and 9, ``docs/model.md`` section 7). The
        modes are exactly decoupled, so the coordinates that are kept evolve as before.
        """
        if state.z.shape != self._lam.shape:
            raise PlateInputError(f"state has shape {state.z.shape}, expected {self._lam.shape}")
        keep = self.resolved_modes(cutoff) & self.speed_resolved_modes(speed_tolerance) & self._driven
        return PlateState(state.t, np.where(keep, state.z, 0.0))

    # ------------------------------------------------------------------ states
    def rest_state(self, t0: float = 0.0) -> PlateState:
        """Zero displacement and velocity."""
        return PlateState(float(t0), np.zeros_like(self._lam))

    @blas_single
    def state_from_fields(
        self,
        w: np.ndarray,
        alpha: np.ndarray,
        beta: np.ndarray,
        w_t: np.ndarray | None = None,
        alpha_t: np.ndarray | None = None,
        beta_t: np.ndarray | None = None,
        t0: float = 0.0,
    ) -> PlateState:
        """State from nodal fields of shape (Nx nodes, ny + 1).

        w and alpha on y = 0 and y = L are ignored (Dirichlet conditions). With the spline
        basis the fields are values at the Greville nodes (:attr:`x_nodes`), turned into the
        coefficients of the spline that interpolates them there.
        """
        n1, ny = self._n1, self.grid.ny
        shape = (n1, ny + 1)
        arrs = []
        for name, f in (("w", w), ("alpha", alpha), ("beta", beta), ("w_t", w_t), ("alpha_t", alpha_t), ("beta_t", beta_t)):
            f = np.zeros(shape) if f is None else np.asarray(f, dtype=float)
            if f.shape != shape:
                raise PlateInputError(f"{name} has shape {f.shape}, expected {shape}")
            if not np.isfinite(f).all():
                raise PlateInputError(f"{name} contains NaN or Inf")
            arrs.append(f)
        w, alpha, beta, w_t, alpha_t, beta_t = (self.xel.coefficients(f) for f in arrs)
        S, C, D = self._S_full, self._C_full, self._D
        # transformed coefficients per block: sine fields S^T f, cosine field C^T D f
        parts = [(w @ S).T, (alpha @ S).T, ((beta * D) @ C).T, (w_t @ S).T, (alpha_t @ S).T, ((beta_t * D) @ C).T]
        X = np.concatenate(parts, axis=1)  # (ny+1, 2N), padded layout
        if not self._all_blocks:
            rest = np.setdiff1d(np.arange(ny + 1), self.blocks)
            left = np.abs(X[rest]).max(initial=0.0)
            if left > 1e-12 * max(np.abs(X).max(), 1e-300):
                raise PlateInputError(
                    f"the fields reach transform indices that this model does not build (|coefficient| {left:.3g})"
                )
            X = X[self.blocks]
        z = np.matmul(self._Vinv, X[..., None].astype(complex))[..., 0]
        return PlateState(float(t0), np.ascontiguousarray(z))

    def paper_initial_fields(self, ic_scale: float = 1.0, values: ModalInitialValues | None = None) -> dict[str, np.ndarray]:
        """Nodal fields of the paper's initial state (see :meth:`initial_state`)."""
        return paper_initial_fields(self.params, self.x_nodes, self.y_nodes, ic_scale, values)

    def smooth_initial_fields(self, ic_scale: float = 1.0) -> dict[str, np.ndarray]:
        """Nodal fields of the smooth, compatible initial state (:func:`fmu_plate.initial.smooth_initial_fields`)."""
        return smooth_initial_fields(self.x_nodes, self.y_nodes, self.params.L, ic_scale)

    def initial_state(
        self,
        ic_scale: float = InitialStateSpec.scale,
        values: ModalInitialValues | None = None,
        t0: float = 0.0,
        *,
        smooth: bool = InitialStateSpec.smooth,
        ic_filter: float | None = InitialStateSpec.filter_cutoff,
        filter_speed_tolerance: float = InitialStateSpec.filter_speed_tolerance,
    ) -> PlateState:
        """The paper's modal initial state (w, alpha: n = 1..3; beta: n = 0..3), scaled.

        Each mode's 1-D profiles come from
        :func:`fmu_plate.initial.paper_modal_initial_state`; the 2-D fields
        ``sum_n w_n(x) sin(n pi y/L)`` etc. are interpolated at the nodes. A
        sampled sine or cosine is exactly one transform vector, so the state
        lives in blocks k = 0..3 only (k = 1 for the smooth state).

        Parameters
        ----------
        ic_scale : float
            Multiplies the state (finite).
        values : ModalInitialValues, optional
            The paper state's per-mode values.
        t0 : float
            Start time.
        smooth : bool
            Start from the smooth, compatible state
            (:func:`fmu_plate.initial.smooth_initial_fields`) instead.
        ic_filter : float, optional
            Remove the eigenmodes above ``ic_filter`` times :attr:`x_resolution`
            (:meth:`filter_state`). The default,
            :data:`fmu_plate.initial.IC_FILTER_CUTOFF`, keeps what the grid resolves;
            None keeps the sampled state, so the paper's raw state is reproduced.
            See ``docs/plate_initial_state.md``, section 5.
        filter_speed_tolerance : float
            With ``ic_filter``, also remove the modes whose group velocity is off the
            continuum's by more than this fraction of the wave speed
            (:meth:`speed_resolved_modes`); ``inf`` keeps every speed.
        """
        spec = InitialStateSpec(scale=ic_scale, smooth=smooth, filter_cutoff=ic_filter, values=values,
                                filter_speed_tolerance=filter_speed_tolerance)
        return self.initial_state_from_spec(spec, t0)

    def initial_state_from_spec(self, spec: InitialStateSpec, t0: float = 0.0) -> PlateState:
        """The initial state that ``spec`` describes (see :meth:`initial_state`)."""
        if not isinstance(spec, InitialStateSpec):
            raise ParameterError(f"spec must be InitialStateSpec, got {type(spec).__name__}")
        if spec.smooth:
            fields = self.smooth_initial_fields(spec.scale)
        else:
            fields = self.paper_initial_fields(spec.scale, spec.values)
        state = self.state_from_fields(**fields, t0=t0)
        if spec.filter_cutoff is not None:
            state = self.filter_state(state, spec.filter_cutoff, spec.filter_speed_tolerance)
        return state

    # ------------------------------------------------------------------ stepping
    def _step_factors(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Cayley factors and interleaved real input gains for a step dt (cached).

        The split comes from :func:`fmu_common.host_steps.substeps`: a step within
        rounding of ``m dt_max`` gets the factors of ``m`` sub-steps of exactly
        ``dt_max``, whatever the host's time arithmetic (``docs/hosts.md``, section 3).
        The cache is keyed on the split, so such steps share one entry; any other
        step within rounding of a cached sub-step (``same_step``) reuses that entry,
        so a jittered host step that is no multiple of ``dt_max`` costs no new
        factors either (it then differs from the exact step by the jitter, 1e-12).
        The input gains are those of the blocks the loads reach (``self._reached``).
        """
        m, h = substeps(dt, self.dt_max)
        cached = self._step_cache.get((m, h))
        if cached is None:
            cached = next((f for (mk, hk), f in self._step_cache.items() if mk == m and same_step(h, hk)), None)
        if cached is not None:
            return cached
        den = 1.0 - 0.5 * h * self._lam
        if np.abs(den).min() < 1e-12:
            raise PlateInputError(f"step {dt!r} hits a pole of the trapezoidal rule (h lam = 2)")
        R = (1.0 + 0.5 * h * self._lam) / den
        G = (h / den)[..., None] * self._gain
        if m > 1:  # m equal sub-steps with constant input, in closed form
            Rm = R**m
            one_minus = 1.0 - R
            small = np.abs(one_minus) <= 1e-14
            geo = np.where(small, m, (1.0 - Rm) / np.where(small, 1.0, one_minus))
            R, G = Rm, geo[..., None] * G
        G = G[self._reached]   # the other blocks' loads are zero (_build_transforms)
        G_re = np.empty((G.shape[0], 2 * G.shape[1], 3))
        G_re[:, 0::2] = G.real
        G_re[:, 1::2] = G.imag
        if len(self._step_cache) >= 8:
            self._step_cache.clear()
        self._step_cache[(m, h)] = (R, G_re)
        return R, G_re

    @blas_single
    def loads(self, U1: np.ndarray | None, U2: np.ndarray | None, U3: np.ndarray | None) -> np.ndarray | None:
        """Transformed boundary loads ``(n_blocks, 3)`` from station values (arrays of Ns).

        Returns None when all three are None. Raises :class:`PlateInputError` for
        a wrong shape or a NaN/Inf entry (naming the first bad entry, 1-based).
        """
        u = self._loads(U1, U2, U3)
        if u is None:
            return None
        out = np.zeros((len(self.blocks), 3))
        out[self._reached] = u
        return out

    def _loads(self, U1, U2, U3) -> np.ndarray | None:
        """:meth:`loads` of the blocks the loads reach (``self._reached``) only."""
        if U1 is None and U2 is None and U3 is None:
            return None
        ns = self.grid.stations
        U = np.zeros((3, ns))
        for i, (name, Ui) in enumerate((("U1", U1), ("U2", U2), ("U3", U3))):
            if Ui is not None:
                Ui = np.asarray(Ui, dtype=float)
                if Ui.shape != (ns,):
                    raise PlateInputError(f"{name} has shape {Ui.shape}, expected ({ns},)")
                U[i] = Ui
        if not np.isfinite(U).all():
            i, bad = np.argwhere(~np.isfinite(U))[0]
            raise PlateInputError(f"input U{i + 1}[{bad + 1}] = {float(U[i, bad])!r} is not finite; step refused")
        if not self._all_blocks and U.any():
            raise PlateInputError("non-zero inputs reach transform indices that this reduced model does not build")
        # one stacked product: U1, U2 on the sine space, U3 on the cosine space
        return np.matmul(self._T_reached, U[:, :, None])[..., 0].T

    @blas_single
    def step(
        self,
        state: PlateState,
        dt: float,
        U1: np.ndarray | None = None,
        U2: np.ndarray | None = None,
        U3: np.ndarray | None = None,
    ) -> PlateState:
        """Advance by ``dt`` with the inputs held constant; return the new state.

        Parameters
        ----------
        state : PlateState
        dt : float
            Step (seconds, > 0); split into sub-steps of at most ``dt_max``.
        U1, U2, U3 : array of Ns, optional
            Boundary loads at (1, y_j), spread over y as :attr:`trigonometric_loads`
            says (:mod:`fmu_plate.station_loads`): shear force U1 and moments U2, U3
            (dimensionless); zero when omitted.

        Raises
        ------
        PlateInputError
            Non-finite or mis-shaped input, or a bad dt; nothing was computed.
        PlateBlowUpError
            The new state is not finite or its norm exceeds ``blowup_limit``.
        """
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0.0):
            raise PlateInputError(f"step size dt = {dt!r} must be finite and > 0")
        u = self._loads(U1, U2, U3)
        if state.z.shape != self._lam.shape:
            raise PlateInputError(f"state has shape {state.z.shape}, expected {self._lam.shape}")
        R, G = self._step_factors(dt)
        plan = self._trace_plan(state.z)
        z = R * state.z
        if u is not None:
            reached = self._reached   # G and u are those blocks' (_step_factors, _loads)
            z.view(float)[reached] += np.matmul(G, u[..., None])[..., 0]
        norm2 = np.vdot(z, z).real
        if not norm2 <= self.blowup_limit**2:  # False for NaN as well
            shown = f"{math.sqrt(norm2):.3g}" if math.isfinite(norm2) else "not finite"
            raise PlateBlowUpError(
                f"plate state blew up in the step from t = {state.t:.9g} to {state.t + dt:.9g}: modal state "
                f"norm {shown} (limit {self.blowup_limit:.3g}); the step was refused"
            )
        z.setflags(write=False)  # the plan below holds for it as long as it is not changed
        self._last_traced = (z, plan)  # a step keeps the support (docs/speed.md section 7)
        return PlateState(state.t + dt, z)

    def advance(self, state: PlateState, dt: float, n_steps: int, *loads: np.ndarray | None) -> PlateState:
        """``n_steps`` calls of :meth:`step` with the constant inputs ``loads = (U1, U2, U3)``."""
        for _ in range(check_int("n_steps", n_steps, 0)):
            state = self.step(state, dt, *loads)
        return state

    # ------------------------------------------------------------------ outputs
    def _physical(self, state: PlateState) -> np.ndarray:
        """Transformed nodal coefficients ``(n_blocks, 2N)``: [q_w, q_a, q_b, v_w, v_a, v_b]."""
        zr = np.ascontiguousarray(state.z).view(float)
        return np.matmul(self._V_re, zr[..., None])[..., 0]

    def _edge_traces(self, state: PlateState) -> np.ndarray:
        """Transformed edge values ``(n_blocks, 12)``: q_w, q_a, q_b at x = 0 and at
        x = 1, then the rates v_w, v_a, v_b in the same order (``_build_edge_maps``)."""
        if state.z.shape != self._lam.shape:
            raise PlateInputError(f"state has shape {state.z.shape}, expected {self._lam.shape}")
        z = np.ascontiguousarray(state.z)
        return self._trace_plan(z).apply(z.view(float))

    def _trace_plan(self, z: np.ndarray) -> TracePlan:
        """The plan of the edge traces for the support of ``z`` (:mod:`fmu_plate.edge_traces`).

        The state the last step returned (read-only) has its plan at hand; any other
        state's support is computed and its plan looked up by support, so that the traces
        of a state do not depend on how it was reached.
        """
        last = self._last_traced
        if last is not None and z is last[0]:
            return last[1]
        key = (self._reach | (z != 0)).tobytes()
        plan = self._trace_plans.get(key)
        if plan is None:
            plan = plan_traces(self._W_edge, self._reach, z)
            if len(self._trace_plans) >= 8:
                self._trace_plans.popitem(last=False)
            self._trace_plans[key] = plan
        return plan

    @blas_single
    def edge_measurements(self, state: PlateState) -> np.ndarray:
        """Both edges' measurements (15, Ns), in the controller's input order:
        :data:`fmu_common.contract.EDGE_MEASUREMENTS` at (0, y_j), then
        :data:`~fmu_common.contract.ACTUATED_EDGE_MEASUREMENTS` at (1, y_j).

        One product takes every trace to the stations in the sine space, the
        cosine space and (for alpha_y at x = 0) the cosine space after d/dy; a
        fixed gather with signs puts them in output order (:func:`_edge_selection`).
        """
        at_stations = self._edge_station_map @ self._edge_traces(state)    # (3 Ns, 12)
        return np.take(at_stations, self._edge_gather) * self._edge_sign

    def edge_output_arrays(self, state: PlateState) -> tuple[np.ndarray, np.ndarray]:
        """Free-edge and actuated-edge measurements: :meth:`edge_measurements` split.

        Returns
        -------
        free : ndarray, (9, Ns)
            At (0, y_j), in :data:`fmu_common.contract.EDGE_MEASUREMENTS` order.
        actuated : ndarray, (6, Ns)
            At (1, y_j), in :data:`fmu_common.contract.ACTUATED_EDGE_MEASUREMENTS` order.
        """
        out = self.edge_measurements(state)
        return out[:9], out[9:]

    def edge_output_array(self, state: PlateState) -> np.ndarray:
        """The free-edge measurements as an array (9, Ns) in :attr:`EdgeOutputs.NAMES` order."""
        return self.edge_measurements(state)[:9]

    def actuated_edge_output_array(self, state: PlateState) -> np.ndarray:
        """The actuated-edge measurements as an array (6, Ns).

        w, w_t, alpha, alpha_t (sine space in y), beta, beta_t (cosine space) at
        (1, y_j), in :data:`fmu_common.contract.ACTUATED_EDGE_MEASUREMENTS` order
        (the FMU's ``act_<name>[j]``).
        """
        return self.edge_measurements(state)[9:]

    def edge_outputs(self, state: PlateState) -> EdgeOutputs:
        """The free-edge measurements at the stations."""
        return EdgeOutputs(*self.edge_output_array(state))

    @blas_single
    def field_outputs(self, state: PlateState, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """w, alpha, beta at the points ``x`` (in [0, 1]) and the stations, each (len(x), Ns)."""
        x = np.atleast_1d(np.asarray(x, dtype=float))
        key = x.tobytes()
        Cf = self._field_cache.get(key)
        if Cf is None:
            P = self.xel.interpolation(x)
            n1 = self._n1
            Cf = np.concatenate([np.matmul(P, self._V_re[:, f * n1 : (f + 1) * n1, :]) for f in range(3)], axis=1)
            self._field_cache = {key: Cf}
        zr = np.ascontiguousarray(state.z).view(float)
        vals = np.matmul(Cf, zr[..., None])[..., 0].T  # (3 len(x), n_blocks)
        nxf = x.size
        St, Ct = self._S_st.T, self._C_st.T
        return vals[:nxf] @ St, vals[nxf : 2 * nxf] @ St, vals[2 * nxf :] @ Ct

    @blas_single
    def energy(self, state: PlateState) -> float:
        """``Omega_a`` of Corollary 1 for the FE fields.

        ``|w|_H1^2 + |alpha|_H1^2 + |beta|_H1^2 + |w_t|^2 + |alpha_t|^2 + |beta_t|^2``
        over the plate (H1 = L2 norm plus gradient), integrated exactly. It is not
        the mechanical energy and is not conserved even at theta = xi = 0; see
        :meth:`physical_energy`.
        """
        X = self._physical(state).ravel()
        return float(X @ (self._gram_omega @ X))

    @blas_single
    def physical_energy(self, state: PlateState) -> float:
        """Kinetic plus strain energy ``1/2 v^T M v + 1/2 q^T K_cons q`` (w equation a/eps-scaled).

        ``1/2 int a w_t^2 + mu1 alpha_t^2 + mu2 beta_t^2 + (a/eps)[(w_x-alpha)^2 +
        (w_y-beta)^2] + alpha_x^2 + beta_y^2 + (alpha_y+beta_x)^2``; conserved to
        rounding at theta = xi = damping = 0 and U = 0.
        """
        X = self._physical(state).ravel()
        return float(X @ (self._gram_ham @ X))

    @blas_single
    def energies(self, state: PlateState) -> tuple[float, float]:
        """``(energy(state), physical_energy(state))`` from one reconstruction."""
        X = self._physical(state).ravel()
        return float(X @ (self._gram_omega @ X)), float(X @ (self._gram_ham @ X))

    @blas_single
    def nodal_fields(self, state: PlateState) -> NodalFields:
        """All nodal values, shape (Nx nodes, ny + 1) per field (spline basis: the values at the
        Greville nodes, not the coefficients)."""
        X = self._physical(state)
        n1, N = self._n1, self._N
        S, C = self._S, self._C
        f = lambda off, T: self.xel.values((T @ X[:, off : off + n1]).T)  # noqa: E731
        return NodalFields(
            self.x_nodes, self.y_nodes,
            f(0, S), f(n1, S), f(2 * n1, C), f(N, S), f(N + n1, S), f(N + 2 * n1, C),
        )

    def project_modes(
        self,
        state: PlateState,
        n_max: int = 3,
        quadrature: Literal["trapezoid", "exact"] = "trapezoid",
    ) -> ModalAmplitudes:
        """Project the state on Fourier modes in y, on the x nodes.

        ``w_n(x) = (2/L) int_0^L w(x, y) sin(n pi y/L) dy`` for n = 1..n_max (also
        alpha and the rates), ``beta_n(x) = (2/L) int beta cos(n pi y/L) dy`` for
        n = 1..n_max and ``(1/L) int beta dy`` for n = 0.

        Parameters
        ----------
        state : PlateState
        n_max : int
            Highest mode, below ny.
        quadrature : {"trapezoid", "exact"}
            ``"trapezoid"`` applies the trapezoid rule to the nodal values (the
            discrete sine/cosine transform): it returns a sampled mode exactly,
            the natural choice to compare with a modal model. ``"exact"``
            integrates the piecewise-linear FE function exactly; the two differ
            by O(h^2) (factor ``sinc^2(n pi h/(2L))`` for a sampled mode).
        """
        n_max = check_int("n_max", n_max, 0, self.grid.ny - 1)
        Ws, Wc = self._projection_weights(n_max, quadrature)
        nf = self.nodal_fields(state)
        return ModalAmplitudes(
            nf.x, np.arange(1, n_max + 1), np.arange(0, n_max + 1),
            Ws @ nf.w.T, Ws @ nf.w_t.T, Ws @ nf.alpha.T, Ws @ nf.alpha_t.T, Wc @ nf.beta.T, Wc @ nf.beta_t.T,
        )

    def free_edge_amplitudes(self, state: PlateState, n_max: int = 3) -> np.ndarray:
        """``[w_1..w_n, alpha_1..alpha_n, beta_0..beta_n]`` at x = 0 (trapezoid projection)."""
        a = self.project_modes(state, n_max).free_edge()
        return np.concatenate([a["w"], a["alpha"], a["beta"]])

    def _projection_weights(self, n_max: int, quadrature: str) -> tuple[np.ndarray, np.ndarray]:
        L, y, ny = self.params.L, self.y_nodes, self.grid.ny
        h = L / ny
        ns, nc = np.arange(1, n_max + 1), np.arange(0, n_max + 1)
        fac_c = np.where(nc == 0, 1.0 / L, 2.0 / L)
        if quadrature == "trapezoid":
            wq = np.full(ny + 1, h)
            wq[[0, -1]] = h / 2
            Ws = 2.0 / L * np.sin(np.outer(ns, y) * np.pi / L) * wq
            Wc = fac_c[:, None] * np.cos(np.outer(nc, y) * np.pi / L) * wq
            return Ws, Wc
        if quadrature != "exact":
            raise ParameterError(f"quadrature = {quadrature!r} must be 'trapezoid' or 'exact'")
        gs, gw = np.polynomial.legendre.leggauss(8)
        Ws = np.zeros((ns.size, ny + 1))
        Wc = np.zeros((nc.size, ny + 1))
        for e in range(ny):
            yq = y[e] + (gs + 1) * h / 2
            wq = gw * h / 2
            phi = np.stack([(y[e + 1] - yq) / h, (yq - y[e]) / h])  # hats of nodes e, e+1
            Ws[:, e : e + 2] += (np.sin(np.outer(ns, yq) * np.pi / L) * wq) @ phi.T
            Wc[:, e : e + 2] += (np.cos(np.outer(nc, yq) * np.pi / L) * wq) @ phi.T
        return 2.0 / L * Ws, fac_c[:, None] * Wc
