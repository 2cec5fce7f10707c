"""Boundary observer of one Fourier mode, as an exactly discretized LTI system.

The observer (``docs/observer.md``; the paper's ``eq_hat`` corrected) sees the
free-edge data ``Z(t, 0)``, ``X(t)`` and the physical inputs ``U = (U1, U2, U3)``
applied at x = 1::

    Zh_t =  Sigma Zh_x + Gzz Zh + Gzy Yh + F13 X + int_0^x F14 Zh + F15 Yh dy + P-(x) (Z(0) - Zh(0))
    Yh_t = -Sigma Yh_x + Gyz Zh + Gyy Yh + F23 X + int_0^x F24 Zh + F25 Yh dy + P+(x) (Z(0) - Zh(0))
    Xh'  = A X + Sigma Z(0) + L_x (X - Xh)
    Yh(0) = C Z(0) + D X,   Zh(1) = riemann_input(U, Yh(1), alpha_h(1)),
    alpha_h(1) = x2 + int_0^1 (rh + sh)/2 dx     (x2 measured)

(``X`` in ``F13 X``, ``F23 X`` and ``Yh(0)`` is the measured one.) The
collocated variant (``x1_condition="collocated"``, ``docs/collocated.md``)
also measures the actuated edge and uses ``Zh(1) = riemann_input(U, Y(1),
alpha(1))`` with the measured outgoing wave ``Y(1)`` and ``alpha(1)``, so its
measurement vector is ``y = [Z(0), X, Y(1), alpha(1)]`` (10 values) instead of
``y = [Z(0), X]`` (6). On the grid
``x_j = j/nx`` the transport terms use the upwind-biased differences of
:func:`fmu_controller.grid_ops.upwind_derivative` and the integrals the cell
rule of :func:`~fmu_controller.grid_ops.cumulative_weights`, the same
building blocks as the modal plant simulator, so that an observer on the
plant's grid sees the plant's own discretization. The state layout is the
plant's: ``Zh`` at nodes ``0..nx-1``, ``Yh`` at ``1..nx`` (the boundary nodes
follow from the boundary conditions), then ``Xh``.

Time stepping is exact for the held signals: the inputs U are held (zero-order
hold, as the plant sees them); the measurements are interpolated linearly
between samples (``hold="foh"``, default) or held (``hold="zoh"``). The
propagator comes from one ``scipy.linalg.expm`` at construction, so a step is
one matrix-vector product.
"""
from __future__ import annotations

import math
from typing import Literal

import numpy as np
import scipy.linalg as sla

from fmu_common.parameters import ParameterError, PlateParameters, check_mode

from .grid_ops import cumulative_weights, local_block, upwind_derivative, volterra_block
from .observer_kernels import ObserverDesign, ObserverKernels, observer_kernels, x1_condition
from .cache import cache_key, cached_arrays
from .riemann import ModalFields, RiemannModel

__all__ = ["ModalObserver", "MeasurementError", "kernel_grid"]

Hold = Literal["foh", "zoh"]


class MeasurementError(ValueError):
    """A measurement or input the observer refuses (NaN, Inf, wrong shape)."""


def _finite3(name: str, v, size: int = 3) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (size,):
        raise MeasurementError(f"{name} = {v!r} must have {size} entries")
    if not np.all(np.isfinite(a)):
        raise MeasurementError(f"{name} = {a!r} contains NaN or Inf; the observer refuses it "
                               "(a non-finite measurement would make every estimate and control NaN)")
    return a


def kernel_grid(nx: int) -> int:
    """Cells of the grid on which the observer kernels ``M(., 0)``, ``N(., 0)`` are solved for an
    observer of ``nx`` cells: the observer's own grid, at least 50 cells (the kernels are second
    order, about 1e-4 at 50 cells, ``docs/observer.md``; a finer kernel grid costs a slower cold
    start and changes the observer's estimates by that error only)."""
    return max(int(nx), 50)


class ModalObserver:
    """Observer of mode ``n`` on a uniform grid, with an exact discrete-time step.

    Parameters
    ----------
    params : PlateParameters
        Design parameters (the observer's model of the plate).
    n : int
        Mode index (>= 0).
    design : ObserverDesign, optional
        Gains ``L1..L3`` and the variant (default: corrected, ``l = (5, 5, 5)``).
    nx : int
        Cells of the observer grid (``dx = 1/nx``; 50 gives the benchmark's 0.02).
    order : {5, 3, 1}
        Order of the upwind-biased differences (as in the modal simulator).
    dt : float, optional
        Sample time; if given, the exact propagator is built now (else call
        :meth:`discretize`).
    hold : {"foh", "zoh"}
        How the measurements are interpolated between samples.
    kernels : ObserverKernels, optional
        Precomputed ``M(., 0)``, ``N(., 0)``; by default :func:`observer_kernels`
        (disk cache) on a grid of ``kernel_nx`` cells.
    kernel_nx : int, optional
        Kernel grid (default :func:`kernel_grid` of ``nx``).
    cache_dir : path, optional
        Kernel cache directory (see :func:`observer_kernels`).

    Notes
    -----
    Inputs of the continuous-time system, in this order: ``u = [y, U (3)]`` with the
    measurement ``y = [Z(0) (3), X (3)]``, or ``y = [Z(0), X, Y(1) (3), alpha(1)]``
    for the collocated variant (``n_meas`` = 6 or 10 values).
    ``A``, ``B`` (``s' = A s + B u``) and the maps to the full grids
    (``v = P_s s + P_u u``, ``v = [Zh.ravel(), Yh.ravel(), Xh]``) are attributes, as
    are the maps ``Y1_s, Y1_u`` and ``a1_s, a1_u`` of the ``Y(1)`` and ``alpha(1)``
    that the condition at x = 1 uses (the estimates, or the measurements).
    """

    def __init__(
        self,
        params: PlateParameters,
        n: int,
        design: ObserverDesign | None = None,
        nx: int = 50,
        order: int = 5,
        dt: float | None = None,
        hold: Hold = "foh",
        kernels: ObserverKernels | None = None,
        kernel_nx: int | None = None,
        cache_dir=None,
    ) -> None:
        if not isinstance(params, PlateParameters):
            raise ParameterError(f"params = {params!r} must be a PlateParameters instance")
        self.design = ObserverDesign() if design is None else design
        if not isinstance(self.design, ObserverDesign):
            raise ParameterError(f"design = {design!r} must be an ObserverDesign")
        if isinstance(nx, bool) or not isinstance(nx, (int, np.integer)) or nx < 8:
            raise ParameterError(f"observer grid nx = {nx!r} must be an integer >= 8")
        if order not in (1, 3, 5):
            raise ParameterError(f"order = {order!r} must be 1, 3 or 5")
        self.params = params
        self.n = check_mode(n)
        self.model = RiemannModel(params, self.n)
        self.nx = int(nx)
        self.order = int(order)
        self.x = np.linspace(0.0, 1.0, self.nx + 1)
        if kernels is None:
            knx = kernel_grid(self.nx) if kernel_nx is None else kernel_nx
            kernels = observer_kernels(params, self.n, self.design.x1_condition, nx=knx, cache_dir=cache_dir)
        elif (kernels.n != self.n or kernels.x1_condition != self.design.x1_condition
              or kernels.params != params):
            raise ParameterError(
                f"kernels were computed for n={kernels.n}, x1_condition={kernels.x1_condition!r}, "
                f"{kernels.params!r}; the observer needs n={self.n}, "
                f"x1_condition={self.design.x1_condition!r}, {params!r}"
            )
        self.kernels = kernels
        self._cache_dir = cache_dir
        self.Pp = kernels.P_plus(self.x)      # (N, 3, 3)
        self.Pm = kernels.P_minus(self.x)
        self.Lx = self.design.Lx(params)
        self.collocated = self.design.x1_condition == "collocated"
        self.n_meas = 10 if self.collocated else 6
        self._build()
        # one buffer [s; y_prev; y_next; U] feeds the step matrix: no allocation per step
        self._buf = np.zeros(self.n_state + 2 * self.n_meas + 3)
        self._have_prev = False
        self.dt: float | None = None
        self.hold: Hold = hold
        if dt is not None:
            self.discretize(dt, hold)

    # ------------------------------------------------------------------ continuous-time model
    def _build(self) -> None:
        """The continuous-time system ``s' = A s + B u`` on the grid (``docs/observer.md``, section 4).

        Steps: the state and input layout (:meth:`_layout`), the right-hand
        side on the full grids (:meth:`_full_operators`), the maps from the
        state and the inputs to the full grids, with the boundary conditions
        (:meth:`_grid_maps`); ``A`` and ``B`` are the operators' state rows
        composed with those maps.
        """
        self._layout()
        Lv, Lu = self._full_operators()
        self.full_operator, self.full_input = Lv, Lu
        Ps, Pu = self._grid_maps()
        self.P_s, self.P_u = Ps, Pu
        Lr = Lv[self._rows]
        self.A = Lr @ Ps
        self.B = Lr @ Pu + Lu[self._rows]

    def _layout(self) -> None:
        """Sizes and slices of the state ``s``, the inputs ``u = [y, U]`` and the full vector ``v``.

        ``v = [Zh (3 N), Yh (3 N), Xh (3)]`` on all ``N = nx + 1`` nodes; the
        state keeps ``Zh`` at nodes ``0..nx-1`` and ``Yh`` at ``1..nx``. Also the
        cell-rule weights of the integrals (``_W``, and ``weights`` for ``int_0^1``).
        """
        N, nx = self.nx + 1, self.nx
        self.N = N
        self.n_state = 6 * nx + 3
        self.n_input = self.n_meas + 3
        self.n_full = 6 * N + 3
        self.sl_Z = slice(0, 3 * nx)
        self.sl_Y = slice(3 * nx, 6 * nx)
        self.sl_X = slice(6 * nx, 6 * nx + 3)
        W = cumulative_weights(nx, 6 if self.order == 5 else 4)
        self.weights = W[-1].copy()
        self._W = W

    def _full_operators(self) -> tuple[np.ndarray, np.ndarray]:
        """Right-hand side on the full vector and on the inputs: ``v' = Lv v + Lu u``.

        Transport by upwind-biased differences, the local couplings, the
        Volterra terms by the cell rule, ``F13 X``, ``F23 X`` with the measured
        X (if the design includes them), the output injection
        ``P-(x) (Z(0) - Zh(0))``, ``P+(x) (Z(0) - Zh(0))`` and
        ``Xh' = A X + Sigma Z(0) + Lx (X - Xh)``.
        """
        m, N, nx, x = self.model, self.N, self.nx, self.x
        Dz = upwind_derivative(nx, self.order, "right")
        Dy = upwind_derivative(nx, self.order, "left")
        Xg, Yg = x[:, None], x[None, :]
        zs, ys, xs = slice(0, 3 * N), slice(3 * N, 6 * N), slice(6 * N, 6 * N + 3)
        Lv = np.zeros((self.n_full, self.n_full))
        Lu = np.zeros((self.n_full, self.n_input))
        for c in range(3):
            Lv[c * N:(c + 1) * N, c * N:(c + 1) * N] += m.lam[c] * Dz
            Lv[3 * N + c * N:3 * N + (c + 1) * N, 3 * N + c * N:3 * N + (c + 1) * N] -= m.lam[c] * Dy
        Lv[zs, zs] += local_block(m.Gzz(x), N) + volterra_block(m.F14(Xg, Yg), self._W, N)
        Lv[zs, ys] += local_block(m.Gzy(x), N) + volterra_block(m.F15(Xg, Yg), self._W, N)
        Lv[ys, zs] += local_block(m.Gyz(x), N) + volterra_block(m.F24(Xg, Yg), self._W, N)
        Lv[ys, ys] += local_block(m.Gyy(x), N) + volterra_block(m.F25(Xg, Yg), self._W, N)
        if self.design.include_F13_F23:
            F13, F23 = m.F13(x), m.F23(x)
            for c in range(3):
                Lu[c * N:(c + 1) * N, 3:6] += F13[:, c, :]          # with the measured X
                Lu[3 * N + c * N:3 * N + (c + 1) * N, 3:6] += F23[:, c, :]
        # output injection P-(x) (Z(0) - Zh(0)), P+(x) (Z(0) - Zh(0))
        for c in range(3):
            for d in range(3):
                Lu[c * N:(c + 1) * N, d] += self.Pm[:, c, d]
                Lv[c * N:(c + 1) * N, d * N] -= self.Pm[:, c, d]
                Lu[3 * N + c * N:3 * N + (c + 1) * N, d] += self.Pp[:, c, d]
                Lv[3 * N + c * N:3 * N + (c + 1) * N, d * N] -= self.Pp[:, c, d]
        # Xh' = A X + Sigma Z(0) + Lx (X - Xh)
        Lu[xs, 0:3] = m.Sigma
        Lu[xs, 3:6] = m.A + self.Lx
        Lv[xs, xs] = -self.Lx
        return Lv, Lu

    def _grid_maps(self) -> tuple[np.ndarray, np.ndarray]:
        """Maps to the full grids, ``v = P_s s + P_u u``, with the boundary conditions.

        ``Yh(0) = C Z(0) + D X`` (measured) and ``Zh(1)`` from :meth:`_fill_x1`;
        stores the state rows of ``v`` as ``_rows``.
        """
        m, N, nx = self.model, self.N, self.nx
        rows = np.array([c * N + j for c in range(3) for j in range(nx)]
                        + [3 * N + c * N + j for c in range(3) for j in range(1, N)]
                        + [6 * N, 6 * N + 1, 6 * N + 2])
        self._rows = rows
        Ps = np.zeros((self.n_full, self.n_state))
        Pu = np.zeros((self.n_full, self.n_input))
        Ps[rows, np.arange(self.n_state)] = 1.0
        for c in range(3):               # Yh(0) = C Z(0) + D X (measured)
            Pu[3 * N + c * N, 0:3] = m.C[c]
            Pu[3 * N + c * N, 3:6] = m.D[c]
        nm = self.n_meas
        self._fill_x1(Ps, Pu, slice(nm, nm + 3))    # columns of U in u = [y, U]
        return Ps, Pu

    def _fill_x1(self, Ps: np.ndarray, Pu: np.ndarray, iU: slice) -> None:
        """Rows of ``Zh(1)`` in ``Ps``, ``Pu`` and the maps of the ``Y(1)``, ``alpha(1)`` used at x = 1.

        ``Zh(1) = RU U + RY Y1 + Ra a1``. The paper's variants use the estimates
        ``Y1 = Yh(1)``, ``a1 = alpha_h(1) = x2 + int_0^1 (rh + sh)/2 dx``; since
        ``alpha_h(1)`` contains ``rh(1) = Zh(1)[1]`` through the quadrature,
        the 3x3 loop is solved here. The collocated variant uses the measured
        ``Y(1)``, ``alpha(1)`` (``y[6:9]``, ``y[9]``): no loop.
        """
        N, nx, eye = self.N, self.nx, np.eye(self.n_input)
        RU, RY, Ra = self._x1_map()
        z1 = [c * N + nx for c in range(3)]
        y1 = [3 * N + c * N + nx for c in range(3)]
        if self.collocated:
            self.Y1_s, self.Y1_u = np.zeros((3, self.n_state)), eye[6:9].copy()
            self.a1_s, self.a1_u = np.zeros(self.n_state), eye[9].copy()
            Ps[z1] = 0.0
            Pu[z1] = RU @ eye[iU] + RY @ self.Y1_u + np.outer(Ra, self.a1_u)
            return
        a_v = np.zeros(self.n_full)          # alpha_h(1) - x2 on v
        a_v[N:2 * N] += 0.5 * self.weights
        a_v[4 * N:5 * N] += 0.5 * self.weights
        a_s, a_u = a_v @ Ps, a_v @ Pu + eye[4]     # + x2 (measured)
        a_z1 = a_v[z1]
        Mloop = np.eye(3) - np.outer(Ra, a_z1)
        Es = np.linalg.solve(Mloop, RY @ Ps[y1] + np.outer(Ra, a_s))
        Eu = np.linalg.solve(Mloop, RY @ Pu[y1] + np.outer(Ra, a_u) + RU @ eye[iU])
        Ps[z1], Pu[z1] = Es, Eu
        self.Y1_s, self.Y1_u = Ps[y1].copy(), Pu[y1].copy()
        self.a1_s, self.a1_u = a_s + a_z1 @ Es, a_u + a_z1 @ Eu

    def _x1_map(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``Zh(1) = RU U + RY Yh(1) + Ra alpha_h(1)`` for the chosen variant."""
        m = self.model
        if self.design.x1_condition == "paper":
            # the paper's eq_hatbc: Zh(1) = (h1 U4, 2 U2, 2 U5) + R1 Yh(1),
            # U4 = U1/k'Gh + alpha(1), U5 = U3 - (n pi/L) alpha(1), alpha(1) -> alpha_h(1)
            e = math.exp(-m.g1)
            h1 = 2.0 * e / (2.0 - e)
            R1, _, _ = x1_condition(m, "paper")
            RU = np.diag([h1 / m.b, 2.0, 2.0])
            Ra = np.array([h1, 0.0, -2.0 * m.k])
            return RU, R1, Ra
        # the verified Riemann form of the physical condition (riemann_input is linear);
        # "collocated" applies it to the measured Y(1), alpha(1)
        RU = np.column_stack([m.riemann_input(*np.eye(3)[i], np.zeros(3), 0.0) for i in range(3)])
        RY = np.column_stack([m.riemann_input(0.0, 0.0, 0.0, np.eye(3)[i], 0.0) for i in range(3)])
        Ra = m.riemann_input(0.0, 0.0, 0.0, np.zeros(3), 1.0)
        return RU, RY, Ra

    # ------------------------------------------------------------------ discretization
    def discretize(self, dt: float, hold: Hold = "foh") -> None:
        """Build the exact propagator for the sample time ``dt``.

        ``s_next = Phi s + G0 y_prev + G1 y_next + GU U`` with the measurement
        ``y`` sampled at the two ends of the step and ``U`` held on it.
        """
        try:
            dt = float(dt)
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"dt = {dt!r} is not a number") from exc
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ParameterError(f"dt = {dt!r} must be a positive finite number")
        if hold not in ("foh", "zoh"):
            raise ParameterError(f"hold = {hold!r} must be 'foh' or 'zoh'")
        n, nm, A, B = self.n_state, self.n_meas, self.A, self.B
        By, BU = B[:, :nm], B[:, nm:]
        # augmented matrix: [s; y0; U; dy/dt] with dy/dt = (y1 - y0)/dt held
        nb = n + nm + 3 + nm
        Maug = np.zeros((nb, nb))
        Maug[:n, :n] = A * dt
        Maug[:n, n:n + nm] = By * dt
        Maug[:n, n + nm:n + nm + 3] = BU * dt
        Maug[n:n + nm, n + nm + 3:] = np.eye(nm) * dt       # y(t) = y0 + t dy
        # the exponential dominates a warm start: cache it, keyed by the matrix itself
        Ex = cached_arrays("propagator", cache_key(Maug.tobytes()), lambda: {"Ex": sla.expm(Maug)},
                           self._cache_dir)[0]["Ex"]
        Phi = Ex[:n, :n]
        Gy = Ex[:n, n:n + nm]
        GU = Ex[:n, n + nm:n + nm + 3]
        Gd = Ex[:n, n + nm + 3:] / dt                 # coefficient of (y1 - y0)
        if hold == "foh":
            G0, G1 = Gy - Gd, Gd
        else:
            G0, G1 = Gy, np.zeros_like(Gd)
        self.dt, self.hold = dt, hold
        self.Phi, self.G0, self.G1, self.GU = Phi, G0, G1, GU
        # one matrix for the whole step: [s; y_prev; y_next; U]
        self.step_matrix = np.ascontiguousarray(np.hstack([Phi, G0, G1, GU]))

    # ------------------------------------------------------------------ running
    @property
    def state(self) -> np.ndarray:
        """The observer state (a view into the step buffer; assign to replace it)."""
        return self._buf[:self.n_state]

    @state.setter
    def state(self, value) -> None:
        s = np.asarray(value, dtype=float)
        if s.shape != (self.n_state,) or not np.all(np.isfinite(s)):
            raise MeasurementError(f"observer state must be {self.n_state} finite numbers")
        self._buf[:self.n_state] = s

    @property
    def _U_prev(self) -> np.ndarray:
        return self._buf[self.n_state + 2 * self.n_meas:].copy()

    def reset(self, state: np.ndarray | None = None) -> None:
        """Set the observer state (zero by default) and forget the last measurement and input."""
        self._buf[:] = 0.0
        if state is not None:
            self.state = state
        self._have_prev = False

    def measurement(self, Z0, X, Y1=None, alpha1=None) -> np.ndarray:
        """The measurement vector ``y`` of this observer, checked (finite, right sizes).

        ``Y1`` (outgoing wave at x = 1) and ``alpha1`` are required by the
        collocated variant and refused by the others.
        """
        parts = [_finite3("Z(0)", Z0), _finite3("X", X)]
        if self.collocated:
            if Y1 is None or alpha1 is None:
                raise MeasurementError("the collocated observer needs the measured Y(1) and alpha(1)")
            parts += [_finite3("Y(1)", Y1), _finite3("alpha(1)", alpha1, 1)]
        elif Y1 is not None or alpha1 is not None:
            raise MeasurementError(f"x1_condition = {self.design.x1_condition!r} takes no measurement at x = 1")
        return np.concatenate(parts)

    def initialize(self, Z0, X, Y1=None, alpha1=None) -> None:
        """Record the first measurement (time t0); the estimate stays as it is."""
        self._start(self.measurement(Z0, X, Y1, alpha1))

    def _start(self, y: np.ndarray) -> None:
        """Record the checked first sample ``y`` (see :meth:`measurement`)."""
        n, nm = self.n_state, self.n_meas
        self._buf[n:n + nm] = y
        self._have_prev = True

    def _load(self, y: np.ndarray, U=None) -> None:
        """Write the new sample ``y`` (checked by :meth:`measurement`) and U into the buffer.

        A refused U leaves the buffer (state, last sample, held input) as it was.
        """
        n, nm = self.n_state, self.n_meas
        buf = self._buf
        if U is not None:
            buf[n + 2 * nm:] = _finite3("U", U)
        buf[n + nm:n + 2 * nm] = y
        if not self._have_prev:
            buf[n:n + nm] = y
            self._have_prev = True

    def _advance(self, M: np.ndarray) -> np.ndarray:
        """``M @ buf``; then the state and the previous sample move on."""
        n, nm = self.n_state, self.n_meas
        buf = self._buf
        out = M @ buf          # (matmul beats np.dot(..., out=) for this size)
        buf[:n] = out[:n]
        buf[n:n + nm] = buf[n + nm:n + 2 * nm]
        return out

    def step(self, Z0, X, U, Y1=None, alpha1=None) -> np.ndarray:
        """Advance the estimate over one sample time.

        Parameters
        ----------
        Z0, X : array_like (3,)
            Measurement at the *end* of the step.
        U : array_like (3,)
            Physical input ``(U1, U2, U3)`` applied (held) during the step.
        Y1, alpha1 : array_like (3,), float
            Collocated variant only: the measured ``Y(1)`` and ``alpha(1)`` at
            the end of the step.

        Returns
        -------
        ndarray
            The new observer state (a view; also ``self.state``).

        Raises
        ------
        MeasurementError
            For a NaN/Inf or wrongly shaped measurement or input; the state is then unchanged.
        """
        if self.dt is None:
            raise RuntimeError("call discretize(dt) (or pass dt=...) before step()")
        U = _finite3("U", U)
        self._load(self.measurement(Z0, X, Y1, alpha1), U)
        self._advance(self.step_matrix)
        return self.state

    # ------------------------------------------------------------------ estimates
    def _u(self) -> np.ndarray:
        """``u = [y, U]`` of the last sample and the last applied input."""
        n, nm = self.n_state, self.n_meas
        return np.concatenate([self._buf[n:n + nm], self._buf[n + 2 * nm:]])

    def full(self, state: np.ndarray | None = None, u: np.ndarray | None = None) -> np.ndarray:
        """Full-grid vector ``[Zh.ravel(), Yh.ravel(), Xh]`` (boundary nodes filled in)."""
        s = self.state if state is None else np.asarray(state, dtype=float)
        u = self._u() if u is None else np.asarray(u, dtype=float)
        return s @ self.P_s.T + u @ self.P_u.T

    def estimate(self, state=None, u=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(Zh (3, nx+1), Yh (3, nx+1), Xh (3,))`` on the full grid.

        By default from the current state, the last measurement and the last
        applied input; ``u = [y, U]`` overrides them.
        """
        v = self.full(state, u)
        N = self.N
        lead = v.shape[:-1]
        return (v[..., :3 * N].reshape(lead + (3, N)), v[..., 3 * N:6 * N].reshape(lead + (3, N)),
                v[..., 6 * N:])

    def alpha1(self, state=None, u=None) -> np.ndarray:
        """The ``alpha(1)`` of the condition at x = 1: ``alpha_h(1) = x2 + int_0^1 (rh + sh)/2 dx``
        (measured x2), or the measured ``alpha(1)`` for the collocated variant."""
        s = self.state if state is None else np.asarray(state, dtype=float)
        u = self._u() if u is None else np.asarray(u, dtype=float)
        return s @ self.a1_s + u @ self.a1_u

    def fields(self, state=None, u=None, use_measured_X: bool = False,
               primitive: Literal["grid", "trapezoid"] = "grid") -> ModalFields:
        """Estimated ``w, alpha, beta`` and their x- and t-derivatives on the grid (``eq:w1``).

        :meth:`RiemannModel.to_physical` does the conversion. Its primitives
        (``w = xh1 + int_0^x w_x``, ...) use the trapezoidal rule;
        ``primitive="grid"`` (default) replaces them by the observer's cell
        rule, the one inside ``alpha_h(1)`` (so ``fields().alpha[-1] ==
        alpha1()`` when ``use_measured_X``) and in the modal simulator. The
        integration constants are ``Xh`` as in ``eq:w1``, or the measured X if
        ``use_measured_X``.
        """
        if primitive not in ("grid", "trapezoid"):
            raise ParameterError(f"primitive = {primitive!r} must be 'grid' or 'trapezoid'")
        Zh, Yh, Xh = self.estimate(state, u)
        if use_measured_X:
            Xh = (self._u() if u is None else np.asarray(u, dtype=float))[3:6]
        f = self.model.to_physical(self.x, Zh, Yh, Xh)
        if primitive == "trapezoid":
            return f
        W = self._W
        return ModalFields(
            x=f.x, w=Xh[..., 0, None] + f.w_x @ W.T, w_t=f.w_t, w_x=f.w_x,
            alpha=Xh[..., 1, None] + f.alpha_x @ W.T, alpha_t=f.alpha_t, alpha_x=f.alpha_x,
            beta=Xh[..., 2, None] + f.beta_x @ W.T, beta_t=f.beta_t, beta_x=f.beta_x,
        )

    def spectrum(self) -> np.ndarray:
        """Eigenvalues of the observer's own dynamics ``A`` (largest real part first).

        They are the eigenvalues of the discretized error system: the error of
        an observer on the same grid as a plant discretized the same way obeys
        ``e' = A e``.
        """
        ev = np.linalg.eigvals(self.A)
        return ev[np.argsort(-ev.real)]
