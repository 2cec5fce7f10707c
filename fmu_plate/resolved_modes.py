"""Which of the plate's eigenmodes the grid resolves: the speed rule of the initial-state filter.

A grid resolves a mode when it carries it at the plate's speed. The rule compares each
eigenmode's discrete group velocity with the continuum Timoshenko dispersion relation of the
same spanwise index (``docs/plate_initial_state.md`` section 9):

- each mode belongs to the family (w, alpha, beta) that carries most of its kinetic norm
  (``PlateModel.mode_families``);
- between free (natural) edges the m-th mode of a family in the order of its x-wavenumber
  label has m half-waves, so it stands for ``kx = m pi`` (its rank, :func:`family_ranks`);
- its discrete group velocity is ``d omega / d kx`` along the ranks of its family, the
  continuum's is that of the branch its family dominates at the same ``kx``
  (:func:`timoshenko_branches`, with the block's own y symbols, so that only the x
  discretization is judged);
- a family is resolved up to, not including, the first rank ``m >= FIRST_RANK`` whose speed
  error exceeds ``tolerance`` times the family's wave speed; every higher rank is not.

On the default grid (quartic elements, ``nx = 8``) the first rank off by more than 1 % is 11 in
every family of blocks 0..3 (``kx = 0.34 pi N``); the last two acoustic modes of each family,
which hold most of the closed loop's floor, are 21 to 39 % fast. ``tolerance = inf`` accepts
every speed, so only the wavenumber cutoff remains: the filter of before this rule.
"""
from __future__ import annotations

import math

import numpy as np

from fmu_common.parameters import PlateParameters, check_positive_or_inf

__all__ = ["SPEED_TOLERANCE", "FIRST_RANK", "check_speed_tolerance", "wave_speeds", "timoshenko_branches",
           "continuum_group_velocity", "family_ranks", "speed_errors", "first_unresolved_ranks", "speed_resolved"]

#: Default tolerance on a kept mode's group velocity, as a fraction of its family's wave speed.
#: Measured through both FMUs (``docs/plate_initial_state.md`` sections 9.1 and 9.3; filtered paper
#: state, delta = 1, l = 20, 10 s at 1 ms): it lowers the closed loop's E(10)/E(0) from 3.15e-6 to
#: 7.21e-7 with the piecewise-linear station loads, and from 2.64e-6 to 5.15e-7 with the
#: trigonometric ones (the default); of the tolerances 0.003 to 0.2 tried, 0.01 gives the lowest.
SPEED_TOLERANCE = 0.01
#: Lowest rank that the rule judges. Rank 0's difference is one-sided against a continuum slope
#: of 0 at kx = 0, and rank 1's central difference includes it; neither is a dispersion error
#: (both grids, nx = 8 and 16, agree on these frequencies to 6e-7, section 2).
FIRST_RANK = 2


def check_speed_tolerance(value: float) -> float:
    """``value`` as a float if > 0 (``inf`` accepts every speed); else ParameterError."""
    return check_positive_or_inf("ic_filter_speed_tolerance", value, "times the wave speed",
                                 "keeps every speed")


def wave_speeds(params: PlateParameters) -> np.ndarray:
    """The families' wave speeds ``1/sqrt(eps), 1/sqrt(mu1), 1/sqrt(mu2)`` (w, alpha, beta)."""
    return np.array([math.sqrt(params.kGh / params.a), 1.0 / math.sqrt(params.mu1), 1.0 / math.sqrt(params.mu2)])


def timoshenko_branches(kx: np.ndarray, params: PlateParameters, ky2: float, ky: float
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies of the continuum's three branches and their kinetic shares per field.

    Plane waves ``(W, A, B) exp(i kx x)`` in the undamped equations of ``docs/model.md``
    section 1 (theta = xi = 0) with w, alpha ~ sin(k y) and beta ~ cos(k y): ``omega^2`` are
    the eigenvalues of the Hermitian stiffness of the energy density ``b|i kx W - A|^2 +
    b|k W - B|^2 + kx^2 |A|^2 + k^2 |B|^2 + |k A + i kx B|^2`` (``b = a/eps``) against the mass
    ``diag(a, mu1, mu2)``. ``ky2`` stands for ``k^2`` and ``ky`` for ``k``; the plate's Q1
    y grid gives a block ``kappa/mu`` and ``sigma/mu`` instead (``docs/model.md`` section 6),
    which then judges the x discretization alone.

    Returns
    -------
    omega : ndarray (..., 3)
        Ascending frequencies [rad/s].
    share : ndarray (..., 3, 3)
        ``share[..., f, j]``: field f's part of branch j's mass-normalized eigenvector.
    """
    kx = np.asarray(kx, dtype=float)
    b = params.kGh
    z = np.zeros_like(kx)
    rows = [(b, (1j * kx, z - 1.0, z)), (b, (z + ky, z, z - 1.0)), (1.0, (z, 1j * kx, z)),
            (1.0, (z, z, z + ky)), (1.0, (z, z + ky, 1j * kx))]
    K = np.zeros(kx.shape + (3, 3), complex)
    for c, r in rows:
        r = np.stack(r, axis=-1)
        K += c * r.conj()[..., :, None] * r[..., None, :]
    K += np.diag([b, 1.0, 1.0]) * (ky2 - ky * ky)  # the y grid's k^2 against (its k)^2
    s = 1.0 / np.sqrt([params.a, params.mu1, params.mu2])
    w2, U = np.linalg.eigh(s[:, None] * K * s[None, :])
    return np.sqrt(np.maximum(w2, 0.0)), np.abs(U) ** 2


def continuum_group_velocity(kx: np.ndarray, family: np.ndarray, params: PlateParameters, ky2: float,
                             ky: float) -> tuple[np.ndarray, np.ndarray]:
    """``(omega, d omega/d kx)`` of the continuum branch that ``family`` dominates at ``kx``.

    The branch is the one whose eigenvector has the largest share in that field. Central
    difference with step ``1e-4 (kx + 1)``: the branches are smooth, so its error is about
    1e-8 relative.
    """
    kx = np.asarray(kx, dtype=float)
    fam = np.asarray(family)

    def branch(k: np.ndarray) -> np.ndarray:
        om, share = timoshenko_branches(k, params, ky2, ky)
        j = np.argmax(np.take_along_axis(share, fam[..., None, None], axis=-2)[..., 0, :], axis=-1)
        return np.take_along_axis(om, j[..., None], axis=-1)[..., 0]

    dk = 1e-4 * (np.abs(kx) + 1.0)
    return branch(kx), (branch(kx + dk) - branch(kx - dk)) / (2.0 * dk)


def family_ranks(label: np.ndarray, family: np.ndarray) -> np.ndarray:
    """Rank of each mode within its family, in the order of the x-wavenumber ``label``."""
    rank = np.zeros(label.size, int)
    for f in np.unique(family):
        idx = np.flatnonzero(family == f)
        rank[idx[np.argsort(label[idx], kind="stable")]] = np.arange(idx.size)
    return rank


def speed_errors(omega: np.ndarray, label: np.ndarray, family: np.ndarray, params: PlateParameters,
                 ky2: float, ky: float) -> tuple[np.ndarray, np.ndarray]:
    """Per mode of one block: its rank and ``|vg - vg_continuum|`` over its family's wave speed.

    ``omega`` [rad/s], ``label`` (the x-wavenumber label) and ``family`` are the block's
    modes. The discrete group velocity is ``numpy.gradient`` of omega along the ranks of the
    family (``kx = rank pi``).
    """
    rank = family_ranks(label, family)
    vg = np.zeros(omega.size)
    for f in np.unique(family):
        idx = np.flatnonzero(family == f)
        idx = idx[np.argsort(rank[idx])]
        if idx.size >= 2:
            vg[idx] = np.gradient(omega[idx], math.pi * rank[idx])
    _, vg_c = continuum_group_velocity(math.pi * rank, family, params, ky2, ky)
    return rank, np.abs(vg - vg_c) / wave_speeds(params)[family]


def first_unresolved_ranks(omega: np.ndarray, label: np.ndarray, family: np.ndarray, params: PlateParameters,
                           ky2: float, ky: float, tolerance: float = SPEED_TOLERANCE) -> np.ndarray:
    """Per family (w, alpha, beta), the first rank ``>= FIRST_RANK`` whose speed error
    (:func:`speed_errors`) exceeds ``tolerance``; a family with none, or absent, gets a rank
    above every mode's.

    ``omega``, ``label`` and ``family`` are the modes of one block of the conservative plate
    (theta = xi = damping = 0): the continuum they are judged against has no flow.
    """
    tolerance = check_speed_tolerance(tolerance)
    rank, err = speed_errors(omega, label, family, params, ky2, ky)
    first = np.full(3, omega.size + 1)
    for f in np.unique(family):
        bad = rank[(family == f) & (rank >= FIRST_RANK) & (err > tolerance)]
        if bad.size:
            first[f] = bad.min()
    return first


def speed_resolved(label: np.ndarray, family: np.ndarray, first_unresolved: np.ndarray) -> np.ndarray:
    """Mask of the modes of one block below their family's first unresolved rank.

    ``first_unresolved`` comes from :func:`first_unresolved_ranks` on the conservative plate of
    the same grid. The ranks of the block's own modes (:func:`family_ranks`) are used, so with
    flow or damping, whose eigenvalues the no-flow continuum does not describe, the rule keeps
    the same ranks as without: the x grid, not the flow, decides what it resolves
    (``docs/plate_initial_state.md`` section 9.1).
    """
    return family_ranks(label, family) < np.asarray(first_unresolved)[family]
