"""ElasticPlate: the 2-D plate plant as an FMI 2.0 co-simulation slave (pythonfmu 0.7).

A thin adapter: it registers the variables, validates parameters at the end of
initialization and maps inputs and outputs onto :class:`fmu_plate.plate2d.PlateModel`,
where all numerics live.

Variables (FMI structured names, 1-based; ``Ns`` stations and ``Nxf`` field rows
are fixed at build time by ``build_config.json``, see :mod:`fmu_common.contract`):

- inputs ``U1[j]``, ``U2[j]``, ``U3[j]``: boundary loads at (1, y_j), the samples at the
  stations ``y_j = (j-1) L/(Ns-1)`` of the spanwise sum they represent (or piecewise linear
  in y between them with ``trigonometric_loads = false``, :mod:`fmu_plate.station_loads`);
- outputs at the free edge (0, y_j): ``w[j]``, ``w_t[j]``, ``w_x[j]``,
  ``alpha[j]``, ``alpha_t[j]``, ``alpha_x[j]``, ``beta[j]``, ``beta_t[j]``,
  ``beta_x[j]``; at the actuated edge (1, y_j): ``act_w[j]``, ``act_w_t[j]``,
  ``act_alpha[j]``, ``act_alpha_t[j]``, ``act_beta[j]``, ``act_beta_t[j]``
  (the collocated controller's sensors); ``energy`` (Omega_a of Corollary 1), ``energy_physical`` (the
  conserved mechanical energy); fields ``w_field[i,j]``, ``alpha_field[i,j]``,
  ``beta_field[i,j]`` at ``x_i = (i-1)/(Nxf-1)``;
- parameters ``eps``, ``mu1``, ``mu2``, ``a``, ``theta``, ``xi``, ``L``, ``damping``,
  ``ic_scale``, ``dt_max``, ``load_bandwidth``, ``ic_filter_speed_tolerance``, the grid
  ``nx``, ``x_order``, ``ny_per_station``, and the Booleans ``ic_smooth`` (start from the
  smooth, compatible state), ``ic_filter`` (drop the grid's unresolved eigenmodes from the
  initial state, ``docs/plate_initial_state.md``), ``trigonometric_loads`` and ``x_splines``
  (B-splines in x instead of Lagrange elements, ``docs/model.md`` section 8).

Initialization builds the discretization (an eigen-decomposition per y-transform
block). Both edges' outputs come from one product, computed once per state (after
initialization, each step and a restored state) into the exchange buffer
(:mod:`fmu_common.exchange`), where the shim's entry library reads them with the
inputs it writes, without Python. The field outputs and the two energies are computed
on request and cached until the state changes: the fields cost more and the energies
most (they need the whole field; ``benchmarks/plant.py`` times them), so read
``energy`` at output intervals rather than every step.

The slave module name differs from the controller's (pythonfmu issue 228: FMUs in
one process share ``sys.modules``). The FMI entry points are wrapped by
:func:`fmu_common.fmi_guard.guarded` (refusals are statuses, no reference cycle) and
the FMU state is serialized by :mod:`fmu_common.state_bytes` (``docs/fmi_hardening.md``).
"""
from __future__ import annotations

from typing import Any

import numpy as np
from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from fmu_common import state_bytes
from fmu_common.exchange import FAST_GET, FAST_SET, Exchange
from fmu_common.host_steps import substeps
from fmu_common.fmi_guard import HostError, deserialize_state, guarded, serialize_state, vr_index
from fmu_common.contract import (ACTUATED_EDGE_MEASUREMENTS, EDGE_MEASUREMENTS, EXCHANGED, LOADS, PLATE_PARAMETER_DOC,
                                 field_x_grid, load_build_config)
from fmu_plate.initial import IC_FILTER_CUTOFF, SMOOTH_AMPLITUDE, InitialStateSpec
from fmu_plate.load_band import LOAD_BANDWIDTH
from fmu_plate.station_loads import TRIGONOMETRIC_LOADS
from fmu_common.parameters import ParameterError, PlateParameters
from fmu_plate.plate2d import (
    PlateError,
    PlateGrid,
    PlateModel,
    PlateState,
)

CONFIG = load_build_config(__file__)
NS = CONFIG.stations
NXF = CONFIG.field_rows

_DEFAULT_PARAMS = PlateParameters()
_DEFAULT_GRID = PlateGrid(stations=NS)
_DEFAULT_IC = InitialStateSpec()

#: Real parameters: name -> (default, description).
REAL_PARAMETERS: dict[str, tuple[float, str]] = {
    **{name: (getattr(_DEFAULT_PARAMS, name), doc) for name, doc in PLATE_PARAMETER_DOC.items()},
    "damping": (0.0, "Kelvin-Voigt structural damping: adds damping*K to the velocity matrix; a mode "
                "of frequency omega decays at about damping*omega^2/2 (s, >= 0; 0 = the paper's plate)"),
    "ic_scale": (_DEFAULT_IC.scale, "scale of the initial state: the paper's modal state (w, alpha: n=1..3, "
                 "beta: n=0..3), or the smooth one if ic_smooth; 0 starts from rest (dimensionless)"),
    "dt_max": (1e-3, "longest internal trapezoidal step; longer communication steps are split into "
               "equal sub-steps (s, > 0)"),
    "load_bandwidth": (LOAD_BANDWIDTH, "the boundary loads drive only the plate's eigenmodes up to this "
                       "frequency; the modes above it keep the open plate's dynamics (growth at most "
                       "0.0095 /s). A sampled loop cannot cancel content above its bandwidth, and the "
                       "collocated law with one or two communication steps of delay (Jacobi hosts such "
                       "as libcosim) drives the finer plates' edge modes above a few hundred rad/s "
                       "unstable; 300 is stable with up to two steps of delay at 1 ms on every plate "
                       "measured (docs/collocated.md, section 9.7). 1e9 drives every mode (rad/s, > 0)"),
    "ic_filter_speed_tolerance": (_DEFAULT_IC.filter_speed_tolerance, "with ic_filter, also remove from the initial state the "
                                  "eigenmodes that the grid carries at the wrong speed: per spanwise mode and "
                                  "field, every mode from the first x-wavenumber rank whose discrete group "
                                  "velocity, judged without flow and damping, is off the continuum Timoshenko "
                                  "plate's by more than this fraction of the wave speed (from rank 11 of ranks "
                                  "0..32 on the default grid, at every flow speed). Those modes "
                                  "are 1 to 39 % off; kept, they hold the closed loop near 2.6e-6 E(0) at t = 10 "
                                  "instead of 5.2e-7 (delta = 1, docs/plate_initial_state.md, section 9); "
                                  "1e9 keeps every speed, leaving the wavenumber cutoff alone (fraction, > 0)"),
}

#: Integer grid parameters: name -> (default, description).
INTEGER_PARAMETERS: dict[str, tuple[int, str]] = {
    "nx": (_DEFAULT_GRID.nx, "number of finite elements in x (chordwise) (count)"),
    "x_order": (_DEFAULT_GRID.x_order, "polynomial order of the x elements, 1..6 (count)"),
    "ny_per_station": (_DEFAULT_GRID.ny_per_station, "linear finite elements in y per station interval; "
                       "ny = ny_per_station*(Ns-1) (count)"),
}

#: Boolean parameters: name -> (default, description). The defaults are InitialStateSpec's.
BOOLEAN_PARAMETERS: dict[str, tuple[bool, str]] = {
    "ic_smooth": (_DEFAULT_IC.smooth, f"start from the smooth state that meets every boundary condition, "
                  f"alpha = {SMOOTH_AMPLITUDE} cos(pi x) sin(pi y/L), w = ({SMOOTH_AMPLITUDE}/pi) sin(pi x) "
                  f"sin(pi y/L) + {SMOOTH_AMPLITUDE} sin(pi y/L), beta = -({SMOOTH_AMPLITUDE}/L) sin(pi x) "
                  "cos(pi y/L), zero velocities, times ic_scale, instead of the paper's (Boolean)"),
    "ic_filter": (_DEFAULT_IC.filter_cutoff is not None, f"remove from the initial state the eigenmodes whose "
                  f"x-wavenumber exceeds {IC_FILTER_CUTOFF} pi nx x_order (pi (nx + x_order - 1) with x_splines; "
                  "the grid's outlier branches, which "
                  "it does not resolve), those the grid carries at the wrong speed (ic_filter_speed_tolerance) "
                  "and those above load_bandwidth, which the loads do not reach: on the paper's state and the "
                  "default grid that keeps ranks 0..10 of 33 per field and spanwise mode and removes 1.8 % of "
                  "the mechanical energy (Omega_a changes by 2.0 %); without it that content stays, about 9e-3 "
                  "E(0) at t = 10 in the closed loop, since the part above load_bandwidth is never driven "
                  "(docs/plate_initial_state.md, sections 5 and 9); false keeps the raw sampled state (Boolean)"),
    "trigonometric_loads": (TRIGONOMETRIC_LOADS, "spread the station loads over y as the trigonometric sum "
                            "the stations represent (sines n = 1..Ns-2 for U1, U2, cosines n = 0..Ns-1 for "
                            "U3), so that a load pattern of spanwise mode n loads that mode only; false "
                            "interpolates piecewise linearly between the stations, "
                            "which also loads the aliases 2(Ns-1) -+ n that the stations sample as mode n "
                            "(docs/plate_initial_state.md, sections 8.3 and 9) (Boolean)"),
    "x_splines": (_DEFAULT_GRID.x_basis == "spline", "discretize x by maximally smooth B-splines of degree "
                  "x_order on nx knot spans (nx + x_order unknowns per field, C^(x_order-1)) instead of "
                  "Lagrange elements of order x_order on nx elements; degree 3 on 30 spans has the default "
                  "grid's 33 unknowns and no optical branch: the closed loop from the filtered paper state "
                  "reaches E(10)/E(0) = 4.4e-9 instead of 1.6e-8 at delta = 5; degree 4 has an edge mode pair "
                  "inside the load band and is worse (docs/model.md, section 8) (Boolean)"),
}

# value kinds of the real buffer (_EDGE: both edges' measurements, computed together once per state)
_PAR, _IN, _EDGE, _ENERGY, _FIELD = range(5)
#: Most internal sub-steps one doStep may take: a host's huge step is refused, not run for hours.
MAX_SUBSTEPS = 100_000


@guarded(host_errors=(PlateError,))
class ElasticPlate(Fmi2Slave):
    """The 2-D elastic plate (paper ``eq_2dwave``) under boundary control at x = 1."""

    author = "plate-flutter-fmu"
    description = ("2-D elastic plate with piston-theory flow (Huang & Wang), Galerkin FEM with an "
                   "exact trapezoidal (Newmark average-acceleration) stepper; boundary loads at x = 1, "
                   "measurements at the free edge x = 0")
    version = "0.1.0"
    # No step size: a host's longer communication steps are split internally into
    # dt_max sub-steps, so the accuracy does not depend on the host's choice.
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0)
    #: Bounds checked when the host sets a parameter (fmu_common.fmi_guard): beyond them an
    #: initialization would take hours or the memory of the machine.
    HOST_LIMITS = {"nx": (1, 64), "x_order": (1, 6), "ny_per_station": (1, 16), "dt_max": (1e-7, 1.0)}

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        # Cheap on purpose: the builder instantiates this class; the
        # discretization is built in exit_initialization_mode.
        self._model: PlateModel | None = None
        self._state: PlateState | None = None
        self._settings: dict[str, Any] = {}  # parameters the state belongs to, fixed at initialization
        self._start_time = 0.0
        self._kind: list[int] = []
        self._values: list[float] = []
        self._names: dict[str, int] = {}
        for name, default in INTEGER_PARAMETERS.items():
            setattr(self, name, int(default[0]))
        for name, default in BOOLEAN_PARAMETERS.items():
            setattr(self, name, bool(default[0]))
        for name, (default, desc) in REAL_PARAMETERS.items():
            self._add(Real(name, description=desc, causality=Fmi2Causality.parameter,
                           variability=Fmi2Variability.fixed, initial=Fmi2Initial.exact), _PAR, default)
        for name, (default, desc) in INTEGER_PARAMETERS.items():
            self.register_variable(Integer(name, description=desc, causality=Fmi2Causality.parameter,
                                           variability=Fmi2Variability.fixed, initial=Fmi2Initial.exact),
                                   nested=False)
            self._kind.append(-1)  # keep the real buffer indexed by value reference
            self._values.append(0.0)
        for name, (default, desc) in BOOLEAN_PARAMETERS.items():
            self.register_variable(Boolean(name, description=desc, causality=Fmi2Causality.parameter,
                                           variability=Fmi2Variability.fixed, initial=Fmi2Initial.exact),
                                   nested=False)
            self._kind.append(-1)
            self._values.append(0.0)
        for fam in LOADS:
            for j in range(1, NS + 1):
                self._add(Real(f"{fam}[{j}]", description=EXCHANGED[fam].description(j, NS),
                               causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                               start=0.0), _IN, 0.0)  # FMI 2.0 allows no `initial` on inputs (docs/hosts.md)
        out = dict(causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                   initial=Fmi2Initial.calculated)
        for fam in EDGE_MEASUREMENTS + ACTUATED_EDGE_MEASUREMENTS:   # PlateModel.edge_measurements order
            for j in range(1, NS + 1):
                self._add(Real(f"{fam}[{j}]", description=EXCHANGED[fam].description(j, NS), **out), _EDGE)
        self._add(Real("energy", description="Omega_a of Corollary 1: |w|_H1^2+|alpha|_H1^2+|beta|_H1^2"
                       "+|w_t|^2+|alpha_t|^2+|beta_t|^2 over the plate, H1 = L2 plus gradient "
                       "(dimensionless; not conserved by the dynamics)", **out), _ENERGY)
        self._add(Real("energy_physical", description="mechanical energy 1/2 int a w_t^2 + mu1 alpha_t^2 "
                       "+ mu2 beta_t^2 + (a/eps)[(w_x-alpha)^2+(w_y-beta)^2] + alpha_x^2 + beta_y^2 "
                       "+ (alpha_y+beta_x)^2; conserved when theta = xi = damping = 0 and U = 0 "
                       "(dimensionless)", **out), _ENERGY)
        xf = field_x_grid(NXF)
        for fam, unit in (("w", "dimensionless"), ("alpha", "rad"), ("beta", "rad")):
            for i in range(1, NXF + 1):
                for j in range(1, NS + 1):
                    self._add(Real(f"{fam}_field[{i},{j}]", description=f"{fam} at x_{i} = {xf[i - 1]:.6g}, "
                                   f"station y_{j} = ({j}-1) L/({NS}-1) ({unit})", **out), _FIELD)
        self._kind_arr = np.asarray(self._kind)
        self._exchange = Exchange(len(self._values))
        self._buf = self._exchange.values   # the real values by value reference, never replaced
        self._buf[:] = self._values
        self._in_vr = np.flatnonzero(self._kind_arr == _IN)  # U1[1..Ns], U2[..], U3[..]
        self._in_index = slice(int(self._in_vr[0]), int(self._in_vr[-1]) + 1)
        assert np.array_equal(self._in_vr, np.arange(self._in_index.start, self._in_index.stop))
        self._edge_vr = np.flatnonzero(self._kind_arr == _EDGE)
        self._meas_index = slice(int(self._edge_vr[0]), int(self._edge_vr[-1]) + 1)
        assert np.array_equal(self._edge_vr, np.arange(self._meas_index.start, self._meas_index.stop))
        self._energy_vr = np.flatnonzero(self._kind_arr == _ENERGY)
        self._field_vr = np.flatnonzero(self._kind_arr == _FIELD)
        self._exchange.mark(self._in_index, FAST_SET | FAST_GET)   # inputs: stored as given (do_step checks)
        self._exchange.mark(self._meas_index, FAST_GET)            # edge outputs: current for every state
        self._stale = {_ENERGY: True, _FIELD: True}
        self._xf = xf

    # ------------------------------------------------------------------ registration
    def _add(self, var: Real, kind: int, value: float = 0.0) -> None:
        vr = len(self._kind)
        # Getter/setter for pythonfmu's own per-variable paths (start values at
        # build time, default state handling); the FMI calls use get_real/set_real.
        var.getter = lambda vr=vr: float(self.get_real([vr])[0])
        if kind in (_PAR, _IN):
            var.setter = lambda v, vr=vr: self.set_real([vr], [v])
        self.register_variable(var, nested=False)
        assert var.value_reference == vr
        self._kind.append(kind)
        self._values.append(float(value))
        self._names[var.name] = vr

    # ------------------------------------------------------------------ FMI
    def setup_experiment(self, start_time: float, stop_time: float | None = None, tolerance: float | None = None) -> None:
        self._start_time = float(start_time)

    def exit_initialization_mode(self) -> None:
        values = {name: float(self._buf[self._names[name]]) for name in REAL_PARAMETERS}
        try:
            params = PlateParameters(**{k: values[k] for k in ("eps", "mu1", "mu2", "a", "theta", "xi", "L")})
            grid = PlateGrid(nx=self.nx, x_order=self.x_order, ny_per_station=self.ny_per_station, stations=NS,
                             x_basis="spline" if self.x_splines else "lagrange")
            # damping and dt_max are checked by PlateModel, ic_scale by InitialStateSpec (once each)
            spec = InitialStateSpec(scale=values["ic_scale"], smooth=self.ic_smooth,
                                    filter_cutoff=IC_FILTER_CUTOFF if self.ic_filter else None,
                                    filter_speed_tolerance=values["ic_filter_speed_tolerance"])
            model = PlateModel(params, grid, damping=values["damping"], dt_max=values["dt_max"],
                               load_bandwidth=values["load_bandwidth"], trigonometric_loads=self.trigonometric_loads)
            state = model.initial_state_from_spec(spec, t0=self._start_time)
        except (ParameterError, PlateError) as exc:  # logged by the guard, fmi2Error
            raise HostError(f"ElasticPlate initialization failed: {exc}") from exc
        if self.x_splines and self.x_order >= 4:
            self.log(f"x_splines with x_order = {self.x_order}: the splines' edge mode pair lies inside the "
                     "load band, where the loads drive it (degree 4 on 29 spans: E(10)/E(0) = 1.6e-6 at delta = 5 "
                     "against 4.4e-9 with degree 3, docs/model.md section 8); use x_order = 3", Fmi2Status.warning)
        self._model = model
        self._settings = {**values, **{name: int(getattr(self, name)) for name in INTEGER_PARAMETERS},
                          "x_splines": bool(self.x_splines),   # the meaning of the modal state
                          "stations": NS, "field_rows": NXF}
        self._new_state(state)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._model is None or self._state is None:
            self.log("doStep before initialization", Fmi2Status.error)
            return False
        if abs(current_time - self._state.t) > 0.5 * abs(step_size) + 1e-12:
            self.log(f"doStep at t = {current_time!r}, but the plate is at t = {self._state.t!r}; step refused",
                     Fmi2Status.discard)
            return False
        if substeps(step_size, self._model.dt_max)[0] > MAX_SUBSTEPS:  # the core's split (docs/hosts.md)
            self.log(f"doStep of {step_size!r} s needs more than {MAX_SUBSTEPS} sub-steps of dt_max = "
                     f"{self._model.dt_max!r} s; step refused", Fmi2Status.error)
            return False
        u = self._buf[self._in_index]
        try:
            new = self._model.step(PlateState(float(current_time), self._state.z), step_size,
                                   u[:NS], u[NS : 2 * NS], u[2 * NS :])
        except PlateError as exc:  # NaN/Inf input, bad step size, blow-up: state unchanged
            self.log(f"ElasticPlate doStep from t = {current_time:.9g} failed: {exc}", Fmi2Status.discard)
            return False
        self._new_state(new)
        return True

    # ------------------------------------------------------------------ vectorized access
    def _new_state(self, state: PlateState) -> None:
        """Take ``state``: its edge outputs into the buffer, the other outputs stale."""
        assert self._model is not None
        self._state = state
        self._buf[self._meas_index] = self._model.edge_measurements(state).ravel()
        for k in self._stale:
            self._stale[k] = True

    def _fmi_exchange(self) -> tuple[np.ndarray, np.ndarray]:
        """The exchange buffer's values and flags (:mod:`fmu_common.exchange`)."""
        return self._exchange.values, self._exchange.flags

    def _refresh(self, kind: int) -> None:
        model, state = self._model, self._state
        if model is None or state is None:
            self._buf[self._vr_of(kind)] = 0.0  # before initialization: nothing computed yet
            return
        if kind == _ENERGY:
            self._buf[self._energy_vr] = model.energies(state)
        elif kind == _FIELD:
            fields = model.field_outputs(state, self._xf)
            self._buf[self._field_vr] = np.concatenate([f.ravel() for f in fields])
        self._stale[kind] = False

    def _vr_of(self, kind: int) -> np.ndarray:
        return {_ENERGY: self._energy_vr, _FIELD: self._field_vr}[kind]

    def get_real(self, vrs: list[int]) -> list[float]:
        v, index, lo, hi = vr_index(self, "get_real", vrs)
        if v.size == 0:
            return []
        if lo < 0 or hi >= self._kind_arr.size:
            raise ValueError(f"value reference out of range: {vrs}")
        kinds = self._kind_arr[index]
        if kinds.min() < 0:
            raise TypeError(f"value reference {int(v[kinds < 0][0])} is not of type Real")
        for kind, stale in self._stale.items():
            if stale and (kinds == kind).any():
                self._refresh(kind)
        return self._buf[index].tolist()

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        v, index, lo, hi = vr_index(self, "set_real", vrs)
        if v.size == 0:
            return
        kinds = self._kind_arr[index]
        bad = (kinds != _IN) & ((kinds != _PAR) | (self._model is not None))
        if bad.any():
            name = self.vars[int(v[bad][0])].name
            raise ValueError(f"{name} cannot be set now (only inputs, and parameters before the end of "
                             "initialization, are settable)")
        # NaN/Inf inputs are stored as given and refused by do_step, so that the
        # failure is reported by the step (fmi2Discard) with the state unchanged.
        self._buf[index] = values

    # ------------------------------------------------------------------ FMU state
    def _get_fmu_state(self) -> state_bytes.FmuState:
        if self._state is None:
            raise HostError("getFMUstate before initialization is not supported")
        return state_bytes.FmuState("ElasticPlate", dict(self._settings), {"t": float(self._state.t)},
                                    {"z": self._state.z.copy(), "inputs": self._buf[self._in_vr].copy()})

    def _set_fmu_state(self, state: Any) -> None:
        if self._model is None:
            raise HostError("setFMUstate before initialization is not supported")
        shapes = {"z": self._model.rest_state().z.shape, "inputs": self._in_vr.shape}
        state = state_bytes.check_state(state, "ElasticPlate", self._settings, shapes, ("t",))
        # copies: a saved state can be restored many times
        self._buf[self._in_vr] = state.arrays["inputs"]
        self._new_state(PlateState(float(state.scalars["t"]), np.array(state.arrays["z"], dtype=complex)))

    _fmu_state_to_bytes = staticmethod(serialize_state)

    @staticmethod
    def _fmu_state_from_bytes(data: bytes) -> state_bytes.FmuState | None:
        return deserialize_state(data, "ElasticPlate")
