"""Discrete Fourier transforms between the edge stations and the modes.

The stations are ``y_j = j L / M``, ``j = 0..M`` (``M = Ns - 1``). On this grid
the sine modes ``sin(n pi y / L)`` (w, alpha, U1, U2) and the cosine modes
``cos(n pi y / L)`` (beta, U3) are discretely orthogonal: DST-I and DCT-I.
The projection is the trapezoidal rule for the continuous coefficients
(``2/L int_0^L f sin`` and ``2/L`` or, for n = 0, ``1/L int_0^L g cos``;
docs/model.md, section 5), and it is exact for every sampled sum of modes ``n <= M - 1``.
"""
from __future__ import annotations

import numpy as np

__all__ = ["StationTransform"]


class StationTransform:
    """Analysis and synthesis matrices for modes ``n = 0..N`` on ``Ns`` stations.

    Parameters
    ----------
    stations : int
        Number of stations ``Ns`` (>= 3), ``y_j = (j-1) L/(Ns-1)`` for j = 1..Ns.
    L : float
        Span of the plate (> 0).
    N : int
        Highest mode (>= 0). Must satisfy ``N <= Ns - 2`` so that the modes are
        resolved (and distinct) on the stations.

    Attributes
    ----------
    y : ndarray, shape (Ns,)
    sin_analysis, cos_analysis : ndarray, shape (N+1, Ns)
        Row n maps station values to the coefficient of mode n (row 0 of the
        sine matrix is zero: ``sin 0 = 0``).
    sin_synthesis, cos_synthesis : ndarray, shape (Ns, N+1)
        Evaluate a modal sum at the stations.
    """

    def __init__(self, stations: int, L: float, N: int) -> None:
        if isinstance(stations, bool) or int(stations) != stations or stations < 3:
            raise ValueError(f"stations = {stations!r} must be an integer >= 3")
        if isinstance(N, bool) or int(N) != N or N < 0:
            raise ValueError(f"N = {N!r} must be a non-negative integer")
        if N > stations - 2:
            raise ValueError(
                f"N = {N} modes cannot be resolved on {stations} stations: need N <= Ns - 2 = {stations - 2}"
            )
        if not (np.isfinite(L) and L > 0):
            raise ValueError(f"L = {L!r} must be finite and > 0")
        self.stations, self.L, self.N = int(stations), float(L), int(N)
        M = self.stations - 1
        j = np.arange(M + 1)
        n = np.arange(self.N + 1)
        self.y = j * self.L / M
        angle = np.pi * np.outer(n, j) / M  # (N+1, Ns)
        self.sin_synthesis = np.sin(angle).T
        self.cos_synthesis = np.cos(angle).T
        trap = np.ones(M + 1)
        trap[[0, -1]] = 0.5  # trapezoidal end weights (sin vanishes there anyway)
        self.sin_analysis = (2.0 / M) * np.sin(angle) * trap
        scale = np.full(self.N + 1, 2.0 / M)
        scale[0] = 1.0 / M
        self.cos_analysis = scale[:, None] * np.cos(angle) * trap

    def project_sine(self, values: np.ndarray) -> np.ndarray:
        """Sine coefficients ``(..., N+1)`` of station values ``(..., Ns)``."""
        return np.asarray(values) @ self.sin_analysis.T

    def project_cosine(self, values: np.ndarray) -> np.ndarray:
        """Cosine coefficients ``(..., N+1)`` of station values ``(..., Ns)``."""
        return np.asarray(values) @ self.cos_analysis.T

    def synthesize_sine(self, coeffs: np.ndarray) -> np.ndarray:
        """Station values ``(..., Ns)`` of ``sum_n c_n sin(n pi y/L)``."""
        return np.asarray(coeffs) @ self.sin_synthesis.T

    def synthesize_cosine(self, coeffs: np.ndarray) -> np.ndarray:
        """Station values ``(..., Ns)`` of ``sum_n c_n cos(n pi y/L)``."""
        return np.asarray(coeffs) @ self.cos_synthesis.T
