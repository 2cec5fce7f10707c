"""Output feedback of one mode: the state-feedback law evaluated on the observer's estimates.

In Riemann variables the law is (``eq_Uin`` with estimates, ``eq_U1nob``..``eq_U3nob``)::

    U_in = int_0^1 K(1,y) Zh(y) dy + int_0^1 L(1,y) Yh(y) dy + Phi(1) X        (X measured)

and the physical inputs are ``(U1, U2, U3) = RiemannModel.physical_input(U_in, Y1, a1)``
(the inverse of the observer's own condition at x = 1, so that ``Zh(1) = U_in``).
``Y1, a1`` are the estimates ``Yh(1), alpha_h(1)`` in the paper's design, and the
measured ``Y(1), alpha(1)`` in the collocated design (``docs/collocated.md``): every
pointwise term at x = 1 is then a measurement, the integrals use the estimates.
``Zh(1)`` sits inside the quadrature (and ``alpha_h(1)`` contains ``rh(1)``), so the
law is an implicit linear equation in U; it is solved once, and the control is
the linear map ``U = Gs s + Gy y`` of the observer state ``s`` and the current
measurement ``y`` (:meth:`ModalObserver.measurement`). The sums over modes
(``eq:hatU1``: U1, U2 from n = 1, U3 from n = 0) belong to the controller FMU, not here.

The quadrature weights ``Kz, Ky (3, 3, nx+1)`` and ``Kx = Phi(1)`` come from
:class:`fmu_controller.state_feedback.StateFeedbackLaw` on the observer grid
(``Kz[i, c, j] ~ K_ic(1, x_j) w_j``).
"""
from __future__ import annotations

import math

import numpy as np

from fmu_common.parameters import ParameterError

from .edge_extrapolation import hold_weights
from .observer import ModalObserver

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
    x1_extrapolation : float
        Collocated design, sampled law only: the measured ``Y(1)``, ``alpha(1)`` that
        enter the pointwise terms are extrapolated by this fraction of a sample time
        from the last two samples, ``y + c (y - y_prev)``. ``0.5`` (the default of
        :class:`fmu_controller.controller.ControllerSettings`) centres them on the hold
        interval, so that the held load cancels the reflection at x = 1 on average over
        the step (``docs/collocated.md``, section 5); 0 holds the sample.

    Notes
    -----
    ``OutputFeedback.from_law(observer, law)`` takes any object with ``Kz``,
    ``Ky``, ``Kx`` attributes on the observer's grid, e.g.
    ``StateFeedbackLaw(feedback_gains(params, n, design), observer.x)``.
    """

    def __init__(self, observer: ModalObserver, Kz: np.ndarray, Ky: np.ndarray, Kx: np.ndarray,
                 x1_extrapolation: float = 0.0, x1_extrapolation_order: int = 2) -> None:
        if not isinstance(observer, ModalObserver):
            raise ParameterError(f"observer = {observer!r} must be a ModalObserver")
        c = float(x1_extrapolation)
        if not (math.isfinite(c) and 0.0 <= c <= 1.0):
            raise ParameterError(f"x1_extrapolation = {x1_extrapolation!r} must be in [0, 1]")
        w = hold_weights(x1_extrapolation_order, c)
        if any(w[1:]) and not observer.collocated:
            raise ParameterError("x1_extrapolation applies to the collocated design only (measured Y(1), alpha(1))")
        self.x1_extrapolation = c
        self.x1_extrapolation_order = int(x1_extrapolation_order)
        self.x1_weights = w
        N = observer.N
        Kz, Ky, Kx = (np.asarray(a, dtype=float) for a in (Kz, Ky, Kx))
        for name, K, shape in (("Kz", Kz, (3, 3, N)), ("Ky", Ky, (3, 3, N)), ("Kx", Kx, (3, 3))):
            if K.shape != shape:
                raise ParameterError(f"{name} has shape {K.shape}; expected {shape} (the observer grid has {N} nodes)")
            if not np.all(np.isfinite(K)):
                raise ParameterError(f"{name} contains NaN or Inf")
        self.observer = observer
        self.Kz, self.Ky, self.Kx = Kz, Ky, Kx
        m, nm = observer.model, observer.n_meas
        # U_in on (s, u), u = [y, U]: full grids from the observer maps
        Grow = np.hstack([Kz.reshape(3, 3 * N), Ky.reshape(3, 3 * N), np.zeros((3, 3))])
        Uin_s = Grow @ observer.P_s
        Uin_u = Grow @ observer.P_u
        Uin_u[:, 3:6] += Kx                                   # Phi(1) X, X measured
        # physical_input(Z1, Y1, a1) = P1 Z1 + P2 Y1 + p3 a1 (linear, from the verified riemann.py),
        # with the Y(1), alpha(1) of the observer's condition at x = 1 (estimated or measured)
        P1 = np.stack([m.physical_input(e, np.zeros(3), 0.0) for e in np.eye(3)], axis=1)
        P2 = np.stack([m.physical_input(np.zeros(3), e, 0.0) for e in np.eye(3)], axis=1)
        p3 = m.physical_input(np.zeros(3), np.zeros(3), 1.0)
        Ms = P1 @ Uin_s + P2 @ observer.Y1_s + np.outer(p3, observer.a1_s)
        Mu = P1 @ Uin_u + P2 @ observer.Y1_u + np.outer(p3, observer.a1_u)
        # U appears on the right through Zh(1) (and alpha_h(1)): U = Ms s + My y + MU U
        H = np.linalg.inv(np.eye(3) - Mu[:, nm:nm + 3])
        self.Gs = H @ Ms
        self.Gy = H @ Mu[:, :nm]
        #: ``(3, 4)`` weights of the ``Y(1), alpha(1)`` of the sample before the last in the held
        #: loads, or None below order 3 (:meth:`step` adds them; the realizations leave them to
        #: their caller, :class:`fmu_controller.controller.PlateControllerCore`)
        self.G2 = w[2] * self.Gy[:, 6:10] if len(w) > 2 else None
        self._edge_before: np.ndarray | None = None
        self._dt_built = None
        self._build_step()

    @classmethod
    def from_law(cls, observer: ModalObserver, law, x1_extrapolation: float = 0.0,
                 x1_extrapolation_order: int = 2) -> "OutputFeedback":
        """From an object with ``Kz``, ``Ky``, ``Kx`` (e.g. a ``StateFeedbackLaw`` on ``observer.x``)."""
        return cls(observer, law.Kz, law.Ky, law.Kx, x1_extrapolation, x1_extrapolation_order)

    def with_extrapolation(self, x1_extrapolation: float, x1_extrapolation_order: int = 2) -> "OutputFeedback":
        """The same observer and weights with another extrapolation of the edge terms."""
        return OutputFeedback(self.observer, self.Kz, self.Ky, self.Kx, x1_extrapolation, x1_extrapolation_order)

    def _build_step(self) -> None:
        ob = self.observer
        if ob.dt is None:
            self.step_matrix = None
            return
        n, nm = ob.n_state, ob.n_meas
        # [s_new; U_new] = S @ [s; y_prev; y_new; U_applied]
        S = np.zeros((n + 3, n + 2 * nm + 3))
        S[:n] = ob.step_matrix
        S[n:] = self.Gs @ ob.step_matrix
        S[n:, n + nm:n + 2 * nm] += self.Gy
        w = self.x1_weights
        if any(w[1:]):     # the law's Y(1), alpha(1): w0 y+ + w1 y (+ w2 y_prev through G2)
            G1 = self.Gy[:, 6:10]
            S[n:, n + 6:n + 10] += w[1] * G1
            S[n:, n + nm + 6:n + nm + 10] += (w[0] - 1.0) * G1
        self.step_matrix = np.ascontiguousarray(S)
        self._dt_built = ob.dt

    # ------------------------------------------------------------------ running
    def control(self, Z0, X, state: np.ndarray | None = None, Y1=None, alpha1=None) -> np.ndarray:
        """``(U1, U2, U3)`` from the observer state and the current measurement."""
        s = self.observer.state if state is None else np.asarray(state, dtype=float)
        return self.Gs @ s + self.Gy @ self.observer.measurement(Z0, X, Y1, alpha1)

    def initialize(self, Z0, X, Y1=None, alpha1=None) -> np.ndarray:
        """Record the first measurement and return the first control ``(U1, U2, U3)``."""
        ob = self.observer
        ob.initialize(Z0, X, Y1, alpha1)
        self._edge_before = ob._buf[ob.n_state + 6:ob.n_state + 10].copy()   # no older sample: the first
        U = self.control(Z0, X, None, Y1, alpha1)
        ob._buf[ob.n_state + 2 * ob.n_meas:] = U
        return U

    def step(self, Z0, X, Y1=None, alpha1=None) -> np.ndarray:
        """Advance the observer over one sample (with the control held since the last call) and
        return the control for the next sample.

        Parameters
        ----------
        Z0, X : array_like (3,)
            The measurement at the end of the step (the new sample).
        Y1, alpha1 : array_like (3,), float
            Collocated design only: the measured ``Y(1)`` and ``alpha(1)`` at the
            end of the step (``Y(1)`` formed with the load held during the step).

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
        n = ob.n_state
        last = ob._buf[n + 6:n + 10].copy()          # the last sample's edge terms (collocated)
        ob._load(ob.measurement(Z0, X, Y1, alpha1))   # U in the buffer: applied since the last call
        U = ob._advance(self.step_matrix)[n:]
        if self.G2 is not None:
            U = U + self.G2 @ (last if self._edge_before is None else self._edge_before)
            self._edge_before = last
        ob._buf[n + 2 * ob.n_meas:] = U
        return U

    @property
    def applied(self) -> np.ndarray:
        """The control currently held (returned by the last :meth:`step`/:meth:`initialize`)."""
        return self.observer._U_prev
