"""Print an FMU's variables as a Markdown table.

Usage::

    python -m cosim.describe dist/ElasticPlate.fmu [--no-collapse]
    python -m cosim.describe dist/ElasticPlate.fmu dist/PlateController.fmu --update README.md

``--update FILE`` replaces the text between the ``<!-- BEGIN GENERATED INTERFACES``
and ``<!-- END GENERATED INTERFACES -->`` lines of FILE instead of printing.

Indexed names of one family (``U1[1]`` .. ``U1[37]``, ``w_field[1,1]`` ..
``w_field[5,37]``) with the same causality, variability and type are collapsed
into one row such as ``U1[1..37]``; the start column then shows the common value
or the range, and the description that of the first element when they differ.
"""
from __future__ import annotations

import argparse
import re
import sys
from collections import OrderedDict
from pathlib import Path
from typing import Sequence

from .results import collapse_names, index_label, split_indexed

__all__ = ["collapse_names", "describe", "update_between_markers", "main"]

BEGIN_MARK = "<!-- BEGIN GENERATED INTERFACES"
END_MARK = "<!-- END GENERATED INTERFACES -->"

def _fmt_start(values: list) -> str:
    present = [v for v in values if v is not None]
    if not present:
        return ""
    if len(set(present)) == 1 and len(present) == len(values):
        return str(present[0])
    try:
        nums = [float(v) for v in present]
        return f"{min(nums):g} .. {max(nums):g}"
    except ValueError:
        return "varies"


_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def _merge_descriptions(descriptions: list[str]) -> str | None:
    """One description for a family whose members differ only in numbers.

    Numbers that vary along the family are replaced by ``first..last``, e.g.
    ``"load at station 1..37 (y = 0..1.2)"``; None when the texts differ otherwise.
    """
    skeletons = {_NUMBER.sub("#", d) for d in descriptions}
    if len(skeletons) != 1:
        return None
    numbers = [_NUMBER.findall(d) for d in descriptions]
    parts = _NUMBER.split(descriptions[0])
    out = [parts[0]]
    for k in range(len(numbers[0])):
        column = [n[k] for n in numbers]
        out.append(column[0] if len(set(column)) == 1 else f"{column[0]}..{column[-1]}")
        out.append(parts[k + 1])
    return "".join(out)


def _cell(text: object) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def describe(fmu: str | Path, collapse: bool = True) -> str:
    """Markdown description of an FMU's variables.

    Parameters
    ----------
    fmu : str or pathlib.Path
        The ``.fmu`` file (or an extracted folder).
    collapse : bool
        Collapse indexed families into one row each.

    Returns
    -------
    str
        A heading line, a summary line and the table
        ``| name | causality | variability | type | start | description |``.
    """
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    rows: OrderedDict[tuple, list] = OrderedDict()
    for v in md.modelVariables:
        parts = split_indexed(v.name) if collapse else None
        if parts is None:
            key: tuple = (v.name,)
        else:
            key = (parts[0], len(parts[1]), v.causality, v.variability, v.type)
        rows.setdefault(key, []).append(v)
    cs = md.coSimulation
    caps = []
    if cs is not None:
        for flag in ("canGetAndSetFMUstate", "canSerializeFMUstate",
                     "canHandleVariableCommunicationStepSize"):
            if getattr(cs, flag, False):
                caps.append(flag)
    lines = [
        f"### {md.modelName} (`{cs.modelIdentifier if cs else md.modelName}.fmu`)",
        "",
        f"FMI {md.fmiVersion} co-simulation, {len(md.modelVariables)} scalar variables"
        + (f"; {', '.join(caps)}" if caps else "") + ".",
    ]
    if md.description:
        lines += ["", _cell(md.description)]
    lines += ["", "| name | causality | variability | type | start | description |",
              "| --- | --- | --- | --- | --- | --- |"]
    for key, group in rows.items():
        first = group[0]
        if len(key) == 1:
            name = first.name
        else:
            name = f"{key[0]}[{index_label([split_indexed(v.name)[1] for v in group])}]"
        descriptions = [v.description or "" for v in group]
        desc = descriptions[0]
        if len(set(descriptions)) > 1:
            desc = _merge_descriptions(descriptions) or f"{desc} (for {first.name})"
        lines.append("| " + " | ".join(_cell(c) for c in (
            f"`{name}`", first.causality, first.variability, first.type,
            _fmt_start([v.start for v in group]), desc)) + " |")
    return "\n".join(lines) + "\n"


def update_between_markers(document: str, generated: str, begin_mark: str = BEGIN_MARK,
                           end_mark: str = END_MARK) -> str:
    """Replace the lines between the ``begin_mark``/``end_mark`` lines of ``document``
    (default: the BEGIN/END GENERATED INTERFACES markers)."""
    lines = document.splitlines(keepends=True)
    try:
        begin = next(i for i, ln in enumerate(lines) if ln.startswith(begin_mark))
        end = next(i for i, ln in enumerate(lines) if i > begin and ln.startswith(end_mark))
    except StopIteration:
        raise ValueError(f"no {begin_mark} ... {end_mark} block found") from None
    return "".join(lines[: begin + 1]) + "\n" + generated.rstrip("\n") + "\n\n" + "".join(lines[end:])


def main(argv: Sequence[str] | None = None) -> int:
    """Command line entry point."""
    parser = argparse.ArgumentParser(description="Print an FMU's variables as a Markdown table.")
    parser.add_argument("fmu", nargs="+", help=".fmu file(s)")
    parser.add_argument("--no-collapse", action="store_true", help="one row per scalar variable")
    parser.add_argument("--update", metavar="FILE", default=None,
                        help="write the tables between the GENERATED INTERFACES markers of FILE")
    args = parser.parse_args(argv)
    text = "\n".join(describe(path, collapse=not args.no_collapse) for path in args.fmu)
    if args.update is None:
        sys.stdout.write(text)
    else:
        target = Path(args.update)
        target.write_text(update_between_markers(target.read_text(), text))
        print(f"updated {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
