"""The plate FMU's discretization against an independent one (verification/q1_plate.py).

Bilinear elements in x and y with Newmark in time share nothing with the plate's quartic
elements, exact y transforms and modal stepper but the problem. From the smooth, compatible
state (the raw paper state violates the edge conditions, so neither grid converges at its
order there; docs/oracles.md section 5), open loop, t = 10: the Q1 plate on 20 x 36 and
40 x 72 elements converges to the plate's free-edge values at about second order, and its
Richardson extrapolation meets them.
"""
from __future__ import annotations

import numpy as np
import pytest

from fmu_common.parameters import PlateParameters
from fmu_plate.plate2d import PlateGrid, PlateModel
from verification.q1_plate import Q1Plate

T = 10.0
GRIDS = ((20, 36), (40, 72))


#: The default grid, and the cubic splines with as many x unknowns (docs/model.md section 8).
PLATES = {"lagrange": PlateGrid(), "splines": PlateGrid(nx=30, x_order=3, x_basis="spline")}


@pytest.mark.slow
def test_q1_plate_converges_to_the_plate_at_second_order():
    p = PlateParameters()
    q1 = []
    for nx, ny in GRIDS:
        m = Q1Plate(p, nx, ny)
        q, _ = m.run(*m.smooth_state(), 1e-3, int(round(T / 1e-3)))
        q1.append({k: v[:: ny // 36] for k, v in m.free_edge(q).items()})   # the plate's 37 stations
    for grid in PLATES.values():
        _check_against_q1(PlateModel(p, grid, blocks=[1]), q1)   # the smooth state lives in block k = 1


def _check_against_q1(plate: PlateModel, q1: list[dict]) -> None:
    edge = plate.edge_output_array(plate.step(plate.initial_state(smooth=True, ic_filter=None), T))
    ref = {"w": edge[0], "alpha": edge[3], "beta": edge[6]}
    for name, a in ref.items():
        scale = np.abs(a).max()
        d = [np.abs(a - g[name]).max() / scale for g in q1]
        order = np.log2(d[0] / d[1])
        # measured: w 0.59 -> 0.080 (order 2.9), alpha 0.136 -> 0.034 (2.0), beta 7.9e-3 -> 2.1e-3 (1.9)
        assert order > 1.5, (name, d)
        if name != "w":  # w converges from far (shear locking of bilinear w, alpha); its extrapolation is 9 %
            rich = (4.0 * q1[1][name] - q1[0][name]) / 3.0
            np.testing.assert_allclose(rich, a, rtol=0, atol=1e-3 * scale)   # measured 1e-4
