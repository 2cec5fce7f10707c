"""An FMU unpacked into a temporary folder for the length of a ``with`` block.

fmpy's ``extract`` leaves its folder behind (about 1.3 MB for either FMU). A test suite
or a benchmark that loads FMUs hundreds of times filled a small disk with them, and a
host that could no longer unpack an FMU then failed (libcosim crashed in
``add_local_slave``; docs/hosts.md, section 7). Loaded libraries stay mapped after their
folder is removed, so the folder can go as soon as the block ends.
"""
from __future__ import annotations

import atexit
import contextlib
import shutil
from pathlib import Path
from typing import Iterator

__all__ = ["extracted", "extracted_until_exit"]


@contextlib.contextmanager
def extracted(fmu: str | Path) -> Iterator[str]:
    """Unpack ``fmu`` into a new temporary folder; yield its path; remove it on exit.

    Parameters
    ----------
    fmu : str or pathlib.Path
        The ``.fmu`` file.

    Yields
    ------
    str
        The folder, as fmpy's ``FMU2Slave(unzipDirectory=...)`` takes it.
    """
    from fmpy import extract

    unzip = extract(str(fmu))
    try:
        yield unzip
    finally:
        shutil.rmtree(unzip, ignore_errors=True)


def extracted_until_exit(fmu: str | Path) -> str:
    """Unpack ``fmu`` into a new temporary folder, removed when the process exits.

    For a script whose instances live until its end (a child process of a test or a
    benchmark), where a ``with`` block would span the whole script.
    """
    from fmpy import extract

    unzip = extract(str(fmu))
    atexit.register(shutil.rmtree, unzip, True)
    return unzip
