"""Benchmark of the paper's closed loop through both FMUs (issue 6).

The paper's 10 s closed loop (delta = 5, observer gains 5) at a 1 ms communication
step, run (1) through ``ElasticPlate.fmu`` and ``PlateController.fmu`` with the fmpy
master, and (2) with the same numerics in process (:func:`cosim.inprocess.run_inprocess`),
in the same run, alternating, ``--repeat`` times. Both record the energy every 100
steps. Prints wall times (medians), the real-time factor (simulated / wall time) and
the overhead ratio FMI / in-process.

Usage::

    python benchmarks/cosim.py [--json] [--stop 10] [--repeat 3]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from cosim.inprocess import run_inprocess  # noqa: E402
from cosim.master import run_cosimulation  # noqa: E402
from fmu_controller.controller import ControllerSettings  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--stop", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    import build_fmus

    fmus = build_fmus.build(quiet=True)
    fmi, inproc, energies = [], [], []
    for _ in range(a.repeat):
        t = time.perf_counter()
        res = run_cosimulation(fmus["ElasticPlate"], fmus["PlateController"], stop=a.stop, step=1e-3,
                               record=["energy"], record_every=100, progress=False)
        fmi.append(time.perf_counter() - t)
        t = time.perf_counter()
        ref = run_inprocess(settings=ControllerSettings(), stop=a.stop, step=1e-3, record_every=100)
        inproc.append(time.perf_counter() - t)
        energies.append((float(res["energy"][-1]), float(ref.energy[-1])))
    out = {
        "stop_s": a.stop, "step_s": 1e-3, "repeat": a.repeat,
        "fmi_wall_s_median": float(np.median(fmi)), "inprocess_wall_s_median": float(np.median(inproc)),
        "real_time_factor": a.stop / float(np.median(fmi)),
        "overhead_ratio": float(np.median(np.array(fmi) / np.array(inproc))),
        "final_energy_fmi_vs_inprocess": energies[-1],
        "targets": {"real_time_factor": ">= 2", "overhead_ratio": "<= 1.3"},
    }
    if a.json:
        print(json.dumps(out, indent=1))
    else:
        print(f"paper closed loop, {a.stop:g} s at 1 ms, median of {a.repeat}   measured    target")
        print(f"  through both FMUs (fmpy master)     {out['fmi_wall_s_median']:8.2f} s")
        print(f"  same numerics in process            {out['inprocess_wall_s_median']:8.2f} s")
        print(f"  real-time factor                    {out['real_time_factor']:8.2f}     >= 2")
        print(f"  overhead ratio FMI / in-process     {out['overhead_ratio']:8.2f}     <= 1.3")
        print(f"  final energy FMI, in-process        {energies[-1][0]:.4e}, {energies[-1][1]:.4e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
