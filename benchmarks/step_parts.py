"""Time of each part of one closed-loop step in process, for this tree and others.

The paper's closed loop at 1 ms with the controller's default settings, from the
paper's state: the plant's step (``PlateModel.step``), its edge outputs
(``PlateModel.edge_measurements``) and the controller's core step
(``PlateControllerCore.step``), each timed on every step of ``--steps`` steps, medians.
Each tree runs in a child process of its own (it imports that tree's packages),
the trees alternating ``--repeat`` times so that they see the same load on the
machine; the result is the median over the repeats of each part's median.
``--tree DIR`` adds another source tree (a checkout or a ``git archive`` export of
another commit) to compare with this one (``docs/speed.md`` sections 1, 7 and 8).

Usage::

    python benchmarks/step_parts.py [--steps 3000] [--repeat 3] [--observer-nx 50] [--tree DIR ...] [--json]
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
PARTS = ("plant_step_us", "edge_outputs_us", "controller_step_us", "loop_step_us")

__all__ = ["PARTS", "main", "step_parts"]

_CHILD = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np
from fmu_controller.controller import ControllerSettings, PlateControllerCore
from fmu_plate.plate2d import PlateGrid, PlateModel, PlateState
steps, nx = int(sys.argv[2]), int(sys.argv[3])
settings = ControllerSettings(observer_nx=nx)
plant = PlateModel(settings.params, PlateGrid(stations=settings.stations), dt_max=1e-3)
core = PlateControllerCore(settings, dt=1e-3)
state = plant.initial_state(1.0)
u = core.start(plant.edge_measurements(state))
pc = time.perf_counter
t = np.empty((steps, 3))
for k in range(steps):
    a = pc()
    state = plant.step(PlateState(state.t, state.z), 1e-3, u[0], u[1], u[2])
    b = pc()
    y = plant.edge_measurements(state)
    c = pc()
    u = core.step(y)
    t[k] = (b - a, c - b, pc() - c)
med = np.median(t, axis=0) * 1e6
print(json.dumps([float(med[0]), float(med[1]), float(med[2]), float(np.median(t.sum(axis=1)) * 1e6)]))
"""


def step_parts(tree: Path, steps: int, observer_nx: int) -> dict:
    """Medians (us) of the parts of a step, in a child process importing ``tree``'s packages."""
    out = subprocess.run([sys.executable, "-c", _CHILD, str(tree), str(steps), str(observer_nx)],
                         capture_output=True, text=True, check=True)
    return dict(zip(PARTS, json.loads(out.stdout.strip().splitlines()[-1])))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--observer-nx", type=int, default=50)
    ap.add_argument("--tree", type=Path, action="append", default=[], help="another source tree to time")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    trees = [REPO, *(t.resolve() for t in a.tree)]
    runs = {str(t): [] for t in trees}
    for _ in range(a.repeat):
        for tree in trees:
            runs[str(tree)].append(step_parts(tree, a.steps, a.observer_nx))
    res = {tree: {p: float(np.median([r[p] for r in rs])) for p in PARTS} for tree, rs in runs.items()}
    if a.json:
        print(json.dumps(res))
    else:
        print(f"in-process closed-loop step parts (us), median of {a.repeat} runs of {a.steps} steps")
        print(f"  {'tree':40s} " + " ".join(f"{p:>19s}" for p in PARTS))
        for tree, parts in res.items():
            print(f"  {tree[-40:]:40s} " + " ".join(f"{parts[p]:19.1f}" for p in PARTS))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
