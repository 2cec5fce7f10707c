"""Pinned outputs of the paper's design, made before the collocated variant existed.

``tests/data/paper_design_reference.npz`` was written by running this script on the
tree of commit 8102692 (the controller before issue 11):
``python tests/data/make_paper_design_reference.py tests/data/paper_design_reference.npz``.
With a second argument it sets ``collocated=False`` (the option did not exist then),
which is how ``tests/test_controller.py`` compares today's paper design with it.
Inputs: the free-edge station values of the modal plant (open loop, the paper's
initial state, 60 cells per mode), 100 steps of 1 ms.
"""
import sys, numpy as np
from pathlib import Path
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # this tree's packages, not an installed copy
from fmu_controller.controller import ControllerSettings, PlateControllerCore
from verification.modal_sim import RiemannPlant, paper_initial_state
from fmu_controller.projection import StationTransform
from fmu_controller.riemann import RiemannModel
from fmu_common import PlateParameters
NS=37
p = PlateParameters()
tr = StationTransform(NS, p.L, 3)
plants = [RiemannPlant(RiemannModel(p, n), nx=60, input="physical") for n in range(4)]
states = [paper_initial_state(pl.model, 60) for pl in plants]
names = ("w", "w_t", "w_x", "alpha", "alpha_t", "alpha_x", "beta", "beta_t", "beta_x")
samples=[]
for _ in range(101):
    vals = np.zeros((9, 4))
    for n, (pl, s) in enumerate(zip(plants, states)):
        f = pl.to_fields(s, np.zeros(3))
        vals[:, n] = [getattr(f, m)[0] for m in names]
    vals[:6, 0] = 0.0
    samples.append(np.vstack([tr.synthesize_sine(vals[:6]), tr.synthesize_cosine(vals[6:])]))
    states = [pl.step(s, np.zeros(3), 1e-3) for pl, s in zip(plants, states)]
samples=np.array(samples)
kw = dict(N=3, observer_nx=25, kernel_dx=0.02, delta=(2.0, 2.0, 2.0), l=(20.0, 20.0, 20.0))
if len(sys.argv) > 2: kw["collocated"] = False
core = PlateControllerCore(ControllerSettings(**kw), dt=1e-3)
loads=[core.start(samples[0])]+[core.step(m) for m in samples[1:]]
np.savez(sys.argv[1], samples=samples, loads=np.array(loads), energy_hat=core.estimated_energy(), fields=core.estimated_fields())
print(np.abs(loads).max())
