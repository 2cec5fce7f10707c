"""The FMUs' outputs are pinned: a redesign that moves code must not change them.

``tests/data/fmu_outputs_pin.npz`` holds every Real output of both FMUs after 150 steps
of 1 ms of the closed loop from the paper's initial state, for the paper's design
(``collocated = false``) and the robust design (the defaults), and the parameter start
values (defaults) of both FMUs it was written with. ``python tests/data/make_fmu_outputs_pin.py``
writes it; a change of a default changes the outputs on purpose and rewrites the pin
(:func:`test_pin_was_written_with_the_current_defaults` says so first). It was last
written on the tree of commit 0567655, to record the defaults; that moved the outputs of
the previous pin (commit f5b7d07, another machine) by at most 9.2e-14.

Another machine's BLAS rounds differently, so the stored outputs are compared per family
within ``1e-9 x max(max|ref|, 1e-2)`` (:mod:`pin_compare`; the differences measured
between machines, at most 9.2e-14 absolute and 7.6e-12 relative to a family's largest
value, are in ``docs/reproducibility.md``, section 2). Bit for bit holds within one
process only: the same run twice, and once more beside a dask cluster, which changed
the outputs by 1e-14 before the FMUs' numerics ran on one BLAS thread (``fmu_common.blas``).
The kernel cache is a fresh folder, so the kernels are solved too.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from cosim.master import run_cosimulation
from pin_compare import SCALE_FLOOR, assert_close_by_family, by_family, family

PIN = Path(__file__).parent / "data" / "fmu_outputs_pin.npz"
GENERATOR = "python tests/data/make_fmu_outputs_pin.py"
STOP = 0.15
SCENARIOS = {"paper": {"collocated": False}, "robust": {}}


def pinned_run(fmus: dict, scenario: str) -> dict[str, np.ndarray]:
    """Every recorded output at the first and the last communication point of ``scenario``."""
    res = run_cosimulation(fmus["ElasticPlate"], fmus["PlateController"], stop=STOP, step=1e-3,
                           controller_start_values=SCENARIOS[scenario], record_every=round(STOP / 1e-3),
                           progress=False)
    return {"names": np.array(res.names), "values": res.values, "time": res.time}


def parameter_defaults(fmus: dict) -> np.ndarray:
    """``(n, 2)`` strings: ``"FMU.parameter"`` and its start value in the model description."""
    rows = [(f"{name}.{v.name}", str(v.start)) for name in sorted(fmus)
            for v in read_model_description(str(fmus[name])).modelVariables if v.causality == "parameter"]
    return np.array(rows, dtype=str)


def test_pin_was_written_with_the_current_defaults(project_fmus):
    pinned = {k: v for k, v in np.load(PIN)["parameters"]}
    now = {k: v for k, v in parameter_defaults(project_fmus)}
    changed = {k: (pinned.get(k), now.get(k)) for k in pinned.keys() | now.keys() if pinned.get(k) != now.get(k)}
    assert not changed, (f"the pin was written with other defaults (name: (pinned, now)) {changed}; a change of a "
                         f"default changes the outputs on purpose: rewrite the pin with `{GENERATOR}`")


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_fmu_outputs_are_the_pinned_ones(scenario, project_fmus, tmp_path, monkeypatch):
    monkeypatch.setenv("FMU_CONTROLLER_CACHE", str(tmp_path / "cache"))
    ref = np.load(PIN)
    got = pinned_run(project_fmus, scenario)
    names = list(ref[f"{scenario}_names"])
    np.testing.assert_array_equal(got["names"], names)
    # the master's communication points are k * step: 1e-12 is a billionth of a step
    np.testing.assert_allclose(got["time"], ref[f"{scenario}_time"], rtol=0, atol=1e-12)
    assert_close_by_family(by_family(names, got["values"]), by_family(names, ref[f"{scenario}_values"]))
    assert np.abs(got["values"][-1]).max() > 1e-3           # not a comparison of zeros


def test_the_family_bound_is_not_vacuous():
    """On the pin itself: the measured size of a cross-machine difference passes, ten times the
    bound fails in a family of zeros, in a family smaller than the floor and in the largest one."""
    ref = np.load(PIN)
    names, values = list(ref["robust_names"]), ref["robust_values"]
    families = by_family(names, values)
    assert np.all(families["alpha_x"] == 0.0) and 0 < np.abs(families["U1"]).max() < 1e-2
    assert_close_by_family(by_family(names, values + 9.2e-14), families)
    for name in ("alpha_x[5]", "U1[19]", "beta_t[1]"):
        scale = max(np.abs(families[family(name)]).max(), SCALE_FLOOR)
        moved = values.copy()
        moved[-1, names.index(name)] += 1e-8 * scale
        with pytest.raises(AssertionError, match=f"family {family(name)}:"):
            assert_close_by_family(by_family(names, moved), families)


@pytest.mark.slow  # three closed loops and a dask cluster, about 30 s
def test_pinned_run_is_bit_for_bit_in_one_process_also_beside_a_dask_cluster(project_fmus, tmp_path, monkeypatch):
    """Within one process the FMUs compute the same numbers bit for bit, also after a dask
    LocalCluster started in the process (the FMUs' numerics run on one BLAS thread)."""
    from distributed import Client, LocalCluster

    monkeypatch.setenv("FMU_CONTROLLER_CACHE", str(tmp_path / "cache"))
    first = pinned_run(project_fmus, "robust")       # solves the kernels
    second = pinned_run(project_fmus, "robust")      # reads them from the cache
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster):
        beside = pinned_run(project_fmus, "robust")
    assert np.abs(first["values"][-1]).max() > 1e-3
    for other in (second, beside):
        np.testing.assert_array_equal(other["names"], first["names"])
        np.testing.assert_array_equal(other["values"], first["values"])
