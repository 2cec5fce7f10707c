"""What every 1-D x basis of the plate provides (``docs/model.md`` sections 6 and 8).

:class:`fmu_plate.plate2d.XElement` (C0 Lagrange elements, the default) and
:class:`fmu_plate.x_splines.XSplines` (maximally smooth B-splines) derive from :class:`XBasis`:
the plate builds its block matrices from ``M``, ``K``, ``H`` and reads the edge values from the
first and last unknown, whichever the basis; each basis says how field values at its ``nodes``
map to its unknowns (``coefficients``, ``values``) and which x-wavenumber it resolves.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["XBasis"]


@dataclass(frozen=True)
class XBasis:
    """The matrices of a 1-D basis on [0, 1] with natural conditions at both ends.

    Attributes
    ----------
    order, n_el : int
        Polynomial order (degree) and number of elements (knot spans).
    nodes : ndarray, (N,)
        Ascending, ``nodes[0] = 0`` (free edge), ``nodes[-1] = 1``: where field values live.
    M, K, H : ndarray, (N, N)
        ``M_ij = int phi_i phi_j``, ``K_ij = int phi_i' phi_j'``,
        ``H_ij = int phi_i phi_j'`` (test value, trial derivative).
    """

    order: int
    n_el: int
    nodes: np.ndarray
    M: np.ndarray
    K: np.ndarray
    H: np.ndarray
