"""Write ``tests/data/fmu_outputs_pin.npz`` (see ``tests/test_pinned_outputs.py``).

Usage: ``python tests/data/make_fmu_outputs_pin.py`` from the repository root; it builds
the FMUs of the working tree with their defaults into a temporary folder, uses a fresh
kernel cache and stores, with the outputs, the parameter defaults they were computed with.
"""
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(REPO), str(REPO / "tests")]

from fmu_build import builder as build_fmus  # noqa: E402
from test_pinned_outputs import PIN, SCENARIOS, parameter_defaults, pinned_run  # noqa: E402

with tempfile.TemporaryDirectory() as tmp:
    os.environ["FMU_CONTROLLER_CACHE"] = str(Path(tmp) / "cache")
    fmus = build_fmus.build(Path(tmp) / "fmus", quiet=True)
    out = {"parameters": parameter_defaults(fmus)}
    for name in SCENARIOS:
        run = pinned_run(fmus, name)
        out.update({f"{name}_{k}": v for k, v in run.items()})
    np.savez(PIN, **out)
print(f"wrote {PIN}")
