"""The plate's edge traces over the modes a state carries: the loads' reach and the state's support.

Each x-block's edge traces are a real product ``W_b z_b`` with ``W_b`` of shape
``(12, 2 m)`` over the block's modal state (:meth:`fmu_plate.plate2d.PlateModel._build_edge_maps`).
Most of those columns multiply exact zeros (``docs/speed.md`` section 7):

* the loads reach only some blocks: with the trigonometric loads the station values span
  the transform indices ``0 .. Ns - 1`` and nothing beyond (``docs/model.md`` section 6);
  the computed load rows of the other blocks are rounding, about 1e-14 of the largest,
  and :func:`driven_blocks` leaves those blocks out of the loads. Within a reached block the load band
  (:mod:`fmu_plate.load_band`) leaves the modes above it unforced;
* a mode the loads do not reach keeps its initial value times the step factor, so a
  mode that starts at zero (the filtered initial state removes most of them) stays
  exactly zero.

So the traces need only the columns of the modes that are non-zero or reachable, the
state's *support*. :func:`plan_traces` groups the blocks into the reached ones and the
others, gathers each group's columns once per support (:class:`TracePlan`), and a step's
traces are then one product per group. A support never changes under a step (the step
factors are non-zero, and the loads add only reachable modes), which is what lets
:class:`fmu_plate.plate2d.PlateModel` keep the plan of the state it returned.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["REACH_RTOL", "TracePlan", "block_index", "driven_blocks", "plan_traces"]

#: Load rows below this fraction of the largest are rounding of a zero projection (the
#: trigonometric loads' rows beyond the stations' span are 1e-14 of the largest,
#: ``docs/speed.md`` section 7); the piecewise-linear loads' smallest rows are 1e-4.
REACH_RTOL = 1e-12

#: A group whose support covers at least this fraction of its columns keeps them all:
#: the gather would cost more than the columns it saves.
_DENSE_FRACTION = 0.8


def driven_blocks(T_load: np.ndarray) -> np.ndarray:
    """Mask of the blocks that the loads reach, from the load transforms ``(3, blocks, Ns)``."""
    row = np.abs(T_load).max(axis=(0, 2))
    return row > REACH_RTOL * row.max()


def block_index(rows: np.ndarray) -> slice | np.ndarray:
    """``rows`` (sorted block indices) as a slice when contiguous, so that reading is a view."""
    if rows.size and rows[-1] - rows[0] + 1 == rows.size:
        return slice(int(rows[0]), int(rows[-1]) + 1)
    return rows


@dataclass(frozen=True)
class _Group:
    rows: slice | np.ndarray          # block indices of the group
    W: np.ndarray                     # (g, 12, c): the group's trace rows on its columns
    cols: np.ndarray | None           # (g, c) flat indices into z.view(float), or None: all columns


@dataclass(frozen=True)
class TracePlan:
    """The edge traces of every state with one support (:func:`plan_traces`)."""

    groups: tuple[_Group, ...]
    n_blocks: int

    def apply(self, zr: np.ndarray) -> np.ndarray:
        """Traces ``(blocks, 12)`` of the real view ``zr`` ``(blocks, 2 m)`` of a state with this support."""
        out = np.empty((self.n_blocks, 12))
        flat = zr.reshape(-1)
        for g in self.groups:
            x = zr[g.rows] if g.cols is None else np.take(flat, g.cols)
            out[g.rows] = np.matmul(g.W, x[..., None])[..., 0]
        return out


def plan_traces(W: np.ndarray, reach: np.ndarray, z: np.ndarray) -> TracePlan:
    """The plan of the edge traces for the support of ``z``.

    Parameters
    ----------
    W : ndarray, (blocks, 12, 2 m)
        Trace rows on the real view of the modal state.
    reach : ndarray of bool, (blocks, m)
        The modes the loads can change.
    z : ndarray of complex, (blocks, m)
        A modal state; its support is ``reach | (z != 0)``.
    """
    nb, m = reach.shape
    support = reach | (z != 0)
    reached = reach.any(axis=1)
    groups = []
    for rows in (np.flatnonzero(reached), np.flatnonzero(~reached)):
        if rows.size == 0:
            continue
        sup = support[rows]
        width = int(sup.sum(axis=1).max())
        index = block_index(rows)
        if width >= _DENSE_FRACTION * m:
            groups.append(_Group(index, np.ascontiguousarray(W[rows]), None))
            continue
        width = max(width, 1)
        Wg = np.zeros((rows.size, 12, 2 * width))
        cols = np.zeros((rows.size, 2 * width), dtype=np.intp)
        for i, b in enumerate(rows):
            modes = np.flatnonzero(sup[i])
            real_cols = np.stack([2 * modes, 2 * modes + 1], axis=1).reshape(-1)
            Wg[i, :, :real_cols.size] = W[b][:, real_cols]
            # padding columns read the block's first entry against zero rows
            cols[i] = b * 2 * m
            cols[i, :real_cols.size] = b * 2 * m + real_cols
        groups.append(_Group(index, Wg, cols))
    return TracePlan(tuple(groups), nb)
