"""Does a smooth spline x-basis remove the closed loop's floor (issue 21)? In-process measurements.

The plate with maximally smooth B-splines in x (``PlateGrid(x_basis="spline")``,
:mod:`fmu_plate.x_splines`) against the C0 Lagrange plate of today, in process
(:func:`plate_studies.inprocess.run_inprocess`, collocated controller, N = 3, l = 20).

Sections (``--section NAME [NAME ...]``):

``conserve``
    Largest ``|E_mech(t)/E_mech(0) - 1|`` over t = 1..10 s (1 ms, U = 0, theta = xi = damping = 0,
    every block) for the raw and filtered paper state and random fields
    (:func:`benchmarks.plate_floor.energy_drift`).
``convergence``
    Free-edge modal amplitudes at t = 10 (U = 0, 1 ms, blocks 0..3), raw and filtered paper
    state, each plate against its own 2x finer grid and against the 2x finer Lagrange grid.
``loop``
    E(10)/E(0) at delta = 1 and 5 and the energy rate on [6, 10] s at delta = 1, per plate.
``cost``
    Median time of ``step`` + ``edge_measurements`` (random 1e-3 loads, plates alternated).
``where``
    :func:`benchmarks.plate_floor.where_floor` on each spline plate (delta 1 and 5).

Plates (``--plates``): ``lagrange`` (nx 8, order 4: 33 x unknowns), ``s3`` (p 3, 30 spans: 33),
``s4`` (p 4, 29 spans: 33), ``s4f`` (p 4, 61 spans: 65), ``s3f`` (p 3, 62 spans: 65), ``s2`` (p 2,
31 spans: 33), ``lagrange_f`` (nx 16, order 4: 65).

Run from the repository root: ``python benchmarks/spline_floor.py --section loop --plates lagrange s3``.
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

from fmu_common.parameters import PlateParameters  # noqa: E402
from fmu_controller.controller import ControllerSettings  # noqa: E402
from fmu_plate.plate2d import PlateGrid, PlateModel  # noqa: E402
from plate_studies.inprocess import run_inprocess  # noqa: E402

PLATES = {"lagrange": dict(nx=8, x_order=4), "s3": dict(nx=30, x_order=3, x_basis="spline"),
          "s4": dict(nx=29, x_order=4, x_basis="spline"), "s4f": dict(nx=61, x_order=4, x_basis="spline"),
          "s3f": dict(nx=62, x_order=3, x_basis="spline"),
          "s2": dict(nx=31, x_order=2, x_basis="spline"), "lagrange_f": dict(nx=16, x_order=4)}


def grid(name: str) -> PlateGrid:
    return PlateGrid(stations=ControllerSettings().stations, **PLATES[name])


def plate(name: str, **kw) -> PlateModel:
    return PlateModel(kw.pop("params", PlateParameters()), grid(name), dt_max=1e-3, **kw)


def section_conserve(names: list[str]) -> dict:
    from benchmarks.plate_floor import energy_drift

    out = {}
    for name in names:
        m = plate(name, params=PlateParameters().replace(theta=0.0, xi=0.0), damping=0.0)
        rng = np.random.default_rng(4)
        shape = (m.grid.nx_nodes, m.grid.ny + 1)
        states = {"paper raw": m.initial_state(ic_filter=None), "paper filtered": m.initial_state(),
                  "random fields": m.state_from_fields(
                      **{k: 1e-2 * rng.standard_normal(shape) for k in ("w", "alpha", "beta", "w_t", "alpha_t", "beta_t")})}
        out[name] = {k: energy_drift(m, s, 10) for k, s in states.items()}
        print(name, {k: f"{v:.2e}" for k, v in out[name].items()}, flush=True)
    return out


def _amplitudes(g: PlateGrid, **initial) -> np.ndarray:
    m = PlateModel(PlateParameters(), g, dt_max=1e-3, blocks=[0, 1, 2, 3])
    return m.free_edge_amplitudes(m.step(m.initial_state(**initial), 10.0))


def _x_refined(g: PlateGrid, factor: int = 2) -> PlateGrid:
    """``g`` with ``factor`` times the x elements (knot spans), the y grid kept."""
    return PlateGrid(g.nx * factor, g.x_order, g.ny_per_station, g.stations, g.x_basis)


def section_convergence(names: list[str]) -> dict:
    from benchmarks.plate_floor import AMPLITUDE_SLICES, _relative

    out = {}
    for label, kw in (("raw", {"ic_filter": None}), ("filtered", {})):
        ref_l = _amplitudes(PlateGrid(**PLATES["lagrange"]).refined(2), **kw)
        ref_lx = _amplitudes(_x_refined(PlateGrid(**PLATES["lagrange"])), **kw)
        ref_lx4 = _amplitudes(_x_refined(PlateGrid(**PLATES["lagrange"]), 4), **kw)
        for name in names:
            g = PlateGrid(**PLATES[name])
            a = _amplitudes(g, **kw)
            own = _amplitudes(g.refined(2), **kw)
            row = {"vs own 2x": _relative(a, own, AMPLITUDE_SLICES),
                   "vs Lagrange 2x": _relative(a, ref_l, AMPLITUDE_SLICES),
                   "own 2x vs Lagrange 2x": _relative(own, ref_l, AMPLITUDE_SLICES),
                   # x refined alone (ny_per_station kept): the y grid's Q1 error drops out
                   "x only: vs own 2x": _relative(a, _amplitudes(_x_refined(g), **kw), AMPLITUDE_SLICES),
                   "x only: vs Lagrange 2x": _relative(a, ref_lx, AMPLITUDE_SLICES),
                   "x only: vs Lagrange 4x": _relative(a, ref_lx4, AMPLITUDE_SLICES)}
            out[f"{name} {label}"] = row
            print(name, label, {k: {f: f"{v:.2e}" for f, v in d.items()} for k, d in row.items()}, flush=True)
    return out


def loop(name: str, delta: float, base: PlateModel | None = None) -> dict:
    from benchmarks.plate_floor import _rate

    p = plate(name) if base is None else base
    settings = ControllerSettings(delta=(delta,) * 3, l=(20.0,) * 3)
    t0 = time.time()
    r = run_inprocess(settings=settings, plant=p, state=p.initial_state(1.0), stop=10.0, record_every=100)
    e = r.energy / r.energy[0]
    return {"E10_over_E0": float(e[-1]), "t_end": float(r.time[-1]), "rate_6_10": _rate(r.time, r.energy, 6.0, 10.0, tol=1e-9),
            "E_over_E0_every_2s": [float(e[np.argmin(abs(r.time - t))]) for t in (2, 4, 6, 8, 10)],
            "max_E_over_E0": float(e.max()), "max_E_over_E0_9_10": float(e[r.time >= 9.0 - 1e-9].max()),
            "min_E_over_E0_9_10": float(e[r.time >= 9.0 - 1e-9].min()), "E0": float(r.energy[0]), "wall_s": round(time.time() - t0, 1)}


def section_loop(names: list[str], deltas: list[float]) -> dict:
    out = {}
    for name in names:
        p = plate(name)
        for d in deltas:
            out[f"{name} delta={d:g}"] = r = loop(name, d, p)
            print(name, d, json.dumps(r), flush=True)
    return out


def section_cost(names: list[str], steps: int = 2000) -> dict:
    plates = {n: plate(n) for n in names}
    states = {n: p.initial_state() for n, p in plates.items()}
    times = {n: [] for n in names}
    rng = np.random.default_rng(0)
    for i in range(steps):
        u = 1e-3 * rng.standard_normal((3, ControllerSettings().stations))
        for n, p in plates.items():
            a = time.perf_counter()
            states[n] = p.step(states[n], 1e-3, u[0], u[1], u[2])
            p.edge_measurements(states[n])
            times[n].append(time.perf_counter() - a)
    out = {n: round(float(np.median(v)) * 1e6, 1) for n, v in times.items()}
    print("step + edge_measurements median us", out, flush=True)
    return out


def section_where(names: list[str], deltas: list[float]) -> dict:
    from benchmarks.plate_floor import _format_where, where_floor

    out = {}
    for name in names:
        base = plate(name)
        res = {"rows": [where_floor(float(d), base) for d in deltas]}
        print(f"== {name}")
        print("\n".join(_format_where(res)), flush=True)
        out[name] = res
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--section", nargs="+", required=True, choices=["conserve", "convergence", "loop", "cost", "where"])
    ap.add_argument("--plates", nargs="+", default=["lagrange", "s3", "s4", "s4f"], choices=list(PLATES))
    ap.add_argument("--deltas", nargs="+", type=float, default=[1.0, 5.0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--json", help="write the results to this file")
    a = ap.parse_args(argv)
    res = {}
    for s in a.section:
        t0 = time.time()
        if s == "conserve":
            res[s] = section_conserve(a.plates)
        elif s == "convergence":
            res[s] = section_convergence(a.plates)
        elif s == "loop":
            res[s] = section_loop(a.plates, a.deltas)
        elif s == "cost":
            res[s] = section_cost(a.plates, a.steps)
        elif s == "where":
            res[s] = section_where(a.plates, a.deltas)
        print(f"-- {s}: {time.time() - t0:.0f} s", flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
