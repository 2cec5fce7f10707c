"""TinyMismatch: a controller whose inputs ``w[1..3]`` and ``alpha[1]`` TinyPlant lacks in part."""
from __future__ import annotations

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class TinyMismatch(Fmi2Slave):
    """Inputs w[1], w[2], w[3], alpha[1]; outputs U1[1], U1[2] (always 0)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._values = {}
        for name in ("w[1]", "w[2]", "w[3]", "alpha[1]"):
            self._values[name] = 0.0
            self.register_variable(Real(name, description="unused input", causality=Fmi2Causality.input,
                                        variability=Fmi2Variability.continuous,
                                        getter=lambda n=name: self._values[n],
                                        setter=lambda v, n=name: self._values.__setitem__(n, v)),
                                   nested=False)
        for name in ("U1[1]", "U1[2]"):
            self.register_variable(Real(name, description="zero output", causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.continuous,
                                        initial=Fmi2Initial.exact, getter=lambda: 0.0), nested=False)

    def do_step(self, current_time, step_size):
        return True
