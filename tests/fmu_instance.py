"""One fmpy instance of a project FMU for the tests: start values by type, shared logger.

The three FMU test modules (``test_elastic_plate_fmu``, ``test_plate_controller_fmu``,
``test_fmi_hardening``) subclass :class:`FmuInstance` with their own inputs and outputs.
Messages go to :data:`fmu_logging.LOG` under the instance name (``self.log``).
"""
from __future__ import annotations

from typing import Any

from fmpy.fmi2 import FMU2Slave

import fmu_logging

__all__ = ["FmuInstance"]


class FmuInstance:
    """An instantiated (and by default initialized) FMU.

    Parameters
    ----------
    md : fmpy ModelDescription
    unzipped : str
        The extracted FMU.
    instance : str
        Instance name; its log is ``fmu_logging.LOG[instance]`` (cleared here).
    start : dict, optional
        Start values by variable name, set with the setter of the variable's type
        during initialization.
    init : bool
        Initialize now (else call :meth:`initialize`).
    logging_on : bool
        ``loggingOn`` of ``fmi2Instantiate``.
    """

    def __init__(self, md, unzipped: str, instance: str, start: dict | None = None, init: bool = True,
                 logging_on: bool = True) -> None:
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.type = {v.name: v.type for v in md.modelVariables}
        fmu_logging.LOG[instance] = []
        self.log = fmu_logging.LOG[instance]
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=instance)
        self.fmu.instantiate(callbacks=fmu_logging.callbacks(), loggingOn=logging_on)
        self.start: dict[str, Any] = dict(start or {})
        self.t = 0.0
        if init:
            self.initialize()

    def initialize(self) -> None:
        """setupExperiment, the start values, enter and exit initialization."""
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in self.start.items():
            setter = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
                      "Boolean": self.fmu.setBoolean}[self.type[name]]
            setter([self.vr[name]], [value])
        self.fmu.exitInitializationMode()

    def vrs(self, names) -> list[int]:
        return [self.vr[n] for n in names]

    def step(self, dt: float = 1e-3) -> None:
        self.fmu.doStep(self.t, dt)
        self.t += dt

    def replays(self, run) -> tuple:
        """``run()`` now, again from the FMU state saved before it, and again from that state's bytes.

        Returns the three results; the saved states are freed.
        """
        saved, t = self.fmu.getFMUstate(), self.t
        blob = self.fmu.serializeFMUstate(saved)
        first = run()
        self.fmu.setFMUstate(saved)
        self.t = t
        again = run()
        restored = self.fmu.deSerializeFMUstate(blob)
        self.fmu.setFMUstate(restored)
        self.t = t
        from_bytes = run()
        self.fmu.freeFMUstate(saved)
        self.fmu.freeFMUstate(restored)
        return first, again, from_bytes

    def free(self) -> None:
        try:
            self.fmu.terminate()
        except Exception:  # noqa: BLE001 - an instance in error cannot terminate
            pass
        self.fmu.freeInstance()
