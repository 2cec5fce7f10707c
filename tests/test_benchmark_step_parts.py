"""benchmarks/step_parts.py runs and reports every part of a step (docs/speed.md sections 7 and 8)."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))

import step_parts  # noqa: E402


@pytest.mark.slow
def test_step_parts_times_each_part_of_this_tree():
    parts = step_parts.step_parts(REPO, steps=20, observer_nx=16)
    assert set(parts) == set(step_parts.PARTS)
    assert all(math.isfinite(v) and v > 0 for v in parts.values())
