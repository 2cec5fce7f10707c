"""One sample step of every mode's observer and output-feedback law, in two realizations.

Each mode ``k`` of the controller is the discrete LTI system of
:attr:`fmu_controller.output_feedback.OutputFeedback.step_matrix`::

    s+ = Phi s + B0 y + B1 y+ + BU U          (observer, exact for the held signals)
    U+ = Gs s+ + Dp y + Dn y+                 (the law; Dp, Dn from the extrapolation)

with ``y`` the last sample, ``y+`` the new one and ``U`` the load applied during
the step. :class:`DenseStep` multiplies by the step matrix, one dense product per
mode (the reference). :class:`SchurStep` runs the same system in the real Schur
basis of ``Phi``: one triangular product per mode, half the memory, and no loss to
conditioning since the basis is orthogonal (``docs/speed.md``, section 2, which also
gives the eigenbasis that was measured and rejected).
"""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla
from scipy.linalg.blas import dtrmv as _trmv

from fmu_common.parameters import ParameterError

from .cache import cache_key, cached_arrays
from .live_states import ModeCouplings, live_states

__all__ = ["DenseStep", "SchurStep", "make_step"]


def _split(of) -> dict:
    """The blocks of ``of.step_matrix`` (layout ``[s; y_prev; y_new; U] -> [s_new; U_new]``)."""
    ob = of.observer
    n, m = ob.n_state, ob.n_meas
    S = of.step_matrix
    return {"Phi": S[:n, :n], "B0": S[:n, n:n + m], "B1": S[:n, n + m:n + 2 * m], "BU": S[:n, n + 2 * m:],
            "Gs": of.Gs, "Dp": S[n:, n:n + m] - of.Gs @ S[:n, n:n + m],
            "Dn": S[n:, n + m:n + 2 * m] - of.Gs @ S[:n, n + m:n + 2 * m]}


class _Step:
    """What both realizations share: the modes, their sizes and the state shape.

    Parameters
    ----------
    feedbacks : list of OutputFeedback
        One per mode, discretized (same ``n_state`` and ``n_meas``).
    control : bool
        False: the observers run with the applied loads, no law is evaluated.
    """

    def __init__(self, feedbacks: list, control: bool = True) -> None:
        self.feedbacks = feedbacks
        self.control = bool(control)
        ob = feedbacks[0].observer
        self.n, self.m = ob.n_state, ob.n_meas

    @property
    def state_shape(self) -> tuple[int, int]:
        """Shape of :meth:`get_state`: per mode the observer state (in the realization's
        coordinates) and the last sample."""
        return (len(self.feedbacks), self.n + self.m)


class DenseStep(_Step):
    """The dense propagators, one matrix-vector product per mode (parameters as :class:`_Step`)."""

    kind = "dense"

    def __init__(self, feedbacks: list, control: bool = True) -> None:
        super().__init__(feedbacks, control)
        # [s, y_prev, y_new, U] per mode: the step matrix's input layout
        self._buf = np.zeros((len(feedbacks), self.n + 2 * self.m + 3))

    # ------------------------------------------------------------------ state
    def load(self, s: np.ndarray, y: np.ndarray) -> None:
        """Set the observer states ``s`` ``(M, n)`` and the last sample ``y`` ``(M, m)``."""
        self._buf[:, :self.n] = s
        self.set_sample(y)

    def set_sample(self, y: np.ndarray) -> None:
        """Replace the last sample ``y`` ``(M, m)``; the observer states stay as they are."""
        self._buf[:, self.n:self.n + self.m] = y

    def observer_states(self) -> np.ndarray:
        """The observer states ``s`` ``(M, n)`` (a copy)."""
        return self._buf[:, :self.n].copy()

    def last_sample(self) -> np.ndarray:
        return self._buf[:, self.n:self.n + self.m].copy()

    def get_state(self) -> np.ndarray:
        """Everything that evolves, as one float array (exact round trip with :meth:`set_state`)."""
        return self._buf[:, :self.n + self.m].copy()

    def set_state(self, x: np.ndarray) -> None:
        self._buf[:, :self.n + self.m] = x

    # ------------------------------------------------------------------ stepping
    def step(self, y_new: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Advance every mode to the sample ``y_new`` ``(M, m)`` with the loads ``U`` ``(M, 3)``
        held; return the new loads ``(M, 3)`` (zero without control)."""
        n, m, buf = self.n, self.m, self._buf
        buf[:, n + m:n + 2 * m] = y_new
        buf[:, n + 2 * m:] = U
        U_new = np.zeros((len(self.feedbacks), 3))
        for k, of in enumerate(self.feedbacks):
            if self.control:
                out = of.step_matrix @ buf[k]
                buf[k, :n] = out[:n]
                U_new[k] = out[n:]
            else:
                buf[k, :n] = of.observer.step_matrix @ buf[k]
        buf[:, n:n + m] = y_new
        return U_new


class SchurStep(_Step):
    """The same step in the real Schur basis of each mode's propagator (module docstring).

    ``Phi = Q T Q^T`` with ``Q`` orthogonal and ``T`` upper quasi-triangular. In the
    state ``w = Q^T s``, with ``v = [y, y+, U]``, one step is::

        w+ = T w + Bw v,      Bw = Q^T [B0, B1, BU]
        U+ = (Gs Q) w+ + Dp y + Dn y+ = K T w + (K Bw + D) v,   K = Gs Q

    so that ``x = [U+ slot; w; v]`` maps to ``[U+; w+; v]`` by one upper-triangular
    matrix ``[[0, K T, K Bw + D], [0, T, Bw], [0, 0, I]]``: one BLAS ``dtrmv`` per
    mode, in place, which reads half of the dense propagator's memory. The 2x2
    bumps of ``T`` below its diagonal (complex-conjugate pairs) are added apart.
    ``Q`` is orthogonal, so nothing is lost to conditioning, unlike an eigenbasis
    (``docs/speed.md``, section 2).

    With ``couplings``, a mode whose inputs reach only some of its states
    (:mod:`fmu_controller.live_states`: mode 0's sine fields) steps those alone: its
    row of the state is ``[zero padding; U+ slot; w_live; v]``, so that ``v`` sits where
    the other modes have it and one ``dtrmv`` runs on the row from the slot on
    (``docs/speed.md`` section 8). The state's ``w`` part (:meth:`get_state`) is then the
    row's columns ``3 .. 3 + n`` whatever they hold, and ``Q`` maps it to the full
    observer state with zeros for the states no input reaches.

    Parameters
    ----------
    feedbacks, control
        As :class:`_Step`.
    couplings : list of ModeCouplings, optional
        Per mode, what the core adds around the step; None: every state is stepped.
    """

    kind = "schur"

    def __init__(self, feedbacks: list, control: bool = True, couplings: list[ModeCouplings] | None = None) -> None:
        super().__init__(feedbacks, control)
        M, n, m = len(feedbacks), self.n, self.m
        if couplings is not None and len(couplings) != M:
            raise ParameterError(f"{len(couplings)} mode couplings for {M} modes")
        self._N = 3 + n + 2 * m + 3
        self._A: list[np.ndarray] = []
        start = np.zeros(M, dtype=np.intp)          # where each mode's U+ slot is
        self._Q = np.zeros((M, n, n))
        self._sub = np.zeros((M, n - 1))            # the bumps below the diagonal of T
        for k, of in enumerate(feedbacks):
            d = _split(of)
            live = np.ones(n, bool) if couplings is None else live_states(d, couplings[k], self.control)
            A, T, Q = self._mode_matrix(d, live, of.observer._cache_dir)
            off = n - int(live.sum())                # the slot's column in the row
            start[k] = off
            self._sub[k, off:] = np.diagonal(T, -1)
            self._Q[k][np.ix_(live, np.arange(off, n))] = Q   # w columns 3 + off .. 3 + n
            self._A.append(A)
        self._x = np.zeros((M, self._N))             # rows are contiguous: dtrmv works in place
        self._u_at = (np.arange(M) * self._N + start)[:, None] + np.arange(3)
        self._rows = [self._x[k, off:] for k, off in enumerate(start)]   # what each dtrmv runs on
        self._w = self._x[:, 3:3 + n]
        self._yp = self._x[:, 3 + n:3 + n + m]
        self._yn = self._x[:, 3 + n + m:3 + n + 2 * m]
        self._u = self._x[:, 3 + n + 2 * m:]

    def _mode_matrix(self, d: dict, live: np.ndarray, cache_dir) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The mode's upper-triangular step matrix on its live states, with ``T`` and ``Q``."""
        nl, nv = int(live.sum()), 2 * self.m + 3
        Phi = d["Phi"][np.ix_(live, live)]
        T, Q = _schur(Phi, cache_dir)
        Bw = Q.T @ np.hstack([d["B0"], d["B1"], d["BU"]])[live]
        N = 3 + nl + nv
        A = np.zeros((N, N), order="F")             # dtrmv reads the upper triangle by columns
        A[3:3 + nl, 3:3 + nl] = np.triu(T)
        A[3:3 + nl, 3 + nl:] = Bw
        A[3 + nl:, 3 + nl:] = np.eye(nv)
        if self.control:
            K = d["Gs"][:, live] @ Q
            A[:3, 3:3 + nl] = K @ T
            A[:3, 3 + nl:] = K @ Bw + np.hstack([d["Dp"], d["Dn"], np.zeros((3, 3))])
        return A, T, Q

    # ------------------------------------------------------------------ state
    def load(self, s: np.ndarray, y: np.ndarray) -> None:
        self._yp[:] = y
        self._w[:] = np.matmul(np.asarray(s, dtype=float)[:, None, :], self._Q)[:, 0]

    def set_sample(self, y: np.ndarray) -> None:
        self._yp[:] = y

    def observer_states(self) -> np.ndarray:
        return np.matmul(self._Q, self._w[..., None])[..., 0]

    def last_sample(self) -> np.ndarray:
        return self._yp.copy()

    def get_state(self) -> np.ndarray:
        return np.concatenate([self._w, self._yp], axis=1)

    def set_state(self, x: np.ndarray) -> None:
        x = np.asarray(x, dtype=float)
        self._w[:] = x[:, :self.n]
        self._yp[:] = x[:, self.n:]

    # ------------------------------------------------------------------ stepping
    def step(self, y_new: np.ndarray, U: np.ndarray) -> np.ndarray:
        x, w = self._x, self._w
        self._yn[:] = y_new
        self._u[:] = U
        bump = self._sub * w[:, :-1]
        for A, row in zip(self._A, self._rows):
            _trmv(A, row, overwrite_x=1)
        w[:, 1:] += bump
        self._yp[:] = y_new
        return np.take(x, self._u_at)


def _schur(Phi: np.ndarray, cache_dir) -> tuple[np.ndarray, np.ndarray]:
    """Real Schur form ``Phi = Q T Q^T``, from the disk cache keyed by the matrix itself."""
    z = cached_arrays("schur", cache_key(np.ascontiguousarray(Phi).tobytes()),
                      lambda: dict(zip(("T", "Q"), sla.schur(Phi, output="real"))), cache_dir)[0]
    return z["T"], z["Q"]


def make_step(feedbacks: list, control: bool, kind: str,
              couplings: list[ModeCouplings] | None = None) -> DenseStep | SchurStep:
    """The realization ``kind`` ("schur" or "dense") of the modes' steps; ``couplings``
    lets the Schur realization step only the states the inputs reach (:class:`SchurStep`)."""
    if kind == "schur":
        return SchurStep(feedbacks, control, couplings)
    if kind == "dense":
        return DenseStep(feedbacks, control)
    raise ParameterError(f"step realization {kind!r} must be 'schur' or 'dense'")
