"""Build the ``ElasticPlate`` and ``PlateController`` FMUs with pythonfmu.

Usage::

    python build_fmus.py [--out DIR] [--stations NS] [--field-rows NXF] [--force]

The command line only: the build is :mod:`fmu_build` (``fmu_build.build`` from Python),
which says what goes into the FMUs and when a build is skipped.
"""
from __future__ import annotations

import sys

from fmu_build.builder import main

if __name__ == "__main__":
    sys.exit(main())
