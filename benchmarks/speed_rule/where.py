"""docs/plate_initial_state.md section 9.6: where Omega_a(10) sits in the closed loop (in process, verification.floor),
per block, per branch and on the largest modes, with the plate defaults. Usage: python benchmarks/speed_rule/where.py 1 5
"""
import sys, json
from fmu_common.parameters import PlateParameters
from fmu_controller.controller import ControllerSettings
from fmu_plate.plate2d import PlateGrid, PlateModel, PlateState
from verification.floor import FloorCase, run_case, energy_breakdown, forcing_split, band_reduction
import numpy as np
settings = ControllerSettings()
base = PlateModel(PlateParameters(), PlateGrid(stations=settings.stations), dt_max=1e-3)
for d in map(float, sys.argv[1:]):
    r = run_case(FloorCase(delta=d), base)
    w = energy_breakdown(base, r["state"], top=8, blocks=8)
    print("delta", d, r["E_over_E0"]["10"])
    print(" blocks", [(b["block"], round(b["share"], 3)) for b in w["blocks"]])
    print(" branches", {k: round(v, 3) for k, v in w["branches"].items()})
    for m in w["modes"]:
        print("  ", m["block"], m["family"], m["branch"], f"lab {m['kx_over_pi_N']:.3f} rank {m['rank_kx_over_pi_N']:.3f} om {m['omega']:.1f} omc {m['omega_continuum']:.1f} vg {m['vg']:.3f} vgc {m['vg_continuum']:.3f} share {m['share']:.3f}")
    print(" split", json.dumps(forcing_split(base, r)))
    # speed-dropped modes: energy of the state on them
    slow = ~base.speed_resolved_modes()
    e_slow = base.energy(PlateState(0, np.where(slow, r["state"].z, 0)))
    print(" on speed-unresolved modes", e_slow / r["E0"], "share", e_slow / r["energy"])
    blk = base.blocks <= 3
    e_low = base.energy(PlateState(0, np.where(blk[:, None], r["state"].z, 0)))
    print(" blocks 0..3", e_low / r["energy"])
