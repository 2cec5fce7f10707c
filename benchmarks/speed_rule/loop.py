"""The closed loop through dist/ElasticPlate.fmu and dist/PlateController.fmu (docs/plate_initial_state.md section 9).

Filtered paper state unless the plate start values say otherwise, N = 3, l = (20, 20, 20), 1 ms
communication steps, Gauss-Seidel (cosim.master defaults), undamped plate (its default). Prints E(t)/E(0)
(Omega_a, the plate output energy), the energy rate fitted on [6, 10] s and, past 40 s, the largest E/E(0) after
40 s and late rates. Build the FMUs first: python build_fmus.py --out dist.

Usage: python benchmarks/speed_rule/loop.py LABEL:DELTA:STOP:SETS ...  (SETS: NAME=VALUE,... of the plate, or -)"""
import sys, time, json
import numpy as np
from cosim.master import run_cosimulation
def val(v):
    return {"true": True, "false": False}.get(v, None) if v in ("true", "false") else (int(v) if v.isdigit() else float(v))
for arg in sys.argv[1:]:
    label, delta, stop, sets = arg.split(":")
    plate = {} if sets == "-" else {k: val(v) for k, v in (s.split("=") for s in sets.split(","))}
    ctrl = {**{f"delta{i}": float(delta) for i in (1, 2, 3)}, **{f"l{i}": 20.0 for i in (1, 2, 3)}}
    stop = float(stop); t0 = time.time()
    res = run_cosimulation("dist/ElasticPlate.fmu", "dist/PlateController.fmu", stop=stop, step=1e-3,
                           plant_start_values=plate, controller_start_values=ctrl, record=["energy"],
                           record_every=100, progress=False)
    t = res.time; e = res["energy"]; r = e / e[0]
    pick = {f"{tt:g}": float(r[np.argmin(abs(t - tt))]) for tt in (2, 4, 6, 8, 10, 20, 40, 100, 200) if tt <= stop}
    w = (t >= 6 - 1e-9) & (t <= 10 + 1e-9)
    rate = -np.polyfit(t[w], np.log(e[w]), 1)[0] if w.sum() > 2 else float("nan")
    extra = ""
    if stop > 40:
        late = t >= 40 - 1e-9
        i = np.argmax(r[late]); extra = f" max E/E0 on [40,{stop:g}] = {r[late][i]:.3e} at t={t[late][i]:.1f}"
        for a, b in ((40, 100), (100, 200), (180, 200)):
            ww = (t >= a) & (t <= b)
            if ww.sum() > 2: extra += f" rate[{a},{b}]={-np.polyfit(t[ww], np.log(e[ww]), 1)[0]:.4f}"
    print(label, delta, json.dumps(plate), json.dumps({k: f"{v:.4e}" for k, v in pick.items()}),
          f"rate[6,10]={rate:.3f}" + extra, f"E0={e[0]:.6e}", f"{time.time()-t0:.0f}s", flush=True)
