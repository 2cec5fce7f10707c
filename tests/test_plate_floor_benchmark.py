"""benchmarks/plate_floor.py: its cheapest piece against docs/plate_initial_state.md section 9.1."""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def plate_floor():
    """The benchmark module, imported from its path (benchmarks/ is not a package)."""
    spec = importlib.util.spec_from_file_location("plate_floor", REPO / "benchmarks" / "plate_floor.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod          # its dataclasses resolve their annotations through sys.modules
    try:
        spec.loader.exec_module(mod)
        yield mod
    finally:
        sys.modules.pop(spec.name, None)


def test_sections_and_command_line(plate_floor):
    assert set(plate_floor.SECTIONS) == {"tables", "loop", "where", "loads_experiment", "convergence",
                                         "conserve", "cost"}
    spec = plate_floor.LoopSpec.parse("tol:1:10:ic_filter_speed_tolerance=0.01,trigonometric_loads=false,nx=16")
    assert (spec.label, spec.delta, spec.stop) == ("tol", 1.0, 10.0)
    assert spec.plate == {"ic_filter_speed_tolerance": 0.01, "trigonometric_loads": False, "nx": 16}
    assert plate_floor.LoopSpec.parse("d5:5:10:-").plate == {}


def test_the_1_percent_rule_cuts_rank_6_of_16_at_nx_4(plate_floor):
    """Section 9.1: at nx = 4 the 1 % rule removes rank 6 of 0..16 in every family of blocks 0..3."""
    t = plate_floor.speed_error_table(4, detail_block=1)
    for block in (1, 2, 3):
        assert t["first_off"][block] == {"w": [6, 16], "alpha": [6, 16], "beta": [6, 16]}
    assert t["first_off"][0]["beta"] == [6, 16]
    # rank 0 of alpha is off by most of its wave speed by construction (section 9.1: up to 0.98)
    assert 0.5 < dict(t["detail"]["alpha"])[0] < 1.0


def test_per_rank_speed_errors_of_the_default_grid(plate_floor):
    """Section 9.1's table (nx = 8, block 1) to the digits it shows: rank 11 is the first above 1 %."""
    doc = {"w": {2: 2.8e-3, 11: 1.20e-2, 16: 0.145, 22: 0.298},
           "alpha": {6: 3.1e-4, 11: 1.25e-2, 20: 0.355},
           "beta": {4: 3.3e-5, 11: 1.19e-2, 22: 0.298}}
    t = plate_floor.speed_error_table(8, detail_block=1)
    for fam, ranks in doc.items():
        err = dict(t["detail"][fam])
        for rank, value in ranks.items():
            assert err[rank] == pytest.approx(value, rel=0.05), (fam, rank)
        assert max(err[r] for r in range(2, 11)) < 0.01 < err[11]
    assert t["first_off"][1] == {"w": [11, 32], "alpha": [11, 32], "beta": [11, 32]}
