"""Compare outputs with stored or cross-process references, per variable family.

Results computed on another machine (a stored pin) or in another process differ from
this process's by rounding: another BLAS build or CPU sums in another order. Measured
on the pins (``docs/reproducibility.md``, section 2): at most 9.2e-14 absolute on any
output, at most 7.6e-12 relative to the largest value of its family. A family is every
variable of one name, ``U1[1..37]``, ``w_field[1..5,1..37]`` or ``energy``.

:func:`assert_close_by_family` holds each family to
``|got - ref| <= RTOL * max(max|ref|, SCALE_FLOOR)``: ``RTOL = 1e-9`` is about 100x
the largest relative difference measured, and the floor (bound 1e-11, 100x the largest
absolute difference measured) keeps a family that is all zeros (``alpha_x``, zero by
the free-edge condition) or nearly so from being compared with a bound of zero.
Any change of the numerics (a default, a formula) moves the outputs by far more.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from cosim.results import split_indexed

__all__ = ["RTOL", "SCALE_FLOOR", "assert_close_by_family", "by_family", "family"]

#: Bound relative to a family's largest value (docs/reproducibility.md, section 2).
RTOL = 1e-9
#: Smallest scale a family is compared at: outputs of the pins are of order 1e-2..1e-1.
SCALE_FLOOR = 1e-2


def family(name: str) -> str:
    """The family of a variable name: the name without its index, ``"U1[3]"`` -> ``"U1"``."""
    indexed = split_indexed(name)
    return name if indexed is None else indexed[0]


def by_family(names: Sequence[str], values: np.ndarray) -> dict[str, np.ndarray]:
    """The columns of ``values`` (last axis, one per name) grouped by :func:`family`.

    Parameters
    ----------
    names : sequence of str
        Variable names, one per entry of the last axis of ``values``.
    values : ndarray
        Values, shape ``(..., len(names))``.

    Returns
    -------
    dict
        Family -> array of shape ``(..., count)``, in the order of first appearance.
    """
    values = np.asarray(values)
    if values.shape[-1] != len(names):
        raise ValueError(f"{len(names)} names for {values.shape[-1]} columns")
    columns: dict[str, list[int]] = {}
    for i, name in enumerate(names):
        columns.setdefault(family(name), []).append(i)
    return {fam: values[..., idx] for fam, idx in columns.items()}


def assert_close_by_family(got: Mapping[str, np.ndarray], ref: Mapping[str, np.ndarray],
                           rtol: float = RTOL, scale_floor: float = SCALE_FLOOR) -> None:
    """Assert ``|got - ref| <= rtol * max(max|ref|, scale_floor)`` in every family.

    Parameters
    ----------
    got, ref : mapping of str to array
        The same families (keys) with arrays of equal shapes.
    rtol : float
        Bound relative to the family's largest reference value.
    scale_floor : float
        Smallest scale: a family of zeros is compared within ``rtol * scale_floor``.

    Raises
    ------
    AssertionError
        Naming the family, its bound and the largest difference.
    """
    assert list(got) == list(ref), f"families differ: {sorted(set(got) ^ set(ref))}"
    for fam, r in ref.items():
        r = np.asarray(r, dtype=float)
        bound = rtol * max(float(np.abs(r).max(initial=0.0)), scale_floor)
        np.testing.assert_allclose(np.asarray(got[fam], dtype=float), r, rtol=0, atol=bound,
                                   err_msg=f"family {fam}: bound {bound:.1e} = {rtol:g} x max(max|ref|, {scale_floor:g})")
