"""The plate and the controller in one Python process, without FMI.

The same numerics as the two FMUs (``fmu_plate.plate2d.PlateModel`` and
``fmu_controller.controller.PlateControllerCore``), exchanged in the orderings of
:mod:`cosim.master`: :func:`exchange_step` is one communication step (plant step,
plant outputs, controller step, in the master's Gauss-Seidel or Jacobi order) and
:func:`run_inprocess` the loop around it. It is the reference for the co-simulation
overhead benchmark (``benchmarks/cosim.py``), the in-process cases of the studies
(:mod:`plate_studies.studies`) and a fast way to explore designs.
"""
from __future__ import annotations

import time as _time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fmu_common.parameters import PlateParameters
from fmu_controller.controller import ControllerSettings, PlateControllerCore
from fmu_plate.plate2d import PlateGrid, PlateModel, PlateState

__all__ = ["InProcessResult", "ORDERINGS", "exchange_step", "run_inprocess"]

#: The orderings of :func:`exchange_step`, those of :mod:`cosim.master`.
ORDERINGS = ("gauss-seidel", "jacobi")


@dataclass
class InProcessResult:
    """Recorded samples of an in-process run (every ``record_every`` steps).

    Attributes
    ----------
    time : ndarray (nt,)
    energy : ndarray (nt,)
        The plant's ``Omega_a``.
    energy_hat : ndarray (nt,)
        The controller's estimate of it.
    edge : ndarray (nt, 15, Ns)
        Free-edge then actuated-edge measurements (the controller's inputs).
    loads : ndarray (nt, 3, Ns)
        Loads U1, U2, U3 applied from each recorded time on.
    info : dict
    state : PlateState
        The plant's state at the stop time.
    """

    time: np.ndarray
    energy: np.ndarray
    energy_hat: np.ndarray
    edge: np.ndarray
    loads: np.ndarray
    info: dict = field(default_factory=dict)
    state: Any = None


def exchange_step(plant: PlateModel, core: PlateControllerCore, state: PlateState, edge: np.ndarray,
                  loads: np.ndarray, h: float, ordering: str = "gauss-seidel"
                  ) -> tuple[PlateState, np.ndarray, np.ndarray]:
    """One communication step of ``h``; returns the new ``(state, edge, loads)``.

    ``edge`` and ``loads`` are the values exchanged at the step's start (the loads
    the plant holds over the step). Gauss-Seidel, the master's default: the plant
    steps, its new edge values go to the controller, whose new loads are computed
    from the edge values of the same instant. Jacobi: the controller steps on the
    edge values of the step's start, then the plant (the loads lag by one step).
    """
    if ordering == "gauss-seidel":
        state = plant.step(state, h, loads[0], loads[1], loads[2])
        edge = plant.edge_measurements(state)
        return state, edge, core.step(edge)
    if ordering != "jacobi":
        raise ValueError(f"ordering = {ordering!r}: use one of {', '.join(ORDERINGS)}")
    new_loads = core.step(edge)
    state = plant.step(state, h, loads[0], loads[1], loads[2])
    return state, plant.edge_measurements(state), new_loads


def run_inprocess(
    plant_params: PlateParameters | None = None,
    settings: ControllerSettings | None = None,
    stop: float = 10.0,
    step: float = 1e-3,
    grid: PlateGrid | None = None,
    damping: float = 0.0,
    ic_scale: float = 1.0,
    ic_smooth: bool = False,
    record_every: int = 10,
    energies: bool = True,
    *,
    plant: PlateModel | None = None,
    state: PlateState | None = None,
    record_final: bool = False,
    ordering: str = "gauss-seidel",
) -> InProcessResult:
    """Run the closed (or open, ``settings.control_enabled=False``) loop in process.

    At t = 0 the controller takes the plant's first edge values (``core.start``, as
    the FMUs exchange after initialization); then :func:`exchange_step` until ``stop``.

    Parameters
    ----------
    plant_params : PlateParameters, optional
        The plant (the paper's set by default); the controller's design model is
        ``settings.params``.
    settings : ControllerSettings, optional
        The controller (paper defaults).
    stop, step : float
        Final time and sample time [s].
    grid, damping, ic_scale, ic_smooth
        The plant's grid, Kelvin-Voigt damping, initial-state scale and choice
        (the paper's state, or the smooth compatible one).
    record_every : int
        Record every k-th step (and the first sample).
    energies : bool
        Compute ``energy`` and ``energy_hat`` at the recorded samples (the plate's
        energy needs the whole field).
    plant : PlateModel, optional
        A plant built by the caller (then ``plant_params``, ``grid`` and ``damping``
        are not used).
    state : PlateState, optional
        The initial state (then ``ic_scale`` and ``ic_smooth`` are not used).
    record_final : bool
        Also record the stop time when it is not a multiple of ``record_every`` steps.
    ordering : {"gauss-seidel", "jacobi"}
        See :func:`exchange_step`.
    """
    settings = ControllerSettings() if settings is None else settings
    t0 = _time.perf_counter()
    if plant is None:
        plant_params = PlateParameters() if plant_params is None else plant_params
        grid = PlateGrid(stations=settings.stations) if grid is None else grid
        plant = PlateModel(plant_params, grid, damping=damping, dt_max=step)
    core = PlateControllerCore(settings, dt=step)
    t_init = _time.perf_counter() - t0
    if state is None:
        state = plant.initial_state(ic_scale, smooth=ic_smooth)
    n_steps = int(round(stop / step))
    T, E, Eh, edge_log, load_log = [], [], [], [], []

    def record(k: int, y: np.ndarray, u: np.ndarray) -> None:
        T.append(k * step)
        edge_log.append(y)
        load_log.append(u)
        if energies:
            E.append(plant.energy(state))
            Eh.append(core.estimated_energy())

    y = plant.edge_measurements(state)
    u = core.start(y)
    record(0, y, u)
    t_loop = _time.perf_counter()
    for k in range(1, n_steps + 1):
        state, y, u = exchange_step(plant, core, state, y, u, step, ordering)
        if k % record_every == 0 or (record_final and k == n_steps):
            record(k, y, u)
    wall = _time.perf_counter() - t_loop
    return InProcessResult(
        time=np.array(T), energy=np.array(E), energy_hat=np.array(Eh), edge=np.array(edge_log),
        loads=np.array(load_log),
        info={"init_s": t_init, "loop_s": wall, "us_per_step": wall / max(n_steps, 1) * 1e6,
              "recorded": len(T)},
        state=state,
    )
