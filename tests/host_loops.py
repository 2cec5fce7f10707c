"""The closed loop through both FMUs in two hosts other than :mod:`cosim.master`.

- :func:`run_libcosim`: libcosim (libcosimpy), every output connected to the input of
  the same name, a fixed step in integer nanoseconds;
- :func:`run_plain_fmpy`: a plain fmpy loop (``FMU2Slave``) with libcosim's semantics
  (``docs/hosts.md``, section 1): Jacobi, time points ``k h`` as doubles and step sizes
  their differences ``(k+1) h - k h``, and the controller's first sample taken from
  the plant's outputs at ``t_0`` (the exchange after both FMUs leave initialization).

Both return the plant's Real outputs at the requested communication points, by name.
"""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np


#: Start values of the plant by name (an Integer, Real or Boolean parameter).
PlantValues = Mapping[str, "int | float | bool"]


def libcosim_slave(fmu: str | Path, instance_name: str):
    """A libcosim local slave of ``fmu``; RuntimeError, with libcosim's message, when it cannot be made.

    libcosimpy hands a failed slave (a NULL pointer: the FMU could not be unpacked, for
    instance on a full disk) to ``add_local_slave``, which then crashes the process
    (seen with a full temporary folder); this turns that into an error of the test.
    """
    from libcosimpy.CosimSlave import CosimLocalSlave

    slave = CosimLocalSlave(fmu_path=str(fmu), instance_name=instance_name)
    if not slave.ptr():
        try:
            from libcosimpy._internal import get_last_error_message
            why = get_last_error_message()
        except ImportError:  # a libcosimpy without it
            why = "no message"
        raise RuntimeError(f"libcosim cannot load {fmu}: {why}")
    return slave


def run_libcosim(fmus: Mapping[str, Path], step: float, times: Sequence[float],
                 plant_values: PlantValues | None = None) -> dict[float, dict[str, float]]:
    """Run the closed loop in libcosim; the plant's Real outputs at ``times``.

    ``step`` and ``times`` must be whole nanoseconds (libcosim's time unit); ``plant_values``
    are set as initial values (the defaults otherwise).
    """
    from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)

    def ns(t: float) -> int:
        return int(round(t * 1e9))

    ex = CosimExecution.from_step_size(ns(step))
    index = {name: ex.add_local_slave(libcosim_slave(fmus[name], name)) for name in ("ElasticPlate", "PlateController")}
    real = CosimVariableType.REAL.value
    variables = {name: [(v.name.decode(), v.reference, v.causality) for v in ex.slave_variables(i) if v.type == real]
                 for name, i in index.items()}
    for src, dst in (("ElasticPlate", "PlateController"), ("PlateController", "ElasticPlate")):
        inputs = {n: r for n, r, c in variables[dst] if c == CosimVariableCausality.INPUT.value}
        for n, r, c in variables[src]:
            if c == CosimVariableCausality.OUTPUT.value and n in inputs:
                ex.connect_real_variables(index[src], r, index[dst], inputs[n])
    plant = index["ElasticPlate"]
    by_name = {v.name.decode(): (v.reference, v.type) for v in ex.slave_variables(plant)}
    setters = {CosimVariableType.REAL.value: ex.real_initial_value,
               CosimVariableType.INTEGER.value: ex.integer_initial_value,
               CosimVariableType.BOOLEAN.value: ex.boolean_initial_value}
    for name, value in (plant_values or {}).items():
        ref, kind = by_name[name]
        setters[kind](plant, ref, value)
    observer = CosimObserver.create_last_value()
    ex.add_observer(observer)
    outputs = [(n, r) for n, r, c in variables["ElasticPlate"] if c == CosimVariableCausality.OUTPUT.value]
    refs = [r for _, r in outputs]
    result = {}
    for t in times:
        if not ex.simulate_until(ns(t)):
            raise RuntimeError(f"libcosim failed before t = {t}")
        values = observer.last_real_values(index["ElasticPlate"], refs)
        result[t] = {n: float(v) for (n, _), v in zip(outputs, values)}
    return result


def run_plain_fmpy(fmus: Mapping[str, Path], step: float, times: Sequence[float],
                   plant_values: PlantValues | None = None) -> dict[float, dict[str, float]]:
    """Run the closed loop in a plain fmpy Jacobi loop; the plant's Real outputs at ``times``.

    The step passed at ``t_k = k step`` is ``(k+1) step - k step`` in doubles, as libcosim
    passes it; ``times`` must be communication points. ``plant_values`` are set before
    initialization.
    """
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    work = Path(tempfile.mkdtemp(prefix="plain_fmpy_"))
    slaves, vars_ = {}, {}
    try:
        for name in ("ElasticPlate", "PlateController"):
            md = read_model_description(str(fmus[name]))
            vars_[name] = {v.name: (v.valueReference, v.causality) for v in md.modelVariables if v.type == "Real"}
            s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmus[name]), str(work / name)),
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
            s.instantiate()
            if name == "ElasticPlate":
                _set_start_values(s, md, plant_values or {})
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            s.exitInitializationMode()
            slaves[name] = s
        links = {}
        for src, dst in (("ElasticPlate", "PlateController"), ("PlateController", "ElasticPlate")):
            pairs = [(r, vars_[dst][n][0]) for n, (r, c) in vars_[src].items()
                     if c == "output" and vars_[dst].get(n, (0, ""))[1] == "input"]
            links[src, dst] = ([p[0] for p in pairs], [p[1] for p in pairs])
        plant_out = [(n, r) for n, (r, c) in vars_["ElasticPlate"].items() if c == "output"]

        def exchange() -> None:  # Jacobi: both directions from the values at the same instant
            values = {k: slaves[k[0]].getReal(links[k][0]) for k in links}
            for (src, dst), v in values.items():
                slaves[dst].setReal(links[src, dst][1], v)

        # t_0: the plant's outputs reach the controller before its outputs are first read,
        # so its first sample is the plant at t_0, as in libcosim and cosim.master
        for src, dst in (("ElasticPlate", "PlateController"), ("PlateController", "ElasticPlate")):
            slaves[dst].setReal(links[src, dst][1], slaves[src].getReal(links[src, dst][0]))
        wanted = {int(round(t / step)): t for t in times}
        result, k = {}, 0
        while k < max(wanted):
            t_k, t_next = k * step, (k + 1) * step
            for s in slaves.values():
                s.doStep(currentCommunicationPoint=t_k, communicationStepSize=t_next - t_k)
            exchange()
            k += 1
            if k in wanted:
                values = slaves["ElasticPlate"].getReal([r for _, r in plant_out])
                result[wanted[k]] = {n: float(v) for (n, _), v in zip(plant_out, values)}
        for s in slaves.values():
            s.terminate()
            s.freeInstance()
        return result
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _set_start_values(slave, md, values: PlantValues) -> None:
    """Set ``values`` on an instantiated fmpy slave by name, with the setter of each variable's type."""
    types = {v.name: (v.valueReference, v.type) for v in md.modelVariables}
    for name, value in values.items():
        ref, kind = types[name]
        {"Real": slave.setReal, "Integer": slave.setInteger, "Boolean": slave.setBoolean}[kind]([ref], [value])


def max_jitter(step: float, n_steps: int) -> float:
    """Largest ``|((k+1) step - k step) - step| / step`` over ``k < n_steps`` (docs/hosts.md)."""
    k = np.arange(n_steps, dtype=float)
    return float(np.max(np.abs(((k + 1) * step - k * step) - step)) / step)
