"""The FMUs' outputs are pinned bit for bit: a redesign that moves code must not change them.

``tests/data/fmu_outputs_pin.npz`` holds every Real output of both FMUs after 150 steps
of 1 ms of the closed loop from the paper's initial state, for the paper's design
(``collocated = false``) and the robust design (the defaults), written by
``python tests/data/make_fmu_outputs_pin.py``. It was first written on the tree of the
speed change (commit b312d68) and held through the redesign; it was written once more
when the controller's numerics were put on one BLAS thread like the plate's
(``fmu_common.blas``: before, a dask cluster started in the same process changed the
outputs by 1e-14), which moved them by at most 4e-14 (values of order 0.2). The kernel cache is a fresh folder,
so the kernels are solved too.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim.master import run_cosimulation

PIN = Path(__file__).parent / "data" / "fmu_outputs_pin.npz"
STOP = 0.15
SCENARIOS = {"paper": {"collocated": False}, "robust": {}}


def pinned_run(fmus: dict, scenario: str) -> dict[str, np.ndarray]:
    """Every recorded output at the first and the last communication point of ``scenario``."""
    res = run_cosimulation(fmus["ElasticPlate"], fmus["PlateController"], stop=STOP, step=1e-3,
                           controller_start_values=SCENARIOS[scenario], record_every=round(STOP / 1e-3),
                           progress=False)
    return {"names": np.array(res.names), "values": res.values, "time": res.time}


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_fmu_outputs_are_the_pinned_ones(scenario, project_fmus, tmp_path, monkeypatch):
    monkeypatch.setenv("FMU_CONTROLLER_CACHE", str(tmp_path / "cache"))
    ref = np.load(PIN)
    got = pinned_run(project_fmus, scenario)
    np.testing.assert_array_equal(got["names"], ref[f"{scenario}_names"])
    np.testing.assert_array_equal(got["time"], ref[f"{scenario}_time"])
    np.testing.assert_array_equal(got["values"], ref[f"{scenario}_values"])
    assert np.abs(got["values"][-1]).max() > 1e-3           # not a comparison of zeros
