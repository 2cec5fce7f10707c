"""What a published result was made with: the FMUs' parameter defaults, the commit, the packages.

Every study folder (``docs/studies/``) and the paper scenario's figures (``docs/figures/``)
carry a ``manifest.json`` (:func:`write_manifest`) so that a reader, and a test
(``tests/test_manifest.py``), can tell whether the tables still describe today's defaults
(``docs/main_job.md``, section 3). The defaults are read from the BUILT FMUs'
``modelDescription.xml`` (the start value of every parameter), not from the sources: the
FMU is what a user runs.
"""
from __future__ import annotations

import json
import platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any, Mapping

__all__ = ["MANIFEST_NAME", "PACKAGES", "RESULT_DIRS", "parameter_defaults", "git_state", "package_versions",
           "build_manifest", "write_manifest", "read_manifest", "default_differences"]

#: File name of a manifest inside a results folder.
MANIFEST_NAME = "manifest.json"
#: Distributions whose versions a manifest records (plus the Python version).
PACKAGES = ("numpy", "scipy", "fmpy", "pythonfmu", "dask")
REPO = Path(__file__).resolve().parents[1]


def _start_value(var: Any) -> Any:
    """A model variable's start value as a JSON value of its FMI type."""
    s = var.start
    if s is None:
        return None
    if var.type == "Real":
        return float(s)
    if var.type in ("Integer", "Enumeration"):
        return int(s)
    if var.type == "Boolean":
        return str(s).strip().lower() in ("true", "1")
    return str(s)


def parameter_defaults(fmu: str | Path) -> dict[str, Any]:
    """``{name: start value}`` of every ``causality="parameter"`` variable of a built FMU."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    return {v.name: _start_value(v) for v in md.modelVariables if v.causality == "parameter"}


#: Folders the published jobs write (``python -m plate_studies.studies all``): results, not
#: sources, so their own changes do not make the tree "dirty" while a job is writing them.
RESULT_DIRS = ("docs/studies", "docs/figures")


def git_state(repo: str | Path = REPO) -> dict[str, Any]:
    """``{"commit": sha or None, "dirty": bool or None}`` of the working tree at ``repo``.

    ``dirty`` is true when tracked files outside :data:`RESULT_DIRS` differ from the
    commit (``git status --porcelain --untracked-files=no`` on them is not empty), so a
    study written before the next one's manifest does not count; None when git is
    unavailable.
    """
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=repo, capture_output=True, text=True, check=True,
                              timeout=30).stdout.strip()

    try:
        return {"commit": git("rev-parse", "HEAD"),
                "dirty": bool(git("status", "--porcelain", "--untracked-files=no", "--", ".",
                                  *(f":(exclude){d}" for d in RESULT_DIRS)))}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def package_versions() -> dict[str, str | None]:
    """Versions of :data:`PACKAGES` (None when not installed) and of Python."""
    out: dict[str, str | None] = {}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    out["python"] = platform.python_version()
    return out


def build_manifest(fmus: Mapping[str, str | Path], **extra: Any) -> dict[str, Any]:
    """The manifest of results made with ``fmus`` (``{"ElasticPlate": path, "PlateController": path}``).

    ``extra`` (e.g. ``command``) is stored as given; it must be JSON-serializable.
    """
    return {"fmu_parameter_defaults": {name: parameter_defaults(path) for name, path in sorted(fmus.items())},
            "git": git_state(), "packages": package_versions(), **extra}


def write_manifest(out_dir: str | Path, fmus: Mapping[str, str | Path], name: str = MANIFEST_NAME,
                   **extra: Any) -> Path:
    """Write :func:`build_manifest` to ``out_dir/name`` (a study writes ``<study>_manifest.json``)."""
    path = Path(out_dir) / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(build_manifest(fmus, **extra), indent=1, sort_keys=True) + "\n")
    return path


def read_manifest(path: str | Path) -> dict[str, Any]:
    """A manifest written by :func:`write_manifest` (plain JSON, no object hooks)."""
    data = json.loads(Path(path).read_text())
    if not isinstance(data, dict) or not isinstance(data.get("fmu_parameter_defaults"), dict):
        raise ValueError(f"{path} is not a manifest: no 'fmu_parameter_defaults' object")
    return data


def default_differences(manifest: Mapping[str, Any], fmus: Mapping[str, str | Path]) -> list[str]:
    """Where a manifest's FMU defaults differ from those of the built ``fmus``, one line each ([] if none)."""
    recorded = manifest.get("fmu_parameter_defaults", {})
    diffs = []
    for name, path in sorted(fmus.items()):
        now, then = parameter_defaults(path), recorded.get(name)
        if not isinstance(then, dict):
            diffs.append(f"{name}: not in the manifest")
            continue
        for key in sorted(set(now) | set(then)):
            if now.get(key, "<absent>") != then.get(key, "<absent>"):
                diffs.append(f"{name}.{key}: manifest {then.get(key, '<absent>')!r}, "
                             f"today {now.get(key, '<absent>')!r}")
    return diffs
