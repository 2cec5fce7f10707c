"""Speed of the closed loop through both FMUs, against the same numerics in process.

The paper's 10 s closed loop with the controller's default settings, at a 1 ms
communication step, run

1. through ``ElasticPlate.fmu`` and ``PlateController.fmu`` with the fmpy master
   (:func:`cosim.master.run_cosimulation`), once for each entry library: the shim's
   own (``shim/fmi2_python.c``, keys without suffix) and pythonfmu's, the fallback
   build (keys ending in ``_pythonfmu``);
2. with the same numerics in process (:func:`plate_studies.inprocess.run_inprocess`),

alternating in the same run, ``--repeat`` times; all record the plant's energy
every 1000 steps (a reconstruction of the whole field), the FMU runs also every
exchanged output then. Times are the stepping loops' (initialization apart) and
medians; ``entry_ratio`` is the median of the per-run ratios fallback / shim, and
``entry_outputs_rel`` the largest difference between the two entries' recorded
outputs relative to each family's largest value. Then, from fmpy with the master's
preallocated buffers, the exchange cost of each FMU per step (median over ``--steps``)
for each entry:

* plant: ``fmi2SetReal`` of U1..U3, ``fmi2DoStep``, ``fmi2GetReal`` of the outputs
  the controller reads;
* controller: ``fmi2SetReal`` of all its inputs, ``fmi2DoStep``, ``fmi2GetReal`` of
  U1..U3;

and each FMU's step numerics in process (``plant_step_us``: ``PlateModel.step`` and
``edge_measurements``; ``controller_step_us``: ``PlateControllerCore.step``), so that
``*_beyond_step_us`` is the exchange cost beyond the FMU's own numerics; and the
controller's initialization with an empty kernel cache, in a child process.

Usage::

    python benchmarks/cosim.py [--json] [--observer-nx 50] [--stop 10] [--repeat 3] [--steps 3000]
                               [--no-init] [--fmu-dir DIR] [--fallback-dir DIR]

``--fmu-dir`` and ``--fallback-dir``: FMUs built with ``--entry shim`` and ``--entry
pythonfmu`` (default: built into ``dist/`` and a temporary folder).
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
from cosim.extraction import extracted  # noqa: E402
from cosim.master import run_cosimulation  # noqa: E402
from fmu_common.contract import LOADS  # noqa: E402
from fmu_controller.controller import MEASUREMENTS, ControllerSettings, PlateControllerCore  # noqa: E402
from fmu_plate.plate2d import PlateGrid, PlateModel, PlateState  # noqa: E402

__all__ = ["closed_loop_times", "exchange_us", "main", "step_numerics_us"]

TARGETS = {"rtf": ">= 5 (>= 3 at observer_nx = 100)", "overhead": "<= 1.15",
           "final_energy_rel": "<= 1e-9", "entry_outputs_rel": "<= 1e-12",
           "plant_beyond_step_us": "<= 40", "controller_beyond_step_us": "<= 40",
           "controller_init_cold_s": "<= 3"}
ENTRIES = ("shim", "pythonfmu")


def _exchanged(stations: int) -> list[str]:
    """The names of everything the loop exchanges, and the plant's energy."""
    return ([f"{m}[{j + 1}]" for m in MEASUREMENTS for j in range(stations)]
            + [f"{u}[{j + 1}]" for u in LOADS for j in range(stations)] + ["energy"])


def _max_family_rel(a, b) -> float:
    """Largest ``|a - b|`` over each family, relative to the family's largest ``|b|``."""
    sys.path.insert(0, str(REPO / "tests"))
    from pin_compare import by_family

    fa, fb = by_family(a.names, a.values), by_family(b.names, b.values)
    worst = 0.0
    for fam, ref in fb.items():
        scale = float(np.abs(ref).max())
        diff = float(np.abs(fa[fam] - ref).max())
        worst = max(worst, diff / scale if scale > 0 else (0.0 if diff == 0 else np.inf))
    return worst


def closed_loop_times(fmus: dict, observer_nx: int, stop: float, repeat: int) -> dict:
    """Stepping wall times (medians of ``repeat``) of the closed loop through the FMUs and in process.

    ``fmus`` maps each of :data:`ENTRIES` to its FMUs. ``fmi_s`` is the master's stepping
    time (``info["wall_time_s"]``, every FMI call of every step and the recording), with
    the suffix ``_pythonfmu`` for the fallback build; ``inprocess_s`` the in-process loop
    (``info["loop_s"]``); the initializations (both FMUs build their models) are reported
    apart, as ``init_*_s``. ``overhead`` and ``entry_ratio`` are medians of per-run ratios.
    """
    wall = {e: [] for e in ENTRIES}
    init = {e: [] for e in ENTRIES}
    inproc, init_in, energies, rel = [], [], [], []
    record = _exchanged(ControllerSettings().stations)
    for _ in range(repeat):
        runs = {}
        for entry in ENTRIES:
            runs[entry] = run_cosimulation(fmus[entry]["ElasticPlate"], fmus[entry]["PlateController"], stop=stop,
                                           step=1e-3, record=record, record_every=1000, progress=False,
                                           controller_start_values={"observer_nx": observer_nx})
            wall[entry].append(runs[entry].info["wall_time_s"])
            init[entry].append(runs[entry].info["init_time_s"])
        ref = run_inprocess(settings=ControllerSettings(observer_nx=observer_nx), stop=stop, step=1e-3,
                            record_every=1000, record_final=True)
        inproc.append(ref.info["loop_s"])
        init_in.append(ref.info["init_s"])
        energies.append((float(runs["shim"]["energy"][-1]), float(ref.energy[-1])))
        rel.append(_max_family_rel(runs["shim"], runs["pythonfmu"]))
    res = {"inprocess_s": float(np.median(inproc)), "init_inprocess_s": float(np.median(init_in)),
           "final_energy_fmi": energies[-1][0], "final_energy_inprocess": energies[-1][1],
           "entry_ratio": float(np.median(np.array(wall["pythonfmu"]) / np.array(wall["shim"]))),
           "entry_outputs_rel": max(rel)}
    for entry in ENTRIES:
        sfx = "" if entry == "shim" else f"_{entry}"
        fmi_s = float(np.median(wall[entry]))
        res.update({f"fmi_s{sfx}": fmi_s, f"rtf{sfx}": stop / fmi_s,
                    f"overhead{sfx}": float(np.median(np.array(wall[entry]) / np.array(inproc))),
                    f"init_fmi_s{sfx}": float(np.median(init[entry]))})
    return res


def step_numerics_us(observer_nx: int, steps: int) -> dict:
    """Median time of each FMU's step numerics in process (us): what its ``do_step`` computes.

    The closed loop from the paper's state at 1 ms: ``plant_step_us`` is
    ``PlateModel.step`` with ``edge_measurements`` (the plant FMU computes its edge
    outputs in the step), ``controller_step_us`` is ``PlateControllerCore.step``.
    """
    settings = ControllerSettings(observer_nx=observer_nx)
    plant = PlateModel(settings.params, PlateGrid(stations=settings.stations), dt_max=1e-3)
    core = PlateControllerCore(settings, dt=1e-3)
    state = plant.initial_state(1.0)
    y = plant.edge_measurements(state)
    u = core.start(y)
    tp, tc = [], []
    for _ in range(steps):
        a = time.perf_counter()
        state = plant.step(PlateState(state.t, state.z), 1e-3, u[0], u[1], u[2])
        y = plant.edge_measurements(state)
        b = time.perf_counter()
        u = core.step(y)
        tc.append(time.perf_counter() - b)
        tp.append(b - a)
    return {"plant_step_us": float(np.median(tp) * 1e6), "controller_step_us": float(np.median(tc) * 1e6)}


def _slave(path: Path, name: str, unzip: str):
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=name, instanceName="bench")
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
        with extracted(fmus[name]) as unzip:
            out[f"{label}_exchange_us"] = _exchange_us(*_slave(fmus[name], name, unzip), ins, outs, params,
                                                       rng.normal(scale=1e-3, size=(16, len(ins))), steps)
    return out


def _exchange_us(s, vr: dict, ins: list[str], outs: list[str], params: dict, samples: np.ndarray,
                 steps: int) -> float:
    """Median of set inputs + doStep + get outputs on an initialized ``s`` (us); frees ``s``."""
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    for par, value in params.items():
        s.setInteger([vr[par]], [value])
    s.enterInitializationMode()
    s.exitInitializationMode()
    vin, bin_, nin = _buffers([vr[n] for n in ins])
    vout, bout, _ = _buffers([vr[n] for n in outs])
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
    return float(np.median(times) * 1e6)


def _measure(fmus: dict, a: argparse.Namespace) -> dict:
    res = {"stop": a.stop, "step": 1e-3, "observer_nx": a.observer_nx,
           **closed_loop_times(fmus, a.observer_nx, a.stop, a.repeat)}
    for entry in ENTRIES:  # the numerics just before each entry's exchange: the same load on the machine
        sfx = "" if entry == "shim" else f"_{entry}"
        numerics = step_numerics_us(a.observer_nx, a.steps)
        res.update({f"{key}{sfx}": value for key, value in numerics.items()})
        for key, value in exchange_us(fmus[entry], a.observer_nx, a.steps).items():
            res[f"{key}{sfx}"] = value
            part = key.split("_")[0]
            res[f"{part}_beyond_step_us{sfx}"] = value - numerics[f"{part}_step_us"]
    return res


def _table(res: dict, a: argparse.Namespace) -> None:
    rel = abs(res["final_energy_fmi"] - res["final_energy_inprocess"]) / abs(res["final_energy_inprocess"])
    print(f"closed loop, {a.stop:g} s at 1 ms, observer_nx = {a.observer_nx}, median of {a.repeat}; "
          "columns: shim, pythonfmu (fallback)")
    both = lambda k, f: (f.format(res[k]), f.format(res[f"{k}_pythonfmu"]))  # noqa: E731
    rows = [("through both FMUs", *both("fmi_s", "{:.3f} s"), ""),
            ("same numerics in process", f"{res['inprocess_s']:.3f} s", "", ""),
            ("real-time factor", *both("rtf", "{:.2f}"), TARGETS["rtf"]),
            ("FMI / in-process", *both("overhead", "{:.3f}"), TARGETS["overhead"]),
            ("fallback / shim", f"{res['entry_ratio']:.2f}", "", ""),
            ("outputs, shim vs fallback", f"{res['entry_outputs_rel']:.1e}", "", TARGETS["entry_outputs_rel"]),
            ("final energy, FMI vs in process", f"{rel:.1e}", "", TARGETS["final_energy_rel"])]
    for part in ("plant", "controller"):
        rows += [(f"{part} exchange", *both(f"{part}_exchange_us", "{:.1f} us"), ""),
                 (f"{part} step numerics in process", *both(f"{part}_step_us", "{:.1f} us"), ""),
                 (f"{part} beyond its step", *both(f"{part}_beyond_step_us", "{:.1f} us"),
                  TARGETS[f"{part}_beyond_step_us"])]
    if "controller_init_cold_s" in res:
        rows.append(("controller init, empty cache", f"{res['controller_init_cold_s']:.2f} s", "",
                     TARGETS["controller_init_cold_s"]))
    for name, shim, fallback, target in rows:
        print(f"  {name:34s} {shim:>12s} {fallback:>12s}   {target}")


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
    ap.add_argument("--fallback-dir", type=Path, default=None,
                    help="FMUs built with --entry pythonfmu (default: built into a temporary folder)")
    a = ap.parse_args(argv)
    from fmu_build import build, fmus_or_build

    shim = build(a.fmu_dir, quiet=True) if a.fmu_dir is not None else build(quiet=True)
    with fmus_or_build(a.fallback_dir, prefix="cosim_fallback_", entry="pythonfmu") as fallback:
        res = _measure({"shim": shim, "pythonfmu": fallback}, a)
    if not a.no_init:
        sys.path.insert(0, str(REPO / "benchmarks"))
        from controller import init_time

        with tempfile.TemporaryDirectory() as cache:
            res["controller_init_cold_s"] = init_time(shim["PlateController"], Path(cache), a.observer_nx)
    if a.json:
        print(json.dumps(res))
    else:
        _table(res, a)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
