"""The observer-based boundary controller of the whole plate: all modes, stations in and out.

This is the numerical core of the ``PlateController`` FMU (the slave only maps
variables); tests and the in-process loops use it directly.

Data flow at each sample ``t_k`` (``dt`` apart):

1. the nine free-edge measurements at the stations (``w, w_t, w_x, alpha, alpha_t,
   alpha_x, beta, beta_t, beta_x``) are projected onto the modes ``n = 0..N``
   with the station transforms (sine for w and alpha, cosine for beta);
2. each mode forms ``Z_n(0) = (w_x + sqrt(eps) w_t, alpha_x + sqrt(mu1) alpha_t,
   beta_x + sqrt(mu2) beta_t)`` and ``X_n = (w, alpha, beta)`` at x = 0 (design
   model's eps, mu1, mu2); the collocated design (``collocated=True``, the
   default; ``docs/collocated.md``) also projects the six actuated-edge
   measurements ``act_w, act_w_t, act_alpha, act_alpha_t, act_beta, act_beta_t``
   and forms the outgoing wave ``Y_n(1)`` and ``alpha_n(1)`` with the loads held
   while they were sampled;
3. its observer advances from ``t_{k-1}`` to ``t_k`` (measurements interpolated
   linearly between the two samples, the held control of the last sample as
   input) and its output-feedback law gives ``(U1, U2, U3)_n``;
4. the loads are synthesized at the stations: ``U1 = sum_{n>=1} U1_n sin``,
   ``U2 = sum_{n>=1} U2_n sin``, ``U3 = sum_{n>=0} U3_n cos`` (``eq:hatU1``).

With ``control_enabled = False`` the observers run on zero applied loads and the
outputs are zero (the open loop with estimation).
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fmu_common.blas import blas_single
from fmu_common.parameters import ParameterError, PlateParameters
from fmu_common.contract import ACTUATED_EDGE_MEASUREMENTS, EDGE_MEASUREMENTS

from .kernels import StateFeedbackDesign, feedback_gains
from .observer import MeasurementError, ModalObserver
from .observer_kernels import ObserverDesign
from .edge_extrapolation import check_order
from .output_feedback import OutputFeedback
from .projection import StationTransform
from .live_states import ModeCouplings
from .realization import make_step
from .state_feedback import StateFeedbackLaw

__all__ = ["ControllerSettings", "PlateControllerCore", "MEASUREMENTS", "MeasurementError", "plate_energy"]

#: Names (and order) of the station measurements, as the plant outputs them: the nine at
#: the free edge, then the six at the actuated edge (used by the collocated design only).
MEASUREMENTS = EDGE_MEASUREMENTS + ACTUATED_EDGE_MEASUREMENTS


def plate_energy(fields: "list", L: float) -> float:
    """``Omega_a`` of the plate whose mode ``n`` is ``fields[n]`` (ModalFields), by Parseval.

    ``w, alpha`` are sine series (no n = 0 part), ``beta`` a cosine series; over
    (0, L) ``sin^2`` and ``cos^2`` integrate to ``L/2`` and the mean to ``L``. The
    H1 norms include the y-derivatives, ``k^2`` times the modal values.
    """
    total = 0.0
    for n, f in enumerate(fields):
        k2 = (n * np.pi / L) ** 2
        sin_part = (1 + k2) * (f.w**2 + f.alpha**2) + f.w_x**2 + f.alpha_x**2 + f.w_t**2 + f.alpha_t**2
        cos_part = (1 + k2) * f.beta**2 + f.beta_x**2 + f.beta_t**2
        w_sin, w_cos = (0.0, L) if n == 0 else (L / 2, L / 2)
        total += w_sin * np.trapezoid(sin_part, f.x) + w_cos * np.trapezoid(cos_part, f.x)
    return float(total)


@dataclass(frozen=True)
class ControllerSettings:
    """Everything the controller is built from.

    Parameters
    ----------
    params : PlateParameters
        The design model (may differ from the plant's, for robustness studies).
    N : int
        Highest controlled mode; modes ``0..N`` (``N <= stations - 2``).
    delta : 3 floats > 0
        Assigned decay rates of the target system (``StateFeedbackDesign``).
    l : 3 floats > 0
        Observer gains ``L1, L2, L3`` (``ObserverDesign``).
    control_enabled : bool
        False: the observers run, the loads are zero.
    stations : int
        ``Ns``, stations on both edges.
    field_rows : int
        ``Nxf``, x positions of the estimated field outputs.
    observer_nx : int
        Cells of each mode's observer grid (``dx = 1/observer_nx``).
    kernel_dx : float
        Grid step of the controller kernels ``K, L, Phi``.
    collocated : bool
        True (default): the robust design of ``docs/collocated.md``, which also
        measures the actuated edge; False: the paper's design (free edge only).
    x1_extrapolation : float
        Collocated design: the law's measured ``Y(1)``, ``alpha(1)`` are extrapolated
        by this fraction of a sample from the last two samples (0.5: to the middle
        of the hold interval, ``docs/collocated.md`` section 5; 0: held). In [0, 1];
        the paper's design ignores it.
    x1_extrapolation_order : {1, 2, 3}
        Collocated design: samples in the polynomial those terms are extrapolated with;
        the law holds its mean over the window of one sample centred ``x1_extrapolation``
        after the last sample (:mod:`fmu_controller.edge_extrapolation`). 2 is the linear
        extrapolation, 3 the quadratic one (with ``x1_extrapolation = 0.5`` the third-order
        Adams-Bashforth weights). The default is 2: on the default 50-cell observer the two
        orders assign the same rates, on the plate and on the cap map; order 3 gains only with
        100 observer cells and plants finer than the observer (``docs/robustness_remedies.md``,
        section 7). The paper's design ignores it.
    load_ramp : float
        Collocated design: soft start [s]. The loads are multiplied by
        ``(1 - cos(pi t/T))/2`` for ``t < T`` after the first sample (and the observers
        are told the loads actually applied): a load step at t = 0 excites the plate's
        grid-scale modes, which no boundary law removes (``docs/collocated.md``,
        section 7). 0 switches it off; the paper's design ignores it.
    step_realization : {"schur", "dense"}
        How each sample step is computed: in the real Schur basis of the observers'
        propagators (default: a triangular product, half the memory traffic,
        ``docs/speed.md``) or by the dense propagators (the reference); equal to rounding.
    """

    params: PlateParameters = field(default_factory=PlateParameters)
    N: int = 3
    delta: tuple[float, float, float] = (5.0, 5.0, 5.0)
    l: tuple[float, float, float] = (5.0, 5.0, 5.0)
    control_enabled: bool = True
    stations: int = 37
    field_rows: int = 5
    observer_nx: int = 50
    kernel_dx: float = 0.01
    collocated: bool = True
    x1_extrapolation: float = 0.5
    x1_extrapolation_order: int = 2
    load_ramp: float = 0.5
    step_realization: str = "schur"

    @property
    def x1_condition(self) -> str:
        """The observer's condition at x = 1 for the design: ``"collocated"`` (measured ``Y(1)``,
        ``alpha(1)``, docs/collocated.md) or the paper's ``"corrected"`` one (docs/observer.md)."""
        return "collocated" if self.collocated else "corrected"

    def __post_init__(self) -> None:
        if not isinstance(self.params, PlateParameters):
            raise ParameterError(f"params = {self.params!r} must be a PlateParameters")
        for name, low in (("N", 0), ("stations", 3), ("field_rows", 2), ("observer_nx", 8)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < low:
                raise ParameterError(f"{name} = {v!r} must be an integer >= {low}")
            object.__setattr__(self, name, int(v))
        if self.N > self.stations - 2:
            raise ParameterError(f"N = {self.N} modes cannot be resolved on {self.stations} stations "
                                 f"(need N <= Ns - 2 = {self.stations - 2})")
        object.__setattr__(self, "delta", StateFeedbackDesign(self.delta).delta)
        object.__setattr__(self, "l", ObserverDesign(self.l).l)
        for name in ("control_enabled", "collocated"):
            v = getattr(self, name)
            if not isinstance(v, (bool, np.bool_)):
                raise ParameterError(f"{name} = {v!r} must be a bool")
            object.__setattr__(self, name, bool(v))
        if not (isinstance(self.kernel_dx, numbers.Real) and 0 < self.kernel_dx <= 0.1):
            raise ParameterError(f"kernel_dx = {self.kernel_dx!r} must be in (0, 0.1]")
        c = self.x1_extrapolation
        if isinstance(c, bool) or not (isinstance(c, numbers.Real) and 0.0 <= c <= 1.0):
            raise ParameterError(f"x1_extrapolation = {c!r} must be a number in [0, 1] (a fraction of a sample)")
        object.__setattr__(self, "x1_extrapolation", float(c))
        object.__setattr__(self, "x1_extrapolation_order", check_order(self.x1_extrapolation_order))
        r = self.load_ramp
        if isinstance(r, bool) or not (isinstance(r, numbers.Real) and 0.0 <= r <= 60.0):
            raise ParameterError(f"load_ramp = {r!r} must be a time in [0, 60] s (0: no soft start)")
        object.__setattr__(self, "load_ramp", float(r))
        if self.step_realization not in ("schur", "dense"):
            raise ParameterError(f"step_realization = {self.step_realization!r} must be 'schur' or 'dense'")


class PlateControllerCore:
    """Modal observers and output-feedback laws for modes ``0..N``, on the station grid.

    Parameters
    ----------
    settings : ControllerSettings
    dt : float
        Sample time (the FMU's communication step) [s]; the observers are
        discretized exactly for it.
    cache_dir : path, optional
        Kernel cache (see :func:`fmu_controller.kernels.feedback_gains` and
        :func:`fmu_controller.observer_kernels.observer_kernels`).
    """

    @blas_single  # one BLAS thread: the same numbers in every host (fmu_common.blas)
    def __init__(self, settings: ControllerSettings, dt: float, cache_dir: str | Path | None = None) -> None:
        if not isinstance(settings, ControllerSettings):
            raise ParameterError(f"settings = {settings!r} must be ControllerSettings")
        if not (isinstance(dt, numbers.Real) and math.isfinite(dt) and dt > 0):
            raise ParameterError(f"dt = {dt!r} must be a finite sample time > 0")
        self.settings = s = settings
        self.dt = float(dt)
        p = s.params
        self.transform = StationTransform(s.stations, p.L, s.N)
        self.root = np.sqrt([p.eps, p.mu1, p.mu2])
        sf = StateFeedbackDesign(s.delta)
        od = ObserverDesign(s.l, x1_condition=s.x1_condition)
        self.modes: list[OutputFeedback] = []
        for n in range(s.N + 1):
            ob = ModalObserver(p, n, od, nx=s.observer_nx, dt=self.dt, cache_dir=cache_dir)  # kernels: kernel_grid
            law = StateFeedbackLaw(feedback_gains(p, n, sf, dx=s.kernel_dx, cache_dir=cache_dir), ob.x)
            # the paper's design holds its estimated edge terms (no extrapolation)
            hold = (s.x1_extrapolation, s.x1_extrapolation_order) if s.collocated else (0.0, 1)
            self.modes.append(OutputFeedback.from_law(ob, law, *hold))
        # the sample before the last enters the held loads from order 3 (OutputFeedback.G2)
        self._G2 = (np.stack([m.G2 for m in self.modes])
                    if self.modes[0].G2 is not None and s.control_enabled else None)
        self.x_field = np.linspace(0.0, 1.0, s.field_rows)
        self._ramp_time = s.load_ramp if s.collocated else 0.0
        self._m = self.modes[0].observer.n_meas
        self._build_maps()
        self.reset()

    def _build_maps(self) -> None:
        # One matrix from the stacked station values (15 Ns) to the measurement y of every
        # mode (M x n_meas), and one from the modal loads (3 (N+1)) to the stations (3 Ns).
        tr, r, M, ns = self.transform, self.root, len(self.modes), self.settings.stations
        p, nm = self.settings.params, self.modes[0].observer.n_meas
        S, C = tr.sin_analysis, tr.cos_analysis   # (N+1, Ns)
        P = np.zeros((M, nm, len(MEASUREMENTS), ns))
        P[:, 0, 2], P[:, 0, 1] = S, r[0] * S     # p(0) = w_x + sqrt(eps) w_t
        P[:, 1, 5], P[:, 1, 4] = S, r[1] * S     # r(0) = alpha_x + sqrt(mu1) alpha_t
        P[:, 2, 8], P[:, 2, 7] = C, r[2] * C     # u(0) = beta_x + sqrt(mu2) beta_t
        P[:, 3, 0], P[:, 4, 3], P[:, 5, 6] = S, S, C   # X = (w, alpha, beta)(0)
        # Collocated: Y(1) and alpha(1) at x = 1 (docs/collocated.md, section 2), through the
        # x = 1 conditions w_x = alpha + U1/b, alpha_x = U2, beta_x = -alpha_y + U3, with
        # alpha_y -> k alpha_n for the sine series. The load part is added per step
        # (_y1_load) with the loads that were held while the sample was taken.
        self._y1_load = np.zeros(3)
        if nm == 10:
            K2 = float(self.modes[0].observer.model.k2(1.0))
            k = np.pi * np.arange(M) / p.L
            iw_t, ia, ia_t, ib_t = (MEASUREMENTS.index(f"act_{v}") for v in ("w_t", "alpha", "alpha_t", "beta_t"))
            P[:, 6, ia], P[:, 6, iw_t] = K2 * S, -K2 * r[0] * S       # q(1) = k2(1) (w_x - sqrt(eps) w_t)
            P[:, 7, ia_t] = -r[1] * S                                   # s(1) = alpha_x - sqrt(mu1) alpha_t
            P[:, 8, ia], P[:, 8, ib_t] = -k[:, None] * S, -r[2] * C     # v(1) = beta_x - sqrt(mu2) beta_t
            P[:, 9, ia] = S                                             # alpha(1)
            self._y1_load = np.array([K2 / p.kGh, 1.0, 1.0])
        # the paper's design reads the nine free-edge rows only (the same product as before)
        self._rows = len(MEASUREMENTS) if nm == 10 else len(EDGE_MEASUREMENTS)
        self._meas_map = P[:, :, :self._rows].reshape(M * nm, self._rows * ns)
        self._couplings = self._mode_couplings(P[:, :, :self._rows])
        Q = np.zeros((3, ns, M, 3))
        # The plant interpolates the loads linearly between stations: that turns a sampled
        # mode n into the mode times sinc^2(k h/2) (h the station spacing) plus aliases far
        # above N. Dividing by the factor makes the applied modal load the designed one;
        # uncompensated, the 0.1-0.6 % gain error leaves an imperfect cancellation at x = 1.
        g = np.sinc(np.arange(M) / (2.0 * (ns - 1))) ** 2   # np.sinc(z) = sin(pi z)/(pi z)
        # sin(0) = 0: the n = 0 parts of U1, U2 vanish at every station (eq:hatU1 sums from n = 1)
        Q[0, :, :, 0] = tr.sin_synthesis / g
        Q[1, :, :, 1] = tr.sin_synthesis / g
        Q[2, :, :, 2] = tr.cos_synthesis / g
        self._load_map = Q.reshape(3 * ns, M * 3)

    def _mode_couplings(self, P: np.ndarray) -> list[ModeCouplings]:
        """What the core adds around each mode's step (:mod:`fmu_controller.live_states`):
        the measurements the stations reach (non-zero rows of ``P``), the held loads in
        ``Y(1)`` and the order-3 term."""
        M, nm = P.shape[:2]
        y_from_U = np.zeros((nm, 3), bool)
        if nm == 10:
            y_from_U[6:9] = np.diag(self._y1_load != 0)
        out = []
        for k in range(M):
            U_from_y = np.zeros((3, nm), bool)
            if self._G2 is not None:
                U_from_y[:, 6:10] = self._G2[k] != 0
            out.append(ModeCouplings(P[k].reshape(nm, -1).any(axis=1), y_from_U, U_from_y))
        return out

    # ------------------------------------------------------------------ state
    @blas_single
    def reset(self) -> None:
        """Observers at zero, no sample seen yet, loads zero."""
        self._step = make_step(self.modes, self.settings.control_enabled, self.settings.step_realization,
                               self._couplings)
        self._U = np.zeros((len(self.modes), 3))
        self._edge_before = np.zeros((len(self.modes), 4))   # Y(1), alpha(1) of the sample before the last
        self.started = False
        self.steps = 0
        self.loads = np.zeros((3, self.settings.stations))

    @property
    def realization(self):
        """The running step (:class:`fmu_controller.realization.SchurStep` or ``DenseStep``)."""
        return self._step

    def get_state(self) -> dict:
        """A deep copy of everything that evolves (for FMU state save/restore)."""
        return {"started": self.started, "steps": self.steps, "loads": self.loads.copy(),
                "x": self._step.get_state(), "U": self._U.copy(), "edge_before": self._edge_before.copy()}

    def set_state(self, state: dict) -> None:
        x = np.array(state["x"], dtype=float)
        if x.shape != self._step.state_shape:
            raise ParameterError(f"controller state of shape {x.shape} does not fit this controller "
                                 f"({self._step.state_shape})")
        self._step.set_state(x)
        self._U = np.array(state["U"], dtype=float)
        self._edge_before = np.array(state["edge_before"], dtype=float)
        self.started = bool(state["started"])
        self.steps = int(state["steps"])
        self.loads = np.array(state["loads"], dtype=float)

    @blas_single
    def set_dt(self, dt: float) -> None:
        """Re-discretize every observer exactly for a new sample time (the state carries over)."""
        if not (isinstance(dt, numbers.Real) and math.isfinite(dt) and dt > 0):
            raise ParameterError(f"dt = {dt!r} must be a finite sample time > 0")
        s, y = self._step.observer_states(), self._step.last_sample()
        self.dt = float(dt)
        for m in self.modes:
            m.observer.discretize(self.dt, m.observer.hold)
            m._build_step()
        self._step = make_step(self.modes, self.settings.control_enabled, self.settings.step_realization,
                               self._couplings)
        self._step.load(s, y)

    # ------------------------------------------------------------------ measurements
    def modal_measurements(self, meas: np.ndarray, held: np.ndarray | None = None) -> np.ndarray:
        """The measurement ``y`` of every mode, shape ``(N+1, n_meas)``.

        ``y = [Z(0), X]`` (6 values), or ``[Z(0), X, Y(1), alpha(1)]`` (10) for
        the collocated design, whose ``Y(1)`` is formed with the modal loads
        ``held`` (``(N+1, 3)``; zero by default) that the plant held while
        ``meas`` was sampled.

        Parameters
        ----------
        meas : ndarray (15, Ns) or (9, Ns)
            Station values in the order of :data:`MEASUREMENTS`; the nine
            free-edge rows alone are enough for the paper's design.
        """
        meas = self._check(meas)
        return self._modal(meas, np.zeros((len(self.modes), 3)) if held is None else held)

    def _check(self, meas: np.ndarray) -> np.ndarray:
        """``meas`` as (15, Ns) floats, refusing a wrong shape or a NaN/Inf (named)."""
        meas = np.asarray(meas, dtype=float)
        ns, nf = self.settings.stations, len(EDGE_MEASUREMENTS)
        if meas.shape == (nf, ns) and not self.settings.collocated:
            meas = np.vstack([meas, np.zeros((len(ACTUATED_EDGE_MEASUREMENTS), ns))])
        if meas.shape != (len(MEASUREMENTS), ns):
            need = f"({len(MEASUREMENTS)}, {ns})" + ("" if self.settings.collocated else f" or ({nf}, {ns})")
            raise MeasurementError(f"measurements must have shape {need}, got {meas.shape}")
        if not np.isfinite(meas).all():
            i, j = np.argwhere(~np.isfinite(meas))[0]
            raise MeasurementError(
                f"measurement {MEASUREMENTS[i]}[{j + 1}] = {float(meas[i, j])!r} is not finite; the controller "
                "refuses it (it would turn every load into NaN)")
        return meas

    def _modal(self, meas: np.ndarray, held: np.ndarray) -> np.ndarray:
        y = (self._meas_map @ meas[:self._rows].ravel()).reshape(-1, self._m)
        if self._m == 10:
            y[:, 6:9] += held * self._y1_load   # the loads that shaped the sampled edge values
        return y

    def _synthesize(self, U: np.ndarray) -> np.ndarray:
        return (self._load_map @ U.ravel()).reshape(3, -1)

    # ------------------------------------------------------------------ running
    @blas_single
    def start(self, meas: np.ndarray) -> np.ndarray:
        """Take the first sample (observers stay as they are) and return the loads ``(3, Ns)``.

        May be called again before the first :meth:`step` (a newer first sample).
        The plant has held no load yet, so the first ``Y(1)`` is formed with zero loads.
        """
        y = self._modal(self._check(meas), np.zeros_like(self._U))
        self._step.set_sample(y)
        self._edge_before[:] = y[:, 6:10] if self._m == 10 else 0.0   # no older sample: the first
        if self.settings.control_enabled:
            s = self._step.observer_states()
            for k, md in enumerate(self.modes):
                self._U[k] = md.Gs @ s[k] + md.Gy @ y[k]
            self._U *= self.ramp(0)
        self.started = True
        self.loads = self._synthesize(self._U)
        return self.loads.copy()

    @blas_single
    def step(self, meas: np.ndarray) -> np.ndarray:
        """Advance every observer by ``dt`` to the new sample ``meas`` and return the new loads ``(3, Ns)``.

        The loads returned by the previous call (or by :meth:`start`) are the
        ones the plant held during the step (and while ``meas`` was sampled).
        A :class:`MeasurementError` leaves the controller unchanged.
        """
        meas = self._check(meas)  # validates before any state changes
        if not self.started:
            self.start(meas)
        last = self._step.last_sample()[:, 6:10] if self._G2 is not None else None
        U = self._step.step(self._modal(meas, self._U), self._U)
        if last is not None:
            U += np.einsum("kij,kj->ki", self._G2, self._edge_before)
            self._edge_before = last
        g = self.ramp(self.steps + 1)
        if g != 1.0:        # the soft start: the observers see the loads actually applied
            U *= g
        self._U = U
        self.steps += 1
        self.loads = self._synthesize(self._U)
        return self.loads.copy()

    def ramp(self, steps: int) -> float:
        """Gain of the soft start on the loads ``steps`` samples after the first (``load_ramp``)."""
        T = self._ramp_time
        t = steps * self.dt
        return 1.0 if t >= T else 0.5 * (1.0 - math.cos(math.pi * t / T))

    # ------------------------------------------------------------------ diagnostics
    @blas_single
    def modal_fields(self):
        """Each mode's estimated ModalFields (``eq:w1``) on its observer grid."""
        s, y = self._step.observer_states(), self._step.last_sample()
        return [md.observer.fields(state=s[k], u=np.concatenate([y[k], self._U[k]]))
                for k, md in enumerate(self.modes)]

    @blas_single
    def estimated_fields(self) -> np.ndarray:
        """Estimated ``w, alpha, beta`` at ``(x_i, y_j)``: shape ``(3, Nxf, Ns)``."""
        tr = self.transform
        coef = np.zeros((3, self.settings.field_rows, len(self.modes)))
        for n, f in enumerate(self.modal_fields()):
            for c, prof in enumerate((f.w, f.alpha, f.beta)):
                coef[c, :, n] = np.interp(self.x_field, f.x, prof)
        return np.stack([tr.synthesize_sine(coef[0]), tr.synthesize_sine(coef[1]),
                         tr.synthesize_cosine(coef[2])])

    @blas_single
    def estimated_energy(self) -> float:
        """``Omega_a`` of the estimate (Corollary 1), by Parseval over the modes."""
        return plate_energy(self.modal_fields(), self.settings.params.L)
