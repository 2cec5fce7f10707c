"""docs/plate_initial_state.md section 9: per-rank group-velocity error (default grid, block 1, families w/alpha/beta) and the first
rank off by > 1 % per block 0..3 and nx; per controlled mode, what a unit station load puts beyond blocks 0..N,
linear vs trigonometric (verification.floor.load_transfer)."""
import numpy as np
from fmu_common.parameters import PlateParameters
from fmu_controller.controller import ControllerSettings
from fmu_plate.plate2d import PlateGrid, PlateModel, _y_symbols
from fmu_plate.resolved_modes import speed_errors
from verification.floor import load_transfer
P = PlateParameters()
S = ControllerSettings()
for nx in (4, 8, 16):
    m = PlateModel(P, PlateGrid(nx=nx, stations=S.stations), blocks=[0, 1, 2, 3])
    mu, kap, sig = (s[m.blocks] for s in _y_symbols(m.grid.ny, P.L))
    mask = m.speed_resolved_modes()
    firsts = {}
    for b in range(4):
        n = m._n_modes[b]
        om = np.abs(m._lam[b, :n].imag); fam = m.mode_families[b]
        rank, err = speed_errors(om, m._kx[b, :n], fam, P, kap[b] / mu[b], sig[b] / mu[b])
        row = []
        for f in np.unique(fam):
            sel = fam == f
            bad = rank[sel][~mask[b, :n][sel]]
            row.append(("w", "alpha", "beta")[f] + f":{int(bad.min()) if bad.size else None}/{int(rank[sel].max())}")
        firsts[int(m.blocks[b])] = row
        if nx == 8 and int(m.blocks[b]) == 1:
            print("nx 8 block 1: rank -> |vg - vg_c| / c_f")
            for f in range(3):
                sel = fam == f; o = np.argsort(rank[sel])
                print("  ", ("w", "alpha", "beta")[f], " ".join(f"{int(r)}:{e:.2e}" for r, e in zip(rank[sel][o], err[sel][o])))
    print("nx", nx, "first rank off > 1 % / top rank, per block:", firsts, flush=True)
for trig in (False, True):
    base = PlateModel(P, PlateGrid(stations=S.stations), dt_max=1e-3, trigonometric_loads=trig)
    print("trigonometric_loads =", trig)
    for r in load_transfer(base, S.N):
        print(f"  n={r['n']} {r['load']} own={r['own']:.10f} 1-own={1-r['own']:.2e} beyond_N={r['beyond_N']:.2e} "
              f"k71={r['k71']:.2e} k73={r['k73']:.2e} largest={r['largest_beyond_N']} "
              f"impulse>N={r['impulse']['beyond_N']:.2e} impulse_outlier={r['impulse']['outlier']:.3f} "
              f"static>N={r['static']['beyond_N']:.2e}", flush=True)
