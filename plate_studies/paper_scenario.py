"""The paper's closed loop through both FMUs, with its figures and a short table.

``python -m plate_studies.paper_scenario`` builds ``dist/ElasticPlate.fmu`` and
``dist/PlateController.fmu`` (if they are not up to date) and runs, on the paper's
undamped plate, 10 s at a 1 ms communication step with :mod:`cosim.master`
(:data:`RUNS`, ``docs/main_job.md``):

* ``collocated``: the collocated design (``docs/collocated.md``, the default) at the
  paper's gains ``delta = l = 5`` from the paper's state filtered to what the plate grid
  resolves (``ic_filter = true``, ``docs/plate_initial_state.md``): the default run, the
  one the figures show;
* ``collocated_delta1``: the same at ``delta = 1``;
* ``collocated_raw``: the default run from the raw paper state (``ic_filter = false``),
  whose grid-scale floor stays visible;
* ``paper_design``: the paper's design (``collocated = false``) at the paper's gains;
* ``open_loop``: ``control_enabled = false`` (the observer runs, the loads are zero);

and, with ``--damping D > 0``, the paper's design on a plate with Kelvin-Voigt damping D.
It prints one row per run (stdout, at most 30 lines): the design, delta, l, the initial
state, E(T)/E(0) of ``energy`` (Omega_a) and of ``energy_physical`` (the mechanical
energy), the fitted and the designed energy rate; then the paths it wrote. ``--json``
prints the summary as JSON instead. Progress bars go to stderr. Figures (PNG), the
recorded results (``.npz``), ``summary.json`` and ``manifest.json``
(:mod:`plate_studies.manifest`) go to ``results/paper/``.
"""
from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from fmu_common import PlateParameters

from . import figures
from .manifest import write_manifest
from verification.decay import DecayFit, fit_decay_rate
from cosim.master import CosimResult, run_cosimulation

__all__ = ["INITIAL_STATES", "RunSpec", "RUNS", "DAMPED_RUN", "ScenarioResult", "designed_energy_rate", "run_loop",
           "early_fit_window", "EARLY_FLOOR", "run_paper_scenario", "format_table", "main"]

#: The repository root (this module is ``plate_studies/paper_scenario.py``).
REPO = Path(__file__).resolve().parents[1]


def designed_energy_rate(delta: Sequence[float]) -> float:
    """Energy decay rate the loop can reach: ``2 min(delta_i)``.

    The target system decays like its slowest assigned rate (``X' = E1 X``) and the
    energy is quadratic in the state. The observer gains ``l1..l3`` set no cap: ``X``,
    the free-edge state, is measured and the laws use it; ``L1..L3`` act only on the
    estimate ``Xh``, which reaches no load (``docs/observer.md``, section 8;
    ``docs/main_job.md``, section 2: ``l = 5`` and ``l = 20`` give bit-identical plant
    energies in both designs).
    """
    d = [float(v) for v in delta]
    if not d or not all(math.isfinite(v) and v > 0 for v in d):
        raise ValueError(f"delta = {delta!r} must be one or more finite rates > 0")
    return 2.0 * min(d)


#: The initial states a run can start from, as the plate's start values (both flags always given,
#: so that a run means the same whatever the FMU's defaults).
INITIAL_STATES = {
    "paper raw": {"ic_smooth": False, "ic_filter": False},
    "paper filtered": {"ic_smooth": False, "ic_filter": True},
    "smooth": {"ic_smooth": True, "ic_filter": True},
}


@dataclass(frozen=True)
class RunSpec:
    """One run of the scenario.

    Parameters
    ----------
    name : str
        File stem of its results and key in :class:`ScenarioResult`.
    label : str
        Legend text.
    design : {"collocated", "paper"}
        The controller design (``collocated`` start value).
    delta : float or None
        Assigned rate (all three); None: the scenario's ``--delta``.
    initial : str
        A key of :data:`INITIAL_STATES`.
    control : bool
        False: the open loop (the loads are zero; its growth is fitted on the mechanical energy).
    damping : bool
        True: the plate gets the scenario's Kelvin-Voigt damping.
    """

    name: str
    label: str
    design: str = "collocated"
    delta: float | None = None
    initial: str = "paper filtered"
    control: bool = True
    damping: bool = False

    def __post_init__(self) -> None:
        if self.design not in ("collocated", "paper"):
            raise ValueError(f"design = {self.design!r} must be 'collocated' or 'paper'")
        if self.initial not in INITIAL_STATES:
            raise ValueError(f"initial = {self.initial!r} must be one of {sorted(INITIAL_STATES)}")
        if self.delta is not None and not (math.isfinite(self.delta) and self.delta > 0):
            raise ValueError(f"delta = {self.delta!r} must be None or a finite rate > 0")

    def deltas(self, default: Sequence[float]) -> tuple[float, float, float]:
        """The run's ``(delta1, delta2, delta3)``."""
        return tuple(default) if self.delta is None else (self.delta,) * 3

    @property
    def energy_fitted(self) -> str:
        """The output whose rate is fitted: the open loop's mechanical energy, else Omega_a."""
        return "energy" if self.control else "energy_physical"


#: The scenario's runs, the default (the figures' run) first (module docstring).
RUNS = (
    RunSpec("collocated", "collocated design"),
    RunSpec("collocated_delta1", "collocated design, delta = 1", delta=1.0),
    RunSpec("collocated_raw", "collocated design, raw paper state", initial="paper raw"),
    RunSpec("paper_design", "paper's design", design="paper"),
    RunSpec("open_loop", "open loop", control=False),
)
#: The run ``--damping`` adds.
DAMPED_RUN = RunSpec("paper_design_damped", "paper's design, damped plate", design="paper", damping=True)


@dataclass
class ScenarioResult:
    """What :func:`run_paper_scenario` produced.

    Attributes
    ----------
    runs : dict of CosimResult
        One per :class:`RunSpec` name (:data:`RUNS`, and ``"paper_design_damped"`` with damping).
    specs : dict of RunSpec
        The runs' descriptions.
    fits : dict of DecayFit
        Fitted energy rates (positive = decay): the closed loops on ``energy`` over
        ``[3.5 sqrt(eps), 8]`` s, the open loop on ``energy_physical`` over the whole run.
    designed_rate : float
        :func:`designed_energy_rate` of the default run; ``designed_rates`` per closed loop.
    delta, l : tuple of float
        The scenario's gains (``--delta``, ``--gains``).
    figures : dict
        Figure name to PNG path; ``files`` every file written.
    early_fits : dict of DecayFit or None
        The closed loops' Omega_a rate before the floor (:func:`early_fit_window`, until
        E/E(0) < :data:`EARLY_FLOOR`); None where too few samples lie above it.
    """

    runs: dict[str, CosimResult]
    specs: dict[str, RunSpec]
    fits: dict[str, DecayFit]
    designed_rate: float
    delta: tuple[float, ...]
    l: tuple[float, ...]
    figures: dict[str, Path] = field(default_factory=dict)
    designed_rates: dict[str, float] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)
    early_fits: dict[str, DecayFit | None] = field(default_factory=dict)

    def ratio(self, name: str, output: str) -> float:
        """``output(T)/output(0)`` of run ``name`` (``output``: ``energy`` or ``energy_physical``)."""
        e = self.runs[name][output]
        return float(e[-1] / e[0])

    def rows(self) -> list[dict]:
        """One dict per run: the columns of :func:`format_table`."""
        out = []
        for name, spec in self.specs.items():
            fit, early = self.fits.get(name), self.early_fits.get(name)
            out.append({
                "run": name, "design": "open loop" if not spec.control else spec.design,
                "delta": spec.deltas(self.delta)[0], "l": self.l[0], "initial_state": spec.initial,
                "energy_ratio": self.ratio(name, "energy"),
                "energy_physical_ratio": self.ratio(name, "energy_physical"),
                "fitted_rate": fit.rate if fit is not None else float("nan"),
                "fitted_on": spec.energy_fitted,
                "fit_window": [fit.t_start, fit.t_end] if fit is not None else None,
                "rate_before_floor": early.rate if early is not None else None,
                "before_floor_window": [early.t_start, early.t_end] if early is not None else None,
                "designed_rate": self.designed_rates.get(name)})
        return out

    def summary(self, base: Path | None = None) -> dict:
        """The rows and settings as JSON values; paths relative to ``base`` when given (a published summary
        names no machine's folders)."""
        def rel(p: Path) -> str:
            return str(p.relative_to(base) if base is not None else p)

        return {"rows": self.rows(), "designed_energy_rate": self.designed_rate,
                "delta": list(self.delta), "l": list(self.l),
                "figures": {k: rel(v) for k, v in self.figures.items()},
                "files": [rel(p) for p in self.files]}


def run_loop(
    fmus: dict[str, Path],
    delta: Sequence[float] = (5.0, 5.0, 5.0),
    l: Sequence[float] = (5.0, 5.0, 5.0),
    control_enabled: bool = True,
    stop: float = 10.0,
    step: float = 1e-3,
    record_every: int = 10,
    plant: dict | None = None,
    controller: dict | None = None,
    progress: bool | None = None,
    ordering: str = "gauss-seidel",
    record: Sequence[str] | None = None,
) -> CosimResult:
    """One run of the plate and the controller FMUs through :func:`run_cosimulation`.

    ``plant`` and ``controller`` are further start values (e.g. ``{"ic_smooth": True}``,
    ``{"collocated": False}``); ``delta``, ``l``, ``control_enabled`` set the controller's.
    """
    ctrl = {"delta1": delta[0], "delta2": delta[1], "delta3": delta[2],
            "l1": l[0], "l2": l[1], "l3": l[2], "control_enabled": bool(control_enabled)}
    ctrl.update(controller or {})
    return run_cosimulation(fmus["ElasticPlate"], fmus["PlateController"], stop=stop, step=step,
                            plant_start_values=plant or {}, controller_start_values=ctrl,
                            record=record, record_every=record_every, ordering=ordering, progress=progress)


#: Energy fit window of the scenario and of the robustness benchmark: after the observer has
#: converged and the target's transport part vanished (3.5 sqrt(eps), docs/collocated.md), before
#: the plate's grid-scale floor (docs/plate_initial_state.md).
FIT_END = 8.0
#: The rate before the floor (the "before floor" column, and the studies' ``early_decay_rate``):
#: from 2 sqrt(eps) + 0.5 s (the observer has settled, docs/oracles.md section 2) until E/E(0) first
#: falls below EARLY_FLOOR, 30 times above the filtered paper state's floor of about 3e-6
#: (docs/plate_initial_state.md), or FIT_END; a delta = 5 run reaches that floor before 3.5 sqrt(eps).
EARLY_FIT_OFFSET = 0.5
EARLY_FLOOR = 1e-4


def early_fit_window(params: PlateParameters) -> tuple[float, float]:
    """``(2 sqrt(eps) + EARLY_FIT_OFFSET, FIT_END)``: the window of the rate before the floor."""
    return 2.0 * math.sqrt(params.eps) + EARLY_FIT_OFFSET, FIT_END


def run_paper_scenario(
    out_dir: str | Path = REPO / "results" / "paper",
    fmu_dir: str | Path = REPO / "dist",
    stop: float = 10.0,
    step: float = 1e-3,
    delta: Sequence[float] = (5.0, 5.0, 5.0),
    l: Sequence[float] = (5.0, 5.0, 5.0),
    damping: float = 0.0,
    show_plot: bool = False,
    progress: bool | None = None,
    save_runs: bool = True,
) -> ScenarioResult:
    """Build the FMUs, run :data:`RUNS`, write figures, results, summary and manifest.

    Parameters
    ----------
    out_dir : path
        Where the PNG figures, one ``<run>.npz`` per run, ``summary.json`` and
        ``manifest.json`` go.
    fmu_dir : path
        Where the FMUs are built (only what changed is rebuilt).
    stop, step : float
        Final time and communication step [s].
    delta, l : sequence of 3 floats
        Target decay rates and observer gains of the runs at the paper's gains (the paper: 5 and 5).
    damping : float
        If > 0, one more run: the paper's design on a plate with this Kelvin-Voigt damping.
    show_plot : bool
        Also open the figures in a window (needs a display).
    progress : bool, optional
        Progress bars on stderr; default: when stderr is a terminal.
    save_runs : bool
        Write every recorded variable to ``<run>.npz`` (the published ``docs/figures/`` has none).
    """
    from fmu_build import build

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fmus = build(fmu_dir, quiet=True)
    params = PlateParameters()
    delta, l = tuple(float(v) for v in delta), tuple(float(v) for v in l)
    specs = {s.name: s for s in RUNS + ((DAMPED_RUN,) if damping > 0 else ())}
    runs: dict[str, CosimResult] = {}
    for name, spec in specs.items():
        plant = {**INITIAL_STATES[spec.initial], "damping": damping if spec.damping else 0.0}
        runs[name] = run_loop(fmus, spec.deltas(delta), l, control_enabled=spec.control, stop=stop, step=step,
                              plant=plant, controller={"collocated": spec.design == "collocated"},
                              progress=progress)
    files = [res.save(out / f"{name}.npz") for name, res in runs.items()] if save_runs else []
    designed = {n: designed_energy_rate(s.deltas(delta)) for n, s in specs.items() if s.control}
    fits = {n: _fit(runs[n], s, params, stop) for n, s in specs.items()}
    early = {n: _early_fit(runs[n], params) for n, s in specs.items() if s.control}
    figs = _draw(runs, specs, fits, designed, params.L, stop, delta, l, out)
    res = ScenarioResult(runs=runs, specs=specs, fits=fits, designed_rate=designed[RUNS[0].name], delta=delta,
                         l=l, figures=figs, designed_rates=designed, early_fits=early)
    res.files = [*files, *figs.values(), out / "summary.json", out / "manifest.json"]
    (out / "summary.json").write_text(json.dumps({**res.summary(base=out), "stop": stop, "step": step,
                                                  "damping": damping}, indent=1))
    write_manifest(out, fmus, command="python -m plate_studies.paper_scenario", stop=stop, step=step,
                   delta=list(delta), l=list(l), damping=damping)
    if show_plot:  # pragma: no cover - interactive
        import matplotlib.pyplot as plt
        import matplotlib.image as mpimg

        for p in figs.values():
            plt.figure()
            plt.imshow(mpimg.imread(p))
            plt.axis("off")
        plt.show()
    return res


def _fit(res: CosimResult, spec: RunSpec, params: PlateParameters, stop: float) -> DecayFit:
    """A run's energy rate: a closed loop's Omega_a on ``[3.5 sqrt(eps), FIT_END]``, the open loop's
    mechanical energy over the whole run (Omega_a swings as energy moves between fields,
    docs/main_job.md section 1); a run shorter than ``FIT_END`` (a smoke test) fits its second half."""
    E = res[spec.energy_fitted]
    if not spec.control:
        return fit_decay_rate(res.time, E, t_start=0.0)
    # after 3.5 sqrt(eps) the target's transport part has vanished (docs/collocated.md)
    t0, t1 = (3.5 * math.sqrt(params.eps), FIT_END) if stop > FIT_END else (stop / 2, stop)
    return fit_decay_rate(res.time, E, t_start=t0, t_end=t1, floor=E[0] * 1e-13)


def _early_fit(res: CosimResult, params: PlateParameters) -> DecayFit | None:
    """A closed loop's Omega_a rate before the floor (:func:`early_fit_window`, :data:`EARLY_FLOOR`);
    None when the run is too short or leaves too few samples above the floor."""
    E = res["energy"]
    t0, t1 = early_fit_window(params)
    try:
        return fit_decay_rate(res.time, E, t_start=t0, t_end=t1, floor=E[0] * EARLY_FLOOR)
    except ValueError:
        return None


def _draw(runs: dict[str, CosimResult], specs: dict[str, RunSpec], fits: dict[str, DecayFit],
          designed: dict[str, float], L: float, stop: float, delta: Sequence[float], l: Sequence[float],
          out: Path) -> dict[str, Path]:
    """The scenario's figures; the field, error and load figures show the default run (``RUNS[0]``)."""
    snap = [0.0, 0.5, 1.0, 2.0, 4.0, stop]
    figs: dict[str, Path] = {}
    figs["open_loop"] = figures.edge_map(
        runs["open_loop"], ["w", "alpha", "beta"], [r"$w(t,0,y)$", r"$\alpha(t,0,y)$", r"$\beta(t,0,y)$"], L,
        "Open loop (U = 0): free-edge response", out / "open_loop.png", symlog=False)
    closed = runs[RUNS[0].name]
    tag = f"collocated design, delta = {tuple(delta)}, filtered paper state"
    for name in ("w", "alpha", "beta"):
        figs[f"closed_{name}"] = figures.field_snapshots(
            closed, name, L, snap,
            f"${figures.FIELD_LABELS[name]}(t,x,y)$ under output feedback ({tag}; red: actuated edge x = 1)",
            out / f"closed_{name}.png")
    figs["observer_errors"] = figures.observer_errors(
        closed, L, out / "observer_errors.png", f"Observer errors ({tag}): plant field minus estimate")
    figs["controls"] = figures.controls(closed, L, out / "controls.png",
                                        f"Output-feedback boundary loads at x = 1 ({tag})")
    curves = [(f"{s.label}: {_ENERGY_NAME['energy']}", runs[n].time, runs[n]["energy"]) for n, s in specs.items()]
    curves.append((f"open loop: {_ENERGY_NAME['energy_physical']}", runs["open_loop"].time,
                   runs["open_loop"]["energy_physical"]))
    start = {n: float(np.interp(f.t_start, runs[n].time, runs[n][specs[n].energy_fitted])) for n, f in fits.items()}
    figs["energy"] = figures.energy(
        curves, [(specs[n].label, f, start[n]) for n, f in fits.items()],
        [(f"design ({specs[n].label})", designed[n], fits[n].t_start, start[n]) for n in
         (RUNS[0].name, "collocated_delta1")],
        out / "energy.png", f"Energy on the undamped plate, gains delta = {tuple(delta)}, l = {tuple(l)}")
    return figs


#: How the table and the figure name the two energies.
_ENERGY_NAME = {"energy": "Omega_a", "energy_physical": "mechanical"}


def format_table(res: ScenarioResult) -> str:
    """The scenario as a short text table: one row per run, then the paths written."""
    T = f"{res.runs[RUNS[0].name].time[-1]:g}"
    head = (f"{'run':<20} {'design':<10} {'delta':>5} {'l':>4} {'initial state':<14} "
            f"{'E(' + T + ')/E(0) Omega_a':>19} {'mechanical':>10} {'rate [1/s] (fitted on)':>24} "
            f"{'before floor':>12} {'designed':>8}")
    lines = [head, "-" * len(head)]
    for r in res.rows():
        designed = "" if r["designed_rate"] is None else f"{r['designed_rate']:.2f}"
        rate = f"{r['fitted_rate']:.3g} ({_ENERGY_NAME[r['fitted_on']]})"
        before = "" if r["rate_before_floor"] is None else f"{r['rate_before_floor']:.3g}"
        lines.append(f"{r['run']:<20} {r['design']:<10} {r['delta']:>5g} {r['l']:>4g} {r['initial_state']:<14} "
                     f"{r['energy_ratio']:>19.3g} {r['energy_physical_ratio']:>10.4g} {rate:>24} {before:>12} "
                     f"{designed:>8}")
    def windows(control: bool) -> str:
        return ", ".join(sorted({f"[{f.t_start:.2f}, {f.t_end:.2f}] s" for n, f in res.fits.items()
                                 if res.specs[n].control == control}))

    t0, t1 = early_fit_window(PlateParameters())
    lines.append(f"E ratios: energy (Omega_a) and energy_physical (mechanical); rate: fitted energy decay rate "
                 f"(negative = growth), closed loops on {windows(True)}, open loop on {windows(False)}; "
                 f"before floor: Omega_a from {t0:.2f} s until E/E(0) < {EARLY_FLOOR:g} (at most {t1:g} s)")
    folders = sorted({str(p.parent) for p in res.files})
    lines.append(f"wrote {len(res.files)} files to {', '.join(folders)}: "
                 + ", ".join(sorted(p.name for p in res.files if p.suffix != ".npz"))
                 + (", <run>.npz" if any(p.suffix == ".npz" for p in res.files) else ""))
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(REPO / "results" / "paper"), help="output folder")
    ap.add_argument("--fmu-dir", default=str(REPO / "dist"), help="FMU build folder")
    ap.add_argument("--stop", type=float, default=10.0)
    ap.add_argument("--step", type=float, default=1e-3)
    ap.add_argument("--delta", type=float, nargs=3, default=(5.0, 5.0, 5.0))
    ap.add_argument("--gains", type=float, nargs=3, default=(5.0, 5.0, 5.0), help="observer gains l1 l2 l3")
    ap.add_argument("--damping", type=float, default=0.0,
                    help="if > 0, add a run of the paper's design on a plate with this Kelvin-Voigt damping")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON instead of the table")
    ap.add_argument("--show", action="store_true", help="show the figures")
    a = ap.parse_args(argv)
    res = run_paper_scenario(a.out, a.fmu_dir, a.stop, a.step, a.delta, a.gains, damping=a.damping,
                             show_plot=a.show)
    print(json.dumps(res.summary(), indent=1) if a.json else format_table(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
