"""docs/plate_initial_state.md section 9: the speed rule applied to the loads as well (in process,
verification.floor.run_case, delta = 1, l = 20, filtered paper state, 10 s at 1 ms), against the plant as built."""
import json
from fmu_common.parameters import PlateParameters
from fmu_controller.controller import ControllerSettings
from fmu_plate.plate2d import PlateGrid, PlateModel
from verification.floor import FloorCase, run_case
base = PlateModel(PlateParameters(), PlateGrid(stations=ControllerSettings().stations), dt_max=1e-3)
for loads in ("stations", "speed-resolved"):
    r = run_case(FloorCase(delta=1.0, loads=loads), base)
    print(loads, json.dumps({k: f"{v:.3e}" for k, v in r["E_over_E0"].items()}), flush=True)
