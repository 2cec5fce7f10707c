"""Write ``tests/data/fmu_outputs_pin.npz`` (see ``tests/test_pinned_outputs.py``).

Usage: ``python tests/data/make_fmu_outputs_pin.py [--compare]`` from the repository root;
it builds the FMUs of the working tree with their defaults into a temporary folder, uses
a fresh kernel cache and stores, with the outputs, the parameter defaults they were
computed with. ``--compare`` writes nothing: it prints, per scenario and variable family,
the largest value of the stored pin and the largest difference from this run (how the
cross-machine differences of ``docs/reproducibility.md`` were measured).
"""
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(REPO), str(REPO / "tests")]

from fmu_build import builder as build_fmus  # noqa: E402
from pin_compare import by_family  # noqa: E402
from test_pinned_outputs import PIN, SCENARIOS, parameter_defaults, pinned_run  # noqa: E402


def print_differences(out: dict) -> None:
    """Per scenario and family: max|pin|, max|run - pin| and their ratio."""
    ref = np.load(PIN)
    for name in SCENARIOS:
        names = list(ref[f"{name}_names"])
        got, pin = by_family(names, out[f"{name}_values"]), by_family(names, ref[f"{name}_values"])
        print(f"{name}: largest difference {np.abs(out[f'{name}_values'] - ref[f'{name}_values']).max():.2e}")
        for fam, r in pin.items():
            scale, diff = np.abs(r).max(), np.abs(got[fam] - r).max()
            print(f"  {fam:16s} max|pin| {scale:.3e}  max|diff| {diff:.2e}  relative {diff / scale if scale else 0:.1e}")


with tempfile.TemporaryDirectory() as tmp:
    os.environ["FMU_CONTROLLER_CACHE"] = str(Path(tmp) / "cache")
    fmus = build_fmus.build(Path(tmp) / "fmus", quiet=True)
    out = {"parameters": parameter_defaults(fmus)}
    for name in SCENARIOS:
        run = pinned_run(fmus, name)
        out.update({f"{name}_{k}": v for k, v in run.items()})
if "--compare" in sys.argv[1:]:
    print_differences(out)
else:
    np.savez(PIN, **out)
    print(f"wrote {PIN}")
