"""TinyController: proportional feedback ``U1[i] = -k w[i]`` for the master's tests.

Direct feedthrough: the outputs follow the inputs as soon as they are set.
``channels`` (Integer) limits how many channels are controlled; the rest get 0.
``enabled`` (Boolean) false gives zero outputs. ``fail_time`` makes ``do_step``
return False with a logged reason once ``t >= fail_time``.
"""
from __future__ import annotations

import numpy as np
from pythonfmu import (Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer,
                       Real)
from pythonfmu.enums import Fmi2Status

NCH = 2


class TinyController(Fmi2Slave):
    """Proportional controller with vectorized get_real/set_real."""

    description = "Test controller U = -k w"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 2.0
        self.channels = NCH
        self.enabled = True
        self.fail_time = 1e300
        self.steps = 0
        self._w = np.zeros(NCH)
        self._u = np.zeros(NCH)
        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                   initial=Fmi2Initial.exact)
        self.register_variable(Real("k", description="gain k, 1/s", **par))
        self.register_variable(Integer("channels", description="number of controlled channels", **par))
        self.register_variable(Boolean("enabled", description="feedback on", **par))
        self.register_variable(Real("fail_time", description="time from which do_step fails, s", **par))
        self.register_variable(Integer("steps", description="steps taken", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete, initial=Fmi2Initial.exact))
        self._vr_w = []
        self._vr_u = []
        for i in range(NCH):
            v = Real(f"w[{i + 1}]", description=f"measured y of channel {i + 1}, 1",
                     causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                     getter=lambda i=i: float(self._w[i]), setter=lambda x, i=i: self._set_w(i, x))
            self.register_variable(v, nested=False)
            self._vr_w.append(v.value_reference)
        for i in range(NCH):
            v = Real(f"U1[{i + 1}]", description=f"control of channel {i + 1}, 1/s",
                     causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                     initial=Fmi2Initial.calculated, getter=lambda i=i: float(self._u[i]))
            self.register_variable(v, nested=False)
            self._vr_u.append(v.value_reference)
        self._vr_k = self.vars_by_name("k")

    def vars_by_name(self, name):
        return next(vr for vr, v in self.vars.items() if v.name == name)

    def _set_w(self, i, x):
        self._w[i] = x
        self._update()

    def _update(self):
        self._u[:] = 0.0
        if self.enabled:
            n = max(0, min(NCH, int(self.channels)))
            self._u[:n] = -self.k * self._w[:n]

    def get_real(self, vrs):
        lo = self._vr_u[0]
        if all(lo <= vr < lo + NCH for vr in vrs):
            return self._u[np.asarray(vrs) - lo].tolist()
        return super().get_real(vrs)

    def set_real(self, vrs, values):
        lo = self._vr_w[0]
        if all(lo <= vr < lo + NCH for vr in vrs):
            self._w[np.asarray(vrs) - lo] = values
            self._update()
        else:
            super().set_real(vrs, values)

    def exit_initialization_mode(self):
        self._update()

    def do_step(self, current_time, step_size):
        if current_time >= self.fail_time - 1e-12:
            self.log(f"TinyController gives up at t={current_time:g}", Fmi2Status.warning)
            return False
        self.steps += 1
        self._update()
        return True

    def _get_fmu_state(self):
        return {"w": self._w.tolist(), "u": self._u.tolist(), "steps": self.steps, "k": self.k,
                "channels": self.channels, "enabled": self.enabled, "fail_time": self.fail_time}

    def _set_fmu_state(self, state):
        self._w[:] = state["w"]
        self._u[:] = state["u"]
        for key in ("steps", "k", "channels", "enabled", "fail_time"):
            setattr(self, key, state[key])
