"""Tests of the co-simulation master (cosim.master), cosim.describe and build_fmus.

The master is tested on tiny pythonfmu slaves (tests/fmus/) built once per session
with build_fmus.build_fmu: a two-channel first-order plant ``y' = -a y + u``
(outputs ``w[1]``, ``w[2]``, ``energy``; inputs ``U1[1]``, ``U1[2]``) and a
proportional controller ``U1 = -k w``. Under a zero-order hold the sampled loop
has a closed-form solution, which the results must reproduce to rounding.
"""
from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fmu_build import builder as build_fmus
from cosim.describe import collapse_names, describe, update_between_markers
from cosim.master import CoSimulation, CosimError, CosimResult, run_cosimulation

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
SLAVES = HERE / "fmus"


@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("tiny_fmus")
    built = {}
    for name, script in [("TinyPlant", "tiny_plant.py"), ("TinyController", "tiny_controller.py"),
                         ("TinyMismatch", "tiny_mismatch.py")]:
        path, fresh = build_fmus.build_fmu(SLAVES / script, out, name=name, packages=(), quiet=True)
        assert fresh
        built[name] = path
    return built


def _run(fmus, **kw) -> CosimResult:
    kw.setdefault("progress", False)
    return run_cosimulation(fmus["TinyPlant"], fmus["TinyController"], **kw)


def _gs_ratio(a: float, k: float, h: float) -> float:
    """Per-step factor of the Gauss-Seidel sampled loop: y_{n+1} = r y_n."""
    e = math.exp(-a * h)
    return e - k * (1.0 - e) / a


# ----------------------------------------------------------------------------- connection, numerics
def test_connects_by_name_and_matches_sampled_solution(fmus):
    a, k, h, y0 = 2.0, 3.0, 0.01, 0.7
    res = _run(fmus, stop=1.0, step=h, plant_start_values={"a": a, "y0": y0},
               controller_start_values={"k": k})
    assert res.names == ["w[1]", "w[2]", "energy", "U1[1]", "U1[2]"]  # all Real outputs
    n = np.arange(101)
    np.testing.assert_allclose(res.time, n * h, rtol=0, atol=1e-15)
    expected = y0 * _gs_ratio(a, k, h) ** n
    np.testing.assert_allclose(res["w[1]"], expected, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(res["w[2]"], expected, rtol=1e-12, atol=1e-15)
    # controller output at t_n is computed from the plant output at the same instant
    np.testing.assert_allclose(res["U1[1]"], -k * expected, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(res["energy"], expected**2, rtol=1e-12, atol=1e-15)
    assert res.group("w").shape == (101, 2)
    assert res.info["ordering"] == "gauss-seidel" and res.info["steps_done"] == 100


def test_jacobi_ordering_delays_the_controller_by_one_step(fmus):
    a, k, h = 1.0, 4.0, 0.02
    res = _run(fmus, stop=0.5, step=h, ordering="jacobi", plant_start_values={"a": a},
               controller_start_values={"k": k})
    e = math.exp(-a * h)
    b = (1.0 - e) / a
    y = [1.0, (e - b * k) * 1.0]  # u_0 = -k y_0 from the exchange at t_0
    for _ in range(len(res.time) - 2):
        y.append(e * y[-1] - b * k * y[-2])  # u_n = -k y_{n-1}
    np.testing.assert_allclose(res["w[1]"], y, rtol=1e-12, atol=1e-15)
    assert not np.allclose(res["w[1]"], _gs_ratio(a, k, h) ** np.arange(len(res.time)))


def test_converges_to_the_continuous_closed_loop_at_first_order(fmus):
    a, k = 1.0, 2.0
    errors = []
    for h in (0.02, 0.01, 0.005):
        res = _run(fmus, stop=1.0, step=h, record=["w[1]"], plant_start_values={"a": a},
                   controller_start_values={"k": k})
        errors.append(np.max(np.abs(res["w[1]"] - np.exp(-(a + k) * res.time))))
    assert errors[0] < 0.05
    for coarse, fine in zip(errors, errors[1:]):
        assert 1.8 < coarse / fine < 2.2


def test_start_values_of_each_type(fmus):
    a = 3.0
    res = _run(fmus, stop=0.2, step=0.01, plant_start_values={"a": a},
               controller_start_values={"channels": 1, "k": "0.5"})
    # channel 1 controlled with k = 0.5, channel 2 left open
    np.testing.assert_allclose(res["w[1]"], _gs_ratio(a, 0.5, 0.01) ** np.arange(21), rtol=1e-12)
    np.testing.assert_allclose(res["w[2]"], np.exp(-a * res.time), rtol=1e-12)
    assert np.all(res["U1[2]"] == 0.0)
    off = _run(fmus, stop=0.2, step=0.01, controller_start_values={"enabled": "false"})
    np.testing.assert_allclose(off["w[1]"], np.exp(-off.time), rtol=1e-12)
    assert off.info["start_values"]["controller"] == {"enabled": False}


# ----------------------------------------------------------------------------- clear errors
def test_mismatch_lists_the_unconnected_inputs(fmus):
    with pytest.raises(CosimError) as info:
        run_cosimulation(fmus["TinyPlant"], fmus["TinyMismatch"], stop=0.1, step=0.01)
    msg = str(info.value)
    assert "controller" in msg and "TinyMismatch.fmu" in msg
    assert "w[3]" in msg and "alpha[1]" in msg
    assert "w[1]" not in msg  # connected inputs are not reported
    # TinyPlant's unconnected output `energy` is fine: only inputs need a source


def test_unknown_or_invalid_start_values_are_errors(fmus):
    with pytest.raises(CosimError, match=r"plant \(TinyPlant.fmu\) has no variable named aa \(close: a"):
        _run(fmus, plant_start_values={"aa": 1.0})
    with pytest.raises(CosimError, match="not a valid Real"):
        _run(fmus, controller_start_values={"k": "fast"})
    with pytest.raises(CosimError, match="not a valid Integer"):
        _run(fmus, controller_start_values={"channels": 1.5})
    with pytest.raises(CosimError, match="not a valid Boolean"):
        _run(fmus, controller_start_values={"enabled": "maybe"})
    with pytest.raises(CosimError, match=r"U1\[1\] cannot be set"):
        _run(fmus, controller_start_values={"U1[1]": 1.0})


def test_discard_names_fmu_time_status_and_log(fmus):
    with pytest.raises(CosimError) as info:
        _run(fmus, stop=1.0, step=0.01, plant_start_values={"fail_time": 0.5})
    err = info.value
    assert err.fmu == "plant" and err.status == "discard" and err.function == "fmi2DoStep"
    assert err.time == pytest.approx(0.5)
    msg = str(err)
    assert "plant FMU TinyPlant" in msg and "t = 0.5 s" in msg and "discard" in msg
    assert "TinyPlant refuses to step at t=0.5" in msg  # the FMU's own log message


def test_controller_failure_is_attributed_to_the_controller(fmus):
    for ordering in ("gauss-seidel", "jacobi"):
        with pytest.raises(CosimError) as info:
            _run(fmus, stop=1.0, step=0.01, ordering=ordering,
                 controller_start_values={"fail_time": 0.3})
        assert info.value.fmu == "controller" and info.value.time == pytest.approx(0.3)
        assert str(info.value).startswith("controller FMU TinyController (TinyController.fmu) "
                                          "failed in fmi2DoStep at t = 0.3 s")
        assert "TinyController gives up at t=0.3" in str(info.value)


def test_python_exception_in_slave_is_reported_as_fatal(fmus):
    with pytest.raises(CosimError) as info:
        _run(fmus, stop=1.0, step=0.01, plant_start_values={"raise_time": 0.25})
    assert info.value.status == "fatal" and info.value.time == pytest.approx(0.25)
    assert "TinyPlant raised at t=0.25" in str(info.value)


def test_instances_are_released_after_a_failure(fmus):
    sim = CoSimulation(fmus["TinyPlant"], fmus["TinyController"], stop=1.0, step=0.01,
                       plant_start_values={"fail_time": 0.1}, progress=False)
    with pytest.raises(CosimError):
        with sim:
            dirs = [sim.plant.unzip, sim.controller.unzip]
            assert all(Path(d).is_dir() for d in dirs)
            sim.advance()
    assert sim.plant.slave is None and sim.controller.slave is None
    assert not any(Path(d).exists() for d in dirs)
    assert len(_run(fmus, stop=0.1, step=0.01).time) == 11  # and the next run works


def test_log_capture_survives_fmpy_simulate_with_its_own_logger(fmus):
    # fmpy's logger proxy has one global target; simulate_fmu(logger=...) leaves it pointing
    # at a freed callback. Run in a subprocess: the failure mode is a segmentation fault.
    code = f"""
import gc
from fmpy import simulate_fmu
from cosim.master import CoSimulation, CosimError
sim = CoSimulation({str(fmus['TinyPlant'])!r}, {str(fmus['TinyController'])!r}, stop=1, step=0.01,
                   plant_start_values={{"fail_time": 0.5}}, progress=False)
with sim:
    sim.advance(until=0.2)
    simulate_fmu({str(fmus['TinyPlant'])!r}, stop_time=0.05, output_interval=0.01,
                 logger=lambda *a: None, debug_logging=True)
    gc.collect()
    try:
        sim.advance()
    except CosimError as e:
        print("CAPTURED" if "refuses to step at t=0.5" in str(e) else e)
"""
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True,
                          stdin=subprocess.DEVNULL)
    assert proc.returncode == 0 and "CAPTURED" in proc.stdout, (proc.returncode, proc.stdout, proc.stderr)


def test_bad_time_grid_is_rejected(fmus):
    with pytest.raises(ValueError, match="whole number of steps"):
        _run(fmus, stop=1.0, step=0.3)


# ----------------------------------------------------------------------------- results
def test_record_subset_every_k_qualified_names(fmus):
    res = _run(fmus, stop=1.0, step=0.01, record=["w[2]", "controller.U1[1]", "plant.a"],
               record_every=7)
    assert res.names == ["w[2]", "U1[1]", "a"]
    expected_t = list(np.arange(0, 101, 7) * 0.01) + [1.0]  # t_0 .. every 7th .. and stop
    np.testing.assert_allclose(res.time, expected_t, atol=1e-12)
    np.testing.assert_allclose(res["U1[1]"], -2.0 * res["w[2]"], rtol=1e-12)
    assert np.all(res["a"] == 1.0)
    with pytest.raises(CosimError, match="in either FMU"):
        _run(fmus, record=["nothing"])
    with pytest.raises(KeyError, match="was not recorded"):
        res["w[1]"]


def test_save_and_load_npz_and_csv(fmus, tmp_path):
    res = _run(fmus, stop=0.3, step=0.01)
    for suffix in (".npz", ".csv"):
        path = res.save(tmp_path / f"out{suffix}")
        back = CosimResult.load(path)
        assert back.names == res.names
        np.testing.assert_array_equal(back.time, res.time)
        np.testing.assert_array_equal(back.values, res.values)  # %.17g round-trips exactly
        np.testing.assert_array_equal(back.group("U1"), res.group("U1"))
    assert CosimResult.load(tmp_path / "out.npz").info == json.loads(json.dumps(res.info))
    with pytest.raises(ValueError, match=".npz or .csv"):
        res.save(tmp_path / "out.txt")


def test_group_of_two_dimensional_names():
    names = [f"f[{i},{j}]" for i in (1, 2) for j in (1, 2, 3)] + ["g[1]", "g[3]"]
    res = CosimResult(time=[0.0, 1.0], names=names, values=np.arange(16.0).reshape(2, 8))
    grid = res.group("f")
    assert grid.shape == (2, 2, 3)
    assert grid[1, 1, 2] == res["f[2,3]"][1]
    with pytest.raises(ValueError, match=r"incomplete.*g\[2\]"):
        res.group("g")


# ----------------------------------------------------------------------------- state, progress, CLI
def test_state_restore_and_serialization_repeat_the_run_exactly(fmus):
    with CoSimulation(fmus["TinyPlant"], fmus["TinyController"], stop=1.0, step=0.01,
                      record_every=3, progress=False) as sim:
        sim.advance(until=0.3)
        saved = sim.get_state()
        blob = sim.serialize_state(saved)
        sim.advance()
        first = sim.result()
        sim.set_state(saved)
        assert sim.time == pytest.approx(0.3) and sim.result().time[-1] == pytest.approx(0.3)
        sim.advance()
        again = sim.result()
        sim.set_state(sim.deserialize_state(blob))
        sim.advance()
        third = sim.result()
        sim.free_state(saved)
    assert first.time[-1] == 1.0
    for other in (again, third):
        np.testing.assert_array_equal(other.time, first.time)
        np.testing.assert_array_equal(other.values, first.values)


def test_progress_bar_only_when_asked(fmus, capfd):
    _run(fmus, stop=0.1, step=0.01, progress=False)
    assert capfd.readouterr().err == ""
    _run(fmus, stop=0.1, step=0.01, progress=True)
    err = capfd.readouterr().err
    assert "100.0%" in err and "real time" in err


def test_command_line(fmus, tmp_path):
    out = tmp_path / "res.csv"
    cmd = [sys.executable, "-m", "cosim.master", str(fmus["TinyPlant"]), str(fmus["TinyController"]),
           "--stop", "0.5", "--step", "0.01", "--set", "plant.a=2", "--set", "controller.k=3",
           "--out", str(out)]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""  # no progress bar when stderr is not a terminal
    res = CosimResult.load(out)
    np.testing.assert_allclose(res["w[1]"], _gs_ratio(2.0, 3.0, 0.01) ** np.arange(51), rtol=1e-12)
    bad = subprocess.run(cmd[:5] + ["--stop", "0.1", "--step", "0.01", "--set", "plant.b=1"],
                         cwd=REPO, capture_output=True, text=True, stdin=subprocess.DEVNULL)
    assert bad.returncode == 1 and "has no variable named b" in bad.stderr


# ----------------------------------------------------------------------------- describe
def test_describe_collapses_indexed_names(fmus):
    text = describe(fmus["TinyPlant"])
    assert "| name | causality | variability | type | start | description |" in text
    assert "| `U1[1..2]` | input | continuous | Real | 0 | input u of channel 1..2, 1/s |" in text
    assert "| `w[1..2]` | output |" in text and "`energy`" in text
    assert collapse_names(["U1[1]", "U1[2]", "e", "f[1,1]", "f[1,2]", "f[2,1]", "f[2,2]"]) == \
        ["U1[1..2]", "e", "f[1..2,1..2]"]
    doc = "# T\n<!-- BEGIN GENERATED INTERFACES (cmd) -->\nold\n<!-- END GENERATED INTERFACES -->\nrest\n"
    once = update_between_markers(doc, text)
    assert "old" not in once and text in once and once.endswith("rest\n")
    assert update_between_markers(once, text) == once


# ----------------------------------------------------------------------------- build_fmus
def test_patch_adds_initial_unknowns():
    xml = b"""<?xml version="1.0"?><fmiModelDescription fmiVersion="2.0"><ModelVariables>
      <ScalarVariable name="p" causality="parameter" variability="fixed" initial="exact"><Real start="1"/></ScalarVariable>
      <ScalarVariable name="y1" causality="output" variability="continuous" initial="exact"><Real start="0"/></ScalarVariable>
      <ScalarVariable name="y2" causality="output" variability="continuous" initial="calculated"><Real/></ScalarVariable>
      <ScalarVariable name="c" causality="calculatedParameter" variability="fixed" initial="approx"><Real start="0"/></ScalarVariable>
      <ScalarVariable name="y3" causality="output" variability="continuous" initial="approx"><Real start="0"/></ScalarVariable>
      </ModelVariables><ModelStructure><Outputs><Unknown index="2"/><Unknown index="3"/><Unknown index="5"/>
      </Outputs></ModelStructure></fmiModelDescription>"""
    from xml.etree import ElementTree as ET

    root = ET.fromstring(build_fmus.patch_model_description(xml))
    assert [u.get("index") for u in root.find("ModelStructure/InitialUnknowns")] == ["3", "4", "5"]
    assert [u.get("index") for u in root.find("ModelStructure/Outputs")] == ["2", "3", "5"]


def test_build_fmu_validates_and_skips_unchanged_inputs(tmp_path, capsys):
    from fmpy.validation import validate_fmu

    script = tmp_path / "src" / "tiny_plant_copy.py"
    script.parent.mkdir()
    script.write_text((SLAVES / "tiny_plant.py").read_text().replace("class TinyPlant(", "class TinyPlantCopy("))
    out = tmp_path / "dist"
    path, built = build_fmus.build_fmu(script, out, name="TinyPlantCopy", stations=5, packages=())
    assert built and path == out / "TinyPlantCopy.fmu" and validate_fmu(str(path)) == []
    with zipfile.ZipFile(path) as zf:
        assert json.loads(zf.read("resources/build_config.json")) == {"stations": 5, "field_rows": 5}
        assert "resources/tiny_plant_copy.py" in zf.namelist()
    assert "built:" in capsys.readouterr().out
    # without the patch (pythonfmu's own modelDescription has no InitialUnknowns) it does not validate
    unpatched = tmp_path / "unpatched.fmu"
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(unpatched, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = re.sub(rb"\s*<InitialUnknowns>.*?</InitialUnknowns>", b"", data, flags=re.S)
            dst.writestr(item, data)
    assert any("InitialUnknowns" in p for p in validate_fmu(str(unpatched)))
    assert build_fmus.build_fmu(script, out, name="TinyPlantCopy", stations=5, packages=()) == (path, False)
    assert "up to date" in capsys.readouterr().out
    assert build_fmus.build_fmu(script, out, name="TinyPlantCopy", stations=7, packages=())[1]
    script.write_text(script.read_text() + "\n# changed\n")
    assert build_fmus.build_fmu(script, out, name="TinyPlantCopy", stations=7, packages=())[1]
    assert build_fmus.build_fmu(script, out, name="TinyPlantCopy", stations=7, packages=(),
                                force=True)[1]
    with pytest.raises(build_fmus.BuildError, match="expected Wrong"):
        build_fmus.build_fmu(script, out, name="Wrong", packages=())


def test_build_fmu_rejects_imports_unavailable_at_run_time(tmp_path):
    script = tmp_path / "needs_mpl.py"
    script.write_text((SLAVES / "tiny_mismatch.py").read_text().replace(
        "from __future__ import annotations", "from __future__ import annotations\nimport matplotlib"))
    with pytest.raises(build_fmus.BuildError, match=r"cannot rely on[^\n]*\n  needs_mpl.py:\d+: matplotlib"):
        build_fmus.build_fmu(script, tmp_path / "out", name="TinyMismatch", packages=())
    assert not (tmp_path / "out" / "TinyMismatch.fmu").exists()
    optional = tmp_path / "optional.py"
    optional.write_text("try:\n    import numba\nexcept ImportError:\n    numba = None\n"
                        "import numpy, os.path\nfrom . import sibling\nfrom cosim import master\n")
    assert build_fmus.foreign_imports([optional], {"numpy"}) == ["optional.py:7: cosim"]


# ----------------------------------------------------------------------------- the project's FMUs
_SCRIPTS = {spec.name: spec.script for spec in build_fmus.FMUS}


def test_project_fmus_build_validate_connect_by_name_and_skip_rebuild(project_fmus, capsys):
    """The session's FMUs (built once by conftest.project_fmus): valid, connected by name, and
    a second build into their folder is skipped."""
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    fmus = dict(project_fmus)
    out = fmus["ElasticPlate"].parent
    assert set(fmus) == {"ElasticPlate", "PlateController"}
    bundles = {}
    for name, path in fmus.items():
        assert path == out / f"{name}.fmu"
        assert validate_fmu(str(path)) == [], name
        md = read_model_description(str(path))
        assert md.coSimulation.modelIdentifier == name
        assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
        with zipfile.ZipFile(path) as zf:
            files = zf.namelist()
            assert json.loads(zf.read("resources/build_config.json")) == {"stations": 37, "field_rows": 5}
            assert f"resources/{_SCRIPTS[name].name}" in files
            assert not any("__pycache__" in f or f.endswith(".pyc") for f in files)
            bundles[name] = {f: zf.read(f) for f in files
                             if f.startswith(("resources/fmu_common/", "resources/fmu_plate/",
                                              "resources/fmu_controller/"))}
        assert "resources/fmu_plate/__init__.py" in bundles[name]
        assert "resources/fmu_controller/__init__.py" in bundles[name]
    # identical bundled packages in both FMUs (they share sys.modules in one process)
    assert bundles["ElasticPlate"] == bundles["PlateController"]
    # the names are a contract: every input of each FMU has an output of that name in the other
    sim = CoSimulation(fmus["ElasticPlate"], fmus["PlateController"], progress=False,
                       controller_start_values={"control_enabled": False, "delta1": 2.0})
    to_controller = sim._links["plant"]["Real"]
    to_plant = sim._links["controller"]["Real"]
    # nine free-edge and six actuated-edge families (fmu_common.contract)
    assert len(to_controller) == 15 * 37 and {"w[1]", "beta_x[37]", "alpha_t[5]", "act_w_t[1]",
                                              "act_beta_t[37]"} <= set(to_controller)
    assert sorted(to_plant) == sorted(f"U{i}[{j}]" for i in (1, 2, 3) for j in range(1, 38))
    capsys.readouterr()
    assert build_fmus.build(out) == fmus
    assert capsys.readouterr().out.count("up to date") == 2


def test_fmu_initialization_warnings_reach_the_user(project_fmus):
    """The controller warns when delta exceeds what its design assigns (fmu_controller/assigned_rates.py);
    the master passes that on as an FmuWarning and keeps it in ``info``."""
    from cosim.master import FmuWarning

    cheap = {"N": 1, "kernel_dx": 0.04}
    with pytest.warns(FmuWarning, match="exceeds what the collocated design assigns"):
        res = run_cosimulation(project_fmus["ElasticPlate"], project_fmus["PlateController"], stop=0.002,
                               step=1e-3, record=["plant.energy"], progress=False, controller_start_values=cheap)
    assert res.info["init_warnings"]["plant"] == [] and len(res.info["init_warnings"]["controller"]) == 1
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", FmuWarning)   # within the cap: nothing to say
        res = run_cosimulation(project_fmus["ElasticPlate"], project_fmus["PlateController"], stop=0.002,
                               step=1e-3, record=["plant.energy"], progress=False,
                               controller_start_values={**cheap, "delta1": 1.0, "delta2": 1.0, "delta3": 1.0})
    assert res.info["init_warnings"]["controller"] == []
