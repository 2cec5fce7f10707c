"""Parameter studies of the plate and the controller FMUs under the defaults, on the dask sweep engine.

``python -m plate_studies.studies all|decay|flutter|robustness|truncation [--scheduler ADDRESS]
[--workers 2] [--quick] [--out docs/studies] [--figures-out docs/figures] [--fmu-dir dist]``

Each study writes ``<out>/<study>.csv`` (one row per case or per point), a PNG plot,
``<out>/<study>_summary.json`` (settings, wall time, the headline numbers) and
``<out>/<study>_manifest.json`` (:mod:`plate_studies.manifest`: the built FMUs' parameter
defaults, the commit, the package versions). ``all`` runs the four studies and then the
paper scenario (:mod:`plate_studies.paper_scenario`) into ``--figures-out``: one command
regenerates everything published. ``--quick`` is a reduced set (a few minutes) written to
``<out>/quick`` (figures to ``<out>/quick/figures``), never over the published tables.

Every run goes through both FMUs on the paper's undamped plate, 10 s at 1 ms, from the
paper's state filtered to what the plate grid resolves (``ic_filter = true``,
``docs/plate_initial_state.md``) and from the smooth state (``ic_smooth = true``); both
flags are always given, so a row means the same whatever the FMUs' defaults. The design is
the collocated one (``docs/collocated.md``) at ``l = 20`` unless a row says otherwise; the
designed energy rate is ``2 min(delta_i)``
(:func:`plate_studies.paper_scenario.designed_energy_rate`, ``docs/main_job.md``); energy
rates are fitted on Omega_a over ``[3.5 sqrt(eps), 8]`` s (``FIT_END``).

1. **decay** -- designed against measured energy rate, ``delta`` in {0.5, 1, 2, 3, 4, 5},
   ``observer_nx`` 50 and 100.
2. **flutter** -- the flow speed ``U`` of Table 2 scaled (``theta ~ U``, ``xi ~ U^2``,
   :class:`fmu_common.parameters.PhysicalPlate`): per mode the open-loop growth, the
   kernels' accuracy and the closed-loop spectral abscissa on the modal model, the largest
   U at which the kernels deliver the design (the limit); through the FMUs at the speeds up
   to that limit, the open loop's growth (on the mechanical energy ``energy_physical``)
   and the closed loop's E(10)/E(0) and rate.
3. **robustness** -- the collocated and the paper's design with the design's theta and xi
   off by +-10 % and +-25 %, the plate's ``nx`` 8 and 16, Gauss-Seidel and Jacobi
   ordering. A run an FMU refuses is a row with ``refused_at`` and the message.
4. **truncation** -- controller ``N`` = 1..5 against what the uncontrolled modes
   (n > N, free-edge modal amplitudes up to n = 8) hold at t = 10.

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
from fmu_controller.controller import ControllerSettings
from verification.closed_loop import closed_loop

from .manifest import write_manifest
from .paper_scenario import EARLY_FLOOR, FIT_END, INITIAL_STATES, designed_energy_rate, early_fit_window
from .sweep import Case, CaseOptions, FmuBundle, local_client, map_parallel, run_sweep, write_csv

__all__ = ["decay_cases", "flutter_fmu_cases", "robustness_cases", "truncation_cases", "study_decay",
           "study_flutter", "study_robustness", "study_truncation", "STUDIES", "run_studies", "main"]

REPO = Path(__file__).resolve().parents[1]
DEFAULT_OUT = REPO / "docs" / "studies"
DEFAULT_FIGURES = REPO / "docs" / "figures"
PAPER = PlateParameters()
#: the PlateController FMU's default observer grid (cells per mode); the studies set it explicitly
OBS_NX = 50
#: observer gain of every study run (it does not act, docs/main_job.md; 20 as in the benchmarks)
L_GAIN = 20.0
#: stop time of every run through the FMUs [s]
STOP = 10.0
#: the quick set's run length: it checks the whole path (every table, figure and manifest), not the
#: published numbers, whose fit windows lie beyond it
QUICK_STOP = 2.0
#: energy fit window: after the target's transport part (3.5 sqrt(eps)), before the grid-scale floor
FIT = (3.5 * math.sqrt(PAPER.eps), FIT_END)
#: the observer of the modal flutter spectra: the controller's default design (ControllerSettings)
MODAL_X1_CONDITION = ControllerSettings().x1_condition
#: the rate before the floor, as the paper scenario's (paper_scenario.early_fit_window, EARLY_FLOOR)
EARLY_FIT = early_fit_window(PAPER)
#: the two initial states of every study (keys of paper_scenario.INITIAL_STATES)
INITIAL = ("paper filtered", "smooth")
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


def _case(name: str, ic: str, *, delta: float = 1.0, design: str = "collocated", plant: dict | None = None,
          quick: bool = False,
          controller: dict | None = None, labels: dict | None = None, ordering: str = "gauss-seidel",
          modes: int = -1, physical: bool = False) -> Case:
    """A study run through both FMUs: initial state ``ic``, the design at ``delta`` (all three), ``l = 20``.

    ``plant`` and ``controller`` add start values; every run gives ``ic_smooth``, ``ic_filter``,
    ``collocated``, ``observer_nx``, the gains and ``control_enabled`` explicitly.
    """
    ctrl = {"collocated": design == "collocated", "observer_nx": OBS_NX, "control_enabled": True,
            **{f"delta{i}": delta for i in (1, 2, 3)}, **{f"l{i}": L_GAIN for i in (1, 2, 3)}, **(controller or {})}
    on = bool(ctrl["control_enabled"])
    lab = {"ic": ic, "design": design if on else "open loop", "delta": delta, "l": L_GAIN,
           "observer_nx": ctrl["observer_nx"],
           "designed_rate": designed_energy_rate((delta,) * 3) if on else float("nan"), **(labels or {})}
    return Case(name, plant={**INITIAL_STATES[ic], **(plant or {})}, controller=ctrl,
                stop=QUICK_STOP if quick else STOP, step=1e-3,
                labels=lab, options=CaseOptions(fit_start=FIT[0], fit_end=FIT[1], ordering=ordering, modes=modes,
                                                physical=physical, early_fit=EARLY_FIT, early_floor=EARLY_FLOOR))


def _rate_ratio(rows: list[dict]) -> None:
    """Adds ``measured_over_designed`` to each row."""
    for r in rows:
        r["measured_over_designed"] = _num(r.get("decay_rate")) / _num(r.get("designed_rate"))


def _table(rows: list[dict], keys: Sequence[str]) -> list[dict]:
    return [{k: r.get(k) for k in keys} for r in rows]


# =========================================================================== 1. decay
def decay_cases(quick: bool = False) -> list[Case]:
    """Study 1's cases: per initial state and observer grid, delta from 0.5 to 5."""
    deltas = (1.0, 2.0) if quick else (0.5, 1.0, 2.0, 3.0, 4.0, 5.0)
    grids = (OBS_NX,) if quick else (OBS_NX, 100)
    return [_case(f"{ic} delta={d:g} observer_nx={nx}", ic, delta=d, controller={"observer_nx": nx}, modes=3,
                  quick=quick) for ic in INITIAL for nx in grids for d in deltas]


def study_decay(fmus: FmuBundle, out: Path, client: Any, quick: bool = False) -> dict:
    """Measured against designed energy decay rate (study 1)."""
    cases = decay_cases(quick)
    deltas = sorted({c.labels_dict["delta"] for c in cases})
    grids = sorted({c.labels_dict["observer_nx"] for c in cases})
    rows = run_sweep(cases, fmus, client=client, progress=_PROGRESS, title="decay")
    _rate_ratio(rows)
    cols = ["name", "ic", "design", "delta", "l", "observer_nx", "designed_rate", "decay_rate",
            "measured_over_designed", "fit_t_start", "fit_t_end", "early_decay_rate", "early_fit_t_start",
            "early_fit_t_end", "energy_ratio", "energy_max_ratio",
            "mode0_rate", "mode1_rate", "mode2_rate", "mode3_rate", "peak_U1", "peak_U2", "peak_U3",
            "status", "error", "refused_at", "wall_s", "init_s"]
    write_csv(rows, out / "decay.csv", cols)
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.6))
    for k, (ic, nx) in enumerate((ic, nx) for ic in INITIAL for nx in grids):
        sel = [r for r in rows if r["ic"] == ic and r["observer_nx"] == nx]
        mk = "os^D"[k % 4]
        line, = ax[0].plot([r["designed_rate"] for r in sel], [_num(r.get("decay_rate")) for r in sel], mk + "-",
                           label=f"{ic}, observer_nx = {nx}, on [{FIT[0]:.2f}, {FIT[1]:g}] s")
        ax[0].plot([r["designed_rate"] for r in sel], [_num(r.get("early_decay_rate")) for r in sel], mk + ":",
                   color=line.get_color(), mfc="none", label=f"{ic}, observer_nx = {nx}, before E/E(0) = "
                   f"{EARLY_FLOOR:g}")
        ax[1].semilogy([r["delta"] for r in sel], [_num(r.get("energy_ratio")) for r in sel], mk + "-",
                       label=f"{ic}, observer_nx = {nx}")
    top = 2 * max(deltas)
    ax[0].plot([0, top], [0, top], "k--", lw=1, label="measured = designed")
    _label(ax[0], "designed energy rate 2 min(delta_i) [1/s]", "measured energy decay rate [1/s]",
           f"Energy decay from {EARLY_FIT[0]:.2f} s (dotted) and {FIT[0]:.2f} s, collocated design, l = {L_GAIN:g}",
           legend=6)
    _label(ax[1], "delta", f"E({STOP:g})/E(0) (Omega_a)", "Energy left at the stop time", legend=8, log_grid=True)
    fig.tight_layout()
    fig.savefig(out / "decay_rates.png", dpi=120)
    plt.close(fig)
    return {"rows": len(rows), "stop": STOP, "fit_window": FIT, "table": _table(
        rows, ("name", "designed_rate", "decay_rate", "measured_over_designed", "early_decay_rate",
               "early_fit_t_end", "energy_ratio", "status")), "early_fit": EARLY_FIT, "early_floor": EARLY_FLOOR}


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
        obs = ModalObserver(p, n, ObserverDesign((l,) * 3, x1_condition=MODAL_X1_CONDITION), nx=25)
        of = OutputFeedback.from_law(obs, StateFeedbackLaw(sol, obs.x))
        # the observer on the FMU's default grid (50 cells) against a finer plant (100 cells)
        obs50 = ModalObserver(p, n, ObserverDesign((l,) * 3, x1_condition=MODAL_X1_CONDITION), nx=OBS_NX)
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
    target = -designed_energy_rate((delta,) * 3) / 2  # the state rate (docs/main_job.md)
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


#: flow speeds of the modal sweep [m/s]; the FMU runs take those of FMU_SPEEDS up to the kernel limit
SPEEDS = (0.0, 30.0, 60.0, 100.0, 150.0, 200.0, 250.0, 300.0, 350.0, 400.0, 500.0, 600.0, 800.0, 1020.0)
FMU_SPEEDS = (0.0, 100.0, 200.0, 300.0, 350.0)


def study_flutter(fmus: FmuBundle | None, out: Path, client: Any, quick: bool = False) -> dict:
    """Open-loop growth, kernel accuracy and closed-loop rate against the flow speed (study 2)."""
    speeds = (0.0, 300.0, 400.0, 1020.0) if quick else SPEEDS
    modes = (1,) if quick else (0, 1, 2, 3)
    delta = 1.0
    tasks = [{"U": U, "n": n, "delta": delta, "l": L_GAIN, "kernel_dx": 0.01} for U in speeds for n in modes]
    rows = map_parallel(_flutter_point, tasks, client=client, progress=_PROGRESS, title="flutter-modes",
                        names=[f"U={t['U']:g} n={t['n']}" for t in tasks])
    plate_rows = [] if quick else map_parallel(_plate_abscissa, list(speeds), client=client, progress=_PROGRESS,
                                               title="flutter-plate", names=[f"plate-U={U:g}" for U in speeds])
    plate = {r.get("U"): r for r in plate_rows}
    for r in rows:
        r["plate_abscissa"] = plate.get(r.get("U"), {}).get("plate_abscissa", float("nan"))
    cols = ["U", "n", "theta", "xi", "riemann_weight", "open_rate_fem", "open_rate_riemann", "plate_abscissa",
            "kernel_rel_residual", "kernel_bc_rel", "kernel_scale", "closed_rate_state_feedback",
            "closed_rate_output_feedback", "closed_rate_output_feedback_resolved",
            "closed_rate_output_feedback_matched", "closed_rate_output_feedback_matched50", "observer_rate_nx25",
            "designed_state_rate", "designed_output_rate", "kernels_ok", "status", "error", "wall_s"]
    write_csv(rows, out / "flutter.csv", cols)
    # the limit: the largest U below which every mode's kernels deliver the design
    ok_by_U = {U: all(r.get("kernels_ok") for r in rows if r.get("U") == U) for U in speeds}
    first_bad = next((U for U in speeds if not ok_by_U[U]), None)
    ok = [U for U in speeds if first_bad is None or U < first_bad]
    limit = ok[-1] if ok else None
    fmu_speeds = [U for U in ((300.0,) if quick else FMU_SPEEDS) if limit is not None and U <= limit]
    fmu_rows = _flutter_fmu_rows(fmus, fmu_speeds, delta, quick, out, client)
    _plot_flutter(rows, plate_rows, fmu_rows, modes, delta, limit, out)
    return {"speeds": list(speeds), "modes": list(modes), "delta": delta, "l": L_GAIN, "kernel_limit_U": limit,
            "first_failing_U": first_bad,
            "kernel_limit_xi": flow_parameters(limit).xi if limit is not None else None,
            "kernel_limit_weight": flow_parameters(limit).riemann_weight_max if limit is not None else None,
            "plate": _table(plate_rows, ("U", "plate_abscissa", "plate_argmax_block")),
            "fmu": _table(fmu_rows, ("name", "U", "ic", "design", "energy_ratio", "energy_physical_ratio",
                                     "decay_rate", "physical_rate", "designed_rate", "status"))}


def flutter_fmu_cases(speeds: Sequence[float], delta: float = 1.0, quick: bool = False) -> list[Case]:
    """Study 2's runs through the FMUs: per speed and initial state, the open loop and the collocated
    closed loop, the design's theta and xi those of the plant."""
    cases = []
    for U in speeds:
        p = flow_parameters(U)
        flow = {"theta": p.theta, "xi": p.xi}
        for ic in (INITIAL[:1] if quick else INITIAL):
            for on in (False, True):
                cases.append(_case(f"{ic} U={U:g} {'closed' if on else 'open'}", ic, delta=delta, plant=flow,
                                   controller={**flow, "control_enabled": on}, labels={"U": U, **flow},
                                   physical=True, quick=quick))
    return cases


def _flutter_fmu_rows(fmus: FmuBundle | None, speeds: Sequence[float], delta: float, quick: bool, out: Path,
                      client: Any) -> list[dict]:
    """Study 2's runs through the FMUs (:func:`flutter_fmu_cases`, ``flutter_fmu.csv``)."""
    if fmus is None or not speeds:
        return []
    rows = run_sweep(flutter_fmu_cases(speeds, delta, quick), fmus, client=client, progress=_PROGRESS,
                     title="flutter-fmu")
    write_csv(rows, out / "flutter_fmu.csv",
              ["name", "U", "ic", "design", "theta", "xi", "designed_rate", "decay_rate", "fit_t_start",
               "fit_t_end", "energy_ratio", "energy_physical_ratio", "physical_rate", "peak_U1", "peak_U2",
               "peak_U3", "status", "error", "refused_at", "wall_s"])
    return rows


def _plot_flutter(rows: list[dict], plate_rows: list[dict], fmu_rows: list[dict], modes: Sequence[int],
                  delta: float, limit: float | None, out: Path) -> None:
    """``flutter.png``: open-loop growth, kernel accuracy, closed-loop abscissa and the FMU runs against U."""
    plt = _plt()
    fig, ax = plt.subplots(1, 4, figsize=(20, 4.3))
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
        ax[2].plot([r["U"] for r in sel], [_num(r["closed_rate_output_feedback_matched50"]) for r in sel], "^:",
                   color=f"C{modes.index(n)}", alpha=0.6, label=f"output feedback, 50 cells, n = {n}")
    ax[2].axhline(-delta, color="k", ls="--", lw=1, label=f"design -delta = {-delta:g}")
    ax[2].set_ylim(-3.5, 2.0)
    _label(ax[2], "flow speed U [m/s]", "closed-loop spectral abscissa [1/s]",
           f"Modal closed loop, delta = {delta:g}, l = {L_GAIN:g}", legend=7)
    for ic in INITIAL:
        op = [r for r in fmu_rows if r["ic"] == ic and r["design"] == "open loop"]
        cl = [r for r in fmu_rows if r["ic"] == ic and r["design"] != "open loop"]
        if op:
            ax[3].plot([r["U"] for r in op], [-_num(r.get("physical_rate")) for r in op], "o--",
                       label=f"open loop growth (mechanical), {ic}")
        if cl:
            ax[3].plot([r["U"] for r in cl], [_num(r.get("decay_rate")) for r in cl], "s-",
                       label=f"closed loop decay (Omega_a), {ic}")
    ax[3].axhline(designed_energy_rate((delta,) * 3), color="k", ls="--", lw=1, label="designed 2 delta")
    _label(ax[3], "flow speed U [m/s]", "energy rate [1/s]", "Through both FMUs (10 s, undamped)", legend=7)
    for a in (ax[0], ax[2], ax[3]):
        if limit is not None:
            a.axvline(limit, color="r", ls=":", lw=1, label=f"kernel limit U = {limit:g}")
    ax[2].legend(fontsize=7)
    ax[3].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "flutter.png", dpi=120)
    plt.close(fig)


# =========================================================================== 3. robustness
#: the quick set's robustness runs (collocated design, filtered paper state), one of them refused
QUICK_VARIANTS = ("nominal", "design theta x1.25", "Jacobi, plate nx = 16")


def robustness_cases(quick: bool = False) -> list[Case]:
    """Study 3's cases: per design and initial state, model mismatch, a finer plate, the ordering."""
    cases = []
    for design in ("collocated", "paper"):
        for ic in INITIAL:
            def case(variant: str, **kw: Any) -> Case:
                labels = {"variant": variant, "plate_nx": kw.get("plant", {}).get("nx", 8),
                          "ordering": kw.get("ordering", "gauss-seidel")}
                return _case(f"{design} {ic} {variant}", ic, design=design, labels=labels, quick=quick, **kw)

            cases.append(case("nominal"))
            for f in (0.75, 0.9, 1.1, 1.25):
                cases.append(case(f"design theta x{f:g}", controller={"theta": f * PAPER.theta}))
                cases.append(case(f"design xi x{f:g}", controller={"xi": f * PAPER.xi}))
            cases.append(case("plate nx = 16", plant={"nx": 16}))
            cases.append(case("Jacobi", ordering="jacobi"))
            cases.append(case("Jacobi, plate nx = 16", plant={"nx": 16}, ordering="jacobi"))
    if quick:
        return [c for c in cases if c.labels_dict["design"] == "collocated" and c.labels_dict["ic"] == INITIAL[0]
                and c.labels_dict["variant"] in QUICK_VARIANTS]
    return cases


def study_robustness(fmus: FmuBundle, out: Path, client: Any, quick: bool = False) -> dict:
    """Model mismatch, plate grid and ordering, both designs (study 3)."""
    rows = run_sweep(robustness_cases(quick), fmus, client=client, progress=_PROGRESS, title="robustness")
    _rate_ratio(rows)
    cols = ["name", "design", "ic", "variant", "plate_nx", "ordering", "delta", "l", "designed_rate", "decay_rate",
            "measured_over_designed", "fit_t_start", "fit_t_end", "energy_ratio", "energy_max_ratio", "peak_U1",
            "peak_U2", "peak_U3", "status", "refused_at", "error", "wall_s"]
    write_csv(rows, out / "robustness.csv", cols)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(max(10, 0.28 * len(rows)), 5))
    ratios = [_num(r.get("energy_ratio")) for r in rows]
    refused = [math.isfinite(_num(r.get("refused_at"))) for r in rows]
    ax.bar(range(len(rows)), [v if math.isfinite(v) else 1.0 for v in ratios],
           color=["C3" if bad else ("C0" if r["design"] == "collocated" else "C1") for r, bad in zip(rows, refused)])
    for i, (r, bad) in enumerate(zip(rows, refused)):
        if bad:
            ax.text(i, 1.0, f"refused at {r['refused_at']:.2f} s", rotation=90, fontsize=6, va="bottom",
                    ha="center")
    ax.set_yscale("log")
    ax.set_xticks(range(len(rows)))
    ax.set_xticklabels([r["name"] for r in rows], rotation=70, ha="right", fontsize=6)
    ax.set_ylabel(f"E({STOP:g})/E(0) (Omega_a)")
    ax.set_title(f"Robustness, delta = 1, l = {L_GAIN:g} (blue: collocated, orange: paper's, red: refused)")
    ax.grid(alpha=0.3, axis="y", which="both")
    fig.tight_layout()
    fig.savefig(out / "robustness.png", dpi=120)
    plt.close(fig)
    return {"stop": STOP, "fit_window": FIT, "table": _table(
        rows, ("name", "designed_rate", "decay_rate", "energy_ratio", "status", "refused_at"))}


# =========================================================================== 4. truncation
#: highest Fourier mode of the truncation study's free-edge metrics
N_MODES = 8


def truncation_cases(quick: bool = False) -> list[Case]:
    """Study 4's cases: controller ``N`` = 1..5 per initial state, free-edge modes up to ``N_MODES``."""
    Ns = (1, 3) if quick else (1, 2, 3, 4, 5)
    return [_case(f"{ic} N={N}", ic, controller={"N": N}, labels={"N": N}, modes=N_MODES, quick=quick)
            for ic in (INITIAL[:1] if quick else INITIAL) for N in Ns]


def study_truncation(fmus: FmuBundle, out: Path, client: Any, quick: bool = False) -> dict:
    """Controller ``N`` against the content of the uncontrolled modes at t = 10 (study 4)."""
    cases = truncation_cases(quick)
    Ns = sorted({c.labels_dict["N"] for c in cases})
    ics = [ic for ic in INITIAL if any(c.labels_dict["ic"] == ic for c in cases)]
    rows = run_sweep(cases, fmus, client=client, progress=_PROGRESS, title="truncation")
    for r in rows:
        a0 = sum(_num(r.get(f"mode{n}_amp0")) ** 2 for n in range(N_MODES + 1))
        end = [_num(r.get(f"mode{n}_end")) ** 2 for n in range(N_MODES + 1)]
        # free-edge modal amplitude^2 of the modes the controller does not act on, over all of it at t = 0
        r["uncontrolled_share_end"] = sum(end[r["N"] + 1:]) / a0 if a0 > 0 else float("nan")
        r["controlled_share_end"] = sum(end[:r["N"] + 1]) / a0 if a0 > 0 else float("nan")
    cols = ["name", "ic", "N", "delta", "l", "designed_rate", "decay_rate", "energy_ratio", "energy_max_ratio",
            "uncontrolled_share_end", "controlled_share_end"]
    cols += [f"mode{n}_{k}" for n in range(N_MODES + 1) for k in ("amp0", "end", "max", "ratio")]
    cols += ["peak_U1", "peak_U2", "peak_U3", "status", "error", "refused_at", "wall_s"]
    write_csv(rows, out / "truncation.csv", cols)
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.3))
    for ic in ics:
        sel = [r for r in rows if r["ic"] == ic]
        ax[0].semilogy([r["N"] for r in sel], [max(_num(r["uncontrolled_share_end"]), 1e-300) for r in sel], "o-",
                       label=f"modes n > N, {ic}")
        ax[0].semilogy([r["N"] for r in sel], [_num(r["energy_ratio"]) for r in sel], "s--",
                       label=f"E({STOP:g})/E(0) (Omega_a), {ic}")
    _label(ax[0], "controller N (modes 0..N controlled)", f"at t = {STOP:g}",
           "Uncontrolled modes: free-edge amplitude^2 / total at t = 0", legend=7, log_grid=True)
    for r in rows:
        amp0 = max(_num(r.get(f"mode{n}_amp0")) for n in range(N_MODES + 1))
        ax[1].semilogy(range(N_MODES + 1), [max(_num(r.get(f"mode{n}_end")) / amp0, 1e-300)
                                            for n in range(N_MODES + 1)], "o-", ms=3, label=r["name"])
    _label(ax[1], "Fourier mode n", f"free-edge amplitude at t = {STOP:g} / largest at t = 0", "Per mode",
           legend=6, log_grid=True)
    fig.tight_layout()
    fig.savefig(out / "truncation.png", dpi=120)
    plt.close(fig)
    return {"Ns": list(Ns), "stop": STOP, "n_max": N_MODES, "table": _table(
        rows, ("name", "decay_rate", "energy_ratio", "uncontrolled_share_end", "status"))}


# =========================================================================== command line
STUDIES: dict[str, Callable[..., dict]] = {
    "decay": study_decay,
    "flutter": study_flutter,
    "robustness": study_robustness,
    "truncation": study_truncation,
}


def run_studies(names: Sequence[str], fmu_paths: dict[str, Path], out: Path, client: Any, quick: bool,
                workers: int, scheduler: str | None) -> list[Path]:
    """Run the studies ``names`` on ``client``; each writes its tables, summary and manifest to ``out``."""
    fmus = FmuBundle.from_paths(fmu_paths)
    written = []
    for study in names:
        t0 = time.perf_counter()
        summary = STUDIES[study](fmus, out, client, quick=quick)
        wall = time.perf_counter() - t0
        summary = {"study": study, "quick": quick, "workers": workers, "scheduler": scheduler or "LocalCluster",
                   "wall_time_s": round(wall, 1), **summary}
        written.append(_save_summary(out, study, summary))
        written.append(write_manifest(out, fmu_paths, name=f"{study}_manifest.json",
                                      command=f"python -m plate_studies.studies {study}", quick=quick))
        print(f"{study}: {wall:.0f} s; wrote {out / (study + '.csv')} and {written[-2].name}", file=sys.stderr)
    return written


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m plate_studies.studies", description=__doc__.splitlines()[0])
    ap.add_argument("study", choices=["all", *sorted(STUDIES)])
    ap.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="address of an existing dask scheduler (default: a local cluster)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes of the local cluster (default 2)")
    ap.add_argument("--quick", action="store_true", help="a reduced set (minutes instead of tens of minutes)")
    ap.add_argument("--out", default=str(DEFAULT_OUT), help="output folder (default docs/studies)")
    ap.add_argument("--figures-out", default=str(DEFAULT_FIGURES),
                    help="where 'all' writes the paper scenario (default docs/figures)")
    ap.add_argument("--fmu-dir", default=str(REPO / "dist"), help="FMU build folder (default dist)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bars on stderr")
    a = ap.parse_args(argv)
    global _PROGRESS
    _PROGRESS = not a.no_progress
    if a.workers < 1:
        ap.error("--workers must be >= 1")
    # a quick run never overwrites the published tables or figures
    out = Path(a.out) / "quick" if a.quick else Path(a.out)
    figures_out = out / "figures" if a.quick else Path(a.figures_out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    from fmu_build import build

    fmu_paths = build(a.fmu_dir, quiet=True)
    names = sorted(STUDIES) if a.study == "all" else [a.study]
    with local_client(a.workers, a.scheduler) as client:
        n_workers = len(client.scheduler_info().get("workers", {}))
        written = run_studies(names, fmu_paths, out, client, a.quick, n_workers, a.scheduler)
    if a.study == "all":
        from .paper_scenario import format_table, run_paper_scenario

        # the quick set runs the scenario for 2 s: every figure and file, not the published numbers
        res = run_paper_scenario(figures_out, a.fmu_dir, stop=2.0 if a.quick else 10.0, progress=_PROGRESS,
                                 save_runs=False)
        print(format_table(res))
    print(f"{a.study}: {time.perf_counter() - t0:.0f} s on {n_workers} workers; wrote {len(written)} files to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
