"""The PlateController FMU from the outside: contract, equivalence, state, bad input (issue 5)."""
from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from cosim.extraction import extracted
from fmu_controller.controller import MEASUREMENTS, ControllerSettings, PlateControllerCore
from verification.modal_sim import RiemannPlant, paper_initial_state
from fmu_controller.projection import StationTransform
from fmu_controller.riemann import RiemannModel
from fmu_common import PlateParameters
from fmu_instance import FmuInstance

NS = 37
# a cheap design so that cold kernel caches stay fast in CI
FAST = {"N": 2, "observer_nx": 20, "kernel_dx": 0.04}


@pytest.fixture(scope="module")
def ctrl(project_fmus):
    path = project_fmus["PlateController"]
    md = read_model_description(str(path))
    with extracted(path) as unzip:
        yield path, md, unzip


class Instance(FmuInstance):
    """A PlateController instance through fmpy, with value references by family."""

    def __init__(self, ctrl, name: str, start: dict | None = None, callbacks=None):
        path, md, unzipped = ctrl
        super().__init__(md, unzipped, name, start)
        self.slave = self.fmu
        self.vin = self.vrs(f"{m}[{j + 1}]" for m in MEASUREMENTS for j in range(NS))
        self.vout = self.vrs(f"U{c}[{j + 1}]" for c in (1, 2, 3) for j in range(NS))

    def set(self, meas: np.ndarray) -> None:
        self.slave.setReal(self.vin, list(np.asarray(meas, float).ravel()))

    def loads(self) -> np.ndarray:
        return np.array(self.slave.getReal(self.vout)).reshape(3, NS)



def _modal_measurements(steps: int, dt: float = 1e-3) -> list[np.ndarray]:
    """Station values (15, Ns) of the modal plant at both edges (open loop, paper's initial state)."""
    p = PlateParameters()
    tr = StationTransform(NS, p.L, 3)
    plants = [RiemannPlant(RiemannModel(p, n), nx=60, input="physical") for n in range(4)]
    states = [paper_initial_state(pl.model, 60) for pl in plants]
    field = [m.removeprefix("act_") for m in MEASUREMENTS]
    node = [-1 if m.startswith("act_") else 0 for m in MEASUREMENTS]     # x = 1 or x = 0
    sine = np.array([not f.startswith("beta") for f in field])
    out = []
    for _ in range(steps + 1):
        vals = np.zeros((len(MEASUREMENTS), 4))
        for n, (pl, s) in enumerate(zip(plants, states)):
            f = pl.to_fields(s, np.zeros(3))
            vals[:, n] = [getattr(f, m)[i] for m, i in zip(field, node)]
        vals[sine, 0] = 0.0  # w, alpha have no n = 0 part in the plate
        rows = np.where(sine[:, None], tr.synthesize_sine(vals), tr.synthesize_cosine(vals))
        out.append(rows)
        states = [pl.step(s, np.zeros(3), dt) for pl, s in zip(plants, states)]
    return out


def test_validate_fmu_reports_no_problem(project_fmus):
    assert validate_fmu(str(project_fmus["PlateController"])) == []


def test_interface_matches_the_plant_by_name(ctrl, project_fmus):
    _, md, _ = ctrl
    plant = read_model_description(str(project_fmus["ElasticPlate"]))
    c_in = {v.name for v in md.modelVariables if v.causality == "input"}
    c_out = {v.name for v in md.modelVariables if v.causality == "output"}
    p_in = {v.name for v in plant.modelVariables if v.causality == "input"}
    p_out = {v.name for v in plant.modelVariables if v.causality == "output"}
    assert c_in == {f"{m}[{j}]" for m in MEASUREMENTS for j in range(1, NS + 1)}
    assert c_in <= p_out and p_in <= c_out
    assert {f"U{c}[{j}]" for c in (1, 2, 3) for j in range(1, NS + 1)} == p_in
    params = {v.name: v for v in md.modelVariables if v.causality == "parameter"}
    for name in ("eps", "mu1", "mu2", "a", "theta", "xi", "L", "N", "delta1", "delta2", "delta3",
                 "l1", "l2", "l3", "control_enabled", "collocated"):
        assert name in params and params[name].description
    assert int(params["N"].start) == 3 and float(params["delta1"].start) == 5.0 and float(params["l3"].start) == 5.0
    assert params["control_enabled"].type == "Boolean" and params["collocated"].type == "Boolean"
    assert params["collocated"].start in (True, "true")          # the robust design is the default
    for m in MEASUREMENTS[9:]:
        assert m.startswith("act_") and f"{m}[1]" in c_in
    for v in md.modelVariables:
        assert v.causality and v.variability and v.description, v.name


@pytest.mark.parametrize("collocated", [True, False], ids=["collocated", "paper"])
def test_fmu_equals_the_in_process_controller(ctrl, collocated):
    """Fed the modal plant's station values step by step, the FMU reproduces the core to 1e-9."""
    samples = _modal_measurements(150)
    start = {**FAST, "delta1": 2.0, "delta2": 2.0, "delta3": 2.0, "l1": 20.0, "l2": 20.0, "l3": 20.0,
             "collocated": collocated}
    fmu = Instance(ctrl, f"equiv-{collocated}", start)
    core = PlateControllerCore(ControllerSettings(N=2, observer_nx=20, kernel_dx=0.04, delta=(2, 2, 2),
                                                  l=(20, 20, 20), collocated=collocated), dt=1e-3)
    try:
        fmu.set(samples[0])
        ref = core.start(samples[0])
        np.testing.assert_allclose(fmu.loads(), ref, rtol=0, atol=1e-9)
        scale = 0.0
        for m in samples[1:]:
            fmu.set(m)
            fmu.step()
            ref = core.step(m)
            np.testing.assert_allclose(fmu.loads(), ref, rtol=0, atol=1e-9)
            scale = max(scale, np.abs(ref).max())
        assert scale > 1e-4  # the comparison is not between zeros
    finally:
        fmu.free()


def test_zero_measurements_give_zero_outputs(ctrl):
    fmu = Instance(ctrl, "zero", FAST)
    try:
        fmu.set(np.zeros((len(MEASUREMENTS), NS)))
        assert np.all(fmu.loads() == 0.0)
        for _ in range(10):
            fmu.step()
            assert np.all(fmu.loads() == 0.0)
    finally:
        fmu.free()


def test_state_rollback_is_exact(ctrl):
    samples = _modal_measurements(40)
    fmu = Instance(ctrl, "state", FAST)
    try:
        fmu.set(samples[0])
        fmu.loads()
        for m in samples[1:10]:
            fmu.set(m)
            fmu.step()

        def run():
            out = []
            for m in samples[10:]:
                fmu.set(m)
                fmu.step()
                out.append(fmu.loads())
            return np.array(out)

        first, again, from_bytes = fmu.replays(run)
        assert np.abs(first).max() > 0.0
        assert np.array_equal(first, again) and np.array_equal(first, from_bytes)
    finally:
        fmu.free()


def test_two_instances_with_different_deltas(ctrl):
    """Each instance equals its own in-process core (no shared module state, pythonfmu issue 228)."""
    samples = _modal_measurements(30)
    a = Instance(ctrl, "a", {**FAST, "delta1": 1.0, "delta2": 1.0, "delta3": 1.0})
    b = Instance(ctrl, "b", {**FAST, "delta1": 4.0, "delta2": 4.0, "delta3": 4.0})
    ca = PlateControllerCore(ControllerSettings(N=2, observer_nx=20, kernel_dx=0.04, delta=(1, 1, 1)), 1e-3)
    cb = PlateControllerCore(ControllerSettings(N=2, observer_nx=20, kernel_dx=0.04, delta=(4, 4, 4)), 1e-3)
    try:
        for inst in (a, b):
            inst.set(samples[0])
            inst.loads()  # the first sample is the one the outputs were first evaluated at
        ra, rb = ca.start(samples[0]), cb.start(samples[0])
        for m in samples[1:]:
            for inst in (a, b):
                inst.set(m)
                inst.step()
            ra, rb = ca.step(m), cb.step(m)
        np.testing.assert_allclose(a.loads(), ra, rtol=0, atol=1e-9)
        np.testing.assert_allclose(b.loads(), rb, rtol=0, atol=1e-9)
        assert np.abs(a.loads() - b.loads()).max() > 1e-3 * np.abs(b.loads()).max()
    finally:
        a.free()
        b.free()


@pytest.mark.parametrize("name", ["w_t", "act_alpha_t"])
def test_nan_measurement_fails_the_step_with_a_logged_message(ctrl, name):
    import fmu_logging

    fmu = Instance(ctrl, f"nan-{name}", FAST, callbacks=fmu_logging.callbacks())
    try:
        fmu.set(np.zeros((len(MEASUREMENTS), NS)))
        fmu.loads()
        before = fmu.slave.getFMUstate()
        bad = np.zeros((len(MEASUREMENTS), NS))
        bad[MEASUREMENTS.index(name), 4] = np.nan
        fmu.set(bad)
        with pytest.raises(Exception) as err:
            fmu.slave.doStep(0.0, 1e-3)
        msg = str(err.value)
        assert "fmi2Discard" in msg or "fmi2Error" in msg or "status" in msg.lower()
        logged = " | ".join(m for _, m in fmu_logging.LOG.get(f"nan-{name}", []))
        assert f"{name}[5] = nan is not finite" in logged, logged
        # the state did not change: after a rollback-free retry with good data it matches a fresh run
        fmu.set(np.zeros((len(MEASUREMENTS), NS)))
        fmu.slave.setFMUstate(before)
        fmu.slave.doStep(0.0, 1e-3)
        assert np.all(fmu.loads() == 0.0)
        fmu.slave.freeFMUstate(before)
    finally:
        fmu.free()


_BAD_CHILD = textwrap.dedent("""
    import sys
    from cosim.extraction import extracted_until_exit
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave
    path, name, value = sys.argv[1], sys.argv[2], float(sys.argv[3])
    md = read_model_description(path)
    vr = {v.name: v for v in md.modelVariables}
    log = []
    def logger(env, inst, status, cat, msg):
        log.append(msg.decode() if isinstance(msg, bytes) else str(msg))
    s = FMU2Slave(guid=md.guid, unzipDirectory=extracted_until_exit(path), modelIdentifier="PlateController",
                  instanceName="bad", fmiCallLogger=None)
    s.instantiate(loggingOn=True)
    s.setupExperiment(startTime=0.0)
    v = vr[name]
    if v.type == "Integer":
        s.setInteger([v.valueReference], [int(value)])
    else:
        s.setReal([v.valueReference], [value])
    s.enterInitializationMode()
    try:
        s.exitInitializationMode()
    except Exception as exc:
        print("FAILED", exc, "status", getattr(exc, "status", None))
        s.freeInstance()  # after a refused initialization: must not crash (docs/fmi_hardening.md)
        sys.exit(0)
    print("INITIALIZED")
""")


@pytest.mark.parametrize("name, value, needle", [
    ("delta2", 0.0, "delta2 = 0.0 must be > 0"),
    ("l1", -1.0, "L1"),
    ("N", -1, "N = -1"),
    ("mu1", 9.0, "ordering"),
])
def test_bad_parameter_fails_initialization_naming_it(ctrl, name, value, needle):
    # in a child process: each case starts from a cold interpreter
    path = ctrl[0]
    proc = subprocess.run([sys.executable, "-c", _BAD_CHILD, str(path), name, str(value)],
                          capture_output=True, text=True, timeout=300)
    assert "FAILED" in proc.stdout, proc.stdout + proc.stderr
    assert "status 3" in proc.stdout and proc.returncode == 0, proc.stdout + proc.stderr  # fmi2Error, clean exit
    assert needle in proc.stdout + proc.stderr, proc.stdout + proc.stderr


def test_runs_in_a_fresh_process_from_a_folder_with_only_the_fmu(ctrl, tmp_path):
    import shutil

    path = ctrl[0]
    work = tmp_path / "only_fmu"
    work.mkdir()
    shutil.copy(path, work / "PlateController.fmu")
    script = ("from fmpy import simulate_fmu\n"
              "r = simulate_fmu('PlateController.fmu', stop_time=0.01, output_interval=0.001,"
              " start_values={'N': 1, 'observer_nx': 16, 'kernel_dx': 0.05}, output=['U1[5]', 'energy_hat'])\n"
              "print('ROWS', len(r), float(abs(r['U1[5]']).max()))\n")
    proc = subprocess.run([sys.executable, "-c", script], cwd=work, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "ROWS 11 0.0" in proc.stdout, proc.stdout
    assert sorted(p.name for p in work.iterdir()) == ["PlateController.fmu"]


@pytest.mark.parametrize("delta, warned", [(5.0, True), (1.0, False)])
def test_initialization_warns_when_delta_exceeds_the_cap(ctrl, delta, warned):
    # fmu_controller/assigned_rates.py: the default observer grid assigns delta to 10 % up to 1.5
    start = {"N": 1, "kernel_dx": 0.04, **{f"delta{i}": delta for i in (1, 2, 3)}}
    fmu = Instance(ctrl, f"cap-{delta:g}", start)
    try:
        logged = [(st, m) for st, m in fmu.log if "exceeds what the collocated design" in m]
        assert bool(logged) == warned, fmu.log
        if warned:
            assert logged[0][0] == 1  # fmi2Warning
            assert "to 10 % only up to about 1.5" in logged[0][1]  # the "%" escaped for printf (fmi_guard)
    finally:
        fmu.free()
