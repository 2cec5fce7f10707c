"""The speed rule and the trigonometric loads: the measurements of ``docs/plate_initial_state.md`` section 9.

The plate of :class:`fmu_plate.plate2d.PlateModel` at its defaults (``ic_filter_speed_tolerance = 0.01``,
``trigonometric_loads = true``) against the plate of section 8, in process
(:mod:`verification.floor`) and through both FMUs (:func:`cosim.master.run_cosimulation`).

Sections (``--section NAME [NAME ...]``; default all):

``tables``
    9.1 and 9.2: the group-velocity error per rank (nx = 8, block 1, families w / alpha / beta),
    the first rank off by more than 1 % per block 0..3 at nx = 4, 8, 16, and per controlled mode
    what a unit station load puts beyond blocks 0..N, linear against trigonometric loads
    (:func:`verification.floor.load_transfer`). About a minute.
``loop``
    9.1, 9.3, 9.4: the closed loop through ``ElasticPlate.fmu`` and ``PlateController.fmu`` of
    ``--fmu-dir``, one run per ``--loop LABEL:DELTA:STOP:SETS`` (SETS: ``NAME=VALUE,...`` plate
    start values, or ``-``): E(t)/E(0), the energy rate on [6, 10] s and, past 40 s, the largest
    E/E(0) after 40 s and late rates.
``where``
    9.6: where Omega_a(10) sits in the in-process loop (:func:`verification.floor.energy_breakdown`,
    :func:`verification.floor.forcing_split`) for each of ``--deltas``.
``loads_experiment``
    9.5: the speed rule applied to the loads as well (``loads = "speed-resolved"``), delta = 1.
``convergence``
    9.4: free- and actuated-edge outputs at t = 10 (U = 0, 1 ms) on the grid of ``--nx`` against
    the grid twice finer, raw and filtered paper state; ``--same-content`` instead filters the
    fine grid to the default grid's content (ranks 0..10, wavenumber cutoff 10.5/64).
``conserve``
    9.4: the largest mechanical-energy drift over 10 s (1 ms, U = 0) with theta = xi = damping = 0.
``cost``
    9.4: doStep cost through fmpy with random station loads and both edges read back, the
    ``--variants`` (``default``, ``nx16``, ``before``) alternated in one run.

Run from the repository root, with the FMUs built by ``python build_fmus.py --out dist``::

    python benchmarks/plate_floor.py [--json] [--section tables ...] [--loop default:1:10:- ...]
        [--fmu-dir dist] [--deltas 1 5] [--nx 8] [--same-content] [--variants default before] [--steps 2000]
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from fmu_common.parameters import PlateParameters  # noqa: E402
from fmu_controller.controller import ControllerSettings  # noqa: E402
from fmu_plate.plate2d import PlateGrid, PlateModel, PlateState  # noqa: E402
from fmu_plate.resolved_modes import speed_errors  # noqa: E402

FAMILIES = ("w", "alpha", "beta")
#: free-edge modal amplitudes (:meth:`PlateModel.free_edge_amplitudes`) per family
AMPLITUDE_SLICES = {"w": slice(0, 3), "alpha": slice(3, 6), "beta": slice(6, 10)}
#: rows of :meth:`PlateModel.edge_output_array` and :meth:`PlateModel.actuated_edge_output_array`
FREE_OUTPUTS = ("w", "w_t", "w_x", "alpha", "alpha_t", "alpha_x", "beta", "beta_t", "beta_x")
ACTUATED_OUTPUTS = ("act_w", "act_w_t", "act_alpha", "act_alpha_t", "act_beta", "act_beta_t")
#: plate start values of the cost variants; ``before`` is the plate of section 8
COST_VARIANTS = {"default": {}, "nx16": {"nx": 16},
                 "before": {"ic_filter_speed_tolerance": 1e9, "trigonometric_loads": False}}


def _plate(**grid: Any) -> PlateModel:
    """The default plate at 1 ms on the controller's stations (``grid``: other PlateGrid fields)."""
    return PlateModel(PlateParameters(), PlateGrid(stations=ControllerSettings().stations, **grid), dt_max=1e-3)


# --------------------------------------------------------------------------------------
# tables: speed errors per rank, loads per mode
# --------------------------------------------------------------------------------------
def _y_symbol_ratios(model: PlateModel) -> tuple[np.ndarray, np.ndarray]:
    """``kappa / mu`` and ``sigma / mu`` of the Q1 y symbols of each built block.

    PlateModel has no public accessor for its y symbols (it reads the private
    ``fmu_plate.plate2d._y_symbols`` itself in ``speed_resolved_modes``), so the private
    function is used here, and only here.
    """
    from fmu_plate.plate2d import _y_symbols

    mu, kap, sig = (s[model.blocks] for s in _y_symbols(model.grid.ny, model.params.L))
    return kap / mu, sig / mu


def speed_error_table(nx: int, detail_block: int | None = 1) -> dict:
    """Speed errors of blocks 0..3 on the grid of ``nx`` elements (controller's stations).

    Parameters
    ----------
    nx : int
        x elements of :class:`PlateGrid`.
    detail_block : int or None
        Block whose per-rank errors are returned (None: none).

    Returns
    -------
    dict
        ``first_off``: per block and family ``[first rank removed by the 1 % rule, top rank]``
        (first rank None if none is); ``detail``: per family ``[[rank, error], ...]`` of
        ``detail_block``, by rank (:func:`fmu_plate.resolved_modes.speed_errors`).
    """
    params = PlateParameters()
    m = PlateModel(params, PlateGrid(nx=nx, stations=ControllerSettings().stations), blocks=[0, 1, 2, 3])
    ky2, ky = _y_symbol_ratios(m)
    mask = m.speed_resolved_modes()
    first_off: dict[int, dict[str, list]] = {}
    detail: dict[str, list] = {}
    for b, (lam, kx, fam) in enumerate(zip(m.eigenvalues, m.mode_wavenumbers, m.mode_families)):
        n = lam.size
        rank, err = speed_errors(np.abs(lam.imag), kx, fam, params, ky2[b], ky[b])
        row = {}
        for f in np.unique(fam):
            sel = fam == f
            bad = rank[sel][~mask[b, :n][sel]]
            row[FAMILIES[f]] = [int(bad.min()) if bad.size else None, int(rank[sel].max())]
        first_off[int(m.blocks[b])] = row
        if detail_block is not None and int(m.blocks[b]) == detail_block:
            for f in range(3):
                sel = fam == f
                o = np.argsort(rank[sel])
                detail[FAMILIES[f]] = [[int(r), float(e)] for r, e in zip(rank[sel][o], err[sel][o])]
    return {"nx": nx, "first_off": first_off, "detail_block": detail_block, "detail": detail}


def load_rows(trigonometric: bool) -> list[dict]:
    """:func:`verification.floor.load_transfer` of the default plate (N of the controller)."""
    from verification.floor import load_transfer

    settings = ControllerSettings()
    base = PlateModel(PlateParameters(), PlateGrid(stations=settings.stations), dt_max=1e-3,
                      trigonometric_loads=trigonometric)
    return load_transfer(base, settings.N)


def section_tables(nxs: tuple[int, ...] = (4, 8, 16), detail_nx: int = 8) -> dict:
    """Speed errors at ``nxs`` (per-rank detail of block 1 at ``detail_nx``) and the load transfer."""
    speed = [speed_error_table(nx, detail_block=1 if nx == detail_nx else None) for nx in nxs]
    loads = {"linear": load_rows(False), "trigonometric": load_rows(True)}
    return {"speed": speed, "loads": loads}


def _format_tables(res: dict) -> list[str]:
    out = []
    for t in res["speed"]:
        if t["detail"]:
            out.append(f"nx {t['nx']} block {t['detail_block']}: rank -> |vg - vg_c| / c_f")
            for f, pairs in t["detail"].items():
                out.append(f"   {f} " + " ".join(f"{r}:{e:.2e}" for r, e in pairs))
        firsts = {b: [f"{f}:{a}/{top}" for f, (a, top) in row.items()] for b, row in t["first_off"].items()}
        out.append(f"nx {t['nx']} first rank off > 1 % / top rank, per block: {firsts}")
    for key, trig in (("linear", False), ("trigonometric", True)):
        out.append(f"trigonometric_loads = {trig}")
        for r in res["loads"][key]:
            out.append(f"  n={r['n']} {r['load']} own={r['own']:.10f} 1-own={1 - r['own']:.2e} "
                       f"beyond_N={r['beyond_N']:.2e} k71={r['k71']:.2e} k73={r['k73']:.2e} "
                       f"largest={r['largest_beyond_N']} impulse>N={r['impulse']['beyond_N']:.2e} "
                       f"impulse_outlier={r['impulse']['outlier']:.3f} static>N={r['static']['beyond_N']:.2e}")
    return out


# --------------------------------------------------------------------------------------
# loop: the closed loop through both FMUs
# --------------------------------------------------------------------------------------
def _parse_value(text: str) -> bool | int | float:
    """A plate start value: ``true`` / ``false``, an integer (digits only) or a float."""
    if text in ("true", "false"):
        return text == "true"
    return int(text) if text.isdigit() else float(text)


@dataclass(frozen=True)
class LoopSpec:
    """One closed-loop run, ``LABEL:DELTA:STOP:SETS``.

    Parameters
    ----------
    label : str
        Name of the run in the output.
    delta : float
        Controller rates ``delta1 = delta2 = delta3`` (``l1 = l2 = l3 = 20``).
    stop : float
        Simulated time (s), 1 ms communication steps.
    plate : dict
        Plate start values (``SETS``: ``NAME=VALUE,...``, or ``-`` for none).
    """

    label: str
    delta: float
    stop: float
    plate: dict = field(default_factory=dict)

    @classmethod
    def parse(cls, text: str) -> "LoopSpec":
        """``LABEL:DELTA:STOP:SETS`` as on the command line."""
        label, delta, stop, sets = text.split(":")
        plate = {} if sets == "-" else {k: _parse_value(v) for k, v in (s.split("=") for s in sets.split(","))}
        return cls(label, float(delta), float(stop), plate)


def _rate(t: np.ndarray, e: np.ndarray, a: float, b: float, tol: float = 0.0) -> float | None:
    """Energy decay rate ``-d log E / dt`` fitted on [a, b] (None with fewer than 3 samples)."""
    w = (t >= a - tol) & (t <= b + tol)
    return float(-np.polyfit(t[w], np.log(e[w]), 1)[0]) if w.sum() > 2 else None


def run_loop(spec: LoopSpec, fmu_dir: str | Path = REPO / "dist") -> dict:
    """The closed loop of ``spec`` through both FMUs (Gauss-Seidel, cosim.master defaults).

    Returns
    -------
    dict
        ``E_over_E0`` at t = 2, 4, ..., 200 (up to the stop), ``rate_6_10`` (None when too
        short; ``nan`` in the text output), ``E0`` and, past 40 s, ``late`` (largest E/E(0) after 40 s, its time and the
        rates on [40, 100], [100, 200] and [180, 200] s that have samples).
    """
    from cosim.master import run_cosimulation

    fmu_dir = Path(fmu_dir)
    ctrl = {**{f"delta{i}": spec.delta for i in (1, 2, 3)}, **{f"l{i}": 20.0 for i in (1, 2, 3)}}
    t0 = time.time()
    res = run_cosimulation(fmu_dir / "ElasticPlate.fmu", fmu_dir / "PlateController.fmu", stop=spec.stop,
                           step=1e-3, plant_start_values=spec.plate, controller_start_values=ctrl,
                           record=["energy"], record_every=100, progress=False)
    t, e = res.time, res["energy"]
    r = e / e[0]
    pick = {f"{tt:g}": float(r[np.argmin(abs(t - tt))]) for tt in (2, 4, 6, 8, 10, 20, 40, 100, 200)
            if tt <= spec.stop}
    rate = _rate(t, e, 6.0, 10.0, tol=1e-9)
    out = {"label": spec.label, "delta": spec.delta, "stop": spec.stop, "plate": spec.plate, "E_over_E0": pick,
           "rate_6_10": rate, "E0": float(e[0]), "late": None}
    if spec.stop > 40:
        late = t >= 40 - 1e-9
        i = int(np.argmax(r[late]))
        rates = {f"{a},{b}": _rate(t, e, a, b) for a, b in ((40, 100), (100, 200), (180, 200))}
        out["late"] = {"max": float(r[late][i]), "t_max": float(t[late][i]),
                       "rates": {k: v for k, v in rates.items() if v is not None}}
    out["wall_s"] = time.time() - t0
    return out


def section_loop(specs: list[str] | tuple[str, ...] = (), fmu_dir: str | Path = REPO / "dist") -> dict:
    """:func:`run_loop` of each ``LABEL:DELTA:STOP:SETS`` spec."""
    return {"runs": [run_loop(LoopSpec.parse(s), fmu_dir) for s in specs]}


def _format_loop(res: dict) -> list[str]:
    out = []
    for r in res["runs"]:
        extra = ""
        if r["late"]:
            lt = r["late"]
            extra = f" max E/E0 on [40,{r['stop']:g}] = {lt['max']:.3e} at t={lt['t_max']:.1f}"
            extra += "".join(f" rate[{k}]={v:.4f}" for k, v in lt["rates"].items())
        out.append(f"{r['label']} {r['delta']:g} {json.dumps(r['plate'])} "
                   f"{json.dumps({k: f'{v:.4e}' for k, v in r['E_over_E0'].items()})} "
                   f"rate[6,10]={math.nan if r['rate_6_10'] is None else r['rate_6_10']:.3f}{extra} E0={r['E0']:.6e} {r['wall_s']:.0f}s")
    return out


# --------------------------------------------------------------------------------------
# where, loads_experiment: the in-process loop of verification.floor
# --------------------------------------------------------------------------------------
def where_floor(delta: float, base: PlateModel | None = None, stop: float = 10.0) -> dict:
    """Where Omega_a(stop) sits after the in-process loop at ``delta`` (l = 20, filtered paper state).

    ``stop`` is the simulated time (10 s in section 9.6; the key ``E10_over_E0`` keeps its name).
    Returns the shares of Omega_a(stop) per block (8 largest), per branch and on the 8 largest
    modes (:func:`verification.floor.energy_breakdown`), the free / forced split per branch
    (:func:`verification.floor.forcing_split`), the energy on the speed-unresolved modes (over
    E(0) and over E(10)) and the share of blocks 0..3.
    """
    from verification.floor import FloorCase, energy_breakdown, forcing_split, run_case

    base = base if base is not None else _plate()
    r = run_case(FloorCase(delta=delta, stop=stop), base)
    w = energy_breakdown(base, r["state"], top=8, blocks=8)
    slow = ~base.speed_resolved_modes()
    e_slow = base.energy(PlateState(0, np.where(slow, r["state"].z, 0)))
    low = base.blocks <= 3
    e_low = base.energy(PlateState(0, np.where(low[:, None], r["state"].z, 0)))
    return {"delta": delta, "E10_over_E0": r["E_over_E0"][f"{stop:g}"],
            "blocks": [[b["block"], b["share"]] for b in w["blocks"]], "branches": w["branches"],
            "modes": w["modes"], "split": forcing_split(base, r),
            "unresolved_over_E0": e_slow / r["E0"], "unresolved_share": e_slow / r["energy"],
            "blocks_0_3_share": e_low / r["energy"]}


def section_where(deltas: list[float] | tuple[float, ...] = (1.0, 5.0)) -> dict:
    """:func:`where_floor` for each of ``deltas`` on one default plate."""
    base = _plate()
    return {"rows": [where_floor(float(d), base) for d in deltas]}


def _format_where(res: dict) -> list[str]:
    out = []
    for r in res["rows"]:
        out.append(f"delta {r['delta']} {r['E10_over_E0']}")
        out.append(f" blocks {[(b, round(s, 3)) for b, s in r['blocks']]}")
        out.append(f" branches { {k: round(v, 3) for k, v in r['branches'].items()} }")
        for m in r["modes"]:
            out.append(f"   {m['block']} {m['family']} {m['branch']} lab {m['kx_over_pi_N']:.3f} "
                       f"rank {m['rank_kx_over_pi_N']:.3f} om {m['omega']:.1f} omc {m['omega_continuum']:.1f} "
                       f"vg {m['vg']:.3f} vgc {m['vg_continuum']:.3f} share {m['share']:.3f}")
        out.append(f" split {json.dumps(r['split'])}")
        out.append(f" on speed-unresolved modes {r['unresolved_over_E0']} share {r['unresolved_share']}")
        out.append(f" blocks 0..3 {r['blocks_0_3_share']}")
    return out


def section_loads_experiment(delta: float = 1.0, stop: float = 10.0) -> dict:
    """E(t)/E(0) of the in-process loop with the loads as built and on the speed-resolved modes only."""
    from verification.floor import FloorCase, run_case

    base = _plate()
    rows = []
    for loads in ("stations", "speed-resolved"):
        r = run_case(FloorCase(delta=delta, loads=loads, stop=stop), base)
        rows.append({"loads": loads, "E_over_E0": r["E_over_E0"]})
    return {"rows": rows}


def _format_loads_experiment(res: dict) -> list[str]:
    return [f"{r['loads']} {json.dumps({k: f'{v:.3e}' for k, v in r['E_over_E0'].items()})}" for r in res["rows"]]


# --------------------------------------------------------------------------------------
# convergence, conserve: open loop, U = 0
# --------------------------------------------------------------------------------------
def _open_loop(grid: PlateGrid, **initial: Any) -> tuple[PlateModel, PlateState, np.ndarray, np.ndarray, np.ndarray]:
    """Blocks 0..3 at 1 ms, 10 s from ``initial_state(**initial)``: the model, the start state and
    the free-edge modal amplitudes, actuated-edge outputs and free-edge outputs at t = 10."""
    m = PlateModel(PlateParameters(), grid, dt_max=1e-3, blocks=[0, 1, 2, 3])
    s0 = m.initial_state(**initial)
    s = m.step(s0, 10.0)
    return m, s0, m.free_edge_amplitudes(s), m.actuated_edge_output_array(s), m.edge_output_array(s)


def _relative(coarse: np.ndarray, fine: np.ndarray, rows: dict[str, Any], skip_zero: bool = False) -> dict[str, float]:
    """Per named row (index or slice), max |coarse - fine| over max |fine| (``skip_zero``: rows where the
    fine grid's row is zero are left out; otherwise they give NaN)."""
    out = {}
    with np.errstate(invalid="ignore", divide="ignore"):
        for name, i in rows.items():
            ref = np.abs(fine[i]).max()
            if skip_zero and not ref > 0:
                continue
            out[name] = float(np.abs(coarse[i] - fine[i]).max() / ref)
    return out


def _differences(a: tuple, b: tuple, skip_zero: bool = False) -> dict:
    """Relative differences of the outputs of two :func:`_open_loop` runs (coarse ``a``, fine ``b``)."""
    return {"amplitudes": _relative(a[2], b[2], AMPLITUDE_SLICES, skip_zero),
            "free": _relative(a[4], b[4], {n: i for i, n in enumerate(FREE_OUTPUTS)}, skip_zero),
            "actuated": _relative(a[3], b[3], {n: i for i, n in enumerate(ACTUATED_OUTPUTS)}, skip_zero)}


def edge_convergence(nx: int = 8) -> list[dict]:
    """The grid of ``nx`` against ``refined(2)``: raw, filtered and wavenumber-cut paper state."""
    g = PlateGrid(nx=nx)
    rows = []
    for label, kw in (("raw", {"ic_filter": None}), ("filtered (default)", {}),
                      ("filtered, wavenumber cut only", {"filter_speed_tolerance": math.inf})):
        rows.append({"nx": nx, "state": label, **_differences(_open_loop(g, **kw), _open_loop(g.refined(2), **kw))})
    return rows


def same_content_convergence(fine_cutoff: float = 10.5 / 64) -> dict:
    """The default grid's filtered state against ``refined(2)`` filtered to the same ranks 0..10
    (wavenumber cutoff ``fine_cutoff`` on the fine grid, the speed rule as by default)."""
    g = PlateGrid()
    a, b = _open_loop(g), _open_loop(g.refined(2), ic_filter=fine_cutoff)
    return {"kept_energies": [a[0].physical_energy(a[1]), b[0].physical_energy(b[1])],
            **_differences(a, b, skip_zero=True)}


def section_convergence(nx: int = 8, same_content: bool = False) -> dict:
    """:func:`edge_convergence` at ``nx``, or :func:`same_content_convergence` (``same_content``)."""
    if same_content:
        return {"same_content": same_content_convergence()}
    return {"rows": edge_convergence(nx)}


def _format_convergence(res: dict) -> list[str]:
    def fmt(d: dict) -> dict:
        return {k: f"{v:.2e}" for k, v in d.items()}

    if "same_content" in res:
        r = res["same_content"]
        return [f"kept energies coarse/fine (physical) {r['kept_energies'][0]} {r['kept_energies'][1]}",
                f"free-edge modal amplitudes {fmt(r['amplitudes'])}",
                f"free-edge station outputs {fmt(r['free'])}",
                f"actuated-edge station outputs {fmt(r['actuated'])}"]
    out = []
    for r in res["rows"]:
        out += [f"nx={r['nx']} {r['state']}: free-edge modal amplitudes {fmt(r['amplitudes'])}",
                f"   free-edge station outputs {fmt(r['free'])}",
                f"   actuated-edge station outputs {fmt(r['actuated'])}"]
    return out


def energy_drift(model: PlateModel, state: PlateState, seconds: int = 10) -> float:
    """Largest ``|E_mech(t) / E_mech(0) - 1|`` at t = 1, 2, ..., ``seconds`` (1000 steps of 1 ms each)."""
    e0 = model.physical_energy(state)
    drift = 0.0
    for _ in range(seconds):
        state = model.advance(state, 1e-3, 1000)
        drift = max(drift, abs(model.physical_energy(state) / e0 - 1.0))
    return drift


def section_conserve(seconds: int = 10) -> dict:
    """:func:`energy_drift` with theta = xi = damping = 0 on the default grid, every block: raw and
    filtered paper state and random fields (seed 4, 1e-2 standard normal in every field)."""
    m = PlateModel(PlateParameters().replace(theta=0.0, xi=0.0), PlateGrid(), damping=0.0, dt_max=1e-3)
    rng = np.random.default_rng(4)
    shape = (m.grid.nx_nodes, m.grid.ny + 1)
    states = {"paper raw": m.initial_state(ic_filter=None), "paper filtered (default)": m.initial_state(),
              "random fields (all blocks)": m.state_from_fields(
                  **{k: 1e-2 * rng.standard_normal(shape) for k in ("w", "alpha", "beta", "w_t", "alpha_t", "beta_t")})}
    return {"seconds_simulated": seconds, "drift": {name: energy_drift(m, s, seconds) for name, s in states.items()}}


def _format_conserve(res: dict) -> list[str]:
    return [f"{name}: max |E(t)/E(0) - 1| over t = 1..{res['seconds_simulated']} s = {d:.2e}"
            for name, d in res["drift"].items()]


# --------------------------------------------------------------------------------------
# cost: doStep through fmpy
# --------------------------------------------------------------------------------------
def _instantiate(md: Any, unzipped: str, name: str, start: dict) -> Any:
    """An initialized ElasticPlate instance (fmpy FMU2Slave) with plate start values ``start``."""
    from fmpy.fmi2 import FMU2Slave

    var = {v.name: v for v in md.modelVariables}
    inst = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="ElasticPlate", instanceName=name)
    inst.instantiate()
    inst.setupExperiment(startTime=0.0)
    inst.enterInitializationMode()
    for k, v in start.items():
        vv = var[k]
        setter = {"Boolean": inst.setBoolean, "Integer": inst.setInteger}.get(vv.type, inst.setReal)
        setter([vv.valueReference], [v])
    inst.exitInitializationMode()
    return inst


def step_costs(fmu: str | Path, variants: list[str] | tuple[str, ...] = tuple(COST_VARIANTS),
               steps: int = 2000) -> dict:
    """Median ``doStep`` and ``setReal`` + ``doStep`` + ``getReal`` (both edges) times, in microseconds.

    Parameters
    ----------
    fmu : path
        ``ElasticPlate.fmu``.
    variants : names of :data:`COST_VARIANTS`
        Instances stepped alternately, 1 ms steps, the same random loads (seed 0, 1e-3 standard
        normal) on all of them.
    steps : int
        Steps per instance.
    """
    from fmpy import extract, read_model_description

    from fmu_common.contract import ACTUATED_EDGE_MEASUREMENTS, EDGE_MEASUREMENTS

    md = read_model_description(str(fmu))
    var = {v.name: v for v in md.modelVariables}
    ns = sum(1 for n in var if n.startswith("U1["))
    unzipped = extract(str(fmu))
    in_vr = [var[f"U{k}[{j}]"].valueReference for k in (1, 2, 3) for j in range(1, ns + 1)]
    edge_vr = [var[f"{n}[{j}]"].valueReference for n in list(EDGE_MEASUREMENTS) + list(ACTUATED_EDGE_MEASUREMENTS)
               for j in range(1, ns + 1)]
    insts = {name: _instantiate(md, unzipped, name, COST_VARIANTS[name]) for name in variants}
    st: dict[str, list[float]] = {k: [] for k in insts}
    ex: dict[str, list[float]] = {k: [] for k in insts}
    rng = np.random.default_rng(0)
    try:
        for i in range(steps):
            u = list(1e-3 * rng.normal(size=len(in_vr)))
            for name, inst in insts.items():
                a = time.perf_counter()
                inst.setReal(in_vr, u)
                b = time.perf_counter()
                inst.doStep(i * 1e-3, 1e-3)
                c = time.perf_counter()
                inst.getReal(edge_vr)
                d = time.perf_counter()
                st[name].append(c - b)
                ex[name].append(d - a)
    finally:
        for inst in insts.values():
            inst.terminate()
            inst.freeInstance()
        shutil.rmtree(unzipped, ignore_errors=True)
    return {name: {"doStep_us": round(float(np.median(st[name])) * 1e6, 1),
                   "exchange_us": round(float(np.median(ex[name])) * 1e6, 1)} for name in insts}


def section_cost(fmu_dir: str | Path = REPO / "dist", variants: list[str] | tuple[str, ...] = tuple(COST_VARIANTS),
                 steps: int = 2000) -> dict:
    """:func:`step_costs` of ``fmu_dir/ElasticPlate.fmu``."""
    return {"steps": steps, "variants": step_costs(Path(fmu_dir) / "ElasticPlate.fmu", variants, steps)}


def _format_cost(res: dict) -> list[str]:
    return [f"{name} doStep median us {v['doStep_us']} setReal+doStep+getReal(both edges) us {v['exchange_us']}"
            for name, v in res["variants"].items()]


# --------------------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------------------
SECTIONS: dict[str, Callable[..., dict]] = {
    "tables": section_tables, "loop": section_loop, "where": section_where,
    "loads_experiment": section_loads_experiment, "convergence": section_convergence,
    "conserve": section_conserve, "cost": section_cost}

#: the keyword arguments of each section from the parsed command line
_OPTIONS: dict[str, Callable[[argparse.Namespace], dict]] = {
    "loop": lambda a: {"specs": a.loop, "fmu_dir": a.fmu_dir},
    "where": lambda a: {"deltas": a.deltas},
    "convergence": lambda a: {"nx": a.nx, "same_content": a.same_content},
    "cost": lambda a: {"fmu_dir": a.fmu_dir, "variants": a.variants, "steps": a.steps}}

_FORMATS: dict[str, Callable[[dict], list[str]]] = {
    "tables": _format_tables, "loop": _format_loop, "where": _format_where,
    "loads_experiment": _format_loads_experiment, "convergence": _format_convergence,
    "conserve": _format_conserve, "cost": _format_cost}


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--section", nargs="+", action="extend", choices=sorted(SECTIONS), help="section(s) to run")
    ap.add_argument("--loop", nargs="+", action="extend", default=[], metavar="LABEL:DELTA:STOP:SETS",
                    help="closed-loop runs of the loop section (SETS: NAME=VALUE,... of the plate, or -)")
    ap.add_argument("--fmu-dir", default=str(REPO / "dist"),
                    help="folder with ElasticPlate.fmu and PlateController.fmu")
    ap.add_argument("--deltas", nargs="+", type=float, default=[1.0, 5.0], help="deltas of the where section")
    ap.add_argument("--nx", type=int, default=8, help="coarse grid of the convergence section")
    ap.add_argument("--same-content", action="store_true",
                    help="convergence: the fine grid filtered to the default grid's ranks 0..10")
    ap.add_argument("--variants", nargs="+", choices=list(COST_VARIANTS), default=list(COST_VARIANTS),
                    help="plates of the cost section")
    ap.add_argument("--steps", type=int, default=2000, help="steps per plate of the cost section")
    return ap


def main(argv: list[str] | None = None) -> int:
    """Command line: ``--json`` prints one JSON object, ``--section`` selects sections."""
    args = _parser().parse_args(argv)
    out: dict = {}
    for name in args.section or list(SECTIONS):
        t0 = time.time()
        out[name] = SECTIONS[name](**_OPTIONS.get(name, lambda a: {})(args))
        out[name]["seconds"] = round(time.time() - t0, 1)
        if not args.json:
            print(f"== {name} ({out[name]['seconds']} s)")
            print("\n".join(_FORMATS[name](out[name])), flush=True)
    if args.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
