"""Robustness of the output feedback to plants it does not model exactly (docs/robustness_remedies.md).

Two sweeps, both on dask (``plate_studies.sweep``: a local cluster of ``--workers`` processes, or
``--scheduler ADDRESS``):

* ``spectra``: the spectral abscissa of one mode's continuous closed loop
  (:func:`verification.spectra.closed_loop_abscissa`) for the paper's and the collocated
  design, n = 0..3, delta in {0.5, 1, 2, 4}, observer grids of 25, 50 and 100 cells,
  modal plants 1, 2 and 4 times finer than the observer; l = 20.
* ``plate``: the closed loop through both FMUs (``cosim.master``) on the paper's undamped
  plate, l = 20, N = 3, 10 s at 1 ms: delta in {0.5, 1, 2} at observer_nx 50 and 100 from the
  smooth state, the paper's initial state at delta = 1 (with and without ``ic_filter``),
  and delta = 1 with the Jacobi ordering, with the plate's ``nx = 16``, and with the
  design's theta and xi 10 % high and 10 % low. The energy rate is fitted on Omega_a over
  [3.5 sqrt(eps), 8] s (``plate_studies.paper_scenario.FIT_END``); the designed energy rate is
  ``2 min(delta_i)`` (:func:`plate_studies.paper_scenario.designed_energy_rate`; the observer
  gains set no cap, docs/main_job.md).

* ``--cap`` instead: the cap map (:mod:`verification.cap_map`), the largest delta each
  realization assigns to 10 %, for n = 0..3, plants 1, 2 and 4 times finer than the observer,
  the continuous loop and the loop sampled at 1 ms (Gauss-Seidel, the controller's
  ``x1_extrapolation``, the edge terms extrapolated through 2 and through 3 samples), with the
  capping eigenvalue's frequency and mechanism.

Usage::

    python benchmarks/robustness.py [--json] [--only spectra|plate] [--quick] [--workers 2]
    python benchmarks/robustness.py --cap [--observer-nx 50 100] [--quick] [--json]

``--json`` prints one object ``{"spectra": [...], "plate": [...]}`` (the rows of ``docs/robustness.json``);
without it, two tables. ``--quick`` keeps n = 1 and observer_nx = 50 in the spectra and
the first three plate rows.
"""
from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from plate_studies.paper_scenario import FIT_END, designed_energy_rate  # noqa: E402
from plate_studies.sweep import Case, CaseOptions, FmuBundle, local_client, map_parallel, run_sweep  # noqa: E402
from fmu_common.parameters import PlateParameters  # noqa: E402
from verification.cap_map import CapCase, cap_row  # noqa: E402
from verification.spectra import SpectrumCase, closed_loop_abscissa  # noqa: E402

PAPER = PlateParameters()
T_FIT = 3.5 * math.sqrt(PAPER.eps)
L_GAIN = 20.0


def spectrum_cases(quick: bool = False) -> list[SpectrumCase]:
    """The spectra sweep, largest problems first (better load balance on the cluster)."""
    ns, grids = ((1,), (50,)) if quick else ((0, 1, 2, 3), (25, 50, 100))
    cases = [SpectrumCase(mode, n, delta, onx, f * onx, L_GAIN)
             for mode, n, delta, onx, f in itertools.product(("paper", "collocated"), ns, (0.5, 1.0, 2.0, 4.0),
                                                            grids, (1, 2, 4))]
    return sorted(cases, key=lambda c: -(c.plant_nx + c.observer_nx))


def spectrum_row(case: SpectrumCase) -> dict:
    """One row of the ``spectra`` table (runs on a worker)."""
    absc, _ = closed_loop_abscissa(case)
    return {"mode": case.mode, "n": case.n, "delta": case.delta, "observer_nx": case.observer_nx,
            "plant_nx": case.plant_nx, "abscissa": absc}


def plate_cases(quick: bool = False) -> list[Case]:
    """The plate sweep: one :class:`plate_studies.sweep.Case` per row, its description in ``labels``."""
    def case(name, mode="collocated", delta=1.0, observer_nx=50, plate_nx=8, ordering="gauss-seidel",
             design_error=0.0, ic_smooth=True, ic_filter=False):
        ctrl = {"collocated": mode == "collocated", "observer_nx": observer_nx,
                **{f"delta{i}": delta for i in (1, 2, 3)}, **{f"l{i}": L_GAIN for i in (1, 2, 3)}}
        if design_error:
            ctrl.update(theta=PAPER.theta * (1 + design_error), xi=PAPER.xi * (1 + design_error))
        plant = {"ic_smooth": ic_smooth, "ic_filter": ic_filter, "nx": plate_nx}
        labels = {"mode": mode, "delta": delta, "observer_nx": observer_nx, "plate_nx": plate_nx,
                  "ordering": ordering, "design_error": design_error, "ic_smooth": ic_smooth,
                  "ic_filter": ic_filter,
                  "designed_energy_rate": designed_energy_rate((delta,) * 3)}
        return Case(name, plant=plant, controller=ctrl, stop=10.0, step=1e-3, labels=labels,
                    options=CaseOptions(fit_start=T_FIT, fit_end=FIT_END, ordering=ordering, record_interval=0.05))

    rows = [case(f"{mode}-d{d:g}-o{onx}", mode, d, onx) for onx in (50, 100) for d in (0.5, 1.0, 2.0)
            for mode in ("collocated", "paper")]
    rows += [case(f"{mode}-paper-ic", mode, ic_smooth=False) for mode in ("collocated", "paper")]
    rows += [case("collocated-paper-ic-filtered", ic_smooth=False, ic_filter=True),
             case("collocated-jacobi", ordering="jacobi"),
             case("collocated-plate-nx16", plate_nx=16),
             case("collocated-design+10%", design_error=0.1),
             case("collocated-design-10%", design_error=-0.1)]
    return rows[:3] if quick else rows


def plate_row(row: dict) -> dict:
    """The reported columns of one plate metrics row (``docs/robustness.json``)."""
    keys = ("mode", "delta", "observer_nx", "plate_nx", "ordering", "design_error", "ic_smooth")
    out = {k: row.get(k) for k in keys}
    out.update(ic_filter=row.get("ic_filter"), E10_over_E0=row.get("energy_ratio"),
               energy_rate=row.get("decay_rate"), designed_energy_rate=row.get("designed_energy_rate"),
               status=row.get("status"), error=row.get("error", ""))
    return out


def cap_cases(observer_nx: tuple[int, ...], quick: bool = False, orders: tuple[int, ...] = (2, 3)) -> list[CapCase]:
    """The cap map's rows, largest problems first: the continuous loop, and the sampled one with
    each extrapolation order of the edge terms."""
    ns, factors = ((1,), (2,)) if quick else ((0, 1, 2, 3), (1, 2, 4))
    loops = [("continuous", None)] + [("sampled", o) for o in orders]
    cases = [CapCase(n, onx, f, loop, x1_extrapolation_order=o) for n, onx, f, (loop, o) in
             itertools.product(ns, observer_nx, factors, loops)]
    return sorted(cases, key=lambda c: -(c.factor + 1) * c.observer_nx)


def print_cap(rows: list[dict]) -> None:
    """The cap map as a table."""
    print(f"{'realization':>18} {'obs':>4} {'n':>2} {'plant':>5} {'loop':>12} {'cap':>4} {'miss':>5} "
          f"{'rate':>7} {'omega':>7} {'cells/wl':>8}  mechanism")
    for r in rows:
        miss = (f"{r['miss_delta']:>5g} {r['miss_rate']:>7.3f} {r['miss_frequency']:>7.1f} "
                f"{r['cells_per_wavelength']:>8.1f}  {r['mechanism']}") if "miss_delta" in r else "    -  (every delta tried)"
        loop = r["loop"] + (f" o{r['x1_extrapolation_order']}" if r["loop"] == "sampled" else "")
        print(f"{r['realization']:>18} {r['observer_nx']:>4} {r['n']:>2} {r['factor']:>4}x {loop:>12} "
              f"{r['cap']:>4g} {miss}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--only", choices=("spectra", "plate"))
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scheduler", default=None)
    ap.add_argument("--cap", action="store_true", help="the cap map instead of the two sweeps")
    ap.add_argument("--observer-nx", type=int, nargs="+", default=[50])
    a = ap.parse_args(argv)
    if a.cap:
        cases = cap_cases(tuple(a.observer_nx), a.quick)
        with local_client(a.workers, a.scheduler) as client:
            rows = map_parallel(cap_row, cases, client=client, title="cap",
                                names=[f"{c.n}-{c.observer_nx}-{c.factor}-{c.loop}-{c.x1_extrapolation_order}"
                                       for c in cases])
        rows = sorted(rows, key=lambda r: (r.get("observer_nx", 0), r.get("n", 0), r.get("factor", 0),
                                           r.get("loop", ""), r.get("x1_extrapolation_order") or 0))
        if a.json:
            print(json.dumps({"cap": rows}, indent=1))
        else:
            print_cap(rows)
        return 0
    out: dict[str, list] = {"spectra": [], "plate": []}
    # One cluster per sweep: an FMU's slave imports the project's packages into its worker's
    # sys.modules, so a worker that ran the in-process spectra must not host FMUs afterwards
    # (were the sources edited in between, it would mix two versions).
    if a.only in (None, "spectra"):
        cases = spectrum_cases(a.quick)
        with local_client(a.workers, a.scheduler) as client:
            rows = map_parallel(spectrum_row, cases, client=client, title="spectra",
                                names=[f"{c.mode}-{c.n}-{c.delta}-{c.observer_nx}-{c.plant_nx}" for c in cases])
        out["spectra"] = sorted(rows, key=lambda r: (r["mode"], r["n"], r["delta"], r["observer_nx"], r["plant_nx"]))
    if a.only in (None, "plate"):
        from fmu_build import build

        bundle = FmuBundle.from_paths(build(REPO / "dist", quiet=True))
        with local_client(a.workers, a.scheduler) as client:
            out["plate"] = [plate_row(r) for r in run_sweep(plate_cases(a.quick), bundle, client=client, title="plate")]
    if a.json:
        print(json.dumps(out, indent=1))
        return 0
    if out["spectra"]:
        print(f"{'mode':>10} {'n':>2} {'delta':>5} {'obs':>4} {'plant':>5} {'abscissa':>9}")
        for r in out["spectra"]:
            print(f"{r['mode']:>10} {r['n']:>2} {r['delta']:>5g} {r['observer_nx']:>4} {r['plant_nx']:>5} "
                  f"{r['abscissa']:>9.4f}")
    if out["plate"]:
        print(f"\n{'mode':>10} {'delta':>5} {'obs':>4} {'plate':>5} {'ordering':>12} {'err':>5} {'smooth':>6} "
              f"{'filter':>6} {'E10/E0':>9} {'rate':>6} {'design':>6}")
        for r in out["plate"]:
            print(f"{r['mode']:>10} {r['delta']:>5g} {r['observer_nx']:>4} {r['plate_nx']:>5} {r['ordering']:>12} "
                  f"{r['design_error']:>5g} {str(r['ic_smooth']):>6} {str(r['ic_filter']):>6} "
                  f"{r['E10_over_E0']:>9.2e} {r['energy_rate']:>6.3f} {r['designed_energy_rate']:>6.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
