"""The paper's closed loop through both FMUs, with its figures.

``python -m cosim.paper_scenario`` builds ``dist/ElasticPlate.fmu`` and
``dist/PlateController.fmu`` (if they are not up to date), runs

* the open loop: ``control_enabled = false`` (the observer runs, the loads are zero), and
* the closed loop: the paper's parameters, ``delta = 5``, observer gains ``5``, and
* the same closed loop on a plate with a little Kelvin-Voigt damping (``1e-3``),

for 10 s at a 1 ms communication step with :mod:`cosim.master`, and writes the
paper's figures (PNG) and the recorded results (``.npz``) to ``results/paper/``.
"""
from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from fmu_plate import PlateParameters

from . import figures
from fmu_controller.decay import DecayFit, fit_decay_rate
from .master import CosimResult, run_cosimulation

__all__ = ["ScenarioResult", "designed_energy_rate", "run_loop", "run_paper_scenario", "main"]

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
        ``"open_loop"`` (control off), ``"closed_loop"`` (the paper's undamped
        plate) and ``"closed_loop_damped"`` (Kelvin-Voigt damping in the plant).
    fits : dict of DecayFit
        Energy decay of the closed loops, fitted after ``3.5 sqrt(eps)``.
    designed_rate : float
        The energy rate the design promises (:func:`designed_energy_rate`).
    figures : dict
        Figure name to PNG path.
    """

    runs: dict[str, CosimResult]
    fits: dict[str, DecayFit]
    designed_rate: float
    figures: dict[str, Path] = field(default_factory=dict)

    def summary(self) -> dict:
        ratio = {n: float(r["energy"][-1] / r["energy"][0]) for n, r in self.runs.items()}
        return {
            "energy_ratio_end_over_start": ratio,
            "fitted_energy_rate": {n: f.rate for n, f in self.fits.items()},
            "fit_windows": {n: [f.t_start, f.t_end] for n, f in self.fits.items()},
            "designed_energy_rate": self.designed_rate,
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
) -> CosimResult:
    """One run of the plate and the controller FMUs through :func:`run_cosimulation`."""
    ctrl = {"delta1": delta[0], "delta2": delta[1], "delta3": delta[2],
            "l1": l[0], "l2": l[1], "l3": l[2], "control_enabled": bool(control_enabled)}
    ctrl.update(controller or {})
    return run_cosimulation(fmus["ElasticPlate"], fmus["PlateController"], stop=stop, step=step,
                            plant_start_values=plant or {}, controller_start_values=ctrl,
                            record_every=record_every, progress=progress)


def run_paper_scenario(
    out_dir: str | Path = REPO / "results" / "paper",
    fmu_dir: str | Path = REPO / "dist",
    stop: float = 10.0,
    step: float = 1e-3,
    delta: Sequence[float] = (5.0, 5.0, 5.0),
    l: Sequence[float] = (5.0, 5.0, 5.0),
    damping: float = 1e-3,
    show_plot: bool = False,
    progress: bool | None = None,
) -> ScenarioResult:
    """Build the FMUs, run the open and the closed loop, write figures and results.

    Parameters
    ----------
    out_dir : path
        Where the PNG figures, ``open_loop.npz``, ``closed_loop.npz`` and
        ``summary.json`` go.
    fmu_dir : path
        Where the FMUs are built (only what changed is rebuilt).
    stop, step : float
        Final time and communication step [s].
    delta, l : sequence of 3 floats
        Target decay rates and observer gains (the paper: 5 and 5).
    damping : float
        Kelvin-Voigt damping of the plant in the third run (the paper's plate
        has none; without it the loop does not converge, see the README).
    show_plot : bool
        Also open the figures in a window (needs a display).
    progress : bool, optional
        Progress bar; default: when stderr is a terminal.
    """
    import build_fmus  # top-level module of this repository

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fmus = build_fmus.build(fmu_dir)
    params = PlateParameters()
    runs = {
        "open_loop": run_loop(fmus, delta, l, control_enabled=False, stop=stop, step=step, progress=progress),
        "closed_loop": run_loop(fmus, delta, l, stop=stop, step=step, progress=progress),
        "closed_loop_damped": run_loop(fmus, delta, l, stop=stop, step=step, progress=progress,
                                       plant={"damping": damping}),
    }
    for name, res in runs.items():
        res.save(out / f"{name}.npz")
    closed = runs["closed_loop_damped"]
    # after 3.5 sqrt(eps) the observer has converged and the target state vanished (NOTES 5);
    # a shorter run (a smoke test) fits its second half
    t_fit = min(3.5 * math.sqrt(params.eps), stop / 2)
    fits = {name: fit_decay_rate(res.time, res["energy"], t_start=t_fit, floor=res["energy"][0] * 1e-13)
            for name, res in runs.items() if name != "open_loop"}
    designed = designed_energy_rate(params, delta, l)
    L = params.L
    snap = [0.0, 0.5, 1.0, 2.0, 4.0, stop]
    figs: dict[str, Path] = {}
    figs["open_loop"] = figures.edge_map(
        runs["open_loop"], ["w", "alpha", "beta"], [r"$w(t,0,y)$", r"$\alpha(t,0,y)$", r"$\beta(t,0,y)$"], L,
        "Open loop (U = 0): free-edge response", out / "open_loop.png", symlog=False)
    tag = f"damping {damping:g}"
    for name in ("w", "alpha", "beta"):
        figs[f"closed_{name}"] = figures.field_snapshots(
            closed, name, L, snap,
            f"${figures.FIELD_LABELS[name]}(t,x,y)$ under output feedback ({tag}; red: actuated edge x = 1)",
            out / f"closed_{name}.png")
    figs["observer_errors"] = figures.observer_errors(
        closed, L, out / "observer_errors.png", f"Observer errors ({tag}): plant field minus estimate")
    figs["controls"] = figures.controls(closed, L, out / "controls.png",
                                        f"Output-feedback boundary loads at x = 1 ({tag})")
    labels = {"open_loop": "open loop", "closed_loop": "closed loop, undamped plate (the paper's)",
              "closed_loop_damped": f"closed loop, {tag}"}
    E0 = {n: float(np.interp(fits[n].t_start, r.time, r["energy"])) for n, r in runs.items() if n in fits}
    figs["energy"] = figures.energy(
        [(labels[n], r.time, r["energy"]) for n, r in runs.items()],
        [(labels[n], fits[n], E0[n]) for n in fits],
        [("design", designed, fits["closed_loop_damped"].t_start, E0["closed_loop_damped"])],
        out / "energy.png", f"Energy, delta = {tuple(delta)}, observer gains = {tuple(l)}")
    res = ScenarioResult(runs=runs, fits=fits, designed_rate=designed, figures=figs)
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


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(REPO / "results" / "paper"), help="output folder")
    ap.add_argument("--fmu-dir", default=str(REPO / "dist"), help="FMU build folder")
    ap.add_argument("--stop", type=float, default=10.0)
    ap.add_argument("--step", type=float, default=1e-3)
    ap.add_argument("--delta", type=float, nargs=3, default=(5.0, 5.0, 5.0))
    ap.add_argument("--gains", type=float, nargs=3, default=(5.0, 5.0, 5.0), help="observer gains l1 l2 l3")
    ap.add_argument("--damping", type=float, default=1e-3, help="plant damping of the damped closed loop")
    ap.add_argument("--show", action="store_true", help="show the figures")
    a = ap.parse_args(argv)
    res = run_paper_scenario(a.out, a.fmu_dir, a.stop, a.step, a.delta, a.gains, damping=a.damping,
                             show_plot=a.show)
    print(json.dumps(res.summary(), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
