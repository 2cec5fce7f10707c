"""Build the ElasticPlate FMU for the plant's tests.

Not a pytest ``conftest.py`` (it is imported explicitly), so that it does not
interfere with the shared test configuration. The FMU is built by the project's
``fmu_build.build_named``, the same path as ``python build_fmus.py`` (staged slave,
``build_config.json``, identical copies of ``fmu_plate`` and ``fmu_controller``,
patched ``InitialUnknowns``, validated with fmpy).
"""
from __future__ import annotations

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


def build_elastic_plate_fmu(out_dir: str | Path, stations: int = 37, field_rows: int = 5) -> Path:
    """Build ``out_dir/ElasticPlate.fmu`` from the working tree and return its path.

    Parameters
    ----------
    out_dir : str or pathlib.Path
        Destination folder (created).
    stations, field_rows : int
        ``Ns`` and ``Nxf`` written to ``build_config.json`` beside the slave.
    """
    from fmu_build import build_named

    return build_named("ElasticPlate", out_dir, stations=stations, field_rows=field_rows)
