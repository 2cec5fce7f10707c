"""doStep cost through fmpy with nonzero station loads and both edges read back: the default plate against
BEFORE_ISSUE_21 of benchmarks/plant.py, alternated in one run. Usage: python benchmarks/speed_rule/cost.py default before
"""
import sys, time, shutil
import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
sys.path.insert(0, ".")
from fmu_common.contract import EDGE_MEASUREMENTS, ACTUATED_EDGE_MEASUREMENTS
fmu = "dist/ElasticPlate.fmu"
variants = {"default": {}, "nx16": {"nx": 16}, "before": {"ic_filter_speed_tolerance": 1e9, "trigonometric_loads": False}}
if len(sys.argv) > 1:
    variants = {k: variants[k] for k in sys.argv[1:]}
md = read_model_description(fmu); var = {v.name: v for v in md.modelVariables}
ns = sum(1 for n in var if n.startswith("U1["))
unz = extract(fmu)
insts = {}; st = {k: [] for k in variants}; ex = {k: [] for k in variants}
in_vr = [var[f"U{k}[{j}]"].valueReference for k in (1, 2, 3) for j in range(1, ns + 1)]
edge_vr = [var[f"{n}[{j}]"].valueReference for n in list(EDGE_MEASUREMENTS) + list(ACTUATED_EDGE_MEASUREMENTS) for j in range(1, ns + 1)]
rng = np.random.default_rng(0)
for name, start in variants.items():
    inst = FMU2Slave(guid=md.guid, unzipDirectory=unz, modelIdentifier="ElasticPlate", instanceName=name)
    inst.instantiate(); inst.setupExperiment(startTime=0.0); inst.enterInitializationMode()
    for k, v in start.items():
        vv = var[k]
        (inst.setBoolean if vv.type == "Boolean" else inst.setInteger if vv.type == "Integer" else inst.setReal)([vv.valueReference], [v])
    inst.exitInitializationMode(); insts[name] = inst
for i in range(int(2000)):
    u = list(1e-3 * rng.normal(size=len(in_vr)))
    for name, inst in insts.items():
        a = time.perf_counter(); inst.setReal(in_vr, u); b = time.perf_counter(); inst.doStep(i * 1e-3, 1e-3); c = time.perf_counter(); inst.getReal(edge_vr); d = time.perf_counter()
        st[name].append(c - b); ex[name].append(d - a)
for name in variants:
    print(name, "doStep median us", round(np.median(st[name]) * 1e6, 1), "setReal+doStep+getReal(both edges) us", round(np.median(ex[name]) * 1e6, 1))
