"""The paper's closed loop through both FMUs, with its figures.

``python -m plate_studies.paper_scenario`` builds ``dist/ElasticPlate.fmu`` and
``dist/PlateController.fmu`` (if they are not up to date) and runs four loops on the
paper's undamped plate from the paper's initial state:

* the open loop: ``control_enabled = false`` (the observer runs, the loads are zero);
* the paper's design (``collocated = false``) at the paper's gains, ``delta = 5``,
  observer gains ``5``;
* the collocated design (``docs/collocated.md``, the default) at the paper's gains;
* the collocated design at ``delta = 1``, and the same from the paper's state without its
  part the plate grid does not resolve (the plate's ``ic_filter = true``,
  ``docs/plate_initial_state.md``);

and, with ``--damping D > 0``, a fifth: the paper's design on a plate with Kelvin-Voigt
damping D. Each runs 10 s at a 1 ms communication step with :mod:`cosim.master`; the
paper's figures (PNG, drawn from the collocated run at the paper's gains) and the
recorded results (``.npz``) go to ``results/paper/``.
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
from verification.decay import DecayFit, fit_decay_rate
from cosim.master import CosimResult, run_cosimulation

__all__ = ["ScenarioResult", "designed_energy_rate", "run_loop", "run_paper_scenario", "main"]

#: The repository root (this module is ``plate_studies/paper_scenario.py``).
REPO = Path(__file__).resolve().parents[1]


def designed_energy_rate(params: PlateParameters, delta: Sequence[float], l: Sequence[float]) -> float:
    """Energy decay rate the design promises: ``2 min(delta_i, l1/sqrt(eps), l2/sqrt(mu1), l3/sqrt(mu2))``.

    The state decays like the slowest of the assigned target rates (``X' = E1 X``)
    and of the observer's ``X~`` rates; the energy is quadratic in the state.
    """
    obs = (l[0] / math.sqrt(params.eps), l[1] / math.sqrt(params.mu1), l[2] / math.sqrt(params.mu2))
    return 2.0 * min(*delta, *obs)


@dataclass
class ScenarioResult:
    """What :func:`run_paper_scenario` produced.

    Attributes
    ----------
    runs : dict of CosimResult
        ``"open_loop"`` (control off), ``"paper_design"`` (the paper's design),
        ``"collocated"`` (the collocated design, same gains), ``"collocated_delta1"``
        (``delta = 1``), ``"collocated_delta1_filtered"`` (the same with the plate's
        ``ic_filter``), all on the paper's undamped plate, and with damping
        ``"paper_design_damped"`` (Kelvin-Voigt damping in the plant).
    fits : dict of DecayFit
        Energy decay of the closed loops, fitted on ``[3.5 sqrt(eps), 8]`` s.
    designed_rate : float
        The energy rate the design promises at the scenario's gains
        (:func:`designed_energy_rate`); ``designed_rates`` has it for every closed loop.
    figures : dict
        Figure name to PNG path.
    """

    runs: dict[str, CosimResult]
    fits: dict[str, DecayFit]
    designed_rate: float
    figures: dict[str, Path] = field(default_factory=dict)
    designed_rates: dict[str, float] = field(default_factory=dict)

    def summary(self) -> dict:
        ratio = {n: float(r["energy"][-1] / r["energy"][0]) for n, r in self.runs.items()}
        return {
            "energy_ratio_end_over_start": ratio,
            "fitted_energy_rate": {n: f.rate for n, f in self.fits.items()},
            "fit_windows": {n: [f.t_start, f.t_end] for n, f in self.fits.items()},
            "designed_energy_rate": self.designed_rate,
            "designed_energy_rates": self.designed_rates,
            "figures": {k: str(v) for k, v in self.figures.items()},
        }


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
) -> ScenarioResult:
    """Build the FMUs, run the open loop and the closed loops, write figures and results.

    Parameters
    ----------
    out_dir : path
        Where the PNG figures, one ``<run>.npz`` per run and ``summary.json`` go.
    fmu_dir : path
        Where the FMUs are built (only what changed is rebuilt).
    stop, step : float
        Final time and communication step [s].
    delta, l : sequence of 3 floats
        Target decay rates and observer gains (the paper: 5 and 5).
    damping : float
        If > 0, a fifth run: the paper's design on a plate with this Kelvin-Voigt damping
        (the paper's plate has none; the paper's design converges only with it, see the README).
    show_plot : bool
        Also open the figures in a window (needs a display).
    progress : bool, optional
        Progress bar; default: when stderr is a terminal.
    """
    from fmu_build import build

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fmus = build(fmu_dir)
    params = PlateParameters()
    paper = {"collocated": False}
    one = (1.0, 1.0, 1.0)
    plan = {  # name: (delta, controller start values, plant start values)
        "paper_design": (delta, paper, {}),
        "collocated": (delta, {"collocated": True}, {}),
        "collocated_delta1": (one, {"collocated": True}, {}),
        "collocated_delta1_filtered": (one, {"collocated": True}, {"ic_filter": True}),
    }
    if damping > 0:
        plan["paper_design_damped"] = (delta, paper, {"damping": damping})
    kw = dict(stop=stop, step=step, progress=progress)
    runs = {"open_loop": run_loop(fmus, delta, l, control_enabled=False, controller=paper, **kw)}
    for name, (d, ctrl, plant) in plan.items():
        runs[name] = run_loop(fmus, d, l, controller=ctrl, plant=plant, **kw)
    for name, res in runs.items():
        res.save(out / f"{name}.npz")
    designed = {name: designed_energy_rate(params, d, l) for name, (d, _, _) in plan.items()}
    # after 3.5 sqrt(eps) the observer has converged and the target state vanished; a shorter
    # run (a smoke test) fits its second half
    t_fit, t_end = (3.5 * math.sqrt(params.eps), FIT_END) if stop > FIT_END else (stop / 2, stop)
    fits = {name: fit_decay_rate(res.time, res["energy"], t_start=t_fit, t_end=t_end,
                                 floor=res["energy"][0] * 1e-13)
            for name, res in runs.items() if name != "open_loop"}
    figs = _draw(runs, fits, designed, params.L, stop, delta, l, damping, out)
    res = ScenarioResult(runs=runs, fits=fits, designed_rate=designed["collocated"], figures=figs,
                         designed_rates=designed)
    (out / "summary.json").write_text(json.dumps(
        {**res.summary(), "delta": list(delta), "l": list(l), "damping": damping}, indent=1))
    if show_plot:  # pragma: no cover - interactive
        import matplotlib.pyplot as plt
        import matplotlib.image as mpimg

        for p in figs.values():
            plt.figure()
            plt.imshow(mpimg.imread(p))
            plt.axis("off")
        plt.show()
    return res


def _draw(runs: dict[str, CosimResult], fits: dict[str, DecayFit], designed: dict[str, float], L: float,
          stop: float, delta: Sequence[float], l: Sequence[float], damping: float, out: Path) -> dict[str, Path]:
    """The scenario's figures; the field, error and load figures show the collocated run."""
    snap = [0.0, 0.5, 1.0, 2.0, 4.0, stop]
    figs: dict[str, Path] = {}
    figs["open_loop"] = figures.edge_map(
        runs["open_loop"], ["w", "alpha", "beta"], [r"$w(t,0,y)$", r"$\alpha(t,0,y)$", r"$\beta(t,0,y)$"], L,
        "Open loop (U = 0): free-edge response", out / "open_loop.png", symlog=False)
    closed = runs["collocated"]
    tag = f"collocated design, delta = {tuple(delta)}"
    for name in ("w", "alpha", "beta"):
        figs[f"closed_{name}"] = figures.field_snapshots(
            closed, name, L, snap,
            f"${figures.FIELD_LABELS[name]}(t,x,y)$ under output feedback ({tag}; red: actuated edge x = 1)",
            out / f"closed_{name}.png")
    figs["observer_errors"] = figures.observer_errors(
        closed, L, out / "observer_errors.png", f"Observer errors ({tag}): plant field minus estimate")
    figs["controls"] = figures.controls(closed, L, out / "controls.png",
                                        f"Output-feedback boundary loads at x = 1 ({tag})")
    labels = {"open_loop": "open loop", "paper_design": "paper's design",
              "collocated": "collocated design", "collocated_delta1": "collocated design, delta = 1",
              "collocated_delta1_filtered": "collocated design, delta = 1, ic_filter",
              "paper_design_damped": f"paper's design, plate damping {damping:g}"}
    E0 = {n: float(np.interp(fits[n].t_start, r.time, r["energy"])) for n, r in runs.items() if n in fits}
    figs["energy"] = figures.energy(
        [(labels[n], r.time, r["energy"]) for n, r in runs.items()],
        [(labels[n], fits[n], E0[n]) for n in fits],
        [(f"design ({labels[n]})", designed[n], fits[n].t_start, E0[n])
         for n in ("collocated", "collocated_delta1_filtered")],
        out / "energy.png", f"Energy on the undamped plate, gains delta = {tuple(delta)}, l = {tuple(l)}")
    return figs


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
    ap.add_argument("--show", action="store_true", help="show the figures")
    a = ap.parse_args(argv)
    res = run_paper_scenario(a.out, a.fmu_dir, a.stop, a.step, a.delta, a.gains, damping=a.damping,
                             show_plot=a.show)
    print(json.dumps(res.summary(), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
