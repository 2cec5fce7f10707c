"""PlateController: the observer-based boundary controller as an FMI 2.0 co-simulation slave.

A thin pythonfmu adapter over :class:`fmu_controller.controller.PlateControllerCore`:
it registers the variables, maps them in ``do_step`` and serves vectorized
``get_real``/``set_real``. The measurements and the loads live in the exchange buffer
(:mod:`fmu_common.exchange`, indexed by value reference), which the shim's entry
library reads and writes without Python once the controller has stepped (before the
first step the loads follow the latest inputs, through Python); ``_meas`` and
``_loads`` are views of it, so the core reads the inputs where the host wrote them. The kernels are computed (or loaded from the disk
cache) in ``exit_initialization_mode``, never in ``__init__`` (the builder
instantiates the class).

Timing. The controller is a sampled-data controller. ``doStep(t, h)`` advances
its observers from ``t`` to ``t + h`` using the measurements it saw when its
outputs were last evaluated (at ``t``) and the inputs now set (at ``t + h``),
interpolated linearly in between, with the loads it last output held over the
step; the outputs after the step are the loads for ``t + h``. A master that
steps the plant first and gives the controller the plant's new outputs before
its step (Gauss-Seidel, as :mod:`cosim.master` does) applies the loads with no
delay; a Jacobi master adds one step of delay.

With ``collocated = true`` (the default, ``docs/collocated.md``) the controller
also reads the actuated-edge inputs ``act_w[j] .. act_beta_t[j]`` and forms the
outgoing wave at x = 1 with the loads it last output (the ones the plant held
while it sampled them, for a Gauss-Seidel master); with ``collocated = false``
it is the paper's design and ignores them (they are still checked for NaN/Inf).

Host calls go through :func:`fmu_common.fmi_guard.guarded` (refusals are
statuses, no reference cycle); the FMU state is serialized as plain arrays by
:mod:`fmu_common.state_bytes` (``docs/fmi_hardening.md``).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

from fmu_controller.controller import MEASUREMENTS, ControllerSettings, MeasurementError, PlateControllerCore
from fmu_controller.assigned_rates import rate_warning
from fmu_common import state_bytes
from fmu_common.exchange import FAST_GET, FAST_SET, Exchange
from fmu_common.host_steps import same_step
from fmu_common.fmi_guard import HostError, deserialize_state, guarded, serialize_state, vr_index
from fmu_common.contract import EXCHANGED, LOADS, PLATE_PARAMETER_DOC, load_build_config
from fmu_common.parameters import PlateParameters

_CONFIG = load_build_config(__file__)
NS = _CONFIG.stations
NXF = _CONFIG.field_rows

_PLATE_DOC = {name: f"design model: {doc}" for name, doc in PLATE_PARAMETER_DOC.items()}


def _shift(index: slice | np.ndarray, offset: int) -> slice | np.ndarray:
    """``index`` (from :func:`fmu_common.fmi_guard.vr_index`) moved down by ``offset``."""
    return slice(index.start - offset, index.stop - offset) if isinstance(index, slice) else index - offset


@guarded()
class PlateController(Fmi2Slave):
    """Observer-based backstepping boundary controller of the 2-D plate (Huang & Wang)."""

    #: Bounds checked when the host sets a parameter (fmu_common.fmi_guard): beyond them the
    #: kernels would take hours or overflow. Everything else (signs, ordering, N <= Ns - 2) is
    #: checked by ControllerSettings at initialization, with its own messages.
    HOST_LIMITS = {**{name: (None, 1e6) for name in ("eps", "mu1", "mu2", "a", "L", "theta", "xi")},
                   "observer_nx": (None, 2000), "kernel_dx": (1e-3, None),
                   **{f"{p}{i}": (None, 1e3) for p in ("delta", "l") for i in (1, 2, 3)}}
    #: Longest sample time (s): the exact re-discretization overflows far beyond it.
    HOST_MAX_STEP = 1.0

    author = "plate-flutter-fmu"
    description = ("Observer-based boundary flutter suppression of a 2-D elastic plate: free-edge "
                   "measurements at x = 0 and (collocated design, the default) actuated-edge measurements "
                   "act_* at x = 1 in, boundary loads U1, U2, U3 at x = 1 out (modes 0..N).")

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        defaults = ControllerSettings()     # the defaults are defined once, there
        for name in _PLATE_DOC:
            setattr(self, name, getattr(defaults.params, name))
        self.N = defaults.N
        self.delta1, self.delta2, self.delta3 = defaults.delta
        self.l1, self.l2, self.l3 = defaults.l
        self.control_enabled = defaults.control_enabled
        self.collocated = defaults.collocated
        self.x1_extrapolation = defaults.x1_extrapolation
        self.x1_extrapolation_order = defaults.x1_extrapolation_order
        self.load_ramp = defaults.load_ramp
        self.observer_nx = defaults.observer_nx
        self.kernel_dx = defaults.kernel_dx
        self.core: PlateControllerCore | None = None
        self._fields = np.zeros((3, NXF, NS))
        self._energy = 0.0
        self._diag_stale = False   # fields/energy_hat need recomputing
        self._fresh_inputs = False  # inputs set since the outputs were last evaluated
        self._time = 0.0
        self._settings: dict[str, Any] = {}  # parameters the state belongs to, fixed at initialization

        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                   initial=Fmi2Initial.exact)
        for name, doc in _PLATE_DOC.items():
            self.register_variable(Real(name, description=doc, **par))
        self.register_variable(Integer("N", description="highest controlled Fourier mode; modes 0..N "
                                       f"(0 <= N <= {NS - 2}) [-]", **par))
        for i in (1, 2, 3):
            self.register_variable(Real(f"delta{i}", description=f"assigned decay rate delta{i} > 0 of x{i} "
                                        "= (w, alpha, beta)(t,0) of each mode in the target system [1/s]",
                                        **par))
        root, x_part = ("sqrt(eps)", "sqrt(mu1)", "sqrt(mu2)"), ("w", "alpha", "beta")
        for i in (1, 2, 3):
            self.register_variable(Real(f"l{i}", description=f"observer gain L{i} > 0: the estimate of x{i} = "
                                        f"{x_part[i - 1]}(t,0), which starts at 0 and "
                                        "sets the estimated fields' level (w_hat, alpha_hat, beta_hat, energy_hat), "
                                        f"converges to the measured x{i} like exp(-L{i} t/{root[i - 1]}); the loads do "
                                        "not depend on it in either design (the law uses the measured x), so it does "
                                        "not change the closed loop (docs/observer.md, section 8) [1/s]", **par))
        self.register_variable(Boolean("control_enabled", description="true: apply the output feedback; "
                                       "false: observer runs, loads are zero (open loop) [-]", **par))
        self.register_variable(Boolean("collocated", description="true: robust design that also reads the "
                                       "actuated-edge inputs act_* (outgoing wave and alpha at x = 1 measured); "
                                       "false: the paper's design, free-edge measurements only [-]", **par))
        self.register_variable(Real("x1_extrapolation", description="collocated design: the law's measured "
                                    "outgoing wave Y(1) and alpha(1) at x = 1 are extrapolated by this fraction of "
                                    "a communication step from the last samples (x1_extrapolation_order of them), "
                                    "in [0, 1]; 0.5 centres them on the hold interval (the held load then cancels "
                                    "the reflection on average over the step), 0 holds the sample; ignored when "
                                    "collocated = false [-]", **par))
        self.register_variable(Integer("x1_extrapolation_order", description="collocated design: samples in "
                                       "the polynomial that extrapolates Y(1) and alpha(1), 1, 2 or 3; the law holds "
                                       "its mean over one step centred x1_extrapolation after the last sample; 2 is "
                                       "the linear extrapolation (default), 3 the quadratic one, which assigns more "
                                       "only with 100 observer cells or more (docs/robustness_remedies.md, section "
                                       "7); ignored when collocated = false [-]", **par))
        self.register_variable(Real("load_ramp", description="collocated design: soft start; the loads are "
                                    "multiplied by (1 - cos(pi t/T))/2 for the first T = load_ramp seconds after the "
                                    "first sample (a load step excites grid-scale plate modes that no boundary law "
                                    "removes); 0 switches it off; in [0, 60]; ignored when collocated = false [s]",
                                    **par))
        self.register_variable(Integer("observer_nx", description="cells of each mode's observer grid on "
                                       "(0,1); finer is more accurate and slower [-]", **par))
        self.register_variable(Real("kernel_dx", description="grid step of the backstepping kernels "
                                    "K, L, Phi (cached on disk) [dimensionless]", **par))

        # Real families, contiguous value references: inputs, loads, diagnostics
        self._vr_meas0 = len(self.vars)
        for k, name in enumerate(MEASUREMENTS):
            for j in range(NS):
                self.register_variable(Real(
                    f"{name}[{j + 1}]", causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                    start=0.0, description=EXCHANGED[name].description(j + 1, NS),
                    getter=lambda k=k, j=j: float(self._meas[k, j]),
                    setter=lambda v, k=k, j=j: self._set_meas(k, j, v)), nested=False)
        self._vr_loads0 = len(self.vars)
        out = dict(causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                   initial=Fmi2Initial.calculated)
        for c, fam in enumerate(LOADS):
            for j in range(NS):
                self.register_variable(Real(f"{fam}[{j + 1}]", description=EXCHANGED[fam].description(j + 1, NS),
                                            getter=lambda c=c, j=j: float(self._loads[c, j]), **out),
                                       nested=False)
        self._vr_diag0 = len(self.vars)
        self.register_variable(Real("energy_hat", description="Omega_a of the estimated state (Corollary 1: "
                                    "H1 norms of w, alpha, beta plus L2 norms of their rates) [dimensionless]",
                                    getter=lambda: self._diagnostics()[0], **out))
        for c, name in enumerate(("w", "alpha", "beta")):
            for i in range(NXF):
                for j in range(NS):
                    self.register_variable(Real(
                        f"{name}_hat[{i + 1},{j + 1}]",
                        description=f"estimated {name}(t, x_i, y_j), x_i=(i-1)/{NXF - 1}, y_j=(j-1)L/{NS - 1}",
                        getter=lambda c=c, i=i, j=j: float(self._diagnostics()[1][c, i, j]), **out),
                        nested=False)
        self._vr_end = len(self.vars)
        self._exchange = Exchange(self._vr_end)
        buf = self._exchange.values   # never replaced: the views below and the entry library share it
        self._meas = buf[self._vr_meas0:self._vr_loads0].reshape(len(MEASUREMENTS), NS)
        self._loads = buf[self._vr_loads0:self._vr_diag0].reshape(3, NS)
        self._sync_exchange()

    # ------------------------------------------------------------------ variables
    def _fmi_exchange(self) -> tuple[np.ndarray, np.ndarray]:
        """The exchange buffer's values and flags (:mod:`fmu_common.exchange`)."""
        return self._exchange.values, self._exchange.flags

    def _sync_exchange(self) -> None:
        """Flag what the buffer holds: the inputs always; once stepped, a set of an input is a
        plain store and the loads are current (before, they follow the latest inputs)."""
        stepped = self.core is not None and self.core.steps > 0
        self._exchange.mark(slice(self._vr_meas0, self._vr_loads0), FAST_GET | (FAST_SET if stepped else 0))
        self._exchange.mark(slice(self._vr_loads0, self._vr_diag0), FAST_GET if stepped else 0)

    def _set_meas(self, k: int, j: int, v: float) -> None:
        self._meas[k, j] = v
        self._fresh_inputs = True

    def _refresh_outputs(self) -> None:
        # Before the first step, outputs follow the latest inputs (the first sample).
        if self.core is not None and self._fresh_inputs and self.core.steps == 0:
            self._loads[...] = self.core.start(self._meas)
            self._diag_stale = True
            self._fresh_inputs = False

    def _diagnostics(self) -> tuple[float, np.ndarray]:
        if self.core is not None and self._diag_stale:
            self._energy = self.core.estimated_energy()
            self._fields = self.core.estimated_fields()
            self._diag_stale = False
        return self._energy, self._fields

    def get_real(self, vrs):
        v, index, lo, hi = vr_index(self, "get_real", vrs)
        if v.size == 0:
            return []
        buf = self._exchange.values
        if lo >= self._vr_meas0 and hi < self._vr_loads0:
            return buf[index].tolist()
        if lo >= self._vr_loads0:
            self._refresh_outputs()  # a MeasurementError is logged by the guard (fmi2Error)
            if hi < self._vr_diag0:
                return buf[index].tolist()
            energy, fields = self._diagnostics()
            table = np.concatenate([self._loads.ravel(), [energy], fields.ravel()])
            return table[_shift(index, self._vr_loads0)].tolist()
        return super().get_real(vrs)

    def set_real(self, vrs, values):
        v, index, lo, hi = vr_index(self, "set_real", vrs)
        if v.size and lo >= self._vr_meas0 and hi < self._vr_loads0:
            self._exchange.values[index] = values
            self._fresh_inputs = True
            return
        super().set_real(vrs, values)

    # ------------------------------------------------------------------ FMI calls
    @staticmethod
    def _plain(value: Any) -> bool | int | float:
        return value if isinstance(value, bool) else int(value) if isinstance(value, int) else float(value)

    def _controller_settings(self) -> ControllerSettings:
        params = PlateParameters(**{name: getattr(self, name) for name in _PLATE_DOC})
        return ControllerSettings(
            params=params, N=self.N, delta=(self.delta1, self.delta2, self.delta3),
            l=(self.l1, self.l2, self.l3), control_enabled=bool(self.control_enabled), stations=NS,
            field_rows=NXF, observer_nx=self.observer_nx, kernel_dx=self.kernel_dx,
            collocated=bool(self.collocated), x1_extrapolation=self.x1_extrapolation,
            x1_extrapolation_order=self.x1_extrapolation_order, load_ramp=self.load_ramp)

    def exit_initialization_mode(self) -> None:
        # Invalid parameters are refused with a message that names them (fmi2Error to the host).
        try:
            settings = self._controller_settings()
            # dt is not known before the first doStep: 1 ms (the paper's) until then
            self.core = PlateControllerCore(settings, dt=1e-3)
        except ValueError as exc:
            raise HostError(f"PlateController initialization failed: {exc}") from exc
        # what the realization assigns, from the cap map (fmu_controller/assigned_rates.py)
        warning = rate_warning(settings.delta, settings.observer_nx, settings.collocated,
                               settings.x1_extrapolation_order)
        if warning is not None:
            self.log(warning, Fmi2Status.warning)
        self._settings = {v.name: self._plain(getattr(self, v.name)) for v in self.vars.values()
                          if v.causality == Fmi2Causality.parameter}
        self._settings.update(stations=NS, field_rows=NXF)
        self._fresh_inputs = True
        self._diag_stale = True
        self._sync_exchange()

    def do_step(self, current_time: float, step_size: float) -> bool:
        core = self.core
        if core is None:
            self.log("doStep before initialization", Fmi2Status.error)
            return False
        if not (math.isfinite(step_size) and step_size > 0):
            self.log(f"doStep: step size {step_size!r} must be > 0", Fmi2Status.error)
            return False
        try:
            # A step within rounding of the sample time in use keeps its propagators, bit
            # for bit; only a real change of step re-discretizes (docs/hosts.md, section 3).
            if not same_step(step_size, core.dt):
                core.set_dt(step_size)   # exact re-discretization (cached on disk)
            loads = core.step(self._meas)
        except MeasurementError as exc:
            self.log(f"doStep at t = {current_time:.6g}: {exc}", Fmi2Status.error)
            return False
        self._loads[...] = loads
        self._fresh_inputs = False
        self._diag_stale = True
        self._time = current_time + step_size
        self._sync_exchange()
        return True

    # ------------------------------------------------------------------ FMU state
    def _get_fmu_state(self) -> state_bytes.FmuState:
        if self.core is None:
            raise HostError("getFMUstate before initialization is not supported")
        core = self.core.get_state()
        scalars = {"started": bool(core["started"]), "steps": int(core["steps"]), "fresh": bool(self._fresh_inputs),
                   "time": float(self._time)}
        arrays = {"meas": self._meas.copy(), "loads": self._loads.copy(), "core_loads": core["loads"],
                  "x": core["x"], "U": core["U"], "edge_before": core["edge_before"]}
        return state_bytes.FmuState("PlateController", dict(self._settings), scalars, arrays)

    def _set_fmu_state(self, state: Any) -> None:
        core = self.core
        if core is None:
            raise HostError("setFMUstate before initialization is not supported")
        shapes = {"meas": self._meas.shape, "loads": self._loads.shape, "core_loads": core.loads.shape,
                  "x": core.realization.state_shape, "U": core._U.shape, "edge_before": core._edge_before.shape}
        state = state_bytes.check_state(state, "PlateController", self._settings, shapes,
                                        ("started", "steps", "fresh", "time"))
        a, sc = state.arrays, state.scalars
        core.set_state({"started": sc["started"], "steps": sc["steps"], "loads": a["core_loads"],
                        "x": a["x"], "U": a["U"], "edge_before": a["edge_before"]})
        self._meas[...] = a["meas"]
        self._loads[...] = a["loads"]
        self._fresh_inputs = bool(sc["fresh"])
        self._time = float(sc["time"])
        self._diag_stale = True
        self._sync_exchange()

    _fmu_state_to_bytes = staticmethod(serialize_state)

    @staticmethod
    def _fmu_state_from_bytes(data: bytes) -> state_bytes.FmuState | None:
        return deserialize_state(data, "PlateController")
