"""A parameter-sweep engine on dask.distributed: many independent co-simulations, compact metrics.

A sweep is a list of :class:`Case` objects (plant and controller start values, stop
time, communication step, :class:`CaseOptions`). :func:`run_sweep` sends them to a
dask cluster; on a worker, :func:`run_case` runs one co-simulation of the two FMUs
and returns a flat metrics dict (:func:`case_metrics`), never the trajectories:

========================  =====================================================
``status``                ``"ok"``, ``"diverged"`` or ``"error"``
``error``                 the error message ("" when none)
``decay_rate``            energy decay rate [1/s] fitted on ``[fit_t_start, fit_t_end]``
                          (:func:`verification.decay.fit_decay_rate`; positive = decay)
``fit_t_start/t_end``     the window actually used, and ``fit_efolds``, ``fit_points``
``early_decay_rate``      with ``options.early_fit``: the same on a second (earlier) window
``energy_0``              ``energy`` at t = 0
``energy_ratio``          ``energy(t_end) / energy(0)``; ``energy_max_ratio`` the largest
``peak_U1..3``            largest ``|U_c[j]|`` over the stations and the recorded samples
``energy_physical_ratio`` with ``options.physical``: ``energy_physical(t_end) / energy_physical(0)``
                          (the mechanical energy), and ``physical_rate``, its rate fitted on
                          the whole run (positive = decay; the open loop's growth is negative)
``refused_at``            the time at which an FMU refused a step (NaN when none refused)
``t_end``                 the time reached (the stop time unless the run failed)
``wall_s``                wall time of the case on its worker [s], ``init_s`` of which
                          initializing the two FMUs (kernel solves, plate set-up)
``mode{n}_rate`` ...      with ``options.modes = M``: per Fourier mode ``n = 0..M`` the
                          decay rate (late window), ``_ratio`` (final/initial), ``_max_ratio``,
                          ``_amp0``, ``_end`` and ``_max`` of the free-edge modal amplitude
                          ``sqrt(w_n^2 + alpha_n^2 + beta_n^2)(t, 0)``; rate and ratios are NaN
                          for a mode not excited at t = 0 (amplitude below 1e-12 of the largest)
========================  =====================================================

plus the case's ``name``, its ``labels`` and its start values (``plant.NAME``,
``controller.NAME``), so that a row describes itself.

FMUs are built once, up front (:func:`fmu_build.build`), and handed over as an
:class:`FmuBundle` (paths, SHA-256 and the bytes): a worker uses the path when it
holds the same file (a local cluster) and otherwise writes the bytes to its own
temporary folder once (a remote cluster without a shared file system). Every worker
is a separate process (``processes=True``): pythonfmu FMUs loaded into one process
share ``sys.modules``, and fmpy's logger is process-global.

Perturbed exchanges (:class:`CaseOptions` ``noise``, ``saturation``). The FMUs have
no noise or saturation parameter, so the worker changes the exchanged values
through the master's exchange hook (:func:`run_perturbed`: a :class:`Perturbation`
on :class:`cosim.master.CoSimulation`, Gauss-Seidel order):

* ``noise = s``: every measurement the controller receives gets independent white
  Gaussian noise (a new draw at every communication point, seeded by
  ``noise_seed``) of standard deviation ``s`` times that family's RMS over the
  stations at t = 0; a family that is zero at t = 0 (``alpha_x``, zero on the free
  edge) takes its field's largest family RMS. The plant's own outputs and the
  recorded values stay clean.
* ``saturation = (s1, s2, s3)``: the loads the plant receives are clipped to
  ``|U_c[j]| <= s_c`` (the recorded ``U`` are the clipped ones, what the plate felt).

With neither, the case runs through :func:`cosim.master.run_cosimulation`.

Command-line use is through :mod:`plate_studies.studies`; programmatic use::

    fmus = FmuBundle.from_paths(fmu_build.build("dist"))
    cases = [Case(f"delta={d}", controller={"delta1": d, "delta2": d, "delta3": d}, stop=12.0)
             for d in (1, 2, 4)]
    rows = run_sweep(cases, fmus)                # LocalCluster(n_workers=2) by default
    rows = run_sweep(cases, fmus, scheduler="tcp://10.0.0.5:8786")   # an existing cluster
    write_csv(rows, "docs/studies/decay.csv")
"""
from __future__ import annotations

import contextlib
import csv
import hashlib
import math
import os
import socket
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

import numpy as np

from verification.decay import fit_decay_rate
from fmu_common.contract import ACTUATED_EDGE_MEASUREMENTS, EDGE_MEASUREMENTS
from cosim.master import TO_CONTROLLER, TO_PLANT, CosimError, CosimResult, CoSimulation, run_cosimulation

__all__ = [
    "CaseOptions",
    "Case",
    "FmuBundle",
    "run_case",
    "Perturbation",
    "run_perturbed",
    "case_metrics",
    "local_client",
    "run_sweep",
    "map_parallel",
    "write_csv",
    "read_csv",
]

PLANT = "ElasticPlate"
CONTROLLER = "PlateController"
#: Measurement families (free edge, then actuated edge), in the controller's order.
MEASUREMENTS = EDGE_MEASUREMENTS + ACTUATED_EDGE_MEASUREMENTS
LOADS = ("U1", "U2", "U3")


# =========================================================================== cases
def _frozen_items(name: str, values: Mapping[str, Any] | Iterable | None) -> tuple[tuple[str, Any], ...]:
    if values is None:
        return ()
    items = values.items() if isinstance(values, Mapping) else values
    out = []
    for item in items:
        try:
            key, val = item
        except (TypeError, ValueError):
            raise ValueError(f"{name}: {item!r} is not a (name, value) pair") from None
        if not isinstance(key, str) or not key:
            raise ValueError(f"{name}: variable name {key!r} must be a non-empty string")
        if isinstance(val, (np.floating, np.integer, np.bool_)):
            val = val.item()
        if not isinstance(val, (bool, int, float, str)):
            raise ValueError(f"{name}[{key!r}] = {val!r} must be a bool, int, float or str")
        out.append((key, val))
    keys = [k for k, _ in out]
    if len(set(keys)) != len(keys):
        raise ValueError(f"{name}: a variable is given twice in {keys}")
    return tuple(sorted(out))


@dataclass(frozen=True)
class CaseOptions:
    """How a case is run and measured.

    Parameters
    ----------
    fit_start : float, optional
        Start of the energy-decay fit window [s]. Default ``3.5 sqrt(eps)`` of the
        plant (docs/oracles.md, section 3: the output-feedback rate shows after about
        ``3/lambda1``), capped at 60 % of the stop time.
    fit_end : float, optional
        End of the window [s]; default the stop time (or where the energy first
        falls to ``energy_floor``).
    record_interval : float
        Time between recorded samples [s] (``record_every = round(record_interval /
        step)``, at least 1). Reading ``energy`` takes the plant's whole field, so it
        is sampled, not read every step; the peaks of ``|U|`` are over these samples.
    energy_floor : float
        The fit stops at the first sample with ``energy <= energy_floor * energy(0)``.
    diverge_ratio : float
        A run whose energy exceeds ``diverge_ratio * energy(0)``, or becomes
        non-finite, or that the plant stops as blown up, is ``"diverged"``.
    noise : float
        Relative measurement-noise level (module docstring); 0 for none.
    noise_seed : int
        Seed of the noise generator.
    saturation : 3 floats, optional
        Clip levels ``(s1, s2, s3)`` of ``|U1|, |U2|, |U3|`` (dimensionless), or None.
    modes : int
        Highest Fourier mode of the free-edge modal metrics (``mode{n}_*``); -1 for none.
    ordering : {"gauss-seidel", "jacobi"}
        Master ordering (perturbed runs support only Gauss-Seidel).
    early_fit : (float, float), optional
        A second energy fit window ``(t_start, t_end)`` [s], reported as
        ``early_decay_rate``, ``early_fit_t_start``, ``early_fit_t_end``.
    early_floor : float, optional
        The second fit stops at the first sample with ``energy <= early_floor *
        energy(0)`` (default ``energy_floor``): a window that ends before a floor
        the plate reaches, to measure the rate the loop assigns before it.
    physical : bool
        Also record the plate's ``energy_physical`` (the mechanical energy) and report
        ``energy_physical_ratio`` and ``physical_rate``.
    """

    fit_start: float | None = None
    fit_end: float | None = None
    record_interval: float = 0.05
    energy_floor: float = 1e-14
    diverge_ratio: float = 1e6
    noise: float = 0.0
    noise_seed: int = 0
    saturation: tuple[float, float, float] | None = None
    modes: int = -1
    ordering: str = "gauss-seidel"
    early_fit: tuple[float, float] | None = None
    early_floor: float | None = None
    physical: bool = False

    def __post_init__(self) -> None:
        if self.early_fit is not None:
            try:
                a, b = (float(v) for v in self.early_fit)
            except (TypeError, ValueError):
                raise ValueError(f"early_fit = {self.early_fit!r} must be None or (t_start, t_end)") from None
            if not (math.isfinite(a) and math.isfinite(b) and 0 <= a < b):
                raise ValueError(f"early_fit = {self.early_fit!r} must satisfy 0 <= t_start < t_end")
            object.__setattr__(self, "early_fit", (a, b))
        for name in ("fit_start", "fit_end"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} = {v!r} must be None or a finite time >= 0")
        if self.fit_start is not None and self.fit_end is not None and self.fit_end <= self.fit_start:
            raise ValueError(f"fit_end = {self.fit_end!r} must be > fit_start = {self.fit_start!r}")
        names = ("record_interval", "energy_floor", "diverge_ratio") + (("early_floor",) if self.early_floor is not None
                                                                         else ())
        for name in names:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} = {v!r} must be a finite number > 0")
        if not (isinstance(self.noise, (int, float)) and math.isfinite(self.noise) and self.noise >= 0):
            raise ValueError(f"noise = {self.noise!r} must be a finite number >= 0")
        if isinstance(self.noise_seed, bool) or not isinstance(self.noise_seed, int) or self.noise_seed < 0:
            raise ValueError(f"noise_seed = {self.noise_seed!r} must be an integer >= 0")
        if self.saturation is not None:
            try:
                sat = tuple(float(s) for s in self.saturation)
            except (TypeError, ValueError):
                raise ValueError(f"saturation = {self.saturation!r} must be None or 3 numbers") from None
            if len(sat) != 3 or not all(math.isfinite(s) and s > 0 for s in sat):
                raise ValueError(f"saturation = {self.saturation!r} must be 3 finite limits > 0 (U1, U2, U3)")
            object.__setattr__(self, "saturation", sat)
        if isinstance(self.modes, bool) or not isinstance(self.modes, int) or self.modes < -1:
            raise ValueError(f"modes = {self.modes!r} must be an integer >= -1 (-1: no modal metrics)")
        if not isinstance(self.physical, bool):
            raise ValueError(f"physical = {self.physical!r} must be True or False")
        if self.ordering not in ("gauss-seidel", "jacobi"):
            raise ValueError(f"ordering = {self.ordering!r} must be 'gauss-seidel' or 'jacobi'")
        if self.perturbed and self.ordering != "gauss-seidel":
            raise ValueError("noise and saturation are implemented for the Gauss-Seidel ordering only")

    @property
    def perturbed(self) -> bool:
        """True when the exchanged values are changed (noise or saturation)."""
        return self.noise > 0 or self.saturation is not None


@dataclass(frozen=True)
class Case:
    """One co-simulation of a sweep.

    Parameters
    ----------
    name : str
        Label of the case (unique within a sweep).
    plant, controller : mapping, optional
        Start values of the ``ElasticPlate`` and ``PlateController`` FMUs (name to
        bool, int, float or str); stored as sorted ``(name, value)`` tuples.
    stop, step : float
        Stop time and communication step [s].
    options : CaseOptions
    labels : mapping, optional
        Study-specific columns copied into the metrics row (e.g. the designed rate).
    """

    name: str
    plant: Any = ()
    controller: Any = ()
    stop: float = 10.0
    step: float = 1e-3
    options: CaseOptions = field(default_factory=CaseOptions)
    labels: Any = ()

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name = {self.name!r} must be a non-empty string")
        object.__setattr__(self, "plant", _frozen_items("plant", self.plant))
        object.__setattr__(self, "controller", _frozen_items("controller", self.controller))
        object.__setattr__(self, "labels", _frozen_items("labels", self.labels))
        for nm in ("stop", "step"):
            v = getattr(self, nm)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ValueError(f"{nm} = {v!r} must be a finite time > 0")
            object.__setattr__(self, nm, float(v))
        n = round(self.stop / self.step)
        if n < 1 or abs(n * self.step - self.stop) > 1e-9 * self.stop:
            raise ValueError(f"stop = {self.stop!r} must be a whole number of steps of {self.step!r}")
        if not isinstance(self.options, CaseOptions):
            raise ValueError(f"options = {self.options!r} must be CaseOptions")

    @property
    def plant_values(self) -> dict[str, Any]:
        return dict(self.plant)

    @property
    def controller_values(self) -> dict[str, Any]:
        return dict(self.controller)

    @property
    def labels_dict(self) -> dict[str, Any]:
        return dict(self.labels)

    @property
    def record_every(self) -> int:
        return max(1, int(round(self.options.record_interval / self.step)))

    def fit_window(self) -> tuple[float, float]:
        """``(t_start, t_end)`` of the energy fit (see :class:`CaseOptions`)."""
        o = self.options
        eps = float(self.plant_values.get("eps", 3.0))
        t0 = o.fit_start if o.fit_start is not None else min(3.5 * math.sqrt(eps), 0.6 * self.stop)
        t1 = self.stop if o.fit_end is None else min(o.fit_end, self.stop)
        return float(t0), float(t1)

    def record(self, stations: int) -> list[str]:
        """Variables recorded for the metrics (energy, loads, free-edge values for modal metrics)."""
        names = ["energy"] + (["energy_physical"] if self.options.physical else [])
        names += [f"{c}[{j}]" for c in LOADS for j in range(1, stations + 1)]
        if self.options.modes >= 0:
            names += [f"{c}[{j}]" for c in ("w", "alpha", "beta") for j in range(1, stations + 1)]
        return names

    def describe(self) -> dict[str, Any]:
        """The case as flat columns: name, labels, start values, stop, step, options."""
        row: dict[str, Any] = {"name": self.name}
        row.update(dict(self.labels))
        row.update({f"plant.{k}": v for k, v in self.plant})
        row.update({f"controller.{k}": v for k, v in self.controller})
        row.update({"stop": self.stop, "step": self.step})
        o = self.options
        if o.noise:
            row["noise"] = o.noise
        if o.saturation is not None:
            row.update({f"sat_U{i + 1}": s for i, s in enumerate(o.saturation)})
        return row


# =========================================================================== FMU files
def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@dataclass(frozen=True)
class FmuBundle:
    """The two FMUs of a sweep: name to ``(path, sha256, data)``.

    A worker calls :meth:`paths`: the given path when its file has the same
    SHA-256, otherwise the bytes written once to ``<tmp>/cosim-sweep-fmus/<sha>/``.
    """

    files: tuple[tuple[str, str, str, bytes], ...]

    @classmethod
    def from_paths(cls, fmus: Mapping[str, str | Path], ship_bytes: bool = True) -> "FmuBundle":
        """From ``{"ElasticPlate": path, "PlateController": path}`` (what ``fmu_build.build`` returns)."""
        missing = [n for n in (PLANT, CONTROLLER) if n not in fmus]
        if missing:
            raise ValueError(f"FMU paths for {missing} are missing (got {sorted(fmus)})")
        files = []
        for name in (PLANT, CONTROLLER):
            p = Path(fmus[name]).resolve()
            if not p.is_file():
                raise FileNotFoundError(f"{name} FMU {p} does not exist; build it with fmu_build.build()")
            files.append((name, str(p), _sha256(p), p.read_bytes() if ship_bytes else b""))
        return cls(tuple(files))

    def paths(self) -> dict[str, str]:
        out = {}
        for name, path, sha, data in self.files:
            p = Path(path)
            if p.is_file() and _sha256(p) == sha:
                out[name] = str(p)
                continue
            if not data:
                raise FileNotFoundError(f"{name} FMU {path} is not on this worker ({socket.gethostname()}) "
                                        "and its bytes were not shipped")
            target = Path(tempfile.gettempdir()) / "cosim-sweep-fmus" / sha / Path(path).name
            if not (target.is_file() and _sha256(target) == sha):
                target.parent.mkdir(parents=True, exist_ok=True)
                tmp = target.with_name(f"{target.name}.{os.getpid()}.tmp")
                tmp.write_bytes(data)
                os.replace(tmp, target)
            out[name] = str(target)
        return out


# =========================================================================== metrics
def _modal_amplitudes(edge: dict[str, np.ndarray], L: float, n_max: int) -> np.ndarray:
    """``sqrt(w_n^2 + alpha_n^2 + beta_n^2)`` at x = 0 for n = 0..n_max, shape ``(nt, n_max+1)``.

    Trapezoid projection over the stations (``(2/L) int sin``, ``(1/L) int`` for the
    n = 0 cosine): exact for sampled modes below ``Ns - 1``.
    """
    ns = edge["w"].shape[1]
    y = np.linspace(0.0, L, ns)
    wq = np.full(ns, L / (ns - 1))
    wq[[0, -1]] *= 0.5
    n = np.arange(n_max + 1)
    S = 2.0 / L * np.sin(np.outer(n, y) * np.pi / L) * wq
    C = np.where(n == 0, 1.0 / L, 2.0 / L)[:, None] * np.cos(np.outer(n, y) * np.pi / L) * wq
    w, a, b = edge["w"] @ S.T, edge["alpha"] @ S.T, edge["beta"] @ C.T
    return np.sqrt(w**2 + a**2 + b**2)


def _fit(t: np.ndarray, y: np.ndarray, t0: float, t1: float, floor: float) -> dict[str, Any]:
    try:
        f = fit_decay_rate(t, y, t_start=t0, t_end=t1, floor=floor)
        return {"rate": f.rate, "t_start": f.t_start, "t_end": f.t_end, "efolds": f.efolds,
                "points": f.points, "note": ""}
    except ValueError as exc:
        nan = float("nan")
        return {"rate": nan, "t_start": nan, "t_end": nan, "efolds": nan, "points": 0, "note": str(exc)}


def case_metrics(case: Case, result: CosimResult) -> dict[str, Any]:
    """The metrics row (module docstring) of a run of ``case`` recorded in ``result``.

    Status and errors are not decided here (see :func:`run_case`), except that a
    non-finite or exploding energy makes the status ``"diverged"``.
    """
    t = result.time
    E = result["energy"]
    row: dict[str, Any] = {}
    E0 = float(E[0]) if E.size else float("nan")
    finite = bool(np.all(np.isfinite(E)))
    row["energy_0"] = E0
    row["energy_ratio"] = float(E[-1] / E0) if E.size and E0 > 0 else float("nan")
    row["energy_max_ratio"] = float(np.nanmax(E) / E0) if E.size and E0 > 0 else float("nan")
    row["t_end"] = float(t[-1]) if t.size else 0.0
    t0, t1 = case.fit_window()
    fit = (_fit(t, E, t0, t1, case.options.energy_floor * E0) if finite and E0 > 0
           else _fit(t[:0], E[:0], t0, t1, 0))
    row.update({"decay_rate": fit["rate"], "fit_t_start": fit["t_start"], "fit_t_end": fit["t_end"],
                "fit_efolds": fit["efolds"], "fit_points": fit["points"], "fit_note": fit["note"]})
    if case.options.early_fit is not None:
        a, b = case.options.early_fit
        early_floor = case.options.energy_floor if case.options.early_floor is None else case.options.early_floor
        ef = (_fit(t, E, a, min(b, t1), early_floor * E0) if finite and E0 > 0
              else _fit(t[:0], E[:0], a, b, 0))
        row.update({"early_decay_rate": ef["rate"], "early_fit_t_start": ef["t_start"],
                    "early_fit_t_end": ef["t_end"]})
    if case.options.physical:
        P = result["energy_physical"]
        P0 = float(P[0]) if P.size else float("nan")
        row["energy_physical_ratio"] = float(P[-1] / P0) if P.size and P0 > 0 else float("nan")
        row["physical_rate"] = (_fit(t, P, 0.0, float(t[-1]), 0.0)["rate"] if np.all(np.isfinite(P)) and P0 > 0
                                else float("nan"))
    for c in LOADS:
        U = result.group(c)
        row[f"peak_{c}"] = float(np.nanmax(np.abs(U))) if U.size else float("nan")
    if case.options.modes >= 0:
        L = float(case.plant_values.get("L", 9.0))
        amp = _modal_amplitudes({c: result.group(c) for c in ("w", "alpha", "beta")}, L, case.options.modes)
        # a mode whose initial amplitude is at rounding level (1e-12 of the largest) was not excited:
        # its rate and ratios would be rounding noise, so only its largest amplitude is reported
        excited = amp[0] > 1e-12 * max(float(np.nanmax(amp[0])), 1e-300)
        nan = float("nan")
        for n in range(case.options.modes + 1):
            a = amp[:, n]
            a0 = float(a[0])
            row[f"mode{n}_amp0"] = a0
            row[f"mode{n}_end"] = float(a[-1])
            row[f"mode{n}_max"] = float(np.nanmax(a))
            if excited[n]:
                mf = _fit(t, a, t0, t1, case.options.energy_floor ** 0.5 * a0)
                row[f"mode{n}_rate"] = mf["rate"]
                row[f"mode{n}_ratio"] = float(a[-1] / a0)
                row[f"mode{n}_max_ratio"] = float(np.nanmax(a) / a0)
            else:
                row[f"mode{n}_rate"] = row[f"mode{n}_ratio"] = row[f"mode{n}_max_ratio"] = nan
    diverged = (not finite) or (E0 > 0 and row["energy_max_ratio"] > case.options.diverge_ratio)
    row["status"] = "diverged" if diverged else "ok"
    return row


# =========================================================================== one case
class Perturbation:
    """The exchange hook of a perturbed case (module docstring): noise on the measurements
    the controller receives, saturation of the loads the plant receives.

    Parameters
    ----------
    options : CaseOptions
        ``noise``, ``noise_seed`` and ``saturation`` are used.
    measurements, loads : sequence of str
        The names of the values in transit to the controller and to the plant
        (:meth:`cosim.master.CoSimulation.exchanged_names`).
    """

    def __init__(self, options: CaseOptions, measurements: Sequence[str], loads: Sequence[str]) -> None:
        self.noise = options.noise
        self.measurements = list(measurements)
        self.rng = np.random.default_rng(options.noise_seed)
        self.sigma: np.ndarray | None = None
        self.saturation = options.saturation
        self.limits = None if self.saturation is None else self._limits(loads)

    def __call__(self, direction: str, t: float, values: np.ndarray) -> None:
        if direction == TO_CONTROLLER:
            if self.noise > 0:
                if self.sigma is None:  # the first exchange, at t = 0
                    self.sigma = self._noise_levels(values)
                values += self.sigma * self.rng.standard_normal(values.size)
        elif self.limits is not None:
            self.saturate(values)

    def _noise_levels(self, values: np.ndarray) -> np.ndarray:
        """Standard deviation per value: ``noise`` times its family's RMS over the stations;
        a family that is zero takes the largest RMS of its field (w, alpha or beta)."""
        fam = np.array([MEASUREMENTS.index(n.split("[")[0]) for n in self.measurements])
        rms = np.array([math.sqrt(np.mean(values[fam == k] ** 2)) if np.any(fam == k) else 0.0
                        for k in range(len(MEASUREMENTS))])
        field = [name.removeprefix("act_").split("_")[0] for name in MEASUREMENTS]
        for k in np.flatnonzero(rms == 0.0):
            rms[k] = max(r for r, f in zip(rms, field) if f == field[k])
        return self.noise * rms[fam]

    def _limits(self, loads: Sequence[str]) -> np.ndarray:
        """The clip level of each load named in ``loads`` (``U2[5]``: that of ``U2``)."""
        return np.asarray(self.saturation)[[LOADS.index(n.split("[")[0]) for n in loads]]

    def saturate(self, values: np.ndarray) -> None:
        """Clip loads (in the order of ``loads``) to the limits, in place."""
        np.clip(values, -self.limits, self.limits, out=values)

    def felt(self, result: CosimResult) -> CosimResult:
        """``result`` with its recorded loads (the controller's outputs) saturated as the plant received them."""
        if self.saturation is not None:
            cols = [i for i, n in enumerate(result.names) if n.split("[")[0] in LOADS]
            limits = self._limits([result.names[i] for i in cols])
            result.values[:, cols] = np.clip(result.values[:, cols], -limits, limits)
        return result


def _stations(controller_fmu: str | Path) -> int:
    """``Ns`` of a PlateController FMU (the number of ``U1[j]`` outputs)."""
    from fmpy import read_model_description

    md = read_model_description(str(controller_fmu))
    return sum(1 for v in md.modelVariables if v.name.startswith("U1["))


def run_perturbed(case: Case, plant_fmu: str | Path, controller_fmu: str | Path) -> CosimResult:
    """Run ``case`` with its measurement noise and/or load saturation (module docstring).

    :class:`cosim.master.CoSimulation` in its Gauss-Seidel ordering, with a
    :class:`Perturbation` as its exchange hook: the values in transit are changed, the
    exchange at t = 0 included. The recorded loads are the saturated ones (what the
    plate felt). A failed run raises :class:`cosim.master.CosimError` whose ``partial``
    holds what was recorded before the failure. With ``noise = 0`` and no saturation
    it reproduces :func:`cosim.master.run_cosimulation` (``tests/test_sweep.py``).
    """
    sim = CoSimulation(plant_fmu, controller_fmu, stop=case.stop, step=case.step,
                       plant_start_values=case.plant_values, controller_start_values=case.controller_values,
                       record=case.record(_stations(controller_fmu)), record_every=case.record_every,
                       progress=False)
    hook = Perturbation(case.options, sim.exchanged_names(TO_CONTROLLER), sim.exchanged_names(TO_PLANT))
    sim.exchange_hook = hook
    try:
        sim.open()
        sim.advance()
    except CosimError as err:
        # keep what was recorded: the caller reports divergence with the partial record
        err.partial = hook.felt(sim.result())
        raise
    finally:
        sim.close()
    res = hook.felt(sim.result())
    res.info["perturbed"] = True
    return res


def _looks_diverged(message: str) -> bool:
    """Whether a failure message says the state blew up (plant) or went non-finite (controller)."""
    m = message.lower()
    return "blew up" in m or "not finite" in m or "diverg" in m


def run_case(case: Case, fmus: FmuBundle | Mapping[str, str | Path]) -> dict[str, Any]:
    """Run one case and return its metrics row; never raises.

    A failed run gives a row with ``status = "error"`` (or ``"diverged"`` when the
    plant refused a step because its state blew up) and the message in ``error``;
    metrics of the part recorded before the failure are kept when available.
    """
    wall0 = time.perf_counter()
    row: dict[str, Any] = case.describe()
    row.update({"status": "error", "error": "", "refused_at": float("nan"),
                "worker": f"{socket.gethostname()}:{os.getpid()}"})
    try:
        paths = fmus.paths() if isinstance(fmus, FmuBundle) else {k: str(v) for k, v in fmus.items()}
        try:
            if case.options.perturbed:
                res = run_perturbed(case, paths[PLANT], paths[CONTROLLER])
            else:
                res = run_cosimulation(paths[PLANT], paths[CONTROLLER], stop=case.stop, step=case.step,
                                       plant_start_values=case.plant_values,
                                       controller_start_values=case.controller_values,
                                       record=case.record(_stations(paths[CONTROLLER])),
                                       record_every=case.record_every, ordering=case.options.ordering,
                                       progress=False)
        except CosimError as exc:
            # one line (a CSV cell): the FMU's log messages follow the first line
            row["error"] = " | ".join(ln.strip() for ln in str(exc).splitlines() if ln.strip())[:800]
            partial = getattr(exc, "partial", None)
            if partial is not None and len(partial.time) > 1:
                row.update(case_metrics(case, partial))
            row["status"] = "diverged" if _looks_diverged(str(exc)) else "error"
            # when the plate (or the controller) refused a step: a row of its own, not a crash of the study
            row["refused_at"] = float(exc.time) if exc.time is not None else float("nan")
        else:
            row.update(case_metrics(case, res))
            row["init_s"] = res.info.get("init_time_s", float("nan"))
    except Exception as exc:  # noqa: BLE001 - a case must become a row, never crash the sweep
        row["status"] = "error"
        row["error"] = f"{type(exc).__name__}: {exc}"[:500]
        row["traceback"] = traceback.format_exc(limit=3)[-1000:]
    row["wall_s"] = time.perf_counter() - wall0
    return row


# =========================================================================== the cluster
@contextlib.contextmanager
def local_client(n_workers: int = 2, scheduler: str | None = None) -> Iterator[Any]:
    """A ``distributed.Client``: to ``scheduler`` when given, else to a new LocalCluster.

    The local cluster has ``n_workers`` worker processes with one thread each
    (``processes=True``: each process loads its own FMUs) and no dashboard.
    """
    from distributed import Client, LocalCluster

    if scheduler:
        client = Client(scheduler)
        try:
            yield client
        finally:
            client.close()
        return
    if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1:
        raise ValueError(f"n_workers = {n_workers!r} must be an integer >= 1")
    with LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=40) as cluster, Client(cluster) as client:
        yield client


def _gather(futures: Sequence[Any], names: Sequence[str], failed: Callable[[int, Exception], dict], title: str,
            progress: bool | None) -> list[dict]:
    """The futures' rows in their order, collected as they complete, with a tqdm bar on stderr.

    ``failed(i, exc)`` is the row of a future that raised. ``progress``: None shows
    the bar only when stderr is a terminal.
    """
    from distributed import as_completed
    from tqdm import tqdm

    index = {f.key: i for i, f in enumerate(futures)}
    rows: list[dict | None] = [None] * len(futures)
    enabled = sys.stderr.isatty() if progress is None else bool(progress)
    with tqdm(total=len(futures), desc=title, unit="case", file=sys.stderr, disable=not enabled) as bar:
        for fut in as_completed(futures):
            i = index[fut.key]
            try:
                rows[i] = fut.result()
            except Exception as exc:  # noqa: BLE001 - worker died, task cancelled, ...
                rows[i] = failed(i, exc)
            row = rows[i] or {}
            bar.set_postfix_str(f"last {row.get('name', names[i])} {row.get('status', 'done')} "
                                f"({row.get('wall_s', float('nan')):.1f} s)", refresh=False)
            bar.update(1)
            fut.release()
    return [r for r in rows]  # type: ignore[misc]


def map_parallel(func: Callable[[Any], dict], items: Sequence[Any], *, client: Any = None,
                 scheduler: str | None = None, n_workers: int = 2, progress: bool | None = None,
                 title: str = "sweep", names: Sequence[str] | None = None) -> list[dict]:
    """Apply ``func`` to every item on the cluster; rows come back in the order of ``items``.

    ``func`` must be importable on the workers and should not raise (a task that
    fails or whose worker dies becomes ``{"name": ..., "status": "error", "error": ...}``).
    With ``client`` given it is used as is; otherwise :func:`local_client`.
    """
    items = list(items)
    names = [str(getattr(it, "name", i)) for i, it in enumerate(items)] if names is None else list(names)
    if not items:
        return []
    with (contextlib.nullcontext(client) if client is not None
          else local_client(n_workers, scheduler)) as cl:
        futures = cl.map(func, items, pure=False, key=[f"{title}-{i}-{names[i]}" for i in range(len(items))])
        return _gather(futures, names, lambda i, exc: {"name": names[i], "status": "error",
                                                       "error": f"{type(exc).__name__}: {exc}"[:500]},
                       title, progress)


def run_sweep(cases: Sequence[Case], fmus: FmuBundle | Mapping[str, str | Path], *, client: Any = None,
              scheduler: str | None = None, n_workers: int = 2, progress: bool | None = None,
              title: str = "sweep") -> list[dict[str, Any]]:
    """Run every case on a dask cluster; one metrics row per case, in the order of ``cases``.

    Parameters
    ----------
    cases : sequence of Case
        Names must be unique.
    fmus : FmuBundle or mapping
        The built FMUs (``fmu_build.build`` output or an :class:`FmuBundle`).
    client : distributed.Client, optional
        Use this client (and its cluster).
    scheduler : str, optional
        Address of an existing scheduler (``tcp://host:8786``); else a LocalCluster
        with ``n_workers`` single-threaded worker processes is started and stopped.
    progress : bool, optional
        A progress bar (tqdm) on stderr; default when stderr is a terminal.
    """
    cases = list(cases)
    for c in cases:
        if not isinstance(c, Case):
            raise TypeError(f"{c!r} is not a Case")
    dup = {c.name for c in cases if sum(d.name == c.name for d in cases) > 1}
    if dup:
        raise ValueError(f"case names must be unique; repeated: {sorted(dup)}")
    bundle = fmus if isinstance(fmus, FmuBundle) else FmuBundle.from_paths(fmus)
    with (contextlib.nullcontext(client) if client is not None
          else local_client(n_workers, scheduler)) as cl:
        # once per worker, not once per case; a fresh key per sweep, so that a second sweep on the
        # same client never meets the first one's copy while the scheduler is releasing it
        shipped = cl.scatter(bundle, broadcast=True, hash=False)
        futures = [cl.submit(run_case, c, shipped, pure=False, key=f"{title}-{i}-{c.name}")
                   for i, c in enumerate(cases)]
        # a task that raised: e.g. the worker process died in an FMU
        return _gather(futures, [c.name for c in cases],
                       lambda i, exc: {**cases[i].describe(), "status": "error",
                                       "error": f"{type(exc).__name__}: {exc}"[:500]},
                       title, progress)


# =========================================================================== tables
def write_csv(rows: Sequence[Mapping[str, Any]], path: str | Path, columns: Sequence[str] | None = None) -> Path:
    """Write rows to CSV: ``columns`` first (default: keys in first-seen order), then any others."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cols: list[str] = list(columns or [])
    for r in rows:
        for k in r:
            if k not in cols and k != "traceback":
                cols.append(k)

    def fmt(v: Any) -> Any:
        if isinstance(v, float):
            return "" if math.isnan(v) else f"{v:.6g}"
        return v

    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: fmt(r.get(k, "")) for k in cols})
    return path


def read_csv(path: str | Path) -> list[dict[str, Any]]:
    """Read a table written by :func:`write_csv` (numbers parsed, empty cells as NaN)."""
    def parse(v: str) -> Any:
        if v == "":
            return float("nan")
        for cast in (int, float):
            try:
                return cast(v)
            except ValueError:
                pass
        return {"True": True, "False": False}.get(v, v)

    with open(path, newline="") as fh:
        return [{k: parse(v) for k, v in r.items()} for r in csv.DictReader(fh)]
