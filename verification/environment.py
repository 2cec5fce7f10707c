"""Record the Python environment the test suite was run with, as README.md states it.

Usage (in the test environment, after running the suite)::

    python -m verification.environment --update README.md

writes the Python version, the platform and the output of
``python -m pip freeze --exclude-editable`` between the
``<!-- BEGIN GENERATED TEST ENVIRONMENT`` and ``<!-- END GENERATED TEST ENVIRONMENT -->``
lines of the file; without ``--update`` it prints the block. :func:`parse_block` reads a
block back. Why the versions matter: results computed with another numpy, scipy or BLAS
differ by rounding (``docs/reproducibility.md``).
"""
from __future__ import annotations

import argparse
import platform
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from cosim.describe import update_between_markers

__all__ = ["BEGIN_MARK", "END_MARK", "Environment", "environment_block", "freeze", "main", "parse_block"]

BEGIN_MARK = "<!-- BEGIN GENERATED TEST ENVIRONMENT"
END_MARK = "<!-- END GENERATED TEST ENVIRONMENT -->"

_PYTHON_LINE = re.compile(r"^Python (?P<version>\S+) \((?P<impl>\w+)\) on (?P<platform>\S+)$", re.M)
_FENCE = re.compile(r"^```text\n(?P<body>.*?)^```$", re.M | re.S)
#: A pip freeze line: ``name==version`` or ``name @ url`` (a direct reference).
_REQUIREMENT = re.compile(r"^(?P<name>[A-Za-z0-9][A-Za-z0-9._-]*)\s*(?:==(?P<version>\S+)|@\s*(?P<url>\S+))$")


@dataclass(frozen=True)
class Environment:
    """A recorded environment: interpreter, platform and the installed distributions.

    Attributes
    ----------
    python : str
        Python version, ``"3.11.7"``.
    implementation : str
        ``platform.python_implementation()``, ``"CPython"``.
    platform : str
        ``platform.platform()``.
    packages : dict
        Distribution name (lower case) -> version, or the URL of a direct reference.
    """

    python: str
    implementation: str
    platform: str
    packages: dict[str, str]

    def __post_init__(self) -> None:
        if not re.fullmatch(r"\d+\.\d+\.\d+\S*", self.python):
            raise ValueError(f"python = {self.python!r} is not a version such as 3.11.7")
        if not self.packages:
            raise ValueError("packages is empty: a test environment has at least numpy, scipy and pytest")


def freeze() -> list[str]:
    """The lines of ``python -m pip freeze --exclude-editable`` for this interpreter."""
    out = subprocess.run([sys.executable, "-m", "pip", "freeze", "--exclude-editable"],
                         capture_output=True, text=True, check=True).stdout
    return [ln for ln in out.splitlines() if ln.strip() and not ln.startswith("#")]


def environment_block(requirements: Sequence[str] | None = None) -> str:
    """The Markdown block: the interpreter and platform line, then the freeze in a folded code block.

    Parameters
    ----------
    requirements : sequence of str, optional
        pip freeze lines; by default :func:`freeze` of this interpreter.
    """
    lines = list(freeze() if requirements is None else requirements)
    head = f"Python {platform.python_version()} ({platform.python_implementation()}) on {platform.platform()}"
    return "\n".join([head, "", f"<details><summary>pip freeze --exclude-editable ({len(lines)} packages)</summary>",
                      "", "```text", *lines, "```", "", "</details>"]) + "\n"


def parse_block(document: str) -> Environment:
    """The environment recorded between the markers of ``document``.

    Raises
    ------
    ValueError
        If the markers, the Python line or the freeze are missing, or a freeze line is not a requirement.
    """
    try:
        block = document.split(BEGIN_MARK, 1)[1].split(END_MARK, 1)[0]
    except IndexError:
        raise ValueError(f"no {BEGIN_MARK} ... {END_MARK} block found") from None
    head, fence = _PYTHON_LINE.search(block), _FENCE.search(block)
    if head is None or fence is None:
        raise ValueError("the block lacks the 'Python X (impl) on platform' line or the ```text freeze")
    packages = {}
    for line in fence.group("body").splitlines():
        m = _REQUIREMENT.match(line.strip())
        if m is None:
            raise ValueError(f"not a pip freeze requirement: {line!r}")
        packages[m.group("name").lower()] = m.group("version") or m.group("url")
    return Environment(head.group("version"), head.group("impl"), head.group("platform"), packages)


def main(argv: Sequence[str] | None = None) -> int:
    """Command line entry point."""
    parser = argparse.ArgumentParser(description="Print (or write into a file) the test environment's versions.")
    parser.add_argument("--update", metavar="FILE", default=None,
                        help="write the block between the GENERATED TEST ENVIRONMENT markers of FILE")
    args = parser.parse_args(argv)
    text = environment_block()
    if args.update is None:
        sys.stdout.write(text)
    else:
        target = Path(args.update)
        target.write_text(update_between_markers(target.read_text(), text, BEGIN_MARK, END_MARK))
        print(f"updated {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
