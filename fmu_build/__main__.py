"""``python -m fmu_build [options]``: the same as ``python build_fmus.py [options]``."""
import sys

from .builder import main

sys.exit(main(prog="python -m fmu_build"))
