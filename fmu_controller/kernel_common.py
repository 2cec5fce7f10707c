"""What the two kernel solvers share: jump records, solution and residual bases, cache keys.

The state-feedback kernels ``K``, ``L``, ``Phi`` (:mod:`fmu_controller.kernels`,
``docs/kernels.md``) and the observer kernels ``M``, ``N``
(:mod:`fmu_controller.observer_kernels`, ``docs/observer.md``) are solved by
different schemes on the same triangle ``0 <= y <= x <= 1``, but both

* split one family of entries into a continuous part plus constant jumps
  across straight characteristics (:class:`Jump`),
* define the target coupling ``Omega`` from the kernel's diagonal by the same
  formula, on opposite triangles (:func:`target_coupling`),
* check a solution by residuals computed from the solution alone, away from
  the jump lines (:class:`KernelResidualsBase`, :func:`interior_nodes_away`,
  :func:`centred_differences`; ``docs/oracles.md``, section 4),
* cache what the run time needs under a key that hashes every input
  (:func:`kernel_cache_key`, :mod:`fmu_controller.cache`).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from fmu_common.parameters import PlateParameters

from .cache import cache_key

__all__ = [
    "Jump",
    "KernelResidualsBase",
    "KernelSolutionBase",
    "centred_differences",
    "interior_nodes_away",
    "jumps_from_array",
    "jumps_to_array",
    "kernel_cache_key",
    "max_abs",
    "target_coupling",
]


# --------------------------------------------------------------------------- jumps
@dataclass(frozen=True)
class Jump:
    """A constant jump of kernel entry ``(i, j)`` (0-based) across a straight characteristic.

    Attributes
    ----------
    i, j : int
        The entry that jumps.
    slope : float
        ``dy/dx`` of the line, ``lambda_j / lambda_i``. Which point the line
        passes through, and which side carries ``value``, is the kernel
        family's: the state-feedback ``K_ij`` (``i > j``) jumps across
        ``y = slope x`` through the origin, ``value`` = above minus below
        (``docs/kernels.md``); the observer's ``N_ij`` (``i < j``) across the
        line through the corner (1, 1), see
        :class:`fmu_controller.observer_kernels.CornerJump` (``docs/observer.md``).
    value : float
        The size of the jump, constant along the line.
    """

    i: int
    j: int
    slope: float
    value: float


def jumps_to_array(jumps: Iterable[Jump]) -> np.ndarray:
    """Jumps as the ``(k, 4)`` float array ``[i, j, slope, value]`` stored in the cache files."""
    return np.array([[jp.i, jp.j, jp.slope, jp.value] for jp in jumps], dtype=float).reshape(-1, 4)


def jumps_from_array(arr: np.ndarray, cls: type[Jump] = Jump) -> tuple[Jump, ...]:
    """Inverse of :func:`jumps_to_array`; ``cls`` is the kernel family's jump class."""
    return tuple(cls(int(a), int(b), float(s), float(v)) for a, b, s, v in arr)


# --------------------------------------------------------------------------- solutions
@dataclass(frozen=True)
class KernelSolutionBase:
    """Fields every kernel solution has (the solver's full output of one mode).

    Attributes
    ----------
    params : PlateParameters
    n : int
        The mode.
    x : ndarray (N+1,)
        Grid ``x_m = m/N``, the same nodes in x and in y.
    Omega : ndarray (N+1, 3, 3)
        The target system's coupling ``Omega`` on the grid.
    jumps : tuple of Jump
    solve_s : float
        Wall time of the solve (without any residual evaluation).
    """

    params: PlateParameters
    n: int
    x: np.ndarray
    Omega: np.ndarray
    jumps: tuple
    solve_s: float

    @property
    def dx(self) -> float:
        """Grid step ``1/N``."""
        return 1.0 / (self.x.size - 1)


# --------------------------------------------------------------------------- residuals
class KernelResidualsBase:
    """Common behaviour of the residual records (subclasses are frozen dataclasses).

    A subclass lists its PDE/ODE residual fields in ``_PDE_FIELDS`` and its
    boundary-condition fields in ``_BC_FIELDS``; ``pde_max`` and ``bc_max`` are
    their maxima, taken in that order.
    """

    _PDE_FIELDS: ClassVar[tuple[str, ...]] = ()
    _BC_FIELDS: ClassVar[tuple[str, ...]] = ()

    @property
    def pde_max(self) -> float:
        """Largest PDE/ODE residual (the 'kernel residual' of the benchmarks)."""
        return max(getattr(self, k) for k in self._PDE_FIELDS)

    @property
    def bc_max(self) -> float:
        """Largest boundary-condition residual."""
        return max(getattr(self, k) for k in self._BC_FIELDS)

    def as_dict(self) -> dict:
        """Every field (tuples as lists) plus ``pde_max`` and ``bc_max``: JSON-able."""
        d = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            d[f.name] = list(v) if isinstance(v, tuple) else v
        d["pde_max"] = self.pde_max
        d["bc_max"] = self.bc_max
        return d

    @classmethod
    def from_dict(cls, d: dict):
        """Inverse of :meth:`as_dict` (derived keys such as ``pde_max`` are ignored)."""
        vals = {}
        for f in dataclasses.fields(cls):
            v = d[f.name]
            vals[f.name] = tuple(v) if isinstance(v, list) else v
        return cls(**vals)


def max_abs(a) -> float:
    """``max |a|`` as a float, 0 for an empty array."""
    return float(np.max(np.abs(a))) if np.size(a) else 0.0


def interior_nodes_away(N: int, h: float, slopes: Iterable[float], anchor: float,
                        margin: float = 2.5) -> tuple[np.ndarray, np.ndarray]:
    """Interior nodes ``(m, k)`` whose centred stencil keeps away from the given lines.

    Nodes ``1 <= k <= m - 1``, ``1 <= m <= N - 1`` of the triangle whose
    distance to every line ``y - anchor = s (x - anchor)`` (``s`` in
    ``slopes``) exceeds ``margin`` cells: the kernels jump or are kinked on
    those lines, where centred differences mean nothing.

    Returns
    -------
    m, k : ndarray of int
    """
    m_i, k_i = np.meshgrid(np.arange(1, N), np.arange(1, N), indexing="ij")
    ok = k_i <= m_i - 1
    m_i, k_i = m_i[ok], k_i[ok]
    away = np.ones(m_i.shape, bool)
    for s in slopes:
        dist = np.abs((k_i * h - anchor) - s * (m_i * h - anchor)) / math.hypot(1.0, s)
        away &= dist > margin * h
    return m_i[away], k_i[away]


def centred_differences(A: np.ndarray, m: np.ndarray, k: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """``(A_x, A_y)`` at the nodes ``(m, k)`` by centred differences on the grid of step h."""
    Ax = (A[m + 1, k] - A[m - 1, k]) / (2 * h)
    Ay = (A[m, k + 1] - A[m, k - 1]) / (2 * h)
    return Ax, Ay


# --------------------------------------------------------------------------- Omega
def target_coupling(ldif: np.ndarray, Kdiag: np.ndarray, Gzz: np.ndarray, triangle: str) -> np.ndarray:
    """``omega_ij = (lambda_i - lambda_j) K_ij(x,x) + Gzz_ij(x)`` on one strict triangle.

    The same formula defines the target coupling of both kernel families: on
    the strict upper triangle (``triangle="upper"``, ``i < j``) for the state
    feedback (``docs/kernels.md``, section 1), on the strict lower triangle
    (``"lower"``, ``i > j``) for the observer (``docs/observer.md``, section 3).
    The other entries are zero.

    Parameters
    ----------
    ldif : ndarray (3, 3)
        ``lambda_i - lambda_j``.
    Kdiag : ndarray (..., 3, 3)
        The kernel on the diagonal, ``K(x, x)``.
    Gzz : ndarray (..., 3, 3)
        ``Gzz(x)`` at the same points.
    triangle : {"upper", "lower"}
    """
    W = ldif * Kdiag + Gzz
    if triangle == "upper":
        return np.triu(W, 1)
    if triangle == "lower":
        return np.tril(W, -1)
    raise ValueError(f"triangle = {triangle!r} must be 'upper' or 'lower'")


# --------------------------------------------------------------------------- cache
def kernel_cache_key(params: PlateParameters, n: int, solver: str, **inputs) -> str:
    """Cache key of one mode's kernels: hashes all plate parameters, ``n``, the solver version and ``inputs``.

    The payload is ``{"params": ..., "n": n, **inputs, "solver": solver}``
    (hashed with sorted keys by :func:`fmu_controller.cache.cache_key`), so the
    keys are those the two modules computed on their own before.
    """
    return cache_key({"params": params.as_dict(), "n": n, **inputs, "solver": solver})
