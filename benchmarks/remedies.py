"""Robustness of the collocated output feedback: the cap on delta and three remedies.

Continuous-time closed-loop spectra of one mode: the project's modal Riemann plant
(:class:`verification.modal_sim.RiemannPlant`, physical inputs) on a grid finer than
the observer's, the collocated observer (:class:`fmu_controller.observer.ModalObserver`,
``x1_condition="collocated"``) and the law of
:class:`fmu_controller.output_feedback.OutputFeedback`. See ``docs/robustness_remedies.md``.

Sections (``--section``, repeatable; default all):

``cap``
    spectral abscissa versus delta at observer_nx 50 and 100 (plant 200 cells).
``mechanism``
    the capping eigenmode (frequency, energy split plant / observer error, families)
    versus observer cells, delta, l, n, plant grid and the orders of both schemes.
``remedies``
    before / after tables of (a) a kept fraction ``rho`` of the reflection at x = 1,
    (b) a first-order low-pass filter on the loads (all of them, or only the part
    computed from the observer state), (c) other observer discretizations.
``parts``
    matched grids, where the loop separates: the observer error's own abscissa and the
    law's on the discrete plant, against delta and the grid.
``band_limit``
    the law's integrals read a spatially low-passed estimate (candidate (d) of the cap).
``grid_lq``
    a law and an observer designed on the observer's grid model (shifted Riccati), on
    finer plants.
``hold_order``
    the loop sampled at 1 ms with the edge terms held, or extrapolated through 2 and 3
    samples (``x1_extrapolation_order``), beside the continuous loop.
``plate_orders``
    the closed loop through both FMUs (10 s at 1 ms, N = 3, l = 20) with extrapolation
    orders 2 and 3: energy rate and E(10)/E(0).

Run ``python benchmarks/remedies.py [--json] [--section cap ...]``.
"""
from __future__ import annotations

import argparse
import functools
import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fmu_common.parameters import PlateParameters  # noqa: E402
from fmu_controller.kernels import StateFeedbackDesign, feedback_gains  # noqa: E402
from verification.modal_sim import RiemannPlant  # noqa: E402
from fmu_controller.observer import ModalObserver  # noqa: E402
from fmu_controller.observer_kernels import ObserverDesign  # noqa: E402
from fmu_controller.output_feedback import OutputFeedback  # noqa: E402
from fmu_controller.riemann import RiemannModel  # noqa: E402
from fmu_controller.state_feedback import StateFeedbackLaw  # noqa: E402
from verification.closed_loop import closed_loop, plant_measurement  # noqa: E402

PARAMS = PlateParameters()


# --------------------------------------------------------------------------------------
# building blocks
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Case:
    """One closed loop: mode, design rate, grids and schemes.

    Parameters
    ----------
    n : int
        Fourier mode.
    delta : float
        Assigned rate ``delta1 = delta2 = delta3``.
    obs_nx, plant_nx : int
        Cells of the observer and of the plant.
    l : float
        Observer gains ``L1 = L2 = L3``.
    order, plant_order : int
        Orders (1, 3, 5) of the upwind-biased differences of observer and plant.
    """

    n: int = 1
    delta: float = 2.0
    obs_nx: int = 50
    plant_nx: int = 200
    l: float = 20.0
    order: int = 5
    plant_order: int = 5


@functools.lru_cache(maxsize=16)
def observer(n: int, obs_nx: int, l: float, order: int) -> ModalObserver:
    """Collocated observer (kernels on the observer grid, as in the reference runs)."""
    design = ObserverDesign((l, l, l), x1_condition="collocated")
    return ModalObserver(PARAMS, n, design, nx=obs_nx, order=order, kernel_nx=obs_nx)


@functools.lru_cache(maxsize=16)
def plant(n: int, nx: int, order: int = 5) -> RiemannPlant:
    """Modal plant with physical inputs."""
    return RiemannPlant(RiemannModel(PARAMS, n), nx=nx, input="physical", order=order)


@functools.lru_cache(maxsize=64)
def law(n: int, delta: float, obs_nx: int) -> StateFeedbackLaw:
    """State-feedback weights (kernels at dx = 0.01) on the observer grid."""
    g = feedback_gains(PARAMS, n, StateFeedbackDesign((delta, delta, delta)), dx=0.01)
    return StateFeedbackLaw(g, np.linspace(0.0, 1.0, obs_nx + 1))


class KeptReflectionFeedback(OutputFeedback):
    """Collocated law that keeps a fraction ``rho`` of the reflection at x = 1.

    The law of :class:`OutputFeedback` sets ``Z(1) = U_in`` (the reflection
    ``R1 Y(1)`` of the plate's edge is cancelled with the measured ``Y(1)``).
    This one sets ``Z(1) = U_in + rho R1 Y(1)``, i.e. the loads are
    ``physical_input(U_in + rho R1 Y(1), Y(1), alpha(1))``, so that the target
    system has ``sigma(1) = rho R1 psi(1)`` (Auriol et al., IEEE TAC 2018).

    Parameters
    ----------
    observer : ModalObserver
        A collocated observer.
    law : StateFeedbackLaw
        Weights on the observer grid.
    rho : float
        Kept fraction, ``0 <= rho < 1``; 0 is :class:`OutputFeedback`.
    """

    def __init__(self, observer: ModalObserver, law: StateFeedbackLaw, rho: float) -> None:
        super().__init__(observer, law.Kz, law.Ky, law.Kx)
        if not observer.collocated:
            raise ValueError("the kept reflection is defined here for the collocated observer")
        self.rho = float(rho)
        ob, m, nm, N = observer, observer.model, observer.n_meas, observer.N
        Grow = np.hstack([self.Kz.reshape(3, 3 * N), self.Ky.reshape(3, 3 * N), np.zeros((3, 3))])
        Uin_s, Uin_u = Grow @ ob.P_s, Grow @ ob.P_u
        Uin_u[:, 3:6] += self.Kx
        P1 = np.stack([m.physical_input(e, np.zeros(3), 0.0) for e in np.eye(3)], axis=1)
        P2 = np.stack([m.physical_input(np.zeros(3), e, 0.0) for e in np.eye(3)], axis=1)
        p3 = m.physical_input(np.zeros(3), np.zeros(3), 1.0)
        R1 = ob._x1_map()[1]
        P2 = P2 + self.rho * P1 @ R1
        Ms = P1 @ Uin_s + P2 @ ob.Y1_s + np.outer(p3, ob.a1_s)
        Mu = P1 @ Uin_u + P2 @ ob.Y1_u + np.outer(p3, ob.a1_u)
        H = np.linalg.inv(np.eye(3) - Mu[:, nm:nm + 3])
        self.Gs, self.Gy = H @ Ms, H @ Mu[:, :nm]
        self._build_step()


def feedback(case: Case, rho: float = 0.0) -> OutputFeedback:
    """The output feedback of ``case`` (``rho > 0``: :class:`KeptReflectionFeedback`)."""
    ob = observer(case.n, case.obs_nx, case.l, case.order)
    lw = law(case.n, case.delta, case.obs_nx)
    if rho:
        return KeptReflectionFeedback(ob, lw, rho)
    return OutputFeedback.from_law(ob, lw)


def filtered_closed_loop(of: OutputFeedback, pl: RiemannPlant, wc: float, part: str = "all") -> np.ndarray:
    """Closed loop with a first-order low-pass filter ``wc/(s + wc)`` on the loads.

    Parameters
    ----------
    of : OutputFeedback
        The law ``U_c = Gs s_o + Gy y``.
    pl : RiemannPlant
        Physical-input plant.
    wc : float
        Cut-off (rad/s).
    part : {"all", "estimate"}
        ``"all"``: ``f' = wc (U_c - f)``, the applied loads are ``U = f``.
        ``"estimate"``: only the observer-state part is filtered,
        ``f' = wc (Gs s_o - f)``, ``U = f + Gy y`` (the measured pointwise terms
        at x = 1 and X stay unfiltered).

    Returns
    -------
    ndarray
        Matrix on ``[s_plant; s_observer; f]``; the observer is fed the applied ``U``.
    """
    Cy, Dy = plant_measurement(of, pl)
    ob = of.observer
    npl, no, nm = pl.n_state, ob.n_state, ob.n_meas
    By, BU = ob.B[:, :nm], ob.B[:, nm:]
    n = npl + no + 3
    # applied U = Ms s_p + Mo s_o + Mf f ; y = Cy s_p + Dy U
    Ms, Mo, Mf = np.zeros((3, npl)), np.zeros((3, no)), np.eye(3)
    if part == "estimate":
        H = np.linalg.inv(np.eye(3) - of.Gy @ Dy)
        Ms, Mf = H @ of.Gy @ Cy, H
    elif part != "all":
        raise ValueError(f"part = {part!r}")
    # y = Cy s_p + Dy U
    Ys, Yo, Yf = Cy + Dy @ Ms, Dy @ Mo, Dy @ Mf
    A = np.zeros((n, n))
    ip, io, jf = slice(0, npl), slice(npl, npl + no), slice(npl + no, n)
    A[ip, ip] = pl.A + pl.B @ Ms
    A[ip, io] = pl.B @ Mo
    A[ip, jf] = pl.B @ Mf
    A[io, ip] = By @ Ys + BU @ Ms
    A[io, io] = ob.A + By @ Yo + BU @ Mo
    A[io, jf] = By @ Yf + BU @ Mf
    if part == "all":       # f' = wc (Gs s_o + Gy y - f)
        A[jf, ip] = wc * of.Gy @ Ys
        A[jf, io] = wc * (of.Gs + of.Gy @ Yo)
        A[jf, jf] = wc * (of.Gy @ Yf - np.eye(3))
    else:                   # f' = wc (Gs s_o - f)
        A[jf, io] = wc * of.Gs
        A[jf, jf] = -wc * np.eye(3)
    return A


def abscissa(A: np.ndarray) -> tuple[float, float]:
    """Spectral abscissa and the |imaginary part| of the eigenvalue that sets it."""
    ev = np.linalg.eigvals(A)
    k = int(np.argmax(ev.real))
    return float(ev[k].real), float(abs(ev[k].imag))


def loop(case: Case, rho: float = 0.0, wc: float | None = None, part: str = "all") -> np.ndarray:
    """Closed-loop matrix of ``case`` with the optional remedies."""
    of = feedback(case, rho)
    pl = plant(case.n, case.plant_nx, case.plant_order)
    if wc is None:
        return closed_loop(of, pl)
    return filtered_closed_loop(of, pl, wc, part)


# --------------------------------------------------------------------------------------
# the capping eigenmode
# --------------------------------------------------------------------------------------
def _restriction(pl: RiemannPlant, ob: ModalObserver) -> np.ndarray:
    """Indices of the plant state at the observer's state entries (nested grids)."""
    r = pl.nx // ob.nx
    if r * ob.nx != pl.nx:
        raise ValueError("the plant grid must be a multiple of the observer grid")
    z = [c * pl.nx + j * r for c in range(3) for j in range(ob.nx)]
    y = [3 * pl.nx + c * pl.nx + j * r - 1 for c in range(3) for j in range(1, ob.nx + 1)]
    return np.array(z + y + [6 * pl.nx + c for c in range(3)])


def _family_energy(v: np.ndarray, nx: int) -> np.ndarray:
    """L2 energy (dx-weighted) of Z_c, Y_c (c = 0, 1, 2) and of X in a state vector."""
    h = 1.0 / nx
    Z = np.abs(v[:3 * nx].reshape(3, nx)) ** 2
    Y = np.abs(v[3 * nx:6 * nx].reshape(3, nx)) ** 2
    return np.concatenate([h * Z.sum(1), h * Y.sum(1), [np.sum(np.abs(v[6 * nx:]) ** 2)]])


def capping_mode(case: Case, rho: float = 0.0) -> dict:
    """Eigenvalue with the largest real part and where its eigenvector lives.

    Returns a dict with the eigenvalue, ``error_fraction`` (energy of the
    observer error ``e = R s_plant - s_observer`` over the sum of the plant's and
    the error's energies), the family split of the plant part (``Z0..Z2, Y0..Y2, X``),
    the family with most of the error, and ``kh`` = ``omega h_obs / lambda_c``
    (radians per observer cell) for each family at the mode's frequency.
    """
    of = feedback(case, rho)
    pl = plant(case.n, case.plant_nx, case.plant_order)
    ob = of.observer
    A = closed_loop(of, pl)
    ev, V = np.linalg.eig(A)
    k = int(np.argmax(ev.real))
    v = V[:, k]
    sp, so = v[:pl.n_state], v[pl.n_state:]
    e = sp[_restriction(pl, ob)] - so
    Ep, Ee = _family_energy(sp, pl.nx), _family_energy(e, ob.nx)
    lam = ob.model.lam
    w = abs(ev[k].imag)
    Z, Y = _plant_fields(of, pl, sp, so)
    slope = np.polyfit(pl.x[pl.nx // 10:], np.log(np.abs(Y[0, pl.nx // 10:])), 1)[0]
    names = ["Z0", "Z1", "Z2", "Y0", "Y1", "Y2", "X"]
    return {
        **asdict(case), "rho": rho, "re": float(ev[k].real), "omega": float(w),
        "error_fraction": float(Ee.sum() / (Ee.sum() + Ep.sum())),
        "plant_split": {nm: round(float(x / Ep.sum()), 4) for nm, x in zip(names, Ep)},
        "error_split": {nm: round(float(x / Ee.sum()), 4) for nm, x in zip(names, Ee)},
        "kh": [round(float(w / lam[c] / ob.nx), 3) for c in range(3)],
        # |q| grows towards x = 1 like exp(-re x / lambda_0) for a wave decaying at rate -re
        "Y0_log_slope": round(float(slope), 3), "expected_slope": round(float(-ev[k].real / lam[0]), 3),
        # the reflection that closes the loop: Z0(1)/Y0(1) (zero for the nominal design)
        "Z0_over_Y0_at_1": float(abs(Z[0, -1]) / abs(Y[0, -1])),
        "exp_minus_re_T0": float(np.exp(ev[k].real * 2.0 / lam[0])),
    }


def _plant_fields(of: OutputFeedback, pl: RiemannPlant, sp: np.ndarray, so: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Full-grid ``Z``, ``Y`` of the plant part of a closed-loop eigenvector (loads from the law)."""
    Cy, Dy = plant_measurement(of, pl)
    U = np.linalg.solve(np.eye(3) - of.Gy @ Dy, of.Gs @ so + of.Gy @ Cy @ sp)
    v = pl.P_s @ sp + pl.P_u @ U
    N = pl.N
    return v[:3 * N].reshape(3, N), v[3 * N:6 * N].reshape(3, N)


def cap_scan(obs_nx: int, deltas: tuple[float, ...], plant_nx: int = 200, n: int = 1) -> dict:
    """Abscissa versus delta and the cap (largest delta within 5 % of -delta; best abscissa)."""
    rows = []
    for d in deltas:
        a, w = abscissa(loop(Case(n=n, delta=d, obs_nx=obs_nx, plant_nx=plant_nx)))
        rows.append({"delta": d, "abscissa": round(a, 4), "omega": round(w, 2)})
    ok = [r["delta"] for r in rows if r["abscissa"] <= -0.95 * r["delta"]]
    best = min(rows, key=lambda r: r["abscissa"])
    return {"obs_nx": obs_nx, "plant_nx": plant_nx, "n": n, "rows": rows,
            "cap_delta_5pct": max(ok) if ok else None, "best": best}


# --------------------------------------------------------------------------------------
# sections
# --------------------------------------------------------------------------------------
def section_cap() -> dict:
    """Cap on delta at observer_nx 50 and 100 (plant 200, n = 1) and matched grids."""
    deltas = (0.5, 1.0, 1.25, 1.5, 1.6, 1.7, 1.75, 2.0, 2.1, 2.25, 2.5, 3.0, 4.0)
    out = {"scans": [cap_scan(50, deltas), cap_scan(100, deltas)]}
    out["matched"] = [{"obs_nx": 50, "plant_nx": 50, "delta": d,
                       "abscissa": round(abscissa(loop(Case(delta=d, plant_nx=50)))[0], 4)} for d in (2.0, 4.0)]
    return out


def _abscissa_row(case: Case, **extra) -> dict:
    a, w = abscissa(loop(case))
    return {**asdict(case), **extra, "abscissa": round(a, 4), "omega": round(w, 2)}


def section_mechanism() -> dict:
    """The capping eigenmode and how the cap moves with grids, orders, delta, l and n."""
    modes = [capping_mode(Case(delta=2.0, obs_nx=nx, plant_nx=4 * nx if nx < 100 else 200))
             for nx in (25, 50, 100)]
    modes.append(capping_mode(Case(delta=4.0)))
    sweeps = {
        "plant_grid": [_abscissa_row(Case(plant_nx=p)) for p in (50, 75, 100, 150, 200, 300)],
        "l": [_abscissa_row(Case(l=l)) for l in (5.0, 10.0, 20.0, 40.0)],
        "n": [_abscissa_row(Case(n=n)) for n in (0, 1, 2, 3)],
        "delta": [_abscissa_row(Case(delta=d)) for d in (1.5, 2.0, 3.0, 4.0, 6.0)],
        # the observer's scheme against a plant of another scheme on the observer's grid
        "scheme_only": [_abscissa_row(Case(plant_nx=50, order=o, plant_order=po))
                        for o, po in ((5, 5), (5, 3), (3, 5), (5, 1), (1, 5))],
        "observer_order": [_abscissa_row(Case(plant_nx=p, order=o)) for o in (1, 3, 5) for p in (100, 200)],
    }
    return {"modes": modes, "sweeps": sweeps}


def section_remedies() -> dict:
    """Before / after tables of the three remedies, plus scans of rho and wc."""
    variants = [("baseline", {}, {}),
                ("rho=0.25", {"rho": 0.25}, {}), ("rho=0.5", {"rho": 0.5}, {}),
                ("filter all wc=50", {"wc": 50.0}, {}), ("filter all wc=200", {"wc": 200.0}, {}),
                ("filter estimate wc=10", {"wc": 10.0, "part": "estimate"}, {}),
                ("filter estimate wc=30", {"wc": 30.0, "part": "estimate"}, {}),
                ("filter estimate wc=100", {"wc": 100.0, "part": "estimate"}, {}),
                ("observer order 3", {}, {"order": 3}), ("observer order 1", {}, {"order": 1}),
                ("observer 100 cells", {}, {"obs_nx": 100})]
    table = []
    for name, kw, cw in variants:
        for n in (1, 3):
            for d in (1.0, 2.0, 4.0):
                for p in (100, 200):
                    c = Case(n=n, delta=d, plant_nx=p, **cw)
                    a, w = abscissa(loop(c, **kw))
                    table.append({"remedy": name, "n": n, "delta": d, "obs_nx": c.obs_nx, "plant_nx": p,
                                  "abscissa": round(a, 4), "omega": round(w, 2)})
    c2, m2 = Case(delta=2.0), Case(delta=2.0, plant_nx=50)
    rho_scan = [{"rho": r, "abscissa_200": round(abscissa(loop(c2, rho=r))[0], 4),
                 "abscissa_matched": round(abscissa(loop(m2, rho=r))[0], 4)} for r in (0.0, 0.1, 0.25, 0.5, 0.75)]
    wc_scan = [{"wc": wc, **{f"{part}_{tag}": round(abscissa(loop(cc, wc=wc, part=part))[0], 4)
                             for part in ("all", "estimate") for tag, cc in (("200", c2), ("matched", m2))}}
               for wc in (3.0, 10.0, 30.0, 100.0, 300.0, 1000.0)]
    return {"table": table, "rho_scan": rho_scan, "wc_scan": wc_scan}


def section_parts() -> dict:
    """Matched grids: the loop's spectrum is the observer error's and the law's on the grid plant.

    On a plant of the observer's grid and scheme the error ``e = s_plant - s_observer``
    obeys ``e' = A e`` (:meth:`ModalObserver.spectrum`), so the closed loop's abscissa is
    the larger of the error's and of the state feedback's on the grid plant.
    """
    rows = []
    for nx in (50, 100, 200):
        obs = observer(1, nx, 20.0, 5).spectrum()[0]
        for d in (2.0, 5.0):
            a, w = abscissa(loop(Case(delta=d, obs_nx=nx, plant_nx=nx)))
            rows.append({"nx": nx, "delta": d, "loop": round(a, 4), "loop_omega": round(w, 2),
                         "observer_error": round(float(obs.real), 4), "error_omega": round(float(abs(obs.imag)), 2)})
    return {"rows": rows}


def low_pass(nodes: int, cells: float) -> np.ndarray:
    """Cosine-series low-pass on ``nodes`` grid values: waves of fewer than ``cells`` cells
    per wavelength removed, a raised-cosine ramp up to ``1.5 cells``."""
    import scipy.fft as sf

    k = np.arange(nodes)
    span = np.where(k > 0, 2.0 * (nodes - 1) / np.maximum(k, 1), np.inf)   # cells per wavelength
    g = 0.5 - 0.5 * np.cos(np.pi * np.clip((span - cells) / (0.5 * cells), 0.0, 1.0))
    return sf.idct(g[:, None] * sf.dct(np.eye(nodes), type=1, axis=0), type=1, axis=0)


def band_limited_feedback(case: Case, cells: float) -> OutputFeedback:
    """The law of ``case`` with its integrals on the low-passed estimate (:func:`low_pass`)."""
    of = feedback(case)
    F = low_pass(of.observer.N, cells)
    Kz, Ky = (np.einsum("icj,jk->ick", K, F) for K in (of.Kz, of.Ky))
    return OutputFeedback(of.observer, Kz, Ky, of.Kx)


def section_band_limit() -> dict:
    """Abscissa with the law's integrals band-limited to ``cells`` cells per wavelength or more."""
    rows = []
    for cells in (0.0, 8.0, 16.0, 24.0, 50.0):
        for d in (2.0, 5.0):
            c = Case(delta=d, plant_nx=100)
            of = band_limited_feedback(c, cells) if cells else feedback(c)
            a, w = abscissa(closed_loop(of, plant(c.n, c.plant_nx)))
            rows.append({"cells": cells, "delta": d, "abscissa": round(a, 4), "omega": round(w, 2)})
    return {"rows": rows}


def grid_lq_loop(delta: float, r: float, plant_nx: int, obs_nx: int = 50, n: int = 1) -> np.ndarray:
    """Plant of ``plant_nx`` cells with a law and observer designed on the ``obs_nx``-cell plant.

    Both by the Riccati equation shifted by ``delta`` (all eigenvalues of the design model's
    loop left of ``-delta``; Anderson and Moore's prescribed degree of stability), state
    weight ``I / obs_nx``, input and measurement weights ``r I``; the controller reads the
    collocated measurements.
    """
    import scipy.linalg as sla

    ref = feedback(Case(n=n, obs_nx=obs_nx))          # only for the collocated measurement layout
    d = plant(n, obs_nx)
    C, D = plant_measurement(ref, d)
    ns = d.n_state
    As = d.A + delta * np.eye(ns)
    Q = np.eye(ns) / obs_nx
    K = d.B.T @ sla.solve_continuous_are(As, d.B, Q, r * np.eye(3)) / r
    L = sla.solve_continuous_are(As.T, C.T, Q, r * np.eye(C.shape[0])) @ C.T / r
    p = plant(n, plant_nx)
    Cp, Dp = plant_measurement(ref, p)
    npl = p.n_state
    M = np.zeros((npl + ns, npl + ns))
    M[:npl, :npl], M[:npl, npl:] = p.A, -p.B @ K
    M[npl:, :npl] = L @ Cp
    M[npl:, npl:] = d.A - L @ C - (d.B - L @ D) @ K - L @ Dp @ K
    return M


def section_grid_lq() -> dict:
    """The grid-model design on the matched plant and on plants 2x and 4x finer (n = 1, 50 cells)."""
    rows = []
    for d in (2.0, 5.0):
        for r in (1e-2, 1.0):
            for p in (50, 100, 200):
                a, w = abscissa(grid_lq_loop(d, r, p))
                rows.append({"delta": d, "r": r, "plant_nx": p, "abscissa": round(a, 4), "omega": round(w, 2)})
    return {"rows": rows}


def section_hold_order() -> dict:
    """Sampled at 1 ms, Gauss-Seidel, n = 1: the held edge terms (``x1_extrapolation = 0``) and
    the extrapolations of order 2 and 3 at ``x1_extrapolation = 0.5``, with the continuous loop."""
    from verification.spectra import SpectrumCase, closed_loop_abscissa, sampled_abscissa

    rows = []
    for onx, pnx in ((100, 100), (100, 200), (50, 50)):
        for d in (2.0, 5.0):
            sc = SpectrumCase("collocated", 1, d, onx, pnx)
            row = {"observer_nx": onx, "plant_nx": pnx, "delta": d,
                   "continuous": round(closed_loop_abscissa(sc)[0], 4),
                   "held": round(sampled_abscissa(sc, 1e-3, x1_extrapolation=0.0, x1_extrapolation_order=2)[0], 4)}
            for order in (2, 3):
                row[f"order{order}"] = round(sampled_abscissa(sc, 1e-3, x1_extrapolation=0.5,
                                                              x1_extrapolation_order=order)[0], 4)
            rows.append(row)
    return {"rows": rows}


def section_plate_orders() -> dict:
    """Both FMUs, orders 2 and 3 of the edge extrapolation, on the plate at its defaults."""
    from fmu_build import build
    from plate_studies.sweep import Case, CaseOptions, FmuBundle, local_client, run_sweep

    runs = [(1.0, 50, True), (5.0, 50, True), (5.0, 50, False), (2.0, 100, True), (5.0, 100, True)]
    cases = []
    for order in (2, 3):
        for d, onx, smooth in runs:
            ctrl = {"observer_nx": onx, "x1_extrapolation_order": order,
                    **{f"delta{i}": d for i in (1, 2, 3)}, **{f"l{i}": 20.0 for i in (1, 2, 3)}}
            labels = {"order": order, "delta": d, "observer_nx": onx, "ic": "smooth" if smooth else "filtered"}
            cases.append(Case(f"o{order}-d{d:g}-n{onx}-{labels['ic']}", controller=ctrl, labels=labels,
                              plant={"ic_smooth": smooth, "ic_filter": not smooth},
                              options=CaseOptions(fit_start=3.5 * 3 ** 0.5)))
    bundle = FmuBundle.from_paths(build(Path(__file__).resolve().parents[1] / "dist", quiet=True))
    with local_client(2) as client:
        rows = run_sweep(cases, bundle, client=client, title="plate_orders")
    keys = ("order", "delta", "observer_nx", "ic", "decay_rate", "energy_ratio", "status")
    return {"rows": [{k: r.get(k) for k in keys} for r in rows]}


SECTIONS = {"cap": section_cap, "mechanism": section_mechanism, "remedies": section_remedies,
            "parts": section_parts, "band_limit": section_band_limit, "grid_lq": section_grid_lq,
            "hold_order": section_hold_order, "plate_orders": section_plate_orders}


def _print(name: str, res: dict) -> None:
    """Plain-text tables of one section."""
    print(f"== {name}")
    for key, val in res.items():
        rows = val if isinstance(val, list) else [val]
        if isinstance(val, dict) and all(isinstance(v, list) for v in val.values()):
            for k2, v2 in val.items():
                print(f"-- {key}/{k2}")
                for r in v2:
                    print("  ", json.dumps(r))
            continue
        print(f"-- {key}")
        for r in rows:
            print("  ", json.dumps(r))


def main(argv: list[str] | None = None) -> int:
    """Command line: ``--json`` prints one JSON object, ``--section`` selects sections."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--section", action="append", choices=sorted(SECTIONS), help="section(s) to run")
    args = ap.parse_args(argv)
    out: dict = {}
    for name in args.section or list(SECTIONS):
        t0 = time.time()
        out[name] = SECTIONS[name]()
        out[name]["seconds"] = round(time.time() - t0, 1)
        if not args.json:
            _print(name, out[name])
    if args.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
