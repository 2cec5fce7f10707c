"""What holds the closed loop's energy floor (``docs/plate_initial_state.md``, sections 8 and 9).

Measurement only: nothing here is bundled in an FMU or changes a default. The tools are

- :func:`energy_breakdown`: where a plate state's ``Omega_a`` sits, per transform block
  (spanwise index k = mode n), per branch (acoustic, outlier above
  :data:`~fmu_plate.initial.IC_FILTER_CUTOFF` pi N) and on the largest single eigenmodes, with
  each mode's family, frequency and discrete group velocity against the continuum's;
- :func:`forcing_split` and :func:`band_reduction`: the state at the stop against its free part
  (the initial state carried without loads), per branch and per band of kx;
- :func:`timoshenko_branches` and :func:`continuum_group_velocity`: the dispersion relation of
  the undamped plate equations (``docs/model.md``, section 1) for one spanwise mode, against the
  grid's (:func:`branch_dispersion`); :func:`edge_participation`: how much each mode moves the
  actuated edge;
- :func:`load_transfer`: what a unit load pattern on a controlled mode, sampled at the stations
  as the controller synthesizes it, puts into each block of the plate;
- :func:`experiment_plant`: the plate with its loads restricted (to the controlled blocks, to the
  resolved modes, or both), spread linearly or trigonometrically between the stations, or with
  finer internal steps, for the decisive runs of :func:`run_case` (:data:`EXPERIMENTS`, with the
  plant before issue 21 and each of its remedies); :func:`fmu_energy` checks one run through
  both FMUs.

Run ``python -m verification.floor [--fmu-dir DIR] [--json]``; it prints the tables of the
section (about 2 minutes on one core).
"""
from __future__ import annotations

import argparse
import copy
import json
import math
import sys
from dataclasses import dataclass

import numpy as np

from fmu_common.parameters import ParameterError, PlateParameters, check_int, check_positive
from fmu_controller.controller import ControllerSettings
from fmu_controller.projection import StationTransform
from fmu_plate import resolved_modes
from fmu_plate.initial import IC_FILTER_CUTOFF, InitialStateSpec
from fmu_plate.plate2d import PlateGrid, PlateModel, PlateState
from fmu_plate.station_loads import TRIGONOMETRIC_LOADS
from plate_studies.inprocess import run_inprocess

__all__ = [
    "LOAD_PATHS", "BRANCH_BANDS", "BRANCHES", "BANDS", "EXPERIMENTS", "FloorCase", "experiment_plant", "run_case",
    "forcing_split", "band_reduction", "band_energy", "branch_energies", "mode_families", "branch_dispersion",
    "edge_participation", "timoshenko_branches", "continuum_group_velocity", "energy_breakdown", "load_transfer",
    "fmu_energy", "dispersion_table", "measure", "report",
]

FAMILIES = ("w", "alpha", "beta")
#: How the loads reach the plate in :func:`experiment_plant`. ``stations``: as the plant does
#: (piecewise linear between the stations, every block and mode); ``controlled-blocks``: only
#: blocks k = 0..N; ``resolved-modes``: only the modes with kx <= IC_FILTER_CUTOFF pi N, in
#: every block; ``controlled-resolved``: both restrictions; ``speed-resolved``: only the modes the
#: grid carries at the continuum's speed (``PlateModel.speed_resolved_modes``, the default tolerance).
LOAD_PATHS = ("stations", "controlled-blocks", "resolved-modes", "controlled-resolved", "speed-resolved")
#: The x-wavenumber bands of :func:`energy_breakdown` (the label of ``mode_wavenumbers`` over pi N):
#: the outlier branch above IC_FILTER_CUTOFF, the dispersive top of the acoustic branch above 0.5.
BRANCH_BANDS = {"outlier": (IC_FILTER_CUTOFF, math.inf), "acoustic top": (0.5, IC_FILTER_CUTOFF),
                "acoustic low": (-math.inf, 0.5)}
BRANCHES = tuple(BRANCH_BANDS)
#: Band edges of :func:`band_reduction` (label kx over pi N): up to the filter's cutoff.
BANDS = (-1.0, 0.25, 0.5, 0.6, 0.7, 0.8, IC_FILTER_CUTOFF)


@dataclass(frozen=True)
class FloorCase:
    """One closed-loop run of the floor study (collocated default controller, filtered paper state).

    Parameters
    ----------
    delta, l : float
        The controller's decay rates and observer gains (the same for x1, x2, x3), > 0.
    loads : str
        One of :data:`LOAD_PATHS`.
    substeps : int
        Plant sub-steps per communication step (1: the FMU's numerics; more isolate the
        trapezoidal rule's phase error), 1..64.
    cutoff : float or None
        The initial state's filter (``PlateModel.initial_state(ic_filter=...)``): the plate's
        default IC_FILTER_CUTOFF; lower values also drop the acoustic branch's top; None keeps
        the raw sampled state.
    smooth : bool
        Start from the smooth compatible state instead of the paper's.
    speed_tolerance : float
        The filter's group-velocity tolerance (``initial_state(filter_speed_tolerance=...)``):
        the plate's default; ``inf`` gives the filter before issue 21.
    trigonometric_loads : bool
        How the plate spreads the station loads over y (:mod:`fmu_plate.station_loads`): the
        plate's default; False gives the piecewise-linear loads before issue 21.
    stop, step : float
        Final time and communication step [s].
    """

    delta: float = 1.0
    l: float = 20.0
    loads: str = "stations"
    substeps: int = 1
    cutoff: float | None = IC_FILTER_CUTOFF
    smooth: bool = False
    speed_tolerance: float = InitialStateSpec.filter_speed_tolerance
    trigonometric_loads: bool = TRIGONOMETRIC_LOADS
    stop: float = 10.0
    step: float = 1e-3

    def __post_init__(self) -> None:
        for name in ("delta", "l", "stop", "step"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        if self.loads not in LOAD_PATHS:
            raise ParameterError(f"loads = {self.loads!r}: use one of {', '.join(LOAD_PATHS)}")
        object.__setattr__(self, "substeps", check_int("substeps", self.substeps, 1, 64))
        spec = InitialStateSpec(filter_cutoff=self.cutoff, filter_speed_tolerance=self.speed_tolerance)
        object.__setattr__(self, "cutoff", spec.filter_cutoff)
        object.__setattr__(self, "speed_tolerance", spec.filter_speed_tolerance)
        for name in ("smooth", "trigonometric_loads"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f"{name} = {getattr(self, name)!r} must be a bool")

    @property
    def settings(self) -> ControllerSettings:
        """The controller: its defaults with this case's delta and l."""
        return ControllerSettings(delta=(self.delta,) * 3, l=(self.l,) * 3)


def experiment_plant(base: PlateModel, loads: str = "stations", N: int = 3, substeps: int = 1,
                     trigonometric_loads: bool | None = None) -> PlateModel:
    """A copy of ``base`` whose loads reach only part of the plate, or with finer internal steps.

    The modes are exactly decoupled, so zeroing a mode's input gain removes exactly what the
    loads put on it and leaves every other coordinate's forcing unchanged. Only the gains and
    ``dt_max`` change; the measurement uses it, the plant does not offer it. A
    ``trigonometric_loads`` other than the base's rebuilds the plate with it.
    """
    if loads not in LOAD_PATHS:
        raise ParameterError(f"loads = {loads!r}: use one of {', '.join(LOAD_PATHS)}")
    if trigonometric_loads is not None and trigonometric_loads != base.trigonometric_loads:
        base = PlateModel(base.params, base.grid, damping=base.damping, dt_max=base.dt_max, blocks=base.blocks,
                          load_bandwidth=base.load_bandwidth, trigonometric_loads=trigonometric_loads)
    out = copy.copy(base)
    keep = np.ones(base._lam.shape, bool)
    if loads in ("controlled-blocks", "controlled-resolved"):
        keep &= (base.blocks <= N)[:, None]
    if loads in ("resolved-modes", "controlled-resolved"):
        keep &= base.resolved_modes(IC_FILTER_CUTOFF)
    if loads == "speed-resolved":
        keep &= base.speed_resolved_modes()
    out._gain = np.where(keep[..., None], base._gain, 0.0)
    out.dt_max = base.dt_max / check_int("substeps", substeps, 1, 64)
    out._step_cache = {}
    return out


def run_case(case: FloorCase, base: PlateModel) -> dict:
    """The closed loop of ``case`` on :func:`experiment_plant` of ``base``, in process.

    Returns ``E_over_E0`` (Omega_a every 2 s), ``E0``, ``energy`` at the stop, the final
    ``state`` and its ``free`` part: the initial state carried to the stop without loads. The
    plant is linear, so ``state - free`` is exactly what the loads put there.
    """
    plant = experiment_plant(base, case.loads, case.settings.N, case.substeps, case.trigonometric_loads)
    start = plant.initial_state(ic_filter=case.cutoff, smooth=case.smooth, filter_speed_tolerance=case.speed_tolerance)
    run = run_inprocess(settings=case.settings, stop=case.stop, step=case.step, plant=plant,
                        state=start, record_every=round(2.0 / case.step), record_final=True)
    free = plant.advance(start, case.step, round(case.stop / case.step))
    return {"E_over_E0": {f"{t:g}": float(e / run.energy[0]) for t, e in zip(run.time[1:], run.energy[1:])},
            "energy": float(run.energy[-1]), "E0": float(run.energy[0]), "state": run.state, "free": free}


def forcing_split(model: PlateModel, run: dict) -> dict[str, dict[str, float]]:
    """Per branch, Omega_a at the stop of the run, of its free part and of its forced part, over E0."""
    state, free = run["state"], run["free"]
    forced = PlateState(state.t, state.z - free.z)
    parts = {name: branch_energies(model, s) for name, s in (("total", state), ("free", free), ("forced", forced))}
    return {br: {name: parts[name][br] / run["E0"] for name in parts} for br in BRANCHES}


def band_reduction(model: PlateModel, run: dict, edges: tuple[float, ...] = BANDS) -> list[dict]:
    """Per band of label kx / (pi N), Omega_a at the stop over that of the free part (what the loop removed)."""
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        e, free = (band_energy(model, s, lo, hi) for s in (run["state"], run["free"]))
        out.append({"band": f"{lo:g}..{hi:g}", "E_over_E0": e / run["E0"], "free": free / run["E0"],
                    "reduction": e / free if free > 0 else float("nan")})
    return out


# --------------------------------------------------------------------------- modes and branches
def _block_columns(model: PlateModel, b: int) -> tuple[np.ndarray, np.ndarray]:
    """Real and imaginary parts of block b's eigenvectors in the padded ``[q; v]`` layout (2N, m)."""
    m = model._n_modes[b]
    V = model._V_re[b]
    return V[:, 0 : 2 * m : 2], -V[:, 1 : 2 * m : 2]


def mode_families(model: PlateModel, b: int) -> np.ndarray:
    """0, 1, 2 for the field (w, alpha, beta) that carries most of each mode's kinetic norm in block b."""
    return model.mode_families[b]


def branch_dispersion(model: PlateModel, b: int) -> tuple[np.ndarray, np.ndarray]:
    """Wavenumber by rank and discrete group velocity of each mode of block b.

    The Rayleigh-quotient label ``mode_wavenumbers`` is no wavenumber to test dispersion with:
    for a field dominated by its x-Laplacian it makes ``omega(kx)`` equal the continuum's by
    construction. The rank is: between free (natural) edges the m-th mode of a family (m = 0,
    1, ..., in the label's order) has m half-waves, so it stands for ``kx = m pi``; the grid's
    N + 1 nodes per field give ranks up to ``N``, i.e. ``kx`` up to ``pi N``. The group velocity
    is ``d omega/d kx`` along the ranks (``numpy.gradient``), on the acoustic and on the outlier
    branch separately: the frequency jumps between them, so a difference across the gap would
    be no slope of either.

    Returns
    -------
    kx_rank, vg : ndarray (m,)
    """
    m = model._n_modes[b]
    omega, kx = np.abs(model._lam[b, :m].imag), model._kx[b, :m]
    fam = mode_families(model, b)
    outlier = kx > IC_FILTER_CUTOFF * model.x_resolution
    kx_rank, vg = np.full(m, np.nan), np.full(m, np.nan)
    for f in range(3):
        idx = np.flatnonzero(fam == f)
        idx = idx[np.argsort(kx[idx])]
        kx_rank[idx] = math.pi * np.arange(idx.size)
        for branch in (outlier[idx], ~outlier[idx]):
            if branch.sum() >= 2:
                vg[idx[branch]] = np.gradient(omega[idx[branch]], kx_rank[idx[branch]])
    return kx_rank, vg


def edge_participation(model: PlateModel, b: int) -> np.ndarray:
    """Per mode of block b, how much it moves the actuated edge per unit of Omega_a.

    ``omega^2 |q_f(1)|^2 / Omega_a(mode)`` with f the mode's family (:func:`mode_families`):
    the squared edge velocity of its own field. A boundary load's work on a mode, and so the
    decay that any boundary feedback can give it, scales with this number.
    """
    n1 = model._n1
    re, im = _block_columns(model, b)
    fam = mode_families(model, b)
    omega2 = np.abs(model._lam[b, : fam.size]) ** 2
    G = _block_gram(model, b)
    rows = fam * n1 + n1 - 1
    cols = np.arange(fam.size)
    edge = re[rows, cols] ** 2 + im[rows, cols] ** 2
    return omega2 * edge / (_quad(G, re) + _quad(G, im))


def timoshenko_branches(kx: float, n: int, params: PlateParameters) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies and dominant fields of the continuum's three branches at wavenumber ``kx``.

    :func:`fmu_plate.resolved_modes.timoshenko_branches` for spanwise mode n (``k = n pi/L``:
    w, alpha ~ sin(k y), beta ~ cos(k y)) of the continuum in y. At large kx the speeds tend
    to 1/sqrt(eps), 1/sqrt(mu1) and 1/sqrt(mu2).

    Returns
    -------
    omega : ndarray (3,)
        Ascending frequencies [rad/s].
    family : ndarray (3,)
        0, 1, 2 for the field (w, alpha, beta) with the largest kinetic share of each branch.
    """
    k = n * math.pi / params.L
    omega, share = resolved_modes.timoshenko_branches(np.asarray(kx, dtype=float), params, k * k, k)
    return omega, np.argmax(share, axis=-2)


def continuum_group_velocity(kx: float, n: int, family: int, params: PlateParameters) -> tuple[float, float]:
    """``(omega, d omega/d kx)`` of the continuum branch dominated by ``family`` at ``kx``, spanwise mode n.

    :func:`fmu_plate.resolved_modes.continuum_group_velocity` with the continuum's ``k = n pi/L``.
    """
    k = n * math.pi / params.L
    om, vg = resolved_modes.continuum_group_velocity(np.asarray(kx, dtype=float), np.asarray(family), params,
                                                    k * k, k)
    return float(om), float(vg)


# --------------------------------------------------------------------------- where the energy sits
def _block_gram(model: PlateModel, b: int):
    """Block b's Omega_a Gram matrix in the padded ``[q; v]`` layout (sparse)."""
    n2 = 2 * model._N
    return model._gram_omega[b * n2 : (b + 1) * n2, b * n2 : (b + 1) * n2]


def _block_energies(model: PlateModel, b: int, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(columns, gram)``: each mode's reconstructed part of ``z`` in block b and the block's Omega_a Gram."""
    re, im = _block_columns(model, b)
    m = re.shape[1]
    return re * z[:m].real - im * z[:m].imag, _block_gram(model, b)


def _quad(G, X: np.ndarray) -> np.ndarray:
    return np.einsum("im,im->m", X, np.asarray(G @ X))


def band_energy(model: PlateModel, state: PlateState, lo: float, hi: float) -> float:
    """Omega_a of the sub-state of ``state`` on the modes with ``lo < kx / (pi N) <= hi`` (all blocks)."""
    total = 0.0
    for b in range(len(model.blocks)):
        X, G = _block_energies(model, b, state.z[b])
        kx = model._kx[b, : X.shape[1]] / model.x_resolution
        total += float(_quad(G, X[:, (kx > lo) & (kx <= hi)].sum(axis=1, keepdims=True))[0])
    return total


def branch_energies(model: PlateModel, state: PlateState) -> dict[str, float]:
    """Omega_a of the sub-states of ``state`` on each band of :data:`BRANCH_BANDS`."""
    return {name: band_energy(model, state, lo, hi) for name, (lo, hi) in BRANCH_BANDS.items()}


def energy_breakdown(model: PlateModel, state: PlateState, top: int = 6, blocks: int = 6) -> dict:
    """Where ``Omega_a`` of ``state`` sits.

    The blocks are orthogonal in Omega_a, so block shares add up to 1; within a block the modes
    are not, so branch shares (the energy of the sub-state on the branch) and single-mode shares
    do not add up exactly.

    Returns
    -------
    dict
        ``total``; ``blocks``: the ``blocks`` largest block shares; ``branches``: shares on
        ``outlier`` (kx > 0.9 pi N), ``acoustic top`` (0.5..0.9 pi N), ``acoustic low``; ``modes``:
        the ``top`` largest single modes with block, family, label kx / (pi N), rank wavenumber
        (:func:`branch_dispersion`) over pi N, frequency and discrete group velocity, and the
        continuum's frequency and group velocity at the rank wavenumber.
    """
    total = model.energy(state)
    per_block, singles = [], []
    for b, k in enumerate(model.blocks):
        X, G = _block_energies(model, b, state.z[b])
        per_block.append((float(_quad(G, X.sum(axis=1, keepdims=True))[0]) / total, int(k)))
        e = _quad(G, X) / total
        singles += [(float(e[j]), b, int(j)) for j in np.argsort(e)[::-1][:top]]
    singles.sort(reverse=True)
    modes = []
    for share, b, j in singles[:top]:
        k, fam = int(model.blocks[b]), int(mode_families(model, b)[j])
        kx_rank, vg = (a[j] for a in branch_dispersion(model, b))
        om_c, vg_c = continuum_group_velocity(kx_rank, k, fam, model.params)
        label = float(model._kx[b, j] / model.x_resolution)
        modes.append({"block": k, "family": FAMILIES[fam], "kx_over_pi_N": label,
                      "rank_kx_over_pi_N": float(kx_rank / model.x_resolution),
                      "branch": "outlier" if label > IC_FILTER_CUTOFF else "acoustic",
                      "omega": float(abs(model._lam[b, j].imag)), "vg": float(vg),
                      "omega_continuum": om_c, "vg_continuum": vg_c, "share": share})
    per_block.sort(reverse=True)
    return {"total": total, "blocks": [{"block": k, "share": s} for s, k in per_block[:blocks]],
            "branches": {n: e / total for n, e in branch_energies(model, state).items()}, "modes": modes}


# --------------------------------------------------------------------------- station loads
def load_transfer(model: PlateModel, N: int = 3) -> list[dict]:
    """What a unit load on each controlled mode n = 0..N puts into the plate's blocks.

    The station pattern is the controller's synthesis (:class:`StationTransform`: U1, U2 on
    sin(n pi y_j/L), U3 on cos(n pi y_j/L)); the plate's :meth:`PlateModel.loads` gives the
    per-block load vectors. Shares are of the squared load vector (the transforms are
    orthonormal); ``impulse``/``static`` are the Omega_a shares of the plate's response to an
    impulse and to a constant load (modal ``gain u`` and ``-gain u/lam``), and ``outlier`` the
    share of that response on the outlier branches.
    """
    tr = StationTransform(model.grid.stations, model.params.L, N)
    out = []
    for n in range(N + 1):
        for c, name in enumerate(("U1", "U2", "U3")):
            pattern = (tr.cos_synthesis if c == 2 else tr.sin_synthesis)[:, n]
            if not pattern.any():
                continue  # sin(0) = 0: no U1, U2 on n = 0
            U = [pattern if i == c else None for i in range(3)]
            u = model.loads(*U)[:, c]
            sq = u**2 / np.sum(u**2)
            row = {"n": n, "load": name, "own": float(sq[model.blocks == n].sum()),
                   "beyond_N": float(sq[model.blocks > N].sum()),
                   "k71": float(sq[model.blocks == 71].sum()), "k73": float(sq[model.blocks == 73].sum()),
                   "largest_beyond_N": [int(k) for k in model.blocks[np.argsort(sq)[::-1]] if k > N][:4]}
            row.update(_response_shares(model, u, c, N))
            out.append(row)
    return out


def _response_shares(model: PlateModel, u: np.ndarray, c: int, N: int) -> dict:
    """Omega_a shares of the impulse and the static response to block loads ``u`` of load ``c``."""
    res = {}
    outlier = ~model.resolved_modes(IC_FILTER_CUTOFF)
    lam = np.where(model._lam == 0.0, np.inf, model._lam)  # padding modes carry nothing
    for label, z in (("impulse", model._gain[..., c] * u[:, None]), ("static", -model._gain[..., c] * u[:, None] / lam)):
        e_all = model.energy(PlateState(0.0, z))
        e_out = model.energy(PlateState(0.0, np.where(outlier, z, 0.0)))
        e_far = model.energy(PlateState(0.0, np.where((model.blocks > N)[:, None], z, 0.0)))
        res[label] = {"beyond_N": e_far / e_all, "outlier": e_out / e_all}
    return res


# --------------------------------------------------------------------------- through the FMUs
def fmu_energy(case: FloorCase, fmu_dir: str) -> float:
    """Omega_a at ``case.stop`` of the same loop through ``ElasticPlate.fmu`` and ``PlateController.fmu``.

    Only the plant as built from its default state exists as an FMU (``loads = "stations"``,
    ``substeps = 1``, the default ``cutoff``, ``smooth = False``): the plate's defaults give the
    filtered paper state.
    """
    from pathlib import Path

    from cosim.master import run_cosimulation

    if (case.loads, case.substeps, case.cutoff, case.smooth) != ("stations", 1, IC_FILTER_CUTOFF, False):
        raise ParameterError("only the plant as built from its default initial state runs as an FMU")
    plate = {"ic_filter_speed_tolerance": min(case.speed_tolerance, 1e9),
             "trigonometric_loads": case.trigonometric_loads}
    d = Path(fmu_dir)
    ctrl = {**{f"delta{i}": case.delta for i in (1, 2, 3)}, **{f"l{i}": case.l for i in (1, 2, 3)}}
    res = run_cosimulation(d / "ElasticPlate.fmu", d / "PlateController.fmu", stop=case.stop, step=case.step,
                           plant_start_values=plate, controller_start_values=ctrl, record=["energy"],
                           record_every=round(case.stop / case.step), progress=False)
    return float(res["energy"][-1])


# --------------------------------------------------------------------------- the study
#: The runs of the study: a label and the :class:`FloorCase` fields that differ from the plant
#: as built. Each one tests one cause: (c) the step's phase error, (a) the acoustic branch's
#: dispersive top that the default filter keeps, (b) the loads' content beyond the controlled
#: blocks (station interpolation) and on the outlier branches.
#: The first four runs compare the remedies of issue 21 (section 9): the plant before it (the
#: wavenumber filter, piecewise-linear station loads), each remedy alone, and the speed rule
#: applied to the loads as well.
BEFORE = {"speed_tolerance": math.inf, "trigonometric_loads": False}
EXPERIMENTS: tuple[tuple[str, dict], ...] = (
    ("plant as built", {}),
    ("before issue 21", BEFORE),
    ("speed filter, linear loads", {"trigonometric_loads": False}),
    ("trigonometric loads, wavenumber filter", {"speed_tolerance": math.inf}),
    ("speed filter, loads on speed-resolved modes", {"loads": "speed-resolved"}),
    ("(c) 4 plant sub-steps per step", {"substeps": 4}),
    ("(a) initial filter at 0.5 pi N", {"cutoff": 0.5}),
    ("(b) loads on blocks 0..N only", {"loads": "controlled-blocks"}),
    ("(b) loads on resolved modes only", {"loads": "resolved-modes"}),
    ("(a) + (b) filter 0.5, blocks 0..N", {"cutoff": 0.5, "loads": "controlled-blocks"}),
    ("smooth state (reference)", {"smooth": True}),
)
DELTAS = (1.0, 5.0)
#: Ranks of :func:`dispersion_table`: the acoustic branch's accurate part, its top and the outlier branch.
RANKS = (8, 16, 20, 21, 22, 23, 24, 25, 28, 32)


def dispersion_table(model: PlateModel, b: int = 1, ranks: tuple[int, ...] = RANKS) -> list[dict]:
    """Per family of block b, the modes of the given ranks against the continuum (:func:`branch_dispersion`)."""
    kx_rank, vg = branch_dispersion(model, b)
    fam = mode_families(model, b)
    omega = np.abs(model._lam[b, : fam.size].imag)
    edge = edge_participation(model, b)
    rows = []
    for f in range(3):
        for r in ranks:
            hit = np.flatnonzero((fam == f) & np.isclose(kx_rank, r * math.pi))
            if hit.size:
                j = int(hit[0])
                om_c, vg_c = continuum_group_velocity(kx_rank[j], int(model.blocks[b]), f, model.params)
                rows.append({"family": FAMILIES[f], "rank": r, "kx_over_pi_N": float(model._kx[b, j] / model.x_resolution),
                             "omega": float(omega[j]), "omega_continuum": om_c, "vg": float(vg[j]), "vg_continuum": vg_c,
                             "edge": float(edge[j])})
    return rows


def measure(deltas: tuple[float, ...] = DELTAS, fmu_dir: str | None = None) -> dict:
    """Every run of :data:`EXPERIMENTS` at each delta, where the energy sits, the dispersion and the loads."""
    settings = ControllerSettings()
    base = PlateModel(PlateParameters(), PlateGrid(stations=settings.stations), dt_max=1e-3)
    out: dict = {"experiments": [], "where": {}, "dispersion": dispersion_table(base),
                 "loads": load_transfer(base, settings.N)}
    for d in deltas:
        for label, fields in EXPERIMENTS:
            case = FloorCase(delta=d, **fields)
            run = run_case(case, base)
            out["experiments"].append({"delta": d, "experiment": label, "E_over_E0": run["E_over_E0"],
                                       "branches": {n: e / run["E0"] for n, e in
                                                    branch_energies(base, run["state"]).items()}})
            if not fields:
                where = energy_breakdown(base, run["state"])
                where.update(split=forcing_split(base, run), bands=band_reduction(base, run), energy=run["energy"])
                if fmu_dir is not None:
                    where["fmu_energy"] = fmu_energy(case, fmu_dir)
                out["where"][f"{d:g}"] = where
    return out


def _table(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    fmt = lambda v: f"{v:.3g}" if isinstance(v, float) else str(v)  # noqa: E731
    return "\n".join(lines + ["| " + " | ".join(fmt(v) for v in r) + " |" for r in rows])


def report(result: dict) -> str:
    """The tables of ``docs/plate_initial_state.md`` section 8, as Markdown."""
    parts = []
    times = list(result["experiments"][0]["E_over_E0"])
    parts.append(_table(["delta", "run"] + [f"E({t})/E(0)" for t in times] + [f"{b} at 10" for b in BRANCHES],
                        [[r["delta"], r["experiment"]] + list(r["E_over_E0"].values()) + list(r["branches"].values())
                         for r in result["experiments"]]))
    for d, w in result["where"].items():
        head = f"delta = {d}: Omega_a(10) = {w['energy']:.6e}"
        if "fmu_energy" in w:
            head += f", through both FMUs {w['fmu_energy']:.6e} (relative difference {w['fmu_energy'] / w['energy'] - 1:.1e})"
        parts.append(head + "; largest blocks " + ", ".join(f"{b['block']}: {b['share']:.3f}" for b in w["blocks"]))
        parts.append(_table(["branch", "share of Omega_a(10)", "E/E0 at t = 10", "free part", "forced part"],
                            [[br, w["branches"][br], s["total"], s["free"], s["forced"]] for br, s in w["split"].items()]))
        parts.append(_table(["label kx/(pi N)", "E/E0 at t = 10", "free part", "closed/free"],
                            [[b["band"], b["E_over_E0"], b["free"], b["reduction"]] for b in w["bands"]]))
        parts.append(_table(["block", "family", "branch", "label kx/(pi N)", "rank kx/(pi N)", "omega", "omega cont.",
                             "vg", "vg cont.", "share"],
                            [[m["block"], m["family"], m["branch"], m["kx_over_pi_N"], m["rank_kx_over_pi_N"], m["omega"],
                              m["omega_continuum"], m["vg"], m["vg_continuum"], m["share"]] for m in w["modes"]]))
    parts.append("dispersion of block 1 (rank kx = m pi):")
    parts.append(_table(["family", "rank m", "label kx/(pi N)", "omega", "omega cont.", "vg", "vg cont.", "edge"],
                        [[r["family"], r["rank"], r["kx_over_pi_N"], r["omega"], r["omega_continuum"], r["vg"],
                          r["vg_continuum"], r["edge"]] for r in result["dispersion"]]))
    parts.append("unit station loads per controlled mode:")
    parts.append(_table(["n", "load", "own block", "blocks > N", "k = 71", "k = 73", "largest beyond N",
                         "impulse: > N", "impulse: outlier", "static: > N", "static: outlier"],
                        [[r["n"], r["load"], r["own"], r["beyond_N"], r["k71"], r["k73"], str(r["largest_beyond_N"]),
                          r["impulse"]["beyond_N"], r["impulse"]["outlier"], r["static"]["beyond_N"],
                          r["static"]["outlier"]] for r in result["loads"]]))
    return "\n\n".join(parts)


def main(argv: list[str] | None = None) -> int:
    """Command line: ``python -m verification.floor [--delta D ...] [--fmu-dir DIR] [--json]``."""
    parser = argparse.ArgumentParser(prog="python -m verification.floor", description=__doc__.splitlines()[0])
    parser.add_argument("--delta", type=float, nargs="+", default=list(DELTAS), help="controller decay rates")
    parser.add_argument("--fmu-dir", default=None, help="also run the plant as built through the FMUs in DIR")
    parser.add_argument("--json", action="store_true", help="print JSON instead of tables")
    args = parser.parse_args(argv)
    result = measure(tuple(args.delta), args.fmu_dir)
    print(json.dumps(result, indent=1, default=float) if args.json else report(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
