"""Tests of the parameter studies (plate_studies.studies).

The fast tests check the studies' case lists against what they publish
(``docs/main_job.md``, README "Parameter studies"): every run names its initial state,
design, gains and observer grid explicitly, so a row means the same whatever the FMUs'
defaults; the quick set is a subset of the full one. The slow test runs
``python -m plate_studies.studies all --quick`` end to end on a local cluster of two
workers (the quick path: every study, its manifest, and the paper scenario's figures).
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from plate_studies import studies
from plate_studies.manifest import default_differences, read_manifest
from plate_studies.sweep import read_csv

EXPLICIT_PLANT = {"ic_smooth", "ic_filter"}
EXPLICIT_CONTROLLER = {"collocated", "control_enabled", "observer_nx", "delta1", "delta2", "delta3", "l1", "l2",
                       "l3"}


def _all_cases(quick: bool) -> dict[str, list]:
    speeds = (300.0,) if quick else studies.FMU_SPEEDS
    return {"decay": studies.decay_cases(quick), "flutter": studies.flutter_fmu_cases(speeds, quick=quick),
            "robustness": studies.robustness_cases(quick), "truncation": studies.truncation_cases(quick)}


@pytest.mark.parametrize("quick", [False, True])
def test_every_run_names_its_settings(quick):
    for study, cases in _all_cases(quick).items():
        assert len({c.name for c in cases}) == len(cases), study
        for c in cases:
            assert EXPLICIT_PLANT <= set(c.plant_values), (study, c.name)
            assert EXPLICIT_CONTROLLER <= set(c.controller_values), (study, c.name)
            assert c.stop == (studies.QUICK_STOP if quick else studies.STOP) and c.step == 1e-3
            assert "damping" not in c.plant_values
            lab = c.labels_dict
            # the designed rate follows 2 min(delta), whatever l (docs/main_job.md)
            if c.controller_values["control_enabled"]:
                assert lab["designed_rate"] == 2 * lab["delta"], (study, c.name)
            else:
                assert math.isnan(lab["designed_rate"])


def test_the_full_studies_hold_the_published_content():
    cases = _all_cases(False)
    decay = cases["decay"]
    assert sorted({c.labels_dict["delta"] for c in decay}) == [0.5, 1.0, 2.0, 3.0, 4.0, 5.0]
    assert sorted({c.controller_values["observer_nx"] for c in decay}) == [50, 100]
    for study, cs in cases.items():
        # both initial states: the filtered paper state and the smooth one
        assert {(c.plant_values["ic_smooth"], c.plant_values["ic_filter"]) for c in cs} == {(False, True),
                                                                                          (True, True)}, study
    rob = cases["robustness"]
    assert {c.controller_values["collocated"] for c in rob} == {True, False}
    theta = {round(c.controller_values.get("theta", studies.PAPER.theta) / studies.PAPER.theta, 6) for c in rob}
    xi = {round(c.controller_values.get("xi", studies.PAPER.xi) / studies.PAPER.xi, 6) for c in rob}
    assert theta == xi == {0.75, 0.9, 1.0, 1.1, 1.25}
    assert {c.plant_values.get("nx", 8) for c in rob} == {8, 16}
    assert {c.options.ordering for c in rob} == {"gauss-seidel", "jacobi"}
    assert sorted({c.controller_values["N"] for c in cases["truncation"]}) == [1, 2, 3, 4, 5]
    flutter = cases["flutter"]
    assert {c.controller_values["control_enabled"] for c in flutter} == {True, False}
    assert all(c.options.physical for c in flutter)      # the open loop's growth is the mechanical energy's
    assert max(c.labels_dict["U"] for c in flutter) <= 350.0


def test_the_quick_set_is_a_reduced_full_set():
    full, quick = _all_cases(False), _all_cases(True)
    for study in full:
        assert 0 < len(quick[study]) < len(full[study]), study
        assert {c.name for c in quick[study]} <= {c.name for c in full[study]}, study


@pytest.mark.slow
def test_all_quick_runs_end_to_end(project_fmus, tmp_path, capsys):
    fmu_dir = project_fmus["ElasticPlate"].parent
    assert studies.main(["all", "--quick", "--out", str(tmp_path), "--fmu-dir", str(fmu_dir), "--workers", "2",
                         "--no-progress"]) == 0
    out = tmp_path / "quick"
    for study in studies.STUDIES:
        summary = json.loads((out / f"{study}_summary.json").read_text())
        assert summary["study"] == study and summary["quick"] is True
        assert default_differences(read_manifest(out / f"{study}_manifest.json"), project_fmus) == []
    for name in ("decay.csv", "decay_rates.png", "flutter.csv", "flutter.png", "robustness.csv", "robustness.png",
                 "truncation.csv", "truncation.png", "figures/energy.png", "figures/manifest.json"):
        assert (out / name).is_file(), name
    decay = read_csv(out / "decay.csv")
    assert [r["status"] for r in decay] == ["ok"] * len(decay)
    # Jacobi on the plate's nx = 16 converges since the load band (docs/model.md section 7); a refused
    # step becoming a row is tests/test_sweep.py::test_a_refused_step_becomes_a_row_with_its_time
    rob = {r["variant"]: r for r in read_csv(out / "robustness.csv")}
    for variant in ("Jacobi, plate nx = 16", "nominal"):
        assert rob[variant]["status"] == "ok" and math.isnan(rob[variant]["refused_at"]), rob[variant]
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].split()[:2] == ["run", "design"] and len(printed) <= 31


def test_physical_metrics_fit_the_whole_run():
    """``physical = True``: the mechanical energy's ratio and its rate over [0, stop], not the Omega_a window."""
    from cosim.results import CosimResult
    from plate_studies.sweep import Case, CaseOptions, case_metrics

    t = np.linspace(0.0, 10.0, 201)
    names = ["energy", "energy_physical"] + [f"U{c}[1]" for c in (1, 2, 3)]
    # Omega_a decays at 2 /s; the mechanical energy grows at 0.001 /s with a swing that a short window would see
    E, P = np.exp(-2.0 * t), np.exp(0.001 * t) * (1 + 1e-4 * np.sin(3 * t))
    res = CosimResult(t, names, np.column_stack([E, P, np.zeros((t.size, 3))]))
    case = Case("x", stop=10.0, options=CaseOptions(fit_start=6.0, fit_end=8.0, physical=True))
    assert case.record(1)[:2] == ["energy", "energy_physical"]
    row = case_metrics(case, res)
    assert row["energy_physical_ratio"] == pytest.approx(P[-1] / P[0], rel=1e-12)
    # the least-squares rate of exp(0.001 t) with a 1e-4 swing: within 3e-5 of -0.001 over 10 s
    np.testing.assert_allclose(row["physical_rate"], -0.001, atol=3e-5)
    np.testing.assert_allclose(row["decay_rate"], 2.0, rtol=1e-9)
    assert (row["fit_t_start"], row["fit_t_end"]) == (6.0, 8.0)


def test_early_fit_stops_before_the_floor():
    """``early_floor``: the second window ends where E/E(0) first falls below it, so a floor the plate
    reaches later does not bias the rate (the decay study's "before the floor" column)."""
    from cosim.results import CosimResult
    from plate_studies.sweep import Case, CaseOptions, case_metrics

    t = np.linspace(0.0, 10.0, 1001)
    names = ["energy"] + [f"U{c}[1]" for c in (1, 2, 3)]
    E = np.maximum(np.exp(-3.0 * t), 3e-6)   # decays at 3 /s, then a floor at 3e-6 from t = 4.2 s
    res = CosimResult(t, names, np.column_stack([E, np.zeros((t.size, 3))]))
    case = Case("x", stop=10.0, options=CaseOptions(fit_start=6.0, fit_end=8.0, early_fit=(1.0, 8.0),
                                                   early_floor=1e-4))
    row = case_metrics(case, res)
    np.testing.assert_allclose(row["early_decay_rate"], 3.0, rtol=1e-9)
    assert row["early_fit_t_end"] < np.log(1e4) / 3.0 <= row["early_fit_t_end"] + 0.01  # the last sample above 1e-4
    np.testing.assert_allclose(row["decay_rate"], 0.0, atol=1e-12)  # the fixed window sees only the floor
    with pytest.raises(ValueError, match="early_floor"):
        CaseOptions(early_fit=(1.0, 8.0), early_floor=0.0)
