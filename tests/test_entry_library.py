"""The shim's own FMI library (``shim/fmi2_python.c``) against pythonfmu's, the fallback build.

Both builds run the same slave code on the same inputs in this process; the shim's
library copies the doubles the host passes into the slave's buffer where pythonfmu's
converts them to Python floats and back, both exact. So the outputs are expected to be
equal bit for bit; the tests hold each output family to 1e-12 of its largest value
(the issue's bound) with a floor of 1e-300, i.e. a family of zeros must stay zero.
Concurrency: libcosim calls FMUs from worker threads, so two closed loops stepped in two
threads at once (two instances of each FMU) must give the serial run's outputs, bit for
bit (each instance's numerics are deterministic; only the interleaving differs).
Memory: instantiate and free cycles of the shim build with the cyclic collector off
grow by far less than pythonfmu's 50 kB per cycle (``benchmarks/lifecycles.py``
measures 500 cycles; ``docs/speed.md``, section 4).
"""
from __future__ import annotations

import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from pin_compare import assert_close_by_family, by_family

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))

NS = 37
#: What the loop exchanges (the plant's edge outputs, the loads) and the plant's energy.
RECORD = ([f"{fam}[{j}]" for fam in ("w", "w_t", "w_x", "alpha", "alpha_t", "alpha_x", "beta", "beta_t", "beta_x",
                                     "act_w", "act_w_t", "act_alpha", "act_alpha_t", "act_beta", "act_beta_t")
           for j in range(1, NS + 1)]
          + [f"U{c}[{j}]" for c in (1, 2, 3) for j in range(1, NS + 1)] + ["energy"])

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the shim is built on Linux")


def _loop(fmus: dict, stop: float):
    from cosim.master import run_cosimulation

    res = run_cosimulation(fmus["ElasticPlate"], fmus["PlateController"], stop=stop, step=1e-3, record=RECORD,
                           record_every=25, progress=False)
    return by_family(res.names, res.values)


def _entry(fmu: Path) -> str:
    import json
    import zipfile

    with zipfile.ZipFile(fmu) as zf:
        return json.loads(zf.read("resources/build_info.json"))["entry"]["linux64"]


@pytest.mark.slow  # two 1 s closed loops and a build
def test_shim_build_equals_the_fallback_build_over_a_closed_loop(project_fmus, fallback_fmus):
    assert {_entry(p) for p in fallback_fmus.values()} == {"pythonfmu"}
    if {_entry(p) for p in project_fmus.values()} != {"shim"}:
        pytest.skip("no C compiler or Python.h: the project's FMUs are the fallback build")
    assert_close_by_family(_loop(project_fmus, 1.0), _loop(fallback_fmus, 1.0), rtol=1e-12, scale_floor=1e-300)


@pytest.mark.slow  # three 0.3 s closed loops
def test_two_loops_stepped_in_two_threads_equal_a_serial_run(project_fmus):
    serial = _loop(project_fmus, 0.3)
    with ThreadPoolExecutor(2) as pool:
        runs = list(pool.map(lambda _: _loop(project_fmus, 0.3), range(2)))
    # Not bit for bit: in a fresh venv 105 of 481 w values of a threaded run differed from the serial
    # run by one ulp (5.2e-13 relative), BLAS rounding under concurrency (the library's mechanism
    # was not isolated; here, outside a venv, they were equal). A race between the instances'
    # states would be O(1), so 1e-12 of each family's largest value separates the two.
    for run in runs:
        assert_close_by_family(run, serial, rtol=1e-12, scale_floor=1e-300)


@pytest.mark.slow  # two child processes of 120 instantiations
def test_instantiate_and_free_cycles_keep_the_shim_builds_memory_flat(project_fmus):
    from lifecycles import cycles_rss

    if _entry(project_fmus["ElasticPlate"]) != "shim":
        pytest.skip("no C compiler or Python.h: the project's FMUs are the fallback build")
    for name, fmu in project_fmus.items():
        res = cycles_rss(fmu, name, cycles=120, warmup=20)
        # pythonfmu's library: about 50 kB a cycle, 5 MB over these 100 cycles (docs/speed.md)
        assert res["growth_mb"] < 1.0, (name, res["growth_mb"], res["slope_kb_per_cycle"])


_PLATES_CHILD = r"""
import json, sys
from fmpy import simulate_fmu
for path in sys.argv[1:]:  # in turn, in this one process; the outputs of the last
    res = simulate_fmu(path, stop_time=0.05, step_size=1e-3, output_interval=1e-2,
                       output=["energy", "w[5]", "beta_x[3]"])
print(json.dumps([[float(v) for v in row] for row in res.tolist()]))
"""


def _plates_in_one_process(*plates: Path) -> list:
    import json
    import subprocess

    proc = subprocess.run([sys.executable, "-c", _PLATES_CHILD, *map(str, plates)], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.slow  # a plate build at 9 stations and three child processes
def test_a_second_build_in_one_process_runs_with_its_own_configuration(project_fmus, tmp_path):
    """Two builds of the plate (37 and 9 stations) in one process: the second runs as alone.

    The entry library keeps one slave class per build; with one per module name, the
    9-station plate ran with the 37-station configuration (w[5] = 0, a negative energy).
    Both FMUs take the same path (``slave_class`` in ``shim/fmi2_python.c``), so the plate
    stands for both. The runs are processes of one machine: 1e-12 of each column's largest
    value, against an O(1) difference when the configuration is the other build's.
    """
    import numpy as np
    from numpy.testing import assert_allclose

    from fmu_build import builder

    if _entry(project_fmus["ElasticPlate"]) != "shim":
        pytest.skip("no C compiler or Python.h: the project's FMUs are the fallback build")
    nine = builder.build_named("ElasticPlate", tmp_path / "ns9", stations=9)
    alone = np.array(_plates_in_one_process(nine))
    second = np.array(_plates_in_one_process(project_fmus["ElasticPlate"], nine))
    default = np.array(_plates_in_one_process(project_fmus["ElasticPlate"]))
    assert np.abs(alone - default).max() > 1e-3 * np.abs(default).max()  # the two builds differ
    assert_allclose(second, alone, rtol=0, atol=1e-12 * np.abs(alone).max(axis=0).max())
