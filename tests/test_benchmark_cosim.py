"""benchmarks/cosim.py prints the issue's JSON object, and both routes end at the same energy."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
KEYS = {"stop", "step", "observer_nx", "fmi_s", "inprocess_s", "rtf", "overhead", "final_energy_fmi",
        "final_energy_inprocess", "plant_exchange_us", "controller_exchange_us"}


@pytest.mark.slow
def test_cosim_benchmark_prints_its_json_and_equal_energies(project_fmus):
    """The command as users run it (a child process), on the session's FMUs."""
    proc = subprocess.run([sys.executable, "benchmarks/cosim.py", "--json", "--stop", "0.05", "--repeat", "1",
                           "--steps", "20", "--no-init", "--fmu-dir", str(project_fmus["ElasticPlate"].parent)],
                          cwd=REPO, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    assert KEYS <= set(res), KEYS - set(res)
    assert res["stop"] == 0.05 and res["step"] == 1e-3 and res["observer_nx"] == 50
    assert res["final_energy_fmi"] == res["final_energy_inprocess"] > 0.0    # the same numerics
    assert res["fmi_s"] > 0.0 and res["plant_exchange_us"] > 0.0 and res["controller_exchange_us"] > 0.0
