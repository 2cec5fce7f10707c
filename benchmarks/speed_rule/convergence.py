"""docs/plate_initial_state.md section 9. Free- and actuated-edge outputs at t = 10 (U = 0, 1 ms), default grid vs twice finer, raw and filtered paper state."""
import math, sys
import numpy as np
from fmu_common.parameters import PlateParameters
from fmu_plate.plate2d import PlateGrid, PlateModel
FAM = {"w": slice(0, 3), "alpha": slice(3, 6), "beta": slice(6, 10)}
ACT = ("act_w", "act_w_t", "act_alpha", "act_alpha_t", "act_beta", "act_beta_t")
def run(grid, **kw):
    m = PlateModel(PlateParameters(), grid, dt_max=1e-3, blocks=[0, 1, 2, 3])
    s = m.step(m.initial_state(**kw), 10.0)
    return m.free_edge_amplitudes(s), m.actuated_edge_output_array(s), m.edge_output_array(s)
nx = int(sys.argv[1]) if len(sys.argv) > 1 else 8
g = PlateGrid(nx=nx)
for label, kw in (("raw", {"ic_filter": None}), ("filtered (default)", {}), ("filtered, wavenumber cut only", {"filter_speed_tolerance": math.inf})):
    (a, A, F), (b, B, G) = run(g, **kw), run(g.refined(2), **kw)
    fam = {f: float(np.abs(a[s] - b[s]).max() / np.abs(b[s]).max()) for f, s in FAM.items()}
    act = {n: float(np.abs(A[i] - B[i]).max() / np.abs(B[i]).max()) for i, n in enumerate(ACT)}
    free = {n: float(np.abs(F[i] - G[i]).max() / np.abs(G[i]).max()) for i, n in enumerate(("w","w_t","w_x","alpha","alpha_t","alpha_x","beta","beta_t","beta_x"))}
    print(f"nx={nx} {label}: free-edge modal amplitudes", {k: f"{v:.2e}" for k, v in fam.items()})
    print("   free-edge station outputs", {k: f"{v:.2e}" for k, v in free.items()})
    print("   actuated-edge station outputs", {k: f"{v:.2e}" for k, v in act.items()}, flush=True)
