"""Endurance, FMU state and reset of the two FMUs (issue 8).

- 50 cycles of load, instantiate, initialize, 100 steps, getReal, terminate, free
  in this process, resident memory growth <= 20 MB without ``gc.collect()``, every
  cycle reproducing the first bit for bit. The slaves' variable accessors hold the
  slave weakly (:mod:`fmu_common.fmi_guard`), so a freed instance is released by
  reference counting, as a host that is not Python needs (``benchmarks/endurance.py``
  runs 500 cycles; ``docs/fmi_hardening.md``, "Leak").
- FMU state: a closed-loop run saved at t = 5 s, run on, restored (as the FMU
  states and as serialized bytes into fresh instances) and re-run gives
  bit-identical outputs.
- fmi2Reset followed by a new initialization reproduces a fresh instance.
- (slow) the paper's closed loop on a plate with Kelvin-Voigt damping 1e-3 for
  ``LONG_STOP`` s stays finite and converged with flat memory. On the paper's
  undamped plate the loop is not stable (README, "Where the results differ from
  the paper"): ``benchmarks/endurance.py --only long`` runs both for 200 s.

The plant uses a coarse grid where the numbers do not matter (lifecycle, reset),
so that its initialization is cheap.
"""
from __future__ import annotations

import gc
import shutil

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from cosim.master import CoSimulation
from plate_studies import endurance as bench

COARSE_PLANT = {"nx": 4, "ny_per_station": 1}
MAX_GROWTH_MB = 20.0
#: Length of the slow closed-loop run, s (benchmarks/endurance.py runs 200 s, about 3.5 minutes).
LONG_STOP = 60.0


# ----------------------------------------------------------------------------- lifecycle memory
@pytest.mark.slow  # 10 to 20 s for the plant (coarse grid), 20 to 45 s for the controller
@pytest.mark.parametrize("name", ["ElasticPlate", "PlateController"])
def test_fifty_lifecycles_keep_memory_flat(name, project_fmus):
    fmu = project_fmus[name]
    if name == "ElasticPlate":
        kw = {"start_values": COARSE_PLANT}
    else:
        kw = {"inputs": bench.smooth_edge_inputs(read_model_description(str(fmu)))}
    gc.disable()  # what a host that is not Python gets: no cyclic collection at all
    try:
        r = bench.lifecycle_cycles(fmu, cycles=50, steps=100, collect=False, **kw)
    finally:
        gc.enable()
    assert r["finite"] and r["identical"], r
    assert r["nonzero"] > r["outputs"] // 2
    assert r["growth_mb"] <= MAX_GROWTH_MB, r["rss_mb"]
    assert r["slope_mb_per_cycle"] < MAX_GROWTH_MB / 50, r["rss_mb"]  # no steady leak of 20 MB per 50 cycles


@pytest.mark.parametrize("name", ["ElasticPlate", "PlateController"])
def test_freed_instance_is_released_without_cyclic_gc(name, project_fmus):
    fmu = project_fmus[name]
    md = read_model_description(str(fmu))
    unzip = extract(str(fmu))
    gc.collect()
    gc.disable()
    try:
        s = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=name, instanceName="gc")
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        if name == "ElasticPlate":
            bench.set_start_values(s, bench.typed_values(md, COARSE_PLANT))
        s.enterInitializationMode()
        s.exitInitializationMode()
        s.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
        s.terminate()
        s.freeInstance()
        alive = sum(type(o).__name__ == name for o in gc.get_objects())
    finally:
        gc.enable()
        gc.collect()
        shutil.rmtree(unzip, ignore_errors=True)
    assert sum(type(o).__name__ == name for o in gc.get_objects()) == 0  # the collector does free it
    assert alive == 0


# ----------------------------------------------------------------------------- FMU state
def _tail(sim: CoSimulation, t_from: float) -> tuple[np.ndarray, np.ndarray]:
    res = sim.result()
    keep = res.time > t_from + 1e-12
    return res.time[keep], res.values[keep]


@pytest.mark.slow
def test_state_restore_and_deserialize_reproduce_bit_for_bit(project_fmus):
    plant, ctrl = project_fmus["ElasticPlate"], project_fmus["PlateController"]
    kw = dict(stop=5.5, step=1e-3, record_every=50, progress=False)  # every Real output of both FMUs
    with CoSimulation(plant, ctrl, **kw) as sim:
        sim.advance(until=5.0)
        saved = sim.get_state()
        blob = sim.serialize_state(saved)
        sim.advance()
        t1, y1 = _tail(sim, 5.0)
        sim.set_state(saved)
        assert sim.time == 5.0
        sim.advance()
        t2, y2 = _tail(sim, 5.0)
        sim.free_state(saved)
    assert len(t1) == 10 and np.all(np.isfinite(y1))
    assert np.count_nonzero(y1[-1]) > y1.shape[1] // 2
    np.testing.assert_array_equal(t2, t1)
    np.testing.assert_array_equal(y2, y1)

    # serialized state into fresh instances (another instantiation, same FMUs)
    with CoSimulation(plant, ctrl, **kw) as fresh:
        fresh.set_state(fresh.deserialize_state(blob))
        assert fresh.time == 5.0
        fresh.advance()
        t3, y3 = _tail(fresh, 5.0)
    np.testing.assert_array_equal(t3, t1)
    np.testing.assert_array_equal(y3, y1)


# ----------------------------------------------------------------------------- reset
def _initialize_and_step(s: FMU2Slave, md, start_values: dict, inputs: dict, steps: int = 100) -> np.ndarray:
    s.setupExperiment(startTime=0.0)
    bench.set_start_values(s, bench.typed_values(md, start_values))
    s.enterInitializationMode()
    s.exitInitializationMode()
    by_name = {v.name: v.valueReference for v in md.modelVariables}
    in_vr, in_val = [by_name[n] for n in inputs], list(inputs.values())
    for k in range(steps):
        if in_vr:
            s.setReal(in_vr, in_val)
        s.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
    return np.array(s.getReal([v.valueReference for v in md.modelVariables
                               if v.causality == "output" and v.type == "Real"]))


@pytest.mark.parametrize("name", ["ElasticPlate", "PlateController"])
def test_reset_then_initialization_reproduces_a_fresh_instance(name, project_fmus):
    fmu = project_fmus[name]
    md = read_model_description(str(fmu))
    if name == "ElasticPlate":
        first, second, inputs = {**COARSE_PLANT, "ic_scale": 0.5, "theta": 0.2}, COARSE_PLANT, {}
    else:
        first, second = {"delta1": 2.0, "l1": 9.0}, {}
        inputs = bench.smooth_edge_inputs(md)
    unzip = extract(str(fmu))
    try:
        fresh = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=name, instanceName="fresh")
        fresh.instantiate()
        y_fresh = _initialize_and_step(fresh, md, second, inputs)
        fresh.terminate()
        fresh.freeInstance()

        s = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=name, instanceName="reset")
        s.instantiate()
        y_first = _initialize_and_step(s, md, first, inputs)  # other parameters, and 100 steps on
        s.terminate()
        s.reset()  # pythonfmu 0.7: constructs the Python slave anew (start values back to defaults)
        y_reset = _initialize_and_step(s, md, second, inputs)
        s.terminate()
        s.freeInstance()
    finally:
        shutil.rmtree(unzip, ignore_errors=True)
    assert not np.array_equal(y_first, y_fresh)  # the first run really was different
    np.testing.assert_array_equal(y_reset, y_fresh)


# ----------------------------------------------------------------------------- long run
@pytest.mark.slow  # about a minute
def test_long_damped_closed_loop_stays_finite_converged_with_flat_memory(project_fmus):
    r = bench.long_run(project_fmus["ElasticPlate"], project_fmus["PlateController"], stop=LONG_STOP, chunk=10.0,
                       plant_start_values={"damping": bench.DAMPING})
    assert r["error"] is None and r["reached_s"] == LONG_STOP, r["error"]
    assert r["finite"], r
    e = r["energy"]
    assert r["max_energy_after_10s"] <= e["10"], e  # converged: no regrowth after 10 s
    assert e[f"{LONG_STOP:g}"] < 1e-6 * e["0"], e
    assert r["rss_growth_mb"] <= 5.0, r["rss_mb"]  # from t = 20 s to the end
