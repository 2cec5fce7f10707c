"""Shared pytest fixtures.

``project_fmus``: the project's two FMUs (``ElasticPlate``, ``PlateController``),
built once per test session from the working tree by :func:`fmu_build.build` (the
same path as ``python build_fmus.py``) into a temporary folder, with the default
options (Ns = 37, 5 field rows). Tests that need the real FMUs should use it
rather than build their own copies. ``fallback_fmus``: the same two FMUs built with
pythonfmu's entry library (``entry="pythonfmu"``, the build without a C compiler),
once per session, for the tests that compare the two entry libraries.
"""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


@pytest.fixture(scope="session")
def project_fmus(tmp_path_factory) -> dict[str, Path]:
    """``{"ElasticPlate": path, "PlateController": path}``, built once per session."""
    from fmu_build import builder as build_fmus

    built = build_fmus.build(tmp_path_factory.mktemp("project_fmus"), quiet=True)
    missing = {"ElasticPlate", "PlateController"} - set(built)
    if missing:
        raise RuntimeError(f"build_fmus.build did not build {sorted(missing)}")
    return {name: Path(path) for name, path in built.items()}


@pytest.fixture(scope="session")
def fallback_fmus(tmp_path_factory) -> dict[str, Path]:
    """``{"ElasticPlate": path, "PlateController": path}`` with pythonfmu's entry library."""
    from fmu_build import builder as build_fmus

    built = build_fmus.build(tmp_path_factory.mktemp("fallback_fmus"), quiet=True, entry="pythonfmu")
    return {name: Path(path) for name, path in built.items()}
