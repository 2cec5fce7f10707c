"""Hardening against hosts (issue 12): state bytes run no code, refusals are errors, not fatal.

- :mod:`fmu_common.state_bytes` alone: round trip, and every kind of damage refused.
- Through fmpy, both FMUs: a pickle payload as state runs no code; truncated, random
  and foreign states and wrong calls (doStep before initialization, zero, negative or
  NaN steps, a fixed parameter after initialization, unknown value references, wrong
  types) return ``fmi2Error`` (3), and the instance then steps on to exactly the
  outputs of a twin that saw none of it (bit for bit);
- a plant state from another grid is refused naming the parameter that differs;
- (slow) both FMUs in one fmpy process, with refused states and failed initializations,
  exit with status 0 in 20 of 20 runs.

The plant uses a coarse grid (the numbers do not matter here); ``docs/fmi_hardening.md``
describes the mechanisms.
"""
from __future__ import annotations

import os
import pickle
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException

import fmu_logging
from fmu_instance import FmuInstance
from fmu_common import state_bytes as sb

REPO = Path(__file__).resolve().parents[1]
COARSE_PLANT = {"nx": 4, "ny_per_station": 1}
FAST_CTRL = {"N": 1, "observer_nx": 16, "kernel_dx": 0.05}
ERROR = 3  # fmi2Error


# ----------------------------------------------------------------------------- state_bytes alone
def _state() -> sb.FmuState:
    rng = np.random.default_rng(1)
    return sb.FmuState("X", {"eps": 3.0, "nx": 4, "on": True}, {"t": 0.25, "steps": 3, "started": True},
                       {"z": rng.normal(size=(3, 4)) + 1j * rng.normal(size=(3, 4)), "u": rng.normal(size=5)})


def test_state_bytes_round_trip_is_exact():
    s = _state()
    back = sb.unpack(sb.pack(s))
    assert (back.kind, back.settings, back.scalars) == (s.kind, s.settings, s.scalars)
    for name, a in s.arrays.items():
        np.testing.assert_array_equal(back.arrays[name], a)
        assert back.arrays[name].dtype == a.dtype


@pytest.mark.parametrize("damage, needle", [
    (lambda b: b[:-1], "does not match its header"),
    (lambda b: b[:20], "shorter than"),
    (lambda b: b + b"x", "does not match its header"),
    (lambda b: b"NOTMAGIC" + b[8:], "magic"),
    (lambda b: b[:8] + (2).to_bytes(4, "little") + b[12:], "version 2"),
    (lambda b: b[:100] + bytes([b[100] ^ 1]) + b[101:], "digest"),
    (lambda b: pickle.dumps({"core": None, "pad": b}), "magic"),
    (lambda b: os.urandom(len(b)), "magic"),
])
def test_state_bytes_refuse_damage(damage, needle):
    with pytest.raises(sb.StateBytesError, match=needle):
        sb.unpack(damage(sb.pack(_state())))


def test_state_bytes_refuse_non_finite_arrays():
    s = _state()
    s.arrays["u"][2] = np.nan
    with pytest.raises(sb.StateBytesError, match="non-finite"):
        sb.unpack(sb.pack(s))


def test_check_state_names_the_mismatch():
    s = _state()
    with pytest.raises(sb.StateBytesError, match="nx: state 4, instance 5"):
        sb.check_state(s, "X", {**s.settings, "nx": 5}, {"z": (3, 4)})
    with pytest.raises(sb.StateBytesError, match="cannot be restored into Y"):
        sb.check_state(s, "Y", s.settings, {})
    with pytest.raises(sb.StateBytesError, match="shape"):
        sb.check_state(s, "X", s.settings, {"z": (3, 5)})
    with pytest.raises(sb.StateBytesError, match="not an FMU state"):
        sb.check_state({"z": 1}, "X", s.settings, {})


# ----------------------------------------------------------------------------- through fmpy
# fmpy's logger proxy: one shared logger for the process (tests/fmu_logging.py)
LOG = fmu_logging.LOG
_CB = fmu_logging.CALLBACKS


@pytest.fixture(scope="module")
def callbacks():
    return fmu_logging.callbacks()


@pytest.fixture(scope="module")
def unzipped(project_fmus):
    out = {name: (read_model_description(str(path)), extract(str(path))) for name, path in project_fmus.items()}
    yield out
    for _, u in out.values():
        shutil.rmtree(u, ignore_errors=True)


class Run(FmuInstance):
    """One instance of an FMU through fmpy: start values, smooth inputs, outputs by value reference."""

    def __init__(self, unzipped, callbacks, name: str, instance: str, start: dict | None = None,
                 init: bool = True):
        md, unzip = unzipped[name]
        super().__init__(md, unzip, instance, {**(COARSE_PLANT if name == "ElasticPlate" else FAST_CTRL),
                                               **(start or {})}, init, logging_on=False)
        self.inputs = [v.valueReference for v in md.modelVariables if v.causality == "input"]
        self.outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
        self.k = 0

    def step(self, n: int = 1) -> np.ndarray:
        for _ in range(n):
            u = 0.01 * np.sin(0.1 * self.k + np.arange(len(self.inputs)) / 7.0)
            self.fmu.setReal(self.inputs, list(u))
            self.fmu.doStep(self.k * 1e-3, 1e-3)
            self.k += 1
        return np.array(self.fmu.getReal(self.outputs))

    def free(self) -> None:
        self.fmu.freeInstance()        # as the hardening tests leave it: no fmi2Terminate


def _status(call, *args) -> int:
    try:
        call(*args)
    except FMICallException as exc:
        return exc.status
    return 0


@pytest.mark.parametrize("name", ["ElasticPlate", "PlateController"])
def test_pickle_state_runs_no_code(name, unzipped, callbacks, tmp_path):
    marker = tmp_path / "pwned"

    class Payload:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    r = Run(unzipped, callbacks, name, f"pickle_{name}")
    try:
        r.step(3)
        for data in (pickle.dumps(Payload()), pickle.dumps({"core": Payload(), "t": 0.0}, protocol=2)):
            assert _status(r.fmu.deSerializeFMUstate, data) == ERROR
        assert not marker.exists()
        r.step(2)  # still usable
    finally:
        r.free()


def _bad_states(r: Run, other: Run) -> dict[str, bytes]:
    blob = bytes(r.fmu.serializeFMUstate(st := r.fmu.getFMUstate()))
    r.fmu.freeFMUstate(st)
    foreign = bytes(other.fmu.serializeFMUstate(st := other.fmu.getFMUstate()))
    other.fmu.freeFMUstate(st)
    return {"truncated": blob[: len(blob) // 2], "random": os.urandom(len(blob)), "empty": b"", "foreign": foreign}


@pytest.mark.parametrize("name", ["ElasticPlate", "PlateController"])
def test_bad_states_and_calls_are_errors_and_the_instance_steps_on_exactly(name, unzipped, callbacks):
    other_name = "PlateController" if name == "ElasticPlate" else "ElasticPlate"
    r, twin = Run(unzipped, callbacks, name, f"bad_{name}"), Run(unzipped, callbacks, name, f"twin_{name}")
    other = Run(unzipped, callbacks, other_name, f"other_{name}")
    param = "eps"
    real_in = r.inputs[0]
    try:
        r.step(5), twin.step(5), other.step(1)
        for label, data in _bad_states(r, other).items():
            status = _status(r.fmu.deSerializeFMUstate, data)
            if label == "foreign":  # a valid blob of the other FMU: refused when parsed or when set
                assert status == ERROR or _status(r.fmu.setFMUstate, r.fmu.deSerializeFMUstate(data)) == ERROR
            else:
                assert status == ERROR, label
        t = r.k * 1e-3
        for label, call, args in [
            ("zero step", r.fmu.doStep, (t, 0.0)),
            ("negative step", r.fmu.doStep, (t, -1e-3)),
            ("NaN step", r.fmu.doStep, (t, float("nan"))),
            ("fixed parameter after init", r.fmu.setReal, ([r.vr[param]], [3.0])),
            ("unknown value reference", r.fmu.getReal, ([10**6],)),
            ("Integer setter on a Real", r.fmu.setInteger, ([real_in], [1])),
            ("output set", r.fmu.setReal, ([r.outputs[0]], [1.0])),
            ("second initialization", r.fmu.enterInitializationMode, ()),
        ]:
            assert _status(call, *args) == ERROR, label
        assert not any(s == 4 for s, _ in r.log), r.log  # nothing fatal was logged
        np.testing.assert_array_equal(r.step(5), twin.step(5))
    finally:
        for x in (r, twin, other):
            x.free()


@pytest.mark.parametrize("name", ["ElasticPlate", "PlateController"])
def test_a_repeated_value_reference_list_is_checked_whenever_it_changes(name, unzipped, callbacks):
    """The guard remembers the last accepted list of each call (docs/speed.md, section 4):
    the same list again is accepted, any change (an output, a wrong count) is checked again."""
    r = Run(unzipped, callbacks, name, f"cache_{name}")
    try:
        r.step(3)
        ins = list(r.inputs)
        assert _status(r.fmu.setReal, ins, [0.0] * len(ins)) == 0
        assert _status(r.fmu.setReal, ins, [0.0] * len(ins)) == 0
        changed = ins[:-1] + [r.outputs[0]]            # same length, last entry an output
        assert _status(r.fmu.setReal, changed, [0.0] * len(changed)) == ERROR
        assert _status(r.fmu.setReal, ins[:-1] + [10**6], [0.0] * len(ins)) == ERROR
        assert _status(r.fmu.setReal, ins, [0.0] * len(ins)) == 0
        outs = list(r.outputs)
        got = r.fmu.getReal(outs)
        np.testing.assert_array_equal(r.fmu.getReal(outs), got)
        assert _status(r.fmu.getReal, outs[:-1] + [10**6]) == ERROR
        assert _status(r.fmu.getInteger, outs) == ERROR    # same list, another type
        np.testing.assert_array_equal(r.fmu.getReal(outs), got)
        assert not any(st == 4 for st, _ in r.log), r.log
    finally:
        r.free()


@pytest.mark.parametrize("name", ["ElasticPlate", "PlateController"])
def test_do_step_before_initialization_is_an_error(name, unzipped, callbacks):
    r = Run(unzipped, callbacks, name, f"early_{name}", init=False)
    try:
        assert _status(r.fmu.doStep, 0.0, 1e-3) == ERROR
        assert any("not allowed now" in m for _, m in r.log), r.log
        r.initialize()
        assert np.all(np.isfinite(r.step(2)))
    finally:
        r.free()


def test_plant_state_of_another_grid_is_refused_naming_it(unzipped, callbacks):
    a = Run(unzipped, callbacks, "ElasticPlate", "grid_a")
    b = Run(unzipped, callbacks, "ElasticPlate", "grid_b", {"nx": 5})
    try:
        a.step(2), b.step(2)
        blob = a.fmu.serializeFMUstate(st := a.fmu.getFMUstate())
        a.fmu.freeFMUstate(st)
        restored = b.fmu.deSerializeFMUstate(blob)
        assert _status(b.fmu.setFMUstate, restored) == ERROR
        assert any("nx: state 4, instance 5" in m for _, m in b.log), b.log
        b.fmu.freeFMUstate(restored)
        assert np.all(np.isfinite(b.step(1)))
    finally:
        a.free()
        b.free()


# ----------------------------------------------------------------------------- exit status, fmpy
_FMPY_CHILD = textwrap.dedent("""
    import sys
    sys.path.insert(0, sys.argv[1])
    from fmpy.fmi1 import FMICallException
    from cosim.extraction import extracted_until_exit
    import test_fmi_hardening as T
    unz = {n: (T.read_model_description(p), extracted_until_exit(p))
           for n, p in zip(("ElasticPlate", "PlateController"), sys.argv[2:4])}
    cb = T.fmu_logging.callbacks()
    bad = {"ElasticPlate": {"eps": -1.0}, "PlateController": {"delta2": 0.0}}
    for name in ("ElasticPlate", "PlateController"):
        r = T.Run(unz, cb, name, "failed_init_" + name, bad[name], init=False)
        try:
            r.initialize()
            sys.exit(f"{name}: bad initialization accepted")
        except FMICallException as exc:
            assert exc.status == 3, exc.status
        r.free()
        r = T.Run(unz, cb, name, "refuse_" + name)
        r.step(2)
        blob = bytes(r.fmu.serializeFMUstate(st := r.fmu.getFMUstate()))
        try:
            r.fmu.deSerializeFMUstate(blob[:-9])
            sys.exit(f"{name}: truncated state accepted")
        except FMICallException as exc:
            assert exc.status == 3, exc.status
        r.step(1)
        r.free()
    print("DONE")
""")


@pytest.mark.slow  # 20 processes of a few seconds
def test_both_fmus_with_refusals_exit_cleanly_in_fmpy(project_fmus):
    args = [sys.executable, "-c", _FMPY_CHILD, str(Path(__file__).parent),
            str(project_fmus["ElasticPlate"]), str(project_fmus["PlateController"])]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    codes = []
    for _ in range(20):
        proc = subprocess.run(args, capture_output=True, text=True, timeout=300, env=env, cwd=str(REPO))
        codes.append(proc.returncode)
        assert proc.returncode != 0 or "DONE" in proc.stdout, proc.stdout
    assert codes == [0] * 20, f"exit statuses {codes}\n{proc.stderr[-3000:]}"


# ----------------------------------------------------------------------------- build
def test_build_without_a_c_compiler_keeps_pythonfmus_binary_and_says_so(tmp_path, capsys, monkeypatch):
    import json
    import zipfile

    from fmu_build import builder as build_fmus
    from fmpy.validation import validate_fmu

    script = tmp_path / "tiny_plant_nocc.py"
    script.write_text((REPO / "tests" / "fmus" / "tiny_plant.py").read_text()
                      .replace("class TinyPlant(", "class TinyPlantNoCC("))
    monkeypatch.setattr(build_fmus, "c_compiler", lambda: None)
    path, built = build_fmus.build_fmu(script, tmp_path / "nocc", name="TinyPlantNoCC", stations=5, packages=())
    assert built and validate_fmu(str(path)) == []
    assert "no C compiler found" in capsys.readouterr().err
    import pythonfmu

    export = Path(pythonfmu.__file__).parent / "resources" / "binaries" / "linux64" / "libpythonfmu-export.so"
    with zipfile.ZipFile(path) as zf:
        assert json.loads(zf.read("resources/build_info.json"))["entry"]["linux64"] == "pythonfmu"
        assert zf.read("binaries/linux64/TinyPlantNoCC.so") == export.read_bytes()
        assert "binaries/linux64/TinyPlantNoCC.pythonfmu.so" not in zf.namelist()
    monkeypatch.undo()
    # asked for, pythonfmu's library is the entry too, and no note is printed
    path, _ = build_fmus.build_fmu(script, tmp_path / "asked", name="TinyPlantNoCC", stations=5, packages=(),
                                   entry="pythonfmu")
    assert validate_fmu(str(path)) == [] and "NOTE" not in capsys.readouterr().err
    with zipfile.ZipFile(path) as zf:
        assert zf.read("binaries/linux64/TinyPlantNoCC.so") == export.read_bytes()
    if build_fmus.c_compiler() is not None:  # with one, the entry is the shim and the project's library beside it
        path, _ = build_fmus.build_fmu(script, tmp_path / "cc", name="TinyPlantNoCC", stations=5, packages=())
        assert validate_fmu(str(path)) == []
        with zipfile.ZipFile(path) as zf:
            assert json.loads(zf.read("resources/build_info.json"))["entry"]["linux64"] == "shim"
            assert "binaries/linux64/TinyPlantNoCC.python.so" in zf.namelist()
            assert export.read_bytes() not in [zf.read(n) for n in zf.namelist() if n.endswith(".so")]
