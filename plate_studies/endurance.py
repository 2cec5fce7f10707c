"""Endurance of the two FMUs: lifecycles in one process, memory, the long closed loop.

Shared by ``tests/test_endurance.py`` and ``benchmarks/endurance.py`` (which
describes the sections and runs them at full length):

- :func:`lifecycle_cycles`: load, instantiate, initialize, step, read, terminate and
  free an FMU many times in this process, with the resident memory after each cycle
  and whether every cycle reproduced the first bit for bit;
- :func:`long_run`: the paper's closed loop through :class:`cosim.master.CoSimulation`
  for a long time, in chunks, with the memory after each;
- helpers to drive a bare ``FMU2Slave``: :func:`smooth_edge_inputs`, :func:`typed_values`,
  :func:`set_start_values`.

RSS is read with psutil when it is installed, else from ``/proc/self/statm``.
"""
from __future__ import annotations

import gc
import math
import os
import shutil
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ["DAMPING", "lifecycle_cycles", "long_run", "rss_mb", "set_start_values", "smooth_edge_inputs",
           "typed_values"]

#: Kelvin-Voigt damping of the converging variant of the closed loop (README: the undamped loop grows).
DAMPING = 1e-3


# =========================================================================== memory
def rss_mb() -> float:
    """Resident set size of this process, MiB."""
    try:
        import psutil

        return psutil.Process().memory_info().rss / 2**20
    except ImportError:
        with open("/proc/self/statm") as fh:
            pages = int(fh.read().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def _slope(y: Sequence[float]) -> float:
    """Least-squares slope of ``y`` against its index (0 for fewer than two points)."""
    if len(y) < 2:
        return 0.0
    return float(np.polyfit(np.arange(len(y), dtype=float), np.asarray(y, dtype=float), 1)[0])


# =========================================================================== lifecycle cycles
def smooth_edge_inputs(md, amplitude: float = 0.01) -> dict[str, float]:
    """A smooth, nonzero value for every indexed Real input ``base[j]`` of ``md``.

    ``amplitude * (1 + k/10) * sin(pi (j - 1/2) / Ns)`` for the k-th family: something
    for a controller to observe, so that its loads are not trivially zero.
    """
    families: dict[str, list[str]] = {}
    for v in md.modelVariables:
        if v.causality == "input" and v.type == "Real" and v.name.endswith("]"):
            families.setdefault(v.name.split("[", 1)[0], []).append(v.name)
    out = {}
    for k, (base, names) in enumerate(families.items()):
        ns = len(names)
        for name in names:
            j = int(name.rsplit("[", 1)[1].rstrip("]"))
            out[name] = amplitude * (1 + k / 10) * math.sin(math.pi * (j - 0.5) / ns)
    return out


def _real_vrs(md, causality: str, start_values: Mapping[str, Any] | None = None) -> tuple[list[int], list[float]]:
    names = [v for v in md.modelVariables if v.causality == causality and v.type == "Real"]
    values = dict(start_values or {})
    return [v.valueReference for v in names], [float(values.get(v.name, 0.0)) for v in names]


def typed_values(md, values: Mapping[str, Any] | None) -> dict[str, tuple[list[int], list]]:
    """Start values grouped by FMI type: ``{"Real": (vrs, values), ...}``."""
    by_name = {v.name: v for v in md.modelVariables}
    out: dict[str, tuple[list[int], list]] = {"Real": ([], []), "Integer": ([], []), "Boolean": ([], [])}
    for name, value in (values or {}).items():
        if name not in by_name:
            raise KeyError(f"{md.modelName} has no variable {name!r}")
        v = by_name[name]
        cast = {"Real": float, "Integer": int, "Boolean": bool}[v.type]
        out[v.type][0].append(v.valueReference)
        out[v.type][1].append(cast(value))
    return out


def set_start_values(slave, typed: Mapping[str, tuple[list[int], list]]) -> None:
    """Set values grouped by :func:`typed_values` on an fmpy ``FMU2Slave``."""
    for kind, setter in (("Real", slave.setReal), ("Integer", slave.setInteger), ("Boolean", slave.setBoolean)):
        vrs, vals = typed[kind]
        if vrs:
            setter(vrs, vals)


def lifecycle_cycles(fmu: str | Path, cycles: int = 50, steps: int = 100, step: float = 1e-3,
                     start_values: Mapping[str, float] | None = None,
                     inputs: Mapping[str, float] | None = None, collect: bool = False) -> dict:
    """Instantiate, initialize, step, read, terminate and free ``fmu`` ``cycles`` times.

    The slaves' variable accessors hold the slave weakly, so a freed instance is
    released by reference counting (``docs/fmi_hardening.md``, "Leak"). The FMUs run
    in this process's interpreter (pythonfmu reuses an initialized interpreter), so
    ``collect=True`` can run ``gc.collect()`` after each free, which a host that is
    not Python cannot do; it shows what is left to the cyclic collector.

    Parameters
    ----------
    fmu : path
        The FMU (extracted once; its library is loaded again for every cycle).
    cycles, steps : int
        Number of cycles and of ``fmi2DoStep`` calls per cycle.
    step : float
        Communication step, s.
    start_values : mapping, optional
        Parameter name to value (Real, Integer or Boolean), set before initialization.
    inputs : mapping, optional
        Real input name to value, set before every step (unnamed inputs: 0).
    collect : bool
        Run ``gc.collect()`` after each ``fmi2FreeInstance``.

    Returns
    -------
    dict
        ``rss_before_mb``, ``rss_mb`` (after each cycle), ``growth_mb`` (last minus
        first cycle), ``slope_mb_per_cycle`` (cycles 2..), ``cycle_s`` (wall time
        of each cycle), ``identical`` (every cycle's outputs equal the first's bit
        for bit), ``finite``, ``outputs`` (number read) and ``nonzero`` (of the
        first cycle's outputs).
    """
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    out_vr, _ = _real_vrs(md, "output")
    in_vr, in_val = _real_vrs(md, "input", inputs)
    par = typed_values(md, start_values)
    unzip = extract(str(fmu))
    rss, times, first, identical, finite = [], [], None, True, True
    before = rss_mb()
    try:
        for _ in range(cycles):
            t0 = time.perf_counter()
            slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                              modelIdentifier=md.coSimulation.modelIdentifier, instanceName="cycle")
            slave.instantiate(loggingOn=False)
            slave.setupExperiment(startTime=0.0)
            set_start_values(slave, par)
            slave.enterInitializationMode()
            slave.exitInitializationMode()
            for k in range(steps):
                if in_vr:
                    slave.setReal(in_vr, in_val)
                slave.doStep(currentCommunicationPoint=k * step, communicationStepSize=step)
            y = np.array(slave.getReal(out_vr))
            slave.terminate()
            slave.freeInstance()  # also unloads fmpy's handle to the library
            del slave
            if collect:
                gc.collect()
            times.append(time.perf_counter() - t0)
            rss.append(rss_mb())
            finite &= bool(np.all(np.isfinite(y)))
            if first is None:
                first = y
            else:
                identical &= bool(np.array_equal(y, first))
    finally:
        shutil.rmtree(unzip, ignore_errors=True)
    return {
        "fmu": Path(fmu).name, "cycles": cycles, "steps": steps, "collect": collect,
        "rss_before_mb": before, "rss_mb": rss,
        "growth_mb": rss[-1] - rss[0], "growth_from_start_mb": rss[-1] - before,
        "slope_mb_per_cycle": _slope(rss[1:]),
        "cycle_s": times, "first_cycle_s": times[0], "median_cycle_s": float(np.median(times[1:] or times)),
        "identical": identical, "finite": finite,
        "outputs": len(out_vr), "nonzero": int(np.count_nonzero(first)),
    }


# =========================================================================== long closed loop
def long_run(plant: str | Path, controller: str | Path, stop: float = 200.0, chunk: float = 10.0,
             step: float = 1e-3, plant_start_values: Mapping[str, Any] | None = None,
             controller_start_values: Mapping[str, Any] | None = None, record_every: int = 100) -> dict:
    """The closed loop for ``stop`` seconds, in ``chunk`` pieces, with the RSS after each.

    A failed FMI call (the plant refuses a step whose state blew up) ends the run
    early; it is reported in ``error`` and ``reached_s``.

    Returns
    -------
    dict
        ``time_s`` and ``rss_mb`` after each chunk, ``rss_growth_mb`` (from the end of
        the second chunk to the end), ``rss_slope_mb_per_100s`` (from the second chunk
        on), ``energy`` at 0, 1, 10, 50, 100 and ``stop`` s (those reached) and the same
        for ``energy_hat``, ``finite``, ``max_energy_after_10s``, ``reached_s``,
        ``error`` (None, or the failed call), ``wall_s``, ``init_s`` and ``us_per_step``.
    """
    from cosim.master import CoSimulation, CosimError

    n_chunks = round(stop / chunk)
    if n_chunks < 1 or abs(n_chunks * chunk - stop) > 1e-9 * stop:
        raise ValueError(f"stop = {stop} must be a whole number of chunks of {chunk}")
    sim = CoSimulation(plant, controller, stop=stop, step=step, plant_start_values=plant_start_values,
                       controller_start_values=controller_start_values,
                       record=["energy", "energy_hat", "energy_physical"], record_every=record_every,
                       progress=False)
    times, rss, error = [], [], None
    wall0 = time.perf_counter()
    with sim:
        for i in range(1, n_chunks + 1):
            try:
                sim.advance(until=i * chunk)
            except CosimError as exc:  # e.g. the plant refusing a step whose state blew up
                error = {"time_s": exc.time, "fmu": exc.fmu, "function": exc.function, "status": exc.status,
                         "message": str(exc).splitlines()[-1].strip()}
                break
            times.append(sim.time)
            rss.append(rss_mb())
        res = sim.result()
    wall = time.perf_counter() - wall0
    e, eh = res["energy"], res["energy_hat"]
    reached = float(res.time[-1])
    marks = [t for t in (0.0, 1.0, 10.0, 50.0, 100.0, stop) if t <= reached]
    at = {f"{t:g}": float(np.interp(t, res.time, e)) for t in marks}
    at_hat = {f"{t:g}": float(np.interp(t, res.time, eh)) for t in marks}
    late = res.time >= min(10.0, stop)
    base = 1 if len(rss) > 1 else 0
    return {
        "plant_start_values": dict(plant_start_values or {}), "stop_s": stop, "step_s": step,
        "reached_s": reached, "error": error, "time_s": times, "rss_mb": rss,
        "rss_growth_mb": rss[-1] - rss[base] if rss else None,
        "rss_slope_mb_per_100s": _slope(rss[base:]) * 100.0 / chunk,
        "energy": at, "energy_hat": at_hat,
        "max_energy_after_10s": float(e[late].max()) if late.any() else None,
        "finite": bool(np.all(np.isfinite(res.values))),
        "wall_s": wall, "init_s": res.info["init_time_s"],
        "us_per_step": res.info["wall_time_s"] / res.info["steps_done"] * 1e6,
    }
