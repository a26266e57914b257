"""Every example runs as a user would run it."""

import subprocess
import sys
from pathlib import Path

import pytest
from conftest import unpack_h36m

EXAMPLES = sorted(p for p in (Path(__file__).resolve().parents[1] / "examples").glob("*.py") if not p.name.startswith("_"))


@pytest.mark.parametrize("example", EXAMPLES, ids=lambda p: p.name)
def test_example_runs(example, tmp_path):
    # The estimator example reads Human3.6M (never bundled: its licence forbids it) and writes its files.
    extra = (["--data", str(unpack_h36m(tmp_path / "h36m", "S11")), "--out", str(tmp_path / "out")]
             if example.name == "estimator.py" else [])
    result = subprocess.run([sys.executable, str(example), *extra], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert "r-ADE" in result.stdout
