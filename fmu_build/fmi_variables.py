"""The FMI 2.0 table of allowed (causality, variability, initial) combinations.

FMI 2.0.x standard, section 2.2.7 (definition of model variables, ``ScalarVariable``):
the table of causality/variability combinations (cases (a)..(e) are not allowed), and
the table of allowed ``initial`` values per allowed combination (cases A..E). Restated in
``docs/hosts.md``, section 5. ``fmpy.validation.validate_fmu`` does not check it, but
the FMI Library (libcosim's FMU loader) does, and logs one error per variable that
breaks it.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET

#: ``initial`` values allowed per case; ``None`` is "no initial attribute", which means
#: the case's default (A: exact; B, C: calculated) and is the only choice for D and E.
_A = frozenset({None, "exact"})
_B = frozenset({None, "approx", "calculated"})
_C = frozenset({None, "exact", "approx", "calculated"})
_D = _E = frozenset({None})

#: ``(causality, variability) -> allowed initial values``; a pair not in the table is not
#: allowed (section 2.2.7, cases (a)..(e)). The letters are the standard's cases.
ALLOWED: dict[tuple[str, str], frozenset] = {
    ("output", "constant"): _A, ("local", "constant"): _A,
    ("parameter", "fixed"): _A, ("parameter", "tunable"): _A,
    ("calculatedParameter", "fixed"): _B, ("calculatedParameter", "tunable"): _B,
    ("local", "fixed"): _B, ("local", "tunable"): _B,
    ("output", "discrete"): _C, ("output", "continuous"): _C,
    ("local", "discrete"): _C, ("local", "continuous"): _C,
    ("input", "discrete"): _D, ("input", "continuous"): _D,
    ("independent", "continuous"): _E,
}


def variable_problems(model_description: bytes | str) -> list[str]:
    """Every ``ScalarVariable`` whose (causality, variability, initial) the table forbids.

    Parameters
    ----------
    model_description : bytes or str
        The text of ``modelDescription.xml``.

    Returns
    -------
    list of str
        One message per offending variable (empty when all are allowed). Absent
        attributes take the standard's defaults: causality ``local``, variability
        ``continuous``.
    """
    root = ET.fromstring(model_description)
    problems = []
    for sv in root.iter("ScalarVariable"):
        causality = sv.get("causality", "local")
        variability = sv.get("variability", "continuous")
        initial = sv.get("initial")
        allowed = ALLOWED.get((causality, variability))
        where = f"variable {sv.get('name')!r}: causality {causality!r}, variability {variability!r}"
        if allowed is None:
            problems.append(f"{where} is not an allowed combination (FMI 2.0, section 2.2.7)")
        elif initial not in allowed:
            choices = ", ".join(sorted(repr(v) for v in allowed if v)) or "none"
            problems.append(f"{where}: initial {initial!r} is not allowed (allowed values: {choices}; "
                            "FMI 2.0, section 2.2.7)")
    return problems
