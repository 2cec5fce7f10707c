"""Benchmark of the PlateController FMU.

Prints (or ``--json``) for N = 3, Ns = 37 and a 1 ms step:

* ``doStep`` median through fmpy, and the full exchange (setReal of the 333
  measurements, doStep, getReal of the 111 loads);
* initialization with an empty kernel cache (a fresh ``FMU_CONTROLLER_CACHE``,
  in a child process so that nothing is shared) and with a warm one.

Usage::

    python benchmarks/controller.py [--json] [--fmu PATH] [--steps N]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from cosim.extraction import extracted  # noqa: E402
from fmu_controller.controller import MEASUREMENTS  # noqa: E402

_INIT_CHILD = """
import sys, time
from cosim.extraction import extracted_until_exit
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
path, observer_nx = sys.argv[1], int(sys.argv[2])
md = read_model_description(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
s = FMU2Slave(guid=md.guid, unzipDirectory=extracted_until_exit(path), modelIdentifier="PlateController", instanceName="b")
s.instantiate()
s.setupExperiment(startTime=0.0)
s.setInteger([vr["observer_nx"]], [observer_nx])
s.enterInitializationMode()
t = time.perf_counter()
s.exitInitializationMode()
print("INIT", time.perf_counter() - t)
s.terminate(); s.freeInstance()
"""


def init_time(fmu: Path, cache: Path, observer_nx: int = 50) -> float:
    """Seconds of ``fmi2ExitInitializationMode`` in a child process with the kernel cache ``cache``."""
    env = dict(os.environ, FMU_CONTROLLER_CACHE=str(cache))
    out = subprocess.run([sys.executable, "-c", _INIT_CHILD, str(fmu), str(observer_nx)], env=env, capture_output=True,
                         text=True, timeout=900, check=True).stdout
    return float(out.split("INIT")[1].split()[0])


def step_times(fmu: Path, steps: int) -> dict:
    """Median doStep and exchange (set + doStep + get) of the controller FMU over ``steps`` steps (us)."""
    with extracted(fmu) as unzip:
        return _step_times(fmu, unzip, steps)


def _step_times(fmu: Path, unzip: str, steps: int) -> dict:
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    ns = sum(1 for v in md.modelVariables if v.name.startswith("w["))
    vin = [vr[f"{m}[{j + 1}]"] for m in MEASUREMENTS for j in range(ns)]
    vout = [vr[f"U{c}[{j + 1}]"] for c in (1, 2, 3) for j in range(ns)]
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier="PlateController", instanceName="bench")
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    rng = np.random.default_rng(0)
    meas = [list(rng.normal(scale=1e-3, size=len(vin))) for _ in range(16)]
    s.setReal(vin, meas[0])
    s.getReal(vout)
    t_step, t_all = [], []
    t = 0.0
    for k in range(steps):
        a = time.perf_counter()
        s.setReal(vin, meas[k % 16])
        b = time.perf_counter()
        s.doStep(t, 1e-3)
        c = time.perf_counter()
        s.getReal(vout)
        d = time.perf_counter()
        t_step.append(c - b)
        t_all.append(d - a)
        t += 1e-3
    s.terminate()
    s.freeInstance()
    return {"doStep_median_us": float(np.median(t_step) * 1e6),
            "exchange_median_us": float(np.median(t_all) * 1e6), "steps": steps}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--fmu", type=Path, default=None, help="PlateController.fmu (default: build into dist/)")
    ap.add_argument("--steps", type=int, default=3000)
    a = ap.parse_args(argv)
    if a.fmu is None:
        from fmu_build import build

        a.fmu = build(quiet=True)["PlateController"]
    with tempfile.TemporaryDirectory() as cache:
        cold = init_time(a.fmu, Path(cache))
        warm = [init_time(a.fmu, Path(cache)) for _ in range(3)]
    res = {"fmu": str(a.fmu), "init_cold_s": cold, "init_warm_s_median": float(np.median(warm)),
           **step_times(a.fmu, a.steps),
           "targets": {"doStep_us": 100, "init_cold_s": 5.0, "init_warm_s": 0.5}}
    if a.json:
        print(json.dumps(res, indent=1))
    else:
        print("PlateController (N=3, Ns=37, 1 ms)        measured      target")
        print(f"  doStep median (fmpy)           {res['doStep_median_us']:10.1f} us   <= 100 us")
        print(f"  setReal+doStep+getReal median  {res['exchange_median_us']:10.1f} us")
        print(f"  init, empty kernel cache       {cold:10.2f} s    <= 5 s")
        print(f"  init, warm cache (median of 3) {res['init_warm_s_median']:10.2f} s    <= 0.5 s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
