"""docs/plate_initial_state.md section 9. Mechanical energy drift over 10 s (1 ms steps, U = 0) on the default grid with theta = xi = damping = 0."""
import numpy as np
from fmu_common.parameters import PlateParameters
from fmu_plate.plate2d import PlateGrid, PlateModel
p = PlateParameters().replace(theta=0.0, xi=0.0)
m = PlateModel(p, PlateGrid(), damping=0.0, dt_max=1e-3)
rng = np.random.default_rng(4)
shape = (m.grid.nx_nodes, m.grid.ny + 1)
states = {"paper raw": m.initial_state(ic_filter=None), "paper filtered (default)": m.initial_state(),
          "random fields (all blocks)": m.state_from_fields(**{k: 1e-2 * rng.standard_normal(shape) for k in ("w", "alpha", "beta", "w_t", "alpha_t", "beta_t")})}
for name, s in states.items():
    e0 = m.physical_energy(s); drift = 0.0
    for _ in range(10):
        s = m.advance(s, 1e-3, 1000)
        drift = max(drift, abs(m.physical_energy(s) / e0 - 1.0))
    print(f"{name}: max |E(t)/E(0) - 1| over t = 1..10 s = {drift:.2e}", flush=True)
