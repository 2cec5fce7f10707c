"""The delay sweep of ``docs/collocated.md`` section 9: sampled loops on the non-dissipative plant.

For each case: the collocated output feedback of one mode (observer ``observer_nx`` cells,
the edge terms extrapolated as the controller's defaults ``x1_extrapolation`` and
``x1_extrapolation_order`` unless the case names an order), optionally with the roll-off of
:mod:`verification.x1_rolloff`, closed through :class:`verification.edge_plant.FEMEdgePlant`
sampled at ``dt`` with ``delay`` communication steps (0: Gauss-Seidel, 1: Jacobi, more: an
extra delay). The result is the worst eigenvalue of the one-step map: its growth rate
``ln|mu| / dt`` [1/s] and its frequency ``|arg mu| / dt`` [rad/s].

Run ``python -m verification.delay_sweep [--n ..] [--delta ..] [--nel ..] [--delay ..] [--wc ..]
[--bandwidth ..]`` (one JSON line per case; the plant's load band defaults to the plate FMU's).
``--plate NX ORDERING`` instead runs the 2-D plate in process with the FMUs' numerics
(``plate_studies.inprocess.exchange_step``), the controller's law replaced by the roll-off of
``--wc`` (:func:`plate_run`).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass

import numpy as np

from fmu_common.parameters import PlateParameters
from fmu_controller.controller import ControllerSettings
from fmu_plate.load_band import LOAD_BANDWIDTH
from verification.x1_rolloff import rolloff_step
from verification.edge_plant import EdgePlantSpec, FEMEdgePlant
from verification.spectra import (SpectrumCase, controller_step, delayed_sampled_loop, output_feedback,
                                  worst_eigenvalue)

__all__ = ["DelayCase", "delay_spectrum", "delay_growth", "band_rate", "assigned_bandwidth", "plate_run", "main"]


@dataclass(frozen=True)
class DelayCase:
    """One sampled loop of the sweep.

    Parameters
    ----------
    n : int
        Spanwise mode.
    delta : float
        Assigned rate (all three components).
    nel : int
        Plant elements (degree 4: node spacing ``1/(4 nel)``; 12, 25, 50, 100 are about
        1x, 2x, 4x, 8x the 50-cell observer's resolution).
    delay : int
        Communication steps between a sample and the controller (0 Gauss-Seidel, 1 Jacobi).
    wc : float
        Roll-off corner [rad/s] (``inf``: the collocated law, 0: the estimate alone).
    order : int
        Roll-off order.
    load_bandwidth : float
        The plant's load band [rad/s] (:mod:`fmu_plate.load_band`; ``inf``: every mode driven,
        the plant of ``docs/collocated.md`` sections 9.2 to 9.6).
    x1_extrapolation_order : int or None
        The law's extrapolation of its edge terms (None: the controller's default). The
        roll-off (``wc`` finite) is defined for order 2 only.
    """

    n: int
    delta: float
    nel: int
    delay: int
    wc: float = math.inf
    order: int = 1
    observer_nx: int = 50
    l: float = 20.0
    dt: float = 1e-3
    time: str = "exact"
    load_bandwidth: float = LOAD_BANDWIDTH
    x1_extrapolation_order: int | None = None


def delay_spectrum(case: DelayCase, params: PlateParameters | None = None) -> np.ndarray:
    """Eigenvalues of ``case``'s one-step map."""
    params = PlateParameters() if params is None else params
    of = output_feedback(params, SpectrumCase("collocated", case.n, case.delta, case.observer_nx,
                                              case.observer_nx, case.l))
    d = ControllerSettings()
    order = d.x1_extrapolation_order if case.x1_extrapolation_order is None else case.x1_extrapolation_order
    of = of.with_extrapolation(d.x1_extrapolation, order if case.wc == math.inf else 2)
    of.observer.discretize(case.dt, of.observer.hold)
    of._build_step()
    plant = FEMEdgePlant(params, case.n, EdgePlantSpec(case.nel, time=case.time, load_bandwidth=case.load_bandwidth))
    step = controller_step(of) if case.wc == math.inf else rolloff_step(of, case.wc, case.order)
    T = delayed_sampled_loop(step, plant, case.dt, case.delay)
    return np.linalg.eigvals(T)


def delay_growth(case: DelayCase, params: PlateParameters | None = None) -> tuple[float, float]:
    """``(growth [1/s], frequency [rad/s])`` of the worst eigenvalue of ``case``'s loop."""
    return worst_eigenvalue(delay_spectrum(case, params), case.dt)


def band_rate(mu: np.ndarray, dt: float, below: float = 30.0) -> float:
    """Largest ``ln|mu| / dt`` among the eigenvalues below ``below`` rad/s: the rate the
    assigned delta becomes (``docs/collocated.md``, section 9.4, the trade)."""
    f = np.abs(np.angle(mu)) / dt
    m = np.abs(mu[f < below])
    return float(np.log(m[m > 0.0]).max() / dt)  # exact zeros: the delay registers' and nilpotent parts


def assigned_bandwidth(mu: np.ndarray, dt: float, delta: float, tol: float = 0.1) -> float:
    """Frequency [rad/s] below which every eigenvalue decays at ``(1 - tol) delta`` or faster.

    The lowest frequency ``|arg mu| / dt`` of an eigenvalue with ``ln|mu| / dt > -(1 - tol) delta``
    (``docs/collocated.md`` section 9.7: the band where the loop assigns delta to 10 %); 0 when
    even the slowest one misses it, the Nyquist frequency ``pi / dt`` when none does.
    """
    rate, f = np.log(np.maximum(np.abs(mu), 1e-300)) / dt, np.abs(np.angle(mu)) / dt
    slow = rate > -(1.0 - tol) * delta
    return float(f[slow].min()) if slow.any() else math.pi / dt


def plate_run(nx: int, ordering: str, wc: float, delta: float, stop: float, smooth: bool,
              l: float = 20.0, load_bandwidth: float = LOAD_BANDWIDTH) -> dict:
    """The plate (``nx`` quartic elements in x) with N = 3 and the roll-off law, in process.

    Each mode's law rows of ``step_matrix`` are replaced by :func:`rolloff_step`'s (``wc = 0``
    or ``inf`` only: no filter state, so the controller's realization is unchanged). From the
    filtered paper state (``ic_filter``) or the smooth one; ``E(t)/E(0)`` every 0.5 s, or the
    time of the refused step.
    """
    from fmu_controller.controller import PlateControllerCore
    from fmu_plate.initial import IC_FILTER_CUTOFF
    from fmu_plate.plate2d import PlateBlowUpError, PlateGrid, PlateModel
    from plate_studies.inprocess import exchange_step

    if 0.0 < wc < math.inf:
        raise ValueError("plate_run takes wc = 0 or inf (a finite corner needs filter states)")
    # the roll-off is defined on the linear extrapolation (verification.x1_rolloff)
    s = ControllerSettings(delta=(delta,) * 3, l=(l,) * 3, x1_extrapolation_order=2)
    core = PlateControllerCore(s, dt=1e-3)
    for md in core.modes:
        Ac, Bc, iu = rolloff_step(md, wc)
        no, nm = md.observer.n_state, md.observer.n_meas
        S = md.step_matrix.copy()
        S[no:] = np.hstack([Ac[iu, :no], Ac[iu, no:no + nm], Bc[iu], Ac[iu, iu]])
        md.step_matrix = S
    core.reset()
    plant = PlateModel(PlateParameters(), PlateGrid(nx=nx, stations=s.stations), dt_max=1e-3,
                       load_bandwidth=load_bandwidth)
    st = plant.initial_state(1.0, smooth=smooth, ic_filter=None if smooth else IC_FILTER_CUTOFF)
    e0 = plant.energy(st)
    y = plant.edge_measurements(st)
    u = core.start(y)
    out = {"nx": nx, "ordering": ordering, "wc": str(wc), "delta": delta, "smooth": smooth,
           "load_bandwidth": str(load_bandwidth), "E": []}
    try:
        for k in range(1, int(round(stop / 1e-3)) + 1):
            st, y, u = exchange_step(plant, core, st, y, u, 1e-3, ordering)
            if k % 500 == 0:
                out["E"].append((k * 1e-3, plant.energy(st) / e0))
    except PlateBlowUpError:
        out["refused_at"] = st.t
    return out


def _cases(args) -> list[DelayCase]:
    out = []
    for n in args.n:
        for delta in args.delta:
            for nel in args.nel:
                for d in args.delay:
                    for wc in args.wc:
                        for bw in args.bandwidth:
                            out.append(DelayCase(n, delta, nel, d, wc, args.order, load_bandwidth=bw))
    return out


def main(argv: list[str] | None = None) -> int:
    """Command line: the product of the given lists, one JSON line per case."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[1])
    ap.add_argument("--delta", type=float, nargs="+", default=[1, 2, 3, 4, 5])
    ap.add_argument("--nel", type=int, nargs="+", default=[12, 25, 50])
    ap.add_argument("--delay", type=int, nargs="+", default=[0, 1, 2, 3])
    ap.add_argument("--wc", type=float, nargs="+", default=[math.inf])
    ap.add_argument("--order", type=int, default=1)
    ap.add_argument("--bandwidth", type=float, nargs="+", default=[LOAD_BANDWIDTH],
                    help="the plant's load band [rad/s]; inf drives every mode")
    ap.add_argument("--plate", nargs=2, metavar=("NX", "ORDERING"))
    ap.add_argument("--stop", type=float, default=10.0)
    ap.add_argument("--smooth", action="store_true")
    args = ap.parse_args(argv)
    if args.plate:
        for wc in args.wc:
            for delta in args.delta:
                for bw in args.bandwidth:
                    print(json.dumps(plate_run(int(args.plate[0]), args.plate[1], wc, delta, args.stop, args.smooth,
                                               load_bandwidth=bw)), flush=True)
        return 0
    for case in _cases(args):
        mu = delay_spectrum(case)
        g, f = worst_eigenvalue(mu, case.dt)
        row = asdict(case) | {"growth": g, "frequency": f, "rate_below_30": band_rate(mu, case.dt),
                              "assigned_below": assigned_bandwidth(mu, case.dt, case.delta)}
        row["wc"], row["load_bandwidth"] = str(row["wc"]), str(row["load_bandwidth"])
        print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
