"""The published results say what they were made with, and still describe today's defaults.

``docs/figures/manifest.json`` and ``docs/studies/<study>_manifest.json``
(:mod:`plate_studies.manifest`, ``docs/main_job.md`` section 3) record the parameter
defaults of the FMUs that made them, read from the built ``modelDescription.xml``.
Today's defaults are read the same way from the FMUs this test session builds
(``project_fmus``): a default changed since the results were generated fails here,
until ``python -m plate_studies.studies all`` regenerates them.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from plate_studies.manifest import (MANIFEST_NAME, PACKAGES, build_manifest, default_differences,
                                    parameter_defaults, read_manifest, write_manifest)
from plate_studies.studies import STUDIES

REPO = Path(__file__).resolve().parents[1]
PUBLISHED = [REPO / "docs" / "figures" / MANIFEST_NAME] + [REPO / "docs" / "studies" / f"{s}_manifest.json"
                                                           for s in sorted(STUDIES)]


@pytest.mark.parametrize("path", PUBLISHED, ids=lambda p: str(p.relative_to(REPO)))
def test_published_results_record_todays_defaults(path, project_fmus):
    assert path.is_file(), f"{path.relative_to(REPO)} is missing: run python -m plate_studies.studies all"
    manifest = read_manifest(path)
    assert default_differences(manifest, project_fmus) == [], (
        f"{path.relative_to(REPO)} was made with other FMU defaults: run python -m plate_studies.studies all")
    assert set(manifest["packages"]) == {*PACKAGES, "python"}
    assert "commit" in manifest["git"] and "dirty" in manifest["git"]


def test_defaults_are_every_parameter_with_its_type(project_fmus):
    plate = parameter_defaults(project_fmus["ElasticPlate"])
    ctrl = parameter_defaults(project_fmus["PlateController"])
    # a sample of each FMI type, as typed JSON values; inputs and outputs are not parameters
    assert isinstance(plate["ic_filter"], bool) and isinstance(plate["nx"], int) and isinstance(plate["theta"], float)
    assert isinstance(ctrl["collocated"], bool) and isinstance(ctrl["N"], int)
    assert "U1[1]" not in plate and "energy" not in plate and "w[1]" not in ctrl
    assert {"eps", "theta", "xi", "damping", "ic_smooth", "nx"} <= set(plate)
    assert {"delta1", "l1", "observer_nx", "control_enabled"} <= set(ctrl)


def test_a_changed_default_is_named(project_fmus, tmp_path):
    """The comparison the published-manifest test relies on: a changed, a missing and an extra default."""
    path = write_manifest(tmp_path, project_fmus, command="test")
    assert default_differences(read_manifest(path), project_fmus) == []
    data = json.loads(path.read_text())
    plate = data["fmu_parameter_defaults"]["ElasticPlate"]
    plate["ic_filter"] = not plate["ic_filter"]
    del data["fmu_parameter_defaults"]["PlateController"]["N"]
    plate["retired"] = 1.0
    diffs = default_differences(data, project_fmus)
    assert len(diffs) == 3
    assert diffs[0].startswith("ElasticPlate.ic_filter:") and diffs[1].startswith("ElasticPlate.retired:")
    assert diffs[2].startswith("PlateController.N: manifest '<absent>'")
    assert default_differences({"fmu_parameter_defaults": {}}, project_fmus) == [
        "ElasticPlate: not in the manifest", "PlateController: not in the manifest"]


def test_a_manifest_records_commit_and_packages(project_fmus):
    m = build_manifest(project_fmus, command="x")
    assert m["command"] == "x"
    assert m["git"]["commit"] is None or len(m["git"]["commit"]) == 40
    assert all(m["packages"][p] for p in ("numpy", "scipy", "fmpy", "pythonfmu", "python"))


def test_a_file_that_is_no_manifest_is_refused(tmp_path):
    p = tmp_path / "m.json"
    p.write_text("[1, 2]")
    with pytest.raises(ValueError, match="not a manifest"):
        read_manifest(p)


def test_results_being_written_do_not_make_the_tree_dirty(tmp_path):
    """A study writes its tables before the next study's manifest: results are not sources."""
    import subprocess

    from plate_studies.manifest import RESULT_DIRS, git_state

    def git(*args):
        subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args], cwd=tmp_path, check=True,
                       capture_output=True)

    (tmp_path / RESULT_DIRS[0]).mkdir(parents=True)
    (tmp_path / RESULT_DIRS[0] / "decay.csv").write_text("a\n")
    (tmp_path / "source.py").write_text("x = 1\n")
    git("init", "-q")
    git("add", ".")
    git("commit", "-qm", "start")
    assert git_state(tmp_path)["dirty"] is False
    (tmp_path / RESULT_DIRS[0] / "decay.csv").write_text("b\n")
    assert git_state(tmp_path)["dirty"] is False
    (tmp_path / "source.py").write_text("x = 2\n")
    assert git_state(tmp_path)["dirty"] is True
