"""Benchmark of the ElasticPlate plant: speed, grid convergence, open-loop energy.

Prints, for the default grid and a 1 ms communication step:

1. ``doStep`` through fmpy (median over many steps), plus the cost of a full
   exchange (``setReal`` of the 111 inputs, ``doStep``, ``getReal`` of the 333
   edge outputs) and of reading every output;
2. the grid-convergence table: free-edge modal amplitudes at t = 10 (w_n, alpha_n
   for n = 1..3, beta_n for n = 0..3) from the paper's initial state, U = 0, on
   the default grid and on the grid twice as fine in x and y, with relative
   differences per entry and per family (difference over the family's largest
   amplitude); ``--orders`` adds refinement sequences in y and in x with
   observed orders;
3. the open-loop energy over 60 s (Omega_a and the mechanical energy), with
   fitted growth rates against the spectral abscissa.

``--before`` also times the plate as before issue 21 (``ic_filter_speed_tolerance = 1e9``,
``trigonometric_loads = false``) in the same run, alternating the two instances' steps so that
both see the same machine load.

Usage::

    python benchmarks/plant.py [--json] [--fmu PATH] [--steps N] [--orders] [--before]
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from fmu_common.parameters import PlateParameters  # noqa: E402
from fmu_common.contract import EDGE_MEASUREMENTS  # noqa: E402
from fmu_plate.plate2d import PlateGrid, PlateModel  # noqa: E402

EDGE = EDGE_MEASUREMENTS
LABELS = [f"w_{n}" for n in (1, 2, 3)] + [f"alpha_{n}" for n in (1, 2, 3)] + [f"beta_{n}" for n in (0, 1, 2, 3)]
FAMILIES = {"w": slice(0, 3), "alpha": slice(3, 6), "beta": slice(6, 10)}


def edge_amplitudes(grid: PlateGrid, t_end: float = 10.0, dt: float = 1e-3) -> np.ndarray:
    """Free-edge modal amplitudes at ``t_end`` (paper's state, U = 0, trapezoid at ``dt``).

    Only transform indices 0..3 are built: the paper's state lives there and the
    blocks are exactly decoupled, so this equals the full model (tested).
    """
    model = PlateModel(PlateParameters(), grid, dt_max=dt, blocks=[0, 1, 2, 3])
    return model.free_edge_amplitudes(model.step(model.initial_state(), t_end))


def family_differences(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    return {f: float(np.abs(a[s] - b[s]).max() / np.abs(b[s]).max()) for f, s in FAMILIES.items()}


def convergence(orders: bool) -> dict:
    grid = PlateGrid()
    fine = grid.refined(2)
    a, b = edge_amplitudes(grid), edge_amplitudes(fine)
    out = {
        "default_grid": vars(grid) | {"ny": grid.ny, "nx_nodes": grid.nx_nodes},
        "fine_grid": vars(fine) | {"ny": fine.ny, "nx_nodes": fine.nx_nodes},
        "modes": LABELS,
        "default": a.tolist(),
        "fine": b.tolist(),
        "relative_difference": (np.abs(a - b) / np.abs(b)).tolist(),
        "family_difference": family_differences(a, b),
    }
    if orders:
        seqs = {
            "y (Q4, nx=8, ny_per_station 1,2,4,8)": [PlateGrid(8, 4, n) for n in (1, 2, 4, 8)],
            "x (Q4, ny_per_station=3, nx 4,8,16,32)": [PlateGrid(n, 4, 3) for n in (4, 8, 16, 32)],
            "joint (Q4, (nx, ny_per_station) = (8,1),(16,2),(32,4))": [PlateGrid(8 * 2**i, 4, 2**i) for i in range(3)],
        }
        out["orders"] = {}
        for label, grids in seqs.items():
            amps = [edge_amplitudes(g) for g in grids]
            d = np.array([max(family_differences(amps[i], amps[i + 1]).values()) for i in range(len(amps) - 1)])
            out["orders"][label] = {"successive_differences": d.tolist(),
                                    "observed_order": np.log2(d[:-1] / d[1:]).tolist()}
    return out


#: The plate FMU's start values that give the plant before issue 21 (docs/plate_initial_state.md section 9).
BEFORE_ISSUE_21 = {"ic_filter_speed_tolerance": 1e9, "trigonometric_loads": False}


def step_costs(fmu: Path, steps: int, variants: dict[str, dict]) -> dict[str, float]:
    """Median ``doStep`` [us] of one instance per variant (start values), the steps alternated."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    var = {v.name: v for v in md.modelVariables}
    unzipped = extract(str(fmu))
    insts, times = {}, {k: [] for k in variants}
    try:
        for name, start in variants.items():
            inst = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="ElasticPlate", instanceName=name)
            inst.instantiate()
            inst.setupExperiment(startTime=0.0)
            inst.enterInitializationMode()
            for key, value in start.items():
                setter = inst.setBoolean if var[key].type == "Boolean" else inst.setReal
                setter([var[key].valueReference], [value])
            inst.exitInitializationMode()
            insts[name] = inst
        for i in range(steps):
            for name, inst in insts.items():
                a = time.perf_counter()
                inst.doStep(i * 1e-3, 1e-3)
                times[name].append(time.perf_counter() - a)
    finally:
        for inst in insts.values():
            inst.terminate()
            inst.freeInstance()
        shutil.rmtree(unzipped, ignore_errors=True)
    return {name: float(np.median(t) * 1e6) for name, t in times.items()}


def fmu_benchmark(fmu: Path, steps: int, t_energy: float) -> dict:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = extract(str(fmu))
    try:
        inst = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="ElasticPlate", instanceName="bench")
        inst.instantiate()
        inst.setupExperiment(startTime=0.0)
        inst.enterInitializationMode()
        t0 = time.perf_counter()
        inst.exitInitializationMode()
        t_init = time.perf_counter() - t0
        ns = sum(1 for n in vr if n.startswith("U1["))
        in_vr = [vr[f"U{k}[{j}]"] for k in (1, 2, 3) for j in range(1, ns + 1)]
        edge_vr = [vr[f"{n}[{j}]"] for n in EDGE for j in range(1, ns + 1)]
        all_vr = [v.valueReference for v in md.modelVariables if v.causality == "output"]
        energy_vr = [vr["energy"], vr["energy_physical"]]
        zeros = [0.0] * len(in_vr)
        t, dt = 0.0, 1e-3
        step_t, cycle_t, all_t = [], [], []
        for i in range(steps):  # a full exchange every step; doStep timed alone inside it
            a = time.perf_counter()
            inst.setReal(in_vr, zeros)
            b = time.perf_counter()
            inst.doStep(t, dt)
            c = time.perf_counter()
            inst.getReal(edge_vr)
            d = time.perf_counter()
            t += dt
            step_t.append(c - b)
            cycle_t.append(d - a)
            if i % 50 == 0:
                e = time.perf_counter()
                inst.getReal(all_vr)
                all_t.append(time.perf_counter() - e)
        # open-loop energy from the paper's state: restart a second instance
        inst.terminate()
        inst.freeInstance()
        inst = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="ElasticPlate", instanceName="energy")
        inst.instantiate()
        inst.setupExperiment(startTime=0.0)
        inst.enterInitializationMode()
        inst.exitInitializationMode()
        times, omega, mech = [0.0], [], []
        e = inst.getReal(energy_vr)
        omega.append(e[0])
        mech.append(e[1])
        t = 0.0
        n_per = int(round(1.0 / dt))
        for second in range(int(round(t_energy))):
            for _ in range(n_per):
                inst.doStep(t, dt)
                t += dt
            e = inst.getReal(energy_vr)
            times.append(round(t, 9))
            omega.append(e[0])
            mech.append(e[1])
        inst.terminate()
        inst.freeInstance()
    finally:
        shutil.rmtree(unzipped, ignore_errors=True)
    times, omega, mech = np.array(times), np.array(omega), np.array(mech)
    fit = lambda e: float(np.polyfit(times, np.log(e), 1)[0])  # noqa: E731
    model = PlateModel(PlateParameters(), PlateGrid(), blocks=[0, 1, 2, 3])
    us = lambda x: float(np.median(x) * 1e6)  # noqa: E731
    return {
        "init_s": t_init,
        "doStep_median_us": us(step_t),
        "doStep_p90_us": float(np.percentile(step_t, 90) * 1e6),
        "exchange_median_us": us(cycle_t),
        "getReal_all_outputs_median_us": us(all_t),
        "steps": steps,
        "energy": {
            "t": times.tolist(),
            "omega_a": omega.tolist(),
            "physical": mech.tolist(),
            "growth_rate_omega_a": fit(omega),
            "growth_rate_physical": fit(mech),
            "omega_a_ratio_60s": float(omega[-1] / omega[0]),
            "physical_ratio_60s": float(mech[-1] / mech[0]),
            "spectral_abscissa_blocks_0_3": model.spectral_abscissa,
        },
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print JSON instead of tables")
    parser.add_argument("--fmu", type=Path, help="an ElasticPlate.fmu (built into a temporary folder if absent)")
    parser.add_argument("--steps", type=int, default=3000, help="timed doStep calls (default 3000)")
    parser.add_argument("--energy-time", type=float, default=60.0, help="open-loop energy horizon, s")
    parser.add_argument("--orders", action="store_true", help="also run refinement sequences (slower)")
    parser.add_argument("--before", action="store_true", help="also time the plate before issue 21, same run")
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory(prefix="plant_bench_") as tmp:
        fmu = args.fmu
        if fmu is None:
            from fmu_build import build_named

            fmu = build_named("ElasticPlate", tmp)
        speed = fmu_benchmark(fmu, args.steps, args.energy_time)
        if args.before:
            speed["doStep_median_us_default_vs_before"] = step_costs(
                fmu, args.steps, {"default": {}, "before issue 21": BEFORE_ISSUE_21})
    conv = convergence(args.orders)
    result = {"speed": speed, "convergence": conv}
    if args.json:
        print(json.dumps(result, indent=1))
        return 0
    g = conv["default_grid"]
    print(f"ElasticPlate, default grid: Q{g['x_order']} x {g['nx']} elements ({g['nx_nodes']} nodes) in x, "
          f"Q1 x {g['ny']} in y; dt = 1 ms")
    print(f"  initialization               {speed['init_s']:8.2f} s")
    print(f"  doStep (median, fmpy)        {speed['doStep_median_us']:8.1f} us   (p90 {speed['doStep_p90_us']:.1f} us)")
    print(f"  setReal+doStep+getReal(edge) {speed['exchange_median_us']:8.1f} us")
    print(f"  getReal(all outputs)         {speed['getReal_all_outputs_median_us']:8.1f} us")
    for name, us in speed.get("doStep_median_us_default_vs_before", {}).items():
        print(f"  doStep, alternated: {name:16s} {us:8.1f} us")
    f = conv["fine_grid"]
    print(f"\nFree-edge modal amplitudes at t = 10 (x 1e-3), default vs twice finer "
          f"(Q{f['x_order']} x {f['nx']}, Q1 x {f['ny']}):")
    print(f"  {'mode':>8} {'default':>11} {'fine':>11} {'rel.diff':>9}")
    for lab, a, b, r in zip(conv["modes"], conv["default"], conv["fine"], conv["relative_difference"]):
        print(f"  {lab:>8} {a * 1e3:11.5f} {b * 1e3:11.5f} {100 * r:8.3f}%")
    print("  per family (max difference / family max): "
          + ", ".join(f"{k} {100 * v:.3f}%" for k, v in conv["family_difference"].items()))
    for label, o in conv.get("orders", {}).items():
        print(f"  {label}: differences {np.round(np.array(o['successive_differences']) * 100, 3).tolist()} %, "
              f"observed order {np.round(o['observed_order'], 2).tolist()}")
    e = speed["energy"]
    print(f"\nOpen-loop energy over {e['t'][-1]:.0f} s (paper's state, U = 0):")
    print(f"  Omega_a   x{e['omega_a_ratio_60s']:.4f}, fitted growth rate {e['growth_rate_omega_a']:+.5f} 1/s")
    print(f"  physical  x{e['physical_ratio_60s']:.4f}, fitted growth rate {e['growth_rate_physical']:+.5f} 1/s")
    print(f"  spectral abscissa (blocks k <= 3) {e['spectral_abscissa_blocks_0_3']:+.5f} 1/s; "
          f"twice that {2 * e['spectral_abscissa_blocks_0_3']:+.5f} 1/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
