"""Fast subset of the call-sequence fuzzing of ``benchmarks/fuzz.py`` (issue 12).

24 random FMI 2.0 call sequences (12 per FMU; seeds 0..11, in two child processes
of 12): no process crashes, every call returns an FMI status and none is
``fmi2Fatal`` (the FMUs have no broken invariant to report), and after each sequence
a fresh instance in the same process reproduces the reference outputs bit for bit
(SHA-256 of every Real output). ``python benchmarks/fuzz.py`` runs 1000.
"""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("fuzz_bench", REPO / "benchmarks" / "fuzz.py")
bench = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = bench
_spec.loader.exec_module(bench)


@pytest.mark.slow
def test_random_call_sequences_do_not_crash_and_leave_the_process_usable(project_fmus):
    r = bench.fuzz(project_fmus, sequences=24, batch=12, timeout=300)
    assert r["sequences"] == 24, r
    assert r["crash_count"] == 0, r["crashes"]
    assert r["no_status_calls"] == 0 and r["fatal"] == 0, r["calls_by_status"]
    assert r["reference_mismatches"] == [], r["reference_mismatches"]
    assert r["calls_by_status"].get("0", 0) > 50 and r["calls_by_status"].get("3", 0) > 50, r["calls_by_status"]


def test_sequences_are_a_function_of_the_seed():
    assert bench.random_sequence(7, 100) == bench.random_sequence(7, 100)
    assert bench.random_sequence(7, 100) != bench.random_sequence(8, 100)
