"""Write ``tests/data/fmu_outputs_pin.npz`` (see ``tests/test_pinned_outputs.py``).

Usage: ``python tests/data/make_fmu_outputs_pin.py`` from the repository root; it builds
the FMUs of the working tree into a temporary folder and uses a fresh kernel cache.
"""
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(REPO), str(REPO / "tests")]

from fmu_build import builder as build_fmus  # noqa: E402
from test_pinned_outputs import PIN, SCENARIOS, pinned_run  # noqa: E402

with tempfile.TemporaryDirectory() as tmp:
    os.environ["FMU_CONTROLLER_CACHE"] = str(Path(tmp) / "cache")
    fmus = build_fmus.build(Path(tmp) / "fmus", quiet=True)
    out = {}
    for name in SCENARIOS:
        run = pinned_run(fmus, name)
        out.update({f"{name}_{k}": v for k, v in run.items()})
    np.savez(PIN, **out)
print(f"wrote {PIN}")
