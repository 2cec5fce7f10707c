"""Finite-time estimation, output-feedback decay, variants, robustness and speed of the observer.

Plant: the modal Riemann simulator (``verification.modal_sim.RiemannPlant``,
physical inputs, exact zero-order-hold stepping), from the paper's initial
values (docs/model.md, section 2.1). Unless ``plant_nx`` says otherwise it uses the
observer's grid and differences, so the observer error obeys the discretized
error system; the ``plant_nx = 200`` cases show what a finer plant does.

Cases (``"kind"``):

* ``observer``: open loop, observer from zero, l = (5, 5, 5). ``designed`` /
  ``fitted``: decay rates of X~ (``L_i lambda_i``); ``t_settle``: time after
  which the Z/Y error stays below 1e-3 of its initial size (NaN: never);
  ``err_2`` / ``err_25``: the error at 2 and 2.5 sqrt(eps). ``variant``:
  ``corrected`` (the design of docs/observer.md), ``no_alpha`` (kernels without
  the alpha~(1) term), ``paper`` (the paper's h1, h2), ``no_F13_F23`` (eq_hat
  as printed). Only ``corrected`` is meant to settle.
* ``output_feedback``: delta = (2, 2, 2), l = (20, 20, 20), closed in
  continuous time; ``fitted``: decay of each component of X_n from
  3.5 sqrt(eps). ``unequal_delta``: delta = (1, 2, 3). ``paper_gains``:
  delta = 5, l = 5, with ``expected = min(delta, L_i lambda_i)``.
  ``robustness``: observer and controller designed with theta and xi 10 % off.
  ``spectral_abscissa`` is the closed loop's largest eigenvalue real part,
  without the eigenvalues ``-L_i lambda_i`` of Xh (Xh feeds nothing: the law
  uses the measured X, so l does not enter the closed loop).

Usage::

    python benchmarks/observer.py            # readable tables
    python benchmarks/observer.py --json     # one JSON object {"cases": [...], "timings": {...}}
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fmu_controller.kernels import StateFeedbackDesign, feedback_gains  # noqa: E402
from verification.modal_sim import RiemannPlant, paper_initial_state  # noqa: E402
from fmu_controller.observer import ModalObserver  # noqa: E402
from verification.estimation import run_on_plant  # noqa: E402
from fmu_controller.observer_kernels import ObserverDesign, kernel_residuals, solve_observer_kernels  # noqa: E402
from fmu_controller.output_feedback import OutputFeedback  # noqa: E402
from fmu_controller.riemann import RiemannModel  # noqa: E402
from verification.decay import fit_decay_rate  # noqa: E402
from fmu_controller.state_feedback import StateFeedbackLaw  # noqa: E402
from fmu_common import PlateParameters  # noqa: E402
from verification.closed_loop import closed_loop as closed_loop_matrix, closed_loop_X  # noqa: E402

VARIANTS = {
    "corrected": {},
    "no_alpha": {"x1_condition": "no_alpha"},
    "paper": {"x1_condition": "paper"},
    "no_F13_F23": {"include_F13_F23": False},
}


def _r(v, k=5):
    return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else round(float(v), k)


def compatible_initial_state(model: RiemannModel, nx: int) -> np.ndarray:
    """The paper's profiles corrected by x^4, (1-x)^4 terms so that both boundary conditions hold (U = 0)."""
    x = np.linspace(0.0, 1.0, nx + 1)
    Z, Y, X = paper_initial_state_fields(x)
    Y = Y + np.outer(model.C @ Z[:, 0] + model.D @ X - Y[:, 0], (1 - x) ** 4)
    a1 = X[1] + np.trapezoid((Z[1] + Y[1]) / 2, x)        # r, s unchanged at the ends: exact enough
    Z1 = model.riemann_input(0.0, 0.0, 0.0, Y[:, -1], a1)
    Z = Z + np.outer(Z1 - Z[:, -1], x**4)
    return np.concatenate([Z[:, :nx].ravel(), Y[:, 1:].ravel(), X])


def paper_initial_state_fields(x):
    prof = 0.01 * np.sin(np.pi * x)
    return np.tile(prof, (3, 1)), np.tile(prof, (3, 1)), np.array([0.01, 0.02, 0.01])


def observer_case(params, n, variant, nx, plant_nx, dt, cache, initial="paper"):
    design = ObserverDesign(**VARIANTS[variant])
    obs = ModalObserver(params, n, design, nx=nx, cache_dir=cache)
    plant = RiemannPlant(RiemannModel(params, n), nx=plant_nx, input="physical")
    s0 = paper_initial_state(plant.model, plant_nx) if initial == "paper" else \
        compatible_initial_state(plant.model, plant_nx)
    se = math.sqrt(params.eps)
    run = run_on_plant(obs, plant, s0, 4.0 * se, dt, store_every=max(1, int(round(0.01 / dt))))
    return {
        "kind": "observer", "variant": variant, "n": n, "nx": nx, "plant_nx": plant_nx, "initial": initial,
        "l": list(design.l), "designed": [_r(v) for v in design.rates(params)],
        "fitted": [_r(v) for v in run.fitted_X_rates(1e-4)],
        "t_settle": _r(run.t_settle(1e-3), 4), "t_settle_over_sqrt_eps": _r(run.t_settle(1e-3) / se, 4),
        "err_2": _r(run.error_at(2.0 * se), 8), "err_25": _r(run.error_at(2.5 * se), 8),
        "max_err_after_25": _r(run.max_error_after(2.5 * se), 8),
        "kernel_nx": int(obs.kernels.x.size - 1), "dt": dt,
    }


def closed_loop(params_plant, params_design, n, delta, l, nx, plant_nx, cache, gcache, t_end=16.0, dt=0.02):
    obs = ModalObserver(params_design, n, ObserverDesign(l=(l, l, l)), nx=nx, cache_dir=cache)
    g = feedback_gains(params_design, n, StateFeedbackDesign(delta), dx=0.01, cache_dir=gcache)
    of = OutputFeedback.from_law(obs, StateFeedbackLaw(g, obs.x))
    plant = RiemannPlant(RiemannModel(params_plant, n), nx=plant_nx, input="physical")
    A = closed_loop_matrix(of, plant)
    t, X = closed_loop_X(of, plant, t_end, dt, A=A)
    # Xh feeds nothing (the law uses the measured X): its eigenvalues -L_i lambda_i are left out
    keep = np.ones(A.shape[0], bool)
    keep[plant.n_state + np.arange(obs.n_state)[obs.sl_X]] = False
    ev = np.linalg.eigvals(A[np.ix_(keep, keep)])
    return t, X, float(ev.real.max())


def feedback_case(kind, params, n, delta, l, nx, plant_nx, cache, gcache, design_params=None, note=None,
                  efolds=10.0):
    dp = params if design_params is None else design_params
    t, X, absc = closed_loop(params, dp, n, delta, l, nx, plant_nx, cache, gcache)
    se = math.sqrt(params.eps)
    t0 = 3.5 * se
    fits = []
    for i in range(3):
        a = np.abs(X[:, i])
        # stop before the double-precision floor; start earlier if the floor comes first
        last = np.nonzero(a > 1e-12 * a.max())[0][-1]
        start = t0
        while np.searchsorted(t, start) >= last - 20 and start > 0.5 * se:
            start -= 0.5 * se
        fits.append(fit_decay_rate(t[:last + 1], X[:last + 1, i], start, efolds=efolds))
    case = {
        "kind": kind, "n": n, "delta": list(delta), "l": [l, l, l], "nx": nx, "plant_nx": plant_nx,
        "designed": list(delta), "fitted": [_r(f.rate) for f in fits],
        "fit_window": [[_r(f.t_start, 3), _r(f.t_end, 3)] for f in fits],
        "fit_local_spread": [_r(f.local_spread, 4) for f in fits],
        "spectral_abscissa": _r(absc),
    }
    if kind == "paper_gains":
        lam = np.array(params.speeds)
        case["expected"] = [_r(min(d, l * lam_i)) for d, lam_i in zip(delta, lam)]
    if kind == "unequal_delta":
        early = [fit_decay_rate(t, X[:, i], t0, efolds=2.0) for i in range(3)]
        case["fitted_first_2_efolds"] = [_r(f.rate) for f in early]
        case["level_at_end_rel"] = [_r(float(np.abs(X[-1, i]) / np.abs(X[:, i]).max()), 14) for i in range(3)]
    if note:
        case["note"] = note
    return case


def timings(params, cache, gcache, nx=50, dt=1e-3, reps=20000):
    out = {}
    ts = []
    for _ in range(3):
        ts.append(solve_observer_kernels(params, 1, nx=100).solve_s)
    out["kernel_solve_s_nx100"] = float(np.median(ts))
    out["kernel_solve_s_nx50"] = float(np.median([solve_observer_kernels(params, 1, nx=50).solve_s
                                                   for _ in range(3)]))
    sol = solve_observer_kernels(params, 3, nx=100)
    out["kernel_residuals_n3_nx100"] = kernel_residuals(sol).as_dict()
    t0 = time.perf_counter()
    obs = ModalObserver(params, 1, ObserverDesign(l=(20.0, 20.0, 20.0)), nx=nx, dt=dt, cache_dir=cache)
    out["observer_build_s"] = time.perf_counter() - t0
    g = feedback_gains(params, 1, StateFeedbackDesign((2.0, 2.0, 2.0)), dx=0.01, cache_dir=gcache)
    of = OutputFeedback.from_law(obs, StateFeedbackLaw(g, obs.x))
    Z0, X = np.array([0.1, -0.2, 0.3]), np.array([0.01, 0.02, -0.03])
    of.initialize(Z0, X)
    for _ in range(200):
        of.step(Z0, X)
    tt = np.empty(reps)
    for k in range(reps):
        a = time.perf_counter()
        of.step(Z0, X)
        tt[k] = time.perf_counter() - a
    out["step_us_median_observer_plus_control_dx0.02"] = float(np.median(tt) * 1e6)
    out["step_us_p90"] = float(np.percentile(tt, 90) * 1e6)
    U = np.zeros(3)
    for k in range(reps):
        a = time.perf_counter()
        obs.step(Z0, X, U)
        tt[k] = time.perf_counter() - a
    out["step_us_median_observer_only"] = float(np.median(tt) * 1e6)
    out["step_matrix_shape"] = list(of.step_matrix.shape)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--nx", type=int, default=50, help="observer cells (default 50, dx = 0.02)")
    ap.add_argument("--dt", type=float, default=0.0005, help="sample time of the estimation runs (default 5e-4)")
    ap.add_argument("--modes", type=int, nargs="*", default=[0, 1, 2, 3])
    ap.add_argument("--no-mismatch", action="store_true", help="skip the plant_nx = 200 cases")
    args = ap.parse_args(argv)
    params = PlateParameters()
    nx = args.nx
    log = (lambda *a: None) if args.json else (lambda *a: print(*a, file=sys.stderr))
    cases = []
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as gcache:
        for variant in VARIANTS:
            for n in args.modes:
                cases.append(observer_case(params, n, variant, nx, nx, args.dt, cache))
                log(f"observer {variant} n={n}")
        for n in args.modes:
            cases.append(feedback_case("output_feedback", params, n, (2.0, 2.0, 2.0), 20.0, nx, nx, cache, gcache))
            cases.append(feedback_case("unequal_delta", params, n, (1.0, 2.0, 3.0), 20.0, nx, nx, cache, gcache))
            cases.append(feedback_case("paper_gains", params, n, (5.0, 5.0, 5.0), 5.0, nx, nx, cache, gcache,
                                       efolds=6.0))
            for f in (1.1, 0.9):
                dp = params.replace(theta=f * params.theta, xi=f * params.xi)
                cases.append(feedback_case("robustness", params, n, (2.0, 2.0, 2.0), 20.0, nx, nx, cache, gcache,
                                           design_params=dp, note=f"observer/controller use theta, xi x {f}"))
            log(f"feedback n={n}")
        cases.append(observer_case(params, 1, "corrected", 2 * nx, 2 * nx, args.dt, cache))   # grid study
        for dt in (0.002, 0.01):                                                               # sampling study
            cases.append(observer_case(params, 1, "corrected", nx, nx, dt, cache))
        if not args.no_mismatch:
            for initial in ("paper", "compatible"):     # (dt = 2e-3: the grids, not the sampling, limit these)
                cases.append(observer_case(params, 1, "corrected", nx, 200, 0.002, cache, initial=initial))
            cases.append(feedback_case("output_feedback", params, 1, (2.0, 2.0, 2.0), 20.0, nx, 200, cache, gcache,
                                       note="plant grid 4x finer than the observer's"))
            log("mismatch cases")
        tim = timings(params, cache, gcache, nx=nx)
    out = {"cases": cases, "timings": tim,
           "settings": {"params": params.as_dict(), "observer_nx": nx, "dt_estimation": args.dt,
                        "fit_start_feedback": "3.5 sqrt(eps)"}}
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{'variant':>11} {'n':>2} {'nx':>4} {'plant':>5} {'dt':>6} {'init':>10} {'err 2se':>9} {'err 2.5se':>9} "
          f"{'t_set/se':>8} {'X~ fitted / designed':>24}")
    for c in cases:
        if c["kind"] != "observer":
            continue
        ratio = [round(f / d, 4) if f is not None else None for f, d in zip(c["fitted"], c["designed"])]
        ts = c["t_settle_over_sqrt_eps"]
        print(f"{c['variant']:>11} {c['n']:>2} {c['nx']:>4} {c['plant_nx']:>5} {c['dt']:>6g} {c['initial']:>10} {c['err_2']:>9.2e} "
              f"{c['err_25']:>9.2e} {('-' if ts is None else f'{ts:.3f}'):>8} {str(ratio):>24}")
    print(f"\n{'kind':>15} {'n':>2} {'plant':>5} {'delta':>15} {'l':>4} {'fitted':>28} {'abscissa':>9}  extra")
    for c in cases:
        if c["kind"] == "observer":
            continue
        extra = c.get("expected", c.get("fitted_first_2_efolds", c.get("note", "")))
        print(f"{c['kind']:>15} {c['n']:>2} {c['plant_nx']:>5} {str(tuple(c['delta'])):>15} {c['l'][0]:>4g} "
              f"{str(c['fitted']):>28} {c['spectral_abscissa']:>9.4f}  {extra}")
    print("\ntimings:", json.dumps(tim, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
