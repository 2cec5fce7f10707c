"""Resident memory over instantiate-and-free cycles, for both entry libraries.

For each FMU and each entry library (the shim's own, ``shim/fmi2_python.c``, and
pythonfmu's, the fallback build), in a child process of its own with the cyclic
garbage collector disabled: ``--cycles`` (500) times ``fmi2Instantiate`` and
``fmi2FreeInstance`` through fmpy, with the library loaded once (fmpy's objects of a
library load are reference cycles of their own), the resident set size (RSS) after
each cycle.
Reports the growth from the end of cycle ``--warmup`` (50: the first cycles load
numpy, scipy and the slave module once) to the end of the last, and the
least-squares slope per cycle over the same range (``docs/speed.md``, section 4).

Usage::

    python benchmarks/lifecycles.py [--cycles 500] [--warmup 50] [--fmu-dir DIR] [--fallback-dir DIR] [--json]

``--fmu-dir`` and ``--fallback-dir``: FMUs built with ``--entry shim`` and
``--entry pythonfmu`` (default: both built into temporary folders from this tree).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from fmu_build import fmus_or_build  # noqa: E402

__all__ = ["cycles_rss", "main"]

_CHILD = r"""
import gc, json, sys
sys.path.insert(0, sys.argv[1])
from cosim.extraction import extracted_until_exit
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
from plate_studies.endurance import rss_mb
fmu, name, cycles = sys.argv[2], sys.argv[3], int(sys.argv[4])
md = read_model_description(fmu)
s = FMU2Slave(guid=md.guid, unzipDirectory=extracted_until_exit(fmu), modelIdentifier=name, instanceName="cycle")
gc.disable()
rss = []
for _ in range(cycles):  # the library stays loaded: fmpy's own objects of a load are cyclic
    s.instantiate()
    s.fmi2FreeInstance(s.component)
    rss.append(rss_mb())
print(json.dumps(rss))
"""


def cycles_rss(fmu: Path, name: str, cycles: int, warmup: int) -> dict:
    """RSS after each instantiate-and-free cycle of ``fmu`` in a fresh process, and its growth.

    Returns
    -------
    dict
        ``growth_mb`` (RSS after the last cycle minus after cycle ``warmup``),
        ``slope_kb_per_cycle`` (least squares over the same cycles), ``rss_mb`` (all).
    """
    if not 0 < warmup < cycles:
        raise ValueError(f"warmup = {warmup} must be in (0, cycles = {cycles})")
    proc = subprocess.run([sys.executable, "-c", _CHILD, str(REPO), str(fmu), name, str(cycles)],
                          capture_output=True, text=True, timeout=3600)
    if proc.returncode != 0:
        raise RuntimeError(f"{name}: the cycles failed:\n{proc.stderr[-3000:]}")
    rss = np.array(json.loads(proc.stdout.strip().splitlines()[-1]))
    tail = rss[warmup - 1:]
    slope = np.polyfit(np.arange(tail.size), tail, 1)[0]
    return {"growth_mb": float(tail[-1] - tail[0]), "slope_kb_per_cycle": float(slope * 1024),
            "rss_mb": rss.round(3).tolist()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=500)
    ap.add_argument("--warmup", type=int, default=50)
    ap.add_argument("--fmu-dir", type=Path, default=None, help="FMUs built with --entry shim")
    ap.add_argument("--fallback-dir", type=Path, default=None, help="FMUs built with --entry pythonfmu")
    ap.add_argument("--json", action="store_true", help="print JSON (with every RSS sample)")
    a = ap.parse_args(argv)
    res: dict = {"cycles": a.cycles, "warmup": a.warmup}
    with fmus_or_build(a.fmu_dir, prefix="cycles_shim_") as shim, \
            fmus_or_build(a.fallback_dir, prefix="cycles_fallback_", entry="pythonfmu") as fallback:
        for entry, fmus in (("shim", shim), ("pythonfmu", fallback)):
            for name, path in fmus.items():
                res[f"{name}_{entry}"] = cycles_rss(path, name, a.cycles, a.warmup)
    if a.json:
        print(json.dumps(res))
        return 0
    print(f"instantiate and free, {a.cycles} cycles, gc disabled; growth after cycle {a.warmup}")
    for key, r in res.items():
        if isinstance(r, dict):
            print(f"  {key:28s} {r['growth_mb']:8.2f} MB  {r['slope_kb_per_cycle']:8.2f} kB/cycle")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
