"""The FMUs in a host that is not Python: tests/c_host/fmi2_host.c.

The C program (its own FMI 2.0 declarations, no FMI header) is compiled with gcc
in a temporary folder. For each FMU it dlopens the binary from the extracted FMU
and runs instantiate, setupExperiment, start values (a coarse plant grid),
initialization, 100 doSteps of 1 ms,
getReal of every output, terminate and freeInstance, checking every status and
that the outputs are finite, not all zero and changed by the steps. There is no
LD_PRELOAD: the FMU's entry library loads libpython itself (docs/fmi_hardening.md).
The outputs it prints must equal those of the same call sequence through fmpy in
this process, per variable family within the bound of :mod:`pin_compare` (the host
is another process; bit for bit is promised within one process only,
docs/reproducibility.md). Both FMUs in one host process, each with a refused
initialization and refused states first, exit with status 0 in 20 of 20 runs.
The README's ``LD_PRELOAD`` note (for FMUs built without a C compiler) must name an
existing libpython.
"""
from __future__ import annotations

import gc
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from pin_compare import assert_close_by_family, by_family

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
SOURCE = HERE / "c_host" / "fmi2_host.c"
STEPS, STEP = 100, 1e-3
#: A coarse plant grid (Integer parameters, set by the host with -i): a cheap initialization.
COARSE_PLANT = {"nx": 4, "ny_per_station": 1}

pytestmark = [pytest.mark.slow, pytest.mark.skipif(sys.platform != "linux" or shutil.which("gcc") is None,
                                reason="needs Linux and gcc")]


def readme_preload_command() -> str:
    """The ``$(python -c ...)`` expression of README.md's ``LD_PRELOAD=...`` line."""
    text = (REPO / "README.md").read_text()
    m = re.search(r"^\s*LD_PRELOAD=(\$\(python -c .+?\)) your-fmi-tool\s*$", text, re.M)
    assert m, "README.md has no 'LD_PRELOAD=$(python -c ...) your-fmi-tool' line"
    return m.group(1)


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    exe = tmp_path_factory.mktemp("c_host") / "fmi2_host"
    proc = subprocess.run(["gcc", "-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", "-o", str(exe), str(SOURCE),
                           "-ldl", "-lm"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return exe


@pytest.fixture(scope="module")
def env() -> dict:
    """The environment of the host: ``python`` is this interpreter (the one with numpy, scipy, pythonfmu)."""
    e = dict(os.environ)
    e["PATH"] = str(Path(sys.executable).parent) + os.pathsep + e.get("PATH", "")
    e.pop("LD_PRELOAD", None)
    return e


def _controller_inputs(md) -> dict[str, float]:
    """A smooth nonzero edge state for the controller to observe."""
    names = [v.name for v in md.modelVariables if v.causality == "input"]
    ns = sum(n.startswith("w[") for n in names)
    fam = {b: k for k, b in enumerate(dict.fromkeys(n.split("[")[0] for n in names))}
    return {n: 0.01 * (1 + fam[n.split("[")[0]] / 10) * math.sin(math.pi * (int(n[n.index("[") + 1:-1]) - 0.5) / ns)
            for n in names}


def _case(fmu: Path):
    """Model description, integer start values, inputs and outputs (value references) of one run."""
    md = read_model_description(str(fmu))
    is_ctrl = md.coSimulation.modelIdentifier == "PlateController"
    inputs = _controller_inputs(md) if is_ctrl else {}
    ints = {} if is_ctrl else COARSE_PLANT
    by_name = {v.name: v for v in md.modelVariables}
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    return (md, {by_name[n].valueReference: x for n, x in ints.items()},
            {by_name[n].valueReference: x for n, x in inputs.items()}, outputs)


def _run_host(host: Path, env: dict, unzip: str, md, ints: dict, inputs: dict, outputs: list):
    args = [str(host), unzip, md.coSimulation.modelIdentifier, md.guid, repr(STEP), str(STEPS)]
    for vr, x in ints.items():
        args += ["-i", f"{vr}={x}"]
    for vr, x in inputs.items():
        args += ["-u", f"{vr}={x!r}"]
    args += ["-o", *map(str, outputs)]
    return subprocess.run(args, capture_output=True, text=True, env=env, timeout=300)


def _fmpy_reference(unzip: str, md, ints: dict, inputs: dict, outputs: list) -> np.ndarray:
    """The host's call sequence through fmpy in this process (reads included: they are not free of
    effects, the controller's first read of its outputs takes the current inputs as its t = 0 sample)."""
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="reference")
    s.instantiate()
    try:
        s.setupExperiment(startTime=0.0)
        if ints:
            s.setInteger(list(ints), list(ints.values()))
        s.enterInitializationMode()
        s.exitInitializationMode()
        s.getReal(outputs)  # as the host does; the controller's first read fixes its t = 0 sample
        for k in range(STEPS):
            if inputs:
                s.setReal(list(inputs), list(inputs.values()))
            s.doStep(currentCommunicationPoint=k * STEP, communicationStepSize=STEP)
        y = np.array(s.getReal(outputs))
        s.terminate()
    finally:
        s.freeInstance()
    return y


def test_readme_expression_names_an_existing_shared_libpython(env):
    out = subprocess.run(["bash", "-c", "echo " + readme_preload_command()], capture_output=True, text=True,
                         env=env, check=True).stdout.strip()
    assert Path(out).is_file(), f"the README's expression gives {out!r}, which does not exist"
    assert re.search(r"libpython3\.\d+", Path(out).name)


@pytest.fixture(scope="module")
def host_runs(project_fmus, host, env):
    """Per FMU (run on first use): the host without any preload, and fmpy's reference outputs."""
    cache: dict = {}

    def run(name: str) -> dict:
        if name not in cache:
            md, ints, inputs, outputs = _case(project_fmus[name])
            real_names = {v.valueReference: v.name for v in md.modelVariables if v.type == "Real"}
            unzip = extract(str(project_fmus[name]))
            try:
                cache[name] = {
                    "outputs": outputs,
                    "names": [real_names[vr] for vr in outputs],
                    "bare": _run_host(host, env, unzip, md, ints, inputs, outputs),
                    "reference": _fmpy_reference(unzip, md, ints, inputs, outputs),
                }
            finally:
                shutil.rmtree(unzip, ignore_errors=True)
        return cache[name]

    return run


@pytest.mark.parametrize("name", ["ElasticPlate", "PlateController"])
def test_c_host_runs_fmu_without_preload(name, host_runs):
    r = host_runs(name)
    proc, outputs = r["bare"], r["outputs"]
    lines = proc.stdout.splitlines()
    assert proc.returncode == 0 and lines and lines[-1].startswith(f"OK {name}: {STEPS} steps"), \
        f"exit {proc.returncode}\n{proc.stdout[-500:]}\n{proc.stderr[-3000:]}"
    final = {int(vr): float(x) for tag, vr, x in (ln.split() for ln in lines[:-1]) if tag == "final"}
    assert list(final) == outputs
    y_host = np.array([final[vr] for vr in outputs])
    assert np.all(np.isfinite(y_host)) and np.count_nonzero(y_host) > len(outputs) // 2
    # %.17g round-trips doubles; the host is another process: rounding only (pin_compare)
    assert_close_by_family(by_family(r["names"], y_host), by_family(r["names"], r["reference"]))


#: Runs of each exit-status scenario (the issue's acceptance: 20 of 20 exit 0).
RUNS = 20


def _pair_args(host: Path, unzips: dict[str, str], fmus: dict[str, Path]) -> list[str]:
    """Both FMUs in one host process, each with a refused initialization (-b) and refused states (-s)."""
    args = [str(host)]
    bad = {"ElasticPlate": ("eps", -1.0), "PlateController": ("delta2", 0.0)}
    for name in ("ElasticPlate", "PlateController"):
        md, ints, inputs, outputs = _case(fmus[name])
        vr = {v.name: v.valueReference for v in md.modelVariables}
        if len(args) > 1:
            args.append("--")
        args += [unzips[name], name, md.guid, repr(STEP), str(STEPS), "-b", f"{vr[bad[name][0]]}={bad[name][1]!r}",
                 "-s"]
        for v, x in ints.items():
            args += ["-i", f"{v}={x}"]
        for v, x in inputs.items():
            args += ["-u", f"{v}={x!r}"]
        args += ["-o", *map(str, outputs[:20])]
    return args


@pytest.mark.slow  # 20 runs of about 3 s
def test_both_fmus_with_refusals_exit_cleanly_in_the_c_host(project_fmus, host, env):
    unzips = {n: extract(str(p)) for n, p in project_fmus.items()}
    try:
        args = _pair_args(host, unzips, project_fmus)
        codes = []
        for _ in range(RUNS):
            proc = subprocess.run(args, capture_output=True, text=True, env=env, timeout=300)
            codes.append(proc.returncode)
            if proc.returncode == 0:
                assert proc.stdout.count("refused ") == 8 and proc.stdout.count("\nOK ") == 2, proc.stdout
    finally:
        for u in unzips.values():
            shutil.rmtree(u, ignore_errors=True)
    assert codes == [0] * RUNS, f"exit statuses {codes}; last stderr:\n{proc.stderr[-3000:]}"


@pytest.mark.parametrize("name", ["ElasticPlate", "PlateController"])
def test_instantiation_keeps_the_slave_module_references(name, project_fmus):
    """pythonfmu's findClass releases the slave module's dict once per fmi2Instantiate, and the guard adds
    one reference per construction there (fmu_common.fmi_guard); the shim's own library releases nothing it
    borrowed and the guard adds nothing. Either way the count neither falls below what is owned nor grows."""
    fmu = project_fmus[name]
    md = read_model_description(str(fmu))
    unzip = extract(str(fmu))
    module = (Path(unzip) / "resources" / "slavemodule.txt").read_text().strip()

    def missing_refs() -> int:
        """Tracked referrers of the slave module's dict that its reference count does not account for."""
        d = sys.modules[module].__dict__
        return len(gc.get_referrers(d)) - (sys.getrefcount(d) - 2)  # -2: the argument and ``d``

    counts = []
    try:
        for _ in range(3):
            s = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=name, instanceName="refs")
            s.instantiate()
            counts.append(missing_refs())
            s.freeInstance()
    finally:
        gc.collect()
        shutil.rmtree(unzip, ignore_errors=True)
    assert counts[2] - counts[1] == counts[1] - counts[0] == 0, counts
