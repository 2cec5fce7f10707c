"""The closed loop through both FMUs with the fmpy master (issues 6 and 11).

The main assertion is the collocated design (the default, ``docs/collocated.md``) on
the paper's undamped plate; the paper's own design is kept beside it, on a damped
plate where it converges and on the undamped one where it does not.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from verification.decay import fit_decay_rate
from plate_studies.paper_scenario import format_table, run_loop, run_paper_scenario

T_FIT = 3.5 * math.sqrt(3.0)
GAINS = dict(delta=(2.0, 2.0, 2.0), l=(20.0, 20.0, 20.0))
ROBUST = dict(delta=(1.0, 1.0, 1.0), l=(20.0, 20.0, 20.0))
PAPER_DESIGN = {"collocated": False}
# every run names its initial state in full, whatever the plate's defaults (docs/main_job.md)
SMOOTH = {"ic_smooth": True, "ic_filter": True}
FILTERED = {"ic_smooth": False, "ic_filter": True}
RAW = {"ic_smooth": False, "ic_filter": False}


@pytest.fixture(scope="module")
def robust(project_fmus):
    """The collocated design on the undamped plate from the smooth, compatible state."""
    return run_loop(project_fmus, **ROBUST, stop=10.0, record_every=20, plant=SMOOTH)


@pytest.fixture(scope="module")
def damped(project_fmus):
    # The paper's design needs a little Kelvin-Voigt damping (1e-3): without it the loop stalls
    # (see README, "Where the results differ from the paper").
    return run_loop(project_fmus, **GAINS, stop=10.0, record_every=20, plant={"damping": 1e-3, **RAW},
                    controller=PAPER_DESIGN)


@pytest.mark.slow
def test_collocated_loop_on_the_undamped_plate_falls_by_1e4(robust):
    E = robust["energy"]
    assert robust.time[-1] == pytest.approx(10.0, abs=1e-9)
    assert np.all(np.isfinite(E))
    assert E[-1] <= 1e-4 * E[0], f"E(10)/E(0) = {E[-1] / E[0]:.3g}"          # measured 9.7e-7


@pytest.mark.slow
def test_collocated_loop_decays_at_twice_delta(robust):
    """The energy rate on [3.5 sqrt(eps), 8] is 2 delta within 15 % (measured 2.01)."""
    fit = fit_decay_rate(robust.time, robust["energy"], t_start=T_FIT, t_end=8.0)
    assert fit.efolds > 3.0
    assert fit.rate == pytest.approx(2.0, rel=0.15), fit


@pytest.mark.slow
def test_collocated_loop_with_jacobi_ordering_converges(project_fmus):
    """One step of delay: it still converges, at >= 60 % of the designed rate (measured 2.03)."""
    res = run_loop(project_fmus, **ROBUST, stop=10.0, record_every=20, plant=SMOOTH,
                   ordering="jacobi", record=["energy"])
    E = res["energy"]
    assert E[-1] <= 1e-3 * E[0]
    assert fit_decay_rate(res.time, E, t_start=T_FIT, t_end=8.0).rate >= 0.6 * 2.0


@pytest.mark.slow
def test_collocated_loop_assigns_delta_2_with_a_finer_observer(project_fmus):
    """delta = 2, observer_nx = 100: energy rate >= 3 (measured 4.10; the soft start keeps the
    load step at t = 0 from leaving a floor in grid-scale modes, docs/collocated.md section 7)."""
    res = run_loop(project_fmus, delta=(2.0, 2.0, 2.0), l=(20.0, 20.0, 20.0), stop=10.0, record_every=20,
                   plant=SMOOTH, controller={"observer_nx": 100}, record=["energy"])
    E = res["energy"]
    assert E[-1] <= 1e-4 * E[0], f"E(10)/E(0) = {E[-1] / E[0]:.3g}"          # measured 4.3e-9
    assert fit_decay_rate(res.time, E, t_start=T_FIT, t_end=8.0).rate >= 3.0


@pytest.mark.slow
def test_collocated_loop_from_the_raw_papers_initial_state(project_fmus):
    """The paper's raw, incompatible initial state: E(10)/E(0) <= 2e-2. Its grid-scale content stays:
    the part above the plate's load band is never driven (docs/model.md section 7; in process at
    t = 10 the undriven modes hold 5.8e-3 E(0)), so this is a bound on what the loop leaves, not a
    decay rate (measured 9.0e-3; 2.7e-4 before the band)."""
    res = run_loop(project_fmus, **ROBUST, stop=10.0, record_every=50, plant=RAW)
    E = res["energy"]
    assert E[-1] <= 2e-2 * E[0], f"E(10)/E(0) = {E[-1] / E[0]:.3g}"          # measured 9.0e-3


@pytest.mark.slow
def test_collocated_delta1_from_the_filtered_papers_state(project_fmus):
    """Acceptance of the main job (docs/main_job.md): delta = 1, l = 20 from the filtered paper state
    decays at 2 delta within 15 % on [3.5 sqrt(eps), 8] s and ends at E(10)/E(0) <= 1e-5. 15 %: the
    fit window still holds some of the floor the plate grid leaves (measured 1.79, E(10)/E(0) = 3.2e-6)."""
    res = run_loop(project_fmus, **ROBUST, stop=10.0, record_every=20, plant=FILTERED, record=["energy"])
    E = res["energy"]
    assert E[-1] <= 1e-5 * E[0], f"E(10)/E(0) = {E[-1] / E[0]:.3g}"
    fit = fit_decay_rate(res.time, E, t_start=T_FIT, t_end=8.0)
    assert fit.rate == pytest.approx(2.0, rel=0.15), fit


@pytest.mark.slow
def test_default_run_from_the_filtered_papers_state(project_fmus):
    """The main job's default run: the collocated design at the paper's gains (delta = l = 5) from the
    filtered paper state ends at E(10)/E(0) <= 1e-5 (measured 3.1e-6)."""
    res = run_loop(project_fmus, delta=(5.0, 5.0, 5.0), l=(5.0, 5.0, 5.0), stop=10.0, record_every=20,
                   plant=FILTERED, controller={"collocated": True}, record=["energy"])
    E = res["energy"]
    assert E[-1] <= 1e-5 * E[0], f"E(10)/E(0) = {E[-1] / E[0]:.3g}"


@pytest.mark.slow
def test_paper_design_stalls_on_the_undamped_plate(project_fmus):
    """The paper's design on the same run as :func:`robust`: it does not reach 1e-3 (measured 3.6e-3)."""
    res = run_loop(project_fmus, **ROBUST, stop=10.0, record_every=50, plant=SMOOTH,
                   controller=PAPER_DESIGN)
    E = res["energy"]
    assert E[-1] > 1e-3 * E[0], f"E(10)/E(0) = {E[-1] / E[0]:.3g}"


@pytest.mark.slow
def test_closed_loop_energy_falls_by_1e4_in_10_s(damped):
    E = damped["energy"]
    assert damped.time[-1] == pytest.approx(10.0, abs=1e-9)
    assert np.all(np.isfinite(E))
    assert E[-1] <= 1e-4 * E[0], f"E(10)/E(0) = {E[-1] / E[0]:.3g}"


@pytest.mark.slow
def test_closed_loop_rate_is_at_least_half_the_design(damped):
    """What the loop does achieve: the rate is the plate's, limited above ~30 rad/s (README)."""
    fit = fit_decay_rate(damped.time, damped["energy"], t_start=T_FIT)
    assert fit.efolds > 2.0
    assert fit.rate >= 1.5, fit


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "the energy decays at about 2/s, not 2 x delta = 4/s: the observer cannot cancel the boundary "
    "reflection of content above ~30 rad/s that it does not resolve; there the plate's own damping "
    "sets the rate (README, 'Where the results differ from the paper')"))
def test_closed_loop_rate_is_twice_delta(damped):
    fit = fit_decay_rate(damped.time, damped["energy"], t_start=T_FIT)
    assert fit.rate == pytest.approx(4.0, rel=0.15)


@pytest.mark.slow
def test_open_loop_with_estimation_grows(project_fmus):
    res = run_loop(project_fmus, **GAINS, control_enabled=False, stop=10.0, record_every=100,
                   plant=RAW, controller=PAPER_DESIGN)
    E = res["energy"]
    assert E[-1] > E[0]
    assert np.all(res.group("U1") == 0.0) and np.all(res.group("U3") == 0.0)
    assert np.max(np.abs(res.group("w_hat"))) > 0.0  # the observer runs


@pytest.mark.slow
def test_paper_scenario_writes_its_figures(project_fmus, tmp_path):
    fmu_dir = project_fmus["ElasticPlate"].parent
    res = run_paper_scenario(out_dir=tmp_path, fmu_dir=fmu_dir, stop=0.5, show_plot=False, damping=1e-3)
    assert set(res.runs) == {"open_loop", "paper_design", "collocated", "collocated_delta1", "collocated_raw",
                             "paper_design_damped"}
    for name in ("open_loop", "closed_w", "closed_alpha", "closed_beta", "observer_errors", "controls",
                 "energy"):
        p = res.figures[name]
        assert p.exists() and p.stat().st_size > 10_000, name
    for name in ("summary.json", "manifest.json", "collocated.npz"):
        assert (tmp_path / name).exists() and tmp_path / name in res.files, name
    # the designed rate is 2 min(delta), whatever l (docs/main_job.md)
    assert res.designed_rate == pytest.approx(10.0, rel=1e-12)
    assert res.designed_rates["collocated_delta1"] == pytest.approx(2.0, rel=1e-12)
    assert "open_loop" not in res.designed_rates
    assert np.all(res.runs["open_loop"].group("U2") == 0.0)
    for name in ("paper_design", "collocated", "collocated_delta1", "collocated_raw"):
        assert np.max(np.abs(res.runs[name].group("U2"))) > 0.0, name
    # the two designs differ (the collocated one reads the actuated edge), and so do the two initial states
    assert not np.array_equal(res.runs["paper_design"].group("U1"), res.runs["collocated"].group("U1"))
    assert res.runs["collocated_raw"]["energy"][0] != res.runs["collocated"]["energy"][0]
    # the table: a header, a rule, one row per run naming its initial state and energies, the fit note, the paths
    table = format_table(res).splitlines()
    assert len(table) == len(res.runs) + 4 <= 30
    rows = {ln.split()[0]: ln for ln in table[2:2 + len(res.runs)]}
    assert "paper raw" in rows["collocated_raw"] and "paper filtered" in rows["collocated"]
    assert "(mechanical)" in rows["open_loop"] and "(Omega_a)" in rows["collocated"]
    assert str(tmp_path) in table[-1]
    # the open loop's rate is that of its mechanical energy over the whole run
    open_fit = fit_decay_rate(res.runs["open_loop"].time, res.runs["open_loop"]["energy_physical"], t_start=0.0)
    assert res.fits["open_loop"].rate == open_fit.rate
