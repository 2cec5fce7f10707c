"""A fixed-step co-simulation master for two FMI 2.0 co-simulation FMUs (fmpy).

The two FMUs are called the *plant* (first) and the *controller* (second); the
master itself knows nothing about plates. Every output of one FMU is connected to
the input of the same name in the other, and every input must have such a source.

Ordering (Gauss-Seidel, the default, plant first). With communication points
``t_k = start + k h``::

    plant.doStep(t_k, h)           # plant inputs hold u_k over [t_k, t_k+1]
    y_k+1 = plant outputs          # one fmi2GetReal
    controller inputs := y_k+1     # one fmi2SetReal
    controller.doStep(t_k, h)      # controller sees y_k+1 over its step
    u_k+1 = controller outputs     # one fmi2GetReal
    plant inputs := u_k+1          # one fmi2SetReal

so the control applied on ``[t_k+1, t_k+2]`` is computed from the plant's output
at the same instant ``t_k+1``. With ``ordering="jacobi"`` both FMUs step from
``t_k`` on the values exchanged at ``t_k`` (the controller output then lags the
plant output by one step). At ``t_0``, after both FMUs leave initialization mode,
plant outputs go to the controller, then controller outputs to the plant.

Only Real, Integer and Boolean variables are exchanged; values of one type go in
one vectorized get and one set call per FMU and step, with value-reference arrays
prepared once. Results record Real variables (default: all Real outputs).

An *exchange hook* (``exchange_hook=``) sees the Real values on their way from one
FMU to the other and may change them in place: measurement noise, saturation, a
delay. It is called as ``hook(direction, t, values)`` at every exchange, the one at
``t_0`` included, with ``direction`` :data:`TO_CONTROLLER` or :data:`TO_PLANT`, ``t``
the communication point and ``values`` a float array in the order of
:meth:`CoSimulation.exchanged_names`. What is recorded are the outputs as the FMUs
produced them, before the hook.

Command line::

    python -m cosim.master PLANT.fmu CONTROLLER.fmu --stop 10 --step 0.001 \\
        --set plant.theta=0.057 --set controller.delta1=2 --out results.npz
"""
from __future__ import annotations

import argparse
import collections
import ctypes
import difflib
import io
import itertools
import json
import math
import shutil
import sys
import time as _time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

from .results import CosimResult, collapse_names

__all__ = [
    "FmuWarning",
    "TO_CONTROLLER",
    "TO_PLANT",
    "ExchangeHook",
    "CosimError",
    "CosimResult",
    "CosimState",
    "CoSimulation",
    "run_cosimulation",
    "main",
]

_STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
_TYPES = ("Real", "Integer", "Boolean")
#: Directions of the exchange hook: the plant's outputs to the controller, and back.
TO_CONTROLLER = "plant->controller"
TO_PLANT = "controller->plant"
#: ``hook(direction, t, values)``: may change ``values`` (the Real values in transit) in place.
ExchangeHook = Callable[[str, float, np.ndarray], None]
#: One communication step, per ordering: the master's operations in the order it calls them
#: (see :meth:`CoSimulation._operations`).
_ORDER = {
    "gauss-seidel": ("plant step", "plant outputs", "to controller", "controller step", "controller outputs",
                     "to plant"),
    "jacobi": ("plant step", "controller step", "plant outputs", "controller outputs", "to controller",
               "to plant"),
}
_ORDERINGS = tuple(_ORDER)


# =========================================================================== errors
class FmuWarning(UserWarning):
    """A warning an FMU logged during initialization (fmi2Warning), passed on by the master."""


class CosimError(RuntimeError):
    """A co-simulation failed: bad setup, or an FMI call that did not succeed.

    Attributes
    ----------
    fmu : str or None
        Label of the FMU that failed (``"plant"`` or ``"controller"``).
    time : float or None
        Communication point at which it failed.
    function : str or None
        The FMI function, e.g. ``"fmi2DoStep"``.
    status : str or None
        FMI status name (``"discard"``, ``"error"``, ``"fatal"``).
    log : list of str
        The FMU's last log messages.
    """

    def __init__(self, message: str, *, fmu: str | None = None, time: float | None = None,
                 function: str | None = None, status: str | None = None,
                 log: Sequence[str] = ()) -> None:
        super().__init__(message)
        self.fmu = fmu
        self.time = time
        self.function = function
        self.status = status
        self.log = list(log)


# =========================================================================== FMU logging
# fmpy's native logger proxy (which formats printf-style messages) forwards every
# message to ONE global Python callback, the one registered last, whatever the
# callbacks struct. So all instances share one never-freed callback that routes a
# message by the componentEnvironment pointer each instance was created with;
# messages of FMUs not created here (fmpy's default callbacks) are printed as fmpy
# prints them. fmpy.simulate_fmu(logger=...) points that global target at a callback
# it frees on return, so the target is set again whenever the master starts stepping.
_LOG_SINKS: dict[int, collections.deque] = {}
_ENV_IDS = itertools.count(1)


def _route_log(env, instance, status, category, message) -> None:  # noqa: ANN001 - C callback
    try:
        label = _STATUS[status].upper() if 0 <= status < len(_STATUS) else str(status)
        msg = message.decode("utf-8", "replace") if message else ""
        sink = _LOG_SINKS.get(env or 0)
        if sink is None:
            print(f"[{label}] {msg}")
            return
        cat = category.decode("utf-8", "replace") if category else ""
        sink.append(f"[{label}] {cat}: {msg}" if cat else f"[{label}] {msg}")
    except Exception:  # noqa: BLE001 - never raise into C
        pass


_LOG_CALLBACK = fmi2CallbackLoggerTYPE(_route_log)
_CALLBACKS: dict[int, fmi2CallbackFunctions] = {}


def _arm_logger() -> None:
    """Point fmpy's native logger proxy at the master's router again."""
    try:
        from fmpy.logging import addLoggerProxy
    except Exception:  # noqa: BLE001 - no proxy: messages arrive unformatted, directly
        return
    scratch = fmi2CallbackFunctions()
    scratch.logger = _LOG_CALLBACK
    addLoggerProxy(ctypes.byref(scratch))


def _callbacks(env: int) -> fmi2CallbackFunctions:
    """A callbacks struct whose logger routes to ``_LOG_SINKS[env]`` (kept alive forever)."""
    cb = fmi2CallbackFunctions()
    cb.logger = _LOG_CALLBACK
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    cb.componentEnvironment = env
    try:
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(ctypes.byref(cb))  # sets the global target to _LOG_CALLBACK again
    except Exception:  # noqa: BLE001 - messages then arrive unformatted
        pass
    _CALLBACKS[env] = cb  # an FMU may keep the pointer until it is freed: never release
    return cb


# =========================================================================== one FMU
class _Fmu:
    """Thin adapter around :class:`fmpy.fmi2.FMU2Slave`: variables, logger, lifecycle."""

    def __init__(self, label: str, path: str | Path, log_size: int = 20) -> None:
        self.label = label
        self.path = Path(path)
        if not self.path.is_file():
            raise CosimError(f"{label}: FMU file {self.path} does not exist", fmu=label)
        try:
            self.md = read_model_description(str(self.path))
        except Exception as exc:  # noqa: BLE001 - fmpy raises plain exceptions
            raise CosimError(f"{label}: cannot read {self.path}: {exc}", fmu=label) from exc
        if self.md.fmiVersion != "2.0" or self.md.coSimulation is None:
            raise CosimError(f"{label}: {self.path.name} is not an FMI 2.0 co-simulation FMU "
                             f"(fmiVersion {self.md.fmiVersion})", fmu=label)
        self.identifier = self.md.coSimulation.modelIdentifier
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.log: collections.deque[str] = collections.deque(maxlen=log_size)
        self.slave = None
        self.unzip: str | None = None
        self.initialized = False
        self.fatal = False
        self.step_time = 0.0  # s spent in fmi2DoStep
        self.exchange_time = 0.0  # s spent in fmi2Get*/fmi2Set* of the exchange

    # ----------------------------------------------------------------- variables
    def names(self, causality: str, types: Sequence[str] = _TYPES) -> list[str]:
        return [v.name for v in self.md.modelVariables if v.causality == causality and v.type in types]

    def vr(self, name: str) -> int:
        return self.vars[name].valueReference

    # ----------------------------------------------------------------- lifecycle
    def open(self) -> None:
        """Extract, load and instantiate the FMU with a logger that keeps the last messages."""
        self.unzip = extract(str(self.path))
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzip,
                               modelIdentifier=self.identifier, instanceName=self.label)
        self._env = next(_ENV_IDS)
        _LOG_SINKS[self._env] = self.log
        self.slave.instantiate(callbacks=_callbacks(self._env), loggingOn=True)

    def close(self) -> None:
        """Terminate (when initialized and healthy) and free the instance; remove the extraction."""
        try:
            if self.slave is not None and self.slave.component is None:
                self.slave.freeLibrary()  # instantiation failed: nothing to free
            elif self.slave is not None and not self.fatal:
                if self.initialized:
                    try:
                        self.slave.terminate()
                    except Exception:  # noqa: BLE001 - an instance in error cannot terminate
                        pass
                self.slave.freeInstance()
        finally:
            self.slave = None
            self.initialized = False
            _LOG_SINKS.pop(getattr(self, "_env", None), None)
            if self.unzip is not None:
                shutil.rmtree(self.unzip, ignore_errors=True)
                self.unzip = None

    def error(self, function: str, t: float | None, exc: BaseException,
              step: float | None = None) -> CosimError:
        """A :class:`CosimError` for a failed FMI call, with the FMU's last log messages.

        ``t`` is the communication point of the call; for ``fmi2DoStep`` the start
        of the step, whose size is ``step``.
        """
        status_code = getattr(exc, "status", None)
        status = _STATUS[status_code] if isinstance(status_code, int) and 0 <= status_code < 6 else None
        if status == "fatal":
            self.fatal = True
        if t is None:
            when = ""
        elif step is not None:
            when = f" at t = {t:.9g} s (step to {t + step:.9g} s)"
        else:
            when = f" at t = {t:.9g} s"
        why = f"status {status_code} ({status})" if status else str(exc)
        log = list(self.log)
        msg = (f"{self.label} FMU {self.identifier} ({self.path.name}) failed in {function}{when}: "
               f"{why}")
        msg += ("; its last log messages:\n  " + "\n  ".join(m.replace("\n", "\n    ") for m in log)) if log else \
            "; it logged nothing"
        return CosimError(msg, fmu=self.label, time=t, function=function, status=status, log=log)


# =========================================================================== state
@dataclass
class CosimState:
    """A saved co-simulation state (see :meth:`CoSimulation.get_state`).

    Holds each FMU's FMI state (pointers owned by the FMU instances, or bytes once
    serialized), the master's step counter and the values last exchanged.
    """

    step_index: int
    time: float
    fmu_states: dict[str, Any]
    buffers: dict[str, dict[str, np.ndarray]]


# =========================================================================== the master
class CoSimulation:
    """A fixed-step co-simulation of two connected FMUs.

    Prefer :func:`run_cosimulation` for a plain run. This class adds stepwise
    control and FMU state save/restore::

        with CoSimulation("ElasticPlate.fmu", "PlateController.fmu", stop=10.0) as sim:
            sim.advance(until=5.0)
            saved = sim.get_state()
            sim.advance()                 # to stop
            sim.set_state(saved)          # back to t = 5, recording rewound too
            result = sim.result()

    Parameters
    ----------
    plant_fmu, controller_fmu : str or pathlib.Path
        The two FMUs (labels ``"plant"`` and ``"controller"``).
    start, stop, step : float
        Start and stop time and the fixed communication step, s. ``stop - start``
        must be a whole number of steps.
    plant_start_values, controller_start_values : mapping, optional
        Variable name to value (Real, Integer or Boolean; strings are parsed
        according to the variable's type), set before initialization.
    record : sequence of str, optional
        Real variables to record: a name, or ``"plant.name"`` / ``"controller.name"``
        to pick the FMU. An unqualified name means the output of that name, else
        the only FMU that has it. Default: every Real output of both FMUs.
    record_every : int
        Record every k-th communication point; ``t_0`` and the stop time are
        always recorded.
    ordering : {"gauss-seidel", "jacobi"}
        Step ordering, see the module documentation.
    progress : bool or None
        Show a progress bar (tqdm) on stderr; None: only when stderr is a terminal.
    exchange_hook : callable, optional
        ``hook(direction, t, values)``, called at every exchange with the Real
        values about to be set as the receiving FMU's inputs (module documentation);
        it may also be assigned to the attribute of that name before :meth:`open`.
        Its time counts as exchange time of the receiving FMU.
    """

    def __init__(
        self,
        plant_fmu: str | Path,
        controller_fmu: str | Path,
        start: float = 0.0,
        stop: float = 10.0,
        step: float = 1e-3,
        plant_start_values: Mapping[str, Any] | None = None,
        controller_start_values: Mapping[str, Any] | None = None,
        record: Sequence[str] | None = None,
        record_every: int = 1,
        ordering: str = "gauss-seidel",
        progress: bool | None = None,
        exchange_hook: ExchangeHook | None = None,
    ) -> None:
        if ordering not in _ORDERINGS:
            raise ValueError(f"ordering = {ordering!r}: use one of {', '.join(_ORDERINGS)}")
        if not (math.isfinite(step) and step > 0):
            raise ValueError(f"step = {step!r} must be a positive number")
        n = round((stop - start) / step)
        if n < 1 or abs(n * step - (stop - start)) > 1e-9 * max(1.0, abs(stop - start)):
            raise ValueError(f"stop - start = {stop - start!r} must be a positive whole number of "
                             f"steps of {step!r}")
        if int(record_every) != record_every or record_every < 1:
            raise ValueError(f"record_every = {record_every!r} must be an integer >= 1")
        self.start, self.stop, self.step_size = float(start), float(stop), float(step)
        self.n_steps = int(n)
        self.record_every = int(record_every)
        self.ordering = ordering
        self.progress = sys.stderr.isatty() if progress is None else bool(progress)
        self.exchange_hook = exchange_hook

        self.plant = _Fmu("plant", plant_fmu)
        self.controller = _Fmu("controller", controller_fmu)
        self._fmus = (self.plant, self.controller)
        self._other = {self.plant.label: self.controller, self.controller.label: self.plant}
        self._connect()
        self._start_named: dict[str, dict[str, Any]] = {}
        self._start_values = {
            "plant": self._resolve_start(self.plant, plant_start_values or {}),
            "controller": self._resolve_start(self.controller, controller_start_values or {}),
        }
        self._setup_record(record)
        self._k = 0
        self._opened = False
        self._wall = 0.0
        self._init_time = 0.0
        self._init_warnings: dict[str, list[str]] = {f.label: [] for f in self._fmus}

    # ------------------------------------------------------------------ setup (no FMI calls)
    def _connect(self) -> None:
        """Connect outputs to inputs by name; build the value-reference arrays and buffers."""
        problems = []
        self._links: dict[str, dict[str, list[str]]] = {}
        for src in self._fmus:
            dst = self._other[src.label]
            outputs = set(src.names("output"))
            missing = [n for n in dst.names("input") if n not in outputs]
            unsupported = [v.name for v in dst.md.modelVariables
                           if v.causality == "input" and v.type not in _TYPES]
            if missing:
                problems.append(
                    f"{dst.label} ({dst.path.name}) inputs with no output of the same name in "
                    f"{src.label} ({src.path.name}): {', '.join(collapse_names(missing))}")
            if unsupported:
                problems.append(f"{dst.label} inputs of unsupported type (only Real, Integer, "
                                f"Boolean): {', '.join(unsupported)}")
            links: dict[str, list[str]] = {t: [] for t in _TYPES}
            for name in dst.names("input"):
                if name in outputs:
                    t_src, t_dst = src.vars[name].type, dst.vars[name].type
                    if t_src != t_dst:
                        problems.append(f"{name}: {src.label} output is {t_src} but "
                                        f"{dst.label} input is {t_dst}")
                    else:
                        links[t_dst].append(name)
            self._links[src.label] = links
        if problems:
            raise CosimError("the FMUs do not connect by name:\n  " + "\n  ".join(problems))

    @staticmethod
    def _coerce(fmu: _Fmu, name: str, value: Any) -> Any:
        var = fmu.vars[name]
        try:
            if var.type == "Real":
                v = float(value)
            elif var.type in ("Integer", "Enumeration"):
                if isinstance(value, str):
                    v = int(value.strip())
                elif isinstance(value, (bool, np.bool_)) or float(value) != int(value):
                    raise ValueError
                else:
                    v = int(value)
            elif var.type == "Boolean":
                if isinstance(value, str):
                    lowered = value.strip().lower()
                    if lowered not in ("true", "false", "1", "0"):
                        raise ValueError
                    v = lowered in ("true", "1")
                elif isinstance(value, (bool, np.bool_)) or value in (0, 1):
                    v = bool(value)
                else:
                    raise ValueError
            else:
                raise CosimError(f"{fmu.label}: cannot set {name}: type {var.type} is not supported "
                                 "(Real, Integer, Boolean)", fmu=fmu.label)
        except (TypeError, ValueError):
            raise CosimError(f"{fmu.label}: start value {value!r} for {name} is not a valid "
                             f"{var.type}", fmu=fmu.label) from None
        return v

    def _resolve_start(self, fmu: _Fmu, values: Mapping[str, Any]) -> dict[str, list]:
        """Check names, settability and types; group by FMI type as (vrs, values)."""
        unknown = [n for n in values if n not in fmu.vars]
        if unknown:
            hints = []
            for n in unknown:
                close = difflib.get_close_matches(n, list(fmu.vars), n=3)
                hints.append(f"{n}" + (f" (close: {', '.join(close)})" if close else ""))
            raise CosimError(f"{fmu.label} ({fmu.path.name}) has no variable named "
                             + "; ".join(hints), fmu=fmu.label)
        grouped: dict[str, list] = {t: [[], []] for t in _TYPES}
        self._start_named[fmu.label] = {}
        for name, value in values.items():
            var = fmu.vars[name]
            settable = var.variability != "constant" and (
                var.causality in ("parameter", "input") or var.initial in ("exact", "approx"))
            if not settable:
                raise CosimError(f"{fmu.label}: {name} cannot be set (causality={var.causality}, "
                                 f"variability={var.variability}, initial={var.initial})",
                                 fmu=fmu.label)
            v = self._coerce(fmu, name, value)
            self._start_named.setdefault(fmu.label, {})[name] = v
            kind = "Integer" if var.type == "Enumeration" else var.type
            grouped[kind][0].append(var.valueReference)
            grouped[kind][1].append(v)
        return grouped

    def _setup_record(self, record: Sequence[str] | None) -> None:
        """Columns to record, where each comes from, and the full get arrays per FMU."""
        outputs = {f.label: f.names("output", ("Real",)) for f in self._fmus}
        if record is None:
            picks = [(f, n) for f in self._fmus for n in outputs[f.label]]
        else:
            picks = []
            for item in record:
                label, _, rest = item.partition(".")
                if label in ("plant", "controller") and rest in self._fmu(label).vars:
                    picks.append((self._fmu(label), rest))
                    continue
                as_output = [f for f in self._fmus if item in outputs[f.label]]
                having = [f for f in self._fmus if item in f.vars]
                owners = as_output if len(as_output) == 1 else having
                if len(owners) != 1:
                    where = "either FMU" if not owners else "both FMUs"
                    raise CosimError(f"cannot record {item!r}: it is in {where}; "
                                     "qualify it as plant.NAME or controller.NAME")
                picks.append((owners[0], item))
        counts = collections.Counter(n for _, n in picks)
        names, seen = [], set()
        for f, n in picks:
            if f.vars[n].type != "Real":
                raise CosimError(f"cannot record {f.label}.{n}: only Real variables are recorded")
            col = n if counts[n] == 1 else f"{f.label}.{n}"
            if col in seen:
                raise CosimError(f"{col} is listed twice in record")
            seen.add(col)
            names.append(col)
        self._names = names
        # per FMU: connected Real outputs first (in the order of the other FMU's inputs),
        # then the recorded variables not already among them
        self._get: dict[str, dict] = {}
        for f in self._fmus:
            conn = self._links[f.label]["Real"]
            pos = {n: i for i, n in enumerate(conn)}
            extra: list[str] = []
            cols, idx = [], []
            for col, (g, n) in enumerate(picks):
                if g is not f:
                    continue
                if n not in pos:
                    pos[n] = len(conn) + len(extra)
                    extra.append(n)
                cols.append(col)
                idx.append(pos[n])
            full = conn + extra
            self._get[f.label] = {
                "vr": (ctypes.c_uint * len(full))(*[f.vr(n) for n in full]),
                "buf": (ctypes.c_double * len(full))(),
                "n_conn": len(conn),
                "n_full": len(full),
                "cols": np.array(cols, dtype=int),
                "idx": np.array(idx, dtype=int),
            }
            g = self._get[f.label]
            g["np"] = np.ctypeslib.as_array(g["buf"]) if len(full) else np.zeros(0)
            for kind, ctype in (("Integer", ctypes.c_int), ("Boolean", ctypes.c_int)):
                names_k = self._links[f.label][kind]
                g[kind] = ((ctypes.c_uint * len(names_k))(*[f.vr(n) for n in names_k]),
                           (ctype * len(names_k))(), len(names_k))
        # destination value references (inputs), in the source's connection order, and the
        # Real values in transit when an exchange hook changes them
        self._set: dict[str, dict] = {}
        self._transit: dict[str, tuple[Any, np.ndarray]] = {}
        for f in self._fmus:
            src = self._other[f.label]
            self._set[f.label] = {
                kind: (ctypes.c_uint * len(names_k))(*[f.vr(n) for n in names_k])
                for kind, names_k in self._links[src.label].items()
            }
            buf = (ctypes.c_double * len(self._links[src.label]["Real"]))()
            self._transit[f.label] = (buf, np.ctypeslib.as_array(buf) if len(buf) else np.zeros(0))
        n_rec = len(self._recorded_steps(self.n_steps))
        self._times = np.empty(n_rec)
        self._values = np.full((n_rec, len(names)), np.nan)
        self._rows = 0

    def _fmu(self, label: str) -> _Fmu:
        return self.plant if label == "plant" else self.controller

    def exchanged_names(self, direction: str) -> list[str]:
        """The Real variables exchanged in ``direction`` (:data:`TO_CONTROLLER` or
        :data:`TO_PLANT`), in the order of the exchange hook's ``values``."""
        if direction not in (TO_CONTROLLER, TO_PLANT):
            raise ValueError(f"direction = {direction!r}: use {TO_CONTROLLER!r} or {TO_PLANT!r}")
        return list(self._links["plant" if direction == TO_CONTROLLER else "controller"]["Real"])

    def _recorded_steps(self, k: int) -> range | list[int]:
        steps = list(range(0, k + 1, self.record_every))
        if k == self.n_steps and steps[-1] != k:
            steps.append(k)
        return steps

    # ------------------------------------------------------------------ FMI helpers
    def _puller(self, f: _Fmu) -> Callable[[bool], None]:
        """A function ``pull(full)`` that gets the FMU's connected outputs (and, if ``full``,
        the recorded ones) into its buffers: one call per exchanged type."""
        g, slave = self._get[f.label], f.slave
        comp, get_real, vr, buf = slave.component, _raw(slave, "fmi2GetReal"), g["vr"], g["buf"]
        n_conn, n_full = g["n_conn"], g["n_full"]
        others = [(_raw(slave, name), g[kind][0], g[kind][1], g[kind][2])
                  for kind, name in (("Integer", "fmi2GetInteger"), ("Boolean", "fmi2GetBoolean")) if g[kind][2]]

        def pull(full: bool) -> None:
            n = n_full if full else n_conn
            if n:
                get_real(comp, vr, n, buf)
            for getter, vr_k, buf_k, m in others:
                getter(comp, vr_k, m, buf_k)

        return pull

    def _pusher(self, f: _Fmu, hook: bool = True) -> Callable[[float], None]:
        """A function ``push(t)`` that sets the FMU's inputs from the other FMU's buffers.

        With an exchange hook (and ``hook``), the Real values go through it first, at
        the communication point ``t``; with ``hook=False`` the values it produced last
        are set again (:meth:`set_state`).
        """
        src, dst, slave = self._get[self._other[f.label].label], self._set[f.label], f.slave
        comp, set_real, vr, buf, n = slave.component, _raw(slave, "fmi2SetReal"), dst["Real"], src["buf"], \
            src["n_conn"]
        others = [(_raw(slave, name), dst[kind], src[kind][1], src[kind][2])
                  for kind, name in (("Integer", "fmi2SetInteger"), ("Boolean", "fmi2SetBoolean")) if src[kind][2]]
        through = self._through_hook(f) if hook else None
        if self.exchange_hook is not None:
            buf = self._transit[f.label][0]

        def push(t: float) -> None:
            if through is not None:
                through(t)
            if n:
                set_real(comp, vr, n, buf)
            for setter, vr_k, buf_k, m in others:
                setter(comp, vr_k, m, buf_k)

        return push

    def _through_hook(self, f: _Fmu) -> Callable[[float], None] | None:
        """``through(t)``: the other FMU's connected Real outputs, copied to the transit buffer
        of ``f`` and passed through the exchange hook; None without a hook."""
        hook = self.exchange_hook
        if hook is None:
            return None
        src = self._get[self._other[f.label].label]
        outputs, transit = src["np"][:src["n_conn"]], self._transit[f.label][1]
        direction = TO_PLANT if f is self.plant else TO_CONTROLLER

        def through(t: float) -> None:
            transit[:] = outputs
            try:
                hook(direction, t, transit)
            except Exception as exc:  # noqa: BLE001 - name the hook, not an FMU
                raise CosimError(f"the exchange hook failed at t = {t:.9g} s ({direction}): "
                                 f"{type(exc).__name__}: {exc}", time=t, function="exchange hook") from exc

        return through

    def _pull(self, f: _Fmu, full: bool) -> None:
        self._puller(f)(full)

    def _push(self, f: _Fmu, t: float, hook: bool = True) -> None:
        self._pusher(f, hook)(t)

    def _store(self, k: int) -> None:
        r = self._rows
        self._times[r] = self.start + k * self.step_size
        for f in self._fmus:
            g = self._get[f.label]
            if len(g["cols"]):
                self._values[r, g["cols"]] = g["np"][g["idx"]]
        self._rows = r + 1

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> "CoSimulation":
        """Instantiate, set start values, initialize both FMUs and exchange at ``t_0``."""
        if self._opened:
            return self
        self._opened = True
        t0 = _time.perf_counter()
        current, function = self.plant, "fmi2Instantiate"
        try:
            for f in self._fmus:
                current = f
                f.open()
            for f in self._fmus:
                current, function = f, "fmi2SetupExperiment"
                f.slave.setupExperiment(startTime=self.start, stopTime=self.stop)
                vals = self._start_values[f.label]
                function = "fmi2SetReal (start values)"
                if vals["Real"][0]:
                    f.slave.setReal(vals["Real"][0], vals["Real"][1])
                function = "fmi2SetInteger (start values)"
                if vals["Integer"][0]:
                    f.slave.setInteger(vals["Integer"][0], vals["Integer"][1])
                function = "fmi2SetBoolean (start values)"
                if vals["Boolean"][0]:
                    f.slave.setBoolean(vals["Boolean"][0], vals["Boolean"][1])
                function = "fmi2EnterInitializationMode"
                f.slave.enterInitializationMode()
                function = "fmi2ExitInitializationMode"
                f.slave.exitInitializationMode()
                f.initialized = True
            current, function = self.plant, "fmi2GetReal"
            self._pull(self.plant, True)
            current, function = self.controller, "fmi2SetReal"
            self._push(self.controller, self.start)
            function = "fmi2GetReal"
            self._pull(self.controller, True)
            current, function = self.plant, "fmi2SetReal"
            self._push(self.plant, self.start)
        except CosimError:
            self.close()
            raise
        except Exception as exc:  # noqa: BLE001 - fmpy raises FMICallException or Exception
            err = current.error(function, self.start, exc)
            self.close()
            raise err from None
        self._k = 0
        self._rows = 0
        self._store(0)
        self._init_time = _time.perf_counter() - t0
        self._report_init_warnings()
        return self

    def _report_init_warnings(self) -> None:
        """Pass the FMUs' initialization warnings on (:class:`FmuWarning`) and keep them for ``info``.

        The controller, for one, warns when the requested delta exceeds what its design assigns
        (``fmu_controller/assigned_rates.py``); a user of the master should see that.
        """
        self._init_warnings = {f.label: [m for m in f.log if m.startswith("[WARNING]")] for f in self._fmus}
        for label, messages in self._init_warnings.items():
            for m in messages:
                text = m.removeprefix("[WARNING]").strip()
                if text.startswith("logStatus"):  # pythonfmu's default category
                    text = text.split(": ", 1)[-1]
                warnings.warn(f"{label} FMU: {text}", FmuWarning, stacklevel=3)

    def close(self) -> None:
        """Terminate and free both instances (safe to call twice)."""
        errors = []
        for f in self._fmus:
            try:
                f.close()
            except Exception as exc:  # noqa: BLE001
                errors.append(f"{f.label}: {exc}")
        if errors:
            raise CosimError("freeing the FMUs failed: " + "; ".join(errors))

    def __enter__(self) -> "CoSimulation":
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def time(self) -> float:
        """The current communication point, s."""
        return self.start + self._k * self.step_size

    # ------------------------------------------------------------------ stepping
    def advance(self, until: float | None = None) -> None:
        """Step until the communication point ``until`` (default: the stop time).

        Raises
        ------
        CosimError
            When an FMI call fails; the message names the FMU, the time and the
            status and quotes the FMU's last log messages.
        """
        if not self._opened:
            self.open()
        _arm_logger()
        k_end = self.n_steps if until is None else round((until - self.start) / self.step_size)
        if not 0 <= k_end <= self.n_steps:
            raise ValueError(f"until = {until!r} is outside [{self.start}, {self.stop}]")
        acc = [0.0, 0.0, 0.0, 0.0]  # time in doStep (plant, controller) and in get/set (plant, controller)
        step = self._stepper(acc)
        store, h, t0 = self._store, self.step_size, self.start
        every, n_total = self.record_every, self.n_steps
        bar = self._progress_bar(k_end)
        k = self._k
        wall0 = _time.perf_counter()
        try:
            while k < k_end:
                full = (k + 1) % every == 0 or k + 1 == n_total
                step(t0 + k * h, full)
                k += 1
                self._k = k
                if full:
                    store(k)
                if bar is not None:
                    bar.update(h)
        finally:
            for f, (t_step, t_exchange) in zip(self._fmus, ((acc[0], acc[2]), (acc[1], acc[3]))):
                f.step_time += t_step
                f.exchange_time += t_exchange
            self._wall += _time.perf_counter() - wall0
            if bar is not None:
                bar.n = self._k * h  # not the sum of the updates' rounding
                bar.close()

    def _operations(self) -> dict[str, tuple[_Fmu, str, Callable[[float, bool], None], int]]:
        """The master's operations of one step from ``t``, by name (the words of :data:`_ORDER`).

        Each is ``(fmu, fmi_function, call(t, full), slot)``: ``full`` also reads the
        recorded outputs, the pushes pass the communication point ``t + h`` to the
        exchange hook, and ``slot`` is where the call's time is added (0, 1: the
        plant's, the controller's ``fmi2DoStep``; 2, 3: their get and set calls).
        """
        plant, ctrl, h = self.plant, self.controller, self.step_size
        p_do, c_do = _raw(plant.slave, "fmi2DoStep"), _raw(ctrl.slave, "fmi2DoStep")
        pc, cc = plant.slave.component, ctrl.slave.component
        p_pull, c_pull = self._puller(plant), self._puller(ctrl)
        p_push, c_push = self._pusher(plant), self._pusher(ctrl)
        return {
            "plant step": (plant, "fmi2DoStep", lambda t, full: p_do(pc, t, h, 1), 0),
            "controller step": (ctrl, "fmi2DoStep", lambda t, full: c_do(cc, t, h, 1), 1),
            "plant outputs": (plant, "fmi2GetReal", lambda t, full: p_pull(full), 2),
            "controller outputs": (ctrl, "fmi2GetReal", lambda t, full: c_pull(full), 3),
            "to controller": (ctrl, "fmi2SetReal", lambda t, full: c_push(t + h), 3),
            "to plant": (plant, "fmi2SetReal", lambda t, full: p_push(t + h), 2),
        }

    def _stepper(self, acc: list[float]) -> Callable[[float, bool], None]:
        """``step(t, full)``: one communication step from ``t`` in the run's ordering.

        The operations run in the order :data:`_ORDER` gives for ``self.ordering``; the
        time of each is added to ``acc[slot]``. A failed call raises :class:`CosimError`
        naming the FMU, the function and the time (the step's start for ``fmi2DoStep``,
        its end for the exchange).
        """
        ops = self._operations()
        table = [ops[name] for name in _ORDER[self.ordering]]
        clock, h = _time.perf_counter, self.step_size

        def step(t: float, full: bool) -> None:
            a = clock()
            for fmu, function, call, slot in table:
                try:
                    call(t, full)
                except CosimError:
                    raise
                except Exception as exc:  # noqa: BLE001 - fmpy raises FMICallException or Exception
                    if function == "fmi2DoStep":
                        raise fmu.error(function, t, exc, step=h) from None
                    raise fmu.error(function, t + h, exc) from None
                b = clock()
                acc[slot] += b - a
                a = b

        return step

    def _progress_bar(self, k_end: int) -> Any:
        """A tqdm bar on stderr over the simulated time (``n``: seconds since ``start``) up to
        step ``k_end``, with the real-time factor, or None when ``progress`` is off."""
        if not self.progress:
            return None
        from tqdm import tqdm

        start = self.start

        class Bar(tqdm):
            @property
            def format_dict(self) -> dict:
                d = super().format_dict
                rate = (d["n"] - d["initial"]) / d["elapsed"] if d["elapsed"] > 0 else 0.0
                d.update(t=start + d["n"], realtime=f"{rate:.2f}x real time")
                return d

        t_to = start + k_end * self.step_size
        return Bar(total=t_to - start, initial=self.time - start, file=sys.stderr, mininterval=0.2,
                   bar_format=f"[{{bar:30}}] {{percentage:5.1f}}% t = {{t:.3f}} / {t_to:.3f} s, {{realtime}}, "
                              "ETA {remaining}")

    # ------------------------------------------------------------------ results
    def result(self) -> CosimResult:
        """What has been recorded so far, with a run description in ``info``."""
        steps = self._k
        info = {
            "plant": self._fmu_info(self.plant),
            "controller": self._fmu_info(self.controller),
            "start": self.start, "stop": self.stop, "step": self.step_size,
            "record_every": self.record_every, "ordering": self.ordering,
            "steps_done": steps,
            "init_warnings": {lab: list(m) for lab, m in self._init_warnings.items()},
            "start_values": {lab: dict(vals) for lab, vals in self._start_named.items()},
            "wall_time_s": self._wall, "init_time_s": self._init_time,
            "real_time_factor": (steps * self.step_size / self._wall) if self._wall > 0 else None,
            # wall time outside every FMI call: the master's own cost
            "master_overhead_us_per_step": (
                (self._wall - sum(f.step_time + f.exchange_time for f in self._fmus)) / steps * 1e6
                if steps else None),
        }
        r = self._rows
        return CosimResult(time=self._times[:r].copy(), names=list(self._names),
                           values=self._values[:r].copy(), info=info)

    @staticmethod
    def _fmu_info(f: _Fmu) -> dict:
        return {"fmu": str(f.path), "model": f.identifier, "guid": f.md.guid,
                "step_time_s": f.step_time, "exchange_time_s": f.exchange_time}

    # ------------------------------------------------------------------ FMU state
    def _require_state(self, serialize: bool = False) -> None:
        if not self._opened:
            raise CosimError("the co-simulation is not open")
        for f in self._fmus:
            cs = f.md.coSimulation
            if not cs.canGetAndSetFMUstate or (serialize and not cs.canSerializeFMUstate):
                flag = "canSerializeFMUstate" if serialize else "canGetAndSetFMUstate"
                raise CosimError(f"{f.label} FMU {f.identifier} does not declare {flag}", fmu=f.label)

    def get_state(self) -> CosimState:
        """Save both FMUs' states and the master's at the current communication point.

        Free it with :meth:`free_state` when no longer needed.
        """
        self._require_state()
        states = {}
        for f in self._fmus:
            try:
                states[f.label] = f.slave.getFMUstate()
            except Exception as exc:  # noqa: BLE001
                raise f.error("fmi2GetFMUstate", self.time, exc) from None
        buffers = {lab: {"Real": np.ctypeslib.as_array(g["buf"]).copy() if g["n_full"] else np.zeros(0),
                         "Integer": np.array(g["Integer"][1][:], dtype=np.int32),
                         "Boolean": np.array(g["Boolean"][1][:], dtype=np.int32)}
                   for lab, g in self._get.items()}
        if self.exchange_hook is not None:  # buffers[label]["transit"]: what the hook passed on to label
            for lab, (_, transit) in self._transit.items():
                buffers[lab]["transit"] = transit.copy()
        return CosimState(step_index=self._k, time=self.time, fmu_states=states, buffers=buffers)

    def set_state(self, state: CosimState) -> None:
        """Restore a state from :meth:`get_state` or :meth:`deserialize_state`.

        The recording is rewound to the state's time, and the exchanged values are
        set again as the FMUs' inputs (with an exchange hook, the values it passed on
        when the state was saved, without calling it again, if the state was saved
        with a hook).
        """
        self._require_state()
        for f in self._fmus:
            st = state.fmu_states[f.label]
            try:
                if isinstance(st, (bytes, bytearray)):
                    st = f.slave.deSerializeFMUstate(bytes(st))
                    state.fmu_states[f.label] = st
                f.slave.setFMUstate(st)
            except Exception as exc:  # noqa: BLE001
                raise f.error("fmi2SetFMUstate", state.time, exc) from None
        for lab, g in self._get.items():
            if g["n_full"]:
                g["np"][:] = state.buffers[lab]["Real"]
            for kind in ("Integer", "Boolean"):
                buf = g[kind][1]
                buf[:] = [int(x) for x in state.buffers[lab][kind]]
            if "transit" in state.buffers[lab]:
                self._transit[lab][1][:] = state.buffers[lab]["transit"]
        for f in self._fmus:
            try:
                self._push(f, state.time, hook="transit" not in state.buffers[f.label])
            except Exception as exc:  # noqa: BLE001
                raise f.error("fmi2SetReal", state.time, exc) from None
        self._k = state.step_index
        self._rows = len(self._recorded_steps(state.step_index))

    def free_state(self, state: CosimState) -> None:
        """Release the FMU states held by ``state``."""
        for f in self._fmus:
            st = state.fmu_states.get(f.label)
            if st is not None and not isinstance(st, (bytes, bytearray)) and f.slave is not None:
                f.slave.freeFMUstate(st)
        state.fmu_states.clear()

    def serialize_state(self, state: CosimState) -> bytes:
        """Serialize a state to bytes (both FMUs must declare ``canSerializeFMUstate``)."""
        self._require_state(serialize=True)
        arrays = {"meta": np.array(json.dumps({"step_index": state.step_index, "time": state.time,
                                               "plant": self.plant.md.guid,
                                               "controller": self.controller.md.guid}))}
        for f in self._fmus:
            st = state.fmu_states[f.label]
            blob = bytes(st) if isinstance(st, (bytes, bytearray)) else f.slave.serializeFMUstate(st)
            arrays[f"fmu_{f.label}"] = np.frombuffer(blob, dtype=np.uint8)
            for kind, arr in state.buffers[f.label].items():
                arrays[f"buf_{f.label}_{kind}"] = arr
        out = io.BytesIO()
        np.savez(out, **arrays)
        return out.getvalue()

    def deserialize_state(self, data: bytes) -> CosimState:
        """Rebuild a :class:`CosimState` from :meth:`serialize_state` (pass it to :meth:`set_state`)."""
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            meta = json.loads(str(z["meta"][()]))
            for f in self._fmus:
                if meta[f.label] != f.md.guid:
                    raise CosimError(f"the saved state is of another {f.label} FMU (guid "
                                     f"{meta[f.label]}, this one {f.md.guid})", fmu=f.label)
            return CosimState(
                step_index=int(meta["step_index"]), time=float(meta["time"]),
                fmu_states={f.label: z[f"fmu_{f.label}"].tobytes() for f in self._fmus},
                buffers={f.label: {kind: z[f"buf_{f.label}_{kind}"] for kind in (*_TYPES, "transit")
                                   if f"buf_{f.label}_{kind}" in z}
                         for f in self._fmus})


def _raw(slave: Any, name: str) -> Callable[..., None]:
    """The FMI function ``name`` of an fmpy slave without fmpy's Python wrapper around it
    (argument logging, on each of the six calls a step): a status above
    ``fmi2Warning`` raises ``FMICallException`` as fmpy does. With an fmpy call logger
    set, fmpy's own wrapper is used, so that the calls are still logged."""
    if slave.fmiCallLogger is not None:
        return getattr(slave, name)
    fn = getattr(slave.dll, name)

    def call(*args: Any) -> None:
        status = fn(*args)
        if status > 1:
            raise FMICallException(function=name, status=status)

    return call


# =========================================================================== the function
def run_cosimulation(plant_fmu: str | Path, controller_fmu: str | Path, **options: Any) -> CosimResult:
    """Run two FMUs connected by name from ``start`` to ``stop`` with a fixed step.

    ``options`` are :class:`CoSimulation`'s keyword arguments (``start``, ``stop``,
    ``step``, ``plant_start_values``, ``controller_start_values``, ``record``,
    ``record_every``, ``ordering``, ``progress``, ``exchange_hook``). The instances are
    always terminated and freed, also when the run fails.

    Returns
    -------
    CosimResult
        The recorded variables. ``info`` holds the run's description and timings:
        ``wall_time_s`` and ``real_time_factor`` of the stepping, ``init_time_s``, per
        FMU ``step_time_s`` (in ``fmi2DoStep``) and ``exchange_time_s`` (in the get/set
        calls), and ``master_overhead_us_per_step``, the time outside any FMI call.

    Raises
    ------
    CosimError
        On a connection mismatch, an unknown or invalid start value, or a failed
        FMI call (the message names the FMU, the time, the status and the FMU's
        last log messages).
    """
    sim = CoSimulation(plant_fmu, controller_fmu, **options)
    try:
        sim.open()
        sim.advance()
        return sim.result()
    finally:
        sim.close()


# =========================================================================== command line
def _parse_sets(items: Sequence[str]) -> dict[str, dict[str, str]]:
    out: dict[str, dict[str, str]] = {"plant": {}, "controller": {}}
    for item in items:
        target, eq, value = item.partition("=")
        label, dot, name = target.partition(".")
        if not eq or not dot or label not in out or not name:
            raise SystemExit(f"--set {item!r}: use plant.NAME=VALUE or controller.NAME=VALUE")
        out[label][name] = value
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Command line entry point; returns the exit status."""
    parser = argparse.ArgumentParser(
        prog="python -m cosim.master",
        description="Co-simulate two FMI 2.0 co-simulation FMUs connected by variable name.")
    parser.add_argument("plant", help="first FMU (the plant)")
    parser.add_argument("controller", help="second FMU (the controller)")
    parser.add_argument("--start", type=float, default=0.0, help="start time, s (default 0)")
    parser.add_argument("--stop", type=float, default=10.0, help="stop time, s (default 10)")
    parser.add_argument("--step", type=float, default=1e-3, help="communication step, s (default 1e-3)")
    parser.add_argument("--set", action="append", default=[], metavar="FMU.NAME=VALUE",
                        help="start value, e.g. plant.theta=0.057 (repeatable)")
    parser.add_argument("--record", action="append", default=None, metavar="NAME",
                        help="Real variable to record (repeatable; default all Real outputs)")
    parser.add_argument("--record-every", type=int, default=1, metavar="K",
                        help="record every K-th step (default 1)")
    parser.add_argument("--ordering", choices=_ORDERINGS, default="gauss-seidel")
    parser.add_argument("--out", default=None, help="save results to a .npz or .csv file")
    bar = parser.add_mutually_exclusive_group()
    bar.add_argument("--progress", dest="progress", action="store_true", default=None)
    bar.add_argument("--no-progress", dest="progress", action="store_false")
    args = parser.parse_args(argv)
    sets = _parse_sets(args.set)
    if args.out is not None and Path(args.out).suffix not in (".npz", ".csv"):
        parser.error(f"--out {args.out}: use a .npz or .csv suffix")
    try:
        result = run_cosimulation(args.plant, args.controller, start=args.start, stop=args.stop,
                                  step=args.step, plant_start_values=sets["plant"],
                                  controller_start_values=sets["controller"], record=args.record,
                                  record_every=args.record_every, ordering=args.ordering,
                                  progress=args.progress)
    except (CosimError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    info = result.info
    print(f"{info['plant']['model']} + {info['controller']['model']}: {info['steps_done']} steps of "
          f"{args.step:g} s in {info['wall_time_s']:.2f} s ({info['real_time_factor']:.2f}x real time), "
          f"{len(result.names)} variables recorded at {len(result.time)} points")
    if args.out:
        print(f"saved {result.save(args.out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
