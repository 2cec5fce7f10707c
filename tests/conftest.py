"""Shared test fixtures: both FMUs, built once per test session.

``fmus`` builds ``ElasticPlate.fmu`` and ``PlateController.fmu`` with
``build_fmus.build`` (the same path as ``python build_fmus.py``) into a session
temporary folder and returns ``{"ElasticPlate": path, "PlateController": path}``.
Tests that need an FMU should use it instead of building their own.
"""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> dict[str, Path]:
    import build_fmus

    return build_fmus.build(tmp_path_factory.mktemp("dist"), quiet=True)
