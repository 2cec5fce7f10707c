"""Every repository path and module that README.md and docs/*.md name exists.

References are taken from backticks and from Markdown links: a token with a ``/`` and a
file suffix (``verification/modal_sim.py``, ``docs/model.md``) or a trailing ``/``
(``docs/figures/``), and a dotted name whose first part is one of the repository's
packages (``fmu_controller.kernels``, ``cosim.master.CosimError``: the longest dotted
prefix that is a module must be at least ``package.module``). Paths that runs create
(``dist/``, ``results/``, folders inside an FMU) and placeholders (``<out>``) are skipped.
"""
from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOCS = [REPO / "README.md", *sorted((REPO / "docs").rglob("*.md"))]
PACKAGES = ("fmu_common", "fmu_plate", "fmu_controller", "fmu_build", "cosim", "verification", "plate_studies",
            "benchmarks", "tests", "shim")
#: prefixes of paths that runs or builds create (a quick study run too), or that live inside an FMU archive
GENERATED = ("dist/", "results/", "docs/studies/quick/", "binaries/", "resources/", "sources/", "build/", "/", "~",
             "$", "http")
SUFFIX = re.compile(r"\.(py|md|json|csv|png|c|h|txt|toml|cfg|ini|ssp|npz|sh|xml|fmu)$")


def references(text: str) -> list[str]:
    """The path-like and module-like tokens of one Markdown text (module docstring)."""
    tokens = re.findall(r"`([^`\n]+)`", text) + re.findall(r"\]\(([^)\s#]+)(?:#[^)]*)?\)", text)
    out = []
    for tok in tokens:
        tok = tok.strip().rstrip(".,;:")
        if not tok or any(c in tok for c in "<>*{} =()[]'\"|") or tok.startswith(GENERATED):
            continue
        if "/" in tok and (SUFFIX.search(tok) or tok.endswith("/")):
            out.append(tok)
        elif re.fullmatch(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*", tok) and tok.split(".")[0] in PACKAGES + ("fmu_config",):
            out.append(tok)
    return out


def _module_exists(dotted: str) -> bool:
    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        base = REPO.joinpath(*parts[:k])
        if base.with_suffix(".py").is_file() or (base / "__init__.py").is_file():
            return k >= 2 or len(parts) == 1
    return False


def missing_references(path: Path) -> list[str]:
    """The references of ``path`` that name nothing in the repository."""
    bad = []
    for ref in references(path.read_text()):
        if "/" in ref:
            if not ((REPO / ref).exists() or (path.parent / ref).exists()):
                bad.append(ref)
        elif not _module_exists(ref):
            bad.append(ref)
    return sorted(set(bad))


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(REPO)))
def test_named_paths_exist(doc):
    assert missing_references(doc) == [], f"{doc.relative_to(REPO)} names what does not exist"


def test_the_scanner_finds_what_it_should(tmp_path):
    """The extraction is what the test relies on: a moved module and a missing file are found."""
    doc = tmp_path / "x.md"
    doc.write_text("see `fmu_controller/modal_sim.py`, [model](docs/model.md), `fmu_config`, "
                   "`fmu_controller.kernels`, `cosim.master.CosimError`, `dist/ElasticPlate.fmu`, `<out>/a.csv`, "
                   "`docs/nowhere.md`, `verification.nowhere`")
    assert missing_references(doc) == ["docs/nowhere.md", "fmu_config", "fmu_controller/modal_sim.py",
                                       "verification.nowhere"]
