"""Recorded trajectories of a co-simulation (:class:`CosimResult`) and indexed variable names.

FMI 2.0 has no arrays, so a family of values is a set of scalar variables named
``base[i]`` or ``base[i,j]`` (``U1[1]`` .. ``U1[37]``). :func:`collapse_names` writes
such a family as one name (``U1[1..37]``), for messages (:mod:`cosim.master`) and for
the README's interface tables (:mod:`cosim.describe`); :meth:`CosimResult.group`
stacks one back into an array.
"""
from __future__ import annotations

import csv
import difflib
import json
import math
import re
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

__all__ = ["CosimResult", "collapse_names", "index_label", "split_indexed"]

_INDEXED = re.compile(r"^(?P<base>.+)\[(?P<idx>\d+(?:,\d+)*)\]$")


def split_indexed(name: str) -> tuple[str, tuple[int, ...]] | None:
    """``("U1", (3,))`` for ``"U1[3]"``, ``("f", (2, 5))`` for ``"f[2,5]"``; None for a plain name."""
    m = _INDEXED.match(name)
    if m is None:
        return None
    return m.group("base"), tuple(int(i) for i in m.group("idx").split(","))


def index_label(indices: Sequence[tuple[int, ...]]) -> str:
    """``1..37`` per dimension when the indices fill a box, else an explicit list."""
    ndim = len(indices[0])
    ranges = []
    for d in range(ndim):
        values = sorted({ix[d] for ix in indices})
        ranges.append((values[0], values[-1], len(values)))
    box = 1
    for lo, hi, n in ranges:
        box *= n
    if all(hi - lo + 1 == n for lo, hi, n in ranges) and box == len(set(indices)):
        return ",".join(f"{lo}..{hi}" if hi > lo else f"{lo}" for lo, hi, _ in ranges)
    return "{" + "; ".join(",".join(map(str, ix)) for ix in indices) + "}"


def collapse_names(names: Iterable[str]) -> list[str]:
    """Collapse indexed names into families, keeping first-appearance order.

    Parameters
    ----------
    names : iterable of str
        Variable names such as ``"U1[3]"`` or ``"energy"``.

    Returns
    -------
    list of str
        For example ``["U1[1..37]", "energy"]``.
    """
    groups: OrderedDict[tuple[str, int] | str, list[tuple[int, ...]]] = OrderedDict()
    for name in names:
        parts = split_indexed(name)
        if parts is None:
            groups[name] = []
        else:
            groups.setdefault((parts[0], len(parts[1])), []).append(parts[1])
    out = []
    for key, indices in groups.items():
        if isinstance(key, str):
            out.append(key)
        elif len(indices) == 1:
            out.append(f"{key[0]}[{','.join(map(str, indices[0]))}]")
        else:
            out.append(f"{key[0]}[{index_label(indices)}]")
    return out




@dataclass
class CosimResult:
    """Recorded trajectories.

    Attributes
    ----------
    time : numpy.ndarray
        Shape ``(nt,)``, the communication points recorded.
    names : list of str
        Column names; a name present in both FMUs is qualified (``"plant.x"``).
    values : numpy.ndarray
        Shape ``(nt, len(names))``.
    info : dict
        Run description (FMUs, step, ordering, start values, timings); JSON-able.
    """

    time: np.ndarray
    names: list[str]
    values: np.ndarray
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.time = np.asarray(self.time, dtype=float)
        self.names = [str(n) for n in self.names]
        self.values = np.asarray(self.values, dtype=float).reshape(len(self.time), len(self.names))
        self._index = {n: i for i, n in enumerate(self.names)}

    def __contains__(self, name: str) -> bool:
        return name in self._index

    def __getitem__(self, name: str) -> np.ndarray:
        """The column ``name``, shape ``(nt,)``."""
        try:
            return self.values[:, self._index[name]]
        except KeyError:
            close = difflib.get_close_matches(name, self.names, n=3)
            raise KeyError(f"{name!r} was not recorded"
                           + (f"; close: {', '.join(close)}" if close else "")) from None

    def as_dict(self) -> dict[str, np.ndarray]:
        """Name to column, plus ``"time"``."""
        out = {"time": self.time}
        out.update({n: self.values[:, i] for i, n in enumerate(self.names)})
        return out

    def group(self, base: str) -> np.ndarray:
        """Stack an indexed family ``base[1]..base[n]`` (or ``base[i,j]``) into an array.

        Parameters
        ----------
        base : str
            Family name, e.g. ``"U1"`` or ``"w_field"``.

        Returns
        -------
        numpy.ndarray
            Shape ``(nt, n)`` for 1-D indices, ``(nt, ni, nj)`` for 2-D ones;
            element ``[..., i-1, j-1]`` is ``base[i,j]``.
        """
        members: dict[tuple[int, ...], int] = {}
        for col, name in enumerate(self.names):
            m = _INDEXED.match(name)
            if m and m.group("base") == base:
                members[tuple(int(i) for i in m.group("idx").split(","))] = col
        if not members:
            raise KeyError(f"no recorded variable {base}[...]; recorded: "
                           + ", ".join(collapse_names(self.names)))
        ndims = {len(ix) for ix in members}
        if len(ndims) != 1:
            raise ValueError(f"{base}[...] mixes index ranks {sorted(ndims)}")
        shape = tuple(max(ix[d] for ix in members) for d in range(ndims.pop()))
        missing = [ix for ix in np.ndindex(*shape) if tuple(i + 1 for i in ix) not in members]
        if missing:
            first = ",".join(str(i + 1) for i in missing[0])
            raise ValueError(f"{base}[...] is incomplete: {len(missing)} of {math.prod(shape)} "
                             f"elements not recorded, e.g. {base}[{first}]")
        cols = np.empty(shape, dtype=int)
        for ix, col in members.items():
            cols[tuple(i - 1 for i in ix)] = col
        return self.values[:, cols]

    def save(self, path: str | Path) -> Path:
        """Write to ``.npz`` (everything) or ``.csv`` (``time`` and columns, no info).

        Parameters
        ----------
        path : str or pathlib.Path
            Destination; the suffix selects the format.

        Returns
        -------
        pathlib.Path
        """
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.suffix == ".npz":
            np.savez(path, time=self.time, values=self.values, names=np.array(self.names, dtype=str),
                     info=np.array(json.dumps(self.info)))
        elif path.suffix == ".csv":
            with open(path, "w", newline="") as fh:
                csv.writer(fh).writerow(["time", *self.names])
                np.savetxt(fh, np.column_stack([self.time, self.values]), delimiter=",", fmt="%.17g")
        else:
            raise ValueError(f"cannot save to {path}: use a .npz or .csv suffix")
        return path

    @classmethod
    def load(cls, path: str | Path) -> "CosimResult":
        """Read a file written by :meth:`save`."""
        path = Path(path)
        if path.suffix == ".npz":
            with np.load(path, allow_pickle=False) as data:
                return cls(time=data["time"], names=list(data["names"]), values=data["values"],
                           info=json.loads(str(data["info"][()])))
        if path.suffix == ".csv":
            with open(path, newline="") as fh:
                header = next(csv.reader(fh))
                if not header or header[0] != "time":
                    raise ValueError(f"{path}: first column must be 'time'")
                table = np.loadtxt(fh, delimiter=",", ndmin=2)
            if table.size == 0:
                table = np.empty((0, len(header)))
            return cls(time=table[:, 0], names=header[1:], values=table[:, 1:])
        raise ValueError(f"cannot load {path}: use a .npz or .csv suffix")
