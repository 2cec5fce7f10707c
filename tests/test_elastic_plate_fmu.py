"""FMU-level tests of ElasticPlate (built with pythonfmu 0.7, driven by fmpy 0.3.32).

The FMI mechanics are tested on a small grid (``nx = 2``, quadratic, one element
per station interval) set through the grid parameters, which keeps
initialization in the 0.1 s range; the fresh-process test uses the defaults.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fmu_logging  # noqa: E402
from fmu_instance import FmuInstance  # noqa: E402
from fmu_common.contract import ACTUATED_EDGE_MEASUREMENTS, EDGE_MEASUREMENTS  # noqa: E402
from fmu_plate.initial import IC_FILTER_CUTOFF  # noqa: E402
from fmu_common.parameters import PlateParameters  # noqa: E402
from fmu_plate.plate2d import PlateGrid, PlateModel  # noqa: E402

NS = 37
NXF = 5
SMALL = {"nx": 2, "x_order": 2, "ny_per_station": 1}
EDGE = EDGE_MEASUREMENTS
ACT = ACTUATED_EDGE_MEASUREMENTS


@pytest.fixture(scope="module")
def fmu_path(project_fmus) -> Path:
    return project_fmus["ElasticPlate"]      # built once per session (conftest), Ns = 37, Nxf = 5


@pytest.fixture(scope="module")
def unzipped(fmu_path, tmp_path_factory):
    return extract(str(fmu_path), unzipdir=str(tmp_path_factory.mktemp("plate_unzip")))


@pytest.fixture(scope="module")
def md(fmu_path):
    return read_model_description(str(fmu_path))


LOG = fmu_logging.LOG


class Plate(FmuInstance):
    """One fmpy instance of the ElasticPlate FMU (the test grid ``SMALL`` unless overridden)."""

    def __init__(self, md, unzipped: str, name: str, start: dict | None = None, init: bool = True):
        super().__init__(md, unzipped, name, dict(SMALL, **(start or {})), init)
        self.messages = self.log

    def set_inputs(self, U1, U2, U3) -> None:
        names = [f"U{k}[{j}]" for k in (1, 2, 3) for j in range(1, NS + 1)]
        self.fmu.setReal(self.vrs(names), list(np.concatenate([U1, U2, U3])))

    def edge(self) -> np.ndarray:
        return np.array(self.fmu.getReal(self.vrs(f"{n}[{j}]" for n in EDGE for j in range(1, NS + 1))))

    def actuated(self) -> np.ndarray:
        """act_*[j] as an array (6, Ns)."""
        names = [f"{n}[{j}]" for n in ACT for j in range(1, NS + 1)]
        return np.array(self.fmu.getReal(self.vrs(names))).reshape(len(ACT), NS)

    def outputs(self) -> np.ndarray:
        names = [f"{n}[{j}]" for n in EDGE + ACT for j in range(1, NS + 1)] + ["energy", "energy_physical"]
        names += [f"{f}_field[{i},{j}]" for f in ("w", "alpha", "beta") for i in range(1, NXF + 1)
                  for j in range(1, NS + 1)]
        return np.array(self.fmu.getReal(self.vrs(names)))



def loads(i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Deterministic, varying boundary loads for step i."""
    y = np.linspace(0.0, 1.0, NS)
    return 0.01 * np.sin(3 * y + 0.1 * i), 0.02 * np.cos(y - 0.05 * i), 0.005 * np.ones(NS) * (i % 3)


# --------------------------------------------------------------------------- the model description
def test_validate_fmu_reports_no_problem(fmu_path):
    assert validate_fmu(str(fmu_path)) == []


def test_variables_follow_the_contract(fmu_path, md):
    by_name = {v.name: v for v in md.modelVariables}
    for fam in ("U1", "U2", "U3"):
        for j in range(1, NS + 1):
            v = by_name[f"{fam}[{j}]"]
            assert (v.causality, v.variability, float(v.start)) == ("input", "continuous", 0.0)
    for name in [f"{n}[{j}]" for n in EDGE for j in range(1, NS + 1)] + ["energy", "energy_physical"] + [
        f"{f}_field[{i},{j}]" for f in ("w", "alpha", "beta") for i in range(1, NXF + 1) for j in range(1, NS + 1)
    ]:
        assert by_name[name].causality == "output"
    paper = {"eps": 3.0, "mu1": 1.8, "mu2": 0.2, "a": 0.2, "theta": 0.057, "xi": 0.2, "L": 9.0,
             "damping": 0.0, "ic_scale": 1.0}
    for name, value in paper.items():
        v = by_name[name]
        assert (v.causality, v.variability, v.type) == ("parameter", "fixed", "Real")
        assert float(v.start) == value
    for name in ("nx", "x_order", "ny_per_station"):
        assert (by_name[name].causality, by_name[name].type) == ("parameter", "Integer")
    for name, start in (("ic_smooth", "false"), ("ic_filter", "true")):  # the grid-resolved state by default
        v = by_name[name]
        assert (v.causality, v.variability, v.initial, v.type, v.start) == ("parameter", "fixed", "exact",
                                                                             "Boolean", start)
    assert md.coSimulation.modelIdentifier == "ElasticPlate"
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    # every ScalarVariable declares causality, variability and, except the inputs (FMI 2.0
    # allows none there, docs/hosts.md section 5), initial, and says what it is
    with zipfile.ZipFile(fmu_path) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    for sv in root.iter("ScalarVariable"):
        assert {"causality", "variability"} <= set(sv.attrib), sv.get("name")
        assert ("initial" in sv.attrib) == (sv.get("causality") != "input"), sv.get("name")
        desc = sv.get("description", "")
        assert ("(" in desc or "[" in desc) and len(desc) > 20, sv.get("name")  # meaning plus units


# --------------------------------------------------------------------------- running it
@pytest.mark.slow
def test_simulate_fmu_in_a_fresh_process(fmu_path, tmp_path):
    """Default parameters and grid, a working directory that holds only the FMU."""
    work = tmp_path / "run"
    work.mkdir()
    shutil.copy2(fmu_path, work / "ElasticPlate.fmu")
    script = textwrap.dedent("""
        import json, shutil, sys
        from fmpy import extract, simulate_fmu
        unzipped = extract("ElasticPlate.fmu")
        r = simulate_fmu(unzipped, stop_time=0.05, step_size=1e-3, output_interval=1e-3,
                         output=["w[10]", "beta_x[10]", "energy_physical"])
        mods = {m: getattr(sys.modules[m], "__file__", "") for m in ("fmu_plate", "elastic_plate_fmu")}
        print(json.dumps({"t": r["time"].tolist(), "w": r["w[10]"].tolist(), "bx": r["beta_x[10]"].tolist(),
                          "e": r["energy_physical"].tolist(), "mods": mods, "unzipped": str(unzipped)}))
        shutil.rmtree(unzipped, ignore_errors=True)
    """)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run([sys.executable, "-c", script], cwd=work, env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert sorted(os.listdir(work)) == ["ElasticPlate.fmu"]
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    assert len(res["t"]) == 51 and res["t"][-1] == pytest.approx(0.05)
    for path in res["mods"].values():  # the FMU's bundled code ran, not a source tree or an installed copy
        assert Path(path).resolve().is_relative_to(Path(res["unzipped"]).resolve() / "resources"), path
    # w at (0, L/4) from the default state, the paper's filtered to what the grid resolves
    # (docs/plate_initial_state.md, sections 5 and 9), as the in-process model gives it; the raw paper
    # state has 0.01 (sin(pi/4) + sin(pi/2) + sin(3 pi/4)) there, and the filter moves it by 4.1 %
    model = PlateModel(PlateParameters(), PlateGrid(stations=NS))
    w0 = model.edge_output_arrays(model.initial_state())[0][EDGE_MEASUREMENTS.index("w"), 9]
    assert res["w"][0] == pytest.approx(w0, rel=1e-12)
    assert w0 == pytest.approx(0.01 * (1 + math.sqrt(2)), rel=0.05)  # the paper's state, filtered
    assert np.all(np.isfinite(res["w"])) and np.all(np.isfinite(res["bx"]))
    assert np.ptp(res["e"]) < 1e-3 * res["e"][0]


def test_energy_physical_conserved_through_the_fmu(md, unzipped):
    plate = Plate(md, unzipped, "conservative", {"theta": 0.0, "xi": 0.0})
    vr = plate.vrs(["energy_physical", "energy"])
    e0, omega0 = plate.fmu.getReal(vr)
    drift = 0.0
    for second in range(10):
        for _ in range(1000):
            plate.step(1e-3)
        e, omega = plate.fmu.getReal(vr)
        drift = max(drift, abs(e / e0 - 1.0))
    plate.free()
    assert drift < 1e-6  # 10 s, U = 0, theta = xi = damping = 0
    assert omega != pytest.approx(omega0, rel=1e-3)  # Omega_a is a norm, not the conserved energy


def test_fmu_state_rollback_replays_identically(md, unzipped):
    plate = Plate(md, unzipped, "rollback", {"theta": 0.3})
    for i in range(10):
        plate.set_inputs(*loads(i))
        plate.step()

    def run():
        outs = []
        for i in range(10, 30):
            plate.set_inputs(*loads(i))
            plate.step()
            outs.append(plate.outputs())
        return np.array(outs)

    first, second, third = plate.replays(run)
    plate.free()
    assert np.abs(first).max() > 0.0
    np.testing.assert_array_equal(second, first)
    np.testing.assert_array_equal(third, first)


def test_two_instances_in_one_process_do_not_interfere(md, unzipped):
    a = Plate(md, unzipped, "a")
    b = Plate(md, unzipped, "b", {"xi": 0.0, "ic_scale": 0.5})
    out_a, out_b = [], []
    for i in range(20):
        a.set_inputs(*loads(i))
        b.set_inputs(*(-u for u in loads(i)))
        a.step()
        b.step()
        out_a.append(a.outputs())
        out_b.append(b.outputs())
    a.free()
    b.free()
    c = Plate(md, unzipped, "c")  # a alone, afterwards
    out_c = []
    for i in range(20):
        c.set_inputs(*loads(i))
        c.step()
        out_c.append(c.outputs())
    c.free()
    np.testing.assert_array_equal(np.array(out_a), np.array(out_c))
    assert np.abs(np.array(out_a) - np.array(out_b)).max() > 1e-3


# --------------------------------------------------------------------------- bad input
def test_nan_input_discards_the_step_and_keeps_the_state(md, unzipped):
    plate = Plate(md, unzipped, "nan")
    twin = Plate(md, unzipped, "twin")
    for p in (plate, twin):
        p.set_inputs(*loads(0))
        p.step()
    before = plate.outputs()
    U1, U2, U3 = loads(1)
    U2 = U2.copy()
    U2[4] = np.nan
    plate.set_inputs(U1, U2, U3)
    with pytest.raises(FMICallException) as err:
        plate.fmu.doStep(plate.t, 1e-3)
    assert err.value.status == 2  # fmi2Discard
    assert any("U2[5]" in m and "not finite" in m for _, m in plate.messages), plate.messages
    np.testing.assert_array_equal(plate.outputs(), before)
    plate.set_inputs(*loads(1))  # a finite retry from the same time continues the run
    twin.set_inputs(*loads(1))
    plate.step()
    twin.step()
    np.testing.assert_array_equal(plate.outputs(), twin.outputs())
    U1 = U1.copy()
    U1[0] = np.inf
    plate.set_inputs(U1, *loads(2)[1:])
    with pytest.raises(FMICallException):
        plate.fmu.doStep(plate.t, 1e-3)
    plate.free()
    twin.free()


_BAD_PARAMETER_CHILD = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
from test_elastic_plate_fmu import LOG, Plate
from cosim.extraction import extracted_until_exit
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
md = read_model_description(sys.argv[2])
unzipped = extracted_until_exit(sys.argv[2])
out = {}
for name, value in json.loads(sys.argv[3]):
    plate = Plate(md, unzipped, "bad_" + name, {name: value}, init=False)
    try:
        plate.initialize()
        out[name] = None
    except FMICallException as exc:
        out[name] = [exc.status, " ".join(m for _, m in LOG["bad_" + name])]
    plate.fmu.freeInstance()  # after a refused initialization (docs/fmi_hardening.md, "Crash at exit")
print(json.dumps(out))
"""


def test_bad_parameter_fails_initialization_naming_it(fmu_path):
    cases = [("eps", -1.0), ("mu1", 5.0), ("damping", -0.1), ("nx", 0), ("ic_scale", float("inf"))]
    proc = subprocess.run([sys.executable, "-c", _BAD_PARAMETER_CHILD, str(Path(__file__).parent), str(fmu_path),
                           json.dumps(cases)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    expected_words = {"eps": ["eps"], "mu1": ["eps", "mu1"], "damping": ["damping"], "nx": ["nx"],
                      "ic_scale": ["ic_scale"]}
    for name, words in expected_words.items():
        assert out[name] is not None, f"{name}: initialization did not fail"
        status, text = out[name]
        # fmi2Error, not fmi2Fatal: refused at initialization, or (nx beyond its bounds) when set
        assert status == 3 and ("initialization failed" in text or "is outside" in text), text
        for word in words:
            assert f"{word}=" in text or f"{word} =" in text, text


def test_blow_up_is_reported_and_the_state_kept(md, unzipped):
    plate = Plate(md, unzipped, "blowup")
    before = plate.outputs()
    plate.set_inputs(np.full(NS, 1e300), np.zeros(NS), np.zeros(NS))
    with pytest.raises(FMICallException) as err:
        plate.fmu.doStep(0.0, 1e-3)
    assert err.value.status == 2
    assert any("blew up" in m for _, m in plate.messages), plate.messages
    after = plate.outputs()
    plate.free()
    np.testing.assert_array_equal(after, before)
    assert np.all(np.isfinite(after))


# --------------------------------------------------------------------------- actuated edge, initial state (issue 11)
def test_actuated_edge_outputs_follow_the_contract(md):
    """act_*[j] are outputs registered right after the free-edge ones, with units."""
    order = [v.name for v in md.modelVariables]
    names = [f"{n}[{j}]" for n in ACT for j in range(1, NS + 1)]
    first = order.index(names[0])
    assert order[first - 1] == f"{EDGE[-1]}[{NS}]" and order[first : first + len(names)] == names
    by_name = {v.name: v for v in md.modelVariables}
    for name in names:
        v = by_name[name]
        assert (v.causality, v.variability, v.initial, v.type) == ("output", "continuous", "calculated", "Real")
        assert "actuated edge (1, y_j)" in v.description and v.description.count("(") >= 2


def test_actuated_edge_outputs_equal_the_model(md, unzipped):
    """Through the FMU, with loads: act_* equal PlateModel's, and the field row at x = 1."""
    plate = Plate(md, unzipped, "actuated", {"theta": 0.3})
    model = PlateModel(PlateParameters().replace(theta=0.3), PlateGrid(stations=NS, **SMALL))
    state = model.initial_state()
    first = plate.actuated()  # before any step: the initial state
    np.testing.assert_allclose(first, model.actuated_edge_output_array(state), rtol=0, atol=1e-12)
    for i in range(5):
        plate.set_inputs(*loads(i))
        plate.step()
        state = model.step(state, 1e-3, *loads(i))
    act = plate.actuated()
    np.testing.assert_allclose(act, model.actuated_edge_output_array(state), rtol=0, atol=1e-12)
    fields = np.array(plate.fmu.getReal(plate.vrs(f"{f}_field[{NXF},{j}]" for f in ("w", "alpha", "beta")
                                                  for j in range(1, NS + 1)))).reshape(3, NS)
    np.testing.assert_allclose(act[[0, 2, 4]], fields, rtol=0, atol=1e-12)  # x_Nxf = 1
    assert np.abs(act - first).max() > 1e-4  # the loads moved the edge
    plate.free()


def test_ic_smooth_and_ic_filter_select_the_initial_state(md, unzipped):
    grid = PlateGrid(stations=NS, **SMALL)
    model = PlateModel(PlateParameters(), grid)
    cases = {
        "paper": ({"ic_filter": False}, model.initial_state(ic_filter=None)),
        "smooth": ({"ic_smooth": True, "ic_scale": 2.0}, model.initial_state(2.0, smooth=True)),
        "filtered": ({}, model.initial_state(ic_filter=IC_FILTER_CUTOFF)),  # the default
    }
    energies = {}
    for label, (start, state) in cases.items():
        plate = Plate(md, unzipped, "ic_" + label, start)
        e = plate.fmu.getReal(plate.vrs(["energy", "energy_physical"]))
        np.testing.assert_allclose(e, model.energies(state), rtol=1e-12, atol=0)
        np.testing.assert_allclose(plate.actuated(), model.actuated_edge_output_array(state), rtol=0, atol=1e-12)
        energies[label] = e[1]
        plate.free()
    smooth_unit = model.physical_energy(model.initial_state(smooth=True))
    np.testing.assert_allclose(energies["smooth"], 4.0 * smooth_unit, rtol=1e-12, atol=0)  # ic_scale^2
    assert abs(energies["smooth"] / energies["paper"] - 1.0) > 0.1
    assert energies["filtered"] < energies["paper"]  # the filter removes energy, and only a little
    assert energies["filtered"] > 0.9 * energies["paper"]


def test_x_splines_runs_the_spline_plate(md, unzipped):
    """x_splines = true: the FMU steps PlateGrid(x_basis="spline") (docs/model.md section 8), its
    edge outputs and energies are that model's, and a state of the Lagrange plate is refused."""
    grid = PlateGrid(nx=6, x_order=3, ny_per_station=SMALL["ny_per_station"], stations=NS, x_basis="spline")
    model = PlateModel(PlateParameters(), grid)
    state = model.initial_state()
    plate = Plate(md, unzipped, "splines", {"x_splines": True, "nx": 6, "x_order": 3})
    for i in range(3):
        plate.set_inputs(*loads(i))
        plate.step()
        state = model.step(state, 1e-3, *loads(i))
    np.testing.assert_allclose(plate.actuated(), model.actuated_edge_output_array(state), rtol=0, atol=1e-12)
    np.testing.assert_allclose(plate.edge(), model.edge_output_array(state).ravel(), rtol=0, atol=1e-12)
    e = plate.fmu.getReal(plate.vrs(["energy", "energy_physical"]))
    np.testing.assert_allclose(e, model.energies(state), rtol=1e-12, atol=0)
    blob = plate.fmu.serializeFMUstate(plate.fmu.getFMUstate())
    plate.free()
    lagrange = Plate(md, unzipped, "lagrange", {"nx": 6, "x_order": 3})
    with pytest.raises(Exception):
        lagrange.fmu.setFMUstate(lagrange.fmu.deSerializeFMUstate(blob))
    lagrange.free()
