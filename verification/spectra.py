"""Closed-loop spectra of one mode: the output feedback on a modal plant it does not model exactly.

The plant is :class:`verification.modal_sim.RiemannPlant` with physical inputs on a
grid of ``plant_nx`` cells, the controller an :class:`~fmu_controller.output_feedback.OutputFeedback`
on an observer of ``observer_nx`` cells. With ``plant_nx > observer_nx`` the plant
carries content the observer does not resolve: the robustness test of
``docs/collocated.md`` (section 6). The loop is closed in continuous time
(:meth:`OutputFeedback.closed_loop`); the spectral abscissa is the slowest decay rate.

:func:`sampled_closed_loop` is the same loop sampled at the communication step (Gauss-Seidel).
:func:`delayed_sampled_loop` samples a controller (:func:`controller_step`) with a plant that
provides its own propagator and the controller FMU's measurement rows
(:class:`verification.edge_plant.FEMEdgePlant`, which damps nothing), with a delay of whole
steps: the Jacobi ordering and extra delays of ``docs/collocated.md``, section 9.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fmu_controller.controller import ControllerSettings
from fmu_controller.kernels import StateFeedbackDesign, feedback_gains
from verification.modal_sim import RiemannPlant
from fmu_controller.observer import ModalObserver, kernel_grid
from fmu_controller.observer_kernels import ObserverDesign
from fmu_controller.output_feedback import OutputFeedback
from fmu_controller.riemann import RiemannModel
from fmu_controller.state_feedback import StateFeedbackLaw
from fmu_common.parameters import PlateParameters
from verification.closed_loop import closed_loop, plant_measurement

__all__ = ["SpectrumCase", "closed_loop_abscissa", "output_feedback", "sampled_closed_loop", "sampled_abscissa",
           "controller_step", "delayed_sampled_loop", "worst_eigenvalue"]

#: The two designs: the paper's (free-edge measurements) and the collocated one.
DESIGNS = {"paper": "corrected", "collocated": "collocated"}


@dataclass(frozen=True)
class SpectrumCase:
    """One closed loop of the robustness sweep (``benchmarks/robustness.py``).

    Parameters
    ----------
    mode : {"paper", "collocated"}
        The design.
    n : int
        Fourier mode.
    delta : float
        Assigned decay rate (all three components).
    observer_nx, plant_nx : int
        Cells of the observer and of the plant grids.
    l : float
        Observer gain (all three components).
    """

    mode: str
    n: int
    delta: float
    observer_nx: int
    plant_nx: int
    l: float = 20.0

    def __post_init__(self) -> None:
        if self.mode not in DESIGNS:
            raise ValueError(f"mode = {self.mode!r} must be one of {tuple(DESIGNS)}")


def output_feedback(params: PlateParameters, case: SpectrumCase, cache_dir=None) -> OutputFeedback:
    """The output feedback of ``case`` (kernels from the disk cache, observer kernels on its grid).

    The observer kernels use the controller's grid rule ``max(observer_nx, 50)``
    (``fmu_controller.controller.PlateControllerCore``).
    """
    design = ObserverDesign((case.l,) * 3, x1_condition=DESIGNS[case.mode])
    ob = ModalObserver(params, case.n, design, nx=case.observer_nx, kernel_nx=kernel_grid(case.observer_nx),
                       cache_dir=cache_dir)
    g = feedback_gains(params, case.n, StateFeedbackDesign((case.delta,) * 3), dx=0.01, cache_dir=cache_dir)
    return OutputFeedback.from_law(ob, StateFeedbackLaw(g, ob.x))


def closed_loop_abscissa(case: SpectrumCase, params: PlateParameters | None = None,
                         cache_dir=None) -> tuple[float, float]:
    """Spectral abscissa [1/s] of the closed loop and the frequency [rad/s] of that eigenvalue."""
    params = PlateParameters() if params is None else params
    of = output_feedback(params, case, cache_dir)
    plant = RiemannPlant(RiemannModel(params, case.n), nx=case.plant_nx, input="physical")
    ev = np.linalg.eigvals(closed_loop(of, plant))
    k = int(np.argmax(ev.real))
    return float(ev[k].real), float(abs(ev[k].imag))


class _MeasuredPlant:
    """A physical-input RiemannPlant seen through the observer's measurement rows ``y = Cm s + Dm U``."""

    def __init__(self, of: OutputFeedback, plant: RiemannPlant) -> None:
        self.plant = plant
        self.Cm, self.Dm = plant_measurement(of, plant)
        self.n_state = plant.n_state

    def propagator(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        return self.plant._propagator(dt)


def sampled_closed_loop(of: OutputFeedback, plant: RiemannPlant, dt: float) -> np.ndarray:
    """One-step map of the sampled loop, Gauss-Seidel ordering (the master's default).

    State ``[s_plant; xc]`` at a sample, ``xc`` the controller's (:func:`controller_step`):
    the plant steps exactly with ``U`` held (zero-order hold), the controller then reads the
    new measurement ``y`` and takes its own exact step (:attr:`OutputFeedback.step_matrix`,
    measurements interpolated linearly between samples), which gives the next held ``U``.
    It is :func:`delayed_sampled_loop` with no delay.
    """
    ob = of.observer
    if ob.dt is None or abs(ob.dt - dt) > 1e-15:
        ob.discretize(dt, ob.hold)
        of._build_step()
    return delayed_sampled_loop(controller_step(of), _MeasuredPlant(of, plant), dt, 0)


def sampled_abscissa(case: SpectrumCase, dt: float, params: PlateParameters | None = None,
                     cache_dir=None, x1_extrapolation: float | None = None,
                     x1_extrapolation_order: int | None = None) -> tuple[float, float]:
    """Slowest decay rate [1/s] of the sampled loop and that eigenvalue's frequency [rad/s].

    ``(log|mu| / dt, |arg mu| / dt)`` of the largest-modulus eigenvalue of
    :func:`sampled_closed_loop`. ``x1_extrapolation`` and ``x1_extrapolation_order`` are the
    controller's (its defaults, :class:`fmu_controller.controller.ControllerSettings`, for the
    collocated design when None; the paper's design has none).
    """
    params = PlateParameters() if params is None else params
    of = output_feedback(params, case, cache_dir)
    if case.mode == "collocated":
        d = ControllerSettings()
        of = of.with_extrapolation(d.x1_extrapolation if x1_extrapolation is None else x1_extrapolation,
                                   d.x1_extrapolation_order if x1_extrapolation_order is None
                                   else x1_extrapolation_order)
    plant = RiemannPlant(RiemannModel(params, case.n), nx=case.plant_nx, input="physical")
    return worst_eigenvalue(np.linalg.eigvals(sampled_closed_loop(of, plant, dt)), dt)


# ---------------------------------------------------------------------------------------------
# the sampled loop on the non-dissipative plant, with ordering and delay (docs/collocated.md, section 9)
# ---------------------------------------------------------------------------------------------
def controller_step(of: OutputFeedback) -> tuple[np.ndarray, np.ndarray, slice]:
    """The sampled controller as ``xc+ = Ac xc + Bc y+``, ``U = xc[iu]`` (the load it holds).

    ``xc = [s_observer; y_prev; U]`` and ``y+`` the new measurement, formed with ``U``
    (:attr:`OutputFeedback.step_matrix`, ``x1_extrapolation`` included). From
    ``x1_extrapolation_order = 3`` on, ``xc`` ends with the ``Y(1), alpha(1)`` of the sample
    before ``y_prev``, which enter ``U`` through :attr:`OutputFeedback.G2`.
    """
    ob = of.observer
    no, nm = ob.n_state, ob.n_meas
    S = of.step_matrix                    # [s_o+; U+] = S [s_o; y_prev; y+; U]
    ne = 0 if of.G2 is None else 4
    n = no + nm + 3 + ne
    io, iy, iu, ie = slice(0, no), slice(no, no + nm), slice(no + nm, no + nm + 3), slice(no + nm + 3, n)
    Ac, Bc = np.zeros((n, n)), np.zeros((n, nm))
    for rows, part in ((io, S[:no]), (iu, S[no:])):
        Ac[rows, io] = part[:, :no]
        Ac[rows, iy] = part[:, no:no + nm]
        Ac[rows, iu] = part[:, no + 2 * nm:]
        Bc[rows] = part[:, no + nm:no + 2 * nm]
    Bc[iy] = np.eye(nm)
    if ne:
        Ac[iu, ie] = of.G2
        Ac[ie, no + 6:no + 10] = np.eye(4)    # the last sample's edge terms move back one
    return Ac, Bc, iu


def delayed_sampled_loop(controller: tuple[np.ndarray, np.ndarray, slice], plant, dt: float,
                         delay: int, form_with: str = "held") -> np.ndarray:
    """One-step map of the sampled loop with ``delay`` communication steps on the measurement.

    ``controller`` is ``(Ac, Bc, iu)`` of :func:`controller_step` (or of a variant with more
    states), discretized for ``dt``; ``plant`` has :meth:`propagator` and the measurement
    rows ``Cm``, ``Dm`` (:class:`verification.edge_plant.FEMEdgePlant`). State
    ``[s_plant; xc; r_1 .. r_delay]``, ``r_i = Cm s`` of ``i`` samples ago. The plant steps
    exactly with the controller's ``U`` held; the controller then receives the plant's
    edge values of ``delay`` steps ago and forms ``y`` with its own held ``U`` (as the
    controller FMU does). ``delay = 0`` is Gauss-Seidel, 1 Jacobi; a delay on the loads
    gives the same loop (the delays commute around it). ``form_with="plant"`` forms ``y``
    with the load the plant held while the sample was taken (a controller that knows
    the delay), instead of its own last output.
    """
    if form_with not in ("held", "plant"):
        raise ValueError(f"form_with = {form_with!r} must be 'held' or 'plant'")
    if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) or delay < 0:
        raise ValueError(f"delay = {delay!r} must be an integer >= 0")
    Ac, Bc, iu = controller
    Phi, Gam = plant.propagator(dt)
    Cm, Dm = plant.Cm, plant.Dm
    npl, nc, nm = plant.n_state, Ac.shape[0], Cm.shape[0]
    ip, ic = slice(0, npl), slice(npl, npl + nc)
    U = slice(npl + iu.start, npl + iu.stop)
    ir = [slice(npl + nc + i * nm, npl + nc + (i + 1) * nm) for i in range(delay)]
    size = npl + nc + delay * nm
    new_edge = np.zeros((nm, size))       # Cm s+ = Cm (Phi s + Gam U)
    new_edge[:, ip], new_edge[:, U] = Cm @ Phi, Cm @ Gam
    if form_with == "plant":
        new_edge[:, U] += Dm              # formed with the load the plant held over the step
    y = new_edge.copy() if delay == 0 else np.zeros((nm, size))
    if delay:
        y[:, ir[-1]] = np.eye(nm)
    if form_with == "held":
        y[:, U] += Dm                     # formed with the controller's held U
    T = np.zeros((size, size))
    T[ip, ip], T[ip, U] = Phi, Gam
    T[ic, ic] = Ac
    T[ic] += Bc @ y
    if delay:
        T[ir[0]] = new_edge
        for a, b in zip(ir[1:], ir[:-1]):
            T[a, b] = np.eye(nm)
    return T


def worst_eigenvalue(mu: np.ndarray, dt: float) -> tuple[float, float]:
    """``(ln|mu| / dt, |arg mu| / dt)`` of the largest-modulus one of a one-step map's eigenvalues."""
    k = int(np.argmax(np.abs(mu)))
    return float(np.log(abs(mu[k])) / dt), float(abs(np.angle(mu[k])) / dt)
