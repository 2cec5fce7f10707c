"""docs/plate_initial_state.md section 9. As convergence.py, but the fine grid (refined(2)) filtered to the same content as the default grid's filtered state:
ranks 0..10 per family (wavenumber cutoff 10.5/64 on the fine grid, label ~ rank/N)."""
import numpy as np
from fmu_common.parameters import PlateParameters
from fmu_plate.plate2d import PlateGrid, PlateModel
ACT = ("act_w", "act_w_t", "act_alpha", "act_alpha_t", "act_beta", "act_beta_t")
FREE = ("w", "w_t", "w_x", "alpha", "alpha_t", "alpha_x", "beta", "beta_t", "beta_x")
FAM = {"w": slice(0, 3), "alpha": slice(3, 6), "beta": slice(6, 10)}
def run(grid, **kw):
    m = PlateModel(PlateParameters(), grid, dt_max=1e-3, blocks=[0, 1, 2, 3])
    s0 = m.initial_state(**kw)
    s = m.step(s0, 10.0)
    return m, s0, m.free_edge_amplitudes(s), m.actuated_edge_output_array(s), m.edge_output_array(s)
g = PlateGrid()
mc, s0c, a, A, F = run(g)
mf, s0f, b, B, G = run(g.refined(2), ic_filter=10.5 / 64)
print("kept energies coarse/fine (physical)", mc.physical_energy(s0c), mf.physical_energy(s0f))
print("free-edge modal amplitudes", {k: f"{float(np.abs(a[s]-b[s]).max()/np.abs(b[s]).max()):.2e}" for k, s in FAM.items()})
print("free-edge station outputs", {n: f"{float(np.abs(F[i]-G[i]).max()/max(np.abs(G[i]).max(),1e-300)):.2e}" for i, n in enumerate(FREE) if np.abs(G[i]).max() > 0})
print("actuated-edge station outputs", {n: f"{float(np.abs(A[i]-B[i]).max()/np.abs(B[i]).max()):.2e}" for i, n in enumerate(ACT)})
