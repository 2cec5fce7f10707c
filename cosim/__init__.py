"""Running the plate FMUs: the co-simulation master and tools around it.

- :mod:`cosim.master`: :func:`~cosim.master.run_cosimulation`, the fixed-step master on
  fmpy's ``FMU2Slave`` (also ``python -m cosim.master``);
- :mod:`cosim.describe`: Markdown tables of an FMU's variables (``python -m cosim.describe``).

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
