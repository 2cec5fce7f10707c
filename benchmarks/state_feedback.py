"""Decay assignment, target transformation, kernel convergence and speed of the state feedback.

For each mode n = 0..3 and delta = (1, 2, 3), (5, 5, 5): the kernels at dx = 0.01
(solve time: median of 3), the cached-gain load time (median of 20), the closed
loop of the modal Riemann simulator (``verification.modal_sim``, exact
zero-order-hold stepping) from the paper's initial values, the decay rate of
each component of X fitted from t = 1.2 sqrt(eps) over 2.5 e-folds, and the
largest ``||sigma(t)|| / ||sigma(0)||`` after 1.2 sqrt(eps). Then the kernel
convergence on three grids (n = 1, delta = (1, 2, 3)).

Usage::

    python benchmarks/state_feedback.py            # readable tables
    python benchmarks/state_feedback.py --json     # one JSON object on stdout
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

from fmu_controller.kernels import StateFeedbackDesign, feedback_gains, solve_kernels  # noqa: E402
from verification.modal_sim import RiemannPlant, paper_initial_state  # noqa: E402
from fmu_controller.riemann import RiemannModel  # noqa: E402
from verification.decay import fit_decay_rate  # noqa: E402
from fmu_controller.state_feedback import BacksteppingTransform, StateFeedbackLaw  # noqa: E402
from fmu_common import PlateParameters  # noqa: E402


def run_case(params, n, delta, dx, nx, dt, cache_dir):
    design = StateFeedbackDesign(delta)
    times = []
    for _ in range(3):
        sol = solve_kernels(params, n, design, dx, residuals=False)
        times.append(sol.solve_s)
    sol = solve_kernels(params, n, design, dx)
    feedback_gains(params, n, design, dx, cache_dir=cache_dir)          # writes the cache entry
    loads = []
    for _ in range(20):
        t0 = time.perf_counter()
        g = feedback_gains(params, n, design, dx, cache_dir=cache_dir)
        loads.append(time.perf_counter() - t0)
    assert g.from_cache
    model = RiemannModel(params, n)
    plant = RiemannPlant(model, nx=nx, input="riemann")
    law = StateFeedbackLaw(g, plant.x)
    fb = law.riemann_weights()
    t_start = 1.2 * math.sqrt(params.eps)
    t_end = dt * math.ceil((t_start + 4.0 / min(delta) + 0.5) / dt)
    res = plant.simulate(paper_initial_state(model, nx), t_end, dt, feedback=fb)
    fits = [fit_decay_rate(res.t, res.X[:, i], t_start, efolds=2.5) for i in range(3)]
    T = BacksteppingTransform(sol, plant.x)
    nrm = T.norm(T(res.Z, res.Y, res.X))
    sigma_ratio = float(nrm[res.t >= t_start].max() / nrm[0])
    ev = plant.spectrum(feedback=fb)
    designed = np.array(delta, float)
    others = [z for z in ev if np.min(np.abs(z + designed)) > 0.02 * designed.min()]
    r = sol.residuals
    return {
        "n": n, "delta": list(delta), "designed": list(delta),
        "fitted": [round(f.rate, 5) for f in fits],
        "rel_error": [round(f.rate / d - 1.0, 5) for f, d in zip(fits, delta)],
        "fit_window": [[round(f.t_start, 3), round(f.t_end, 3)] for f in fits],
        "fit_efolds": [round(f.efolds, 2) for f in fits],
        "fit_local_spread": [round(f.local_spread, 4) for f in fits],
        "kernel_residual": r.pde_max, "kernel_residual_rms": r.pde_rms, "kernel_residual_scale": r.scale,
        "bc_residual": r.bc_max, "jumps_measured": list(r.jumps_measured), "jumps_predicted": list(r.jumps_predicted),
        "dx": sol.dx, "solve_s": float(np.median(times)), "cache_load_s": float(np.median(loads)),
        "sigma_ratio": sigma_ratio, "sim_nx": nx, "sim_dt": dt,
        "slowest_other_eig": float(others[0].real) if others else None,
    }


def convergence(params, dxs=(0.04, 0.02, 0.01)):
    design = StateFeedbackDesign((1.0, 2.0, 3.0))
    sols = [solve_kernels(params, 1, design, dx) for dx in dxs]
    rows = []
    for k, s in enumerate(sols):
        row = {"dx": s.dx, "pde_max": s.residuals.pde_max, "pde_rms": s.residuals.pde_rms,
               "ode_Phi": s.residuals.ode_Phi, "solve_s": s.solve_s}
        if k + 1 < len(sols):
            b = sols[k + 1]
            f = b.N // s.N
            d = max(np.abs(s.gain_Kc - b.gain_Kc[::f]).max(), np.abs(s.gain_L - b.gain_L[::f]).max(),
                    np.abs(s.gain_Phi - b.gain_Phi).max())
            row["gain_rel_diff_to_next"] = d / max(np.abs(b.gain_K).max(), np.abs(b.gain_L).max(),
                                                   np.abs(b.gain_Phi).max())
        rows.append(row)
    orders = {}
    for key in ("pde_max", "pde_rms", "ode_Phi"):
        v = [r[key] for r in rows]
        orders[key] = [math.log2(v[k] / v[k + 1]) for k in range(len(v) - 1)]
    g = [r["gain_rel_diff_to_next"] for r in rows[:-1]]
    orders["gains"] = [math.log2(g[k] / g[k + 1]) for k in range(len(g) - 1)]
    return {"n": 1, "delta": [1.0, 2.0, 3.0], "rows": rows, "observed_order": orders}


def print_table(cases: list[dict], conv: dict) -> None:
    """The cases and the kernel convergence rows as text tables."""
    print(f"{'n':>2} {'delta':>13} {'fitted':>26} {'max rel err':>11} {'sigma ratio':>11} {'res max':>8} "
          f"{'res rms':>8} {'solve s':>7} {'load ms':>7} {'grid eig':>8}")
    for c in cases:
        print(f"{c['n']:>2} {str(tuple(c['delta'])):>13} {str(c['fitted']):>26} "
              f"{max(abs(e) for e in c['rel_error']):>11.2e} {c['sigma_ratio']:>11.2e} "
              f"{c['kernel_residual']:>8.1e} {c['kernel_residual_rms']:>8.1e} {c['solve_s']:>7.3f} "
              f"{1e3 * c['cache_load_s']:>7.2f} {c['slowest_other_eig']:>8.3f}")
    print("\nkernel convergence (n = 1, delta = (1, 2, 3))")
    print(f"{'dx':>6} {'pde max':>9} {'pde rms':>9} {'Phi ODE':>9} {'gain diff':>10} {'solve s':>7}")
    for r in conv["rows"]:
        gd = r.get("gain_rel_diff_to_next")
        gds = "-" if gd is None else f"{gd:.2e}"
        print(f"{r['dx']:>6.3f} {r['pde_max']:>9.2e} {r['pde_rms']:>9.2e} {r['ode_Phi']:>9.2e} "
              f"{gds:>10} {r['solve_s']:>7.3f}")
    print("observed orders:", {k: [round(v, 2) for v in vals] for k, vals in conv["observed_order"].items()})


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--dx", type=float, default=0.01, help="kernel grid (default 0.01)")
    ap.add_argument("--nx", type=int, default=200, help="simulator cells (default 200)")
    ap.add_argument("--dt", type=float, default=0.01, help="sampling step (exact stepping; default 0.01)")
    ap.add_argument("--modes", type=int, nargs="*", default=[0, 1, 2, 3])
    args = ap.parse_args(argv)
    params = PlateParameters()
    cases = []
    with tempfile.TemporaryDirectory() as cache_dir:
        for n in args.modes:
            for delta in ((1.0, 2.0, 3.0), (5.0, 5.0, 5.0)):
                cases.append(run_case(params, n, delta, args.dx, args.nx, args.dt, cache_dir))
                if not args.json:
                    print(f"  done n={n} delta={delta}", file=sys.stderr)
    conv = convergence(params)
    out = {"cases": cases, "convergence": conv,
           "settings": {"params": params.as_dict(), "fit_start": "1.2 sqrt(eps)", "fit_efolds": 2.5}}
    print(json.dumps(out)) if args.json else print_table(cases, conv)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
