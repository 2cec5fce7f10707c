"""The co-simulation master for two FMI 2.0 co-simulation FMUs, and tools around it.

- :mod:`cosim.master`: :func:`~cosim.master.run_cosimulation` and
  :class:`~cosim.master.CoSimulation`, the fixed-step master on fmpy's ``FMU2Slave``
  (also ``python -m cosim.master``);
- :mod:`cosim.results`: :class:`~cosim.results.CosimResult`, the recorded trajectories,
  and the indexed-name helpers (``U1[1..37]``);
- :mod:`cosim.ssp`: the plate and its controller as an SSP 1.0 package (``python -m cosim.ssp``);
- :mod:`cosim.describe`: Markdown tables of an FMU's variables (``python -m cosim.describe``);
- :mod:`cosim.extraction`: :func:`~cosim.extraction.extracted`, an FMU unpacked for a ``with`` block.

The master knows nothing about plates; the plate's scenario, studies, sweeps and the
in-process loop are in :mod:`plate_studies`.

The master's names are importable from here too (``from cosim import run_cosimulation``);
they are loaded on first use, so importing :mod:`cosim` stays cheap.
"""
from __future__ import annotations

from typing import Any

__all__ = ["CoSimulation", "CosimError", "CosimResult", "CosimState", "run_cosimulation"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from . import master

        return getattr(master, name)
    raise AttributeError(f"module 'cosim' has no attribute {name!r}")
