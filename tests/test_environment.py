"""README.md records the test environment (``python -m verification.environment --update README.md``)."""
from __future__ import annotations

import platform
from pathlib import Path

import pytest

from cosim.describe import update_between_markers
from verification.environment import BEGIN_MARK, END_MARK, environment_block, parse_block

REPO = Path(__file__).resolve().parents[1]
#: What the suite imports beyond the standard library (pyproject.toml, dependencies and test extra).
NEEDED = ("numpy", "scipy", "fmpy", "pythonfmu", "matplotlib", "tqdm", "pytest", "dask", "distributed")


def test_readme_records_the_test_environment():
    env = parse_block((REPO / "README.md").read_text())
    assert env.implementation and env.platform
    missing = [name for name in NEEDED if name not in env.packages]
    assert not missing, f"README's test environment lacks {missing}: run python -m verification.environment --update README.md"
    assert env.packages["pythonfmu"] == "0.7.0" and env.packages["fmpy"] == "0.3.32"  # pinned in pyproject.toml


def test_block_round_trips_through_the_markers():
    doc = f"intro\n{BEGIN_MARK} (x) -->\nold text\n{END_MARK}\nrest\n"
    freeze = ["numpy==2.4.6", "SciPy==1.17.1", "local-pkg @ file:///tmp/local_pkg-1.0-py3-none-any.whl"]
    once = update_between_markers(doc, environment_block(freeze), BEGIN_MARK, END_MARK)
    assert "old text" not in once and once.startswith("intro\n") and once.endswith(f"{END_MARK}\nrest\n")
    assert update_between_markers(once, environment_block(freeze), BEGIN_MARK, END_MARK) == once
    env = parse_block(once)
    assert env.python == platform.python_version() and env.implementation == platform.python_implementation()
    assert env.packages == {"numpy": "2.4.6", "scipy": "1.17.1",
                            "local-pkg": "file:///tmp/local_pkg-1.0-py3-none-any.whl"}


def test_a_block_that_is_not_a_freeze_is_refused():
    good = update_between_markers(f"{BEGIN_MARK} -->\n{END_MARK}\n", environment_block(["numpy==2.4.6"]),
                                  BEGIN_MARK, END_MARK)
    with pytest.raises(ValueError, match="not a pip freeze requirement: 'numpy 2.4.6'"):
        parse_block(good.replace("numpy==2.4.6", "numpy 2.4.6"))
    with pytest.raises(ValueError, match="no <!-- BEGIN GENERATED TEST ENVIRONMENT"):
        parse_block("no block here")
    with pytest.raises(ValueError, match="packages is empty"):
        parse_block(update_between_markers(f"{BEGIN_MARK} -->\n{END_MARK}\n", environment_block([]),
                                           BEGIN_MARK, END_MARK))
