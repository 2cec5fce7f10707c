"""Tests of the SSP package (cosim.ssp) and of running it with fmpy's SSP runner.

The package is read back with fmpy's own SSD reader, which validates it against
the SSP 1.0 schema. fmpy 0.3.32's ``simulate_ssp`` is run three ways on short runs:

- through :func:`cosim.ssp.simulate_with_fmpy` (the SSD's parameter set passed
  explicitly, Booleans as bools): on an open loop it must reproduce the master's
  plant outputs bit for bit, which shows every bound parameter arrived (a coarse
  plant grid, a halved initial state and ``control_enabled = false``);
- raw, with the SSD's parameter set as fmpy parses it (strings): fmpy then sets the
  Boolean ``control_enabled = "false"`` to true;
- raw, without a parameter set: fmpy ignores the SSD's bindings;

and on the paper's closed loop for 0.3 s its plant energy must match the master's
(in fmpy's Jacobi ordering) within 1 %. The 10 s comparison (fmpy takes 25 to 35 ms
a step here: about 5 minutes) is in ``benchmarks/endurance.py --only ssp``.
"""
from __future__ import annotations

import hashlib
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description

from cosim.master import run_cosimulation
from cosim.ssp import (CONTROLLER, PLANT, SspError, connections, main, paper_parameter_set, read_ssp_system,
                       simulate_with_fmpy, write_ssp)

#: The paper's simulation set (docs/model.md, section 2.1).
PAPER_MODEL = {"eps": 3.0, "mu1": 1.8, "mu2": 0.2, "a": 0.2, "theta": 0.057, "xi": 0.2, "L": 9.0}
PAPER_DESIGN = {"N": 3, "delta1": 5.0, "delta2": 5.0, "delta3": 5.0, "l1": 5.0, "l2": 5.0, "l3": 5.0,
                "control_enabled": True}
#: A cheap plant grid, a halved initial state and the open loop: every kind of binding.
OPEN_COARSE = {"ElasticPlate.nx": 4, "ElasticPlate.ny_per_station": 1, "ElasticPlate.ic_scale": 0.5,
               "PlateController.control_enabled": False}


def _split(params: dict) -> tuple[dict, dict]:
    """Hierarchical names to the master's per-FMU start values."""
    plant = {k.split(".", 1)[1]: v for k, v in params.items() if k.startswith(PLANT + ".")}
    ctrl = {k.split(".", 1)[1]: v for k, v in params.items() if k.startswith(CONTROLLER + ".")}
    return plant, ctrl


@pytest.fixture(scope="module")
def mds(project_fmus):
    return (read_model_description(str(project_fmus["ElasticPlate"])),
            read_model_description(str(project_fmus["PlateController"])))


@pytest.fixture(scope="module")
def open_ssp(project_fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("ssp") / "open.ssp"
    return write_ssp(out, project_fmus["ElasticPlate"], project_fmus["PlateController"],
                     parameters=OPEN_COARSE, stop=0.05, step=1e-3)


# ----------------------------------------------------------------------------- structure
def test_command_writes_every_connection_and_the_paper_set(project_fmus, mds, tmp_path, capsys):
    out = tmp_path / "loop.ssp"
    assert main([str(out), "--fmu-dir", str(project_fmus["ElasticPlate"].parent)]) == 0
    assert "666 connections" in capsys.readouterr().out      # 3 load + 9 free-edge + 6 actuated-edge families
    info = read_ssp_system(out)  # fmpy's reader, schema-validated
    assert info.components == [PLANT, CONTROLLER]
    assert (info.stop, info.step) == (10.0, 1e-3)

    # every input of each FMU is fed exactly once, by the output of the same name of the other
    plant_md, ctrl_md = mds
    for dst, md, src in ((PLANT, plant_md, CONTROLLER), (CONTROLLER, ctrl_md, PLANT)):
        inputs = [v.name for v in md.modelVariables if v.causality == "input"]
        fed = [(s, sc, dc) for s, sc, d, dc in info.connections if d == dst]
        assert sorted(dc for _, _, dc in fed) == sorted(inputs)
        assert all(s == src and sc == dc for s, sc, dc in fed)
    assert len(info.connections) == 3 * 37 + 15 * 37

    # the paper's set for both FMUs (identical design model), every parameter bound
    for name, value in PAPER_MODEL.items():
        assert info.parameters[f"{PLANT}.{name}"] == value
        assert info.parameters[f"{CONTROLLER}.{name}"] == value
    for name, value in PAPER_DESIGN.items():
        assert info.parameters[f"{CONTROLLER}.{name}"] == value
        assert type(info.parameters[f"{CONTROLLER}.{name}"]) is type(value)
    assert info.parameters[f"{PLANT}.ic_scale"] == 1.0 and info.parameters[f"{PLANT}.dt_max"] == 1e-3
    n_params = sum(v.causality == "parameter" for md in mds for v in md.modelVariables)
    assert len(info.parameters) == n_params

    # the FMUs are carried unchanged
    with zipfile.ZipFile(out) as zf:
        for name in (PLANT, CONTROLLER):
            packed = hashlib.sha256(zf.read(f"resources/{name}.fmu")).hexdigest()
            assert packed == hashlib.sha256(project_fmus[name].read_bytes()).hexdigest()


def test_overrides_and_refusals(project_fmus, mds, tmp_path):
    plant, ctrl = project_fmus["ElasticPlate"], project_fmus["PlateController"]
    params = paper_parameter_set(*mds, {"ElasticPlate.theta": "0.1", "PlateController.N": 2,
                                        "PlateController.control_enabled": "false"})
    assert params["ElasticPlate.theta"] == 0.1 and params["PlateController.N"] == 2
    assert params["PlateController.control_enabled"] is False
    assert params["PlateController.theta"] == 0.057  # an override touches only its own element
    with pytest.raises(SspError, match="close: ElasticPlate.theta"):
        paper_parameter_set(*mds, {"ElasticPlate.thetta": 0.1})
    with pytest.raises(SspError, match="not a valid .*Integer"):
        paper_parameter_set(*mds, {"PlateController.N": 2.5})
    with pytest.raises(SspError, match="whole number of steps"):
        write_ssp(tmp_path / "x.ssp", plant, ctrl, stop=1.0, step=0.3)
    with pytest.raises(SspError, match="expected ElasticPlate"):
        write_ssp(tmp_path / "x.ssp", ctrl, plant)
    with pytest.raises(SspError, match="do not connect by name"):
        connections(mds[0], mds[0])
    assert not (tmp_path / "x.ssp").exists()
    assert main([str(tmp_path / "y.ssp"), "--fmu-dir", str(plant.parent), "--set", "ElasticPlate.nope=1"]) == 1


# ----------------------------------------------------------------------------- fmpy's runner
@pytest.mark.slow
def test_fmpy_runs_the_ssd_parameter_set_and_reproduces_the_master(project_fmus, open_ssp):
    res = simulate_with_fmpy(open_ssp)
    np.testing.assert_allclose(res["time"], np.arange(1, 51) * 1e-3, rtol=0, atol=1e-15)
    plant_sv, ctrl_sv = _split(read_ssp_system(open_ssp).parameters)
    ref = run_cosimulation(project_fmus["ElasticPlate"], project_fmus["PlateController"], stop=0.05, step=1e-3,
                           plant_start_values=plant_sv, controller_start_values=ctrl_sv, progress=False)
    # open loop: the loads are zero, so the ordering does not matter and the plant must agree exactly
    u = np.column_stack([res[f"{CONTROLLER}.U{i}[{j}]"] for i in (1, 2, 3) for j in range(1, 38)])
    assert np.all(u == 0.0)
    for name in ("energy", "energy_physical", "w[5]", "alpha_t[20]", "beta_x[37]"):
        np.testing.assert_array_equal(res[f"{PLANT}.{name}"], ref[name][1:], err_msg=name)
    assert res[f"{PLANT}.energy"][0] > 0


@pytest.mark.slow
def test_fmpy_raw_runner_mishandles_the_binding(project_fmus, open_ssp):
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssd

    # fmpy's own parse of the binding (strings): "false" is set as true, so the loop is closed
    pset = read_ssd(str(open_ssp)).system.parameterBindings[0].parameterValues[0]
    assert {p.name: p.value for p in pset.parameters}["PlateController.control_enabled"] == "false"
    rows = simulate_ssp(str(open_ssp), stop_time=0.0095, step_size=1e-3, parameter_set=pset)
    assert len(rows) == 10
    assert np.any(rows[f"{CONTROLLER}.U1[19]"] != 0.0)

    # no parameter set: the SSD's bindings are not applied (the initial state is not halved)
    bound = simulate_with_fmpy(open_ssp, stop=0.01)[f"{PLANT}.energy"]
    raw = simulate_ssp(str(open_ssp), stop_time=0.0095, step_size=1e-3)[f"{PLANT}.energy"]
    assert 3.0 < raw[0] / bound[0] < 5.0  # energy is quadratic in the state: about 4 for ic_scale 1 vs 0.5


@pytest.mark.slow
def test_fmpy_closed_loop_energy_matches_master(project_fmus, tmp_path):
    ssp = write_ssp(tmp_path / "paper.ssp", project_fmus["ElasticPlate"], project_fmus["PlateController"],
                    stop=0.3, step=1e-3)
    res = simulate_with_fmpy(ssp)
    plant_sv, ctrl_sv = _split(read_ssp_system(ssp).parameters)
    # fmpy's loop is Jacobi (both FMUs step on the values of the step's start): compare like with like
    ref = run_cosimulation(project_fmus["ElasticPlate"], project_fmus["PlateController"], stop=0.3, step=1e-3,
                           plant_start_values=plant_sv, controller_start_values=ctrl_sv, record=["energy", "U1[19]"],
                           ordering="jacobi", progress=False)
    e_fmpy, e_master = res[f"{PLANT}.energy"], ref["energy"][1:]
    assert abs(e_fmpy[-1] / e_master[-1] - 1.0) < 0.01, (e_fmpy[-1], e_master[-1])
    assert np.max(np.abs(e_fmpy / e_master - 1.0)) < 0.05
    assert np.any(res[f"{CONTROLLER}.U1[19]"] != 0.0)  # the loop is closed
    # fmpy starts the controller's inputs at 0 (no exchange after initialization): close, not equal
    assert e_fmpy[-1] != e_master[-1]
