"""Output feedback of one mode: the state-feedback law evaluated on the observer's estimates.

In Riemann variables the law is (``eq_Uin`` with estimates, ``eq_U1nob``..``eq_U3nob``)::

    U_in = int_0^1 K(1,y) Zh(y) dy + int_0^1 L(1,y) Yh(y) dy + Phi(1) X        (X measured)

and the physical inputs are ``(U1, U2, U3) = RiemannModel.physical_input(U_in, Yh(1), alpha_h(1))``
(the inverse of the observer's own condition at x = 1, so that ``Zh(1) = U_in``).
``Zh(1)`` sits inside the quadrature and ``alpha_h(1)`` contains ``rh(1)``, so the
law is an implicit linear equation in U; it is solved once, and the control is
the linear map ``U = Gs s + Gy (Z(0), X)`` of the observer state ``s`` and the
current measurement. The sums over modes (``eq:hatU1``: U1, U2 from n = 1, U3
from n = 0) belong to the controller FMU, not here.

The quadrature weights ``Kz, Ky (3, 3, nx+1)`` and ``Kx = Phi(1)`` come from
:class:`fmu_controller.state_feedback.StateFeedbackLaw` on the observer grid
(``Kz[i, c, j] ~ K_ic(1, x_j) w_j``).
"""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from fmu_plate.parameters import ParameterError

from .observer import ModalObserver, _finite3

__all__ = ["OutputFeedback"]


class OutputFeedback:
    """Observer-based control of one mode.

    Parameters
    ----------
    observer : ModalObserver
        The observer (its grid ``observer.x`` is the grid of the weights).
    Kz, Ky : ndarray (3, 3, nx+1)
        Quadrature weights of ``int_0^1 K(1,y) Z dy`` and ``int_0^1 L(1,y) Y dy``
        on the full observer grid.
    Kx : ndarray (3, 3)
        ``Phi(1)``.

    Notes
    -----
    ``OutputFeedback.from_law(observer, law)`` takes any object with ``Kz``,
    ``Ky``, ``Kx`` attributes on the observer's grid, e.g.
    ``StateFeedbackLaw(feedback_gains(params, n, design), observer.x)``.
    """

    def __init__(self, observer: ModalObserver, Kz: np.ndarray, Ky: np.ndarray, Kx: np.ndarray) -> None:
        if not isinstance(observer, ModalObserver):
            raise ParameterError(f"observer = {observer!r} must be a ModalObserver")
        N = observer.N
        Kz, Ky, Kx = (np.asarray(a, dtype=float) for a in (Kz, Ky, Kx))
        for name, K, shape in (("Kz", Kz, (3, 3, N)), ("Ky", Ky, (3, 3, N)), ("Kx", Kx, (3, 3))):
            if K.shape != shape:
                raise ParameterError(f"{name} has shape {K.shape}; expected {shape} (the observer grid has {N} nodes)")
            if not np.all(np.isfinite(K)):
                raise ParameterError(f"{name} contains NaN or Inf")
        self.observer = observer
        self.Kz, self.Ky, self.Kx = Kz, Ky, Kx
        m = observer.model
        # U_in on (s, u), u = [Z(0), X, U]: full grids from the observer maps
        Grow = np.hstack([Kz.reshape(3, 3 * N), Ky.reshape(3, 3 * N), np.zeros((3, 3))])
        Uin_s = Grow @ observer.P_s
        Uin_u = Grow @ observer.P_u
        Uin_u[:, 3:6] += Kx                                   # Phi(1) X, X measured
        y1 = [3 * N + c * N + (N - 1) for c in range(3)]
        Y1_s, Y1_u = observer.P_s[y1], observer.P_u[y1]
        a_s, a_u = observer._alpha1_s, observer._alpha1_u
        # physical_input(Z1, Y1, a1) = P1 Z1 + P2 Y1 + p3 a1 (linear, from the verified riemann.py)
        P1 = np.stack([m.physical_input(e, np.zeros(3), 0.0) for e in np.eye(3)], axis=1)
        P2 = np.stack([m.physical_input(np.zeros(3), e, 0.0) for e in np.eye(3)], axis=1)
        p3 = m.physical_input(np.zeros(3), np.zeros(3), 1.0)
        Ms = P1 @ Uin_s + P2 @ Y1_s + np.outer(p3, a_s)
        Mu = P1 @ Uin_u + P2 @ Y1_u + np.outer(p3, a_u)
        # U appears on the right through Zh(1) and alpha_h(1): U = Ms s + My y + MU U
        H = np.linalg.inv(np.eye(3) - Mu[:, 6:9])
        self.Gs = H @ Ms
        self.Gy = H @ Mu[:, 0:6]
        self._dt_built = None
        self._build_step()

    @classmethod
    def from_law(cls, observer: ModalObserver, law) -> "OutputFeedback":
        """From an object with ``Kz``, ``Ky``, ``Kx`` (e.g. a ``StateFeedbackLaw`` on ``observer.x``)."""
        return cls(observer, law.Kz, law.Ky, law.Kx)

    def _build_step(self) -> None:
        ob = self.observer
        if ob.dt is None:
            self.step_matrix = None
            return
        n = ob.n_state
        # [s_new; U_new] = S @ [s; y_prev; y_new; U_applied]
        S = np.zeros((n + 3, n + 15))
        S[:n] = ob.step_matrix
        S[n:] = self.Gs @ ob.step_matrix
        S[n:, n + 6:n + 12] += self.Gy
        self.step_matrix = np.ascontiguousarray(S)
        self._dt_built = ob.dt

    # ------------------------------------------------------------------ running
    def control(self, Z0, X, state: np.ndarray | None = None) -> np.ndarray:
        """``(U1, U2, U3)`` from the observer state and the current measurement."""
        s = self.observer.state if state is None else np.asarray(state, dtype=float)
        y = np.concatenate([_finite3("Z(0)", Z0), _finite3("X", X)])
        return self.Gs @ s + self.Gy @ y

    def initialize(self, Z0, X) -> np.ndarray:
        """Record the first measurement and return the first control ``(U1, U2, U3)``."""
        ob = self.observer
        ob.initialize(Z0, X)
        U = self.control(Z0, X)
        ob._buf[ob.n_state + 12:] = U
        return U

    def step(self, Z0, X) -> np.ndarray:
        """Advance the observer over one sample (with the control held since the last call) and
        return the control for the next sample.

        Parameters
        ----------
        Z0, X : array_like (3,)
            The measurement at the end of the step (the new sample).

        Returns
        -------
        ndarray (3,)
            ``(U1, U2, U3)`` of this mode, to be held until the next call.

        Raises
        ------
        MeasurementError
            If a measurement is NaN/Inf or misshaped; nothing changes then and no
            control is returned (never a NaN control).
        """
        ob = self.observer
        if self.step_matrix is None or self._dt_built != ob.dt:
            if ob.dt is None:
                raise RuntimeError("discretize the observer (observer.discretize(dt)) before step()")
            self._build_step()
        ob._load(Z0, X)              # U in the buffer is the one applied since the last call
        U = ob._advance(self.step_matrix)[ob.n_state:]
        ob._buf[ob.n_state + 12:] = U
        return U

    @property
    def applied(self) -> np.ndarray:
        """The control currently held (returned by the last :meth:`step`/:meth:`initialize`)."""
        return self.observer._U_prev

    # ------------------------------------------------------------------ analysis
    def closed_loop(self, plant) -> np.ndarray:
        """Continuous-time matrix of plant + observer + law, state ``[s_plant; s_observer]``.

        ``plant`` is a :class:`fmu_controller.modal_sim.RiemannPlant` with
        ``input="physical"`` (any grid); only its measurement ``(Z(0), X)`` and
        its input enter the observer.
        """
        if getattr(plant, "input", None) != "physical":
            raise ParameterError("the plant must take physical inputs (RiemannPlant(..., input='physical'))")
        ob = self.observer
        npl, no = plant.n_state, ob.n_state
        Cy = np.zeros((6, npl))
        for c in range(3):
            Cy[c, c * plant.nx] = 1.0              # Z(0) is the first Z node of each component
        Cy[3:6, plant.sl_X] = np.eye(3)
        By, BU = ob.B[:, 0:6], ob.B[:, 6:9]
        A = np.zeros((npl + no, npl + no))
        A[:npl, :npl] = plant.A + plant.B @ self.Gy @ Cy
        A[:npl, npl:] = plant.B @ self.Gs
        A[npl:, :npl] = By @ Cy + BU @ self.Gy @ Cy
        A[npl:, npl:] = ob.A + BU @ self.Gs
        return A

    def closed_loop_X(self, plant, t_end: float, dt: float = 0.02, A: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
        """``X(t)`` of the continuous closed loop from the paper's plant state and a zero observer.

        Sampled every ``dt`` up to ``t_end`` with the exact propagator of
        :meth:`closed_loop` (pass it as ``A`` if already built).
        """
        from .modal_sim import paper_initial_state

        A = self.closed_loop(plant) if A is None else A
        z = np.concatenate([paper_initial_state(plant.model, plant.nx), np.zeros(self.observer.n_state)])
        Ph = sla.expm(A * dt)
        ns = int(round(t_end / dt))
        X = np.empty((ns + 1, 3))
        for k in range(ns + 1):
            X[k] = z[plant.sl_X]
            z = Ph @ z
        return np.arange(ns + 1) * dt, X
