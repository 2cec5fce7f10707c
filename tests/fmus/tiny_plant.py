"""TinyPlant: two first-order channels ``y_i' = -a y_i + u_i`` for the master's tests.

Outputs ``w[1]``, ``w[2]`` (the states) and ``energy`` (``sum y_i^2 / 2``); inputs
``U1[1]``, ``U1[2]``. Each step integrates exactly under a zero-order hold of the
input, so a sampled loop has a closed-form solution. ``fail_time`` makes
``do_step`` return False (fmi2Discard) with a logged reason once ``t >= fail_time``;
``raise_time`` makes it raise (fmi2Fatal).
"""
from __future__ import annotations

import math

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status

NCH = 2


class TinyPlant(Fmi2Slave):
    """Two decoupled first-order lags, with vectorized get_real/set_real."""

    description = "Test plant y' = -a y + u with two channels"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.a = 1.0
        self.y0 = 1.0
        self.fail_time = 1e300
        self.raise_time = 1e300
        self._y = np.full(NCH, self.y0)
        self._u = np.zeros(NCH)
        self._real = {}  # value reference -> (array, index) or attribute name
        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable,
                   initial=Fmi2Initial.exact)
        for name, desc in [("a", "decay rate a, 1/s"), ("y0", "initial state y(0), 1"),
                           ("fail_time", "time from which do_step returns False, s"),
                           ("raise_time", "time from which do_step raises, s")]:
            self._register(Real(name, description=desc, **par), name)
        for i in range(NCH):
            self._register(Real(f"U1[{i + 1}]", description=f"input u of channel {i + 1}, 1/s",
                                causality=Fmi2Causality.input, variability=Fmi2Variability.continuous),
                           (self._u, i))
        for i in range(NCH):
            self._register(Real(f"w[{i + 1}]", description=f"state y of channel {i + 1}, 1",
                                causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                                initial=Fmi2Initial.exact), (self._y, i))
        self.energy = 0.0
        self._register(Real("energy", description="sum y_i^2/2, 1", causality=Fmi2Causality.output,
                            variability=Fmi2Variability.continuous, initial=Fmi2Initial.calculated),
                       "energy")

    def _register(self, var: Real, where) -> None:
        if isinstance(where, str):
            var.getter = lambda: getattr(self, where)
            var.setter = lambda v: setattr(self, where, float(v))
        else:
            arr, i = where
            var.getter = lambda: float(arr[i])
            var.setter = lambda v: arr.__setitem__(i, v)
        self.register_variable(var, nested=False)
        self._real[var.value_reference] = where

    def get_real(self, vrs):
        self.energy = 0.5 * float(self._y @ self._y)
        out = []
        for vr in vrs:
            where = self._real[vr]
            out.append(getattr(self, where) if isinstance(where, str) else float(where[0][where[1]]))
        return out

    def set_real(self, vrs, values):
        for vr, v in zip(vrs, values):
            where = self._real[vr]
            if isinstance(where, str):
                setattr(self, where, float(v))
            else:
                where[0][where[1]] = v

    def exit_initialization_mode(self):
        self._y[:] = self.y0

    def do_step(self, current_time, step_size):
        if current_time >= self.fail_time - 1e-12:
            # logged as a discard: with the entry library of build_fmus.py the worst status logged
            # in a call is the call's status (docs/fmi_hardening.md)
            self.log(f"TinyPlant refuses to step at t={current_time:g} (fail_time={self.fail_time:g})",
                     Fmi2Status.discard)
            return False
        if current_time >= self.raise_time - 1e-12:
            raise RuntimeError(f"TinyPlant raised at t={current_time:g}")
        e = math.exp(-self.a * step_size)
        self._y[:] = e * self._y + (1.0 - e) / self.a * self._u
        return True

    def _get_fmu_state(self):
        return {"y": self._y.tolist(), "u": self._u.tolist(), "a": self.a, "y0": self.y0,
                "fail_time": self.fail_time, "raise_time": self.raise_time}

    def _set_fmu_state(self, state):
        self._y[:] = state["y"]
        self._u[:] = state["u"]
        for k in ("a", "y0", "fail_time", "raise_time"):
            setattr(self, k, state[k])
