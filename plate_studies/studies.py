"""Parameter studies of the plate and the controller FMUs, run on the dask sweep engine.

``python -m plate_studies.studies decay|flutter|robustness|truncation [--scheduler ADDRESS]
[--workers 2] [--quick] [--out docs/studies] [--fmu-dir dist]``

Each study writes ``<out>/<study>.csv`` (one row per case or per point), PNG plots
``<out>/<study>_*.png`` and ``<out>/<study>_summary.json`` (settings, wall time and
the headline numbers). ``docs/studies/README.md`` explains the tables.

1. **decay** -- the paper's claim that the decay rate "can be arbitrarily assigned":
   ``delta1 = delta2 = delta3`` in {0.5, 1, 2, 4, 8}, observer gains ``l`` in {5, 20};
   measured energy decay rate against :func:`plate_studies.paper_scenario.designed_energy_rate`
   ``2 min(delta, l/sqrt(eps), l/sqrt(mu1), l/sqrt(mu2))``, and the peak loads.
2. **flutter** -- the flow speed ``U`` of Table 2 scaled, ``theta ~ U``, ``xi ~ U^2``
   (:class:`fmu_common.parameters.PhysicalPlate`): open-loop growth rate per mode
   n = 0..3 (Timoshenko FEM of the mode, the Riemann modal model, and the 2-D plate),
   the kernels' residuals and Riemann weights, the closed-loop spectral abscissa
   (state feedback and observer-based output feedback on the modal model), the
   largest U at which the kernels still deliver the design, and closed loops through
   the FMUs at a few U.
3. **robustness** -- design model off in theta and xi by +-10 % and +-25 %, white
   measurement noise, load saturation, communication steps 1, 2, 5, 10 ms.
4. **truncation** -- Kelvin-Voigt damping, controller ``N`` in {1, 3, 6}; per-mode
   free-edge amplitudes of the modes the controller does not act on. The plate FMU
   starts only modes n <= 3, so an in-process loop (the FMUs' own numerics,
   :class:`fmu_plate.plate2d.PlateModel` and
   :class:`fmu_controller.controller.PlateControllerCore`, stepped exactly like the
   master does) adds cases whose initial state has modes up to n = 8.

Everything that touches dask goes through :mod:`plate_studies.sweep`.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from fmu_common.parameters import PhysicalPlate, PlateParameters
from verification.closed_loop import closed_loop

from .paper_scenario import designed_energy_rate
from .sweep import (Case, CaseOptions, FmuBundle, case_metrics, local_client, map_parallel, run_sweep,
                    write_csv)

__all__ = ["study_decay", "study_flutter", "study_robustness", "study_truncation", "STUDIES", "main"]

REPO = Path(__file__).resolve().parents[1]
DEFAULT_OUT = REPO / "docs" / "studies"
PAPER = PlateParameters()
#: the PlateController FMU's default observer grid (cells per mode); the studies set it explicitly
OBS_NX = 50
#: Kelvin-Voigt damping of the plate in the robustness study
ROBUSTNESS_DAMPING = 0.01
#: progress bars of the sweeps (the command line turns them on, also when stderr is not a terminal)
_PROGRESS: bool | None = None
#: Table 2's flow speed [m/s]
U_TABLE2 = PhysicalPlate().U


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _label(ax, xlabel: str, ylabel: str, title: str, legend: int | None = None, log_grid: bool = False) -> None:
    """Axis labels, title, an optional legend (font size) and the light grid of every study plot."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if legend is not None:
        ax.legend(fontsize=legend)
    ax.grid(alpha=0.3, which="both" if log_grid else "major")


def _mode_rows(rows: list[dict], modes: list[int]) -> list[tuple[int, list[dict]]]:
    """``(n, rows of mode n)`` for each mode, in the order of ``modes``."""
    return [(n, [r for r in rows if r["n"] == n]) for n in modes]


def _num(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def _save_summary(out: Path, study: str, summary: dict) -> Path:
    p = out / f"{study}_summary.json"
    p.write_text(json.dumps(summary, indent=1, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))
    return p


def _paper_controller(delta: float | Sequence[float], l: float | Sequence[float], **extra: Any) -> dict:
    d = (delta,) * 3 if np.isscalar(delta) else tuple(delta)
    g = (l,) * 3 if np.isscalar(l) else tuple(l)
    out = {"delta1": d[0], "delta2": d[1], "delta3": d[2], "l1": g[0], "l2": g[1], "l3": g[2]}
    out.update(extra)
    return out


# =========================================================================== 1. decay
def observer_rate(params: PlateParameters, l: float, nx: int, modes: Sequence[int] = (0, 1, 2, 3)) -> float:
    """Slowest decay rate of the discretized observers' error dynamics over ``modes`` [1/s].

    ``-max Re`` of :meth:`ModalObserver.spectrum`: the continuous observer converges in
    finite time, its discretization on ``nx`` cells only exponentially (docs/oracles.md, section 6),
    so ``2 observer_rate`` bounds the energy decay rate of the output-feedback loop.
    """
    from fmu_controller.observer import ModalObserver
    from fmu_controller.observer_kernels import ObserverDesign

    return float(min(-ModalObserver(params, n, ObserverDesign((l,) * 3), nx=nx).spectrum().real.max()
                     for n in modes))


def _observer_rate_task(task: tuple[float, int]) -> dict:
    l, nx = task
    return {"l": l, "nx": nx, "rate": observer_rate(PAPER, l, nx)}


#: energy fit windows of the studies: early [sqrt(eps), 3.5 sqrt(eps)], late [3.5 sqrt(eps), stop]
EARLY = (math.sqrt(PAPER.eps), 3.5 * math.sqrt(PAPER.eps))


def study_decay(fmus: FmuBundle, out: Path, client: Any, quick: bool = False) -> dict:
    """Measured vs. assigned energy decay rate, and the control effort (study 1)."""
    stop = 9.0 if quick else 12.0
    cases, smooth = _decay_cases(quick, stop)
    rows = _decay_rows(cases, smooth, fmus, client)
    cols = ["name", "route", "ic", "damping", "delta", "l", "observer_nx", "designed_rate", "grid_ceiling",
            "early_decay_rate",
            "early_over_designed", "early_fit_t_start", "early_fit_t_end", "decay_rate", "measured_over_designed",
            "fit_t_start", "fit_t_end", "energy_ratio", "energy_max_ratio", "mode1_rate", "mode2_rate", "mode3_rate",
            "mode0_rate", "mode1_ratio", "mode2_ratio", "mode3_ratio", "peak_U1", "peak_U2", "peak_U3",
            "status", "error", "wall_s", "init_s"]
    write_csv(rows, out / "decay.csv", cols)
    _plot_decay(rows, stop, out)
    keys = ("name", "designed_rate", "grid_ceiling", "early_decay_rate", "decay_rate", "energy_ratio", "mode1_rate",
            "mode3_rate", "peak_U1",
            "peak_U2", "peak_U3", "status")
    return {"rows": len(rows), "stop": stop, "early_window": EARLY,
            "table": [{k: r.get(k) for k in keys} for r in rows]}


def _decay_cases(quick: bool, stop: float) -> tuple[list[Case], list[tuple[Case, str]]]:
    """Study 1's cases: through the FMUs, and in process from a smooth state (``(case, "eigen")``)."""
    deltas = (0.5, 2.0, 8.0) if quick else (0.5, 1.0, 2.0, 4.0, 8.0)
    gains = (5.0, 20.0)
    # late fit: 3.5 sqrt(eps) = 6.06 s to the stop time; modes 0..3: free-edge amplitude rates (the assigned X)
    opts = CaseOptions(early_fit=EARLY, modes=3)
    cases = []
    for l in gains:
        for d in deltas:
            designed = designed_energy_rate(PAPER, (d,) * 3, (l,) * 3)
            cases.append(Case(f"delta={d:g} l={l:g}", controller=_paper_controller(d, l, observer_nx=OBS_NX),
                              stop=stop, options=opts,
                              labels={"route": "FMU", "ic": "paper", "delta": d, "l": l, "observer_nx": OBS_NX,
                                      "designed_rate": designed}))
    if not quick:
        # is the ceiling the grid's? the same cases with half the observer grid
        for d in (0.5, 2.0, 8.0):
            cases.append(Case(f"delta={d:g} l=20 observer_nx=25",
                              controller=_paper_controller(d, 20.0, observer_nx=25),
                              stop=stop, options=opts,
                              labels={"route": "FMU", "ic": "paper", "delta": d, "l": 20.0, "observer_nx": 25,
                                      "designed_rate": designed_energy_rate(PAPER, (d,) * 3, (20.0,) * 3)}))
        # with Kelvin-Voigt damping the high-frequency content of the plate dies out (study 4)
        for d in deltas:
            cases.append(Case(f"delta={d:g} l=5 damping=0.01", plant={"damping": 0.01},
                              controller=_paper_controller(d, 5.0, observer_nx=OBS_NX), stop=stop, options=opts,
                              labels={"route": "FMU", "ic": "paper", "damping": 0.01, "delta": d, "l": 5.0,
                                      "observer_nx": OBS_NX,
                                      "designed_rate": designed_energy_rate(PAPER, (d,) * 3, (5.0,) * 3)}))
    # the same loop in process from a smooth state (open-loop eigenmodes, no fronts)
    smooth = [(Case(f"smooth delta={d:g} l=5", controller=_paper_controller(d, 5.0, observer_nx=OBS_NX), stop=stop,
                    options=opts,
                    labels={"route": "in-process", "ic": "eigen", "delta": d, "l": 5.0, "observer_nx": OBS_NX,
                            "designed_rate": designed_energy_rate(PAPER, (d,) * 3, (5.0,) * 3)}), "eigen")
              for d in deltas]
    return cases, smooth


def _decay_rows(cases: list[Case], smooth: list[tuple[Case, str]], fmus: FmuBundle, client: Any) -> list[dict]:
    """Study 1's rows: the sweeps, the in-process runs, and each row's ceiling from the observer's grid."""
    rows = run_sweep(cases, fmus, client=client, progress=_PROGRESS, title="decay")
    rows += map_parallel(_inprocess_task, smooth, client=client, progress=_PROGRESS, title="decay-smooth",
                         names=[c.name for c, _ in smooth])
    grid_tasks = sorted({(r["l"], r["observer_nx"]) for r in rows})
    ceilings = {(t["l"], t["nx"]): t["rate"] for t in map_parallel(
        _observer_rate_task, grid_tasks, client=client, progress=_PROGRESS, title="decay-observer",
        names=[f"l={a:g} nx={b}" for a, b in grid_tasks])}
    for r in rows:
        r["measured_over_designed"] = _num(r.get("decay_rate")) / _num(r.get("designed_rate"))
        r["early_over_designed"] = _num(r.get("early_decay_rate")) / _num(r.get("designed_rate"))
        # what the discretized observer allows at most: 2 min(delta, slowest observer-error rate on its grid)
        r["grid_ceiling"] = 2 * min(r["delta"], ceilings.get((r["l"], r["observer_nx"]), float("nan")))
    return rows


def _plot_decay(rows: list[dict], stop: float, out: Path) -> None:
    """``decay_rates.png``: measured against designed rates, and the control effort."""
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.6))
    def plain(r: dict) -> bool:
        return r["route"] == "FMU" and r["observer_nx"] == OBS_NX and not r.get("damping")

    groups = [("FMU, paper state, l = 5", lambda r: plain(r) and r["l"] == 5, "o"),
              ("FMU, paper state, l = 20", lambda r: plain(r) and r["l"] == 20, "s"),
              ("FMU, l = 20, observer_nx = 25", lambda r: r["observer_nx"] == 25, "^"),
              ("in-process, smooth state, l = 5", lambda r: r["route"] == "in-process", "D"),
              ("FMU, paper state, l = 5, damping 0.01", lambda r: bool(r.get("damping")), "v")]
    for label, pick, mk in groups:
        sel = [r for r in rows if pick(r)]
        if not sel:
            continue
        xs = [r["designed_rate"] for r in sel]
        line, = ax[0].plot(xs, [_num(r.get("early_decay_rate")) for r in sel], mk + "-",
                           label=f"{label}: early window")
        ax[0].plot(xs, [_num(r.get("decay_rate")) for r in sel], mk + ":", color=line.get_color(), mfc="none",
                   label=f"{label}: late window")
    top = max(r["designed_rate"] for r in rows)
    ax[0].plot([0, top], [0, top], "k--", lw=1, label="measured = designed")
    ax[0].axhline(0, color="gray", lw=0.5)
    _label(ax[0], "designed energy rate 2 min(delta, l_i/sqrt(.)) [1/s]", "measured energy decay rate [1/s]",
           f"Energy decay: early [{EARLY[0]:.2f}, {EARLY[1]:.2f}] s, late [{EARLY[1]:.2f}, {stop:g}] s", legend=6)
    sel = [r for r in rows if plain(r) and r["l"] == 5]
    for c, col in zip(("peak_U1", "peak_U2", "peak_U3"), ("C0", "C1", "C2")):
        ax[1].semilogy([r["delta"] for r in sel], [_num(r.get(c)) for r in sel], "o-", color=col, label=c[5:])
    ax1 = ax[1].twinx()
    ax1.semilogy([r["delta"] for r in sel], [_num(r.get("energy_ratio")) for r in sel], "k^--",
                 label=f"energy({stop:g} s)/energy(0)")
    ax1.set_ylabel("energy ratio at the stop time")
    ax[1].set_xlabel("delta (l = 5, FMU)")
    ax[1].set_ylabel("peak |U| over stations and samples")
    ax[1].set_title("Control effort and energy left")
    ax[1].legend(fontsize=8, loc="upper left")
    ax1.legend(fontsize=8, loc="lower right")
    ax[1].grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(out / "decay_rates.png", dpi=120)
    plt.close(fig)


# =========================================================================== 2. flutter
def flow_parameters(U: float) -> PlateParameters:
    """Table 2 with the flow speed ``U`` [m/s]: ``theta ~ U``, ``xi ~ U^2`` (U = 0 gives no flow)."""
    base = PhysicalPlate().to_dimensionless()
    r = U / U_TABLE2
    return base.replace(theta=base.theta * r, xi=base.xi * r * r)


def _flutter_point(task: dict) -> dict:
    """Open- and closed-loop spectra and kernel accuracy of one mode at one flow speed (a worker task)."""
    from fmu_controller.kernels import StateFeedbackDesign, solve_kernels
    from verification.modal_sim import RiemannPlant
    from fmu_controller.observer import ModalObserver
    from fmu_controller.observer_kernels import ObserverDesign
    from fmu_controller.output_feedback import OutputFeedback
    from fmu_controller.riemann import RiemannModel
    from fmu_controller.state_feedback import StateFeedbackLaw
    from verification.timoshenko import TimoshenkoFEM

    U, n, delta, l = task["U"], task["n"], task["delta"], task["l"]
    t0 = time.perf_counter()
    p = flow_parameters(U)
    row: dict[str, Any] = {"name": f"U={U:g} n={n}", "U": U, "n": n, "theta": p.theta, "xi": p.xi,
                           "riemann_weight": p.riemann_weight_max, "status": "ok", "error": ""}
    nan = float("nan")
    # open loop: the Timoshenko FEM in physical variables is the reference (no Riemann weights);
    # eigenvalues with |lambda| <= 30 are the resolved ones of both models
    ev = TimoshenkoFEM(p, n, nel=24, degree=4).spectrum()
    row["open_rate_fem"] = float(ev[np.abs(ev) <= 30].real.max())
    try:
        ev = RiemannPlant(RiemannModel(p, n), nx=100, input="physical").spectrum()
        row["open_rate_riemann"] = float(ev[np.abs(ev) <= 30].real.max())
    except Exception as exc:  # noqa: BLE001
        row["open_rate_riemann"] = nan
        row["error"] += f"riemann open loop: {exc}; "
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sol = solve_kernels(p, n, StateFeedbackDesign((delta,) * 3), dx=task["kernel_dx"])
        res = sol.residuals
        row["kernel_residual"] = res.pde_max
        row["kernel_scale"] = res.scale
        row["kernel_rel_residual"] = res.pde_max / res.scale if res.scale > 0 else nan
        row["kernel_bc_rel"] = res.bc_max / res.scale if res.scale > 0 else nan
        row["kernel_solve_s"] = sol.solve_s
        if not (np.all(np.isfinite(sol.gain_Kc)) and np.all(np.isfinite(sol.gain_L))):
            raise FloatingPointError("kernel gains are not finite")
        plant = RiemannPlant(RiemannModel(p, n), nx=100, input="physical")
        law = StateFeedbackLaw(sol, plant.x)
        ev = plant.spectrum(feedback=law.physical_weights())
        row["closed_rate_state_feedback"] = float(ev.real.max())
        obs = ModalObserver(p, n, ObserverDesign((l,) * 3), nx=25)
        of = OutputFeedback.from_law(obs, StateFeedbackLaw(sol, obs.x))
        # the observer on the FMU's default grid (50 cells) against a finer plant (100 cells)
        obs50 = ModalObserver(p, n, ObserverDesign((l,) * 3), nx=OBS_NX)
        of50 = OutputFeedback.from_law(obs50, StateFeedbackLaw(sol, obs50.x))
        ev = np.linalg.eigvals(closed_loop(of50, plant))
        row["closed_rate_output_feedback"] = float(ev.real.max())
        ev_low = ev[np.abs(ev.imag) <= 0.3 * OBS_NX]
        row["closed_rate_output_feedback_resolved"] = float(ev_low.real.max()) if ev_low.size else nan
        row["observer_rate_nx25"] = float(-obs.spectrum().real.max())
        plant_m = RiemannPlant(RiemannModel(p, n), nx=25, input="physical")
        ev = np.linalg.eigvals(closed_loop(of, plant_m))
        row["closed_rate_output_feedback_matched"] = float(ev.real.max())
        # the same on 50 cells: how much of the gap to the design is the grid's
        ev = np.linalg.eigvals(closed_loop(of50, RiemannPlant(RiemannModel(p, n), nx=OBS_NX, input="physical")))
        row["closed_rate_output_feedback_matched50"] = float(ev.real.max())
    except Exception as exc:  # noqa: BLE001 - beyond the limit the kernels or the loops fail: a row says so
        for k in ("kernel_residual", "kernel_scale", "kernel_rel_residual", "kernel_bc_rel",
                  "closed_rate_state_feedback", "closed_rate_output_feedback",
                  "closed_rate_output_feedback_resolved", "closed_rate_output_feedback_matched",
                  "closed_rate_output_feedback_matched50", "observer_rate_nx25"):
            row.setdefault(k, nan)
        row["status"] = "kernel failure"
        row["error"] += f"{type(exc).__name__}: {exc}"[:300]
    target = -min(delta, *(np.array([l] * 3) / np.sqrt([p.eps, p.mu1, p.mu2])))
    row["designed_state_rate"] = -delta  # state feedback alone: X' = -delta X
    row["designed_output_rate"] = float(target)
    sf = row.get("closed_rate_state_feedback", nan)
    row["kernels_ok"] = bool(math.isfinite(sf) and abs(sf + delta) <= 0.05 * delta
                             and _num(row.get("kernel_rel_residual")) <= 1e-2)
    row["wall_s"] = time.perf_counter() - t0
    return row


def _plate_abscissa(U: float) -> dict:
    """Spectral abscissa of the whole 2-D plate (every y-block) at flow speed U (a worker task)."""
    from fmu_plate.plate2d import PlateModel

    t0 = time.perf_counter()
    m = PlateModel(flow_parameters(U))
    per_block = np.array([ev.real.max() for ev in m.eigenvalues])
    return {"name": f"plate U={U:g}", "U": U, "plate_abscissa": float(per_block.max()),
            "plate_argmax_block": int(m.blocks[int(np.argmax(per_block))]),
            "plate_block_rates": per_block[:6].tolist(), "wall_s": time.perf_counter() - t0}


def study_flutter(fmus: FmuBundle | None, out: Path, client: Any, quick: bool = False) -> dict:
    """Open-loop growth, kernel accuracy and closed-loop rate against the flow speed (study 2)."""
    speeds = (0.0, 60.0, 200.0, 300.0, 400.0, 600.0, 1020.0) if quick else \
        (0.0, 30.0, 60.0, 100.0, 150.0, 200.0, 250.0, 300.0, 350.0, 400.0, 500.0, 600.0, 800.0, 1020.0)
    modes = (1,) if quick else (0, 1, 2, 3)
    delta, l = 2.0, 5.0
    tasks = [{"U": U, "n": n, "delta": delta, "l": l, "kernel_dx": 0.01} for U in speeds for n in modes]
    rows = map_parallel(_flutter_point, tasks, client=client, progress=_PROGRESS, title="flutter-modes",
                        names=[f"U={t['U']:g} n={t['n']}" for t in tasks])
    plate_rows = [] if quick else map_parallel(_plate_abscissa, list(speeds), client=client, progress=_PROGRESS,
                                               title="flutter-plate",
                                               names=[f"plate-U={U:g}" for U in speeds])
    plate = {r.get("U"): r for r in plate_rows}
    for r in rows:
        pr = plate.get(r.get("U"), {})
        r["plate_abscissa"] = pr.get("plate_abscissa", float("nan"))
    cols = ["U", "n", "theta", "xi", "riemann_weight", "open_rate_fem", "open_rate_riemann", "plate_abscissa",
            "kernel_rel_residual", "kernel_bc_rel", "kernel_scale", "closed_rate_state_feedback",
            "closed_rate_output_feedback", "closed_rate_output_feedback_resolved",
            "closed_rate_output_feedback_matched", "closed_rate_output_feedback_matched50", "observer_rate_nx25",
            "designed_state_rate", "designed_output_rate", "kernels_ok",
            "status", "error", "wall_s"]
    write_csv(rows, out / "flutter.csv", cols)

    # the limit: the largest U below which every mode's kernels deliver the design
    ok_by_U = {U: all(r.get("kernels_ok") for r in rows if r.get("U") == U) for U in speeds}
    limit = None
    for U in speeds:
        if not ok_by_U[U]:
            break
        limit = U
    first_bad = next((U for U in speeds if not ok_by_U[U]), None)

    # closed loops through the FMUs at a few speeds below and at the limit
    fmu_rows = _flutter_fmu_rows(fmus, speeds, delta, l, quick, out, client)
    _plot_flutter(rows, plate_rows, modes, delta, l, limit, out)
    return {"speeds": list(speeds), "modes": list(modes), "delta": delta, "l": l, "kernel_limit_U": limit,
            "first_failing_U": first_bad,
            "kernel_limit_xi": flow_parameters(limit).xi if limit is not None else None,
            "kernel_limit_weight": flow_parameters(limit).riemann_weight_max if limit is not None else None,
            "plate": [{k: r.get(k) for k in ("U", "plate_abscissa", "plate_argmax_block")} for r in plate_rows],
            "fmu": [{k: r.get(k) for k in ("U", "designed_rate", "decay_rate", "status")} for r in fmu_rows]}


def _flutter_fmu_rows(fmus: FmuBundle | None, speeds: Sequence[float], delta: float, l: float, quick: bool,
                      out: Path, client: Any) -> list[dict]:
    """Study 2's closed loops through the FMUs at U = 60, 200, 300 m/s (``flutter_fmu.csv``); none when quick."""
    fmu_rows: list[dict] = []
    if fmus is not None and not quick:
        fmu_speeds = [U for U in (60.0, 200.0, 300.0) if U in speeds]
        cases = []
        for U in fmu_speeds:
            p = flow_parameters(U)
            cases.append(Case(f"fmu U={U:g}", plant={"theta": p.theta, "xi": p.xi},
                              controller=_paper_controller(delta, l, theta=p.theta, xi=p.xi, observer_nx=OBS_NX),
                              stop=12.0,
                              options=CaseOptions(early_fit=EARLY),
                              labels={"U": U, "theta": p.theta, "xi": p.xi,
                                      "designed_rate": designed_energy_rate(p, (delta,) * 3, (l,) * 3)}))
        fmu_rows = run_sweep(cases, fmus, client=client, progress=_PROGRESS, title="flutter-fmu")
        write_csv(fmu_rows, out / "flutter_fmu.csv",
                  ["name", "U", "theta", "xi", "designed_rate", "early_decay_rate", "decay_rate", "fit_t_start",
                   "fit_t_end",
                   "energy_ratio", "peak_U1", "peak_U2", "peak_U3", "status", "error", "wall_s"])
    return fmu_rows


def _plot_flutter(rows: list[dict], plate_rows: list[dict], modes: Sequence[int], delta: float, l: float,
                  limit: float | None, out: Path) -> None:
    """``flutter.png``: open-loop growth, kernel accuracy, closed-loop abscissa against the flow speed."""
    plt = _plt()
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.3))
    for n, sel in _mode_rows(rows, modes):
        Us = [r["U"] for r in sel]
        ax[0].semilogy(Us, [max(_num(r["open_rate_fem"]), 1e-6) for r in sel], "o-", label=f"n = {n} (FEM)")
        ax[0].semilogy(Us, [max(_num(r["open_rate_riemann"]), 1e-6) for r in sel], "x", color=f"C{modes.index(n)}")
    if plate_rows:
        ax[0].semilogy([r["U"] for r in plate_rows], [max(_num(r["plate_abscissa"]), 1e-6) for r in plate_rows],
                       "k--", label="2-D plate (all modes)")
    _label(ax[0], "flow speed U [m/s] (Table 2: 1020)", "open-loop largest growth rate [1/s]",
           "Open loop (x: Riemann modal model)", legend=8, log_grid=True)
    for n, sel in _mode_rows(rows, modes):
        ax[1].semilogy([r["riemann_weight"] for r in sel], [_num(r["kernel_rel_residual"]) for r in sel], "o-",
                       label=f"n = {n}")
    ax[1].set_xscale("log")
    ax[1].axhline(1e-2, color="k", ls=":", lw=1)
    _label(ax[1], "Riemann weight exp(sqrt(eps) c1bar)", "kernel PDE residual / max |kernel|  (dx = 0.01)",
           "Kernel accuracy", legend=8, log_grid=True)
    for n, sel in _mode_rows(rows, modes):
        ax[2].plot([r["U"] for r in sel], [_num(r["closed_rate_state_feedback"]) for r in sel], "o-",
                   label=f"state feedback, n = {n}")
        ax[2].plot([r["U"] for r in sel], [_num(r["closed_rate_output_feedback_matched"]) for r in sel], "s:",
                   color=f"C{modes.index(n)}", label=f"output feedback, 25 cells, n = {n}")
        ax[2].plot([r["U"] for r in sel], [_num(r["closed_rate_output_feedback_matched50"]) for r in sel], "^:",
                   color=f"C{modes.index(n)}", alpha=0.6, label=f"output feedback, 50 cells, n = {n}")
    ax[2].axhline(-delta, color="k", ls="--", lw=1, label=f"design -delta = {-delta:g}")
    if limit is not None:
        ax[2].axvline(limit, color="r", ls=":", lw=1, label=f"kernel limit U = {limit:g}")
    ax[2].set_ylim(-3.5, 2.0)
    _label(ax[2], "flow speed U [m/s]", "closed-loop spectral abscissa [1/s]",
           f"Closed loop, delta = {delta:g}, observer gains {l:g}", legend=7)
    fig.tight_layout()
    fig.savefig(out / "flutter.png", dpi=120)
    plt.close(fig)


# =========================================================================== 3. robustness
def study_robustness(fmus: FmuBundle, out: Path, client: Any, quick: bool = False) -> dict:
    """Model mismatch, measurement noise, saturation, communication step (study 3)."""
    delta, l = 2.0, 5.0
    stop = 9.0 if quick else 12.0
    designed = designed_energy_rate(PAPER, (delta,) * 3, (l,) * 3)
    base = _paper_controller(delta, l, observer_nx=OBS_NX)
    # on the undamped plate the nominal loop itself grows after the transient (study 1), which hides every
    # perturbation; with Kelvin-Voigt damping 0.01 the nominal loop decays, so perturbations show
    plant = {"damping": ROBUSTNESS_DAMPING}
    lab = {"designed_rate": designed, "damping": ROBUSTNESS_DAMPING}

    def case(name: str, kind: str, value: Any, controller: dict | None = None, step: float = 1e-3,
             options: CaseOptions | None = None) -> Case:
        return Case(name, plant=plant, controller={**base, **(controller or {})}, stop=stop, step=step,
                    options=options or CaseOptions(early_fit=EARLY), labels={"kind": kind, "value": value, **lab})

    factors = (0.75, 1.25) if quick else (0.75, 0.9, 1.1, 1.25)
    cases = [case("nominal", "nominal", 1.0)]
    for f in factors:
        cases.append(case(f"theta x{f:g}", "design theta / plant theta", f, {"theta": PAPER.theta * f}))
    for f in factors:
        cases.append(case(f"xi x{f:g}", "design xi / plant xi", f, {"xi": PAPER.xi * f}))
    if not quick:
        # the paper's theta and xi are small; the same mismatch near the kernel limit, at U = 300 m/s of
        # Table 2 (xi = 5.0, theta = 0.0168), where the modal model still delivers the design
        p3 = flow_parameters(300.0)
        fast = {"theta": p3.theta, "xi": p3.xi, "damping": ROBUSTNESS_DAMPING}
        for nm, ctl in [("U=300 nominal", {}), ("U=300 theta x0.75", {"theta": 0.75 * p3.theta}),
                        ("U=300 theta x1.25", {"theta": 1.25 * p3.theta}), ("U=300 xi x0.75", {"xi": 0.75 * p3.xi}),
                        ("U=300 xi x1.25", {"xi": 1.25 * p3.xi})]:
            c = case(nm, "design / plant at U = 300 m/s", nm.split()[-1],
                     {"theta": p3.theta, "xi": p3.xi, **ctl})
            cases.append(Case(c.name, plant=fast, controller=c.controller, stop=stop, options=c.options,
                              labels=c.labels))
    for s in ((1e-2,) if quick else (1e-3, 1e-2, 1e-1)):
        cases.append(case(f"noise {s:g}", "measurement noise (relative)", s,
                          options=CaseOptions(noise=s, noise_seed=1, early_fit=EARLY)))
    for h in ((10e-3,) if quick else (2e-3, 5e-3, 10e-3)):
        cases.append(case(f"step {h * 1e3:g} ms", "communication step [s]", h, step=h))
    rows = run_sweep(cases, fmus, client=client, progress=_PROGRESS, title="robustness")
    nominal = rows[0]
    # saturation levels relative to the nominal run's peak loads (a second wave)
    sat_rows: list[dict] = []
    if nominal.get("status") == "ok":
        peaks = [_num(nominal[f"peak_U{i}"]) for i in (1, 2, 3)]
        fracs = (0.2,) if quick else (0.5, 0.2, 0.05)
        sat_cases = [case(f"saturation {f:g}", "load limit / nominal peak", f,
                          options=CaseOptions(saturation=tuple(f * p for p in peaks), early_fit=EARLY)) for f in fracs]
        sat_rows = run_sweep(sat_cases, fmus, client=client, progress=_PROGRESS, title="robustness-saturation")
    rows = rows + sat_rows
    for r in rows:
        r["measured_over_designed"] = _num(r.get("decay_rate")) / designed
    cols = ["name", "kind", "value", "damping", "designed_rate", "early_decay_rate", "decay_rate",
            "measured_over_designed",
            "fit_t_start",
            "fit_t_end", "energy_ratio", "energy_max_ratio", "peak_U1", "peak_U2", "peak_U3", "sat_U1", "sat_U2",
            "sat_U3", "status", "error", "wall_s"]
    write_csv(rows, out / "robustness.csv", cols)

    plt = _plt()
    fig, ax = plt.subplots(figsize=(10, 4.5))
    names = [r["name"] for r in rows]
    rates = [_num(r.get("decay_rate")) for r in rows]
    colors = ["C3" if r.get("status") != "ok" or not (_num(r.get("decay_rate")) > 0) else "C0" for r in rows]
    ax.bar(range(len(rows)), [0 if math.isnan(v) else v for v in rates], color=colors)
    ax.axhline(designed, color="k", ls="--", lw=1, label=f"designed {designed:g}")
    ax.set_xticks(range(len(rows)))
    ax.set_xticklabels(names, rotation=60, ha="right", fontsize=8)
    ax.set_ylabel("energy decay rate [1/s] (red: diverged/failed/not decaying)")
    ax.set_title(f"Robustness, delta = {delta:g}, observer gains {l:g}, plate damping {ROBUSTNESS_DAMPING:g}")
    ax.legend()
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(out / "robustness.png", dpi=120)
    plt.close(fig)
    return {"designed_rate": designed, "stop": stop, "table": [
        {k: r.get(k) for k in ("name", "decay_rate", "energy_ratio", "status")} for r in rows]}


# =========================================================================== 4. truncation
def _modal_fields(model, modes: Sequence[int], scale: float = 1.0) -> dict[str, np.ndarray]:
    """Nodal fields of the paper's per-mode initial state, summed over ``modes`` (w, alpha: n >= 1)."""
    from fmu_plate.initial import paper_modal_initial_state

    x, y, L = model.x_nodes, model.y_nodes, model.params.L
    out = {k: np.zeros((x.size, y.size)) for k in ("w", "alpha", "beta", "w_t", "alpha_t", "beta_t")}
    for n in modes:
        pr = paper_modal_initial_state(model.params, n, x, None, scale)
        if n >= 1:
            s = np.sin(n * np.pi * y / L)
            s[[0, -1]] = 0.0
            for k in ("w", "w_t", "alpha", "alpha_t"):
                out[k] += np.outer(getattr(pr, k), s)
        c = np.cos(n * np.pi * y / L)
        out["beta"] += np.outer(pr.beta, c)
        out["beta_t"] += np.outer(pr.beta_t, c)
    return out


def _eigen_state(model, blocks: Sequence[int], per_block: int, energy: float):
    """A smooth initial state: the ``per_block`` lowest-frequency open-loop eigenmodes of each block.

    The plate's state is the vector of modal coordinates (``PlateState.z``); unit
    coordinates on those eigenmodes, scaled so that ``energy(state) = energy``, give a
    state that satisfies every boundary condition (no fronts, unlike the paper's).
    """
    from fmu_plate.plate2d import PlateState

    z = np.zeros_like(model.rest_state().z)
    for b, ev in enumerate(model.eigenvalues):
        if int(model.blocks[b]) in blocks:
            z[b, np.argsort(np.abs(ev.imag))[:per_block]] = 1.0
    st = PlateState(0.0, z)
    return PlateState(0.0, z * math.sqrt(energy / model.energy(st)))


def _inprocess_setup(case: Case, ic_modes: Sequence[int] | str):
    """The plant, its initial state with modes ``ic_modes`` and the controller settings of ``case``.

    Plant and controller settings are the case's start values with the FMUs' defaults
    (plate grid, ``dt_max`` 1 ms, ``observer_nx`` 50, ``kernel_dx`` 0.01).
    """
    from fmu_controller.controller import ControllerSettings
    from fmu_plate.plate2d import PlateGrid, PlateModel

    pv, cv = case.plant_values, case.controller_values
    params = PAPER.replace(**{k: pv[k] for k in PAPER.as_dict() if k in pv})
    model = PlateModel(params, PlateGrid(stations=37), damping=float(pv.get("damping", 0.0)), dt_max=1e-3)
    scale = float(pv.get("ic_scale", 1.0))
    if isinstance(ic_modes, str):
        if ic_modes != "eigen":
            raise ValueError(f"ic_modes = {ic_modes!r}: give mode numbers or 'eigen'")
        paper = model.state_from_fields(**_modal_fields(model, (0, 1, 2, 3), scale))
        state = _eigen_state(model, (0, 1, 2, 3), 3, model.energy(paper))
    else:
        state = model.state_from_fields(**_modal_fields(model, ic_modes, scale))
    cparams = params.replace(**{k: cv[k] for k in PAPER.as_dict() if k in cv})
    settings = ControllerSettings(
        params=cparams, N=int(cv.get("N", 3)),
        delta=(cv.get("delta1", 5.0), cv.get("delta2", 5.0), cv.get("delta3", 5.0)),
        l=(cv.get("l1", 5.0), cv.get("l2", 5.0), cv.get("l3", 5.0)),
        control_enabled=bool(cv.get("control_enabled", True)), stations=37, field_rows=5,
        observer_nx=int(cv.get("observer_nx", OBS_NX)), kernel_dx=float(cv.get("kernel_dx", 0.01)),
        collocated=bool(cv.get("collocated", ControllerSettings.collocated)))
    return model, state, settings


def run_inprocess_case(case: Case, ic_modes: Sequence[int] | str) -> dict:
    """One case with the FMUs' numerics in process, from an initial state with modes ``ic_modes``.

    ``ic_modes`` is a sequence of Fourier modes (the paper's per-mode state on each),
    or ``"eigen"``: the three lowest-frequency open-loop eigenmodes of y-blocks 0..3
    with the paper's initial energy (:func:`_eigen_state`), a smooth state.

    The loop is :func:`plate_studies.inprocess.run_inprocess`, the master's
    Gauss-Seidel ordering (plant step, edge values, controller step; at t = 0
    ``core.start``), on the plant and settings of :func:`_inprocess_setup`. Returns the
    metrics row of :func:`plate_studies.sweep.case_metrics` (a worker task; never raises).
    """
    from cosim.results import CosimResult

    from .inprocess import run_inprocess

    t0 = time.perf_counter()
    ic_label = ic_modes if isinstance(ic_modes, str) else " ".join(str(n) for n in ic_modes)
    row: dict[str, Any] = {**case.describe(), "ic_modes": ic_label, "status": "error", "error": ""}
    try:
        model, state, settings = _inprocess_setup(case, ic_modes)
        setup_s = time.perf_counter() - t0
        run = run_inprocess(settings=settings, stop=case.stop, step=case.step, record_every=case.record_every,
                            plant=model, state=state, record_final=True)
        nt = len(run.time)
        names = (["energy"] + [f"{c}[{j}]" for c in ("U1", "U2", "U3") for j in range(1, 38)]
                 + [f"{c}[{j}]" for c in ("w", "alpha", "beta") for j in range(1, 38)])
        values = np.column_stack([run.energy, run.loads.reshape(nt, -1), run.edge[:, [0, 3, 6]].reshape(nt, -1)])
        row.update(case_metrics(case, CosimResult(run.time, names, values)))
        row["init_s"] = setup_s + run.info["init_s"]  # plant and initial state, then the controller
    except Exception as exc:  # noqa: BLE001 - a failed case is a row
        msg = f"{type(exc).__name__}: {exc}"
        row["status"] = "diverged" if "blew up" in msg else "error"
        row["error"] = msg[:500]
    row["wall_s"] = time.perf_counter() - t0
    return row


def _inprocess_task(task: tuple[Case, tuple[int, ...]]) -> dict:
    return run_inprocess_case(*task)


def study_truncation(fmus: FmuBundle, out: Path, client: Any, quick: bool = False) -> dict:
    """Modes above N under Kelvin-Voigt damping (study 4)."""
    from fmu_plate.plate2d import PlateModel

    delta, l = 2.0, 5.0
    stop = 9.0 if quick else 12.0
    n_max = 8
    damping = 0.01
    Ns = (1, 3) if quick else (1, 3, 6)
    opts = CaseOptions(modes=n_max, early_fit=EARLY)
    ctrl = _paper_controller(delta, l, observer_nx=OBS_NX)
    fmu_cases = [Case(f"fmu N={N} damping={d:g}", plant={"damping": d}, controller={**ctrl, "N": N}, stop=stop,
                      options=opts, labels={"route": "FMU", "N": N, "damping": d, "ic_modes": "0 1 2 3"})
                 for d in ((damping,) if quick else (0.0, damping)) for N in Ns]
    rows = run_sweep(fmu_cases, fmus, client=client, progress=_PROGRESS, title="truncation-fmu")
    ic = tuple(range(0, n_max + 1))
    tasks = [(Case(f"in-process N={N} damping={damping:g} ic 0..{n_max}", plant={"damping": damping},
                   controller={**ctrl, "N": N}, stop=stop, options=opts,
                   labels={"route": "in-process", "N": N, "damping": damping}), ic) for N in Ns]
    if not quick:  # the in-process loop against the FMUs on the same case
        tasks.append((Case(f"in-process N=3 damping={damping:g} ic 0..3", plant={"damping": damping},
                           controller={**ctrl, "N": 3}, stop=stop, options=opts,
                           labels={"route": "in-process", "N": 3, "damping": damping}), (0, 1, 2, 3)))
    rows += map_parallel(_inprocess_task, tasks, client=client, progress=_PROGRESS, title="truncation-inprocess",
                         names=[t[0].name for t in tasks])
    # the open-loop rates of the plate's y-blocks (block k ~ mode k) with and without damping
    rates = {}
    for d in (0.0, damping):
        m = PlateModel(PAPER, damping=d, blocks=range(0, n_max + 1))
        rates[d] = np.array([ev.real.max() for ev in m.eigenvalues])
    for r in rows:
        d = _num(r.get("damping"))
        for n in range(n_max + 1):
            r[f"mode{n}_open_rate"] = float(rates[d][n]) if d in rates else float("nan")
    cols = ["name", "route", "N", "damping", "ic_modes", "early_decay_rate", "decay_rate", "energy_ratio",
            "energy_max_ratio"]
    for n in range(n_max + 1):
        cols += [f"mode{n}_amp0", f"mode{n}_max", f"mode{n}_rate", f"mode{n}_ratio", f"mode{n}_max_ratio",
                 f"mode{n}_open_rate"]
    cols += ["peak_U1", "peak_U2", "peak_U3", "status", "error", "wall_s"]
    write_csv(rows, out / "truncation.csv", cols)

    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.3))
    for r in rows:
        if r.get("status") not in ("ok", "diverged"):
            continue
        ratios = [_num(r.get(f"mode{n}_ratio")) for n in range(n_max + 1)]
        style = "-" if r.get("route") == "in-process" else "--"
        ax[0].semilogy(range(n_max + 1), ratios, "o" + style, label=r["name"], ms=4)
        ax[1].plot(range(n_max + 1), [_num(r.get(f"mode{n}_rate")) for n in range(n_max + 1)], "o" + style,
                   label=r["name"], ms=4)
    _label(ax[0], "Fourier mode n", f"free-edge amplitude ratio a_n({stop:g}) / a_n(0)",
           "What each mode does (controller acts on n <= N)", log_grid=True)
    ax[0].legend(fontsize=6)
    ax[1].axhline(delta, color="k", ls="--", lw=1, label=f"delta = {delta:g}")
    _label(ax[1], "Fourier mode n", "fitted amplitude decay rate [1/s] (late window)", "Per-mode decay rate")
    fig.tight_layout()
    fig.savefig(out / "truncation.png", dpi=120)
    plt.close(fig)
    return {"damping": damping, "Ns": list(Ns), "stop": stop, "n_max": n_max,
            "open_rates": {str(d): v.tolist() for d, v in rates.items()},
            "table": [{k: r.get(k) for k in ("name", "decay_rate", "energy_ratio", "status")} for r in rows]}


# =========================================================================== command line
STUDIES: dict[str, Callable[..., dict]] = {
    "decay": study_decay,
    "flutter": study_flutter,
    "robustness": study_robustness,
    "truncation": study_truncation,
}


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m plate_studies.studies", description=__doc__.splitlines()[0])
    ap.add_argument("study", choices=sorted(STUDIES))
    ap.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="address of an existing dask scheduler (default: a local cluster)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes of the local cluster (default 2)")
    ap.add_argument("--quick", action="store_true", help="a reduced set (minutes instead of tens of minutes)")
    ap.add_argument("--out", default=str(DEFAULT_OUT), help="output folder (default docs/studies)")
    ap.add_argument("--fmu-dir", default=str(REPO / "dist"), help="FMU build folder (default dist)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bars on stderr")
    a = ap.parse_args(argv)
    global _PROGRESS
    _PROGRESS = not a.no_progress
    if a.workers < 1:
        ap.error("--workers must be >= 1")
    out = Path(a.out) / "quick" if a.quick else Path(a.out)  # a quick run never overwrites the full tables
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    from fmu_build import build

    fmus = FmuBundle.from_paths(build(a.fmu_dir))
    with local_client(a.workers, a.scheduler) as client:
        info = client.scheduler_info()
        n_workers = len(info.get("workers", {}))
        summary = STUDIES[a.study](fmus, out, client, quick=a.quick)
    wall = time.perf_counter() - t0
    summary = {"study": a.study, "quick": a.quick, "workers": n_workers,
               "scheduler": a.scheduler or "LocalCluster", "wall_time_s": round(wall, 1), **summary}
    path = _save_summary(out, a.study, summary)
    print(f"{a.study}: {wall:.0f} s on {n_workers} workers; wrote {out / (a.study + '.csv')} and {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
