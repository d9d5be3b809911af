"""The code base passes its own linter (ruff settings in pyproject.toml; `print` banned in the library)."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

from tests.deps import require_all

ROOT = Path(__file__).parents[1]


def test_ruff_is_clean():
    if importlib.util.find_spec("ruff") is None and not require_all():
        pytest.skip("ruff is not installed (pip install -e '.[dev]')")
    result = subprocess.run([sys.executable, "-m", "ruff", "check", "sdm_core", "tests", "benchmarks"], cwd=ROOT,
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
