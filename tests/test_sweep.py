"""Tests of the dask sweep engine (plate_studies.sweep).

The fast test runs three short cases (0.5 s, a coarse plate and a one-mode
controller so that it stays well under a minute) on a local cluster of two worker
processes, and checks every metrics row against a direct in-process run of the
same case: the master for the plain cases, the perturbed stepping loop for the
case with noise and saturation. The rest needs no FMU.
"""
from __future__ import annotations

import math
import os

import numpy as np
import pytest

from cosim.master import run_cosimulation
from plate_studies.sweep import (Case, CaseOptions, FmuBundle, _modal_amplitudes, case_metrics, read_csv,
                         run_case, run_perturbed, run_sweep, write_csv)

#: A coarse plate and a one-mode controller: cheap to set up and to step.
PLANT = {"nx": 4, "ny_per_station": 1, "ic_filter": False}  # the raw paper state (amplitudes checked below)
CTRL = {"N": 1, "observer_nx": 20, "kernel_dx": 0.02}
OPTS = dict(fit_start=0.1, record_interval=0.01)


@pytest.fixture(scope="module")
def fmus(project_fmus) -> dict:
    return dict(project_fmus)       # built once per session (conftest)


def _cases() -> list[Case]:
    return [
        Case("plain", plant=PLANT, controller={**CTRL, "delta1": 2.0, "delta2": 2.0, "delta3": 2.0}, stop=0.5,
             options=CaseOptions(**OPTS, modes=2)),
        Case("open", plant={**PLANT, "damping": 0.01}, controller={**CTRL, "control_enabled": False}, stop=0.5,
             step=2e-3, options=CaseOptions(**OPTS)),
        Case("noisy", plant=PLANT, controller=CTRL, stop=0.5,
             options=CaseOptions(**OPTS, noise=0.05, noise_seed=3, saturation=(1e-3, 0.02, 0.01))),
    ]


def _direct(case: Case, fmus: dict) -> dict:
    """The case's metrics from a direct in-process run (not through run_case)."""
    if case.options.perturbed:
        res = run_perturbed(case, fmus["ElasticPlate"], fmus["PlateController"])
    else:
        res = run_cosimulation(fmus["ElasticPlate"], fmus["PlateController"], stop=case.stop, step=case.step,
                               plant_start_values=case.plant_values, controller_start_values=case.controller_values,
                               record=case.record(37), record_every=case.record_every, progress=False)
    return case_metrics(case, res)


@pytest.mark.slow
def test_two_workers_reproduce_direct_runs(fmus):
    cases = _cases()
    rows = run_sweep(cases, fmus, n_workers=2, progress=False)
    assert [r["name"] for r in rows] == [c.name for c in cases]
    # the cases ran in the cluster's worker processes, not in this one
    assert all(not r["worker"].endswith(f":{os.getpid()}") for r in rows)
    for case, row in zip(cases, rows):
        assert row["status"] == "ok", row
        assert row["error"] == ""
        assert row["wall_s"] > 0 and row["t_end"] == pytest.approx(case.stop)
        direct = _direct(case, fmus)
        for key, value in direct.items():
            if isinstance(value, float) and math.isfinite(value):
                # same computation; workers run single-threaded BLAS, so allow rounding only
                assert row[key] == pytest.approx(value, rel=1e-9, abs=1e-15), (case.name, key)
            else:
                assert row[key] == value or (value != value and row[key] != row[key]), (case.name, key)
    plain, open_, noisy = rows
    # the metrics see what they should: the noisy run's loads are clipped to the limits
    assert noisy["peak_U1"] <= 1e-3 * (1 + 1e-12) and noisy["peak_U2"] <= 0.02 * (1 + 1e-12)
    assert open_["peak_U1"] == 0.0 and open_["peak_U3"] == 0.0     # control disabled
    assert plain["peak_U2"] > 0.0 and "mode2_rate" in plain and "mode3_rate" not in plain
    # the paper's initial state: x-amplitudes (0.01, 0.02, 0.01) at the free edge, sqrt(6e-4) for n >= 1
    assert plain["mode1_amp0"] == pytest.approx(math.sqrt(6e-4), rel=1e-6)
    assert plain["mode0_amp0"] == pytest.approx(0.01, rel=1e-6)


@pytest.mark.slow
def test_a_failing_case_becomes_a_row(fmus):
    bad = Case("bad", controller={"no_such_parameter": 1.0}, stop=0.01)
    row = run_case(bad, fmus)
    assert row["status"] == "error" and "no_such_parameter" in row["error"]
    invalid = Case("invalid", controller={"delta1": -1.0}, stop=0.01)
    row = run_case(invalid, FmuBundle.from_paths(fmus))
    assert row["status"] == "error" and "delta1" in row["error"], row


@pytest.mark.slow
def test_a_refused_step_becomes_a_row_with_its_time(fmus):
    # every mode driven (load_bandwidth = 1e9), Jacobi, plate nx = 16: the plate refuses a step near
    # t = 0.8 s (docs/collocated.md section 9.2), which the sweep turns into a row, not a crash
    case = Case("refused", plant={"nx": 16, "load_bandwidth": 1e9}, stop=1.0,
                options=CaseOptions(ordering="jacobi"))
    row = run_case(case, fmus)
    assert row["status"] == "diverged" and 0.5 < row["refused_at"] < 1.0 and "blew up" in row["error"], row


@pytest.mark.slow
def test_unperturbed_loop_matches_the_master(fmus):
    """run_perturbed with clip limits never reached is the master's Gauss-Seidel loop."""
    base = Case("m", plant=PLANT, controller=CTRL, stop=0.3, options=CaseOptions(**OPTS, modes=1))
    loose = Case("p", plant=PLANT, controller=CTRL, stop=0.3,
                 options=CaseOptions(**OPTS, modes=1, saturation=(1e9, 1e9, 1e9)))
    a, b = run_case(base, fmus), run_case(loose, fmus)
    for key in ("energy_ratio", "decay_rate", "peak_U1", "peak_U2", "peak_U3", "mode1_rate", "mode0_ratio"):
        assert b[key] == pytest.approx(a[key], rel=1e-12, abs=1e-18), key


def test_bundle_materializes_missing_files(fmus, tmp_path):
    b = FmuBundle.from_paths(fmus)
    # a worker that does not have the files (another host) writes the shipped bytes once
    moved = FmuBundle(tuple((n, str(tmp_path / "elsewhere" / f"{n}.fmu"), sha, data) for n, _, sha, data in b.files))
    paths = moved.paths()
    for name, path, sha, data in b.files:
        assert open(paths[name], "rb").read() == data
    assert moved.paths() == paths


# ------------------------------------------------------------------- no FMU needed
def test_case_validation_names_the_problem():
    with pytest.raises(ValueError, match="whole number of steps"):
        Case("x", stop=1.0, step=0.3)
    with pytest.raises(ValueError, match="saturation"):
        CaseOptions(saturation=(1.0, -1.0, 1.0))
    with pytest.raises(ValueError, match="Gauss-Seidel"):
        CaseOptions(noise=0.1, ordering="jacobi")
    with pytest.raises(ValueError, match="given twice"):
        Case("x", plant=[("eps", 3.0), ("eps", 2.0)])
    c = Case("x", plant={"eps": 4.0}, stop=20.0, step=0.002)
    assert c.fit_window() == (7.0, 20.0) and c.record_every == 25
    assert hash(c) == hash(Case("x", plant={"eps": 4.0}, stop=20.0, step=0.002))


def test_modal_amplitudes_are_exact_for_sampled_modes():
    L, ns = 9.0, 37
    y = np.linspace(0.0, L, ns)
    t = np.linspace(0.0, 1.0, 4)
    w = np.outer(np.exp(-t), 0.3 * np.sin(2 * np.pi * y / L)) + np.outer(np.ones(4), 0.1 * np.sin(5 * np.pi * y / L))
    alpha = np.outer(np.ones(4), 0.2 * np.sin(2 * np.pi * y / L))
    beta = np.outer(np.ones(4), 0.05 + 0.4 * np.cos(3 * np.pi * y / L))
    amp = _modal_amplitudes({"w": w, "alpha": alpha, "beta": beta}, L, 5)
    np.testing.assert_allclose(amp[:, 0], 0.05, rtol=1e-12)
    np.testing.assert_allclose(amp[:, 2], np.hypot(0.3 * np.exp(-t), 0.2), rtol=1e-12)
    np.testing.assert_allclose(amp[:, 3], 0.4, rtol=1e-12)
    np.testing.assert_allclose(amp[:, 5], 0.1, rtol=1e-12)
    np.testing.assert_allclose(amp[:, [1, 4]], 0.0, atol=1e-14)


def test_csv_round_trip(tmp_path):
    rows = [{"name": "a", "status": "ok", "decay_rate": 1.25, "n": 3},
            {"name": "b", "status": "error", "decay_rate": float("nan"), "error": "boom, it failed"}]
    p = write_csv(rows, tmp_path / "t.csv", columns=["name", "status"])
    back = read_csv(p)
    assert list(back[0]) == ["name", "status", "decay_rate", "n", "error"]
    assert back[0]["decay_rate"] == 1.25 and back[0]["n"] == 3
    assert math.isnan(back[1]["decay_rate"]) and back[1]["error"] == "boom, it failed"
