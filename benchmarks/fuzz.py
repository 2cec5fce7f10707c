"""Call-sequence fuzzing of the two FMUs through fmpy.

Each sequence is a random list of FMI 2.0 calls on one fresh instance: the
initialization calls in random order (or missing or repeated), doStep with random
communication points and step sizes (NaN, Inf, 1e300, zero, negative), get/set of
Real, Integer, Boolean and String variables at random value references (also
unknown ones and ones of the wrong type) with hostile values (NaN, +-Inf, +-1e300,
int32 extremes), FMU states (get, set, free twice, serialize) and state bytes
(random, truncated, bit-flipped, pickles, another FMU's), reset and terminate. A
sequence is a pure function of its seed (:func:`random_sequence`), so a failing one
can be replayed with ``--seeds``.

Sequences run in batches, each batch in its own Python process. After each
sequence the same process creates a fresh instance and runs the reference run
(fixed start values and inputs, 20 steps, every Real output); its outputs must hash
to the reference run of the same process before its first sequence (bit for bit holds
within one process; another process may round differently, docs/reproducibility.md).
Reported (JSON on stdout): sequences run, crashes (a process killed by a signal, a nonzero exit or a
timeout, with the seed it was running), calls that returned no FMI status, calls
by status, fatal statuses, and reference mismatches.

Usage::

    python benchmarks/fuzz.py [--sequences 1000] [--batch 25] [--fmu-dir DIR] [--seeds 3,17] [--json FILE]

``--sequences`` are split evenly between the two FMUs. Without ``--fmu-dir`` the
FMUs are built into a temporary folder from this tree.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import random
import shutil
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any, Sequence

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from fmu_build import fmus_or_build  # noqa: E402

#: Start values of every run (small grids, a cheap controller: the fuzz is about calls, not numbers).
START = {"ElasticPlate": {"nx": 2, "ny_per_station": 1, "x_order": 2},
         "PlateController": {"N": 1, "observer_nx": 16, "kernel_dx": 0.05}}
REAL_POOL = (math.nan, math.inf, -math.inf, 1e300, -1e300, 0.0, -1.0, 1.0, 1e-3, 0.01, -0.02)
INT_POOL = (-(2**31), -1, 0, 1, 2, 3, 2**31 - 1)
#: Valid steps are few: every new controller sample time is a re-discretization (cached on disk).
STEP_POOL = (1e-3, 1e-3, 1e-3, 2e-3, 0.0, -1e-3, math.nan, math.inf, 1e300, -1e300)
TIME_POOL = (math.nan, math.inf, -1.0, 1e300)
REFERENCE_STEPS = 20
OPS = ("setup", "enter", "exit", "step", "step", "step", "step", "terminate", "reset", "set_real", "set_real",
       "set_integer", "set_boolean", "get_real", "get_integer", "get_boolean", "get_string", "get_state",
       "set_state", "free_state", "serialize", "deserialize", "deserialize", "debug_logging")


# =========================================================================== sequences
def random_sequence(seed: int, n_vars: int, max_len: int = 40) -> list[tuple]:
    """The calls of sequence ``seed``: tuples ``(op, *arguments)``, JSON-able.

    Value references are drawn from ``0..n_vars-1`` mostly, else beyond (unknown).
    """
    rng = random.Random(seed)
    length = rng.randint(3, max_len)
    ops: list[tuple] = []
    # half of the sequences first initialize properly, so that the later calls reach the model
    if rng.random() < 0.5:
        ops += [("setup", 0.0), ("enter",), ("exit",)]

    def vrs() -> list[int]:
        k = rng.choice((0, 1, 1, 2, 5))
        return [rng.randrange(n_vars) if rng.random() < 0.9 else rng.choice((n_vars, 2**31, 2**32 - 1))
                for _ in range(k)]

    for _ in range(length):
        op = rng.choice(OPS)
        if op == "setup":
            ops.append((op, rng.choice((0.0, 0.0) + TIME_POOL)))
        elif op == "step":
            ops.append((op, rng.choice((None, None, None) + TIME_POOL), rng.choice(STEP_POOL)))
        elif op == "set_real":
            v = vrs()
            ops.append((op, v, [rng.choice(REAL_POOL) for _ in v]))
        elif op == "set_integer":
            v = vrs()
            ops.append((op, v, [rng.choice(INT_POOL) for _ in v]))
        elif op == "set_boolean":
            v = vrs()
            ops.append((op, v, [rng.random() < 0.5 for _ in v]))
        elif op.startswith("get_") and op != "get_state":
            ops.append((op, vrs()))
        elif op == "deserialize":
            ops.append((op, rng.choice(("random", "truncated", "flipped", "pickle", "own", "other", "empty")),
                        rng.randrange(2**31)))
        elif op in ("set_state", "free_state", "serialize"):
            ops.append((op, rng.choice(("last", "first", "bogus"))))
        else:
            ops.append((op,))
    return ops


def _json_safe(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return repr(x)
    if isinstance(x, (list, tuple)):
        return [_json_safe(y) for y in x]
    return x


# =========================================================================== one process
class _Instance:
    """An fmpy slave of an FMU and the FMU states handed out to it."""

    def __init__(self, md, unzip: str, name: str, instance: str) -> None:
        from fmpy.fmi2 import FMU2Slave

        self.md, self.name = md, name
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=name, instanceName=instance)
        self.slave.instantiate(loggingOn=False)
        self.states: list = []
        self.t = 0.0


def _call(fn, *args) -> tuple[int | None, Any]:
    """``(status, result)``: 0 when the call returned, the FMI status of an FMICallException,
    None when the call gave no FMI status (a Python error of the host side)."""
    from fmpy.fmi1 import FMICallException

    try:
        return 0, fn(*args)
    except FMICallException as exc:
        return int(exc.status), None
    except Exception:  # noqa: BLE001 - counted and reported, the sequence goes on
        return None, None


def _state_bytes(inst: _Instance, kind: str, seed: int, blobs: dict) -> bytes:
    import pickle

    rng = random.Random(seed)
    own = blobs.get(inst.name, b"")
    if kind == "random":
        return bytes(rng.randrange(256) for _ in range(rng.choice((1, 64, 4096, max(len(own), 1)))))
    if kind == "truncated" and own:
        return own[: rng.randrange(len(own))]
    if kind == "flipped" and own:
        i = rng.randrange(len(own))
        return own[:i] + bytes([own[i] ^ (1 << rng.randrange(8))]) + own[i + 1:]
    if kind == "pickle":
        return pickle.dumps({"core": None, "z": [1.0, 2.0], "t": 0.0})
    if kind == "other":
        return next((b for n, b in blobs.items() if n != inst.name), b"")
    if kind == "own":
        return own
    return b""


def _run_op(inst: _Instance, op: tuple, blobs: dict) -> int | None:
    s, kind = inst.slave, op[0]
    if kind == "setup":
        return _call(s.setupExperiment, None, op[1])[0]
    if kind == "enter":
        return _call(s.enterInitializationMode)[0]
    if kind == "exit":
        return _call(s.exitInitializationMode)[0]
    if kind == "terminate":
        return _call(s.terminate)[0]
    if kind == "reset":
        st, _ = _call(s.reset)
        inst.t = 0.0
        return st
    if kind == "step":
        t = inst.t if op[1] is None else op[1]
        st, _ = _call(s.doStep, t, op[2])
        if st == 0 and math.isfinite(op[2]):
            inst.t = t + op[2]
        return st
    if kind.startswith("set_") and kind != "set_state":
        return _call(getattr(s, {"set_real": "setReal", "set_integer": "setInteger",
                                 "set_boolean": "setBoolean"}[kind]), op[1], op[2])[0]
    if kind.startswith("get_") and kind != "get_state":
        return _call(getattr(s, {"get_real": "getReal", "get_integer": "getInteger", "get_boolean": "getBoolean",
                                 "get_string": "getString"}[kind]), op[1])[0]
    if kind == "get_state":
        st, state = _call(s.getFMUstate)
        if st == 0:
            inst.states.append(state)
            if inst.name not in blobs:
                st2, blob = _call(s.serializeFMUstate, state)
                if st2 == 0:
                    blobs[inst.name] = bytes(blob)
        return st
    if kind in ("set_state", "free_state", "serialize"):
        from ctypes import c_void_p

        if op[1] == "bogus" or not inst.states:
            state = c_void_p(0xDEADBEEF)  # never handed out: the entry library refuses it
        else:
            state = inst.states[-1] if op[1] == "last" else inst.states[0]
        fn = {"set_state": s.setFMUstate, "free_state": s.freeFMUstate, "serialize": s.serializeFMUstate}[kind]
        return _call(fn, state)[0]  # freeing twice is refused too
    if kind == "deserialize":
        st, state = _call(s.deSerializeFMUstate, _state_bytes(inst, op[1], op[2], blobs))
        if st == 0:
            inst.states.append(state)
        return st
    if kind == "debug_logging":
        return _call(s.setDebugLogging, True, [])[0]
    raise ValueError(f"unknown op {op!r}")


def _reference(md, unzip: str, name: str) -> str:
    """SHA-256 of every Real output after the reference run of a fresh instance."""
    import numpy as np

    inst = _Instance(md, unzip, name, "reference")
    s = inst.slave
    by_name = {v.name: v for v in md.modelVariables}
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    for k, value in START[name].items():
        {"Integer": s.setInteger, "Real": s.setReal}[by_name[k].type]([by_name[k].valueReference], [value])
    s.exitInitializationMode()
    inputs = [v.valueReference for v in md.modelVariables if v.causality == "input"]
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    for k in range(REFERENCE_STEPS):
        s.setReal(inputs, [0.01 * math.sin(0.3 * k + i / 9.0) for i in range(len(inputs))])
        s.doStep(k * 1e-3, 1e-3)
    y = np.array(s.getReal(outputs), dtype="<f8")
    s.terminate()
    s.freeInstance()
    return hashlib.sha256(y.tobytes()).hexdigest()


def child(fmu: str, seeds: Sequence[int]) -> None:
    """Run the sequences ``seeds`` against ``fmu`` in this process; one JSON line per sequence."""
    from fmpy import extract, read_model_description

    md = read_model_description(fmu)
    name = md.coSimulation.modelIdentifier
    unzip = extract(fmu)
    n_vars = len(md.modelVariables)
    blobs: dict[str, bytes] = {}
    print(json.dumps({"reference": _reference(md, unzip, name)}), flush=True)
    for seed in seeds:
        print(json.dumps({"start": seed}), flush=True)  # the parent knows which seed a crash hit
        inst = _Instance(md, unzip, name, f"fuzz{seed}")
        statuses = [_run_op(inst, op, blobs) for op in random_sequence(seed, n_vars)]
        for state in inst.states:  # states the FMU handed out and the sequence left alive
            _call(inst.slave.freeFMUstate, state)
        inst.slave.freeInstance()
        counts = Counter("none" if st is None else str(st) for st in statuses)
        print(json.dumps({"seed": seed, "statuses": counts, "after": _reference(md, unzip, name)}), flush=True)
    shutil.rmtree(unzip, ignore_errors=True)


# =========================================================================== parent
def _batch(fmu: Path, seeds: list[int], timeout: float) -> tuple[list[dict], dict | None]:
    """Run ``seeds`` in one child; its per-sequence records and, if it crashed, the crash."""
    cmd = [sys.executable, __file__, "--child", str(fmu), "--seeds", ",".join(map(str, seeds))]
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
        out, rc, err = proc.stdout, proc.returncode, proc.stderr
    except subprocess.TimeoutExpired as exc:
        out = exc.stdout.decode() if isinstance(exc.stdout, bytes) else (exc.stdout or "")
        rc, err = "timeout", ""
    records = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    crash = None
    if rc != 0:
        started = [r["start"] for r in records if "start" in r]
        crash = {"fmu": fmu.name, "seed": started[-1] if started else None, "exit": rc, "stderr": err[-2000:]}
    return records, crash


def fuzz(fmus: dict[str, Path], sequences: int = 1000, batch: int = 25, seeds: Sequence[int] | None = None,
         timeout: float = 900.0) -> dict:
    """Fuzz both FMUs; see the module docstring for what is reported.

    Parameters
    ----------
    fmus : dict
        ``{"ElasticPlate": path, "PlateController": path}``.
    sequences : int
        Total number, split evenly between the FMUs (ignored with ``seeds``).
    batch : int
        Sequences per child process.
    seeds : sequence of int, optional
        Run exactly these seeds (against both FMUs).
    timeout : float
        Seconds per child process.

    Returns
    -------
    dict
    """
    t0 = time.perf_counter()
    report: dict[str, Any] = {"sequences": 0, "crashes": [], "no_status_calls": 0, "fatal": 0,
                              "reference_mismatches": [], "calls_by_status": Counter(), "per_fmu": {}}
    for name, fmu in fmus.items():
        todo = list(seeds) if seeds is not None else list(range(sequences // len(fmus)))
        references = []
        while todo:
            chunk, todo = todo[:batch], todo[batch:]
            records, crash = _batch(Path(fmu), chunk, timeout)
            # the child's own reference, run before its first sequence
            reference = next((r["reference"] for r in records if "reference" in r), None)
            references.append(reference)
            done = [r for r in records if "seed" in r]
            for r in done:
                report["sequences"] += 1
                report["calls_by_status"].update(r["statuses"])
                if r["after"] != reference:
                    report["reference_mismatches"].append({"fmu": name, "seed": r["seed"]})
            if crash is not None:
                report["crashes"].append(crash)
                report["sequences"] += 1
                hit = crash["seed"]
                # go on after the sequence that crashed (or after the batch if it died before any)
                rest = chunk[chunk.index(hit) + 1:] if hit in chunk else []
                todo = rest + todo
        report["per_fmu"][name] = {"reference_sha256": sorted(set(references) - {None})}
    report["no_status_calls"] = report["calls_by_status"].get("none", 0)
    report["fatal"] = report["calls_by_status"].get("4", 0)
    report["calls_by_status"] = dict(sorted(report["calls_by_status"].items()))
    report["crash_count"] = len(report["crashes"])
    report["wall_s"] = time.perf_counter() - t0
    return report


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python benchmarks/fuzz.py", description=__doc__.split("\n")[0])
    parser.add_argument("--sequences", type=int, default=1000)
    parser.add_argument("--batch", type=int, default=25)
    parser.add_argument("--seeds", default=None, help="comma-separated seeds to run (replay)")
    parser.add_argument("--fmu-dir", type=Path, default=None)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")] if args.seeds else None
    if args.child:
        child(args.child, seeds or [])
        return 0
    with fmus_or_build(args.fmu_dir, prefix="fuzz_fmus_") as fmus:
        report = fuzz(fmus, args.sequences, args.batch, seeds)
    text = json.dumps(report, indent=1, default=_json_safe)
    print(text)
    if args.json:
        args.json.write_text(text)
    return 1 if report["crash_count"] or report["reference_mismatches"] or report["no_status_calls"] else 0


if __name__ == "__main__":
    sys.exit(main())
