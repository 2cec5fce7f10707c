"""benchmarks/step_parts.py runs and reports every part of a step (docs/speed.md sections 7 and 8)."""
from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _benchmark():
    """The benchmark module, imported from its path (benchmarks/ is not a package, and putting it
    on sys.path would shadow the cosim package with benchmarks/cosim.py)."""
    spec = importlib.util.spec_from_file_location("step_parts", REPO / "benchmarks" / "step_parts.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_step_parts_times_each_part_of_this_tree():
    bench = _benchmark()
    parts = bench.step_parts(REPO, steps=20, observer_nx=16)
    assert set(parts) == set(bench.PARTS)
    assert all(math.isfinite(v) and v > 0 for v in parts.values())
