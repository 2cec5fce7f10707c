"""Host independence (docs/hosts.md): step-size rounding, model descriptions, libcosim."""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from numpy.testing import assert_allclose

from cosim.extraction import extracted
from fmu_build import builder
from fmu_build.fmi_variables import ALLOWED, variable_problems
from fmu_common import PlateParameters
from fmu_common.host_steps import STEP_RTOL, same_step, substeps
from fmu_controller.controller import MEASUREMENTS
from fmu_instance import FmuInstance
from fmu_plate.plate2d import PlateGrid, PlateModel
from host_loops import max_jitter, run_libcosim, run_plain_fmpy

DT = 1e-3
K = np.arange(10_001)
#: Steps as libcosim passes them: differences of double time points k*DT (docs/hosts.md, section 2).
JITTERED = (K + 1) * DT - K * DT
NS = 37


# --------------------------------------------------------------------------- step-size rounding
def test_jittered_steps_are_jittered_and_within_the_tolerance():
    # the premise of the tests below: the differences do differ from DT, by far less than STEP_RTOL
    assert np.count_nonzero(JITTERED != DT) > 1000
    assert 0.0 < max_jitter(DT, K.size) < STEP_RTOL / 100


@pytest.mark.parametrize("m", [1, 2, 3, 7])
def test_jittered_multiples_of_dt_max_give_the_same_substeps(m):
    steps = (K + 1) * (m * DT) - K * (m * DT)
    assert {substeps(float(h), DT) for h in steps} == {(m, DT)}
    # off the multiples the split is ceil(dt/dt_max) sub-steps of dt/m, as before
    longer, shorter = m * DT * (1 + 1e-6), m * DT * (1 - 1e-6)
    assert substeps(longer, DT) == (m + 1, longer / (m + 1))
    assert substeps(shorter, DT) == (m, shorter / m)


def test_plate_step_factors_are_bit_identical_for_jittered_steps():
    model = PlateModel(PlateParameters(), PlateGrid(nx=2, x_order=2, ny_per_station=1, stations=5), dt_max=DT)
    R, G = model._step_factors(DT)
    for h in np.unique(JITTERED):
        Rh, Gh = model._step_factors(float(h))
        assert Rh is R and Gh is G  # one cache entry: the same arrays, not recomputed
    R2, G2 = model._step_factors(2 * DT * (1 + 1e-12))
    model._step_cache.clear()
    np.testing.assert_array_equal(model._step_factors(2 * DT)[0], R2)  # bit-identical after recomputing
    np.testing.assert_array_equal(model._step_factors(2 * DT)[1], G2)


def test_plate_reuses_its_factors_for_jittered_steps_off_the_multiples():
    """A step that is no multiple of dt_max (0.5 ms) keeps the factors of the first such step."""
    model = PlateModel(PlateParameters(), PlateGrid(nx=2, x_order=2, ny_per_station=1, stations=5), dt_max=DT)
    half = 0.5 * DT
    R, G = model._step_factors(half)
    for h in np.unique((K + 1) * half - K * half):
        Rh, Gh = model._step_factors(float(h))
        assert Rh is R and Gh is G
    assert model._step_factors(half * (1 + 1e-6))[0] is not R  # a real change of step gets its own factors


def test_controller_keeps_its_discretization_for_jittered_steps():
    assert all(same_step(float(h), DT) for h in JITTERED)
    assert not same_step(DT * (1 + 10 * STEP_RTOL), DT)


class _Controller(FmuInstance):
    def __init__(self, ctrl, name):
        path, md, unzipped = ctrl
        super().__init__(md, unzipped, name, {"N": 2, "observer_nx": 20, "kernel_dx": 0.04})
        self.vin = self.vrs(f"{m}[{j + 1}]" for m in MEASUREMENTS for j in range(NS))
        self.vout = self.vrs(f"U{c}[{j + 1}]" for c in (1, 2, 3) for j in range(NS))

    def run(self, meas, steps) -> np.ndarray:
        out = []
        for y, (t, h) in zip(meas, steps):
            self.fmu.setReal(self.vin, list(y))
            self.fmu.doStep(t, h)
            out.append(self.fmu.getReal(self.vout))
        return np.array(out)


def test_controller_fmu_gives_identical_loads_for_jittered_steps(project_fmus):
    path = project_fmus["PlateController"]
    k = np.arange(8000, 8060)    # past t = 8 s the step differences jitter
    jittered = list(zip(k * DT, (k + 1) * DT - k * DT))
    assert any(h != DT for _, h in jittered)
    meas = 1e-3 * np.random.default_rng(0).standard_normal((k.size, len(MEASUREMENTS) * NS))
    runs = {}
    with extracted(path) as unzip:
        ctrl = (path, read_model_description(str(path)), unzip)
        for name, steps in (("exact", [(t, DT) for t, _ in jittered]), ("jittered", jittered),
                            ("other", [(t, DT * (1 + 1e-8)) for t, _ in jittered])):
            inst = _Controller(ctrl, f"hosts-{name}")
            try:
                runs[name] = inst.run(meas, steps)
            finally:
                inst.free()
    np.testing.assert_array_equal(runs["jittered"], runs["exact"])   # one process: bit for bit
    assert not np.array_equal(runs["other"], runs["exact"])          # a real change of step does re-discretize


# --------------------------------------------------------------------------- model descriptions
def _model_description(fmu) -> bytes:
    with zipfile.ZipFile(fmu) as z:
        return z.read("modelDescription.xml")


@pytest.mark.parametrize("name", ["ElasticPlate", "PlateController"])
def test_built_fmus_follow_the_fmi2_variable_table(project_fmus, name):
    md = read_model_description(str(project_fmus[name]))
    seen = {(v.causality, v.variability) for v in md.modelVariables}
    assert seen <= set(ALLOWED), seen - set(ALLOWED)
    assert variable_problems(_model_description(project_fmus[name])) == []


#: What the plate's inputs declared before (FMI 2.0 allows no initial on an input).
_INPUT = b'causality="input" variability="continuous"'
_INPUT_WITH_INITIAL = _INPUT + b' initial="exact"'


def test_table_check_finds_what_it_forbids():
    rows = (b'<ScalarVariable name="U1[1]" ' + _INPUT_WITH_INITIAL + b'><Real start="0"/></ScalarVariable>'
            b'<ScalarVariable name="p" causality="parameter" variability="continuous"><Real start="0"/>'
            b'</ScalarVariable><ScalarVariable name="x" initial="calculated"><Real/></ScalarVariable>')
    problems = variable_problems(b"<fmiModelDescription><ModelVariables>" + rows + b"</ModelVariables>"
                                 b"</fmiModelDescription>")
    assert len(problems) == 2, problems     # x: local continuous, calculated is allowed (case C)
    assert "'U1[1]'" in problems[0] and "initial 'exact' is not allowed" in problems[0]
    assert "'p'" in problems[1] and "not an allowed combination" in problems[1]


def test_builder_refuses_a_model_description_that_breaks_the_table(project_fmus, tmp_path):
    raw = tmp_path / "raw.fmu"
    src = project_fmus["ElasticPlate"]
    with zipfile.ZipFile(src) as z, zipfile.ZipFile(raw, "w") as out:
        for item in z.infolist():
            data = z.read(item.filename)
            if item.filename == "modelDescription.xml":   # the old plate: initial on its first input
                assert _INPUT in data
                data = data.replace(_INPUT, _INPUT_WITH_INITIAL, 1)
            out.writestr(item.filename, data)
    info = json.loads(zipfile.ZipFile(src).read(f"resources/{builder.BUILD_INFO}"))
    target = tmp_path / "ElasticPlate.fmu"
    with pytest.raises(builder.BuildError, match="initial 'exact' is not allowed"):
        builder._finish(raw, target, info)
    assert not target.exists() and not list(tmp_path.glob(".*.part"))


# --------------------------------------------------------------------------- libcosim
LOAD_IN_LIBCOSIM = textwrap.dedent("""
    import sys
    from pathlib import Path
    sys.path.insert(0, sys.argv[1])
    from host_loops import libcosim_slave
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_step_size(10**6)
    for path in sys.argv[2:]:
        ex.add_local_slave(libcosim_slave(path, Path(path).stem))
    print("loaded", ex.num_slaves())
""")


def libcosim_load_messages(paths) -> tuple[int, list[str]]:
    """Load FMUs in libcosim in a fresh process; its return code and every warning or error line
    (and, when it failed, its last five lines).

    libcosim logs through boost.log to the process's standard streams, so both are read.
    """
    proc = subprocess.run([sys.executable, "-c", LOAD_IN_LIBCOSIM, str(Path(__file__).parent), *map(str, paths)],
                          capture_output=True, text=True, timeout=300)
    lines = (proc.stdout + proc.stderr).splitlines()
    bad = [ln for ln in lines if any(f"[{lv}]" in ln for lv in ("warning", "error", "fatal"))]
    return proc.returncode, bad + (lines[-5:] if proc.returncode != 0 else [])


def test_libcosim_loads_both_fmus_without_a_warning(project_fmus):
    pytest.importorskip("libcosimpy")
    rc, bad = libcosim_load_messages([project_fmus["ElasticPlate"], project_fmus["PlateController"]])
    assert rc == 0 and bad == [], bad[:5]


@pytest.mark.slow
def test_jacobi_loop_on_a_finer_plate_is_the_same_in_three_hosts_and_converges(project_fmus):
    """libcosim and cosim.master (Jacobi), 10 s, and a plain fmpy loop, 1 s: the default pair with
    the plate at ``nx = 16``, 1 ms (docs/collocated.md section 9.7: this loop blew up at 0.8 s
    before the load band).

    Tolerance 1e-9 of each output family's largest magnitude: the hosts differ only in how
    they pass time (step sizes jitter by up to 1.2e-12 relative), which the FMUs snap away
    (docs/hosts.md, section 3, where the three agree bit for bit); the margin allows for a
    host's own summation order. The energy must fall below 1e-4 of its start (measured
    4.2e-6 in process, section 9.7).
    """
    pytest.importorskip("libcosimpy")
    from cosim.master import run_cosimulation

    times, finer = (1.0, 10.0), {"nx": 16}
    libcosim = run_libcosim(project_fmus, DT, times, finer)
    # the plain loop shares libcosim's time arithmetic; its first second checks that, and keeps
    # the suite's time (docs/hosts.md, section 3)
    plain = run_plain_fmpy(project_fmus, DT, times[:1], finer)
    names = list(libcosim[1.0])
    # record only the compared outputs, every second: reading the field outputs at every step
    # would cost more than the loop
    every = int(round(times[0] / DT))
    res = run_cosimulation(project_fmus["ElasticPlate"], project_fmus["PlateController"], stop=10.0, step=DT,
                           ordering="jacobi", progress=False, record=names, record_every=every,
                           plant_start_values=finer)
    families = sorted({n.split("[")[0] for n in names})
    for t in times:
        k = int(np.argmin(np.abs(res.time - t)))
        assert res.time[k] == pytest.approx(t, abs=DT / 2)
        master = {n: float(res[n][k]) for n in names}
        for fam in families:
            members = [n for n in names if n.split("[")[0] == fam]
            ref = np.array([libcosim[t][n] for n in members])
            scale = np.abs(ref).max()
            for other in (master, plain.get(t)):
                if other is None:
                    continue
                assert_allclose([other[n] for n in members], ref, rtol=0, atol=1e-9 * scale,
                                err_msg=f"{fam} at t = {t}")
    energy = res["energy"]
    assert energy[-1] / energy[0] < 1e-4
