"""Shared pytest fixtures.

``project_fmus``: the project's two FMUs (``ElasticPlate``, ``PlateController``),
built once per test session from the working tree by :func:`fmu_build.build` (the
same path as ``python build_fmus.py``) into a temporary folder, with the default
options (Ns = 37, 5 field rows). Tests that need the real FMUs should use it
rather than build their own copies. ``FMU_TEST_ENTRY=pythonfmu`` builds them with
pythonfmu's entry library instead, the build a machine without a C compiler gets, so
that the whole suite runs against it (the tests of the project's own library skip
themselves then, as on such a machine). ``fallback_fmus``: the same two FMUs built with
pythonfmu's entry library (``entry="pythonfmu"``, the build without a C compiler),
once per session, for the tests that compare the two entry libraries.

``_tests_controller_cache`` (autouse): the controller's disk cache goes to a folder of the
tests' own, :data:`TEST_CACHE_DIR`, bounded by :data:`TEST_CACHE_MB`, unless
``FMU_CONTROLLER_CACHE`` is set. A machine with little free disk then runs the suite:
unbounded, it wrote 125 MB of cache entries, keyed by the matrices of the many designs it
builds (docs/speed.md, section 6; docs/hosts.md, section 7). The folder outlives the
session, so a second run starts warm (the fast lane: 100 s cold, 90 s warm).
"""
from __future__ import annotations

import os
import shutil
import sys
import tempfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from fmu_controller.cache import user_cache_root  # noqa: E402 - after the repository is on the path


def _free_mb(path: str) -> float:
    try:
        return shutil.disk_usage(path).free / 1e6
    except OSError:
        return float("nan")


def pytest_report_header(config):
    """The free disk where the suite writes (its temporary folder), first and last in the output."""
    return f"free disk in {tempfile.gettempdir()}: {_free_mb(tempfile.gettempdir()):.0f} MB"


def pytest_terminal_summary(terminalreporter):
    terminalreporter.write_line(pytest_report_header(None))


#: The tests' controller cache, beside the user's (``~/.cache/fmu_controller``).
TEST_CACHE_DIR = user_cache_root() / "fmu_controller_tests"
#: Its bound in MB (``FMU_CONTROLLER_CACHE_MB``).
TEST_CACHE_MB = 32


@pytest.fixture(scope="session", autouse=True)
def _tests_controller_cache():
    """Set ``FMU_CONTROLLER_CACHE`` (unless set) and ``FMU_CONTROLLER_CACHE_MB`` for the session.

    Child processes inherit both through the environment. An unwritable home only costs
    the recomputation (``fmu_controller.cache``).
    """
    patch = pytest.MonkeyPatch()
    if not os.environ.get("FMU_CONTROLLER_CACHE"):
        patch.setenv("FMU_CONTROLLER_CACHE", str(TEST_CACHE_DIR))
    patch.setenv("FMU_CONTROLLER_CACHE_MB", str(TEST_CACHE_MB))
    yield
    patch.undo()


def project_entry() -> str:
    """The entry library of :func:`project_fmus`: ``$FMU_TEST_ENTRY``, default ``"shim"``."""
    from fmu_build.builder import ENTRIES

    entry = os.environ.get("FMU_TEST_ENTRY", "shim")
    if entry not in ENTRIES:
        raise pytest.UsageError(f"FMU_TEST_ENTRY={entry!r} must be one of {ENTRIES}")
    return entry


@pytest.fixture(scope="session")
def project_fmus(tmp_path_factory) -> dict[str, Path]:
    """``{"ElasticPlate": path, "PlateController": path}``, built once per session."""
    from fmu_build import builder as build_fmus

    built = build_fmus.build(tmp_path_factory.mktemp("project_fmus"), quiet=True, entry=project_entry())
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
