"""How the plate spreads the station loads over y: what the stations represent, or piecewise linear.

The controller sends U1, U2, U3 at the ``Ns`` stations ``y_j = j L/(Ns - 1)``. The plate needs
them at every node of its Q1 y grid (``ny = ny_per_station (Ns - 1)`` elements). Two
interpolants:

- **trigonometric** (the default): the station values are the samples of the spanwise sum
  the stations can represent, ``U1, U2 = sum_{n=1}^{Ns-2} c_n sin(n pi y/L)`` (DST-I of the
  interior stations) and ``U3 = sum''_{n=0}^{Ns-1} c_n cos(n pi y/L)`` (DCT-I, end terms
  halved). A sampled sine or cosine on the uniform nodes is exactly one transform vector of
  the Q1 y matrices (``docs/model.md`` section 6), so a station pattern of mode n loads
  block n only: the controller's modes 0..N reach exactly blocks 0..N, with no alias;
- **linear**: piecewise linear between the stations (the plate's interpolant before this module). Its interpolation
  error lands on the alias blocks ``2 (Ns - 1) -+ n`` (71 and 73 for n = 1 on the default
  grid), 4e-8 to 3.3e-6 of the squared load for n = 1..3, which the stations sample as mode n
  (``docs/plate_initial_state.md`` section 8.3).

Measured through both FMUs (``docs/plate_initial_state.md`` section 9.3; filtered paper state,
delta = 1, l = 20, 10 s at 1 ms): with the trigonometric loads the closed loop reaches
E(10)/E(0) = 5.15e-7 instead of 7.21e-7 (with the speed rule of the initial-state filter, the
default), and 2.64e-6 instead of 3.15e-6 with the wavenumber cutoff alone.
"""
from __future__ import annotations

import numpy as np

__all__ = ["TRIGONOMETRIC_LOADS", "station_interpolation"]

#: Default: the loads between the stations are the trigonometric sum the stations represent.
TRIGONOMETRIC_LOADS = True


def _linear(ny_per_station: int, stations: int) -> np.ndarray:
    """Nodal values ``(ny + 1, Ns)`` of the piecewise-linear interpolant of each station's unit value."""
    Iy = np.zeros((ny_per_station * (stations - 1) + 1, stations))
    r = np.arange(ny_per_station + 1) / ny_per_station
    for j in range(stations - 1):
        nodes = j * ny_per_station + np.arange(ny_per_station + 1)
        Iy[nodes, j] = 1.0 - r
        Iy[nodes, j + 1] = r
    return Iy


def station_interpolation(ny_per_station: int, stations: int, trigonometric: bool = TRIGONOMETRIC_LOADS
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Maps ``(ny + 1, Ns)`` from station values to nodal values: ``(sine fields, cosine field)``.

    The sine map serves U1 and U2 (their end stations are ignored by the trigonometric
    interpolant: every sine vanishes there), the cosine map U3. With ``trigonometric = False``
    both are the piecewise-linear interpolant.
    """
    if not trigonometric:
        Iy = _linear(ny_per_station, stations)
        return Iy, Iy.copy()
    M = stations - 1
    y = np.arange(ny_per_station * M + 1) / (ny_per_station * M)   # y/L at the nodes
    j = np.arange(stations) / M                                     # y/L at the stations
    n_sin = np.arange(1, M)
    I_sin = (2.0 / M) * np.sin(np.pi * np.outer(y, n_sin)) @ np.sin(np.pi * np.outer(n_sin, j))
    I_sin[:, [0, -1]] = 0.0  # sin(n pi j/M) = 0 at the ends, to rounding
    n_cos = np.arange(M + 1)
    half_n = np.where((n_cos == 0) | (n_cos == M), 0.5, 1.0)
    half_j = np.where((np.arange(stations) == 0) | (np.arange(stations) == M), 0.5, 1.0)
    I_cos = (2.0 / M) * (np.cos(np.pi * np.outer(y, n_cos)) * half_n) @ (np.cos(np.pi * np.outer(n_cos, j)) * half_j)
    return I_sin, I_cos
