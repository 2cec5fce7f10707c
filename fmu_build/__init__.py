"""Building the project's FMUs (``ElasticPlate``, ``PlateController``) with pythonfmu.

The code is in :mod:`fmu_build.builder`; its command line is ``python build_fmus.py``
(the script at the repository root) or ``python -m fmu_build``. The names below are
re-exported from there, so ``from fmu_build import build`` works; patch a function
(``c_compiler``, say) on :mod:`fmu_build.builder`, where the build looks it up.

This package is not bundled in the FMUs: they carry only ``fmu_common``,
``fmu_plate`` and ``fmu_controller`` (:data:`PACKAGES`).
"""
from __future__ import annotations

from .builder import (BUILD_INFO, DEFAULT_OUT, FMUS, PACKAGES, REPO, BuildError, FmuSpec, build, build_fmu,
                      build_named, c_compiler, fmus_or_build, foreign_imports, input_hash, main,
                      patch_model_description)

__all__ = ["BUILD_INFO", "DEFAULT_OUT", "FMUS", "PACKAGES", "REPO", "BuildError", "FmuSpec", "build", "build_fmu",
           "build_named", "c_compiler", "fmus_or_build", "foreign_imports", "input_hash", "main",
           "patch_model_description"]
