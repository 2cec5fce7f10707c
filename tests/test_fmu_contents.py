"""What the built FMUs carry: the runtime packages, no verification code."""
from __future__ import annotations

import zipfile

import pytest

RUNTIME = ("fmu_common", "fmu_plate", "fmu_controller")
#: Definitions that only verify the controller or the plant (verification/): none may be bundled.
VERIFICATION_ONLY = ("class RiemannPlant", "class TimoshenkoFEM", "def fit_decay_rate", "def run_on_plant",
                     "class EstimationRun", "def closed_loop", "def closed_loop_abscissa")


@pytest.mark.parametrize("name", ["ElasticPlate", "PlateController"])
def test_the_fmu_bundles_the_runtime_and_no_verification_code(name, project_fmus):
    with zipfile.ZipFile(project_fmus[name]) as zf:
        sources = {n: zf.read(n).decode() for n in zf.namelist() if n.endswith(".py")}
    packages = {n.split("/")[1] for n in sources if n.startswith("resources/") and n.count("/") >= 2}
    assert packages == set(RUNTIME) | {"pythonfmu"}, packages     # pythonfmu bundles itself
    for path, text in sources.items():
        for definition in VERIFICATION_ONLY:
            assert definition + "(" not in text and definition + ":" not in text, (path, definition)
    assert not any(p in n for n in sources for p in ("verification/", "cosim/", "benchmarks/", "tests/"))
