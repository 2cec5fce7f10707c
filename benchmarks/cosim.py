"""Speed of the closed loop through both FMUs, against the same numerics in process.

The paper's 10 s closed loop with the controller's default settings, at a 1 ms
communication step, run

1. through ``ElasticPlate.fmu`` and ``PlateController.fmu`` with the fmpy master
   (:func:`cosim.master.run_cosimulation`), and
2. with the same numerics in process (:func:`plate_studies.inprocess.run_inprocess`),

alternating in the same run, ``--repeat`` times; both record the plant's energy
every 1000 steps (a reconstruction of the whole field). Times
are the stepping loops' (initialization apart) and medians. Then, from fmpy with the master's preallocated
buffers, the exchange cost of each FMU per step (median over ``--steps``):

* plant: ``fmi2SetReal`` of U1..U3, ``fmi2DoStep``, ``fmi2GetReal`` of the outputs
  the controller reads;
* controller: ``fmi2SetReal`` of all its inputs, ``fmi2DoStep``, ``fmi2GetReal`` of
  U1..U3;

and the controller's initialization with an empty kernel cache, in a child process.

Usage::

    python benchmarks/cosim.py [--json] [--observer-nx 50] [--stop 10] [--repeat 3] [--steps 3000]
                               [--no-init] [--fmu-dir DIR]
"""
from __future__ import annotations

import argparse
import ctypes
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from plate_studies.inprocess import run_inprocess  # noqa: E402
from cosim.master import run_cosimulation  # noqa: E402
from fmu_controller.controller import MEASUREMENTS, ControllerSettings  # noqa: E402

__all__ = ["closed_loop_times", "exchange_us", "main"]

TARGETS = {"rtf": ">= 5 (>= 3 at observer_nx = 100)", "overhead": "<= 1.15",
           "final_energy_rel": "<= 1e-9", "plant_exchange_us": "<= 120",
           "controller_exchange_us": "<= 80 (observer_nx = 50)", "controller_init_cold_s": "<= 3"}


def closed_loop_times(fmus: dict, observer_nx: int, stop: float, repeat: int) -> dict:
    """Stepping wall times (medians of ``repeat``) of the closed loop through the FMUs and in process.

    ``fmi_s`` is the master's stepping time (``info["wall_time_s"]``, every FMI call of
    every step and the recording), ``inprocess_s`` the in-process loop (``info["loop_s"]``);
    the initializations (both FMUs build their models) are reported apart, as ``init_*_s``.
    ``overhead`` is the median of the per-run ratios.
    """
    fmi, inproc, init_fmi, init_in, energies = [], [], [], [], []
    for _ in range(repeat):
        res = run_cosimulation(fmus["ElasticPlate"], fmus["PlateController"], stop=stop, step=1e-3,
                               record=["energy"], record_every=1000, progress=False,
                               controller_start_values={"observer_nx": observer_nx})
        fmi.append(res.info["wall_time_s"])
        init_fmi.append(res.info["init_time_s"])
        ref = run_inprocess(settings=ControllerSettings(observer_nx=observer_nx), stop=stop, step=1e-3,
                            record_every=1000, record_final=True)
        inproc.append(ref.info["loop_s"])
        init_in.append(ref.info["init_s"])
        energies.append((float(res["energy"][-1]), float(ref.energy[-1])))
    fmi_s, inproc_s = float(np.median(fmi)), float(np.median(inproc))
    return {"fmi_s": fmi_s, "inprocess_s": inproc_s, "rtf": stop / fmi_s,
            "overhead": float(np.median(np.array(fmi) / np.array(inproc))),
            "final_energy_fmi": energies[-1][0], "final_energy_inprocess": energies[-1][1],
            "init_fmi_s": float(np.median(init_fmi)), "init_inprocess_s": float(np.median(init_in))}


def _slave(path: Path, name: str):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=name, instanceName="bench")
    return s, {v.name: v.valueReference for v in md.modelVariables}


def _buffers(vrs: list[int]) -> tuple:
    vr = (ctypes.c_uint * len(vrs))(*vrs)
    buf = (ctypes.c_double * len(vrs))()
    return vr, buf, np.frombuffer(buf, dtype=np.float64)


def exchange_us(fmus: dict, observer_nx: int, steps: int) -> dict:
    """Median per-step exchange cost of each FMU, from fmpy with preallocated buffers (us)."""
    ns = ControllerSettings().stations
    names_in = [f"{m}[{j + 1}]" for m in MEASUREMENTS for j in range(ns)]
    names_u = [f"U{c}[{j + 1}]" for c in (1, 2, 3) for j in range(ns)]
    rng = np.random.default_rng(0)
    out = {}
    for label, name, ins, outs, params in (("plant", "ElasticPlate", names_u, names_in, {}),
                                           ("controller", "PlateController", names_in, names_u,
                                            {"observer_nx": observer_nx})):
        s, vr = _slave(fmus[name], name)
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        for par, value in params.items():
            s.setInteger([vr[par]], [value])
        s.enterInitializationMode()
        s.exitInitializationMode()
        vin, bin_, nin = _buffers([vr[n] for n in ins])
        vout, bout, _ = _buffers([vr[n] for n in outs])
        samples = rng.normal(scale=1e-3, size=(16, len(ins)))
        times = []
        t = 0.0
        for k in range(steps):
            nin[:] = samples[k % 16]
            a = time.perf_counter()
            s.fmi2SetReal(s.component, vin, len(ins), bin_)
            s.fmi2DoStep(s.component, t, 1e-3, 1)
            s.fmi2GetReal(s.component, vout, len(outs), bout)
            times.append(time.perf_counter() - a)
            t += 1e-3
        s.terminate()
        s.freeInstance()
        out[f"{label}_exchange_us"] = float(np.median(times) * 1e6)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--observer-nx", type=int, default=ControllerSettings().observer_nx)
    ap.add_argument("--stop", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--steps", type=int, default=3000, help="steps of each exchange measurement")
    ap.add_argument("--no-init", action="store_true", help="skip the cold initialization (a child process)")
    ap.add_argument("--fmu-dir", type=Path, default=None,
                    help="use the FMUs in this folder (default: build them into dist/)")
    a = ap.parse_args(argv)
    from fmu_build import build

    fmus = build(a.fmu_dir, quiet=True) if a.fmu_dir is not None else build(quiet=True)
    res = {"stop": a.stop, "step": 1e-3, "observer_nx": a.observer_nx,
           **closed_loop_times(fmus, a.observer_nx, a.stop, a.repeat),
           **exchange_us(fmus, a.observer_nx, a.steps)}
    if not a.no_init:
        sys.path.insert(0, str(REPO / "benchmarks"))
        from controller import init_time

        with tempfile.TemporaryDirectory() as cache:
            res["controller_init_cold_s"] = init_time(fmus["PlateController"], Path(cache), a.observer_nx)
    if a.json:
        print(json.dumps(res))
        return 0
    rel = abs(res["final_energy_fmi"] - res["final_energy_inprocess"]) / abs(res["final_energy_inprocess"])
    print(f"closed loop, {a.stop:g} s at 1 ms, observer_nx = {a.observer_nx}, median of {a.repeat}")
    rows = [("through both FMUs", f"{res['fmi_s']:.3f} s", ""),
            ("same numerics in process", f"{res['inprocess_s']:.3f} s", ""),
            ("real-time factor", f"{res['rtf']:.2f}", TARGETS["rtf"]),
            ("FMI / in-process", f"{res['overhead']:.3f}", TARGETS["overhead"]),
            ("final energy, relative difference", f"{rel:.1e}", TARGETS["final_energy_rel"]),
            ("plant exchange", f"{res['plant_exchange_us']:.1f} us", TARGETS["plant_exchange_us"]),
            ("controller exchange", f"{res['controller_exchange_us']:.1f} us", TARGETS["controller_exchange_us"])]
    if "controller_init_cold_s" in res:
        rows.append(("controller init, empty cache", f"{res['controller_init_cold_s']:.2f} s",
                     TARGETS["controller_init_cold_s"]))
    for name, value, target in rows:
        print(f"  {name:36s} {value:>12s}   {target}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
