"""The plate and the controller in one Python process, without FMI.

The same numerics as the two FMUs (``fmu_plate.plate2d.PlateModel`` and
``fmu_controller.controller.PlateControllerCore``) exchanged in the same order as
:mod:`cosim.master` (Gauss-Seidel, plant first). It is the reference for the
co-simulation overhead benchmark and a fast way to explore designs.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fmu_controller.controller import ControllerSettings, PlateControllerCore
from fmu_common.parameters import PlateParameters
from fmu_plate.plate2d import PlateGrid, PlateModel

__all__ = ["InProcessResult", "run_inprocess"]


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
    """

    time: np.ndarray
    energy: np.ndarray
    energy_hat: np.ndarray
    edge: np.ndarray
    loads: np.ndarray
    info: dict = field(default_factory=dict)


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
) -> InProcessResult:
    """Run the closed (or open, ``settings.control_enabled=False``) loop in process.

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
        energy needs the whole field, a few ms each).
    """
    import time as _time

    plant_params = PlateParameters() if plant_params is None else plant_params
    settings = ControllerSettings() if settings is None else settings
    grid = PlateGrid(stations=settings.stations) if grid is None else grid
    t0 = _time.perf_counter()
    plant = PlateModel(plant_params, grid, damping=damping, dt_max=step)
    core = PlateControllerCore(settings, dt=step)
    t_init = _time.perf_counter() - t0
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
        state = plant.step(state, step, u[0], u[1], u[2])
        y = plant.edge_measurements(state)
        u = core.step(y)
        if k % record_every == 0:
            record(k, y, u)
    wall = _time.perf_counter() - t_loop
    return InProcessResult(
        time=np.array(T), energy=np.array(E), energy_hat=np.array(Eh), edge=np.array(edge_log),
        loads=np.array(load_log),
        info={"init_s": t_init, "loop_s": wall, "us_per_step": wall / max(n_steps, 1) * 1e6,
              "recorded": len(T)},
    )
