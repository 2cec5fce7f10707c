"""Endurance and interoperability benchmark of the two FMUs.

Sections (``--only`` picks some; default all):

``cycles``
    For each FMU, ``--cycles`` (50) times in one process: load, ``fmi2Instantiate``,
    ``fmi2SetupExperiment``, initialization, ``--steps`` (100) ``fmi2DoStep`` of 1 ms,
    ``fmi2GetReal`` of every Real output, ``fmi2Terminate``, ``fmi2FreeInstance``;
    resident memory (RSS) after each cycle. Reports the growth from the end of the
    first cycle (which loads numpy, scipy and the kernels into the embedded Python
    once) to the end of the last, the least-squares slope per cycle, and whether
    every cycle reproduced the first one's outputs bit for bit; once as a plain
    host does it, once with ``gc.collect()`` after each free (a freed instance is
    released by reference counting: ``docs/fmi_hardening.md``, "Leak").
``long``
    The paper's closed loop (the FMUs' default parameters are the paper's) through
    :class:`cosim.master.CoSimulation` for ``--long-stop`` (200) s at 1 ms, advanced
    in ``--chunk`` (10) s pieces with the RSS after each; energies recorded every
    100 steps. Reports the energies at a few times, whether everything stayed
    finite, and the RSS growth from ``t = 2 --chunk`` to the end. Run twice: on the
    paper's undamped plate (which the loop does not stabilize: README, "Where the
    results differ"; the run ends when the plant refuses a blown-up step) and with
    Kelvin-Voigt damping :data:`DAMPING`.
``ssp``
    :func:`cosim.ssp.write_ssp` package of the pair, run with
    ``fmpy.ssp.simulate_ssp`` (:func:`cosim.ssp.simulate_with_fmpy`) for
    ``--ssp-stop`` (10) s, against the master (Gauss-Seidel, its default, and
    Jacobi, fmpy's ordering): the plant energy at the stop time and the wall times;
    on the paper's set and with damping :data:`DAMPING`.

Prints one JSON document (also written to ``--json FILE``). ``--fmu-dir``: the FMUs
to use (default: built into a temporary folder from this tree). The lifecycle and
long-run code is :mod:`plate_studies.endurance` (shared with ``tests/test_endurance.py``).

Usage::

    python benchmarks/endurance.py [--only cycles,long,ssp] [--fmu-dir DIR] [--json FILE]
        [--cycles 50] [--steps 100] [--long-stop 200] [--chunk 10] [--ssp-stop 10]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from fmu_build import fmus_or_build  # noqa: E402
from plate_studies.endurance import DAMPING, lifecycle_cycles, long_run, smooth_edge_inputs  # noqa: E402

SECTIONS = ("cycles", "long", "ssp")


# =========================================================================== SSP
def ssp_vs_master(plant: str | Path, controller: str | Path, stop: float = 10.0, step: float = 1e-3,
                  parameters: Mapping[str, Any] | None = None, workdir: str | Path | None = None) -> dict:
    """fmpy's SSP runner against the master on the paper's set; plant energy at ``stop``.

    ``parameters`` overrides the paper's set (``"ElasticPlate.damping": 1e-3``).

    Returns
    -------
    dict
        ``energy_fmpy``, ``energy_master`` (Gauss-Seidel), ``energy_master_jacobi``,
        the relative differences ``rel_diff_gs`` and ``rel_diff_jacobi`` (fmpy over
        master minus 1), the largest relative difference over the run against
        each, and the wall times.
    """
    from cosim.master import run_cosimulation
    from cosim.ssp import paper_parameter_set, simulate_with_fmpy, write_ssp
    from fmpy import read_model_description

    folder = Path(workdir) if workdir is not None else Path(tempfile.mkdtemp(prefix="ssp_bench_"))
    ssp = write_ssp(folder / "PlateFlutterLoop.ssp", plant, controller, parameters=parameters, stop=stop,
                    step=step)
    t0 = time.perf_counter()
    fm = simulate_with_fmpy(ssp)
    wall_fmpy = time.perf_counter() - t0
    params = paper_parameter_set(read_model_description(str(plant)), read_model_description(str(controller)),
                                 parameters)
    pv = {k.split(".", 1)[1]: v for k, v in params.items() if k.startswith("ElasticPlate.")}
    cv = {k.split(".", 1)[1]: v for k, v in params.items() if k.startswith("PlateController.")}
    out = {"overrides": dict(parameters or {}), "stop_s": stop, "step_s": step, "steps_fmpy": int(len(fm["time"])), "wall_fmpy_s": wall_fmpy,
           "fmpy_ms_per_step": wall_fmpy / len(fm["time"]) * 1e3,
           "energy_fmpy": float(fm["ElasticPlate.energy"][-1])}
    for ordering, key in (("gauss-seidel", "gs"), ("jacobi", "jacobi")):
        t0 = time.perf_counter()
        res = run_cosimulation(plant, controller, stop=stop, step=step, plant_start_values=pv,
                               controller_start_values=cv, record=["energy"], progress=False,
                               ordering=ordering)
        out[f"wall_master_{key}_s"] = time.perf_counter() - t0
        e = res["energy"]
        out["energy_master" if key == "gs" else "energy_master_jacobi"] = float(e[-1])
        out[f"rel_diff_{key}"] = float(fm["ElasticPlate.energy"][-1] / e[-1] - 1.0)
        out[f"max_rel_diff_{key}"] = float(np.max(np.abs(fm["ElasticPlate.energy"] / e[1:] - 1.0)))
    if workdir is None:
        shutil.rmtree(folder, ignore_errors=True)
    return out


# =========================================================================== command line
def _cycles_case(fmu: Path, cycles: int, steps: int, collect: bool) -> dict:
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    inputs = smooth_edge_inputs(md) if md.coSimulation.modelIdentifier == "PlateController" else None
    return lifecycle_cycles(fmu, cycles, steps, inputs=inputs, collect=collect)


def _cycles_in_subprocess(fmu: Path, cycles: int, steps: int, collect: bool) -> dict:
    import subprocess

    cmd = [sys.executable, __file__, "--cycles-case", str(fmu), "--cycles", str(cycles), "--steps", str(steps)]
    if collect:
        cmd.append("--collect")
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"cycles of {fmu} failed (exit {proc.returncode}):\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _sections(only: Sequence[str], plant: Path, ctrl: Path, args: argparse.Namespace) -> dict[str, Any]:
    """The report of the sections ``only`` on the FMUs ``plant`` and ``ctrl``."""
    report: dict[str, Any] = {"python": sys.version.split()[0], "cpus": os.cpu_count()}
    if "cycles" in only:
        # one fresh process per case: RSS is a high-water mark, a case must not start from another's
        report["cycles"] = [_cycles_in_subprocess(fmu, args.cycles, args.steps, collect)
                            for collect in (False, True) for fmu in (plant, ctrl)]
    if "long" in only:
        report["long"] = [long_run(plant, ctrl, stop=args.long_stop, chunk=args.chunk, plant_start_values=p)
                          for p in ({}, {"damping": DAMPING})]
    if "ssp" in only:
        report["ssp"] = [ssp_vs_master(plant, ctrl, stop=args.ssp_stop, parameters=p)
                         for p in ({}, {"ElasticPlate.damping": DAMPING})]
    return report


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python benchmarks/endurance.py", description=__doc__.split("\n")[0])
    parser.add_argument("--only", default=",".join(SECTIONS), help=f"comma-separated subset of {SECTIONS}")
    parser.add_argument("--fmu-dir", type=Path, default=None, help="folder with both FMUs (default: build)")
    parser.add_argument("--json", type=Path, default=None, help="also write the JSON here")
    parser.add_argument("--cycles", type=int, default=50)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--long-stop", type=float, default=200.0)
    parser.add_argument("--chunk", type=float, default=10.0)
    parser.add_argument("--ssp-stop", type=float, default=10.0)
    parser.add_argument("--cycles-case", type=Path, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--collect", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.cycles_case is not None:  # one case of the cycles section, in its own process
        print(json.dumps(_cycles_case(args.cycles_case, args.cycles, args.steps, args.collect), default=float))
        return 0
    only = [s.strip() for s in args.only.split(",") if s.strip()]
    bad = [s for s in only if s not in SECTIONS]
    if bad:
        parser.error(f"unknown section(s) {bad}; choose from {SECTIONS}")
    with fmus_or_build(args.fmu_dir, prefix="endurance_fmus_") as fmus:
        report = _sections(only, fmus["ElasticPlate"], fmus["PlateController"], args)
    text = json.dumps(report, indent=1, default=float)
    print(text)
    if args.json:
        args.json.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
