"""The continuous closed loop of a modal plant and one mode's observer-based law (analysis only)."""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from fmu_controller.output_feedback import OutputFeedback
from fmu_common.parameters import ParameterError
from verification.modal_sim import paper_initial_state

__all__ = ["closed_loop", "closed_loop_X", "plant_measurement"]


def closed_loop(of: OutputFeedback, plant) -> np.ndarray:
    """Continuous-time matrix of plant + observer + law ``of``, state ``[s_plant; s_observer]``.

    ``plant`` is a :class:`verification.modal_sim.RiemannPlant` with
    ``input="physical"`` (any grid); only its measurement ``y`` and its
    input enter the observer.
    """
    Cy, Dy = plant_measurement(of, plant)
    ob = of.observer
    npl, no, nm = plant.n_state, ob.n_state, ob.n_meas
    By, BU = ob.B[:, :nm], ob.B[:, nm:]
    if np.any(Dy):
        # the plant's alpha(1) holds r(1) = Z(1) through its quadrature: U = Ks s + Ko s_observer
        H = np.linalg.inv(np.eye(3) - of.Gy @ Dy)
        Ks, Ko = H @ of.Gy @ Cy, H @ of.Gs
        BU = BU + By @ Dy
    else:
        Ks, Ko = of.Gy @ Cy, of.Gs
    A = np.zeros((npl + no, npl + no))
    A[:npl, :npl] = plant.A + plant.B @ Ks
    A[:npl, npl:] = plant.B @ Ko
    A[npl:, :npl] = By @ Cy + BU @ Ks
    A[npl:, npl:] = ob.A + BU @ Ko
    return A

def plant_measurement(of: OutputFeedback, plant) -> tuple[np.ndarray, np.ndarray]:
    """``y = Cy s + Dy U`` of a physical-input RiemannPlant, in the observer's layout."""
    if getattr(plant, "input", None) != "physical":
        raise ParameterError("the plant must take physical inputs (RiemannPlant(..., input='physical'))")
    npl, nm = plant.n_state, of.observer.n_meas
    Cy, Dy = np.zeros((nm, npl)), np.zeros((nm, 3))
    for c in range(3):
        Cy[c, c * plant.nx] = 1.0              # Z(0) is the first Z node of each component
    Cy[3:6, plant.sl_X] = np.eye(3)
    if of.observer.collocated:
        Cy[6:9] = plant.Y1(np.eye(npl)).T       # Y(1): the last Y node of each component
        a = plant._alpha1_row()
        Cy[9], Dy[9] = a @ plant.P_s, a @ plant.P_u
    return Cy, Dy

def closed_loop_X(of: OutputFeedback, plant, t_end: float, dt: float = 0.02, A: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """``X(t)`` of the continuous closed loop from the paper's plant state and a zero observer.

    Sampled every ``dt`` up to ``t_end`` with the exact propagator of
    :func:`closed_loop` (pass it as ``A`` if already built).
    """
    A = closed_loop(of, plant) if A is None else A
    z = np.concatenate([paper_initial_state(plant.model, plant.nx), np.zeros(of.observer.n_state)])
    Ph = sla.expm(A * dt)
    ns = int(round(t_end / dt))
    X = np.empty((ns + 1, 3))
    for k in range(ns + 1):
        X[k] = z[plant.sl_X]
        z = Ph @ z
    return np.arange(ns + 1) * dt, X
