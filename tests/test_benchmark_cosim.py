"""benchmarks/cosim.py prints the issue's JSON object, both routes end at the same energy, and both entry
libraries give the same outputs."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
KEYS = {"stop", "step", "observer_nx", "fmi_s", "inprocess_s", "rtf", "overhead", "final_energy_fmi",
        "final_energy_inprocess", "plant_exchange_us", "controller_exchange_us", "entry_ratio", "entry_outputs_rel",
        "plant_beyond_step_us", "controller_beyond_step_us", "plant_exchange_us_pythonfmu",
        "controller_exchange_us_pythonfmu"}


@pytest.mark.slow
def test_cosim_benchmark_prints_its_json_and_equal_energies(project_fmus, fallback_fmus):
    """The command as users run it (a child process), on the session's FMUs of both entry libraries."""
    proc = subprocess.run([sys.executable, "benchmarks/cosim.py", "--json", "--stop", "0.05", "--repeat", "1",
                           "--steps", "20", "--no-init", "--fmu-dir", str(project_fmus["ElasticPlate"].parent),
                           "--fallback-dir", str(fallback_fmus["ElasticPlate"].parent)],
                          cwd=REPO, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    assert KEYS <= set(res), KEYS - set(res)
    assert res["stop"] == 0.05 and res["step"] == 1e-3 and res["observer_nx"] == 50
    assert res["final_energy_fmi"] == res["final_energy_inprocess"] > 0.0    # the same numerics
    assert res["fmi_s"] > 0.0 and res["plant_exchange_us"] > 0.0 and res["controller_exchange_us"] > 0.0
    assert res["fmi_s_pythonfmu"] > 0.0 and res["plant_step_us"] > 0.0 and res["controller_step_us"] > 0.0
    assert res["entry_outputs_rel"] <= 1e-12   # the two entry libraries run the same slaves (docs/speed.md)
