"""The paper's initial state on the plate grid: unresolved energy and remedies (docs/plate_initial_state.md).

Prints the measurements of ``docs/plate_initial_state.md``:

1. how much of the initial ``Omega_a`` and mechanical energy lies in eigenmodes
   the grid does not resolve, at ``nx`` = 8 and 16: in the top 30 % of each
   block's frequency range, and above a fraction c of the grid's x-resolution
   ``pi nx x_order`` (x-wavenumber of each eigenmode,
   :attr:`fmu_plate.plate2d.PlateModel.mode_wavenumbers`);
2. where that energy sits (block k, field family, frequency and x-wavenumber
   of the carriers), and how wrong the grid's frequencies are there (block k = 1,
   nx = 8 against nx = 16);
3. the remedies, open loop (U = 0), on the paper's undamped plate:

   - ``none``: the paper's state as sampled;
   - ``project c``: the initial state without the modes above c (candidate a,
     :meth:`~fmu_plate.plate2d.PlateModel.filter_state`);
   - ``damp c s``: the modes above c damped at s 1/s (candidate b);
   - ``gen-alpha r``: every mode stepped by generalized-alpha (first-order form,
     rho_inf = r) instead of the trapezoidal rule at dt = 1 ms (candidate c).

   For each: the change of the free-edge modal amplitudes at t = 10 against
   ``none`` (the grid-convergence measure of ``tests/test_plate2d.py``: largest
   difference per family over the family's largest amplitude), the grid
   convergence itself (default grid vs twice finer, both with the remedy), the
   growth rates of Omega_a and of the mechanical energy fitted on [10, 60] s, and
   the unresolved share of Omega_a left at t = 10; then the same change and
   growth rate for the resolved part of each run alone (the modes with
   ``kx <= IC_FILTER_CUTOFF pi N``), which a sound remedy leaves unchanged;
4. with ``--closed-loop``: the collocated controller (``fmu_controller``) in
   process, from the paper's state, the filtered one and the smooth one, and on
   the plant with candidate (b) from the paper's and the smooth state.

The modes of each block are exactly decoupled and every open-loop candidate acts
per mode, so each open-loop run is evaluated in closed form from the initial modal
coordinates: ``z(t) = R^n z(0)`` with the per-step factor R of the scheme.

Usage::

    python benchmarks/plant_initial_state.py [--json] [--x-refinement] [--closed-loop]
"""
from __future__ import annotations

import argparse
import copy
import json
import sys
from pathlib import Path
from typing import Callable

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from fmu_plate.initial import IC_FILTER_CUTOFF  # noqa: E402
from fmu_common.parameters import PlateParameters  # noqa: E402
from fmu_plate.plate2d import PlateGrid, PlateModel, PlateState  # noqa: E402

PAPER = PlateParameters()
DT = 1e-3
BLOCKS = [0, 1, 2, 3]  # the paper's state lives in transform indices 0..3
FAMILIES = {"w": slice(0, 3), "alpha": slice(3, 6), "beta": slice(6, 10)}
CUTOFFS = (0.5, 0.75, IC_FILTER_CUTOFF, 1.0)


def model_for(nx: int) -> PlateModel:
    """The paper's plate on the default grid with ``nx`` elements in x, blocks 0..3."""
    return PlateModel(PAPER, PlateGrid(nx=nx), dt_max=DT, blocks=BLOCKS)


def sub_energies(model: PlateModel, z: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
    """``(Omega_a, mechanical energy)`` of the part of ``z`` on the modes in ``mask``."""
    return model.energies(PlateState(0.0, np.where(mask, z, 0.0)))


def unresolved_table(model: PlateModel) -> dict:
    """Shares of the initial energies above each criterion."""
    z = model.initial_state().z
    omega0, mech0 = model.energies(model.initial_state())
    freq = np.abs(model._lam.imag)
    rows = {}
    top30 = freq > 0.7 * freq.max(axis=1, keepdims=True)
    o, e = sub_energies(model, z, top30)
    rows["top 30 % of frequency range"] = {"omega_a": o / omega0, "physical": e / mech0}
    for c in CUTOFFS:
        o, e = sub_energies(model, z, ~model.resolved_modes(c))
        rows[f"kx > {c} pi N"] = {"omega_a": o / omega0, "physical": e / mech0}
    return rows


def carriers(model: PlateModel, cutoff: float, per_block: int = 3) -> list[dict]:
    """Per block, the unresolved modes with the largest share of the initial Omega_a."""
    z = model.initial_state().z
    omega0 = model.energy(model.initial_state())
    out = []
    unresolved = ~model.resolved_modes(cutoff)
    for b, k in enumerate(model.blocks):
        share_b = sub_energies(model, z, np.isin(np.arange(len(model.blocks)), [b])[:, None] & unresolved)[0]
        idx = np.flatnonzero(unresolved[b, : model._n_modes[b]])
        single = []
        for m in idx:
            mask = np.zeros_like(unresolved)
            mask[b, m] = True
            single.append((sub_energies(model, z, mask)[0] / omega0, m))
        single.sort(reverse=True)
        out.append({
            "block": int(k),
            "share": share_b / omega0,
            "top": [{"freq_rad_s": float(abs(model._lam[b, m].imag)),
                     "kx_over_pi_N": float(model._kx[b, m] / model.x_resolution), "share": s}
                    for s, m in single[:per_block]],
        })
    return out


def mode_family(model: PlateModel, b: int, j: int) -> int:
    """0, 1, 2 for the field (w, alpha, beta) that carries most of mode j's kinetic norm in block b."""
    n1, Mx, p = model._n1, model.xel.M, model.params
    ke = np.zeros(3)
    for unit in (1.0, 1j):  # real and imaginary parts of the eigenvector
        z = np.zeros_like(model._lam)
        z[b, j] = unit
        X = model._physical(PlateState(0.0, z))[b]
        ke += [m_f * X[f * n1 : (f + 1) * n1] @ Mx @ X[f * n1 : (f + 1) * n1]
               for f, m_f in enumerate((p.a, p.mu1, p.mu2))]
    return int(np.argmax(ke))


def dispersion(k: int = 1, nx: int = 8) -> dict[str, list[dict]]:
    """Per family of block k: each mode's kx / (pi N) and frequency error against the grid twice finer in x.

    Modes are matched by family and by rank in kx (the m-th mode of a family has
    about m half-waves in x).
    """
    coarse, fine = (PlateModel(PAPER, PlateGrid(nx=n), dt_max=DT, blocks=[k]) for n in (nx, 2 * nx))
    out = {}
    for f, name in enumerate(("w", "alpha", "beta")):
        modes = []
        for model in (coarse, fine):
            idx = [j for j in range(model._n_modes[0]) if mode_family(model, 0, j) == f]
            idx.sort(key=lambda j: model._kx[0, j])
            modes.append(idx)
        rows = []
        for m, (j, jf) in enumerate(zip(modes[0], modes[1])):
            om, om_f = abs(coarse._lam[0, j].imag), abs(fine._lam[0, jf].imag)
            rows.append({"m": m, "kx_over_pi_N": float(coarse._kx[0, j] / coarse.x_resolution),
                         "freq_rad_s": float(om), "rel_error_vs_2x": float(om / om_f - 1.0)})
        out[name] = rows
    return out


def family_shares(model: PlateModel, cutoff: float) -> list[dict]:
    """Unresolved share of the initial Omega_a per block and field family."""
    z = model.initial_state().z
    omega0 = model.energy(model.initial_state())
    unresolved = ~model.resolved_modes(cutoff)
    out = []
    for b, k in enumerate(model.blocks):
        share = {"block": int(k), "w": 0.0, "alpha": 0.0, "beta": 0.0}
        for j in np.flatnonzero(unresolved[b, : model._n_modes[b]]):
            mask = np.zeros_like(unresolved)
            mask[b, j] = True
            share[("w", "alpha", "beta")[mode_family(model, b, j)]] += sub_energies(model, z, mask)[0] / omega0
        out.append(share)
    return out


def genalpha_root(lam: np.ndarray, h: float, rho: float) -> np.ndarray:
    """Principal root of first-order generalized-alpha (Jansen, Whiting, Hulbert) for y' = lam y."""
    am = (3.0 - rho) / (2.0 * (1.0 + rho))
    af = 1.0 / (1.0 + rho)
    g = 0.5 + am - af
    lam = np.asarray(lam, complex)
    # [y, y'] at n+1 from n: A [y1, yd1] = B [y0, yd0]
    A = np.empty(lam.shape + (2, 2), complex)
    B = np.empty_like(A)
    A[..., 0, 0], A[..., 0, 1], A[..., 1, 0], A[..., 1, 1] = 1.0, -g * h, -lam * af, am
    B[..., 0, 0], B[..., 0, 1], B[..., 1, 0], B[..., 1, 1] = 1.0, h * (1 - g), lam * (1 - af), -(1 - am)
    ev = np.linalg.eigvals(np.linalg.solve(A, B))
    pick = np.argmin(np.abs(ev - np.exp(lam * h)[..., None]), axis=-1)
    return np.take_along_axis(ev, pick[..., None], axis=-1)[..., 0]


#: A remedy: (model) -> (initial modal coordinates, per-step factor per mode).
Remedy = Callable[[PlateModel], tuple[np.ndarray, np.ndarray]]


def remedies() -> dict[str, Remedy]:
    def trapezoid(model: PlateModel, lam: np.ndarray | None = None) -> np.ndarray:
        lam = model._lam if lam is None else lam
        return (1.0 + 0.5 * DT * lam) / (1.0 - 0.5 * DT * lam)

    out: dict[str, Remedy] = {"none": lambda m: (m.initial_state().z, trapezoid(m))}
    for c in CUTOFFS:
        out[f"project {c}"] = lambda m, c=c: (m.initial_state(ic_filter=c).z, trapezoid(m))
    for s in (1.0, 10.0):
        out[f"damp {IC_FILTER_CUTOFF} {s:g}/s"] = lambda m, s=s: (
            m.initial_state().z, trapezoid(m, np.where(m.resolved_modes(IC_FILTER_CUTOFF), m._lam, m._lam - s)))
    for r in (0.0, 0.5):
        out[f"gen-alpha {r:g}"] = lambda m, r=r: (m.initial_state().z, genalpha_root(m._lam, DT, r))
    return out


def at(z0: np.ndarray, R: np.ndarray, t: float) -> PlateState:
    """State at t from ``z(0)`` and the per-step factor (t a multiple of DT)."""
    return PlateState(t, z0 * R ** int(round(t / DT)))


def family_distance(a: np.ndarray, b: np.ndarray) -> float:
    return max(float(np.abs(a[s] - b[s]).max() / np.abs(b[s]).max()) for s in FAMILIES.values())


def common_cutoff_convergence(base: PlateModel, fine: PlateModel, z0: np.ndarray, R: np.ndarray,
                              fine_factor: int) -> float:
    """Grid convergence of the resolved part: both grids without the modes above the same x-wavenumber.

    ``z0, R`` is a run on ``base``; its state at t = 10 keeps the modes with
    ``kx <= IC_FILTER_CUTOFF pi N`` of the base grid, and the fine grid's unfiltered
    run is cut at that same wavenumber (a fraction ``1/fine_factor`` as large of
    its own resolution).
    """
    amp = base.free_edge_amplitudes(base.filter_state(at(z0, R, 10.0), IC_FILTER_CUTOFF))
    zf = fine.initial_state(ic_filter=IC_FILTER_CUTOFF / fine_factor).z
    Rf = (1.0 + 0.5 * DT * fine._lam) / (1.0 - 0.5 * DT * fine._lam)
    return family_distance(amp, fine.free_edge_amplitudes(at(zf, Rf, 10.0)))


def evaluate(fine_factor: int = 2) -> dict:
    """Every remedy on the default grid (and twice finer for the grid convergence)."""
    base, fine = model_for(8), PlateModel(PAPER, PlateGrid().refined(fine_factor), dt_max=DT, blocks=BLOCKS)
    ref_amp = ref_res = None
    rows = {}
    times = np.arange(10.0, 61.0, 1.0)
    unresolved = ~base.resolved_modes(IC_FILTER_CUTOFF)
    for name, remedy in remedies().items():
        z0, R = remedy(base)
        amp = base.free_edge_amplitudes(at(z0, R, 10.0))
        zf, Rf = remedy(fine)
        amp_fine = fine.free_edge_amplitudes(at(zf, Rf, 10.0))
        # the resolved part alone: what a remedy must leave unchanged
        res = base.free_edge_amplitudes(base.filter_state(at(z0, R, 10.0), IC_FILTER_CUTOFF))
        if ref_amp is None:
            ref_amp, ref_res = amp, res
        en = np.array([base.energies(at(z0, R, t)) for t in times])
        en_res = np.array([base.energies(base.filter_state(at(z0, R, t), IC_FILTER_CUTOFF)) for t in times])
        s10 = at(z0, R, 10.0)
        left = sub_energies(base, s10.z, unresolved)[0] / base.energy(s10)
        rows[name] = {
            "edge_change_vs_none_t10": family_distance(amp, ref_amp),
            "grid_convergence_t10": family_distance(amp, amp_fine),
            "grid_convergence_common_cutoff_t10": common_cutoff_convergence(base, fine, z0, R, fine_factor),
            "growth_omega_a_10_60": float(np.polyfit(times, np.log(en[:, 0]), 1)[0]),
            "growth_physical_10_60": float(np.polyfit(times, np.log(en[:, 1]), 1)[0]),
            "resolved_edge_change_vs_none_t10": family_distance(res, ref_res),
            "resolved_growth_physical_10_60": float(np.polyfit(times, np.log(en_res[:, 1]), 1)[0]),
            "unresolved_omega_a_share_t10": left,
        }
    for r in rows.values():
        r["resolved_growth_physical_rel_change"] = (
            r["resolved_growth_physical_10_60"] / rows["none"]["resolved_growth_physical_10_60"] - 1)
        r["growth_physical_rel_change"] = r["growth_physical_10_60"] / rows["none"]["growth_physical_10_60"] - 1
        r["growth_omega_a_rel_change"] = r["growth_omega_a_10_60"] / rows["none"]["growth_omega_a_10_60"] - 1
    return rows


def trapezoid_run(model: PlateModel, cutoff: float | None = None, smooth: bool = False) -> np.ndarray:
    """Free-edge amplitudes at t = 10, open loop, from the (filtered, or smooth) initial state."""
    z0 = model.initial_state(ic_filter=cutoff, smooth=smooth).z
    R = (1.0 + 0.5 * DT * model._lam) / (1.0 - 0.5 * DT * model._lam)
    return model.free_edge_amplitudes(at(z0, R, 10.0))


def smooth_convergence() -> float:
    """Grid convergence at t = 10 (default vs twice finer) of the smooth, compatible state (block 1).

    The largest difference of the free-edge amplitudes w_1, alpha_1, beta_1 over the
    largest of them (the state has n = 1 only, so the per-family measure would
    divide by w_1 alone).
    """
    base = PlateModel(PAPER, PlateGrid(), dt_max=DT, blocks=[1])
    fine = PlateModel(PAPER, PlateGrid().refined(2), dt_max=DT, blocks=[1])
    a, b = trapezoid_run(base, smooth=True), trapezoid_run(fine, smooth=True)
    n1 = [0, 3, 7]  # w_1, alpha_1, beta_1: the smooth state has n = 1 only
    # over the largest amplitude: w_1(0, 10) is near a zero crossing (-2.8e-4 against 3.7e-3)
    return float(np.abs(a[n1] - b[n1]).max() / np.abs(b[n1]).max())


def x_refinement(nx_ref: int = 64) -> dict:
    """x refinement alone (y grid fixed): distance at t = 10 to ``nx_ref`` unfiltered, raw and filtered."""
    ref = trapezoid_run(model_for(nx_ref))
    out = {}
    for nx in (8, 16, 32):
        m = model_for(nx)
        out[f"nx={nx}"] = {"unfiltered": family_distance(trapezoid_run(m), ref),
                           "filtered": family_distance(trapezoid_run(m, IC_FILTER_CUTOFF), ref)}
    return out


def damped_model(model: PlateModel, cutoff: float, sigma: float) -> PlateModel:
    """Candidate (b): a copy of ``model`` whose modes above ``cutoff`` decay at ``sigma`` 1/s more.

    Only the eigenvalues change (the step factors and input gains follow from them);
    the benchmark uses it to measure the candidate, the plant does not offer it.
    """
    out = copy.copy(model)
    out._lam = np.where(model.resolved_modes(cutoff), model._lam, model._lam - sigma)
    out._step_cache = {}
    return out


def closed_loop(stop: float = 12.0) -> dict:
    """The collocated controller (delta = 1, l = 20) on the undamped plate, in process, from three states.

    The same numerics and exchange order as the two FMUs (:func:`plate_studies.inprocess.run_inprocess`):
    plant step, both edges' measurements, controller step. Records E(t)/E(0) of
    Omega_a every 2 s and, at ``stop``, the share of Omega_a on the modes above
    the filter's cutoff, per block, and the largest single carriers among those
    modes (the modes are not orthogonal in Omega_a, so single shares do not add up).
    """
    from fmu_controller.controller import ControllerSettings
    from plate_studies.inprocess import run_inprocess

    settings = ControllerSettings(delta=(1.0, 1.0, 1.0), l=(20.0, 20.0, 20.0))
    plain = PlateModel(PAPER, PlateGrid(stations=settings.stations), dt_max=DT)
    damped = damped_model(plain, IC_FILTER_CUTOFF, 10.0)
    unresolved = ~plain.resolved_modes(IC_FILTER_CUTOFF)
    out = {}
    for label, plant, kw in (("paper", plain, {}), ("paper, ic_filter", plain, {"ic_filter": IC_FILTER_CUTOFF}),
                             ("smooth", plain, {"smooth": True}),
                             (f"paper, damp {IC_FILTER_CUTOFF} 10/s", damped, {}),
                             (f"smooth, damp {IC_FILTER_CUTOFF} 10/s", damped, {"smooth": True})):
        run = run_inprocess(settings=settings, stop=stop, step=DT, record_every=2000, plant=plant,
                            state=plant.initial_state(**kw))
        ratios = {f"{t:g}": e / run.energy[0] for t, e in zip(run.time[1:], run.energy[1:])}
        state = run.state
        e_end = plant.energy(state)
        blocks = {int(k): plant.energy(PlateState(0.0, np.where(np.arange(len(plant.blocks))[:, None] == b,
                                                                  state.z, 0.0))) / e_end
                  for b, k in enumerate(plant.blocks)}
        top_blocks = sorted(blocks, key=blocks.get, reverse=True)[:3]
        single = sorted(((abs(state.z[b, m]) ** 2 * plant.energy(PlateState(0.0, np.where(
            (np.arange(len(plant.blocks))[:, None] == b) & (np.arange(state.z.shape[1]) == m), 1.0 + 0j, 0.0))),
            b, m) for b in top_blocks for m in np.flatnonzero(unresolved[b, : plant._n_modes[b]])), reverse=True)[:5]
        out[label] = {
            "E_over_E0": ratios,
            "unresolved_share_at_stop": sub_energies(plant, state.z, unresolved)[0] / e_end,
            "block_shares_at_stop": {k: blocks[k] for k in top_blocks},
            "top_modes_at_stop": [{"block": int(plant.blocks[b]), "freq_rad_s": float(abs(plant._lam[b, m].imag)),
                                   "kx_over_pi_N": float(plant._kx[b, m] / plant.x_resolution),
                                   "share": float(e / e_end)} for e, b, m in single],
        }
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print JSON instead of tables")
    parser.add_argument("--x-refinement", action="store_true",
                        help="also refine x alone up to nx = 64 (about 30 s more)")
    parser.add_argument("--closed-loop", action="store_true",
                        help="also run the collocated controller in process (five runs, about 2 min more)")
    args = parser.parse_args(argv)
    result = {"unresolved": {}, "carriers": {}, "families": {}}
    for nx in (8, 16):
        model = model_for(nx)
        result["unresolved"][f"nx={nx}"] = unresolved_table(model)
        result["carriers"][f"nx={nx}"] = carriers(model, IC_FILTER_CUTOFF)
        result["families"][f"nx={nx}"] = family_shares(model, IC_FILTER_CUTOFF)
    result["dispersion_k1_nx8"] = dispersion()
    omegas = np.array([7.0, 60.0, 90.0, 349.0])  # dominant mode; w outlier branch; beta branch top (nx = 8)
    result["genalpha_decay_rate_per_s"] = {
        f"rho_inf={r:g}": dict(zip((f"{o:g} rad/s" for o in omegas),
                                   (-np.log(np.abs(genalpha_root(1j * omegas, DT, r))) / DT).tolist()))
        for r in (0.0, 0.5)}
    result["remedies"] = evaluate()
    result["smooth_grid_convergence_t10"] = smooth_convergence()
    if args.x_refinement:
        result["x_refinement"] = x_refinement()
    if args.closed_loop:
        result["closed_loop"] = closed_loop()
    if args.json:
        print(json.dumps(result, indent=1))
        return 0
    print("1. Share of the paper's initial state in unresolved eigenmodes (N = nx x_order)")
    for grid, rows in result["unresolved"].items():
        for label, r in rows.items():
            print(f"   {grid:6s} {label:30s} Omega_a {r['omega_a']:.2e}   mechanical {r['physical']:.2e}")
    print(f"2. Carriers of the unresolved part (kx > {IC_FILTER_CUTOFF} pi N): share of Omega_a(0)")
    for grid, blocks in result["carriers"].items():
        for b in blocks:
            top = ", ".join(f"{t['freq_rad_s']:.0f} rad/s (kx/pi N {t['kx_over_pi_N']:.2f}, {t['share']:.1e})"
                            for t in b["top"])
            print(f"   {grid:6s} k = {b['block']}: {b['share']:.2e}; {top}")
    print("   by field family (the mode's largest kinetic part), share of Omega_a(0):")
    for grid, blocks in result["families"].items():
        for b in blocks:
            print(f"   {grid:6s} k = {b['block']}: w {b['w']:.2e}  alpha {b['alpha']:.2e}  beta {b['beta']:.2e}")
    print("   frequency error of block k = 1 (nx = 8) against nx = 16, every 4th mode of each family:")
    for fam, rows in result["dispersion_k1_nx8"].items():
        print(f"   {fam:5s} " + "  ".join(f"{r['kx_over_pi_N']:.2f}:{r['rel_error_vs_2x']:+.0e}" for r in rows[::4]))
    print("3. Remedies, open loop, default grid (nx = 8), dt = 1 ms")
    for label, rates in result["genalpha_decay_rate_per_s"].items():
        print(f"   gen-alpha {label} decay rate at dt = 1 ms: "
              + ", ".join(f"{o}: {v:.1e} /s" for o, v in rates.items()))
    print(f"   {'remedy':22s} {'edge change t=10':>16s} {'grid conv t=10':>14s} {'same cutoff':>11s} "
          f"{'growth Omega_a':>14s} {'growth mech':>12s} {'rel. change':>11s} {'unresolved t=10':>15s}")
    for name, r in result["remedies"].items():
        print(f"   {name:22s} {r['edge_change_vs_none_t10']:16.2e} {r['grid_convergence_t10']:14.2e} "
              f"{r['grid_convergence_common_cutoff_t10']:11.2e} "
              f"{r['growth_omega_a_10_60']:14.5f} {r['growth_physical_10_60']:12.6f} "
              f"{r['growth_physical_rel_change']:+11.1e} {r['unresolved_omega_a_share_t10']:15.2e}")
    print(f"   smooth, compatible state (ic_smooth): grid convergence at t = 10 "
          f"{result['smooth_grid_convergence_t10']:.2e} (largest difference of w_1, alpha_1, beta_1 over the largest)")
    if "x_refinement" in result:
        print("   x refinement alone, distance at t = 10 to nx = 64 unfiltered:")
        for grid, r in result["x_refinement"].items():
            print(f"   {grid:6s} unfiltered {r['unfiltered']:.2e}   filtered {r['filtered']:.2e}")
    if "closed_loop" in result:
        print("4. Closed loop in process: collocated controller, delta = 1, l = 20, undamped plate, default grid")
        for label, r in result["closed_loop"].items():
            ratios = "  ".join(f"E({t})/E0 {v:.2e}" for t, v in r["E_over_E0"].items())
            print(f"   {label:26s} {ratios}")
            blocks = ", ".join(f"k = {k}: {v:.2f}" for k, v in r["block_shares_at_stop"].items())
            modes = ", ".join(f"{m['freq_rad_s']:.0f} rad/s (k = {m['block']}, kx/pi N {m['kx_over_pi_N']:.2f}, "
                              f"{m['share']:.2f})" for m in r["top_modes_at_stop"][:4])
            print(f"   {'':26s} at the end: outlier-branch share {r['unresolved_share_at_stop']:.2f}; "
                  f"blocks {blocks}; outlier modes {modes}")
    print(f"   resolved part only (modes kx <= {IC_FILTER_CUTOFF} pi N of each run's state):")
    print(f"   {'remedy':22s} {'edge change t=10':>16s} {'growth mech':>12s} {'rel. change':>11s}")
    for name, r in result["remedies"].items():
        print(f"   {name:22s} {r['resolved_edge_change_vs_none_t10']:16.2e} "
              f"{r['resolved_growth_physical_10_60']:12.6f} {r['resolved_growth_physical_rel_change']:+11.1e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
