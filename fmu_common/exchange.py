"""The slaves' exchange buffer: Real values the entry library reads and writes directly.

A slave that has an :class:`Exchange` returns ``(exchange.values, exchange.flags)`` from
``_fmi_exchange()``. The shim's FMI implementation (``shim/fmi2_python.c``) takes both
buffers once, at instantiation, and then serves ``fmi2SetReal`` and ``fmi2GetReal`` of
value references whose flags allow it by copying between the host's arrays and
``values`` (indexed by value reference), without calling Python; every other call goes
to the slave's ``set_real``/``get_real`` as with pythonfmu's library
(``docs/speed.md``, section 4). So the slave's Python path and the buffer must agree:

- ``FAST_SET`` on a value reference means that ``set_real`` of it only stores the value
  in ``values[vr]``, accepts any value (NaN and Inf included; a slave refuses them when
  it uses them, as the plant's and the controller's steps do) and is allowed in every
  phase (inputs, ``fmu_common.fmi_guard``);
- ``FAST_GET`` means that ``values[vr]`` is the variable's current value, so that
  ``get_real`` of it would return exactly that.

The slave changes the flags whenever that stops or starts being true (the controller
before its first step, whose loads follow the latest inputs). The arrays are never
replaced nor resized (the entry library holds their buffers); the slave writes into
them in place.
"""
from __future__ import annotations

import numpy as np

__all__ = ["FAST_GET", "FAST_SET", "Exchange"]

#: ``set_real`` of the value reference is a plain store into ``values``.
FAST_SET = 1
#: ``values`` holds the value reference's current value.
FAST_GET = 2


class Exchange:
    """The exchange buffer of one slave instance.

    Parameters
    ----------
    n : int
        Number of value references (all types: the buffer is indexed by value reference;
        entries of other types or never flagged are unused).
    """

    __slots__ = ("values", "flags")

    def __init__(self, n: int) -> None:
        if n < 0:
            raise ValueError(f"an exchange buffer of {n} value references")
        self.values = np.zeros(n, dtype=np.float64)
        self.flags = np.zeros(n, dtype=np.uint8)

    def mark(self, index: slice | np.ndarray, flags: int) -> None:
        """Set the flags of the value references ``index`` to ``flags`` (0 clears them)."""
        if flags & ~(FAST_SET | FAST_GET):
            raise ValueError(f"unknown exchange flags {flags}")
        self.flags[index] = flags
