"""The README's Quick start: exactly two commands, CI runs the second as written, the first runs."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _quick_start() -> list[str]:
    text = (REPO / "README.md").read_text()
    section = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```bash\n(.*?)\n```", section, re.S)


def test_quick_start_has_two_commands_and_ci_runs_the_second():
    cmds = _quick_start()
    assert len(cmds) == 2 and all("\n" not in c for c in cmds), cmds
    ci = (REPO / ".ci" / "run").read_text().splitlines()
    assert cmds[1] in ci, "the last line of .ci/run must be the README's test command"
    assert cmds[0].startswith("python -m pip install -e . && ")


@pytest.mark.slow
def test_quick_start_main_job_runs(tmp_path, project_fmus):
    """The first command's job, shortened (the install is the test environment's own; the
    session's FMUs are up to date, so the job does not build them again)."""
    job = _quick_start()[0].split(" && ", 1)[1].split()
    assert job[:3] == ["python", "-m", "plate_studies.paper_scenario"]
    proc = subprocess.run([sys.executable, *job[1:], "--stop", "0.2", "--out", str(tmp_path / "paper"),
                           "--fmu-dir", str(project_fmus["ElasticPlate"].parent)], cwd=REPO, capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for name in ("energy.png", "closed_w.png", "summary.json", "manifest.json", "collocated.npz",
                 "paper_design.npz"):
        assert (tmp_path / "paper" / name).is_file(), name
    # the job speaks briefly: one table row per run and the paths, no JSON (docs/main_job.md)
    out = proc.stdout.strip().splitlines()
    assert 5 < len(out) <= 30, proc.stdout
    assert out[0].split()[:2] == ["run", "design"] and not proc.stdout.lstrip().startswith("{")
    assert str(tmp_path / "paper") in out[-1]
